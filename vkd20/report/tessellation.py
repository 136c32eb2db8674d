"""`python -m vkd20 tess-sheet`: the lab's "experiment with inner and outer levels and report".

A contact sheet of inner x outer levels on a close-up of one face, each with a wireframe overlay so the
tessellation is visible, annotated with the triangle count from pipeline statistics, the analytic count,
and the median GPU time.
"""

from __future__ import annotations

import io
import statistics
from pathlib import Path

import numpy as np

from vkd20.atomic import atomic_write_bytes
from vkd20.model.mesh import d20
from vkd20.relief.tessellator import triangle_count

LEVELS = (1, 4, 16, 64)
QUICK_LEVELS = (1, 8)


def closeup(face: int = 19) -> dict:
    m = d20()
    c = m.positions[3 * face:3 * face + 3]
    centre, n = c.mean(axis=0), m.normals[3 * face]
    side = c[1] - c[0]
    side /= np.linalg.norm(side)
    eye = centre + 1.15 * n + 0.45 * side
    return {"eye": list(eye), "target": list(centre), "up": list(c[2] - centre), "fov_y": 38.0}


def contact_sheet(output: Path, quick: bool = False, spacing: str = "equal", size: int = 300) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from vkd20.colour import srgb_encode
    from vkd20.renderer import Renderer
    from vkd20.scene.schema import scene_from_dict

    levels = QUICK_LEVELS if quick else LEVELS
    output = Path(output)
    output.parent.mkdir(parents=True, exist_ok=True)
    fig, axes = plt.subplots(len(levels), len(levels), figsize=(3.2 * len(levels), 3.4 * len(levels)), dpi=100)
    from vkd20.progress import Progress

    with Renderer() as r, Progress("tess-sheet", len(levels) ** 2) as progress:
        for i, inner in enumerate(levels):
            for j, outer in enumerate(levels):
                scene = scene_from_dict({
                    "effects": ["texture", "displacement"], "size": [size, size], "samples": 4,
                    "camera": closeup(), "background": [1, 1, 1],
                    "displacement": {"inner": inner, "outer": outer, "spacing": spacing, "levels": "fixed",
                                     "subdivide": 1, "normals": "vertex", "patches_per_draw": 1}})
                r.render(scene, wireframe=True)          # warm-up: compile on first draw
                runs = [r.render(scene, wireframe=True) for _ in range(1 if quick else 3)]
                res = runs[-1]
                # Time the shaded frame alone (the overlay draws everything twice).
                timed = [r.render(scene).sidecar["timings"]["gpu_ms"] for _ in range(1 if quick else 3)]
                tris = r.render(scene).sidecar["pipeline_statistics"]["clipping_invocations"]
                ax = axes[i][j]
                ax.imshow(srgb_encode(res.image[..., :3]))
                ax.set_xticks([])
                ax.set_yticks([])
                ax.set_title(f"inner {inner}, outer {outer}\n{tris // 20} tris/patch "
                             f"(analytic {triangle_count(inner, outer, spacing)}), "
                             f"{statistics.median(timed):.1f} ms", fontsize=8)
                progress.step(f"inner {inner}, outer {outer}")
    fig.suptitle(f"Tessellation levels ({spacing} spacing): rows inner, columns outer; 20 patches, "
                 "GPU time of the shaded frame on lavapipe", fontsize=10)
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png")
    plt.close(fig)
    atomic_write_bytes(output, buf.getvalue())
    return output

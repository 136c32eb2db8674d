"""`bench --study draws`: one tessellated draw against the shipped grouping of patches per draw (the same
image), on 20 and 80 patches, on a renderer without the lavapipe draw cap."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from vkd20.model.mesh import d20, subdivide
from vkd20.model.obj import write_obj
from vkd20.renderer import Renderer
from vkd20.scene.schema import load_scene, with_overrides
from vkd20.studies.common import StudyRun, markdown_table, measure, progress

DRAW_COLUMNS = ["patches", "patches_per_draw", "draws", "triangles", "gpu_ms_median", "gpu_ms_p25", "gpu_ms_p75",
                "wall_ms_median", "speedup_vs_one_draw", "clipping_primitives", "clipped_ok",
                "pixels_differing_from_per_patch"]


def draws_study(size, repeats, warmup, workdir: Path) -> list[dict]:
    """The same scene drawn as one tessellated draw or in groups of patches, on 20 and 80 patches.

    Runs on a renderer without the lavapipe draw cap, so that the single big draw really happens.
    """
    split = workdir / "d20-split4.obj"
    write_obj(subdivide(d20()), split)
    meshes = {20: "d20", 80: str(split.resolve())}
    rows = []
    with Renderer(lavapipe_draw_cap=False) as renderer:
        try:
            for patches, mesh in meshes.items():
                rows += _draws_for_mesh(renderer, patches, mesh, size, repeats, warmup)
        finally:
            split.unlink()
    return rows


def _draws_for_mesh(renderer, patches: int, mesh: str, size, repeats: int, warmup: int) -> list[dict]:
    """One draw, groups of 16 and 4 patches, one patch per draw: timings, clipping counts, image differences."""
    group, images = [], []
    for ppd in progress([patches, 16, 4, 1], f"draws ({patches} patches)"):
        scene = with_overrides(load_scene("lab3-4-as-written"), size=list(size), mesh=mesh, **{
            "displacement.patches_per_draw": ppd, "displacement.inner": 64, "displacement.outer": 64})
        timing, res = measure(renderer, scene, repeats, warmup)
        st = res.sidecar["pipeline_statistics"]
        images.append(res.image)
        group.append({"patches": patches, "patches_per_draw": ppd, "draws": res.sidecar["draws"], **timing.row(),
                      "triangles": st["clipping_invocations"], "clipping_primitives": st["clipping_primitives"],
                      "clipped_ok": st["clipping_primitives"] == st["clipping_invocations"]})
    one = group[0]["gpu_ms_median"]
    for r, img in zip(group, images, strict=True):
        r["speedup_vs_one_draw"] = one / r["gpu_ms_median"]
        # The per-patch image (last) is the correct one: lavapipe garbles draws over 2^16 TES vertices.
        r["pixels_differing_from_per_patch"] = float(np.mean(np.any(img != images[-1], axis=-1)))
    return group


def run(ctx: StudyRun) -> None:
    size = ctx.size if ctx.quick else (512, 512)
    rows = draws_study(size, ctx.repeats, ctx.warmup, ctx.out)
    ctx.write("draws", rows, DRAW_COLUMNS, ctx.header(size) + markdown_table(rows, DRAW_COLUMNS))

"""`bench --study overhead`: what one `Renderer.render()` call costs beyond its GPU time.

Per scene and size, on the 8-bit sRGB path that `render -o x.png` takes and on the float path: the GPU
time (timestamps around the frame), the time from submit to pixels in host memory (GPU plus lavapipe's
queue latency and the readback copy), and the whole call (scene check, plan, uniforms, tessellation
prediction, recording, submit, wait, readback, sidecar). Medians after warm-up.
"""

from __future__ import annotations

import statistics
import time

from vkd20.renderer import Renderer
from vkd20.scene.schema import load_scene
from vkd20.studies.common import StudyRun, markdown_table

COLUMNS = ["scene", "size", "precision", "gpu_ms", "submit_to_pixels_ms", "call_ms", "call_over_gpu",
           "call_over_submit_to_pixels"]


def overhead_study(sizes=((512, 512), (800, 800)), repeats: int = 9) -> list[dict]:
    rows = []
    with Renderer() as r:
        for preset in ("lab3-1-texture", "full"):
            for size in sizes:
                scene = load_scene(preset).replace(size=size)
                for precision in ("8bit", "float"):
                    for _ in range(3):
                        r.render(scene, precision=precision)
                    calls, gpu, wall = [], [], []
                    for _ in range(repeats):
                        t = time.perf_counter()
                        res = r.render(scene, precision=precision)
                        calls.append((time.perf_counter() - t) * 1e3)
                        gpu.append(res.sidecar["timings"]["gpu_ms"])
                        wall.append(res.sidecar["timings"]["wall_ms"])
                    c, g, w = statistics.median(calls), statistics.median(gpu), statistics.median(wall)
                    rows.append({"scene": preset, "size": f"{size[0]}x{size[1]}", "precision": precision,
                                 "gpu_ms": g, "submit_to_pixels_ms": w, "call_ms": c, "call_over_gpu": c / g,
                                 "call_over_submit_to_pixels": c / w})
    return rows


def run(ctx: StudyRun) -> None:
    rows = overhead_study(((256, 256),) if ctx.quick else ((512, 512), (800, 800)), 3 if ctx.quick else 9)
    ctx.write("overhead", rows, COLUMNS, f"One Renderer on {ctx.device}, medians after warm-up.\n\n"
              + markdown_table(rows, COLUMNS))

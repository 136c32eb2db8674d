"""`bench --study pushconstants`: the MVP from push constants against the frame's uniform block.

The porting study's question (docs/porting.md, "First compile"): the lab's loose `uniform mat4`s must go into
a block or into push constants; which costs what on lavapipe? Two Renderers, one reading the model and
view-projection from the uniform block (the shipped path), one from 128 bytes of push constants recorded
before each draw (`Renderer(mvp="push")`, d20.vert's PUSH_MVP); the same scenes rendered alternately, so
that both see the same machine load. Per scene and size: median GPU time (timestamps around the frame) and
median render() call (recording, submit, wait, readback) after warm-up, and push / uniform ratios. The
pixels are the same (tests/test_push_constants.py); one draw per frame means this measures a pipeline-layout
and shader difference, not the per-object saving that makes renderers with many draws prefer push constants.
A third Renderer, the uniform block again on a device of its own, is the control: its ratio to the first is
what two identical Renderers differ by in this loop (device placement, the order within a round).
"""

from __future__ import annotations

import statistics
import time

from vkd20.renderer import Renderer
from vkd20.scene.schema import load_scene
from vkd20.studies.common import StudyRun, markdown_table

COLUMNS = ["scene", "size", "uniform_gpu_ms", "push_gpu_ms", "gpu_push_over_uniform", "uniform_call_ms",
           "push_call_ms", "call_push_over_uniform", "gpu_control_over_uniform"]
ARMS = ("uniform", "push", "control")       # control: a second Renderer with the uniform block
PRESETS = ("lab3-1-texture", "lab3-4-displacement", "full")


def pushconstants_study(sizes=((512, 512), (800, 800)), repeats: int = 15, presets=PRESETS) -> list[dict]:
    rows = []
    renderers = {arm: Renderer(mvp="uniform" if arm == "control" else arm) for arm in ARMS}
    try:
        for preset in presets:
            for size in sizes:
                scene = load_scene(preset).replace(size=size)
                for r in renderers.values():
                    for _ in range(3):
                        r.render(scene, precision="8bit")
                gpu = {mvp: [] for mvp in renderers}
                call = {mvp: [] for mvp in renderers}
                for k in range(repeats):
                    # rotate which goes first, so that none always follows the same other frame
                    for mvp in ARMS[k % 3:] + ARMS[:k % 3]:
                        t = time.perf_counter()
                        res = renderers[mvp].render(scene, precision="8bit")
                        call[mvp].append((time.perf_counter() - t) * 1e3)
                        gpu[mvp].append(res.sidecar["timings"]["gpu_ms"])
                g = {m: statistics.median(v) for m, v in gpu.items()}
                c = {m: statistics.median(v) for m, v in call.items()}
                rows.append({"scene": preset, "size": f"{size[0]}x{size[1]}",
                             "uniform_gpu_ms": g["uniform"], "push_gpu_ms": g["push"],
                             "gpu_push_over_uniform": g["push"] / g["uniform"],
                             "uniform_call_ms": c["uniform"], "push_call_ms": c["push"],
                             "call_push_over_uniform": c["push"] / c["uniform"],
                             "gpu_control_over_uniform": g["control"] / g["uniform"]})
    finally:
        for r in renderers.values():
            r.close()
    return rows


def run(ctx: StudyRun) -> None:
    quick = ctx.quick
    rows = pushconstants_study(((256, 256),) if quick else ((512, 512), (800, 800)), 3 if quick else 15,
                               PRESETS[:1] if quick else PRESETS)
    ctx.write("pushconstants", rows, COLUMNS,
              f"Three Renderers on {ctx.device} (the MVP in the uniform block / in push constants / the block "
              "again, the control), frames rotated, medians after warm-up.\n\n" + markdown_table(rows, COLUMNS))

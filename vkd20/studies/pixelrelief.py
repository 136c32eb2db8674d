"""`bench --study pixelrelief`: what the ray-cast relief (vkd20/effects/pixelrelief.py) costs beside the flat die and
the tessellated displacement, and what each of its knobs buys, at the relief study's four cameras and two sizes.

For every camera and size, one interleaved run (4x MSAA, 8-bit path): the flat die (texture + envmap), the
default pixelrelief, its knobs one at a time (start_level, max_steps), the relief mesh and the tessellated
displacement. Per row: the median GPU time and the median of each round's ratio to the flat die's, the
fragment invocations over the flat die's, FLIP and the mean depth error against the converged surface at that
camera, and the loop turns per pixel (the `steps` view: mean, p99, and the mean over 4x4 blocks of each block's
slowest pixel, which is what llvmpipe pays).
"""

from __future__ import annotations

import statistics

import numpy as np

from vkd20.colour import to_u8
from vkd20.scene.schema import load_scene, with_overrides
from vkd20.studies.common import (
    StudyRun,
    converged,
    depth_error,
    depth_reference,
    downsample,
    flip_error,
    markdown_table,
    moves,
    progress,
    reference,
    reference_budget,
    srgb,
)
from vkd20.studies.convergence import close_up_camera
from vkd20.studies.relief import CAMERAS

COLUMNS = ["camera", "size", "config", "gpu_ms", "over_flat", "fragments_over_flat", "flip", "depth_err",
           "steps_mean", "steps_p99", "block_steps_mean"]
PIXEL = ["texture", "envmap", "pixelrelief"]
SUPERSAMPLED = "pixelrelief, 2x2 supersampled"


def configs(quick: bool) -> list[tuple[str, dict]]:
    """(name, scene changes): the flat die first (the ratios' base), then the techniques and the knobs."""
    out = [("flat (no relief)", {"effects": ["texture", "envmap"]}),
           ("pixelrelief (default)", {"effects": PIXEL})]
    for start in (0, 6) if quick else (0, 1, 5, 8):
        out.append((f"pixelrelief start_level {start}", {"effects": PIXEL, "pixelrelief.start_level": start}))
    for steps in (16,) if quick else (8, 16, 32, 256):
        out.append((f"pixelrelief max_steps {steps}", {"effects": PIXEL, "pixelrelief.max_steps": steps}))
    out.append(("pixelrelief rim_rays", {"effects": PIXEL, "pixelrelief.rim_rays": True}))
    out += [("relief mesh (CPU)", {"effects": ["texture", "envmap", "meshrelief"]}),
            ("displacement (tessellated)", {"effects": ["texture", "envmap", "displacement"]}),
            # every pixel's ray and shading at 2 x 2 points (rendered at twice the size, averaged down): what
            # extra rays at the samples of every pixel, walls included, would gain at most, and cost at least
            (SUPERSAMPLED, {"effects": PIXEL})]
    return out


def loop_turns(renderer, scene) -> dict:
    """The steps view read back: loop turns per pixel over the die (mean, p99) and the mean of each 4x4 block's
    largest (llvmpipe shades a block at its slowest pixel's pace)."""
    img = renderer.render(with_overrides(scene, view="steps", samples=1, background=[0.0, 0.0, 0.0])).image
    steps = np.rint(img[..., 0] * scene.pixelrelief.max_steps)
    covered = img[..., 3] > 0.5
    h, w = (s // 4 * 4 for s in steps.shape)
    blocks = steps[:h, :w].reshape(h // 4, 4, w // 4, 4).max(axis=(1, 3))
    seen = covered[:h, :w].reshape(h // 4, 4, w // 4, 4).any(axis=(1, 3))
    return {"steps_mean": float(steps[covered].mean()), "steps_p99": float(np.percentile(steps[covered], 99)),
            "block_steps_mean": float(blocks[seen].mean())}


def _camera_rows(renderer, base, cam_name: str, cfgs, rounds: int, warmup: int) -> list[dict]:
    size = tuple(base.size)
    ref = reference(renderer, base, size)
    ref_depth = depth_reference(renderer, converged(base), size)
    big = [2 * size[0], 2 * size[1]]
    scenes = [(name, with_overrides(base, **ch, **({"size": big} if name == SUPERSAMPLED else {})))
              for name, ch in cfgs]
    for _ in range(warmup):
        for _, s in scenes:
            renderer.render(s, precision="8bit")
    gpu: dict[str, list[float]] = {n: [] for n, _ in scenes}
    ratio: dict[str, list[float]] = {n: [] for n, _ in scenes}
    last = {}
    for _ in range(rounds):               # interleaved: drift hits every configuration alike
        times = {}
        for name, s in scenes:
            last[name] = renderer.render(s, precision="8bit")
            times[name] = last[name].sidecar["timings"]["gpu_ms"]
        flat = times[scenes[0][0]]
        for name in times:
            gpu[name].append(times[name])
            ratio[name].append(times[name] / flat)
    frags_flat = last[scenes[0][0]].sidecar["pipeline_statistics"]["fragment_shader_invocations"]
    rows = []
    for name, s in scenes:
        res = last[name]
        ss = name == SUPERSAMPLED
        # the supersampled row rounded to 8 bits like every other row: against the float reference the rounding
        # is most of an 8-bit image's FLIP (it takes the supersampled 0.0028 to 0.0129 at the 80-degree close-up
        # at 800x800, where one ray per pixel is 0.0148)
        eight_bit = to_u8(srgb(downsample(renderer.render(s).image, 2))) if ss else res.rgba8[..., :3]
        test = eight_bit.astype("float32") / 255.0
        row = {"camera": cam_name, "size": f"{size[0]}x{size[1]}", "config": name,
               "gpu_ms": statistics.median(gpu[name]), "over_flat": statistics.median(ratio[name]),
               "fragments_over_flat": res.sidecar["pipeline_statistics"]["fragment_shader_invocations"] / frags_flat,
               "flip": flip_error(ref, test),
               "depth_err": (depth_error(renderer, s, ref_depth, size, base.camera.far - base.camera.near)
                             if moves(s) else ""),
               "steps_mean": "", "steps_p99": "", "block_steps_mean": ""}
        if s.has("pixelrelief") and not ss:
            row |= loop_turns(renderer, s)
        rows.append(row)
    return rows


def pixelrelief_study(renderer, sizes, rounds: int = 11, warmup: int = 2, quick: bool = False) -> list[dict]:
    rows = []
    cfgs = configs(quick)
    with reference_budget():      # the references need more triangles
        for size in sizes:
            for cam_name, angle in progress(CAMERAS, f"pixelrelief cameras {size[0]}x{size[1]}"):
                base = with_overrides(load_scene("full"), size=list(size))
                if angle is not None:
                    base = with_overrides(base, camera=close_up_camera(angle, 1.2))
                rows += _camera_rows(renderer, base, cam_name, cfgs, rounds, warmup)
    return rows


def markdown(rows: list[dict], device: str) -> str:
    lines = [f"The ray-cast relief (pixelrelief) against the flat die, the relief mesh and the tessellated "
             f"displacement, on {device}: 4x MSAA, 8-bit path, interleaved rounds; `over_flat` is the median of "
             "each round's ratio to the flat die's GPU time; FLIP and the mean depth error (world units) against "
             "the converged surface at that camera; loop turns per pixel from the `steps` view. Generated by "
             "`bench --study pixelrelief`.", ""]
    for size in dict.fromkeys(r["size"] for r in rows):
        for cam, _ in CAMERAS:
            sub = [r for r in rows if r["size"] == size and r["camera"] == cam]
            if sub:
                lines += [f"## {cam}, {size}", "", markdown_table(sub, COLUMNS), ""]
    return "\n".join(lines)


def run(ctx: StudyRun) -> None:
    sizes = [ctx.size] if ctx.quick else [(512, 512), (800, 800)]
    rows = pixelrelief_study(ctx.renderer, sizes, 3 if ctx.quick else 11, ctx.warmup, ctx.quick)
    ctx.write("pixelrelief", rows, COLUMNS, markdown(rows, ctx.device))

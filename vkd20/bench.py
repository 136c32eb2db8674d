"""`python -m vkd20 bench`: what accuracy costs in time, measured side by side in one run.

Studies (--study):
- accuracy (default): every quality knob swept one at a time from the default scene, plus small grids
  where knobs interact; each configuration timed on the 8-bit path of `render -o x.png` (GPU timestamps
  and the whole render() call, medians after warm-up; the float path's GPU time beside them) and compared
  with the converged reference (HIGHEST, 2x2 supersampled): FLIP (main metric), PSNR, and for
  displacement the mean depth error. Writes CSV, a markdown table and a plot.
- relief: no relief, the normal map, parallax occlusion mapping and displacement against the converged
  surface at the default camera and at grazing close-ups (the lab's "when is displacement better?").
- effects: GPU and wall time of each preset and of each effect added to texture-only.
- draws: one tessellated draw versus the shipped per-patch strategy (same image).
- memory: RSS of a long-lived Renderer over 500 frames of the full scene on a moving camera.
- mesh: a 1.3 M-triangle OBJ through the CLI, texture-only, and the full scene refused up front.
- convergence: the displacement defaults and the lab's method against the converged surface.
- overhead: a render() call's time against its GPU time, on the 8-bit and the float path.
- pushconstants: the MVP from push constants against the frame's uniform block (same pixels).
- pbr: glTF's BRDF and image-based lighting against Blinn-Phong per frame; the IBL tables' cost and accuracy; the
  white furnace.
- search: a joint grid over the knobs that matter, run twice; the best configuration per time budget.
- profile: the phases of a whole `render --profile` process of the default scene, medians of 5 runs, and
  whole processes (bare die, default, default without the disk cache, both APIs) alternated, 7 rounds.
- gl: every preset through Vulkan and through the OpenGL twin (vkd20/gl): wall time per frame and per
  process, Vulkan / GL, the same primitives and pixels.
- hybrid: displacement's cost over the frame without it, hybrid and all-tessellated, and where it goes.
- turntable: frames per second of a 24-frame turntable written while rendering, against the steady-state
  frame time, and whole `render --turntable` processes against the GPU time.
- batch: 200 jobs (20 models x 10 views) as a shell loop of `vkd20 render`, one process in turn, `vkd20 batch`
  on the local pool (the cores split between workers and llvmpipe's threads each way) and on a Dask
  LocalCluster; the batch's own time per job; a worker's memory over 500 jobs.

One module per study in vkd20/studies/ (each with a `run(StudyRun)`), the measuring pieces they share in
vkd20/studies/common.py; this module only parses the options and dispatches.
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path

import numpy as np

from vkd20.errors import UserError
from vkd20.studies import DEFAULT_LEVELS, KNOBS, QUICK_LEVELS, STUDIES, load


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--study", default="accuracy", help=f"one or a comma list of {', '.join(STUDIES)}, or all")
    p.add_argument("--quick", action="store_true", help="a small grid, few repeats (a minute on 2 cores)")
    p.add_argument("--knobs", help=f"comma list of {', '.join(KNOBS)} (default: all)")
    p.add_argument("--levels", help="tessellation levels for the inner/outer sweeps: 1,2,4 or START:STOP:STEP "
                   f"(default: {','.join(map(str, DEFAULT_LEVELS))}; --quick {','.join(map(str, QUICK_LEVELS))})")
    p.add_argument("--size", default=None, help="WxH of the compared images (default 256x256; quick 128x128)")
    p.add_argument("--repeats", type=int, default=None,
                   help="timed frames per configuration, after warm-up (default: 7; --quick 3)")
    p.add_argument("--warmup", type=int, default=2, help="untimed frames first (lavapipe compiles on first draw)")
    p.add_argument("--scene", default="tessellated", help="scene the accuracy study starts from")
    p.add_argument("-o", "--output", default="vkd20-bench",
                   help="folder for CSV, markdown and plots (never the committed docs/ unless named: `make docs`)")


def _parse_levels(text: str | None, quick: bool) -> tuple[float, ...]:
    if text is None:
        return QUICK_LEVELS if quick else DEFAULT_LEVELS
    try:
        if ":" in text:
            parts = [float(x) for x in text.split(":")]
            start, stop = parts[0], parts[1]
            step = parts[2] if len(parts) > 2 else 1.0
            if step <= 0:
                raise UserError(f"--levels: step must be positive, got {step:g}")
            values = tuple(np.arange(start, stop + step / 2, step).tolist()) if stop >= start else ()
        else:
            values = tuple(float(x) for x in text.split(",") if x.strip())
    except ValueError:
        raise UserError(f"--levels: expected numbers like 1,2,4 or 1:64:8, got {text!r}") from None
    if not values:
        raise UserError(f"--levels: the range {text!r} is empty")
    bad = [v for v in values if not (1 <= v <= 64) or not math.isfinite(v)]
    if bad:
        raise UserError(f"--levels: tessellation levels must lie in [1, 64], got {bad[0]:g}")
    return values


def _parse_list(text: str | None, known: tuple[str, ...], what: str) -> tuple[str, ...]:
    if text is None:
        return known
    items = tuple(x.strip() for x in text.split(",") if x.strip())
    if not items:
        raise UserError(f"--{what}: empty list")
    for x in items:
        if x not in known:
            raise UserError(f"--{what}: unknown {what.rstrip('s')} {x!r} (known: {', '.join(known)})")
    return items


def run_bench(args: argparse.Namespace) -> int:
    from vkd20.renderer import Renderer  # here, not at the top: building the command line stays light
    from vkd20.scene.schema import parse_size
    from vkd20.studies.common import StudyRun

    names = STUDIES if args.study == "all" else _parse_list(args.study, STUDIES, "study")
    knobs = _parse_list(args.knobs, KNOBS, "knobs")
    levels = _parse_levels(args.levels, args.quick)
    size = parse_size("--size", args.size or ("128x128" if args.quick else "256x256"))
    repeats = args.repeats if args.repeats is not None else (3 if args.quick else 7)
    if repeats < 1 or args.warmup < 0:
        raise UserError("--repeats must be >= 1 and --warmup >= 0")
    out = Path(args.output)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:     # a file in the way, no permission, a read-only disk
        raise UserError(f"-o {out}: cannot make the output folder ({exc.strerror or exc})") from None
    with Renderer() as r:
        ctx = StudyRun(out, size, repeats, args.warmup, args.quick, r.device_info().name, r, args.scene, knobs,
                       levels)
        for name in names:
            load(name).run(ctx)
    return 0

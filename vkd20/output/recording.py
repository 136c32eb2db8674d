"""`render --turntable N` and `render --path cameras.toml`: many frames from one process, one device and one
set of caches (vkd20/scene/motion.py makes the scenes, vkd20/output/animations.py writes them while the next frame
renders). Everything is checked before the first frame: the frame count, the path file, the output."""

from __future__ import annotations

import argparse
import math
import time
from pathlib import Path

from vkd20.errors import UserError
from vkd20.output.animations import AnimationWriter, animation_kind, check_size
from vkd20.output.console import report
from vkd20.progress import Progress
from vkd20.scene.motion import camera_path, turntable
from vkd20.scene.schema import with_overrides

DEFAULT_OUTPUT = "d20.webp"
MAX_FPS = 240.0


def check_fps(fps: float) -> float:
    if not (isinstance(fps, float | int) and math.isfinite(fps) and 0 < fps <= MAX_FPS):
        raise UserError(f"--fps: expected a number of frames per second in (0, {MAX_FPS:g}], got {fps!r}")
    return float(fps)


def scenes_of(args: argparse.Namespace, scene) -> tuple[list, str]:
    """The animation's scenes and how they were made (for the sidecar)."""
    if args.turntable is not None and args.path is not None:
        raise UserError("--turntable and --path are two ways to make the cameras: give one")
    if args.turntable is not None:
        scenes, source = turntable(scene, args.turntable), f"turntable {args.turntable}"
    else:
        scenes, source = camera_path(scene, Path(args.path)), f"path {args.path}"
    animate = getattr(args, "animate", None)
    if animate is not None:           # the file's animation played over the frames, frame k at k / fps seconds
        fps = check_fps(args.fps)
        span = [0.0, (len(scenes) - 1) / fps]          # framed once over the poses the run draws
        scenes = [with_overrides(s, origin="--animate", animation={"name": str(animate), "time": k / fps,
                                                                   "span": span})
                  for k, s in enumerate(scenes)]
        source += f", animation {animate!r} at {fps:g} fps"
    return scenes, source


def animation_output(args: argparse.Namespace) -> Path:
    """-o, else MODEL-stem.webp for `render MODEL` (a second model's turntable must not overwrite the first's),
    else d20.webp."""
    model = getattr(args, "model", None)
    return Path(args.output or (Path(model).stem + Path(DEFAULT_OUTPUT).suffix if model else DEFAULT_OUTPUT))


def render_animation(args: argparse.Namespace, scene, make_renderer, extra: dict | None = None) -> int:
    """make_renderer(): the Renderer or GLRenderer, made once the frames, the path and the output are
    checked (the CLI picks the API), closed at the end (a batch's worker lends one it keeps); extra: keys
    added to the sidecar (a batch job's key)."""
    out = animation_output(args)
    kind = animation_kind(out)
    fps = check_fps(args.fps)
    scenes, source = scenes_of(args, scene)
    check_size(kind, len(scenes), *scene.size)
    if args.profile:
        raise UserError("--profile is for single frames (an animation's sidecar has every frame's timings)")
    renderer = make_renderer()
    precision = "float" if kind == "npy" else "8bit"
    with AnimationWriter(out, kind, len(scenes), fps) as writer:
        frames, warnings, first = [], [], {}
        progress = Progress("frames", len(scenes))
        t0 = time.perf_counter()
        with renderer as r:
            # one frame in flight: the next is prepared and submitted while this one is written
            for i, (s, result) in enumerate(zip(scenes, r.render_many(scenes, precision=precision), strict=True)):
                writer.add(result)
                side = result.sidecar
                frames.append({"frame": i, "camera": _camera(s), "timings": side["timings"],
                               **({"animation_time": s.animation.time} if s.animation.name else {})})
                warnings += [w for w in side.get("warnings", []) if w not in warnings]
                if i == 0:      # what every frame shares: the first frame's sidecar without its timings
                    first = {k: v for k, v in side.items() if k != "timings"}
                progress.step(str(i))
        render_s = time.perf_counter() - t0
        progress.close()
        # validation read after close: leaks are reported at vkDestroyDevice
        if report(warnings, getattr(r, "validation_messages", [])):
            return 1
        sidecar = {"animation": {"kind": kind, "frames": len(scenes), "fps": fps, "cameras": source,
                                 "render_s": render_s, "frames_per_second": len(scenes) / render_s},
                   **first, "frames": frames, **(extra or {})}
        writer.finish(sidecar)
    print(out)
    return 0


def _camera(scene) -> dict:
    c = scene.camera
    return {"eye": list(c.eye), "target": list(c.target), "up": list(c.up), "fov_y": c.fov_y, "near": c.near,
            "far": c.far}

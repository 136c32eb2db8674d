"""`vkd20 render`: one scene (or one model in its own scene) to an image or an animation, with its sidecar."""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

from vkd20.batch.flags import add_job_flags, output_of, scene_from_args, scene_inputs
from vkd20.errors import UserError


def _since_process_start_ms() -> float:
    """Milliseconds from this process's start (exec) to now, from /proc (0 where there is none)."""
    try:
        start_ticks = int(Path("/proc/self/stat").read_text().rsplit(")", 1)[1].split()[19])
        uptime = float(Path("/proc/uptime").read_text().split()[0])
        return max(0.0, (uptime - start_ticks / os.sysconf("SC_CLK_TCK")) * 1e3)
    except (OSError, ValueError, IndexError):
        return 0.0


_IMPORTED_AT = time.perf_counter()     # interpreter + imports end here; /proc is read only for --profile


def cmd_render(args: argparse.Namespace) -> int:
    from vkd20.effects import registry
    from vkd20.output.console import report
    from vkd20.output.images import output_kind, refuse_inputs_as_output, write_render
    from vkd20.renderer import Renderer
    from vkd20.textures import derived

    t_scene = time.perf_counter()
    if args.turntable is not None or args.path is not None:
        return _render_animation(args)
    out = output_of(args)
    kind = output_kind(out)
    scene = scene_from_args(args)
    effects = [registry()[e] for e in scene.effects if e in registry()]      # ("auto": resolved with the mesh)
    refuse_inputs_as_output(out, scene_inputs(scene))
    derived.prefetch(effects, scene)     # beside the instance and device
    if args.api == "gl":
        return _render_gl(args, scene, out, kind)
    t_instance = time.perf_counter()
    with Renderer(validation=args.validate, device=args.device) as r:
        t_render = time.perf_counter()
        result = r.render(scene, precision="8bit" if kind == "png" else "float")
        warnings = result.sidecar.get("warnings", [])   # built on first read: inside the timed call
        held = r.memory()
        t_close = time.perf_counter()
    t_closed = time.perf_counter()
    if report(warnings, r.validation_messages):    # read after close: leaks come at vkDestroyDevice
        return 1
    written: dict = {}
    write_render(out, result, timings=written)
    print(out)
    if args.profile:
        t = result.sidecar["timings"]
        render_ms = (t_close - t_render) * 1e3
        built = {k: v for k, v in t.items() if k.endswith(" mesh_ms")}     # an effect's mesh (the relief mesh)
        one_time = sum(t.get(k, 0.0) for k in ("device_ms", "mesh_ms", "upload_ms", "pipelines_ms", *built))
        startup_ms = _since_process_start_ms() - (time.perf_counter() - _IMPORTED_AT) * 1e3
        rows = [("interpreter and imports (process start to main)", max(0.0, startup_ms)),
                ("scene: file, flags, checks", (t_instance - t_scene) * 1e3),
                ("Vulkan instance (loader, driver, layers)", (t_render - t_instance) * 1e3),
                ("device", t.get("device_ms", 0.0)),
                ("mesh (parse, refine, patch info)", t.get("mesh_ms", 0.0)),
                *((f"{k[:-3]}: CPU build (sub-patches once, a mesh per view)", v) for k, v in built.items()),
                ("textures: decode, filter, upload, mips", t.get("upload_ms", 0.0)),
                ("pipelines: creation", t.get("pipelines_ms", 0.0)),
                ("per-frame set-up (plan, uniforms, prediction)", t["setup_ms"] - one_time),
                ("first frame on the GPU (its code built ahead: vkd20/gpu/warmup.py)", t["gpu_ms"]),
                ("wait beyond the GPU time (first uses still queued ahead, readback)", t["wall_ms"] - t["gpu_ms"]),
                ("rest of the call (sidecar)", render_ms - t["setup_ms"] - t["wall_ms"]),
                ("device and instance teardown", (t_closed - t_close) * 1e3),
                (f"{kind.upper()} encode", written["encode_ms"]),
                ("write image and sidecar", written["write_ms"])]
        total = sum(ms for _, ms in rows)
        print(f"{'phase':64s} {'ms':>8s}", file=sys.stderr)
        for name, ms in rows:
            print(f"{name:64s} {ms:8.1f}", file=sys.stderr)
        print(f"{'total':64s} {total:8.1f}", file=sys.stderr)
        _print_memory(held)
    return 0


def _render_animation(args: argparse.Namespace) -> int:
    from vkd20.output.animations import animation_kind
    from vkd20.output.images import refuse_inputs_as_output
    from vkd20.output.recording import animation_output, render_animation

    out = animation_output(args)
    animation_kind(out)                          # the output's error before the scene's
    scene = scene_from_args(args)
    refuse_inputs_as_output(out, scene_inputs(scene))
    return render_animation(args, scene, lambda: _animation_renderer(args))


def _refuse_vulkan_only_flags(args: argparse.Namespace) -> None:
    """--api gl: the flags only the Vulkan path has are an error, not ignored."""
    for flag, on in (("--validate", args.validate), ("--device", args.device)):
        if on:
            raise UserError(f"{flag} is for --api vulkan: the GL twin has no validation layer or device choice")


def _animation_renderer(args: argparse.Namespace):
    if args.api == "gl":
        from vkd20.gl.renderer import GLRenderer

        _refuse_vulkan_only_flags(args)
        return GLRenderer()
    from vkd20.renderer import Renderer

    return Renderer(validation=args.validate, device=args.device)


def _print_memory(held: dict[str, int]) -> None:
    """--profile's memory section: the process's peak RSS and what the renderer held after the frame."""
    from vkd20.progress import peak_rss_mb

    peak_mb = peak_rss_mb()
    print(f"{'memory':64s} {'MB':>8s}", file=sys.stderr)
    print(f"{'peak RSS of the process':64s} {peak_mb:8.1f}", file=sys.stderr)
    for name, nbytes in held.items():
        print(f"{'held after the frame: ' + name:64s} {nbytes / 2**20:8.1f}", file=sys.stderr)


def _render_gl(args: argparse.Namespace, scene, out: Path, kind: str) -> int:
    """The same scene through the OpenGL twin (vkd20/gl): the porting study's other side."""
    from vkd20.gl.renderer import GLRenderer
    from vkd20.output.images import write_render

    _refuse_vulkan_only_flags(args)
    if args.profile:
        raise UserError("--profile breaks down the Vulkan path's phases (instance, device, uploads, pipelines): "
                        "compare the two APIs with `bench --study gl`")
    with GLRenderer() as r:
        result = r.render(scene, precision="8bit" if kind == "png" else "float")
    for w in result.sidecar.get("warnings", []):
        print(f"warning: {w}", file=sys.stderr)
    write_render(out, result)
    print(out)
    return 0


def add_parsers(sub) -> None:
    r = sub.add_parser("render", help="render a scene to PNG (8-bit sRGB) or NPY (float32 linear RGBA)",
                       description="Render a scene to OUT.png (8-bit sRGB RGB) or OUT.npy (float32 linear RGBA), "
                                   "each with its JSON sidecar OUT.png.json / OUT.npy.json.")
    r.add_argument("model", nargs="?", metavar="MODEL",
                   help="your own .glb, .gltf or .obj in its own scene (the `model` preset: its materials, framed; "
                        "output MODEL-stem.png)")
    r.add_argument("-o", "--output", default=None,
                   help="OUT.png or OUT.npy; the sidecar is written beside it as OUT.png.json (or OUT.npy.json) "
                        "(default: d20.png)")
    add_job_flags(r)
    r.set_defaults(func=cmd_render)

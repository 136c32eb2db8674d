"""Command line: argparse sub-commands that call into the package. main(argv) returns the exit code.

Exit codes: 0 success, 1 render failure or validation message, 2 bad input. Errors are one line.
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import time
import tomllib
from pathlib import Path

from vkd20.cli.tools import cmd_assets, cmd_bench, cmd_export_mesh, cmd_figures, cmd_info, cmd_tess_sheet
from vkd20.errors import GPUHang, RenderError, UserError


def _since_process_start_ms() -> float:
    """Milliseconds from this process's start (exec) to now, from /proc (0 where there is none)."""
    try:
        start_ticks = int(Path("/proc/self/stat").read_text().rsplit(")", 1)[1].split()[19])
        uptime = float(Path("/proc/uptime").read_text().split()[0])
        return max(0.0, (uptime - start_ticks / os.sysconf("SC_CLK_TCK")) * 1e3)
    except (OSError, ValueError, IndexError):
        return 0.0


_IMPORTED_AT = time.perf_counter()     # interpreter + imports end here; /proc is read only for --profile


def _parse_camera(text: str) -> tuple[float, float, float]:
    try:
        az, el, dist = (float(x) for x in text.split(","))
    except ValueError:
        raise UserError(f"--camera: expected AZ,EL,DIST (degrees, degrees, distance), got {text!r}") from None
    if not dist > 0 or not all(map(lambda v: abs(v) < float("inf"), (az, el, dist))):
        raise UserError(f"--camera: distance must be a positive finite number, got {text!r}")
    if abs(el) > 90:
        raise UserError(f"--camera: elevation must lie within -90 and 90 degrees, got {el:g}")
    return az, el, dist


def _orbit_up(az: float, el: float) -> tuple[float, float, float]:
    """+Y, except straight above or below the target, where +Y is the viewing direction: then the limit of
    the orbit at that azimuth (screen up away from the eye's side looking down, towards it looking up)."""
    if abs(el) < 90:
        return (0.0, 1.0, 0.0)
    side = (math.sin(math.radians(az)), 0.0, math.cos(math.radians(az)))
    return tuple(-s if el > 0 else s for s in side)


def _parse_set(items: list[str]) -> dict:
    out = {}
    for item in items:
        key, sep, value = item.partition("=")
        if not sep or not key:
            raise UserError(f"--set: expected KEY=VALUE (e.g. displacement.pixels_per_segment=8 or mesh=my.obj), "
                            f"got {item!r}")
        try:
            out[key] = tomllib.loads(f"v = {value}")["v"]
        except tomllib.TOMLDecodeError:
            out[key] = value          # bare words are strings: --set displacement.spacing=fractional_odd
    return out


def scene_from_args(args: argparse.Namespace):
    """The scene file (or preset), then the flags, then --set; each flag's error names the flag."""
    from vkd20.scene.camera import orbit_eye
    from vkd20.scene.schema import VIEWS, load_scene, parse_background, parse_effects, parse_size, with_overrides

    changes = _parse_set(getattr(args, "set", None) or [])
    if getattr(args, "animate", None) is not None and args.turntable is None and args.path is None:
        raise UserError("--animate plays an animation over --turntable or --path frames; for one frame: "
                        "--set animation.name=NAME --set animation.time=SECONDS")
    model = getattr(args, "model", None)
    if model is not None:
        if "mesh" in changes:
            raise UserError(f"render {model}: the model is named twice (also --set mesh={changes['mesh']})")
        changes = {"mesh": model, **changes}
    # A model of the user's own gets its own scene, unless a scene is named (vkd20/scene/framing.py).
    own = changes.get("mesh", "d20") != "d20"
    scene = load_scene(args.scene or ("model" if own else "full"))
    flags = {
        "size": ("--size", parse_size),
        "samples": ("--samples", lambda k, v: int(v)),
        "view": ("--view", lambda k, v: v if v in VIEWS else _bad(k, v, f"one of {', '.join(VIEWS)}")),
        "effects": ("--effects", parse_effects),
        "background": ("--background", parse_background),
    }
    for name, (flag, parse) in flags.items():
        value = getattr(args, name, None)
        if value is not None:
            scene = with_overrides(scene, origin=flag, **{name: parse(flag, value)})
    if getattr(args, "environment", None) is not None:
        from vkd20.scene.framing import with_environment

        scene = with_environment(scene, args.environment, background=getattr(args, "background", None) is None)
    if getattr(args, "up", None) is not None:
        scene = with_overrides(scene, origin="--up", model={"up": args.up})
    if getattr(args, "camera", None):
        az, el, dist = _parse_camera(args.camera)
        scene = with_overrides(scene, origin="--camera", camera_eye=orbit_eye(az, el, dist),
                               camera_target=(0.0, 0.0, 0.0), camera_up=_orbit_up(az, el))
    return with_overrides(scene, origin="--set", **changes) if changes else scene


def _bad(flag: str, value, expected: str):
    raise UserError(f"{flag}: expected {expected}, got {value!r}")


def _output(args: argparse.Namespace) -> Path:
    """-o, else d20.png, or MODEL-stem.png for `render MODEL`."""
    return Path(args.output or (Path(args.model).stem + ".png" if getattr(args, "model", None) else "d20.png"))


def cmd_render(args: argparse.Namespace) -> int:
    from vkd20.effects import registry
    from vkd20.output.console import report
    from vkd20.output.images import output_kind, refuse_inputs_as_output, write_render
    from vkd20.renderer import Renderer
    from vkd20.textures import derived

    t_scene = time.perf_counter()
    if args.turntable is not None or args.path is not None:
        return _render_animation(args)
    out = _output(args)
    kind = output_kind(out)
    scene = scene_from_args(args)
    effects = [registry()[e] for e in scene.effects if e in registry()]      # ("auto": resolved with the mesh)
    refuse_inputs_as_output(out, [p for e in effects for p in e.source_paths(scene)]
                            + ([scene.resolve(scene.mesh)] if scene.mesh != "d20" else []))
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
    from vkd20.effects import registry
    from vkd20.output.animations import animation_kind
    from vkd20.output.images import refuse_inputs_as_output
    from vkd20.output.recording import animation_output, render_animation

    out = animation_output(args)
    animation_kind(out)                          # the output's error before the scene's
    scene = scene_from_args(args)
    inputs = [p for e in scene.effects if e in registry() for p in registry()[e].source_paths(scene)]
    refuse_inputs_as_output(out, inputs + ([scene.resolve(scene.mesh)] if scene.mesh != "d20" else []))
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


class _Help(argparse.ArgumentDefaultsHelpFormatter):
    """Show defaults, except where the help already says one or there is none (None, False)."""

    def _get_help_string(self, action):
        if "(default" in (action.help or "") or action.default in (None, False):
            return action.help
        return super()._get_help_string(action)


class _Parser(argparse.ArgumentParser):
    def __init__(self, *args, **kwargs):
        kwargs.setdefault("formatter_class", _Help)
        super().__init__(*args, **kwargs)

    def error(self, message: str):  # one line, exit 2 (argparse would print the whole usage)
        print(f"error: {self.prog}: {message}", file=sys.stderr)
        raise SystemExit(2)


SCENE = "(default: the scene's)"


def build_parser() -> argparse.ArgumentParser:
    from vkd20 import __version__

    p = _Parser(prog="vkd20", description="Headless Vulkan renderer of a mapped 20-sided die.")
    p.add_argument("--version", action="version", version=f"vkd20 {__version__}")
    sub = p.add_subparsers(dest="command", required=True, parser_class=_Parser, metavar="COMMAND")
    _add_render(sub)
    _add_tools(sub)
    return p


def _add_render(sub) -> None:
    r = sub.add_parser("render", help="render a scene to PNG (8-bit sRGB) or NPY (float32 linear RGBA)",
                       description="Render a scene to OUT.png (8-bit sRGB RGB) or OUT.npy (float32 linear RGBA), "
                                   "each with its JSON sidecar OUT.png.json / OUT.npy.json.")
    r.add_argument("model", nargs="?", metavar="MODEL",
                   help="your own .glb, .gltf or .obj in its own scene (the `model` preset: its materials, framed; "
                        "output MODEL-stem.png)")
    r.add_argument("--scene", default=None,
                   help="TOML scene file or preset name (default: full, the die; model for your own mesh)")
    r.add_argument("-o", "--output", default=None,
                   help="OUT.png or OUT.npy; the sidecar is written beside it as OUT.png.json (or OUT.npy.json) "
                        "(default: d20.png)")
    r.add_argument("--turntable", type=int, metavar="N",
                   help="N frames orbiting the camera's target through 360 degrees at its distance and elevation; "
                        "-o then names .webp (default d20.webp; MODEL.webp for `render MODEL`), .png (APNG), .gif, "
                        ".npy or a folder DIR/")
    r.add_argument("--path", metavar="CAMERAS.toml", help="frames from a list of [[camera]] tables (see "
                   "vkd20/scene/motion.py; frames_between = K interpolates)")
    r.add_argument("--fps", type=float, default=24.0, help="frames per second of an animated file")
    r.add_argument("--up", metavar="AXIS", help="the model file's up axis (+Y, -Y, +Z, -Z, +X, -X; CAD and many "
                                               "OBJ exports are +Z): turned to +Y before framing ([model] up)")
    r.add_argument("--animate", metavar="all|NAME|INDEX", nargs="?", const="all",
                   help="with --turntable or --path: play the glTF's animations over the frames, frame k at k / FPS "
                        "seconds (animation.name, .time): all of them at once (the default), or the one of this "
                        "name or index")
    r.add_argument("--size", metavar="WxH", help=f"image size in pixels {SCENE}")
    r.add_argument("--samples", choices=["1", "4"], help=f"MSAA samples {SCENE}")
    r.add_argument("--camera", metavar="AZ,EL,DIST",
                   help=f"orbit the target (a fitted model's centre): azimuth and elevation in degrees, distance "
                        f"(in the model's radii when camera.fit); +Y up {SCENE}")
    r.add_argument("--effects", help=f"comma list of effects (`vkd20 info --keys` lists them), or none {SCENE}")
    r.add_argument("--view", help=f"shaded|albedo|normal|uv|depth|tangent {SCENE}")
    r.add_argument("--background", metavar="R,G,B|environment", help=f"sRGB colour in 0..1, or environment {SCENE}")
    r.add_argument("--environment", metavar="FILE",
                   help="a cube's face prefix or folder, or a .hdr/.exr panorama: lights the scene (the die's "
                        "reflection, a model's ibl) and backs it (unless --background says otherwise)")
    r.add_argument("--set", action="append", metavar="KEY=VALUE",
                   help="any scene key, top-level or SECTION.KEY, value in TOML syntax; repeatable "
                        "(e.g. --set displacement.pixels_per_segment=8 --set mesh=my.obj)")
    r.add_argument("--validate", action="store_true", help="Vulkan validation on; any message fails (exit 1)")
    r.add_argument("--profile", action="store_true",
                   help="print where the process's time went (imports to the file on disk) to stderr")
    r.add_argument("--device", help="substring of the Vulkan device name (default: prefer lavapipe)")
    r.add_argument("--api", choices=["vulkan", "gl"], default="vulkan",
                   help="vulkan, or gl: the OpenGL twin of the porting study (moderngl, headless EGL; extra [gl])")
    r.set_defaults(func=cmd_render)


def _add_tools(sub) -> None:
    e = sub.add_parser("export-mesh", help="write the d20, or any model vkd20 reads, as OBJ (v, vt, vn, one group per "
                                           "face) or glTF 2.0 with its material")
    e.add_argument("-o", "--output", default="d20.obj",
                   help="file to write: .obj (geometry), .glb (images embedded) or .gltf (images beside it "
                        "referenced, others embedded)")
    e.add_argument("--mesh", default=None, metavar="FILE",
                   help="the model to convert (.obj, .gltf, .glb; default: the built-in d20)")
    e.set_defaults(func=cmd_export_mesh)

    i = sub.add_parser("info", help="the device and the limits the lab asks about")
    i.add_argument("--device", help="substring of the Vulkan device name (default: prefer lavapipe)")
    i.add_argument("--keys", action="store_true", help="list each effect's scene keys and defaults (no device)")
    i.set_defaults(func=cmd_info)

    a = sub.add_parser("assets", help="regenerate the procedural textures deterministically (--check: verify them)")
    a.add_argument("--check", action="store_true", help="compare the shipped data with a fresh generation")
    a.add_argument("-o", "--output", default=None,
                   help="folder to write into (default: the checkout's data/; required for an installed vkd20)")
    a.set_defaults(func=cmd_assets)

    t = sub.add_parser("tess-sheet", help="contact sheet of inner x outer tessellation levels (needs [bench])")
    t.add_argument("-o", "--output", default="vkd20-figures/tess-sheet.png",
                   help="PNG to write (`make docs`: docs/img)")
    t.add_argument("--quick", action="store_true", help="two levels instead of four")
    t.set_defaults(func=cmd_tess_sheet, needs_bench=True)

    f = sub.add_parser("figures", help="render the documentation figures into a folder")
    f.add_argument("-o", "--output", default="vkd20-figures", help="folder to write into (`make docs`: docs/img)")
    f.set_defaults(func=cmd_figures)

    b = sub.add_parser("bench", help="accuracy-versus-time study of every quality knob (needs [bench])")
    from vkd20.bench import add_arguments

    add_arguments(b)
    b.set_defaults(func=cmd_bench, needs_bench=True)


def _require_bench_extra() -> None:
    import importlib.util

    missing = [m for m in ("flip_evaluator", "matplotlib", "tqdm") if importlib.util.find_spec(m) is None]
    if missing:
        raise UserError(f"this command needs {', '.join(missing)}: pip install 'vkd20[bench]'")


class Terminated(BaseException):
    """SIGTERM, raised in the main thread so that `finally` blocks remove temporary files."""


def _on_sigterm(signum, frame):
    raise Terminated()


def _one_line(exc: BaseException, limit: int = 400) -> str:
    text = " ".join(str(exc).split())
    return text if len(text) <= limit else text[:limit - 3] + "..."


def main(argv: list[str] | None = None) -> int:
    import signal
    import threading

    if threading.current_thread() is not threading.main_thread():   # signals belong to the main thread
        return _main(argv)
    if hasattr(signal, "SIGXFSZ"):     # beyond `ulimit -f`, fail the write (EFBIG) instead of dying
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
    previous_term = signal.signal(signal.SIGTERM, _on_sigterm)
    try:
        return _main(argv)
    finally:
        signal.signal(signal.SIGTERM, previous_term)


def _main(argv: list[str] | None) -> int:
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:      # argparse already printed its one-line usage error
        return 0 if exc.code == 0 else 2
    try:
        if getattr(args, "needs_bench", False):
            _require_bench_extra()
        return args.func(args)
    except UserError as exc:
        print(f"error: {_one_line(exc)}", file=sys.stderr)
        return exc.exit_code
    except GPUHang as exc:
        # The runaway work would hold up a normal exit until it drains (minutes): leave now.
        print(f"error: {_one_line(exc)}", file=sys.stderr, flush=True)
        sys.stdout.flush()
        os._exit(exc.exit_code)
    except RenderError as exc:
        print(f"error: {_one_line(exc)}", file=sys.stderr)
        return exc.exit_code
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130
    except Terminated:
        print("terminated", file=sys.stderr)
        return 143
    except RecursionError:
        print("error: input nested too deeply", file=sys.stderr)
        return 2
    except BrokenPipeError:          # `vkd20 info --keys | head`: the reader left; say nothing more
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0
    except PermissionError as exc:     # a path under a folder the user may not enter, met where no check was
        print(f"error: cannot access {exc.filename or exc}: {exc.strerror or 'Permission denied'}", file=sys.stderr)
        return 1
    except MemoryError:
        print("error: out of memory (try a smaller --size or --samples 1)", file=sys.stderr)
        return 1
    except Exception as exc:  # noqa: BLE001 - the promise is one line, never a traceback
        if os.environ.get("VKD20_TRACEBACK"):
            raise
        print(f"error: internal failure: {type(exc).__name__}: {_one_line(exc, 200)} "
              "(set VKD20_TRACEBACK=1 for details)",
              file=sys.stderr)
        return 1


def entry() -> None:
    sys.exit(main())

"""Command line: argparse sub-commands that call into the package. main(argv) returns the exit code.

Exit codes: 0 success, 1 render failure or validation message, 2 bad input. Errors are one line.
"""

from __future__ import annotations

import argparse
import os
import sys
import tomllib
from pathlib import Path

from vkd20.errors import RenderError, UserError


def _parse_camera(text: str) -> tuple[float, float, float]:
    try:
        az, el, dist = (float(x) for x in text.split(","))
    except ValueError:
        raise UserError(f"--camera: expected AZ,EL,DIST (degrees, degrees, distance), got {text!r}") from None
    if not dist > 0 or not all(map(lambda v: abs(v) < float("inf"), (az, el, dist))):
        raise UserError(f"--camera: distance must be a positive finite number, got {text!r}")
    if abs(el) >= 90:
        raise UserError(f"--camera: elevation must be strictly between -90 and 90 degrees, got {el:g}")
    return az, el, dist


def _parse_set(items: list[str]) -> dict:
    out = {}
    for item in items:
        key, sep, value = item.partition("=")
        if not sep or "." not in key:
            raise UserError(f"--set: expected SECTION.KEY=VALUE (e.g. displacement.inner=16), got {item!r}")
        try:
            out[key] = tomllib.loads(f"v = {value}")["v"]
        except tomllib.TOMLDecodeError:
            out[key] = value          # bare words are strings: --set displacement.spacing=fractional_odd
    return out


def scene_from_args(args: argparse.Namespace):
    from vkd20.camera import orbit_eye
    from vkd20.scene import load_scene, with_overrides

    scene = load_scene(args.scene)
    changes: dict = {}
    for name in ("size", "samples", "view", "effects", "background"):
        value = getattr(args, name, None)
        if value is not None:
            changes[name] = int(value) if name == "samples" else value
    if "effects" in changes and "background" not in changes and scene.background == "environment":
        from vkd20.scene import DEFAULT_BACKGROUND, parse_effects

        # The preset's environment background needs envmap: fall back to the plain colour without it.
        if "envmap" not in parse_effects("--effects", changes["effects"]):
            changes["background"] = list(DEFAULT_BACKGROUND)
    if getattr(args, "camera", None):
        changes["camera.eye"] = orbit_eye(*_parse_camera(args.camera))
        changes["camera.target"] = (0.0, 0.0, 0.0)
        changes["camera.up"] = (0.0, 1.0, 0.0)
    changes.update(_parse_set(getattr(args, "set", None) or []))
    return with_overrides(scene, **changes) if changes else scene


def cmd_render(args: argparse.Namespace) -> int:
    from vkd20.image_io import output_kind, write_render
    from vkd20.renderer import Renderer

    out = Path(args.output)
    kind = output_kind(out)
    scene = scene_from_args(args)
    with Renderer(validation=args.validate, device=args.device) as r:
        result = r.render(scene, precision="8bit" if kind == "png" else "float")
    problems = r.validation_messages   # read after close: leaks are reported at vkDestroyDevice
    for w in result.sidecar.get("warnings", []):
        print(f"warning: {w}", file=sys.stderr)
    if problems:
        for m in problems:
            print(f"validation {m.severity}: {m.text}", file=sys.stderr)
        return 1
    write_render(out, result)
    print(out)
    return 0


def cmd_export_mesh(args: argparse.Namespace) -> int:
    from vkd20.mesh import d20, write_obj

    out = Path(args.output)
    if not out.parent.is_dir():
        raise UserError(f"output folder does not exist: {out.parent}")
    write_obj(d20(), out)
    print(out)
    return 0


def cmd_info(args: argparse.Namespace) -> int:
    from vkd20.gpu.context import Context, Instance

    instance = Instance(validation=False, device_name=args.device)
    try:
        ctx = Context(instance)
        try:
            info = ctx.info()
        finally:
            ctx.close()
    finally:
        instance.close()
    lim = info.limits
    print(f"device: {info.name}")
    print(f"driver: {info.driver}")
    print(f"Vulkan: {info.api_version}")
    print("the lab's questions, answered by this device:")
    print("  texture units per shader stage (maxPerStageDescriptorSamplers): "
          f"{lim['max_per_stage_descriptor_samplers']}")
    print(f"  sampled images per stage (maxPerStageDescriptorSampledImages): "
          f"{lim['max_per_stage_descriptor_sampled_images']}")
    print(f"  samplers per descriptor set (maxDescriptorSetSamplers): {lim['max_descriptor_set_samplers']}")
    print(f"  max tessellation level (maxTessellationGenerationLevel): {lim['max_tessellation_generation_level']}")
    print(f"  max patch size (maxTessellationPatchSize): {lim['max_tessellation_patch_size']}")
    print(f"  MSAA sample counts (colour): {lim['framebuffer_color_sample_counts']}")
    print(f"  max anisotropy: {lim['max_sampler_anisotropy']:g}")
    print(f"  max 2D image size: {lim['max_image_dimension_2d']}")
    print(f"  timestamp period: {lim['timestamp_period_ns']:g} ns, valid bits {lim['timestamp_valid_bits']}")
    return 0


def cmd_assets(args: argparse.Namespace) -> int:
    from vkd20.assets.generate import check_all, write_all

    if args.check:
        problems = check_all()
        for p in problems:
            print(f"differs: {p}", file=sys.stderr)
        if problems:
            print("error: data/ does not match the generators; run `python -m vkd20 assets`", file=sys.stderr)
            return 1
        print("data/ matches the generators")
        return 0
    for path in write_all():
        print(path)
    return 0


def cmd_tess_sheet(args: argparse.Namespace) -> int:
    from vkd20.report.tessellation import contact_sheet

    print(contact_sheet(Path(args.output), quick=args.quick))
    return 0


def cmd_bench(args: argparse.Namespace) -> int:
    from vkd20.bench import run_bench

    return run_bench(args)


def cmd_figures(args: argparse.Namespace) -> int:
    from vkd20.report.figures import make_figures

    for p in make_figures(Path(args.output)):
        print(p)
    return 0


class _Parser(argparse.ArgumentParser):
    def error(self, message: str):  # one line, exit 2 (argparse would print the whole usage)
        print(f"error: {self.prog}: {message}", file=sys.stderr)
        raise SystemExit(2)


def build_parser() -> argparse.ArgumentParser:
    p = _Parser(prog="vkd20", description="Headless Vulkan renderer of a mapped 20-sided die.")
    sub = p.add_subparsers(dest="command", required=True, parser_class=_Parser)

    r = sub.add_parser("render", help="render a scene to PNG (8-bit sRGB) or NPY (float32 linear RGBA)")
    r.add_argument("--scene", help="TOML scene file or preset name (default: full)")
    r.add_argument("-o", "--output", default="d20.png", help="OUT.png or OUT.npy (sidecar: OUT.json)")
    r.add_argument("--size", help="WxH")
    r.add_argument("--samples", choices=["1", "4"], help="MSAA samples")
    r.add_argument("--camera", help="AZ,EL,DIST: orbit the origin (degrees, degrees, distance), +Y up")
    r.add_argument("--effects", help="comma list of texture,envmap,normalmap,displacement, or none")
    r.add_argument("--view", help="shaded|albedo|normal|uv|depth|tangent")
    r.add_argument("--background", help="R,G,B in 0..1 (sRGB) or environment")
    r.add_argument("--set", action="append", metavar="KEY=VALUE", help="any scene key, e.g. displacement.inner=16")
    r.add_argument("--validate", action="store_true", help="Vulkan validation on; any message fails (exit 1)")
    r.add_argument("--device", help="substring of the Vulkan device name (default: prefer lavapipe)")
    r.set_defaults(func=cmd_render)

    e = sub.add_parser("export-mesh", help="write the d20 as OBJ (v, vt, vn, one group per face)")
    e.add_argument("-o", "--output", default="d20.obj")
    e.set_defaults(func=cmd_export_mesh)

    i = sub.add_parser("info", help="the device and the limits the lab asks about")
    i.add_argument("--device")
    i.set_defaults(func=cmd_info)

    a = sub.add_parser("assets", help="regenerate data/ deterministically (--check: verify it)")
    a.add_argument("--check", action="store_true")
    a.set_defaults(func=cmd_assets)

    t = sub.add_parser("tess-sheet", help="contact sheet of inner x outer tessellation levels (docs/)")
    t.add_argument("-o", "--output", default="docs/img/tess-sheet.png")
    t.add_argument("--quick", action="store_true")
    t.set_defaults(func=cmd_tess_sheet)

    f = sub.add_parser("figures", help="render the documentation figures into a folder")
    f.add_argument("-o", "--output", default="docs/img")
    f.set_defaults(func=cmd_figures)

    b = sub.add_parser("bench", help="accuracy-versus-time study of every quality knob")
    from vkd20.bench import add_arguments

    add_arguments(b)
    b.set_defaults(func=cmd_bench)
    return p


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:      # argparse already printed its one-line usage error
        return 0 if exc.code == 0 else 2
    try:
        return args.func(args)
    except UserError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return exc.exit_code
    except RenderError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return exc.exit_code
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130
    except Exception as exc:  # noqa: BLE001 - the promise is one line, never a traceback
        if os.environ.get("VKD20_TRACEBACK"):
            raise
        print(f"error: internal failure: {type(exc).__name__}: {exc} (set VKD20_TRACEBACK=1 for details)",
              file=sys.stderr)
        return 1


def entry() -> None:
    sys.exit(main())

"""The render command's flags, and the scene and outputs they make: one job of `vkd20 render` or of a batch
(vkd20/batch). `add_job_flags` adds what every job takes (camera, size, turntable, --set ...); the command
line adds the model and -o of its one job (vkd20/cli/render.py), a batch its JOBS and output folder."""

from __future__ import annotations

import argparse
import math
import tomllib
from pathlib import Path

from vkd20.errors import UserError

SCENE = "(default: the scene's)"


def parse_camera(text: str) -> tuple[float, float, float]:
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


def parse_set(items: list[str]) -> dict:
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

    changes = parse_set(getattr(args, "set", None) or [])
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
        az, el, dist = parse_camera(args.camera)
        scene = with_overrides(scene, origin="--camera", camera_eye=orbit_eye(az, el, dist),
                               camera_target=(0.0, 0.0, 0.0), camera_up=_orbit_up(az, el))
    return with_overrides(scene, origin="--set", **changes) if changes else scene


def _bad(flag: str, value, expected: str):
    raise UserError(f"{flag}: expected {expected}, got {value!r}")


def output_of(args: argparse.Namespace) -> Path:
    """-o, else d20.png, or MODEL-stem.png for `render MODEL`."""
    return Path(args.output or (Path(args.model).stem + ".png" if getattr(args, "model", None) else "d20.png"))


def add_job_flags(r: argparse.ArgumentParser) -> None:
    """The flags of one render job (any of them applies to every job of a batch)."""
    r.add_argument("--scene", default=None,
                   help="TOML scene file or preset name (default: full, the die; model for your own mesh)")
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


def scene_inputs(scene) -> list[Path]:
    """The files the scene reads that an output must not overwrite: its effects' inputs and its mesh (a
    model's "auto" effects' own files are checked once its mesh is read)."""
    from vkd20.effects import registry

    effects = [registry()[e] for e in scene.effects if e in registry()]
    return [p for e in effects for p in e.source_paths(scene)] + ([scene.resolve(scene.mesh)]
                                                                  if scene.mesh != "d20" else [])

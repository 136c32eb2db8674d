"""Scenes: dataclasses, TOML loading and validation. Every error is one line naming the key.

A scene file is TOML; every key is optional and defaults to the dataclass defaults below, which are the
`full` preset (a test keeps `Scene()` and `load_scene("full")` equal):

    effects = ["texture", "envmap", "normalmap", "displacement"]
    size = [800, 800]          samples = 4          view = "shaded"
    background = "environment"   # the default while envmap is on; otherwise [0.1, 0.1, 0.12] (sRGB)
    mesh = "d20"               # or a path to an OBJ file with vt
    [camera]   eye, target, up, fov_y, near, far
    [light]    position, color, intensity, ambient
    [material] base_color, specular, shininess, specular_mode, reflectivity, bumps
    [sampler]  filter, mipmap, wrap, anisotropy
    [textures] albedo, normal, displacement, environment
    [displacement] scale, inner, outer, spacing, sampling, kernel_radius, sigma, normal_step, patches_per_draw
"""

from __future__ import annotations

import math
import tomllib
from collections.abc import Callable
from dataclasses import asdict, dataclass, field, fields, is_dataclass
from pathlib import Path
from typing import Any

from vkd20.errors import UserError, show
from vkd20.resources import DATA_DIR, PRESET_DIR

EFFECTS = ("texture", "envmap", "normalmap", "displacement")   # pipeline order of the techniques
VIEWS = ("shaded", "albedo", "normal", "uv", "depth", "tangent")
SPACINGS = {"equal": "equal_spacing", "fractional_even": "fractional_even_spacing",
            "fractional_odd": "fractional_odd_spacing"}
SAMPLINGS = ("nearest", "bilinear", "gaussian")
Vec3 = tuple[float, float, float]
DEFAULT_BACKGROUND: Vec3 = (0.10, 0.10, 0.12)


@dataclass(frozen=True)
class Camera:
    eye: Vec3 = (1.6, 1.25, 3.45)
    target: Vec3 = (0.0, 0.0, 0.0)
    up: Vec3 = (0.0, 1.0, 0.0)
    fov_y: float = 35.0     # degrees
    near: float = 0.1
    far: float = 20.0


@dataclass(frozen=True)
class Light:
    position: Vec3 = (3.0, 4.0, 4.0)
    color: Vec3 = (1.0, 1.0, 1.0)
    intensity: float = 1.0
    ambient: Vec3 = (0.08, 0.08, 0.09)


@dataclass(frozen=True)
class Material:
    base_color: Vec3 = (1.0, 1.0, 1.0)
    specular: float = 0.35
    shininess: float = 48.0
    specular_mode: str = "blinn-phong"   # or "lab": exponent 1 + tex.r * 100
    reflectivity: float = 0.25           # r in r*env + (1-r)*brdf
    bumps: str = "out"                   # "in" negates the normal map's xy (cavities)


@dataclass(frozen=True)
class SamplerOptions:
    filter: str = "linear"
    # The full scene's choice (docs/accuracy.md): at its camera the textures are minified about 2x, where
    # trilinear filtering blurs the digits more than one bilinear tap aliases them. The lab presets that
    # minify more ask for mipmap = "linear".
    mipmap: str = "none"
    wrap: str = "clamp"
    anisotropy: float = 1.0


@dataclass(frozen=True)
class Textures:
    albedo: str = "numberline_hires.png"
    normal: str = "from-displacement"     # or an 8-bit image, e.g. the raised numberline_nmap_hires.png
    displacement: str = "numberline_df_inv.png"
    environment: str | tuple[str, ...] = "cube-room"   # a prefix (NAME_posx.png ...), a folder, or 6 files


@dataclass(frozen=True)
class Displacement:
    scale: float = -0.1                  # negative: engraved
    inner: float = 64.0                  # levels = "fixed" only
    outer: float = 1.0
    spacing: str = "equal"
    sampling: str = "gaussian"
    kernel_radius: int = 2               # (2r+1)^2 taps
    sigma: float = 1.0                   # texels
    normal_step: float = 0.01            # fraction of each patch edge (normals = "vertex")
    patches_per_draw: int = 64           # at most; draws are also split below lavapipe's 2^16 TES vertices
    # Beyond the lab, chosen from the accuracy study (docs/tessellation.md): against the converged surface
    # the full scene's FLIP falls from 0.050 to 0.007 at less GPU time than the lab's fixed 64/1.
    subdivide: int = 16                  # each triangle into k x k patches before tessellation (CPU)
    levels: str = "adaptive"             # or "fixed" (inner/outer): per-edge levels from screen size and map
    pixels_per_segment: float = 4.0      # the adaptive target: pixels per edge segment, at face-on size
    normals: str = "pixel"               # from the map per pixel, or "vertex" (the lab's TES differences)


@dataclass(frozen=True)
class Scene:
    # The full preset: the normal map is left out because the displacement's per-pixel normals carry the
    # same relief (measured: with it on top, FLIP against the true surface 0.032; without, 0.007).
    effects: tuple[str, ...] = ("texture", "envmap", "displacement")
    size: tuple[int, int] = (800, 800)
    samples: int = 4
    view: str = "shaded"
    background: Vec3 | str | None = None     # None: "environment" with envmap on, else DEFAULT_BACKGROUND
    mesh: str = "d20"
    camera: Camera = field(default_factory=Camera)
    light: Light = field(default_factory=Light)
    material: Material = field(default_factory=Material)
    sampler: SamplerOptions = field(default_factory=SamplerOptions)
    textures: Textures = field(default_factory=Textures)
    displacement: Displacement = field(default_factory=Displacement)
    base_dir: str = field(default=str(DATA_DIR), compare=False)   # relative texture/mesh paths

    def __post_init__(self) -> None:
        if self.background is None:
            object.__setattr__(self, "background", "environment" if "envmap" in self.effects else DEFAULT_BACKGROUND)

    def has(self, effect: str) -> bool:
        return effect in self.effects

    def resolve(self, path: str, exists: Callable[[Path], bool] = Path.exists) -> Path:
        """Relative paths: next to the scene file, else the working directory, else the packaged data.

        `exists` says what counts as found (a cube-map prefix is found when its faces are).
        """
        p = Path(path).expanduser()
        if p.is_absolute():
            return p
        for base in (Path(self.base_dir), Path.cwd(), DATA_DIR):
            if exists(base / p):
                return base / p
        return Path(self.base_dir) / p

    def replace(self, **changes: Any) -> Scene:
        """A validated copy with changes, like `dataclasses.replace` but checked like a scene file.

        Keys: top-level (`size=(256, 256)`), a whole or partial section (`camera={"eye": (0, 0, 4)}` or a
        `Camera`), or one section key as `camera_eye=(0, 0, 4)`.
        """
        return with_overrides(self, **changes)

    def as_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d.pop("base_dir")
        return _listify(d)


def _listify(obj):
    if isinstance(obj, dict):
        return {k: _listify(v) for k, v in obj.items()}
    if isinstance(obj, tuple | list):
        return [_listify(v) for v in obj]
    return obj


# ---- validation ----------------------------------------------------------------------------------
# Every number a scene gives lies within +-MAX_VALUE: beyond it float32 arithmetic in the shaders (squared
# distances, products of intensities) overflows, and a camera there cannot be inverted in float64 either.
MAX_VALUE = 1e6
MIN_FOV = 0.01            # degrees; below it the projection's 1/tan overflows float32 precision
MAX_DEPTH_RATIO = 1e7     # far / near: beyond it a 32-bit depth buffer cannot tell the die's faces apart
MIN_SIGMA = 0.05          # texels; below it the Gaussian's exp(-d^2 / 2 sigma^2) is 0/0 at the centre
MAX_SUBDIVIDE = 32        # 20 * 32^2 = 20480 patches for the d20; the renderer also caps patches in total


def _number(key: str, v: Any) -> float:
    if isinstance(v, bool) or not isinstance(v, int | float):
        raise UserError(f"{key}: expected a number, got {show(v)}")
    if not math.isfinite(v):
        raise UserError(f"{key}: must be finite, got {show(v)}")
    if abs(v) > MAX_VALUE:
        raise UserError(f"{key}: must lie within +-{MAX_VALUE:g}, got {v:g}")
    return float(v)


def _range(key: str, v: Any, lo: float | None = None, hi: float | None = None, *, lo_open: bool = False,
           integer: bool = False) -> float | int:
    x = _number(key, v)
    if integer and x != int(x):
        raise UserError(f"{key}: expected an integer, got {show(v)}")
    if lo is not None and (x < lo or (lo_open and x == lo)):
        raise UserError(f"{key}: must be {'>' if lo_open else '>='} {lo:g}, got {show(v)}")
    if hi is not None and x > hi:
        raise UserError(f"{key}: must be <= {hi:g}, got {show(v)}")
    return int(x) if integer else x


def _vec3(key: str, v: Any, lo: float | None = None, hi: float | None = None) -> Vec3:
    if not isinstance(v, list | tuple) or len(v) != 3:
        raise UserError(f"{key}: expected a list of 3 numbers, got {show(v)}")
    return tuple(_range(f"{key}[{i}]", x, lo, hi) for i, x in enumerate(v))  # type: ignore[return-value]


def _choice(key: str, v: Any, choices) -> str:
    if v not in choices:
        raise UserError(f"{key}: must be one of {', '.join(choices)}; got {show(v)}")
    return v


def _six_paths(key: str, v: Any) -> tuple[str, ...]:
    if not isinstance(v, list | tuple) or len(v) != 6:
        raise UserError(f"{key}: expected a prefix, a folder, or a list of 6 face images (+X -X +Y -Y +Z -Z), "
                        f"got {show(v)}")
    return tuple(_string(f"{key}[{i}]", x) for i, x in enumerate(v))


def _string(key: str, v: Any) -> str:
    if not isinstance(v, str) or not v:
        raise UserError(f"{key}: expected a non-empty string, got {show(v)}")
    return v


_CHECKS = {
    "camera": {"eye": _vec3, "target": _vec3, "up": _vec3,
               "fov_y": lambda k, v: _range(k, v, MIN_FOV, 179),
               "near": lambda k, v: _range(k, v, 0, lo_open=True),
               "far": lambda k, v: _range(k, v, 0, lo_open=True)},
    "light": {"position": _vec3, "color": lambda k, v: _vec3(k, v, 0), "intensity": lambda k, v: _range(k, v, 0),
              "ambient": lambda k, v: _vec3(k, v, 0)},
    "material": {"base_color": lambda k, v: _vec3(k, v, 0, 1), "specular": lambda k, v: _range(k, v, 0),
                 "shininess": lambda k, v: _range(k, v, 0),
                 "specular_mode": lambda k, v: _choice(k, v, ("blinn-phong", "lab")),
                 "reflectivity": lambda k, v: _range(k, v, 0, 1),
                 "bumps": lambda k, v: _choice(k, v, ("out", "in"))},
    "sampler": {"filter": lambda k, v: _choice(k, v, ("nearest", "linear")),
                "mipmap": lambda k, v: _choice(k, v, ("none", "nearest", "linear")),
                "wrap": lambda k, v: _choice(k, v, ("repeat", "mirror", "clamp", "border")),
                "anisotropy": lambda k, v: _range(k, v, 1, 16)},
    "textures": {"albedo": _string, "normal": _string, "displacement": _string,
                 "environment": lambda k, v: _string(k, v) if isinstance(v, str) else _six_paths(k, v)},
    # Tessellation levels are range-checked (and clamped with a warning) against the device later.
    "displacement": {"scale": _range, "inner": _range, "outer": _range,
                     "spacing": lambda k, v: _choice(k, v, tuple(SPACINGS)),
                     "sampling": lambda k, v: _choice(k, v, SAMPLINGS),
                     "kernel_radius": lambda k, v: _range(k, v, 0, 8, integer=True),
                     "sigma": lambda k, v: _range(k, v, MIN_SIGMA, 64),
                     "normal_step": lambda k, v: _range(k, v, 0, 0.5, lo_open=True),
                     "patches_per_draw": lambda k, v: _range(k, v, 1, integer=True),
                     "subdivide": lambda k, v: _range(k, v, 1, MAX_SUBDIVIDE, integer=True),
                     "levels": lambda k, v: _choice(k, v, ("fixed", "adaptive")),
                     "pixels_per_segment": lambda k, v: _range(k, v, 0.25, 1024),
                     "normals": lambda k, v: _choice(k, v, ("vertex", "pixel"))},
}
_SECTIONS = {"camera": Camera, "light": Light, "material": Material, "sampler": SamplerOptions,
             "textures": Textures, "displacement": Displacement}


def parse_effects(key: str, v: Any) -> tuple[str, ...]:
    if isinstance(v, str):
        v = [] if v.strip() in ("", "none") else [s.strip() for s in v.split(",")]
    if not isinstance(v, list | tuple):
        raise UserError(f"{key}: expected a list of effects, got {show(v)}")
    for e in v:
        if e not in EFFECTS:
            raise UserError(f"{key}: unknown effect {show(e)} (known: {', '.join(EFFECTS)}, or none)")
    return tuple(e for e in EFFECTS if e in v)     # canonical order, duplicates dropped


def parse_size(key: str, v: Any) -> tuple[int, int]:
    if isinstance(v, str):
        parts = v.lower().split("x")
        try:
            if len(parts) != 2:
                raise ValueError
            v = [int(p) for p in parts]
        except ValueError:
            raise UserError(f"{key}: expected WxH (e.g. 800x600), got {show(v)}") from None
    if not isinstance(v, list | tuple) or len(v) != 2:
        raise UserError(f"{key}: expected [width, height], got {show(v)}")
    w, h = (_range(f"{key}[{i}]", x, 1, 16384, integer=True) for i, x in enumerate(v))
    return w, h


def parse_background(key: str, v: Any) -> Vec3 | str:
    if v == "environment":
        return v
    if isinstance(v, str):
        try:
            v = [float(x) for x in v.split(",")]
        except ValueError:
            raise UserError(f"{key}: expected R,G,B in 0..1 or 'environment', got {show(v)}") from None
    return _vec3(key, v, 0, 1)


def _samples(key: str, v: Any) -> int:
    if isinstance(v, bool):          # True == 1 in Python; a TOML `samples = true` is a mistake, not 1x
        raise UserError(f"{key}: must be 1 or 4, got {show(v)}")
    return int(_choice(key, v, (1, 4)))


_TOP = {
    "effects": parse_effects, "size": parse_size,
    "samples": _samples,
    "view": lambda k, v: _choice(k, v, VIEWS), "background": parse_background, "mesh": _string,
}


def scene_from_dict(data: dict[str, Any], origin: str = "scene", base_dir: Path | None = None) -> Scene:
    """Validate a (TOML-shaped) dict into a Scene; keys absent take the defaults."""
    if not isinstance(data, dict):
        raise UserError(f"{origin}: expected a table of keys")
    kwargs: dict[str, Any] = {}
    for key, value in data.items():
        if key in _TOP:
            kwargs[key] = _TOP[key](f"{origin}: {key}", value)
        elif key in _SECTIONS:
            if not isinstance(value, dict):
                raise UserError(f"{origin}: [{key}] must be a table")
            cls = _SECTIONS[key]
            known = {f.name for f in fields(cls)}
            sect = {}
            for k, v in value.items():
                if k not in known:
                    name = show(k)[1:-1] if isinstance(k, str) else show(k)
                    raise UserError(f"{origin}: unknown key {key}.{name} (known: {', '.join(sorted(known))})")
                sect[k] = _CHECKS[key][k](f"{origin}: {key}.{k}", v)
            kwargs[key] = cls(**sect)
        else:
            known = sorted([*_TOP, *_SECTIONS])
            raise UserError(f"{origin}: unknown key {show(key)} (known: {', '.join(known)})")
    scene = Scene(**kwargs, base_dir=str(base_dir or DATA_DIR))
    check(scene, origin)
    object.__setattr__(scene, "_checked", True)     # not a field: equality and replace() ignore it
    return scene


def check(scene: Scene, origin: str = "scene") -> None:
    """Cross-key rules that a single key cannot express."""
    c = scene.camera
    if c.far <= c.near:
        raise UserError(f"{origin}: camera.far ({c.far:g}) must be greater than camera.near ({c.near:g})")
    if c.far / c.near > MAX_DEPTH_RATIO:
        raise UserError(f"{origin}: camera.far / camera.near = {c.far / c.near:.3g} exceeds {MAX_DEPTH_RATIO:g} "
                        "(raise camera.near)")
    if math.dist(c.eye, c.target) == 0:
        raise UserError(f"{origin}: camera.eye and camera.target coincide")
    d = [e - t for e, t in zip(c.eye, c.target, strict=True)]
    cross = (d[1] * c.up[2] - d[2] * c.up[1], d[2] * c.up[0] - d[0] * c.up[2], d[0] * c.up[1] - d[1] * c.up[0])
    if math.hypot(*cross) < 1e-9 * math.hypot(*d) * max(math.hypot(*c.up), 1e-300):
        raise UserError(f"{origin}: camera.up is parallel to the viewing direction (or zero)")
    if scene.sampler.anisotropy > 1 and scene.sampler.mipmap == "none":
        # Anisotropic filtering is defined over a mip chain; lavapipe (Mesa 22.3) takes minutes per frame
        # on it without one (measured: 95 s for the full scene at 800x800).
        raise UserError(f"{origin}: sampler.anisotropy > 1 needs mipmaps (sampler.mipmap = nearest or linear)")
    if scene.background == "environment" and not scene.has("envmap"):
        raise UserError(f"{origin}: background = 'environment' needs the envmap effect")


def validated(scene: Scene) -> Scene:
    """The same scene, checked like a scene file (a Scene built in Python skips those checks)."""
    if not isinstance(scene, Scene):
        raise UserError(f"expected a vkd20 Scene, got {type(scene).__name__}")
    if getattr(scene, "_checked", False):          # made by scene_from_dict: checked already
        return scene
    return scene_from_dict(scene.as_dict(), origin="scene", base_dir=Path(scene.base_dir))


def preset_names() -> list[str]:
    return sorted(p.stem for p in PRESET_DIR.glob("*.toml"))


def load_scene(source: str | Path | None = None) -> Scene:
    """A preset name (see data/scenes/), a TOML file path, or None for the `full` preset."""
    if source is None:
        source = "full"
    path = Path(source)
    if not path.suffix and not path.exists():
        preset = PRESET_DIR / f"{source}.toml"
        if not preset.is_file():
            raise UserError(f"no scene file or preset named {show(str(source))} (presets: {', '.join(preset_names())})")
        path = preset
    if not path.is_file():
        raise UserError(f"scene file not found: {path}")
    try:
        data = tomllib.loads(path.read_text())
    except UnicodeDecodeError:
        raise UserError(f"{path}: not a text (TOML) file") from None
    except tomllib.TOMLDecodeError as exc:
        raise UserError(f"{path}: not valid TOML: {exc}") from None
    except RecursionError:
        raise UserError(f"{path}: TOML nested too deeply to be a scene") from None
    except OSError as exc:
        raise UserError(f"cannot read scene {path}: {exc.strerror}") from None
    base = path.parent if path.parent.resolve() != PRESET_DIR.resolve() else DATA_DIR
    return scene_from_dict(data, origin=str(path), base_dir=base)


def with_overrides(scene: Scene, *, origin: str = "options", **changes: Any) -> Scene:
    """Replace keys, validated exactly like keys of a scene file.

    A key is top-level (`size`), a section (`camera`, given a dict of some of its keys or a dataclass), or
    one section key, dotted (`"camera.eye"`, for `**{...}`) or with an underscore (`camera_eye`).
    Dropping envmap from the effects also drops the environment background unless one is given.
    """
    data = scene.as_dict()
    for key, value in changes.items():
        sect, dot, k = key.partition(".")
        if not dot and key not in _TOP and key not in _SECTIONS:
            sect, under, k = key.partition("_")
            if not under or sect not in _SECTIONS:
                known = sorted([*_TOP, *_SECTIONS])
                raise UserError(f"{origin}: unknown key {show(key)} (known: {', '.join(known)}, "
                                "or SECTION.KEY / SECTION_KEY)")
            dot = "."
        if dot:
            if sect not in _SECTIONS:
                raise UserError(f"{origin}: unknown section {sect!r} in {show(key)}")
            data[sect][k] = value
        elif key in _SECTIONS:
            table = _listify(asdict(value)) if is_dataclass(value) else value
            if not isinstance(table, dict):
                raise UserError(f"{origin}: {key}: expected a table (dict) of keys or a {_SECTIONS[key].__name__}")
            data[key].update(table)
        else:
            data[key] = value
    if "effects" in changes and "background" not in changes and data["background"] == "environment":
        if "envmap" not in parse_effects(f"{origin}: effects", data["effects"]):
            data["background"] = list(DEFAULT_BACKGROUND)
    return scene_from_dict(data, origin=origin, base_dir=Path(scene.base_dir))

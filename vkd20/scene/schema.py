"""Scenes: dataclasses, TOML loading and validation. Every error is one line naming the key.

A scene file is TOML; every key is optional and defaults to the dataclass defaults below, which are the
`full` preset (a test keeps `Scene()` and `load_scene("full")` equal). The scene's own keys:

    effects = [...]            # the effects marked default_on; the known ones are vkd20/effects/*.py, or
                               # "auto": the ones a model's materials call for (the `model` preset)
    size = [800, 800]          samples = 4          view = "shaded"
    background = ...           # an effect's named background (envmap: "environment"), else [0.1, 0.1, 0.12]
    mesh = "d20"               # or a path to an OBJ file with vt, or a glTF 2.0 file (.gltf, .glb)
    normals = "auto"           # the file's, else smooth; "file", "smooth" (angle-weighted) or "flat"
    crease_angle = 30.0        # degrees: faces meeting at more stay sharp (the d20's meet at 41.8)
    [camera]   eye, target, up, fov_y, near, far, depth, fit, gltf, projection, ymag
    [light]    position, color, intensity, ambient, file_lights
    [material] base_color, specular, shininess, double_sided, emissive, alpha, alpha_cutoff, alpha_blend,
               vertex_colors, uv_transform
               (+ the keys effects declare)
    [sampler]  filter, min_filter, mipmap, wrap, wrap_t, anisotropy, maps (a texture's own: [sampler.maps.orm])
    [animation] name (a glTF animation's name or index; "" the rest pose), time (seconds)
    [model]    up: the mesh file's up axis ("+Y", "+Z", ...), turned to +Y before anything frames it
    [output]   tonemap ("none", "pbr-neutral", "aces"), exposure: how the PNG shows radiance above 1
    [textures] (only keys effects declare)

Each effect declares its keys in shared tables ([textures], [material]) and may own a table named after it
(e.g. [displacement]), with defaults and checks: `python -m vkd20 info --keys` lists them all.
"""

from __future__ import annotations

import math
import tomllib
from collections.abc import Callable
from dataclasses import asdict, field, fields, is_dataclass, make_dataclass
from pathlib import Path
from typing import Any

from vkd20.checks import (
    MAX_DEPTH_RATIO,
    MIN_FOV,
    Vec3,
    bool_check,
    choice_check,
    length_check,
    optional_string_check,
    point_check,
    range_check,
    string_check,
    vec3_check,
)
from vkd20.colour import TONEMAPS
from vkd20.effects import registry
from vkd20.errors import UserError, show
from vkd20.model.normals import DEFAULT_CREASE, NORMAL_MODES
from vkd20.model.up import UP_AXES
from vkd20.resources import DATA_DIR, PRESET_DIR, record_search
from vkd20.scene.sections import (  # noqa: F401 - the tables re-exported: `from vkd20.scene.schema import Camera`
    Animation,
    Camera,
    Light,
    ModelOptions,
    Output,
    SamplerOptions,
    file_camera_check,
    sampler_maps_check,
    span_check,
    uv_transform_check,
)

VIEWS = ("shaded", "albedo", "normal", "uv", "depth", "tangent", "steps")
DEPTH_MODES = ("reversed", "standard")
PROJECTIONS = ("perspective", "orthographic")
DEFAULT_BACKGROUND: Vec3 = (0.10, 0.10, 0.12)


# double_sided: glTF's doubleSided, filled from a model's material: back faces drawn, lit with the normal reversed
# emissive: linear radiance added after lighting (glTF emissiveFactor x KHR_materials_emissive_strength);
# alpha: the base colour's alpha, alpha_cutoff: glTF's MASK (fragments below it are not drawn; 0: opaque)
_MATERIAL = (("base_color", (1.0, 1.0, 1.0)), ("specular", 0.35), ("shininess", 48.0), ("double_sided", False),
             ("emissive", (0.0, 0.0, 0.0)), ("alpha", 1.0), ("alpha_cutoff", 0.0), ("vertex_colors", False),
             # the albedo's uv transform, rows of a 2x3 affine map in our v-up uvs (KHR_texture_transform)
             ("uv_transform", (1.0, 0.0, 0.0, 0.0, 1.0, 0.0)),
             # glTF's alphaMode BLEND: drawn after the opaque parts, far to near, over what is behind it
             ("alpha_blend", False))


# ---- what the effects declare (vkd20/effects/): their keys in shared tables, their own tables -------
REGISTRY = registry()
EFFECTS = tuple(REGISTRY)                                  # pipeline order of the techniques
BACKGROUNDS = {e.background: e.name for e in REGISTRY.values() if e.background}   # named backgrounds
_EFFECT_KEYS = [(table, key, default, chk) for e in REGISTRY.values()
                for (table, _, key), (default, chk) in ((k.partition("."), v) for k, v in e.keys.items())]


def _table(name: str, core: tuple[tuple[str, Any], ...], table: str) -> type:
    """A frozen dataclass of the core keys plus every key an effect declares in `table`."""
    items = [*core, *((k, d) for t, k, d, _ in _EFFECT_KEYS if t == table)]
    return make_dataclass(name, [(k, Any, field(default=d)) for k, d in items], frozen=True,
                          namespace={"__module__": __name__})


Material = _table("Material", _MATERIAL, "material")
Textures = _table("Textures", (), "textures")
EFFECT_SECTIONS = {e.name: e.section for e in REGISTRY.values() if e.section}    # name -> (class, checks)


def _default_effects() -> tuple[str, ...]:
    return tuple(e.name for e in REGISTRY.values() if e.default_on)


class _SceneMethods:
    def __post_init__(self) -> None:
        if self.background is None:
            named = next((b for b, e in BACKGROUNDS.items() if e in self.effects), None)
            object.__setattr__(self, "background", named or DEFAULT_BACKGROUND)

    def has(self, effect: str) -> bool:
        return effect in self.effects

    def resolve(self, path: str, exists: Callable[[Path], bool] = Path.exists) -> Path:
        """Relative paths: next to the scene file, else the working directory, else the packaged data.

        `exists` says what counts as found (a cube-map prefix is found when its faces are).
        """
        p = Path(path).expanduser()
        if p.is_absolute():
            return p
        bases = (Path(self.base_dir), Path.cwd(), DATA_DIR)
        for base in bases:
            if exists(base / p):
                return base / p
        record_search(Path(self.base_dir) / p, [b / p for b in dict.fromkeys(bases)])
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
        d.pop("given")
        d["sampler"]["maps"] = {name: dict(own) for name, own in self.sampler.maps}
        return _listify(d)


# The full preset is the default: the effects marked default_on (texture, envmap, pixelrelief; the normal map
# is left out because the relief's own per-pixel normals carry the same engraving: with it on top the error
# against the true surface is several times higher, docs/tessellation.md).
Scene = make_dataclass("Scene", [
    ("effects", tuple[str, ...], field(default=_default_effects())),
    ("size", tuple[int, int], field(default=(800, 800))),
    ("samples", int, field(default=4)),
    ("view", str, field(default="shaded")),
    ("background", Any, field(default=None)),     # None: an effect's named background, else DEFAULT_BACKGROUND
    ("mesh", str, field(default="d20")),
    ("normals", str, field(default="auto")),
    ("crease_angle", float, field(default=DEFAULT_CREASE)),
    ("camera", Camera, field(default_factory=Camera)),
    ("light", Light, field(default_factory=Light)),
    ("material", Material, field(default_factory=Material)),
    ("sampler", SamplerOptions, field(default_factory=SamplerOptions)),
    ("textures", Textures, field(default_factory=Textures)),
    ("animation", Animation, field(default_factory=Animation)),
    ("model", ModelOptions, field(default_factory=ModelOptions)),
    ("output", Output, field(default_factory=Output)),
    *((name, cls, field(default_factory=cls)) for name, (cls, _) in EFFECT_SECTIONS.items()),
    ("base_dir", str, field(default=str(DATA_DIR), compare=False)),   # relative texture/mesh paths
    # the dotted keys the user gave (a scene file of theirs, flags, --set, with_overrides), not a preset's: a
    # model file's own sampler fills every [sampler] key but these (vkd20/model/materials.py)
    ("given", frozenset, field(default=frozenset(), compare=False)),
], bases=(_SceneMethods,), frozen=True, namespace={"__module__": __name__})
Scene.__doc__ = "A validated scene: see the module docstring for its tables and vkd20/effects/ for the rest."


def _listify(obj):
    if isinstance(obj, dict):
        return {k: _listify(v) for k, v in obj.items()}
    if isinstance(obj, tuple | list):
        return [_listify(v) for v in obj]
    return obj


# ---- validation ----------------------------------------------------------------------------------
_CHECKS = {
    "camera": {"eye": point_check, "target": point_check, "up": vec3_check,
               "fov_y": lambda k, v: range_check(k, v, MIN_FOV, 179),
               "near": lambda k, v: length_check(k, v, positive=True),
               "far": lambda k, v: length_check(k, v, positive=True, infinite=True),
               "depth": lambda k, v: choice_check(k, v, DEPTH_MODES), "fit": bool_check,
               "gltf": lambda k, v: file_camera_check(k, v),
               "projection": lambda k, v: choice_check(k, v, PROJECTIONS),
               "ymag": lambda k, v: length_check(k, v, positive=True)},
    "light": {"position": point_check, "color": lambda k, v: vec3_check(k, v, 0), "file_lights": bool_check,
              "intensity": lambda k, v: range_check(k, v, 0), "ambient": lambda k, v: vec3_check(k, v, 0)},
    "material": {"base_color": lambda k, v: vec3_check(k, v, 0, 1), "specular": lambda k, v: range_check(k, v, 0),
                 "shininess": lambda k, v: range_check(k, v, 0), "double_sided": bool_check,
                 "emissive": lambda k, v: vec3_check(k, v, 0), "alpha": lambda k, v: range_check(k, v, 0, 1),
                 "alpha_cutoff": lambda k, v: range_check(k, v, 0, 1), "vertex_colors": bool_check,
                 "uv_transform": uv_transform_check, "alpha_blend": bool_check},
    "sampler": {"filter": lambda k, v: choice_check(k, v, ("nearest", "linear")),
                "mipmap": lambda k, v: choice_check(k, v, ("none", "nearest", "linear")),
                "wrap": lambda k, v: choice_check(k, v, ("repeat", "mirror", "clamp", "border")),
                "anisotropy": lambda k, v: range_check(k, v, 1, 16),
                "min_filter": lambda k, v: choice_check(k, v, ("", "nearest", "linear")),
                "wrap_t": lambda k, v: choice_check(k, v, ("", "repeat", "mirror", "clamp", "border")),
                "maps": sampler_maps_check},
    "textures": {},
    "animation": {"name": lambda k, v: str(v) if isinstance(v, int) and not isinstance(v, bool) and v >= 0
                  else optional_string_check(k, v),
                  "time": lambda k, v: range_check(k, v, 0, 1e6), "span": lambda k, v: span_check(k, v)},
    "model": {"up": lambda k, v: choice_check(k, v, UP_AXES)},
    "output": {"tonemap": lambda k, v: choice_check(k, v, TONEMAPS),
               "exposure": lambda k, v: range_check(k, v, 1e-6, 1e6)},
}
for _t, _k, _, _chk in _EFFECT_KEYS:
    _CHECKS[_t][_k] = _chk
_CHECKS.update({name: checks for name, (_, checks) in EFFECT_SECTIONS.items()})
_SECTIONS = {"camera": Camera, "light": Light, "material": Material, "sampler": SamplerOptions,
             "animation": Animation, "model": ModelOptions, "output": Output,
             "textures": Textures, **{name: cls for name, (cls, _) in EFFECT_SECTIONS.items()}}


AUTO_EFFECTS = "auto"     # the effects a model's own materials call for (vkd20/scene/framing.py)


def parse_effects(key: str, v: Any) -> tuple[str, ...]:
    if isinstance(v, str):
        v = [] if v.strip() in ("", "none") else [s.strip() for s in v.split(",")]
    if not isinstance(v, list | tuple):
        raise UserError(f"{key}: expected a list of effects, got {show(v)}")
    if AUTO_EFFECTS in v:
        if len(v) > 1:
            raise UserError(f"{key}: {AUTO_EFFECTS!r} (the effects the model's materials call for) stands alone, "
                            f"got {show(list(v))}")
        return (AUTO_EFFECTS,)
    for e in v:
        if e not in EFFECTS:
            raise UserError(f"{key}: unknown effect {show(e)} (known: {', '.join(EFFECTS)}, or none, or auto)")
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
    w, h = (range_check(f"{key}[{i}]", x, 1, 16384, integer=True) for i, x in enumerate(v))
    return w, h


def parse_background(key: str, v: Any) -> Vec3 | str:
    if isinstance(v, str) and v in BACKGROUNDS:
        return v
    if isinstance(v, str):
        try:
            v = [float(x) for x in v.split(",")]
        except ValueError:
            named = "".join(f" or {b!r}" for b in BACKGROUNDS)
            raise UserError(f"{key}: expected R,G,B in 0..1{named}, got {show(v)}") from None
    return vec3_check(key, v, 0, 1)


def _samples(key: str, v: Any) -> int:
    if isinstance(v, bool):          # True == 1 in Python; a TOML `samples = true` is a mistake, not 1x
        raise UserError(f"{key}: must be 1 or 4, got {show(v)}")
    return int(choice_check(key, v, (1, 4)))


_TOP = {
    "effects": parse_effects, "size": parse_size,
    "samples": _samples,
    "view": lambda k, v: choice_check(k, v, VIEWS), "background": parse_background, "mesh": string_check,
    "normals": lambda k, v: choice_check(k, v, NORMAL_MODES),
    "crease_angle": lambda k, v: range_check(k, v, 0, 180),
}


def scene_from_dict(data: dict[str, Any], origin: str = "scene", base_dir: Path | None = None,
                    given: frozenset | None = None) -> Scene:
    """Validate a (TOML-shaped) dict into a Scene; keys absent take the defaults. given: the keys the user
    named (None: every key of data, a scene of the user's own)."""
    if not isinstance(data, dict):
        raise UserError(f"{origin}: expected a table of keys")
    if given is None:
        given = dotted_keys(data)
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
                    raise UserError(f"{origin}: unknown key {key}.{name}{_suggest(name, known)} "
                                    f"(known: {', '.join(sorted(known))})")
                sect[k] = _CHECKS[key][k](f"{origin}: {key}.{k}", v)
            kwargs[key] = cls(**sect)
        else:
            known = sorted([*_TOP, *_SECTIONS])
            raise UserError(f"{origin}: unknown key {show(key)}{_suggest(key, known)} (known: {', '.join(known)})")
    scene = Scene(**kwargs, base_dir=str(base_dir or DATA_DIR), given=frozenset(given))
    check(scene, origin)
    object.__setattr__(scene, "_checked", True)     # not a field: equality and replace() ignore it
    return scene


def check(scene: Scene, origin: str = "scene") -> None:
    """Cross-key rules that a single key cannot express."""
    c = scene.camera
    if c.far <= c.near:
        raise UserError(f"{origin}: camera.far ({c.far:g}) must be greater than camera.near ({c.near:g})")
    if c.depth == "standard" and c.far / c.near > MAX_DEPTH_RATIO:
        raise UserError(f"{origin}: camera.far / camera.near = {c.far / c.near:.3g} exceeds {MAX_DEPTH_RATIO:g}, "
                        "which standard depth cannot resolve (raise camera.near, or camera.depth = \"reversed\")")
    if c.projection == "orthographic":
        if math.isinf(c.far):
            raise UserError(f"{origin}: an orthographic camera needs a finite camera.far (its depth is linear)")
        if relief := [e.name for e in REGISTRY.values() if e.perspective_only and scene.has(e.name)]:
            raise UserError(f"{origin}: camera.projection = \"orthographic\": {', '.join(relief)} march(es) "
                            "perspective rays from the eye: leave it out (--effects) or use a perspective camera")
    if math.dist(c.eye, c.target) == 0:
        raise UserError(f"{origin}: camera.eye and camera.target coincide")
    if math.hypot(*c.up) == 0:        # parallel to the view is fine: vkd20.scene.camera.effective_up falls back
        raise UserError(f"{origin}: camera.up is zero")
    if scene.sampler.anisotropy > 1 and scene.sampler.mipmap == "none":
        # Anisotropic filtering is defined over a mip chain; lavapipe (Mesa 22.3) takes minutes per frame
        # on it without one (measured: 95 s for the full scene at 800x800).
        raise UserError(f"{origin}: sampler.anisotropy > 1 needs mipmaps (sampler.mipmap = nearest or linear)")
    if isinstance(scene.background, str) and not scene.has(BACKGROUNDS[scene.background]) \
            and scene.effects != (AUTO_EFFECTS,):            # (a model's: its backdrop added with the effects)
        raise UserError(f"{origin}: background = {scene.background!r} needs the {BACKGROUNDS[scene.background]} effect")
    for effect in REGISTRY.values():
        if effect.check is not None:
            effect.check(scene, origin)


def validated(scene: Scene) -> Scene:
    """The same scene, checked like a scene file (a Scene built in Python skips those checks)."""
    if not isinstance(scene, Scene):
        raise UserError(f"expected a vkd20 Scene, got {type(scene).__name__}")
    if getattr(scene, "_checked", False):          # made by scene_from_dict: checked already
        return scene
    # a Scene built in Python names what it sets to other than the defaults (its `given` is empty)
    data, defaults = scene.as_dict(), Scene().as_dict()
    differ = {f"{k}.{s}" if isinstance(v, dict) else k for k, v in data.items()
              for s in (v if isinstance(v, dict) else [None])
              if (v.get(s) != defaults[k].get(s) if isinstance(v, dict) else v != defaults[k])}
    return scene_from_dict(data, origin="scene", base_dir=Path(scene.base_dir), given=scene.given | differ)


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
    preset = path.parent.resolve() == PRESET_DIR.resolve()
    base = DATA_DIR if preset else path.parent
    return scene_from_dict(data, origin=str(path), base_dir=base, given=frozenset() if preset else None)


def dotted_keys(data: dict) -> frozenset[str]:
    """A TOML-shaped dict's keys as `key` and `section.key`."""
    if not isinstance(data, dict):
        return frozenset()
    return frozenset(f"{k}.{sub}" if isinstance(v, dict) else str(k)
                     for k, v in data.items() for sub in (v if isinstance(v, dict) else [None]))


def _suggest(word, options) -> str:
    """' (did you mean X?)' for the closest of options to a mistyped name, else ''."""
    import difflib

    close = difflib.get_close_matches(str(word), [str(o) for o in options], n=1, cutoff=0.6)
    return f" (did you mean {close[0]!r}?)" if close else ""


# with_overrides origins that resolve a scene rather than take a user's word (vkd20/scene/framing.py)
RESOLVED_ORIGINS = frozenset({"the model's scene"})


def with_overrides(scene: Scene, *, origin: str = "options", **changes: Any) -> Scene:
    """Replace keys, validated exactly like keys of a scene file.

    A key is top-level (`size`), a section (`camera`, given a dict of some of its keys or a dataclass), or
    one section key, dotted (`"camera.eye"`, for `**{...}`) or with an underscore (`camera_eye`).
    Dropping an effect that provides the background (envmap's "environment") also drops that background
    unless one is given.
    """
    data = scene.as_dict()
    named: set[str] = set()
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
                raise UserError(f"{origin}: unknown section {sect!r} in {show(key)}{_suggest(sect, _SECTIONS)}")
            data[sect][k] = value
            named.add(f"{sect}.{k}")
        elif key in _SECTIONS:
            table = _listify(asdict(value)) if is_dataclass(value) else value
            if not isinstance(table, dict):
                raise UserError(f"{origin}: {key}: expected a table (dict) of keys or a {_SECTIONS[key].__name__}")
            data[key].update(table)
            named.update(f"{key}.{k}" for k in table)
        else:
            data[key] = value
            named.add(key)
    background = data["background"] if isinstance(data["background"], str) else None
    if "effects" in changes and "background" not in changes and background in BACKGROUNDS:
        if BACKGROUNDS[background] not in parse_effects(f"{origin}: effects", data["effects"]):
            data["background"] = list(DEFAULT_BACKGROUND)
    given = scene.given if origin in RESOLVED_ORIGINS else scene.given | named
    return scene_from_dict(data, origin=origin, base_dir=Path(scene.base_dir), given=given)

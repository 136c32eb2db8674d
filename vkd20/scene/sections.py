"""The scene's fixed tables as frozen dataclasses, with the checks of their keys that are theirs alone:
[camera], [light], [animation], [model], [output], [sampler] (vkd20/scene/schema.py builds [material],
[textures] and the effects' own tables from what the effects declare, and loads and validates scenes)."""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any

from vkd20.checks import Vec3, range_check
from vkd20.errors import UserError, show


def uv_transform_check(key: str, v: Any) -> tuple[float, ...]:
    """material.uv_transform: six numbers, the rows (a, b, c), (d, e, f) of u' = a u + b v + c, v' = d u + e v + f."""
    if not isinstance(v, list | tuple) or len(v) != 6:
        raise UserError(f"{key}: expected 6 numbers (the rows of a 2x3 uv transform), got {show(v)}")
    return tuple(range_check(f"{key}[{i}]", x) for i, x in enumerate(v))


def span_check(key: str, value) -> tuple:
    """animation.span: [] or [t0, t1] seconds, 0 <= t0 <= t1 <= 1e6."""
    if isinstance(value, list | tuple) and len(value) == 0:
        return ()
    ok = (isinstance(value, list | tuple) and len(value) == 2
          and all(isinstance(t, int | float) and not isinstance(t, bool) and math.isfinite(t) for t in value)
          and 0 <= value[0] <= value[1] <= 1e6)
    if not ok:
        raise UserError(f"{key}: expected [] or [t0, t1] seconds with 0 <= t0 <= t1 <= 1e6, got {show(value)}")
    return (float(value[0]), float(value[1]))


MAP_SAMPLER_EFFECTS = ("normalmap", "orm", "emission")     # the textures sampler.maps may name
MAP_SAMPLER_KEYS = {"filter": ("nearest", "linear"), "min_filter": ("", "nearest", "linear"),
                    "mipmap": ("none", "nearest", "linear"), "wrap": ("repeat", "mirror", "clamp", "border"),
                    "wrap_t": ("", "repeat", "mirror", "clamp", "border")}


def sampler_maps_check(key: str, v: Any) -> tuple:
    """sampler.maps: {effect: {sampler key: value}} (or the pairs it is stored as), as sorted pairs."""
    items = v.items() if isinstance(v, dict) else v
    try:
        pairs = [(name, dict(own.items() if isinstance(own, dict) else own)) for name, own in items]
    except (TypeError, ValueError, AttributeError):
        raise UserError(f"{key}: expected a table of textures' samplers, e.g. {{normalmap = {{filter = "
                        f"\"nearest\"}}}}, got {show(v)}") from None
    out = []
    for name, own in pairs:
        if name not in MAP_SAMPLER_EFFECTS:
            raise UserError(f"{key}: {show(name)} is not a texture with its own sampler (one of "
                            f"{', '.join(MAP_SAMPLER_EFFECTS)})")
        for k, value in own.items():
            if k not in MAP_SAMPLER_KEYS:
                raise UserError(f"{key}.{name}: unknown key {show(k)} (one of {', '.join(MAP_SAMPLER_KEYS)})")
            if value not in MAP_SAMPLER_KEYS[k]:
                raise UserError(f"{key}.{name}.{k}: expected one of {', '.join(map(repr, MAP_SAMPLER_KEYS[k]))}, "
                                f"got {show(value)}")
        if own:
            out.append((name, tuple(sorted(own.items()))))
    return tuple(sorted(out))


def file_camera_check(key: str, v: Any):
    """camera.gltf: "" (none), an index (an integer from 0) or a camera's name."""
    if isinstance(v, bool) or not (isinstance(v, str) or (isinstance(v, int) and v >= 0)):
        raise UserError(f"{key}: expected a camera's index (0, 1, ...) or name, got {show(v)}")
    return v


@dataclass(frozen=True)
class Camera:
    eye: Vec3 = (1.6, 1.25, 3.45)
    target: Vec3 = (0.0, 0.0, 0.0)
    up: Vec3 = (0.0, 1.0, 0.0)
    fov_y: float = 35.0     # degrees
    near: float = 0.1
    far: float = 20.0       # or inf (TOML `inf`): an infinite far plane, with reversed depth
    # "reversed": 1 at the near plane, 0 at the far one, in a float depth buffer (nearly uniform relative
    # precision); "standard": 0 at near, 1 at far, as GL and most tutorials do (vkd20/scene/camera.py).
    depth: str = "reversed"
    # true: eye, target, near and far (and the light's position) are measured from the centre of the
    # mesh's bounding sphere in units of its radius, so a model of any size and place is framed alike
    # (the `model` preset; vkd20/scene/framing.py)
    fit: bool = False
    # a glTF model's own camera, by index (0, 1, ...) or name: its eye, direction, up, field of view and
    # planes replace these (and fit); "" for none (vkd20/scene/framing.py)
    gltf: Any = ""
    # "orthographic": parallel rays, the view `ymag` high above and below its centre (world units; in mesh
    # radii with fit), as a glTF orthographic camera's ymag; the width follows the image's aspect. Its depth
    # is linear in the distance, so far must be finite (vkd20/scene/camera.py).
    projection: str = "perspective"
    ymag: float = 1.0


@dataclass(frozen=True)
class Light:
    position: Vec3 = (3.0, 4.0, 4.0)
    color: Vec3 = (1.0, 1.0, 1.0)
    intensity: float = 1.0
    ambient: Vec3 = (0.08, 0.08, 0.09)
    file_lights: bool = True        # a glTF's KHR_lights_punctual lights are drawn (with pbr), beside this one


@dataclass(frozen=True)
class Animation:
    """[animation]: a glTF's node animation, by name or index ("" the rest pose), sampled at `time` seconds
    (vkd20/model/animation.py); `render --animate NAME --turntable N` plays it over the frames at --fps."""

    name: str = ""
    time: float = 0.0
    # the times an animation run draws ([t0, t1]; set by --animate): the model is framed once over its poses
    # across them, so every frame has one camera; () a still, framed on its own pose
    span: tuple = ()


@dataclass(frozen=True)
class ModelOptions:
    """[model]: how the mesh file is read. up: the file's up axis (most CAD and many OBJ exports are "+Z"),
    rotated to the scene's +Y before framing (vkd20/model/up.py)."""

    up: str = "+Y"


@dataclass(frozen=True)
class Output:
    """[output]: how an 8-bit image shows the frame's linear radiance (vkd20/output/tonemap.py): scaled by
    `exposure`, then "none" (clipped at 1, the default), "pbr-neutral" (Khronos PBR Neutral) or "aces"
    (Hill's fit, as the glTF Sample Viewer). A .npy frame stays the radiance; the sidecar says what was done."""

    tonemap: str = "none"
    exposure: float = 1.0


@dataclass(frozen=True)
class SamplerOptions:
    filter: str = "linear"
    # The full scene's choice (docs/accuracy.md): at its camera the textures are minified about 2x, where
    # trilinear filtering blurs the digits more than one bilinear tap aliases them. The lab presets that
    # minify more ask for mipmap = "linear".
    mipmap: str = "none"
    wrap: str = "clamp"
    anisotropy: float = 1.0
    # glTF's samplers set minification and magnification, and the two axes' wraps, apart (Vulkan's
    # VkSamplerCreateInfo has minFilter/magFilter and addressModeU/V too): "" is `filter` and `wrap`.
    min_filter: str = ""
    wrap_t: str = ""
    # Per texture (glTF gives each its own sampler): ((effect, ((key, value), ...)), ...) for the textures
    # whose sampler differs from these, by effect name (normalmap, orm, emission); TOML
    # `[sampler.maps.normalmap] filter = "nearest"`. The albedo's is the table itself.
    maps: tuple = ()

    def for_map(self, effect: str) -> SamplerOptions:
        """The sampler of `effect`'s texture: these settings with its own entry in `maps` over them."""
        own = dict(self.maps).get(effect)
        return dataclasses.replace(self, maps=(), **dict(own)) if own else self

"""The std140 `Frame` uniform block of shaders/glsl/frame.glsl, packed from a scene and its matrices.

FIELDS is the block's one declaration on the Python side: names, types and order. The offsets follow
from std140 (every member here is a mat4 or a 16-byte vector), and a test compares them with glslang's
reflection of the compiled shaders, member by member, so the GLSL block and this packing cannot drift.
The values are the scene's core (camera, light, material, view); what belongs to one technique is
declared by its effect (`Effect.uniforms`, e.g. displacement's "tess" or envmap's "material.z").
"""

from __future__ import annotations

import numpy as np

from vkd20.colour import srgb_decode
from vkd20.effects import registry
from vkd20.scene.schema import VIEWS, Scene

FIELDS = (("model", "mat4"), ("view", "mat4"), ("proj", "mat4"), ("normal_matrix", "mat4"),
          ("ndc_to_ray", "mat4"), ("eye", "vec4"), ("light_pos", "vec4"), ("light_color", "vec4"),
          ("ambient", "vec4"), ("base_color", "vec4"), ("material", "vec4"), ("depth_range", "vec4"),
          ("tess", "vec4"), ("disp_kernel", "vec4"), ("viewport", "vec4"), ("modes", "ivec4"),
          ("emission", "vec4"), ("coverage", "vec4"), ("albedo_u", "vec4"), ("albedo_v", "vec4"),
          ("pbr", "vec4"), ("ibl", "vec4"), *((f"sh{k}", "vec4") for k in range(9)),
          ("punctual", "ivec4"), *((f"light{k}", "mat4") for k in range(4)), ("eye_clip", "vec4"))
_SIZES = {"mat4": 64, "vec4": 16, "ivec4": 16}
OFFSETS = dict(zip((n for n, _ in FIELDS), np.cumsum([0] + [_SIZES[t] for _, t in FIELDS[:-1]]).tolist(),
                   strict=True))
SIZE = sum(_SIZES[t] for _, t in FIELDS)
_ZEROS = {name: (0.0, 0.0, 0.0, 0.0) for name, kind in FIELDS if kind != "mat4"}


def pack(scene: Scene, mats: dict[str, np.ndarray], tess_levels: tuple[float, float],
         max_level: float = 64.0, raw_depth: bool = False, clip_z_signed: bool = False, lights: tuple = (),
         files: dict | None = None) -> bytes:
    """scene and mats in GPU units (vkd20/scene/world.py: the eye at the origin); raw_depth: the depth view
    writes the eye-space depth itself (Renderer.render(depth=True)) instead of its grey ramp;
    clip_z_signed: clip z runs over [-1, 1] (the GL twin's standard depth), for a shader that writes
    gl_FragDepth itself (depth_range.w); lights: a model's punctual lights in GPU units (GpuWorld.lights);
    files: the effects' file stamps as the frame found them (Frame.files), for uniforms derived from files."""
    model, view, proj = mats["model"], mats["view"], mats["projection"]
    cam = scene.camera
    normal = np.eye(4)
    normal[:3, :3] = np.linalg.inv(model[:3, :3]).T
    m, light = scene.material, scene.light
    values: dict = {
        **_ZEROS,                       # what no core key fills: zero until an effect does
        "model": model, "view": view, "proj": proj, "normal_matrix": normal,
        "ndc_to_ray": _ndc_to_ray(view, proj),
        "eye_clip": proj @ view @ np.array([*cam.eye, 1.0]),
        # a point (w = 1), or for an orthographic camera the direction towards it (w = 0): the shaders' view
        # vector is normalize(eye.xyz - P eye.w)
        "eye": (*cam.eye, 1.0) if cam.projection != "orthographic" else (*view[2, :3], 0.0),
        "light_pos": (*light.position, 1.0),
        "light_color": (*(np.asarray(light.color) * light.intensity), 0.0),
        "ambient": (*light.ambient, 0.0),
        # Colours given in the scene are sRGB, like the images: lighting happens in linear space.
        "base_color": (*srgb_decode(m.base_color), 1.0),
        "material": (m.specular, m.shininess, 0.0, 0.0),
        "depth_range": (cam.near, 0.0 if np.isinf(cam.far) else cam.far, float(np.isinf(cam.far)),
                        float(clip_z_signed)),
        "tess": (0.0, 0.0, 0.0, 0.0),
        "disp_kernel": (0.0, 0.0, 0.0, 0.0),
        "viewport": (float(scene.size[0]), float(scene.size[1]), 0.0, max_level),
        "modes": (VIEWS.index(scene.view), 0, int(raw_depth), 0),
        **_gltf_material(m),
        **punctual_lights(lights),
    }
    frame = {"tess_levels": tess_levels, "max_level": max_level, "files": files or {}}
    # Every effect's members, on or off: one block for all variants; the effects that are on come last, so
    # where two fill the same member (displacement's and the relief mesh's depth) the one drawing wins.
    for effect in sorted(registry().values(), key=lambda e: scene.has(e.name)):
        for key, value in effect.uniforms.items():
            name, _, comp = key.partition(".")
            if comp:
                v = list(values[name])
                v["xyzw".index(comp)] = value(scene, frame)
                values[name] = tuple(v)
            else:
                values[name] = value(scene, frame)
    raw = bytearray(SIZE)
    for name, kind in FIELDS:
        v = np.asarray(values[name], dtype=np.float64)
        if kind == "mat4":
            data = v.T.astype(np.float32).tobytes()          # std140 mat4: column-major
        elif kind == "ivec4":
            data = v.astype(np.int32).tobytes()
        else:
            data = v.astype(np.float32).tobytes()
        raw[OFFSETS[name]:OFFSETS[name] + len(data)] = data
    return bytes(raw)


def _ndc_to_ray(view: np.ndarray, proj: np.ndarray) -> np.ndarray:
    """The view ray through an NDC point (x, y): the eye is the origin, so only the rotation and the
    projection's x/y scales matter, whatever the depth mapping (an infinite far plane has no inverse depth
    to unproject to); an orthographic view sees one direction of an environment at infinity."""
    ray = np.zeros((4, 4))
    if proj[3, 3] == 0:                  # (orthographic: every pixel's ray is the view direction)
        ray[:3, :3] = view[:3, :3].T @ np.diag([1 / proj[0, 0], 1 / proj[1, 1], 0.0])
    ray[:3, 3] = view[:3, :3].T @ [0.0, 0.0, -1.0]
    return ray


LIGHT_TYPES = {"directional": 1, "point": 2, "spot": 3}


def punctual_lights(lights: tuple) -> dict:
    """KHR_lights_punctual's lights as mat4 columns (pbr.glsl reads them): the position and type, the linear
    colour x intensity, the direction the light shines and its range (0: none), and the spot cone's scale
    and offset, 1 / max(1e-3, cos inner - cos outer) and -cos outer x scale (glTF's recommended falloff)."""
    out: dict = {"punctual": (len(lights), 0, 0, 0)}
    for k in range(4):
        m = np.zeros((4, 4))
        if k < len(lights):
            light = lights[k]
            scale = 1.0 / max(1e-3, np.cos(light["inner"]) - np.cos(light["outer"]))
            m[:, 0] = (*light["position"], LIGHT_TYPES[light["type"]])
            m[:, 1] = (*(np.asarray(light["color"]) * light["intensity"]), 0.0)
            m[:, 2] = (*light["direction"], light["range"] or 0.0)
            m[:, 3] = (scale, -np.cos(light["outer"]) * scale, 0.0, 0.0)
        out[f"light{k}"] = m
    return out


def _gltf_material(m) -> dict:
    """glTF's emission (linear, added after lighting), base alpha (the MASK cutoff is a specialization
    constant, vkd20/frame/plan.py) and the base colour texture's uv transform."""
    return {"emission": (*m.emissive, 0.0), "coverage": (m.alpha, 0.0, 0.0, 0.0),
            "albedo_u": (*m.uv_transform[:3], 0.0), "albedo_v": (*m.uv_transform[3:], 0.0)}


PUSH_MVP_BYTES = 128        # d20.vert's Push block under PUSH_MVP: mat4 model, mat4 view_proj


def pack_push_mvp(mats: dict[str, np.ndarray]) -> bytes:
    """The push constants of d20.vert's PUSH_MVP variant (the same matrices as the block's, in GPU units):
    the model, and projection times view multiplied once here in float64 instead of per vertex."""
    model, clip = mats["model"], mats["projection"] @ mats["view"]
    return model.T.astype(np.float32).tobytes() + clip.T.astype(np.float32).tobytes()

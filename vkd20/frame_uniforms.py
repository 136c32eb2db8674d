"""The std140 `Frame` uniform block of shaders/glsl/frame.glsl, packed from a scene and its matrices."""

from __future__ import annotations

import numpy as np

from vkd20.colour import srgb_decode
from vkd20.scene import SAMPLINGS, VIEWS, Scene

MAT4S = 5
VEC4S = 10
SIZE = MAT4S * 64 + VEC4S * 16 + 16     # mat4 x5, vec4 x9, ivec4


def pack(scene: Scene, mats: dict[str, np.ndarray], tess_levels: tuple[float, float], max_level: float = 64.0) -> bytes:
    model, view, proj = mats["model"], mats["view"], mats["projection"]
    normal = np.eye(4)
    normal[:3, :3] = np.linalg.inv(model[:3, :3]).T
    inv_vp = np.linalg.inv(proj @ view)
    m, light, d = scene.material, scene.light, scene.displacement
    floats = [x.T.reshape(-1) for x in (model, view, proj, normal, inv_vp)]   # std140 mat4: column-major
    vec4s = [
        (*scene.camera.eye, 1.0),
        (*light.position, 1.0),
        (*(np.asarray(light.color) * light.intensity), 0.0),
        (*light.ambient, 0.0),
        # Colours given in the scene are sRGB, like the images: lighting happens in linear space.
        (*srgb_decode(m.base_color), 1.0),
        (m.specular, m.shininess, m.reflectivity, 1.0 if m.specular_mode == "lab" else 0.0),
        (scene.camera.near, scene.camera.far, 0.0, 0.0),
        (tess_levels[0], tess_levels[1], d.scale, d.normal_step),
        (float(d.kernel_radius), d.sigma, float(SAMPLINGS.index(d.sampling)), 0.0),
        (float(scene.size[0]), float(scene.size[1]), d.pixels_per_segment, max_level),
    ]
    data = np.concatenate([*floats, np.asarray(vec4s, dtype=np.float64).reshape(-1)]).astype(np.float32)
    modes = np.array([VIEWS.index(scene.view), 1 if m.bumps == "in" else 0, 0, 0], dtype=np.int32)
    raw = data.tobytes() + modes.tobytes()
    assert len(raw) == SIZE
    return raw

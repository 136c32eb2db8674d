"""Lab 3.2, environment mapping: a mirror-like reflection from a cube image, r*env + (1-r)*brdf.

GL -> Vulkan: one GL_TEXTURE_CUBE_MAP filled face by face through GL_TEXTURE_CUBE_MAP_POSITIVE_X + i
becomes one VkImage with 6 array layers and VK_IMAGE_CREATE_CUBE_COMPATIBLE_BIT (layer i = face i, same
order), seen through a VK_IMAGE_VIEW_TYPE_CUBE view; samplerCube reads it through binding 2. Cube
sampling is always seamless in Vulkan (GL needs GL_TEXTURE_CUBE_MAP_SEAMLESS).
Scene keys: textures.environment, material.reflectivity (0: the cube backs the scene only, no reflection is
compiled), background. Shader: ENVMAP in d20.frag.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from vkd20.assets.images import cube_exists, cube_face_paths, is_hdr, read_cube_faces
from vkd20.checks import in_range, six_paths_check, string_check
from vkd20.effects import Effect, Mode, TextureSource
from vkd20.gpu.spec import BindingSpec

if TYPE_CHECKING:
    from vkd20.scene.schema import Scene


def paths(scene: Scene):
    env = scene.textures.environment
    if isinstance(env, tuple):          # six files, in layer order +X, -X, +Y, -Y, +Z, -Z
        return tuple(scene.resolve(p) for p in env)
    return tuple(cube_face_paths(scene.resolve(env, exists=cube_exists)))


def load(scene: Scene) -> TextureSource:
    """Six 8-bit faces as R8G8B8A8_SRGB, or an HDR panorama's cube as R32G32B32A32_SFLOAT with its chain
    (radiance above 1 kept: the sun in a reflection stays brighter than white until the tone mapping)."""
    from vkd20.gpu.vk import vk

    files = paths(scene)
    if len(files) == 1 and is_hdr(files[0]):
        from vkd20.textures.environment import hdr_cube
        from vkd20.textures.ibl import box_pyramid

        cube = hdr_cube(files[0])
        faces = np.concatenate([cube, np.ones(cube.shape[:3] + (1,), np.float32)], axis=3)
        chain = box_pyramid(faces, np.float32)[1:]
        return TextureSource("environment", files, tuple(faces), vk.VK_FORMAT_R32G32B32A32_SFLOAT, cube=True,
                             mipmaps=True, chain=tuple(tuple(lv[f] for lv in chain) for f in range(6)))
    faces = read_cube_faces(list(files))   # not flipped: the cube face table indexes t from the top row
    return TextureSource("environment", files, tuple(faces), vk.VK_FORMAT_R8G8B8A8_SRGB, cube=True,
                         mipmaps=True)


def sampler(scene: Scene):
    """Trilinear, clamped, a cube: the reflection is smooth whatever the scene's [sampler] says."""
    from vkd20.gpu.memory import SamplerSettings

    return SamplerSettings("linear", "linear", "clamp", 1.0), True


def _environment(key: str, v):
    return string_check(key, v) if isinstance(v, str) else six_paths_check(key, v)


MODE = Mode.of({"fragment": ("ENVMAP",)})
# material.reflectivity = 0: nothing of the reflection is compiled; the cube is bound for the background alone
# (a model's `--environment FILE` backdrop, vkd20/scene/framing.py)
BACKDROP = Mode.of({})

EFFECT = Effect(
    name="envmap", order=20, default_on=True, background="environment",
    binding=BindingSpec(2, "environment", "samplerCube", ("fragment",)),
    keys={"textures.environment": ("cube-room", _environment),      # a prefix, a folder, 6 files, a .hdr/.exr
          "material.reflectivity": (0.25, in_range(0, 1))},       # r in r*env + (1-r)*brdf
    modes=(MODE, BACKDROP), mode=lambda scene: MODE if scene.material.reflectivity > 0 else BACKDROP,
    load=load, source_paths=paths, sampler=sampler,
    uniforms={"material.z": lambda scene, frame: scene.material.reflectivity})

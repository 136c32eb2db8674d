"""Lab 3.1, texture mapping: the number atlas sets the albedo of the Blinn-Phong die.

GL -> Vulkan: glGenTextures/glBindTexture/glTexImage2D become a VkImage (R8G8B8A8_SRGB, so the
sampler decodes sRGB to linear) filled through a staging buffer; glGenerateMipmap becomes a chain of
vkCmdBlitImage, or, as here, levels made on the CPU and copied with level 0 (vkd20/textures/mipmaps.py: lavapipe
compiles a blit shader in every process); glTexParameteri becomes a VkSampler (scene [sampler]); "texture unit 0" plus
glUniform1i becomes binding 1 of descriptor set 0, a combined image sampler.
Scene keys: textures.albedo, sampler.*, material.specular_mode. Shader: TEXTURE in d20.frag.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from vkd20.assets.images import read_rgba8
from vkd20.checks import choice, string_check
from vkd20.effects import Effect, Mode, TextureSource
from vkd20.gpu.spec import BindingSpec

if TYPE_CHECKING:
    from vkd20.scene.schema import Scene


def paths(scene: Scene):
    return (scene.resolve(scene.textures.albedo),)


def load(scene: Scene) -> TextureSource:
    (path,) = paths(scene)
    return srgb_image("albedo", path, scene)


def srgb_image(name: str, path, scene: Scene, effect: str = "texture") -> TextureSource:
    """A colour image as R8G8B8A8_SRGB (the sampler decodes it to linear), mipmapped as the scene's sampler
    asks (the sampler of `effect`'s texture): the albedo's, and glTF's emissive texture's."""
    from vkd20.gpu.vk import vk

    # Rows reversed so that v = 0 is the image's bottom row, as OBJ's and GL's texture coordinates say.
    texels = np.ascontiguousarray(read_rgba8(path)[::-1])
    return TextureSource(name, (path,), (texels,), vk.VK_FORMAT_R8G8B8A8_SRGB,
                         mipmaps=scene.sampler.for_map(effect).mipmap != "none")


def features(scene: Scene) -> frozenset[str]:
    return frozenset({"samplerAnisotropy"}) if scene.sampler.anisotropy > 1 else frozenset()


MODE = Mode.of({"fragment": ("TEXTURE",)})

def specialization(scene: Scene):
    """ALBEDO_LOD_FREE: the sampler has no mips and no anisotropy, so the level of detail decides nothing (one
    filter for minification and magnification): a lookup at a uv that a relief ray moved needs no footprint
    (textureLod 0 instead of textureGrad, cheaper on llvmpipe)."""
    s = scene.sampler
    return (("fragment", ((11, "i", int(s.mipmap == "none" and s.anisotropy <= 1)),)),)


EFFECT = Effect(
    name="texture", order=10, default_on=True,
    binding=BindingSpec(1, "albedo_map", "sampler2D", ("fragment",)),
    keys={"textures.albedo": ("numberline_hires.png", string_check),
          "material.specular_mode": ("blinn-phong", choice("blinn-phong", "lab"))},   # lab: 1 + tex.r * 100
    modes=(MODE,), mode=lambda scene: MODE,
    load=load, source_paths=paths, features=features, specialization=specialization,
    uniforms={"material.w": lambda scene, frame: 1.0 if scene.material.specular_mode == "lab" else 0.0})

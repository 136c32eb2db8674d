"""Lab 3.3, normal mapping: tangent-space normals from numberline_nmap_hires.png.

GL -> Vulkan: the lab's `glUniform1i(normalSampler, *)` names a texture unit; here the normal map is
binding 3 of set 0 (the star becomes a binding number fixed in the shader and in this module). The
image is R8G8B8A8_UNORM, never sRGB: it stores vectors, not colours. Tangent frames come from the UV
deltas per face (vkd20/frames.py, with the erratum of eqs. (5)-(7) fixed) as a 4th vertex attribute.
Scene keys: textures.normal, material.bumps, sampler.*. Shader: NORMALMAP in d20.vert/.tesc/.tese/.frag.
"""

from __future__ import annotations

import numpy as np

from vkd20.assets.images import read_rgba8
from vkd20.effects import Effect, TextureSource
from vkd20.effects.texture import features
from vkd20.gpu.pipeline import BindingSpec
from vkd20.gpu.vk import vk
from vkd20.scene import Scene


def paths(scene: Scene):
    return (scene.resolve(scene.textures.normal),)


def load(scene: Scene) -> TextureSource:
    (path,) = paths(scene)
    texels = np.ascontiguousarray(read_rgba8(path)[::-1])   # v up, as for the albedo
    return TextureSource("normal", (path,), (texels,), vk.VK_FORMAT_R8G8B8A8_UNORM,
                         mipmaps=scene.sampler.mipmap != "none")


EFFECT = Effect(
    name="normalmap", define="NORMALMAP",
    binding=BindingSpec(3, "normal_map", "sampler2D", ("fragment",)),
    scene_keys=("textures.normal", "material.bumps", "sampler"),
    load=load, source_paths=paths, features=features,
    defines=lambda scene: {stage: ("NORMALMAP",) for stage in
                           ("vertex", "tessellation_control", "tessellation_evaluation", "fragment")},
    vertex_needs=lambda scene: frozenset({"tangents"}))

"""Lab 3.4, displacement mapping: tessellation stages that really move the geometry.

GL -> Vulkan: glCreateShader(GL_TESS_CONTROL_SHADER / GL_TESS_EVALUATION_SHADER) + glAttachShader become
two more VkPipelineShaderStageCreateInfo in the same pipeline; glPatchParameteri(GL_PATCH_VERTICES, 3)
becomes VkPipelineTessellationStateCreateInfo.patchControlPoints = 3 with PATCH_LIST topology; the
device feature tessellationShader must be enabled (only for scenes that use this effect). The
displacement map is binding 4 (R16_UNORM: 8 bits would terrace the engraving), read in the TES only.
Scene keys: textures.displacement, [displacement]. Shaders: d20.tesc, d20.tese, DISPLACEMENT in d20.vert.
"""

from __future__ import annotations

from vkd20.assets.images import read_gray16
from vkd20.effects import Effect, TextureSource
from vkd20.gpu.pipeline import BindingSpec
from vkd20.gpu.vk import vk
from vkd20.scene import Scene


def paths(scene: Scene):
    return (scene.resolve(scene.textures.displacement),)


def load(scene: Scene) -> TextureSource:
    (path,) = paths(scene)
    texels = read_gray16(path)[::-1].copy()   # v up, as for the albedo
    # No mip chain: the TES reads level 0 with textureLod (there are no derivatives in that stage).
    return TextureSource("displacement", (path,), (texels,), vk.VK_FORMAT_R16_UNORM, mipmaps=False)


def specialization(scene: Scene):
    """d20.tese's constant_id 0..2: how the map is read, fixed per pipeline (see the shader for why)."""
    d = scene.displacement
    sampling = ("nearest", "bilinear", "gaussian").index(d.sampling)
    return (("tessellation_evaluation", ((0, "i", sampling), (1, "i", d.kernel_radius), (2, "f", d.sigma))),)


EFFECT = Effect(
    name="displacement", define="DISPLACEMENT",
    binding=BindingSpec(4, "displacement_map", "sampler2D", ("tessellation_evaluation",)),
    scene_keys=("textures.displacement", "displacement"),
    load=load, source_paths=paths, features=lambda scene: frozenset({"tessellationShader"}),
    specialization=specialization)

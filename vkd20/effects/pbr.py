"""glTF 2.0's metallic-roughness BRDF (the specification's Appendix B) in place of the lab's Blinn-Phong.

    f = mix(fresnel_mix(0.04, base / pi, V D), (base + (1 - base)(1 - v.h)^5) V D, metallic)

with D Trowbridge-Reitz (GGX) of alpha = roughness^2, V Smith's height-correlated visibility and Schlick's
Fresnel; the scene's point light gives f E (n.l) with E = light.color x light.intensity (irradiance, no
falloff: the lab's light; a Blinn-Phong light of 1 matches one of about pi here). Without `ibl` the light's
ambient adds ambient x base x (1 - metallic). The environment's mirror mix (envmap's reflectivity) is
not used: `ibl` is what a PBR surface reflects. Binding 7: the split sum's (A, B) table
(vkd20/textures/ibl.py::dfg_lut), which `ibl`'s multiple-scattering compensation reads.

GL -> Vulkan: one more sampler (binding 7); the BRDF is shared GLSL (shaders/glsl/pbr.glsl).
Scene keys: material.metallic, material.roughness. Shader: PBR in d20.frag.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from vkd20.checks import in_range
from vkd20.effects import Effect, Mode, TextureSource
from vkd20.gpu.spec import BindingSpec

if TYPE_CHECKING:
    from vkd20.scene.schema import Scene

LUT_SIZE, LUT_SAMPLES = 32, 512
RELIEF = ("displacement", "meshrelief", "parallax", "pixelrelief")     # the die's relief keeps the lab's shading


def load(scene: Scene) -> TextureSource:
    from vkd20.gpu.vk import vk
    from vkd20.textures.ibl import dfg_lut

    # 16-bit unorm (A and B lie in [0, 1]; 1.5e-5 steps): llvmpipe filters it faster than float
    ab = dfg_lut(LUT_SIZE, LUT_SAMPLES)
    texels = np.zeros(ab.shape[:2] + (4,), np.uint16)
    texels[..., :2], texels[..., 3] = np.round(np.clip(ab, 0, 1) * 65535), 65535
    return TextureSource("brdf_lut", (), (texels,), vk.VK_FORMAT_R16G16B16A16_UNORM, mipmaps=False)


def sampler(scene: Scene):
    """Bilinear, clamped: the table is data, read at (n.v, roughness)."""
    from vkd20.gpu.memory import SamplerSettings

    return SamplerSettings("linear", "none", "clamp", 1.0), False


def unused(scene: Scene) -> list[str]:
    if scene.has("envmap") and scene.material.reflectivity != 0.25:
        return ["material.reflectivity set, but pbr does not mix the environment by it: the ibl effect reflects it"]
    return []


def check(scene: Scene, origin: str) -> None:
    from vkd20.errors import UserError

    relief = [e for e in RELIEF if scene.has(e)]
    if scene.has("pbr") and relief:
        raise UserError(f"{origin}: pbr and {relief[0]}: the relief techniques keep the lab's Blinn-Phong "
                        "shading (no variants of them are compiled with glTF's BRDF): choose one")


MODE = Mode.of({"fragment": ("PBR",)})

EFFECT = Effect(
    name="pbr", order=35, excludes=RELIEF,
    binding=BindingSpec(7, "brdf_lut", "sampler2D", ("fragment",)),
    keys={"material.metallic": (0.0, in_range(0, 1)), "material.roughness": (0.5, in_range(0, 1))},
    modes=(MODE,), mode=lambda scene: MODE,
    load=load, source_paths=lambda scene: (), sampler=sampler, unused=unused, check=check,
    texture_variant=lambda scene: (LUT_SIZE, LUT_SAMPLES),
    uniforms={"pbr": lambda scene, frame: (scene.material.metallic, scene.material.roughness, 0.0, 0.0)})

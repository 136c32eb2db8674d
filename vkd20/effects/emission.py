"""glTF's emissiveTexture: the light a surface gives off, per texel. The texture's sRGB texels times
emissiveFactor x KHR_materials_emissive_strength (material.emissive, linear), added after the lighting as the
factor alone is (d20.frag). Binding 10, an sRGB image like the albedo, read at the albedo's uv.
GL -> Vulkan: one more sampler. Scene keys: textures.emissive. Shader: EMISSIVE_MAP in d20.frag.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from vkd20.checks import optional_string_check
from vkd20.effects import Effect, Mode, TextureSource
from vkd20.effects.pbr import RELIEF
from vkd20.gpu.spec import BindingSpec

if TYPE_CHECKING:
    from vkd20.scene.schema import Scene


def paths(scene: Scene):
    return (scene.resolve(scene.textures.emissive),) if scene.textures.emissive else ()


def load(scene: Scene) -> TextureSource:
    from vkd20.effects.texture import srgb_image

    (path,) = paths(scene)
    return srgb_image("emissive", path, scene, effect="emission")


def check(scene: Scene, origin: str) -> None:
    from vkd20.errors import UserError

    if scene.has("emission") and not scene.textures.emissive:
        raise UserError(f"{origin}: emission needs textures.emissive (an image of the light the surface emits)")
    if scene.has("emission") and not scene.has("pbr"):
        raise UserError(f"{origin}: emission is glTF's emissiveTexture: add pbr to the effects")


MODE = Mode.of({"fragment": ("EMISSIVE_MAP",)})

EFFECT = Effect(
    name="emission", order=38, excludes=RELIEF, requires=("pbr",),      # a glTF material's: with its BRDF
    binding=BindingSpec(10, "emissive_map", "sampler2D", ("fragment",)),
    keys={"textures.emissive": ("", optional_string_check)},
    modes=(MODE,), mode=lambda scene: MODE,
    load=load, source_paths=paths, check=check)

"""glTF's metallicRoughnessTexture and occlusionTexture (with `pbr`), read through one texture: occlusion in
R, roughness in G, metalness in B, as glTF packs them (an "ORM" image; where a file gives the two as
separate images, the occlusion image is resampled to the other's size and its R put beside their G and B).

    metallic  = metallicFactor x B        roughness = roughnessFactor x G
    occlusion = 1 + strength x (R - 1)    -- applied to the environment's light (ibl) or the ambient term,
                                              never to the direct light, as glTF specifies

The texels are data: linear 8-bit (R8G8B8A8_UNORM), mipmapped in linear space. A channel whose image is
missing reads 1 (the factor alone). GL -> Vulkan: one more sampler, binding 9.
Scene keys: textures.metallic_roughness, textures.occlusion, material.occlusion_strength. Shader: ORM.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from vkd20.checks import in_range, optional_string_check
from vkd20.effects import Effect, Mode, TextureSource
from vkd20.effects.pbr import RELIEF
from vkd20.gpu.spec import BindingSpec

if TYPE_CHECKING:
    from vkd20.scene.schema import Scene


def paths(scene: Scene):
    t = scene.textures
    return tuple(scene.resolve(p) for p in (t.metallic_roughness, t.occlusion) if p)


def load(scene: Scene) -> TextureSource:
    from PIL import Image

    from vkd20.assets.images import read_rgba8
    from vkd20.gpu.vk import vk

    t = scene.textures
    mr = read_rgba8(scene.resolve(t.metallic_roughness)) if t.metallic_roughness else None
    occ = read_rgba8(scene.resolve(t.occlusion)) if t.occlusion else None
    h, w = (mr if mr is not None else occ).shape[:2]
    out = np.full((h, w, 4), 255, np.uint8)
    if mr is not None:
        out[..., 1:3] = mr[..., 1:3]
    if occ is not None:
        if occ.shape[:2] != (h, w):          # (the occlusion's own size: resampled to the other's)
            occ = np.asarray(Image.fromarray(occ).resize((w, h), Image.BILINEAR))
        out[..., 0] = occ[..., 0]
    # rows reversed: v = 0 at the image's bottom row, as the albedo's
    return TextureSource("orm", paths(scene), (np.ascontiguousarray(out[::-1]),), vk.VK_FORMAT_R8G8B8A8_UNORM,
                         mipmaps=scene.sampler.for_map("orm").mipmap != "none")


def check(scene: Scene, origin: str) -> None:
    from vkd20.errors import UserError

    if not scene.has("orm"):
        return
    if not scene.has("pbr"):
        raise UserError(f"{origin}: orm holds glTF's metalness, roughness and occlusion: add pbr to the effects")
    if not paths(scene):
        raise UserError(f"{origin}: orm needs textures.metallic_roughness or textures.occlusion")


MODE = Mode.of({"fragment": ("ORM",)})

EFFECT = Effect(
    name="orm", order=37, excludes=RELIEF, requires=("pbr",),
    binding=BindingSpec(9, "orm_map", "sampler2D", ("fragment",)),
    keys={"textures.metallic_roughness": ("", optional_string_check), "textures.occlusion": ("", optional_string_check),
          "material.occlusion_strength": (1.0, in_range(0, 1))},
    modes=(MODE,), mode=lambda scene: MODE,
    load=load, source_paths=paths, check=check,
    uniforms={"pbr.z": lambda scene, frame: scene.material.occlusion_strength})

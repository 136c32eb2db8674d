"""Lab 3.3, normal mapping: tangent-space normals, by default derived from the displacement's 16-bit
height field (textures.normal = "from-displacement": the same relief as lab 3.4, no 8-bit terraces in
the highlight), or read from an 8-bit image such as the lab-style numberline_nmap_hires.png (raised).

GL -> Vulkan: the lab's `glUniform1i(normalSampler, *)` names a texture unit; here the normal map is
binding 3 of set 0 (the star becomes a binding number fixed in the shader and in this module). The
image is R8G8B8A8_UNORM, never sRGB: it stores vectors, not colours. Tangent frames come from the UV
deltas per face (vkd20/model/tangents.py, with the erratum of eqs. (5)-(7) fixed) as a 4th vertex attribute.
Scene keys: textures.normal, material.bumps (declared below), sampler.*. Shader: NORMALMAP in d20.frag; the
tangent attribute (TANGENTS in every stage) follows from the mode's needs.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from vkd20.assets.images import read_rgba8
from vkd20.checks import choice, in_range, string_check
from vkd20.effects import Effect, Mode, TextureSource, registry
from vkd20.effects.texture import features
from vkd20.errors import UserError
from vkd20.gpu.spec import BindingSpec

if TYPE_CHECKING:
    from vkd20.scene.schema import Scene

DERIVED = "from-displacement"   # textures.normal: derive the map from the displacement's height field


def paths(scene: Scene):
    if scene.textures.normal == DERIVED:
        from vkd20.effects.displacement import paths as height_paths

        return height_paths(scene)
    return (scene.resolve(scene.textures.normal),)


def derived_normals(height: np.ndarray, scale: float, texels_per_unit: tuple[float, float]) -> np.ndarray:
    """Tangent-space normals of the displaced surface S = P + s h N, as RGBA16 (n * 0.5 + 0.5).

    height: uint16 (H, W), row 0 at v = 0; texels_per_unit: texels of the map per world unit along u and
    v on the mesh. The slope along the tangent is s dh/du / |dP/du| (x = +u, y = +v, z = out), from
    central differences: the normal map describes the same relief as the displacement, at 16 bits.
    """
    from vkd20.relief.heightfield import height_gradient

    gx, gy = height_gradient(height)
    gx, gy = gx * texels_per_unit[0], gy * texels_per_unit[1]       # dh per world unit along +u, +v
    n = np.stack([-scale * gx, -scale * gy, np.ones_like(gx)], axis=-1)
    n /= np.linalg.norm(n, axis=-1, keepdims=True)
    out = np.empty(height.shape + (4,), np.uint16)
    out[..., :3] = np.round((n * 0.5 + 0.5) * 65535)
    out[..., 3] = 65535
    return out


def _d20_texels_per_unit(shape: tuple[int, int]) -> tuple[float, float]:
    """Map texels per world unit along u and v on the d20 (all its faces map alike)."""
    from vkd20.model.mesh import d20

    m = d20()
    p, uv = m.positions[:3], m.uvs[:3]
    e1, e2, t1, t2 = p[1] - p[0], p[2] - p[0], uv[1] - uv[0], uv[2] - uv[0]
    det = t1[0] * t2[1] - t1[1] * t2[0]
    pu, pv = (t2[1] * e1 - t1[1] * e2) / det, (t1[0] * e2 - t2[0] * e1) / det
    return shape[1] / np.linalg.norm(pu), shape[0] / np.linalg.norm(pv)


def load(scene: Scene) -> TextureSource:
    from vkd20.gpu.vk import vk

    files = paths(scene)
    mips = scene.sampler.for_map("normalmap").mipmap != "none"
    if scene.textures.normal == DERIVED:
        from vkd20.effects.displacement import height_texels

        height = height_texels(scene)
        texels = derived_normals(height, scene.displacement.scale, _d20_texels_per_unit(height.shape))
        return TextureSource("normal", files, (texels,), vk.VK_FORMAT_R16G16B16A16_UNORM, mipmaps=mips)
    texels = np.ascontiguousarray(read_rgba8(files[0])[::-1])   # v up, as for the albedo
    return TextureSource("normal", files, (texels,), vk.VK_FORMAT_R8G8B8A8_UNORM, mipmaps=mips)


def texture_variant(scene: Scene) -> tuple:
    if scene.textures.normal != DERIVED:
        return ()
    from vkd20.effects.displacement import texture_variant as height_variant

    return ("derived", scene.displacement.scale, *height_variant(scene)[:-1])


MODE = Mode.of({"fragment": ("NORMALMAP",)}, needs=("tangents",))
# material.tbn = "vertex": lab 3.3's alternative, light and view moved to tangent space per vertex.
VERTEX_TBN = Mode.of({"vertex": ("TBN_VERTEX",), "fragment": ("NORMALMAP", "TBN_VERTEX")}, needs=("tangents",))


def mode(scene: Scene) -> Mode:
    if scene.material.tbn == "fragment":
        return MODE
    if any(registry()[e].tessellation for e in scene.effects):
        raise UserError("material.tbn = 'vertex' needs the vertex stage to be the last before the fragment "
                        "stage: not with displacement (its TES would have to do it)")
    return VERTEX_TBN

EFFECT = Effect(
    name="normalmap", order=30,
    binding=BindingSpec(3, "normal_map", "sampler2D", ("fragment",)),
    keys={"textures.normal": (DERIVED, string_check),   # or an 8-bit image, e.g. the raised numberline_nmap_hires.png
          "material.bumps": ("out", choice("out", "in")),     # "in" negates the map's xy (cavities)
          "material.tbn": ("fragment", choice("fragment", "vertex")),
          # xy of the sampled normal scaled before normalising, as glTF's normalTexture.scale
          "material.normal_scale": (1.0, in_range(0, 100))},
    specialization=lambda scene: (("fragment", ((10, "f", scene.material.normal_scale),)),),
    modes=(MODE, VERTEX_TBN), mode=mode,
    load=load, source_paths=paths, features=features, texture_variant=texture_variant,
    uniforms={"modes.y": lambda scene, frame: 1 if scene.material.bumps == "in" else 0})

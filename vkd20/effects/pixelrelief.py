"""Relief ray-cast per pixel (beyond the lab): the engraving of lab 3.4 found by casting the view ray through
the height field on each flat face, to the exact point where it meets the bilinear surface of the same
filtered 16-bit map that displacement tessellates, and written to the depth buffer (gl_FragDepth).

The ray walks a min-depth quadtree of the map (Tevs et al. 2008, "maximum mipmaps"; Drobot 2009, "quadtree
displacement mapping"): level 0 holds, per cell between four texel centres, the least depth of the bilinear
patch over it; each coarser level the least of its children, so a node the ray passes above can be skipped
whole. Inside a cell the ray meets the bilinear patch where a quadratic in the ray parameter has its first
root (no bisection, no misses at rims); an engraved ray that enters a cell whose four heights are 0 is on the
face before the loop starts (most of the die: whole 4x4 blocks skip the loop). Depth is normalised to the
relief's height |scale|, measured down from the relief's top plane: D = h for an engraving (scale < 0), 1 - h
for bumps.

Why, on lavapipe: tessellated or meshed relief shades every 4x4 block that each of its ~24 k small triangles
touches (7x the flat die's fragment invocations, docs/tessellation.md); this keeps the 20 big triangles and
their invocations. What it cannot do: the silhouette stays the flat face's (an outward bump has none), and the
face must map affinely to uv (flat faces: the frame comes from screen derivatives).

GL -> Vulkan: one texture with a hand-made mip chain read with texelFetch per level and textureGather (the
four corners of a cell in one fetch), gl_FragDepth (from gl_FragCoord and the eye's clip position u.eye_clip:
clip space is affine along the ray) with a conservative-depth layout (SPIR-V's DepthLess / DepthGreater
execution mode), the loop bounds as specialization constants.
With rim_rays, a pixel where an occluding rim that shows (a colour step in the 2x2 quad) crosses a magnified
view casts four more rays (main() in d20.frag): on llvmpipe they are the later turns of a do-while loop whose
first turn is the pixel's own ray, so a 4x4 block without a rim pixel pays nothing for them
(docs/tessellation.md, "Rim rays").
Scene keys: textures.pixel_relief, [pixelrelief]. Shader: PIXELRELIEF in d20.frag (pixelrelief.glsl).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from vkd20.assets.files import file_stamp
from vkd20.checks import bool_check, in_range, length_check, string_check
from vkd20.effects import Effect, Mode, TextureSource
from vkd20.gpu.spec import BindingSpec

if TYPE_CHECKING:
    from vkd20.scene.schema import Scene

MAX_STEPS = 1024
RIM_RAYS = 4               # pixelrelief.glsl PR_RIM_RAYS with rim_rays on (main() in d20.frag places them)


@dataclass(frozen=True)
class PixelRelief:
    """The [pixelrelief] table."""

    scale: float = -0.1        # world units: displacement's default (negative: engraved)
    sigma: float = 1.0         # texels: the Gaussian applied at load, as displacement's default
    start_level: int = 3       # the quadtree level a ray starts at (8 x 8 cells); bench --study pixelrelief
    max_steps: int = 96        # loop turns at most (one cell and one node each); --view steps shows them
    # Four more rays per pixel where an occluding rim that shows crosses it and the view magnifies the map
    # (close-ups): the rims' antialiasing that 4x MSAA gives the tessellated surface. Off by default: it buys
    # FLIP below the tessellated surface's at every close-up for up to about a quarter more of the flat frame's
    # time (the 60- and 80-degree ones at 512x512; bench --study pixelrelief), over the 1.6x target there, and
    # changes nothing at the default camera, where no pixel magnifies the map.
    rim_rays: bool = False


CHECKS = {"scale": length_check, "sigma": in_range(0, 64), "start_level": in_range(0, 15, integer=True),
          "max_steps": in_range(1, MAX_STEPS, integer=True), "rim_rays": bool_check}


def paths(scene: Scene):
    return (scene.resolve(scene.textures.pixel_relief),)


def height_texels(scene: Scene) -> np.ndarray:
    """The map as displacement reads it: uint16, Gaussian-filtered (radius 2 sigma), decoded and filtered once
    (displacement's cache of the same file)."""
    from vkd20.effects.displacement import decoded_height

    (path,) = paths(scene)
    sigma = scene.pixelrelief.sigma
    return decoded_height(str(path), file_stamp(path), True, max(1, int(np.ceil(2 * sigma))), sigma)


def depth_of(height: np.ndarray, engraved: bool) -> np.ndarray:
    """uint16 depth below the relief's top plane: the height itself for an engraving, its complement for bumps."""
    return height if engraved else np.uint16(65535) - height


def cell_min(depth: np.ndarray) -> np.ndarray:
    """Level 0 of the hierarchy, (H, W): per cell (x, y) (the bilinear patch between texel centres x, x+1 and
    y, y+1, edges clamped as the sampler clamps them) the least of its four corners, which bounds the patch."""
    p = np.pad(depth, ((0, 1), (0, 1)), mode="edge")
    return np.minimum(np.minimum(p[:-1, :-1], p[:-1, 1:]), np.minimum(p[1:, :-1], p[1:, 1:]))


def _halve(a: np.ndarray, axis: int) -> np.ndarray:
    """The min of pairs along one axis, sized as a mip level (floor, at least 1); an odd side's last child
    goes to the last node, so every node bounds all the cells it spans."""
    n = a.shape[axis]
    if n == 1:
        return a
    m = n // 2
    lo = np.take(a, np.arange(0, 2 * m, 2), axis=axis)
    hi = np.take(a, np.arange(1, 2 * m, 2), axis=axis)
    out = np.minimum(lo, hi)
    if n % 2:
        last = [slice(None)] * a.ndim
        last[axis] = slice(m - 1, m)
        tail = [slice(None)] * a.ndim
        tail[axis] = slice(n - 1, n)
        out[tuple(last)] = np.minimum(out[tuple(last)], a[tuple(tail)])
    return out


def hierarchy(depth: np.ndarray) -> list[np.ndarray]:
    """Every level of the min-depth quadtree, level 0 first, with a mip chain's sizes (floor halving to 1 x 1):
    node (x, y) of level k spans cells [x 2^k, (x + 1) 2^k) in each axis, and the last node of a row or column
    everything beyond."""
    levels = [cell_min(depth)]
    while levels[-1].shape != (1, 1):
        levels.append(_halve(_halve(levels[-1], 0), 1))
    return levels


def relief_texels(height: np.ndarray, engraved: bool) -> tuple[np.ndarray, tuple[np.ndarray, ...]]:
    """(level 0, levels 1..) as RGBA16: level 0 holds the height and its encoded gradient as displacement's
    map (vkd20.relief.heightfield.with_gradient: the same per-pixel normals) and, in alpha, the cell's
    least depth; each coarser level its node's least depth in alpha (the other channels unused, 0)."""
    from vkd20.relief.heightfield import with_gradient

    levels = hierarchy(depth_of(height, engraved))
    base = with_gradient(height)
    base[..., 3] = levels[0]
    chain = []
    for level in levels[1:]:
        texels = np.zeros(level.shape + (4,), np.uint16)
        texels[..., 3] = level
        chain.append(texels)
    return base, tuple(chain)


def engraved(scene: Scene) -> bool:
    return scene.pixelrelief.scale <= 0


def load(scene: Scene) -> TextureSource:
    from vkd20.gpu.vk import vk

    base, chain = relief_texels(height_texels(scene), engraved(scene))
    return TextureSource("pixel relief", paths(scene), (base,), vk.VK_FORMAT_R16G16B16A16_UNORM, mipmaps=True,
                         chain=(chain,))


def sampler(scene: Scene):
    """Bilinear, clamped; "nearest" between levels only so that GL sees a mipmapped (complete) texture: every
    read is level 0 (textureGather, textureLod 0) or one level by texelFetch, which no sampler filters."""
    from vkd20.gpu.memory import SamplerSettings

    return SamplerSettings("linear", "nearest", "clamp", 1.0), False


def specialization(scene: Scene):
    p = scene.pixelrelief
    return (("fragment", ((20, "f", p.scale), (21, "i", p.start_level), (22, "i", p.max_steps),
                          (23, "i", RIM_RAYS if p.rim_rays else 0))),)


def check(scene: Scene, origin: str) -> None:
    from vkd20.errors import UserError

    for other in EFFECT.excludes:
        if scene.has("pixelrelief") and scene.has(other):
            raise UserError(f"{origin}: pixelrelief and {other} are two ways to draw the same relief: choose one")


# The depth it writes lies behind the face for an engraving and in front of it for bumps; which way that is
# in the depth buffer depends on camera.depth. Declared (conservative depth) so a driver may keep early tests.
MODES = {"less": Mode.of({"fragment": ("PIXELRELIEF", "RELIEF_DEPTH_LESS")}),
         "greater": Mode.of({"fragment": ("PIXELRELIEF", "RELIEF_DEPTH_GREATER")})}


def mode(scene: Scene) -> Mode:
    farther = engraved(scene)                     # the hit is behind the face
    smaller = farther == (scene.camera.depth == "reversed")     # reversed depth: farther is smaller
    return MODES["less" if smaller else "greater"]


EFFECT = Effect(
    name="pixelrelief", perspective_only=True, order=45, default_on=True,
    binding=BindingSpec(6, "relief_map", "sampler2D", ("fragment",)),
    keys={"textures.pixel_relief": ("numberline_df_inv.png", string_check)},
    section=(PixelRelief, CHECKS), lengths=("scale",), excludes=("displacement", "parallax", "meshrelief"),
    modes=tuple(MODES.values()), mode=mode, load=load, source_paths=paths, sampler=sampler,
    specialization=specialization, check=check,
    texture_variant=lambda scene: ("gaussian", scene.pixelrelief.sigma, "engraved" if engraved(scene) else "bumps"))

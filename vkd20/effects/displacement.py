"""Lab 3.4, displacement mapping: tessellation stages that really move the geometry.

GL -> Vulkan: glCreateShader(GL_TESS_CONTROL_SHADER / GL_TESS_EVALUATION_SHADER) + glAttachShader become
two more VkPipelineShaderStageCreateInfo in the same pipeline; glPatchParameteri(GL_PATCH_VERTICES, 3)
becomes VkPipelineTessellationStateCreateInfo.patchControlPoints = 3 with PATCH_LIST topology; the
device feature tessellationShader must be enabled (only for scenes that use this effect). The
displacement map is binding 4 (R16_UNORM: 8 bits would terrace the engraving), read in the TES and, for
per-pixel normals, in the fragment stage.

Beyond the lab (docs/tessellation.md): `subdivide` splits each triangle into k x k patches on the CPU
(vkd20.mesh.refine), since one patch stops at level 64; `levels = "adaptive"` sets each edge's level from
its size on screen and the map's content (vkd20.adaptive, d20.tesc); `normals = "pixel"` shades with the
displaced surface's normal per pixel (d20.frag) instead of the lab's per-vertex finite differences; the
Gaussian of `sampling = "gaussian"` is applied to the map once at load, so the TES takes one bilinear tap.
Scene keys: textures.displacement, [displacement]. Shaders: d20.tesc, d20.tese, DISPLACEMENT in d20.vert.
"""

from __future__ import annotations

import functools

import numpy as np

from vkd20.effects import Effect, TextureSource
from vkd20.gpu.pipeline import BindingSpec
from vkd20.gpu.vk import vk
from vkd20.scene import Scene


def paths(scene: Scene):
    return (scene.resolve(scene.textures.displacement),)


def gaussian_filtered(height: np.ndarray, radius: int, sigma: float) -> np.ndarray:
    """The map convolved with the normalised (2r+1)^2 Gaussian, edges clamped, as float64 in [0, 1].

    Bilinear taps at whole-texel offsets, weighted and summed in the TES (the lab's Figure 4a), equal one
    bilinear tap of this filtered map (both are linear, with the same sub-texel weights): the same surface,
    paid once per load instead of 75 taps per vertex. Separable, so (2r+1) * 2 passes.
    """
    x = height.astype(np.float64) / 65535.0
    if radius == 0:
        return x
    k = np.arange(-radius, radius + 1)
    w = np.exp(-(k * k) / (2.0 * sigma * sigma))
    w /= w.sum()
    for axis in (0, 1):
        pad = [(0, 0), (0, 0)]
        pad[axis] = (radius, radius)
        xp = np.pad(x, pad, mode="edge")
        n = x.shape[axis]
        windows = [xp[i:i + n] if axis == 0 else xp[:, i:i + n] for i in range(len(w))]   # views, no copies
        acc = w[0] * windows[0]
        for wi, win in zip(w[1:], windows[1:], strict=True):
            acc += wi * win
        x = acc
    return x


def height_texels(scene: Scene) -> np.ndarray:
    """The uploaded map: uint16, row 0 at v = 0, Gaussian-filtered for sampling = "gaussian". Read-only:
    the same array serves the upload, the patch info and a derived normal map (decoded and filtered once)."""
    import os

    (path,) = paths(scene)
    try:
        st = os.stat(path)
        stamp = (st.st_mtime_ns, st.st_size)
    except OSError:
        stamp = None
    d = scene.displacement
    return _height_texels(str(path), stamp, d.sampling == "gaussian", d.kernel_radius, d.sigma)


@functools.lru_cache(maxsize=2)      # two 10 MB maps at most
def _height_texels(path: str, stamp, gaussian: bool, radius: int, sigma: float) -> np.ndarray:
    from vkd20.assets.images import read_gray16

    raw = read_gray16(path)[::-1]          # v up, as for the albedo
    out = (np.round(gaussian_filtered(raw, radius, sigma) * 65535.0).astype(np.uint16) if gaussian
           else np.ascontiguousarray(raw))    # within 0.5 / 65535 of the exact filter
    out.setflags(write=False)
    return out


# Per-pixel normals read the map's gradient, precomputed at load beside the height (one tap per fragment
# instead of four): G and B hold 0.5 + GRADIENT_GAIN * dh per texel (central differences), A is unused.
GRADIENT_GAIN = 4.0


def height_gradient(height: np.ndarray, dtype=np.float64) -> tuple[np.ndarray, np.ndarray]:
    """dh/dx and dh/dy per texel of a uint16 map (h in [0, 1]): central differences, edges clamped.
    Rows run along +v (the map as uploaded). Shared by the pixel normals and the derived normal map."""
    h = height.astype(dtype) * dtype(1 / 65535)
    p = np.pad(h, 1, mode="edge")
    half = dtype(0.5)
    return (p[1:-1, 2:] - p[1:-1, :-2]) * half, (p[2:, 1:-1] - p[:-2, 1:-1]) * half


def with_gradient(height: np.ndarray) -> np.ndarray:
    """uint16 heights (H, W) -> RGBA16: height, encoded d/dx and d/dy in texel units, 0xffff."""
    out = np.empty(height.shape + (4,), np.uint16)
    out[..., 0] = height
    # float32: exact to far below one 16-bit step of the encoding
    for c, g in zip((1, 2), height_gradient(height, np.float32), strict=True):
        out[..., c] = np.clip(np.rint((np.float32(0.5) + np.float32(GRADIENT_GAIN) * g) * np.float32(65535)),
                              0, 65535)
    out[..., 3] = 65535
    return out


def load(scene: Scene) -> TextureSource:
    (path,) = paths(scene)
    texels = height_texels(scene)
    # No mip chain: the TES reads level 0 with textureLod (there are no derivatives in that stage).
    if scene.displacement.normals == "pixel":
        return TextureSource("displacement", (path,), (with_gradient(texels),), vk.VK_FORMAT_R16G16B16A16_UNORM,
                             mipmaps=False)
    return TextureSource("displacement", (path,), (texels,), vk.VK_FORMAT_R16_UNORM, mipmaps=False)


def texture_variant(scene: Scene) -> tuple:
    """What besides the file decides the uploaded texels (the cache key)."""
    d = scene.displacement
    return (("gaussian", d.kernel_radius, d.sigma) if d.sampling == "gaussian" else ("raw",)) + (d.normals,)


def defines(scene: Scene) -> dict[str, tuple[str, ...]]:
    d = scene.displacement
    adaptive = ("ADAPTIVE",) if d.levels == "adaptive" else ()
    pixel = ("PIXEL_NORMALS",) if d.normals == "pixel" else ()
    return {"vertex": ("DISPLACEMENT", *adaptive), "tessellation_control": adaptive,
            "tessellation_evaluation": pixel, "fragment": pixel}


def specialization(scene: Scene):
    """d20.tese's constant_id 0: nearest texel (0) or one bilinear tap (1, also of the filtered map);
    d20.tesc's constant_id 0: engraved (scale <= 0), for discarding patches that face away."""
    d = scene.displacement
    return (("tessellation_control", ((0, "i", 1 if d.scale <= 0 else 0),)),
            ("tessellation_evaluation", ((0, "i", 0 if d.sampling == "nearest" else 1),)))


def sampler(scene: Scene):
    """Bilinear, clamped, level 0 only (the TES has no derivatives); nearest is done with texelFetch."""
    from vkd20.gpu.memory import SamplerSettings

    return SamplerSettings("linear", "none", "clamp", 1.0), False


def patch_info(scene: Scene, mesh) -> np.ndarray:
    """Per-patch flags for adaptive levels (vkd20/adaptive.py), from the map as uploaded."""
    from vkd20.adaptive import patch_info as flags

    return flags(mesh.positions, mesh.uvs, height_texels(scene))


EFFECT = Effect(
    name="displacement", define="DISPLACEMENT",
    binding=BindingSpec(4, "displacement_map", "sampler2D", ("tessellation_evaluation", "fragment")),
    scene_keys=("textures.displacement", "displacement"),
    load=load, source_paths=paths, features=lambda scene: frozenset({"tessellationShader"}),
    specialization=specialization, defines=defines, texture_variant=texture_variant, sampler=sampler,
    patch_info=patch_info,
    vertex_needs=lambda scene: frozenset({"patch_info"}) if scene.displacement.levels == "adaptive" else frozenset())

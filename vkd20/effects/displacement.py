"""Lab 3.4, displacement mapping: tessellation stages that really move the geometry.

GL -> Vulkan: glCreateShader(GL_TESS_CONTROL_SHADER / GL_TESS_EVALUATION_SHADER) + glAttachShader become
two more VkPipelineShaderStageCreateInfo in the same pipeline; glPatchParameteri(GL_PATCH_VERTICES, 3)
becomes VkPipelineTessellationStateCreateInfo.patchControlPoints = 3 with PATCH_LIST topology; the
device feature tessellationShader must be enabled (only for scenes that use this effect). The
displacement map is binding 4 (R16_UNORM: 8 bits would terrace the engraving), read in the TES and, for
per-pixel normals, in the fragment stage.

Beyond the lab (docs/tessellation.md): `subdivide` splits each triangle into k x k patches on the CPU
(vkd20.model.mesh.refine), since one patch stops at level 64; `levels = "adaptive"` sets each edge's level from
its size on screen and the map's content (vkd20.relief.adaptive, d20.tesc); `normals = "pixel"` shades with the
displaced surface's normal per pixel (d20.frag) instead of the lab's per-vertex finite differences; the
Gaussian of `sampling = "gaussian"` is applied to the map once at load, so the TES takes one bilinear tap.
Scene keys: textures.displacement, [displacement]. Shaders: d20.tesc, d20.tese, DISPLACEMENT in d20.vert.
"""

from __future__ import annotations

import functools
import itertools
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from vkd20.assets.files import file_stamp
from vkd20.checks import MIN_SIGMA, choice, in_range, length_check, range_check, string_check
from vkd20.effects import Effect, Mode, Tessellation, TextureSource
from vkd20.gpu.spec import BindingSpec
from vkd20.relief.heightfield import with_gradient

if TYPE_CHECKING:
    from vkd20.scene.schema import Scene

SPACINGS = {"equal": "equal_spacing", "fractional_even": "fractional_even_spacing",
            "fractional_odd": "fractional_odd_spacing"}
SAMPLINGS = ("nearest", "bilinear", "gaussian")
MAX_SUBDIVIDE = 32        # 20 * 32^2 = 20480 patches for the d20; the renderer also caps patches in total


@dataclass(frozen=True)
class Displacement:
    """The [displacement] table."""

    scale: float = -0.1                  # negative: engraved
    inner: float = 64.0                  # levels = "fixed" only
    outer: float = 1.0
    spacing: str = "equal"
    sampling: str = "gaussian"
    kernel_radius: int = 2               # (2r+1)^2 taps
    sigma: float = 1.0                   # texels
    normal_step: float = 0.01            # fraction of each patch edge (normals = "vertex")
    patches_per_draw: int = 64           # at most; draws are also split below lavapipe's 2^16 TES vertices
    # Beyond the lab, chosen from the accuracy study (docs/tessellation.md): against the converged surface
    # the full scene's FLIP falls from 0.050 to 0.007 at less GPU time than the lab's fixed 64/1.
    subdivide: int = 16                  # each triangle into k x k patches before tessellation (CPU)
    levels: str = "adaptive"             # or "fixed" (inner/outer): per-edge levels from screen size and map
    pixels_per_segment: float = 4.0      # the adaptive target: pixels per edge segment, at face-on size
    normals: str = "pixel"               # from the map per pixel, or "vertex" (the lab's TES differences)
    # With adaptive levels: "hybrid" draws only the patches with relief through the tessellation stages,
    # the flat ones (map zero along every edge and inside) through a plain pipeline, and the invisible ones
    # not at all (vkd20/relief/drawlists.py); "tessellated" sends every patch through the TCS, as the lab does.
    draw: str = "hybrid"


# Tessellation levels are range-checked (and clamped with a warning) against the device later.
CHECKS = {"scale": length_check, "inner": range_check, "outer": range_check,
          "spacing": choice(*SPACINGS), "sampling": choice(*SAMPLINGS),
          "kernel_radius": in_range(0, 8, integer=True), "sigma": in_range(0, 64),
          "normal_step": in_range(0, 0.5, lo_open=True), "patches_per_draw": in_range(1, integer=True),
          "subdivide": in_range(1, MAX_SUBDIVIDE, integer=True), "levels": choice("fixed", "adaptive"),
          "pixels_per_segment": in_range(0.25, 1024), "normals": choice("vertex", "pixel"),
          "draw": choice("hybrid", "tessellated")}


# Keys that only one setting of another key reads: (key, the key it needs, the value it needs).
ONLY_WITH = (("inner", "levels", "fixed"), ("outer", "levels", "fixed"),
             ("pixels_per_segment", "levels", "adaptive"), ("draw", "levels", "adaptive"),
             ("normal_step", "normals", "vertex"), ("kernel_radius", "sampling", "gaussian"),
             ("sigma", "sampling", "gaussian"))


def unused(scene: Scene) -> list[str]:
    """The [displacement] keys set away from their defaults that the current levels/normals/sampling ignore."""
    d, default = scene.displacement, Displacement()
    return [f"displacement.{key} = {getattr(d, key)!r} has no effect: it applies only with "
            f"displacement.{needs} = {value!r} (this scene has {getattr(d, needs)!r})"
            for key, needs, value in ONLY_WITH
            if getattr(d, key) != getattr(default, key) and getattr(d, needs) != value]


def paths(scene: Scene):
    return (scene.resolve(scene.textures.displacement),)


def gaussian_filtered(height: np.ndarray, radius: int, sigma: float) -> np.ndarray:
    """The map convolved with the normalised (2r+1)^2 Gaussian, edges clamped, as float32 in [0, 1].

    Bilinear taps at whole-texel offsets, weighted and summed in the TES (the lab's Figure 4a), equal one
    bilinear tap of this filtered map (both are linear, with the same sub-texel weights): the same surface,
    paid once per load instead of 75 taps per vertex. Separable, so (2r+1) * 2 passes, in float32 (within
    a few 1e-7 of the float64 sum: far below one step of the R16 map it becomes) and in place, so no
    full-size float64 array is ever made. Rows that are zero within the radius stay zero and are skipped
    (the engraving covers a few per cent of the atlas).
    """
    x = height.astype(np.float32) * np.float32(1 / 65535)
    if radius == 0 or sigma < MIN_SIGMA:      # a Gaussian narrower than the floor is no filter at all
        return x
    k = np.arange(-radius, radius + 1)
    w = np.exp(-(k * k) / (2.0 * sigma * sigma))
    w = (w / w.sum()).astype(np.float32)
    _vertical_pass(x, w, radius, rows=np.flatnonzero(_grow(x.any(axis=1), radius)))
    rows = np.flatnonzero(x.any(axis=1))                     # the horizontal pass keeps zero rows zero
    x[rows] = _horizontal_pass(x[rows], w, radius)
    return x


def _grow(mask: np.ndarray, radius: int) -> np.ndarray:
    """A 1-D mask dilated by radius."""
    out = mask.copy()
    for d in range(1, radius + 1):
        out[d:] |= mask[:-d]
        out[:-d] |= mask[d:]
    return out


def _vertical_pass(x: np.ndarray, w: np.ndarray, radius: int, *, rows: np.ndarray) -> None:
    """x convolved with the 1-D kernel w down the columns (edges clamped), in place, for the given output
    rows only: the others are zero within the radius and stay zero."""
    n = x.shape[0]
    acc = np.zeros((len(rows), x.shape[1]), np.float32)
    for i, wi in enumerate(w):
        acc += wi * x[np.clip(rows + i - radius, 0, n - 1)]
    x[rows] = acc                  # acc was read from x before any row of it changed


def _horizontal_pass(x: np.ndarray, w: np.ndarray, radius: int) -> np.ndarray:
    """x convolved with the 1-D kernel w along the rows (edges clamped)."""
    n = x.shape[1]
    xp = np.pad(x, [(0, 0), (radius, radius)], mode="edge")
    acc = xp[:, 0:n] * w[0]
    for i, wi in enumerate(w[1:], 1):
        acc += wi * xp[:, i:i + n]          # views of the padded rows, no copies
    return acc


def height_texels(scene: Scene) -> np.ndarray:
    """The uploaded map: uint16, row 0 at v = 0, Gaussian-filtered for sampling = "gaussian". Read-only:
    the same array serves the upload, the patch info and a derived normal map (decoded and filtered once)."""
    (path,) = paths(scene)
    d = scene.displacement
    return decoded_height(str(path), file_stamp(path), d.sampling == "gaussian", d.kernel_radius, d.sigma)


@functools.lru_cache(maxsize=2)      # two 10 MB maps at most
def decoded_height(path: str, stamp, gaussian: bool, radius: int, sigma: float) -> np.ndarray:
    """The map at path (stamp: its file_stamp, for the cache), decoded once, optionally Gaussian-filtered;
    shared with parallax, which reads the same file."""
    from vkd20.assets.images import read_gray16

    raw = read_gray16(path)[::-1]          # v up, as for the albedo
    if gaussian:       # within 0.5 / 65535 (plus float32's rounding) of the exact filter
        f = gaussian_filtered(raw, radius, sigma)
        np.multiply(f, np.float32(65535), out=f)
        out = np.rint(f, out=f).astype(np.uint16)
    else:
        out = np.ascontiguousarray(raw)
    out.setflags(write=False)
    return out


def load(scene: Scene) -> TextureSource:
    from vkd20.gpu.vk import vk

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


def _mode(levels: str, normals: str, spacing: str, draw: str) -> Mode:
    adaptive = ("ADAPTIVE",) if levels == "adaptive" else ()
    pixel = {"PIXEL_NORMALS": "1"} if normals == "pixel" else {}
    # The flat patches' plain pipeline: d20.vert without DISPLACEMENT (the map is zero at every corner, so
    # the TES would not move them) over the same vertex stream; per-pixel normals take the base surface's
    # UV Jacobian from screen derivatives, which the TES passes on otherwise (exact on a flat face).
    flat = (Mode.of({"fragment": {**pixel, "JACOBIAN_DERIVATIVES": "1"} if pixel else ()}, needs=("patch_info",))
            if adaptive and draw == "hybrid" else None)
    return Mode.of({"vertex": ("DISPLACEMENT",), "tessellation_control": adaptive,
                    "tessellation_evaluation": {**pixel, "SPACING": SPACINGS[spacing]},
                    "fragment": tuple(pixel)},
                   needs=("patch_info",) if adaptive else (), tessellates=True, flat=flat)


# Fixed levels have no per-patch flags to classify by: they always draw every patch tessellated.
MODES = {key: _mode(*key) for key in itertools.product(("fixed", "adaptive"), ("vertex", "pixel"), SPACINGS,
                                                        ("hybrid", "tessellated"))
         if key[0] == "adaptive" or key[3] == "tessellated"}


def mode(scene: Scene) -> Mode:
    d = scene.displacement
    return MODES[d.levels, d.normals, d.spacing, d.draw if d.levels == "adaptive" else "tessellated"]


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
    """Per-patch flags for adaptive levels (vkd20/relief/adaptive.py), from the map as uploaded."""
    from vkd20.relief.adaptive import patch_info as flags

    return flags(mesh.positions, mesh.uvs, height_texels(scene))


# ---- drawing: the renderer asks the effect that tessellates for these (vkd20.effects.Tessellation) ----
def subdivide(scene: Scene) -> int:
    return scene.displacement.subdivide


def tess_levels(scene: Scene, top: float, warnings: list[str]) -> tuple[float, float]:
    """The fixed inner/outer levels, clamped to [1, maxTessellationGenerationLevel] with a warning."""
    out = []
    for key in ("inner", "outer"):
        v = getattr(scene.displacement, key)
        c = min(max(v, 1.0), top)
        if c != v:
            warnings.append(f"displacement.{key} = {v:g} is outside [1, {top:g}]; clamped to {c:g}")
        out.append(c)
    return out[0], out[1]


def adaptive_levels(scene: Scene, mesh, info, mats: dict, top: float, geometry=None):
    """(inner (F,), outer (F, 3)) of every patch as d20.tesc sets them for this scene (vkd20.relief.adaptive)."""
    from vkd20.relief.adaptive import levels

    d = scene.displacement
    return levels(mesh.positions, mesh.normals, info, mats, scene.size, d.pixels_per_segment, top,
                  scene.camera.eye, d.scale, scene.camera.near, geometry)


def work(scene: Scene, mesh, levels: tuple[float, float], info, mats: dict, top: float,
         budget: int, geometry=None) -> tuple[np.ndarray, np.ndarray]:
    """Triangles and TES vertices per patch, predicted from the tessellator's counts (adaptive levels
    mirrored from d20.tesc; geometry: the mesh's cached vkd20.relief.adaptive.PatchGeometry); refuses a frame
    above the budget before anything is drawn."""
    from vkd20.errors import UserError
    from vkd20.relief.tessellator import triangle_count, vertex_count

    d = scene.displacement
    if info is None:
        tris = np.full(mesh.face_count, triangle_count(levels[0], levels[1], d.spacing), np.int64)
        verts = np.full(mesh.face_count, vertex_count(levels[0], levels[1], d.spacing), np.int64)
        how = f"at inner {levels[0]:g} / outer {levels[1]:g}"
    else:
        inner, outer = adaptive_levels(scene, mesh, info, mats, top, geometry)
        tris, verts = _counts(inner, outer, d.spacing)
        how = f"adaptive at {d.pixels_per_segment:g} pixels per segment"
    total = int(tris.sum())
    if total > budget:
        raise UserError(f"displacement would generate {total:,} triangles ({mesh.face_count:,} patches, {how}), "
                        f"above the budget of {budget:,}: lower displacement.inner and "
                        "displacement.outer (or raise displacement.pixels_per_segment), use a coarser mesh "
                        "or displacement.subdivide, or leave displacement out of effects")
    return tris, verts


@functools.cache
def _unit_counts(spacing: str) -> tuple[int, int]:
    """Triangles and TES vertices of one patch at levels 1/1 (fractional_even spacing makes that 2/2)."""
    from vkd20.relief.adaptive import counts

    t, v = counts(np.ones(1, np.float32), np.ones((1, 3), np.float32), spacing)
    return int(t[0]), int(v[0])


def _counts(inner: np.ndarray, outer: np.ndarray, spacing: str) -> tuple[np.ndarray, np.ndarray]:
    """The tessellator's counts per patch, evaluated once for all the patches at levels 1/1 (most visible
    ones) and not at all for the discarded ones (0)."""
    from vkd20.relief.adaptive import counts

    tris = np.zeros(len(inner), np.int64)
    verts = np.zeros(len(inner), np.int64)
    ones = (inner == 1) & (outer == 1).all(axis=1)
    rest = (inner > 0) & ~ones
    if ones.any():
        tris[ones], verts[ones] = _unit_counts(spacing)
    if rest.any():
        tris[rest], verts[rest] = counts(inner[rest], outer[rest], spacing)
    return tris, verts


def describe(scene: Scene, levels: tuple[float, float], patches: int, tris: int, verts: int,
             per_draw: int) -> dict:
    """The sidecar's "tessellation" entry."""
    d = scene.displacement
    return {"levels": d.levels, "inner": levels[0], "outer": levels[1], "spacing": d.spacing,
            "subdivide": d.subdivide, "normals": d.normals, "patches": patches, "predicted_triangles": tris,
            "predicted_tes_vertices": verts, "patches_per_draw": per_draw,     # after the lavapipe cap
            "draw": d.draw if d.levels == "adaptive" else "tessellated"}


EFFECT = Effect(
    name="displacement", perspective_only=True, order=50,
    binding=BindingSpec(4, "displacement_map", "sampler2D", ("tessellation_evaluation", "fragment")),
    keys={"textures.displacement": ("numberline_df_inv.png", string_check)},
    section=(Displacement, CHECKS), lengths=("scale",),
    modes=tuple(MODES.values()), mode=mode,
    load=load, source_paths=paths, features=lambda scene: frozenset({"tessellationShader"}),
    specialization=specialization, texture_variant=texture_variant, sampler=sampler, patch_info=patch_info,
    unused=unused,
    uniforms={"tess": lambda scene, frame: (*frame["tess_levels"], scene.displacement.scale,
                                            scene.displacement.normal_step),
              "disp_kernel": lambda scene, frame: (float(scene.displacement.kernel_radius), scene.displacement.sigma,
                                                   float(SAMPLINGS.index(scene.displacement.sampling)), 0.0),
              "viewport.z": lambda scene, frame: scene.displacement.pixels_per_segment},
    tessellation=Tessellation(subdivide=subdivide, levels=tess_levels, work=work, describe=describe,
                              patches_per_draw=lambda scene: scene.displacement.patches_per_draw))

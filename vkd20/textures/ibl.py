"""Image-based lighting tables for glTF's metallic-roughness BRDF, computed in numpy (the `ibl` and `pbr`
effects; kept in the disk cache with the other derived textures):

- prefiltered(): the environment's cube convolved with the GGX lobe, one mip level per roughness (level m
  of L: perceptual roughness m / (L - 1)), around the mirror direction with n = v = r (Karis 2013's split
  sum). Importance-sampled (Hammersley points through the GGX distribution), each sample read from the
  source mip whose texel's solid angle matches the sample's (filtered importance sampling, Krivanek and
  Colbert 2008): a bright texel then spreads over the samples near it instead of a few fireflies.
- irradiance_sh(): the cosine-convolved environment as 9 spherical-harmonic coefficients (Ramamoorthi and
  Hanrahan 2001), divided by pi, so a Lambertian surface's radiance is albedo times their sum at n.
- dfg_lut(): the split sum's (A, B): F0 A + B is the directional albedo of the GGX specular lobe with
  Smith height-correlated visibility and Schlick's Fresnel (A + B at F0 = 1), per (n.v, roughness); the
  shader's multiple-scattering compensation (Fdez-Aguera 2019) is built from it.

Directions follow the Vulkan specification's cube face table (vkd20/assets/cubes.py).
"""

from __future__ import annotations

import numpy as np

from vkd20.assets.cubes import face_directions, select_face

SH_BANDS = (np.pi, 2 * np.pi / 3, 2 * np.pi / 3, 2 * np.pi / 3, np.pi / 4, np.pi / 4, np.pi / 4, np.pi / 4, np.pi / 4)


# ---- sampling helpers ---------------------------------------------------------------------------------
def hammersley(n: int) -> np.ndarray:
    """(n, 2) low-discrepancy points in [0, 1)^2: i / n and the radical inverse of i in base 2."""
    i = np.arange(n, dtype=np.uint32)
    b = i.copy()
    b = ((b << 16) | (b >> 16)) & 0xFFFFFFFF
    b = ((b & 0x55555555) << 1) | ((b & 0xAAAAAAAA) >> 1)
    b = ((b & 0x33333333) << 2) | ((b & 0xCCCCCCCC) >> 2)
    b = ((b & 0x0F0F0F0F) << 4) | ((b & 0xF0F0F0F0) >> 4)
    b = ((b & 0x00FF00FF) << 8) | ((b & 0xFF00FF00) >> 8)
    return np.stack([(i + 0.5) / n, b.astype(np.float64) / 2**32], axis=1)


def ggx_half_vectors(points: np.ndarray, alpha: float) -> np.ndarray:
    """(n, 3) half vectors in the tangent frame (z = the normal), distributed as D(h) (h.n)."""
    phi = 2 * np.pi * points[:, 0]
    cos_t = np.sqrt((1 - points[:, 1]) / (1 + (alpha * alpha - 1) * points[:, 1]))
    sin_t = np.sqrt(np.maximum(0.0, 1 - cos_t * cos_t))
    return np.stack([sin_t * np.cos(phi), sin_t * np.sin(phi), cos_t], axis=1)


def ggx_d(n_dot_h: np.ndarray, alpha: float) -> np.ndarray:
    """Trowbridge-Reitz (GGX) distribution, glTF 2.0 Appendix B (alpha = roughness^2)."""
    a2 = alpha * alpha
    d = n_dot_h * n_dot_h * (a2 - 1) + 1
    return a2 / (np.pi * d * d)


def smith_correlated(n_dot_v: np.ndarray, n_dot_l: np.ndarray, alpha: float) -> np.ndarray:
    """Smith's height-correlated visibility V = G / (4 n.l n.v), glTF 2.0 Appendix B."""
    a2 = alpha * alpha
    gv = n_dot_l * np.sqrt(n_dot_v * n_dot_v * (1 - a2) + a2)
    gl = n_dot_v * np.sqrt(n_dot_l * n_dot_l * (1 - a2) + a2)
    s = gv + gl
    return np.where(s > 0, 0.5 / np.where(s > 0, s, 1.0), 0.0)


def _frames(n: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Tangent and bitangent of unit normals (N, 3) (any frame: the lobe is symmetric about n)."""
    up = np.where(np.abs(n[:, 2:3]) < 0.999, [[0.0, 0.0, 1.0]], [[1.0, 0.0, 0.0]])
    t = np.cross(up, n)
    t /= np.linalg.norm(t, axis=1, keepdims=True)
    return t, np.cross(n, t)


def texel_solid_angles(size: int) -> np.ndarray:
    """(size, size) solid angle of each texel of a cube face (sums to 4 pi over six faces)."""
    e = np.linspace(-1.0, 1.0, size + 1)
    def corner(x, y):       # the solid angle of the face rectangle from the centre to (x, y)
        return np.arctan2(x * y, np.sqrt(x * x + y * y + 1))
    x, y = np.meshgrid(e, e)
    a = corner(x, y)
    return a[1:, 1:] - a[:-1, 1:] - a[1:, :-1] + a[:-1, :-1]


def box_pyramid(faces: np.ndarray, dtype=np.float64) -> list[np.ndarray]:
    """The cube's mip levels (6, s, s, c) by 2x2 means of linear radiance, down to 1 texel a face (as a linear
    blit halves an even side): float64 for the prefilter's sums, float32 for an upload (envmap's HDR cube)."""
    levels = [np.asarray(faces, dtype)]
    while levels[-1].shape[1] > 1:
        f = levels[-1]
        s = f.shape[1] // 2
        levels.append(f.reshape(6, s, 2, s, 2, -1).mean(axis=(2, 4)))
    return levels


def sample_cube(levels: list[np.ndarray], dirs: np.ndarray, lod: np.ndarray | float = 0.0) -> np.ndarray:
    """Trilinear reads of the pyramid at directions (N, 3) and fractional levels: bilinear within a face
    (clamped at its edges), linear between levels."""
    dirs = np.asarray(dirs, np.float64)
    face, s, t = select_face(dirs)
    lod = np.clip(np.broadcast_to(np.asarray(lod, np.float64), face.shape), 0, len(levels) - 1)
    lo = np.floor(lod).astype(int)
    frac = (lod - lo)[..., None]
    out = np.zeros(dirs.shape[:-1] + (levels[0].shape[-1],))
    for level in np.unique(np.concatenate([lo.ravel(), np.minimum(lo + 1, len(levels) - 1).ravel()])):
        img = levels[level]
        size = img.shape[1]
        for which, weight in ((lo == level, 1 - frac), (np.minimum(lo + 1, len(levels) - 1) == level, frac)):
            if not which.any():
                continue
            x = np.clip(s[which] * size - 0.5, 0, size - 1)
            y = np.clip(t[which] * size - 0.5, 0, size - 1)
            x0, y0 = np.floor(x).astype(int), np.floor(y).astype(int)
            x1, y1 = np.minimum(x0 + 1, size - 1), np.minimum(y0 + 1, size - 1)
            fx, fy = (x - x0)[:, None], (y - y0)[:, None]
            f = face[which]
            v = ((img[f, y0, x0] * (1 - fx) + img[f, y0, x1] * fx) * (1 - fy)
                 + (img[f, y1, x0] * (1 - fx) + img[f, y1, x1] * fx) * fy)
            out[which] += weight[which] * v
    return out


# ---- the tables ---------------------------------------------------------------------------------------
def prefiltered(faces: np.ndarray, size: int = 64, samples: int = 96) -> list[np.ndarray]:
    """The GGX-prefiltered mip chain (levels of (6, s, s, 3), s = size, size/2, ..., 1) of linear cube
    faces (6, n, n, 3); level m of L is roughness m / (L - 1) (level 0 the mirror: the source resampled)."""
    source = box_pyramid(faces)
    base = source[0].shape[1]
    count = int(np.log2(size)) + 1
    points = hammersley(samples)
    texel = 4 * np.pi / (6 * base * base)                   # a source texel's mean solid angle
    out = []
    for m in range(count):
        s = size >> m
        dirs = np.stack([face_directions(f, s) for f in range(6)])
        dirs = dirs / np.linalg.norm(dirs, axis=-1, keepdims=True)
        n = dirs.reshape(-1, 3)
        roughness = m / (count - 1)
        if m == 0:
            src = source[int(np.log2(base // size))] if base >= size else source[0]
            out.append(sample_cube([src], n).reshape(6, s, s, -1))
            continue
        alpha = roughness * roughness
        h_local = ggx_half_vectors(points, alpha)
        t, b = _frames(n)
        acc = np.zeros((len(n), faces.shape[-1]))
        weight = np.zeros(len(n))
        for k in range(samples):
            h = t * h_local[k, 0] + b * h_local[k, 1] + n * h_local[k, 2]
            v_dot_h = np.sum(n * h, axis=1)
            l_dir = 2 * v_dot_h[:, None] * h - n
            n_dot_l = np.sum(n * l_dir, axis=1)
            ok = n_dot_l > 0
            if not ok.any():
                continue
            pdf = ggx_d(h_local[k, 2], alpha) / 4           # D (n.h) / (4 v.h), with n = v: n.h = v.h
            lod = np.clip(0.5 * np.log2(1.0 / (samples * pdf * texel)) + 1.0, 0, len(source) - 1)
            acc[ok] += sample_cube(source, l_dir[ok], lod) * n_dot_l[ok, None]
            weight[ok] += n_dot_l[ok]
        out.append((acc / np.maximum(weight, 1e-12)[:, None]).reshape(6, s, s, -1))
    return out


def sh_basis(d: np.ndarray) -> np.ndarray:
    """(..., 9) real spherical harmonics of bands 0..2 at unit directions (..., 3)."""
    x, y, z = d[..., 0], d[..., 1], d[..., 2]
    return np.stack([np.full_like(x, 0.282095), 0.488603 * y, 0.488603 * z, 0.488603 * x, 1.092548 * x * y,
                     1.092548 * y * z, 0.315392 * (3 * z * z - 1), 1.092548 * x * z, 0.546274 * (x * x - y * y)],
                    axis=-1)


def irradiance_sh(faces: np.ndarray, size: int = 32) -> np.ndarray:
    """(9, 3): coefficients c with sum_k c_k Y_k(n) = E(n) / pi, the irradiance over pi, of linear faces."""
    pyramid = box_pyramid(faces)
    src = next((lv for lv in pyramid if lv.shape[1] <= size), pyramid[-1])
    s = src.shape[1]
    dirs = np.stack([face_directions(f, s) for f in range(6)])
    dirs = dirs / np.linalg.norm(dirs, axis=-1, keepdims=True)
    weight = np.broadcast_to(texel_solid_angles(s), (6, s, s))
    basis = sh_basis(dirs)                                   # (6, s, s, 9)
    radiance = np.einsum("fijk,fijc,fij->kc", basis, src[..., :3], weight)
    return radiance * np.asarray(SH_BANDS)[:, None] / np.pi


def dfg_lut(size: int = 32, samples: int = 512) -> np.ndarray:
    """(size, size, 2): row j roughness (j + 0.5) / size, column i n.v = (i + 0.5) / size: (A, B) with
    F0 A + B the GGX lobe's directional albedo (Smith height-correlated, Schlick Fresnel)."""
    points = hammersley(samples)
    out = np.zeros((size, size, 2))
    n_dot_v = (np.arange(size) + 0.5) / size
    v = np.stack([np.sqrt(1 - n_dot_v**2), np.zeros(size), n_dot_v], axis=1)
    for j in range(size):
        roughness = (j + 0.5) / size
        alpha = roughness * roughness
        h = ggx_half_vectors(points, alpha)                         # (S, 3)
        v_dot_h = v @ h.T                                            # (size, S)
        l_z = 2 * v_dot_h * h[None, :, 2] - v[:, 2:3]
        ok = (l_z > 0) & (v_dot_h > 0)
        vis = smith_correlated(n_dot_v[:, None], np.maximum(l_z, 0), alpha)
        g = np.where(ok, vis * 4 * np.maximum(l_z, 0) * v_dot_h / h[None, :, 2], 0.0)
        fc = (1 - np.clip(v_dot_h, 0, 1)) ** 5
        out[j, :, 0] = np.mean(g * (1 - fc), axis=1)
        out[j, :, 1] = np.mean(g * fc, axis=1)
    return out

"""The displaced die as it would be if tessellated infinitely finely: a ray-marched height field in numpy.

For one face of a mesh, the surface is S(b) = P(b) + s h(uv(b)) N: P the flat face at barycentrics b,
N its unit normal, s the displacement scale and h the bilinear (clamp-to-edge) interpolation of the map
as the sampler reads it. A pixel ray is marched from where it enters the slab between the face plane and
the plane s*max(h) away, in steps of a quarter texel of the map, to the first sign change of
g(t) = (X(t) - A).N - s h(uv(X(t))), then bisected to float64 precision: the exact first hit.
"""

from __future__ import annotations

import numpy as np


def bilinear_height(height: np.ndarray, uv: np.ndarray) -> np.ndarray:
    """height (H, W) in [0, 1], row 0 at v = 0 (as uploaded); uv (..., 2)."""
    h, w = height.shape
    x = uv[..., 0] * w - 0.5
    y = uv[..., 1] * h - 0.5
    x0, y0 = np.floor(x).astype(np.int64), np.floor(y).astype(np.int64)
    fx, fy = x - x0, y - y0

    def at(yy, xx):
        return height[np.clip(yy, 0, h - 1), np.clip(xx, 0, w - 1)]
    return ((1 - fx) * (1 - fy) * at(y0, x0) + fx * (1 - fy) * at(y0, x0 + 1)
            + (1 - fx) * fy * at(y0 + 1, x0) + fx * fy * at(y0 + 1, x0 + 1))


class Face:
    """One triangle of a mesh with its UVs, the map and the scale: the exact displaced surface over it."""

    def __init__(self, positions: np.ndarray, uvs: np.ndarray, height: np.ndarray, scale: float):
        self.p = np.asarray(positions, dtype=np.float64)     # (3, 3) corners A, B, C
        self.uv = np.asarray(uvs, dtype=np.float64)          # (3, 2)
        self.height, self.scale = height, float(scale)
        e1, e2 = self.p[1] - self.p[0], self.p[2] - self.p[0]
        n = np.cross(e1, e2)
        self.n = n / np.linalg.norm(n)
        # Barycentric coordinates of a point in the plane: solve [e1 e2] (b1, b2) = q - A (least squares).
        self.basis = np.linalg.pinv(np.stack([e1, e2], axis=1))              # (2, 3)
        t1, t2 = self.uv[1] - self.uv[0], self.uv[2] - self.uv[0]
        det = t1[0] * t2[1] - t1[1] * t2[0]
        self.pu = (t2[1] * e1 - t1[1] * e2) / det            # d P / d u
        self.pv = (t1[0] * e2 - t2[0] * e1) / det            # d P / d v

    def _bary_uv(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        b12 = (x - self.p[0]) @ self.basis.T
        b = np.concatenate([1 - b12.sum(-1, keepdims=True), b12], axis=-1)
        return b, b @ self.uv

    def g(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        b, uv = self._bary_uv(x)
        return (x - self.p[0]) @ self.n - self.scale * bilinear_height(self.height, uv), b, uv

    def hit(self, origin: np.ndarray, direction: np.ndarray, step_texels: float = 0.25):
        """First hit of rays (N, 3) with the displaced face: (hit mask, t, world point, uv)."""
        o, d = np.asarray(origin, float), np.asarray(direction, float)
        dn = d @ self.n
        lo_z, hi_z = min(0.0, self.scale * self.height.max()), max(0.0, self.scale * self.height.max())
        with np.errstate(divide="ignore", invalid="ignore"):
            ta = ((hi_z - (o - self.p[0]) @ self.n) / dn)
            tb = ((lo_z - (o - self.p[0]) @ self.n) / dn)
        t0 = np.maximum(np.minimum(ta, tb), 0.0)
        t1 = np.maximum(ta, tb)
        ok = np.isfinite(t0) & np.isfinite(t1) & (t1 > t0)
        texels_per_unit = np.linalg.norm(np.array(self.height.shape[::-1]) / np.linalg.norm(
            [np.linalg.norm(self.pu), np.linalg.norm(self.pv)]))
        par = np.linalg.norm(d - dn[:, None] * self.n, axis=1)
        dt = step_texels / texels_per_unit / np.maximum(par, 1e-3)
        dt = np.minimum(dt, np.abs(self.scale) / 64 / np.maximum(np.abs(dn), 1e-6))   # and in height
        n_steps = np.where(ok, np.ceil((t1 - t0) / dt), 0).astype(np.int64)
        t_lo = t0.copy()
        t_hi = t0.copy()
        prev, _, _ = self.g(o + t0[:, None] * d)
        found = ok & (prev <= 0)            # entering exactly on the surface (the map is 0 there): hit at t0
        for k in range(1, int(n_steps.max(initial=0)) + 1):
            live = ok & ~found & (k <= n_steps)
            if not live.any():
                break
            idx = np.flatnonzero(live)
            t = np.minimum(t0[idx] + k * dt[idx], t1[idx])
            cur, _, _ = self.g(o[idx] + t[:, None] * d[idx])
            crossed = (cur <= 0) & (prev[idx] > 0)
            hit_idx = idx[crossed]
            found[hit_idx] = True
            t_hi[hit_idx] = t[crossed]
            t_lo[hit_idx] = t[crossed] - dt[hit_idx]
            prev[idx] = cur
        for _ in range(50):                                     # bisection to float64 precision
            tm = 0.5 * (t_lo + t_hi)
            gm, _, _ = self.g(o + tm[:, None] * d)
            below = gm <= 0
            t_hi = np.where(found & below, tm, t_hi)
            t_lo = np.where(found & ~below, tm, t_lo)
        x = o + t_hi[:, None] * d
        _, b, uv = self.g(x)
        inside = found & (b.min(axis=1) >= 0)
        return inside, t_hi, x, uv

    def normal(self, uv: np.ndarray, step_texels: float = 1.0) -> np.ndarray:
        """Unit normal of the displaced surface at uv, from central differences of the map one texel apart
        (the bilinear map's gradient, smoothed over the texel, as the pixel-normal shader takes it)."""
        h, w = self.height.shape
        du, dv = step_texels / w, step_texels / h
        hu = (bilinear_height(self.height, uv + [du, 0]) - bilinear_height(self.height, uv - [du, 0])) / (2 * du)
        hv = (bilinear_height(self.height, uv + [0, dv]) - bilinear_height(self.height, uv - [0, dv])) / (2 * dv)
        su = self.pu + self.scale * hu[:, None] * self.n
        sv = self.pv + self.scale * hv[:, None] * self.n
        m = np.cross(su, sv)
        m /= np.linalg.norm(m, axis=1, keepdims=True)
        return np.where((m @ self.n)[:, None] < 0, -m, m)

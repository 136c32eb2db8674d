"""Tangent frames from UV deltas (lab 3.3), with the erratum fixed and the hard cases made safe.

The lab's eqs. (5)-(7) define r = 1/det and then divide by r, i.e. multiply by det: the direction
survives normalisation (det^2 > 0) but the magnitude is off by det^2, so no degeneracy test can be
built on it. Here t = (dv2*e1 - dv1*e2)/det and b = (du1*e2 - du2*e1)/det, as derived from
[e1 e2] = [t b] [[du1 du2], [dv1 dv2]].
"""

from __future__ import annotations

import numpy as np

# A UV triangle whose sine of the angle between its UV edges is below this carries no usable direction.
UV_DEGENERATE_SINE = 1e-7
# A tangent within this (relative) length of the normal's line is treated as parallel to it.
PARALLEL_TOLERANCE = 1e-6


def orthonormal_basis(n: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Duff et al. 2017, "Building an Orthonormal Basis, Revisited": branchless, stable at n.z = -1."""
    n = np.asarray(n, dtype=np.float64)
    sign = np.copysign(1.0, n[2])
    a = -1.0 / (sign + n[2])
    b = n[0] * n[1] * a
    b1 = np.array([1.0 + sign * n[0] * n[0] * a, sign * b, -sign * n[0]])
    b2 = np.array([b, sign + n[1] * n[1] * a, -n[1]])
    return b1, b2


def uv_jacobian(p: np.ndarray, uv: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(dP/du, dP/dv) of one triangle, unnormalised: the solution of [e1 e2] = [t b] [[du1 du2], [dv1 dv2]],
    t = (dv2 e1 - dv1 e2) / det and b = (du1 e2 - du2 e1) / det with det = du1 dv2 - dv1 du2. The lab's
    eqs. (5)-(7) define r = 1 / det and then divide by r, which multiplies by det: the direction survives
    (off by det^2 > 0), the length does not. Inf/NaN for a degenerate UV triangle (tangent_frame guards)."""
    p = np.asarray(p, dtype=np.float64)
    uv = np.asarray(uv, dtype=np.float64)
    e1, e2 = p[1] - p[0], p[2] - p[0]
    (du1, dv1), (du2, dv2) = uv[1] - uv[0], uv[2] - uv[0]
    det = du1 * dv2 - dv1 * du2
    with np.errstate(divide="ignore", invalid="ignore"):
        return (dv2 * e1 - dv1 * e2) / det, (du1 * e2 - du2 * e1) / det


def tangent_frame(p: np.ndarray, uv: np.ndarray, n: np.ndarray | None = None) -> tuple[np.ndarray, float]:
    """Unit tangent (orthogonal to n) and handedness w = +-1 for one triangle.

    p: 3 x 3 corner positions; uv: 3 x 2 corner UVs; n: unit normal (defaults to the geometric normal).
    The bitangent is w * cross(n, t). Never NaN; never parallel to n.
    """
    p = np.asarray(p, dtype=np.float64)
    uv = np.asarray(uv, dtype=np.float64)
    e1, e2 = p[1] - p[0], p[2] - p[0]
    if n is None:
        c = np.cross(e1, e2)
        length = np.linalg.norm(c)
        n = c / length if length > 0 and np.isfinite(length) else np.array([0.0, 0.0, 1.0])
    n = np.asarray(n, dtype=np.float64)
    n = n / np.linalg.norm(n)
    (du1, dv1), (du2, dv2) = uv[1] - uv[0], uv[2] - uv[0]
    det = du1 * dv2 - dv1 * du2
    f1, f2 = np.hypot(du1, dv1), np.hypot(du2, dv2)
    if f1 > 0 and f2 > 0 and abs(det) > UV_DEGENERATE_SINE * f1 * f2:
        t, b = uv_jacobian(p, uv)
        t_perp = t - n * np.dot(n, t)
        scale = max(np.linalg.norm(t), np.linalg.norm(b))
        if np.linalg.norm(t_perp) > PARALLEL_TOLERANCE * scale and np.all(np.isfinite(t_perp)):
            t_unit = t_perp / np.linalg.norm(t_perp)
            w = 1.0 if np.dot(np.cross(n, t_unit), b) >= 0 else -1.0
            return t_unit, w
    t_unit, _ = orthonormal_basis(n)
    return t_unit, 1.0


def _unit(v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    length = np.linalg.norm(v, axis=-1)
    with np.errstate(divide="ignore", invalid="ignore"):
        return v / length[..., None], length


def orthonormal_bases(n: np.ndarray) -> np.ndarray:
    """orthonormal_basis for many unit normals (N, 3): the first basis vector of each."""
    sign = np.where(n[:, 2] >= 0, 1.0, -1.0)
    a = -1.0 / (sign + n[:, 2])
    b = n[:, 0] * n[:, 1] * a
    return np.stack([1.0 + sign * n[:, 0] ** 2 * a, sign * b, -sign * n[:, 0]], axis=1)


def tangent_frames(p: np.ndarray, uv: np.ndarray, n: np.ndarray) -> np.ndarray:
    """tangent_frame for F triangles at once: p (F, 3, 3), uv (F, 3, 2), n (F, 3) -> (F, 4) tangent + w.

    The same rules, branch for branch, as the one-triangle version (a test keeps them equal), in numpy:
    a million triangles take about a second instead of a minute.
    """
    p = np.asarray(p, dtype=np.float64)
    uv = np.asarray(uv, dtype=np.float64)
    n, _ = _unit(np.asarray(n, dtype=np.float64))
    e1, e2 = p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]
    d1, d2 = uv[:, 1] - uv[:, 0], uv[:, 2] - uv[:, 0]
    du1, dv1, du2, dv2 = d1[:, 0:1], d1[:, 1:2], d2[:, 0:1], d2[:, 1:2]
    det = (du1 * dv2 - dv1 * du2)[:, 0]
    f1, f2 = np.hypot(d1[:, 0], d1[:, 1]), np.hypot(d2[:, 0], d2[:, 1])
    usable = (f1 > 0) & (f2 > 0) & (np.abs(det) > UV_DEGENERATE_SINE * f1 * f2)
    safe = np.where(usable, det, 1.0)[:, None]
    with np.errstate(over="ignore", invalid="ignore"):
        t = (dv2 * e1 - dv1 * e2) / safe
        b = (du1 * e2 - du2 * e1) / safe
        t_perp = t - n * np.einsum("ij,ij->i", n, t)[:, None]
        scale = np.maximum(np.linalg.norm(t, axis=1), np.linalg.norm(b, axis=1))
        t_unit, perp_len = _unit(t_perp)
        usable &= (perp_len > PARALLEL_TOLERANCE * scale) & np.isfinite(t_perp).all(axis=1)
        w = np.where(np.einsum("ij,ij->i", np.cross(n, t_unit), b) >= 0, 1.0, -1.0)
    out = np.empty((len(p), 4))
    out[:, :3] = np.where(usable[:, None], t_unit, orthonormal_bases(n))
    out[:, 3] = np.where(usable, w, 1.0)
    return out

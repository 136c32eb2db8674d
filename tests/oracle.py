"""Analytic references in numpy: ray casting triangle meshes through the sidecar's matrices (pixel_rays, raycast and
interior live in vkd20/studies/light_reference.py, whose reference renderer casts the same rays), projections,
polygons, sRGB and the cube-face table."""

from __future__ import annotations

import numpy as np

from vkd20.studies.light_reference import interior, pixel_rays, raycast  # noqa: F401 - the tests' oracle


def project(points: np.ndarray, sidecar: dict) -> np.ndarray:
    """World points (N, 3) -> pixel coordinates (N, 2), x right, y down from the top-left corner."""
    w, h = sidecar["size"]
    m = sidecar["matrices"]
    pv = np.array(m["projection"]) @ np.array(m["view"]) @ np.array(m["model"])
    clip = np.c_[points, np.ones(len(points))] @ pv.T
    ndc = clip[:, :2] / clip[:, 3:4]
    return np.stack([(ndc[:, 0] + 1) / 2 * w, (ndc[:, 1] + 1) / 2 * h], axis=1)


def _cross2(a, b) -> float:
    return a[0] * b[1] - a[1] * b[0]


def convex_hull(pts: np.ndarray) -> np.ndarray:
    """Andrew's monotone chain; counter-clockwise in a y-down frame is irrelevant for filling."""
    p = sorted(map(tuple, pts))
    def half(seq):
        out = []
        for q in seq:
            while len(out) >= 2 and _cross2(np.subtract(out[-1], out[-2]), np.subtract(q, out[-2])) <= 0:
                out.pop()
            out.append(q)
        return out
    lower, upper = half(p), half(reversed(p))
    return np.array(lower[:-1] + upper[:-1])


def polygon_mask(poly: np.ndarray, w: int, h: int, erode: float = 0.0) -> np.ndarray:
    """Pixel centres inside a convex polygon (optionally at least `erode` pixels inside)."""
    ys, xs = np.mgrid[0:h, 0:w] + 0.5
    inside = np.ones((h, w), bool)
    n = len(poly)
    area = 0.5 * sum(poly[i][0] * poly[(i + 1) % n][1] - poly[(i + 1) % n][0] * poly[i][1] for i in range(n))
    s = 1.0 if area > 0 else -1.0
    for i in range(n):
        a, b = poly[i], poly[(i + 1) % n]
        e = b - a
        cross = s * (e[0] * (ys - a[1]) - e[1] * (xs - a[0]))
        inside &= cross / np.hypot(*e) >= erode
    return inside


def srgb_encode(x):
    x = np.clip(x, 0, 1)
    return np.where(x <= 0.0031308, 12.92 * x, 1.055 * np.power(x, 1 / 2.4) - 0.055)


# The Vulkan specification's cube map face selection table ("Cube Map Face Selection"), written out row by
# row as the spec prints it, independently of vkd20/assets/cubes.py (which a test checks against this):
# face: (major axis, its sign, (sc axis, sign), (tc axis, sign)); s = (sc/|ma| + 1)/2, t = (tc/|ma| + 1)/2.
SPEC_CUBE_TABLE = {
    0: (0, +1, (2, -1), (1, -1)),   # +rx: sc = -rz, tc = -ry
    1: (0, -1, (2, +1), (1, -1)),   # -rx: sc = +rz, tc = -ry
    2: (1, +1, (0, +1), (2, +1)),   # +ry: sc = +rx, tc = +rz
    3: (1, -1, (0, +1), (2, -1)),   # -ry: sc = +rx, tc = -rz
    4: (2, +1, (0, +1), (1, -1)),   # +rz: sc = +rx, tc = -ry
    5: (2, -1, (0, -1), (1, -1)),   # -rz: sc = -rx, tc = -ry
}


def cube_select(r):
    """(face, s, t) for directions (..., 3); a tie goes to the earlier axis (x, then y, then z)."""
    r = np.asarray(r, dtype=np.float64)
    axis = np.argmax(np.abs(r), axis=-1)
    major = np.take_along_axis(r, axis[..., None], -1)[..., 0]
    face = 2 * axis + (major < 0)
    s = np.empty(face.shape)
    t = np.empty(face.shape)
    for f, (_, _, (sa, ss), (ta, ts)) in SPEC_CUBE_TABLE.items():
        sel = face == f
        ma = np.abs(major[sel])
        s[sel] = 0.5 * (ss * r[..., sa][sel] / ma + 1)
        t[sel] = 0.5 * (ts * r[..., ta][sel] / ma + 1)
    return face, s, t


def cube_direction(face: int, sc, tc):
    """The direction on `face` whose (sc, tc), in [-1, 1], are given: the table read backwards."""
    axis, sign, (sa, ss), (ta, ts) = SPEC_CUBE_TABLE[face]
    sc, tc = np.broadcast_arrays(np.asarray(sc, dtype=np.float64), np.asarray(tc, dtype=np.float64))
    r = np.zeros(sc.shape + (3,))
    r[..., axis] = sign
    r[..., sa] = ss * sc
    r[..., ta] = ts * tc
    return r

"""Adaptive tessellation (displacement.levels = "adaptive"): what d20.tesc computes, mirrored in numpy.

Per patch, computed once at load from the (filtered) displacement map and the patch's UVs:
  edge flags  -- is the map non-zero anywhere along the edge? An edge shared by two patches gets the
                 OR of both sides, so both pick the same level and no crack can open;
  content     -- is the map non-zero anywhere inside the patch's UV footprint (its bounding box)?
Per frame, in the TCS: an edge's level is its on-screen length over pixels_per_segment (1 if unflagged),
the inner level the largest edge level if the patch has content (else 1). `levels()` repeats that
arithmetic in float32, which the renderer uses to predict the frame's work (tessellation budget, draw
grouping for lavapipe's 2^16-vertex limit) and the tests compare with the pipeline statistics.
"""

from __future__ import annotations

import numpy as np

EDGES = ((1, 2), (2, 0), (0, 1))        # outer level i: the edge opposite vertex i


def patch_info(positions: np.ndarray, uvs: np.ndarray, height: np.ndarray) -> np.ndarray:
    """(3F, 4) float32 per vertex (the same for a patch's three): edge flags x, y, z and content w.

    positions (3F, 3), uvs (3F, 2) with v up; height (H, W) with row 0 at v = 0 (as uploaded).
    """
    tri_p = positions.reshape(-1, 3, 3)
    tri_uv = uvs.reshape(-1, 3, 2)
    h, w = height.shape
    grown = dilated_nonzero(height)
    sat = summed_area(grown)

    def texel(uv):
        return (np.clip(np.floor(uv[..., 0] * w), 0, w - 1).astype(int),
                np.clip(np.floor(uv[..., 1] * h), 0, h - 1).astype(int))

    # Content: any non-zero texel in the UV bounding box (conservative: the box holds the triangle).
    x, y = texel(tri_uv)
    x0, x1, y0, y1 = x.min(1), x.max(1) + 1, y.min(1), y.max(1) + 1
    content = (sat[y1, x1] - sat[y0, x1] - sat[y1, x0] + sat[y0, x0]) > 0
    # Edges: sample every half texel along the edge in UV space.
    flags = np.zeros((len(tri_p), 3), bool)
    for e, (a, b) in enumerate(EDGES):
        ua, ub = tri_uv[:, a], tri_uv[:, b]
        steps = int(np.ceil(np.abs((ub - ua) * [w, h]).max() * 2)) + 2
        t = np.linspace(0.0, 1.0, steps)[None, :, None]
        sx, sy = texel(ua[:, None] * (1 - t) + ub[:, None] * t)
        flags[:, e] = grown[sy, sx].any(axis=1)
    flags = _share_edges(tri_p, flags)
    info = np.concatenate([flags, content[:, None]], axis=1).astype(np.float32)
    return np.repeat(info, 3, axis=0)


def dilated_nonzero(height: np.ndarray) -> np.ndarray:
    """Texels that are non-zero or next to one (8-neighbourhood): bilinear filtering reaches the
    neighbours of a non-zero texel."""
    nonzero = height > 0
    grown = nonzero.copy()
    grown[1:] |= nonzero[:-1]
    grown[:-1] |= nonzero[1:]
    row = grown.copy()
    grown[:, 1:] |= row[:, :-1]
    grown[:, :-1] |= row[:, 1:]
    return grown


def summed_area(mask: np.ndarray) -> np.ndarray:
    """(H+1, W+1) int32 summed-area table: sat[y, x] = mask[:y, :x].sum(). Along rows by cumsum (numpy's
    cumsum over the contiguous axis is several times faster than over axis 0), then down the rows by adding
    each row to the next, one vector add per row; rows without a set texel are skipped."""
    h, w = mask.shape
    sat = np.zeros((h + 1, w + 1), np.int32)
    rows = np.flatnonzero(mask.any(axis=1))            # an empty row's running sum is zero
    sat[rows + 1, 1:] = np.cumsum(mask[rows], axis=1, dtype=np.int32)
    for y in range(1, h):
        np.add(sat[y + 1], sat[y], out=sat[y + 1])
    return sat


def _share_edges(tri_p: np.ndarray, flags: np.ndarray) -> np.ndarray:
    """OR each edge's flag with that of every other patch edge with the same two end points."""
    ends = []
    for a, b in EDGES:
        pa, pb = tri_p[:, a], tri_p[:, b]
        ends.append(np.sort(np.stack([pa, pb], axis=1).view([("x", float), ("y", float), ("z", float)])
                            .reshape(-1, 2), axis=1).view(float).reshape(-1, 6))
    keys = np.concatenate(ends)                                # (3F, 6): edge e of patch f at e*F + f
    _, group = np.unique(keys, axis=0, return_inverse=True)
    group = group.ravel()
    shared = np.zeros(group.max() + 1, bool)
    np.logical_or.at(shared, group, flags.T.ravel())
    return shared[group].reshape(3, -1).T


def levels(positions: np.ndarray, normals: np.ndarray, info: np.ndarray, mats: dict[str, np.ndarray],
           size: tuple[int, int], pixels_per_segment: float, max_level: float, eye, scale: float,
           near: float) -> tuple[np.ndarray, np.ndarray]:
    """(inner (F,), outer (F, 3)) as d20.tesc computes them, in float32 and in the shader's order; a
    discarded (invisible) patch has all levels 0."""
    f32 = np.float32
    mvp = (mats["projection"].astype(f32) @ mats["view"].astype(f32)) @ mats["model"].astype(f32)
    p = positions.reshape(-1, 3, 3).astype(f32)
    n = normals.reshape(-1, 3, 3)[:, 0].astype(f32)
    n = n / np.linalg.norm(n, axis=1, keepdims=True)

    def to_clip(q):
        return (q.reshape(-1, 3) @ mvp[:, :3].T + mvp[:, 3]).reshape(q.shape[0], q.shape[1], 4)

    both = np.concatenate([to_clip(p), to_clip(p + n[:, None] * f32(scale))], axis=1)
    x, y, z, w = both[..., 0], both[..., 1], both[..., 2], both[..., 3]
    outside = ((x < -w).all(1) | (y < -w).all(1) | (x > w).all(1) | (y > w).all(1) | (z < 0).all(1)
               | (z > w).all(1))
    eye_obj = (np.linalg.inv(mats["model"]) @ np.array([*eye, 1.0]))[:3].astype(f32)
    if scale <= 0:
        outside |= np.einsum("fi,fi->f", n, eye_obj - p[:, 0]) < 0
    view_model = mats["view"].astype(f32) @ mats["model"].astype(f32)
    per_unit = f32(0.5) * f32(size[1]) * f32(abs(mats["projection"][1, 1]))
    seg = []
    for a, b in EDGES:
        mid = (p[:, a] + p[:, b]) * f32(0.5)
        z = -(mid @ view_model[:3, :3].T + view_model[:3, 3])[:, 2]
        z = np.maximum(z, f32(near))
        seg.append(np.linalg.norm(p[:, a] - p[:, b], axis=1) * per_unit / z)
    seg = np.clip(np.stack(seg, axis=1).astype(f32) / f32(pixels_per_segment), f32(1.0), f32(max_level))
    patch = info.reshape(-1, 3, 4)[:, 0]
    outer = np.where(patch[:, :3] > 0, seg, f32(1.0))
    inner = np.where(patch[:, 3] > 0, seg.max(axis=1), f32(1.0))
    outer[outside] = 0
    inner[outside] = 0
    return inner, outer


def counts(inner: np.ndarray, outer: np.ndarray, spacing: str) -> tuple[np.ndarray, np.ndarray]:
    """Triangles and TES vertices per patch from the tessellator's analytic counts (closed form)."""
    from vkd20.tessellator import counts as closed_form

    return closed_form(inner, outer, spacing)

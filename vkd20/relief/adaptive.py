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
    flags = share_edges(tri_p, flags)
    info = np.concatenate([flags, content[:, None]], axis=1).astype(np.float32)
    return np.repeat(info, 3, axis=0)


def flagged_patches(info: np.ndarray) -> np.ndarray:
    """(F,) bool: the patches with a flag (edge or content) in the (3F, 4) patch info. Only these can differ
    from their own undisplaced triangle at levels 1/1."""
    return info.reshape(-1, 3, 4)[:, 0].any(axis=1)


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


def share_edges(tri_p: np.ndarray, flags: np.ndarray) -> np.ndarray:
    """OR each edge's flag (F, 3), in EDGES order, with that of every other patch edge with the same two end
    points."""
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


class PatchGeometry:
    """What levels() needs of a mesh that does not change per frame (float32, as d20.tesc sees it): the
    patch corners, unit normals, edge lengths and mid-points. Built once per mesh and cached."""

    def __init__(self, positions: np.ndarray, normals: np.ndarray):
        f32 = np.float32
        self.p = positions.reshape(-1, 3, 3).astype(f32)
        corners = normals.reshape(-1, 3, 3).astype(f32)
        self.flat = (corners == corners[:, :1]).all(axis=(1, 2))    # a smooth mesh's patches have three
        self.all_flat = bool(self.flat.all())
        self.nc = corners / np.linalg.norm(corners, axis=2, keepdims=True)
        self.n = self.nc[:, 0]
        self.lengths = np.stack([np.linalg.norm(self.p[:, a] - self.p[:, b], axis=1) for a, b in EDGES], axis=1)
        self.mids = np.stack([(self.p[:, a] + self.p[:, b]) * f32(0.5) for a, b in EDGES], axis=1)
        corners = self.p.reshape(-1, 3).astype(np.float64)
        self.centre = (corners.min(axis=0) + corners.max(axis=0)) / 2
        self.radius = float(np.linalg.norm(corners - self.centre, axis=1).max())
        self.nbytes = sum(x.nbytes for x in (self.p, self.nc, self.lengths, self.mids))
        self._flags: tuple[np.ndarray, Flagged] | None = None

    def flagged(self, info: np.ndarray) -> Flagged:
        """The patches with a flag in this patch info, with what levels() reads of them (one entry: a frame
        asks with the same cached info as the last one)."""
        if self._flags is None or self._flags[0] is not info:     # (the info it pins: 48 bytes a patch)
            self._flags = (info, Flagged(self, info))
        return self._flags[1]


class Flagged:
    """The patches of a PatchGeometry with at least one flag (edge or content), in patch order: only these
    need their edges' sizes on screen. Per mesh and patch info; the rest of levels() is per frame."""

    def __init__(self, g: PatchGeometry, info: np.ndarray):
        patch = info.reshape(-1, 3, 4)[:, 0]
        self.index = np.flatnonzero(flagged_patches(info))
        self.lengths = g.lengths[self.index]
        self.mids = g.mids[self.index]
        self.edges = patch[self.index, :3] > 0
        self.content = patch[self.index, 3] > 0
        self.nbytes = sum(x.nbytes for x in (self.index, self.lengths, self.mids, self.edges, self.content))


def levels(positions: np.ndarray, normals: np.ndarray, info: np.ndarray, mats: dict[str, np.ndarray],
           size: tuple[int, int], pixels_per_segment: float, max_level: float, eye, scale: float,
           near: float, geometry: PatchGeometry | None = None) -> tuple[np.ndarray, np.ndarray]:
    """(inner (F,), outer (F, 3)) as d20.tesc computes them, in float32 and in the shader's order; a
    discarded (invisible) patch has all levels 0. geometry: the mesh's PatchGeometry, if cached."""
    f32 = np.float32
    g = geometry if geometry is not None else PatchGeometry(positions, normals)
    p = g.p
    mvp = (mats["projection"].astype(f32) @ mats["view"].astype(f32)) @ mats["model"].astype(f32)
    if _sphere_inside(g.centre, g.radius + abs(scale), mvp):      # all of the mesh in view (the default camera)
        outside = None
    else:
        outside = _outside(np.concatenate([p, p + g.nc * f32(scale)], axis=1), mvp)
    if scale <= 0:        # d20.tesc's invisible(): a flat patch by corner 0, a smooth one by all three
        eye_obj = (np.linalg.inv(mats["model"]) @ np.array([*eye, 1.0]))[:3].astype(f32)
        away = _facing_away(g, eye_obj)
        outside = away if outside is None else outside | away
    inner = np.ones(len(p), f32)
    outer = np.ones((len(p), 3), f32)
    fl = g.flagged(info)
    vis = slice(None) if outside is None else ~outside[fl.index]     # the flagged patches the TCS keeps
    keep = fl.index[vis]
    if len(keep):
        view_model = mats["view"].astype(f32) @ mats["model"].astype(f32)
        per_unit = f32(0.5) * f32(size[1]) * f32(abs(mats["projection"][1, 1]))
        mids = fl.mids[vis].reshape(-1, 3)
        z = -(mids @ view_model[:3, :3].T + view_model[:3, 3])[:, 2].reshape(-1, 3)
        seg = fl.lengths[vis] * per_unit / np.maximum(z, f32(near))
        seg = np.clip(seg.astype(f32) / f32(pixels_per_segment), f32(1.0), f32(max_level))
        outer[keep] = np.where(fl.edges[vis], seg, f32(1.0))
        inner[keep] = np.where(fl.content[vis], seg.max(axis=1), f32(1.0))
    if outside is not None:
        outer[outside] = 0
        inner[outside] = 0
    return inner, outer


def _facing_away(g: PatchGeometry, eye_obj: np.ndarray) -> np.ndarray:
    """An engraving's patch seen from behind its plane (d20.tesc's invisible()): by corner 0 for a flat
    patch, by all three corners for a smooth one; the same float32 arithmetic for the corners it reads."""
    if g.all_flat:
        return np.einsum("fi,fi->f", g.n, eye_obj - g.p[:, 0]) < 0
    away = np.einsum("fki,fki->fk", g.nc, eye_obj - g.p) < 0
    return np.where(g.flat, away[:, 0], away.all(axis=1))


def _sphere_inside(centre: np.ndarray, radius: float, mvp: np.ndarray) -> bool:
    """Whether the ball lies inside all six frustum planes (read from the rows of mvp), with a margin:
    then no patch in it is wholly beyond one plane (the frustum is convex) and the per-patch test is skipped."""
    m = mvp.astype(np.float64)
    planes = np.array([m[3] + m[0], m[3] + m[1], m[3] - m[0], m[3] - m[1], m[2], m[3] - m[2]])
    norm = np.linalg.norm(planes[:, :3], axis=1)
    # An infinite far plane (reversed depth: z_clip = near, a constant) has no normal: nothing is beyond it.
    flat = norm == 0
    dist = (planes[:, :3] @ centre + planes[:, 3]) / np.where(flat, 1.0, norm)
    return bool(np.where(flat, planes[:, 3] > 0, dist > radius * 1.001 + 1e-6).all())


def _outside(points: np.ndarray, mvp: np.ndarray) -> np.ndarray:
    """Per patch: are all its points (F, k, 3) beyond one plane of the view frustum? One bit per plane,
    ANDed over the points (one reduction instead of six)."""
    c = (points.reshape(-1, 3) @ mvp[:, :3].T + mvp[:, 3]).reshape(points.shape[0], points.shape[1], 4)
    x, y, z, w = c[..., 0], c[..., 1], c[..., 2], c[..., 3]
    code = ((x < -w) | (y < -w) << 1 | (x > w) << 2 | (y > w) << 3 | (z < 0) << 4 | (z > w) << 5).astype(np.uint8)
    return np.bitwise_and.reduce(code, axis=1) != 0


def counts(inner: np.ndarray, outer: np.ndarray, spacing: str) -> tuple[np.ndarray, np.ndarray]:
    """Triangles and TES vertices per patch from the tessellator's analytic counts (closed form)."""
    from vkd20.relief.tessellator import counts as closed_form

    return closed_form(inner, outer, spacing)

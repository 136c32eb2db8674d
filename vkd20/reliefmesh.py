"""Relief as a mesh: the displaced surface built once on the CPU and drawn as plain triangles.

The same surface the tessellated displacement draws: the mesh split into k x k sub-patches (vkd20.mesh.refine,
canonical edges), each sub-patch whose map is non-zero along an edge or inside (vkd20.adaptive.patch_info's
flags, the TCS's) split again into L x L triangles, and every vertex moved along the face's normal by
scale * h(u, v), h read bilinearly from the same filtered, 16-bit map the TES samples. Sub-patches with no
relief stay one undisplaced triangle: their edges are straight, and the points a relief neighbour puts on a
shared edge whose flag is off are undisplaced too (the map is zero there), so no crack opens; edges shared
by two relief patches get bit-identical points from the canonical order. The fragment stage shades with
the same per-pixel normals as the tessellated path, from the base surface's UV Jacobian carried per vertex.

L, the level of detail, is one of LODS, chosen per frame from the on-screen size of the sub-patches with
relief (the largest edge level the adaptive TCS would give them), so the triangle count follows the view
the way the adaptive TCS does; each (mesh, map, settings, L) is built once and cached.
"""

from __future__ import annotations

import numpy as np

from vkd20.adaptive import PatchGeometry, levels, patch_info
from vkd20.mesh import Mesh, lex_less, refine

LODS = (1, 2, 3, 4, 5, 6, 8, 10, 12, 16)


def jacobians(mesh: Mesh) -> np.ndarray:
    """(F, 2, 3): dP/du and dP/dv of each triangle's affine map from UV to position (0 where the UV
    triangle is degenerate), as d20.tese computes them."""
    p, uv = mesh.positions.reshape(-1, 3, 3), mesh.uvs.reshape(-1, 3, 2)
    e1, e2 = p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]
    t1, t2 = uv[:, 1] - uv[:, 0], uv[:, 2] - uv[:, 0]
    det = t1[:, 0] * t2[:, 1] - t1[:, 1] * t2[:, 0]
    inv = np.where(det != 0, 1.0 / np.where(det != 0, det, 1.0), 0.0)[:, None]
    pu = (t2[:, 1:2] * e1 - t1[:, 1:2] * e2) * inv
    pv = (t1[:, 0:1] * e2 - t2[:, 0:1] * e1) * inv
    return np.stack([pu, pv], axis=1)


def bilinear(texels: np.ndarray, uv: np.ndarray) -> np.ndarray:
    """Heights in [0, 1] at uv (N, 2) from uint16 texels (row 0 at v = 0), as textureLod with a linear,
    clamped sampler reads them (texel centres at half-integers)."""
    h, w = texels.shape
    x = np.clip(uv[:, 0] * w - 0.5, 0, w - 1)
    y = np.clip(uv[:, 1] * h - 0.5, 0, h - 1)
    x0, y0 = np.floor(x).astype(np.int64), np.floor(y).astype(np.int64)
    x1, y1 = np.minimum(x0 + 1, w - 1), np.minimum(y0 + 1, h - 1)
    fx, fy = x - x0, y - y0
    t = texels.astype(np.float64) * (1 / 65535)
    top = t[y0, x0] * (1 - fx) + t[y0, x1] * fx
    bottom = t[y1, x0] * (1 - fx) + t[y1, x1] * fx
    return top * (1 - fy) + bottom * fy


def displaced_normals(texels: np.ndarray, mesh: Mesh, jac: np.ndarray, scale: float) -> np.ndarray:
    """(3F, 3): the normal of S = P + s h N at each corner: dS/du = Pu + s h_u N, dS/dv = Pv + s h_v N,
    h_u and h_v from the map's central differences, read bilinearly (d20.frag's displaced_normal)."""
    t = texels.astype(np.float64)
    p = np.pad(t, 1, mode="edge")
    rows, cols = t.shape
    gx = bilinear(np.clip((p[1:-1, 2:] - p[1:-1, :-2]) / 2 + 32767.5, 0, 65535), mesh.uvs) - 32767.5 / 65535
    gy = bilinear(np.clip((p[2:, 1:-1] - p[:-2, 1:-1]) / 2 + 32767.5, 0, 65535), mesh.uvs) - 32767.5 / 65535
    n = mesh.normals
    pu, pv = np.repeat(jac[:, 0], 3, axis=0), np.repeat(jac[:, 1], 3, axis=0)
    du = pu + (scale * gx * cols)[:, None] * n
    dv = pv + (scale * gy * rows)[:, None] * n
    m = np.cross(du, dv)
    length = np.linalg.norm(m, axis=1, keepdims=True)
    m = np.where(length > 0, m / np.where(length > 0, length, 1.0), n)
    return np.where(np.einsum("ij,ij->i", m, n)[:, None] < 0, -m, m)


class ReliefPatches:
    """The sub-patches of a mesh and which of them carry relief: what every level of detail starts from."""

    def __init__(self, mesh: Mesh, texels: np.ndarray, subdivide: int):
        self.patches = refine(mesh, subdivide)
        info = patch_info(self.patches.positions, self.patches.uvs, texels)
        self.info = info
        self.relief = info.reshape(-1, 3, 4)[:, 0].any(axis=1)
        self.geometry = PatchGeometry(self.patches.positions, self.patches.normals)
        self.nbytes = self.patches.positions.nbytes * 3 + info.nbytes + self.geometry.nbytes

    def view(self, mats: dict, size: tuple[int, int], pixels_per_segment: float, eye, scale: float, near: float,
             max_lod: int) -> tuple[int, np.ndarray]:
        """(level of detail, visible sub-patches) for this view. The level: the smallest of LODS at or above
        the segments (equal spacing: the level rounded up) of the largest edge the adaptive TCS would give a
        visible relief sub-patch, so the mesh is never coarser than the tessellated surface; 1 when none is
        visible. Visible: not discarded by the TCS's test (frustum, engraving facing away)."""
        inner, outer = levels(self.patches.positions, self.patches.normals, self.info, mats, size,
                              pixels_per_segment, 64.0, eye, scale, near, self.geometry)
        visible = inner > 0
        shown = self.relief & visible
        need = float(np.ceil(np.max(outer[shown]))) if shown.any() else 1.0
        top = max(n for n in LODS if n <= max_lod)
        return next((n for n in LODS if need <= n <= top), top), visible

    def indices(self, visible: np.ndarray, mesh: Mesh) -> np.ndarray:
        """uint32 vertex indices of the triangles of the visible sub-patches in a mesh made by build()."""
        first, count = mesh.patch_ranges[visible, 0], mesh.patch_ranges[visible, 1]
        tri = np.repeat(first - np.cumsum(count) + count, count) + np.arange(int(count.sum()))
        return (tri[:, None] * 3 + np.arange(3)).ravel().astype(np.uint32)

    def build(self, texels: np.ndarray, scale: float, lod: int, vertex_normals: bool = False) -> Mesh:
        """The displaced mesh at level of detail `lod`: relief sub-patches split lod x lod and displaced;
        flat ones one undisplaced triangle, or, beside a relief one, a fan from their centre through the
        relief side's edge points (the same points, bit for bit: no T-junction, no pixel-sized gap).
        vertex_normals: each vertex gets the displaced surface's normal (from the map's gradient, as the
        fragment stage computes it per pixel) instead of the base normal."""
        p, relief = self.patches, self.relief
        tri_p, tri_n, tri_uv = (a.reshape(-1, 3, a.shape[1]) for a in (p.positions, p.normals, p.uvs))
        corner = np.repeat(relief, 3)
        grid = Mesh(p.positions[corner], p.normals[corner], p.uvs[corner], [])
        fine = refine(grid, lod) if lod > 1 else grid
        h = bilinear(texels, fine.uvs)
        jac_all = jacobians(p)
        parts_p = [fine.positions + fine.normals * (scale * h)[:, None]]
        parts_n = [displaced_normals(texels, fine, np.repeat(jac_all[relief], lod * lod, axis=0), scale)
                   if vertex_normals else fine.normals]
        parts_uv, parts_j = [fine.uvs], [np.repeat(jac_all[relief], lod * lod, axis=0)]
        count = np.where(relief, lod * lod, 1)
        split = self._split_edges(relief) if lod > 1 else np.zeros((len(relief), 3), bool)
        patterns = sorted({tuple(x) for x in split[~relief].tolist()})
        groups = [np.flatnonzero(~relief & (split == pat).all(axis=1)) for pat in patterns]
        for pattern, members in zip(patterns, groups, strict=True):      # flat patches, by split edges
            if any(pattern):
                fan_p, fan_uv = _fan(tri_p[members], tri_uv[members], pattern, lod)
            else:                                                          # no relief beside it: as it is
                fan_p, fan_uv = tri_p[members][:, None], tri_uv[members][:, None]
            parts_p.append(fan_p.reshape(-1, 3))
            parts_uv.append(fan_uv.reshape(-1, 2))
            per = fan_p.shape[1]
            parts_n.append(np.repeat(tri_n[members, 0], 3 * per, axis=0))
            parts_j.append(np.repeat(jac_all[members], per, axis=0))
            count[members] = per
        order = np.concatenate([np.flatnonzero(relief), *groups])
        first = np.zeros(len(relief), np.int64)
        first[order] = np.concatenate([[0], np.cumsum(count[order])[:-1]])
        jac = np.concatenate(parts_j)
        jac8 = np.zeros((len(jac) * 3, 8), np.float32)
        jac8[:, 0:3] = np.repeat(jac[:, 0], 3, axis=0)
        jac8[:, 4:7] = np.repeat(jac[:, 1], 3, axis=0)
        names = [p.face_names[i] for i in order for _ in range(count[i])]
        # float32, as the vertex buffer holds them (a fine level of the whole mesh is large: 16 is about
        # half a million triangles), and nothing reads them in float64 again
        out = p.placed_like(*(np.concatenate(x).astype(np.float32) for x in (parts_p, parts_n, parts_uv)), names)
        out.jacobian, out.patch_ranges = jac8, np.stack([first, count], axis=1)
        return out

    def _split_edges(self, relief: np.ndarray) -> np.ndarray:
        """(P, 3) bool: edge e (A-B, B-C, C-A) of each sub-patch is shared with a relief sub-patch."""
        tri = self.patches.positions.reshape(-1, 3, 3)
        ends = []
        for a, b in ((0, 1), (1, 2), (2, 0)):
            pa, pb = tri[:, a], tri[:, b]
            swap = lex_less(pb, pa)[:, None]
            ends.append(np.concatenate([np.where(swap, pb, pa), np.where(swap, pa, pb)], axis=1))
        keys = np.concatenate(ends) + 0.0                      # (3P, 6): edge e of patch i at e * P + i
        rows = np.ascontiguousarray(keys).view(np.dtype((np.void, 48))).ravel()
        group = np.unique(rows, return_inverse=True)[1].ravel()
        touches = np.zeros(group.max() + 1, bool)
        np.logical_or.at(touches, group, np.tile(relief, 3))
        return touches[group].reshape(3, -1).T


def _fan(tri_p: np.ndarray, tri_uv: np.ndarray, split: tuple, lod: int) -> tuple[np.ndarray, np.ndarray]:
    """(F, T, 3, 3) positions and (F, T, 3, 2) uvs of each flat triangle as a fan from its centroid over its
    boundary: a split edge in lod segments at refine()'s canonical points, the others in one."""
    centre_p, centre_uv = tri_p.mean(axis=1), tri_uv.mean(axis=1)
    ring_p, ring_uv = [], []
    for e, (a, b) in enumerate(((0, 1), (1, 2), (2, 0))):
        n = lod if split[e] else 1
        for step in range(n):                                 # the points from corner a up to (not) b
            ring_p.append(_canonical(tri_p[:, a], tri_p[:, b], tri_p[:, a], tri_p[:, b], step, n))
            ring_uv.append(_canonical(tri_p[:, a], tri_p[:, b], tri_uv[:, a], tri_uv[:, b], step, n))
    ring_p, ring_uv = np.stack(ring_p, axis=1), np.stack(ring_uv, axis=1)
    nxt = np.roll(np.arange(ring_p.shape[1]), -1)
    fan_p = np.stack([np.broadcast_to(centre_p[:, None], ring_p.shape), ring_p, ring_p[:, nxt]], axis=2)
    fan_uv = np.stack([np.broadcast_to(centre_uv[:, None], ring_uv.shape), ring_uv, ring_uv[:, nxt]], axis=2)
    return fan_p, fan_uv


def _canonical(pa: np.ndarray, pb: np.ndarray, va: np.ndarray, vb: np.ndarray, step: int, n: int) -> np.ndarray:
    """The attribute (va at pa, vb at pb) at `step` of n from pa along the edge, computed as refine()
    computes it: from the lexicographically smaller end, weight (steps from it) / n."""
    swap = lex_less(pb, pa)[:, None]
    lo, hi = np.where(swap, vb, va), np.where(swap, va, vb)
    tt = np.where(swap, n - step, step) / n
    return lo * (1 - tt) + hi * tt

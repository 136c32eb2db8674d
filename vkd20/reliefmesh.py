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

from vkd20.adaptive import PatchGeometry, levels, patch_info, share_edges
from vkd20.effects.displacement import height_gradient
from vkd20.mesh import Mesh, edge_points, refine
from vkd20.normals import uv_jacobians

LODS = (1, 2, 3, 4, 5, 6, 8, 10, 12, 16)


def jacobians(mesh: Mesh) -> np.ndarray:
    """(F, 2, 3): dP/du and dP/dv of each triangle (vkd20.normals.uv_jacobians: 0 for a degenerate UV map)."""
    pu, pv, _ = uv_jacobians(mesh.positions, mesh.uvs)
    return np.stack([pu, pv], axis=1)


def bilinear(texels: np.ndarray, uv: np.ndarray, scale: float = 1 / 65535) -> np.ndarray:
    """Values at uv (N, 2) of a map (row 0 at v = 0) times scale, as textureLod with a linear, clamped
    sampler reads them (texel centres at half-integers); the default scale reads uint16 heights as 0..1.
    Only the four taps are converted to float64, never the whole map."""
    h, w = texels.shape
    x = np.clip(uv[:, 0] * w - 0.5, 0, w - 1)
    y = np.clip(uv[:, 1] * h - 0.5, 0, h - 1)
    x0, y0 = np.floor(x).astype(np.int64), np.floor(y).astype(np.int64)
    x1, y1 = np.minimum(x0 + 1, w - 1), np.minimum(y0 + 1, h - 1)
    fx, fy = x - x0, y - y0
    def tap(yy, xx):
        return texels[yy, xx].astype(np.float64)
    top = tap(y0, x0) * (1 - fx) + tap(y0, x1) * fx
    bottom = tap(y1, x0) * (1 - fx) + tap(y1, x1) * fx
    return (top * (1 - fy) + bottom * fy) * scale


def displaced_normals(texels: np.ndarray, mesh: Mesh, jac: np.ndarray, scale: float) -> np.ndarray:
    """(3F, 3): the normal of S = P + s h N at each corner: dS/du = Pu + s h_u N, dS/dv = Pv + s h_v N,
    h_u and h_v from the map's central differences, read bilinearly (d20.frag's displaced_normal)."""
    rows, cols = texels.shape
    dx, dy = height_gradient(texels)
    gx, gy = bilinear(dx, mesh.uvs, 1.0), bilinear(dy, mesh.uvs, 1.0)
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
        # edges A-B, B-C, C-A shared with a relief sub-patch (share_edges works in EDGES order: B-C, C-A, A-B)
        split = (share_edges(tri_p, np.repeat(relief[:, None], 3, axis=1))[:, [2, 0, 1]] if lod > 1
                 else np.zeros((len(relief), 3), bool))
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


def _fan(tri_p: np.ndarray, tri_uv: np.ndarray, split: tuple, lod: int) -> tuple[np.ndarray, np.ndarray]:
    """(F, T, 3, 3) positions and (F, T, 3, 2) uvs of each flat triangle as a fan from its centroid over its
    boundary: a split edge in lod segments at refine()'s canonical points (vkd20.mesh.edge_points), the
    others in one."""
    centre_p, centre_uv = tri_p.mean(axis=1), tri_uv.mean(axis=1)
    ring_p, ring_uv = [], []
    for e, (a, b) in enumerate(((0, 1), (1, 2), (2, 0))):
        n = lod if split[e] else 1
        steps = np.arange(n)                                  # the points from corner a up to (not) b
        ring_p.append(edge_points(tri_p[:, a], tri_p[:, b], tri_p[:, a], tri_p[:, b], steps, n))
        ring_uv.append(edge_points(tri_p[:, a], tri_p[:, b], tri_uv[:, a], tri_uv[:, b], steps, n))
    ring_p, ring_uv = np.concatenate(ring_p, axis=1), np.concatenate(ring_uv, axis=1)
    nxt = np.roll(np.arange(ring_p.shape[1]), -1)
    fan_p = np.stack([np.broadcast_to(centre_p[:, None], ring_p.shape), ring_p, ring_p[:, nxt]], axis=2)
    fan_uv = np.stack([np.broadcast_to(centre_uv[:, None], ring_uv.shape), ring_uv, ring_uv[:, nxt]], axis=2)
    return fan_p, fan_uv

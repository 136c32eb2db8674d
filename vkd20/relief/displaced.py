"""Relief as a mesh: the displaced surface built on the CPU and drawn as plain triangles.

The same surface the tessellated displacement draws: the mesh split into k x k sub-patches (vkd20.model.mesh.refine,
canonical edges), each sub-patch whose map is non-zero along an edge or inside (vkd20.relief.adaptive.patch_info's
flags, the TCS's) split again into a grid, and every vertex moved along the face's normal by scale * h(u, v),
h read bilinearly from the same filtered, 16-bit map the TES samples. The fragment stage shades with the
same per-pixel normals as the tessellated path, from the base surface's UV Jacobian carried per vertex.

The levels are the adaptive TCS's, per sub-patch and per edge (vkd20.relief.adaptive.levels): an edge's level
depends on that edge alone, so both sub-patches sharing it cut it into the same points (vkd20.model.mesh.grid
puts a finer grid's edge points onto them, canonically: bit for bit alike, no T-junction), and the grid's
level is the inner one. Sub-patches with no relief stay one undisplaced triangle: their edges are unflagged,
level 1 on both sides. Only the sub-patches the TCS would keep are built, so the triangle count follows the
view the way the tessellator's does; each distinct set of levels is built once and cached (Levels.key).
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass

import numpy as np

from vkd20.model.mesh import Mesh, grid, grid_layout, refine
from vkd20.model.normals import uv_jacobians
from vkd20.relief.adaptive import PatchGeometry, flagged_patches, levels, patch_info
from vkd20.relief.heightfield import height_gradient

# The TCS's outer levels and the patch flags are in vkd20.relief.adaptive.EDGES order (B-C, C-A, A-B); these
# columns put them in A-B, B-C, C-A order, as vkd20.model.mesh.grid takes its edge levels.
GRID_EDGES = [2, 0, 1]


def jacobians(mesh: Mesh) -> np.ndarray:
    """(F, 2, 3): dP/du and dP/dv of each triangle (vkd20.model.normals.uv_jacobians: 0 for a degenerate UV map)."""
    pu, pv, _ = uv_jacobians(mesh.positions, mesh.uvs)
    return np.stack([pu, pv], axis=1)


def bilinear(texels: np.ndarray, uv: np.ndarray, scale: float = 1 / 65535) -> np.ndarray:
    """Values at uv (N, 2) of a map (row 0 at v = 0) times scale, as textureLod with a linear, clamped
    sampler reads them (texel centres at half-integers); the default scale reads uint16 heights as 0..1.
    Only the four taps are converted to float64, never the whole map."""
    taps, fx, fy = _taps(texels.shape, uv)
    return _mix([texels[yy, xx].astype(np.float64) for yy, xx in taps], fx, fy) * scale


def _taps(shape: tuple[int, int], uv: np.ndarray):
    """The four texels (row, column index arrays) a linear, clamped sampler reads at uv, and the weights."""
    h, w = shape
    x = np.clip(uv[:, 0] * w - 0.5, 0, w - 1)
    y = np.clip(uv[:, 1] * h - 0.5, 0, h - 1)
    x0, y0 = np.floor(x).astype(np.int64), np.floor(y).astype(np.int64)
    x1, y1 = np.minimum(x0 + 1, w - 1), np.minimum(y0 + 1, h - 1)
    return ((y0, x0), (y0, x1), (y1, x0), (y1, x1)), x - x0, y - y0


def _mix(t: list[np.ndarray], fx: np.ndarray, fy: np.ndarray) -> np.ndarray:
    top = t[0] * (1 - fx) + t[1] * fx
    bottom = t[2] * (1 - fx) + t[3] * fx
    return top * (1 - fy) + bottom * fy


def displaced_normals(texels: np.ndarray, uvs: np.ndarray, normals: np.ndarray, pu: np.ndarray, pv: np.ndarray,
                      scale: float) -> np.ndarray:
    """(N, 3): the normal of S = P + s h N at each point (uvs (N, 2), base normals and base dP/du, dP/dv
    (N, 3)): dS/du = Pu + s h_u N, dS/dv = Pv + s h_v N, h_u and h_v from the map's central differences,
    read bilinearly (d20.frag's displaced_normal); the differences at the four taps only."""
    rows, cols = texels.shape
    taps, fx, fy = _taps(texels.shape, uvs)
    grads = [height_gradient(texels, at=tap) for tap in taps]
    gx, gy = _mix([g[0] for g in grads], fx, fy), _mix([g[1] for g in grads], fx, fy)
    du = pu + (scale * gx * cols)[:, None] * normals
    dv = pv + (scale * gy * rows)[:, None] * normals
    m = np.cross(du, dv)
    length = np.linalg.norm(m, axis=1, keepdims=True)
    m = np.where(length > 0, m / np.where(length > 0, length, 1.0), normals)
    return np.where(np.einsum("ij,ij->i", m, normals)[:, None] < 0, -m, m)


@dataclass(frozen=True, eq=False)     # (arrays: compared by key(), not ==)
class Levels:
    """One view's levels of detail, per sub-patch: drawn or not, the grid's level, and each edge's."""

    visible: np.ndarray        # (P,) bool: not discarded by the TCS's test (frustum, engraving facing away)
    level: np.ndarray          # (P,) int32: a visible relief sub-patch is split level x level (else 1)
    edges: np.ndarray          # (P, 3) int32: edges A-B, B-C, C-A in that many segments (1 where unflagged)

    def key(self) -> str:
        """A digest of the three arrays: one cached mesh per distinct set of levels."""
        return hashlib.blake2b(b"".join(a.tobytes() for a in (self.visible, self.level, self.edges)),
                               digest_size=12).hexdigest()


class ReliefPatches:
    """The sub-patches of a mesh and which of them carry relief: what every view's mesh is built from."""

    def __init__(self, mesh: Mesh, texels: np.ndarray, subdivide: int, info_of=None):
        """info_of(refined mesh): its per-patch flags (vkd20.relief.adaptive.patch_info) from somewhere cheaper,
        the disk cache (vkd20.textures.derived.patch_info); None computes them."""
        self.patches = refine(mesh, subdivide)
        info = (patch_info(self.patches.positions, self.patches.uvs, texels) if info_of is None
                else info_of(self.patches))
        self.info = info
        self.relief = flagged_patches(info)
        self.geometry = PatchGeometry(self.patches.positions, self.patches.normals)
        p = self.patches
        self.tri_p, self.tri_n, self.tri_uv = (a.reshape(-1, 3, a.shape[1]) for a in (p.positions, p.normals, p.uvs))
        self.jac = jacobians(p)
        self.jac8 = np.zeros((len(self.jac), 8), np.float32)    # the vertex attributes: dP/du, 0, dP/dv, 0
        self.jac8[:, 0:3], self.jac8[:, 4:7] = self.jac[:, 0], self.jac[:, 1]
        self.names = np.array(p.face_names, dtype=object)         # the parent face's name per sub-patch
        self.nbytes = p.positions.nbytes * 3 + info.nbytes + self.geometry.nbytes + self.jac.nbytes * 2

    def view(self, mats: dict, size: tuple[int, int], pixels_per_segment: float, eye, scale: float, near: float,
             max_lod: int) -> Levels:
        """This view's levels by the adaptive TCS's rule (vkd20.relief.adaptive.levels, capped at max_lod): an edge
        in as many segments as the tessellator would cut it into (its level rounded up, equal spacing; 1
        where its flag is off), a relief sub-patch's grid at its inner level rounded up and at least its
        edges', so the mesh is nowhere coarser than the tessellated surface; only visible ones drawn."""
        inner, outer = levels(self.patches.positions, self.patches.normals, self.info, mats, size,
                              pixels_per_segment, float(max_lod), eye, scale, near, self.geometry)
        visible = inner > 0
        relief = self.relief & visible
        edges = np.where(relief[:, None], np.ceil(outer[:, GRID_EDGES]), 1).astype(np.int32)
        level = np.where(relief, np.maximum(np.ceil(inner).astype(np.int32), edges.max(axis=1)), 1)
        return Levels(visible, level.astype(np.int32), edges)

    def uniform(self, lod: int) -> Levels:
        """Every sub-patch drawn, each relief one and each flagged edge at level lod (the build-cost study's
        and the tests' levels)."""
        flagged = self.info.reshape(-1, 3, 4)[:, 0, GRID_EDGES] > 0
        return Levels(np.ones(len(self.relief), bool), np.where(self.relief, lod, 1).astype(np.int32),
                      np.where(flagged, lod, 1).astype(np.int32))

    def build(self, texels: np.ndarray, scale: float, lv: Levels, vertex_normals: bool = False) -> Mesh:
        """The displaced mesh of the visible sub-patches at these levels: each relief one split level x level
        (vkd20.model.mesh.grid with its edge levels) and displaced, the grid triangles its coarser edges merge
        dropped; each flat one one undisplaced triangle (its edges are unflagged: level 1 on both sides, so
        a relief neighbour meets it at its two corners, where the map is zero).
        vertex_normals: each vertex gets the displaced surface's normal (from the map's gradient, as the
        fragment stage computes it per pixel) instead of the base normal."""
        relief = lv.visible & self.relief
        parts = [self._relief_part(np.flatnonzero(relief & (lv.level == k)), int(k), lv.edges, texels, scale,
                                   vertex_normals) for k in np.unique(lv.level[relief])]
        flat = np.flatnonzero(lv.visible & ~self.relief)
        f32 = np.float32
        parts.append((self.tri_p[flat].astype(f32), self.tri_n[flat].astype(f32), self.tri_uv[flat].astype(f32),
                      flat))
        p, n, uv, owner = (np.concatenate(x) for x in zip(*parts, strict=True))
        out = self.patches.placed_like(p.reshape(-1, 3), n.reshape(-1, 3), uv.reshape(-1, 2),
                                       self.names[owner].tolist())
        out.jacobian = np.repeat(self.jac8[owner], 3, axis=0)
        return out

    def _relief_part(self, members: np.ndarray, k: int, edges: np.ndarray, texels: np.ndarray, scale: float,
                     vertex_normals: bool):
        """(T, 3, 3) positions, normals, (T, 3, 2) uvs and the owning sub-patch of each kept triangle of the
        sub-patches `members`, all at grid level k."""
        pts, uvs, nrm, tris = grid(self.tri_p[members], self.tri_uv[members], self.tri_n[members], k,
                                   edge_levels=edges[members], canonical_uvs=True)
        # a merged edge's zero-area triangles go: only those with two points on an edge can be one
        ii, jj, _ = grid_layout(k)
        rim = np.flatnonzero(((ii == 0) | (jj == 0) | (ii + jj == k))[tris].sum(axis=1) >= 2)
        corners = pts[:, tris[rim]]                                 # (F, R, 3, 3), undisplaced
        same = [(corners[:, :, a] == corners[:, :, b]).all(axis=-1) for a, b in ((0, 1), (1, 2), (2, 0))]
        keep = np.ones((len(members), len(tris)), bool)
        keep[:, rim] = ~(same[0] | same[1] | same[2])
        f, t = np.nonzero(keep)
        h = bilinear(texels, uvs.reshape(-1, 2)).reshape(uvs.shape[:2])
        moved = pts + nrm * (scale * h)[..., None]
        if vertex_normals:
            jac = np.repeat(self.jac[members], pts.shape[1], axis=0)
            nrm = displaced_normals(texels, uvs.reshape(-1, 2), nrm.reshape(-1, 3), jac[:, 0], jac[:, 1],
                                    scale).reshape(nrm.shape)
        # float32 per grid point before the gather (a point is in up to six triangles), as the vertex buffer
        # holds them; nothing reads them in float64 again
        moved, nrm, uvs = (a.astype(np.float32) for a in (moved, nrm, uvs))
        vid = tris[t]
        return moved[f[:, None], vid], nrm[f[:, None], vid], uvs[f[:, None], vid], members[f]

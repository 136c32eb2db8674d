"""The d20: a regular icosahedron (circumradius 1, 20 flat faces, 60 vertices), plus OBJ in and out.

Each face is wound counter-clockwise seen from outside, and its corners map to its number's atlas
triangle (bottom-left, bottom-right, top) so the UV map keeps the face's orientation (handedness +1).
Opposite faces carry numbers that sum to 21, as on a real die.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from vkd20.errors import UserError
from vkd20.model import layout
from vkd20.model.normals import face_normals, is_flat, vertex_tangents
from vkd20.model.tangents import tangent_frames

# The face the default camera looks at most directly gets 20; its opposite gets 1.
FRONT_DIRECTION = np.array([math.sin(math.radians(25)), math.sin(math.radians(20)), math.cos(math.radians(25))])


@dataclass(frozen=True)
class MeshPart:
    """A run of a mesh's triangles drawn with one material (a glTF primitive, an OBJ `usemtl` group):
    vertices start .. start + count - 1."""

    start: int
    count: int
    material: object = None      # vkd20.model.materials.MeshMaterial, or None: the scene's own


@dataclass
class Mesh:
    """Non-indexed triangles: corner k of face f is vertex 3f+k."""

    positions: np.ndarray        # (3F, 3) float64, in the mesh's own units: (file position - origin) / unit
    normals: np.ndarray          # (3F, 3) per-face normal at each corner
    uvs: np.ndarray              # (3F, 2) v up
    face_names: list[str]
    _tangents: np.ndarray | None = field(default=None, repr=False)
    # Where the mesh lies in the world, in float64: its centre and its size (the largest distance of a
    # vertex from the centre). The GPU only ever sees positions of order 1 (vkd20/scene/world.py).
    origin: np.ndarray = field(default_factory=lambda: np.zeros(3))
    unit: float = 1.0
    file_normals: bool = False   # the normals are the file's own (OBJ vn, glTF NORMAL), not computed
    material: object = None      # vkd20.model.materials.MeshMaterial from the file's MTL or glTF material, or None
    jacobian: np.ndarray | None = None   # (3F, 8): the base surface's dP/du, 0, dP/dv, 0 (vkd20/relief/displaced.py)
    colors: np.ndarray | None = None     # (3F, 4) linear RGBA per corner (glTF COLOR_0), or None
    cameras: list = field(default_factory=list)   # a glTF's cameras as scene camera keys, with "name"
    lights: list = field(default_factory=list)    # a glTF's KHR_lights_punctual lights (world units), drawn by pbr
    # The runs of triangles by material, in file order, when the mesh has more than one material; () when
    # one material (`material`) covers it all. Each is drawn with its own descriptor set (Frame.parts).
    parts: tuple[MeshPart, ...] = ()

    def world_positions(self) -> np.ndarray:
        """(3F, 3) float64 positions in the world (the file's coordinates)."""
        return self.positions * self.unit + self.origin

    def placed_like(self, positions, normals, uvs, names) -> Mesh:
        """A mesh of new local geometry at this one's origin and unit (refinement, subdivision)."""
        return Mesh(positions, normals, uvs, names, origin=self.origin, unit=self.unit,
                    file_normals=self.file_normals, material=self.material)

    def part(self, index: int) -> Mesh:
        """The triangles of parts[index] as a mesh of their own, at this mesh's origin and unit (so every
        part is drawn with the same matrices), with its material."""
        pt = self.parts[index]
        s = slice(pt.start, pt.start + pt.count)
        out = Mesh(self.positions[s], self.normals[s], self.uvs[s], self.face_names[s.start // 3:s.stop // 3],
                   origin=self.origin, unit=self.unit, file_normals=self.file_normals, material=pt.material,
                   cameras=self.cameras, lights=self.lights)
        out._tangents = self._tangents[s] if self._tangents is not None else None
        out.colors = self.colors[s] if self.colors is not None else None
        out.jacobian = self.jacobian[s] if self.jacobian is not None else None
        return out

    @property
    def face_count(self) -> int:
        return len(self.positions) // 3

    def tangents(self) -> np.ndarray:
        """(3F, 4): unit tangent and handedness per corner, computed on first use (normal mapping only):
        the file's (glTF TANGENT), per face on a flat mesh (the d20's analytic frames), else per vertex in
        the MikkTSpace convention (vkd20/model/normals.py)."""
        if self._tangents is None:
            if is_flat(self.normals):
                per_face = tangent_frames(self.positions.reshape(-1, 3, 3), self.uvs.reshape(-1, 3, 2),
                                          self.normals[0::3])
                self._tangents = np.repeat(per_face, 3, axis=0)
            else:
                self._tangents = vertex_tangents(self.positions, self.normals, self.uvs)
        return self._tangents

    def vertex_data(self, with_tangents: bool, patch_info: np.ndarray | None = None,
                    with_jacobian: bool = False, with_colors: bool = False) -> np.ndarray:
        """Interleaved float32: position, normal, uv (+ tangent when normal mapping, + per-patch info for
        adaptive tessellation, + the base Jacobian of a relief mesh, + vertex colours, white where the mesh
        has none), in the order of vkd20.frame.plan.EXTRA_ATTRIBUTES."""
        cols = [self.positions, self.normals, self.uvs]
        if with_tangents:
            cols.append(self.tangents())
        if patch_info is not None:
            cols.append(patch_info)
        if with_jacobian:
            cols.append(self.jacobian)
        if with_colors:
            cols.append(self.colors if self.colors is not None else np.ones((len(self.positions), 4)))
        return np.ascontiguousarray(np.concatenate(cols, axis=1), dtype=np.float32)


def icosahedron_vertices() -> np.ndarray:
    phi = (1 + math.sqrt(5)) / 2
    v = []
    for a in (-1, 1):
        for b in (-phi, phi):
            v += [(0, a, b), (a, b, 0), (b, 0, a)]
    v = np.array(v, dtype=np.float64)
    return v / np.linalg.norm(v[0])


def icosahedron_faces(v: np.ndarray) -> list[tuple[int, int, int]]:
    """The 20 triangles of mutually adjacent vertices, wound CCW seen from outside."""
    edge = min(np.linalg.norm(v[0] - v[j]) for j in range(1, len(v)))
    near = lambda i, j: abs(np.linalg.norm(v[i] - v[j]) - edge) < 1e-9  # noqa: E731
    faces = []
    n = len(v)
    for i in range(n):
        for j in range(i + 1, n):
            for k in range(j + 1, n):
                if near(i, j) and near(j, k) and near(i, k):
                    if np.dot(np.cross(v[j] - v[i], v[k] - v[i]), v[i] + v[j] + v[k]) < 0:
                        j2, k2 = k, j
                    else:
                        j2, k2 = j, k
                    faces.append((i, j2, k2))
    assert len(faces) == 20
    return faces


def _number_faces(centroids: np.ndarray) -> list[int]:
    """Numbers 1..20 with opposite faces summing to 21; the face nearest FRONT_DIRECTION gets 20."""
    order = np.argsort(-(centroids @ FRONT_DIRECTION), kind="stable")
    numbers = [0] * len(centroids)
    nxt = 20
    for f in order:
        if numbers[f]:
            continue
        opposite = int(np.argmin(np.linalg.norm(centroids + centroids[f], axis=1)))
        numbers[f], numbers[opposite] = nxt, 21 - nxt
        nxt -= 1
    return numbers


def d20() -> Mesh:
    v = icosahedron_vertices()
    faces = icosahedron_faces(v)
    centroids = np.array([v[list(f)].mean(axis=0) for f in faces])
    numbers = _number_faces(centroids)
    up = np.array([0.0, 1.0, 0.0])
    pos, nrm, uv, names = [], [], [], []
    for f, number in sorted(zip(faces, numbers, strict=True), key=lambda fn: fn[1]):
        corners = v[list(f)]
        normal = np.cross(corners[1] - corners[0], corners[2] - corners[0])
        normal /= np.linalg.norm(normal)
        # Put the corner that points most "up" (+Y projected into the face) at the top of the glyph,
        # rotating the CCW order so it stays CCW.
        up_in_plane = up - normal * np.dot(up, normal) + 1e-3 * np.array([0.0, 0.0, 1.0])
        top = int(np.argmax((corners - corners.mean(axis=0)) @ up_in_plane))
        order = [(top + 1) % 3, (top + 2) % 3, top]   # bottom-left, bottom-right, top
        pos.append(corners[order])
        nrm.append(np.repeat(normal[None], 3, axis=0))
        uv.append(layout.triangle_uv(number))
        names.append(f"n{number}")
    return Mesh(np.concatenate(pos), np.concatenate(nrm), np.concatenate(uv), names)


def subdivide(mesh: Mesh) -> Mesh:
    """Split every triangle into 4 (edge midpoints), UVs interpolated: the same flat die, 4x the patches."""
    out = []
    for attr, dims in ((mesh.positions, 3), (mesh.uvs, 2)):
        t = attr.reshape(-1, 3, dims)
        a, b, c = t[:, 0], t[:, 1], t[:, 2]
        ab, bc, ca = (a + b) / 2, (b + c) / 2, (c + a) / 2
        out.append(np.stack([a, ab, ca, ab, b, bc, ca, bc, c, ab, bc, ca], axis=1).reshape(-1, dims))
    normals = np.repeat(mesh.normals[0::3], 12, axis=0)
    names = [name for name in mesh.face_names for _ in range(4)]
    return mesh.placed_like(out[0], normals, out[1], names)


def refine(mesh: Mesh, k: int) -> Mesh:
    """Each triangle into k x k sub-triangles with affine positions and UVs (patches finer than the device's
    tessellation limit). A flat face's normal stays the parent's, so displacement follows the original
    surface; a smooth face's corner normals are interpolated (and normalised) like the positions.

    A point on a parent edge is interpolated between the edge's end points in a canonical order (the
    lexicographically smaller first), so the two faces sharing the edge compute bit-identical points and
    no crack can open between them; interior points only ever belong to one face.
    """
    if k == 1:
        return mesh
    pts, uvs, nrm, tris = grid(mesh.positions.reshape(-1, 3, 3), mesh.uvs.reshape(-1, 3, 2),
                               mesh.normals.reshape(-1, 3, 3), k)
    names = [name for name in mesh.face_names for _ in range(len(tris))]
    return mesh.placed_like(pts[:, tris].reshape(-1, 3), nrm[:, tris].reshape(-1, 3), uvs[:, tris].reshape(-1, 2),
                            names)


def grid(tri_p: np.ndarray, tri_uv: np.ndarray, tri_n: np.ndarray, k: int, edge_levels: np.ndarray | None = None,
         canonical_uvs: bool = False) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The k x k grid of each triangle (F, 3, D): points (F, V, 3), uvs (F, V, 2), unit normals (F, V, 3) and
    the sub-triangles' grid indices (T, 3) (grid_layout).

    Points on the parent's edges A-B, B-C, C-A come from edge_points (canonical: bit-identical on both faces
    of an edge). edge_levels (F, 3), each in 1..k, puts an edge's k + 1 points onto the nearest of its own
    level's points (what the tessellator does with an outer level below the inner one): two faces that give
    a shared edge the same level share its points bit for bit, whatever their k, and the grid triangles
    between merged points become degenerate (vkd20/relief/displaced.py drops them). canonical_uvs: the edge
    points' uvs too (refine keeps its affine uvs).
    """
    ii, jj, tris = grid_layout(k)
    wb, wc = ii / k, jj / k
    wa = 1.0 - wb - wc
    wa, wb, wc = wa[None, :, None], wb[None, :, None], wc[None, :, None]
    pts = wa * tri_p[:, None, 0] + wb * tri_p[:, None, 1] + wc * tri_p[:, None, 2]
    uvs = wa * tri_uv[:, None, 0] + wb * tri_uv[:, None, 1] + wc * tri_uv[:, None, 2]
    nrm = wa * tri_n[:, None, 0] + wb * tri_n[:, None, 1] + wc * tri_n[:, None, 2]
    # Parent-edge points, canonically: edge A-B (j = 0), B-C (i + j = k), C-A (i = 0). The weight of the
    # lexicographically larger end is (steps from the smaller end) / n, one division of integers, so the
    # two faces sharing the edge compute it bit for bit alike whichever way they run along it (1 - i/k
    # and (k - i)/k can differ in the last bit when k is not a power of two).
    for e, (on_edge, (e0, e1), m) in enumerate((
            (jj == 0, (0, 1), ii), (ii + jj == k, (1, 2), jj), (ii == 0, (2, 0), k - jj))):
        steps, n = m[on_edge], k
        if edge_levels is not None:          # the nearest of the edge's own n + 1 points (round half up)
            n = edge_levels[:, e:e + 1]
            steps = (2 * steps[None, :] * n + k) // (2 * k)
        pa, pb = tri_p[:, e0], tri_p[:, e1]
        pts[:, on_edge] = edge_points(pa, pb, pa, pb, steps, n)
        # normals in the same canonical order: equal on both sides
        nrm[:, on_edge] = edge_points(pa, pb, tri_n[:, e0], tri_n[:, e1], steps, n)
        if canonical_uvs:
            uvs[:, on_edge] = edge_points(pa, pb, tri_uv[:, e0], tri_uv[:, e1], steps, n)
    nrm /= np.linalg.norm(nrm, axis=2, keepdims=True)
    flat = (tri_n == tri_n[:, :1]).all(axis=(1, 2))
    nrm[flat] = tri_n[flat, :1]                  # a flat face: exactly its own normal, as before
    return pts, uvs, nrm, tris


@functools.lru_cache(maxsize=64)
def grid_layout(k: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The k x k grid's points (i, j), i + j <= k (barycentric (1 - (i+j)/k, i/k, j/k) over A, B, C), and its
    sub-triangles as point indices (T, 3): "up" (i, j), (i+1, j), (i, j+1) and "down" (i+1, j), (i+1, j+1),
    (i, j+1), CCW like the parent. Read-only, shared by every call at this k."""
    ii, jj = np.meshgrid(np.arange(k + 1), np.arange(k + 1), indexing="ij")
    keep = ii + jj <= k
    ii, jj = ii[keep], jj[keep]
    index = -np.ones((k + 1, k + 1), int)
    index[ii, jj] = np.arange(len(ii))
    tris = []
    for i in range(k):
        for j in range(k - i):
            tris.append((index[i, j], index[i + 1, j], index[i, j + 1]))
            if i + j < k - 1:
                tris.append((index[i + 1, j], index[i + 1, j + 1], index[i, j + 1]))
    tris = np.array(tris)
    for a in (ii, jj, tris):
        a.flags.writeable = False
    return ii, jj, tris


def edge_points(pa: np.ndarray, pb: np.ndarray, va: np.ndarray, vb: np.ndarray, steps: np.ndarray,
                n: int | np.ndarray) -> np.ndarray:
    """(F, S, D): an attribute (va at end pa, vb at end pb, per face) at `steps` of n from pa along each
    edge, computed from the lexicographically smaller end with weight (steps from it) / n: the two faces
    sharing an edge get it bit for bit alike, whichever way they run along it."""
    swap = lex_less(pb, pa)[:, None]
    lo, hi = np.where(swap, vb, va), np.where(swap, va, vb)
    s = np.asarray(steps)
    s = s[None, :] if s.ndim == 1 else s                     # (S,) for every face, or (F, S)
    tt = np.where(swap, n - s, s) / n                        # weight of `hi`; n: an int or (F, 1)
    return lo[:, None] * (1 - tt[..., None]) + hi[:, None] * tt[..., None]


def lex_less(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a < b lexicographically, row by row (x, then y, then z)."""
    x, y = (a[:, 0] < b[:, 0]), (a[:, 0] == b[:, 0])
    return x | (y & ((a[:, 1] < b[:, 1]) | ((a[:, 1] == b[:, 1]) & (a[:, 2] < b[:, 2]))))


# Positions stay float64 until the mesh's centre is subtracted and its size divided out, so any scale
# float64 holds renders: MAX_COORDINATE keeps every squared distance finite (1e150^2 = 1e300 < 1.8e308)
# and MIN_SIZE every squared size normal (1e-150^2 > 2.2e-308). (Far from the origin the file's own
# numbers are coarse: vkd20/scene/world.py warns.)
# Texture coordinates go to the GPU as they are: beyond MAX_TEXCOORD float32 loses a thousandth of a texel
# cycle, so larger values are refused, not rendered as noise.
MAX_COORDINATE = 1e150
MIN_SIZE = 1e-150
MAX_TEXCOORD = 1e4


def placed(p: np.ndarray, uv: np.ndarray, names: list[str], origin: np.ndarray, unit: float,
           normals: np.ndarray | None, material=None) -> Mesh:
    """A Mesh of float64 triangles p (F, 3, 3) in the world, in its own units; normals (3F, 3) the file's,
    or None for flat face normals (vkd20/model/normals.py smooths them later, as the scene asks)."""
    p = (p - origin) / unit
    if normals is None:
        return Mesh(p.reshape(-1, 3), face_normals(p.reshape(-1, 3)), uv.reshape(-1, 2), names, origin=origin,
                    unit=unit, material=material)
    return Mesh(p.reshape(-1, 3), normals, uv.reshape(-1, 2), names, origin=origin, unit=unit, file_normals=True,
                material=material)


def placement(path: Path, p: np.ndarray) -> tuple[np.ndarray, float]:
    """(centre of the bounding box, largest distance of a vertex from it), both float64."""
    lo, hi = p.min(axis=0), p.max(axis=0)
    origin = lo + (hi - lo) / 2              # not (lo + hi) / 2: that overflows near the float64 limit
    unit = float(np.sqrt(np.max(np.sum((p - origin) ** 2, axis=1))))
    if not unit >= MIN_SIZE:
        raise UserError(f"{path}: the mesh has no size (every vertex within {MIN_SIZE:g} of one point)")
    return origin, unit

"""The d20: a regular icosahedron (circumradius 1, 20 flat faces, 60 vertices), plus OBJ in and out.

Each face is wound counter-clockwise seen from outside, and its corners map to its number's atlas
triangle (bottom-left, bottom-right, top) so the UV map keeps the face's orientation (handedness +1).
Opposite faces carry numbers that sum to 21, as on a real die.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import warnings
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from vkd20.atomic import atomic_write_text
from vkd20.errors import UserError
from vkd20.model import layout
from vkd20.model.materials import read_obj_materials, used_materials
from vkd20.model.normals import face_normals, is_flat, vertex_tangents
from vkd20.model.tangents import tangent_frames
from vkd20.resources import searched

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


# ---- OBJ ------------------------------------------------------------------------------------------
def write_obj(mesh: Mesh, path: Path, normals: bool = True, mtllib: str | None = None) -> None:
    """v, vt, vn (unless normals=False) and one group per face name run (`g n1` ... `g n20`); mtllib: an
    MTL file to name (its first material is used). OBJ's vt has v up, like ours."""
    n = len(mesh.positions)
    parts = ["# vkd20 mesh: faces CCW from outside\n",
             *([f"mtllib {mtllib}\nusemtl {Path(mtllib).stem}\n"] if mtllib else []),
             ("v %.17g %.17g %.17g\n" * n) % tuple(mesh.world_positions().ravel()),
             ("vt %.9f %.9f\n" * n) % tuple(mesh.uvs.ravel()),
             ("vn %.9f %.9f %.9f\n" * n) % tuple(mesh.normals.ravel()) if normals else ""]
    names = mesh.face_names
    starts = [f for f in range(len(names)) if f == 0 or names[f] != names[f - 1]] + [len(names)]
    for lo, hi in zip(starts, starts[1:], strict=False):
        i = 3 * np.arange(lo, hi) + 1
        if normals:
            idx = np.stack([i, i, i, i + 1, i + 1, i + 1, i + 2, i + 2, i + 2], axis=1).ravel()
            face = "f %d/%d/%d %d/%d/%d %d/%d/%d\n"
        else:
            idx = np.stack([i, i, i + 1, i + 1, i + 2, i + 2], axis=1).ravel()
            face = "f %d/%d %d/%d %d/%d\n"
        parts.append(f"g {names[lo]}\n" + (face * (hi - lo)) % tuple(idx.tolist()))
    atomic_write_text(path, "".join(parts))


# Positions stay float64 until the mesh's centre is subtracted and its size divided out, so any scale
# float64 holds renders: MAX_COORDINATE keeps every squared distance finite (1e150^2 = 1e300 < 1.8e308)
# and MIN_SIZE every squared size normal (1e-150^2 > 2.2e-308). (Far from the origin the file's own
# numbers are coarse: vkd20/scene/world.py warns.)
# Texture coordinates go to the GPU as they are: beyond MAX_TEXCOORD float32 loses a thousandth of a texel
# cycle, so larger values are refused, not rendered as noise.
MAX_COORDINATE = 1e150
MIN_SIZE = 1e-150
MAX_TEXCOORD = 1e4

def read_obj(path: Path) -> Mesh:
    """Triangles (polygons fan-split) with vt required; the file's vn where every corner has one (else flat
    face normals, smoothed later as the scene asks: vkd20/model/normals.py); the MTL material
    (vkd20/model/materials.py).

    Vectorised: a regular file (every face a triangle with positive v/vt or v/vt/vn indices, every v three
    numbers, every vt two or three) is parsed by numpy in one pass, about a second per million triangles;
    anything else takes the line-by-line reader, which also names the line of any error. Comments may hold
    any bytes (the file is read as Latin-1; only ASCII means anything in OBJ).
    """
    path = Path(path)
    try:
        raw = path.read_bytes()
    except OSError as exc:
        raise UserError(f"cannot read mesh {path}: {exc.strerror}{searched(path)}") from exc
    uses = used_materials(raw)
    # (a file of several materials takes the line reader, which knows each face's `usemtl`)
    parsed = _read_obj_fast(raw) if len(uses) < 2 else None
    parsed = (*parsed, None) if parsed is not None else _read_obj_lines(path, raw.decode("latin-1"))
    p, uv, names, file_normals, notes, face_materials = parsed
    if len(p) == 0:
        raise UserError(f"{path}: no faces in OBJ file")
    for what, arr, limit in (("vertex position", p, MAX_COORDINATE), ("texture coordinate", uv, MAX_TEXCOORD)):
        if not np.isfinite(arr).all():
            raise UserError(f"{path}: non-finite {what} (nan or inf)")
        big = float(np.abs(arr).max())
        if big > limit:
            raise UserError(f"{path}: {what} {big:.3g} is beyond the supported range +-{limit:g}")
    origin, unit = placement(path, p.reshape(-1, 3))
    normals = None
    if file_normals is not None:
        length = np.linalg.norm(file_normals, axis=2, keepdims=True)
        if np.isfinite(file_normals).all() and (length > 0).all():
            normals = (file_normals / length).reshape(-1, 3)
    by_name = read_obj_materials(path, raw, uses)
    runs = _material_runs(face_materials, by_name) if len(uses) > 1 else ()
    material = runs[0].material if runs else by_name.get(uses[0] if uses else None)
    if notes:          # said with the frame's warnings, as an MTL's are
        from vkd20.model.materials import MeshMaterial

        m = material or MeshMaterial(path.name)
        material = dataclasses.replace(m, warnings=(*m.warnings, *notes))
        runs = (dataclasses.replace(runs[0], material=material), *runs[1:]) if runs else ()
    mesh = placed(p, uv, names, origin, unit, normals, material)
    mesh.parts = runs
    return mesh


def _material_runs(face_materials: list, by_name: dict) -> tuple[MeshPart, ...]:
    """Runs of consecutive triangles of one `usemtl` each, in file order (faces before any usemtl: none)."""
    runs: list[list] = []
    for name in face_materials:
        if runs and runs[-1][0] == name:
            runs[-1][1] += 1
        else:
            runs.append([name, 1])
    out, start = [], 0
    for name, count in runs:
        out.append(MeshPart(3 * start, 3 * count, by_name.get(name)))
        start += count
    return tuple(out)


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


class _Lines:
    """The lines of an OBJ file sorted by their keyword, found with numpy over the bytes (no Python loop)."""

    def __init__(self, raw: bytes):
        buf = np.frombuffer(raw + b"\n  ", np.uint8)          # padding: every line has two bytes to look at
        ends = np.flatnonzero(buf[:len(raw) + 1] == 10)
        starts = np.concatenate([[0], ends[:-1] + 1])
        self.buf, self.starts, self.lengths = buf[:len(raw) + 1], starts, ends - starts + 1
        c0, c1 = buf[starts], buf[starts + 1]
        blank = (c1 == 32) | (c1 == 9)
        self.kind = np.zeros(len(starts), np.uint8)          # 0 other, 1 v, 2 vt, 3 f, 4 g, 5 vn
        self.kind[(c0 == ord("v")) & blank] = 1
        c2_blank = (buf[starts + 2] == 32) | (buf[starts + 2] == 9)
        self.kind[(c0 == ord("v")) & (c1 == ord("t")) & c2_blank] = 2
        self.kind[(c0 == ord("v")) & (c1 == ord("n")) & c2_blank] = 5
        self.kind[(c0 == ord("f")) & blank] = 3
        self.kind[(c0 == ord("g")) & (blank | (c1 == 10) | (c1 == 13))] = 4

    def text(self, kind: int) -> bytes:
        """All lines of one kind, concatenated, keyword included."""
        mask = np.repeat(self.kind == kind, self.lengths)
        return self.buf[mask].tobytes()

    def count(self, kind: int) -> int:
        return int(np.count_nonzero(self.kind == kind))


def _table(text: bytes, key: bytes, lines: int, per_line: int, dtype) -> np.ndarray | None:
    """Lines 'KEY n1 .. nk' as an (lines, k) array, or None if any line has another count or a bad token.

    numpy's C parser reads the numbers once the keyword is blanked out (a number never contains it).
    """
    if lines == 0:
        return np.zeros((0, per_line), dtype)
    with warnings.catch_warnings():
        warnings.simplefilter("error")   # numpy warns, then stops, at a bad token: make that a failure
        try:
            values = np.fromstring(text.replace(key, b" " * len(key)), dtype=dtype, sep=" ")
        except (ValueError, DeprecationWarning):
            return None
    if values.size != per_line * lines:
        return None
    return values.reshape(lines, per_line)


def _read_obj_fast(raw: bytes):
    if b"\\" in raw:                  # line continuations: the line reader handles them
        return None
    lines = _Lines(raw)
    vs = _table(lines.text(1), b"v", lines.count(1), 3, np.float64)
    n_vt = lines.count(2)
    vt_text = lines.text(2)
    vts = _table(vt_text, b"vt", n_vt, 2, np.float64)
    if vts is None:                      # u v w: keep u v
        three = _table(vt_text, b"vt", n_vt, 3, np.float64)
        vts = None if three is None else three[:, :2]
    n_f = lines.count(3)
    if vs is None or vts is None or n_f == 0:
        return None
    f_text = lines.text(3)
    first = f_text.split(maxsplit=2)[1]
    per_corner = first.count(b"/") + 1
    if per_corner not in (2, 3) or b"//" in f_text:
        return None
    idx = _table(f_text.replace(b"/", b" "), b"f", n_f, 3 * per_corner, np.int64)
    if (idx is None or idx.min() < 1 or idx[:, 0::per_corner].max() > len(vs)
            or idx[:, 1::per_corner].max() > len(vts)):
        return None                      # polygons, relative indices, missing vt, out of range: line by line
    normals = None
    if per_corner == 3:
        vns = _table(lines.text(5), b"vn", lines.count(5), 3, np.float64)
        if vns is None or idx[:, 2::3].max() > len(vns):
            return None
        normals = vns[idx[:, 2::3] - 1]
    names = _group_names(lines)
    return vs[idx[:, 0::per_corner] - 1], vts[idx[:, 1::per_corner] - 1], names, normals, []


def _group_names(lines: _Lines) -> list[str]:
    """The group ('g NAME') each face line falls under, in face order ('g0' before any group)."""
    faces_or_groups = np.flatnonzero((lines.kind == 3) | (lines.kind == 4))
    is_group = lines.kind[faces_or_groups] == 4
    names, current, run = [], "g0", 0
    for line, group in zip(faces_or_groups[is_group], np.flatnonzero(is_group), strict=True):
        names += [current] * (group - run)
        start, length = lines.starts[line], lines.lengths[line]
        words = lines.buf[start:start + length].tobytes().split()
        current = words[1].decode("latin-1") if len(words) > 1 else current
        run = group + 1
    names += [current] * (len(faces_or_groups) - run)
    return names


def _joined(lines: list[str]) -> list[tuple[int, str]]:
    """(line number, text) with OBJ's line continuations (a trailing backslash) joined to the next line; the
    number is the first line's."""
    out: list[tuple[int, str]] = []
    pending: tuple[int, str] | None = None
    for lineno, line in enumerate(lines, 1):
        if pending is not None:
            lineno, line = pending[0], pending[1] + " " + line
            pending = None
        if line.rstrip().endswith("\\"):
            pending = (lineno, line.rstrip()[:-1])
            continue
        out.append((lineno, line))
    if pending is not None:
        out.append(pending)
    return out


def _face_corner(corner: str, counts: tuple[int, int, int], present: tuple[bool, bool], dangling: dict[str, int],
                 lineno: int) -> tuple[int, int | None, int | None]:
    """One `v/vt[/vn]` corner of an f line as 0-based indices; a vt or vn index into a file without any such
    line becomes None and is noted in `dangling` (the kind -> the first line naming one)."""
    idx = corner.split("/")
    if len(idx) < 2 or not idx[1]:
        raise ValueError("face corner without a vt index")
    nv, nt, nn = counts
    vi, ti = int(idx[0]), int(idx[1])
    vi = vi - 1 if vi > 0 else nv + vi
    ti = ti - 1 if ti > 0 else nt + ti
    ni = int(idx[2]) if len(idx) > 2 and idx[2] else None
    ni = None if ni is None else ni - 1 if ni > 0 else nn + ni
    if ni is not None and not present[1]:
        dangling.setdefault("vn", lineno)
        ni = None
    if not present[0]:
        dangling.setdefault("vt", lineno)
        ti = None
    if not (0 <= vi < nv and (ti is None or 0 <= ti < nt) and (ni is None or 0 <= ni < nn)):
        raise ValueError("index out of range")
    return vi, ti, ni


def _read_obj_lines(path: Path, text: str):
    """The general reader: any polygon, relative indices; errors name the line. Faces that name vn (or vt)
    indices in a file without any vn (vt) line, as some exporters write them, get computed normals (texture
    coordinates 0) and one warning naming the first such line; an index beyond lines the file does have
    stays an error."""
    vs, vts, vns = [], [], []
    pos, uv, nrm, names, materials = [], [], [], [], []
    group, material = "g0", None
    lines = _joined(text.splitlines())
    has_vt = any(line.lstrip().startswith("vt") and line.lstrip()[2:3] in (" ", "\t") for _, line in lines)
    has_vn = any(line.lstrip().startswith("vn") and line.lstrip()[2:3] in (" ", "\t") for _, line in lines)
    dangling: dict[str, int] = {}              # "vn" / "vt" -> the first line naming one the file lacks
    for lineno, line in lines:
        parts = line.split("#", 1)[0].split()
        if not parts:
            continue
        try:
            if parts[0] == "v":
                vs.append([float(x) for x in parts[1:4]])
                if len(vs[-1]) != 3:
                    raise ValueError("v needs 3 numbers")
            elif parts[0] == "vt":
                vts.append([float(x) for x in parts[1:3]])
                if len(vts[-1]) != 2:
                    raise ValueError("vt needs 2 numbers")
            elif parts[0] == "vn":
                vns.append([float(x) for x in parts[1:4]])
                if len(vns[-1]) != 3:
                    raise ValueError("vn needs 3 numbers")
            elif parts[0] == "g":
                group = parts[1] if len(parts) > 1 else group
            elif parts[0] == "usemtl":
                material = " ".join(parts[1:]) or None
            elif parts[0] == "f":
                corners = [_face_corner(c, (len(vs), len(vts), len(vns)), (has_vt, has_vn), dangling, lineno)
                           for c in parts[1:]]
                if len(corners) < 3:
                    raise ValueError("face with fewer than 3 corners")
                for k in range(1, len(corners) - 1):
                    tri = [corners[0], corners[k], corners[k + 1]]
                    pos.append([vs[i] for i, _, _ in tri])
                    uv.append([vts[t] if t is not None else [0.0, 0.0] for _, t, _ in tri])
                    nrm.append([vns[n] if n is not None else [np.nan] * 3 for _, _, n in tri])
                    names.append(group)
                    materials.append(material)
        except ValueError as exc:
            raise UserError(f"{path}:{lineno}: bad OBJ line {line.strip()!r}: {exc}") from exc
    normals = np.array(nrm, dtype=np.float64).reshape(-1, 3, 3)
    what = {"vn": "normals are computed", "vt": "texture coordinates are 0"}
    notes = [f"{path}:{line}: faces name {kind} indices but the file has no {kind} lines: {what[kind]}"
             for kind, line in dangling.items()]
    # the file's normals only where every corner has one (a file that gives some is treated as giving none)
    return (np.array(pos, dtype=np.float64).reshape(-1, 3, 3), np.array(uv, dtype=np.float64).reshape(-1, 3, 2),
            names, normals if len(normals) and not np.isnan(normals).any() else None, notes, materials)

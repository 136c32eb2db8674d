"""Vertex normals and tangents for a user's mesh: smooth (angle-weighted, with a crease angle) or flat, and
per-vertex tangent frames in the MikkTSpace convention.

Meshes are non-indexed here (corner k of face f is row 3f + k), so "a vertex" is a group of corners:
corners at the same float64 position share a smooth normal, except across a crease (faces whose normals
differ by more than the crease angle do not smooth into each other). A corner whose group holds only its
own face keeps the face's normal exactly: the d20's faces meet at 41.8 degrees, above the default crease of
30, so it stays the faceted die it is, bit for bit.

Tangents follow MikkTSpace (Mortensen's, used by glTF, Blender, Unity and Unreal): per face the tangent
and bitangent from the UV mapping, summed per vertex with the corner angle as weight over corners that
share position, normal, UV and handedness, then made orthogonal to the vertex normal, with the handedness
w = sign(dot(cross(n, t), b)). A flat mesh keeps its per-face frames (vkd20/model/tangents.py); a test compares the
two on the d20.
"""

from __future__ import annotations

import math

import numpy as np

from vkd20.errors import UserError

DEFAULT_CREASE = 30.0      # degrees: below the d20's 41.8, above the 20 or so a smooth model's faces meet at
NORMAL_MODES = ("auto", "file", "smooth", "flat")


def face_normals(positions: np.ndarray) -> np.ndarray:
    """(3F, 3): each face's unit normal (CCW), at each of its corners; +Z for a degenerate face."""
    p = positions.reshape(-1, 3, 3)
    c = np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0])
    length = np.linalg.norm(c, axis=1, keepdims=True)
    with np.errstate(divide="ignore", invalid="ignore"):
        n = np.where(length > 0, c / length, [0.0, 0.0, 1.0])
    return np.repeat(n, 3, axis=0)


def shading_normals(mesh, mode: str, crease_deg: float, origin: str = "normals"):
    """The mesh with the normals a scene asks for (`normals`, `crease_angle`): "auto" the file's where it
    has them, else smooth; "file" the file's (an error without them); "smooth" computed with the crease
    angle; "flat" one per face."""
    if mode == "file" and not mesh.file_normals:
        raise UserError(f"{origin}: normals = 'file', but the mesh has no normals of its own (OBJ vn, glTF NORMAL)")
    if mode in ("auto", "file") and mesh.file_normals:
        return mesh
    flat = face_normals(mesh.positions) if mesh.file_normals else mesh.normals
    normals = flat if mode == "flat" else smooth_normals(mesh.positions, flat, crease_deg)
    out = mesh.placed_like(mesh.positions, normals, mesh.uvs, mesh.face_names)
    out.file_normals = False
    out.colors = mesh.colors                 # the same corners: their vertex colours and materials stay
    out.parts, out.cameras, out.lights = mesh.parts, mesh.cameras, mesh.lights
    return out


def corner_angles(p: np.ndarray) -> np.ndarray:
    """(F, 3): the interior angle of each triangle at each corner (radians; 0 for a degenerate one)."""
    out = np.zeros(p.shape[:2])
    for k in range(3):
        a = p[:, (k + 1) % 3] - p[:, k]
        b = p[:, (k + 2) % 3] - p[:, k]
        la, lb = np.linalg.norm(a, axis=1), np.linalg.norm(b, axis=1)
        with np.errstate(invalid="ignore", divide="ignore"):
            c = np.einsum("ij,ij->i", a, b) / (la * lb)
        out[:, k] = np.where((la > 0) & (lb > 0), np.arccos(np.clip(np.nan_to_num(c), -1, 1)), 0.0)
    return out


def _groups(*keys: np.ndarray) -> np.ndarray:
    """A group id per row: rows equal in every key array share one (-0.0 and 0.0 alike)."""
    rows = np.ascontiguousarray(np.concatenate([k.reshape(len(k), -1) for k in keys], axis=1) + 0.0, np.float64)
    as_bytes = rows.view(np.dtype((np.void, rows.dtype.itemsize * rows.shape[1]))).ravel()
    return np.unique(as_bytes, return_inverse=True)[1].ravel()       # one memcmp sort, not a lexsort


def _pairs(group: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(i, j) for every ordered pair of corners in the same group, i included with itself."""
    order = np.argsort(group, kind="stable")
    sizes = np.bincount(group)
    start = np.concatenate([[0], np.cumsum(sizes)[:-1]])
    size_i = sizes[group[order]]
    i = np.repeat(order, size_i)
    offset = np.arange(len(i)) - np.repeat(np.cumsum(size_i) - size_i, size_i)
    j = order[np.repeat(start[group[order]], size_i) + offset]
    return i, j


def smooth_normals(positions: np.ndarray, face_normals: np.ndarray, crease_deg: float) -> np.ndarray:
    """(3F, 3) corner normals: the angle-weighted mean of the face normals around each position, over the
    faces within crease_deg of the corner's own face. positions (3F, 3); face_normals (3F, 3), one per
    corner (each face's three rows equal)."""
    weight = corner_angles(positions.reshape(-1, 3, 3)).ravel()
    group = _groups(positions)
    size = np.bincount(group)
    # A position whose faces all lie within half the crease of their mean is within the crease pairwise:
    # its corners all take the whole sum (a smooth model: nearly every position). The rest are resolved
    # pair by pair.
    total = _unit(np.stack([np.bincount(group, weights=weight * face_normals[:, c]) for c in range(3)], axis=1))
    near_mean = np.einsum("ij,ij->i", face_normals, total[group]) >= math.cos(math.radians(crease_deg / 2)) - 1e-12
    simple = np.ones(len(size), bool)
    simple[group[~near_mean]] = False
    out = total[group]
    hard = np.flatnonzero(~simple[group])
    if len(hard):
        out[hard] = _pairwise(face_normals[hard], weight[hard], np.unique(group[hard], return_inverse=True)[1],
                              math.cos(math.radians(crease_deg)))
    alone = (size[group] == 1) & simple[group]
    out[alone] = face_normals[alone]          # only its own face: exactly its normal
    return out


def _pairwise(fn: np.ndarray, weight: np.ndarray, group: np.ndarray, cos_crease: float) -> np.ndarray:
    """smooth_normals' rule corner by corner: the faces within the crease of each corner's own."""
    i, j = _pairs(group.ravel())
    same_side = np.einsum("ij,ij->i", fn[i], fn[j]) >= cos_crease - 1e-12
    i, j = i[same_side], j[same_side]
    acc = np.stack([np.bincount(i, weights=weight[j] * fn[j, c], minlength=len(fn)) for c in range(3)], axis=1)
    alone = np.bincount(i, minlength=len(fn)) == 1
    length = np.linalg.norm(acc, axis=1, keepdims=True)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where((length > 0) & ~alone[:, None], acc / length, fn)


def is_flat(normals: np.ndarray) -> bool:
    """Whether every face's three corner normals are equal (the mesh shades faceted)."""
    n = normals.reshape(-1, 3, 3)
    return bool((n == n[:, :1]).all())


def uv_jacobians(positions: np.ndarray, uvs: np.ndarray, min_det: float = 0.0):
    """(dP/du (F, 3), dP/dv (F, 3), det (F,)) of each triangle's affine map from UV to position, as
    d20.tese computes them: [e1 e2] = [Pu Pv] [[du1 du2], [dv1 dv2]]; 0 where |det| <= min_det."""
    p, uv = positions.reshape(-1, 3, 3), uvs.reshape(-1, 3, 2)
    e1, e2 = p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]
    t1, t2 = uv[:, 1] - uv[:, 0], uv[:, 2] - uv[:, 0]
    det = t1[:, 0] * t2[:, 1] - t1[:, 1] * t2[:, 0]
    ok = np.abs(det) > min_det
    inv = np.where(ok, 1.0 / np.where(ok, det, 1.0), 0.0)[:, None]
    return (t2[:, 1:2] * e1 - t1[:, 1:2] * e2) * inv, (t1[:, 0:1] * e2 - t2[:, 0:1] * e1) * inv, det


def vertex_tangents(positions: np.ndarray, normals: np.ndarray, uvs: np.ndarray) -> np.ndarray:
    """(3F, 4) per-corner unit tangents and handedness w = +-1 (MikkTSpace's convention, module docstring)."""
    tan, bit, det = uv_jacobians(positions, uvs, 1e-20)      # dP/du, dP/dv
    sign = np.where(det < 0, -1.0, 1.0)
    weight = corner_angles(positions.reshape(-1, 3, 3)).ravel()
    t_c, b_c, s_c = (np.repeat(a, 3, axis=0) for a in (tan, bit, sign))
    # Corners share a frame where position, normal, UV and handedness agree (MikkTSpace splits the rest).
    group = _groups(positions, normals, uvs, s_c)
    ut, ub = _unit(t_c) * weight[:, None], _unit(b_c) * weight[:, None]
    acc_t = np.stack([np.bincount(group, weights=ut[:, c]) for c in range(3)], axis=1)[group]
    acc_b = np.stack([np.bincount(group, weights=ub[:, c]) for c in range(3)], axis=1)[group]
    n = _unit(normals)
    t = acc_t - n * np.einsum("ij,ij->i", acc_t, n)[:, None]
    t = np.where(np.linalg.norm(t, axis=1, keepdims=True) > 1e-12, t, _any_perpendicular(n))
    t = _unit(t)
    w = np.where(np.einsum("ij,ij->i", np.cross(n, t), acc_b) < 0, -1.0, 1.0)
    return np.concatenate([t, w[:, None]], axis=1)


def _unit(v: np.ndarray) -> np.ndarray:
    length = np.linalg.norm(v, axis=1, keepdims=True)
    return np.where(length > 0, v / np.where(length > 0, length, 1.0), 0.0)


def _any_perpendicular(n: np.ndarray) -> np.ndarray:
    """A unit vector perpendicular to each n (for corners whose UV mapping gives no tangent)."""
    helper = np.where(np.abs(n[:, :1]) < 0.9, [[1.0, 0.0, 0.0]], [[0.0, 1.0, 0.0]])
    return _unit(np.cross(n, helper))

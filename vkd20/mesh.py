"""The d20: a regular icosahedron (circumradius 1, 20 flat faces, 60 vertices), plus OBJ in and out.

Each face is wound counter-clockwise seen from outside, and its corners map to its number's atlas
triangle (bottom-left, bottom-right, top) so the UV map keeps the face's orientation (handedness +1).
Opposite faces carry numbers that sum to 21, as on a real die.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from vkd20.assets import layout
from vkd20.errors import UserError
from vkd20.frames import tangent_frame
from vkd20.output import atomic_write_text

# The face the default camera looks at most directly gets 20; its opposite gets 1.
FRONT_DIRECTION = np.array([math.sin(math.radians(25)), math.sin(math.radians(20)), math.cos(math.radians(25))])


@dataclass
class Mesh:
    """Non-indexed triangles: corner k of face f is vertex 3f+k."""

    positions: np.ndarray        # (3F, 3) float64
    normals: np.ndarray          # (3F, 3) per-face normal at each corner
    uvs: np.ndarray              # (3F, 2) v up
    face_names: list[str]
    _tangents: np.ndarray | None = field(default=None, repr=False)

    @property
    def face_count(self) -> int:
        return len(self.positions) // 3

    def tangents(self) -> np.ndarray:
        """(3F, 4): per-face unit tangent and handedness, computed on first use (normal mapping only)."""
        if self._tangents is None:
            out = np.zeros((len(self.positions), 4))
            for f in range(self.face_count):
                s = slice(3 * f, 3 * f + 3)
                t, w = tangent_frame(self.positions[s], self.uvs[s], self.normals[3 * f])
                out[s, :3], out[s, 3] = t, w
            self._tangents = out
        return self._tangents

    def vertex_data(self, with_tangents: bool) -> np.ndarray:
        """Interleaved float32: position, normal, uv (+ tangent when normal mapping)."""
        cols = [self.positions, self.normals, self.uvs]
        if with_tangents:
            cols.append(self.tangents())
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
    p = mesh.positions.reshape(-1, 3, 3)
    uv = mesh.uvs.reshape(-1, 3, 2)
    n = mesh.normals.reshape(-1, 3, 3)
    pos, uvs, nrm, names = [], [], [], []
    for f in range(len(p)):
        a, b, c = p[f]
        ua, ub, uc = uv[f]
        ab, bc, ca = (a + b) / 2, (b + c) / 2, (c + a) / 2
        uab, ubc, uca = (ua + ub) / 2, (ub + uc) / 2, (uc + ua) / 2
        for tri, tuv in (((a, ab, ca), (ua, uab, uca)), ((ab, b, bc), (uab, ub, ubc)),
                         ((ca, bc, c), (uca, ubc, uc)), ((ab, bc, ca), (uab, ubc, uca))):
            pos.append(tri)
            uvs.append(tuv)
            nrm.append(n[f])
            names.append(mesh.face_names[f])
    return Mesh(np.array(pos).reshape(-1, 3), np.array(nrm).reshape(-1, 3), np.array(uvs).reshape(-1, 2), names)


# ---- OBJ ------------------------------------------------------------------------------------------
def write_obj(mesh: Mesh, path: Path) -> None:
    """v, vt, vn and one group per face (`g n1` ... `g n20`). OBJ's vt has v up, like ours."""
    lines = ["# vkd20 d20 mesh: circumradius 1, faces CCW from outside"]
    lines += [f"v {x:.9f} {y:.9f} {z:.9f}" for x, y, z in mesh.positions]
    lines += [f"vt {u:.9f} {w:.9f}" for u, w in mesh.uvs]
    lines += [f"vn {x:.9f} {y:.9f} {z:.9f}" for x, y, z in mesh.normals]
    for f, name in enumerate(mesh.face_names):
        i = 3 * f + 1
        lines += [f"g {name}", f"f {i}/{i}/{i} {i + 1}/{i + 1}/{i + 1} {i + 2}/{i + 2}/{i + 2}"]
    atomic_write_text(path, "\n".join(lines) + "\n")


def read_obj(path: Path) -> Mesh:
    """Triangles (polygons fan-split) with vt required; normals are recomputed per face (flat)."""
    path = Path(path)
    try:
        text = path.read_text()
    except (OSError, UnicodeDecodeError) as exc:
        raise UserError(f"cannot read mesh {path}: {exc.strerror if isinstance(exc, OSError) else exc}") from exc
    vs, vts = [], []
    pos, uv, names = [], [], []
    group = "g0"
    for lineno, line in enumerate(text.splitlines(), 1):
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
            elif parts[0] == "g":
                group = parts[1] if len(parts) > 1 else group
            elif parts[0] == "f":
                corners = []
                for c in parts[1:]:
                    idx = c.split("/")
                    if len(idx) < 2 or not idx[1]:
                        raise ValueError("face corner without a vt index")
                    vi, ti = int(idx[0]), int(idx[1])
                    vi = vi - 1 if vi > 0 else len(vs) + vi
                    ti = ti - 1 if ti > 0 else len(vts) + ti
                    if not (0 <= vi < len(vs) and 0 <= ti < len(vts)):
                        raise ValueError("index out of range")
                    corners.append((vi, ti))
                if len(corners) < 3:
                    raise ValueError("face with fewer than 3 corners")
                for k in range(1, len(corners) - 1):
                    tri = [corners[0], corners[k], corners[k + 1]]
                    pos.append([vs[i] for i, _ in tri])
                    uv.append([vts[t] for _, t in tri])
                    names.append(group)
        except ValueError as exc:
            raise UserError(f"{path}:{lineno}: bad OBJ line {line.strip()!r}: {exc}") from exc
    if not pos:
        raise UserError(f"{path}: no faces in OBJ file")
    p = np.array(pos, dtype=np.float64)
    if not np.all(np.isfinite(p)):
        raise UserError(f"{path}: non-finite vertex position")
    normals = []
    for tri in p:
        c = np.cross(tri[1] - tri[0], tri[2] - tri[0])
        length = np.linalg.norm(c)
        normals.append(c / length if length > 0 else np.array([0.0, 0.0, 1.0]))
    nrm = np.repeat(np.array(normals), 3, axis=0)
    return Mesh(p.reshape(-1, 3), nrm, np.array(uv, dtype=np.float64).reshape(-1, 2), names)

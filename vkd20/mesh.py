"""The d20: a regular icosahedron (circumradius 1, 20 flat faces, 60 vertices), plus OBJ in and out.

Each face is wound counter-clockwise seen from outside, and its corners map to its number's atlas
triangle (bottom-left, bottom-right, top) so the UV map keeps the face's orientation (handedness +1).
Opposite faces carry numbers that sum to 21, as on a real die.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from vkd20.assets import layout
from vkd20.errors import UserError
from vkd20.frames import tangent_frames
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
            per_face = tangent_frames(self.positions.reshape(-1, 3, 3), self.uvs.reshape(-1, 3, 2),
                                      self.normals[0::3])
            self._tangents = np.repeat(per_face, 3, axis=0)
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


# Coordinates beyond these cannot be rendered meaningfully in float32 (positions through the projection,
# texture coordinates to a thousandth of a texel cycle); larger values are refused, not rendered as noise.
MAX_COORDINATE = 1e6
MAX_TEXCOORD = 1e4

_V = re.compile(rb"^v[ \t]+([^\n\r#]*)", re.MULTILINE)
_VT = re.compile(rb"^vt[ \t]+([^\n\r#]*)", re.MULTILINE)
_FG = re.compile(rb"^([fg])(?:[ \t]+([^\n\r#]*))?", re.MULTILINE)


def read_obj(path: Path) -> Mesh:
    """Triangles (polygons fan-split) with vt required; normals are recomputed per face (flat).

    Vectorised: a regular file (every face a triangle with positive v/vt or v/vt/vn indices, every v three
    numbers, every vt two or three) is parsed by numpy in one pass, about a second per million triangles;
    anything else takes the line-by-line reader, which also names the line of any error. Comments may hold
    any bytes (the file is read as Latin-1; only ASCII means anything in OBJ).
    """
    path = Path(path)
    try:
        raw = path.read_bytes()
    except OSError as exc:
        raise UserError(f"cannot read mesh {path}: {exc.strerror}") from exc
    parsed = _read_obj_fast(raw)
    if parsed is None:
        parsed = _read_obj_lines(path, raw.decode("latin-1"))
    p, uv, names = parsed
    if len(p) == 0:
        raise UserError(f"{path}: no faces in OBJ file")
    for what, arr, limit in (("vertex position", p, MAX_COORDINATE), ("texture coordinate", uv, MAX_TEXCOORD)):
        if not np.isfinite(arr).all():
            raise UserError(f"{path}: non-finite {what} (nan or inf)")
        big = float(np.abs(arr).max())
        if big > limit:
            raise UserError(f"{path}: {what} {big:.3g} is beyond the supported range +-{limit:g}")
    c = np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0])
    length = np.linalg.norm(c, axis=1)
    with np.errstate(divide="ignore", invalid="ignore"):
        normals = np.where((length > 0)[:, None], c / length[:, None], [0.0, 0.0, 1.0])
    return Mesh(p.reshape(-1, 3), np.repeat(normals, 3, axis=0), uv.reshape(-1, 2), names)


def _numbers(lines: list[bytes], dtype, per_line: int) -> np.ndarray | None:
    """All lines' numbers as an (N, per_line) array, or None if a line has another count or a bad token."""
    if not lines:
        return np.zeros((0, per_line), dtype)
    tokens = b" ".join(lines).split()
    if len(tokens) != per_line * len(lines):
        return None
    try:
        return np.array(tokens).astype(dtype).reshape(-1, per_line)
    except ValueError:
        return None


def _read_obj_fast(raw: bytes):
    vs = _numbers(_V.findall(raw), np.float64, 3)
    vt_lines = _VT.findall(raw)
    vts = _numbers(vt_lines, np.float64, 2)
    if vts is None:                      # u v w: keep u v
        three = _numbers(vt_lines, np.float64, 3)
        vts = None if three is None else three[:, :2]
    records = _FG.findall(raw)
    faces = [rest for kind, rest in records if kind == b"f"]
    if vs is None or vts is None or not faces or not faces[0].split():
        return None
    first = faces[0].split()[0]
    per_corner = first.count(b"/") + 1
    if per_corner not in (2, 3) or b"//" in first:
        return None
    idx = _numbers([f.replace(b"/", b" ") for f in faces], np.int64, 3 * per_corner)
    if (idx is None or idx.min() < 1 or idx[:, 0::per_corner].max() > len(vs)
            or idx[:, 1::per_corner].max() > len(vts)):
        return None                      # polygons, relative indices, missing vt, out of range: line by line
    names, group = [], "g0"
    for kind, rest in records:
        if kind == b"g":
            group = rest.split()[0].decode("latin-1") if rest.split() else group
        else:
            names.append(group)
    return vs[idx[:, 0::per_corner] - 1], vts[idx[:, 1::per_corner] - 1], names


def _read_obj_lines(path: Path, text: str):
    """The general reader: any polygon, relative indices; errors name the line."""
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
    return (np.array(pos, dtype=np.float64).reshape(-1, 3, 3), np.array(uv, dtype=np.float64).reshape(-1, 3, 2),
            names)

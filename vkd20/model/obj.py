"""Wavefront OBJ in and out: v, vt, vn, polygon faces (fan-split), groups, `usemtl` runs and the MTL
(vkd20/model/materials.py).

Faces may give `v`, `v/vt`, `v/vt/vn` or `v//vn` corners, with positive or negative (relative) indices and
line continuations. A face without texture coordinates gets uv 0, and a part without them draws no texture:
a map_Kd on it is one warning. Every failure names the file and the line.
"""

from __future__ import annotations

import dataclasses
import warnings
from pathlib import Path

import numpy as np

from vkd20.atomic import atomic_write_text
from vkd20.errors import UserError, show
from vkd20.model.materials import MeshMaterial, read_obj_materials, used_materials
from vkd20.model.mesh import MAX_COORDINATE, MAX_TEXCOORD, Mesh, MeshPart, placed, placement
from vkd20.resources import searched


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



def read_obj(path: Path) -> Mesh:
    """Triangles (polygons fan-split), with uv 0 where a face has no vt; the file's vn where every corner has
    one (else flat face normals, smoothed later as the scene asks: vkd20/model/normals.py); the MTL material
    (vkd20/model/materials.py).

    Vectorised: a regular file (every face a triangle with positive v, v/vt, v/vt/vn or v//vn indices, every v three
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
    if parsed is None or not _in_range(parsed[0], parsed[1]):      # (the line reader names the bad line)
        parsed = _read_obj_lines(path, raw.decode("latin-1"))
    p, uv, names, file_normals, notes, face_materials, without_uv = parsed
    if len(p) == 0:
        raise UserError(f"{path}: no faces in OBJ file")
    origin, unit = placement(path, p.reshape(-1, 3))
    normals = None
    if file_normals is not None:
        length = np.linalg.norm(file_normals, axis=2, keepdims=True)
        if np.isfinite(file_normals).all() and (length > 0).all():
            normals = (file_normals / length).reshape(-1, 3)
    by_name = read_obj_materials(path, raw, uses)
    runs = _material_runs(face_materials, by_name) if len(uses) > 1 else ()
    material = runs[0].material if runs else by_name.get(uses[0] if uses else None)
    if without_uv is not None:
        runs, material = _untextured(path, runs, material, without_uv)
    if notes:          # said with the frame's warnings, as an MTL's are
        m = material or MeshMaterial(path.name)
        material = dataclasses.replace(m, warnings=(*m.warnings, *notes))
        runs = (dataclasses.replace(runs[0], material=material), *runs[1:]) if runs else ()
    mesh = placed(p, uv, names, origin, unit, normals, material)
    mesh.parts = runs
    return mesh


def _in_range(p: np.ndarray, uv: np.ndarray) -> bool:
    """Every position and texture coordinate finite and within what the renderer takes."""
    return bool(np.all(np.abs(p) <= MAX_COORDINATE) and np.all(np.abs(uv) <= MAX_TEXCOORD))


def _untextured(path: Path, runs: tuple[MeshPart, ...], material, without_uv: np.ndarray):
    """Parts whose faces have no vt draw no texture: their material's map_Kd and bump map are dropped with one
    warning; a part where only some faces lack vt keeps its maps (those faces read texel (0, 0)), said once."""
    def fix(m, lacking: np.ndarray):
        if m is None or not (m.albedo or m.normal) or not lacking.any():
            return m
        if lacking.all():
            note = (f"{path}: material {m.name!r} has a texture map but its faces have no texture coordinates (vt): "
                    "drawn without the map")
            return dataclasses.replace(m, albedo=None, normal=None, warnings=(*m.warnings, note))
        note = (f"{path}: {int(lacking.sum())} of material {m.name!r}'s {len(lacking)} triangles have no texture "
                "coordinates (vt): they read its map at (0, 0)")
        return dataclasses.replace(m, warnings=(*m.warnings, note))

    if not runs:
        return runs, fix(material, without_uv)
    out = tuple(dataclasses.replace(r, material=fix(r.material, without_uv[r.start // 3:(r.start + r.count) // 3]))
                for r in runs)
    return out, out[0].material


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
    slashes = f_text.count(b"/")
    # v, v/vt, v/vt/vn or v//vn at every corner: the columns each corner holds (v first)
    if slashes == 0:
        per_corner, has_vt, has_vn = 1, False, False
    elif f_text.count(b"//") * 2 == slashes == 6 * n_f:
        per_corner, has_vt, has_vn = 2, False, True
    elif slashes in (3 * n_f, 6 * n_f) and b"//" not in f_text:
        per_corner, has_vt, has_vn = slashes // (3 * n_f) + 1, True, slashes == 6 * n_f
    else:
        return None
    idx = _table(f_text.replace(b"/", b" "), b"f", n_f, 3 * per_corner, np.int64)
    if idx is None or idx.min() < 1 or idx[:, 0::per_corner].max() > len(vs):
        return None                      # polygons, relative indices, out of range: line by line
    if has_vt and idx[:, 1::per_corner].max() > len(vts):
        return None
    normals = None
    if has_vn:
        vns = _table(lines.text(5), b"vn", lines.count(5), 3, np.float64)
        if vns is None or idx[:, per_corner - 1::per_corner].max() > len(vns):
            return None
        normals = vns[idx[:, per_corner - 1::per_corner] - 1]
    names = _group_names(lines)
    uv = vts[idx[:, 1::per_corner] - 1] if has_vt else np.zeros((n_f, 3, 2))
    return vs[idx[:, 0::per_corner] - 1], uv, names, normals, [], None, (None if has_vt else np.ones(n_f, bool))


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


def _note_out_of_range(bad: dict, kind: str, index: int, values: list[float], lineno: int) -> None:
    """A v or vt line the renderer cannot take (non-finite, or beyond MAX_COORDINATE / MAX_TEXCOORD), kept
    to be refused only if a face uses it."""
    what, limit = ("vertex position", MAX_COORDINATE) if kind == "v" else ("texture coordinate", MAX_TEXCOORD)
    if not all(np.isfinite(values)):
        bad[(kind, index)] = (lineno, f"non-finite {what} (nan or inf)")
    elif max(map(abs, values)) > limit:
        bad[(kind, index)] = (lineno, f"{what} {max(map(abs, values)):.3g} is beyond the supported range "
                                      f"+-{limit:g}")


def _face_corner(corner: str, counts: tuple[int, int, int], present: tuple[bool, bool], dangling: dict[str, int],
                 lineno: int) -> tuple[int, int | None, int | None]:
    """One `v`, `v/vt`, `v/vt/vn` or `v//vn` corner of an f line as 0-based indices (None: not given); a vt or
    vn index into a file without any such line becomes None and is noted in `dangling` (the kind -> the
    first line naming one)."""
    idx = corner.split("/")
    if len(idx) > 3:
        raise ValueError(f"face corner {corner!r} has more than v/vt/vn")
    nv, nt, nn = counts
    vi = int(idx[0])
    ti = int(idx[1]) if len(idx) > 1 and idx[1] else None
    ni = int(idx[2]) if len(idx) > 2 and idx[2] else None
    for what, i in (("vertex", vi), ("texture coordinate", ti), ("normal", ni)):
        if i == 0:
            raise ValueError(f"{what} index 0 (OBJ counts from 1, or back from -1)")
    vi = vi - 1 if vi > 0 else nv + vi
    ti = None if ti is None else ti - 1 if ti > 0 else nt + ti
    ni = None if ni is None else ni - 1 if ni > 0 else nn + ni
    if ni is not None and not present[1]:
        dangling.setdefault("vn", lineno)
        ni = None
    if ti is not None and not present[0]:
        dangling.setdefault("vt", lineno)
        ti = None
    for what, i, n, key in (("vertex", vi, nv, "v"), ("texture coordinate", ti, nt, "vt"), ("normal", ni, nn, "vn")):
        if i is not None and not 0 <= i < n:
            raise ValueError(f"{what} index {corner.split('/')[('v', 'vt', 'vn').index(key)]} is out of range "
                             f"({n} {key} lines before this one)")
    return vi, ti, ni


def _read_obj_lines(path: Path, text: str):
    """The general reader: any polygon, relative indices; errors name the line. Faces that name vn (or vt)
    indices in a file without any vn (vt) line, as some exporters write them, get computed normals (texture
    coordinates 0) and one warning naming the first such line; an index beyond lines the file does have
    stays an error."""
    vs, vts, vns = [], [], []
    pos, uv, nrm, names, materials, without_uv = [], [], [], [], [], []
    bad: dict[tuple[str, int], tuple[int, str]] = {}   # (kind, index) of a v or vt it cannot take -> (line, why)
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
            if parts[0] in ("v", "vt", "vn"):
                table, size = {"v": (vs, 3), "vt": (vts, 2), "vn": (vns, 3)}[parts[0]]
                values = [float(x) for x in parts[1:size + 1]]
                if len(values) != size:
                    raise ValueError(f"{parts[0]} needs {size} numbers")
                if parts[0] != "vn":
                    _note_out_of_range(bad, parts[0], len(table), values, lineno)
                table.append(values)
            elif parts[0] == "g":
                group = parts[1] if len(parts) > 1 else group
            elif parts[0] == "usemtl":
                material = " ".join(parts[1:]) or None
            elif parts[0] == "f":
                corners = [_face_corner(c, (len(vs), len(vts), len(vns)), (has_vt, has_vn), dangling, lineno)
                           for c in parts[1:]]
                if len(corners) < 3:
                    raise ValueError("face with fewer than 3 corners")
                for key in [("v", i) for i, _, _ in corners] + [("vt", t) for _, t, _ in corners]:
                    if key in bad:
                        where, text = bad[key]
                        raise UserError(f"{path}:{where}: {text} (used by the face on line {lineno})")
                for k in range(1, len(corners) - 1):
                    tri = [corners[0], corners[k], corners[k + 1]]
                    pos.append([vs[i] for i, _, _ in tri])
                    uv.append([vts[t] if t is not None else [0.0, 0.0] for _, t, _ in tri])
                    nrm.append([vns[n] if n is not None else [np.nan] * 3 for _, _, n in tri])
                    names.append(group)
                    materials.append(material)
                    without_uv.append(any(t is None for _, t, _ in tri))
        except ValueError as exc:
            raise UserError(f"{path}:{lineno}: bad OBJ line {show(line.strip(), 80)}: {exc}") from exc
    normals = np.array(nrm, dtype=np.float64).reshape(-1, 3, 3)
    what = {"vn": "normals are computed", "vt": "texture coordinates are 0"}
    notes = [f"{path}:{line}: faces name {kind} indices but the file has no {kind} lines: {what[kind]}"
             for kind, line in dangling.items()]
    # the file's normals only where every corner has one (a file that gives some is treated as giving none)
    return (np.array(pos, dtype=np.float64).reshape(-1, 3, 3), np.array(uv, dtype=np.float64).reshape(-1, 3, 2),
            names, normals if len(normals) and not np.isnan(normals).any() else None, notes, materials,
            np.array(without_uv, bool) if any(without_uv) else None)

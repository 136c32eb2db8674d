"""Mutations of real model files, as Hypothesis strategies, for the loaders' fuzz test (tests/test_fuzz.py).

A case is a seed model (the vendored glTF files, plus a .gltf and an OBJ with its MTL made here to reach
what those lack: strips, a sparse accessor, an animation, a camera, a light, OBJ polygons and materials)
and a few mutations of it, each drawn from Hypothesis (so a failure shrinks to the fewest, simplest):

- glTF JSON: a value replaced (an index moved by a little or a lot, a number made huge, negative, NaN-like or
  1e308, a string, null, a list, an object), a key removed, an array item dropped or repeated, a base64
  payload cut or its bytes changed; a GLB is rebuilt around its mutated JSON, or its bytes cut at any point.
- OBJ and MTL: a token replaced (an index, a number, a word), a line dropped, repeated or swapped.
"""

from __future__ import annotations

import base64
import json
import struct
from pathlib import Path

import numpy as np
from hypothesis import strategies as st

ROOT = Path(__file__).resolve().parent
MODELS = ROOT / "models"
VENDORED = ("BoxTextured.glb", "BoxVertexColors.gltf", "CesiumMilkTruck.glb")

VALUES = st.one_of(
    st.integers(-3, 40), st.sampled_from([2 ** 31, 2 ** 53, 10 ** 18, -(2 ** 63), 1e308, 1e-308, 0.5, -0.0]),
    st.floats(allow_nan=False, allow_infinity=False, width=32), st.text(max_size=6), st.none(), st.booleans(),
    st.lists(st.integers(-2, 5), max_size=3), st.just({}), st.just({"index": 0}))


def synthetic_gltf() -> dict:
    """A .gltf of our own: a quad as a triangle strip with normals and uvs, a sparse accessor raising one
    vertex, a rotation animation, a perspective camera and a point light (KHR_lights_punctual)."""
    p = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0]], np.float32)
    n = np.tile(np.array([0, 0, 1], np.float32), (4, 1))
    uv = np.array([[0, 1], [1, 1], [0, 0], [1, 0]], np.float32)
    strip = np.array([0, 1, 2, 3], np.uint16)
    sparse_index, sparse_value = np.array([3], np.uint16), np.array([[1, 1, 0.5]], np.float32)
    times = np.array([0, 1], np.float32)
    rotations = np.array([[0, 0, 0, 1], [0, 0, 0.7071068, 0.7071068]], np.float32)
    blobs = [p, n, uv, strip, sparse_index, sparse_value, times, rotations]
    data, views = b"", []
    for b in blobs:
        data += b"\0" * (-len(data) % 4)
        views.append({"buffer": 0, "byteOffset": len(data), "byteLength": b.nbytes})
        data += b.tobytes()
    acc = lambda v, c, t, k, **kw: {"bufferView": v, "componentType": c, "count": k, "type": t, **kw}  # noqa: E731
    return {
        "asset": {"version": "2.0"}, "scene": 0, "scenes": [{"nodes": [0, 1, 2]}],
        "extensionsUsed": ["KHR_lights_punctual"],
        "extensions": {"KHR_lights_punctual": {"lights": [{"type": "point", "intensity": 5.0, "range": 9.0}]}},
        "nodes": [{"mesh": 0, "rotation": [0, 0, 0, 1]}, {"camera": 0, "translation": [0.5, 0.5, 3]},
                  {"translation": [0, 0, 2], "extensions": {"KHR_lights_punctual": {"light": 0}}}],
        "cameras": [{"type": "perspective", "perspective": {"yfov": 0.8, "znear": 0.1}}],
        "meshes": [{"primitives": [{"attributes": {"POSITION": 0, "NORMAL": 1, "TEXCOORD_0": 2}, "indices": 3,
                                    "mode": 5, "material": 0}]}],
        "materials": [{"pbrMetallicRoughness": {"baseColorFactor": [0.8, 0.3, 0.2, 1], "metallicFactor": 0}}],
        "accessors": [acc(0, 5126, "VEC3", 4, min=[0, 0, 0], max=[1, 1, 0],
                          sparse={"count": 1, "indices": {"bufferView": 4, "componentType": 5123},
                                  "values": {"bufferView": 5}}),
                      acc(1, 5126, "VEC3", 4), acc(2, 5126, "VEC2", 4), acc(3, 5123, "SCALAR", 4),
                      acc(6, 5126, "SCALAR", 2, min=[0], max=[1]), acc(7, 5126, "VEC4", 2)],
        "animations": [{"samplers": [{"input": 4, "output": 5}],
                        "channels": [{"sampler": 0, "target": {"node": 0, "path": "rotation"}}]}],
        "bufferViews": views,
        "buffers": [{"byteLength": len(data),
                     "uri": "data:application/octet-stream;base64," + base64.b64encode(data).decode()}],
    }


SYNTHETIC_OBJ = """# a cube of quads, a triangle and a pentagon, two materials, negative and v//vn indices
mtllib cube.mtl
v -1 -1 -1
v 1 -1 -1
v 1 1 -1
v -1 1 -1
v -1 -1 1
v 1 -1 1
v 1 1 1
v -1 1 1
vt 0 0
vt 1 0
vt 1 1
vt 0 1
vn 0 0 1
usemtl red
f 5/1 6/2 7/3 8/4
f 1/1 4/4 3/3 2/2
f 1/1 2/2 6/2 5/1
usemtl blue
f -5/1 -4/2 -3/3 -2/4 -1/1
f 2//1 3//1 7//1
g side
f 4/1 8/2 7/3 3/4
"""
SYNTHETIC_MTL = """newmtl red
Kd 0.8 0.1 0.1
Ks 0.2 0.2 0.2
Ns 20
newmtl blue
Kd 0.1 0.2 0.9
d 0.9
"""


def seeds(folder: Path) -> dict[str, Path]:
    """The seed models, copied or written into `folder`: name -> path."""
    out = {}
    for name in VENDORED:
        out[name] = folder / name
        out[name].write_bytes((MODELS / name).read_bytes())
    out["synthetic.gltf"] = folder / "synthetic.gltf"
    out["synthetic.gltf"].write_text(json.dumps(synthetic_gltf()))
    out["cube.obj"] = folder / "cube.obj"
    out["cube.obj"].write_text(SYNTHETIC_OBJ)
    (folder / "cube.mtl").write_text(SYNTHETIC_MTL)
    return out


# ---- glTF -----------------------------------------------------------------------------------------
def _paths(value, prefix=()) -> list[tuple]:
    """Every JSON path below value (a key or an index per step), the root left out."""
    out = []
    if isinstance(value, dict):
        for k, v in value.items():
            out.append(prefix + (k,))
            out += _paths(v, prefix + (k,))
    elif isinstance(value, list):
        for i, v in enumerate(value[:8]):          # (long arrays: their first items stand for the rest)
            out.append(prefix + (i,))
            out += _paths(v, prefix + (i,))
    return out


def _parent(doc, path):
    for step in path[:-1]:
        doc = doc[step]
    return doc


@st.composite
def json_mutation(draw, doc: dict) -> dict:
    """doc with one mutation (in place on a copy)."""
    doc = json.loads(json.dumps(doc))
    paths = _paths(doc)
    path = paths[draw(st.integers(0, len(paths) - 1))]
    parent, key = _parent(doc, path), path[-1]
    value = parent[key]
    kind = draw(st.sampled_from(["replace", "nudge", "remove", "drop", "repeat", "base64"]))
    if kind == "nudge" and isinstance(value, (int, float)) and not isinstance(value, bool):
        parent[key] = value + draw(st.sampled_from([1, -1, 2, 7, -1000, 10 ** 6]))
    elif kind == "remove":
        del parent[key]
    elif kind in ("drop", "repeat") and isinstance(value, list) and value:
        k = draw(st.integers(0, len(value) - 1))
        value.insert(k, value[k]) if kind == "repeat" else value.pop(k)
    elif kind == "base64" and isinstance(value, str) and value.startswith("data:"):
        head, _, body = value.partition(",")
        raw = bytearray(base64.b64decode(body))
        if draw(st.booleans()) or not raw:
            raw = raw[:draw(st.integers(0, max(len(raw) - 1, 0)))]
        else:
            k = draw(st.integers(0, len(raw) - 1))
            raw[k] = draw(st.integers(0, 255))
        encoded = base64.b64encode(bytes(raw)).decode()
        parent[key] = f"{head},{encoded[:-draw(st.integers(0, 2))] if draw(st.booleans()) else encoded}"
    else:
        parent[key] = draw(VALUES)
    return doc


def split_glb(raw: bytes) -> tuple[dict, bytes]:
    size = struct.unpack_from("<I", raw, 12)[0]
    doc = json.loads(raw[20:20 + size])
    rest = raw[20 + size:]
    return doc, (rest[8:8 + struct.unpack_from("<I", rest, 0)[0]] if len(rest) >= 8 else b"")


def join_glb(doc: dict, blob: bytes) -> bytes:
    text = json.dumps(doc).encode()
    text += b" " * (-len(text) % 4)
    blob += b"\0" * (-len(blob) % 4)
    body = struct.pack("<II", len(text), 0x4E4F534A) + text + struct.pack("<II", len(blob), 0x004E4942) + blob
    return struct.pack("<4sII", b"glTF", 2, 12 + len(body)) + body


@st.composite
def gltf_case(draw, raw: bytes, binary: bool) -> bytes:
    """A mutated .gltf or .glb: 1-3 JSON mutations, or (GLB) its bytes cut or changed."""
    if binary and draw(st.integers(0, 5)) == 0:
        data = bytearray(raw)
        if draw(st.booleans()):
            return bytes(data[:draw(st.integers(0, len(data) - 1))])
        for _ in range(draw(st.integers(1, 4))):
            data[draw(st.integers(0, len(data) - 1))] = draw(st.integers(0, 255))
        return bytes(data)
    doc, blob = split_glb(raw) if binary else (json.loads(raw), b"")
    for _ in range(draw(st.integers(1, 3))):
        doc = draw(json_mutation(doc))
    return join_glb(doc, blob) if binary else json.dumps(doc).encode()


# ---- OBJ ------------------------------------------------------------------------------------------
TOKENS = st.one_of(st.sampled_from(["0", "-1", "-100", "99", "1e308", "nan", "inf", "-inf", "1/", "/1", "//",
                                    "1//", "1/2/3/4", "x", "", "\\", "f", "v", "usemtl", "mtllib"]),
                   st.integers(-20, 20).map(str), st.text(alphabet="0123456789/.-e ", max_size=6))


@st.composite
def text_case(draw, text: str) -> str:
    """1-3 mutations of an OBJ's or MTL's lines and tokens."""
    lines = text.splitlines()
    for _ in range(draw(st.integers(1, 3))):
        k = draw(st.integers(0, len(lines) - 1))
        kind = draw(st.sampled_from(["token", "token", "drop", "repeat", "swap"]))
        if kind == "token":
            words = lines[k].split(" ")
            w = draw(st.integers(0, len(words) - 1))
            words[w] = draw(TOKENS)
            lines[k] = " ".join(words)
        elif kind == "drop" and len(lines) > 1:
            lines.pop(k)
        elif kind == "repeat":
            lines.insert(k, lines[k])
        else:
            j = draw(st.integers(0, len(lines) - 1))
            lines[k], lines[j] = lines[j], lines[k]
    return "\n".join(lines) + "\n"

"""A malformed model is refused by name: one line naming the file and the JSON pointer (glTF) or the line
(OBJ), exit 2, nothing written. Each case below is a crash that the loader had before its checks (the
fuzz run of issue 50, tests/test_fuzz.py), named by what it raised then."""

from __future__ import annotations

import contextlib
import io
import json
import os
import pathlib
import struct

import numpy as np
import pytest

from tests import fuzzing
from vkd20.cli import main
from vkd20.model.gltf import read_gltf
from vkd20.model.gltf.nodes import triangle_list


def _run(argv: list[str]) -> tuple[int, str]:
    err = io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
        rc = main(argv)
    return rc, err.getvalue()


def _refused(tmp_path, doc: dict | bytes, suffix: str = ".gltf") -> str:
    """The one error line `vkd20 render` gives for the document (exit 2, no output)."""
    path = tmp_path / f"model{suffix}"
    path.write_bytes(doc if isinstance(doc, bytes) else json.dumps(doc).encode())
    out = tmp_path / "out.png"
    rc, err = _run(["render", str(path), "-o", str(out), "--size", "32x32", "--samples", "1"])
    lines = err.strip().splitlines()
    assert rc == 2 and len(lines) == 1 and lines[0].startswith("error:"), err
    assert "internal failure" not in err and str(path) in lines[0], err
    assert not out.exists() and not list(tmp_path.glob(".out*")), list(tmp_path.iterdir())
    return lines[0]


def _set(doc: dict, pointer: str, value) -> dict:
    """doc with the value at a JSON pointer replaced (or, value ..., removed)."""
    *steps, last = [int(s) if s.isdigit() else s for s in pointer.strip("/").split("/")]
    parent = doc
    for s in steps:
        parent = parent[s]
    if value is ...:
        del parent[last]
    else:
        parent[last] = value
    return doc


# (what the old loader raised, JSON pointer, new value (... removes it), what the line must say)
CASES = [
    ("IndexError: list index out of range", "/meshes/0/primitives/0/attributes/POSITION", 99,
     "/meshes/0/primitives/0/attributes/POSITION: 99 is out of range (6 accessors)"),
    ("IndexError: index out of bounds for size 0 (uv[tri] of a shorter TEXCOORD_0)", "/accessors/2/count", 2,
     "/meshes/0/primitives/0: its attributes differ in count (POSITION 4, NORMAL 4, TEXCOORD_0 2)"),
    ("KeyError: None (COMPONENTS[componentType])", "/accessors/1/componentType", ...,
     "/accessors/1: 'componentType' is a required property"),
    ("KeyError: '1e+308' (WIDTH[type])", "/accessors/1/type", "1e+308",
     "/accessors/1/type: '1e+308' is not a glTF accessor type"),
    ("KeyError: a node index of 1e18", "/scenes/0/nodes/0", 1e18, "/scenes/0/nodes/0: 1e+18 is not an integer"),
    ("TypeError: 'NoneType' object is not subscriptable", "/meshes/0/primitives/0/attributes", None,
     "/meshes/0/primitives/0/attributes: None is not of type 'object'"),
    ("TypeError: list indices must be integers, not dict", "/nodes/0/mesh", {},
     "/nodes/0/mesh: {} is not of type 'integer'"),
    ("AttributeError: 'NoneType' object has no attribute 'matrix'", "/nodes/1", None,
     "/nodes/1: None is not of type 'object'"),
    ("ValueError: strides incompatible with the buffer", "/bufferViews/0/byteStride", 4,
     "/bufferViews/0/byteStride: 4 is less than accessor 0's element size (12)"),
    ("OverflowError: cannot fit 'int' into an index-sized integer", "/accessors/1/count", 10 ** 20,
     "/accessors/1: reads bytes up to 1200000000000000000000, past the end of bufferView 1 (48 bytes)"),
    ("KeyError: a material index out of range", "/meshes/0/primitives/0/material", 3,
     "/meshes/0/primitives/0/material: 3 is out of range (1 materials)"),
    ("ValueError: a truncated base64 buffer", "/buffers/0/uri", "data:application/octet-stream;base64,AAAA",
     "/buffers/0/byteLength: 192 bytes, but its data URI has 3: truncated?"),
    ("binascii.Error: base64 that does not decode", "/buffers/0/uri", "data:application/octet-stream;base64,A",
     "/buffers/0/uri: its base64 data does not decode"),
    ("RecursionError or a hang: a node its own child", "/nodes/0/children", [0], "node 0 is its own child"),
    ("an unsupported componentType", "/accessors/3/componentType", 5127, "/accessors/3/componentType: 5127 is not"),
    ("a light index out of range", "/nodes/2/extensions/KHR_lights_punctual/light", 4,
     "/nodes/2/extensions/KHR_lights_punctual/light: 4 is out of range (1 lights)"),
    ("an animation sampler out of range", "/animations/0/channels/0/sampler", 2,
     "/animations/0/channels/0/sampler: 2 is out of range (1 samplers)"),
    ("a sparse view past its buffer view", "/accessors/0/sparse/count", 4,
     "/accessors/0/sparse/indices: reads bytes up to 8, past the end of bufferView 4 (2 bytes)"),
]


@pytest.mark.parametrize("old,pointer,value,expect", CASES, ids=[c[0].split(":")[0] + ":" + c[1] for c in CASES])
def test_a_malformed_gltf_is_one_line_naming_the_file_and_the_pointer(tmp_path, old, pointer, value, expect):
    line = _refused(tmp_path, _set(fuzzing.synthetic_gltf(), pointer, value))
    assert expect in line, line


def test_the_synthetic_model_itself_renders(tmp_path):
    """(the cases above each change one thing of a file that renders: strips, sparse, animation, camera, light)"""
    path = tmp_path / "ok.gltf"
    path.write_text(json.dumps(fuzzing.synthetic_gltf()))
    rc, err = _run(["render", str(path), "-o", str(tmp_path / "ok.png"), "--size", "32x32", "--samples", "1"])
    assert rc == 0 and (tmp_path / "ok.png").is_file(), err


def test_non_finite_numbers_and_node_forests_are_refused(tmp_path):
    text = json.dumps(fuzzing.synthetic_gltf())
    text = text.replace('"translation": [0.5, 0.5, 3]', '"translation": [0.5, 1e999, 3]')
    assert "/nodes/1/translation/1: inf is not a finite number" in _refused(tmp_path, text.encode())
    assert "NaN is not a JSON number" in _refused(tmp_path, text.replace("1e999", "NaN").encode())
    doc = fuzzing.synthetic_gltf()
    doc["nodes"][1]["children"] = [2]          # node 2 is also a scene root
    assert "/scenes/0/nodes/2: node 2 is a child of node 1" in _refused(tmp_path, doc)
    doc = fuzzing.synthetic_gltf()
    doc["scenes"][0]["nodes"] = [0]
    doc["nodes"][1]["children"], doc["nodes"][2]["children"] = [2], [1]
    assert "the node hierarchy has a cycle" in _refused(tmp_path, doc)
    doc = fuzzing.synthetic_gltf()
    doc["nodes"][0]["children"], doc["nodes"][1]["children"] = [2], [2]
    doc["scenes"][0]["nodes"] = [0, 1]
    assert "/nodes/1/children/0: node 2 already has a parent (node 0)" in _refused(tmp_path, doc)


def test_values_inside_buffers_are_checked_where_they_are_read(tmp_path):
    """An index at or beyond the vertex count, and sparse indices that do not increase, name their accessor."""
    import base64

    doc = fuzzing.synthetic_gltf()
    head, body = doc["buffers"][0]["uri"].split(",")
    data = bytearray(base64.b64decode(body))
    strip_at = doc["bufferViews"][3]["byteOffset"]
    struct.pack_into("<H", data, strip_at + 2, 9)               # the strip's second index: 9 of 4 vertices
    doc["buffers"][0]["uri"] = f"{head},{base64.b64encode(bytes(data)).decode()}"
    assert ("/meshes/0/primitives/0/indices: index 9 (element 1 of accessor 3) is not below the primitive's 4 "
            "vertices") in _refused(tmp_path, doc)
    doc = fuzzing.synthetic_gltf()
    doc["accessors"][0]["sparse"]["indices"]["componentType"] = 5121      # (a 1-byte index: 3, then 0)
    doc["accessors"][0]["sparse"]["count"] = 2
    doc["bufferViews"][5]["byteLength"] = 12
    doc["accessors"][0]["sparse"]["values"]["bufferView"] = 1             # (the normals, 48 bytes, as values)
    assert "/accessors/0/sparse/indices: sparse indices must increase strictly" in _refused(tmp_path, doc)


def test_a_glb_is_checked_against_its_own_header(tmp_path):
    raw = (fuzzing.MODELS / "BoxTextured.glb").read_bytes()
    assert "the GLB header says 25756 bytes but the file has 12878: it is truncated" in _refused(
        tmp_path, raw[:len(raw) // 2], ".glb")
    bad = bytearray(raw)
    struct.pack_into("<I", bad, 4, 1)
    assert "GLB version 1: vkd20 reads glTF 2.0" in _refused(tmp_path, bytes(bad), ".glb")
    doc, blob = fuzzing.split_glb(raw)
    assert "/buffers/0/byteLength: 24360 bytes, but the GLB's BIN chunk has 1000" in _refused(
        tmp_path, fuzzing.join_glb(doc, blob[:1000]), ".glb")
    doc["images"][0]["mimeType"] = "image/png"
    image = doc["bufferViews"][doc["images"][0]["bufferView"]]
    broken = bytearray(blob)
    broken[image["byteOffset"] + 40:image["byteOffset"] + 60] = b"\0" * 20        # inside the PNG's first chunk
    line = _refused(tmp_path, fuzzing.join_glb(doc, bytes(broken)), ".glb")
    assert "/images/0: the embedded image does not decode" in line and "vkd20-gltf-images" not in line


def test_required_extensions_are_refused_by_name_and_used_ones_are_one_warning(tmp_path):
    doc = fuzzing.synthetic_gltf()
    doc["extensionsUsed"] += ["EXT_meshopt_compression", "KHR_materials_sheen"]
    doc["extensionsRequired"] = ["EXT_meshopt_compression"]
    assert "/extensionsRequired: the file needs EXT_meshopt_compression, which vkd20 does not read" in _refused(
        tmp_path, doc)
    del doc["extensionsRequired"]
    path = tmp_path / "used.gltf"
    path.write_text(json.dumps(doc))
    warnings = read_gltf(path).material.warnings
    said = [w for w in warnings if "extensionsUsed" in w]
    assert len(said) == 1 and "EXT_meshopt_compression, KHR_materials_sheen" in said[0], warnings
    doc["extensionsRequired"] = ["KHR_lights_punctual", "KHR_texture_basisu"]
    assert "/extensionsRequired/1: KHR_texture_basisu is required but not in extensionsUsed" in _refused(tmp_path, doc)


def test_strips_and_fans_cover_what_the_same_triangles_as_a_list_cover():
    idx = np.array([0, 1, 2, 3, 4, 5])
    assert triangle_list(idx, 5).tolist() == [[0, 1, 2], [2, 1, 3], [2, 3, 4], [4, 3, 5]]
    assert triangle_list(idx, 6).tolist() == [[0, 1, 2], [0, 2, 3], [0, 3, 4], [0, 4, 5]]
    # a join's repeated index: its triangles dropped, the rest keep the strip's alternation
    assert triangle_list(np.array([0, 1, 2, 2, 3, 4]), 5).tolist() == [[0, 1, 2], [3, 2, 4]]
    assert triangle_list(np.arange(4), 4) is None


def test_an_obj_failure_names_the_file_and_the_line(tmp_path):
    path = tmp_path / "cube.obj"
    (tmp_path / "cube.mtl").write_text(fuzzing.SYNTHETIC_MTL)
    lines = fuzzing.SYNTHETIC_OBJ.splitlines()
    for k, (line, change, expect) in enumerate([
            ("f 5/1 6/2 7/3 8/4", "f 5/1 6/2 7/3 9/4", ":17: bad OBJ line 'f 5/1 6/2 7/3 9/4': vertex index 9 is out"),
            ("f 5/1 6/2 7/3 8/4", "f 5/1 6/0 7/3 8/4",
             ":17: bad OBJ line 'f 5/1 6/0 7/3 8/4': texture coordinate index 0"),
            ("v 1 -1 -1", "v 1 nan -1", ":4: non-finite vertex position (nan or inf) (used by the face on line 18)"),
            ("vt 1 0", "vt 1e30 0", ":12: texture coordinate 1e+30 is beyond the supported range"),
            ("f 2//1 3//1 7//1", "f 2/1/1/1 3//1 7//1", ":22: bad OBJ line 'f 2/1/1/1 3//1 7//1': face corner"),
    ]):
        text = "\n".join(change if x == line else x for x in lines) + "\n"
        path.write_text(text)
        out = tmp_path / f"o{k}.png"
        rc, err = _run(["render", str(path), "-o", str(out), "--size", "32x32", "--samples", "1"])
        assert rc == 2 and err.count("\n") == 1 and f"{path}{expect}" in err, (change, err)
        assert not out.exists()


def test_an_obj_without_texture_coordinates_renders_its_mtl_colour(renderer, tmp_path):
    """`f v`, `f v//vn` (the commonest OBJ forms): drawn in the MTL's Kd, no texture; a map_Kd there is a warning."""
    from vkd20.scene.schema import load_scene, with_overrides

    pts = ["v 0 0 0", "v 1 0 0", "v 1 1 0", "v 0 1 0", "vn 0 0 1"]
    (tmp_path / "m.mtl").write_text("newmtl magenta\nKd 1 0 1\nmap_Kd tex.png\n")
    from PIL import Image

    Image.new("RGB", (4, 4), (0, 255, 0)).save(tmp_path / "tex.png")
    for faces in (["f 1 2 3 4"], ["f 1//1 2//1 3//1", "f 1//1 3//1 4//1"]):
        path = tmp_path / "m.obj"
        path.write_text("\n".join(["mtllib m.mtl", "usemtl magenta", *pts, *faces]) + "\n")
        res = renderer.render(with_overrides(load_scene("model"), mesh=str(path), size=(48, 48)))
        assert "texture" not in res.sidecar["effects"], res.sidecar["effects"]
        said = [w for w in res.sidecar["warnings"] if "no texture coordinates (vt)" in w]
        assert len(said) == 1, res.sidecar["warnings"]
        img = np.asarray(res.image, np.float64)[..., :3]
        lit = img[img.sum(axis=2) > 0.3]
        assert len(lit) > 200 and np.median(lit[:, 1]) < 0.35 * np.median(lit[:, 0]), np.median(lit, axis=0)
        assert abs(np.median(lit[:, 0]) - np.median(lit[:, 2])) < 0.1 * np.median(lit[:, 0])   # magenta: R = B


def test_an_output_under_a_folder_the_user_may_not_enter_is_cannot_write(tmp_path, monkeypatch):
    """`-o /tmp/locked/dir/x.png` where /tmp/locked is someone else's 0700 folder: Python 3.11's Path.is_dir
    raises PermissionError there. Not root: a 000 folder of our own does it; as root (who enters anything),
    is_dir is made to raise as it does for a user."""
    locked = tmp_path / "locked"
    (locked / "dir").mkdir(parents=True)
    if os.geteuid() != 0:
        locked.chmod(0)
    else:
        real = pathlib.Path.is_dir

        def is_dir(self):
            if str(self).startswith(str(locked)):
                raise PermissionError(13, "Permission denied", str(self))
            return real(self)

        monkeypatch.setattr(pathlib.Path, "is_dir", is_dir)
    try:
        for out in (locked / "dir" / "x.png", locked / "dir" / "spin.webp"):
            argv = ["render", "--size", "16x16", "-o", str(out)] + (["--turntable", "2"] if out.suffix == ".webp"
                                                                     else [])
            rc, err = _run(argv)
            assert rc == 1 and err.strip() == f"error: cannot write {out}: Permission denied", err
    finally:
        locked.chmod(0o700)
    assert not list((locked / "dir").iterdir())


def test_a_channel_without_a_target_node_is_one_warning_naming_it(tmp_path):
    """AnimatedTriangle as an early exporter wrote it: `"target": {"id": 0, ...}` (glTF 1.0's key) animates
    nothing in glTF 2.0; said, not silently ignored."""
    doc = fuzzing.synthetic_gltf()
    doc["animations"][0]["channels"][0]["target"] = {"id": 0, "path": "rotation"}
    path = tmp_path / "old.gltf"
    path.write_text(json.dumps(doc))
    said = [w for w in read_gltf(path).material.warnings if "/animations/0/channels/0/target" in w]
    assert len(said) == 1 and "glTF 1.0's \"id\"" in said[0] and "ignored" in said[0], said

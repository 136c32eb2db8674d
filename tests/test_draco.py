"""KHR_draco_mesh_compression through the `draco` extra (DracoPy): a Draco-compressed d20 renders as the plain
one does, and without the extra the file is refused naming the extension and the extra to install."""

from __future__ import annotations

import base64
import json

import numpy as np
import pytest

from tests.test_malformed import _refused
from vkd20.model.gltf import write_gltf
from vkd20.model.mesh import d20
from vkd20.scene.schema import load_scene, with_overrides

DracoPy = pytest.importorskip("DracoPy")


def draco_gltf(mesh) -> dict:
    """The mesh as a glTF whose one primitive is Draco-compressed: its accessors without buffer views (as
    the extension's specification writes them), the compressed bytes in a buffer view of their own."""
    p = mesh.world_positions()
    uv = mesh.uvs * [1.0, -1.0] + [0.0, 1.0]                           # glTF's v is down
    blob = DracoPy.encode(p, np.arange(len(p)).reshape(-1, 3).astype(np.uint32), quantization_bits=16,
                          normals=mesh.normals, tex_coord=uv, tex_coord_quantization_bits=16,
                          normal_quantization_bits=16, preserve_order=True)
    ids = {a["attribute_type"]: a["unique_id"] for a in DracoPy.decode(blob).attributes}   # 0 position, 1 normal, 3 uv
    acc = lambda t, **kw: {"componentType": 5126, "count": len(p), "type": t, **kw}  # noqa: E731
    return {
        "asset": {"version": "2.0"}, "extensionsUsed": ["KHR_draco_mesh_compression"],
        "extensionsRequired": ["KHR_draco_mesh_compression"],
        "scenes": [{"nodes": [0]}], "nodes": [{"mesh": 0}],
        "meshes": [{"primitives": [{
            "attributes": {"POSITION": 0, "NORMAL": 1, "TEXCOORD_0": 2}, "indices": 3, "material": 0,
            "extensions": {"KHR_draco_mesh_compression": {
                "bufferView": 0, "attributes": {"POSITION": ids[0], "NORMAL": ids[1], "TEXCOORD_0": ids[3]}}}}]}],
        "materials": [{"pbrMetallicRoughness": {"metallicFactor": 0.0, "roughnessFactor": 1.0}}],   # write_gltf's
        "accessors": [acc("VEC3", min=p.min(0).tolist(), max=p.max(0).tolist()), acc("VEC3"), acc("VEC2"),
                      {"componentType": 5125, "count": len(p), "type": "SCALAR"}],
        "bufferViews": [{"buffer": 0, "byteLength": len(blob)}],
        "buffers": [{"byteLength": len(blob),
                     "uri": "data:application/octet-stream;base64," + base64.b64encode(blob).decode()}],
    }


def test_a_draco_compressed_model_renders_as_the_uncompressed_one(renderer, tmp_path):
    mesh = d20()
    (tmp_path / "draco.gltf").write_text(json.dumps(draco_gltf(mesh)))
    write_gltf(mesh, tmp_path / "plain.gltf")
    scene = with_overrides(load_scene("model"), size=(96, 96), samples=1)
    images = {}
    for name in ("draco", "plain"):
        res = renderer.render(with_overrides(scene, mesh=str(tmp_path / f"{name}.gltf")), precision="float")
        assert np.isfinite(res.image).all()
        assert not [w for w in res.sidecar["warnings"] if "extension" in w or "unused" in w], res.sidecar["warnings"]
        images[name] = res.image[..., :3]
    drawn = images["plain"].sum(-1) > 0.05
    assert drawn.mean() > 0.2
    assert np.abs(images["draco"] - images["plain"]).mean() < 2e-3       # 16-bit quantization: nearly the same


def test_without_the_extra_a_draco_file_is_refused_naming_it(tmp_path, monkeypatch):
    import importlib.util

    real = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec", lambda name, *a: None if name == "DracoPy" else real(name, *a))
    line = _refused(tmp_path, draco_gltf(d20()))
    assert ("/extensionsRequired: the file needs KHR_draco_mesh_compression (Draco-compressed geometry): install "
            "the decoder with pip install 'vkd20[draco]'") in line, line

"""glTF 2.0 meshes (.gltf with external or embedded buffers, .glb), read in the stages a file goes through:

    document.py     the container (GLB header and chunks, UTF-8 JSON) and the glTF 2.0 JSON schema
    references.py   what the schema cannot state: indices in range, accessor extents, attribute types, the
                    node forest, extensionsRequired
    buffers.py      buffers, buffer views and accessors (sparse, normalized, quantized) as float64 arrays
    nodes.py        the scene graph: world matrices, primitives as triangles, cameras, lights
    material.py     glTF materials as MeshMaterials, embedded images, samplers
    writer.py       a Mesh written as glTF (export-mesh, the tests' models)

Every triangle primitive (lists, strips, fans) of the default scene (or of scene 0, or of every root node
without scenes), with its node transforms composed in float64; POSITION, NORMAL, TANGENT, the base colour
texture's TEXCOORD set (0 or 1), COLOR_0 and the indices. A file is checked whole before any of it is used:
what is wrong is one line naming the file and the JSON pointer (exit 2); what the renderer does not draw
(skins, morph targets, points and lines, extensions it does not know) is said once, in one warning each,
and so are the file's cameras (camera.gltf picks one: Mesh.cameras) and animations.
"""

from __future__ import annotations

import dataclasses
import json
import warnings
from pathlib import Path

import numpy as np

from vkd20.errors import UserError
from vkd20.model.gltf.buffers import Buffers
from vkd20.model.gltf.document import Document, read_document
from vkd20.model.gltf.material import MIN_FILTER, WRAP, gltf_sampler, uv_transform
from vkd20.model.gltf.nodes import Reader, camera_keys, supported_extensions
from vkd20.model.gltf.references import DRACO, check_references
from vkd20.model.gltf.writer import write_gltf
from vkd20.model.materials import MeshMaterial
from vkd20.model.mesh import MAX_COORDINATE, Mesh, MeshPart, placed, placement

__all__ = ["MIN_FILTER", "WRAP", "gltf_sampler", "load", "read_gltf", "uv_transform", "write_gltf"]


def load(path: Path) -> tuple[object, Buffers]:
    """The file checked (container, schema, references) and its pygltflib view with its bytes."""
    try:
        from pygltflib import GLTF2
    except ImportError:
        raise UserError("glTF meshes need pygltflib: pip install pygltflib") from None
    doc = read_document(Path(path))
    check_references(doc)
    refuse_required_extensions(doc)
    with warnings.catch_warnings():          # dataclasses_json warns of fields glTF leaves out
        warnings.simplefilter("ignore")
        g = GLTF2.gltf_from_json(json.dumps(_without_payloads(doc.json)))   # (from_dict leaves attributes as dicts)
    return g, Buffers(doc)


def _without_payloads(data: dict) -> dict:
    """The document without its buffers' and images' URIs, for pygltflib's structure: the bytes are read from
    the checked document itself (buffers.py, material.py), and a .gltf's base64 payloads (megabytes) would
    otherwise be serialised and parsed again."""
    out = dict(data)
    for key in ("buffers", "images"):
        if key in out:
            out[key] = [{k: v for k, v in item.items() if k != "uri"} for item in out[key]]
    return out


def refuse_required_extensions(doc: Document) -> None:
    required = [e for e in doc.json.get("extensionsRequired") or [] if e not in supported_extensions()]
    if required == [DRACO]:
        raise doc.fail("/extensionsRequired", f"the file needs {DRACO} (Draco-compressed geometry): install the "
                                              "decoder with pip install 'vkd20[draco]'")
    if required:
        raise doc.fail("/extensionsRequired", f"the file needs {', '.join(required)}, which vkd20 does not read"
                       + (f" ({DRACO}: pip install 'vkd20[draco]')" if DRACO in required else ""))


def read_gltf(path: Path, animation: str = "", time: float = 0.0) -> Mesh:
    """The file's triangles in its scene's rest pose, or posed by `animation` (a name or an index, as
    text) at `time` seconds (vkd20/model/animation.py)."""
    path = Path(path)
    g, buffers = load(path)
    reader = Reader(g, buffers, animation, time)
    notes: list[str] = list(buffers.doc.notes)
    parts = reader.triangles(notes)
    if not parts:
        raise UserError(f"{path}: no triangle primitives in the glTF's scene" +
                        (f" ({notes[-1].removeprefix(f'{path}: ')})" if notes else ""))
    p = np.concatenate([x["p"] for x in parts])
    names = [n for x in parts for n in [x["name"]] * len(x["p"])]
    if not np.isfinite(p).all():
        raise UserError(f"{path}: non-finite vertex position (nan or inf)")
    if np.abs(p).max() > MAX_COORDINATE:
        raise UserError(f"{path}: vertex position {np.abs(p).max():.3g} is beyond the supported range "
                        f"+-{MAX_COORDINATE:g}")
    normals = None
    if all(x["n"] is not None for x in parts):
        normals = np.concatenate([x["n"] for x in parts]).reshape(-1, 3)
    elif any(x["n"] is not None for x in parts):
        notes.append(f"{path}: some primitives have no NORMAL: normals computed for the whole mesh")
    origin, unit = placement(path, p.reshape(-1, 3))
    # one material per glTF material index the primitives name (None: none named), each with its uv set
    materials = {i: reader.materials.material(i, notes) for i in dict.fromkeys(x["material"] for x in parts)}
    uv = _uv_sets(parts, materials, notes, path)
    runs = _runs(parts, materials)
    material = runs[0].material
    mesh = placed(p, uv, names, origin, unit, normals, material)
    mesh.parts = runs if len(runs) > 1 else ()
    if normals is not None and all(x["t"] is not None for x in parts):
        mesh._tangents = np.concatenate([x["t"] for x in parts]).reshape(-1, 4)
    mesh.cameras = [camera_keys(c, mesh) for c in reader.cameras] + reader.unusable_cameras
    mesh.lights = reader.lights
    if any(x["c"] is not None for x in parts):        # white where a primitive has none
        mesh.colors = np.concatenate([x["c"] if x["c"] is not None else np.ones(x["p"].shape[:2] + (4,))
                                      for x in parts]).reshape(-1, 4)
        if not mesh.parts:
            m = mesh.material or MeshMaterial(path.name)
            mesh.material = dataclasses.replace(m, vertex_colors=True)
    notes = list(dict.fromkeys(notes))      # (materials share what they lack)
    if notes:                     # the file's notes, said once: with the first part's material
        m = mesh.material or MeshMaterial(path.name)
        mesh.material = dataclasses.replace(m, warnings=(*m.warnings, *notes))
        if mesh.parts:
            mesh.parts = (dataclasses.replace(mesh.parts[0], material=mesh.material), *mesh.parts[1:])
    return mesh


def _uv_sets(parts: list[dict], materials: dict, notes: list[str], path: Path) -> np.ndarray:
    """Each primitive's uvs: the set its material's base colour texture reads (0 where it lacks set 1)."""
    textured = lambda x: (m := materials[x["material"]][0]) is not None and (m.albedo or m.normal)  # noqa: E731
    if any(x["no_uv"] and textured(x) for x in parts):
        notes.append(f"{path}: a textured primitive has no TEXCOORD_0: its texture coordinates are 0")
    missing_uv1 = [x for x in parts if materials[x["material"]][1] == 1 and x["uv1"] is None]
    if missing_uv1:
        notes.append(f"{path}: the base colour texture reads TEXCOORD_1, which a primitive lacks: its "
                     "TEXCOORD_0 is used there")
    return np.concatenate([x["uv1"] if materials[x["material"]][1] == 1 and x["uv1"] is not None else x["uv"]
                         for x in parts])


def _runs(parts: list[dict], materials: dict) -> tuple[MeshPart, ...]:
    """The primitives as runs of consecutive vertices of one material each (neighbours of the same material
    merged), in file order; a run whose primitives have COLOR_0 draws it."""
    runs: list[list] = []
    start = 0
    for x in parts:
        count = 3 * len(x["p"])
        if runs and runs[-1][2] == x["material"]:
            runs[-1][1] += count
            runs[-1][3] |= x["c"] is not None
        else:
            runs.append([start, count, x["material"], x["c"] is not None])
        start += count
    out = []
    for first, count, index, colors in runs:
        m = materials[index][0]
        if colors:
            m = dataclasses.replace(m or MeshMaterial(f"primitive at vertex {first}"), vertex_colors=True)
        out.append(MeshPart(first, count, m))
    return tuple(out)



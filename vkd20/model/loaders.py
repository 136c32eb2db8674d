"""A mesh file by its format: OBJ (vkd20/model/obj.py) or glTF 2.0 (vkd20/model/gltf/)."""

from __future__ import annotations

from pathlib import Path

from vkd20.errors import UserError
from vkd20.model.mesh import Mesh
from vkd20.model.obj import read_obj

MESH_FORMATS = (".obj", ".gltf", ".glb")


def read_mesh(path: Path, animation: str = "", time: float = 0.0) -> Mesh:
    """An OBJ or a glTF 2.0 file (.gltf with external or embedded buffers, .glb), by its suffix; a glTF posed by
    its animation `animation` (name or index) at `time` seconds."""
    suffix = Path(path).suffix.lower()
    if suffix in (".gltf", ".glb"):
        from vkd20.model.gltf import read_gltf  # pygltflib only when a glTF is read

        return read_gltf(Path(path), animation, time)
    if animation != "":
        raise UserError(f"animation.name: {Path(path).name} is an OBJ, which has no animations")
    if suffix != ".obj":
        raise UserError(f"mesh {path}: unknown format {suffix or '(no suffix)'!r}: use one of "
                        f"{', '.join(MESH_FORMATS)}")
    return read_obj(Path(path))

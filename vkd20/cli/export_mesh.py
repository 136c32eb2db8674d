"""`vkd20 export-mesh`: the d20, or any model vkd20 reads, as OBJ or glTF 2.0 with its material."""

from __future__ import annotations

import argparse
from pathlib import Path

from vkd20.errors import UserError


def cmd_export_mesh(args: argparse.Namespace) -> int:
    """The die, or any model vkd20 reads (--mesh), as OBJ or glTF 2.0 with its material: a .glb embeds its
    images (self-contained), a .gltf references the images beside it and embeds the others."""
    from vkd20.atomic import output_folder_is_dir
    from vkd20.model.obj import write_obj
    from vkd20.output.console import report

    out = Path(args.output)
    if not output_folder_is_dir(out.parent, out):
        raise UserError(f"output folder does not exist: {out.parent}")
    suffix = out.suffix.lower()
    if suffix not in (".obj", ".gltf", ".glb"):
        raise UserError(f"export-mesh: {out.name}: the format follows the suffix: .obj, .gltf or .glb")
    if args.mesh is not None and Path(args.mesh).resolve() == out.resolve():
        raise UserError(f"export-mesh: {out} is the model being read: name another output")
    mesh = _exported_mesh(args.mesh)
    if suffix == ".obj":
        write_obj(mesh, out)          # geometry only: v, vt, vn and one group per face name
    else:
        from vkd20.model.gltf import gltf_sampler, write_gltf

        m = mesh.material
        if m is None:
            write_gltf(mesh, out)
        else:
            write_gltf(mesh, out, albedo=m.albedo, normal=m.normal, sampler=gltf_sampler(m.sampler) or None,
                       base_color=m.base_color, normal_scale=1.0 if m.normal_scale is None else m.normal_scale,
                       metallic=0.0 if m.metallic is None else m.metallic,
                       roughness=1.0 if m.roughness is None else m.roughness, double_sided=m.double_sided,
                       emissive=m.emissive, alpha_cutoff=m.alpha_cutoff)
    warnings = list(mesh.material.warnings) if mesh.material is not None else []
    if mesh.material is not None and mesh.material.uv_transform is not None and suffix != ".obj":
        warnings.append(f"{out}: the base colour texture's KHR_texture_transform is not written")
    if mesh.parts and suffix != ".obj":
        first = getattr(mesh.material, "name", None)
        warnings.append(f"{out}: the model has {len(mesh.parts)} parts of their own materials; export-mesh writes "
                        f"one material, the first ({first!r}), for the whole mesh")
    report(warnings, [])
    print(out)
    return 0


def _exported_mesh(model: str | None):
    """The model to export with its material; the die gets its number atlas as base colour texture."""
    from vkd20.model.materials import MeshMaterial
    from vkd20.model.mesh import d20
    from vkd20.resources import DATA_DIR
    from vkd20.scene.schema import Scene

    if model is not None:
        from vkd20.model.loaders import read_mesh

        path = Path(model)
        if not path.is_file():
            raise UserError(f"--mesh: no such file: {model}")
        return read_mesh(path)
    mesh = d20()
    mesh.material = MeshMaterial("d20", albedo=DATA_DIR / Scene().textures.albedo)
    return mesh


def add_parsers(sub) -> None:
    e = sub.add_parser("export-mesh", help="write the d20, or any model vkd20 reads, as OBJ (v, vt, vn, one group per "
                                           "face) or glTF 2.0 with its material")
    e.add_argument("-o", "--output", default="d20.obj",
                   help="file to write: .obj (geometry), .glb (images embedded) or .gltf (images beside it "
                        "referenced, others embedded)")
    e.add_argument("--mesh", default=None, metavar="FILE",
                   help="the model to convert (.obj, .gltf, .glb; default: the built-in d20)")
    e.set_defaults(func=cmd_export_mesh)

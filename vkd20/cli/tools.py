"""The command line's tool commands: export-mesh, info, assets, tess-sheet, bench, figures (vkd20/cli/__init__.py keeps
render, the parser and the one-line error handling, and dispatches here)."""

from __future__ import annotations

import argparse
import dataclasses
import sys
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


def print_keys() -> None:
    """The scene's own keys, then every effect and the keys it declares, with defaults (what a scene file
    or --set may set)."""
    from vkd20.effects import registry
    from vkd20.scene.schema import Scene

    defaults = Scene().as_dict()
    effect_keys = {k for e in registry().values() for k in e.scene_keys}
    print("scene (top level and the shared tables)")
    for table, value in defaults.items():
        if isinstance(value, dict):
            for k, v in value.items():
                if f"{table}.{k}" not in effect_keys and table not in registry():
                    print(f"  {table}.{k} = {v!r}")
        else:
            print(f"  {table} = {value!r}")
    for e in registry().values():
        stages = sorted({s for m in e.modes for s, d in m.defines if d})
        print(f"{e.name} (binding {e.binding.binding} {e.binding.name}; stages {', '.join(stages)}"
              f"{'; in the full preset' if e.default_on else ''})")
        for key, (default, _) in e.keys.items():
            print(f"  {key} = {default!r}")
        if e.section:
            cls, _ = e.section
            for f in dataclasses.fields(cls):
                print(f"  {e.name}.{f.name} = {f.default!r}")


def cmd_info(args: argparse.Namespace) -> int:
    from vkd20.gpu.context import Context, Instance

    if args.keys:
        print_keys()
        return 0

    instance = Instance(validation=False, device_name=args.device)
    try:
        ctx = Context(instance)
        try:
            info = ctx.info()
        finally:
            ctx.close()
    finally:
        instance.close()
    lim = info.limits
    print(f"device: {info.name}")
    print(f"driver: {info.driver}")
    print(f"Vulkan: {info.api_version}")
    print("the lab's questions, answered by this device:")
    print("  texture units per shader stage (maxPerStageDescriptorSamplers): "
          f"{lim['max_per_stage_descriptor_samplers']}")
    print(f"  sampled images per stage (maxPerStageDescriptorSampledImages): "
          f"{lim['max_per_stage_descriptor_sampled_images']}")
    print(f"  samplers per descriptor set (maxDescriptorSetSamplers): {lim['max_descriptor_set_samplers']}")
    print(f"  max tessellation level (maxTessellationGenerationLevel): {lim['max_tessellation_generation_level']}")
    print(f"  max patch size (maxTessellationPatchSize): {lim['max_tessellation_patch_size']}")
    print(f"  MSAA sample counts (colour): {lim['framebuffer_color_sample_counts']}")
    print(f"  max anisotropy: {lim['max_sampler_anisotropy']:g}")
    print(f"  max 2D image size: {lim['max_image_dimension_2d']}")
    print(f"  timestamp period: {lim['timestamp_period_ns']:g} ns, valid bits {lim['timestamp_valid_bits']}")
    return 0


def cmd_assets(args: argparse.Namespace) -> int:
    from vkd20.assets.generate import check_all, write_all
    from vkd20.resources import DATA_DIR, INSTALLED

    if args.check:
        problems = check_all()
        for p in problems:
            print(f"differs: {p}", file=sys.stderr)
        if problems:
            print(f"error: {DATA_DIR} does not match the generators; run `python -m vkd20 assets`", file=sys.stderr)
            return 1
        print(f"{DATA_DIR} matches the generators")
        return 0
    if args.output is None and INSTALLED:
        raise UserError("assets: name a folder to write into with -o (the installed package's data is read-only)")
    out = Path(args.output) if args.output is not None else DATA_DIR
    if out.exists() and not out.is_dir():
        raise UserError(f"assets: -o {out} is not a folder")
    for path in write_all(out):
        print(path)
    return 0


def cmd_tess_sheet(args: argparse.Namespace) -> int:
    from vkd20.report.tessellation import contact_sheet

    print(contact_sheet(Path(args.output), quick=args.quick))
    return 0


def cmd_bench(args: argparse.Namespace) -> int:
    from vkd20.bench import run_bench

    return run_bench(args)


def cmd_figures(args: argparse.Namespace) -> int:
    from vkd20.report.figures import make_figures

    for p in make_figures(Path(args.output)):
        print(p)
    return 0

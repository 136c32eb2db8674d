"""`vkd20 info`: the device and the limits the lab asks about; --keys: every effect's scene keys."""

from __future__ import annotations

import argparse
import dataclasses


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


def add_parsers(sub) -> None:
    i = sub.add_parser("info", help="the device and the limits the lab asks about")
    i.add_argument("--device", help="substring of the Vulkan device name (default: prefer lavapipe)")
    i.add_argument("--keys", action="store_true", help="list each effect's scene keys and defaults (no device)")
    i.set_defaults(func=cmd_info)

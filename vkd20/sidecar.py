"""The sidecar: the JSON-ready facts of one frame (what was asked, what ran, what it cost), from the
renderer's record of the frame. Written beside every image as OUT.png.json."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass
class FrameFacts:
    """What the renderer knows about a frame once it has run."""

    scene: object                 # vkd20.scene.Scene
    plan: object                  # vkd20.plan.Plan
    target_format: str
    matrices: dict
    device: object                # vkd20.gpu.context.DeviceInfo
    features: frozenset
    timings: dict
    textures: list[dict]
    shaders: list[str]
    statistics: dict
    draws: int
    warnings: list[str]
    tessellation: dict | None = None
    validation: list[str] | None = None


def build(f: FrameFacts) -> dict:
    scene, plan = f.scene, f.plan
    out = {
        "scene": scene.as_dict(),
        "effects": list(plan.effects),
        "view": scene.view,
        "size": list(scene.size),
        "samples": scene.samples,
        "target_format": f.target_format,
        "matrices": {k: v.tolist() for k, v in f.matrices.items()},
        "device": {"name": f.device.name, "driver": f.device.driver, "api_version": f.device.api_version,
                   "features": sorted(f.features)},
        # setup_ms includes the one-time work: device, mesh (parse, refine, patch info), upload
        # (decode, upload, mips) and pipelines (creation; lavapipe compiles at the first draw, in gpu_ms).
        "timings": f.timings,
        "textures": f.textures,
        "stages": plan.stages,
        "bindings": [b.as_dict() for b in plan.bindings],
        "shaders": f.shaders,
        "pipeline_statistics": f.statistics,
        "draws": f.draws,
        "warnings": f.warnings,
    }
    if f.tessellation is not None:
        out["tessellation"] = f.tessellation
    if f.validation:
        out["validation"] = f.validation
    return out

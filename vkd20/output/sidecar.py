"""The sidecar: the JSON-ready facts of one frame (what was asked, what ran, what it cost), from the
renderer's record of the frame. Written beside every image as OUT.png.json."""

from __future__ import annotations

from dataclasses import dataclass, field


@dataclass
class FrameFacts:
    """What the renderer knows about a frame once it has run."""

    scene: object                 # vkd20.scene.schema.Scene
    plan: object                  # vkd20.frame.plan.Plan
    target_format: str
    matrices: dict
    gpu_space: dict               # vkd20.scene.world.GpuWorld.describe(): the eye and the unit the GPU works in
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
    parts: list = field(default_factory=list)     # the frame's parts (vkd20.frame.description.Frame.parts)


def frame_part(scene, plan, matrices: dict, warnings: list[str], tessellation: dict | None,
               gpu_space: dict | None = None, parts: list | None = None) -> dict:
    """What any API's sidecar says of the frame it drew (the frame description's facts, vkd20/frame/description.py):
    the GL twin's sidecar has the same keys for these, so a GL frame can be reproduced from it too.
    matrices are in world units; gpu_space says where the GPU's origin is and its unit (vkd20/scene/world.py)."""
    out = {"scene": scene.as_dict(), "effects": list(plan.effects), "view": scene.view, "size": list(scene.size),
           "samples": scene.samples, "matrices": {k: v.tolist() for k, v in matrices.items()},
           **({"gpu_space": gpu_space} if gpu_space is not None else {}),
           "stages": plan.stages, "bindings": [b.as_dict() for b in plan.bindings], "warnings": warnings}
    if tessellation is not None:
        out["tessellation"] = tessellation
    if parts:
        out["parts"] = describe_parts(parts)
    return out


def describe_parts(frames: list) -> list[dict]:
    """Per part of a mesh of several materials, in draw order: its material, effects, alpha mode, triangles."""
    out = []
    for f in frames:
        m, material = f.scene.material, f.mesh.material
        alpha = "BLEND" if m.alpha_blend else "MASK" if m.alpha_cutoff > 0 else "OPAQUE"
        out.append({"part": f.part, "material": getattr(material, "name", None), "effects": list(f.plan.effects),
                    "alpha_mode": alpha, "double_sided": bool(m.double_sided), "triangles": f.mesh.face_count,
                    "base_color": list(m.base_color),
                    "files": {e.name: [str(p) for p in e.source_paths(f.scene)] for e in f.plan.active}})
    return out


def build(f: FrameFacts) -> dict:
    scene, plan = f.scene, f.plan
    out = {
        **frame_part(scene, plan, f.matrices, f.warnings, f.tessellation, f.gpu_space, f.parts),
        "target_format": f.target_format,
        "device": {"name": f.device.name, "driver": f.device.driver, "api_version": f.device.api_version,
                   "features": sorted(f.features)},
        # setup_ms includes the one-time work: device, mesh (parse, refine, patch info), upload
        # (decode, upload, mips) and pipelines (creation; lavapipe compiles at the first draw, in gpu_ms).
        "timings": f.timings,
        "textures": f.textures,
        "shaders": f.shaders,
        "pipeline_statistics": f.statistics,
        "draws": f.draws,
    }
    if f.validation:
        out["validation"] = f.validation
    return out

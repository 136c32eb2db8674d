"""`bench --study convergence`: the displacement defaults against the converged surface, side by side.

The converged reference: 16 x 16 patches per face, adaptive levels at 1 pixel per segment, per-pixel
normals, rendered at twice the size and averaged down; that it is converged is shown by rendering a finer
one (32 x 32 patches, 0.7 pixels per segment) and comparing. The truth has no normal map on top: a normal
map is a second copy of the relief. Timings are GPU timestamps, medians of interleaved rounds.
"""

from __future__ import annotations

import statistics

import numpy as np

from vkd20.model.mesh import d20
from vkd20.renderer import Renderer
from vkd20.scene.camera import orbit_eye
from vkd20.scene.schema import load_scene, with_overrides
from vkd20.studies.common import StudyRun, flip_error, markdown_table, reference_budget, srgb, supersampled

COLUMNS = ["preset", "config", "flip_vs_converged", "gpu_ms_median", "triangles", "depth_err_p95", "normal_err_p95_deg"]

LAB = {"displacement.levels": "fixed", "displacement.subdivide": 1, "displacement.normals": "vertex",
       "displacement.patches_per_draw": 1, "displacement.inner": 64, "displacement.outer": 1}
CONVERGED = {"displacement.levels": "adaptive", "displacement.subdivide": 16, "displacement.normals": "pixel",
             "displacement.pixels_per_segment": 1.0, "displacement.patches_per_draw": 64}
MESH_EFFECTS = ["texture", "envmap", "meshrelief"]     # the meshrelief preset's: the relief displaced on the CPU
PIXEL_EFFECTS = ["texture", "envmap", "pixelrelief"]    # the full preset's: the relief ray-cast per pixel
FINER = {**CONVERGED, "displacement.subdivide": 32, "displacement.pixels_per_segment": 0.7}


def close_up_camera(angle: float, dist: float, face: int = 19) -> dict:
    """A [camera] table looking at one face's centre from `angle` degrees off its normal (towards its
    first edge), `dist` away, with a narrow field of view: the close-ups of the convergence tests."""
    m = d20()
    c = m.positions[3 * face:3 * face + 3]
    n, centre = m.normals[3 * face], c.mean(axis=0)
    t = c[1] - c[0]
    t -= n * np.dot(n, t)
    t /= np.linalg.norm(t)
    a = np.radians(angle)
    return {"eye": list(centre + dist * (np.cos(a) * n + np.sin(a) * t)), "target": list(centre),
            "up": list(n if angle > 45 else c[2] - centre), "fov_y": 25.0, "near": 0.05}


def convergence_study(size=(800, 800), rounds: int = 5) -> tuple[list[dict], list[dict], dict]:
    rows, facts = [], {}
    with reference_budget():      # the references alone need more triangles
        with Renderer() as r:
            for preset in ("tessellated", "lab3-4-displacement"):
                base = with_overrides(load_scene(preset), size=list(size))
                truth = {"effects": [e for e in base.effects if e != "normalmap"]}
                ref = supersampled(r, base, size, **truth, **CONVERGED)
                finer = supersampled(r, base, size, **truth, **FINER)
                facts[f"{preset}: converged vs finer FLIP"] = flip_error(ref, finer)
                cases = {"lab's method (fixed 64/1, TES normals, one patch per face)": with_overrides(base, **LAB),
                         "default": base}
                if preset == "tessellated":
                    # What `make render` drew before this round: the 8-bit raised normal map on the lab's engraving.
                    cases["before this round (lab's method + raised 8-bit normal map)"] = with_overrides(
                        base, effects=["texture", "envmap", "normalmap", "displacement"],
                        **{"textures.normal": "numberline_nmap_hires.png", "material.bumps": "out"}, **LAB)
                    cases["default + normal map (doubled relief)"] = with_overrides(
                        base, effects=["texture", "envmap", "normalmap", "displacement"])
                    cases["relief mesh (preset meshrelief)"] = with_overrides(base, effects=MESH_EFFECTS)
                    cases["pixel relief (preset full)"] = with_overrides(base, effects=PIXEL_EFFECTS)
                for s in cases.values():
                    r.render(s, precision="8bit")
                times = {k: [] for k in cases}
                for _ in range(rounds):
                    for k, s in cases.items():
                        times[k].append(r.render(s, precision="8bit").sidecar["timings"]["gpu_ms"])
                for k, s in cases.items():
                    res = r.render(s)
                    rows.append({"preset": preset, "config": k, "flip_vs_converged": flip_error(ref, srgb(res.image)),
                                 "gpu_ms_median": statistics.median(times[k]),
                                 "triangles": res.sidecar["pipeline_statistics"]["clipping_invocations"]})
            rows += _grazing_rows(r, size)
            cameras = _camera_rows(r, size)
    return rows, cameras, facts


def _grazing_rows(r, size) -> list[dict]:
    """A grazing close-up of the "20" (80 degrees from its face normal): depth and normal errors against
    the converged surface rendered at the same size."""
    rows = []
    base = with_overrides(load_scene("lab3-4-displacement"), size=list(size), samples=1,
                          **{f"camera.{k}": v for k, v in close_up_camera(80.0, 1.2).items()})
    ref_depth = r.render(with_overrides(base, view="depth", **CONVERGED)).image
    ref_normal = r.render(with_overrides(base, view="normal", **CONVERGED)).image
    for name, extra in (("lab's method", LAB), ("default", {}), ("relief mesh", {"effects": MESH_EFFECTS}),
                        ("pixel relief", {"effects": PIXEL_EFFECTS})):
        s = with_overrides(base, **extra)
        dep = r.render(with_overrides(s, view="depth")).image
        nrm = r.render(with_overrides(s, view="normal")).image
        both = (dep[..., 3] > 0.99) & (ref_depth[..., 3] > 0.99)
        span = s.camera.far - s.camera.near
        derr = np.abs(dep[..., 0] - ref_depth[..., 0])[both] * span
        a, b = nrm[..., :3] * 2 - 1, ref_normal[..., :3] * 2 - 1
        cos = np.sum(a * b, -1) / np.maximum(np.linalg.norm(a, axis=-1) * np.linalg.norm(b, axis=-1), 1e-12)
        ang = np.degrees(np.arccos(np.clip(cos, -1, 1)))[both]
        rows.append({"preset": "grazing close-up 80 deg", "config": name,
                     "depth_err_p95": float(np.percentile(derr, 95)),
                     "normal_err_p95_deg": float(np.percentile(ang, 95)),
                     "triangles": r.render(s).sidecar["pipeline_statistics"]["clipping_invocations"]})
    return rows


def _camera_rows(r, size) -> list[dict]:
    """Triangles follow the view: the default scene on an orbit of growing distance."""
    cameras = []
    for dist in (1.8, 2.5, 4.0, 6.0, 10.0):
        s = with_overrides(load_scene("tessellated"), size=list(size), **{"camera.eye": list(orbit_eye(25, 20, dist))})
        st = r.render(s).sidecar
        cameras.append({"distance": dist, "triangles": st["pipeline_statistics"]["clipping_invocations"],
                        "patches_drawn": st["pipeline_statistics"]["tessellation_control_shader_patches"],
                        "gpu_ms": st["timings"]["gpu_ms"]})
    return cameras


CAMERA_COLUMNS = ["distance", "triangles", "patches_drawn", "gpu_ms"]


def run(ctx: StudyRun) -> None:
    size = (256, 256) if ctx.quick else (800, 800)
    rows, cameras, facts = convergence_study(size, 2 if ctx.quick else 5)
    ctx.write("convergence-cameras", cameras, CAMERA_COLUMNS)
    ctx.write("convergence", rows, COLUMNS, f"{size[0]}x{size[1]}, 4x MSAA (the close-up 1x), on {ctx.device}.\n\n"
              + "".join(f"- {k}: {v:.5f}\n" for k, v in facts.items()) + "\n" + markdown_table(rows, COLUMNS)
              + "\nThe default scene's triangles by camera distance (orbit 25, 20):\n\n"
              + markdown_table(cameras, CAMERA_COLUMNS))

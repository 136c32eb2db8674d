"""`bench --study hybrid`: what displacement costs on top of the frame without it, and where that goes.

One Renderer, every case once per round (interleaved, so drift hits all alike), the 8-bit path at 4x MSAA,
medians and minima of the GPU time after warm-up, and the frame's CPU set-up (`setup_ms`: scene to
recorded command buffer). Per size: the default scene drawn hybrid (vkd20/relief/drawlists.py), the same with
every patch tessellated (displacement.draw = "tessellated"), the same without displacement, and the levers
tried for fewer relief triangles (finer sub-patches, coarser segments: their accuracy is in the accuracy
and search studies); at 800x800 also the converged preset against the lab's method.
"""

from __future__ import annotations

import statistics
import tempfile
from pathlib import Path

import numpy as np
from PIL import Image

from vkd20.model.mesh import d20, refine
from vkd20.model.obj import write_obj
from vkd20.scene.schema import load_scene, with_overrides
from vkd20.studies.common import StudyRun, markdown_table, progress

COLUMNS = ["case", "size", "gpu_ms_median", "gpu_ms_min", "over_no_displacement", "setup_ms_median", "tcs_patches",
           "invisible", "flat", "relief", "relief_triangles", "triangles", "fragment_invocations"]
NO_DISPLACEMENT = "full without displacement"
LEVERS = (("full, subdivide 24", {"displacement.subdivide": 24}),
          ("full, subdivide 32", {"displacement.subdivide": 32}),
          ("full, 6 pixels per segment", {"displacement.pixels_per_segment": 6.0}),
          ("full, 8 pixels per segment", {"displacement.pixels_per_segment": 8.0}))


def cases(size: tuple[int, int], workdir: Path, levers: bool = True) -> list[tuple[str, object]]:
    full = with_overrides(load_scene("tessellated"), size=list(size))
    bare = with_overrides(full, effects=["texture", "envmap"])
    out = [("full (hybrid draw)", full),
           ("full, every patch tessellated", with_overrides(full, **{"displacement.draw": "tessellated"})),
           (NO_DISPLACEMENT, bare)]
    if levers:
        out += [(name, with_overrides(full, **ch)) for name, ch in LEVERS]
        out += _breakdown(full, bare, workdir)
    if size == (800, 800):
        out += [(p, with_overrides(load_scene(p), size=list(size))) for p in ("lab3-4-displacement",
                                                                             "lab3-4-as-written")]
    return out


def _breakdown(full, bare, workdir: Path) -> list[tuple[str, object]]:
    """What displacement costs before any relief triangle: the refined mesh drawn plain (no displacement),
    every patch flat (an all-zero map: per-pixel normals, no tessellation), every relief edge at level 1."""
    obj, zero = workdir / "d20-refined16.obj", workdir / "zero.png"
    if not obj.exists():
        write_obj(refine(d20(), 16), obj)
        Image.fromarray(np.zeros((64, 64), np.uint16)).save(zero)
    return [("the 16x16-refined mesh drawn plain, no displacement", with_overrides(bare, mesh=str(obj))),
            ("full on an all-zero map (every patch flat)",
             with_overrides(full, **{"textures.displacement": str(zero)})),
            ("full, every relief edge at level 1",
             with_overrides(full, **{"displacement.pixels_per_segment": 1024.0}))]


def estimates(size: tuple[int, int]) -> list[dict]:
    """Two levers estimated in numpy before building them (relief triangles at the default camera, from
    the TCS mirror): levels scaled by sqrt(sin theta) of the view angle (the screen error of a displacement
    along the normal scales with sin theta), and levels capped by the map's curvature per patch (linear
    interpolation's error M L^2 / 8 within 0.3 pixels, M the largest second difference in the patch)."""
    from vkd20.effects.displacement import adaptive_levels
    from vkd20.frame.description import FramePlanner
    from vkd20.relief.adaptive import flagged_patches
    from vkd20.relief.tessellator import counts

    scene = with_overrides(load_scene("tessellated"), size=list(size))
    f = FramePlanner().prepare(scene, max_level=64.0)
    inner, outer = adaptive_levels(f.gpu.scene, f.mesh, f.patch_info, f.gpu.matrices, 64.0)
    p = f.mesh.positions.reshape(-1, 3, 3)
    relief = flagged_patches(f.patch_info) & (inner > 0)
    base = int(counts(inner, outer, "equal")[0][relief].sum())
    view = np.asarray(scene.camera.eye) - p.mean(axis=1)
    cos = np.abs(np.einsum("fi,fi->f", f.mesh.normals[0::3], view / np.linalg.norm(view, axis=1, keepdims=True)))
    k = np.sqrt(np.sqrt(np.clip(1 - cos * cos, 1e-6, 1)))
    scaled = counts(np.where(inner > 1, np.maximum(1, inner * k), inner),
                    np.where(outer > 1, np.maximum(1, outer * k[:, None]), outer), "equal")[0]
    capped = counts(*_curvature_capped(f, inner, outer, error_px=0.3), "equal")[0]
    label = f"{size[0]}x{size[1]}"
    return [{"case": "estimate: relief triangles as drawn", "size": label, "relief_triangles": base},
            {"case": "estimate: levels x sqrt(sin(view angle))", "size": label,
             "relief_triangles": int(scaled[relief].sum())},
            {"case": "estimate: levels capped by the map's curvature", "size": label,
             "relief_triangles": int(capped[relief].sum())}]


def _curvature_capped(frame, inner, outer, error_px: float):
    """Levels no finer than the map's largest second difference in each patch's UV box needs for an
    interpolation error of error_px pixels (M L^2 / 8 per segment of length L)."""
    from vkd20.effects.displacement import height_texels
    from vkd20.relief.adaptive import EDGES

    h = height_texels(frame.scene).astype(np.float64) / 65535
    p = np.pad(h, 1, mode="edge")
    m = np.abs(p[1:-1, 2:] - 2 * h + p[1:-1, :-2]) + np.abs(p[2:, 1:-1] - 2 * h + p[:-2, 1:-1])
    rows, cols = h.shape
    uv = frame.mesh.uvs.reshape(-1, 3, 2)
    x = np.clip((uv[..., 0] * cols).astype(int), 0, cols - 1)
    y = np.clip((uv[..., 1] * rows).astype(int), 0, rows - 1)
    peak = np.array([m[max(0, a - 1):b + 2, max(0, c - 1):d + 2].max() for a, b, c, d in
                     zip(y.min(1), y.max(1), x.min(1), x.max(1), strict=True)])
    pos = frame.mesh.positions.reshape(-1, 3, 3)
    texels_per_unit = np.linalg.norm((uv[:, 1] - uv[:, 0]) * [cols, rows], axis=1) / np.linalg.norm(
        pos[:, 1] - pos[:, 0], axis=1)
    mats = frame.gpu.matrices          # the mesh's own units (the d20's are the world's)
    vm = mats["view"] @ mats["model"]
    z = -(pos.mean(axis=1) @ vm[:3, :3].T + vm[:3, 3])[:, 2]
    px_per_unit = 0.5 * frame.scene.size[1] * abs(mats["projection"][1, 1]) / z
    curvature = abs(frame.gpu.scene.displacement.scale) * peak * texels_per_unit ** 2      # per unit^2
    per_unit = np.sqrt(px_per_unit * curvature / (8 * error_px))       # segments per world unit
    lengths = np.stack([np.linalg.norm(pos[:, b] - pos[:, a], axis=1) for a, b in EDGES], 1)
    cap = np.maximum(1.0, np.ceil(lengths * per_unit[:, None]))
    return (np.where(inner > 1, np.minimum(inner, cap.max(axis=1)), inner),
            np.where(outer > 1, np.minimum(outer, cap), outer))


def hybrid_study(renderer, sizes, rounds: int, warmup: int, levers: bool = True) -> list[dict]:
    with tempfile.TemporaryDirectory() as tmp:
        return _hybrid_study(renderer, sizes, rounds, warmup, levers, Path(tmp))


def _hybrid_study(renderer, sizes, rounds: int, warmup: int, levers: bool, workdir: Path) -> list[dict]:
    rows = []
    for size in sizes:
        named = cases(size, workdir, levers)
        gpu = {n: [] for n, _ in named}
        setup = {n: [] for n, _ in named}
        last = {}
        for rnd in progress(range(warmup + rounds), f"hybrid {size[0]}x{size[1]}"):
            for name, scene in named:
                res = renderer.render(scene, precision="8bit")
                if rnd >= warmup:
                    gpu[name].append(res.sidecar["timings"]["gpu_ms"])
                    setup[name].append(res.sidecar["timings"]["setup_ms"])
                    last[name] = res
        bare = statistics.median(gpu[NO_DISPLACEMENT])
        if levers:
            rows += estimates(size)
        for name, _ in named:
            sc = last[name].sidecar
            classes = (sc.get("tessellation") or {}).get("classes", {})
            rows.append({"case": name, "size": f"{size[0]}x{size[1]}", "gpu_ms_median": statistics.median(gpu[name]),
                         "gpu_ms_min": min(gpu[name]), "over_no_displacement": statistics.median(gpu[name]) / bare,
                         "setup_ms_median": statistics.median(setup[name]),
                         "tcs_patches": sc["pipeline_statistics"]["tessellation_control_shader_patches"],
                         **{c: classes.get(c, {}).get("patches", 0) for c in ("invisible", "flat", "relief")},
                         "relief_triangles": classes.get("relief", {}).get("triangles", 0),
                         "triangles": sc["pipeline_statistics"]["clipping_invocations"],
                         # lavapipe runs the fragment shader per 4x4 block a triangle touches, and counts 16
                         "fragment_invocations": sc["pipeline_statistics"]["fragment_shader_invocations"]})
    return rows


def run(ctx: StudyRun) -> None:
    sizes = [ctx.size] if ctx.quick else [(512, 512), (800, 800)]
    rows = hybrid_study(ctx.renderer, sizes, 3 if ctx.quick else 15, ctx.warmup, levers=not ctx.quick)
    ctx.write("hybrid", rows, COLUMNS, f"The default scene's displacement cost on {ctx.device}, 8-bit path, 4x MSAA, "
              "interleaved rounds. Generated by `bench --study hybrid`.\n\n" + markdown_table(rows, COLUMNS))

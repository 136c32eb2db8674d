"""`bench --study effects`: the GPU and wall time of each preset and of each effect added to texture-only,
the first frame of a fresh renderer beside the steady state, and the texture memory each scene uploads."""

from __future__ import annotations

import time

from vkd20.renderer import Renderer
from vkd20.scene.schema import load_scene, with_overrides
from vkd20.studies.common import StudyRun, markdown_table, measure, progress

EFFECT_COLUMNS = ["scene", "effects", "gpu_ms_median", "gpu_ms_p25", "gpu_ms_p75", "wall_ms_median",
                  "gpu_vs_texture_only", "first_frame_ms", "triangles", "textures_mb"]


TEXEL_BYTES = {"R8G8B8A8_SRGB": 4, "R8G8B8A8_UNORM": 4, "R16_UNORM": 2, "R16G16B16A16_UNORM": 8}


def effects_study(renderer, size, repeats, warmup) -> list[dict]:
    cases = [(name, load_scene(name)) for name in ("lab3-1-texture", "lab3-2-envmap", "lab3-3-normalmap",
                                                   "parallax", "lab3-4-displacement", "full", "tessellated",
                                                   "meshrelief", "pixelrelief")]
    tex = load_scene("lab3-1-texture")
    cases += [("texture + envmap", with_overrides(tex, effects=["texture", "envmap"])),
              ("texture + normalmap", with_overrides(tex, effects=["texture", "normalmap"])),
              ("lab3-3-normalmap, TBN in the vertex stage",
               with_overrides(load_scene("lab3-3-normalmap"), **{"material.tbn": "vertex"})),
              ("texture + parallax", with_overrides(tex, effects=["texture", "parallax"])),
              ("texture + displacement", with_overrides(tex, effects=["texture", "displacement"])),
              ("texture + meshrelief", with_overrides(tex, effects=["texture", "meshrelief"])),
              ("texture + pixelrelief", with_overrides(tex, effects=["texture", "pixelrelief"])),
              ("none (base colour)", with_overrides(tex, effects=[]))]
    rows = []
    for name, scene in progress(cases, "effects"):
        scene = with_overrides(scene, size=list(size))
        # First frame on a fresh renderer: device, uploads, pipeline creation and LLVM compile.
        t0 = time.perf_counter()
        with Renderer() as fresh:
            fresh.render(scene)
        first = (time.perf_counter() - t0) * 1e3
        timing, res = measure(renderer, scene, repeats, warmup)
        mb = sum(max(1, t["width"] >> lvl) * max(1, t["height"] >> lvl) * t["layers"]
                 * TEXEL_BYTES[t["format"]]
                 for t in res.sidecar["textures"] for lvl in range(t["mip_levels"])) / 2**20
        rows.append({"scene": name, "effects": "+".join(res.sidecar["effects"]) or "none", **timing.row(),
                     "first_frame_ms": first, "triangles": res.sidecar["pipeline_statistics"]["clipping_invocations"],
                     "textures_mb": mb})
    ref = next(r["gpu_ms_median"] for r in rows if r["scene"] == "lab3-1-texture")
    for r in rows:
        r["gpu_vs_texture_only"] = r["gpu_ms_median"] / ref
    return rows


def run(ctx: StudyRun) -> None:
    size = ctx.size if ctx.quick else (512, 512)
    rows = effects_study(ctx.renderer, size, ctx.repeats, ctx.warmup)
    ctx.write("effects", rows, EFFECT_COLUMNS, ctx.header(size) + markdown_table(rows, EFFECT_COLUMNS))

"""`bench --study gl`: the same presets through Vulkan (lavapipe) and OpenGL (llvmpipe), side by side.

Per frame: one long-lived renderer of each API in this process, frames in interleaved rounds after a
warm-up (both drivers compile on first draw), the wall time of a whole 8-bit `render()` call including
readback. GPU timers are not comparable across the APIs: llvmpipe's GL_TIME_ELAPSED leaves out vertex
and tessellation work (it is reported, labelled, for what it is). Per process: the whole
`python -m vkd20 render --api X` command, medians of runs after one untimed run (Mesa's disk cache warm).
"""

from __future__ import annotations

import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from vkd20.gl import renderer as glr
from vkd20.renderer import Renderer
from vkd20.scene.schema import load_scene, with_overrides
from vkd20.studies.common import StudyRun, flip_error, markdown_table, progress, write_csv

COLUMNS = ["preset", "vulkan_call_ms", "gl_call_ms", "vulkan_over_gl", "vulkan_gpu_ms", "gl_time_elapsed_ms",
           "vulkan_process_s", "gl_process_s", "process_vulkan_over_gl", "primitives", "primitives_equal", "flip"]
PRESETS = ("lab3-1-texture", "lab3-2-envmap", "lab3-3-normalmap", "parallax", "lab3-4-displacement",
           "lab3-4-as-written", "tessellated", "full")


LIMIT_COLUMNS = ["question", "opengl_name", "opengl", "vulkan_name", "vulkan"]


def limits() -> list[dict]:
    """The limits the lab asks about, read from both APIs on this machine."""

    with Renderer() as vk, glr.GLRenderer() as gl:
        v = vk.device_info().limits
        g = gl.get_integer
        pairs = [
            ("texture units per stage", "GL_MAX_TEXTURE_IMAGE_UNITS", g(glr.GL_MAX_TEXTURE_IMAGE_UNITS),
             "maxPerStageDescriptorSamplers", v["max_per_stage_descriptor_samplers"]),
            ("texture units in all stages", "GL_MAX_COMBINED_TEXTURE_IMAGE_UNITS",
             g(glr.GL_MAX_COMBINED_TEXTURE_IMAGE_UNITS), "maxDescriptorSetSamplers", v["max_descriptor_set_samplers"]),
            ("tessellation level", "GL_MAX_TESS_GEN_LEVEL", g(glr.GL_MAX_TESS_GEN_LEVEL),
             "maxTessellationGenerationLevel", v["max_tessellation_generation_level"]),
            ("texture size", "GL_MAX_TEXTURE_SIZE", g(glr.GL_MAX_TEXTURE_SIZE), "maxImageDimension2D",
             v["max_image_dimension_2d"]),
            ("MSAA samples", "GL_MAX_SAMPLES", g(glr.GL_MAX_SAMPLES), "framebufferColorSampleCounts",
             " ".join(str(c) for c in v["framebuffer_color_sample_counts"])),
        ]
    return [dict(zip(LIMIT_COLUMNS, p, strict=True)) for p in pairs]


def _process_s(preset: str, api: str, size, runs: int) -> float:
    with tempfile.TemporaryDirectory() as d:
        cmd = [sys.executable, "-m", "vkd20", "render", "--api", api, "--scene", preset, "--size",
               f"{size[0]}x{size[1]}", "-o", str(Path(d) / "x.png")]
        times = []
        for k in range(runs + 1):
            t = time.perf_counter()
            subprocess.run(cmd, check=True, capture_output=True)
            if k:                                   # the first run fills Mesa's shader disk cache
                times.append(time.perf_counter() - t)
    return statistics.median(times)


def gl_study(size=(800, 800), rounds: int = 7, warmup: int = 2, process_runs: int = 3,
             presets: tuple[str, ...] = PRESETS) -> list[dict]:
    scenes = {p: with_overrides(load_scene(p), size=list(size)) for p in presets}
    calls: dict[tuple[str, str], list[float]] = {(p, a): [] for p in presets for a in ("vulkan", "gl")}
    gpu: dict[str, list[float]] = {p: [] for p in presets}
    elapsed: dict[str, list[float]] = {p: [] for p in presets}
    last = {}
    with Renderer() as vk, glr.GLRenderer() as gl:
        for rnd in progress(range(warmup + rounds), "gl rounds"):
            for p, s in scenes.items():
                for api, r in (("vulkan", vk), ("gl", gl)):
                    t = time.perf_counter()
                    res = r.render(s, precision="8bit")
                    ms = (time.perf_counter() - t) * 1e3
                    if rnd >= warmup:
                        calls[p, api].append(ms)
                        last[p, api] = res
                        if api == "vulkan":
                            gpu[p].append(res.sidecar["timings"]["gpu_ms"])
                        else:
                            elapsed[p].append(res.sidecar["timings"]["gl_time_elapsed_ms"])
    rows = []
    for p in progress(presets, "gl processes"):
        v, g = statistics.median(calls[p, "vulkan"]), statistics.median(calls[p, "gl"])
        vp, gp = _process_s(p, "vulkan", size, process_runs), _process_s(p, "gl", size, process_runs)
        a, b = last[p, "vulkan"], last[p, "gl"]
        prims_v = a.sidecar["pipeline_statistics"]["clipping_invocations"]
        prims_g = b.sidecar["pipeline_statistics"]["primitives_generated"]
        rows.append({"preset": p, "vulkan_call_ms": v, "gl_call_ms": g, "vulkan_over_gl": v / g,
                     "vulkan_gpu_ms": statistics.median(gpu[p]), "gl_time_elapsed_ms": statistics.median(elapsed[p]),
                     "vulkan_process_s": vp, "gl_process_s": gp, "process_vulkan_over_gl": vp / gp,
                     "primitives": prims_v, "primitives_equal": prims_v == prims_g,
                     "flip": flip_error(a.rgba8[..., :3] / 255.0, b.rgba8[..., :3] / 255.0)})
    return rows


def run(ctx: StudyRun) -> None:
    size = ctx.size if ctx.quick else (800, 800)
    rows = gl_study(size, ctx.repeats, ctx.warmup, 1 if ctx.quick else 3)
    write_csv(limits(), ctx.out / "limits.csv", LIMIT_COLUMNS)
    ctx.write("gl", rows, COLUMNS, f"Vulkan (lavapipe) and OpenGL (llvmpipe) on {ctx.device}, {size[0]}x{size[1]}, "
              "8-bit path; call = one render() of a long-lived renderer, process = the whole CLI command. "
              "Generated by `bench --study gl`.\n\n" + markdown_table(rows, COLUMNS))

"""`bench --study pbr`: what glTF's metallic-roughness shading costs and how exact its tables are.

- The frame: a UV sphere of about 100 k triangles (smooth, base colour, no texture) at 800x800, 4x MSAA,
  shaded by the lab's Blinn-Phong (no effects), by Blinn-Phong with envmap's mirror mix (what the model
  scene drew for a metallic material before pbr), by `pbr` under the scene's light, and by `pbr` + `ibl`;
  the scenes rendered in turn by one Renderer after warm-up, median GPU time (timestamps) and render()
  call, and the ratios to Blinn-Phong.
- The tables' one-time cost (numpy, this process: what a first frame pays without the disk cache) and
  their bytes as uploaded and cached (the table as 16-bit RGBA; the cube as 8-bit sRGB RGBA, the room being
  an 8-bit environment): the split-sum table, the 9 SH coefficients, and the
  prefiltered cube at each (size, samples) quality setting, with its error against a reference (size 64,
  1024 samples): the largest difference over its levels at the common level-0 size, in linear radiance.
- The white furnace: the mean radiance of a white sphere in a white environment, per metal and roughness.
"""

from __future__ import annotations

import statistics
import tempfile
import time
from pathlib import Path

import numpy as np

from vkd20.studies.common import StudyRun, markdown_table

FRAME_COLUMNS = ["shading", "triangles", "size", "gpu_ms", "call_ms", "gpu_over_blinn_phong", "call_over_blinn_phong"]
TABLE_COLUMNS = ["table", "setting", "seconds", "kib", "max_error"]
FURNACE_COLUMNS = ["metallic", "roughness", "mean", "min", "max"]
SHADINGS = {"Blinn-Phong (the lab's)": [], "Blinn-Phong + envmap's mirror mix (the model scene before pbr)": ["envmap"],
            "pbr (glTF's BRDF, the scene's light)": ["pbr"], "pbr + ibl (environment light)": ["pbr", "ibl"]}


def frame_study(workdir: Path, size=(800, 800), repeats: int = 9, segments: int = 224) -> list[dict]:
    from vkd20.assets.samples import sphere
    from vkd20.model.normals import shading_normals
    from vkd20.model.obj import write_obj
    from vkd20.renderer import Renderer
    from vkd20.scene.schema import scene_from_dict

    mesh = shading_normals(sphere(segments, segments), "smooth", 30.0)
    path = workdir / "sphere.obj"
    write_obj(mesh, path, normals=True)
    scenes = {name: scene_from_dict({"mesh": str(path), "effects": effects, "size": list(size), "samples": 4,
                                     "material": {"base_color": [0.9, 0.6, 0.2], "metallic": 0.5, "roughness": 0.4,
                                                  "reflectivity": 0.18},
                                     "camera": {"eye": [1.5, 1.2, 3.3], "target": [0.0, 0.0, 0.0]}})
              for name, effects in SHADINGS.items()}
    gpu = {k: [] for k in scenes}
    call = {k: [] for k in scenes}
    with Renderer() as r:
        for s in scenes.values():
            for _ in range(3):
                r.render(s, precision="8bit")
        names = list(scenes)
        for k in range(repeats):
            for name in names[k % len(names):] + names[:k % len(names)]:
                t = time.perf_counter()
                res = r.render(scenes[name], precision="8bit")
                call[name].append((time.perf_counter() - t) * 1e3)
                gpu[name].append(res.sidecar["timings"]["gpu_ms"])
    base = names[0]
    g = {k: statistics.median(v) for k, v in gpu.items()}
    c = {k: statistics.median(v) for k, v in call.items()}
    return [{"shading": k, "triangles": mesh.face_count, "size": f"{size[0]}x{size[1]}", "gpu_ms": g[k],
             "call_ms": c[k], "gpu_over_blinn_phong": g[k] / g[base], "call_over_blinn_phong": c[k] / c[base]}
            for k in names]


def tables_study(settings=((32, 32), (32, 96), (64, 32), (64, 96), (64, 256), (128, 96))) -> list[dict]:
    from vkd20.effects.ibl import linear_faces
    from vkd20.effects.pbr import LUT_SAMPLES, LUT_SIZE
    from vkd20.scene.schema import Scene
    from vkd20.textures import ibl

    faces = linear_faces(Scene())
    rows = []
    t = time.perf_counter()
    lut = ibl.dfg_lut(LUT_SIZE, LUT_SAMPLES)
    rows.append({"table": "split-sum (A, B)", "setting": f"{LUT_SIZE}x{LUT_SIZE}, {LUT_SAMPLES} samples",
                 "seconds": time.perf_counter() - t, "kib": lut.shape[0] * lut.shape[1] * 8 / 1024, "max_error": ""})
    t = time.perf_counter()
    ibl.irradiance_sh(faces)
    rows.append({"table": "irradiance, 9 SH", "setting": "from 32x32 faces", "seconds": time.perf_counter() - t,
                 "kib": 9 * 16 / 1024, "max_error": ""})
    reference = ibl.prefiltered(faces, 64, 1024)
    for size, samples in settings:
        t = time.perf_counter()
        levels = ibl.prefiltered(faces, size, samples)
        seconds = time.perf_counter() - t
        kib = sum(lv.shape[0] * lv.shape[1] * lv.shape[2] * 4 for lv in levels) / 1024     # 8-bit sRGB RGBA
        rows.append({"table": "prefiltered cube", "setting": f"size {size}, {samples} samples", "seconds": seconds,
                     "kib": kib, "max_error": _level_error(levels, reference)})
    return rows


def _level_error(levels: list[np.ndarray], reference: list[np.ndarray]) -> float:
    """The largest difference of the same roughness's level, compared at the smaller of the two sizes."""
    from vkd20.textures.ibl import box_pyramid

    worst = 0.0
    for m in range(1, len(levels)):
        roughness = m / (len(levels) - 1)
        k = round(roughness * (len(reference) - 1))
        if abs(k / (len(reference) - 1) - roughness) > 1e-9:
            continue                          # no reference level of this roughness
        a, b = levels[m], reference[k]
        while a.shape[1] > b.shape[1]:
            a = box_pyramid(a)[1]
        while b.shape[1] > a.shape[1]:
            b = box_pyramid(b)[1]
        worst = max(worst, float(np.abs(a - b).max()))
    return worst


def furnace_study(workdir: Path) -> list[dict]:
    from PIL import Image

    from vkd20.assets import samples
    from vkd20.model.obj import write_obj
    from vkd20.renderer import Renderer
    from vkd20.scene.schema import scene_from_dict

    for f in ("posx", "negx", "posy", "negy", "posz", "negz"):
        Image.fromarray(np.full((16, 16, 3), 255, np.uint8)).save(workdir / f"white_{f}.png")
    write_obj(samples.sphere(48, 96), workdir / "furnace.obj", normals=False)
    rows = []
    with Renderer() as r:
        for metallic in (1.0, 0.0):
            for roughness in (0.1, 0.5, 1.0):
                s = scene_from_dict({
                    "mesh": str(workdir / "furnace.obj"), "effects": ["pbr", "ibl"], "size": [160, 160], "samples": 1,
                    "normals": "smooth", "background": [0, 0, 0], "light": {"intensity": 0.0, "ambient": [0, 0, 0]},
                    "material": {"base_color": [1, 1, 1], "metallic": metallic, "roughness": roughness},
                    "ibl": {"environment": str(workdir / "white")},
                    "camera": {"eye": [0, 0, 3.5], "target": [0, 0, 0]}})
                img = r.render(s).image
                v = img[img[..., 3] > 0.5][:, :3]
                rows.append({"metallic": metallic, "roughness": roughness, "mean": float(v.mean()),
                             "min": float(v.min()), "max": float(v.max())})
    return rows


def run(ctx: StudyRun) -> None:
    with tempfile.TemporaryDirectory() as tmp:
        work = Path(tmp)
        frames = frame_study(work, (256, 256) if ctx.quick else (800, 800), 3 if ctx.quick else 15,
                             64 if ctx.quick else 224)
        furnace = furnace_study(work)
    tables = tables_study(((32, 32), (64, 96)) if ctx.quick else tables_study.__defaults__[0])
    ctx.write("pbr", frames, FRAME_COLUMNS,
              f"One Renderer on {ctx.device}, the shadings in turn, medians after warm-up.\n\n"
              + markdown_table(frames, FRAME_COLUMNS))
    ctx.write("pbr-tables", tables, TABLE_COLUMNS, markdown_table(tables, TABLE_COLUMNS))
    ctx.write("pbr-furnace", furnace, FURNACE_COLUMNS, markdown_table(furnace, FURNACE_COLUMNS))

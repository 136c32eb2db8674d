"""`bench --study light`: the model path's light knobs against the converged reference (issue 51).

The scenes are tests/test_light.py's: a smooth UV sphere (1 600 triangles) at the centre of an analytic HDR
environment, written as a 512 x 256 panorama (a bright lobe off every axis over a dim sky; a coloured sky over a
dark ground), in five materials from a shiny metal to a rough dielectric, pbr + ibl and no other light. The
reference is vkd20/studies/light_reference.py: Appendix B's BRDF integrated over the analytic environment by Monte
Carlo, with the multiple-scattering lobe, per pixel of a numpy ray cast of the same triangles; its own standard
error is reported with it.

- `light.csv`, the prefiltered cube's knobs (ibl.size, ibl.samples): the relative error of 6 x 6 blocks of pixels
  against the reference (median and 95th percentile over every block of every scene, and the worst scene's median),
  ꟻLIP of the 8-bit frame (interior pixels; the rest copied from vkd20's frame, so the rim adds nothing), what the
  tables cost to build (the first image without the disk cache: the prefiltered cube and the harmonics of both
  environments, numpy) and the frame's GPU time (median after warm-up); `front` marks the settings no other beats
  on both error and build time.
  Then the split-sum (A, B) table's size and samples (constants of vkd20/effects/pbr.py, set for the study): the
  same errors and the table's build time; and where the cube is read (ibl.dominant_direction): the mirror
  direction or the lobe's dominant direction.
- `light-tonemap.csv`, the 8-bit frame's error through each output.tonemap (the reference tone-mapped alike): what
  the tone mapping does to the error a PNG shows.
- `light-reference.csv` and `.png`: the reference's own convergence, the error of 64 to 1024 samples against
  4096, and the standard error it states.
"""

from __future__ import annotations

import statistics
import tempfile
import time
from pathlib import Path

import numpy as np

from vkd20.studies import light_reference as ref
from vkd20.studies.common import StudyRun, flip_error, markdown_table

ENVIRONMENTS = {"lobe": ref.lobe(), "sky": ref.sky_ground(sky=(1.0, 0.9, 0.8), ground=(0.1, 0.2, 0.05))}
# (environment, metallic, roughness, sRGB base colour): a shiny metal (the prefiltered cube's sharp end), a rough
# dielectric (the harmonics' irradiance), a mid metal, and a rough metal under the sky and under the lobe
CASES = [("lobe", 1.0, 0.15, (0.95, 0.9, 0.8)), ("lobe", 0.0, 0.9, (0.8, 0.5, 0.3)),
         ("lobe", 1.0, 0.4, (0.9, 0.6, 0.3)), ("sky", 1.0, 0.8, (0.9, 0.9, 0.9)), ("lobe", 1.0, 0.8, (0.9, 0.9, 0.9))]
SETTINGS = ((16, 32), (32, 32), (32, 96), (64, 32), (64, 96), (64, 256), (128, 96), (128, 256))
DEFAULT = (64, 96)              # vkd20/effects/ibl.py's [ibl] size and samples
BLOCK = 6
COLUMNS = ["knob", "setting", "median_error", "p95_error", "worst_case_median", "flip", "build_s", "gpu_ms", "front"]
TONEMAP_COLUMNS = ["tonemap", "flip", "median_error_8bit"]
REFERENCE_COLUMNS = ["samples", "rms_error", "stated_stderr"]


def block_means(values: np.ndarray, inside: np.ndarray) -> np.ndarray:
    """Means of (N, C) per-pixel values over the BLOCK x BLOCK blocks of the image the N pixels (inside) fill at
    least three quarters of: where the reference's own error averages away."""
    ys, xs = np.nonzero(inside)
    _, index = np.unique((ys // BLOCK) * 10_000 + xs // BLOCK, return_inverse=True)
    count = np.bincount(index)
    means = np.stack([np.bincount(index, values[:, c]) for c in range(values.shape[1])], axis=1) / count[:, None]
    return means[count >= 0.75 * BLOCK * BLOCK]


def sphere_scene(mesh_path: Path, env: Path, size: int, metallic: float, roughness: float, base, ibl: dict, **keys):
    """The study's (and tests/test_light.py's) frame: the sphere seen from +Z, pbr + ibl in the environment at
    `env` and no other light, one sample per pixel."""
    from vkd20.scene.schema import scene_from_dict

    return scene_from_dict({"mesh": str(mesh_path), "effects": ["pbr", "ibl"], "size": [size, size], "samples": 1,
                            "background": [0, 0, 0], "normals": "smooth",
                            "camera": {"eye": [0.0, 0.0, 3.5], "target": [0.0, 0.0, 0.0]},
                            "light": {"intensity": 0.0, "ambient": [0.0, 0.0, 0.0]},
                            "material": {"base_color": list(base), "metallic": metallic, "roughness": roughness},
                            "ibl": {"environment": str(env), **ibl}, **keys})


def write_sphere(folder: Path):
    """The smooth UV sphere of 1 600 triangles as folder/sphere.obj: (the mesh as shaded, its path)."""
    from vkd20.assets import samples as sample_meshes
    from vkd20.model.loaders import read_mesh
    from vkd20.model.normals import shading_normals
    from vkd20.model.obj import write_obj

    path = folder / "sphere.obj"
    write_obj(sample_meshes.sphere(20, 40), path, normals=False)
    return shading_normals(read_mesh(path), "smooth", 30.0), path


def write_environments(folder: Path) -> dict[str, Path]:
    """ENVIRONMENTS as 512 x 256 .exr panoramas in folder (needs OpenImageIO, the [hdr] extra)."""
    from vkd20.assets import hdr

    return {k: hdr.write_panorama(folder / f"{k}.exr", f(hdr.panorama_directions(512)))
            for k, f in ENVIRONMENTS.items()}


def _setup(work: Path, size: int, samples: int, renderer):
    """The sphere, the environments' panoramas, and each case's surface points and reference."""
    from vkd20.colour import srgb_decode

    mesh, mesh_path = write_sphere(work)
    envs = write_environments(work)
    cases = []
    for env, metallic, roughness, base in CASES:
        side = renderer.render(sphere_scene(mesh_path, envs[env], size, metallic, roughness, base, {})).sidecar
        inside, _, n, v = ref.surface_points(mesh, side)
        want, err = ref.environment_light(n, v, srgb_decode(np.array(base)), metallic, roughness, ENVIRONMENTS[env],
                                          samples, multiple=True)
        cases.append((env, metallic, roughness, base, inside, want, err))
    return mesh_path, envs, cases


def _errors(res, inside, want) -> np.ndarray:
    g, w = block_means(res.image[inside][:, :3], inside), block_means(want, inside)
    return (np.abs(g - w) / (w + 0.02)).max(axis=1)


def _flip(res, inside, want, tonemap: str = "none") -> float:
    from vkd20.colour import srgb_encode, to_u8
    from vkd20.colour import tonemap as tone

    got = res.image[..., :3].astype(np.float64)
    truth = got.copy()
    truth[inside] = want
    enc = lambda x: to_u8(srgb_encode(tone(x, tonemap))) / 255.0  # noqa: E731
    return flip_error(enc(truth), enc(got))


def _build_seconds(envs: dict, size: int, samples: int) -> float:
    from vkd20.textures.environment import linear_cube
    from vkd20.textures.ibl import irradiance_sh, prefiltered

    t = time.perf_counter()
    for path in envs.values():
        faces = linear_cube([path])
        prefiltered(faces, size, samples)
        irradiance_sh(faces)
    return time.perf_counter() - t


def _measure(renderer, mesh_path, envs, cases, size: int, ibl: dict) -> tuple[np.ndarray, list[float], list[float]]:
    """Every case rendered with these [ibl] keys: (every block's error, each case's median, each case's FLIP)."""
    errors, medians, flips = [], [], []
    for env, metallic, roughness, base, inside, want, _ in cases:
        res = renderer.render(sphere_scene(mesh_path, envs[env], size, metallic, roughness, base, ibl))
        e = _errors(res, inside, want)
        errors.append(e)
        medians.append(float(np.median(e)))
        flips.append(_flip(res, inside, want))
    return np.concatenate(errors), medians, flips


def _row(knob: str, setting: str, every: np.ndarray, medians: list[float], flips, build_s="", gpu_ms="") -> dict:
    return {"knob": knob, "setting": setting, "median_error": float(np.median(every)),
            "p95_error": float(np.percentile(every, 95)), "worst_case_median": max(medians),
            "flip": float(np.mean(flips)) if flips else "", "build_s": build_s, "gpu_ms": gpu_ms, "front": ""}


def settings_rows(renderer, mesh_path, envs, cases, size: int, repeats: int) -> list[dict]:
    rows = []
    for s, n in SETTINGS:
        ibl = {"size": s, "samples": n}
        every, medians, flips = _measure(renderer, mesh_path, envs, cases, size, ibl)
        gpu = [renderer.render(sphere_scene(mesh_path, envs[env], size, metallic, roughness, base, ibl))
               .sidecar["timings"]["gpu_ms"] for env, metallic, roughness, base, *_ in cases for _ in range(repeats)]
        default = " (default)" if (s, n) == DEFAULT else ""
        rows.append(_row("prefiltered", f"size {s}, samples {n}{default}", every, medians, flips,
                         _build_seconds(envs, s, n), statistics.median(gpu)))
    for r in rows:      # the front: no other setting both more accurate and cheaper to build
        beaten = any(o["median_error"] < r["median_error"] and o["build_s"] < r["build_s"] for o in rows)
        r["front"] = "" if beaten else "yes"
    return rows


LUT_SETTINGS = ((8, 64), (16, 128), (32, 512), (64, 1024))     # the split-sum table's size and samples


def lut_rows(renderer, mesh_path, envs, cases, size: int) -> list[dict]:
    """The split-sum (A, B) table's size and samples (vkd20/effects/pbr.py's LUT_SIZE, LUT_SAMPLES: constants, set
    here for the study; its texture's cache key holds them, so each setting is a new table), default ibl."""
    from vkd20.effects import pbr
    from vkd20.textures.ibl import dfg_lut

    saved = pbr.LUT_SIZE, pbr.LUT_SAMPLES
    rows = []
    try:
        for s, n in LUT_SETTINGS:
            pbr.LUT_SIZE, pbr.LUT_SAMPLES = s, n
            every, medians, _ = _measure(renderer, mesh_path, envs, cases, size, {})
            t = time.perf_counter()
            dfg_lut(s, n)
            default = " (default)" if (s, n) == saved else ""
            rows.append(_row("split-sum table", f"size {s}, samples {n}{default}", every, medians, [],
                             time.perf_counter() - t))
    finally:
        pbr.LUT_SIZE, pbr.LUT_SAMPLES = saved
    return rows


def direction_rows(renderer, mesh_path, envs, cases, size: int) -> list[dict]:
    """Where the prefiltered cube is read (ibl.dominant_direction): the mirror direction the split sum assumes, or
    the lobe's dominant direction, default tables."""
    return [_row("specular direction", "dominant (default)" if dominant else "mirror (the split sum's)",
                 *_measure(renderer, mesh_path, envs, cases, size, {"dominant_direction": dominant}))
            for dominant in (False, True)]


def tonemap_rows(renderer, mesh_path, envs, cases, size: int) -> list[dict]:
    from vkd20.colour import tonemap as tone

    rows = []
    for op in ("none", "pbr-neutral", "aces"):
        flips, errs = [], []
        for env, metallic, roughness, base, inside, want, _ in cases:
            res = renderer.render(sphere_scene(mesh_path, envs[env], size, metallic, roughness, base, {}))
            flips.append(_flip(res, inside, want, op))
            g, w = tone(res.image[inside][:, :3], op), tone(want, op)
            errs.append(float(np.median(np.abs(g - w).max(axis=1))) * 255)
        rows.append({"tonemap": op, "flip": float(np.mean(flips)), "median_error_8bit": float(np.mean(errs))})
    return rows


def reference_rows(quick: bool) -> list[dict]:
    n, v = ref.random_views(200, seed=5)
    args = (np.array([0.6, 0.3, 0.1]), 0.0, 0.7, ENVIRONMENTS["lobe"])
    truth, _ = ref.environment_light(n, v, *args, samples=1024 if quick else 4096, seed=99)
    rows = []
    for samples in (64, 256) if quick else (64, 128, 256, 512, 1024):
        got, err = ref.environment_light(n, v, *args, samples=samples, seed=samples)
        rows.append({"samples": samples, "rms_error": float(np.sqrt(np.mean((got - truth) ** 2))),
                     "stated_stderr": float(np.sqrt(np.mean(err ** 2)))})
    return rows


def run(ctx: StudyRun) -> None:
    size, samples = (48, 256) if ctx.quick else (96, 1024)
    renderer = ctx.renderer
    with tempfile.TemporaryDirectory() as tmp:
        mesh_path, envs, cases = _setup(Path(tmp), size, samples, renderer)
        stated = max(float(np.median(block_means(c[6] ** 2, c[4]) ** 0.5 / BLOCK / (block_means(c[5], c[4]) + 0.02)))
                     for c in cases)
        rows = settings_rows(renderer, mesh_path, envs, cases, size, 2 if ctx.quick else ctx.repeats)
        rows += lut_rows(renderer, mesh_path, envs, cases, size)
        rows += direction_rows(renderer, mesh_path, envs, cases, size)
        tones = tonemap_rows(renderer, mesh_path, envs, cases, size)
    head = (f"One Renderer on {ctx.device}, {size}x{size}, one sample per pixel; the reference at {samples} samples "
            f"per pixel and lobe, its own error on the median block at most {stated:.4f} of the radiance.\n\n")
    ctx.write("light", rows, COLUMNS, head + markdown_table(rows, COLUMNS))
    ctx.write("light-tonemap", tones, TONEMAP_COLUMNS, markdown_table(tones, TONEMAP_COLUMNS))
    conv = reference_rows(ctx.quick)
    ctx.write("light-reference", conv, REFERENCE_COLUMNS, markdown_table(conv, REFERENCE_COLUMNS))
    convergence_plot(conv, ctx.out / "light-reference.png")


def convergence_plot(rows: list[dict], path: Path) -> Path:
    """The reference's error against 4096 samples, and the error it states, against the samples (log-log), with
    the 1 / sqrt(samples) of an unbiased estimate through the first point."""
    from vkd20.studies.plots import figure, save_figure

    fig, ax = figure(5.0, 3.4)
    n = np.array([r["samples"] for r in rows], float)
    ax.loglog(n, [r["rms_error"] for r in rows], "o-", label="rms error against 4096 samples")
    ax.loglog(n, [r["stated_stderr"] for r in rows], "s--", label="its stated standard error")
    ax.loglog(n, rows[0]["rms_error"] * np.sqrt(n[0] / n), ":", color="0.5", label="1 / sqrt(samples)")
    ax.set(xlabel="samples per pixel and lobe", ylabel="linear radiance")
    ax.legend(fontsize=7)
    save_figure(fig, path)
    return path

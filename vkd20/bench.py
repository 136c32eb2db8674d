"""`python -m vkd20 bench`: what accuracy costs in time, measured side by side in one run.

Studies (--study):
- accuracy (default): every quality knob swept one at a time from the default scene, plus small grids
  where knobs interact; each configuration timed on the 8-bit path of `render -o x.png` (GPU timestamps
  and the whole render() call, medians after warm-up; the float path's GPU time beside them) and compared
  with the converged reference (HIGHEST, 2x2 supersampled): FLIP (main metric), PSNR, and for
  displacement the mean depth error. Writes CSV, a markdown table and a plot.
- relief: no relief, the normal map, parallax occlusion mapping and displacement against the converged
  surface at the default camera and at grazing close-ups (the lab's "when is displacement better?").
- effects: GPU and wall time of each preset and of each effect added to texture-only.
- draws: one tessellated draw versus the shipped per-patch strategy (same image).
- memory: RSS of a long-lived Renderer over 500 frames of the full scene on a moving camera.
- mesh: a 1.3 M-triangle OBJ through the CLI, texture-only, and the full scene refused up front.
- convergence: the displacement defaults and the lab's method against the converged surface.
- overhead: a render() call's time against its GPU time, on the 8-bit and the float path.
- search: a joint grid over the knobs that matter, run twice; the best configuration per time budget.
- profile: the phases of a whole `render --profile` process of the default scene, medians of 5 runs, and
  whole processes (bare die, default, default without the disk cache, both APIs) alternated, 7 rounds.
- gl: every preset through Vulkan and through the OpenGL twin (vkd20/gl): wall time per frame and per
  process, Vulkan / GL, the same primitives and pixels.
"""

from __future__ import annotations

import argparse
import contextlib
import csv
import io
import math
import statistics
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from vkd20.errors import RenderError, UserError

STUDIES = ("accuracy", "relief", "effects", "draws", "memory", "mesh", "convergence", "overhead", "search", "gl",
           "profile")
KNOBS = ("relief", "levels", "subdivide", "pps", "normals", "normal_step", "inner", "outer", "spacing", "sampling",
         "msaa", "filtering", "resolution", "grid-tess", "grid-aa")
DEFAULT_LEVELS = (1, 2, 4, 8, 16, 24, 32, 48, 64)
QUICK_LEVELS = (1, 4, 16, 64)


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--study", default="accuracy", help=f"one of {', '.join(STUDIES)}, or all")
    p.add_argument("--quick", action="store_true", help="a small grid, few repeats (a minute on 2 cores)")
    p.add_argument("--knobs", help=f"comma list of {', '.join(KNOBS)} (default: all)")
    p.add_argument("--levels", help="tessellation levels for the inner/outer sweeps: 1,2,4 or START:STOP:STEP")
    p.add_argument("--size", default=None, help="WxH of the compared images (default 256x256; quick 128x128)")
    p.add_argument("--repeats", type=int, default=None, help="timed frames per configuration (after warm-up)")
    p.add_argument("--warmup", type=int, default=2, help="untimed frames first (lavapipe compiles on first draw)")
    p.add_argument("--scene", default="full", help="scene the accuracy study starts from")
    p.add_argument("-o", "--output", default="vkd20-bench",
                   help="folder for CSV, markdown and plots (never the committed docs/ unless named: `make docs`)")


def _parse_levels(text: str | None, quick: bool) -> tuple[float, ...]:
    if text is None:
        return QUICK_LEVELS if quick else DEFAULT_LEVELS
    try:
        if ":" in text:
            parts = [float(x) for x in text.split(":")]
            start, stop = parts[0], parts[1]
            step = parts[2] if len(parts) > 2 else 1.0
            if step <= 0:
                raise UserError(f"--levels: step must be positive, got {step:g}")
            values = tuple(np.arange(start, stop + step / 2, step).tolist()) if stop >= start else ()
        else:
            values = tuple(float(x) for x in text.split(",") if x.strip())
    except ValueError:
        raise UserError(f"--levels: expected numbers like 1,2,4 or 1:64:8, got {text!r}") from None
    if not values:
        raise UserError(f"--levels: the range {text!r} is empty")
    bad = [v for v in values if not (1 <= v <= 64) or not math.isfinite(v)]
    if bad:
        raise UserError(f"--levels: tessellation levels must lie in [1, 64], got {bad[0]:g}")
    return values


def _parse_list(text: str | None, known: tuple[str, ...], what: str) -> tuple[str, ...]:
    if text is None:
        return known
    items = tuple(x.strip() for x in text.split(",") if x.strip())
    if not items:
        raise UserError(f"--{what}: empty list")
    for x in items:
        if x not in known:
            raise UserError(f"--{what}: unknown {what.rstrip('s')} {x!r} (known: {', '.join(known)})")
    return items


# ---- measuring ------------------------------------------------------------------------------------
@dataclass
class Timing:
    gpu_ms: list[float] = field(default_factory=list)
    wall_ms: list[float] = field(default_factory=list)        # the whole render() call
    gpu_ms_float: list[float] = field(default_factory=list)   # the same frame on the float path

    def row(self) -> dict[str, float]:
        g = sorted(self.gpu_ms)
        q = statistics.quantiles(g, n=4) if len(g) > 1 else [g[0], g[0], g[0]]
        out = {"gpu_ms_median": statistics.median(g), "gpu_ms_p25": q[0], "gpu_ms_p75": q[2],
               "wall_ms_median": statistics.median(self.wall_ms)}
        if self.gpu_ms_float:
            out["gpu_ms_float_median"] = statistics.median(self.gpu_ms_float)
        return out

    def timed(self, renderer, scene, precision: str = "float"):
        """Render one frame and record its whole-call and GPU time."""
        w0 = time.perf_counter()
        result = renderer.render(scene, precision=precision)
        self.wall_ms.append((time.perf_counter() - w0) * 1e3)
        self.gpu_ms.append(result.sidecar["timings"]["gpu_ms"])
        return result


def measure(renderer, scene, repeats: int, warmup: int, precision: str = "8bit"):
    """Warm up (pipeline compile, uploads), then time `repeats` frames on the 8-bit path users run.
    Returns (Timing, last result)."""
    for _ in range(warmup):
        result = renderer.render(scene, precision=precision)
    t = Timing()
    for _ in range(repeats):
        result = t.timed(renderer, scene, precision)
    return t, result


def _progress(items, desc: str):
    from vkd20.progress import iterate

    return iterate(items, desc, label=lambda item: str(item[0]) if isinstance(item, tuple) else str(item))


def _srgb(img: np.ndarray) -> np.ndarray:
    from vkd20.colour import srgb_encode

    return srgb_encode(img[..., :3]).astype(np.float32)


def _downsample(img: np.ndarray, k: int) -> np.ndarray:
    h, w = img.shape[0] // k, img.shape[1] // k
    return img[:h * k, :w * k].reshape(h, k, w, k, -1).mean(axis=(1, 3))


def _resize(img: np.ndarray, w: int, h: int) -> np.ndarray:
    from PIL import Image

    return np.stack([np.asarray(Image.fromarray(img[..., c].astype(np.float32), mode="F").resize(
        (w, h), Image.BILINEAR)) for c in range(img.shape[2])], axis=-1)


def flip_error(reference_srgb: np.ndarray, test_srgb: np.ndarray) -> float:
    import flip_evaluator as flip

    _, mean, _ = flip.evaluate(np.ascontiguousarray(reference_srgb), np.ascontiguousarray(test_srgb), "LDR",
                               applyMagma=False)
    return float(mean)


def psnr(reference_srgb: np.ndarray, test_srgb: np.ndarray) -> float:
    mse = float(np.mean((reference_srgb - test_srgb) ** 2))
    return float("inf") if mse == 0 else 10 * math.log10(1.0 / mse)


# ---- the accuracy study ---------------------------------------------------------------------------
@dataclass(frozen=True)
class Config:
    knob: str
    setting: str
    changes: tuple[tuple[str, object], ...] = ()
    scale: float = 1.0      # render at scale x size, resample to size (the resolution knob)


# The reference: the converged surface (docs/tessellation.md shows it is: its FLIP to a finer setting is
# 0.0003, a hundredth of the lab's method's error), rendered at twice the size and averaged down.
HIGHEST = (("displacement.levels", "adaptive"), ("displacement.subdivide", 16),
           ("displacement.pixels_per_segment", 1.0), ("displacement.normals", "pixel"),
           ("displacement.patches_per_draw", 64), ("sampler.filter", "linear"), ("sampler.mipmap", "linear"),
           ("sampler.anisotropy", 16), ("samples", 4))
# The lab's method, for the knobs that only exist there (inner, outer, spacing).
LAB = (("displacement.levels", "fixed"), ("displacement.subdivide", 1), ("displacement.normals", "vertex"),
       ("displacement.patches_per_draw", 1))


# The relief techniques against the same truth (the lab's question: when is displacement better than
# normal mapping?). Each keeps the scene's texture and environment.
RELIEF = (("flat (no relief)", (("effects", ["texture", "envmap"]),)),
          ("normal map", (("effects", ["texture", "envmap", "normalmap"]),)),
          ("parallax 8-32", (("effects", ["texture", "envmap", "parallax"]),)),
          ("parallax 16-64", (("effects", ["texture", "envmap", "parallax"]), ("parallax.min_steps", 16),
                              ("parallax.max_steps", 64), ("parallax.refine", 6))),
          ("displacement, lab 64/1", (*(("displacement.levels", "fixed"), ("displacement.subdivide", 1),
                                        ("displacement.normals", "vertex"), ("displacement.patches_per_draw", 1)),)),
          ("displacement (default)", ()))


def configs(knobs: tuple[str, ...], levels: tuple[float, ...], quick: bool) -> list[Config]:
    out: list[Config] = [Config("default", "default")]
    if "relief" in knobs:
        out += [Config("relief", name, ch) for name, ch in RELIEF]
    if "levels" in knobs:     # the same vertex density on a face, fixed or following the view and the map
        out += [Config("levels", "fixed 64/1, 1 patch", (("displacement.levels", "fixed"),
                                                         ("displacement.subdivide", 1),
                                                         ("displacement.patches_per_draw", 1))),
                Config("levels", "fixed 16/1, 4x4 patches", (("displacement.levels", "fixed"),
                                                             ("displacement.subdivide", 4),
                                                             ("displacement.inner", 16.0))),
                Config("levels", "adaptive", (("displacement.levels", "adaptive"),))]
    if "subdivide" in knobs:
        out += [Config("subdivide", f"{k}", (("displacement.subdivide", k),))
                for k in ((4, 16) if quick else (2, 4, 8, 16, 24))]
    if "pps" in knobs:
        out += [Config("pps", f"{p:g}", (("displacement.pixels_per_segment", float(p)),))
                for p in ((2, 8) if quick else (1, 2, 4, 8, 16))]
    if "normals" in knobs:
        out += [Config("normals", n, (("displacement.normals", n),)) for n in ("vertex", "pixel")]
    if "normal_step" in knobs:
        out += [Config("normal_step", f"vertex {st:g}", (("displacement.normals", "vertex"),
                                                         ("displacement.normal_step", st)))
                for st in ((0.01,) if quick else (0.002, 0.005, 0.01, 0.02, 0.05))]
    if "inner" in knobs:
        out += [Config("inner", f"{v:g}", (*LAB, ("displacement.inner", v))) for v in levels]
    if "outer" in knobs:
        out += [Config("outer", f"{v:g}", (*LAB, ("displacement.outer", v))) for v in levels]
    if "spacing" in knobs:
        for level in ((7.5,) if quick else (7.5, 24.5)):
            out += [Config("spacing", f"{sp} @ {level:g}", (*LAB, ("displacement.spacing", sp),
                                                            ("displacement.inner", level),
                                                            ("displacement.outer", level)))
                    for sp in ("equal", "fractional_even", "fractional_odd")]
    if "sampling" in knobs:
        out += [Config("sampling", "nearest", (("displacement.sampling", "nearest"),)),
                Config("sampling", "bilinear", (("displacement.sampling", "bilinear"),))]
        kernels = ((1, 0.7), (2, 1.0)) if quick else ((1, 0.7), (2, 1.0), (3, 1.5))
        out += [Config("sampling", f"gaussian r{r} s{s:g}", (("displacement.sampling", "gaussian"),
                                                             ("displacement.kernel_radius", r),
                                                             ("displacement.sigma", s))) for r, s in kernels]
    if "msaa" in knobs:
        out += [Config("msaa", f"{n}x", (("samples", n),)) for n in (1, 4)]
    if "filtering" in knobs:
        out += [Config("filtering", "nearest", (("sampler.filter", "nearest"), ("sampler.mipmap", "none"))),
                Config("filtering", "bilinear", (("sampler.filter", "linear"), ("sampler.mipmap", "none"))),
                Config("filtering", "trilinear", (("sampler.filter", "linear"), ("sampler.mipmap", "linear")))]
        out += [Config("filtering", f"trilinear + anisotropy {a}", (("sampler.mipmap", "linear"),
                                                                    ("sampler.anisotropy", a)))
                for a in ((4, 16) if quick else (2, 4, 8, 16))]
    if "resolution" in knobs:
        out += [Config("resolution", f"{s:g}x", (), s) for s in ((0.5,) if quick else (0.5, 0.75))]
    if "grid-tess" in knobs:
        grid = (8, 64) if quick else (8, 24, 64)
        out += [Config("grid-tess", f"inner {i} outer {o}", (*LAB, ("displacement.inner", i),
                                                                          ("displacement.outer", o)))
                for i in grid for o in grid]
    if "grid-aa" in knobs:
        out += [Config("grid-aa", f"{n}x, {f}", (("samples", n),) + ch)
                for n in (1, 4) for f, ch in (("bilinear", (("sampler.mipmap", "none"),)),
                                              ("trilinear", (("sampler.mipmap", "linear"),)),
                                              ("trilinear + aniso 8", (("sampler.mipmap", "linear"),
                                                                       ("sampler.anisotropy", 8))))]
    return out


COLUMNS = ["knob", "setting", "gpu_ms_median", "gpu_ms_p25", "gpu_ms_p75", "wall_ms_median", "gpu_ms_float_median",
           "flip_mean", "psnr_db", "depth_err_mean", "triangles", "pareto", "pareto_displacement", "is_default"]


def pareto_front(rows: list[dict]) -> set[int]:
    """Indices of rows that no other row dominates on median GPU time and FLIP (plain dominance: no slower,
    no worse, strictly better in one -- a transitive rule; noise is handled by interleaved rounds, and
    `bench --study search` runs its grid twice and reports which points changed membership)."""
    from vkd20.report.search import front

    return front(rows, "gpu_ms_median", "flip_mean")


@contextlib.contextmanager
def reference_budget(triangles: int = 30_000_000):
    """Raise the renderer's triangle budget while a study renders its converged references."""
    import vkd20.frame as frame_module

    budget = frame_module.MAX_TESS_TRIANGLES
    frame_module.MAX_TESS_TRIANGLES = triangles
    try:
        yield
    finally:
        frame_module.MAX_TESS_TRIANGLES = budget


def accuracy_study(renderer, base, cfgs: list[Config], size: tuple[int, int], repeats: int, warmup: int) -> list[dict]:
    with reference_budget():
        return _accuracy_study(renderer, base, cfgs, size, repeats, warmup)


def _accuracy_study(renderer, base, cfgs: list[Config], size: tuple[int, int], repeats: int,
                    warmup: int) -> list[dict]:
    from vkd20.scene import with_overrides

    w, h = size
    tess = base.has("displacement")
    best = with_overrides(base, **dict(HIGHEST))
    ref_scene = with_overrides(best, size=[2 * w, 2 * h])
    ref = _srgb(_downsample(renderer.render(ref_scene).image, 2))
    ref_depth = None
    if tess:
        d = renderer.render(with_overrides(best, view="depth", samples=1, size=[2 * w, 2 * h])).image
        cover = _downsample(d[..., 3:4], 2)[..., 0]
        ref_depth = (_downsample(d[..., :1] * d[..., 3:4], 2)[..., 0] / np.maximum(cover, 1e-9), cover > 0.999)
    # Configurations that resolve to the same scene (the default reached from several knobs) are measured
    # once, so identical settings report identical numbers. Frames are timed in interleaved rounds (every
    # scene once per round), so drift on a busy machine hits all configurations alike.
    scenes = []
    for cfg in cfgs:
        sw, sh = max(1, round(w * cfg.scale)), max(1, round(h * cfg.scale))
        scenes.append(with_overrides(base, size=[sw, sh], **dict(cfg.changes)))
    unique = list(dict.fromkeys(scenes))
    timings = {sc: Timing() for sc in unique}
    last = {}
    cfg_of = {sc: cfgs[scenes.index(sc)] for sc in unique}
    # Timed on the path users run (`render -o x.png`: the 8-bit sRGB target), with the float path's GPU
    # time of the same frame as a second column. The timed call is the second in a row: a user's steady
    # state, not the uploads and target changes that switching between configurations costs here.
    for rnd in _progress(range(warmup + repeats), "accuracy rounds"):
        for sc in unique:
            try:
                if rnd >= warmup:
                    renderer.render(sc, precision="8bit")          # settles the caches for this scene
                    last[sc] = timings[sc].timed(renderer, sc, "8bit")
                    timings[sc].gpu_ms_float.append(renderer.render(sc).sidecar["timings"]["gpu_ms"])
                else:
                    renderer.render(sc, precision="8bit")
                    renderer.render(sc)
            except RenderError as exc:
                cfg = cfg_of[sc]
                raise RenderError(f"{cfg.knob} = {cfg.setting}: {exc}") from exc
    rows = []
    for cfg, scene in zip(cfgs, scenes, strict=True):
        timing, result = timings[scene], last[scene]
        sw, sh = scene.size
        if (sw, sh) == (w, h):
            test = result.rgba8[..., :3].astype(np.float32) / 255.0      # the pixels the PNG gets
        else:
            test = _srgb(_resize(result.image, w, h))
        row = {"knob": cfg.knob, "setting": cfg.setting, **timing.row(), "flip_mean": flip_error(ref, test),
               "psnr_db": psnr(ref, test), "depth_err_mean": "",
               "triangles": result.sidecar["pipeline_statistics"]["clipping_invocations"],
               "is_default": cfg.knob == "default"}
        if tess and ref_depth is not None and scene.has("displacement"):
            dimg = renderer.render(with_overrides(scene, view="depth", samples=1)).image
            if (sw, sh) != (w, h):
                dimg = _resize(dimg, w, h)
            both = ref_depth[1] & (dimg[..., 3] > 0.999)
            span = base.camera.far - base.camera.near
            row["depth_err_mean"] = float(np.mean(np.abs(dimg[..., 0] - ref_depth[0])[both]) * span)
        rows.append(row)
    front = pareto_front(rows)
    # The front among the configurations that displace (real geometry: right at every view, where the
    # per-pixel techniques are only right while the relief stays inside the silhouette).
    disp = [i for i, sc in enumerate(scenes) if sc.has("displacement")]
    disp_front = {disp[j] for j in pareto_front([rows[i] for i in disp])}
    for i, r in enumerate(rows):
        r["pareto"] = i in front
        r["pareto_displacement"] = i in disp_front if i in disp else ""
    return rows


def write_csv(rows: list[dict], path: Path, columns: list[str]) -> None:
    from vkd20.output import atomic_write_text

    buf = io.StringIO()
    wr = csv.DictWriter(buf, fieldnames=columns, extrasaction="ignore", lineterminator="\n")
    wr.writeheader()
    for r in rows:
        wr.writerow({k: (f"{v:.6g}" if isinstance(v, float) else v) for k, v in r.items()})
    atomic_write_text(path, buf.getvalue())


def _fmt(v) -> str:
    if isinstance(v, bool):
        return "yes" if v else ""
    if isinstance(v, float):
        return f"{float(f'{v:.6g}'):.4g}"      # through the CSV's precision: tables from CSVs read the same
    return str(v)


def markdown_table(rows: list[dict], columns: list[str]) -> str:
    lines = ["| " + " | ".join(columns) + " |", "|" + "---|" * len(columns)]
    lines += ["| " + " | ".join(_fmt(r.get(c, "")) for c in columns) + " |" for r in rows]
    return "\n".join(lines) + "\n"


def plot(rows: list[dict], path: Path, title: str) -> None:
    """Every configuration as a small marker coloured by knob; the front joined and labelled (only the
    front, placed so that no two labels overlap)."""
    import matplotlib

    from vkd20.report.plots import figure, label_points, save

    fig, ax = figure(9, 6)
    colours = matplotlib.colormaps["tab20"]
    for k, knob in enumerate(dict.fromkeys(r["knob"] for r in rows)):
        pts = [r for r in rows if r["knob"] == knob]
        ax.scatter([r["gpu_ms_median"] for r in pts], [r["flip_mean"] for r in pts], s=60 if knob == "default" else 14,
                   marker="*" if knob == "default" else "o", color=colours(k % 20), label=knob, alpha=0.9, zorder=3)
    front = sorted({(r["gpu_ms_median"], r["flip_mean"]): r for r in rows if r["pareto"]}.values(),
                   key=lambda r: r["gpu_ms_median"])
    ax.plot([r["gpu_ms_median"] for r in front], [r["flip_mean"] for r in front], "k--", lw=1.0, label="Pareto front",
            zorder=2)
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("GPU ms per frame (8-bit path of render -o x.png, median after warm-up, lavapipe)")
    ax.set_ylabel("mean FLIP against the converged surface (lower is better)")
    ax.grid(True, which="both", alpha=0.3)
    label_points(ax, [(r["gpu_ms_median"], r["flip_mean"]) for r in front],
                 ["default" if r["is_default"] else f"{r['knob']}: {r['setting']}" for r in front])
    ax.legend(fontsize=7, ncol=3, loc="upper right")
    save(fig, ax, path, title)


# ---- effect costs and draw grouping ---------------------------------------------------------------
EFFECT_COLUMNS = ["scene", "effects", "gpu_ms_median", "gpu_ms_p25", "gpu_ms_p75", "wall_ms_median",
                  "gpu_vs_texture_only", "first_frame_ms", "triangles", "textures_mb"]


TEXEL_BYTES = {"R8G8B8A8_SRGB": 4, "R8G8B8A8_UNORM": 4, "R16_UNORM": 2, "R16G16B16A16_UNORM": 8}


def effects_study(renderer, size, repeats, warmup) -> list[dict]:
    from vkd20.renderer import Renderer
    from vkd20.scene import load_scene, with_overrides

    cases = [(name, load_scene(name)) for name in ("lab3-1-texture", "lab3-2-envmap", "lab3-3-normalmap",
                                                   "parallax", "lab3-4-displacement", "full")]
    tex = load_scene("lab3-1-texture")
    cases += [("texture + envmap", with_overrides(tex, effects=["texture", "envmap"])),
              ("texture + normalmap", with_overrides(tex, effects=["texture", "normalmap"])),
              ("lab3-3-normalmap, TBN in the vertex stage",
               with_overrides(load_scene("lab3-3-normalmap"), **{"material.tbn": "vertex"})),
              ("texture + parallax", with_overrides(tex, effects=["texture", "parallax"])),
              ("texture + displacement", with_overrides(tex, effects=["texture", "displacement"])),
              ("none (base colour)", with_overrides(tex, effects=[]))]
    rows = []
    for name, scene in _progress(cases, "effects"):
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


DRAW_COLUMNS = ["patches", "patches_per_draw", "draws", "triangles", "gpu_ms_median", "gpu_ms_p25", "gpu_ms_p75",
                "wall_ms_median", "speedup_vs_one_draw", "clipping_primitives", "clipped_ok",
                "pixels_differing_from_per_patch"]


def draws_study(size, repeats, warmup, workdir: Path) -> list[dict]:
    """The same scene drawn as one tessellated draw or in groups of patches, on 20 and 80 patches.

    Runs on a renderer without the lavapipe draw cap, so that the single big draw really happens.
    """
    from vkd20.mesh import d20, subdivide, write_obj
    from vkd20.renderer import Renderer

    split = workdir / "d20-split4.obj"
    write_obj(subdivide(d20()), split)
    meshes = {20: "d20", 80: str(split.resolve())}
    rows = []
    with Renderer(lavapipe_draw_cap=False) as renderer:
        try:
            for patches, mesh in meshes.items():
                rows += _draws_for_mesh(renderer, patches, mesh, size, repeats, warmup)
        finally:
            split.unlink()
    return rows


def _draws_for_mesh(renderer, patches: int, mesh: str, size, repeats: int, warmup: int) -> list[dict]:
    """One draw, groups of 16 and 4 patches, one patch per draw: timings, clipping counts, image differences."""
    from vkd20.scene import load_scene, with_overrides

    group, images = [], []
    for ppd in _progress([patches, 16, 4, 1], f"draws ({patches} patches)"):
        scene = with_overrides(load_scene("lab3-4-as-written"), size=list(size), mesh=mesh, **{
            "displacement.patches_per_draw": ppd, "displacement.inner": 64, "displacement.outer": 64})
        timing, res = measure(renderer, scene, repeats, warmup)
        st = res.sidecar["pipeline_statistics"]
        images.append(res.image)
        group.append({"patches": patches, "patches_per_draw": ppd, "draws": res.sidecar["draws"], **timing.row(),
                      "triangles": st["clipping_invocations"], "clipping_primitives": st["clipping_primitives"],
                      "clipped_ok": st["clipping_primitives"] == st["clipping_invocations"]})
    one = group[0]["gpu_ms_median"]
    for r, img in zip(group, images, strict=True):
        r["speedup_vs_one_draw"] = one / r["gpu_ms_median"]
        # The per-patch image (last) is the correct one: lavapipe garbles draws over 2^16 TES vertices.
        r["pixels_differing_from_per_patch"] = float(np.mean(np.any(img != images[-1], axis=-1)))
    return group


# ---- entry ----------------------------------------------------------------------------------------
def run_bench(args: argparse.Namespace) -> int:
    from vkd20.output import atomic_write_text
    from vkd20.renderer import Renderer
    from vkd20.scene import load_scene, parse_size

    studies = STUDIES if args.study == "all" else _parse_list(args.study, STUDIES, "study")
    knobs = _parse_list(args.knobs, KNOBS, "knobs")
    levels = _parse_levels(args.levels, args.quick)
    size = parse_size("--size", args.size or ("128x128" if args.quick else "256x256"))
    repeats = args.repeats if args.repeats is not None else (3 if args.quick else 7)
    if repeats < 1 or args.warmup < 0:
        raise UserError("--repeats must be >= 1 and --warmup >= 0")
    out = Path(args.output)
    out.mkdir(parents=True, exist_ok=True)
    base = load_scene(args.scene)
    device = ""
    with Renderer() as r:
        device = r.device_info().name
        header = f"Measured on {device}, {size[0]}x{size[1]}, {repeats} timed frames after {args.warmup} warm-up.\n\n"
        if "accuracy" in studies:
            rows = accuracy_study(r, base, configs(knobs, levels, args.quick), size, repeats, args.warmup)
            write_csv(rows, out / "accuracy.csv", COLUMNS)
            atomic_write_text(out / "accuracy.md", header + markdown_table(rows, COLUMNS))
            plot(rows, out / "accuracy.png", f"vkd20 accuracy vs time ({args.scene}, {size[0]}x{size[1]})")
            print(out / "accuracy.csv")
        if "relief" in studies:
            from vkd20.report.relief import COLUMNS as RELIEF_COLUMNS
            from vkd20.report.relief import markdown as relief_markdown
            from vkd20.report.relief import relief_study

            rsize = size if args.quick else (800, 800)
            rows = relief_study(rsize, 2 if args.quick else 5, args.warmup)
            write_csv(rows, out / "relief.csv", RELIEF_COLUMNS)
            atomic_write_text(out / "relief.md", relief_markdown(rows, device, rsize))
            print(out / "relief.csv")
        if "effects" in studies:
            rows = effects_study(r, (512, 512) if not args.quick else size, repeats, args.warmup)
            write_csv(rows, out / "effects.csv", EFFECT_COLUMNS)
            atomic_write_text(out / "effects.md", header.replace(f"{size[0]}x{size[1]}", "512x512" if not args.quick
                                                                 else f"{size[0]}x{size[1]}")
                              + markdown_table(rows, EFFECT_COLUMNS))
            print(out / "effects.csv")
        if "draws" in studies:
            dsize = (512, 512) if not args.quick else size
            rows = draws_study(dsize, repeats, args.warmup, out)
            write_csv(rows, out / "draws.csv", DRAW_COLUMNS)
            atomic_write_text(out / "draws.md", header.replace(f"{size[0]}x{size[1]}", f"{dsize[0]}x{dsize[1]}")
                              + markdown_table(rows, DRAW_COLUMNS))
            print(out / "draws.csv")
    if "memory" in studies:
        from vkd20.report.robustness import MEMORY_COLUMNS, memory_study, plot_memory

        msize = (64, 64)
        frames, warmup = (100, 60) if args.quick else (500, 250)
        rows = memory_study(msize, frames, warmup)
        write_csv(rows, out / "memory.csv", MEMORY_COLUMNS)
        last = rows[-1]
        atomic_write_text(out / "memory.md", f"Full scene at {msize[0]}x{msize[1]} on {device}, one Renderer, the "
                          f"camera orbiting; after a {warmup}-frame warm-up orbit the RSS grew "
                          f"{last['growth_mb']:.2f} MB over {last['frame']} frames.\n\n"
                          + markdown_table(rows[:: max(1, len(rows) // 10)] + [last], MEMORY_COLUMNS))
        plot_memory(rows, out / "memory.png", f"RSS of one Renderer, full scene {msize[0]}x{msize[1]}, {device}")
        print(out / "memory.csv")
    if "convergence" in studies:
        from vkd20.report.convergence import COLUMNS as CONV_COLUMNS
        from vkd20.report.convergence import convergence_study

        csize = (256, 256) if args.quick else (800, 800)
        rows, cameras, facts = convergence_study(csize, 2 if args.quick else 5)
        write_csv(rows, out / "convergence.csv", CONV_COLUMNS)
        write_csv(cameras, out / "convergence-cameras.csv", ["distance", "triangles", "patches_drawn", "gpu_ms"])
        atomic_write_text(out / "convergence.md", f"{csize[0]}x{csize[1]}, 4x MSAA (the close-up 1x), on {device}.\n\n"
                          + "".join(f"- {k}: {v:.5f}\n" for k, v in facts.items()) + "\n"
                          + markdown_table(rows, CONV_COLUMNS) + "\nThe default scene's triangles by camera "
                          "distance (orbit 25, 20):\n\n"
                          + markdown_table(cameras, ["distance", "triangles", "patches_drawn", "gpu_ms"]))
        print(out / "convergence.csv")
    if "overhead" in studies:
        from vkd20.report.overhead import COLUMNS as OVH_COLUMNS
        from vkd20.report.overhead import overhead_study

        rows = overhead_study(((256, 256),) if args.quick else ((512, 512), (800, 800)), 3 if args.quick else 9)
        write_csv(rows, out / "overhead.csv", OVH_COLUMNS)
        atomic_write_text(out / "overhead.md", f"One Renderer on {device}, medians after warm-up.\n\n"
                          + markdown_table(rows, OVH_COLUMNS))
        print(out / "overhead.csv")
    if "search" in studies:
        from vkd20.report.search import COLUMNS as SEARCH_COLUMNS
        from vkd20.report.search import plot as plot_search
        from vkd20.report.search import search_study

        ssize = (128, 128) if args.quick else (800, 800)
        rows, md = search_study(ssize, 2 if args.quick else 3, quick=args.quick)
        write_csv(rows, out / "search.csv", SEARCH_COLUMNS)
        atomic_write_text(out / "search.md", md)
        plot_search(rows, out / "search.png", f"joint search, full scene {ssize[0]}x{ssize[1]}, {device}")
        print(out / "search.csv")
    if "gl" in studies:
        from vkd20.report.gl import COLUMNS as GL_COLUMNS
        from vkd20.report.gl import LIMIT_COLUMNS, gl_study, limits

        gsize = size if args.quick else (800, 800)
        rows = gl_study(gsize, repeats, args.warmup, 1 if args.quick else 3)
        write_csv(rows, out / "gl.csv", GL_COLUMNS)
        atomic_write_text(out / "gl.md", f"Vulkan (lavapipe) and OpenGL (llvmpipe) on {device}, {gsize[0]}x{gsize[1]}, "
                          "8-bit path; call = one render() of a long-lived renderer, process = the whole CLI "
                          "command. Generated by `bench --study gl`.\n\n" + markdown_table(rows, GL_COLUMNS))
        write_csv(limits(), out / "limits.csv", LIMIT_COLUMNS)
        print(out / "gl.csv")
    if "profile" in studies:
        from vkd20.report.profile import COLUMNS as PROFILE_COLUMNS
        from vkd20.report.profile import PROCESS_COLUMNS, process_study, profile_study

        rows = profile_study(1 if args.quick else 5)
        write_csv(rows, out / "profile.csv", PROFILE_COLUMNS)
        procs = process_study(1 if args.quick else 7)
        write_csv(procs, out / "processes.csv", PROCESS_COLUMNS)
        atomic_write_text(out / "profile.md", f"`python -m vkd20 render --profile` (the default scene, 800x800) on "
                          f"{device}, Mesa's shader cache and vkd20's disk cache warm (the memory rows are MB)."
                          "\n\n" + markdown_table(rows, PROFILE_COLUMNS) + "\nWhole `render` processes, "
                          "alternated round by round:\n\n" + markdown_table(procs, PROCESS_COLUMNS))
        print(out / "profile.csv")
    if "mesh" in studies:
        from vkd20.report.robustness import MESH_COLUMNS, mesh_study

        rows = mesh_study(out, 1 if args.quick else 3)
        write_csv(rows, out / "mesh.csv", MESH_COLUMNS)
        atomic_write_text(out / "mesh.md", f"Whole `python -m vkd20 render` processes on {device}.\n\n"
                          + markdown_table(rows, MESH_COLUMNS))
        print(out / "mesh.csv")
    return 0

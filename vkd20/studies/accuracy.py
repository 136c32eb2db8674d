"""`bench --study accuracy` (the default): every quality knob swept one at a time from the default scene,
plus small grids where knobs interact; each configuration timed on the 8-bit path of `render -o x.png` (GPU
timestamps and the whole render() call, medians after warm-up; the float path's GPU time beside them) and
compared with the converged reference (HIGHEST, 2x2 supersampled): FLIP (main metric), PSNR, and for
displacement the mean depth error. Writes CSV, a markdown table and a plot."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from vkd20.errors import RenderError
from vkd20.scene.schema import load_scene, with_overrides
from vkd20.studies.common import (
    LAB,
    RELIEF,
    StudyRun,
    Timing,
    converged,
    depth_error,
    depth_reference,
    flip_error,
    markdown_table,
    moves,
    progress,
    psnr,
    reference,
    reference_budget,
    resize,
    srgb,
)
from vkd20.studies.search import front


@dataclass(frozen=True)
class Config:
    knob: str
    setting: str
    changes: tuple[tuple[str, object], ...] = ()
    scale: float = 1.0      # render at scale x size, resample to size (the resolution knob)


def configs(knobs: tuple[str, ...], levels: tuple[float, ...], quick: bool) -> list[Config]:
    """The default, then each knob's settings in the order of KNOBS."""
    return [Config("default", "default"), *_relief_configs(knobs, levels, quick), *_image_configs(knobs, quick)]


def _relief_configs(knobs: tuple[str, ...], levels: tuple[float, ...], quick: bool) -> list[Config]:
    """The relief technique and displacement's own knobs."""
    out: list[Config] = []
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
    return out


def _image_configs(knobs: tuple[str, ...], quick: bool) -> list[Config]:
    """Anti-aliasing, texture filtering, resolution, and the two grids where knobs interact."""
    out: list[Config] = []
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
        out += [Config("grid-tess", f"inner {i} outer {o}",
                       (*LAB, ("displacement.inner", i), ("displacement.outer", o))) for i in grid for o in grid]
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
    return front(rows, "gpu_ms_median", "flip_mean")


def accuracy_study(renderer, base, cfgs: list[Config], size: tuple[int, int], repeats: int, warmup: int) -> list[dict]:
    with reference_budget():
        return _accuracy_study(renderer, base, cfgs, size, repeats, warmup)


def _accuracy_study(renderer, base, cfgs: list[Config], size: tuple[int, int], repeats: int,
                    warmup: int) -> list[dict]:
    w, h = size
    best = converged(base)
    ref = reference(renderer, base, size)
    ref_depth = depth_reference(renderer, best, size)
    # Configurations that resolve to the same scene (the default reached from several knobs) are measured
    # once, so identical settings report identical numbers.
    scenes = [with_overrides(base, size=[max(1, round(w * c.scale)), max(1, round(h * c.scale))], **dict(c.changes))
              for c in cfgs]
    unique = list(dict.fromkeys(scenes))
    timings, last = _timed_rounds(renderer, unique, {sc: cfgs[scenes.index(sc)] for sc in unique}, warmup, repeats)
    rows = []
    for cfg, scene in zip(cfgs, scenes, strict=True):
        result = last[scene]
        if tuple(scene.size) == (w, h):
            test = result.rgba8[..., :3].astype(np.float32) / 255.0      # the pixels the PNG gets
        else:
            test = srgb(resize(result.image, w, h))
        row = {"knob": cfg.knob, "setting": cfg.setting, **timings[scene].row(), "flip_mean": flip_error(ref, test),
               "psnr_db": psnr(ref, test), "depth_err_mean": "",
               "triangles": result.sidecar["pipeline_statistics"]["clipping_invocations"],
               "is_default": cfg.knob == "default"}
        if moves(scene):
            row["depth_err_mean"] = depth_error(renderer, scene, ref_depth, size, base.camera.far - base.camera.near)
        rows.append(row)
    _mark_fronts(rows, [i for i, sc in enumerate(scenes) if sc.has("displacement")])
    return rows




def _timed_rounds(renderer, scenes: list, cfg_of: dict, warmup: int, repeats: int) -> tuple[dict, dict]:
    """Every scene once per round (so drift on a busy machine hits all alike), timed on the path users run
    (`render -o x.png`: the 8-bit sRGB target), with the float path's GPU time of the same frame beside it.
    The timed call is the second in a row: a user's steady state, not the uploads and target changes that
    switching between configurations costs here. Returns (Timing per scene, last result per scene)."""
    timings = {sc: Timing() for sc in scenes}
    last = {}
    for rnd in progress(range(warmup + repeats), "accuracy rounds"):
        for sc in scenes:
            try:
                renderer.render(sc, precision="8bit")          # settles the caches for this scene
                if rnd >= warmup:
                    last[sc] = timings[sc].timed(renderer, sc, "8bit")
                timings[sc].gpu_ms_float.append(renderer.render(sc).sidecar["timings"]["gpu_ms"])
            except RenderError as exc:
                cfg = cfg_of[sc]
                raise RenderError(f"{cfg.knob} = {cfg.setting}: {exc}") from exc
    for t in timings.values():
        del t.gpu_ms_float[:warmup]
    return timings, last


def _mark_fronts(rows: list[dict], displacing: list[int]) -> None:
    """The Pareto front of all rows, and the one among the configurations that displace (real geometry:
    right at every view, where the per-pixel techniques are only right while the relief stays inside the
    silhouette)."""
    everything = pareto_front(rows)
    disp_front = {displacing[j] for j in pareto_front([rows[i] for i in displacing])}
    for i, r in enumerate(rows):
        r["pareto"] = i in everything
        r["pareto_displacement"] = i in disp_front if i in displacing else ""


def plot(rows: list[dict], path: Path, title: str) -> None:
    """Every configuration as a small marker coloured by knob; the front joined and labelled (only the
    front, placed so that no two labels overlap)."""
    import matplotlib

    from vkd20.studies.plots import figure, label_points, save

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


def run(ctx: StudyRun) -> None:
    base = load_scene(ctx.scene)
    rows = accuracy_study(ctx.renderer, base, configs(ctx.knobs, ctx.levels, ctx.quick), ctx.size, ctx.repeats,
                          ctx.warmup)
    ctx.write("accuracy", rows, COLUMNS, ctx.header() + markdown_table(rows, COLUMNS))
    plot(rows, ctx.out / "accuracy.png", f"vkd20 accuracy vs time ({ctx.scene}, {ctx.size[0]}x{ctx.size[1]})")

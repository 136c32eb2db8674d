"""`bench --study search`: a joint grid over the knobs that matter, timed on the path users run.

Every configuration is rendered at 800x800 on the 8-bit sRGB path of `render -o x.png` and compared
with the converged reference (studies.common.HIGHEST) by FLIP. Timings are GPU timestamps and whole `render()`
calls (the second call in a row: a user's steady state, not the uploads of switching configuration),
medians over interleaved rounds after a warm-up; the float path's GPU time is a second column.

The Pareto front uses plain dominance on the medians -- b dominates a when b is no slower and no worse
and strictly better in one of the two -- which is a strict partial order (transitive), so the
non-dominated set is well defined. Noise is handled by the rounds and checked by running the whole
study twice: the markdown lists every configuration whose membership changed between the runs.
"""

from __future__ import annotations

import itertools
import statistics
import time

from vkd20.renderer import Renderer
from vkd20.scene.schema import load_scene, with_overrides
from vkd20.studies.common import StudyRun, flip_error, markdown_table, reference, reference_budget, srgb

COLUMNS = ["config", "gpu_ms", "call_ms", "gpu_ms_float", "flip", "triangles", "pareto_run1", "pareto_run2",
           "gpu_ms_run2", "flip_run2"]
BUDGETS_MS = (50, 100, 200, 400)


def grid(quick: bool) -> list[tuple[str, dict]]:
    """(name, scene changes) for the joint search around the tessellated scene (its displacement's knobs), the
    relief mesh and the ray-cast relief, and the flat die without relief: the floor every relief adds to."""
    out = [(f"flat die (no relief) {samples}x", {"effects": ["texture", "envmap"], "samples": samples})
           for samples in (1, 4)]
    adaptive = {"displacement.levels": "adaptive", "displacement.patches_per_draw": 64}
    subs, ppss = ((8, 16), (2, 4, 8)) if not quick else ((16,), (4, 8))
    for sub, pps, normals, samples, mip in itertools.product(subs, ppss, ("pixel", "vertex"), (1, 4),
                                                             ("none", "linear")):
        out.append((f"adaptive sub{sub} pps{pps} {normals} {samples}x mip-{mip}",
                    {**adaptive, "displacement.subdivide": sub, "displacement.pixels_per_segment": float(pps),
                     "displacement.normals": normals, "samples": samples, "sampler.mipmap": mip}))
    fixed = {"displacement.levels": "fixed", "displacement.subdivide": 1, "displacement.outer": 1,
             "displacement.patches_per_draw": 1}
    for inner, normals, samples in itertools.product((16, 64) if quick else (16, 32, 64), ("pixel", "vertex"),
                                                     (1, 4)):
        out.append((f"fixed {inner}/1 {normals} {samples}x",
                    {**fixed, "displacement.inner": float(inner), "displacement.normals": normals,
                     "samples": samples}))
    mesh = {"effects": ["texture", "envmap", "meshrelief"]}
    for pps, normals, samples in itertools.product((3, 8) if quick else (2, 3, 4, 8), ("pixel", "vertex"), (1, 4)):
        out.append((f"relief mesh pps{pps} {normals} {samples}x",
                    {**mesh, "meshrelief.pixels_per_segment": float(pps), "meshrelief.normals": normals,
                     "samples": samples}))
    pixel = {"effects": ["texture", "envmap", "pixelrelief"]}
    for start, steps, samples, mip in itertools.product((3,) if quick else (0, 3, 6), (32, 96) if quick else
                                                        (16, 32, 96), (1, 4), ("none", "linear")):
        out.append((f"pixel relief start{start} steps{steps} {samples}x mip-{mip}",
                    {**pixel, "pixelrelief.start_level": start, "pixelrelief.max_steps": steps, "samples": samples,
                     "sampler.mipmap": mip}))
    return out


def dominates(b: dict, a: dict, t: str = "gpu_ms", e: str = "flip") -> bool:
    return b[t] <= a[t] and b[e] <= a[e] and (b[t] < a[t] or b[e] < a[e])


def front(rows: list[dict], t: str = "gpu_ms", e: str = "flip") -> set[int]:
    return {i for i, a in enumerate(rows) if not any(dominates(b, a, t, e) for j, b in enumerate(rows) if j != i)}


def _run(renderer, base, cfgs, ref, rounds: int) -> list[dict]:
    scenes = [with_overrides(base, **ch) for _, ch in cfgs]
    for s in scenes:                                     # warm-up: compile, uploads
        renderer.render(s, precision="8bit")
        renderer.render(s)
    gpu = [[] for _ in scenes]
    call = [[] for _ in scenes]
    gpu_f = [[] for _ in scenes]
    last = [None] * len(scenes)
    for _ in range(rounds):                              # interleaved: drift hits every configuration alike
        for i, s in enumerate(scenes):
            renderer.render(s, precision="8bit")         # the timed call is the second in a row: steady state
            t = time.perf_counter()
            res = renderer.render(s, precision="8bit")
            call[i].append((time.perf_counter() - t) * 1e3)
            gpu[i].append(res.sidecar["timings"]["gpu_ms"])
            gpu_f[i].append(renderer.render(s).sidecar["timings"]["gpu_ms"])
            last[i] = res
    rows = []
    for (name, _), res, g, c, gf in zip(cfgs, last, gpu, call, gpu_f, strict=True):
        rows.append({"config": name, "gpu_ms": statistics.median(g), "call_ms": statistics.median(c),
                     "gpu_ms_float": statistics.median(gf), "flip": flip_error(ref, srgb(res.image)),
                     "triangles": res.sidecar["pipeline_statistics"]["clipping_invocations"]})
    return rows


def search_study(size=(800, 800), rounds: int = 3, quick: bool = False) -> tuple[list[dict], str]:
    cfgs = grid(quick)
    with reference_budget():      # the references alone need more triangles
        with Renderer() as r:
            base = with_overrides(load_scene("tessellated"), size=list(size))
            ref = reference(r, base, size)
            run1 = _run(r, base, cfgs, ref, rounds)
            run2 = _run(r, base, cfgs, ref, rounds)
    f1, f2 = front(run1), front(run2)
    rows = []
    for i, (a, b) in enumerate(zip(run1, run2, strict=True)):
        rows.append({**a, "pareto_run1": i in f1, "pareto_run2": i in f2, "gpu_ms_run2": b["gpu_ms"],
                     "flip_run2": b["flip"]})
    rows.sort(key=lambda r: r["gpu_ms"])
    return rows, _markdown(rows, size)


def _markdown(rows: list[dict], size) -> str:
    lines = [f"Joint search, the die at {size[0]}x{size[1]} (8-bit path), {len(rows)} configurations, "
             "against the converged reference. Generated by `bench --study search`.", "",
             "## The best configuration for each GPU-time budget (run 1; run 2 in brackets)", "",
             "| budget | configuration | GPU ms | whole call ms | FLIP |", "|---|---|---|---|---|"]
    for budget in BUDGETS_MS:
        fits = [r for r in rows if r["gpu_ms"] <= budget]
        if not fits:
            lines.append(f"| {budget} ms | nothing fits | | | |")
            continue
        best = min(fits, key=lambda r: r["flip"])
        lines.append(f"| {budget} ms | {best['config']} | {best['gpu_ms']:.1f} ({best['gpu_ms_run2']:.1f}) | "
                     f"{best['call_ms']:.1f} | {best['flip']:.4f} ({best['flip_run2']:.4f}) |")
    changed = [r["config"] for r in rows if r["pareto_run1"] != r["pareto_run2"]]
    on = [r for r in rows if r["pareto_run1"]]
    lines += ["", f"Pareto front (plain dominance on medians, a transitive rule): {len(on)} configurations in "
              f"run 1, {sum(r['pareto_run2'] for r in rows)} in run 2; membership changed for "
              f"{len(changed)}: {', '.join(changed) if changed else 'none'}.", "",
              markdown_table(rows, COLUMNS)]
    return "\n".join(lines) + "\n"


def plot(rows: list[dict], path, title: str) -> None:
    """All configurations grey, the front in colour and labelled (only the front: no overprinting)."""
    from vkd20.studies.plots import figure, label_points, save

    fig, ax = figure(9, 5.5)
    ax.scatter([r["gpu_ms"] for r in rows], [r["flip"] for r in rows], s=14, color="0.7", label="configuration")
    on = sorted((r for r in rows if r["pareto_run1"]), key=lambda r: r["gpu_ms"])
    ax.plot([r["gpu_ms"] for r in on], [r["flip"] for r in on], "-o", color="C3", ms=5, label="Pareto front")
    ax.set_xscale("log")
    ax.set_yscale("log")
    label_points(ax, [(r["gpu_ms"], r["flip"]) for r in on], [r["config"] for r in on])
    ax.set_xlabel("GPU ms per frame (8-bit path, median)")
    ax.set_ylabel("FLIP against the converged surface")
    save(fig, ax, path, title)


def run(ctx: StudyRun) -> None:
    size = (128, 128) if ctx.quick else (800, 800)
    rows, md = search_study(size, 2 if ctx.quick else 3, quick=ctx.quick)
    ctx.write("search", rows, COLUMNS, md)
    plot(rows, ctx.out / "search.png", f"joint search, full scene {size[0]}x{size[1]}, {ctx.device}")

"""`bench --study batch`: a folder of models as a user renders it. 200 jobs (20 models x 10 views, 256x256,
1 sample; the checkout's vendored public models and generated ones) through: a shell loop of `vkd20 render`
processes; one process rendering them in turn with one Renderer; `vkd20 batch` on the local pool with the
cores divided between workers and llvmpipe's threads in each way; a Dask LocalCluster. Each case one whole
process, timed from start to exit; the shell loop once, the others in 3 rounds alternated (medians: this
machine's speed drifts between processes); jobs/s against the shell loop and the one process. And the
batch's own time per job (the time a worker waited for its next job, over the job's time), and a worker's
memory over 500 jobs (RSS from each record)."""

from __future__ import annotations

import json
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from vkd20.studies.common import StudyRun, markdown_table

COLUMNS = ["case", "workers", "threads", "jobs", "seconds", "jobs_per_second", "over_shell_loop",
           "over_one_process", "batch_overhead_median", "batch_overhead_p90"]
MEMORY_COLUMNS = ["jobs", "rss_mb", "growth_since_50_mb", "growth_since_first_pass_mb", "held_mb",
                  "unheld_growth_since_50_mb"]
VIEWS = 10
SIZE = "256x256"
ROOT = Path(__file__).resolve().parents[2]
_IN_TURN = """
import json, sys
from pathlib import Path
from vkd20.batch.execute import execute
from vkd20.batch.jobs import Job
from vkd20.renderer import Renderer
jobs = [Job(**j) for j in json.loads(Path(sys.argv[1]).read_text())]
with Renderer() as r:
    for j in jobs:
        rec = execute(j, Path(sys.argv[2]), "in-turn", r)
        assert rec["status"] == "done", rec
"""


def models(folder: Path, count: int = 20) -> list[Path]:
    """The checkout's vendored public models (tests/models), then generated ones, `count` in all."""
    from vkd20.assets import samples
    from vkd20.model.gltf import write_gltf
    from vkd20.model.mesh import d20, refine
    from vkd20.model.obj import write_obj

    vendored = sorted(p for p in (ROOT / "tests" / "models").glob("*") if p.suffix.lower() in (".glb", ".gltf", ".obj"))
    made = []
    generated = {"d20.glb": lambda p: write_gltf(d20(), p), "d20.obj": lambda p: write_obj(d20(), p),
                 "sphere.glb": lambda p: write_gltf(samples.sphere(), p),
                 "sphere.obj": lambda p: write_obj(samples.sphere(16, 32), p),
                 "quad.gltf": lambda p: write_gltf(samples.orientation_quad(), p),
                 "mirror.glb": lambda p: write_gltf(samples.mirror_quads(), p),
                 "d20-refined.glb": lambda p: write_gltf(refine(d20(), 4), p),
                 "sphere-fine.glb": lambda p: write_gltf(samples.sphere(64, 128), p)}
    for name, make in generated.items():
        make(folder / name)
        made.append(folder / name)
    return (vendored + made)[:count]


def manifest(folder: Path, paths: list[Path], views: int = VIEWS) -> tuple[Path, list[dict]]:
    jobs = [{"model": str(p), "camera": f"{360 * v / views:g},20,3.8", "size": SIZE, "samples": 1,
             "output": f"{p.stem}-{p.suffix[1:]}/{v}.png"} for p in paths for v in range(views)]
    path = folder / "jobs.jsonl"
    path.write_text("".join(json.dumps(j) + "\n" for j in jobs))
    return path, jobs


def _timed(argv: list[str], env_extra: dict | None = None) -> float:
    import os

    env = {**os.environ, **(env_extra or {})}
    t = time.perf_counter()
    subprocess.run(argv, check=True, capture_output=True, env=env, timeout=3600)
    return time.perf_counter() - t


def _on_running_cluster(py: list[str], man: Path, out: Path, cores: int) -> float:
    """`vkd20 batch --scheduler` against a LocalCluster started (and its workers' Python ready) before the
    clock starts, as a cluster that is kept running is; a fresh one each round, so no model is warm in it."""
    import distributed

    with distributed.LocalCluster(n_workers=cores, threads_per_worker=1, processes=True, dashboard_address=None,
                                  silence_logs=40, env={"LP_NUM_THREADS": "1"}) as cluster:
        return _timed([*py, "batch", str(man), "-o", str(out), "--force", "--scheduler", cluster.scheduler_address])


def _overheads(out: Path) -> tuple[float, float]:
    """The batch's own time per job over the job's: the time its worker waited for it (each worker's first
    job left out: that wait is the batch's start), median and 90th percentile."""
    recs = [json.loads(line) for line in (out / "report.jsonl").read_text().splitlines()]
    fr = sorted(r["wait_s"] / r["job_s"] for r in recs if "wait_s" in r)
    return (statistics.median(fr), fr[int(0.9 * (len(fr) - 1))]) if fr else (float("nan"), float("nan"))


def batch_study(tmp: Path, quick: bool) -> tuple[list[dict], list[dict]]:
    from vkd20.batch.jobs import manifest_jobs
    from vkd20.batch.pool import usable_cores

    paths = models(tmp, 4 if quick else 20)
    man, entries = manifest(tmp, paths, 2 if quick else VIEWS)
    jobs = manifest_jobs(man, [])
    n, cores = len(jobs), usable_cores()
    py = [sys.executable, "-m", "vkd20"]
    rows = []
    # the shell loop: one process per job
    t = time.perf_counter()
    for e in entries:
        subprocess.run([*py, "render", e["model"], "--camera", e["camera"], "--size", SIZE, "--samples", "1",
                        "-o", str(tmp / "loop.png")], check=True, capture_output=True, timeout=600)
    loop_s = time.perf_counter() - t
    rows.append({"case": "shell loop of vkd20 render", "workers": 1, "threads": cores, "jobs": n, "seconds": loop_s})
    spec = tmp / "jobs.json"
    spec.write_text(json.dumps([{"name": j.name, "argv": list(j.argv), "output": j.output, "model": j.model}
                                for j in jobs]))
    splits = [(cores, 1), (1, cores)] + ([(cores, 2)] if cores > 1 else [])
    cases = {"one process, one Renderer, in turn": ((1, cores), lambda out: [sys.executable, "-c", _IN_TURN,
                                                                             str(spec), str(out)])}
    for workers, threads in splits:
        cases[f"batch, local pool {workers}x{threads}"] = ((workers, threads), lambda out, w=workers, t=threads: [
            *py, "batch", str(man), "-o", str(out), "--force", "--workers", str(w), "--threads", str(t)])
    cases[f"batch, Dask LocalCluster of {cores}"] = ((cores, 1), lambda out: [
        *py, "batch", str(man), "-o", str(out), "--force", "--cluster", f"local:{cores}"])
    running = f"batch, Dask scheduler already running ({cores} workers)"
    cases[running] = ((cores, 1), None)
    times: dict[str, list[float]] = {c: [] for c in cases}
    for _ in range(1 if quick else 5):              # rounds, the cases alternated: this machine's speed drifts
        for case, (_, argv) in cases.items():
            out = tmp / case.replace(" ", "-").replace(",", "").replace("(", "").replace(")", "")
            if argv is None:
                times[case].append(_on_running_cluster(py, man, out, cores))
            else:
                times[case].append(_timed(argv(out)))
    for case, ((workers, threads), _) in cases.items():
        row = {"case": case, "workers": workers, "threads": threads, "jobs": n,
               "seconds": statistics.median(times[case])}
        if "local pool" in case:
            row["batch_overhead_median"], row["batch_overhead_p90"] = _overheads(
                tmp / case.replace(" ", "-").replace(",", "").replace("(", "").replace(")", ""))
        rows.append(row)
    one_s = rows[1]["seconds"]
    for r in rows:
        r["jobs_per_second"] = n / r["seconds"]
        r["over_shell_loop"] = loop_s / r["seconds"]
        r["over_one_process"] = one_s / r["seconds"]
    return rows, memory_rows(tmp, jobs, 100 if quick else 500)


def memory_rows(tmp: Path, jobs, count: int) -> list[dict]:
    """One worker, `count` jobs (the set repeated, each a new output): its RSS after each job, its growth since job
    50 and since the first pass over the set (every model seen once: its caches filled), what its renderer's
    bounded caches hold, and the growth since job 50 that they do not hold."""
    import dataclasses

    import vkd20.batch as batch

    many = [dataclasses.replace(jobs[i % len(jobs)], name=f"m{i}.png", output=f"m{i}.png") for i in range(count)]
    records = list(batch.run(many, tmp / "memory", workers=1, report=False))
    rss, held = [r["rss_mb"] for r in records], [r["held_mb"] for r in records]
    at50, pass1 = min(49, len(rss) - 1), min(len(jobs), len(rss)) - 1
    # unheld: the growth the renderer's bounded caches do not account for (a leak would show here)
    return [{"jobs": k, "rss_mb": rss[k - 1], "growth_since_50_mb": rss[k - 1] - rss[at50],
             "growth_since_first_pass_mb": rss[k - 1] - rss[pass1] if k >= len(jobs) else "", "held_mb": held[k - 1],
             "unheld_growth_since_50_mb": (rss[k - 1] - held[k - 1]) - (rss[at50] - held[at50])}
            for k in (1, 10, 50, 100, 200, 300, 400, 500) if k <= len(rss)]


def run(ctx: StudyRun) -> None:
    with tempfile.TemporaryDirectory() as tmp:
        rows, memory = batch_study(Path(tmp), ctx.quick)
    ctx.write("batch", rows, COLUMNS, f"Whole processes on {ctx.device}, one after the other.\n\n"
              + markdown_table(rows, COLUMNS))
    ctx.write("batch-memory", memory, MEMORY_COLUMNS, markdown_table(memory, MEMORY_COLUMNS))

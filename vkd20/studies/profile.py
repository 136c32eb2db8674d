"""`bench --study profile`: where a whole `python -m vkd20 render` process spends its time (the phases of
`render --profile`), medians of runs after one untimed run that fills Mesa's shader disk cache."""

from __future__ import annotations

import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from vkd20.studies.common import StudyRun, markdown_table, write_csv

COLUMNS = ["phase", "ms_median", "ms_min", "runs"]


def profile_study(runs: int = 3, scene: str = "full") -> list[dict]:
    phases: dict[str, list[float]] = {}
    with tempfile.TemporaryDirectory() as d:
        cmd = [sys.executable, "-m", "vkd20", "render", "--scene", scene, "--profile", "-o", str(Path(d) / "x.png")]
        for k in range(runs + 1):
            p = subprocess.run(cmd, check=True, capture_output=True, text=True)
            if not k:
                continue
            unit = "ms"
            for line in p.stderr.splitlines()[1:]:          # after the header: "phase ... ms"
                name, _, value = line.rpartition(" ")
                if name.strip() == "memory":                # the memory section: "memory ... MB"
                    unit = "MB"
                    continue
                phases.setdefault(f"{name.strip()} (MB)" if unit == "MB" else name.strip(), []).append(float(value))
    return [{"phase": name, "ms_median": statistics.median(v), "ms_min": min(v), "runs": len(v)}
            for name, v in phases.items()]     # the memory rows' "ms" columns hold MB (named in the phase)


# Whole processes, alternated run by run so that a slow moment of the machine hits every kind alike.
PROCESS_COLUMNS = ["process", "api", "disk_cache", "wall_s_median", "wall_s_min", "peak_rss_mb_median",
                   "over_bare_die", "runs"]      # over_bare_die: the median of the ratios within a round
PROCESSES = (   # (name, api, render flags, disk cache on)
    ("bare die (--effects none)", "vulkan", ["--effects", "none"], True),
    ("default (full)", "vulkan", [], True),
    ("default (full), VKD20_CACHE=0", "vulkan", [], False),
    ("bare die (--effects none)", "gl", ["--effects", "none", "--api", "gl"], True),
    ("default (full)", "gl", ["--api", "gl"], True),
)


# `python -m vkd20 ARGS`, reporting the process's own peak RSS at exit into the file $VKD20_HWM_FILE (the
# rusage of a child counts the parent's memory at fork: a benchmark's RSS would be every child's).
_REPORTING = ("import atexit, os, runpy, sys\n"
              "from vkd20.progress import peak_rss_mb\n"
              "atexit.register(lambda: open(os.environ['VKD20_HWM_FILE'], 'w').write(str(peak_rss_mb())))\n"
              "sys.argv[0] = 'vkd20'\n"
              "runpy.run_module('vkd20', run_name='__main__')\n")


def _run_measured(cmd: list[str], env: dict) -> tuple[float, float]:
    """Wall seconds and peak RSS (MB) of one `python -m vkd20 ...` process (cmd[3:] are its arguments)."""
    with tempfile.TemporaryDirectory() as d:
        hwm = Path(d) / "hwm"
        argv = [cmd[0], "-c", _REPORTING, *cmd[3:]]
        t = time.perf_counter()
        p = subprocess.run(argv, env={**env, "VKD20_HWM_FILE": str(hwm)}, stdout=subprocess.DEVNULL,
                           stderr=subprocess.PIPE)
        wall = time.perf_counter() - t
        if p.returncode != 0:
            raise RuntimeError(f"{' '.join(cmd)} failed ({p.returncode}): {p.stderr.decode()[-300:]}")
        return wall, float(hwm.read_text())


def process_study(runs: int = 5, with_gl: bool = True) -> list[dict]:
    """Each process once untimed (Mesa's shader cache and vkd20's disk cache filled), then `runs` rounds."""
    kinds = [k for k in PROCESSES if with_gl or k[1] != "gl"]
    samples: dict[int, list[tuple[float, float]]] = {i: [] for i in range(len(kinds))}
    with tempfile.TemporaryDirectory() as d:
        cache = Path(d) / "cache"
        for rnd in range(runs + 1):
            for i, (_, _, flags, cached) in enumerate(kinds):
                env = dict(os.environ, VKD20_CACHE_DIR=str(cache), VKD20_CACHE="1" if cached else "0")
                cmd = [sys.executable, "-m", "vkd20", "render", *flags, "-o", str(Path(d) / f"p{i}.png")]
                wall, rss = _run_measured(cmd, env)
                if rnd:
                    samples[i].append((wall, rss))
    rows = []
    for i, (name, api, _, cached) in enumerate(kinds):
        walls, rss = [s[0] for s in samples[i]], [s[1] for s in samples[i]]
        rows.append({"process": name, "api": api, "disk_cache": "on" if cached else "off",
                     "wall_s_median": round(statistics.median(walls), 3), "wall_s_min": round(min(walls), 3),
                     "peak_rss_mb_median": round(statistics.median(rss), 1), "runs": len(walls)})
    # The ratio to the bare die of the same API within each round, then its median: a slow moment of this
    # shared machine (which moves whole processes by +-20 %) slows a round's processes alike.
    for i, (_, api, _, _) in enumerate(kinds):
        bare = next(j for j, k in enumerate(kinds) if k[1] == api and k[0].startswith("bare"))
        rows[i]["over_bare_die"] = round(statistics.median(
            a[0] / b[0] for a, b in zip(samples[i], samples[bare], strict=True)), 2)
    return rows


def run(ctx: StudyRun) -> None:
    rows = profile_study(1 if ctx.quick else 5)
    procs = process_study(1 if ctx.quick else 15)
    write_csv(procs, ctx.out / "processes.csv", PROCESS_COLUMNS)
    ctx.write("profile", rows, COLUMNS, f"`python -m vkd20 render --profile` (the default scene, 800x800) on "
              f"{ctx.device}, Mesa's shader cache and vkd20's disk cache warm (the memory rows are MB).\n\n"
              + markdown_table(rows, COLUMNS) + "\nWhole `render` processes, alternated round by round "
              "(over_bare_die: the median of each round's ratio to the bare die of the same API):\n\n"
              + markdown_table(procs, PROCESS_COLUMNS))

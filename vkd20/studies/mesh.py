"""`bench --study mesh`: a million triangles. An indexed OBJ of 1.3 M triangles (the d20 split 8 times),
rendered texture-only by the CLI in a fresh process (the whole process timed: interpreter, parse, tangents,
upload, frame, PNG), and the full scene on it refused up front by the tessellation budget."""

from __future__ import annotations

import statistics
import subprocess
import sys
import time
from pathlib import Path

from vkd20.model.mesh import d20, subdivide
from vkd20.studies.common import StudyRun, markdown_table, write_indexed_obj

MESH_COLUMNS = ["case", "triangles", "file_mb", "exit_code", "process_s_median", "process_s_min", "runs",
                "message"]


def write_split_d20(path: Path, splits: int = 8) -> int:
    """The d20 split `splits` times (20 * 4^splits triangles) as an indexed OBJ (shared v and vt)."""
    m = d20()
    for _ in range(splits):
        m = subdivide(m)
    return write_indexed_obj(path, m, number="%.7f", decimals=9)


def mesh_study(workdir: Path, repeats: int) -> list[dict]:
    obj = workdir / "d20-1.3M.obj"
    triangles = write_split_d20(obj)
    rows = []
    try:
        cases = [("texture-only 256x256", ["--effects", "texture"]), ("full scene 256x256 (refused)", [])]
        for name, extra in cases:
            times, res = [], None
            for _ in range(repeats):
                t = time.perf_counter()
                res = subprocess.run([sys.executable, "-m", "vkd20", "render", "--set", f"mesh='{obj}'",
                                      "--size", "256x256", "-o", str(workdir / "mesh.png"), *extra],
                                     capture_output=True, text=True, timeout=600)
                times.append(time.perf_counter() - t)
            rows.append({"case": name, "triangles": triangles, "file_mb": obj.stat().st_size / 1e6,
                         "exit_code": res.returncode, "process_s_median": statistics.median(times),
                         "process_s_min": min(times), "runs": repeats,
                         "message": res.stderr.strip().replace("|", "/")[:160]})
    finally:
        obj.unlink(missing_ok=True)
        for p in (workdir / "mesh.png", workdir / "mesh.png.json"):
            p.unlink(missing_ok=True)
    return rows


def run(ctx: StudyRun) -> None:
    rows = mesh_study(ctx.out, 1 if ctx.quick else 3)
    ctx.write("mesh", rows, MESH_COLUMNS, f"Whole `python -m vkd20 render` processes on {ctx.device}.\n\n"
              + markdown_table(rows, MESH_COLUMNS))

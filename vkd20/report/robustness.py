"""`bench --study memory` and `bench --study mesh`: a long-lived Renderer's RSS, and a million triangles.

memory: the full scene on a camera orbiting the die, one Renderer; after one warm-up orbit (pipelines,
uploads, the driver's high-water marks) the RSS of the next frames, sampled every 10 frames.
mesh: an indexed OBJ of 1.3 M triangles (the d20 split 8 times), rendered texture-only by the CLI in a
fresh process (the whole process timed: interpreter, parse, tangents, upload, frame, PNG), and the full
scene on it refused up front by the tessellation budget.
"""

from __future__ import annotations

import os
import statistics
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

MEMORY_COLUMNS = ["frame", "rss_mb", "growth_mb"]
MESH_COLUMNS = ["case", "triangles", "file_mb", "exit_code", "process_s_median", "process_s_min", "runs",
                "message"]


def rss_mb() -> float:
    return int(Path("/proc/self/statm").read_text().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 2**20


def memory_study(size: tuple[int, int], frames: int, warmup: int, step: float = 1.44) -> list[dict]:
    import vkd20
    from vkd20.progress import Progress

    scene = vkd20.load_scene("full").replace(size=size)
    rows = []
    with vkd20.Renderer() as r, Progress("memory", warmup + frames) as progress:
        for i in range(warmup):
            r.render(scene.replace(camera_eye=vkd20.orbit_eye(i * step, 20, 4.0)), precision="8bit")
            progress.step("warm-up")
        base = rss_mb()
        for i in range(frames):
            r.render(scene.replace(camera_eye=vkd20.orbit_eye(i * step, 20, 4.0)), precision="8bit")
            progress.step()
            if i % 10 == 9 or i == frames - 1:
                now = rss_mb()
                rows.append({"frame": i + 1, "rss_mb": now, "growth_mb": now - base})
    return rows


def write_indexed_obj(path: Path, splits: int = 8) -> int:
    """The d20 split `splits` times (20 * 4^splits triangles) as an indexed OBJ (shared v and vt)."""
    from vkd20.mesh import d20, subdivide
    from vkd20.output import atomic_write_text

    m = d20()
    for _ in range(splits):
        m = subdivide(m)
    p, ip = np.unique(np.round(m.positions, 9), axis=0, return_inverse=True)
    uv, iu = np.unique(np.round(m.uvs, 9), axis=0, return_inverse=True)
    corners = np.stack([ip.ravel() + 1, iu.ravel() + 1], axis=1).ravel().tolist()
    atomic_write_text(path, ("v %.7f %.7f %.7f\n" * len(p)) % tuple(p.ravel())
                      + ("vt %.7f %.7f\n" * len(uv)) % tuple(uv.ravel())
                      + ("f %d/%d %d/%d %d/%d\n" * (len(corners) // 6)) % tuple(corners))
    return len(corners) // 6


def mesh_study(workdir: Path, repeats: int) -> list[dict]:
    obj = workdir / "d20-1.3M.obj"
    triangles = write_indexed_obj(obj)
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


def plot_memory(rows: list[dict], path: Path, title: str) -> None:
    from vkd20.report.plots import figure, save

    fig, ax = figure(7, 3.2)
    ax.plot([r["frame"] for r in rows], [r["growth_mb"] for r in rows], marker=".")
    ax.axhline(5.0, color="grey", linestyle="--", linewidth=1, label="5 MB: the promise")
    ax.set_xlabel("frame after the warm-up orbit")
    ax.set_ylabel("RSS growth (MB)")
    ax.set_ylim(min(-0.5, min(r["growth_mb"] for r in rows)), 6)
    save(fig, ax, path, title)

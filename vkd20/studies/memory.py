"""`bench --study memory`: a long-lived Renderer's RSS. The full scene on a camera orbiting the die, one
Renderer; after one warm-up orbit (pipelines, uploads, the driver's high-water marks) the RSS of the next
frames, sampled every 10 frames."""

from __future__ import annotations

import os
from pathlib import Path

import vkd20
from vkd20.progress import Progress
from vkd20.studies.common import StudyRun, markdown_table
from vkd20.studies.plots import figure, save

MEMORY_COLUMNS = ["frame", "rss_mb", "growth_mb"]


def rss_mb() -> float:
    return int(Path("/proc/self/statm").read_text().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 2**20


def memory_study(size: tuple[int, int], frames: int, warmup: int, step: float = 1.44) -> list[dict]:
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


def plot_memory(rows: list[dict], path: Path, title: str) -> None:
    fig, ax = figure(7, 3.2)
    ax.plot([r["frame"] for r in rows], [r["growth_mb"] for r in rows], marker=".")
    ax.axhline(5.0, color="grey", linestyle="--", linewidth=1, label="5 MB: the promise")
    ax.set_xlabel("frame after the warm-up orbit")
    ax.set_ylabel("RSS growth (MB)")
    ax.set_ylim(min(-0.5, min(r["growth_mb"] for r in rows)), 6)
    save(fig, ax, path, title)


def run(ctx: StudyRun) -> None:
    size = (64, 64)
    frames, warmup = (100, 60) if ctx.quick else (500, 250)
    rows = memory_study(size, frames, warmup)
    last = rows[-1]
    ctx.write("memory", rows, MEMORY_COLUMNS, f"Full scene at {size[0]}x{size[1]} on {ctx.device}, one Renderer, "
              f"the camera orbiting; after a {warmup}-frame warm-up orbit the RSS grew {last['growth_mb']:.2f} MB "
              f"over {last['frame']} frames.\n\n"
              + markdown_table(rows[:: max(1, len(rows) // 10)] + [last], MEMORY_COLUMNS))
    plot_memory(rows, ctx.out / "memory.png", f"RSS of one Renderer, full scene {size[0]}x{size[1]}, {ctx.device}")

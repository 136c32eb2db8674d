"""`python -m vkd20 assets`: regenerate (or --check) every generated file in data/."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import numpy as np
from PIL import Image

from vkd20.assets import atlas, cubes
from vkd20.atomic import atomic_write_bytes, png_bytes
from vkd20.progress import Progress
from vkd20.resources import DATA_DIR


def generated() -> dict[str, Callable[[], np.ndarray]]:
    """File name -> array, built lazily in groups (the atlas maps share one distance field)."""
    cache: dict[str, dict[str, np.ndarray]] = {}

    def group(key: str, build: Callable[[], dict[str, np.ndarray]]) -> dict[str, np.ndarray]:
        if key not in cache:
            cache[key] = build()
        return cache[key]

    out: dict[str, Callable[[], np.ndarray]] = {}
    for name in ("numberline_hires.png", "numberline_nmap_hires.png", "numberline_df_inv.png"):
        out[name] = lambda name=name: group("atlas", atlas.build_atlases)[name]
    for face in cubes.FACES:
        out[f"cube-test_{face}.png"] = lambda face=face: group("test", cubes.cube_test_faces)[face]
        out[f"cube-room_{face}.png"] = lambda face=face: group("room", cubes.cube_room_faces)[face]
        out[f"cube-studio_{face}.png"] = lambda face=face: group("studio", cubes.cube_studio_faces)[face]
    return out


def write_all(data_dir: Path = DATA_DIR) -> list[Path]:
    data_dir.mkdir(parents=True, exist_ok=True)
    written = []
    todo = generated()
    with Progress("assets", len(todo)) as progress:
        for name, build in todo.items():
            path = data_dir / name
            atomic_write_bytes(path, png_bytes(build(), compress_level=9))
            written.append(path)
            progress.step(name)
    return written


def check_all(data_dir: Path = DATA_DIR, atol: int = 1, names: list[str] | None = None) -> list[str]:
    """Names of files that are missing or differ from a fresh generation by more than atol per channel.

    A tolerance, not byte equality: libm and SIMD differ in the last bit across CPUs.
    """
    problems = []
    for name, build in generated().items():
        if names is not None and name not in names:
            continue
        path = data_dir / name
        if not path.is_file():
            problems.append(f"{name}: missing")
            continue
        have = np.asarray(Image.open(path)).astype(np.int64)
        want = build().astype(np.int64)
        if have.shape != want.shape:
            problems.append(f"{name}: shape {have.shape} != {want.shape}")
            continue
        tol = atol * (257 if want.dtype == np.uint16 or want.max() > 255 else 1)
        bad = np.abs(have - want) > tol
        if bad.mean() > 1e-4:
            problems.append(f"{name}: {bad.mean():.2%} of values differ by more than {tol}")
    return problems

"""Render results to files: PNG (8-bit sRGB RGB) or NPY (float32 linear RGBA) plus the JSON sidecar.

Both files or neither: each is written to a temporary name in the output folder, then both are renamed
into place; any failure (a full disk, a read-only folder, `ulimit -f`, a signal) removes what it wrote.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from vkd20.atomic import (
    json_text,
    npy_bytes,
    output_folder_is_dir,
    png_bytes,
    remove_quietly,
    temporary_path,
    write_file,
)
from vkd20.errors import RenderError, UserError, show


def output_kind(path: Path) -> str:
    path = Path(path)
    if output_folder_is_dir(path, path):
        raise UserError(f"cannot write {path}: it is a directory (name a file ending in .png or .npy)")
    suffix = path.suffix.lower()
    if suffix not in (".png", ".npy") or not path.stem:
        raise UserError(f"output must end in .png or .npy, got {show(str(path))}")
    if not output_folder_is_dir(path.parent, path):
        raise UserError(f"output folder does not exist: {path.parent}")
    return suffix[1:]


def sidecar_path(path: Path) -> Path:
    return Path(f"{path}.json")


def refuse_inputs_as_output(path: Path, inputs) -> None:
    """-o must not name a file the scene reads (a texture, the mesh): it would be overwritten silently."""
    out = {os.path.realpath(path), os.path.realpath(sidecar_path(path))}
    for p in inputs:
        if os.path.realpath(p) in out:
            raise UserError(f"output {path} is one of the scene's input files ({p}): choose another name")


def write_render(path: Path, result, compress_level: int = 3, timings: dict | None = None) -> None:
    """Image and sidecar, both or neither (see the module docstring). `timings` receives encode_ms and
    write_ms when given."""
    import time

    path = Path(path)
    kind = output_kind(path)
    t0 = time.perf_counter()
    data = (png_bytes(np.ascontiguousarray(result.rgba8[..., :3]), compress_level) if kind == "png"
            else npy_bytes(result.image))
    t1 = time.perf_counter()
    commit_files(path, [(path, data), (sidecar_path(path), json_text(result.sidecar).encode())])
    if timings is not None:
        timings["encode_ms"] = (t1 - t0) * 1e3
        timings["write_ms"] = (time.perf_counter() - t1) * 1e3


def commit_files(path: Path, files: list[tuple[Path, bytes]]) -> None:
    """Every (final name, bytes) written to a temporary beside it, then all renamed into place: all of
    them or none (a failure puts back the files they replace). Errors name `path`."""
    staged: list[tuple[Path, Path]] = []
    backups: dict[Path, Path] = {}       # final -> a hard link to the file it replaces
    committed: list[Path] = []
    try:
        for final, payload in files:
            tmp = temporary_path(final)
            staged.append((tmp, final))
            write_file(tmp, payload)
        for _, final in staged:
            if final.is_file():
                backup = final.with_name(f".{final.name}.old{os.getpid()}")
                try:
                    os.link(final, backup)
                    backups[final] = backup
                except OSError:
                    pass                  # no hard links here: a failed second rename loses the old file
        for tmp, final in staged:
            os.replace(tmp, final)
            committed.append(final)
    except OSError as exc:
        for final in committed:          # the image is in place but its sidecar is not: put the old one back
            if final in backups:
                os.replace(backups.pop(final), final)
            else:
                final.unlink(missing_ok=True)
        raise RenderError(f"cannot write {path}: {exc.strerror or exc}") from None
    finally:
        for leftover in [tmp for tmp, _ in staged] + list(backups.values()):
            remove_quietly(leftover)

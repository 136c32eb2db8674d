"""Render results to files: PNG (8-bit sRGB RGB) or NPY (float32 linear RGBA) plus the JSON sidecar."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from vkd20.errors import UserError
from vkd20.output import atomic_write_bytes, json_text, npy_bytes, png_bytes


def output_kind(path: Path) -> str:
    suffix = Path(path).suffix.lower()
    if suffix not in (".png", ".npy"):
        raise UserError(f"output must end in .png or .npy, got {str(path)!r}")
    if not Path(path).parent.is_dir():
        raise UserError(f"output folder does not exist: {Path(path).parent}")
    return suffix[1:]


def sidecar_path(path: Path) -> Path:
    return Path(f"{path}.json")


def write_render(path: Path, result, compress_level: int = 6) -> None:
    """Image and sidecar, each written to a temporary name and renamed into place."""
    kind = output_kind(path)
    data = (png_bytes(np.ascontiguousarray(result.rgba8[..., :3]), compress_level) if kind == "png"
            else npy_bytes(result.image))
    atomic_write_bytes(path, data)
    atomic_write_bytes(sidecar_path(path), json_text(result.sidecar).encode())

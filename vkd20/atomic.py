"""Atomic writes of PNG, NPY, JSON and text: a failed run never leaves a partial file behind."""

from __future__ import annotations

import io
import json
import math
import os
import zlib
from pathlib import Path

import numpy as np
from PIL import Image


def output_folder_is_dir(folder: Path, out: Path) -> bool:
    """folder.is_dir() for an output `out` inside it. A folder the user may not enter (no x bit on it or
    above it) makes Python 3.11's is_dir raise PermissionError rather than answer: that is the write's own
    failure, "cannot write OUT: Permission denied" (exit 1), as a read-only folder's is."""
    from vkd20.errors import RenderError

    try:
        return Path(folder).is_dir()
    except OSError as exc:
        raise RenderError(f"cannot write {out}: {exc.strerror or exc}") from None


def temporary_path(path: Path) -> Path:
    """A hidden name beside `path` (same folder, so the rename is atomic), unique to this process."""
    path = Path(path)
    return path.with_name(f".{path.name}.tmp{os.getpid()}")


def write_file(path: Path, data: bytes) -> None:
    """Write and close: a full disk or `ulimit -f` fails here, before anything is renamed into place."""
    with open(path, "wb") as f:
        f.write(data)


def remove_quietly(path: Path) -> None:
    """Remove a temporary if it is there. On a read-only file system unlink fails with EROFS even for a
    name that does not exist, which must not replace the write's own error."""
    try:
        Path(path).unlink(missing_ok=True)
    except OSError:
        pass


def atomic_write_bytes(path: Path, data: bytes) -> None:
    path = Path(path)
    tmp = temporary_path(path)
    try:
        write_file(tmp, data)
        os.replace(tmp, path)
    finally:
        remove_quietly(tmp)


def atomic_write_text(path: Path, text: str) -> None:
    atomic_write_bytes(path, text.encode())


def png_bytes(pixels: np.ndarray, compress_level: int = 6) -> bytes:
    """uint8 (H, W, 3|4) or uint16 (H, W) -> PNG bytes.

    8-bit images are deflated with zlib's run-length strategy (Z_RLE: matches at distance one only, which
    after PNG's per-row filters is most of what a render has): on the 800x800 renders of data/scenes it
    encodes in 0.7x the time of the default strategy at level 3 and makes files 2-5 % smaller (whatever the
    level, which then matters little). Any PNG reader inflates it.
    """
    buf = io.BytesIO()
    strategy = zlib.Z_RLE if pixels.dtype == np.uint8 else zlib.Z_DEFAULT_STRATEGY
    Image.fromarray(pixels).save(buf, format="PNG", compress_level=compress_level, compress_type=strategy)
    return buf.getvalue()


def npy_bytes(array: np.ndarray) -> bytes:
    buf = io.BytesIO()
    np.save(buf, array)
    return buf.getvalue()


def json_text(obj) -> str:
    """Strict JSON (no Infinity/NaN tokens, which most JSON readers refuse): an infinite number, an
    infinite far plane, is written as the string "inf", which the scene's checks take back."""
    return json.dumps(_finite(obj), indent=2, sort_keys=False, allow_nan=False) + "\n"


def _finite(obj):
    if isinstance(obj, float) and not math.isfinite(obj):
        return "inf" if obj > 0 else "-inf" if obj < 0 else "nan"
    if isinstance(obj, dict):
        return {k: _finite(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [_finite(v) for v in obj]
    return obj

"""A file's stamp, (mtime_ns, size): part of every cache key that must change when the file is edited."""

from __future__ import annotations

import os
from pathlib import Path


def file_stamp(path: Path | str) -> tuple[int, int] | None:
    """(mtime_ns, size) of a file, None if it cannot be read (whoever reads it then says what is wrong)."""
    try:
        st = os.stat(path)
    except OSError:
        return None
    return st.st_mtime_ns, st.st_size


def file_key(paths) -> tuple:
    """((path, mtime_ns, size), ...) of files, (path, None, None) for one that cannot be read: part of a
    cache key, so an edited file makes a new entry."""
    return tuple((str(p), *(file_stamp(p) or (None, None))) for p in paths)

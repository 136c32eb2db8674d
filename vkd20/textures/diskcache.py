"""Derived data kept on disk between processes, the way Mesa keeps compiled shaders.

What is kept: arrays that take a process hundreds of milliseconds to derive from small files (decoded and
filtered textures with their mip chains, the per-patch flags of adaptive tessellation), so that the second
`render` of the same inputs starts from them. Measured in docs/effects-cost.md (time to first image).

- Where: `VKD20_CACHE_DIR`, else the user's cache directory (platformdirs: ~/.cache/vkd20 on Linux).
  `VKD20_CACHE=0` turns it off; `VKD20_CACHE_MAX_MB` bounds it (default 1024): the least recently used
  entries go first.
- Keys: the caller's parts (the content hash of every input file, the settings) plus the code version
  (a hash of this package's sources), so an edited file, setting or module never meets an old entry.
- Entries are written to a temporary file in the same directory and renamed into place: a reader sees a
  whole entry or none, and two processes writing the same key write the same bytes. Each entry carries
  its size and a CRC-32 of its data: a truncated or corrupt entry is deleted and rebuilt.
- A cache that cannot be written (read-only, full disk) is skipped: the render goes on without it.
"""

from __future__ import annotations

import functools
import hashlib
import json
import mmap
import os
import struct
import tempfile
import time
import zlib
from collections.abc import Callable
from pathlib import Path

import numpy as np
import platformdirs

from vkd20.atomic import remove_quietly
from vkd20.resources import PACKAGE_DIR

MAGIC = b"VKD20DC1"
SUFFIX = ".vkc"
DEFAULT_MAX_MB = 1024
ALIGN = 64
STALE_TEMPORARY_S = 3600       # a temporary older than this was left by a killed process


@functools.cache
def code_version() -> str:
    """A hash of every module of this package: derived data from other code is never reused."""
    h = hashlib.sha256()
    root = PACKAGE_DIR
    for path in sorted(root.rglob("*.py")):
        h.update(path.relative_to(root).as_posix().encode())
        h.update(path.read_bytes())
    return h.hexdigest()[:16]


_FILE_HASHES: dict[tuple, str] = {}


def file_hash(path: Path) -> str:
    """SHA-256 of a file's bytes, remembered per (path, mtime, size) within the process."""
    st = os.stat(path)
    key = (str(path), st.st_mtime_ns, st.st_size)
    if key not in _FILE_HASHES:
        if len(_FILE_HASHES) > 256:
            _FILE_HASHES.clear()
        _FILE_HASHES[key] = hashlib.sha256(Path(path).read_bytes()).hexdigest()
    return _FILE_HASHES[key]


def array_hash(*arrays: np.ndarray) -> str:
    h = hashlib.sha256()
    for a in arrays:
        a = np.ascontiguousarray(a)
        h.update(f"{a.dtype.str}{a.shape}".encode())
        h.update(a.reshape(-1).view(np.uint8))
    return h.hexdigest()


class DiskCache:
    def __init__(self, root: Path | None, max_bytes: int = DEFAULT_MAX_MB << 20):
        """root None: a cache that keeps nothing."""
        self.root, self.max_bytes = (Path(root) if root is not None else None), int(max_bytes)
        self.hits = self.misses = self.rebuilt = self.write_failures = 0

    @classmethod
    def from_environment(cls) -> DiskCache:
        if os.environ.get("VKD20_CACHE", "1").strip().lower() in ("0", "off", "false", "no"):
            return cls(None)
        root = os.environ.get("VKD20_CACHE_DIR")
        if not root:
            root = platformdirs.user_cache_dir("vkd20", appauthor=False)
        try:
            max_mb = float(os.environ.get("VKD20_CACHE_MAX_MB", DEFAULT_MAX_MB))
        except ValueError:
            max_mb = DEFAULT_MAX_MB
        return cls(Path(root), int(max(0.0, max_mb) * 2**20))

    @property
    def enabled(self) -> bool:
        return self.root is not None and self.max_bytes > 0

    def path(self, key: tuple) -> Path:
        digest = hashlib.sha256(repr((code_version(), key)).encode()).hexdigest()[:32]
        return self.root / f"{digest}{SUFFIX}"

    # ---- the one call the renderers make ---------------------------------------------------------
    def get_or_build(self, key: tuple, build: Callable[[], tuple[dict, dict[str, np.ndarray]]]):
        """(meta, arrays) from the entry for key, else from build() (then stored). meta: JSON-able."""
        if not self.enabled:
            return build()
        path = self.path(key)
        found = self.read(path)
        if found is not None:
            self.hits += 1
            return found
        self.misses += 1
        meta, arrays = build()
        self.write(path, meta, arrays)
        return meta, arrays

    # ---- entries ---------------------------------------------------------------------------------
    def read(self, path: Path):
        """(meta, arrays) or None when absent; a damaged entry is removed (and counted) and None returned."""
        try:
            fd = os.open(path, os.O_RDONLY)
        except OSError:
            return None
        try:
            with os.fdopen(fd, "rb") as f:
                entry = _read_entry(f, os.fstat(f.fileno()).st_size)
        except (OSError, ValueError, KeyError, TypeError, json.JSONDecodeError, struct.error):
            entry = None
        if entry is None:
            self.rebuilt += 1
            remove_quietly(path)
            return None
        try:
            os.utime(path)           # recently used: the last to be evicted
        except OSError:
            pass
        return entry

    def write(self, path: Path, meta: dict, arrays: dict[str, np.ndarray]) -> bool:
        tmp = None
        try:
            path.parent.mkdir(parents=True, exist_ok=True)
            fd, tmp = tempfile.mkstemp(prefix=".tmp-", suffix=SUFFIX, dir=path.parent)
            with os.fdopen(fd, "wb") as f:
                _write_entry(f, meta, arrays)
            os.replace(tmp, path)
            tmp = None
        except OSError:
            self.write_failures += 1
            return False
        finally:
            if tmp is not None:
                remove_quietly(tmp)
        self.trim()
        return True

    def entries(self) -> list[tuple[float, int, Path]]:
        """(last use, size, path) of every entry, least recently used first."""
        out = []
        try:
            listing = list(os.scandir(self.root))
        except OSError:
            return []
        now = time.time()
        for e in listing:
            try:
                st = e.stat()
            except OSError:
                continue
            if e.name.startswith(".tmp-"):
                if now - st.st_mtime > STALE_TEMPORARY_S:
                    remove_quietly(e.path)
                continue
            if e.name.endswith(SUFFIX):
                out.append((st.st_mtime, st.st_size, Path(e.path)))
        return sorted(out)

    def trim(self) -> None:
        """Remove the least recently used entries until the cache fits max_bytes."""
        entries = self.entries()
        total = sum(size for _, size, _ in entries)
        for _, size, path in entries:
            if total <= self.max_bytes:
                break
            remove_quietly(path)
            total -= size


def _write_entry(f, meta: dict, arrays: dict[str, np.ndarray]) -> None:
    table, data, offset, crc = [], [], 0, 0
    for name, a in arrays.items():
        a = np.ascontiguousarray(a)
        offset = -(-offset // ALIGN) * ALIGN
        table.append([name, a.dtype.str, list(a.shape), offset, a.nbytes])
        data.append(a.reshape(-1).view(np.uint8))
        crc = zlib.crc32(data[-1], crc)
        offset += a.nbytes
    header = json.dumps({"meta": meta, "arrays": table, "data_bytes": offset, "crc32": crc}).encode()
    f.write(MAGIC + struct.pack("<Q", len(header)) + header)
    start = f.tell()
    for (_, _, _, at, _), raw in zip(table, data, strict=True):
        f.write(b"\0" * (start + at - f.tell()))
        f.write(raw)


def _read_entry(f, file_size: int):
    if f.read(len(MAGIC)) != MAGIC:
        return None
    (n,) = struct.unpack("<Q", f.read(8))
    if n > file_size:
        return None
    header = json.loads(f.read(n))
    start = len(MAGIC) + 8 + n
    if start + header["data_bytes"] != file_size:       # truncated, or more than was written
        return None
    # Mapped, not read: the arrays are the page cache's pages (read-only), so a cached texture costs one
    # copy, into the staging buffer. A writer replaces the file (a new inode), never changes it in place.
    mapped = mmap.mmap(f.fileno(), 0, access=mmap.ACCESS_READ)
    arrays, crc = {}, 0
    for name, dtype, shape, at, nbytes in header["arrays"]:
        dt = np.dtype(dtype)
        count = int(np.prod(shape, dtype=np.int64))
        if count * dt.itemsize != nbytes or start + at + nbytes > file_size:
            return None
        a = np.frombuffer(mapped, dt, count=count, offset=start + at).reshape(shape)
        crc = zlib.crc32(a.reshape(-1).view(np.uint8), crc)
        arrays[name] = a
    if crc != header["crc32"]:
        return None
    return header["meta"], arrays


_SHARED: DiskCache | None = None


def shared() -> DiskCache:
    """The process's cache, configured from the environment when first asked for."""
    global _SHARED
    if _SHARED is None:
        _SHARED = DiskCache.from_environment()
    return _SHARED


def reset_shared() -> None:
    """Forget the process's cache (tests change the environment between cases)."""
    global _SHARED
    _SHARED = None

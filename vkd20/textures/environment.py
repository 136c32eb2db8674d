"""An environment's linear radiance as a cube, whatever its file: six sRGB face PNGs decoded, or one HDR
panorama (.hdr, .exr) converted (vkd20/assets/hdr.py) and kept in the disk cache by the file's content."""

from __future__ import annotations

import functools
from pathlib import Path

import numpy as np

from vkd20.assets.files import file_stamp
from vkd20.assets.hdr import equirect_to_cube, read_equirect
from vkd20.assets.images import is_hdr, read_cube_faces
from vkd20.textures import diskcache

CONVERSION = 1        # bumped when the panorama -> cube conversion changes: old cache entries are not read


def linear_cube(paths: list[Path]) -> np.ndarray:
    """(6, n, n, 3) linear radiance: six sRGB faces decoded (float64), or one HDR panorama's cube (float32)."""
    from vkd20.colour import srgb_decode

    if len(paths) == 1 and is_hdr(paths[0]):
        return hdr_cube(paths[0])
    return np.stack([srgb_decode(f[..., :3] / 255.0) for f in read_cube_faces(list(paths))])


def hdr_cube(path: Path) -> np.ndarray:
    """A panorama's cube, read-only, through a small memo by (path, mtime, size) and the disk cache."""
    return _cube(str(path), *(file_stamp(path) or (None, None)))     # unreadable: read_equirect says why


@functools.lru_cache(maxsize=4)
def _cube(path: str, _mtime, _size) -> np.ndarray:
    def build():
        return {}, {"faces": equirect_to_cube(read_equirect(Path(path)))}

    cache = diskcache.shared()
    if cache.enabled and _mtime is not None:
        _, arrays = cache.get_or_build(("hdr-cube", CONVERSION, diskcache.file_hash(Path(path))), build)
    else:
        _, arrays = build()
    out = np.array(arrays["faces"], np.float32)
    out.flags.writeable = False
    return out

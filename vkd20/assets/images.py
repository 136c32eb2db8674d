"""Reading texture images from disk: every failure is a one-line UserError naming the file."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from PIL import Image, UnidentifiedImageError

from vkd20.assets.cubes import FACES
from vkd20.errors import UserError, show
from vkd20.resources import searched

# The largest texture accepted, checked from the header before any pixel is decoded (a "decompression
# bomb" PNG of 40000x40000 is a few kB on disk and 6 GB in memory). lavapipe's maxImageDimension2D is 16384.
MAX_IMAGE_SIDE = 16384
MAX_IMAGE_PIXELS = 16384 * 8192
HDR_SUFFIXES = (".hdr", ".exr")     # equirectangular HDR panoramas (vkd20/assets/hdr.py), not Pillow's


def is_hdr(path: Path | str) -> bool:
    return Path(path).suffix.lower() in HDR_SUFFIXES


def _open(path: Path) -> Image.Image:
    path = Path(path)
    if not path.is_file():
        raise UserError(f"image not found: {path}{searched(path)}")
    pillow_limit = Image.MAX_IMAGE_PIXELS
    Image.MAX_IMAGE_PIXELS = None       # our own limit below, stated as a size, instead of Pillow's warning
    try:
        img = Image.open(path)
        w, h = img.size
        if max(w, h) > MAX_IMAGE_SIDE or w * h > MAX_IMAGE_PIXELS:
            img.close()
            raise UserError(f"image {path} is {w}x{h}: textures may be at most {MAX_IMAGE_SIDE} on a side and "
                            f"{MAX_IMAGE_PIXELS // 2**20} Mpixels")
        img.load()
    except (UnidentifiedImageError, OSError, SyntaxError, ValueError, Image.DecompressionBombError) as exc:
        raise UserError(f"cannot decode image {path}: {show(str(exc), 200)[1:-1]}") from exc
    except MemoryError:
        raise UserError(f"cannot decode image {path}: out of memory") from None
    finally:
        Image.MAX_IMAGE_PIXELS = pillow_limit
    return img


def read_rgba8(path: Path) -> np.ndarray:
    """Any colour or grey image as H x W x 4 uint8 (the lab's lodepng_decode32_file): 8-bit as it is,
    16-bit grey rounded to 8 bits, palette, grey + alpha and CMYK converted."""
    img = _open(path)
    if img.mode in ("I;16", "I;16B", "I;16L", "I"):      # 16-bit grey: rounded to 8 bits (v / 257)
        a = np.asarray(img).astype(np.int64)
        if a.min() < 0 or a.max() > 65535:
            raise UserError(f"{path}: values outside 0..65535")
        g = ((a + 128) // 257).astype(np.uint8)
        return np.dstack([g, g, g, np.full_like(g, 255)])
    # Grey, grey + alpha, palette (with its transparency), RGB, CMYK: Pillow's conversion (CMYK without
    # colour management: C, M, Y, K to R, G, B by 255 - ink)
    return np.asarray(img.convert("RGBA"))


def read_gray16(path: Path) -> np.ndarray:
    """A greyscale displacement map as H x W uint16; 8-bit input is widened (x257) exactly."""
    img = _open(path)
    if img.mode in ("I;16", "I;16B", "I;16L"):
        return np.asarray(img, dtype=np.uint16)
    if img.mode == "I":
        a = np.asarray(img)
        if a.min() < 0 or a.max() > 65535:
            raise UserError(f"{path}: values outside 0..65535")
        return a.astype(np.uint16)
    return np.asarray(img.convert("L"), dtype=np.uint16) * 257


def cube_face_paths(source: Path) -> list[Path]:
    """A folder holding posx.png ... (or NAME_posx.png), a prefix like data/cube-room, or one HDR panorama
    (.hdr, .exr: vkd20/assets/hdr.py), which is its own one path."""
    source = Path(source)
    if is_hdr(source):
        return [source]
    if source.is_dir():
        plain = [source / f"{f}.png" for f in FACES]
        if all(p.is_file() for p in plain):
            return plain
        prefixed = [source / f"{source.name}_{f}.png" for f in FACES]
        if all(p.is_file() for p in prefixed):
            return prefixed
        return plain
    return [source.with_name(f"{source.name}_{f}.png") for f in FACES]


def cube_exists(source: Path) -> bool:
    """Whether a folder, prefix or panorama names a cube map (its +X face is there), for path lookup."""
    return Path(source).is_dir() or cube_face_paths(source)[0].is_file()


def read_cube_faces(paths: list[Path]) -> list[np.ndarray]:
    """Six faces, each square and all one size, each in any mode read_rgba8 takes (converted to one: RGBA);
    errors name the face and what is wrong."""
    if len(paths) == 1 and is_hdr(paths[0]):
        raise UserError(f"{paths[0]} is an HDR panorama: this effect reads 8-bit cube faces")
    if len(paths) != 6:
        raise UserError(f"a cube map needs 6 face images, got {len(paths)}")
    faces, first = [], None
    for name, path in zip(FACES, paths, strict=True):
        img = _open(path)
        w, h = img.size
        if w != h:
            raise UserError(f"cube face {name} ({path}) is not square: {w}x{h}")
        if first is None:
            first = (name, w)
        elif w != first[1]:
            raise UserError(f"cube face {name} ({path}) is {w}x{h} but {first[0]} is {first[1]}x{first[1]}")
        img.close()
        faces.append(read_rgba8(path))
    return faces

"""HDR environments: a Radiance `.hdr` or OpenEXR `.exr` equirectangular image, turned into a cube.

Read with OpenImageIO (the `hdr` extra: pip install 'vkd20[hdr]'), the Academy Software Foundation's reader
of both formats; Pillow reads neither. The pixels are linear radiance (no transfer function: both formats
store scene-referred light).

The mapping is the glTF Sample Viewer's (panorama_to_cubemap.frag): a direction d = (x, y, z), +Y up, is
at u = 1/2 + atan2(z, x) / (2 pi), v = acos(y) / pi with v = 0 the top row; so the image's centre column
looks along +X, u = 3/4 along +Z and the seam (u = 0 and 1) along -X.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from vkd20.assets.cubes import face_directions
from vkd20.assets.images import MAX_IMAGE_PIXELS, MAX_IMAGE_SIDE
from vkd20.errors import UserError
from vkd20.resources import searched

MAX_FACE = 512            # a face of the converted cube at most (6 x 512^2 x 16 B = 24 MiB as float RGBA)
MIN_FACE = 16
_INSTALL = "pip install 'vkd20[hdr]' (OpenImageIO)"


def _oiio():
    try:
        import OpenImageIO
    except ImportError:
        raise UserError(f"reading HDR environments (.hdr, .exr) needs OpenImageIO: {_INSTALL}") from None
    return OpenImageIO


def read_equirect(path: Path) -> np.ndarray:
    """(H, W, 3) float32 linear radiance of a 2:1 equirectangular .hdr/.exr; grey is repeated, alpha and
    other channels dropped. Every failure is one UserError naming the file."""
    path = Path(path)
    if not path.is_file():
        raise UserError(f"environment not found: {path}{searched(path)}")
    oiio = _oiio()
    inp = oiio.ImageInput.open(str(path))
    if inp is None:
        raise UserError(f"cannot decode HDR image {path}: {oiio.geterror().strip() or 'unknown format'}")
    try:
        spec = inp.spec()
        w, h, c = spec.width, spec.height, spec.nchannels
        if max(w, h) > MAX_IMAGE_SIDE or w * h > MAX_IMAGE_PIXELS:
            raise UserError(f"image {path} is {w}x{h}: textures may be at most {MAX_IMAGE_SIDE} on a side")
        if w != 2 * h:
            raise UserError(f"environment {path} is {w}x{h}: an equirectangular image is twice as wide as high")
        pixels = inp.read_image(0, 0, 0, min(c, 3), "float")
        if pixels is None or getattr(pixels, "shape", ()) == ():
            raise UserError(f"cannot decode HDR image {path}: {inp.geterror().strip() or 'read failed'}")
    finally:
        inp.close()
    pixels = np.asarray(pixels, np.float32).reshape(h, w, -1)
    if pixels.shape[2] < 3:
        pixels = np.repeat(pixels[..., :1], 3, axis=2)
    if not np.isfinite(pixels).all():
        raise UserError(f"environment {path} holds non-finite values (NaN or Inf)")
    return np.maximum(pixels, 0.0)         # small negatives from a filter's ringing are no light


def face_size(width: int) -> int:
    """The cube face a W-wide panorama converts to: W/4 texels cover a face's 90 degrees, rounded down to a
    power of two (one mip level per halving), within [MIN_FACE, MAX_FACE]."""
    n = 1 << max(0, int(np.floor(np.log2(max(width // 4, 1)))))
    return int(np.clip(n, MIN_FACE, MAX_FACE))


def direction_to_uv(d: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(u, v) in [0, 1] of unit or unnormalised directions (..., 3), v = 0 at +Y."""
    d = d / np.linalg.norm(d, axis=-1, keepdims=True)
    u = 0.5 + np.arctan2(d[..., 2], d[..., 0]) / (2 * np.pi)
    v = np.arccos(np.clip(d[..., 1], -1.0, 1.0)) / np.pi
    return u, v


def sample_equirect(image: np.ndarray, u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Bilinear lookup at texel centres: u wraps around, v clamps at the poles (float32 throughout)."""
    h, w = image.shape[:2]
    flat = np.ascontiguousarray(image, np.float32).reshape(h * w, -1)
    x = np.asarray(u, np.float32) * np.float32(w) - np.float32(0.5)
    y = np.clip(np.asarray(v, np.float32) * np.float32(h) - np.float32(0.5), 0, h - 1)
    x0, y0 = np.floor(x), np.floor(y)
    fx, fy = (x - x0)[..., None], (y - y0)[..., None]
    x0, y0 = x0.astype(np.int64), y0.astype(np.int64)
    r0, r1 = y0 * w, np.minimum(y0 + 1, h - 1) * w
    c0, c1 = x0 % w, (x0 + 1) % w
    top = flat[r0 + c0] * (1 - fx) + flat[r0 + c1] * fx
    bottom = flat[r1 + c0] * (1 - fx) + flat[r1 + c1] * fx
    return top * (1 - fy) + bottom * fy


def equirect_to_cube(image: np.ndarray, size: int | None = None) -> np.ndarray:
    """(6, n, n, 3) float32 faces in layer order +X, -X, +Y, -Y, +Z, -Z. The panorama is first halved (2x2
    means) while it holds twice the face's texels across 90 degrees or more, then each cube texel is the mean
    of 2x2 bilinear samples: area-filtered, so a large panorama's fine detail averages instead of aliasing."""
    n = size or face_size(image.shape[1])
    while image.shape[1] // 4 >= 2 * n and image.shape[0] % 2 == 0 and image.shape[1] % 2 == 0:
        h, w = image.shape[0] // 2, image.shape[1] // 2
        image = image.reshape(h, 2, w, 2, -1).mean(axis=(1, 3))
    ss = 2
    faces = np.empty((6, n, n, 3), np.float32)
    for f in range(6):
        u, v = direction_to_uv(face_directions(f, n, ss).astype(np.float32))
        faces[f] = sample_equirect(image, u, v).reshape(n, ss, n, ss, 3).mean(axis=(1, 3))
    return faces


def panorama_directions(width: int) -> np.ndarray:
    """Unit directions through the texel centres of a width x width/2 panorama (this module's mapping)."""
    h = width // 2
    u, v = np.meshgrid((np.arange(width) + 0.5) / width, (np.arange(h) + 0.5) / h)
    phi, theta = (u - 0.5) * 2 * np.pi, v * np.pi
    return np.stack([np.sin(theta) * np.cos(phi), np.cos(theta), np.sin(theta) * np.sin(phi)], axis=-1)


def write_panorama(path: Path, radiance: np.ndarray) -> Path:
    """An (H, W, 3) float panorama as .hdr or .exr (by the suffix), e.g. the room's unclipped radiance:
    hdr.write_panorama(p, cubes.room_radiance(hdr.panorama_directions(1024)))."""
    oiio = _oiio()
    h, w = radiance.shape[:2]
    out = oiio.ImageOutput.create(str(path))
    if out is None or not out.open(str(path), oiio.ImageSpec(w, h, 3, "float")):
        raise UserError(f"cannot write {path}: {oiio.geterror().strip()}")
    ok = out.write_image(np.ascontiguousarray(radiance[..., :3], np.float32))
    out.close()
    if not ok:
        raise UserError(f"cannot write {path}: {out.geterror().strip()}")
    return Path(path)

"""Mip chains on the CPU, filtered as a linear vkCmdBlitImage (or glGenerateMipmap) filters them.

Each level halves the previous one (floor, at least 1) and samples it bilinearly at the centre of each new
texel: for an even side that is the mean of two texels, for an odd one a weighted pair. Colour formats are
decoded from sRGB to linear light first and encoded again with exact rounding, alpha and UNORM data stay as
they are; each level is made from the previous one as stored, as the GPU's blit chain does.

Why not the GPU's blits: on lavapipe a process's first blit of a new kind compiles a shader (about 90 ms
for a 2D image and as much again for a cube map, every process), and the albedo's chain costs 45 ms even
then; here the chain is made once and kept in the disk cache with the decoded texels (vkd20/textures/derived.py).
tests/test_startup.py checks this chain against lavapipe's blits, level by level.
"""

from __future__ import annotations

import numpy as np

from vkd20.colour import srgb_decode

_BINS = 16384            # finer than the smallest linear gap between two sRGB codes (0.0003 at code 1)
_CODE_START = srgb_decode((np.arange(1, 256) - 0.5) / 255.0)       # linear light where codes 1..255 begin
_BIN_CODE = np.searchsorted(_CODE_START, np.arange(_BINS) / _BINS, side="right").astype(np.int32)
_NEXT_START = np.append(_CODE_START, np.inf)     # float64: where code c + 1 begins, exactly
_SRGB_TO_LINEAR = srgb_decode(np.arange(256) / 255.0).astype(np.float32)
BAND_ROWS = 64            # destination rows filtered at a time: no full-size float copy of a level


def encode_srgb8(linear: np.ndarray) -> np.ndarray:
    """Linear light (float32, clipped to [0, 1]) -> sRGB codes rounded to nearest, exactly: a table gives
    each value the code at the start of its bin, and one comparison moves it on if a code starts inside."""
    lin = np.clip(linear, 0.0, 1.0)
    code = _BIN_CODE[np.minimum((lin * _BINS).astype(np.int32), _BINS - 1)]
    code += lin >= _NEXT_START[code]
    return code.astype(np.uint8)


def _taps(n: int, m: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """For m texels sampled bilinearly from n at their centres: the lower source texel, the upper one and
    the upper one's weight (edges clamped)."""
    x = (np.arange(m) + 0.5) * (n / m) - 0.5
    lo = np.floor(x).astype(np.int64)
    f = (x - lo).astype(np.float32)
    return np.clip(lo, 0, n - 1), np.clip(lo + 1, 0, n - 1), f


def _half(level: np.ndarray, srgb: bool) -> np.ndarray:
    """The next level of one (H, W, C) or (H, W) uint8/uint16 array."""
    h, w = level.shape[:2]
    nh, nw = max(1, h // 2), max(1, w // 2)
    unorm = np.float32(np.iinfo(level.dtype).max)
    colour = srgb and level.ndim == 3
    y0, y1, fy = _taps(h, nh)
    x0, x1, fx = _taps(w, nw)
    out = np.empty((nh, nw) + level.shape[2:], level.dtype)

    def decode(rows: np.ndarray) -> np.ndarray:
        if not colour:
            return rows.astype(np.float32) * (np.float32(1) / unorm)
        f = _SRGB_TO_LINEAR[rows]                 # every channel by the table, then alpha again, linearly
        f[..., 3:] = rows[..., 3:] * (np.float32(1) / unorm)
        return f

    even_y, even_x = h == 2 * nh, w == 2 * nw        # the centre lies between two texels: their mean
    wx = fx.reshape((1, -1) + (1,) * (level.ndim - 2))
    for a in range(0, nh, BAND_ROWS):
        b = min(a + BAND_ROWS, nh)
        if even_y:
            pair = decode(level[2 * a:2 * b])
            rows = pair[0::2] + pair[1::2]
        else:
            wy = fy[a:b].reshape((-1, 1) + (1,) * (level.ndim - 2))
            top, bottom = decode(level[y0[a:b]]), decode(level[y1[a:b]])
            rows = (top + (bottom - top) * wy) * np.float32(2)
        if even_x:
            mixed = (rows[:, 0:2 * nw:2] + rows[:, 1:2 * nw:2]) * np.float32(0.25)
        else:
            left, right = rows[:, x0], rows[:, x1]
            mixed = (left + (right - left) * wx) * np.float32(0.5)
        if colour:
            out[a:b, :, :3] = encode_srgb8(mixed[..., :3])
            out[a:b, :, 3:] = np.rint(np.clip(mixed[..., 3:], 0, 1) * unorm)
        else:
            out[a:b] = np.rint(np.clip(mixed, 0, 1) * unorm)
    return out


def mip_chain(level0: np.ndarray, srgb: bool) -> list[np.ndarray]:
    """Levels 1.. of a uint8/uint16 (H, W[, C]) image down to 1x1 (level 0 not included)."""
    chain, level = [], level0
    while level.shape[0] > 1 or level.shape[1] > 1:
        level = _half(level, srgb)
        chain.append(level)
    return chain

"""A height map's gradient, the source of every per-pixel normal: displacement's and pixel relief's maps
(height and gradient in one RGBA16 texel), the relief mesh's CPU normals and the derived normal map all read
the same central differences, so the techniques converge to one surface."""

from __future__ import annotations

import numpy as np

# Per-pixel normals read the map's gradient, precomputed at load beside the height (one tap per fragment
# instead of four): G and B hold 32768 + GRADIENT_GAIN * 65535 * dh per texel (central differences), so a zero
# gradient is a code of its own (the shaders' relief_gradient subtracts 32768 / 65535, not 0.5); A is unused.
GRADIENT_GAIN = 4.0


def height_gradient(height: np.ndarray, dtype=np.float64, at=None) -> tuple[np.ndarray, np.ndarray]:
    """dh/dx and dh/dy per texel of a uint16 map (h in [0, 1]): central differences, edges clamped.
    Rows run along +v (the map as uploaded). Shared by the pixel normals and the derived normal map.
    at: (rows, columns) index arrays: the same values at those texels only, without the whole map's."""
    if at is not None:
        yy, xx = at
        last_y, last_x = height.shape[0] - 1, height.shape[1] - 1

        def h_at(y, x):
            return height[y, x].astype(dtype) * dtype(1 / 65535)

        half = dtype(0.5)
        return ((h_at(yy, np.minimum(xx + 1, last_x)) - h_at(yy, np.maximum(xx - 1, 0))) * half,
                (h_at(np.minimum(yy + 1, last_y), xx) - h_at(np.maximum(yy - 1, 0), xx)) * half)
    h = height.astype(dtype) * dtype(1 / 65535)
    p = np.pad(h, 1, mode="edge")
    half = dtype(0.5)
    return (p[1:-1, 2:] - p[1:-1, :-2]) * half, (p[2:, 1:-1] - p[:-2, 1:-1]) * half


def with_gradient(height: np.ndarray) -> np.ndarray:
    """uint16 heights (H, W) -> RGBA16: height, encoded d/dx and d/dy in texel units, 0xffff.

    32768 + GRADIENT_GAIN * 65535 * dh with dh = (h[x+1] - h[x-1]) / (2 * 65535) is 32768 + 2 (h[x+1] - h[x-1])
    for GAIN 4: exact in int32 arithmetic, clamped to the 16 bits; zero is 32768, which the shaders decode as
    zero (d20.frag relief_gradient), so a flat face keeps its own normal.
    """
    assert GRADIENT_GAIN == 4.0        # the integer form below is that gain's
    out = np.empty(height.shape + (4,), np.uint16)
    out[..., 0] = height
    out[..., 3] = 65535
    p = np.pad(height, 1, mode="edge").astype(np.int32)        # edges clamped, as in height_gradient
    for c, d in ((1, p[1:-1, 2:] - p[1:-1, :-2]), (2, p[2:, 1:-1] - p[:-2, 1:-1])):
        d *= 2
        d += 32768
        np.clip(d, 0, 65535, out=d)
        out[..., c] = d
    return out

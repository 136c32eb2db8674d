"""The three number maps of the lab, from one distance field per cell.

- numberline_hires.png      albedo, sRGB: ivory die, dark-blue antialiased digits (6 and 9 underlined)
- numberline_nmap_hires.png tangent-space normals of a height field with the digits raised, linear
                            RGB8, [-1, 1] -> [0, 1], flat = (0.5, 0.5, 1), green = +v (up in the image)
- numberline_df_inv.png     inverted distance field, 16-bit grey: 1 on the strokes' centre lines,
                            falling smoothly to exactly 0 at DISPLACEMENT_RADIUS from them
"""

from __future__ import annotations

import numpy as np

from vkd20.assets.glyphs import distance_to_segments, text_segments
from vkd20.model import layout

GLYPH_HEIGHT = 0.25          # digit height, fraction of the cell
GLYPH_DROP = 0.035           # glyph centre below the incentre: the triangle is wider further down
STROKE_HALF_WIDTH = 0.022    # fraction of the cell
BUMP_RADIUS = 0.030          # the raised bump of the normal map spans centre line +- this
BUMP_HEIGHT = 0.012          # its height, fraction of the cell (sets the normal map's slopes)
DISPLACEMENT_RADIUS = 0.040  # inverted distance field support
BODY = np.array([0.93, 0.89, 0.80])    # ivory (sRGB)
INK = np.array([0.08, 0.16, 0.42])     # dark blue (sRGB)


def cell_distance(number: int, size: int = layout.CELL) -> np.ndarray:
    """Distance (in cell units) from each pixel centre of a cell to the number's stroke centre lines."""
    text = str(number)
    segs = text_segments(text, GLYPH_HEIGHT, (0.5, layout.CENTER_Y + GLYPH_DROP), underline=number in (6, 9))
    c = (np.arange(size) + 0.5) / size
    xy = np.stack(np.meshgrid(c, c), axis=-1)
    return distance_to_segments(xy, segs)


def _smoothstep01(t: np.ndarray) -> np.ndarray:
    t = np.clip(t, 0.0, 1.0)
    return t * t * (3 - 2 * t)


def cell_maps(number: int, size: int = layout.CELL) -> dict[str, np.ndarray]:
    d = cell_distance(number, size)
    px = 1.0 / size
    ink = np.clip(0.5 - (d - STROKE_HALF_WIDTH) / px, 0.0, 1.0)        # 1-pixel antialiased coverage
    albedo = BODY * (1 - ink[..., None]) + INK * ink[..., None]
    height = BUMP_HEIGHT * _smoothstep01(1 - d / BUMP_RADIUS)          # raised digits
    gy, gx = np.gradient(height, px)                                    # d/dy (rows, down), d/dx
    # Tangent space: x = +u (right), y = +v (up in the image, i.e. -rows), z = out of the face.
    n = np.stack([-gx, gy, np.ones_like(gx)], axis=-1)
    n /= np.linalg.norm(n, axis=-1, keepdims=True)
    disp = _smoothstep01(1 - d / DISPLACEMENT_RADIUS)
    return {"albedo": albedo, "height": height, "normal": n, "displacement": disp}


def build_atlases(size: int = layout.CELL) -> dict[str, np.ndarray]:
    """Full atlases as uint8/uint16 arrays, row 0 at the top (as stored in the PNG)."""
    w, h = layout.COLS * size, layout.ROWS * size
    albedo = np.zeros((h, w, 3))
    normal = np.zeros((h, w, 3))
    disp = np.zeros((h, w))
    for number in range(1, 21):
        x0, y0 = (np.array(layout.cell_origin(number)) * size) // layout.CELL
        m = cell_maps(number, size)
        albedo[y0:y0 + size, x0:x0 + size] = m["albedo"]
        normal[y0:y0 + size, x0:x0 + size] = m["normal"]
        disp[y0:y0 + size, x0:x0 + size] = m["displacement"]
    return {
        "numberline_hires.png": np.round(albedo * 255).astype(np.uint8),
        "numberline_nmap_hires.png": np.round((normal * 0.5 + 0.5) * 255).astype(np.uint8),
        "numberline_df_inv.png": np.round(disp * 65535).astype(np.uint16),
    }

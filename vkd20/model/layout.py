"""Where each number's triangle sits in the atlas: shared by the mesh's UVs and the image generators.

The atlas is a "number line" of 20 square cells (10 columns x 2 rows), number n in cell n-1. Each cell
holds one equilateral triangle with a margin; everything outside the glyphs is one flat colour (or flat
normal, or zero displacement), so neither bilinear filtering nor any mip level can carry one face's
number across a face edge.
"""

from __future__ import annotations

import math

import numpy as np

COLS, ROWS = 10, 2
CELL = 512                        # pixels per cell side
WIDTH, HEIGHT = COLS * CELL, ROWS * CELL
MARGIN = 0.06                     # triangle-to-cell-border margin, fraction of the cell
SIDE = 1.0 - 2 * MARGIN           # triangle side, fraction of the cell
TRI_HEIGHT = SIDE * math.sqrt(3) / 2
TOP_Y = (1.0 - TRI_HEIGHT) / 2    # cell-relative, y down
BOTTOM_Y = TOP_Y + TRI_HEIGHT
CENTER_Y = TOP_Y + 2 * TRI_HEIGHT / 3   # incentre = centroid
INRADIUS = TRI_HEIGHT / 3


def cell_origin(number: int) -> tuple[int, int]:
    """Top-left pixel of number's cell."""
    i = number - 1
    return (i % COLS) * CELL, (i // COLS) * CELL


def triangle_pixels(number: int) -> np.ndarray:
    """Corners (bottom-left, bottom-right, top) in atlas pixel coordinates (x right, y down)."""
    x0, y0 = cell_origin(number)
    cell = np.array([[MARGIN, BOTTOM_Y], [1 - MARGIN, BOTTOM_Y], [0.5, TOP_Y]])
    return cell * CELL + [x0, y0]


def pixels_to_uv(xy: np.ndarray) -> np.ndarray:
    """Atlas pixel coordinates -> UV with v up (OBJ/GL convention; the upload flips rows to match)."""
    xy = np.asarray(xy, dtype=np.float64)
    return np.stack([xy[..., 0] / WIDTH, 1.0 - xy[..., 1] / HEIGHT], axis=-1)


def triangle_uv(number: int) -> np.ndarray:
    return pixels_to_uv(triangle_pixels(number))

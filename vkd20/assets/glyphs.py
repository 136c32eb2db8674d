"""A tiny stroke font (digits, + - X Y Z) and exact distance fields to its centre lines.

All three number maps derive from the same distance field, so the albedo's ink, the normal map's
bumps and the displacement map's engraving line up exactly. Pure numpy: deterministic, no font files.
"""

from __future__ import annotations

import math

import numpy as np

# Glyph box: x in [0, 0.6], y in [0, 1], y up. Each glyph is a list of polylines.


def _arc(cx: float, cy: float, rx: float, ry: float, a0: float, a1: float, n: int = 24) -> list:
    return [(cx + rx * math.cos(math.radians(a)), cy + ry * math.sin(math.radians(a)))
            for a in np.linspace(a0, a1, n)]


GLYPHS: dict[str, list[list[tuple[float, float]]]] = {
    "0": [_arc(0.3, 0.5, 0.27, 0.48, 0, 360, 48)],
    "1": [[(0.12, 0.78), (0.34, 0.98), (0.34, 0.02)], [(0.12, 0.02), (0.54, 0.02)]],
    "2": [_arc(0.3, 0.72, 0.26, 0.26, 160, -30, 24) + [(0.04, 0.02), (0.58, 0.02)]],
    "3": [_arc(0.3, 0.75, 0.24, 0.23, 150, -90, 24), _arc(0.3, 0.27, 0.27, 0.25, 90, -150, 24)],
    "4": [[(0.46, 0.02), (0.46, 0.98), (0.02, 0.30), (0.60, 0.30)]],
    "5": [[(0.54, 0.98), (0.10, 0.98), (0.06, 0.55)] + _arc(0.3, 0.32, 0.28, 0.30, 130, -150, 28)],
    "6": [_arc(0.31, 0.3, 0.27, 0.28, 0, 360, 40), _arc(0.62, 0.3, 0.58, 0.68, 180, 95, 20)],
    "7": [[(0.04, 0.98), (0.58, 0.98), (0.20, 0.02)]],
    "8": [_arc(0.3, 0.76, 0.22, 0.22, 0, 360, 36), _arc(0.3, 0.27, 0.27, 0.27, 0, 360, 40)],
    "9": [_arc(0.29, 0.7, 0.27, 0.28, 0, 360, 40), _arc(-0.02, 0.7, 0.58, 0.68, 0, -85, 20)],
    "+": [[(0.05, 0.5), (0.55, 0.5)], [(0.3, 0.25), (0.3, 0.75)]],
    "-": [[(0.08, 0.5), (0.52, 0.5)]],
    "X": [[(0.04, 0.02), (0.56, 0.98)], [(0.04, 0.98), (0.56, 0.02)]],
    "Y": [[(0.04, 0.98), (0.3, 0.5), (0.56, 0.98)], [(0.3, 0.5), (0.3, 0.02)]],
    "Z": [[(0.04, 0.98), (0.56, 0.98), (0.04, 0.02), (0.56, 0.02)]],
    "_": [[(0.0, -0.14), (0.6, -0.14)]],
}
ADVANCE = 0.72     # glyph advance, in glyph heights


def text_segments(text: str, height: float, center: tuple[float, float], underline: bool = False) -> np.ndarray:
    """(N, 2, 2) segments in a y-down pixel frame, for text of the given height centred on `center`."""
    width = ADVANCE * (len(text) - 1) + 0.6
    segs = []
    for i, ch in enumerate(text):
        lines = GLYPHS[ch] + (GLYPHS["_"] if underline else [])
        for line in lines:
            pts = np.array(line, dtype=np.float64)
            if line is GLYPHS["_"][0]:
                pts = pts * [width / 0.6, 1.0] - [i * ADVANCE, 0]   # one underline under the whole text
            x = (pts[:, 0] + i * ADVANCE - width / 2) * height + center[0]
            y = center[1] - (pts[:, 1] - 0.5) * height
            p = np.stack([x, y], axis=1)
            segs.extend(np.stack([p[:-1], p[1:]], axis=1))
    return np.array(segs)


def distance_to_segments(xy: np.ndarray, segs: np.ndarray) -> np.ndarray:
    """Exact Euclidean distance from each point (..., 2) to the nearest segment."""
    d2 = np.full(xy.shape[:-1], np.inf)
    for a, b in segs:
        ab = b - a
        denom = float(ab @ ab)
        t = np.clip(((xy - a) @ ab) / denom, 0.0, 1.0) if denom > 0 else np.zeros(xy.shape[:-1])
        q = a + t[..., None] * ab
        d2 = np.minimum(d2, np.sum((xy - q) ** 2, axis=-1))
    return np.sqrt(d2)

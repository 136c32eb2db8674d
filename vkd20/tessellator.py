"""How many triangles the fixed-function tessellator makes from one triangle patch (analytic).

Follows the Vulkan specification's triangle tessellation (and GL's): levels are clamped and rounded
per spacing; the inner level makes concentric rings, the outer ring is re-subdivided by the outer
levels. Used by the tests against pipeline statistics and by the contact sheet's annotations.
"""

from __future__ import annotations

import math


def effective_level(level: float, spacing: str, max_level: int = 64) -> int:
    """Number of segments a level produces: equal rounds up; fractional rounds up to even/odd."""
    if spacing == "equal":
        return int(math.ceil(min(max(level, 1.0), max_level)))
    if spacing == "fractional_even":
        v = min(max(level, 2.0), max_level)
        n = int(math.ceil(v))
        return n + (n % 2)
    if spacing == "fractional_odd":
        v = min(max(level, 1.0), max_level - 1)
        n = int(math.ceil(v))
        return n + (1 - n % 2)
    raise ValueError(spacing)


def _segments(inner: float, outer: tuple[float, float, float] | float, spacing: str,
              max_level: int) -> tuple[int, list[int]] | None:
    """(inner segments, outer segments per edge), or None for the single-triangle patch."""
    outers = (outer,) * 3 if isinstance(outer, int | float) else tuple(outer)
    o = [effective_level(x, spacing, max_level) for x in outers]
    n = effective_level(inner, spacing, max_level)
    if n == 1:
        if all(x == 1 for x in o):
            return None
        # An inner level of 1 with any outer level above 1 acts as 1 + epsilon, which rounds up.
        n = effective_level(1.0 + 1e-6, spacing, max_level)
    return n, o


def triangle_count(inner: float, outer: tuple[float, float, float] | float, spacing: str = "equal",
                   max_level: int = 64) -> int:
    seg = _segments(inner, outer, spacing, max_level)
    if seg is None:
        return 1
    n, o = seg
    rings = [n - 2 * k for k in range(0, n // 2 + 1)]       # segments per edge of each inner ring
    count = sum(x + rings[1] for x in o)                   # outer edges to the first inner ring
    for a, b in zip(rings[1:], rings[2:], strict=False):
        count += 3 * (a + b)
    if rings[-1] == 1:
        count += 1                                          # odd levels end in a centre triangle
    return count


def vertex_count(inner: float, outer: tuple[float, float, float] | float, spacing: str = "equal",
                 max_level: int = 64) -> int:
    """Distinct vertices (= TES invocations on lavapipe) of one triangle patch."""
    seg = _segments(inner, outer, spacing, max_level)
    if seg is None:
        return 3
    n, o = seg
    rings = [n - 2 * k for k in range(1, n // 2 + 1)]       # inner rings; 0 segments = the centre point
    return sum(o) + sum(3 * m if m > 0 else 1 for m in rings)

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


def effective_levels(level, spacing: str, max_level: int = 64):
    """effective_level for an array of levels (numpy)."""
    import numpy as np

    x = np.asarray(level, dtype=np.float64)
    if spacing == "equal":
        return np.ceil(np.clip(x, 1.0, max_level)).astype(np.int64)
    if spacing == "fractional_even":
        n = np.ceil(np.clip(x, 2.0, max_level)).astype(np.int64)
        return n + n % 2
    if spacing == "fractional_odd":
        n = np.ceil(np.clip(x, 1.0, max_level - 1)).astype(np.int64)
        return n + (1 - n % 2)
    raise ValueError(spacing)


def counts(inner, outer, spacing: str = "equal", max_level: int = 64):
    """(triangles, vertices) per patch for arrays inner (P,) and outer (P, 3), in closed form: the same
    numbers as triangle_count and vertex_count (a test compares them), a patch with an outer level <= 0
    discarded (0, 0). With m = n // 2 inner rings of r_k = n - 2k segments (k = 1..m):
    triangles = sum(outer) + 3 r_1 + 3 (2 S - r_1 - r_m) + [n odd], vertices = sum(outer) + 3 S + [n even],
    where S = sum r_k = m n - m (m + 1)."""
    import numpy as np

    inner = np.asarray(inner, dtype=np.float64)
    outer = np.asarray(outer, dtype=np.float64).reshape(len(inner), 3)
    o = effective_levels(outer, spacing, max_level)
    n = effective_levels(inner, spacing, max_level)
    single = (n == 1) & np.all(o == 1, axis=1)
    n = np.where(n == 1, effective_levels(np.full(len(inner), 1.0 + 1e-6), spacing, max_level), n)
    m = n // 2
    r1, rm = n - 2, n - 2 * m
    s = m * n - m * (m + 1)
    so = o.sum(axis=1)
    tris = so + 3 * r1 + 3 * (2 * s - r1 - rm) + (n % 2)
    verts = so + 3 * s + (1 - n % 2)
    tris = np.where(single, 1, tris)
    verts = np.where(single, 3, verts)
    culled = outer.min(axis=1) <= 0
    return np.where(culled, 0, tris), np.where(culled, 0, verts)

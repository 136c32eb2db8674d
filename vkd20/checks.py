"""Checks for scene values: each takes the key (for the message) and the value, returns the value parsed
or raises a one-line UserError naming the key. Shared by the scene's own tables and the keys each effect
declares (vkd20/effects/)."""

from __future__ import annotations

import math
from typing import Any

from vkd20.errors import UserError, show

Vec3 = tuple[float, float, float]

# Every number a scene gives lies within +-MAX_VALUE: beyond it float32 arithmetic in the shaders (squared
# distances, products of intensities) overflows, and a camera there cannot be inverted in float64 either.
MAX_VALUE = 1e6
MIN_FOV = 0.01            # degrees; below it the projection's 1/tan overflows float32 precision
MAX_DEPTH_RATIO = 1e7     # far / near: beyond it a 32-bit depth buffer cannot tell the die's faces apart
MIN_SIGMA = 0.05          # texels; below it the Gaussian's exp(-d^2 / 2 sigma^2) is 0/0 at the centre


def number_check(key: str, v: Any) -> float:
    if isinstance(v, bool) or not isinstance(v, int | float):
        raise UserError(f"{key}: expected a number, got {show(v)}")
    if not math.isfinite(v):
        raise UserError(f"{key}: must be finite, got {show(v)}")
    if abs(v) > MAX_VALUE:
        raise UserError(f"{key}: must lie within +-{MAX_VALUE:g}, got {v:g}")
    return float(v)


def range_check(key: str, v: Any, lo: float | None = None, hi: float | None = None, *, lo_open: bool = False,
           integer: bool = False) -> float | int:
    x = number_check(key, v)
    if integer and x != int(x):
        raise UserError(f"{key}: expected an integer, got {show(v)}")
    if lo is not None and (x < lo or (lo_open and x == lo)):
        raise UserError(f"{key}: must be {'>' if lo_open else '>='} {lo:g}, got {show(v)}")
    if hi is not None and x > hi:
        raise UserError(f"{key}: must be <= {hi:g}, got {show(v)}")
    return int(x) if integer else x


def vec3_check(key: str, v: Any, lo: float | None = None, hi: float | None = None) -> Vec3:
    if not isinstance(v, list | tuple) or len(v) != 3:
        raise UserError(f"{key}: expected a list of 3 numbers, got {show(v)}")
    return tuple(range_check(f"{key}[{i}]", x, lo, hi) for i, x in enumerate(v))  # type: ignore[return-value]


def choice_check(key: str, v: Any, choices) -> str:
    if v not in choices:
        raise UserError(f"{key}: must be one of {', '.join(choices)}; got {show(v)}")
    return v


def six_paths_check(key: str, v: Any) -> tuple[str, ...]:
    if not isinstance(v, list | tuple) or len(v) != 6:
        raise UserError(f"{key}: expected a prefix, a folder, or a list of 6 face images (+X -X +Y -Y +Z -Z), "
                        f"got {show(v)}")
    return tuple(string_check(f"{key}[{i}]", x) for i, x in enumerate(v))


def string_check(key: str, v: Any) -> str:
    if not isinstance(v, str) or not v:
        raise UserError(f"{key}: expected a non-empty string, got {show(v)}")
    return v




def choice(*choices):
    """A check that accepts one of `choices`."""
    return lambda k, v: choice_check(k, v, choices)


def in_range(lo: float | None = None, hi: float | None = None, **kw):
    """A check for a number within [lo, hi] (see range_check for lo_open and integer)."""
    return lambda k, v: range_check(k, v, lo, hi, **kw)

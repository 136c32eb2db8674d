"""Checks for scene values: each takes the key (for the message) and the value, returns the value parsed
or raises a one-line UserError naming the key. Shared by the scene's own tables and the keys each effect
declares (vkd20/effects/)."""

from __future__ import annotations

import math
from typing import Any

from vkd20.errors import UserError, show

Vec3 = tuple[float, float, float]

# Numbers that reach the shaders as they are (intensities, exponents, levels) lie within +-MAX_VALUE:
# beyond it float32 products of them overflow. Lengths and points (the camera, the light, the relief's
# depth) are different: they stay float64 on the CPU and reach the GPU relative to the eye and divided by
# the mesh's size (vkd20/scene/world.py), so they may take any value whose square float64 still holds.
MAX_VALUE = 1e6
MAX_LENGTH = 1e150        # 1e150^2 = 1e300 < 1.8e308: squared distances stay finite in float64
MIN_FOV = 1e-3            # degrees: the projection's 1/tan(fov/2) = 1.1e5, a frame 2e-5 rad across
MAX_DEPTH_RATIO = 1e7     # far / near with standard depth: beyond it a 32-bit float depth buffer cannot
                          # tell the die's faces apart (reversed depth has no such limit: vkd20/scene/camera.py)
MIN_SIGMA = 0.05          # texels; below it the Gaussian's exp(-d^2 / 2 sigma^2) is 0/0 at the centre


def number_check(key: str, v: Any, limit: float = MAX_VALUE) -> float:
    if isinstance(v, bool) or not isinstance(v, int | float):
        raise UserError(f"{key}: expected a number, got {show(v)}")
    if not math.isfinite(v):
        raise UserError(f"{key}: must be finite, got {show(v)}")
    if abs(v) > limit:
        raise UserError(f"{key}: must lie within +-{limit:g}, got {v:g}")
    return float(v)


def length_check(key: str, v: Any, *, positive: bool = False, infinite: bool = False) -> float:
    """A length in world units (any magnitude float64 squares); positive: > 0; infinite: inf allowed."""
    if infinite and (v == math.inf or v == "inf"):      # TOML's inf, or the sidecar's "inf" (strict JSON)
        return math.inf
    x = number_check(key, v, MAX_LENGTH)
    if positive and not x > 0:
        raise UserError(f"{key}: must be > 0, got {show(v)}")
    if x != 0 and abs(x) < 1 / MAX_LENGTH:
        raise UserError(f"{key}: must be 0 or of magnitude at least {1 / MAX_LENGTH:g}, got {v:g}")
    return x


def point_check(key: str, v: Any) -> Vec3:
    """A point in the world (float64, within +-MAX_LENGTH)."""
    return vec3_check(key, v, limit=MAX_LENGTH)


def range_check(key: str, v: Any, lo: float | None = None, hi: float | None = None, *, lo_open: bool = False,
           integer: bool = False, limit: float = MAX_VALUE) -> float | int:
    x = number_check(key, v, limit)
    if integer and x != int(x):
        raise UserError(f"{key}: expected an integer, got {show(v)}")
    if lo is not None and (x < lo or (lo_open and x == lo)):
        raise UserError(f"{key}: must be {'>' if lo_open else '>='} {lo:g}, got {show(v)}")
    if hi is not None and x > hi:
        raise UserError(f"{key}: must be <= {hi:g}, got {show(v)}")
    return int(x) if integer else x


def vec3_check(key: str, v: Any, lo: float | None = None, hi: float | None = None, *,
               limit: float = MAX_VALUE) -> Vec3:
    if not isinstance(v, list | tuple) or len(v) != 3:
        raise UserError(f"{key}: expected a list of 3 numbers, got {show(v)}")
    return tuple(range_check(f"{key}[{i}]", x, lo, hi, limit=limit) for i, x in enumerate(v))  # type: ignore[return-value]


def choice_check(key: str, v: Any, choices) -> str:
    if v not in choices:
        raise UserError(f"{key}: must be one of {', '.join(choices)}; got {show(v)}")
    return v


def bool_check(key: str, v: Any) -> bool:
    if not isinstance(v, bool):         # 1 == True in Python; a TOML `fit = 1` is a mistake
        raise UserError(f"{key}: expected true or false, got {show(v)}")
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


def optional_string_check(key: str, v: Any) -> str:
    """A non-empty string, or "" for none (a texture a material may not have, the rest pose)."""
    return v if v == "" else string_check(key, v)




def choice(*choices):
    """A check that accepts one of `choices`."""
    return lambda k, v: choice_check(k, v, choices)


def in_range(lo: float | None = None, hi: float | None = None, **kw):
    """A check for a number within [lo, hi] (see range_check for lo_open and integer)."""
    return lambda k, v: range_check(k, v, lo, hi, **kw)

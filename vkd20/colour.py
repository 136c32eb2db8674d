"""The sRGB transfer functions, once: scene colours, 8-bit readback, PNG output and the asset generators.

Albedo and environment images and every colour a scene names are sRGB-encoded; shading happens in linear
light; normal and displacement maps and the data views are never encoded.
"""

from __future__ import annotations

import numpy as np


def srgb_encode(linear: np.ndarray) -> np.ndarray:
    """Linear light in [0, 1] (clipped) -> sRGB-encoded [0, 1], IEC 61966-2-1."""
    c = np.clip(linear, 0.0, 1.0)
    return np.where(c <= 0.0031308, 12.92 * c, 1.055 * np.power(c, 1 / 2.4) - 0.055)


def srgb_decode(encoded: np.ndarray) -> np.ndarray:
    """sRGB-encoded [0, 1] -> linear light, in float64."""
    c = np.asarray(encoded, dtype=np.float64)
    return np.where(c <= 0.04045, c / 12.92, np.power((c + 0.055) / 1.055, 2.4))


def to_u8(unit: np.ndarray) -> np.ndarray:
    """[0, 1] -> uint8 with rounding (values outside are clipped)."""
    return np.round(np.clip(unit, 0, 1) * 255).astype(np.uint8)


# 8-bit -> float32 by table: the same values as the float64 formula rounded to float32, for a fraction of
# the time and no full-frame float64 temporaries (a 16384^2 frame would need 8 GiB of them).
_UNORM_LUT = (np.arange(256, dtype=np.float64) / 255.0).astype(np.float32)
_SRGB_LUT = srgb_decode(np.arange(256, dtype=np.float64) / 255.0).astype(np.float32)


def decode_rgba8(pixels: np.ndarray, srgb: bool) -> np.ndarray:
    """uint8 H x W x 4 (sRGB-encoded RGB when srgb, else raw) -> float32 linear RGB + alpha in [0, 1]."""
    out = np.empty(pixels.shape, np.float32)
    out[..., :3] = (_SRGB_LUT if srgb else _UNORM_LUT)[pixels[..., :3]]
    out[..., 3:] = _UNORM_LUT[pixels[..., 3:]]
    return out


def encode_rgba8(image: np.ndarray, srgb: bool) -> np.ndarray:
    """float H x W x 4 (linear RGB when srgb, else raw data) -> uint8, as an 8-bit target would store it."""
    out = np.empty(image.shape, np.uint8)
    rgb = image[..., :3]
    out[..., :3] = to_u8(srgb_encode(rgb) if srgb else rgb)
    out[..., 3:] = to_u8(image[..., 3:])
    return out

"""The sRGB transfer functions, once: scene colours, 8-bit readback, PNG output and the asset generators.

Albedo and environment images and every colour a scene names are sRGB-encoded; shading happens in linear
light; normal and displacement maps and the data views are never encoded.
"""

from __future__ import annotations

import numpy as np

COLOR_VIEWS = ("shaded", "albedo")   # the views whose pixels are colour: sRGB-encoded at 8 bits; others are data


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


# ---- tone mapping: radiance above 1 shown in an 8-bit image ([output] tonemap, vkd20/output/tonemap.py) ----
TONEMAPS = ("none", "pbr-neutral", "aces")
# Hill's ACES fit as the glTF Sample Viewer writes it (tonemapping.glsl): GLSL's column-major mat3s, so each
# row here is one column and a colour c maps to c @ M.
_ACES_IN = np.array([[0.59719, 0.07600, 0.02840], [0.35458, 0.90834, 0.13383], [0.04823, 0.01566, 0.83777]])
_ACES_OUT = np.array([[1.60475, -0.10208, -0.00327], [-0.53108, 1.10813, -0.07276], [-0.07367, -0.00605, 1.07602]])


def _pbr_neutral(c: np.ndarray) -> np.ndarray:
    """Khronos PBR Neutral (2024): a small toe offset, identity up to 0.76, then a hue-keeping shoulder
    that desaturates toward white."""
    start, desaturation = 0.8 - 0.04, 0.15
    x = c.min(axis=-1, keepdims=True)
    c = c - np.where(x < 0.08, x - 6.25 * x * x, 0.04)
    peak = c.max(axis=-1, keepdims=True)
    d = 1.0 - start
    new_peak = 1.0 - d * d / (np.maximum(peak, start) + d - start)
    scaled = c * (new_peak / np.maximum(peak, 1e-12))
    g = 1.0 - 1.0 / (desaturation * (peak - new_peak) + 1.0)
    return np.where(peak < start, c, scaled * (1 - g) + new_peak * g)


def _aces_hill(c: np.ndarray) -> np.ndarray:
    v = c @ _ACES_IN
    v = (v * (v + 0.0245786) - 0.000090537) / (v * (0.983729 * v + 0.4329510) + 0.238081)
    return np.clip(v @ _ACES_OUT, 0.0, 1.0)


def tonemap(linear_rgb: np.ndarray, operator: str, exposure: float = 1.0) -> np.ndarray:
    """Linear radiance (..., 3) -> linear display values in [0, 1] (then sRGB-encoded like any colour)."""
    c = np.asarray(linear_rgb, np.float64) * exposure
    if operator == "none":
        return np.clip(c, 0.0, 1.0)
    if operator == "pbr-neutral":
        return np.clip(_pbr_neutral(c), 0.0, 1.0)
    if operator == "aces":
        return _aces_hill(c)
    raise ValueError(f"unknown tone mapping {operator!r}")

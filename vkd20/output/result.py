"""One rendered frame as numpy arrays, with the facts of how it was made (the sidecar).

Pixels stay in the form the target produced them: an 8-bit frame keeps its uint8 pixels and decodes
them to float only when `.image` is read (by table, see vkd20/colour.py); a float frame encodes to 8 bits
only when `.rgba8` is read. Row 0 is the top of the image in both.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from vkd20.colour import decode_rgba8, encode_rgba8


class RenderResult:
    """`image` float32 H x W x 4 (linear RGB, or raw data for the data views, plus coverage);
    `rgba8` uint8 H x W x 4 (sRGB-encoded for the colour views); `depth` float32 H x W eye-space
    distance along -z (inf where the die does not cover the pixel) when `render(..., depth=True)`;
    `sidecar` the JSON-ready facts; `save(path)` writes PNG/NPY plus OUT.png.json atomically."""

    def __init__(self, *, sidecar: dict | Callable[[], dict], srgb: bool, image: np.ndarray | None = None,
                 pixels: np.ndarray | None = None, depth: np.ndarray | None = None,
                 display: Callable[[np.ndarray], np.ndarray] | None = None):
        if (image is None) == (pixels is None):
            raise ValueError("a RenderResult holds either a float image or 8-bit pixels")
        self._image = image
        self.pixels = pixels           # uint8 as stored in an 8-bit target; None for a float frame
        self._sidecar = sidecar       # or a callable that builds it: paid only when read
        self.srgb = srgb               # colour views are sRGB-encoded at 8 bits; data views never
        self.depth = depth
        self.display = display         # float frame -> its 8-bit RGBA ([output] tonemap), None: encode as is

    @property
    def sidecar(self) -> dict:
        if callable(self._sidecar):
            self._sidecar = self._sidecar()
        return self._sidecar

    @property
    def image(self) -> np.ndarray:
        if self._image is None:
            self._image = decode_rgba8(self.pixels, self.srgb)
        return self._image

    @property
    def rgba8(self) -> np.ndarray:
        if self.pixels is not None:
            return self.pixels
        return self.display(self._image) if self.display is not None else encode_rgba8(self._image, self.srgb)

    @property
    def size(self) -> tuple[int, int]:
        h, w = (self.pixels if self.pixels is not None else self._image).shape[:2]
        return w, h

    def to_pil(self, alpha: bool = False):
        """A PIL image of the 8-bit pixels: RGB (as the PNG is written), or RGBA with coverage in alpha."""
        from PIL import Image

        px = self.rgba8
        return Image.fromarray(np.ascontiguousarray(px if alpha else px[..., :3]))

    def save(self, path, compress_level: int = 3):
        """OUT.png (8-bit RGB) or OUT.npy (float32 RGBA) plus OUT.png.json, both or neither."""
        from vkd20.output.images import write_render

        write_render(path, self, compress_level)
        return path

    def _repr_png_(self) -> bytes:      # Jupyter shows the frame
        from vkd20.atomic import png_bytes

        return png_bytes(np.ascontiguousarray(self.rgba8[..., :3]), 1)

    def __repr__(self) -> str:
        w, h = self.size
        s = self.sidecar
        effects = "+".join(s.get("effects", [])) or "no effects"
        gpu = s.get("timings", {}).get("gpu_ms")
        kind = "8-bit" if self.pixels is not None else "float"
        return (f"<RenderResult {w}x{h} {s.get('view', '?')} {effects} {kind}"
                + (f" gpu {gpu:.1f} ms>" if gpu is not None else ">"))

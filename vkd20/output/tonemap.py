"""[output] tonemap and exposure applied to a frame's 8-bit image, never to its radiance.

An 8-bit frame of a tone-mapped scene is rendered into the float target and mapped here (the fixed-point
target would clip at 1 before any operator saw the light); a float frame keeps its radiance in `.image`
and maps only what `.rgba8` (a PNG, a preview) shows. The sidecar's "tonemap" says which was applied.
"""

from __future__ import annotations

import numpy as np

from vkd20.colour import COLOR_VIEWS, encode_rgba8, tonemap
from vkd20.output.result import RenderResult


def active(scene) -> bool:
    """Whether the scene's 8-bit image differs from clipping its radiance."""
    return scene.view in COLOR_VIEWS and (scene.output.tonemap != "none" or scene.output.exposure != 1.0)


def target_precision(scene, precision: str) -> str:
    """The precision to render at for a requested one: float whenever a tone-mapped 8-bit image is wanted."""
    return "float" if precision == "8bit" and active(scene) else precision


def display(scene):
    """The function from a float RGBA frame to the 8-bit RGBA it shows, or None to encode as is."""
    if not active(scene):
        return None
    op, exposure = scene.output.tonemap, scene.output.exposure

    def encode(image: np.ndarray) -> np.ndarray:
        shown = np.concatenate([tonemap(image[..., :3], op, exposure), image[..., 3:]], axis=-1)
        return encode_rgba8(shown, True)
    return encode


def finish(result: RenderResult, scene, precision: str) -> RenderResult:
    """A frame rendered at target_precision() as the precision asked for: 8-bit pixels mapped from the
    radiance, or the float frame with its display mapping; the sidecar records it."""
    encode = display(scene)
    if encode is None:
        return result
    facts = {"operator": scene.output.tonemap, "exposure": scene.output.exposure,
             "applied_to": "the 8-bit pixels" if precision == "8bit" else "the 8-bit preview (.rgba8), not .image"}
    def sidecar() -> dict:       # still built only when read: result.sidecar is
        return {**result.sidecar, "tonemap": facts}
    if precision == "8bit":
        return RenderResult(pixels=encode(result.image), sidecar=sidecar, srgb=True, depth=result.depth)
    return RenderResult(image=result.image, sidecar=sidecar, srgb=True, depth=result.depth, display=encode)

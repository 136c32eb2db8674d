"""docs/porting.md's "what goes wrong" gallery: three porting mistakes made on purpose, rendered by vkd20.

Each mistake is a patch of one function for the duration of a `with` block, so the renderers themselves stay
correct and the figure shows exactly what that one line changes:

- the projection without Vulkan's y flip (`camera.projection_matrix` with row 1 not negated): the image comes
  out upside down and, the winding being reversed with it, the back faces are drawn instead of the front;
- the TES's winding for the other domain origin (the GL twin given the Vulkan TES's `cw` unchanged): the
  tessellated triangles wind the other way and back-face culling removes the front of the die;
- GL's default minification filter (`GL_NEAREST_MIPMAP_LINEAR`) on a texture with level 0 only: the texture
  is incomplete and samples black (the lab's "no visible texture at all"); Vulkan has no such rule.
"""

from __future__ import annotations

import contextlib
import re
from collections.abc import Iterator

import numpy as np

from vkd20.scene.schema import Scene, load_scene, with_overrides

GL_NEAREST_MIPMAP_LINEAR = 0x2702
GL_TEXTURE_MIN_FILTER = 0x2801
GL_TEXTURE_MAX_LEVEL = 0x813D
GL_MAX_LEVEL_DEFAULT = 1000


@contextlib.contextmanager
def no_y_flip() -> Iterator[None]:
    from vkd20.scene import camera

    original = camera.projection_matrix

    def unflipped(cam, aspect: float) -> np.ndarray:
        p = original(cam, aspect)
        p[1, 1] = -p[1, 1]
        return p

    camera.projection_matrix = unflipped
    try:
        yield
    finally:
        camera.projection_matrix = original


@contextlib.contextmanager
def tes_winding_kept() -> Iterator[None]:
    """The GL twin without its one rewrite for the domain origin (the Vulkan TES's `cw` kept)."""
    from vkd20.gl import renderer

    original = renderer.to_gl

    def kept(name: str, defines: dict, constants: dict) -> str:
        text = original(name, defines, constants)
        if name.endswith(".tese"):
            text = re.sub(r"(layout\s*\(\s*triangles[^)]*)\bccw\s*\)", r"\1cw)", text)
        return text

    renderer.to_gl = kept
    try:
        yield
    finally:
        renderer.to_gl = original


@contextlib.contextmanager
def gl_default_min_filter() -> Iterator[None]:
    """The lab's situation in the twin: every sampler with GL's default minification filter and every texture
    with GL's default GL_TEXTURE_MAX_LEVEL (1000), whatever levels it was given."""
    from vkd20.gl import renderer, textures

    new_sampler, upload = renderer._new_sampler, textures.upload

    def default_filter(ctx, gl, s, cube: bool, mipmapped: bool):
        smp = new_sampler(ctx, gl, s, cube, mipmapped)
        gl.glSamplerParameteri(smp._glo, GL_TEXTURE_MIN_FILTER, GL_NEAREST_MIPMAP_LINEAR)
        return smp

    def default_max_level(gl, src):
        tex = upload(gl, src)
        gl.glBindTexture(tex.target, tex.glo)
        gl.glTexParameteri(tex.target, GL_TEXTURE_MAX_LEVEL, GL_MAX_LEVEL_DEFAULT)
        gl.glBindTexture(tex.target, 0)
        return tex

    renderer._new_sampler, textures.upload = default_filter, default_max_level
    try:
        yield
    finally:
        renderer._new_sampler, textures.upload = new_sampler, upload


def gallery_scenes(size: int) -> dict[str, Scene]:
    sz = {"size": [size, size]}
    return {"texture": with_overrides(load_scene("lab3-1-texture"), **sz, **{"sampler.mipmap": "none"}),
            "tessellated": with_overrides(load_scene("lab3-4-as-written"), **sz)}


def gallery(vulkan, gl, size: int = 256) -> list[tuple[str, np.ndarray]]:
    """(label, float RGBA image) panels: each mistake beside the frame without it. `gl` is a factory of
    GLRenderer (a new one per patch: the twin caches programs and samplers)."""
    scenes = gallery_scenes(size)
    panels = [("right (Vulkan)", vulkan.render(scenes["texture"]).image)]
    with no_y_flip():
        panels.append(("projection without the y flip", vulkan.render(scenes["texture"]).image))
    with gl() as twin:
        panels.append(("GL: the lab's ccw TES", twin.render(scenes["tessellated"]).image))
    with tes_winding_kept(), gl() as twin:
        panels.append(("GL: Vulkan's cw TES kept", twin.render(scenes["tessellated"]).image))
    with gl_default_min_filter(), gl() as twin:
        panels.append(("GL: default MIN_FILTER, 1 level", twin.render(scenes["texture"]).image))
    return panels


def difference(vulkan, gl, size: int = 256, gain: float = 64.0) -> list[tuple[str, np.ndarray]]:
    """The same scene through both APIs and their difference, amplified (8-bit levels x gain)."""
    scene = gallery_scenes(size)["texture"]
    a = vulkan.render(scene, precision="8bit").rgba8[..., :3].astype(np.int32)
    with gl() as twin:
        b = twin.render(scene, precision="8bit").rgba8[..., :3].astype(np.int32)
    diff = np.clip(np.abs(a - b) * gain, 0, 255).astype(np.uint8)
    return [("Vulkan", a.astype(np.uint8)), ("OpenGL (the twin)", b.astype(np.uint8)),
            (f"difference x {gain:g} (max {int(np.abs(a - b).max())} levels)", diff)]

"""vkd20: a headless Vulkan renderer of a 20-sided die, ported from an OpenGL mapping-techniques lab.

    with vkd20.Renderer() as r:
        result = r.render(vkd20.load_scene("full"))
        result.image  # float32 H x W x 4, linear RGB + coverage, row 0 at the top

Heavy modules (the Vulkan binding, numpy) load on first use, so `python -m vkd20.spirv` needs neither.
"""

from __future__ import annotations

__all__ = ["Renderer", "RenderResult", "Scene", "load_scene"]


def __getattr__(name: str):
    if name in ("Renderer", "RenderResult"):
        from vkd20 import renderer

        return getattr(renderer, name)
    if name in ("Scene", "load_scene"):
        from vkd20 import scene

        return getattr(scene, name)
    raise AttributeError(name)

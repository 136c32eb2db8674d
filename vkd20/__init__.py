"""vkd20: a headless Vulkan renderer of a 20-sided die, ported from an OpenGL mapping-techniques lab.

    import vkd20
    scene = vkd20.load_scene("full").replace(size=(512, 512), camera_eye=vkd20.orbit_eye(30, 20, 4.0))
    with vkd20.Renderer() as r:
        frame = r.render(scene, precision="8bit")
    frame.rgba8      # uint8 H x W x 4, sRGB, row 0 at the top
    frame.image      # float32 H x W x 4, linear RGB + coverage
    frame.save("d20.png")   # and d20.png.json, atomically
    with vkd20.Renderer() as r:             # many frames: one device, one set of caches
        frames = [f.rgba8 for f in r.render_many(vkd20.turntable(scene, 24), precision="8bit")]

Heavy modules (the Vulkan binding, numpy) load on first use, so `python -m vkd20.frame.spirv` needs neither.
"""

from __future__ import annotations

__version__ = "0.2.0"

_LAZY = {
    "Renderer": "vkd20.renderer", "RenderResult": "vkd20.output.result",
    "Scene": "vkd20.scene.schema", "load_scene": "vkd20.scene.schema", "with_overrides": "vkd20.scene.schema",
    "preset_names": "vkd20.scene.schema", "orbit_eye": "vkd20.scene.camera", "turntable": "vkd20.scene.motion",
    "UserError": "vkd20.errors", "RenderError": "vkd20.errors",
}
__all__ = ["__version__", *_LAZY]


def __getattr__(name: str):
    if name in _LAZY:
        import importlib

        return getattr(importlib.import_module(_LAZY[name]), name)
    raise AttributeError(f"module 'vkd20' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))

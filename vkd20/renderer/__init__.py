"""The Vulkan back end, a stage of its own as the GL twin's (vkd20/gl) is: `Renderer` (vulkan_renderer.py) turns a
scene into a frame description (vkd20/frame), the frame's objects on a device (device.py, buffers.py) and its
command buffer (commands.py), then reads the image back.

    with Renderer() as r:
        for az in range(0, 360, 30):
            result = r.render(with_overrides(scene, **{"camera.eye": orbit_eye(az, 20, 3.4)}))
"""

from vkd20.renderer.vulkan_renderer import Renderer, frame_bytes

__all__ = ["Renderer", "frame_bytes"]

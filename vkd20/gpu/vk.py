"""Imports the cffi Vulkan binding with a one-line error when the loader library is missing."""

from vkd20.errors import UserError

try:
    import vulkan as vk  # noqa: F401  (re-exported)
    from vulkan import ffi  # noqa: F401
except OSError as exc:  # the binding dlopen()s libvulkan.so.1 at import
    raise UserError("the Vulkan loader libvulkan.so.1 is missing: install the Debian package libvulkan1") from exc

VK_API_1_1 = vk.VK_MAKE_VERSION(1, 1, 0)  # the binding has no VK_API_VERSION_1_1 constant

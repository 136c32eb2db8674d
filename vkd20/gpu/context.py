"""Instance, validation messenger, physical-device choice, logical device, queue and one-shot submits."""

from __future__ import annotations

import contextlib
import os
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field

from vkd20.errors import GPUHang, RenderError, UserError
from vkd20.gpu.vk import VK_API_1_1, ffi, vk

VALIDATION_LAYER = "VK_LAYER_KHRONOS_validation"
# A software rasteriser is slow, but a minute means a hang. VKD20_FENCE_TIMEOUT_S overrides it (tests).
FENCE_TIMEOUT_NS = int(float(os.environ.get("VKD20_FENCE_TIMEOUT_S", "60")) * 1e9)


@dataclass
class ValidationMessage:
    severity: str
    text: str


@dataclass
class ValidationLog:
    """Messages from VK_EXT_debug_utils. Warnings and errors are failures; info/verbose are ignored."""

    messages: list[ValidationMessage] = field(default_factory=list)

    def problems(self) -> list[ValidationMessage]:
        return [m for m in self.messages if m.severity in ("warning", "error")]


# The binding keeps one Python callback per callback type in a module global, so one messenger
# is live per process: this is the log it writes into.
_ACTIVE_LOG: ValidationLog | None = None


def _severity_name(bits: int) -> str:
    if bits & vk.VK_DEBUG_UTILS_MESSAGE_SEVERITY_ERROR_BIT_EXT:
        return "error"
    if bits & vk.VK_DEBUG_UTILS_MESSAGE_SEVERITY_WARNING_BIT_EXT:
        return "warning"
    if bits & vk.VK_DEBUG_UTILS_MESSAGE_SEVERITY_INFO_BIT_EXT:
        return "info"
    return "verbose"


def _on_message(severity, types, data, user_data):  # noqa: ARG001 (signature fixed by Vulkan)
    text = ffi.string(data.pMessage).decode(errors="replace") if data.pMessage else ""
    if _ACTIVE_LOG is not None:
        _ACTIVE_LOG.messages.append(ValidationMessage(_severity_name(severity), text))
    return 0


@dataclass(frozen=True)
class DeviceInfo:
    name: str
    driver: str
    api_version: str
    limits: dict


class Instance:
    """The VkInstance, its validation messenger and the chosen physical device.

    One per process is enough: devices with different feature sets are made from it.
    """

    def __init__(self, *, validation: bool | str = False, device_name: str | None = None):
        """validation: the Khronos layer through a debug-utils messenger; "sync" adds its synchronization
        validation (VK_VALIDATION_FEATURE_ENABLE_SYNCHRONIZATION_VALIDATION_EXT: hazards between commands)."""
        self.validation = validation
        self.log = ValidationLog()
        self.instance = None
        self.messenger = None
        try:
            self._create_instance()
            self._pick_physical_device(device_name)
        except BaseException:
            self.close()
            raise

    def _create_instance(self) -> None:
        global _ACTIVE_LOG
        layers, extensions = [], []
        if self.validation:
            available = {_text(p.layerName) for p in vk.vkEnumerateInstanceLayerProperties()}
            if VALIDATION_LAYER not in available:
                raise UserError(f"{VALIDATION_LAYER} is not installed: install the Debian package "
                                "vulkan-validationlayers")
            layers = [VALIDATION_LAYER]
            extensions = [vk.VK_EXT_DEBUG_UTILS_EXTENSION_NAME]
        app = vk.VkApplicationInfo(pApplicationName="vkd20", applicationVersion=1, pEngineName="vkd20",
                                   engineVersion=1, apiVersion=VK_API_1_1)
        messenger_info = None
        if self.validation:
            messenger_info = vk.VkDebugUtilsMessengerCreateInfoEXT(
                messageSeverity=(vk.VK_DEBUG_UTILS_MESSAGE_SEVERITY_WARNING_BIT_EXT
                                 | vk.VK_DEBUG_UTILS_MESSAGE_SEVERITY_ERROR_BIT_EXT),
                messageType=(vk.VK_DEBUG_UTILS_MESSAGE_TYPE_GENERAL_BIT_EXT
                             | vk.VK_DEBUG_UTILS_MESSAGE_TYPE_VALIDATION_BIT_EXT
                             | vk.VK_DEBUG_UTILS_MESSAGE_TYPE_PERFORMANCE_BIT_EXT),
                pfnUserCallback=_on_message)
        chain = messenger_info
        if self.validation == "sync":         # kept in a named variable: the struct points into it
            features = vk.VkValidationFeaturesEXT(
                pEnabledValidationFeatures=[vk.VK_VALIDATION_FEATURE_ENABLE_SYNCHRONIZATION_VALIDATION_EXT],
                pNext=messenger_info)
            chain = features
        info = vk.VkInstanceCreateInfo(pApplicationInfo=app, ppEnabledLayerNames=layers or None,
                                       ppEnabledExtensionNames=extensions or None, pNext=chain)
        try:
            self.instance = vk.vkCreateInstance(info, None)
        except (vk.VkErrorIncompatibleDriver, vk.VkErrorInitializationFailed) as exc:
            raise UserError("no Vulkan driver found: install the Debian package mesa-vulkan-drivers "
                            "(lavapipe)") from exc
        if self.validation:
            _ACTIVE_LOG = self.log
            create = vk.vkGetInstanceProcAddr(self.instance, "vkCreateDebugUtilsMessengerEXT")
            self.messenger = create(self.instance, messenger_info, None)

    def _pick_physical_device(self, wanted: str | None) -> None:
        devices = list(vk.vkEnumeratePhysicalDevices(self.instance))
        if not devices:
            raise UserError("no Vulkan device found: install the Debian package mesa-vulkan-drivers (lavapipe)")
        props = [vk.vkGetPhysicalDeviceProperties(d) for d in devices]
        names = [_text(p.deviceName) for p in props]
        if wanted:
            matches = [i for i, n in enumerate(names) if wanted.lower() in n.lower()]
            if not matches:
                raise UserError(f"no Vulkan device matches --device {wanted!r}; available: {', '.join(names)}")
            idx = matches[0]
        else:
            lvp = [i for i, n in enumerate(names) if "llvmpipe" in n.lower()]
            idx = lvp[0] if lvp else 0
        self.physical = devices[idx]
        self.properties = props[idx]
        self.limits = props[idx].limits
        self.device_name = names[idx]
        self.supported_features = vk.vkGetPhysicalDeviceFeatures(self.physical)
        self.memory_properties = vk.vkGetPhysicalDeviceMemoryProperties(self.physical)
        families = vk.vkGetPhysicalDeviceQueueFamilyProperties(self.physical)
        graphics = [i for i, f in enumerate(families) if f.queueFlags & vk.VK_QUEUE_GRAPHICS_BIT]
        if not graphics:
            raise UserError(f"device {self.device_name} has no graphics queue")
        self.queue_family = graphics[0]
        self.timestamp_valid_bits = families[self.queue_family].timestampValidBits

    def close(self) -> None:
        global _ACTIVE_LOG
        if self.instance is not None:
            if self.messenger is not None:
                destroy = vk.vkGetInstanceProcAddr(self.instance, "vkDestroyDebugUtilsMessengerEXT")
                destroy(self.instance, self.messenger, None)
                self.messenger = None
            vk.vkDestroyInstance(self.instance, None)
            self.instance = None
        if _ACTIVE_LOG is self.log:
            _ACTIVE_LOG = None


class Context:
    """One logical device with exactly the features asked for, its queue and a command buffer."""

    def __init__(self, instance: Instance, features: frozenset[str] = frozenset()):
        self.gpu = instance
        self.hung = False
        self.in_flight = False           # a submission not yet waited for (start())
        self._deferred: dict[int, Callable[[object], None]] = {}     # id(owner) -> commands (defer())
        self.features = frozenset(features)
        self.physical = instance.physical
        self.properties = instance.properties
        self.limits = instance.limits
        self.device_name = instance.device_name
        self.memory_properties = instance.memory_properties
        self.queue_family = instance.queue_family
        self.timestamp_valid_bits = instance.timestamp_valid_bits
        self.log = instance.log
        self.device = None
        missing = [f for f in sorted(self.features) if not getattr(instance.supported_features, f)]
        if missing:
            raise UserError(f"device {self.device_name} lacks the feature(s) {', '.join(missing)}")
        try:
            self._create_device()
        except BaseException:
            self.close()
            raise

    def _create_device(self) -> None:
        enabled = vk.VkPhysicalDeviceFeatures(**{f: vk.VK_TRUE for f in sorted(self.features)})
        queue_info = vk.VkDeviceQueueCreateInfo(queueFamilyIndex=self.queue_family, queueCount=1,
                                                pQueuePriorities=[1.0])
        info = vk.VkDeviceCreateInfo(pQueueCreateInfos=[queue_info], pEnabledFeatures=enabled)
        self.device = vk.vkCreateDevice(self.physical, info, None)
        self.queue = vk.vkGetDeviceQueue(self.device, self.queue_family, 0)
        pool_info = vk.VkCommandPoolCreateInfo(
            queueFamilyIndex=self.queue_family, flags=vk.VK_COMMAND_POOL_CREATE_RESET_COMMAND_BUFFER_BIT)
        self.command_pool = vk.vkCreateCommandPool(self.device, pool_info, None)
        alloc = vk.VkCommandBufferAllocateInfo(commandPool=self.command_pool,
                                               level=vk.VK_COMMAND_BUFFER_LEVEL_PRIMARY, commandBufferCount=1)
        self.command_buffer = vk.vkAllocateCommandBuffers(self.device, alloc)[0]
        self.fence = vk.vkCreateFence(self.device, vk.VkFenceCreateInfo(), None)

    # ---- facts ----------------------------------------------------------------------------------
    def info(self) -> DeviceInfo:
        """The device's name, driver and limits (queried once: they cannot change)."""
        if getattr(self, "_info", None) is None:
            self._info = self._query_info()
        return self._info

    def _query_info(self) -> DeviceInfo:
        p = self.properties
        v = p.apiVersion
        api = f"{vk.VK_VERSION_MAJOR(v)}.{vk.VK_VERSION_MINOR(v)}.{vk.VK_VERSION_PATCH(v)}"
        drv = vk.VkPhysicalDeviceDriverProperties()
        props2 = vk.VkPhysicalDeviceProperties2(pNext=drv)
        vk.vkGetPhysicalDeviceProperties2(self.physical, props2)
        driver = f"{_text(drv.driverName)}: {_text(drv.driverInfo)}"
        lim = self.limits
        limits = {
            "max_per_stage_descriptor_samplers": lim.maxPerStageDescriptorSamplers,
            "max_per_stage_descriptor_sampled_images": lim.maxPerStageDescriptorSampledImages,
            "max_descriptor_set_samplers": lim.maxDescriptorSetSamplers,
            "max_tessellation_generation_level": lim.maxTessellationGenerationLevel,
            "max_tessellation_patch_size": lim.maxTessellationPatchSize,
            "framebuffer_color_sample_counts": _sample_counts(lim.framebufferColorSampleCounts),
            "framebuffer_depth_sample_counts": _sample_counts(lim.framebufferDepthSampleCounts),
            "max_sampler_anisotropy": float(lim.maxSamplerAnisotropy),
            "max_image_dimension_2d": lim.maxImageDimension2D,
            "max_image_dimension_cube": lim.maxImageDimensionCube,
            "timestamp_period_ns": float(lim.timestampPeriod),
            "timestamp_valid_bits": self.timestamp_valid_bits,
        }
        return DeviceInfo(self.device_name, driver, api, limits)

    def memory_type(self, type_bits: int, flags: int) -> int:
        found = self.find_memory_type(type_bits, flags)
        if found is None:
            raise RenderError(f"no memory type with flags {flags:#x} for bits {type_bits:#x}")
        return found

    def find_memory_type(self, type_bits: int, flags: int) -> int | None:
        """The first memory type allowed by type_bits with all of flags, or None."""
        mp = self.memory_properties
        return next((i for i in range(mp.memoryTypeCount)
                     if type_bits & (1 << i) and (mp.memoryTypes[i].propertyFlags & flags) == flags), None)

    def format_supports(self, fmt: int, features: int, optimal: bool = True) -> bool:
        props = vk.vkGetPhysicalDeviceFormatProperties(self.physical, fmt)
        have = props.optimalTilingFeatures if optimal else props.linearTilingFeatures
        return (have & features) == features

    # ---- submission -----------------------------------------------------------------------------
    @contextlib.contextmanager
    def recording(self) -> Iterator[object]:
        """Record into the context's command buffer, then submit and wait on the fence."""
        cb = self._begin()
        yield cb
        vk.vkEndCommandBuffer(cb)
        self._submit(cb)
        self.wait()

    def run(self, record: Callable[[object], None]) -> None:
        with self.recording() as cb:
            record(cb)

    def start(self, record: Callable[[object], None]) -> None:
        """Record and submit without waiting, so that the CPU can prepare the next frame meanwhile; whatever
        the commands use stays untouched until wait() (every other submission waits for it first)."""
        cb = self._begin()
        record(cb)
        vk.vkEndCommandBuffer(cb)
        self._submit(cb)

    def defer(self, owner: object, record: Callable[[object], None]) -> None:
        """Commands recorded at the start of the next command buffer submitted, whichever it is (a host-
        written image's layout change): no submission, and no wait, of their own. A submission ahead in the
        queue (vkd20/gpu/warmup.py) would otherwise hold the CPU until it is done. cancel(owner) drops them."""
        self._deferred[id(owner)] = record

    def cancel(self, owner: object) -> None:
        self._deferred.pop(id(owner), None)

    def record_deferred(self, cb) -> None:
        """Record what defer() holds into cb, which is submitted next."""
        deferred, self._deferred = self._deferred, {}
        for record in deferred.values():
            record(cb)

    def _begin(self):
        self.wait()                      # a frame still in flight owns the command buffer and the fence
        cb = self.command_buffer
        vk.vkResetCommandBuffer(cb, 0)
        vk.vkBeginCommandBuffer(cb, vk.VkCommandBufferBeginInfo(
            flags=vk.VK_COMMAND_BUFFER_USAGE_ONE_TIME_SUBMIT_BIT))
        self.record_deferred(cb)
        return cb

    def _submit(self, cb) -> None:
        submit = vk.VkSubmitInfo(pCommandBuffers=[cb])
        vk.vkResetFences(self.device, 1, [self.fence])
        vk.vkQueueSubmit(self.queue, 1, [submit], self.fence)
        self.in_flight = True

    def wait(self) -> None:
        """Wait for the last submission, if it is still in flight."""
        if not self.in_flight:
            return
        self.in_flight = False
        wait_for_fence(self, self.fence)

    @property
    def abandoned(self) -> bool:
        """True after a GPU hang (or close): objects on this device must not be destroyed."""
        return self.hung or self.device is None

    def wait_idle(self) -> None:
        if self.device is not None and not self.hung:
            vk.vkDeviceWaitIdle(self.device)

    # ---- teardown -------------------------------------------------------------------------------
    def close(self) -> None:
        if self.hung:            # abandoned, see GPUHang: the process is about to exit
            self.device = None
            return
        if self.device is not None:
            vk.vkDeviceWaitIdle(self.device)
            if getattr(self, "fence", None):
                vk.vkDestroyFence(self.device, self.fence, None)
            if getattr(self, "command_pool", None):
                vk.vkDestroyCommandPool(self.device, self.command_pool, None)
            vk.vkDestroyDevice(self.device, None)  # validation reports leaked children here
            self.device = None


def wait_for_fence(ctx: Context, fence) -> None:
    try:
        vk.vkWaitForFences(ctx.device, 1, [fence], vk.VK_TRUE, FENCE_TIMEOUT_NS)
    except vk.VkTimeout as exc:  # the binding raises VK_TIMEOUT as an exception
        ctx.hung = True
        raise GPUHang(f"the GPU did not finish within {FENCE_TIMEOUT_NS / 1e9:g} s") from exc


def destroy(ctx: Context, destroy_fn, handle):
    """Destroy a handle that may never have been made (a constructor failed before it); returns None,
    to be stored back: `self.view = destroy(ctx, vk.vkDestroyImageView, self.view)`."""
    if handle is not None:
        destroy_fn(ctx.device, handle, None)
    return None


def _text(value) -> str:
    """The binding returns fixed char arrays sometimes as str, sometimes as cdata."""
    return value if isinstance(value, str) else ffi.string(value).decode()


def _sample_counts(bits: int) -> list[int]:
    return [n for n in (1, 2, 4, 8, 16, 32, 64) if bits & n]

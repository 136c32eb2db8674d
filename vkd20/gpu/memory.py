"""Buffers, images, samplers, staging uploads, mip generation by blits, and readback to numpy."""

from __future__ import annotations

import os
from dataclasses import dataclass, replace

import numpy as np

from vkd20.errors import RenderError
from vkd20.gpu.context import Context, destroy
from vkd20.gpu.vk import vk

HOST = vk.VK_MEMORY_PROPERTY_HOST_VISIBLE_BIT | vk.VK_MEMORY_PROPERTY_HOST_COHERENT_BIT
DEVICE = vk.VK_MEMORY_PROPERTY_DEVICE_LOCAL_BIT


class Buffer:
    """A host-visible buffer (staging, uniforms, vertices, readback)."""

    def __init__(self, ctx: Context, size: int, usage: int):
        self.ctx, self.size = ctx, int(size)
        self.buffer = self.memory = None
        try:                                 # a failed step releases what the earlier ones made
            self.buffer = vk.vkCreateBuffer(ctx.device, vk.VkBufferCreateInfo(
                size=self.size, usage=usage, sharingMode=vk.VK_SHARING_MODE_EXCLUSIVE), None)
            req = vk.vkGetBufferMemoryRequirements(ctx.device, self.buffer)
            self.memory = vk.vkAllocateMemory(ctx.device, vk.VkMemoryAllocateInfo(
                allocationSize=req.size, memoryTypeIndex=ctx.memory_type(req.memoryTypeBits, HOST)), None)
            vk.vkBindBufferMemory(ctx.device, self.buffer, self.memory, 0)
        except BaseException:
            self.close()
            raise

    def write(self, data: bytes | np.ndarray, offset: int = 0) -> None:
        self.write_many([data], offset)

    def write_many(self, parts, offset: int = 0) -> None:
        """Arrays or bytes one after the other from offset, each copied once, straight into the mapping
        (cffi's `mapped[:] = bytes` is 8x slower than numpy's copy, and joining first is another copy)."""
        views = [np.frombuffer(p, np.uint8) if isinstance(p, bytes | bytearray | memoryview)
                 else np.ascontiguousarray(p).reshape(-1).view(np.uint8) for p in parts]
        n = sum(v.size for v in views)
        if offset + n > self.size:
            raise RenderError(f"write of {n} bytes at {offset} overflows a {self.size}-byte buffer")
        if n == 0:
            return
        mapped = vk.vkMapMemory(self.ctx.device, self.memory, offset, n, 0)
        try:
            dst = np.frombuffer(mapped, np.uint8, count=n)
            at = 0
            for v in views:
                dst[at:at + v.size] = v
                at += v.size
        finally:
            vk.vkUnmapMemory(self.ctx.device, self.memory)

    def read(self, size: int | None = None) -> bytes:
        n = self.size if size is None else size
        mapped = vk.vkMapMemory(self.ctx.device, self.memory, 0, n, 0)
        data = bytes(mapped)  # copy before unmapping: the mapping dies with vkUnmapMemory
        vk.vkUnmapMemory(self.ctx.device, self.memory)
        return data

    def read_array(self, dtype, shape: tuple[int, ...]) -> np.ndarray:
        """The buffer's first bytes as a new array: one copy, straight out of the mapping."""
        n = int(np.prod(shape)) * np.dtype(dtype).itemsize
        mapped = vk.vkMapMemory(self.ctx.device, self.memory, 0, n, 0)
        try:
            return np.frombuffer(mapped, dtype=dtype, count=int(np.prod(shape))).reshape(shape).copy()
        finally:
            vk.vkUnmapMemory(self.ctx.device, self.memory)

    def close(self) -> None:
        if self.ctx.abandoned:      # after a GPU hang nothing is destroyed (see GPUHang)
            return
        self.buffer = destroy(self.ctx, vk.vkDestroyBuffer, self.buffer)
        self.memory = destroy(self.ctx, vk.vkFreeMemory, self.memory)


@dataclass(frozen=True)
class ImageSpec:
    width: int
    height: int
    format: int
    usage: int
    mip_levels: int = 1
    layers: int = 1
    samples: int = 1
    cube: bool = False
    linear: bool = False     # linear tiling in host-visible memory, written in place (upload_texture)

    @property
    def aspect(self) -> int:
        if self.format in (vk.VK_FORMAT_D32_SFLOAT, vk.VK_FORMAT_D16_UNORM):
            return vk.VK_IMAGE_ASPECT_DEPTH_BIT
        return vk.VK_IMAGE_ASPECT_COLOR_BIT


class Image:
    """An image with one view (2D, or cube when spec.cube): optimal tiling in device memory, or with
    spec.linear, linear tiling in memory that is device-local and host-visible, PREINITIALIZED, for
    write_levels()."""

    def __init__(self, ctx: Context, spec: ImageSpec):
        self.ctx, self.spec = ctx, spec
        info = vk.VkImageCreateInfo(
            flags=vk.VK_IMAGE_CREATE_CUBE_COMPATIBLE_BIT if spec.cube else 0,
            imageType=vk.VK_IMAGE_TYPE_2D, format=spec.format,
            extent=vk.VkExtent3D(width=spec.width, height=spec.height, depth=1),
            mipLevels=spec.mip_levels, arrayLayers=spec.layers, samples=spec.samples,
            tiling=vk.VK_IMAGE_TILING_LINEAR if spec.linear else vk.VK_IMAGE_TILING_OPTIMAL, usage=spec.usage,
            sharingMode=vk.VK_SHARING_MODE_EXCLUSIVE,
            initialLayout=vk.VK_IMAGE_LAYOUT_PREINITIALIZED if spec.linear else vk.VK_IMAGE_LAYOUT_UNDEFINED)
        self.image = self.memory = self.view = None
        try:                                 # a failed step releases what the earlier ones made
            self.image = vk.vkCreateImage(ctx.device, info, None)
            req = vk.vkGetImageMemoryRequirements(ctx.device, self.image)
            self.nbytes = req.size
            self.memory = vk.vkAllocateMemory(ctx.device, vk.VkMemoryAllocateInfo(
                allocationSize=req.size, memoryTypeIndex=ctx.memory_type(
                    req.memoryTypeBits, DEVICE | HOST if spec.linear else DEVICE)), None)
            vk.vkBindImageMemory(ctx.device, self.image, self.memory, 0)
            rng = self.subresource_range()
            view_info = vk.VkImageViewCreateInfo(
                image=self.image, viewType=vk.VK_IMAGE_VIEW_TYPE_CUBE if spec.cube else vk.VK_IMAGE_VIEW_TYPE_2D,
                format=spec.format, subresourceRange=rng)
            self.view = vk.vkCreateImageView(ctx.device, view_info, None)
        except BaseException:
            self.close()
            raise

    def write_levels(self, per_level: list[list[np.ndarray]]) -> None:
        """A linear image's texels in place, level by level, each level's layers (row 0 first), each row at
        the driver's pitch (vkGetImageSubresourceLayout): one copy, no staging buffer, no copy command."""
        mapped = vk.vkMapMemory(self.ctx.device, self.memory, 0, self.nbytes, 0)
        try:
            dst = np.frombuffer(mapped, np.uint8)
            for level, arrays in enumerate(per_level):
                for layer, a in enumerate(arrays):
                    lay = vk.vkGetImageSubresourceLayout(self.ctx.device, self.image, vk.VkImageSubresource(
                        aspectMask=self.spec.aspect, mipLevel=level, arrayLayer=layer))
                    rows, row_bytes = a.shape[0], a.nbytes // a.shape[0]
                    src = np.ascontiguousarray(a).view(np.uint8).reshape(rows, row_bytes)
                    start = int(lay.offset)
                    if int(lay.rowPitch) == row_bytes:
                        dst[start:start + rows * row_bytes] = src.reshape(-1)
                    else:
                        view = dst[start:start + rows * int(lay.rowPitch)].reshape(rows, int(lay.rowPitch))
                        view[:, :row_bytes] = src
        finally:
            vk.vkUnmapMemory(self.ctx.device, self.memory)

    def subresource_range(self, base_mip: int = 0, mips: int | None = None):
        return vk.VkImageSubresourceRange(
            aspectMask=self.spec.aspect, baseMipLevel=base_mip,
            levelCount=self.spec.mip_levels - base_mip if mips is None else mips,
            baseArrayLayer=0, layerCount=self.spec.layers)

    def barrier(self, cb, old: int, new: int, src_access: int, dst_access: int, src_stage: int,
                dst_stage: int, base_mip: int = 0, mips: int | None = None) -> None:
        rng = self.subresource_range(base_mip, mips)
        b = vk.VkImageMemoryBarrier(
            srcAccessMask=src_access, dstAccessMask=dst_access, oldLayout=old, newLayout=new,
            srcQueueFamilyIndex=vk.VK_QUEUE_FAMILY_IGNORED, dstQueueFamilyIndex=vk.VK_QUEUE_FAMILY_IGNORED,
            image=self.image, subresourceRange=rng)
        vk.vkCmdPipelineBarrier(cb, src_stage, dst_stage, 0, 0, None, 0, None, 1, [b])

    def close(self) -> None:
        if self.ctx.abandoned:      # after a GPU hang nothing is destroyed (see GPUHang)
            return
        self.ctx.cancel(self)       # a layout change not yet submitted
        # Reverse order of creation; a failed constructor may not have made every one.
        self.view = destroy(self.ctx, vk.vkDestroyImageView, self.view)
        self.image = destroy(self.ctx, vk.vkDestroyImage, self.image)
        self.memory = destroy(self.ctx, vk.vkFreeMemory, self.memory)


def mip_count(width: int, height: int) -> int:
    return int(max(width, height)).bit_length()


# numpy dtype and channel count -> (format name in the sidecar, texel size)
_FORMAT_NAMES = {
    vk.VK_FORMAT_R8G8B8A8_SRGB: "R8G8B8A8_SRGB",
    vk.VK_FORMAT_R8G8B8A8_UNORM: "R8G8B8A8_UNORM",
    vk.VK_FORMAT_R16_UNORM: "R16_UNORM",
    vk.VK_FORMAT_R16G16B16A16_UNORM: "R16G16B16A16_UNORM",
    vk.VK_FORMAT_R32G32B32A32_SFLOAT: "R32G32B32A32_SFLOAT",
}


def format_name(fmt: int) -> str:
    return _FORMAT_NAMES.get(fmt, str(fmt))


def upload_texture(ctx: Context, layers: list[np.ndarray], fmt: int, *, mipmaps: bool, cube: bool = False,
                   chain: list[list[np.ndarray]] | None = None) -> Image:
    """Upload every level of every layer through one staging buffer and one copy command.

    layers: H x W x C arrays (uint8 or uint16) already in the texel layout of `fmt`, row 0 first in memory.
    chain: with mipmaps, levels 1.. per layer (vkd20.textures.mipmaps, made on the CPU and kept in the disk cache);
    None builds them on the GPU by linear blits instead, as glGenerateMipmap does (the porting study's
    one-to-one form, and the reference tests/test_startup.py checks the CPU chain against).
    """
    h, w = layers[0].shape[:2]
    levels = mip_count(w, h) if mipmaps else 1
    gpu_mips = mipmaps and chain is None
    blit_bits = (vk.VK_FORMAT_FEATURE_BLIT_SRC_BIT | vk.VK_FORMAT_FEATURE_BLIT_DST_BIT
                 | vk.VK_FORMAT_FEATURE_SAMPLED_IMAGE_FILTER_LINEAR_BIT)
    if gpu_mips and levels > 1 and not ctx.format_supports(fmt, blit_bits):
        raise RenderError(f"format {format_name(fmt)} cannot be blitted with linear filtering for mipmaps")
    if mipmaps and chain is not None and any(len(c) != levels - 1 for c in chain):
        raise RenderError(f"a {w}x{h} mip chain needs {levels - 1} levels below level 0")
    usage = vk.VK_IMAGE_USAGE_TRANSFER_DST_BIT | vk.VK_IMAGE_USAGE_SAMPLED_BIT | vk.VK_IMAGE_USAGE_TRANSFER_SRC_BIT
    spec = ImageSpec(w, h, fmt, usage, mip_levels=levels, layers=len(layers), cube=cube)
    # Buffer order: level by level, each level's layers one after the other (one region per level).
    per_level = [list(layers)] + ([[c[i] for c in chain] for i in range(levels - 1)] if chain and mipmaps else [])
    if not gpu_mips and _writable_in_place(ctx, spec):
        return _upload_in_place(ctx, replace(spec, usage=IN_PLACE_USAGE, linear=True), per_level)
    offsets, at = [], 0
    for level in per_level:
        offsets.append(at)
        at += sum(a.nbytes for a in level)
    staging = Buffer(ctx, at, vk.VK_BUFFER_USAGE_TRANSFER_SRC_BIT)
    image = Image(ctx, spec)
    try:
        staging.write_many([a for level in per_level for a in level])     # each array copied once

        def record(cb):
            image.barrier(cb, vk.VK_IMAGE_LAYOUT_UNDEFINED, vk.VK_IMAGE_LAYOUT_TRANSFER_DST_OPTIMAL, 0,
                          vk.VK_ACCESS_TRANSFER_WRITE_BIT, vk.VK_PIPELINE_STAGE_TOP_OF_PIPE_BIT,
                          vk.VK_PIPELINE_STAGE_TRANSFER_BIT)
            regions = [vk.VkBufferImageCopy(
                bufferOffset=offset, bufferRowLength=0, bufferImageHeight=0,
                imageSubresource=vk.VkImageSubresourceLayers(aspectMask=spec.aspect, mipLevel=lv,
                                                              baseArrayLayer=0, layerCount=len(layers)),
                imageOffset=vk.VkOffset3D(x=0, y=0, z=0),
                imageExtent=vk.VkExtent3D(width=level[0].shape[1], height=level[0].shape[0], depth=1))
                for lv, (offset, level) in enumerate(zip(offsets, per_level, strict=True))]
            vk.vkCmdCopyBufferToImage(cb, staging.buffer, image.image, vk.VK_IMAGE_LAYOUT_TRANSFER_DST_OPTIMAL,
                                      len(regions), regions)
            if gpu_mips:
                _record_mips(cb, image)
            else:
                image.barrier(cb, vk.VK_IMAGE_LAYOUT_TRANSFER_DST_OPTIMAL, vk.VK_IMAGE_LAYOUT_SHADER_READ_ONLY_OPTIMAL,
                              vk.VK_ACCESS_TRANSFER_WRITE_BIT, vk.VK_ACCESS_SHADER_READ_BIT,
                              vk.VK_PIPELINE_STAGE_TRANSFER_BIT, vk.VK_PIPELINE_STAGE_ALL_GRAPHICS_BIT)
        ctx.run(record)
    except BaseException:
        image.close()
        raise
    finally:
        staging.close()
    return image


IN_PLACE_USAGE = vk.VK_IMAGE_USAGE_SAMPLED_BIT | vk.VK_IMAGE_USAGE_TRANSFER_SRC_BIT    # (read back by tests)


# VKD20_UPLOAD=staging: every texture through a staging buffer and a copy, even where it could be written in
# place (a unified-memory device such as lavapipe), so that a student can step through both upload paths.
UPLOAD_ENV = "VKD20_UPLOAD"


def _writable_in_place(ctx: Context, spec: ImageSpec) -> bool:
    """Whether the device samples (with linear filtering) a linear image of this shape, in memory both
    device-local and host-visible: a unified-memory device such as lavapipe. Then the texels are written
    straight into the image: what glTexImage2D does behind the scenes, without a staging copy."""
    # (the usage, with TRANSFER_SRC, is checked by vkGetPhysicalDeviceImageFormatProperties below)
    if os.environ.get(UPLOAD_ENV) == "staging":       # the other path, to step through (docs/porting.md)
        return False
    needs = vk.VK_FORMAT_FEATURE_SAMPLED_IMAGE_BIT | vk.VK_FORMAT_FEATURE_SAMPLED_IMAGE_FILTER_LINEAR_BIT
    if not ctx.format_supports(spec.format, needs, optimal=False):
        return False
    if ctx.find_memory_type(~0, DEVICE | HOST) is None:
        return False
    try:
        props = vk.vkGetPhysicalDeviceImageFormatProperties(
            ctx.physical, spec.format, vk.VK_IMAGE_TYPE_2D, vk.VK_IMAGE_TILING_LINEAR, IN_PLACE_USAGE,
            vk.VK_IMAGE_CREATE_CUBE_COMPATIBLE_BIT if spec.cube else 0)
    except vk.VkErrorFormatNotSupported:
        return False
    return (props.maxMipLevels >= spec.mip_levels and props.maxArrayLayers >= spec.layers
            and props.maxExtent.width >= spec.width and props.maxExtent.height >= spec.height)


def _upload_in_place(ctx: Context, spec: ImageSpec, per_level: list[list[np.ndarray]]) -> Image:
    """The texels written by the host; the change to the sampled layout goes into the next submission
    (Context.defer): the host writes before a submit are visible to it."""
    image = Image(ctx, spec)
    try:
        image.write_levels(per_level)
        ctx.defer(image, lambda cb: image.barrier(
            cb, vk.VK_IMAGE_LAYOUT_PREINITIALIZED, vk.VK_IMAGE_LAYOUT_SHADER_READ_ONLY_OPTIMAL,
            vk.VK_ACCESS_HOST_WRITE_BIT, vk.VK_ACCESS_SHADER_READ_BIT, vk.VK_PIPELINE_STAGE_HOST_BIT,
            vk.VK_PIPELINE_STAGE_ALL_GRAPHICS_BIT))
    except BaseException:
        image.close()
        raise
    return image


def read_level(ctx: Context, image: Image, level: int, layer: int, dtype, channels: int) -> np.ndarray:
    """One mip level of one layer of a sampled image, copied back (tests: the CPU chain against blits)."""
    s = image.spec
    w, h = max(1, s.width >> level), max(1, s.height >> level)
    shape = (h, w, channels)
    buf = Buffer(ctx, int(np.prod(shape)) * np.dtype(dtype).itemsize, vk.VK_BUFFER_USAGE_TRANSFER_DST_BIT)
    try:
        def record(cb):
            ro, src = vk.VK_IMAGE_LAYOUT_SHADER_READ_ONLY_OPTIMAL, vk.VK_IMAGE_LAYOUT_TRANSFER_SRC_OPTIMAL
            image.barrier(cb, ro, src, vk.VK_ACCESS_SHADER_READ_BIT, vk.VK_ACCESS_TRANSFER_READ_BIT,
                          vk.VK_PIPELINE_STAGE_ALL_GRAPHICS_BIT, vk.VK_PIPELINE_STAGE_TRANSFER_BIT, level, 1)
            region = vk.VkBufferImageCopy(
                bufferOffset=0, bufferRowLength=0, bufferImageHeight=0,
                imageSubresource=vk.VkImageSubresourceLayers(aspectMask=s.aspect, mipLevel=level,
                                                              baseArrayLayer=layer, layerCount=1),
                imageOffset=vk.VkOffset3D(x=0, y=0, z=0), imageExtent=vk.VkExtent3D(width=w, height=h, depth=1))
            vk.vkCmdCopyImageToBuffer(cb, image.image, src, buf.buffer, 1, [region])
            image.barrier(cb, src, ro, vk.VK_ACCESS_TRANSFER_READ_BIT, vk.VK_ACCESS_SHADER_READ_BIT,
                          vk.VK_PIPELINE_STAGE_TRANSFER_BIT, vk.VK_PIPELINE_STAGE_ALL_GRAPHICS_BIT, level, 1)
        ctx.run(record)
        return buf.read_array(dtype, shape)
    finally:
        buf.close()


def _record_mips(cb, image: Image) -> None:
    """Level i-1 -> level i by linear blits (glGenerateMipmap), ending in SHADER_READ_ONLY."""
    spec = image.spec
    w, h = spec.width, spec.height
    for level in range(1, spec.mip_levels):
        image.barrier(cb, vk.VK_IMAGE_LAYOUT_TRANSFER_DST_OPTIMAL, vk.VK_IMAGE_LAYOUT_TRANSFER_SRC_OPTIMAL,
                      vk.VK_ACCESS_TRANSFER_WRITE_BIT, vk.VK_ACCESS_TRANSFER_READ_BIT,
                      vk.VK_PIPELINE_STAGE_TRANSFER_BIT, vk.VK_PIPELINE_STAGE_TRANSFER_BIT, level - 1, 1)
        nw, nh = max(1, w // 2), max(1, h // 2)
        src = vk.VkImageSubresourceLayers(aspectMask=spec.aspect, mipLevel=level - 1, baseArrayLayer=0,
                                          layerCount=spec.layers)
        dst = vk.VkImageSubresourceLayers(aspectMask=spec.aspect, mipLevel=level, baseArrayLayer=0,
                                          layerCount=spec.layers)
        blit = vk.VkImageBlit(srcSubresource=src, srcOffsets=[vk.VkOffset3D(x=0, y=0, z=0),
                                                              vk.VkOffset3D(x=w, y=h, z=1)],
                              dstSubresource=dst, dstOffsets=[vk.VkOffset3D(x=0, y=0, z=0),
                                                              vk.VkOffset3D(x=nw, y=nh, z=1)])
        vk.vkCmdBlitImage(cb, image.image, vk.VK_IMAGE_LAYOUT_TRANSFER_SRC_OPTIMAL, image.image,
                          vk.VK_IMAGE_LAYOUT_TRANSFER_DST_OPTIMAL, 1, [blit], vk.VK_FILTER_LINEAR)
        image.barrier(cb, vk.VK_IMAGE_LAYOUT_TRANSFER_SRC_OPTIMAL, vk.VK_IMAGE_LAYOUT_SHADER_READ_ONLY_OPTIMAL,
                      vk.VK_ACCESS_TRANSFER_READ_BIT, vk.VK_ACCESS_SHADER_READ_BIT,
                      vk.VK_PIPELINE_STAGE_TRANSFER_BIT, vk.VK_PIPELINE_STAGE_ALL_GRAPHICS_BIT, level - 1, 1)
        w, h = nw, nh
    last = spec.mip_levels - 1
    image.barrier(cb, vk.VK_IMAGE_LAYOUT_TRANSFER_DST_OPTIMAL, vk.VK_IMAGE_LAYOUT_SHADER_READ_ONLY_OPTIMAL,
                  vk.VK_ACCESS_TRANSFER_WRITE_BIT, vk.VK_ACCESS_SHADER_READ_BIT,
                  vk.VK_PIPELINE_STAGE_TRANSFER_BIT, vk.VK_PIPELINE_STAGE_ALL_GRAPHICS_BIT, last, 1)


@dataclass(frozen=True)
class SamplerSettings:
    filter: str = "linear"        # nearest | linear           (GL_TEXTURE_MAG/MIN_FILTER)
    mipmap: str = "linear"        # none | nearest | linear    (the *_MIPMAP_* part of MIN_FILTER)
    wrap: str = "clamp"           # repeat | mirror | clamp | border   (GL_TEXTURE_WRAP_S/T)
    anisotropy: float = 1.0       # 1 = off
    min_filter: str = ""          # minification's filter where it is not `filter` (glTF's minFilter)
    wrap_t: str = ""              # v's wrap where it is not `wrap` (glTF's wrapT)

    @property
    def minification(self) -> str:
        return self.min_filter or self.filter

    @property
    def wrap_v(self) -> str:
        return self.wrap_t or self.wrap


_WRAP = {"repeat": vk.VK_SAMPLER_ADDRESS_MODE_REPEAT, "mirror": vk.VK_SAMPLER_ADDRESS_MODE_MIRRORED_REPEAT,
         "clamp": vk.VK_SAMPLER_ADDRESS_MODE_CLAMP_TO_EDGE, "border": vk.VK_SAMPLER_ADDRESS_MODE_CLAMP_TO_BORDER}
_FILTER = {"nearest": vk.VK_FILTER_NEAREST, "linear": vk.VK_FILTER_LINEAR}


class Sampler:
    def __init__(self, ctx: Context, s: SamplerSettings, *, cube: bool = False):
        self.ctx = ctx
        # Cube maps are sampled seamlessly in Vulkan whatever the address mode; clamp is the honest one.
        wrap = vk.VK_SAMPLER_ADDRESS_MODE_CLAMP_TO_EDGE if cube else _WRAP[s.wrap]
        wrap_v = vk.VK_SAMPLER_ADDRESS_MODE_CLAMP_TO_EDGE if cube else _WRAP[s.wrap_v]
        info = vk.VkSamplerCreateInfo(
            magFilter=_FILTER[s.filter], minFilter=_FILTER[s.minification],
            mipmapMode=(vk.VK_SAMPLER_MIPMAP_MODE_LINEAR if s.mipmap == "linear"
                        else vk.VK_SAMPLER_MIPMAP_MODE_NEAREST),
            addressModeU=wrap, addressModeV=wrap_v, addressModeW=wrap,
            anisotropyEnable=vk.VK_TRUE if s.anisotropy > 1 else vk.VK_FALSE,
            maxAnisotropy=float(s.anisotropy),
            minLod=0.0, maxLod=0.0 if s.mipmap == "none" else 1000.0,
            borderColor=vk.VK_BORDER_COLOR_FLOAT_OPAQUE_BLACK)
        self.sampler = vk.vkCreateSampler(ctx.device, info, None)

    def close(self) -> None:
        if self.ctx.abandoned:      # after a GPU hang nothing is destroyed (see GPUHang)
            return
        if self.sampler is not None:
            vk.vkDestroySampler(self.ctx.device, self.sampler, None)
            self.sampler = None

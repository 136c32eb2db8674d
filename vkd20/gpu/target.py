"""Offscreen render target: colour (optionally 4x MSAA with a resolve), depth, render pass, readback."""

from __future__ import annotations

import numpy as np

from vkd20.errors import UserError
from vkd20.gpu.context import Context, destroy
from vkd20.gpu.memory import Buffer, Image, ImageSpec
from vkd20.gpu.vk import vk

DEPTH_FORMAT = vk.VK_FORMAT_D32_SFLOAT
_TEXEL = {vk.VK_FORMAT_R8G8B8A8_SRGB: (np.uint8, 4), vk.VK_FORMAT_R8G8B8A8_UNORM: (np.uint8, 4),
          vk.VK_FORMAT_R32G32B32A32_SFLOAT: (np.float32, 16)}


class RenderTarget:
    def __init__(self, ctx: Context, width: int, height: int, samples: int, color_format: int):
        supported = ctx.info().limits["framebuffer_color_sample_counts"]
        if samples not in supported:
            raise UserError(f"samples = {samples} is not supported by {ctx.device_name} (supported: {supported})")
        self.ctx, self.width, self.height, self.samples, self.format = ctx, width, height, samples, color_format
        self.dtype, self.texel_bytes = _TEXEL[color_format]
        color_usage = vk.VK_IMAGE_USAGE_COLOR_ATTACHMENT_BIT
        self.color = self.resolve = self.depth = self.render_pass = self.framebuffer = self.readback = None
        try:                                 # a failed step releases what the earlier ones made
            if samples > 1:
                self.color = Image(ctx, ImageSpec(width, height, color_format, color_usage, samples=samples))
                self.resolve = Image(ctx, ImageSpec(width, height, color_format,
                                                    color_usage | vk.VK_IMAGE_USAGE_TRANSFER_SRC_BIT))
            else:
                self.color = Image(ctx, ImageSpec(width, height, color_format,
                                                  color_usage | vk.VK_IMAGE_USAGE_TRANSFER_SRC_BIT))
            self.depth = Image(ctx, ImageSpec(width, height, DEPTH_FORMAT,
                                              vk.VK_IMAGE_USAGE_DEPTH_STENCIL_ATTACHMENT_BIT, samples=samples))
            self.render_pass = self._make_render_pass()
            views = [self.color.view, self.depth.view] + ([self.resolve.view] if self.resolve else [])
            self.framebuffer = vk.vkCreateFramebuffer(ctx.device, vk.VkFramebufferCreateInfo(
                renderPass=self.render_pass, pAttachments=views, width=width, height=height, layers=1), None)
            self.readback = Buffer(ctx, width * height * self.texel_bytes, vk.VK_BUFFER_USAGE_TRANSFER_DST_BIT)
        except BaseException:
            self.close()
            raise

    def _make_render_pass(self):
        ms = self.samples > 1
        color = vk.VkAttachmentDescription(
            format=self.format, samples=self.samples, loadOp=vk.VK_ATTACHMENT_LOAD_OP_CLEAR,
            storeOp=vk.VK_ATTACHMENT_STORE_OP_DONT_CARE if ms else vk.VK_ATTACHMENT_STORE_OP_STORE,
            stencilLoadOp=vk.VK_ATTACHMENT_LOAD_OP_DONT_CARE, stencilStoreOp=vk.VK_ATTACHMENT_STORE_OP_DONT_CARE,
            initialLayout=vk.VK_IMAGE_LAYOUT_UNDEFINED,
            finalLayout=(vk.VK_IMAGE_LAYOUT_COLOR_ATTACHMENT_OPTIMAL if ms
                         else vk.VK_IMAGE_LAYOUT_TRANSFER_SRC_OPTIMAL))
        depth = vk.VkAttachmentDescription(
            format=DEPTH_FORMAT, samples=self.samples, loadOp=vk.VK_ATTACHMENT_LOAD_OP_CLEAR,
            storeOp=vk.VK_ATTACHMENT_STORE_OP_DONT_CARE, stencilLoadOp=vk.VK_ATTACHMENT_LOAD_OP_DONT_CARE,
            stencilStoreOp=vk.VK_ATTACHMENT_STORE_OP_DONT_CARE, initialLayout=vk.VK_IMAGE_LAYOUT_UNDEFINED,
            finalLayout=vk.VK_IMAGE_LAYOUT_DEPTH_STENCIL_ATTACHMENT_OPTIMAL)
        attachments = [color, depth]
        color_ref = vk.VkAttachmentReference(attachment=0, layout=vk.VK_IMAGE_LAYOUT_COLOR_ATTACHMENT_OPTIMAL)
        depth_ref = vk.VkAttachmentReference(attachment=1,
                                             layout=vk.VK_IMAGE_LAYOUT_DEPTH_STENCIL_ATTACHMENT_OPTIMAL)
        resolve_ref = None
        if ms:
            resolve = vk.VkAttachmentDescription(
                format=self.format, samples=1, loadOp=vk.VK_ATTACHMENT_LOAD_OP_DONT_CARE,
                storeOp=vk.VK_ATTACHMENT_STORE_OP_STORE, stencilLoadOp=vk.VK_ATTACHMENT_LOAD_OP_DONT_CARE,
                stencilStoreOp=vk.VK_ATTACHMENT_STORE_OP_DONT_CARE, initialLayout=vk.VK_IMAGE_LAYOUT_UNDEFINED,
                finalLayout=vk.VK_IMAGE_LAYOUT_TRANSFER_SRC_OPTIMAL)
            attachments.append(resolve)
            resolve_ref = vk.VkAttachmentReference(attachment=2,
                                                   layout=vk.VK_IMAGE_LAYOUT_COLOR_ATTACHMENT_OPTIMAL)
        subpass = vk.VkSubpassDescription(
            pipelineBindPoint=vk.VK_PIPELINE_BIND_POINT_GRAPHICS, pColorAttachments=[color_ref],
            pResolveAttachments=[resolve_ref] if resolve_ref else None, pDepthStencilAttachment=depth_ref)
        # Make the colour writes (and the resolve) visible to the copy into the readback buffer.
        dep = vk.VkSubpassDependency(
            srcSubpass=0, dstSubpass=vk.VK_SUBPASS_EXTERNAL,
            srcStageMask=vk.VK_PIPELINE_STAGE_COLOR_ATTACHMENT_OUTPUT_BIT,
            dstStageMask=vk.VK_PIPELINE_STAGE_TRANSFER_BIT,
            srcAccessMask=vk.VK_ACCESS_COLOR_ATTACHMENT_WRITE_BIT, dstAccessMask=vk.VK_ACCESS_TRANSFER_READ_BIT)
        info = vk.VkRenderPassCreateInfo(pAttachments=attachments, pSubpasses=[subpass], pDependencies=[dep])
        return vk.vkCreateRenderPass(self.ctx.device, info, None)

    def begin(self, cb, clear_rgba: tuple[float, float, float, float], clear_depth: float = 1.0,
              area: tuple[int, int] | None = None) -> None:
        """clear_depth: the farthest depth, 0 with reversed depth (vkd20/scene/camera.py); area: (w, h) of the
        render area and scissor at the top left (the viewport is the whole target all the same), else all."""
        clears = [vk.VkClearValue(color=vk.VkClearColorValue(float32=list(clear_rgba))),
                  vk.VkClearValue(depthStencil=vk.VkClearDepthStencilValue(depth=clear_depth, stencil=0))]
        w, h = area or (self.width, self.height)
        area = vk.VkRect2D(offset=vk.VkOffset2D(x=0, y=0), extent=vk.VkExtent2D(width=w, height=h))
        info = vk.VkRenderPassBeginInfo(renderPass=self.render_pass, framebuffer=self.framebuffer,
                                        renderArea=area, pClearValues=clears)
        vk.vkCmdBeginRenderPass(cb, info, vk.VK_SUBPASS_CONTENTS_INLINE)
        viewport = vk.VkViewport(x=0.0, y=0.0, width=float(self.width), height=float(self.height),
                                 minDepth=0.0, maxDepth=1.0)
        vk.vkCmdSetViewport(cb, 0, 1, [viewport])
        vk.vkCmdSetScissor(cb, 0, 1, [area])

    def end_and_copy(self, cb) -> None:
        vk.vkCmdEndRenderPass(cb)
        src = self.resolve if self.resolve else self.color
        region = vk.VkBufferImageCopy(
            bufferOffset=0, bufferRowLength=0, bufferImageHeight=0,
            imageSubresource=vk.VkImageSubresourceLayers(aspectMask=vk.VK_IMAGE_ASPECT_COLOR_BIT, mipLevel=0,
                                                         baseArrayLayer=0, layerCount=1),
            imageOffset=vk.VkOffset3D(x=0, y=0, z=0),
            imageExtent=vk.VkExtent3D(width=self.width, height=self.height, depth=1))
        vk.vkCmdCopyImageToBuffer(cb, src.image, vk.VK_IMAGE_LAYOUT_TRANSFER_SRC_OPTIMAL,
                                  self.readback.buffer, 1, [region])
        barrier = vk.VkBufferMemoryBarrier(
            srcAccessMask=vk.VK_ACCESS_TRANSFER_WRITE_BIT, dstAccessMask=vk.VK_ACCESS_HOST_READ_BIT,
            srcQueueFamilyIndex=vk.VK_QUEUE_FAMILY_IGNORED, dstQueueFamilyIndex=vk.VK_QUEUE_FAMILY_IGNORED,
            buffer=self.readback.buffer, offset=0, size=self.readback.size)
        vk.vkCmdPipelineBarrier(cb, vk.VK_PIPELINE_STAGE_TRANSFER_BIT, vk.VK_PIPELINE_STAGE_HOST_BIT, 0,
                                0, None, 1, [barrier], 0, None)

    def pixels(self) -> np.ndarray:
        """H x W x 4 array, row 0 at the top (Vulkan framebuffer origin is upper-left)."""
        return self.readback.read_array(self.dtype, (self.height, self.width, 4))

    def close(self) -> None:
        if self.ctx.abandoned:      # after a GPU hang nothing is destroyed (see GPUHang)
            return
        if self.readback is not None:
            self.readback.close()
        self.framebuffer = destroy(self.ctx, vk.vkDestroyFramebuffer, self.framebuffer)
        self.render_pass = destroy(self.ctx, vk.vkDestroyRenderPass, self.render_pass)
        for img in (self.depth, self.resolve, self.color):
            if img is not None:
                img.close()

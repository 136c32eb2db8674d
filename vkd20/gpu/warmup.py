"""First uses submitted ahead of a frame: a new target's first render pass, a new pipeline's first draw.

lavapipe builds a pipeline's machine code (its shader "variants", loaded from Mesa's disk cache or
compiled by LLVM) at its first draw, on its queue thread, and a process's first render pass pays a fixed
start-up besides: 60-90 ms of one process's first frame in all, one thread's work while the CPU waited.
Before the frame the CPU did its own work (the mesh, the prediction, writing 70 MB of texels into images)
while that thread waited for nothing. So the renderer submits these first, as soon as the target and each
new pipeline exist; the frame is queued behind them.

A variant is keyed by the pipeline's state and, per texture, its format, view type, whether it has more
than one level and whether each side is a power of two (llvmpipe's `lp_static_texture_state`), not its
size: so a stand-in is a few texels with the same format, layers and levels-or-not, each side 4 if the
real side is a power of two, else 3. A mismatch costs only time (the frame builds its own variant).

The draw is one primitive per pipeline with the uniforms all zero: every vertex lands at clip w = 0 and
is clipped, so nothing is shaded, and the render area is one pixel: clearing and resolving the whole
target would cost as much again as the frame's own clear (measured: the bare die's first frame 15-20 ms
slower with a full-size warm-up, none with this one).
"""

from __future__ import annotations

import numpy as np

from vkd20.gpu.context import Context, wait_for_fence
from vkd20.gpu.memory import Buffer, Image, Sampler, mip_count, upload_texture
from vkd20.gpu.pipeline import DescriptorLayout, DescriptorSet, GraphicsPipeline
from vkd20.gpu.spec import TextureSource
from vkd20.gpu.target import RenderTarget
from vkd20.gpu.vk import ffi, vk

VERTICES = 3      # one triangle, or one patch of three control points


def stand_in_side(n: int) -> int:
    """A side as small as can be with the same power-of-two-ness (a side of 1..4 is kept)."""
    if n <= 4:
        return n
    return 4 if n & (n - 1) == 0 else 3


def stand_in_layers(source: TextureSource) -> tuple[list[np.ndarray], list[list[np.ndarray]] | None]:
    """Zero texels shaped as the source's with small sides: (layers, mip chain or None)."""
    first = source.layers[0]
    h, w = (stand_in_side(first.shape[0]), stand_in_side(first.shape[1]))
    if source.cube:
        h = w = max(h, w)
    shape = (h, w) + first.shape[2:]
    layers = [np.zeros(shape, first.dtype) for _ in source.layers]
    if not source.mipmaps:
        return layers, None
    chain = []
    for level in range(1, mip_count(w, h)):
        lw, lh = max(1, w >> level), max(1, h >> level)
        chain.append(np.zeros((lh, lw) + first.shape[2:], first.dtype))
    return layers, [list(chain) for _ in layers]


class WarmUp:
    """First uses submitted ahead of a frame, each with its own command buffer and fence; close() waits
    for them all and frees it all.

    - target_first_use(): a one-pixel render pass on the frame's target (clear and resolve). A process's
      first one costs 50-110 ms on lavapipe's queue thread whatever is drawn (LLVM's first use, the
      resolve's blit shader); submitted as soon as the device and the target exist, it overlaps with the
      mesh and the pipelines' creation (measured: the bare die's first frame on the GPU 85-150 -> 32-40 ms).
    - bind(), then draw(pipeline): one draw of each new pipeline as soon as it is made, on stand-ins,
      so that the queue thread builds one pipeline's code while the CPU makes the next, predicts the frame
      and uploads its texels.
    """

    def __init__(self, ctx: Context, target: RenderTarget):
        self.ctx, self.target = ctx, target
        self.images: list[Image] = []
        self.buffers: list[Buffer] = []
        self.submissions: list[tuple] = []      # (command buffer, fence, submitted)
        self.sets: dict[int, DescriptorSet] = {}     # by id of its DescriptorLayout (a frame's parts may differ)
        self.vertices = None

    def bind(self, layout: DescriptorLayout, uniform_size: int, vertex_stride: int,
             textures: dict[int, tuple[TextureSource | Image, Sampler]]) -> None:
        """What draw() binds for pipelines of this set layout: textures: binding -> (the real texture's
        TextureSource, for a stand-in, or an uploaded Image to use as it is; its Sampler)."""
        ubo = self._zeros(uniform_size, vk.VK_BUFFER_USAGE_UNIFORM_BUFFER_BIT)
        if self.vertices is None or self.vertices.size < VERTICES * vertex_stride:
            self.vertices = self._zeros(VERTICES * max(4, vertex_stride), vk.VK_BUFFER_USAGE_VERTEX_BUFFER_BIT)
        views = {}
        for binding, (tex, sampler) in textures.items():
            if isinstance(tex, TextureSource):
                layers, chain = stand_in_layers(tex)
                tex = upload_texture(self.ctx, layers, tex.format, mipmaps=tex.mipmaps, cube=tex.cube, chain=chain)
                self.images.append(tex)
            views[binding] = (tex.view, sampler.sampler)
        dset = self.sets[id(layout)] = DescriptorSet(self.ctx, layout)
        dset.write((ubo.buffer, ubo.size), views)

    def bound(self, layout: DescriptorLayout) -> bool:
        return id(layout) in self.sets

    def _zeros(self, size: int, usage: int) -> Buffer:
        buf = Buffer(self.ctx, size, usage)
        self.buffers.append(buf)
        buf.write(bytes(size))
        return buf

    def target_first_use(self) -> None:
        self._submit(lambda cb: None)

    def draw(self, pipe: GraphicsPipeline, layout: DescriptorLayout) -> None:
        """Submit one draw of pipe (after bind() of its set layout); nothing waits for it but close()."""
        zeros = ffi.new("char[]", max(pipe.spec.push_constant_bytes, 1))
        dset = self.sets[id(layout)]

        def record(cb):
            vk.vkCmdBindVertexBuffers(cb, 0, 1, [self.vertices.buffer], [0])
            vk.vkCmdBindPipeline(cb, vk.VK_PIPELINE_BIND_POINT_GRAPHICS, pipe.pipeline)
            vk.vkCmdBindDescriptorSets(cb, vk.VK_PIPELINE_BIND_POINT_GRAPHICS, pipe.layout, 0, 1, [dset.set],
                                       0, None)
            if n := pipe.spec.push_constant_bytes:    # undefined until set (VUID-vkCmdDraw-maintenance4-06425)
                vk.vkCmdPushConstants(cb, pipe.layout, vk.VK_SHADER_STAGE_VERTEX_BIT, 0, n, zeros)
            vk.vkCmdDraw(cb, VERTICES, 1, 0, 0)

        self._submit(record)

    def _submit(self, record) -> None:
        """A render pass of one pixel of the target (cleared, resolved) with record(cb) inside it."""
        ctx = self.ctx
        cb = vk.vkAllocateCommandBuffers(ctx.device, vk.VkCommandBufferAllocateInfo(
            commandPool=ctx.command_pool, level=vk.VK_COMMAND_BUFFER_LEVEL_PRIMARY, commandBufferCount=1))[0]
        try:
            fence = vk.vkCreateFence(ctx.device, vk.VkFenceCreateInfo(), None)
        except BaseException:
            vk.vkFreeCommandBuffers(ctx.device, ctx.command_pool, 1, [cb])
            raise
        self.submissions.append((cb, fence, False))
        vk.vkBeginCommandBuffer(cb, vk.VkCommandBufferBeginInfo(flags=vk.VK_COMMAND_BUFFER_USAGE_ONE_TIME_SUBMIT_BIT))
        ctx.record_deferred(cb)             # the stand-ins' layout changes (and any other pending one)
        self.target.begin(cb, (0.0, 0.0, 0.0, 0.0), area=(1, 1))
        record(cb)
        vk.vkCmdEndRenderPass(cb)
        vk.vkEndCommandBuffer(cb)
        vk.vkQueueSubmit(ctx.queue, 1, [vk.VkSubmitInfo(pCommandBuffers=[cb])], fence)
        self.submissions[-1] = (cb, fence, True)

    def close(self) -> None:
        if self.ctx.abandoned:      # after a GPU hang nothing is destroyed (see GPUHang)
            return
        ctx = self.ctx
        while self.submissions:
            cb, fence, submitted = self.submissions[-1]
            if submitted:
                self.submissions[-1] = (cb, fence, False)
                wait_for_fence(ctx, fence)       # a hang raises here and abandons the device
            self.submissions.pop()
            vk.vkDestroyFence(ctx.device, fence, None)
            vk.vkFreeCommandBuffers(ctx.device, ctx.command_pool, 1, [cb])
        for dset in self.sets.values():
            dset.close()
        self.sets = {}
        for obj in self.images + self.buffers:
            obj.close()
        self.images, self.buffers = [], []

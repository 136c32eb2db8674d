"""The frame's rewritten buffers: the uniform blocks (one slot per part) and the index buffer, grown by
doubling."""

from __future__ import annotations

import numpy as np

from vkd20.frame import uniforms
from vkd20.gpu.context import Context
from vkd20.gpu.memory import Buffer
from vkd20.gpu.vk import vk


class UniformSlots:
    """The frame's uniform blocks, one slot per part of the mesh (vkd20/frame/description.py::Frame.parts),
    each part's descriptor set naming its slot's range: a buffer the GPU reads while the frame runs cannot
    be rewritten between two recorded draws, as GL's glUniform/glBufferSubData can. Rewritten every frame
    (a frame waits for the one before it) and grown by doubling; a grown buffer is a new generation, and
    the sets naming the old one go (on_regrow)."""

    def __init__(self, ctx: Context, on_regrow):
        align = max(1, int(ctx.limits.minUniformBufferOffsetAlignment))
        self.ctx, self.on_regrow = ctx, on_regrow
        self.stride = -(-uniforms.SIZE // align) * align
        self.generation = 0
        self.buffer: Buffer | None = None
        self.reserve(1)

    def reserve(self, slots: int) -> None:
        if self.buffer is not None and self.buffer.size >= slots * self.stride:
            return
        old, self.buffer = self.buffer, None
        if old is not None:
            self.on_regrow(self.generation)
            old.close()
            self.generation += 1
        self.buffer = Buffer(self.ctx, self.stride * (1 << (slots - 1).bit_length()),
                             vk.VK_BUFFER_USAGE_UNIFORM_BUFFER_BIT)

    def key(self, slot: int) -> tuple:
        """What a descriptor set's cache key names its slot by."""
        return ("uniforms", self.generation, slot)

    def range(self, slot: int) -> tuple:
        return self.buffer.buffer, uniforms.SIZE, slot * self.stride

    def write(self, slot: int, data) -> None:
        self.buffer.write(data, slot * self.stride)

    def close(self) -> None:
        if self.buffer is not None:
            self.buffer.close()
            self.buffer = None


class IndexBuffer:
    """The frame's index buffer (vkd20/relief/drawlists.py): rewritten every frame (a frame waits for the one
    before it), grown by doubling, so a long run holds one buffer of the largest frame's size."""

    def __init__(self, ctx: Context):
        self.ctx = ctx
        self.buffer: Buffer | None = None

    @property
    def size(self) -> int:
        return self.buffer.size if self.buffer is not None else 0

    def write(self, indices: np.ndarray) -> Buffer:
        if self.buffer is None or self.buffer.size < indices.nbytes:
            self.close()
            self.buffer = Buffer(self.ctx, max(4096, 1 << (indices.nbytes - 1).bit_length()),
                                 vk.VK_BUFFER_USAGE_INDEX_BUFFER_BIT)
        self.buffer.write(indices)
        return self.buffer

    def close(self) -> None:
        if self.buffer is not None:
            self.buffer.close()
            self.buffer = None

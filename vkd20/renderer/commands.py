"""Recording a frame's draws into a command buffer: pipelines, sets, vertex and index streams."""

from __future__ import annotations

from dataclasses import dataclass

from vkd20.frame.description import Frame
from vkd20.gpu.memory import Buffer
from vkd20.gpu.pipeline import DescriptorSet, GraphicsPipeline
from vkd20.gpu.vk import vk
from vkd20.relief.drawlists import DrawLists


@dataclass
class PartDraw:
    """What one part's draws bind (its pipelines, set, vertex stream) and where its indices start."""

    frame: Frame
    passes: list[tuple]
    dset: DescriptorSet
    vbuf: Buffer
    vcount: int
    base: int           # its draw lists' first index in the frame's index buffer
    textures: list      # its Uploaded textures, by binding


def bind(cb, pipe: GraphicsPipeline, dset: DescriptorSet, push=None) -> None:
    vk.vkCmdBindPipeline(cb, vk.VK_PIPELINE_BIND_POINT_GRAPHICS, pipe.pipeline)
    vk.vkCmdBindDescriptorSets(cb, vk.VK_PIPELINE_BIND_POINT_GRAPHICS, pipe.layout, 0, 1, [dset.set], 0, None)
    if pipe.spec.push_constant_bytes:      # recorded into the command buffer: no buffer, no descriptor
        vk.vkCmdPushConstants(cb, pipe.layout, vk.VK_SHADER_STAGE_VERTEX_BIT, 0, pipe.spec.push_constant_bytes,
                              push)


def record_die(cb, passes: list[tuple], dset: DescriptorSet, vbuf: Buffer, ibuf: Buffer | None, vcount: int,
                draws: DrawLists | None, push=None, base: int = 0) -> None:
    """The die's (or one part's) draws: the whole stream in one plain draw, or the frame's draw lists
    (vkd20/relief/drawlists.py), from index `base` on: the relief patches through the tessellated pipeline,
    the flat ones through the plain one."""
    for die, flat in passes:
        bind(cb, die, dset, push)
        vk.vkCmdBindVertexBuffers(cb, 0, 1, [vbuf.buffer], [0])
        if draws is None:
            vk.vkCmdDraw(cb, vcount, 1, 0, 0)
            continue
        vk.vkCmdBindIndexBuffer(cb, ibuf.buffer, 0, vk.VK_INDEX_TYPE_UINT32)
        for first, count in draws.relief:
            vk.vkCmdDrawIndexed(cb, count, 1, base + first, 0, 0)
        if draws.flat is not None:
            if flat is not None:        # (a plan without tessellation draws its list with its one pipeline)
                bind(cb, flat, dset, push)
            vk.vkCmdDrawIndexed(cb, draws.flat[1], 1, base + draws.flat[0], 0, 0)

"""GPU timestamps around the render pass and pipeline statistics over the draws."""

from __future__ import annotations

import numpy as np

from vkd20.gpu.context import Context
from vkd20.gpu.vk import ffi, vk

# (sidecar name, flag bit). Results come back in ascending bit order. The tessellation counters are
# queried on every device (validation accepts them without the tessellationShader feature), so a scene
# without displacement reports real zeros rather than missing keys.
STATISTICS = [
    ("input_assembly_vertices", vk.VK_QUERY_PIPELINE_STATISTIC_INPUT_ASSEMBLY_VERTICES_BIT),
    ("input_assembly_primitives", vk.VK_QUERY_PIPELINE_STATISTIC_INPUT_ASSEMBLY_PRIMITIVES_BIT),
    ("vertex_shader_invocations", vk.VK_QUERY_PIPELINE_STATISTIC_VERTEX_SHADER_INVOCATIONS_BIT),
    ("clipping_invocations", vk.VK_QUERY_PIPELINE_STATISTIC_CLIPPING_INVOCATIONS_BIT),
    ("clipping_primitives", vk.VK_QUERY_PIPELINE_STATISTIC_CLIPPING_PRIMITIVES_BIT),
    ("fragment_shader_invocations", vk.VK_QUERY_PIPELINE_STATISTIC_FRAGMENT_SHADER_INVOCATIONS_BIT),
    ("tessellation_control_shader_patches",
     vk.VK_QUERY_PIPELINE_STATISTIC_TESSELLATION_CONTROL_SHADER_PATCHES_BIT),
    ("tessellation_evaluation_shader_invocations",
     vk.VK_QUERY_PIPELINE_STATISTIC_TESSELLATION_EVALUATION_SHADER_INVOCATIONS_BIT),
]


class FrameQueries:
    """Two timestamps and one pipeline-statistics query, reset and read once per frame."""

    def __init__(self, ctx: Context):
        self.ctx = ctx
        self.stats = sorted([(bit, name) for name, bit in STATISTICS])
        flags = 0
        for bit, _ in self.stats:
            flags |= bit
        self.timestamps = vk.vkCreateQueryPool(ctx.device, vk.VkQueryPoolCreateInfo(
            queryType=vk.VK_QUERY_TYPE_TIMESTAMP, queryCount=2), None)
        self.statistics = vk.vkCreateQueryPool(ctx.device, vk.VkQueryPoolCreateInfo(
            queryType=vk.VK_QUERY_TYPE_PIPELINE_STATISTICS, queryCount=1, pipelineStatistics=flags), None)
        self.period_ns = float(ctx.limits.timestampPeriod)

    def reset(self, cb) -> None:
        vk.vkCmdResetQueryPool(cb, self.timestamps, 0, 2)
        vk.vkCmdResetQueryPool(cb, self.statistics, 0, 1)

    def stamp(self, cb, index: int) -> None:
        stage = vk.VK_PIPELINE_STAGE_TOP_OF_PIPE_BIT if index == 0 else vk.VK_PIPELINE_STAGE_BOTTOM_OF_PIPE_BIT
        vk.vkCmdWriteTimestamp(cb, stage, self.timestamps, index)

    def begin_statistics(self, cb) -> None:
        vk.vkCmdBeginQuery(cb, self.statistics, 0, 0)

    def end_statistics(self, cb) -> None:
        vk.vkCmdEndQuery(cb, self.statistics, 0)

    def results(self) -> tuple[float, dict[str, int]]:
        """(GPU milliseconds between the two stamps, statistics by name). Call after the fence."""
        flags = vk.VK_QUERY_RESULT_64_BIT | vk.VK_QUERY_RESULT_WAIT_BIT
        ts = ffi.new("uint64_t[2]")
        vk.vkGetQueryPoolResults(self.ctx.device, self.timestamps, 0, 2, 16, ts, 8, flags)
        n = len(self.stats)
        st = ffi.new(f"uint64_t[{n}]")
        vk.vkGetQueryPoolResults(self.ctx.device, self.statistics, 0, 1, 8 * n, st, 8 * n, flags)
        gpu_ms = float(np.uint64(ts[1]) - np.uint64(ts[0])) * self.period_ns / 1e6
        return gpu_ms, {name: int(st[i]) for i, (_, name) in enumerate(self.stats)}

    def close(self) -> None:
        if self.ctx.abandoned:      # after a GPU hang nothing is destroyed (see GPUHang)
            return
        vk.vkDestroyQueryPool(self.ctx.device, self.timestamps, None)
        vk.vkDestroyQueryPool(self.ctx.device, self.statistics, None)

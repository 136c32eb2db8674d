"""Descriptor sets and graphics pipelines (the Vulkan replacement for a linked GL program)."""

from __future__ import annotations

import struct
from dataclasses import dataclass

from vkd20.gpu.context import Context, destroy
from vkd20.gpu.spec import BindingSpec, ShaderCode
from vkd20.gpu.vk import ffi, vk

STAGE_BITS = {
    "vertex": vk.VK_SHADER_STAGE_VERTEX_BIT,
    "tessellation_control": vk.VK_SHADER_STAGE_TESSELLATION_CONTROL_BIT,
    "tessellation_evaluation": vk.VK_SHADER_STAGE_TESSELLATION_EVALUATION_BIT,
    "fragment": vk.VK_SHADER_STAGE_FRAGMENT_BIT,
}
_DESCRIPTOR_TYPES = {"uniform": vk.VK_DESCRIPTOR_TYPE_UNIFORM_BUFFER,
                     "sampler2D": vk.VK_DESCRIPTOR_TYPE_COMBINED_IMAGE_SAMPLER,
                     "samplerCube": vk.VK_DESCRIPTOR_TYPE_COMBINED_IMAGE_SAMPLER}


class DescriptorLayout:
    """A VkDescriptorSetLayout for one tuple of bindings (shared by every set and pipeline that use them)."""

    def __init__(self, ctx: Context, bindings: tuple[BindingSpec, ...]):
        self.ctx, self.bindings = ctx, bindings
        layout_bindings = []
        for b in bindings:
            stages = 0
            for s in b.stages:
                stages |= STAGE_BITS[s]
            layout_bindings.append(vk.VkDescriptorSetLayoutBinding(
                binding=b.binding, descriptorType=_DESCRIPTOR_TYPES[b.kind], descriptorCount=1,
                stageFlags=stages))
        self.layout = vk.vkCreateDescriptorSetLayout(ctx.device, vk.VkDescriptorSetLayoutCreateInfo(
            pBindings=layout_bindings), None)

    def close(self) -> None:
        if self.ctx.abandoned:      # after a GPU hang nothing is destroyed (see GPUHang)
            return
        vk.vkDestroyDescriptorSetLayout(self.ctx.device, self.layout, None)


class DescriptorSet:
    """A pool sized for one layout, and the one set allocated from it."""

    def __init__(self, ctx: Context, layout: DescriptorLayout):
        self.ctx, self.bindings = ctx, layout.bindings
        sizes = []
        for kind in sorted({_DESCRIPTOR_TYPES[b.kind] for b in self.bindings}):
            count = sum(1 for b in self.bindings if _DESCRIPTOR_TYPES[b.kind] == kind)
            sizes.append(vk.VkDescriptorPoolSize(type=kind, descriptorCount=count))
        self.pool = vk.vkCreateDescriptorPool(ctx.device, vk.VkDescriptorPoolCreateInfo(
            maxSets=1, pPoolSizes=sizes), None)
        try:                                 # the set is freed with its pool
            self.set = vk.vkAllocateDescriptorSets(ctx.device, vk.VkDescriptorSetAllocateInfo(
                descriptorPool=self.pool, pSetLayouts=[layout.layout]))[0]
        except BaseException:
            self.close()
            raise

    def write(self, uniform: tuple, images: dict[int, tuple[object, object]]) -> None:
        """uniform = (VkBuffer, size) or (VkBuffer, size, offset); images = {binding: (VkImageView, VkSampler)}."""
        offset = uniform[2] if len(uniform) > 2 else 0
        buffer_info = vk.VkDescriptorBufferInfo(buffer=uniform[0], offset=offset, range=uniform[1])
        image_infos = {b: vk.VkDescriptorImageInfo(sampler=s, imageView=v,
                                                   imageLayout=vk.VK_IMAGE_LAYOUT_SHADER_READ_ONLY_OPTIMAL)
                       for b, (v, s) in images.items()}
        writes = []
        for b in self.bindings:
            if b.kind == "uniform":
                writes.append(vk.VkWriteDescriptorSet(
                    dstSet=self.set, dstBinding=b.binding, descriptorCount=1,
                    descriptorType=vk.VK_DESCRIPTOR_TYPE_UNIFORM_BUFFER, pBufferInfo=[buffer_info]))
            else:
                writes.append(vk.VkWriteDescriptorSet(
                    dstSet=self.set, dstBinding=b.binding, descriptorCount=1,
                    descriptorType=vk.VK_DESCRIPTOR_TYPE_COMBINED_IMAGE_SAMPLER,
                    pImageInfo=[image_infos[b.binding]]))
        vk.vkUpdateDescriptorSets(self.ctx.device, len(writes), writes, 0, None)

    def close(self) -> None:
        if self.ctx.abandoned:      # after a GPU hang nothing is destroyed (see GPUHang)
            return
        vk.vkDestroyDescriptorPool(self.ctx.device, self.pool, None)


@dataclass(frozen=True)
class VertexLayout:
    stride: int
    attributes: tuple[tuple[int, int, int], ...]   # (location, VkFormat, byte offset)


@dataclass(frozen=True)
class PipelineSpec:
    shaders: tuple[tuple[str, ShaderCode], ...]     # (stage name, code), in pipeline order
    vertex_layout: VertexLayout | None
    patch_control_points: int = 0                   # 0: triangle list; 3: patch list
    cull_back: bool = True
    depth_write: bool = True
    depth_test: bool = True
    wireframe: bool = False
    depth_bias: bool = False
    # Reversed depth (1 near, 0 far): the test passes for greater-or-equal depth and the wireframe's bias
    # pulls towards larger values. Standard: less-or-equal (vkd20/scene/camera.py).
    reversed_depth: bool = True
    # Specialization constants per stage: (stage, ((constant_id, "i" | "f", value), ...)). Values that steer
    # loops and branches belong here, not in the uniform block (see vkd20/frame/plan.py for why on lavapipe).
    specialization: tuple[tuple[str, tuple[tuple[int, str, float], ...]], ...] = ()
    # Bytes of push constants the vertex stage reads (0: none; the layout gets one range of that size).
    push_constant_bytes: int = 0
    # Alpha blending, "over": colour = src.a src + (1 - src.a) dst, alpha = src.a + (1 - src.a) dst.a (the
    # colour target is linear or sRGB-decoded by the blend unit, so the mix is in linear light)
    blend: bool = False


# PipelineSpec.blend: "over" (colour by the source's alpha; alpha = a + (1 - a) dst.a)
_OVER = dict(blendEnable=vk.VK_TRUE, srcColorBlendFactor=vk.VK_BLEND_FACTOR_SRC_ALPHA,
             dstColorBlendFactor=vk.VK_BLEND_FACTOR_ONE_MINUS_SRC_ALPHA, colorBlendOp=vk.VK_BLEND_OP_ADD,
             srcAlphaBlendFactor=vk.VK_BLEND_FACTOR_ONE, dstAlphaBlendFactor=vk.VK_BLEND_FACTOR_ONE_MINUS_SRC_ALPHA,
             alphaBlendOp=vk.VK_BLEND_OP_ADD)


def _specialization_info(constants: tuple[tuple[int, str, float], ...], keep: list):
    """A VkSpecializationInfo of 32-bit constants; its buffers stay alive in `keep` until creation."""
    data = b"".join(struct.pack("<i" if kind == "i" else "<f", int(v) if kind == "i" else float(v))
                    for _, kind, v in constants)
    entries = [vk.VkSpecializationMapEntry(constantID=cid, offset=4 * k, size=4)
               for k, (cid, _, _) in enumerate(constants)]
    buf = ffi.new("char[]", data)
    keep += [entries, buf]
    return vk.VkSpecializationInfo(mapEntryCount=len(entries), pMapEntries=entries, dataSize=len(data),
                                   pData=buf)


class GraphicsPipeline:
    def __init__(self, ctx: Context, spec: PipelineSpec, set_layout, render_pass, samples: int):
        self.ctx, self.spec = ctx, spec
        self.modules = []
        self.layout = self.pipeline = None
        try:                                 # a failed step releases what the earlier ones made
            self._build(set_layout, render_pass, samples)
        except BaseException:
            self.close()
            raise

    def _build(self, set_layout, render_pass: object, samples: int) -> None:
        ctx, spec = self.ctx, self.spec
        stages = []
        keep: list = []
        special = dict(spec.specialization)
        for stage, code in spec.shaders:
            module = vk.vkCreateShaderModule(ctx.device, vk.VkShaderModuleCreateInfo(
                codeSize=len(code.code), pCode=code.code), None)
            self.modules.append(module)
            info = _specialization_info(special[stage], keep) if special.get(stage) else None
            keep.append(info)
            stages.append(vk.VkPipelineShaderStageCreateInfo(stage=STAGE_BITS[stage], module=module,
                                                             pName="main", pSpecializationInfo=info))
        ranges = ([vk.VkPushConstantRange(stageFlags=vk.VK_SHADER_STAGE_VERTEX_BIT, offset=0,
                                          size=spec.push_constant_bytes)] if spec.push_constant_bytes else [])
        self.layout = vk.vkCreatePipelineLayout(ctx.device, vk.VkPipelineLayoutCreateInfo(
            pSetLayouts=[set_layout], pPushConstantRanges=ranges), None)
        vl = spec.vertex_layout
        if vl is not None:
            vb = vk.VkVertexInputBindingDescription(binding=0, stride=vl.stride,
                                                    inputRate=vk.VK_VERTEX_INPUT_RATE_VERTEX)
            attrs = [vk.VkVertexInputAttributeDescription(location=loc, binding=0, format=fmt, offset=off)
                     for loc, fmt, off in vl.attributes]
            vertex_input = vk.VkPipelineVertexInputStateCreateInfo(pVertexBindingDescriptions=[vb],
                                                                   pVertexAttributeDescriptions=attrs)
        else:
            vertex_input = vk.VkPipelineVertexInputStateCreateInfo()
        tess = spec.patch_control_points > 0
        assembly = vk.VkPipelineInputAssemblyStateCreateInfo(
            topology=vk.VK_PRIMITIVE_TOPOLOGY_PATCH_LIST if tess else vk.VK_PRIMITIVE_TOPOLOGY_TRIANGLE_LIST)
        tess_state = (vk.VkPipelineTessellationStateCreateInfo(patchControlPoints=spec.patch_control_points)
                      if tess else None)
        viewport = vk.VkPipelineViewportStateCreateInfo(viewportCount=1, scissorCount=1)
        raster = vk.VkPipelineRasterizationStateCreateInfo(
            polygonMode=vk.VK_POLYGON_MODE_LINE if spec.wireframe else vk.VK_POLYGON_MODE_FILL,
            cullMode=vk.VK_CULL_MODE_BACK_BIT if spec.cull_back else vk.VK_CULL_MODE_NONE,
            # The projection flips y for Vulkan's y-down clip space, so an outward CCW triangle is still
            # counter-clockwise in framebuffer coordinates.
            frontFace=vk.VK_FRONT_FACE_COUNTER_CLOCKWISE, lineWidth=1.0,
            depthBiasEnable=vk.VK_TRUE if spec.depth_bias else vk.VK_FALSE,
            depthBiasConstantFactor=(2.0 if spec.reversed_depth else -2.0) if spec.depth_bias else 0.0,
            depthBiasSlopeFactor=(1.0 if spec.reversed_depth else -1.0) if spec.depth_bias else 0.0)
        multisample = vk.VkPipelineMultisampleStateCreateInfo(rasterizationSamples=samples, minSampleShading=1.0)
        depth = vk.VkPipelineDepthStencilStateCreateInfo(
            depthTestEnable=vk.VK_TRUE if spec.depth_test else vk.VK_FALSE,
            depthWriteEnable=vk.VK_TRUE if spec.depth_write else vk.VK_FALSE,
            depthCompareOp=(vk.VK_COMPARE_OP_GREATER_OR_EQUAL if spec.reversed_depth
                            else vk.VK_COMPARE_OP_LESS_OR_EQUAL), maxDepthBounds=1.0)
        attachment = vk.VkPipelineColorBlendAttachmentState(colorWriteMask=0xF, **(_OVER if spec.blend else {}))
        blend = vk.VkPipelineColorBlendStateCreateInfo(pAttachments=[attachment])
        dynamic = vk.VkPipelineDynamicStateCreateInfo(
            pDynamicStates=[vk.VK_DYNAMIC_STATE_VIEWPORT, vk.VK_DYNAMIC_STATE_SCISSOR])
        info = vk.VkGraphicsPipelineCreateInfo(
            pStages=stages, pVertexInputState=vertex_input, pInputAssemblyState=assembly,
            pTessellationState=tess_state, pViewportState=viewport, pRasterizationState=raster,
            pMultisampleState=multisample, pDepthStencilState=depth, pColorBlendState=blend,
            pDynamicState=dynamic, layout=self.layout, renderPass=render_pass, subpass=0)
        self.pipeline = vk.vkCreateGraphicsPipelines(ctx.device, None, 1, [info], None)[0]

    @property
    def stage_names(self) -> list[str]:
        return [s for s, _ in self.spec.shaders]

    def close(self) -> None:
        if self.ctx.abandoned:      # after a GPU hang nothing is destroyed (see GPUHang)
            return
        self.pipeline = destroy(self.ctx, vk.vkDestroyPipeline, self.pipeline)
        self.layout = destroy(self.ctx, vk.vkDestroyPipelineLayout, self.layout)
        for m in reversed(self.modules):
            vk.vkDestroyShaderModule(self.ctx.device, m, None)
        self.modules = []

"""Lab 3.4, displacement mapping, in Vulkan: lab3_2_vk.py plus the tessellation stages (a patch list, the
device's tessellationShader feature), the displacement map at binding 4 and one draw per face.

    python examples/port/lab3_4_vk.py -o lab3_4_vk.png [--size 512] [--dynamic-rendering]

`diff lab3_2_vk.py lab3_4_vk.py` is the step (docs/porting.md shows it). It draws vkd20's
`lab3-4-as-written` preset (at one sample per pixel) and
checks itself with the Khronos validation layer: any warning or error, or an object left alive at
vkDestroyDevice, makes it exit 1. Nothing is cached and every object is made in the open: vkd20 does the
same steps behind caches (docs/porting.md names where).
"""

import argparse
import ctypes
import math
import os
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np
import vulkan as vk
from PIL import Image
from pyglm import glm

HERE = Path(__file__).resolve().parent
DATA = HERE.parent.parent / "data"
UINT64_MAX = 0xFFFFFFFFFFFFFFFF
COLOR_FORMAT = vk.VK_FORMAT_R8G8B8A8_SRGB    # the GPU encodes the shader's linear light to sRGB on write
DEPTH_FORMAT = vk.VK_FORMAT_D32_SFLOAT

args = argparse.ArgumentParser(description=__doc__.splitlines()[0])
args.add_argument("-o", "--output", default=Path(__file__).stem + ".png")
args.add_argument("--size", type=lambda s: int(s) if s.isdigit() and 16 <= int(s) <= 4096 else
                  sys.exit(f"--size: a whole number of pixels from 16 to 4096, got {s!r}"), default=512)
args.add_argument("--dynamic-rendering", action="store_true",
                  help="Vulkan 1.3's vkCmdBeginRendering and vkCmdPipelineBarrier2 instead of a render pass")
args = args.parse_args()
W = H = args.size
DYNAMIC = args.dynamic_rendering

# ---- The scene: the lab's geometry, camera, light and material (vkd20's defaults) ----------------------
def read_obj(path):
    """The die as 60 vertices (3 per face), each x y z, nx ny nz, u v: the lab's points, normals, uv_coords."""
    v, vn, vt, rows = [], [], [], []
    for line in Path(path).read_text().splitlines():
        kind, *rest = line.split() or [""]
        if kind in ("v", "vn", "vt"):
            {"v": v, "vn": vn, "vt": vt}[kind].append([float(x) for x in rest])
        elif kind == "f":                                  # f p/t/n p/t/n p/t/n, 1-based
            for corner in rest:
                p, t, n = (int(i) - 1 for i in corner.split("/"))
                rows.append(v[p] + vn[n] + vt[t])
    return np.array(rows, np.float32)


vertices = read_obj(HERE / "d20.obj")
model = glm.mat4(1.0)
view = glm.lookAt(glm.vec3(1.6, 1.25, 3.45), glm.vec3(0.0), glm.vec3(0.0, 1.0, 0.0))
# GL's projection maps depth to -1..1 with y up; Vulkan's clip space has depth 0..1 and y down.
proj = glm.perspectiveRH_ZO(math.radians(35.0), W / H, 0.1, 20.0)
proj[1][1] *= -1.0


def srgb_to_linear(c):
    return [x / 12.92 if x <= 0.04045 else ((x + 0.055) / 1.055) ** 2.4 for x in c]


uniforms = {          # the shaders' block, in its order: std140 puts each mat4 and vec4 on 16 bytes
    "model": model, "view": view, "proj": proj, "normal_matrix": glm.transpose(glm.inverse(model)),
    "eye": glm.vec4(1.6, 1.25, 3.45, 1.0), "light_pos": glm.vec4(3.0, 4.0, 4.0, 1.0),
    "light_color": glm.vec4(1.0), "ambient": glm.vec4(0.08, 0.08, 0.09, 0.0),
    "base_color": glm.vec4(1.0), "material": glm.vec4(0.35, 48.0, 0.25, 0.0),    # specular, shininess, r
    "tess": glm.vec4(64.0, 1.0, -0.1, 0.01)}     # inner and outer level, displacement scale, normal step
CLEAR = [*srgb_to_linear([0.10, 0.10, 0.12]), 0.0]    # vkd20's background, in linear light


def read_rgba(path):
    """A PNG as RGBA8 rows with v = 0 at the bottom row, as OBJ's (and GL's) texture coordinates say."""
    return np.ascontiguousarray(np.asarray(Image.open(path).convert("RGBA"))[::-1])


def compile_glsl(path, stage):
    """GLSL -> SPIR-V with glslangValidator -V (a Vulkan program ships SPIR-V; GL compiles the text)."""
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "shader.spv"
        try:
            run = subprocess.run(["glslangValidator", "-V", "-S", stage, str(path), "-o", str(out)],
                                 capture_output=True, text=True)
        except FileNotFoundError:
            raise SystemExit("glslangValidator is not installed: install the Debian package glslang-tools") from None
        if run.returncode:                       # glslang's first error, on one line
            raise SystemExit(next((line for line in run.stdout.splitlines() if line.startswith("ERROR")),
                                  f"{path.name}: glslangValidator failed"))
        return out.read_bytes()


cleanup = []          # every vkDestroy*/vkFree*, run in reverse order of creation at the end

# ---- 1. Instance, with the validation layer and a debug-utils messenger -------------------------------
messages = []


def on_message(severity, types, data, user_data):
    messages.append(vk.ffi.string(data.pMessage).decode(errors="replace"))
    print("validation:", messages[-1], file=sys.stderr)
    return 0


messenger_info = vk.VkDebugUtilsMessengerCreateInfoEXT(
    messageSeverity=vk.VK_DEBUG_UTILS_MESSAGE_SEVERITY_WARNING_BIT_EXT
    | vk.VK_DEBUG_UTILS_MESSAGE_SEVERITY_ERROR_BIT_EXT,
    messageType=vk.VK_DEBUG_UTILS_MESSAGE_TYPE_GENERAL_BIT_EXT | vk.VK_DEBUG_UTILS_MESSAGE_TYPE_VALIDATION_BIT_EXT
    | vk.VK_DEBUG_UTILS_MESSAGE_TYPE_PERFORMANCE_BIT_EXT, pfnUserCallback=on_message)
app_info = vk.VkApplicationInfo(pApplicationName=Path(__file__).stem, apiVersion=vk.VK_MAKE_VERSION(1, 3, 0))
try:
    instance = vk.vkCreateInstance(vk.VkInstanceCreateInfo(
        pApplicationInfo=app_info, ppEnabledLayerNames=["VK_LAYER_KHRONOS_validation"],
        ppEnabledExtensionNames=[vk.VK_EXT_DEBUG_UTILS_EXTENSION_NAME], pNext=messenger_info), None)
except vk.VkErrorLayerNotPresent:
    raise SystemExit("VK_LAYER_KHRONOS_validation is missing: install the Debian package "
                     "vulkan-validationlayers") from None
except (vk.VkErrorIncompatibleDriver, vk.VkErrorInitializationFailed):
    raise SystemExit("no Vulkan driver: install the Debian packages mesa-vulkan-drivers and libvulkan1") from None
messenger = vk.vkGetInstanceProcAddr(instance, "vkCreateDebugUtilsMessengerEXT")(instance, messenger_info, None)

# ---- 2. Physical device, queue family, logical device and its queue -----------------------------------
physical = vk.vkEnumeratePhysicalDevices(instance)[0]
family = next(i for i, q in enumerate(vk.vkGetPhysicalDeviceQueueFamilyProperties(physical))
              if q.queueFlags & vk.VK_QUEUE_GRAPHICS_BIT)
features13 = vk.VkPhysicalDeviceVulkan13Features(dynamicRendering=vk.VK_TRUE, synchronization2=vk.VK_TRUE)
queue_info = vk.VkDeviceQueueCreateInfo(queueFamilyIndex=family, queueCount=1, pQueuePriorities=[1.0])
device = vk.vkCreateDevice(physical, vk.VkDeviceCreateInfo(     # tessellation is an optional feature: ask for it
    pQueueCreateInfos=[queue_info], pEnabledFeatures=vk.VkPhysicalDeviceFeatures(tessellationShader=vk.VK_TRUE),
    pNext=features13 if DYNAMIC else None), None)
queue = vk.vkGetDeviceQueue(device, family, 0)
memory_types = vk.vkGetPhysicalDeviceMemoryProperties(physical)


def memory_type(type_bits, flags):
    """The first memory type the resource allows (its requirements' bit mask) with the wanted properties."""
    return next(i for i in range(memory_types.memoryTypeCount)
                if type_bits & (1 << i) and memory_types.memoryTypes[i].propertyFlags & flags == flags)


# ---- 3. Buffers and their memory: glGenBuffers + glBufferData -----------------------------------------
HOST = vk.VK_MEMORY_PROPERTY_HOST_VISIBLE_BIT | vk.VK_MEMORY_PROPERTY_HOST_COHERENT_BIT


def make_buffer(size, usage, data=None):
    buffer = vk.vkCreateBuffer(device, vk.VkBufferCreateInfo(
        size=size, usage=usage, sharingMode=vk.VK_SHARING_MODE_EXCLUSIVE), None)
    need = vk.vkGetBufferMemoryRequirements(device, buffer)
    memory = vk.vkAllocateMemory(device, vk.VkMemoryAllocateInfo(
        allocationSize=need.size, memoryTypeIndex=memory_type(need.memoryTypeBits, HOST)), None)
    vk.vkBindBufferMemory(device, buffer, memory, 0)
    cleanup.append(lambda: (vk.vkDestroyBuffer(device, buffer, None), vk.vkFreeMemory(device, memory, None)))
    if data is not None:                       # host-visible: write it through a mapping
        mapped = vk.vkMapMemory(device, memory, 0, size, 0)
        np.frombuffer(mapped, np.uint8, count=size)[:] = np.frombuffer(data, np.uint8)
        vk.vkUnmapMemory(device, memory)
    return buffer, memory


vertex_buffer, _ = make_buffer(vertices.nbytes, vk.VK_BUFFER_USAGE_VERTEX_BUFFER_BIT, vertices.tobytes())
# std140 stores a mat4 column by column, as glm.value_ptr hands it to glUniformMatrix4fv (bytes(m) would not:
# pyglm's buffer protocol gives rows)
block = b"".join(ctypes.string_at(glm.value_ptr(value), glm.sizeof(value)) for value in uniforms.values())
uniform_buffer, _ = make_buffer(len(block), vk.VK_BUFFER_USAGE_UNIFORM_BUFFER_BIT, block)

# ---- 4. Command pool, and one-time commands waited on with a fence ------------------------------------
pool = vk.vkCreateCommandPool(device, vk.VkCommandPoolCreateInfo(queueFamilyIndex=family), None)
cleanup.append(lambda: vk.vkDestroyCommandPool(device, pool, None))


def submit(record):
    """Record commands into a fresh command buffer, submit them and wait (GL runs each call in turn)."""
    cb = vk.vkAllocateCommandBuffers(device, vk.VkCommandBufferAllocateInfo(
        commandPool=pool, level=vk.VK_COMMAND_BUFFER_LEVEL_PRIMARY, commandBufferCount=1))[0]
    vk.vkBeginCommandBuffer(cb, vk.VkCommandBufferBeginInfo(flags=vk.VK_COMMAND_BUFFER_USAGE_ONE_TIME_SUBMIT_BIT))
    record(cb)
    vk.vkEndCommandBuffer(cb)
    fence = vk.vkCreateFence(device, vk.VkFenceCreateInfo(), None)
    vk.vkQueueSubmit(queue, 1, [vk.VkSubmitInfo(pCommandBuffers=[cb])], fence)
    vk.vkWaitForFences(device, 1, [fence], vk.VK_TRUE, UINT64_MAX)
    vk.vkDestroyFence(device, fence, None)
    vk.vkFreeCommandBuffers(device, pool, 1, [cb])


def barrier(cb, image, old, new, src_access, dst_access, src_stage, dst_stage, level=0, levels=1,
            layers=1, aspect=vk.VK_IMAGE_ASPECT_COLOR_BIT):
    """A layout transition (GL has no layouts: the driver tracks them for you)."""
    vk.vkCmdPipelineBarrier(cb, src_stage, dst_stage, 0, 0, None, 0, None, 1, [vk.VkImageMemoryBarrier(
        srcAccessMask=src_access, dstAccessMask=dst_access, oldLayout=old, newLayout=new, image=image,
        srcQueueFamilyIndex=vk.VK_QUEUE_FAMILY_IGNORED, dstQueueFamilyIndex=vk.VK_QUEUE_FAMILY_IGNORED,
        subresourceRange=vk.VkImageSubresourceRange(aspectMask=aspect, baseMipLevel=level, levelCount=levels,
                                                    baseArrayLayer=0, layerCount=layers))])


# ---- 5. Images: glGenTextures + glTexImage2D + glGenerateMipmap ---------------------------------------
def make_image(w, h, fmt, usage, levels=1, layers=1, flags=0, aspect=vk.VK_IMAGE_ASPECT_COLOR_BIT):
    image = vk.vkCreateImage(device, vk.VkImageCreateInfo(
        flags=flags, imageType=vk.VK_IMAGE_TYPE_2D, format=fmt, extent=vk.VkExtent3D(width=w, height=h, depth=1),
        mipLevels=levels, arrayLayers=layers, samples=vk.VK_SAMPLE_COUNT_1_BIT, tiling=vk.VK_IMAGE_TILING_OPTIMAL,
        usage=usage, sharingMode=vk.VK_SHARING_MODE_EXCLUSIVE, initialLayout=vk.VK_IMAGE_LAYOUT_UNDEFINED), None)
    need = vk.vkGetImageMemoryRequirements(device, image)
    memory = vk.vkAllocateMemory(device, vk.VkMemoryAllocateInfo(
        allocationSize=need.size,
        memoryTypeIndex=memory_type(need.memoryTypeBits, vk.VK_MEMORY_PROPERTY_DEVICE_LOCAL_BIT)), None)
    vk.vkBindImageMemory(device, image, memory, 0)
    kind = vk.VK_IMAGE_VIEW_TYPE_CUBE if layers == 6 else vk.VK_IMAGE_VIEW_TYPE_2D
    image_view = vk.vkCreateImageView(device, vk.VkImageViewCreateInfo(
        image=image, viewType=kind, format=fmt, subresourceRange=vk.VkImageSubresourceRange(
            aspectMask=aspect, baseMipLevel=0, levelCount=levels, baseArrayLayer=0, layerCount=layers)), None)
    cleanup.append(lambda: (vk.vkDestroyImageView(device, image_view, None), vk.vkDestroyImage(device, image, None),
                            vk.vkFreeMemory(device, memory, None)))
    return image, image_view


def make_texture(layers_rgba, fmt, mipmapped=True):
    """One image (six layers: a cube) filled through a staging buffer; its mip chain made by linear blits,
    each level from the one above, as glGenerateMipmap does. Ends readable by shaders."""
    h, w = layers_rgba[0].shape[:2]
    levels = int(math.log2(max(w, h))) + 1 if mipmapped else 1
    n = len(layers_rgba)
    usage = vk.VK_IMAGE_USAGE_TRANSFER_SRC_BIT | vk.VK_IMAGE_USAGE_TRANSFER_DST_BIT | vk.VK_IMAGE_USAGE_SAMPLED_BIT
    image, image_view = make_image(w, h, fmt, usage, levels, n,
                                   vk.VK_IMAGE_CREATE_CUBE_COMPATIBLE_BIT if n == 6 else 0)
    texels = b"".join(layer.tobytes() for layer in layers_rgba)
    # (kept, like every object here, until the teardown; a long-running program frees it after the upload)
    staging, _ = make_buffer(len(texels), vk.VK_BUFFER_USAGE_TRANSFER_SRC_BIT, texels)
    T, FRAG = vk.VK_PIPELINE_STAGE_TRANSFER_BIT, vk.VK_PIPELINE_STAGE_FRAGMENT_SHADER_BIT
    READ, WRITE, SHADER = vk.VK_ACCESS_TRANSFER_READ_BIT, vk.VK_ACCESS_TRANSFER_WRITE_BIT, vk.VK_ACCESS_SHADER_READ_BIT
    DST, SRC = vk.VK_IMAGE_LAYOUT_TRANSFER_DST_OPTIMAL, vk.VK_IMAGE_LAYOUT_TRANSFER_SRC_OPTIMAL
    RO = vk.VK_IMAGE_LAYOUT_SHADER_READ_ONLY_OPTIMAL

    def record(cb):
        barrier(cb, image, vk.VK_IMAGE_LAYOUT_UNDEFINED, DST, 0, WRITE, vk.VK_PIPELINE_STAGE_TOP_OF_PIPE_BIT, T,
                0, levels, n)
        region = vk.VkBufferImageCopy(bufferOffset=0, bufferRowLength=0, bufferImageHeight=0,
                                      imageSubresource=vk.VkImageSubresourceLayers(
                                          aspectMask=vk.VK_IMAGE_ASPECT_COLOR_BIT, mipLevel=0, baseArrayLayer=0,
                                          layerCount=n),
                                      imageOffset=vk.VkOffset3D(x=0, y=0, z=0),
                                      imageExtent=vk.VkExtent3D(width=w, height=h, depth=1))
        vk.vkCmdCopyBufferToImage(cb, staging, image, DST, 1, [region])
        lw, lh = w, h
        for level in range(1, levels):                 # level - 1 becomes a blit's source, then read-only
            barrier(cb, image, DST, SRC, WRITE, READ, T, T, level - 1, 1, n)
            nw, nh = max(1, lw // 2), max(1, lh // 2)
            blit = vk.VkImageBlit(
                srcSubresource=vk.VkImageSubresourceLayers(aspectMask=vk.VK_IMAGE_ASPECT_COLOR_BIT,
                                                           mipLevel=level - 1, baseArrayLayer=0, layerCount=n),
                srcOffsets=[vk.VkOffset3D(x=0, y=0, z=0), vk.VkOffset3D(x=lw, y=lh, z=1)],
                dstSubresource=vk.VkImageSubresourceLayers(aspectMask=vk.VK_IMAGE_ASPECT_COLOR_BIT,
                                                           mipLevel=level, baseArrayLayer=0, layerCount=n),
                dstOffsets=[vk.VkOffset3D(x=0, y=0, z=0), vk.VkOffset3D(x=nw, y=nh, z=1)])
            vk.vkCmdBlitImage(cb, image, SRC, image, DST, 1, [blit], vk.VK_FILTER_LINEAR)
            barrier(cb, image, SRC, RO, READ, SHADER, T, FRAG, level - 1, 1, n)
            lw, lh = nw, nh
        barrier(cb, image, DST, RO, WRITE, SHADER, T, FRAG, levels - 1, 1, n)
    submit(record)
    return image_view, levels


albedo_view, albedo_levels = make_texture([read_rgba(DATA / "numberline_hires.png")], vk.VK_FORMAT_R8G8B8A8_SRGB)
# The cube: six layers in GL's face order (+X, -X, +Y, -Y, +Z, -Z), rows as stored (the cube-face table
# counts t from the top row), seen through a VK_IMAGE_VIEW_TYPE_CUBE view; always seamless in Vulkan.
faces = [np.asarray(Image.open(DATA / f"cube-room_{f}.png").convert("RGBA")) for f in
         ("posx", "negx", "posy", "negy", "posz", "negz")]
env_view, env_levels = make_texture(faces, vk.VK_FORMAT_R8G8B8A8_SRGB)
# The displacement map: 16-bit grey, linear data (R16_UNORM), v up; no mips: the TES reads level 0
heights = np.ascontiguousarray(np.asarray(Image.open(DATA / "numberline_df_inv.png"), np.uint16)[::-1])
disp_view, disp_levels = make_texture([heights], vk.VK_FORMAT_R16_UNORM, mipmapped=False)

# ---- 6. Sampler: glTexParameteri ----------------------------------------------------------------------
def make_sampler(levels, wrap=vk.VK_SAMPLER_ADDRESS_MODE_CLAMP_TO_EDGE):
    """GL_LINEAR_MIPMAP_LINEAR minification, GL_LINEAR magnification, GL_CLAMP_TO_EDGE (vkd20's default)."""
    sampler = vk.vkCreateSampler(device, vk.VkSamplerCreateInfo(
        magFilter=vk.VK_FILTER_LINEAR, minFilter=vk.VK_FILTER_LINEAR, mipmapMode=vk.VK_SAMPLER_MIPMAP_MODE_LINEAR,
        addressModeU=wrap, addressModeV=wrap, addressModeW=wrap, maxLod=float(levels)), None)
    cleanup.append(lambda: vk.vkDestroySampler(device, sampler, None))
    return sampler


albedo_sampler = make_sampler(albedo_levels)
env_sampler = make_sampler(env_levels)
disp_sampler = make_sampler(disp_levels)

# ---- 7. Descriptors: what glUniform1i(tex_sampler, 0) and the uniform values become -------------------
FRAG_STAGE, ALL = vk.VK_SHADER_STAGE_FRAGMENT_BIT, vk.VK_SHADER_STAGE_ALL_GRAPHICS
bindings = [vk.VkDescriptorSetLayoutBinding(binding=0, descriptorType=vk.VK_DESCRIPTOR_TYPE_UNIFORM_BUFFER,
                                            descriptorCount=1, stageFlags=ALL),
            vk.VkDescriptorSetLayoutBinding(binding=1, descriptorCount=1, stageFlags=FRAG_STAGE,
                                            descriptorType=vk.VK_DESCRIPTOR_TYPE_COMBINED_IMAGE_SAMPLER),
            vk.VkDescriptorSetLayoutBinding(binding=2, descriptorCount=1, stageFlags=FRAG_STAGE,
                                            descriptorType=vk.VK_DESCRIPTOR_TYPE_COMBINED_IMAGE_SAMPLER),
            vk.VkDescriptorSetLayoutBinding(binding=4, descriptorCount=1,    # read by the evaluation stage
                                            stageFlags=vk.VK_SHADER_STAGE_TESSELLATION_EVALUATION_BIT,
                                            descriptorType=vk.VK_DESCRIPTOR_TYPE_COMBINED_IMAGE_SAMPLER)]
set_layout = vk.vkCreateDescriptorSetLayout(device, vk.VkDescriptorSetLayoutCreateInfo(pBindings=bindings), None)
cleanup.append(lambda: vk.vkDestroyDescriptorSetLayout(device, set_layout, None))
sizes = [vk.VkDescriptorPoolSize(type=b.descriptorType, descriptorCount=1) for b in bindings]
descriptor_pool = vk.vkCreateDescriptorPool(device, vk.VkDescriptorPoolCreateInfo(maxSets=1, pPoolSizes=sizes), None)
cleanup.append(lambda: vk.vkDestroyDescriptorPool(device, descriptor_pool, None))
descriptor_set = vk.vkAllocateDescriptorSets(device, vk.VkDescriptorSetAllocateInfo(
    descriptorPool=descriptor_pool, pSetLayouts=[set_layout]))[0]
buffer_info = vk.VkDescriptorBufferInfo(buffer=uniform_buffer, offset=0, range=len(block))
images = [(1, albedo_sampler, albedo_view), (2, env_sampler, env_view), (4, disp_sampler, disp_view)]
image_infos = [vk.VkDescriptorImageInfo(sampler=s, imageView=v, imageLayout=vk.VK_IMAGE_LAYOUT_SHADER_READ_ONLY_OPTIMAL)
               for _, s, v in images]
writes = [vk.VkWriteDescriptorSet(dstSet=descriptor_set, dstBinding=0, descriptorCount=1,
                                  descriptorType=vk.VK_DESCRIPTOR_TYPE_UNIFORM_BUFFER, pBufferInfo=[buffer_info])]
writes += [vk.VkWriteDescriptorSet(dstSet=descriptor_set, dstBinding=b, descriptorCount=1, pImageInfo=[info],
                                   descriptorType=vk.VK_DESCRIPTOR_TYPE_COMBINED_IMAGE_SAMPLER)
           for (b, _, _), info in zip(images, image_infos, strict=True)]
vk.vkUpdateDescriptorSets(device, len(writes), writes, 0, None)
pipeline_layout = vk.vkCreatePipelineLayout(device, vk.VkPipelineLayoutCreateInfo(pSetLayouts=[set_layout]), None)
cleanup.append(lambda: vk.vkDestroyPipelineLayout(device, pipeline_layout, None))

# ---- 8. The framebuffer's images, and the render pass that clears them, draws and hands over ----------
color_image, color_view = make_image(W, H, COLOR_FORMAT, vk.VK_IMAGE_USAGE_COLOR_ATTACHMENT_BIT
                                     | vk.VK_IMAGE_USAGE_TRANSFER_SRC_BIT)
depth_image, depth_view = make_image(W, H, DEPTH_FORMAT, vk.VK_IMAGE_USAGE_DEPTH_STENCIL_ATTACHMENT_BIT,
                                     aspect=vk.VK_IMAGE_ASPECT_DEPTH_BIT)
render_pass = None
if not DYNAMIC:
    attachments = [
        vk.VkAttachmentDescription(format=COLOR_FORMAT, samples=vk.VK_SAMPLE_COUNT_1_BIT,
                                   loadOp=vk.VK_ATTACHMENT_LOAD_OP_CLEAR, storeOp=vk.VK_ATTACHMENT_STORE_OP_STORE,
                                   stencilLoadOp=vk.VK_ATTACHMENT_LOAD_OP_DONT_CARE,
                                   stencilStoreOp=vk.VK_ATTACHMENT_STORE_OP_DONT_CARE,
                                   initialLayout=vk.VK_IMAGE_LAYOUT_UNDEFINED,
                                   finalLayout=vk.VK_IMAGE_LAYOUT_TRANSFER_SRC_OPTIMAL),   # ready to copy out
        vk.VkAttachmentDescription(format=DEPTH_FORMAT, samples=vk.VK_SAMPLE_COUNT_1_BIT,
                                   loadOp=vk.VK_ATTACHMENT_LOAD_OP_CLEAR, storeOp=vk.VK_ATTACHMENT_STORE_OP_DONT_CARE,
                                   stencilLoadOp=vk.VK_ATTACHMENT_LOAD_OP_DONT_CARE,
                                   stencilStoreOp=vk.VK_ATTACHMENT_STORE_OP_DONT_CARE,
                                   initialLayout=vk.VK_IMAGE_LAYOUT_UNDEFINED,
                                   finalLayout=vk.VK_IMAGE_LAYOUT_DEPTH_STENCIL_ATTACHMENT_OPTIMAL)]
    color_ref = vk.VkAttachmentReference(attachment=0, layout=vk.VK_IMAGE_LAYOUT_COLOR_ATTACHMENT_OPTIMAL)
    depth_ref = vk.VkAttachmentReference(attachment=1, layout=vk.VK_IMAGE_LAYOUT_DEPTH_STENCIL_ATTACHMENT_OPTIMAL)
    subpass = vk.VkSubpassDescription(pipelineBindPoint=vk.VK_PIPELINE_BIND_POINT_GRAPHICS,
                                      pColorAttachments=[color_ref], pDepthStencilAttachment=depth_ref)
    # the copy after the pass waits for its colour writes
    after = vk.VkSubpassDependency(srcSubpass=0, dstSubpass=vk.VK_SUBPASS_EXTERNAL,
                                   srcStageMask=vk.VK_PIPELINE_STAGE_COLOR_ATTACHMENT_OUTPUT_BIT,
                                   dstStageMask=vk.VK_PIPELINE_STAGE_TRANSFER_BIT,
                                   srcAccessMask=vk.VK_ACCESS_COLOR_ATTACHMENT_WRITE_BIT,
                                   dstAccessMask=vk.VK_ACCESS_TRANSFER_READ_BIT)
    render_pass = vk.vkCreateRenderPass(device, vk.VkRenderPassCreateInfo(
        pAttachments=attachments, pSubpasses=[subpass], pDependencies=[after]), None)
    cleanup.append(lambda: vk.vkDestroyRenderPass(device, render_pass, None))
    framebuffer = vk.vkCreateFramebuffer(device, vk.VkFramebufferCreateInfo(
        renderPass=render_pass, pAttachments=[color_view, depth_view], width=W, height=H, layers=1), None)
    cleanup.append(lambda: vk.vkDestroyFramebuffer(device, framebuffer, None))

# ---- 9. Shader modules and the pipeline: glCreateShader/glLinkProgram plus every glEnable ------------
STAGES = {"vert": vk.VK_SHADER_STAGE_VERTEX_BIT, "tesc": vk.VK_SHADER_STAGE_TESSELLATION_CONTROL_BIT,
          "tese": vk.VK_SHADER_STAGE_TESSELLATION_EVALUATION_BIT, "frag": vk.VK_SHADER_STAGE_FRAGMENT_BIT}


def make_pipeline(shaders, vertex_input, depth_test=True, cull=vk.VK_CULL_MODE_BACK_BIT):
    modules = []
    for stage, path in shaders.items():
        code = compile_glsl(path, stage)
        modules.append(vk.vkCreateShaderModule(device, vk.VkShaderModuleCreateInfo(
            codeSize=len(code), pCode=code), None))
    stage_infos = [vk.VkPipelineShaderStageCreateInfo(stage=STAGES[stage], module=m, pName="main")
                   for stage, m in zip(shaders, modules, strict=True)]
    patches = "tesc" in shaders       # glPatchParameteri(GL_PATCH_VERTICES, 3) and GL_PATCHES
    topology = vk.VK_PRIMITIVE_TOPOLOGY_PATCH_LIST if patches else vk.VK_PRIMITIVE_TOPOLOGY_TRIANGLE_LIST
    rendering = vk.VkPipelineRenderingCreateInfo(pColorAttachmentFormats=[COLOR_FORMAT],
                                                 depthAttachmentFormat=DEPTH_FORMAT)
    info = vk.VkGraphicsPipelineCreateInfo(
        pNext=rendering if DYNAMIC else None, pStages=stage_infos, pVertexInputState=vertex_input,
        pInputAssemblyState=vk.VkPipelineInputAssemblyStateCreateInfo(topology=topology),
        pTessellationState=vk.VkPipelineTessellationStateCreateInfo(patchControlPoints=3) if patches else None,
        pViewportState=vk.VkPipelineViewportStateCreateInfo(viewportCount=1, scissorCount=1),   # set when drawing
        pRasterizationState=vk.VkPipelineRasterizationStateCreateInfo(   # glEnable(GL_CULL_FACE), glFrontFace(GL_CCW)
            polygonMode=vk.VK_POLYGON_MODE_FILL, cullMode=cull, frontFace=vk.VK_FRONT_FACE_COUNTER_CLOCKWISE,
            lineWidth=1.0),
        pMultisampleState=vk.VkPipelineMultisampleStateCreateInfo(rasterizationSamples=vk.VK_SAMPLE_COUNT_1_BIT),
        pDepthStencilState=vk.VkPipelineDepthStencilStateCreateInfo(      # glEnable(GL_DEPTH_TEST), GL_LESS
            depthTestEnable=depth_test, depthWriteEnable=depth_test, depthCompareOp=vk.VK_COMPARE_OP_LESS),
        pColorBlendState=vk.VkPipelineColorBlendStateCreateInfo(pAttachments=[vk.VkPipelineColorBlendAttachmentState(
            colorWriteMask=0xF)]),
        pDynamicState=vk.VkPipelineDynamicStateCreateInfo(            # glViewport's place: a command
            pDynamicStates=[vk.VK_DYNAMIC_STATE_VIEWPORT, vk.VK_DYNAMIC_STATE_SCISSOR]),
        layout=pipeline_layout, renderPass=render_pass, subpass=0)
    pipeline = vk.vkCreateGraphicsPipelines(device, None, 1, [info], None)[0]
    for m in modules:                           # baked into the pipeline: the modules can go
        vk.vkDestroyShaderModule(device, m, None)
    cleanup.append(lambda: vk.vkDestroyPipeline(device, pipeline, None))
    return pipeline


# glVertexAttribPointer(0..2, ...) over one interleaved buffer: x y z, nx ny nz, u v (32 bytes a vertex)
attributes = [vk.VkVertexInputAttributeDescription(location=i, binding=0, format=f, offset=o) for i, (f, o) in
              enumerate([(vk.VK_FORMAT_R32G32B32_SFLOAT, 0), (vk.VK_FORMAT_R32G32B32_SFLOAT, 12),
                         (vk.VK_FORMAT_R32G32_SFLOAT, 24)])]
die_input = vk.VkPipelineVertexInputStateCreateInfo(
    pVertexBindingDescriptions=[vk.VkVertexInputBindingDescription(binding=0, stride=32,
                                                                   inputRate=vk.VK_VERTEX_INPUT_RATE_VERTEX)],
    pVertexAttributeDescriptions=attributes)
# The fragment stage is 3.2's: it reads the same three inputs, now from the evaluation stage
die = make_pipeline({"vert": HERE / "shaders/lab3_4.vert", "tesc": HERE / "shaders/lab3_4.tesc",
                     "tese": HERE / "shaders/lab3_4.tese", "frag": HERE / "shaders/lab3_2.frag"}, die_input)
# The room: no vertex input (the shader makes its triangle), no depth test, drawn first
sky = make_pipeline({"vert": HERE / "shaders/sky.vert", "frag": HERE / "shaders/sky.frag"},
                    vk.VkPipelineVertexInputStateCreateInfo(), depth_test=False, cull=vk.VK_CULL_MODE_NONE)

# ---- 10. Record the frame, submit it, wait on its fence, read the image back --------------------------
readback, readback_memory = make_buffer(W * H * 4, vk.VK_BUFFER_USAGE_TRANSFER_DST_BIT)
area = vk.VkRect2D(offset=vk.VkOffset2D(x=0, y=0), extent=vk.VkExtent2D(width=W, height=H))


def begin_drawing(cb):
    clears = [vk.VkClearValue(color=vk.VkClearColorValue(float32=CLEAR)),
              vk.VkClearValue(depthStencil=vk.VkClearDepthStencilValue(depth=1.0, stencil=0))]
    if not DYNAMIC:       # the render pass moves both images to their attachment layouts and clears them
        vk.vkCmdBeginRenderPass(cb, vk.VkRenderPassBeginInfo(renderPass=render_pass, framebuffer=framebuffer,
                                                             renderArea=area, pClearValues=clears),
                                vk.VK_SUBPASS_CONTENTS_INLINE)
        return
    # Dynamic rendering: no render pass or framebuffer objects; the layout transitions are this barrier.
    to_attachment = [vk.VkImageMemoryBarrier2(
        srcStageMask=vk.VK_PIPELINE_STAGE_2_NONE, srcAccessMask=0, dstStageMask=stage, dstAccessMask=access,
        oldLayout=vk.VK_IMAGE_LAYOUT_UNDEFINED, newLayout=layout, image=image,
        srcQueueFamilyIndex=vk.VK_QUEUE_FAMILY_IGNORED, dstQueueFamilyIndex=vk.VK_QUEUE_FAMILY_IGNORED,
        subresourceRange=vk.VkImageSubresourceRange(aspectMask=aspect, baseMipLevel=0, levelCount=1,
                                                    baseArrayLayer=0, layerCount=1))
        for image, layout, aspect, stage, access in [
            (color_image, vk.VK_IMAGE_LAYOUT_COLOR_ATTACHMENT_OPTIMAL, vk.VK_IMAGE_ASPECT_COLOR_BIT,
             vk.VK_PIPELINE_STAGE_2_COLOR_ATTACHMENT_OUTPUT_BIT, vk.VK_ACCESS_2_COLOR_ATTACHMENT_WRITE_BIT),
            (depth_image, vk.VK_IMAGE_LAYOUT_DEPTH_ATTACHMENT_OPTIMAL, vk.VK_IMAGE_ASPECT_DEPTH_BIT,
             vk.VK_PIPELINE_STAGE_2_EARLY_FRAGMENT_TESTS_BIT | vk.VK_PIPELINE_STAGE_2_LATE_FRAGMENT_TESTS_BIT,
             vk.VK_ACCESS_2_DEPTH_STENCIL_ATTACHMENT_WRITE_BIT)]]
    vk.vkCmdPipelineBarrier2(cb, vk.VkDependencyInfo(pImageMemoryBarriers=to_attachment))
    color = vk.VkRenderingAttachmentInfo(imageView=color_view, imageLayout=vk.VK_IMAGE_LAYOUT_COLOR_ATTACHMENT_OPTIMAL,
                                         loadOp=vk.VK_ATTACHMENT_LOAD_OP_CLEAR, storeOp=vk.VK_ATTACHMENT_STORE_OP_STORE,
                                         clearValue=clears[0])
    depth = vk.VkRenderingAttachmentInfo(imageView=depth_view, imageLayout=vk.VK_IMAGE_LAYOUT_DEPTH_ATTACHMENT_OPTIMAL,
                                         loadOp=vk.VK_ATTACHMENT_LOAD_OP_CLEAR,
                                         storeOp=vk.VK_ATTACHMENT_STORE_OP_DONT_CARE, clearValue=clears[1])
    vk.vkCmdBeginRendering(cb, vk.VkRenderingInfo(renderArea=area, layerCount=1, pColorAttachments=[color],
                                                  pDepthAttachment=depth))


def end_drawing(cb):
    if not DYNAMIC:
        vk.vkCmdEndRenderPass(cb)           # its final layout: TRANSFER_SRC_OPTIMAL
        return
    vk.vkCmdEndRendering(cb)
    to_copy = vk.VkImageMemoryBarrier2(
        srcStageMask=vk.VK_PIPELINE_STAGE_2_COLOR_ATTACHMENT_OUTPUT_BIT,
        srcAccessMask=vk.VK_ACCESS_2_COLOR_ATTACHMENT_WRITE_BIT, dstStageMask=vk.VK_PIPELINE_STAGE_2_COPY_BIT,
        dstAccessMask=vk.VK_ACCESS_2_TRANSFER_READ_BIT, oldLayout=vk.VK_IMAGE_LAYOUT_COLOR_ATTACHMENT_OPTIMAL,
        newLayout=vk.VK_IMAGE_LAYOUT_TRANSFER_SRC_OPTIMAL, image=color_image,
        srcQueueFamilyIndex=vk.VK_QUEUE_FAMILY_IGNORED, dstQueueFamilyIndex=vk.VK_QUEUE_FAMILY_IGNORED,
        subresourceRange=vk.VkImageSubresourceRange(aspectMask=vk.VK_IMAGE_ASPECT_COLOR_BIT, baseMipLevel=0,
                                                    levelCount=1, baseArrayLayer=0, layerCount=1))
    vk.vkCmdPipelineBarrier2(cb, vk.VkDependencyInfo(pImageMemoryBarriers=[to_copy]))


def draw_frame(cb):
    begin_drawing(cb)
    vk.vkCmdSetViewport(cb, 0, 1, [vk.VkViewport(x=0, y=0, width=W, height=H, minDepth=0.0, maxDepth=1.0)])
    vk.vkCmdSetScissor(cb, 0, 1, [area])
    vk.vkCmdBindDescriptorSets(cb, vk.VK_PIPELINE_BIND_POINT_GRAPHICS, pipeline_layout, 0, 1, [descriptor_set],
                               0, None)
    vk.vkCmdBindPipeline(cb, vk.VK_PIPELINE_BIND_POINT_GRAPHICS, sky)
    vk.vkCmdDraw(cb, 3, 1, 0, 0)
    vk.vkCmdBindPipeline(cb, vk.VK_PIPELINE_BIND_POINT_GRAPHICS, die)      # the same layout: the set stays bound
    vk.vkCmdBindVertexBuffers(cb, 0, 1, [vertex_buffer], [0])
    # One draw per patch, as the preset draws them (displacement.patches_per_draw = 1): lavapipe renders
    # garbage where one draw evaluates more than 65535 vertices (here 20 x 2980, just under it)
    for face in range(len(vertices) // 3):
        vk.vkCmdDraw(cb, 3, 1, 3 * face, 0)             # glDrawArrays(GL_PATCHES, 3 * face, 3)
    end_drawing(cb)
    copy = vk.VkBufferImageCopy(bufferOffset=0, bufferRowLength=0, bufferImageHeight=0,
                                imageSubresource=vk.VkImageSubresourceLayers(
                                    aspectMask=vk.VK_IMAGE_ASPECT_COLOR_BIT, mipLevel=0, baseArrayLayer=0,
                                    layerCount=1),
                                imageOffset=vk.VkOffset3D(x=0, y=0, z=0),
                                imageExtent=vk.VkExtent3D(width=W, height=H, depth=1))
    vk.vkCmdCopyImageToBuffer(cb, color_image, vk.VK_IMAGE_LAYOUT_TRANSFER_SRC_OPTIMAL, readback, 1, [copy])


submit(draw_frame)                       # the fence wait covers the copy: the buffer is ready to map
mapped = vk.vkMapMemory(device, readback_memory, 0, W * H * 4, 0)
pixels = np.frombuffer(mapped, np.uint8, count=W * H * 4).reshape(H, W, 4).copy()   # copy before unmapping
vk.vkUnmapMemory(device, readback_memory)

# ---- 11. PNG (row 0 is the top in Vulkan: no flip, unlike glReadPixels), then tear down in reverse -----
partial = Path(args.output).with_name(Path(args.output).name + ".partial")
try:
    Image.fromarray(pixels, "RGBA").save(partial, format="PNG")
    os.replace(partial, args.output)      # written whole or not at all
except OSError as exc:
    partial.unlink(missing_ok=True)
    raise SystemExit(f"cannot write {args.output}: {exc.strerror or exc}") from None
vk.vkDeviceWaitIdle(device)
for destroy in reversed(cleanup):
    destroy()
vk.vkDestroyDevice(device, None)                      # the layer reports any object still alive here
vk.vkGetInstanceProcAddr(instance, "vkDestroyDebugUtilsMessengerEXT")(instance, messenger, None)
vk.vkDestroyInstance(instance, None)
print(f"wrote {args.output} ({W}x{H}); validation messages: {len(messages)}")
sys.exit(1 if messages else 0)

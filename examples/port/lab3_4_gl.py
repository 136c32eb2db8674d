"""Lab 3.4, displacement mapping, in OpenGL 4.5: lab3_2_gl.py plus the two tessellation shaders, the
displacement map on texture unit 2 and GL_PATCHES.

    python examples/port/lab3_4_gl.py -o lab3_4_gl.png [--size 512]

lab3_4_vk.py is the same program in Vulkan. It draws vkd20's `lab3-4-as-written` preset at one sample per
pixel; any GL error raises (PyOpenGL checks glGetError after every call).
"""

import argparse
import ctypes
import math
import os
import sys
from pathlib import Path

os.environ.setdefault("PYOPENGL_PLATFORM", "egl")      # no window, no display: EGL on Mesa's llvmpipe
os.environ.setdefault("EGL_PLATFORM", "surfaceless")

import numpy as np
from OpenGL import EGL
from OpenGL.GL import *  # the lab's C API, name for name
from PIL import Image
from pyglm import glm

HERE = Path(__file__).resolve().parent
DATA = HERE.parent.parent / "data"

args = argparse.ArgumentParser(description=__doc__.splitlines()[0])
args.add_argument("-o", "--output", default=Path(__file__).stem + ".png")
args.add_argument("--size", type=lambda s: int(s) if s.isdigit() and 16 <= int(s) <= 4096 else
                  sys.exit(f"--size: a whole number of pixels from 16 to 4096, got {s!r}"), default=512)
args = args.parse_args()
W = H = args.size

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
proj = glm.perspective(math.radians(35.0), W / H, 0.1, 20.0)        # GL's clip space: depth -1..1, y up


def srgb_to_linear(c):
    return [x / 12.92 if x <= 0.04045 else ((x + 0.055) / 1.055) ** 2.4 for x in c]


uniforms = {
    "model": model, "view": view, "proj": proj, "normal_matrix": glm.transpose(glm.inverse(model)),
    "eye": glm.vec4(1.6, 1.25, 3.45, 1.0), "light_pos": glm.vec4(3.0, 4.0, 4.0, 1.0),
    "light_color": glm.vec4(1.0), "ambient": glm.vec4(0.08, 0.08, 0.09, 0.0),
    "base_color": glm.vec4(1.0), "material": glm.vec4(0.35, 48.0, 0.25, 0.0),    # specular, shininess, r
    "tess": glm.vec4(64.0, 1.0, -0.1, 0.01)}     # inner and outer level, displacement scale, normal step
CLEAR = [*srgb_to_linear([0.10, 0.10, 0.12]), 0.0]    # vkd20's background, in linear light


def read_rgba(path):
    """A PNG as RGBA8 rows with v = 0 at the bottom row: glTexImage2D's first row is t = 0."""
    return np.ascontiguousarray(np.asarray(Image.open(path).convert("RGBA"))[::-1])


# ---- 1-2. A context: EGL without a surface (what GLFW's window gave the lab) ---------------------------
display = EGL.eglGetDisplay(EGL.EGL_DEFAULT_DISPLAY)
try:
    EGL.eglInitialize(display, None, None)
except EGL.EGLError:
    raise SystemExit("no EGL display: install the Debian packages libegl1 libegl-mesa0 libgl1-mesa-dri") from None
config, count = EGL.EGLConfig(), EGL.EGLint()
EGL.eglChooseConfig(display, (EGL.EGLint * 5)(EGL.EGL_RENDERABLE_TYPE, EGL.EGL_OPENGL_BIT, EGL.EGL_SURFACE_TYPE, 0,
                                              EGL.EGL_NONE), ctypes.pointer(config), 1, ctypes.pointer(count))
EGL.eglBindAPI(EGL.EGL_OPENGL_API)
context = EGL.eglCreateContext(display, config, EGL.EGL_NO_CONTEXT, (EGL.EGLint * 7)(
    EGL.EGL_CONTEXT_MAJOR_VERSION, 4, EGL.EGL_CONTEXT_MINOR_VERSION, 5,
    EGL.EGL_CONTEXT_OPENGL_PROFILE_MASK, EGL.EGL_CONTEXT_OPENGL_CORE_PROFILE_BIT, EGL.EGL_NONE))
EGL.eglMakeCurrent(display, EGL.EGL_NO_SURFACE, EGL.EGL_NO_SURFACE, context)

# ---- 3. Buffers: the vertices into a VBO, described by a VAO -----------------------------------------
vao = glGenVertexArrays(1)
glBindVertexArray(vao)
vbo = glGenBuffers(1)
glBindBuffer(GL_ARRAY_BUFFER, vbo)
glBufferData(GL_ARRAY_BUFFER, vertices.nbytes, vertices, GL_STATIC_DRAW)
for location, (size, offset) in enumerate([(3, 0), (3, 12), (2, 24)]):      # x y z, nx ny nz, u v
    glVertexAttribPointer(location, size, GL_FLOAT, GL_FALSE, 32, ctypes.c_void_p(offset))
    glEnableVertexAttribArray(location)

# ---- 5-6. The texture, its mip chain and its sampling parameters -------------------------------------
albedo = read_rgba(DATA / "numberline_hires.png")
texture_handle = glGenTextures(1)
glActiveTexture(GL_TEXTURE0)
glBindTexture(GL_TEXTURE_2D, texture_handle)
# GL_SRGB8_ALPHA8: the sampler decodes sRGB to linear light, as Vulkan's R8G8B8A8_SRGB
glTexImage2D(GL_TEXTURE_2D, 0, GL_SRGB8_ALPHA8, albedo.shape[1], albedo.shape[0], 0, GL_RGBA, GL_UNSIGNED_BYTE,
             albedo)
glGenerateMipmap(GL_TEXTURE_2D)
glTexParameteri(GL_TEXTURE_2D, GL_TEXTURE_MIN_FILTER, GL_LINEAR_MIPMAP_LINEAR)
glTexParameteri(GL_TEXTURE_2D, GL_TEXTURE_MAG_FILTER, GL_LINEAR)
glTexParameteri(GL_TEXTURE_2D, GL_TEXTURE_WRAP_S, GL_CLAMP_TO_EDGE)
glTexParameteri(GL_TEXTURE_2D, GL_TEXTURE_WRAP_T, GL_CLAMP_TO_EDGE)
# The cube map: the lab's steps 1-4 (GL_TEXTURE_CUBE_MAP_POSITIVE_X + i), rows as stored
env_handle = glGenTextures(1)
glActiveTexture(GL_TEXTURE1)
glBindTexture(GL_TEXTURE_CUBE_MAP, env_handle)
for i, face in enumerate(("posx", "negx", "posy", "negy", "posz", "negz")):
    rgba = np.asarray(Image.open(DATA / f"cube-room_{face}.png").convert("RGBA"))
    glTexImage2D(GL_TEXTURE_CUBE_MAP_POSITIVE_X + i, 0, GL_SRGB8_ALPHA8, rgba.shape[1], rgba.shape[0], 0, GL_RGBA,
                 GL_UNSIGNED_BYTE, np.ascontiguousarray(rgba))
glGenerateMipmap(GL_TEXTURE_CUBE_MAP)
glTexParameteri(GL_TEXTURE_CUBE_MAP, GL_TEXTURE_MIN_FILTER, GL_LINEAR_MIPMAP_LINEAR)
glTexParameteri(GL_TEXTURE_CUBE_MAP, GL_TEXTURE_MAG_FILTER, GL_LINEAR)
for wrap in (GL_TEXTURE_WRAP_S, GL_TEXTURE_WRAP_T, GL_TEXTURE_WRAP_R):
    glTexParameteri(GL_TEXTURE_CUBE_MAP, wrap, GL_CLAMP_TO_EDGE)
glEnable(GL_TEXTURE_CUBE_MAP_SEAMLESS)            # filtering across face edges: Vulkan always does
# The displacement map: 16-bit grey, linear data (GL_R16), v up; no mips: the TES reads level 0
heights = np.ascontiguousarray(np.asarray(Image.open(DATA / "numberline_df_inv.png"), np.uint16)[::-1])
disp_handle = glGenTextures(1)
glActiveTexture(GL_TEXTURE2)
glBindTexture(GL_TEXTURE_2D, disp_handle)
glTexImage2D(GL_TEXTURE_2D, 0, GL_R16, heights.shape[1], heights.shape[0], 0, GL_RED, GL_UNSIGNED_SHORT, heights)
glTexParameteri(GL_TEXTURE_2D, GL_TEXTURE_MIN_FILTER, GL_LINEAR)
glTexParameteri(GL_TEXTURE_2D, GL_TEXTURE_MAG_FILTER, GL_LINEAR)
glTexParameteri(GL_TEXTURE_2D, GL_TEXTURE_WRAP_S, GL_CLAMP_TO_EDGE)
glTexParameteri(GL_TEXTURE_2D, GL_TEXTURE_WRAP_T, GL_CLAMP_TO_EDGE)

# ---- 8. An offscreen framebuffer: sRGB colour and a float depth buffer -------------------------------
fbo = glGenFramebuffers(1)
glBindFramebuffer(GL_FRAMEBUFFER, fbo)
color_rb, depth_rb = glGenRenderbuffers(2)
glBindRenderbuffer(GL_RENDERBUFFER, color_rb)
glRenderbufferStorage(GL_RENDERBUFFER, GL_SRGB8_ALPHA8, W, H)
glFramebufferRenderbuffer(GL_FRAMEBUFFER, GL_COLOR_ATTACHMENT0, GL_RENDERBUFFER, color_rb)
glBindRenderbuffer(GL_RENDERBUFFER, depth_rb)
glRenderbufferStorage(GL_RENDERBUFFER, GL_DEPTH_COMPONENT32F, W, H)
glFramebufferRenderbuffer(GL_FRAMEBUFFER, GL_DEPTH_ATTACHMENT, GL_RENDERBUFFER, depth_rb)
assert glCheckFramebufferStatus(GL_FRAMEBUFFER) == GL_FRAMEBUFFER_COMPLETE
glEnable(GL_FRAMEBUFFER_SRGB)                     # encode the shader's linear light on write

# ---- 9. Shaders and program; the fixed-function state -----------------------------------------------
def make_program(shaders):
    program = glCreateProgram()
    for kind, path in shaders.items():
        shader = glCreateShader(kind)
        glShaderSource(shader, Path(path).read_text())
        glCompileShader(shader)
        if not glGetShaderiv(shader, GL_COMPILE_STATUS):
            raise SystemExit(f"{path}: {glGetShaderInfoLog(shader).decode()}")
        glAttachShader(program, shader)
        glDeleteShader(shader)                    # freed with the program
    glLinkProgram(program)
    if not glGetProgramiv(program, GL_LINK_STATUS):
        raise SystemExit(glGetProgramInfoLog(program).decode())
    return program


program = make_program({GL_VERTEX_SHADER: HERE / "shaders/lab3_4.vert",         # the lab's glCreateShader(
                        GL_TESS_CONTROL_SHADER: HERE / "shaders/lab3_4.tesc",   # GL_TESS_CONTROL_SHADER)
                        GL_TESS_EVALUATION_SHADER: HERE / "shaders/lab3_4.tese",
                        GL_FRAGMENT_SHADER: HERE / "shaders/lab3_2.frag"})       # 3.2's, unchanged
sky = make_program({GL_VERTEX_SHADER: HERE / "shaders/sky.vert", GL_FRAGMENT_SHADER: HERE / "shaders/sky.frag"})
glEnable(GL_DEPTH_TEST)
glDepthFunc(GL_LESS)
glEnable(GL_CULL_FACE)
glFrontFace(GL_CCW)

# ---- 7. Uniforms: the values by name, the sampler by texture unit ------------------------------------
for p in (program, sky):                   # each program has its own uniforms (-1: not used by it, ignored)
    glUseProgram(p)
    for name, value in uniforms.items():
        where = glGetUniformLocation(p, name)
        if isinstance(value, glm.mat4):
            glUniformMatrix4fv(where, 1, GL_FALSE, glm.value_ptr(value))
        else:
            glUniform4fv(where, 1, glm.value_ptr(value))
    glUniform1i(glGetUniformLocation(p, "tex_sampler"), 0)       # texture unit 0
    glUniform1i(glGetUniformLocation(p, "env_sampler"), 1)       # texture unit 1
    glUniform1i(glGetUniformLocation(p, "disp_sampler"), 2)      # texture unit 2

# ---- 10. Draw, and read the image back ---------------------------------------------------------------
glViewport(0, 0, W, H)
glClearColor(*CLEAR)
glClear(GL_COLOR_BUFFER_BIT | GL_DEPTH_BUFFER_BIT)
glBindVertexArray(vao)
glUseProgram(sky)                                 # the room first, without depth test or culling
glDisable(GL_DEPTH_TEST)
glDisable(GL_CULL_FACE)
glDrawArrays(GL_TRIANGLES, 0, 3)
glEnable(GL_DEPTH_TEST)
glEnable(GL_CULL_FACE)
glUseProgram(program)
glPatchParameteri(GL_PATCH_VERTICES, 3)           # each face one triangular patch
for face in range(len(vertices) // 3):            # one draw per patch, as the Vulkan program and the preset do
    glDrawArrays(GL_PATCHES, 3 * face, 3)
data = glReadPixels(0, 0, W, H, GL_RGBA, GL_UNSIGNED_BYTE)
pixels = np.frombuffer(data, np.uint8).reshape(H, W, 4)[::-1]    # glReadPixels' row 0 is the bottom

# ---- 11. PNG, then tear down ------------------------------------------------------------------------
partial = Path(args.output).with_name(Path(args.output).name + ".partial")
try:
    Image.fromarray(np.ascontiguousarray(pixels), "RGBA").save(partial, format="PNG")
    os.replace(partial, args.output)      # written whole or not at all
except OSError as exc:
    partial.unlink(missing_ok=True)
    raise SystemExit(f"cannot write {args.output}: {exc.strerror or exc}") from None
glDeleteProgram(program)
glDeleteProgram(sky)
glDeleteTextures([texture_handle, env_handle, disp_handle])
glDeleteBuffers(1, [vbo])
glDeleteVertexArrays(1, [vao])
glDeleteRenderbuffers(2, [color_rb, depth_rb])
glDeleteFramebuffers(1, [fbo])
EGL.eglMakeCurrent(display, EGL.EGL_NO_SURFACE, EGL.EGL_NO_SURFACE, EGL.EGL_NO_CONTEXT)
EGL.eglDestroyContext(display, context)
EGL.eglTerminate(display)
print(f"wrote {args.output} ({W}x{H})")

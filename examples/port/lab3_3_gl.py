"""Lab 3.3, normal mapping, in OpenGL 4.5: lab3_1_gl.py plus a tangent attribute, the normal map on texture
unit 1 and the TBN rotation in the fragment shader.

    python examples/port/lab3_3_gl.py -o lab3_3_gl.png [--size 512]

lab3_3_vk.py is the same program in Vulkan. It draws vkd20's `lab3-3-normalmap` preset with the lab's map
(textures.normal = "numberline_nmap_hires.png") at one sample per pixel; any GL error raises (PyOpenGL
checks glGetError after every call).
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


def with_tangents(vertices):
    """Lab 3.3: each face's tangent from the uv deltas of two edges, eqs. (1)-(7) -- with r = 1 / det multiplied
    in, where the lab divides by it (that multiplies by det: right direction, wrong length). Appended to each
    corner as x y z w: the unit tangent and the side of the bitangent b, +1 where b = cross(n, t)."""
    rows = []
    for p1, p2, p3 in vertices.reshape(-1, 3, 8).astype(np.float64):
        e1, e2 = p2[:3] - p1[:3], p3[:3] - p1[:3]                    # (1), (2)
        (du1, dv1), (du2, dv2) = p2[6:] - p1[6:], p3[6:] - p1[6:]    # (3), (4)
        r = 1.0 / (du1 * dv2 - dv1 * du2)                            # (5)
        t = (dv2 * e1 - dv1 * e2) * r                                # (6)
        b = (du1 * e2 - du2 * e1) * r                                # (7)
        w = 1.0 if np.dot(np.cross(p1[3:6], t), b) > 0 else -1.0
        rows += [[*corner, *(t / np.linalg.norm(t)), w] for corner in (p1, p2, p3)]
    return np.array(rows, np.float32)


vertices = with_tangents(read_obj(HERE / "d20.obj"))
def srgb_to_linear(c):
    return [x / 12.92 if x <= 0.04045 else ((x + 0.055) / 1.055) ** 2.4 for x in c]


model = glm.mat4(1.0)
view = glm.lookAt(glm.vec3(1.6, 1.25, 3.45), glm.vec3(0.0), glm.vec3(0.0, 1.0, 0.0))
proj = glm.perspective(math.radians(35.0), W / H, 0.1, 20.0)        # GL's clip space: depth -1..1, y up


uniforms = {
    "model": model, "view": view, "proj": proj, "normal_matrix": glm.transpose(glm.inverse(model)),
    "eye": glm.vec4(1.6, 1.25, 3.45, 1.0), "light_pos": glm.vec4(3.0, 4.0, 4.0, 1.0),
    "light_color": glm.vec4(1.0), "ambient": glm.vec4(0.08, 0.08, 0.09, 0.0),
    "base_color": glm.vec4(*srgb_to_linear([0.55, 0.78, 1.0]), 1.0),      # the preset's light blue
    "material": glm.vec4(0.35, 48.0, 0.0, 0.0)}     # specular, shininess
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
for location, (size, offset) in enumerate([(3, 0), (3, 12), (2, 24), (4, 32)]):   # x y z, nx ny nz, u v, t w
    glVertexAttribPointer(location, size, GL_FLOAT, GL_FALSE, 48, ctypes.c_void_p(offset))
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
normals = read_rgba(DATA / "numberline_nmap_hires.png")
normal_handle = glGenTextures(1)
glActiveTexture(GL_TEXTURE1)
glBindTexture(GL_TEXTURE_2D, normal_handle)
# GL_RGBA8, not sRGB: the texels are vectors, read back as they are stored
glTexImage2D(GL_TEXTURE_2D, 0, GL_RGBA8, normals.shape[1], normals.shape[0], 0, GL_RGBA, GL_UNSIGNED_BYTE, normals)
glGenerateMipmap(GL_TEXTURE_2D)
glTexParameteri(GL_TEXTURE_2D, GL_TEXTURE_MIN_FILTER, GL_LINEAR_MIPMAP_LINEAR)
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


program = make_program({GL_VERTEX_SHADER: HERE / "shaders/lab3_3.vert",
                        GL_FRAGMENT_SHADER: HERE / "shaders/lab3_3.frag"})
glEnable(GL_DEPTH_TEST)
glDepthFunc(GL_LESS)
glEnable(GL_CULL_FACE)
glFrontFace(GL_CCW)

# ---- 7. Uniforms: the values by name, the sampler by texture unit ------------------------------------
glUseProgram(program)
for name, value in uniforms.items():
    where = glGetUniformLocation(program, name)
    if isinstance(value, glm.mat4):
        glUniformMatrix4fv(where, 1, GL_FALSE, glm.value_ptr(value))
    else:
        glUniform4fv(where, 1, glm.value_ptr(value))
glUniform1i(glGetUniformLocation(program, "tex_sampler"), 0)     # texture unit 0
glUniform1i(glGetUniformLocation(program, "normal_sampler"), 1)  # texture unit 1: the lab's "*"

# ---- 10. Draw, and read the image back ---------------------------------------------------------------
glViewport(0, 0, W, H)
glClearColor(*CLEAR)
glClear(GL_COLOR_BUFFER_BIT | GL_DEPTH_BUFFER_BIT)
glBindVertexArray(vao)
glDrawArrays(GL_TRIANGLES, 0, len(vertices))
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
glDeleteTextures([texture_handle, normal_handle])
glDeleteBuffers(1, [vbo])
glDeleteVertexArrays(1, [vao])
glDeleteRenderbuffers(2, [color_rb, depth_rb])
glDeleteFramebuffers(1, [fbo])
EGL.eglMakeCurrent(display, EGL.EGL_NO_SURFACE, EGL.EGL_NO_SURFACE, EGL.EGL_NO_CONTEXT)
EGL.eglDestroyContext(display, context)
EGL.eglTerminate(display)
print(f"wrote {args.output} ({W}x{H})")

"""GLRenderer: the Vulkan renderer's frame, drawn through OpenGL 4.5 (moderngl on llvmpipe, headless EGL).

Everything the frame is made of comes from the same code as the Vulkan path: the plan (stages, defines,
bindings, vertex layout, specialization), the effects' texels and samplers, the mesh and its patches,
the tessellation levels and patches per draw, the std140 uniform block. (Draws are not split further at
2^16 evaluated vertices, lavapipe's limit: primitive counts do not depend on the split.) What differs is
only the API, side by side with vkd20/renderer/ (the names of the Vulkan calls in the comments):

- VkInstance + VkDevice + validation  ->  one EGL context (moderngl.create_standalone_context)
- VkImage + staging copy of levels   ->  glTexImage2D per level (the same CPU mip chain), on a shared
                                           context's worker thread (vkd20/gl/textures.py)
- VkSampler                            ->  a sampler object (glSamplerParameteri: moderngl has no mirror)
- descriptor set (set 0, binding N)    ->  texture unit N and uniform-block binding point 0
- VkPipeline (stages, vertex input,    ->  a program (glCreateShader/glAttachShader/glLinkProgram), a VAO,
  rasterisation, depth, blend state)       glEnable/glDepthFunc/glFrontFace set before the draw
- render pass + command buffer +       ->  a framebuffer, draws issued directly and glFlush'ed (the frame
  fence + copy to a buffer                 runs while Python goes on); readback by glReadPixels, which waits
                                           for it (multisampling resolved by glBlitFramebuffer)
- pipeline statistics query            ->  GL_PRIMITIVES_GENERATED (the primitives the last geometry stage
                                           emits: Vulkan's clipping invocations)

Clip space: Vulkan's depth is [0, 1] and GL's [-1, 1] by default. With reversed depth (the default,
vkd20/scene/camera.py) the twin asks GL for Vulkan's convention, glClipControl(GL_LOWER_LEFT, GL_ZERO_TO_ONE),
a 32-bit float depth buffer (GL_DEPTH_COMPONENT32F), glDepthFunc(GL_GEQUAL) and a depth clear of 0: the
same projection matrix and the same depth numbers as Vulkan. With standard depth it keeps GL's defaults,
as a GL program would: the projection is premultiplied by a matrix that maps z to 2z - w, and moderngl's
24-bit fixed-point depth buffer. The image's rows come out in the same order (row 0 at NDC y = -1 in
both, see docs/porting.md). Front faces: the same triangles are counter-clockwise in Vulkan's framebuffer (y down)
and clockwise in GL's window (y up), hence glFrontFace(GL_CW).
"""

from __future__ import annotations

import ctypes
import ctypes.util
import functools
import time

import numpy as np

from vkd20 import limits
from vkd20.colour import COLOR_VIEWS
from vkd20.errors import RenderError, UserError
from vkd20.frame import uniforms
from vkd20.frame.cache import Cache
from vkd20.frame.description import Frame, FramePlanner, clear_color, joined_draw_lists, part_plans
from vkd20.frame.inflight import one_in_flight
from vkd20.gl.shaders import to_gl
from vkd20.gl.textures import GLTextures, declare
from vkd20.output import tonemap
from vkd20.output.result import RenderResult
from vkd20.output.sidecar import frame_part
from vkd20.scene.schema import Scene, validated

GL_PACKAGES = "libegl1 libgl1 libegl-mesa0 libgl1-mesa-dri"
ATTRIBUTE_NAMES = {0: "Position", 1: "Normal", 2: "TexCoord", 3: "Tangent", 4: "PatchInfo", 5: "JacU", 6: "JacV",
                   7: "Color"}
GL_SRGB8_ALPHA8, GL_RGBA8 = 0x8C43, 0x8058
GL_RGBA32F, GL_FRAMEBUFFER_SRGB, GL_TEXTURE_CUBE_MAP_SEAMLESS = 0x8814, 0x8DB9, 0x884F
GL_CW, GL_TEXTURE_WRAP_S, GL_TEXTURE_WRAP_T, GL_TEXTURE_WRAP_R = 0x0900, 0x2802, 0x2803, 0x8072
GL_TEXTURE_MIN_FILTER, GL_TEXTURE_MAG_FILTER, GL_TEXTURE_MAX_ANISOTROPY = 0x2801, 0x2800, 0x84FE
GL_TEXTURE_MAX_LOD, GL_TEXTURE_BORDER_COLOR = 0x813B, 0x1004
GL_NEAREST, GL_LINEAR = 0x2600, 0x2601
GL_TEXTURE_2D = 0x0DE1
GL_READ_FRAMEBUFFER, GL_DRAW_FRAMEBUFFER, GL_COLOR_BUFFER_BIT = 0x8CA8, 0x8CA9, 0x4000
GL_MAX_TESS_GEN_LEVEL, GL_MAX_COMBINED_TEXTURE_IMAGE_UNITS, GL_MAX_TEXTURE_IMAGE_UNITS = 0x8E7E, 0x8B4D, 0x8872
GL_MAX_TEXTURE_SIZE, GL_MAX_SAMPLES = 0x0D33, 0x8D57
GL_LOWER_LEFT, GL_NEGATIVE_ONE_TO_ONE, GL_ZERO_TO_ONE = 0x8CA1, 0x935E, 0x935F
GL_TEXTURE_2D_MULTISAMPLE, GL_DEPTH_COMPONENT32F, GL_DEPTH_COMPONENT, GL_FLOAT = 0x9100, 0x8CAC, 0x1902, 0x1406
GL_MIN = {("nearest", "none"): 0x2600, ("linear", "none"): 0x2601, ("nearest", "nearest"): 0x2700,
          ("linear", "nearest"): 0x2701, ("nearest", "linear"): 0x2702, ("linear", "linear"): 0x2703}
GL_WRAP = {"repeat": 0x2901, "mirror": 0x8370, "clamp": 0x812F, "border": 0x812D}
# Vulkan clip z in [0, w] -> GL clip z in [-w, w]
Z_TO_GL = np.array([[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 2, -1], [0, 0, 0, 1]], dtype=np.float64)


def _gl_library():
    """libGL through ctypes, for the calls moderngl does not wrap (argument types declared once)."""
    path = ctypes.util.find_library("GL")
    if path is None:
        raise UserError(f"OpenGL (libGL.so.1) is missing: install the Debian packages {GL_PACKAGES}")
    gl = ctypes.CDLL(path)
    gl.glSamplerParameteri.argtypes = [ctypes.c_uint, ctypes.c_uint, ctypes.c_int]
    gl.glSamplerParameterf.argtypes = [ctypes.c_uint, ctypes.c_uint, ctypes.c_float]
    gl.glSamplerParameterfv.argtypes = [ctypes.c_uint, ctypes.c_uint, ctypes.POINTER(ctypes.c_float)]
    gl.glEnable.argtypes = [ctypes.c_uint]
    gl.glDisable.argtypes = [ctypes.c_uint]
    gl.glFrontFace.argtypes = [ctypes.c_uint]
    gl.glPixelStorei.argtypes = [ctypes.c_uint, ctypes.c_int]
    gl.glTexImage2D.argtypes = [ctypes.c_uint, ctypes.c_int, ctypes.c_int, ctypes.c_int, ctypes.c_int,
                                ctypes.c_int, ctypes.c_uint, ctypes.c_uint, ctypes.c_void_p]
    gl.glTexImage2DMultisample.argtypes = [ctypes.c_uint, ctypes.c_int, ctypes.c_uint, ctypes.c_int, ctypes.c_int,
                                           ctypes.c_ubyte]
    gl.glBindTexture.argtypes = [ctypes.c_uint, ctypes.c_uint]
    gl.glClipControl.argtypes = [ctypes.c_uint, ctypes.c_uint]
    gl.glFlush.argtypes = []
    gl.glBindFramebuffer.argtypes = [ctypes.c_uint, ctypes.c_uint]
    gl.glBlitFramebuffer.argtypes = [ctypes.c_int] * 8 + [ctypes.c_uint, ctypes.c_uint]
    declare(gl)
    return gl


class GLRenderer:
    """render(scene, precision="8bit"|"float") -> RenderResult, like vkd20.Renderer, through OpenGL."""

    def __init__(self):
        try:
            import moderngl
        except ImportError:
            raise UserError("--api gl needs moderngl: pip install 'vkd20[gl]'") from None
        self._mgl = moderngl
        try:
            self.ctx = moderngl.create_standalone_context(require=450, backend="egl")
        except Exception as exc:
            raise UserError(f"no OpenGL 4.5 context through EGL ({exc}): install the Debian packages "
                            f"{GL_PACKAGES}") from None
        self._gl = _gl_library()
        # What a long-lived GL program keeps, as the Vulkan renderer does: programs, textures, samplers,
        # vertex buffers, framebuffers (a few each, oldest out), one uniform buffer.
        self._planner = FramePlanner()      # the same frame description as the Vulkan renderer's
        self._ibo = None
        self._programs: dict = {}
        self._samplers: Cache = Cache("gl samplers", max_items=limits.MAX_SAMPLERS, close=lambda v: v.release())
        self._geometries: Cache = Cache("gl meshes", max_cost=limits.MESH_BUDGET, cost=lambda v: v.size,
                                        close=self._release_geometry)
        self._framebuffers: Cache = Cache("gl targets", max_items=limits.MAX_TARGETS,
                                          close=lambda v: [o.release() for o in v[2]])
        self._vaos: Cache = Cache("gl vertex arrays", max_items=8, close=lambda v: v.release())
        # Every GL call runs inside `with self.ctx` (current for this renderer: another may have made its own
        # current); glcontext's EGL exit leaves no context current, so these blocks never nest.
        with self.ctx:
            self._gl.glEnable(GL_TEXTURE_CUBE_MAP_SEAMLESS)     # Vulkan's cube sampling is always seamless
            self._textures = GLTextures(self._gl, limits.TEXTURE_BUDGET)
            self._max_level = self._get_integer(GL_MAX_TESS_GEN_LEVEL)
            self._ubo = self.ctx.buffer(reserve=uniforms.SIZE)
            self._query = self.ctx.query(primitives=True, time=True)    # one, reused (moderngl cannot free it)
            self._names = (self.ctx.info["GL_RENDERER"], self.ctx.info["GL_VERSION"])
        self._closed = False

    def get_integer(self, pname: int) -> int:
        """glGetIntegerv: the limits the lab asks about (texture units, tessellation level)."""
        with self.ctx:
            return self._get_integer(pname)

    def _get_integer(self, pname: int) -> int:
        value = ctypes.c_int(0)
        self._gl.glGetIntegerv(ctypes.c_uint(pname), ctypes.byref(value))
        return value.value

    # ---- the frame --------------------------------------------------------------------------------
    def render(self, scene: Scene, *, precision: str = "float") -> RenderResult:
        self._check_open()
        scene = validated(scene)
        with self.ctx:            # EGL contexts are current per thread: make ours current for the frame
            result = self._collect(self._issue(self._prepare(scene), tonemap.target_precision(scene, precision)))
            return tonemap.finish(result, scene, precision)

    def render_many(self, scenes, *, precision: str = "float"):
        """render() of each scene in turn, as vkd20.Renderer.render_many (vkd20/frame/inflight.py): frame i+1's
        description is made while GL draws frame i (issued and flushed, not waited for); each frame's pixels
        are read before the next one draws into the same framebuffer."""
        self._check_open()
        current = functools.partial(_current, self.ctx)     # each GL step with our context current
        return one_in_flight(scenes, current(lambda scene: self._prepare(validated(scene))),
                             current(lambda ready: self._issue(ready, tonemap.target_precision(ready[0].scene,
                                                                                               precision))),
                             current(lambda issued: tonemap.finish(self._collect(issued), issued["frame"].scene,
                                                                   precision)),
                             current(self._abandon))

    def _check_open(self) -> None:
        if self._closed:
            raise RenderError("the GL renderer is closed")

    def _prepare(self, scene: Scene) -> tuple[Frame, float]:
        for cache in (self._textures.cache, self._samplers, self._geometries, self._framebuffers, self._vaos):
            cache.begin_frame()
        t0 = time.perf_counter()
        # a model's scene (vkd20/scene/framing.py), one per part of a mesh of several materials
        scenes = self._planner.frame_scenes(scene, self._geometries.discard)
        plans = part_plans(scenes)
        return self._planner.prepare(scenes[0], max_level=float(self._max_level), on_stale=self._geometries.discard,
                                     on_plan=self._textures.start, plan=plans[0],
                                     parts=list(zip(scenes, plans, strict=True)) if len(scenes) > 1 else None), t0

    def _issue(self, prepared: tuple[Frame, float], precision: str) -> dict:
        """Upload what the frame needs and issue its draws (flushed: GL runs them while Python goes on)."""
        frame, t0 = prepared
        ctx = self.ctx
        scene = frame.scene          # with the mesh file's own material in the keys the scene left alone
        plan = frame.plan
        reversed_depth = plan.reversed_depth
        new_target = _framebuffer_key(scene, precision, reversed_depth) not in self._framebuffers
        fbo, resolve = self._framebuffer(scene, precision, reversed_depth)
        parts = frame.draw_parts()       # one per material of the mesh, opaque first (vkd20/frame/description.py)
        try:
            # What needs no texture first, while the upload worker writes them (vkd20/gl/textures.py).
            draws = self._part_arrays(parts)
            background = self._background() if plan.background else None
            srgb_target = precision == "8bit" and scene.view in COLOR_VIEWS
            (self._gl.glEnable if srgb_target else self._gl.glDisable)(GL_FRAMEBUFFER_SRGB)
            if new_target and resolve is not None:
                _first_resolve(self._gl, fbo, resolve)
            self._textures.take_all(parts)       # from the upload worker (or uploaded here) into the cache
            self._textures.uploads.discard()     # started for a frame that failed before it bound them
            fbo.use()
            self._gl.glClipControl(GL_LOWER_LEFT, GL_ZERO_TO_ONE if reversed_depth else GL_NEGATIVE_ONE_TO_ONE)
            fbo.clear(*clear_color(scene), depth=0.0 if reversed_depth else 1.0)
            t1 = time.perf_counter()
            if background is not None:
                self._bind(frame)
                ctx.disable(self._mgl.DEPTH_TEST)
                background.render(self._mgl.TRIANGLES, vertices=3)
            ctx.depth_func = ">=" if reversed_depth else "<="
            ctx.cull_face = "back"
            self._gl.glFrontFace(GL_CW)
            with self._query:
                for f, vao, flat, first in draws:
                    # GL's state per draw: its textures on their units, its uniforms rewritten (glBufferSubData
                    # is ordered after the draws before it), culling and blending switched
                    self._bind(f)
                    _part_state(self._mgl, ctx, fbo, f.plan)
                    _draw_part(self._mgl, ctx, vao, flat, f, first)
            if resolve is not None:
                ctx.copy_framebuffer(resolve, fbo)
            self._gl.glFlush()
        finally:
            ctx.disable(self._mgl.CULL_FACE)
            ctx.disable(self._mgl.BLEND)
            fbo.depth_mask = True
        return {"frame": frame, "precision": precision, "read": resolve or fbo, "t0": t0, "t1": t1}

    def _part_arrays(self, parts: list[Frame]) -> list[tuple]:
        """(frame, vertex array, flat-patch vertex array or None, first index) per part, over one index
        buffer of all their draw lists."""
        indices, bases = joined_draw_lists(parts)
        ibo = self._indices(indices) if indices is not None else None
        draws = []
        for f, base in zip(parts, bases, strict=True):
            vbo = self._geometry(f)
            vao = self._vertex_array(self._program(f.plan.shaders, f.plan), f, vbo, ibo)
            flat = (self._vertex_array(self._program(f.plan.flat_shaders, f.plan), f, vbo, ibo)
                    if f.plan.flat_shaders else None)
            draws.append((f, vao, flat, base))
        return draws

    def _bind(self, frame: Frame) -> None:
        """A part's uniform block and textures (Vulkan: its descriptor set, bound before its draws)."""
        self._ubo.write(_gl_uniforms(frame, float(self._max_level)))
        self._bind_textures(frame)

    def _collect(self, issued: dict) -> RenderResult:
        """Read an issued frame's pixels (this waits for GL) and its queries."""
        frame, precision, (width, height) = issued["frame"], issued["precision"], issued["frame"].scene.size
        pixels = _read(issued["read"], precision, width, height)
        wall_ms = (time.perf_counter() - issued["t1"]) * 1e3
        return _result(frame, precision, pixels, self._names, self._query.primitives, {
            "wall_ms": wall_ms, "setup_ms": (issued["t1"] - issued["t0"]) * 1e3,
            "gl_time_elapsed_ms": self._query.elapsed / 1e6})

    def _abandon(self, issued: dict) -> None:
        """A frame abandoned in flight: GL finishes it before anything is released."""
        self.ctx.finish()

    def _bind_textures(self, frame: Frame) -> None:
        """Texture unit and sampler N per binding N (Vulkan's descriptor set)."""
        for e in frame.plan.active:
            tex = self._textures.get(e, frame)
            settings, cube = e.sampler_settings(frame.scene)
            tex.use(self._gl, e.binding.binding)
            self._sampler(settings, cube, tex.mipmapped).use(location=e.binding.binding)
        self._ubo.bind_to_uniform_block(0)

    # ---- pieces -------------------------------------------------------------------------------------
    def _framebuffer(self, scene: Scene, precision: str, float_depth: bool):
        """(framebuffer drawn into, single-sample framebuffer resolved into or None), cached by format."""
        key = _framebuffer_key(scene, precision, float_depth)
        fbo, resolve, _ = self._framebuffers.get(key, lambda: _new_framebuffer(self.ctx, self._gl, scene, precision,
                                                                                float_depth))
        return fbo, resolve

    def _geometry(self, frame: Frame):
        """The frame's vertex stream in a buffer, cached by the same key as the Vulkan renderer's."""
        return self._geometries.get(frame.vertex_key, lambda: self.ctx.buffer(frame.vertex_data().tobytes()))

    def _indices(self, indices: np.ndarray):
        """The frame's index buffer, rewritten every frame and grown by doubling (glBufferData)."""
        if self._ibo is None or self._ibo.size < indices.nbytes:
            if self._ibo is not None:
                self._vaos.discard(lambda k: k[2] is self._ibo)
                self._ibo.release()
            self._ibo = None
            self._ibo = self.ctx.buffer(reserve=max(4096, 1 << (indices.nbytes - 1).bit_length()))
        self._ibo.write(indices)
        return self._ibo

    def _release_geometry(self, vbo) -> None:
        self._vaos.discard(lambda k: k[1] is vbo)
        vbo.release()

    def _vertex_array(self, prog, frame: Frame, vbo, ibo):
        layout = frame.plan.vertex_layout
        fmt = " ".join(f"{_components(f)}f" for _, f, _ in layout.attributes)
        names = [ATTRIBUTE_NAMES[loc] for loc, _, _ in layout.attributes]
        key = (id(prog), vbo, ibo, fmt)      # programs live as long as the renderer
        return self._vaos.get(key, lambda: self.ctx.vertex_array(prog, [(vbo, fmt, *names)], index_buffer=ibo,
                                                                 index_element_size=4, skip_errors=True))

    def _sampler(self, s, cube: bool, mipmapped: bool):
        """A GL sampler object with the Vulkan sampler's settings (vkd20.gpu.memory.Sampler), cached."""
        return self._samplers.get((s, cube, mipmapped), lambda: _new_sampler(self.ctx, self._gl, s, cube, mipmapped))

    def _program(self, shaders, plan):
        """The program of these (stage, source, defines), with the plan's specialization constants."""
        key = (shaders, plan.specialization)
        if key not in self._programs:
            self._programs[key] = _new_program(self.ctx, shaders, plan)
        return self._programs[key]

    def _background(self):
        """The full-screen triangle's vertex array (no vertex buffer: gl_VertexID)."""
        key = ("background",)
        if key not in self._programs:
            prog = self.ctx.program(vertex_shader=to_gl("background.vert", {}, {}),
                                    fragment_shader=to_gl("background.frag", {}, {}))
            self._programs[key] = prog
            self._background_vao = self.ctx.vertex_array(prog, [])
        return self._background_vao

    def close(self) -> None:
        if self._closed:
            return
        self._closed = True
        with self.ctx:
            self._textures.close()
            self._release_all()
        self.ctx.release()

    def _release_all(self) -> None:
        for cache in (self._vaos, self._framebuffers, self._geometries, self._samplers):
            cache.close()
        bg = [self._background_vao] if getattr(self, "_background_vao", None) is not None else []
        ibo = [self._ibo] if self._ibo is not None else []
        for obj in [*bg, *ibo, *self._programs.values(), self._ubo]:
            obj.release()
        self._programs.clear()

    def __enter__(self) -> GLRenderer:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def _current(ctx, step):
    def run(arg):
        with ctx:
            return step(arg)
    return run


def _new_program(ctx, shaders, plan):
    consts = {stage: {cid: v for cid, _, v in items} for stage, items in plan.specialization}
    src = {stage: to_gl(name, dict(defs), consts.get(stage, {})) for stage, name, defs in shaders}
    try:
        return ctx.program(vertex_shader=src["vertex"], fragment_shader=src["fragment"],
                           tess_control_shader=src.get("tessellation_control"),
                           tess_evaluation_shader=src.get("tessellation_evaluation"))
    except Exception as exc:
        raise RenderError(f"the GL program did not build: {str(exc).splitlines()[0]}") from exc


def _gl_uniforms(frame: Frame, max_level: float) -> bytes:
    """The part's std140 block; with standard depth its projection maps z to GL's -1..1 (see the top)."""
    mats, reversed_depth = frame.gpu.matrices, frame.plan.reversed_depth
    gl_mats = mats if reversed_depth else {**mats, "projection": Z_TO_GL @ mats["projection"]}
    return uniforms.pack(frame.gpu.scene, gl_mats, frame.levels, max_level, clip_z_signed=not reversed_depth,
                         lights=frame.gpu.lights, files=frame.files)


def _part_state(mgl, ctx, fbo, plan) -> None:
    """A part's rasterisation state (Vulkan: its pipeline's): culling unless double-sided; BLEND's "over"
    with no depth written."""
    ctx.enable(mgl.DEPTH_TEST)
    (ctx.disable if plan.double_sided else ctx.enable)(mgl.CULL_FACE)
    if plan.blend:
        ctx.enable(mgl.BLEND)
        ctx.blend_func = (mgl.SRC_ALPHA, mgl.ONE_MINUS_SRC_ALPHA, mgl.ONE, mgl.ONE_MINUS_SRC_ALPHA)
    else:
        ctx.disable(mgl.BLEND)
    fbo.depth_mask = not plan.blend


def _draw_part(mgl, ctx, vao, flat, frame: Frame, base: int = 0) -> None:
    """The die's (or a part's) draws: the whole stream, or the frame's draw lists (vkd20/relief/drawlists.py)
    from index `base` on -- relief patches through the tessellating program (GL_PATCHES), flat ones
    through the plain one."""
    if frame.draws is None:
        vao.render(mgl.TRIANGLES)
        return
    ctx.patch_vertices = 3
    for first, count in frame.draws.relief:          # glDrawElements(GL_PATCHES, count, ..., first)
        vao.render(mgl.PATCHES, vertices=count, first=base + first)
    if frame.draws.flat is not None:
        first, count = frame.draws.flat        # (a plan without tessellation: its one program)
        (flat or vao).render(mgl.TRIANGLES, vertices=count, first=base + first)


def _read(fbo, precision: str, width: int, height: int) -> np.ndarray:
    raw = fbo.read(components=4, dtype="f4" if precision == "float" else "f1")
    dtype = np.float32 if precision == "float" else np.uint8
    return np.frombuffer(raw, dtype).reshape(height, width, 4).copy()


def _result(frame: Frame, precision: str, pixels: np.ndarray, names: tuple[str, str], primitives: int,
            timings: dict) -> RenderResult:
    scene, plan = frame.scene, frame.plan
    if precision == "float" and not np.isfinite(pixels).all():
        raise RenderError("the render produced non-finite values (NaN or Inf)")
    sidecar = {
        **frame_part(scene, plan, frame.matrices, frame.warnings, frame.tessellation(), frame.gpu.describe(),
                     frame.parts),
        "api": "gl", "renderer": names[0], "version": names[1],
        "draws": sum(f.draws.draw_count if f.draws is not None else 1 for f in frame.draw_parts()),
        "pipeline_statistics": {"primitives_generated": int(primitives)},
        # llvmpipe's GL_TIME_ELAPSED leaves out vertex and tessellation work: compare the APIs by wall time
        "timings": {**timings, "note": "gl_time_elapsed_ms leaves out llvmpipe's vertex and tessellation work: "
                                       "compare the APIs by wall_ms"},
    }
    srgb = scene.view in COLOR_VIEWS
    if precision == "float":
        return RenderResult(image=pixels, sidecar=sidecar, srgb=srgb)
    return RenderResult(pixels=pixels, sidecar=sidecar, srgb=srgb)


def _new_framebuffer(ctx, gl, scene: Scene, precision: str, float_depth: bool):
    """The multisampled framebuffer drawn into and, with MSAA, the single-sample one resolved into.
    float_depth: a GL_DEPTH_COMPONENT32F depth buffer (moderngl makes 24-bit fixed point ones)."""
    size = tuple(scene.size)
    if precision == "float":
        internal, dtype = GL_RGBA32F, "f4"
    else:
        internal, dtype = (GL_SRGB8_ALPHA8 if scene.view in COLOR_VIEWS else GL_RGBA8), "f1"
    samples = scene.samples if scene.samples > 1 else 0
    color = ctx.texture(size, 4, samples=samples, dtype=dtype, internal_format=internal)
    depth = ctx.depth_texture(size, samples=samples)
    if float_depth:        # respecify the texture's storage before it is attached (moderngl has no dtype here)
        if samples:
            gl.glBindTexture(GL_TEXTURE_2D_MULTISAMPLE, depth.glo)
            gl.glTexImage2DMultisample(GL_TEXTURE_2D_MULTISAMPLE, samples, GL_DEPTH_COMPONENT32F, *size, 1)
            gl.glBindTexture(GL_TEXTURE_2D_MULTISAMPLE, 0)
        else:
            gl.glBindTexture(GL_TEXTURE_2D, depth.glo)
            gl.glTexImage2D(GL_TEXTURE_2D, 0, GL_DEPTH_COMPONENT32F, *size, 0, GL_DEPTH_COMPONENT, GL_FLOAT, None)
            gl.glBindTexture(GL_TEXTURE_2D, 0)
    fbo = ctx.framebuffer(color_attachments=[color], depth_attachment=depth)
    if not samples:
        return fbo, None, [fbo, color, depth]
    rcolor = ctx.texture(size, 4, dtype=dtype, internal_format=internal)
    resolve = ctx.framebuffer(color_attachments=[rcolor])
    return fbo, resolve, [fbo, resolve, color, depth, rcolor]


def _framebuffer_key(scene: Scene, precision: str, float_depth: bool) -> tuple:
    return (tuple(scene.size), scene.samples, precision, scene.view in COLOR_VIEWS, float_depth)


def _first_resolve(gl, fbo, resolve) -> None:
    """One pixel resolved: a process's first resolve costs tens of milliseconds on llvmpipe whatever its
    size (LLVM's first use, the blit's shader), paid here while the upload worker writes the textures
    instead of after the frame's draws."""
    gl.glBindFramebuffer(GL_READ_FRAMEBUFFER, fbo.glo)
    gl.glBindFramebuffer(GL_DRAW_FRAMEBUFFER, resolve.glo)
    gl.glBlitFramebuffer(0, 0, 1, 1, 0, 0, 1, 1, GL_COLOR_BUFFER_BIT, GL_NEAREST)


def _new_sampler(ctx, gl, s, cube: bool, mipmapped: bool):
    """A GL sampler object with the Vulkan sampler's settings (vkd20.gpu.memory.Sampler)."""
    smp = ctx.sampler()
    glo = smp._glo        # moderngl exposes no mirror wrap: set the GL object directly
    mip = s.mipmap if mipmapped else "none"
    gl.glSamplerParameteri(glo, GL_TEXTURE_MIN_FILTER, GL_MIN[(s.minification, mip)])
    gl.glSamplerParameteri(glo, GL_TEXTURE_MAG_FILTER, GL_LINEAR if s.filter == "linear" else GL_NEAREST)
    wraps = ("clamp",) * 3 if cube else (s.wrap, s.wrap_v, s.wrap)
    for axis, wrap in zip((GL_TEXTURE_WRAP_S, GL_TEXTURE_WRAP_T, GL_TEXTURE_WRAP_R), wraps, strict=True):
        gl.glSamplerParameteri(glo, axis, GL_WRAP[wrap])
    black = (ctypes.c_float * 4)(0.0, 0.0, 0.0, 1.0)          # VK_BORDER_COLOR_FLOAT_OPAQUE_BLACK
    gl.glSamplerParameterfv(glo, GL_TEXTURE_BORDER_COLOR, black)
    gl.glSamplerParameterf(glo, GL_TEXTURE_MAX_ANISOTROPY, float(s.anisotropy))
    if mip == "none":
        gl.glSamplerParameterf(glo, GL_TEXTURE_MAX_LOD, 0.0)
    return smp


def _components(vk_format: int) -> int:
    from vkd20.gpu.vk import vk

    return {vk.VK_FORMAT_R32G32_SFLOAT: 2, vk.VK_FORMAT_R32G32B32_SFLOAT: 3,
            vk.VK_FORMAT_R32G32B32A32_SFLOAT: 4}[vk_format]

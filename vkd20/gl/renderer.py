"""GLRenderer: the Vulkan renderer's frame, drawn through OpenGL 4.5 (moderngl on llvmpipe, headless EGL).

Everything the frame is made of comes from the same code as the Vulkan path: the plan (stages, defines,
bindings, vertex layout, specialization), the effects' texels and samplers, the mesh and its patches,
the tessellation levels and patches per draw, the std140 uniform block. (Draws are not split further at
2^16 evaluated vertices, lavapipe's limit: primitive counts do not depend on the split.) What differs is
only the API, side by side with vkd20/renderer.py (the names of the Vulkan calls in the comments):

- VkInstance + VkDevice + validation  ->  one EGL context (moderngl.create_standalone_context)
- VkImage + staging copy of levels   ->  glTexImage2D per level (the same CPU mip chain)
- VkSampler                            ->  a sampler object (glSamplerParameteri: moderngl has no mirror)
- descriptor set (set 0, binding N)    ->  texture unit N and uniform-block binding point 0
- VkPipeline (stages, vertex input,    ->  a program (glCreateShader/glAttachShader/glLinkProgram), a VAO,
  rasterisation, depth, blend state)       glEnable/glDepthFunc/glFrontFace set before the draw
- render pass + command buffer +       ->  a framebuffer, draws issued directly, glFinish; readback by
  fence + copy to a buffer                 glReadPixels (multisampling resolved by glBlitFramebuffer)
- pipeline statistics query            ->  GL_PRIMITIVES_GENERATED (the primitives the last geometry stage
                                           emits: Vulkan's clipping invocations)

Clip space: Vulkan's depth is [0, 1] and GL's [-1, 1], so the projection is premultiplied by a matrix
that maps z to 2z - w; the image's rows come out in the same order (row 0 at NDC y = -1 in both, see
docs/porting.md). Front faces: the same triangles are counter-clockwise in Vulkan's framebuffer (y down)
and clockwise in GL's window (y up), hence glFrontFace(GL_CW).
"""

from __future__ import annotations

import ctypes
import ctypes.util
import time

import numpy as np

from vkd20 import derived, frame_uniforms
from vkd20.camera import matrices
from vkd20.errors import RenderError, UserError
from vkd20.gl.shaders import to_gl
from vkd20.mesh import d20, read_obj, refine
from vkd20.plan import make_plan
from vkd20.result import RenderResult
from vkd20.scene import Scene, validated

GL_PACKAGES = "libegl1 libgl1 libegl-mesa0 libgl1-mesa-dri"
COLOR_VIEWS = ("shaded", "albedo")
ATTRIBUTE_NAMES = {0: "Position", 1: "Normal", 2: "TexCoord", 3: "Tangent", 4: "PatchInfo"}
# VkFormat of a TextureSource -> (GL internal format, moderngl dtype)
GL_SRGB8_ALPHA8, GL_RGBA8, GL_R16, GL_RGBA16 = 0x8C43, 0x8058, 0x822A, 0x805B
GL_RGBA32F, GL_FRAMEBUFFER_SRGB, GL_TEXTURE_CUBE_MAP_SEAMLESS = 0x8814, 0x8DB9, 0x884F
GL_CW, GL_TEXTURE_WRAP_S, GL_TEXTURE_WRAP_T, GL_TEXTURE_WRAP_R = 0x0900, 0x2802, 0x2803, 0x8072
GL_TEXTURE_MIN_FILTER, GL_TEXTURE_MAG_FILTER, GL_TEXTURE_MAX_ANISOTROPY = 0x2801, 0x2800, 0x84FE
GL_TEXTURE_MAX_LOD, GL_TEXTURE_BORDER_COLOR = 0x813B, 0x1004
GL_NEAREST, GL_LINEAR = 0x2600, 0x2601
GL_TEXTURE_2D, GL_TEXTURE_CUBE_MAP_POSITIVE_X, GL_UNPACK_ALIGNMENT = 0x0DE1, 0x8515, 0x0CF5
GL_RED, GL_RGBA, GL_UNSIGNED_BYTE, GL_UNSIGNED_SHORT = 0x1903, 0x1908, 0x1401, 0x1403
GL_MAX_TESS_GEN_LEVEL, GL_MAX_COMBINED_TEXTURE_IMAGE_UNITS, GL_MAX_TEXTURE_IMAGE_UNITS = 0x8E7E, 0x8B4D, 0x8872
GL_MAX_TEXTURE_SIZE, GL_MAX_SAMPLES = 0x0D33, 0x8D57
GL_MIN = {("nearest", "none"): 0x2600, ("linear", "none"): 0x2601, ("nearest", "nearest"): 0x2700,
          ("linear", "nearest"): 0x2701, ("nearest", "linear"): 0x2702, ("linear", "linear"): 0x2703}
GL_WRAP = {"repeat": 0x2901, "mirror": 0x8370, "clamp": 0x812F, "border": 0x812D}
# Vulkan clip z in [0, w] -> GL clip z in [-w, w]
Z_TO_GL = np.array([[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 2, -1], [0, 0, 0, 1]], dtype=np.float64)


def _gl_library():
    path = ctypes.util.find_library("GL")
    if path is None:
        raise UserError(f"OpenGL (libGL.so.1) is missing: install the Debian packages {GL_PACKAGES}")
    return ctypes.CDLL(path)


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
        self._gl.glSamplerParameteri.argtypes = [ctypes.c_uint, ctypes.c_uint, ctypes.c_int]
        self._gl.glSamplerParameterf.argtypes = [ctypes.c_uint, ctypes.c_uint, ctypes.c_float]
        self._gl.glSamplerParameterfv.argtypes = [ctypes.c_uint, ctypes.c_uint, ctypes.POINTER(ctypes.c_float)]
        self._gl.glEnable.argtypes = [ctypes.c_uint]
        self._gl.glDisable.argtypes = [ctypes.c_uint]
        self._gl.glFrontFace.argtypes = [ctypes.c_uint]
        self._gl.glPixelStorei.argtypes = [ctypes.c_uint, ctypes.c_int]
        self._gl.glTexImage2D.argtypes = [ctypes.c_uint, ctypes.c_int, ctypes.c_int, ctypes.c_int, ctypes.c_int,
                                          ctypes.c_int, ctypes.c_uint, ctypes.c_uint, ctypes.c_void_p]
        # What a long-lived GL program keeps, as the Vulkan renderer does: programs, textures, samplers,
        # vertex buffers, framebuffers (a few each, oldest out), one uniform buffer.
        from vkd20.cache import Cache
        from vkd20.renderer import MAX_SAMPLERS, MAX_TARGETS, MESH_BUDGET, TEXTURE_BUDGET

        self._programs: dict = {}
        self._textures: Cache = Cache("gl textures", max_cost=TEXTURE_BUDGET, cost=lambda v: v[2],
                                      close=lambda v: v[0].release())
        self._samplers: Cache = Cache("gl samplers", max_items=MAX_SAMPLERS, close=lambda v: v.release())
        self._geometries: Cache = Cache("gl meshes", max_cost=MESH_BUDGET, cost=lambda v: v[2].size,
                                        close=self._release_geometry)
        self._framebuffers: Cache = Cache("gl targets", max_items=MAX_TARGETS,
                                          close=lambda v: [o.release() for o in v[2]])
        self._vaos: Cache = Cache("gl vertex arrays", max_items=8, close=lambda v: v.release())
        # Every GL call runs inside `with self.ctx` (current for this renderer: another may have made its own
        # current); glcontext's EGL exit leaves no context current, so these blocks never nest.
        with self.ctx:
            self._gl.glEnable(GL_TEXTURE_CUBE_MAP_SEAMLESS)     # Vulkan's cube sampling is always seamless
            self._max_level = self._get_integer(GL_MAX_TESS_GEN_LEVEL)
            self._ubo = self.ctx.buffer(reserve=frame_uniforms.SIZE)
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
        if self._closed:
            raise RenderError("the GL renderer is closed")
        scene = validated(scene)
        with self.ctx:            # EGL contexts are current per thread: make ours current for the frame
            return self._render(scene, precision)

    def _render(self, scene: Scene, precision: str) -> RenderResult:
        for cache in (self._textures, self._samplers, self._geometries, self._framebuffers, self._vaos):
            cache.begin_frame()
        t0 = time.perf_counter()
        ctx = self.ctx
        plan = make_plan(scene)
        warnings: list[str] = []
        owner = next((e for e in plan.active if e.tessellation), None) if plan.tessellated else None
        tess = owner.tessellation if owner else None
        top = float(self._max_level)
        levels = tess.levels(scene, top, warnings) if tess else (1.0, 1.0)
        width, height = scene.size
        mats = matrices(scene.camera, width, height)
        gkey, (mesh, pinfo, vbo, count) = self._geometry(scene, plan, tess)
        from vkd20.renderer import MAX_TESS_TRIANGLES

        if tess:                                  # the same budget as Vulkan, refused before any draw
            tess.work(scene, mesh, levels, pinfo, mats, top, MAX_TESS_TRIANGLES)
        per_draw = min(tess.patches_per_draw(scene), count // 3) if tess else 0
        draws = ([(3 * f, 3 * min(per_draw, count // 3 - f)) for f in range(0, count // 3, per_draw)]
                 if tess else [(0, count)])
        gl_mats = {**mats, "projection": Z_TO_GL @ mats["projection"]}
        self._ubo.write(frame_uniforms.pack(scene, gl_mats, levels, top))
        fbo, resolve = self._framebuffer(scene, precision)
        try:
            for e in plan.active:
                tex, mipmapped = self._texture(e, scene)
                settings, cube = e.sampler_settings(scene)
                tex.use(location=e.binding.binding)
                self._sampler(settings, cube, mipmapped).use(location=e.binding.binding)
            self._ubo.bind_to_uniform_block(0)
            prog = self._program(plan)
            fmt = " ".join(f"{_components(f)}f" for _, f, _ in plan.vertex_layout.attributes)
            names = [ATTRIBUTE_NAMES[loc] for loc, _, _ in plan.vertex_layout.attributes]
            vao = self._vertex_array(prog, gkey, vbo, fmt, names)
            fbo.use()
            srgb_target = precision == "8bit" and scene.view in COLOR_VIEWS
            (self._gl.glEnable if srgb_target else self._gl.glDisable)(GL_FRAMEBUFFER_SRGB)
            fbo.clear(*self._clear(scene), depth=1.0)
            t1 = time.perf_counter()
            if plan.background:
                ctx.disable(self._mgl.DEPTH_TEST)
                self._background().render(self._mgl.TRIANGLES, vertices=3)
            ctx.enable(self._mgl.DEPTH_TEST | self._mgl.CULL_FACE)
            ctx.depth_func = "<="
            ctx.cull_face = "back"
            self._gl.glFrontFace(GL_CW)
            query = self._query
            with query:
                if plan.tessellated:
                    ctx.patch_vertices = 3
                    for first, count in draws:
                        vao.render(self._mgl.PATCHES, vertices=count, first=first)
                else:
                    vao.render(self._mgl.TRIANGLES)
            if resolve is not None:
                ctx.copy_framebuffer(resolve, fbo)
            out = resolve or fbo
            dtype = "f4" if precision == "float" else "f1"
            raw = out.read(components=4, dtype=dtype)
            pixels = np.frombuffer(raw, np.float32 if precision == "float" else np.uint8).reshape(height, width, 4)
            pixels = pixels.copy()
            wall_ms = (time.perf_counter() - t1) * 1e3
            primitives, elapsed = query.primitives, query.elapsed
        finally:
            ctx.disable(self._mgl.CULL_FACE)
        if precision == "float" and not np.isfinite(pixels).all():
            raise RenderError("the render produced non-finite values (NaN or Inf)")
        sidecar = {
            "api": "gl", "renderer": self._names[0], "version": self._names[1],
            "size": [width, height], "samples": scene.samples, "view": scene.view, "effects": list(scene.effects),
            "stages": plan.stages, "draws": len(draws), "warnings": warnings,
            "pipeline_statistics": {"primitives_generated": int(primitives)},
            # llvmpipe's GL_TIME_ELAPSED leaves out vertex and tessellation work: compare the APIs by wall time
            "timings": {"wall_ms": wall_ms, "setup_ms": (t1 - t0) * 1e3, "gl_time_elapsed_ms": elapsed / 1e6},
        }
        srgb = scene.view in COLOR_VIEWS
        if precision == "float":
            return RenderResult(image=pixels, sidecar=sidecar, srgb=srgb)
        return RenderResult(pixels=pixels, sidecar=sidecar, srgb=srgb)

    # ---- pieces -------------------------------------------------------------------------------------
    @staticmethod
    def _clear(scene: Scene) -> tuple[float, float, float, float]:
        from vkd20.colour import srgb_decode

        if isinstance(scene.background, str):
            return (0.0, 0.0, 0.0, 0.0)
        lin = srgb_decode(np.asarray(scene.background))
        return (float(lin[0]), float(lin[1]), float(lin[2]), 0.0)

    def _framebuffer(self, scene: Scene, precision: str):
        """(framebuffer drawn into, single-sample framebuffer resolved into or None), cached by format."""
        key = (tuple(scene.size), scene.samples, precision, scene.view in COLOR_VIEWS)
        fbo, resolve, _ = self._framebuffers.get(key, lambda: self._new_framebuffer(scene, precision))
        return fbo, resolve

    def _new_framebuffer(self, scene: Scene, precision: str):
        ctx, size = self.ctx, tuple(scene.size)
        if precision == "float":
            internal, dtype = GL_RGBA32F, "f4"
        else:
            internal, dtype = (GL_SRGB8_ALPHA8 if scene.view in COLOR_VIEWS else GL_RGBA8), "f1"
        samples = scene.samples if scene.samples > 1 else 0
        color = ctx.texture(size, 4, samples=samples, dtype=dtype, internal_format=internal)
        depth = ctx.depth_texture(size, samples=samples)
        fbo = ctx.framebuffer(color_attachments=[color], depth_attachment=depth)
        if not samples:
            return fbo, None, [fbo, color, depth]
        rcolor = ctx.texture(size, 4, dtype=dtype, internal_format=internal)
        resolve = ctx.framebuffer(color_attachments=[rcolor])
        return fbo, resolve, [fbo, resolve, color, depth, rcolor]

    def _geometry(self, scene: Scene, plan, tess):
        """(mesh, patch info, vertex buffer, vertex count), cached like the Vulkan renderer's meshes."""
        from vkd20.renderer import _file_key

        src = next((e for e in plan.active if "patch_info" in e.mode(scene).needs), None)
        k = tess.subdivide(scene) if tess else 1
        key = (scene.mesh, _file_key([scene.resolve(scene.mesh)]) if scene.mesh != "d20" else (), k,
               plan.needs_tangents,
               (src.name, _file_key(src.source_paths(scene)), src.texture_variant(scene)) if src else None)
        def create():
            mesh = d20() if scene.mesh == "d20" else read_obj(scene.resolve(scene.mesh))
            if k > 1:
                mesh = refine(mesh, k)
            pinfo = derived.patch_info(src, scene, mesh) if src else None
            data = mesh.vertex_data(plan.needs_tangents, pinfo)
            return mesh, pinfo, self.ctx.buffer(data.tobytes()), len(data)

        return key, self._geometries.get(key, create)

    def _release_geometry(self, geometry) -> None:
        vbo = geometry[2]
        self._vaos.discard(lambda k: k[1] is vbo)
        vbo.release()

    def _vertex_array(self, prog, gkey, vbo, fmt: str, names: list[str]):
        key = (id(prog), vbo, gkey, fmt)      # programs live as long as the renderer
        return self._vaos.get(key, lambda: self.ctx.vertex_array(prog, [(vbo, fmt, *names)], skip_errors=True))

    def _texture(self, effect, scene: Scene):
        """The effect's texels uploaded once per (effect, files, variant), every level from the CPU."""
        from vkd20.renderer import _file_key, _names_other_version

        files = _file_key(effect.source_paths(scene))
        key = (effect.name, files, scene.sampler.mipmap != "none", effect.texture_variant(scene))
        # a file changed on disk: what was made from its old version can never be asked for again
        for stamp in files:
            self._textures.discard(lambda k, stamp=stamp: _names_other_version(k, stamp))
        tex, mipmapped, _ = self._textures.get(key, lambda: self._upload(effect, scene))
        return tex, mipmapped

    def _upload(self, effect, scene: Scene):
        """Every level from the CPU (vkd20/derived.py): glTexImage2D per level instead of glGenerateMipmap,
        as the Vulkan renderer copies every level instead of blitting."""
        src = derived.texels(effect, scene)
        internal, dtype = _gl_format(src.format)
        layers = src.layers
        h, w = layers[0].shape[:2]
        comps = 1 if internal == GL_R16 else 4
        if src.cube:
            tex = self.ctx.texture_cube((w, h), comps, b"".join(layer.tobytes() for layer in layers), dtype=dtype,
                                        internal_format=internal)
        else:
            tex = self.ctx.texture((w, h), comps, layers[0], dtype=dtype, internal_format=internal)
        if src.mipmaps:
            tex.use(location=0)
            for level in range(len(src.chain[0])):
                for face, chain in enumerate(src.chain):
                    target = GL_TEXTURE_CUBE_MAP_POSITIVE_X + face if src.cube else GL_TEXTURE_2D
                    self._tex_image(target, level + 1, internal, chain[level])
        return tex, src.mipmaps, derived.nbytes(src)

    def _tex_image(self, target: int, level: int, internal: int, texels: np.ndarray) -> None:
        fmt = GL_RED if texels.ndim == 2 else GL_RGBA
        kind = GL_UNSIGNED_BYTE if texels.dtype == np.uint8 else GL_UNSIGNED_SHORT
        h, w = texels.shape[:2]
        data = np.ascontiguousarray(texels)
        self._gl.glPixelStorei(GL_UNPACK_ALIGNMENT, 1)
        self._gl.glTexImage2D(target, level, internal, w, h, 0, fmt, kind, data.ctypes.data_as(ctypes.c_void_p))

    def _sampler(self, s, cube: bool, mipmapped: bool):
        """A GL sampler object with the Vulkan sampler's settings (vkd20.gpu.memory.Sampler), cached."""
        return self._samplers.get((s, cube, mipmapped), lambda: self._new_sampler(s, cube, mipmapped))

    def _new_sampler(self, s, cube: bool, mipmapped: bool):
        smp = self.ctx.sampler()
        gl, glo = self._gl, smp._glo        # moderngl exposes no mirror wrap: set the GL object directly
        mip = s.mipmap if mipmapped else "none"
        gl.glSamplerParameteri(glo, GL_TEXTURE_MIN_FILTER, GL_MIN[(s.filter, mip)])
        gl.glSamplerParameteri(glo, GL_TEXTURE_MAG_FILTER, GL_LINEAR if s.filter == "linear" else GL_NEAREST)
        wrap = GL_WRAP["clamp"] if cube else GL_WRAP[s.wrap]
        for axis in (GL_TEXTURE_WRAP_S, GL_TEXTURE_WRAP_T, GL_TEXTURE_WRAP_R):
            gl.glSamplerParameteri(glo, axis, wrap)
        black = (ctypes.c_float * 4)(0.0, 0.0, 0.0, 1.0)          # VK_BORDER_COLOR_FLOAT_OPAQUE_BLACK
        gl.glSamplerParameterfv(glo, GL_TEXTURE_BORDER_COLOR, black)
        gl.glSamplerParameterf(glo, GL_TEXTURE_MAX_ANISOTROPY, float(s.anisotropy))
        if mip == "none":
            gl.glSamplerParameterf(glo, GL_TEXTURE_MAX_LOD, 0.0)
        return smp

    def _program(self, plan):
        key = (plan.shaders, plan.specialization)
        if key not in self._programs:
            consts = {stage: {cid: v for cid, _, v in items} for stage, items in plan.specialization}
            src = {stage: to_gl(name, dict(defs), consts.get(stage, {})) for stage, name, defs in plan.shaders}
            try:
                self._programs[key] = self.ctx.program(
                    vertex_shader=src["vertex"], fragment_shader=src["fragment"],
                    tess_control_shader=src.get("tessellation_control"),
                    tess_evaluation_shader=src.get("tessellation_evaluation"))
            except Exception as exc:
                raise RenderError(f"the GL program did not build: {str(exc).splitlines()[0]}") from exc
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
            self._release_all()
        self.ctx.release()

    def _release_all(self) -> None:
        for cache in (self._vaos, self._framebuffers, self._geometries, self._samplers, self._textures):
            cache.close()
        bg = [self._background_vao] if getattr(self, "_background_vao", None) is not None else []
        for obj in [*bg, *self._programs.values(), self._ubo]:
            obj.release()
        self._programs.clear()

    def __enter__(self) -> GLRenderer:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def _components(vk_format: int) -> int:
    from vkd20.gpu.vk import vk

    return {vk.VK_FORMAT_R32G32_SFLOAT: 2, vk.VK_FORMAT_R32G32B32_SFLOAT: 3,
            vk.VK_FORMAT_R32G32B32A32_SFLOAT: 4}[vk_format]


def _gl_format(vk_format: int) -> tuple[int, str]:
    from vkd20.gpu.vk import vk

    return {vk.VK_FORMAT_R8G8B8A8_SRGB: (GL_SRGB8_ALPHA8, "f1"), vk.VK_FORMAT_R8G8B8A8_UNORM: (GL_RGBA8, "f1"),
            vk.VK_FORMAT_R16_UNORM: (GL_R16, "nu2"), vk.VK_FORMAT_R16G16B16A16_UNORM: (GL_RGBA16, "nu2")}[vk_format]



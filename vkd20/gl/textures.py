"""The GL twin's textures: every level from the CPU (vkd20/textures/derived.py), glTexImage2D per level and face,
uploaded on a second GL context that shares objects with the renderer's and is current on a worker thread.

Why a second context: in GL a call runs on the thread whose context is current, so a frame's uploads
(70 MB of texels for the default scene, about 60 ms on llvmpipe) would hold up everything after them.
With a shared context (EGL 1.5 / EGL_KHR_create_context, the renderer's context as `share_context`, no
surface: EGL_KHR_surfaceless_context) the uploads start as soon as the frame's plan is final and run
while the main thread predicts the frame and makes its framebuffer and programs; the Vulkan renderer
overlaps the same work with lavapipe's queue thread instead (vkd20/gpu/warmup.py). The worker ends each
upload with glFinish, and the main thread binds the texture only after that: GL's rule for an object
changed in another context of the share group. Without EGL's extensions the uploads run on the main
thread, as before.
"""

from __future__ import annotations

import concurrent.futures
import ctypes
import ctypes.util
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from vkd20.effects import TextureSource
from vkd20.frame.cache import Cache
from vkd20.frame.description import names_other_version, texture_key
from vkd20.textures import derived

GL_TEXTURE_2D, GL_TEXTURE_CUBE_MAP, GL_TEXTURE_CUBE_MAP_POSITIVE_X = 0x0DE1, 0x8513, 0x8515
GL_TEXTURE0, GL_UNPACK_ALIGNMENT, GL_RED, GL_RGBA = 0x84C0, 0x0CF5, 0x1903, 0x1908
GL_UNSIGNED_BYTE, GL_UNSIGNED_SHORT = 0x1401, 0x1403
GL_TEXTURE_BASE_LEVEL, GL_TEXTURE_MAX_LEVEL = 0x813C, 0x813D
GL_TEXTURE_MIN_FILTER, GL_TEXTURE_MAG_FILTER, GL_LINEAR = 0x2801, 0x2800, 0x2601
GL_SRGB8_ALPHA8, GL_RGBA8, GL_R16, GL_RGBA16 = 0x8C43, 0x8058, 0x822A, 0x805B
GL_RGBA32F, GL_FLOAT = 0x8814, 0x1406
EGL_OPENGL_API, EGL_CONFIG_ID, EGL_NONE, EGL_EXTENSIONS = 0x30A2, 0x3028, 0x3038, 0x3055
EGL_CONTEXT_MAJOR_VERSION, EGL_CONTEXT_MINOR_VERSION, EGL_CONTEXT_OPENGL_PROFILE_MASK = 0x3098, 0x30FB, 0x30FD
EGL_CONTEXT_OPENGL_CORE_PROFILE_BIT = 1


@dataclass
class GLTexture:
    """A texture name made by upload() (in any context of the renderer's share group)."""

    glo: int
    target: int
    mipmapped: bool
    nbytes: int

    def use(self, gl, unit: int) -> None:
        gl.glActiveTexture(GL_TEXTURE0 + unit)
        gl.glBindTexture(self.target, self.glo)

    def release(self, gl) -> None:
        gl.glDeleteTextures(1, ctypes.byref(ctypes.c_uint(self.glo)))


def declare(gl) -> None:
    """Argument types of the calls below on the ctypes libGL (the renderer's _gl_library)."""
    u, i = ctypes.c_uint, ctypes.c_int
    gl.glGenTextures.argtypes = [i, ctypes.POINTER(u)]
    gl.glDeleteTextures.argtypes = [i, ctypes.POINTER(u)]
    gl.glActiveTexture.argtypes = [u]
    gl.glTexParameteri.argtypes = [u, u, i]
    gl.glFinish.argtypes = []


def internal_format(vk_format: int) -> int:
    """The GL internal format of a TextureSource's VkFormat."""
    from vkd20.gpu.vk import vk

    return {vk.VK_FORMAT_R8G8B8A8_SRGB: GL_SRGB8_ALPHA8, vk.VK_FORMAT_R8G8B8A8_UNORM: GL_RGBA8,
            vk.VK_FORMAT_R16_UNORM: GL_R16, vk.VK_FORMAT_R16G16B16A16_UNORM: GL_RGBA16,
            vk.VK_FORMAT_R32G32B32A32_SFLOAT: GL_RGBA32F}[vk_format]


def upload(gl, src: TextureSource) -> GLTexture:
    """src's levels and faces into a new texture, in the context current on this thread."""
    internal = internal_format(src.format)
    name = ctypes.c_uint()
    gl.glGenTextures(1, ctypes.byref(name))
    target = GL_TEXTURE_CUBE_MAP if src.cube else GL_TEXTURE_2D
    gl.glBindTexture(target, name.value)
    gl.glPixelStorei(GL_UNPACK_ALIGNMENT, 1)
    levels = [list(src.layers)] + ([[c[k] for c in src.chain] for k in range(len(src.chain[0]))]
                                   if src.mipmaps else [])
    for level, faces in enumerate(levels):
        for face, texels in enumerate(faces):
            _tex_image(gl, GL_TEXTURE_CUBE_MAP_POSITIVE_X + face if src.cube else GL_TEXTURE_2D, level, internal,
                       texels)
    for pname, value in ((GL_TEXTURE_BASE_LEVEL, 0), (GL_TEXTURE_MAX_LEVEL, len(levels) - 1),
                         (GL_TEXTURE_MIN_FILTER, GL_LINEAR), (GL_TEXTURE_MAG_FILTER, GL_LINEAR)):
        gl.glTexParameteri(target, pname, value)      # (the sampler object bound beside it overrides these)
    gl.glBindTexture(target, 0)
    return GLTexture(name.value, target, src.mipmaps, derived.nbytes(src))


def _tex_image(gl, target: int, level: int, internal: int, texels: np.ndarray) -> None:
    fmt = GL_RED if texels.ndim == 2 else GL_RGBA
    kind = {np.dtype(np.uint8): GL_UNSIGNED_BYTE, np.dtype(np.float32): GL_FLOAT}.get(texels.dtype, GL_UNSIGNED_SHORT)
    h, w = texels.shape[:2]
    data = np.ascontiguousarray(texels)
    gl.glTexImage2D(target, level, internal, w, h, 0, fmt, kind, data.ctypes.data_as(ctypes.c_void_p))


class SharedContext:
    """An EGL context sharing objects with the one current on this thread, for another thread to make
    current. Raises OSError where EGL or its extensions are missing (the caller uploads in line)."""

    def __init__(self):
        path = ctypes.util.find_library("EGL")
        if path is None:
            raise OSError("libEGL is missing")
        egl = self.egl = ctypes.CDLL(path)
        vp = ctypes.c_void_p
        egl.eglGetCurrentDisplay.restype = egl.eglGetCurrentContext.restype = egl.eglCreateContext.restype = vp
        egl.eglQueryString.restype, egl.eglQueryString.argtypes = ctypes.c_char_p, [vp, ctypes.c_int]
        egl.eglQueryContext.argtypes = [vp, vp, ctypes.c_int, ctypes.POINTER(ctypes.c_int)]
        egl.eglChooseConfig.argtypes = [vp, ctypes.POINTER(ctypes.c_int), ctypes.POINTER(vp), ctypes.c_int,
                                        ctypes.POINTER(ctypes.c_int)]
        egl.eglCreateContext.argtypes = [vp, vp, vp, ctypes.POINTER(ctypes.c_int)]
        egl.eglMakeCurrent.argtypes = [vp, vp, vp, vp]
        egl.eglDestroyContext.argtypes = [vp, vp]
        egl.eglBindAPI.argtypes = [ctypes.c_uint]
        self.display, main = egl.eglGetCurrentDisplay(), egl.eglGetCurrentContext()
        if not self.display or not main:
            raise OSError("no current EGL context to share with")
        extensions = (egl.eglQueryString(self.display, EGL_EXTENSIONS) or b"").split()
        if not {b"EGL_KHR_create_context", b"EGL_KHR_surfaceless_context"} <= set(extensions):
            raise OSError("EGL lacks KHR_create_context or KHR_surfaceless_context")
        config_id, config, found = ctypes.c_int(), vp(), ctypes.c_int()
        egl.eglQueryContext(self.display, main, EGL_CONFIG_ID, ctypes.byref(config_id))
        wanted = (ctypes.c_int * 3)(EGL_CONFIG_ID, config_id.value, EGL_NONE)
        egl.eglChooseConfig(self.display, wanted, ctypes.byref(config), 1, ctypes.byref(found))
        attributes = (ctypes.c_int * 7)(EGL_CONTEXT_MAJOR_VERSION, 4, EGL_CONTEXT_MINOR_VERSION, 5,
                                        EGL_CONTEXT_OPENGL_PROFILE_MASK, EGL_CONTEXT_OPENGL_CORE_PROFILE_BIT,
                                        EGL_NONE)
        egl.eglBindAPI(EGL_OPENGL_API)
        self.context = egl.eglCreateContext(self.display, config if found.value else None, main, attributes)
        if not self.context:
            raise OSError("eglCreateContext with a share context failed")

    def make_current(self) -> None:
        self.egl.eglBindAPI(EGL_OPENGL_API)          # (per thread)
        if not self.egl.eglMakeCurrent(self.display, None, None, self.context):
            raise OSError("eglMakeCurrent of the upload context failed")

    def release_current(self) -> None:
        self.egl.eglMakeCurrent(self.display, None, None, None)

    def destroy(self) -> None:
        self.egl.eglDestroyContext(self.display, self.context)


class Uploads:
    """Textures being uploaded on the worker thread, by texture key; at most one frame's at a time."""

    def __init__(self, gl):
        self.gl = gl
        self.pending: dict[tuple, concurrent.futures.Future] = {}
        self.started = 0                 # uploads handed to the worker (tests)
        self.shared: SharedContext | None = None
        self.pool = None
        self.available = True            # until a shared context could not be made

    def _worker(self) -> bool:
        """The worker and its context, made at the first upload (a scene without textures makes neither),
        with the renderer's context current; False where that cannot be (then uploads run in line)."""
        if self.pool is None and self.available:
            try:
                self.shared = SharedContext()
            except OSError:
                self.available = False
                return False
            self.pool = concurrent.futures.ThreadPoolExecutor(max_workers=1, thread_name_prefix="vkd20-gl-upload",
                                                              initializer=self.shared.make_current)
        return self.pool is not None

    def start(self, key: tuple, source: Callable[[], TextureSource]) -> None:
        """Upload source() (read on the worker) as the texture for key."""
        if key in self.pending or not self._worker():
            return

        def job() -> GLTexture:
            tex = upload(self.gl, source())
            self.gl.glFinish()           # complete before another context of the group binds it
            return tex

        self.pending[key] = self.pool.submit(job)
        self.started += 1

    def take(self, key: tuple) -> GLTexture | None:
        """The texture uploaded for key (waiting for it), None if none was started or the worker could not
        make its context current (then nothing more is started); the upload's error if it failed."""
        future = self.pending.pop(key, None)
        try:
            return None if future is None else future.result()
        except concurrent.futures.BrokenExecutor:     # the worker could not make its context current
            self.available = False
            self.close_worker()
            return None

    def discard(self) -> None:
        """Delete what was uploaded and never taken (a frame that failed before binding it): main context
        current."""
        pending, self.pending = self.pending, {}
        for future in pending.values():
            try:
                future.result().release(self.gl)
            except Exception:          # noqa: BLE001  (its error was the failed frame's business)
                pass

    def close(self) -> None:
        """Main context current: pending uploads deleted, the worker ended, its context destroyed."""
        self.discard()
        self.close_worker()

    def close_worker(self) -> None:
        if self.pool is not None:
            try:
                self.pool.submit(self.shared.release_current).result()
            except concurrent.futures.BrokenExecutor:
                pass
            self.pool.shutdown(wait=True)
            self.pool = None
        if self.shared is not None:
            self.shared.destroy()
            self.shared = None


class GLTextures:
    """The renderer's textures: uploaded once per texture key (vkd20/frame/description.py) into a bounded cache, started
    on the upload worker as soon as a frame's plan is final (start), taken when the frame binds them (get)."""

    def __init__(self, gl, budget: int):
        """budget: bytes of texels kept."""
        self.gl = gl
        self.cache = Cache("gl textures", max_cost=budget, cost=lambda t: t.nbytes, close=lambda t: t.release(gl))
        self.uploads = Uploads(gl)

    def start(self, plan, scene, gpu_scene, files: dict) -> None:
        """The planner's on_plan: the frame's textures not yet uploaded, on the worker."""
        for e in plan.active:
            key = texture_key(e, scene, gpu_scene, files[e.name])
            if key not in self.cache:
                self.uploads.start(key, lambda e=e: derived.texels(e, gpu_scene))

    def get(self, effect, frame) -> GLTexture:
        """The effect's texture for this frame: cached, taken from the worker, or uploaded here."""
        scene, files, key = frame.gpu.scene, frame.files[effect.name], frame.texture_key(effect)
        # a file changed on disk: what was made from its old version can never be asked for again
        for stamp in files if key not in self.cache else ():     # (a new stamp makes a new key)
            self.cache.discard(lambda k, stamp=stamp: names_other_version(k, stamp))

        def create() -> GLTexture:
            tex = self.uploads.take(key)
            return upload(self.gl, derived.texels(effect, scene)) if tex is None else tex

        return self.cache.get(key, create)

    def take_all(self, frames) -> None:
        """Every texture of the frames' parts into the cache, before the uploads not taken are let go."""
        for f in frames:
            for e in f.plan.active:
                self.get(e, f)

    def close(self) -> None:
        """The renderer's context current."""
        self.uploads.close()
        self.cache.close()

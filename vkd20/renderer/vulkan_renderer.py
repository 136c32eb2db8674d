"""The Vulkan Renderer: scene -> plan -> resources (device.py, buffers.py) -> commands (commands.py) -> image.

    with Renderer() as r:
        for az in range(0, 360, 30):
            result = r.render(with_overrides(scene, **{"camera.eye": orbit_eye(az, 20, 3.4)}))

One instance for the process; one device per feature set (a texture-only scene never gets a device
with tessellation enabled); pipelines, textures, samplers, meshes and targets cached and reused.
"""

from __future__ import annotations

import contextlib
import time
from collections import Counter
from collections.abc import Iterator
from dataclasses import dataclass

import numpy as np

from vkd20.colour import COLOR_VIEWS
from vkd20.effects import TextureSource
from vkd20.errors import RenderError, UserError
from vkd20.frame import uniforms
from vkd20.frame.description import (
    Frame,
    FramePlanner,
    clear_color,
    joined_draw_lists,
    part_plans,
    timed,
)
from vkd20.frame.inflight import one_in_flight
from vkd20.frame.plan import Plan, make_plan
from vkd20.frame.spirv import ShaderLibrary
from vkd20.gpu.context import Instance
from vkd20.gpu.memory import format_name
from vkd20.gpu.target import RenderTarget
from vkd20.gpu.vk import ffi, vk
from vkd20.output import tonemap
from vkd20.output.result import RenderResult
from vkd20.output.sidecar import FrameFacts
from vkd20.output.sidecar import build as build_sidecar
from vkd20.renderer.commands import bind, record_die
from vkd20.renderer.device import MVP_SOURCES, Device
from vkd20.scene.schema import Scene, validated, with_overrides

# Mesa 22.3's lavapipe corrupts a tessellated draw whose evaluation stage emits more than 2^16 vertices
# (measured: 20 patches at level 64 = 63380 vertices draw right, 21 patches = 66549 draw garbage).
LAVAPIPE_TES_VERTICES = 65535
# Stated limit, checked before any work: a frame's memory (colour and depth per sample, resolve, readback
# and its host copy). The tessellation budgets are the frame description's (vkd20/frame/description.py).
FRAME_BUDGET = 2 << 30
PRECISIONS = ("float", "8bit")


class Renderer:
    def __init__(self, *, validation: bool | str = False, device: str | None = None, lavapipe_draw_cap: bool = True,
                 mvp: str = "uniform"):
        """validation: True for the Khronos layer, "sync" with synchronization validation; lavapipe_draw_cap:
        split tessellated draws so none evaluates more than LAVAPIPE_TES_VERTICES vertices (Mesa 22.3's
        lavapipe renders garbage beyond that; only the draw benchmark turns it off); mvp: the vertex stage's
        matrices from the "uniform" block or "push" constants (bench --study pushconstants)."""
        self.mvp = _checked_mvp(mvp)
        self.validation = validation
        self.lavapipe_draw_cap = lavapipe_draw_cap
        self.counters: Counter = Counter()
        self._phase: Counter = Counter()
        self._texels_ahead: dict[tuple, TextureSource] = {}     # read by _warm_up for _start (one frame's)
        self.shaders = ShaderLibrary()
        self._instance = Instance(validation=validation, device_name=device)
        self._devices: dict[frozenset[str], Device] = {}
        self._planner = FramePlanner()      # the API-independent frame, with the CPU meshes it keeps
        self._closed = False

    def __repr__(self) -> str:
        state = "closed" if self._closed else f"{len(self._devices)} device(s)"
        return f"<vkd20.Renderer {state}, {self.counters['frames']} frame(s)>"

    def _check_open(self) -> None:
        if self._closed:   # its Vulkan handles are gone: using them would crash the interpreter
            raise RenderError("this Renderer is closed; create a new one")

    @property
    def validation_messages(self):
        return self._instance.log.problems()

    def memory(self) -> dict[str, int]:
        """Bytes held now, per kind: uploaded textures (every level), vertex buffers, render targets
        (colour and depth per sample, resolve, readback), and the CPU meshes (positions, normals, uvs,
        patch info) kept for the next frame."""
        textures = sum(dev.textures.total_cost for dev in self._devices.values())
        vertices = sum(dev.meshes.total_cost + dev.indices.size for dev in self._devices.values())
        targets = sum(targets_bytes(dev) for dev in self._devices.values())
        cpu = self._planner.meshes.total_cost
        return {"textures": textures, "vertex buffers": vertices, "render targets": targets, "CPU meshes": cpu}

    def device_info(self):
        self._check_open()
        return self._device(make_plan(Scene(effects=()))).ctx.info()

    def render(self, scene: Scene, *, precision: str = "float", wireframe: bool = False,
               depth: bool = False) -> RenderResult:
        """One frame. precision "float" renders into RGBA32F, "8bit" into the RGBA8 (sRGB for colour views)
        target that PNG output uses. depth=True adds `.depth` from a second, 1-sample pass of the depth view.
        Bad input raises UserError; a failing Vulkan call or a closed renderer raises RenderError."""
        self._check_open()
        _check_precision(precision)
        scene = validated(scene)        # a Scene built directly in Python skips the file checks otherwise
        with _vulkan_errors(scene):
            result, _ = self._render(scene, tonemap.target_precision(scene, precision), wireframe)
            result = tonemap.finish(result, scene, precision)
            if depth:
                result.depth = self._depth(scene)
            return result

    def render_many(self, scenes, *, precision: str = "float") -> Iterator[RenderResult]:
        """render() of each scene in turn, on this renderer's one device and caches (a turntable:
        vkd20.scene.motion.turntable). A generator: each result is made when it is asked for. One frame is in
        flight while the next is prepared (vkd20/frame/inflight.py); the images are render()'s."""
        self._check_open()
        _check_precision(precision)

        def prepare(scene: Scene):
            scene = validated(scene)
            with _vulkan_errors(scene):
                return (*self._prepare(scene, False, precision), time.perf_counter())

        def start(ready) -> _InFlight:
            frame, dev, t0 = ready
            with _vulkan_errors(frame.scene):
                return self._start(frame, dev, tonemap.target_precision(frame.scene, precision), False, False, t0)

        def finish(f: _InFlight) -> RenderResult:
            with _vulkan_errors(f.frame.scene):
                return tonemap.finish(self._finish(f), f.frame.scene, precision)

        return one_in_flight(scenes, prepare, start, finish, lambda f: f.dev.ctx.wait())

    def _render(self, scene: Scene, precision: str, wireframe: bool,
                raw_depth: bool = False) -> tuple[RenderResult, Frame]:
        t0 = time.perf_counter()
        frame, dev = self._prepare(scene, wireframe, precision)
        return self._finish(self._start(frame, dev, precision, wireframe, raw_depth, t0)), frame

    def _start(self, frame: Frame, dev: Device, precision: str, wireframe: bool, raw_depth: bool,
               t0: float) -> _InFlight:
        """Upload what the frame needs, record it and submit it without waiting."""
        scene = frame.scene          # with the mesh file's own material in the keys the scene left alone
        ctx = dev.ctx
        ctx.wait()                   # the last frame's buffers (uniforms, indices, readback) are rewritten below
        fmt = _target_format(scene, precision)
        target = dev.target(*scene.size, scene.samples, fmt)
        background = dev.background_pipeline(frame.plan, target) if frame.plan.background else None
        parts = frame.draw_parts()   # one per material of the mesh, opaque first (vkd20/frame/description.py)
        dev.uniforms.reserve(len(parts))
        indices, bases = joined_draw_lists(parts)
        ibuf = dev.indices.write(indices) if indices is not None else None
        ahead, self._texels_ahead = self._texels_ahead, {}
        push = (ffi.from_buffer(uniforms.pack_push_mvp(frame.gpu.matrices)) if dev.push_mvp else None)
        draws = [dev.part_draw(f, slot, target, wireframe, raw_depth, ahead, bases[slot])
                 for slot, f in enumerate(parts)]
        described = {id(up): up.describe() for d in draws for up in d.textures}
        calls = sum((d.frame.draws.draw_count if d.frame.draws is not None else 1) * len(d.passes) for d in draws)
        first = next(d for d in draws if d.frame is frame)     # the background reads its set (its plan's layout)
        setup_ms = (time.perf_counter() - t0) * 1e3

        t1 = time.perf_counter()
        q = dev.queries
        clear = clear_color(scene)

        def record(cb):
            q.reset(cb)
            q.stamp(cb, 0)
            target.begin(cb, clear, 0.0 if frame.plan.reversed_depth else 1.0)
            if background is not None:
                bind(cb, background, first.dset)
                vk.vkCmdDraw(cb, 3, 1, 0, 0)
            q.begin_statistics(cb)
            for d in draws:
                record_die(cb, d.passes, d.dset, d.vbuf, ibuf, d.vcount, d.frame.draws, push, d.base)
            q.end_statistics(cb)
            target.end_and_copy(cb)
            q.stamp(cb, 1)

        ctx.start(record)
        # this frame's one-time work, before the next frame's preparation clears the counters
        return _InFlight(frame, dev, target, fmt, setup_ms, t1, self._phase + self._planner.phases,
                         list(described.values()), [code.name for _, code in first.passes[0][0].spec.shaders], calls)

    def _finish(self, f: _InFlight) -> RenderResult:
        """Wait for a submitted frame and read it back."""
        f.dev.ctx.wait()
        f.dev.settle_warm_ups()
        gpu_ms, stats = f.dev.queries.results()
        pixels = f.target.pixels()
        wall_ms = (time.perf_counter() - f.t1) * 1e3
        self.counters["frames"] += 1
        frame, fmt, scene = f.frame, f.fmt, f.frame.scene
        is_float = fmt == vk.VK_FORMAT_R32G32B32A32_SFLOAT
        if is_float and not np.isfinite(pixels).all():    # 8-bit pixels are finite by construction
            raise RenderError("the render produced non-finite values (NaN or Inf)")
        facts = FrameFacts(
            scene=scene, plan=frame.plan, target_format=format_name(fmt), matrices=frame.matrices,
            gpu_space=frame.gpu.describe(),
            device=f.dev.ctx.info(), features=f.dev.ctx.features,
            timings={"gpu_ms": gpu_ms, "wall_ms": wall_ms, "setup_ms": f.setup_ms,
                     **{f"{k}_ms": v for k, v in sorted(f.phases.items())}},
            textures=f.textures, shaders=f.shaders, statistics=stats,
            draws=f.draw_calls, warnings=frame.warnings, parts=frame.parts, tessellation=frame.tessellation(),
            validation=[m.text for m in self.validation_messages] if self.validation else None)
        sidecar = lambda: build_sidecar(facts)  # noqa: E731  (built when first read: a loop that never reads it pays nothing)
        srgb = scene.view in COLOR_VIEWS
        if is_float:
            return RenderResult(image=pixels, sidecar=sidecar, srgb=srgb)
        return RenderResult(pixels=pixels, sidecar=sidecar, srgb=srgb)

    def _prepare(self, scene: Scene, wireframe: bool, precision: str) -> tuple[Frame, Device]:
        """The API-independent frame (vkd20/frame/description.py) and the device that draws it, after the frame
        size's checks (device limits, memory budget), which come before any tessellation work is predicted."""
        self._phase.clear()              # one-time work this frame pays for (ms): see _timed

        def stale(predicate) -> None:
            for d in self._devices.values():
                d.ctx.wait()                 # a frame in flight may still read the buffers that go
                d.meshes.discard(predicate)

        # a model's effects and framing (vkd20/scene/framing.py), per part of a mesh of several materials
        scenes = self._planner.frame_scenes(scene, stale)
        plans = part_plans(scenes, _extra_features(wireframe))
        scene, plan = scenes[0], plans[0]
        dev = self._device(plan)
        dev.begin_frame()
        lim = dev.ctx.limits
        width, height = scene.size
        if width > lim.maxFramebufferWidth or height > lim.maxFramebufferHeight:
            raise UserError(f"size {width}x{height} exceeds the device's framebuffer limit "
                            f"{lim.maxFramebufferWidth}x{lim.maxFramebufferHeight}")
        need = frame_bytes(width, height, scene.samples, precision)
        if need > FRAME_BUDGET:
            raise UserError(f"size {width}x{height} at {scene.samples}x MSAA ({precision}) needs about "
                            f"{need / 2**30:.1f} GiB of frame memory, above the {FRAME_BUDGET / 2**30:g} GiB budget: "
                            "use a smaller size or 1 sample")
        key = (width, height, scene.samples, _target_format(scene, precision))
        new_target = key not in dev.targets
        target = dev.target(*key)        # (a mesh's material changes none of its size, samples or view)
        if new_target:                   # its first use, while the CPU goes on
            dev.warm_up(target).target_first_use()
        cap = LAVAPIPE_TES_VERTICES if self.lavapipe_draw_cap and "llvmpipe" in dev.ctx.device_name.lower() else None
        frame = self._planner.prepare(scene, max_level=float(lim.maxTessellationGenerationLevel), vertex_cap=cap,
                                      plan=plan, on_stale=stale,
                                      parts=list(zip(scenes, plans, strict=True)) if len(scenes) > 1 else None,
                                      on_plan=lambda p, s, g, files: self._warm_up(dev, p, s, g, files, target,
                                                                                   wireframe))
        return frame, dev

    def _warm_up(self, dev: Device, plan: Plan, scene: Scene, gpu_scene: Scene, files: dict,
                 target: RenderTarget, wireframe: bool) -> None:
        """As soon as the plan is final: the frame's pipelines, new ones warmed up (Device.warm_pipelines);
        the texels read for that are the ones _start uploads (called once per part)."""
        self._texels_ahead.update(dev.warm_pipelines(plan, scene, gpu_scene, files, target, wireframe))

    def _depth(self, scene: Scene) -> np.ndarray:
        """Eye-space depth per pixel (world units) from the depth view writing it raw, inf where nothing is
        covered."""
        res, frame = self._render(with_overrides(scene, view="depth", samples=1, background=[0.0, 0.0, 0.0]),
                                  "float", False, raw_depth=True)
        img, unit = res.image, frame.gpu.unit     # the GPU's lengths are in the mesh's size (vkd20/scene/world.py)
        return np.where(img[..., 3] > 0.5, img[..., 0].astype(np.float64) * unit, np.inf).astype(np.float32)

    def close(self) -> None:
        """Release every device and the instance; safe to call twice."""
        if self._closed:
            return
        self._closed = True
        hung = any(dev.ctx.hung for dev in self._devices.values())
        for dev in self._devices.values():
            dev.close()
        self._devices.clear()
        if self._instance is not None and not hung:
            self._instance.close()

    def __enter__(self) -> Renderer:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    # ---- pieces -----------------------------------------------------------------------------------
    def _timed(self, phase: str, create):
        return timed(self._phase, phase, create)

    def _device(self, plan: Plan) -> Device:
        if plan.features not in self._devices:
            push = self.mvp == "push"
            make = lambda: Device(self._instance, plan.features, self.shaders, self.counters, self._phase, push)  # noqa: E731
            self._devices[plan.features] = self._timed("device", make)()
            self.counters["devices_created"] += 1
        return self._devices[plan.features]


@dataclass
class _InFlight:
    """A submitted frame and what its result needs once the GPU is done."""

    frame: Frame
    dev: Device
    target: RenderTarget
    fmt: int
    setup_ms: float
    t1: float
    phases: Counter
    textures: list
    shaders: list
    draw_calls: int


def _checked_mvp(mvp: str) -> str:
    if mvp not in MVP_SOURCES:
        raise ValueError(f"mvp must be one of {', '.join(MVP_SOURCES)}, not {mvp!r}")
    return mvp


def _check_precision(precision: str) -> None:
    if precision not in PRECISIONS:
        raise UserError(f"precision must be one of {PRECISIONS}")


@contextlib.contextmanager
def _vulkan_errors(scene: Scene) -> Iterator[None]:
    """Vulkan's failures as RenderError, out-of-memory with what to do about it."""
    try:
        yield
    except (vk.VkErrorOutOfHostMemory, vk.VkErrorOutOfDeviceMemory) as exc:
        w, h = scene.size
        raise RenderError(f"out of memory rendering {w}x{h} at {scene.samples}x MSAA ({type(exc).__name__}): "
                          "try a smaller --size or --samples 1") from exc
    except (vk.VkError, vk.VkException) as exc:
        raise RenderError(f"a Vulkan call failed: {type(exc).__name__}") from exc


def _target_format(scene: Scene, precision: str) -> int:
    if precision == "float":
        return vk.VK_FORMAT_R32G32B32A32_SFLOAT
    return vk.VK_FORMAT_R8G8B8A8_SRGB if scene.view in COLOR_VIEWS else vk.VK_FORMAT_R8G8B8A8_UNORM


def _extra_features(wireframe: bool) -> frozenset[str]:
    return frozenset({"fillModeNonSolid"}) if wireframe else frozenset()


def targets_bytes(dev: Device) -> int:
    return sum(frame_bytes(w, h, samples, "float" if fmt == vk.VK_FORMAT_R32G32B32A32_SFLOAT else "8bit")
               for w, h, samples, fmt in dev.targets.keys())


def frame_bytes(width: int, height: int, samples: int, precision: str) -> int:
    """Bytes a frame needs: colour and depth per sample, the resolve (MSAA), the readback and its copy."""
    bpp = 16 if precision == "float" else 4
    return width * height * (samples * (bpp + 4) + (bpp if samples > 1 else 0) + 2 * bpp)

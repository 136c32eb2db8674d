"""Renderer: scene -> plan -> resources (cached) -> pipeline (cached) -> frame -> image.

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
from dataclasses import dataclass, replace

import numpy as np

from vkd20 import limits
from vkd20.colour import COLOR_VIEWS
from vkd20.effects import STREAM, Effect, TextureSource
from vkd20.errors import RenderError, UserError
from vkd20.frame import uniforms
from vkd20.frame.cache import Cache
from vkd20.frame.description import (
    Frame,
    FramePlanner,
    clear_color,
    joined_draw_lists,
    names_other_version,
    part_plans,
    texture_key,
    timed,
)
from vkd20.frame.inflight import one_in_flight
from vkd20.frame.plan import Plan, make_plan
from vkd20.frame.spirv import PUSH_MVP, ShaderLibrary
from vkd20.gpu.context import Context, Instance
from vkd20.gpu.memory import Buffer, Image, Sampler, format_name, upload_texture
from vkd20.gpu.pipeline import DescriptorLayout, DescriptorSet, GraphicsPipeline, PipelineSpec
from vkd20.gpu.queries import FrameQueries
from vkd20.gpu.target import RenderTarget
from vkd20.gpu.vk import ffi, vk
from vkd20.gpu.warmup import WarmUp
from vkd20.output import tonemap
from vkd20.output.result import RenderResult
from vkd20.output.sidecar import FrameFacts
from vkd20.output.sidecar import build as build_sidecar
from vkd20.relief.drawlists import DrawLists
from vkd20.scene.schema import Scene, validated, with_overrides
from vkd20.textures import derived

STREAM_DEFINES = frozenset(name for name, _ in STREAM.values())
# Mesa 22.3's lavapipe corrupts a tessellated draw whose evaluation stage emits more than 2^16 vertices
# (measured: 20 patches at level 64 = 63380 vertices draw right, 21 patches = 66549 draw garbage).
LAVAPIPE_TES_VERTICES = 65535
# Stated limit, checked before any work: a frame's memory (colour and depth per sample, resolve, readback
# and its host copy). The tessellation budgets are the frame description's (vkd20/frame/description.py).
FRAME_BUDGET = 2 << 30
PRECISIONS = ("float", "8bit")


@dataclass
class _Uploaded:
    image: Image
    source: TextureSource         # without its texels: the upload is all that is kept
    nbytes: int

    def describe(self) -> dict:
        s = self.image.spec
        return {"name": self.source.name, "width": s.width, "height": s.height, "format": format_name(s.format),
                "mip_levels": s.mip_levels, "layers": s.layers, "files": [str(p) for p in self.source.paths],
                # written in place (a linear image in host-visible memory) or through a staging copy
                "upload": "in place" if s.linear else "staging"}


MVP_SOURCES = ("uniform", "push")     # Renderer(mvp=...)


class _Device:
    """One logical device and everything cached on it; close() releases in reverse order of creation."""

    def __init__(self, instance: Instance, features: frozenset[str], shaders: ShaderLibrary, counters: Counter,
                 phases: Counter, push_mvp: bool = False):
        """shaders: the SPIR-V; counters, phases: the Renderer's (objects created, one-time ms per frame);
        push_mvp: the die's pipelines read the model and view-projection from push constants."""
        self.ctx = Context(instance, features)
        self.push_mvp = push_mvp
        self.shaders, self.counters, self.phases = shaders, counters, phases
        self._owned: list = []          # everything below, in order of creation; close() pops it
        self.warming: WarmUp | None = None     # first uses submitted, not yet waited for (settle_warm_ups)
        own = self._own
        # Cached objects depend only on caches created before theirs: a descriptor set names a layout,
        # images and samplers (and goes when either goes), a pipeline names a layout.
        self.layouts: Cache[DescriptorLayout] = own(Cache("set layouts", max_items=None))
        self.pipelines: Cache[GraphicsPipeline] = own(Cache("pipelines", max_items=limits.MAX_PIPELINES))
        self.textures: Cache[_Uploaded] = own(Cache(
            "textures", max_cost=limits.TEXTURE_BUDGET, cost=lambda up: up.nbytes,
            close=lambda up: up.image.close(), on_evict=self._drop_sets_naming))
        self.samplers: Cache[Sampler] = own(Cache("samplers", max_items=limits.MAX_SAMPLERS,
                                                  on_evict=self._drop_sets_naming))
        self.sets: Cache[DescriptorSet] = own(Cache("descriptor sets", max_items=limits.MAX_SETS))
        self.meshes: Cache[tuple[Buffer, int]] = own(Cache("meshes", max_cost=limits.MESH_BUDGET,
                                                           cost=lambda m: m[0].size, close=lambda m: m[0].close()))
        self.targets: Cache[RenderTarget] = own(Cache("targets", max_items=limits.MAX_TARGETS))
        self.caches = tuple(self._owned)
        try:
            self.uniforms = own(_UniformSlots(self.ctx, on_regrow=lambda gen: self.sets.discard(
                lambda set_key: any(n[:2] == ("uniforms", gen) for n in set_key[1] if isinstance(n, tuple)))))
            self.queries = own(FrameQueries(self.ctx))
            self.indices = own(_IndexBuffer(self.ctx))
        except BaseException:
            self._release()
            raise

    def _own(self, obj):
        self._owned.append(obj)
        return obj

    def _release(self) -> None:
        """Everything this device made, in reverse order of creation, then the device itself."""
        while self._owned:
            self._owned.pop().close()
        self.ctx.close()

    def _drop_sets_naming(self, key) -> None:
        self.sets.discard(lambda set_key: key in set_key[1])

    def begin_frame(self) -> None:
        for cache in self.caches:
            cache.begin_frame()

    def timed(self, phase: str, create):
        return timed(self.phases, phase, create)

    # ---- the objects a frame uses, created once and cached ------------------------------------------
    def target(self, w: int, h: int, samples: int, fmt: int) -> RenderTarget:
        return self.targets.get((w, h, samples, fmt), lambda: RenderTarget(self.ctx, w, h, samples, fmt))

    def uploaded(self, effect: Effect, frame: Frame,
                 source: TextureSource | None = None) -> tuple[tuple, _Uploaded]:
        """source: the effect's texels when the caller has them already (derived.texels)."""
        scene, files = frame.gpu.scene, frame.files[effect.name]
        key = frame.texture_key(effect)
        # A file changed on disk since: the uploads made from its old version can never be asked for again.
        for stamp in files if key not in self.textures else ():     # (a new stamp makes a new key)
            self.textures.discard(lambda k, stamp=stamp: names_other_version(k, stamp))

        def upload() -> _Uploaded:
            src = source or derived.texels(effect, scene)   # decoded, filtered and mipped, or from the disk cache
            limit = self.ctx.limits.maxImageDimension2D
            h, w = src.layers[0].shape[:2]
            if max(w, h) > limit:
                raise UserError(f"{src.paths[0]}: {w}x{h} exceeds the device limit {limit}")
            image = upload_texture(self.ctx, list(src.layers), src.format, mipmaps=src.mipmaps,
                                   cube=src.cube, chain=list(src.chain) if src.mipmaps else None)
            self.counters["textures_uploaded"] += 1
            return _Uploaded(image, replace(src, layers=(), chain=()), derived.nbytes(src))

        return key, self.textures.get(key, self.timed("upload", upload))

    def sampler(self, effect: Effect, scene: Scene) -> Sampler:
        settings, cube = effect.sampler_settings(scene)
        key = ("sampler", settings, cube)
        return key, self.samplers.get(key, lambda: Sampler(self.ctx, settings, cube=cube))

    def descriptor_set(self, plan: Plan, textures: dict, samplers: dict, slot: int = 0) -> DescriptorSet:
        """textures, samplers: binding -> (cache key, object); slot: the part's uniform block
        (_UniformSlots); the set's key names both cache keys and the slot's."""
        names = (*(k for b in sorted(textures) for k in (textures[b][0], samplers[b][0])), self.uniforms.key(slot))
        key = (plan.bindings, names)

        def write() -> DescriptorSet:
            ds = DescriptorSet(self.ctx, self.set_layout(plan))
            try:
                ds.write(self.uniforms.range(slot),
                         {b: (textures[b][1].image.view, samplers[b][1].sampler) for b in textures})
            except BaseException:
                ds.close()
                raise
            return ds

        return self.sets.get(key, write)

    def set_layout(self, plan: Plan) -> DescriptorLayout:
        return self.layouts.get(plan.bindings, lambda: DescriptorLayout(self.ctx, plan.bindings))

    def pipeline(self, plan: Plan, target: RenderTarget, *, wireframe: bool,
                  flat: bool = False) -> GraphicsPipeline:
        """The die's pipeline, or with flat=True the plain one of its flat patches (plan.flat_shaders)."""
        stages = plan.flat_shaders if flat else plan.shaders
        key = ("die", stages, plan.specialization, plan.bindings, plan.vertex_layout, target.format,
               target.samples, wireframe, plan.reversed_depth, plan.double_sided, plan.blend)

        def create() -> GraphicsPipeline:
            shaders = []
            for stage, src, defs in stages:
                if wireframe and stage == "fragment":     # same inputs as d20.frag: the stream defines
                    src, defs = "wire.frag", tuple(d for d in defs if d[0] in STREAM_DEFINES)
                if self.push_mvp and stage == "vertex":
                    defs = (*defs, (PUSH_MVP, "1"))
                shaders.append((stage, self.shaders.get(src, dict(defs))))
            spec = PipelineSpec(tuple(shaders), plan.vertex_layout, 3 if plan.tessellated and not flat else 0,
                                wireframe=wireframe, depth_bias=wireframe,
                                depth_write=not (wireframe or plan.blend), blend=plan.blend and not wireframe,
                                cull_back=not plan.double_sided,
                                specialization=plan.specialization, reversed_depth=plan.reversed_depth,
                                push_constant_bytes=uniforms.PUSH_MVP_BYTES if self.push_mvp else 0)
            self.counters["pipelines_created"] += 1
            return GraphicsPipeline(self.ctx, spec, self.set_layout(plan).layout, target.render_pass,
                                    target.samples)

        return self.pipelines.get(key, self.timed("pipelines", create))

    def background_pipeline(self, plan: Plan, target: RenderTarget) -> GraphicsPipeline:
        key = ("background", plan.bindings, target.format, target.samples)

        def create() -> GraphicsPipeline:
            spec = PipelineSpec((("vertex", self.shaders.get("background.vert", {})),
                                 ("fragment", self.shaders.get("background.frag", {}))), None,
                                cull_back=False, depth_test=False, depth_write=False)
            self.counters["pipelines_created"] += 1
            return GraphicsPipeline(self.ctx, spec, self.set_layout(plan).layout, target.render_pass,
                                    target.samples)

        return self.pipelines.get(key, self.timed("pipelines", create))

    def vertex_buffer(self, frame: Frame) -> tuple[Buffer, int]:
        def upload() -> tuple[Buffer, int]:
            data = frame.vertex_data()
            buf = Buffer(self.ctx, data.nbytes, vk.VK_BUFFER_USAGE_VERTEX_BUFFER_BIT)
            try:
                buf.write(data)
            except BaseException:
                buf.close()
                raise
            return buf, len(data)

        return self.meshes.get(frame.vertex_key, upload)

    def part_draw(self, f: Frame, slot: int, target: RenderTarget, wireframe: bool, raw_depth: bool,
                  ahead: dict, base: int) -> _PartDraw:
        """One part's pipelines, vertex stream, textures (uploaded: their texels in `ahead` are popped, let go
        once uploaded) and descriptor set over its uniform slot, written now."""
        samplers = {e.binding.binding: self.sampler(e, f.scene) for e in f.plan.active}
        passes = self.passes(f.plan, target, wireframe)
        vbuf, vcount = self.vertex_buffer(f)
        textures = {e.binding.binding: self.uploaded(e, f, ahead.pop(f.texture_key(e), None)) for e in f.plan.active}
        dset = self.descriptor_set(f.plan, textures, samplers, slot)
        self.uniforms.write(slot, uniforms.pack(f.gpu.scene, f.gpu.matrices, f.levels,
                                                float(self.ctx.limits.maxTessellationGenerationLevel), raw_depth,
                                                lights=f.gpu.lights, files=f.files))
        return _PartDraw(f, passes, dset, vbuf, vcount, base, [textures[b][1] for b in sorted(textures)])

    def passes(self, plan: Plan, target: RenderTarget, wireframe: bool) -> list[tuple]:
        """(tessellated or whole-die pipeline, flat-patch pipeline or None) for the die and, with wireframe,
        for its overlay."""
        out = []
        for wire in (False, True) if wireframe else (False,):
            flat = self.pipeline(plan, target, wireframe=wire, flat=True) if plan.flat_shaders else None
            out.append((self.pipeline(plan, target, wireframe=wire), flat))
        return out

    def warm_pipelines(self, plan: Plan, scene: Scene, gpu_scene: Scene, files: dict, target: RenderTarget,
                       wireframe: bool) -> dict[tuple, TextureSource]:
        """The frame's pipelines, each new one drawn once as soon as it is made, on stand-ins of the textures
        still to upload (vkd20/gpu/warmup.py), so that lavapipe builds its code while the CPU makes the next
        pipeline, predicts the frame and uploads the texels. Returns the texels read for the stand-ins'
        shapes, by texture key: the ones the frame uploads."""
        ahead, textures = {}, {}
        for e in plan.active:
            key = texture_key(e, scene, gpu_scene, files[e.name])
            if key in self.textures:
                tex = self.textures.get(key, None).image
            else:
                tex = ahead[key] = derived.texels(e, gpu_scene)
            textures[e.binding.binding] = (tex, self.sampler(e, scene)[1])
        for make in self.pipeline_makers(plan, target, wireframe):
            created = self.counters["pipelines_created"]
            pipe = make()
            if self.counters["pipelines_created"] == created:
                continue
            warm, layout = self.warm_up(target), self.set_layout(plan)
            if not warm.bound(layout):
                warm.bind(layout, uniforms.SIZE, plan.vertex_layout.stride, textures)
            warm.draw(pipe, layout)
            self.counters["warm_up_draws"] += 1
        return ahead

    def pipeline_makers(self, plan: Plan, target: RenderTarget, wireframe: bool) -> list:
        """The frame's pipelines to get from the cache (or make), the quickest to make first."""
        makers = []
        for wire in (False, True) if wireframe else (False,):
            if plan.flat_shaders:
                makers.append(lambda w=wire: self.pipeline(plan, target, wireframe=w, flat=True))
            if not wire and plan.background:
                makers.append(lambda: self.background_pipeline(plan, target))
            makers.append(lambda w=wire: self.pipeline(plan, target, wireframe=w))
        return makers

    def warm_up(self, target: RenderTarget) -> WarmUp:
        """The first uses submitted ahead of the frame that draws into target (vkd20/gpu/warmup.py); the
        frame's end settles them."""
        if self.warming is None or self.warming.target is not target:
            self.settle_warm_ups()
            self.warming = WarmUp(self.ctx, target)
            self.counters["warm_ups"] += 1
        return self.warming

    def settle_warm_ups(self) -> None:
        if self.warming is not None:
            warm, self.warming = self.warming, None
            warm.close()

    def close(self) -> None:
        if self.ctx.hung:        # abandoned with everything on it (see GPUHang)
            self.ctx.close()
            return
        self.ctx.wait_idle()
        self.settle_warm_ups()
        self._release()


class _UniformSlots:
    """The frame's uniform blocks, one slot per part of the mesh (vkd20/frame/description.py::Frame.parts),
    each part's descriptor set naming its slot's range: a buffer the GPU reads while the frame runs cannot
    be rewritten between two recorded draws, as GL's glUniform/glBufferSubData can. Rewritten every frame
    (a frame waits for the one before it) and grown by doubling; a grown buffer is a new generation, and
    the sets naming the old one go (on_regrow)."""

    def __init__(self, ctx: Context, on_regrow):
        align = max(1, int(ctx.limits.minUniformBufferOffsetAlignment))
        self.ctx, self.on_regrow = ctx, on_regrow
        self.stride = -(-uniforms.SIZE // align) * align
        self.generation = 0
        self.buffer: Buffer | None = None
        self.reserve(1)

    def reserve(self, slots: int) -> None:
        if self.buffer is not None and self.buffer.size >= slots * self.stride:
            return
        old, self.buffer = self.buffer, None
        if old is not None:
            self.on_regrow(self.generation)
            old.close()
            self.generation += 1
        self.buffer = Buffer(self.ctx, self.stride * (1 << (slots - 1).bit_length()),
                             vk.VK_BUFFER_USAGE_UNIFORM_BUFFER_BIT)

    def key(self, slot: int) -> tuple:
        """What a descriptor set's cache key names its slot by."""
        return ("uniforms", self.generation, slot)

    def range(self, slot: int) -> tuple:
        return self.buffer.buffer, uniforms.SIZE, slot * self.stride

    def write(self, slot: int, data) -> None:
        self.buffer.write(data, slot * self.stride)

    def close(self) -> None:
        if self.buffer is not None:
            self.buffer.close()
            self.buffer = None


class _IndexBuffer:
    """The frame's index buffer (vkd20/relief/drawlists.py): rewritten every frame (a frame waits for the one
    before it), grown by doubling, so a long run holds one buffer of the largest frame's size."""

    def __init__(self, ctx: Context):
        self.ctx = ctx
        self.buffer: Buffer | None = None

    @property
    def size(self) -> int:
        return self.buffer.size if self.buffer is not None else 0

    def write(self, indices: np.ndarray) -> Buffer:
        if self.buffer is None or self.buffer.size < indices.nbytes:
            self.close()
            self.buffer = Buffer(self.ctx, max(4096, 1 << (indices.nbytes - 1).bit_length()),
                                 vk.VK_BUFFER_USAGE_INDEX_BUFFER_BIT)
        self.buffer.write(indices)
        return self.buffer

    def close(self) -> None:
        if self.buffer is not None:
            self.buffer.close()
            self.buffer = None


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
        self._devices: dict[frozenset[str], _Device] = {}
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
        targets = sum(_targets_bytes(dev) for dev in self._devices.values())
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

    def _start(self, frame: Frame, dev: _Device, precision: str, wireframe: bool, raw_depth: bool,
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
                _bind(cb, background, first.dset)
                vk.vkCmdDraw(cb, 3, 1, 0, 0)
            q.begin_statistics(cb)
            for d in draws:
                _record_die(cb, d.passes, d.dset, d.vbuf, ibuf, d.vcount, d.frame.draws, push, d.base)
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

    def _prepare(self, scene: Scene, wireframe: bool, precision: str) -> tuple[Frame, _Device]:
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

    def _warm_up(self, dev: _Device, plan: Plan, scene: Scene, gpu_scene: Scene, files: dict,
                 target: RenderTarget, wireframe: bool) -> None:
        """As soon as the plan is final: the frame's pipelines, new ones warmed up (_Device.warm_pipelines);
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

    def _device(self, plan: Plan) -> _Device:
        if plan.features not in self._devices:
            push = self.mvp == "push"
            make = lambda: _Device(self._instance, plan.features, self.shaders, self.counters, self._phase, push)  # noqa: E731
            self._devices[plan.features] = self._timed("device", make)()
            self.counters["devices_created"] += 1
        return self._devices[plan.features]


@dataclass
class _InFlight:
    """A submitted frame and what its result needs once the GPU is done."""

    frame: Frame
    dev: _Device
    target: RenderTarget
    fmt: int
    setup_ms: float
    t1: float
    phases: Counter
    textures: list
    shaders: list
    draw_calls: int


@dataclass
class _PartDraw:
    """What one part's draws bind (its pipelines, set, vertex stream) and where its indices start."""

    frame: Frame
    passes: list[tuple]
    dset: DescriptorSet
    vbuf: Buffer
    vcount: int
    base: int           # its draw lists' first index in the frame's index buffer
    textures: list      # its _Uploaded textures, by binding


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


def _bind(cb, pipe: GraphicsPipeline, dset: DescriptorSet, push=None) -> None:
    vk.vkCmdBindPipeline(cb, vk.VK_PIPELINE_BIND_POINT_GRAPHICS, pipe.pipeline)
    vk.vkCmdBindDescriptorSets(cb, vk.VK_PIPELINE_BIND_POINT_GRAPHICS, pipe.layout, 0, 1, [dset.set], 0, None)
    if pipe.spec.push_constant_bytes:      # recorded into the command buffer: no buffer, no descriptor
        vk.vkCmdPushConstants(cb, pipe.layout, vk.VK_SHADER_STAGE_VERTEX_BIT, 0, pipe.spec.push_constant_bytes,
                              push)


def _record_die(cb, passes: list[tuple], dset: DescriptorSet, vbuf: Buffer, ibuf: Buffer | None, vcount: int,
                draws: DrawLists | None, push=None, base: int = 0) -> None:
    """The die's (or one part's) draws: the whole stream in one plain draw, or the frame's draw lists
    (vkd20/relief/drawlists.py), from index `base` on: the relief patches through the tessellated pipeline,
    the flat ones through the plain one."""
    for die, flat in passes:
        _bind(cb, die, dset, push)
        vk.vkCmdBindVertexBuffers(cb, 0, 1, [vbuf.buffer], [0])
        if draws is None:
            vk.vkCmdDraw(cb, vcount, 1, 0, 0)
            continue
        vk.vkCmdBindIndexBuffer(cb, ibuf.buffer, 0, vk.VK_INDEX_TYPE_UINT32)
        for first, count in draws.relief:
            vk.vkCmdDrawIndexed(cb, count, 1, base + first, 0, 0)
        if draws.flat is not None:
            if flat is not None:        # (a plan without tessellation draws its list with its one pipeline)
                _bind(cb, flat, dset, push)
            vk.vkCmdDrawIndexed(cb, draws.flat[1], 1, base + draws.flat[0], 0, 0)


def _targets_bytes(dev: _Device) -> int:
    return sum(frame_bytes(w, h, samples, "float" if fmt == vk.VK_FORMAT_R32G32B32A32_SFLOAT else "8bit")
               for w, h, samples, fmt in dev.targets.keys())


def frame_bytes(width: int, height: int, samples: int, precision: str) -> int:
    """Bytes a frame needs: colour and depth per sample, the resolve (MSAA), the readback and its copy."""
    bpp = 16 if precision == "float" else 4
    return width * height * (samples * (bpp + 4) + (bpp if samples > 1 else 0) + 2 * bpp)


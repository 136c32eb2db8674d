"""One logical device and everything cached on it (pipelines, textures, samplers, sets, meshes, targets),
per feature set: the objects a frame uses, created once."""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass, replace

from vkd20 import limits
from vkd20.effects import STREAM, Effect, TextureSource
from vkd20.errors import UserError
from vkd20.frame import uniforms
from vkd20.frame.cache import Cache
from vkd20.frame.description import (
    Frame,
    names_other_version,
    texture_key,
    timed,
)
from vkd20.frame.plan import Plan
from vkd20.frame.spirv import PUSH_MVP, ShaderLibrary
from vkd20.gpu.context import Context, Instance
from vkd20.gpu.memory import Buffer, Image, Sampler, format_name, upload_texture
from vkd20.gpu.pipeline import DescriptorLayout, DescriptorSet, GraphicsPipeline, PipelineSpec
from vkd20.gpu.queries import FrameQueries
from vkd20.gpu.target import RenderTarget
from vkd20.gpu.vk import vk
from vkd20.gpu.warmup import WarmUp
from vkd20.renderer.buffers import IndexBuffer, UniformSlots
from vkd20.renderer.commands import PartDraw
from vkd20.scene.schema import Scene
from vkd20.textures import derived


@dataclass
class Uploaded:
    image: Image
    source: TextureSource         # without its texels: the upload is all that is kept
    nbytes: int

    def describe(self) -> dict:
        s = self.image.spec
        return {"name": self.source.name, "width": s.width, "height": s.height, "format": format_name(s.format),
                "mip_levels": s.mip_levels, "layers": s.layers, "files": [str(p) for p in self.source.paths],
                # written in place (a linear image in host-visible memory) or through a staging copy
                "upload": "in place" if s.linear else "staging"}


STREAM_DEFINES = frozenset(name for name, _ in STREAM.values())   # the vertex stream's defines
MVP_SOURCES = ("uniform", "push")     # Renderer(mvp=...)


class Device:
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
        self.textures: Cache[Uploaded] = own(Cache(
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
            self.uniforms = own(UniformSlots(self.ctx, on_regrow=lambda gen: self.sets.discard(
                lambda set_key: any(n[:2] == ("uniforms", gen) for n in set_key[1] if isinstance(n, tuple)))))
            self.queries = own(FrameQueries(self.ctx))
            self.indices = own(IndexBuffer(self.ctx))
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
                 source: TextureSource | None = None) -> tuple[tuple, Uploaded]:
        """source: the effect's texels when the caller has them already (derived.texels)."""
        scene, files = frame.gpu.scene, frame.files[effect.name]
        key = frame.texture_key(effect)
        # A file changed on disk since: the uploads made from its old version can never be asked for again.
        for stamp in files if key not in self.textures else ():     # (a new stamp makes a new key)
            self.textures.discard(lambda k, stamp=stamp: names_other_version(k, stamp))

        def upload() -> Uploaded:
            src = source or derived.texels(effect, scene)   # decoded, filtered and mipped, or from the disk cache
            limit = self.ctx.limits.maxImageDimension2D
            h, w = src.layers[0].shape[:2]
            if max(w, h) > limit:
                raise UserError(f"{src.paths[0]}: {w}x{h} exceeds the device limit {limit}")
            image = upload_texture(self.ctx, list(src.layers), src.format, mipmaps=src.mipmaps,
                                   cube=src.cube, chain=list(src.chain) if src.mipmaps else None)
            self.counters["textures_uploaded"] += 1
            return Uploaded(image, replace(src, layers=(), chain=()), derived.nbytes(src))

        return key, self.textures.get(key, self.timed("upload", upload))

    def sampler(self, effect: Effect, scene: Scene) -> Sampler:
        settings, cube = effect.sampler_settings(scene)
        key = ("sampler", settings, cube)
        return key, self.samplers.get(key, lambda: Sampler(self.ctx, settings, cube=cube))

    def descriptor_set(self, plan: Plan, textures: dict, samplers: dict, slot: int = 0) -> DescriptorSet:
        """textures, samplers: binding -> (cache key, object); slot: the part's uniform block
        (UniformSlots); the set's key names both cache keys and the slot's."""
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
                  ahead: dict, base: int) -> PartDraw:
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
        return PartDraw(f, passes, dset, vbuf, vcount, base, [textures[b][1] for b in sorted(textures)])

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

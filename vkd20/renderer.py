"""Renderer: scene -> plan -> resources (cached) -> pipeline (cached) -> frame -> image.

    with Renderer() as r:
        for az in range(0, 360, 30):
            result = r.render(with_overrides(scene, **{"camera.eye": orbit_eye(az, 20, 3.4)}))

One instance for the process; one device per feature set (a texture-only scene never gets a device
with tessellation enabled); pipelines, textures, samplers, meshes and targets cached and reused.
"""

from __future__ import annotations

import os
import time
from collections import Counter
from dataclasses import dataclass

import numpy as np

from vkd20 import frame_uniforms
from vkd20.camera import matrices
from vkd20.colour import srgb_decode
from vkd20.effects import Effect, TextureSource
from vkd20.errors import RenderError, UserError
from vkd20.gpu.context import Context, Instance
from vkd20.gpu.memory import Buffer, Image, Sampler, SamplerSettings, format_name, upload_texture
from vkd20.gpu.pipeline import DescriptorLayout, DescriptorSet, GraphicsPipeline, PipelineSpec
from vkd20.gpu.queries import FrameQueries
from vkd20.gpu.target import RenderTarget
from vkd20.gpu.vk import vk
from vkd20.mesh import Mesh, d20, read_obj
from vkd20.plan import Plan, make_plan
from vkd20.result import RenderResult
from vkd20.scene import Scene, with_overrides
from vkd20.spirv import ShaderLibrary
from vkd20.tessellator import vertex_count

# Mesa 22.3's lavapipe corrupts a tessellated draw whose evaluation stage emits more than 2^16 vertices
# (measured: 20 patches at level 64 = 63380 vertices draw right, 21 patches = 66549 draw garbage).
LAVAPIPE_TES_VERTICES = 65535
COLOR_VIEWS = ("shaded", "albedo")   # everything else is data: written raw, never sRGB-encoded
PRECISIONS = ("float", "8bit")


@dataclass
class _Uploaded:
    image: Image
    source: TextureSource

    def describe(self) -> dict:
        s = self.image.spec
        return {"name": self.source.name, "width": s.width, "height": s.height, "format": format_name(s.format),
                "mip_levels": s.mip_levels, "layers": s.layers, "files": [str(p) for p in self.source.paths]}


class _Device:
    """One logical device and everything cached on it."""

    def __init__(self, instance: Instance, features: frozenset[str]):
        self.ctx = Context(instance, features)
        self.pipelines: dict[tuple, GraphicsPipeline] = {}
        self.layouts: dict[tuple, DescriptorLayout] = {}
        self.sets: dict[tuple, DescriptorSet] = {}
        self.textures: dict[tuple, _Uploaded] = {}
        self.samplers: dict[tuple, Sampler] = {}
        self.meshes: dict[tuple, tuple[Buffer, int]] = {}
        self.targets: dict[tuple, RenderTarget] = {}
        try:
            self.ubo = Buffer(self.ctx, frame_uniforms.SIZE, vk.VK_BUFFER_USAGE_UNIFORM_BUFFER_BIT)
            self.queries = FrameQueries(self.ctx)
        except BaseException:
            self.ctx.close()
            raise

    def close(self) -> None:
        self.ctx.wait_idle()
        for cache in (self.pipelines, self.sets, self.layouts, self.targets, self.samplers):
            for obj in cache.values():
                obj.close()
            cache.clear()
        for up in self.textures.values():
            up.image.close()
        for buf, _ in self.meshes.values():
            buf.close()
        self.queries.close()
        self.ubo.close()
        self.ctx.close()


def _file_key(paths) -> tuple:
    out = []
    for p in paths:
        try:
            st = os.stat(p)
            out.append((str(p), st.st_mtime_ns, st.st_size))
        except OSError:
            out.append((str(p), None, None))
    return tuple(out)


class Renderer:
    def __init__(self, *, validation: bool = False, device: str | None = None, lavapipe_draw_cap: bool = True):
        """lavapipe_draw_cap: split tessellated draws so none evaluates more than LAVAPIPE_TES_VERTICES
        vertices (Mesa 22.3's lavapipe renders garbage beyond that; only the draw benchmark turns it off)."""
        self.validation = validation
        self.lavapipe_draw_cap = lavapipe_draw_cap
        self.counters: Counter = Counter()
        self.shaders = ShaderLibrary()
        self._instance = Instance(validation=validation, device_name=device)
        self._devices: dict[frozenset[str], _Device] = {}
        self._meshes: dict[tuple, Mesh] = {}
        self._closed = False

    def __repr__(self) -> str:
        state = "closed" if self._closed else f"{len(self._devices)} device(s)"
        return f"<vkd20.Renderer {state}, {self.counters['frames']} frame(s)>"

    def _check_open(self) -> None:
        if self._closed:   # its Vulkan handles are gone: using them would crash the interpreter
            raise RenderError("this Renderer is closed; create a new one")

    # ---- public -----------------------------------------------------------------------------------
    @property
    def validation_messages(self):
        return self._instance.log.problems()

    def device_info(self):
        self._check_open()
        return self._device(make_plan(Scene(effects=()))).ctx.info()

    def render(self, scene: Scene, *, precision: str = "float", wireframe: bool = False,
               depth: bool = False) -> RenderResult:
        """One frame. precision "float" renders into RGBA32F, "8bit" into the RGBA8 (sRGB for colour views)
        target that PNG output uses. depth=True adds `.depth` from a second, 1-sample pass of the depth view.
        Bad input raises UserError; a failing Vulkan call or a closed renderer raises RenderError."""
        self._check_open()
        if precision not in PRECISIONS:
            raise UserError(f"precision must be one of {PRECISIONS}")
        try:
            result = self._render(scene, precision, wireframe)
            if depth:
                result.depth = self._depth(scene)
            return result
        except (vk.VkErrorOutOfHostMemory, vk.VkErrorOutOfDeviceMemory) as exc:
            w, h = scene.size
            raise RenderError(f"out of memory rendering {w}x{h} at {scene.samples}x MSAA ({type(exc).__name__}): "
                              "try a smaller --size or --samples 1") from exc
        except (vk.VkError, vk.VkException) as exc:
            raise RenderError(f"a Vulkan call failed: {type(exc).__name__}") from exc

    def _render(self, scene: Scene, precision: str, wireframe: bool) -> RenderResult:
        t0 = time.perf_counter()
        plan = make_plan(scene, frozenset({"fillModeNonSolid"}) if wireframe else frozenset())
        dev = self._device(plan)
        ctx = dev.ctx
        warnings: list[str] = []
        levels = self._tess_levels(scene, ctx, warnings) if plan.tessellated else (1.0, 1.0)
        width, height = scene.size
        lim = ctx.limits
        if width > lim.maxFramebufferWidth or height > lim.maxFramebufferHeight:
            raise UserError(f"size {width}x{height} exceeds the device's framebuffer limit "
                            f"{lim.maxFramebufferWidth}x{lim.maxFramebufferHeight}")
        fmt = (vk.VK_FORMAT_R32G32B32A32_SFLOAT if precision == "float" else
               vk.VK_FORMAT_R8G8B8A8_SRGB if scene.view in COLOR_VIEWS else vk.VK_FORMAT_R8G8B8A8_UNORM)
        target = self._target(dev, width, height, scene.samples, fmt)
        textures = {e.binding.binding: self._texture(dev, e, scene) for e in plan.active}
        samplers = {e.binding.binding: self._sampler(dev, e, scene) for e in plan.active}
        dset = self._descriptor_set(dev, plan, textures, samplers)
        die = self._pipeline(dev, plan, target, wireframe=False)
        wire = self._pipeline(dev, plan, target, wireframe=True) if wireframe else None
        background = self._background_pipeline(dev, plan, target) if plan.background else None
        mesh = self._mesh(scene)
        vbuf, vcount = self._mesh_buffer(dev, mesh, plan.needs_tangents)
        mats = matrices(scene.camera, width, height)
        dev.ubo.write(frame_uniforms.pack(scene, mats, levels))
        setup_ms = (time.perf_counter() - t0) * 1e3

        draws = self._draw_ranges(plan, scene, vcount, levels, ctx, warnings)
        clear = self._clear_color(scene)
        t1 = time.perf_counter()
        q = dev.queries

        def record(cb):
            q.reset(cb)
            q.stamp(cb, 0)
            target.begin(cb, clear)
            if background is not None:
                vk.vkCmdBindPipeline(cb, vk.VK_PIPELINE_BIND_POINT_GRAPHICS, background.pipeline)
                vk.vkCmdBindDescriptorSets(cb, vk.VK_PIPELINE_BIND_POINT_GRAPHICS, background.layout, 0, 1,
                                           [dset.set], 0, None)
                vk.vkCmdDraw(cb, 3, 1, 0, 0)
            q.begin_statistics(cb)
            for pipe in [p for p in (die, wire) if p is not None]:
                vk.vkCmdBindPipeline(cb, vk.VK_PIPELINE_BIND_POINT_GRAPHICS, pipe.pipeline)
                vk.vkCmdBindDescriptorSets(cb, vk.VK_PIPELINE_BIND_POINT_GRAPHICS, pipe.layout, 0, 1,
                                           [dset.set], 0, None)
                vk.vkCmdBindVertexBuffers(cb, 0, 1, [vbuf.buffer], [0])
                for first, count in draws:
                    vk.vkCmdDraw(cb, count, 1, first, 0)
            q.end_statistics(cb)
            target.end_and_copy(cb)
            q.stamp(cb, 1)

        ctx.run(record)
        gpu_ms, stats = q.results()
        pixels = target.pixels()
        wall_ms = (time.perf_counter() - t1) * 1e3
        self.counters["frames"] += 1
        is_float = fmt == vk.VK_FORMAT_R32G32B32A32_SFLOAT
        if is_float and not np.isfinite(pixels).all():    # 8-bit pixels are finite by construction
            raise RenderError("the render produced non-finite values (NaN or Inf)")
        info = ctx.info()
        sidecar = {
            "scene": scene.as_dict(),
            "effects": list(plan.effects),
            "view": scene.view,
            "size": [width, height],
            "samples": scene.samples,
            "target_format": format_name(fmt),
            "matrices": {k: v.tolist() for k, v in mats.items()},
            "device": {"name": info.name, "driver": info.driver, "api_version": info.api_version,
                       "features": sorted(ctx.features)},
            "timings": {"gpu_ms": gpu_ms, "wall_ms": wall_ms, "setup_ms": setup_ms},
            "textures": [textures[b].describe() for b in sorted(textures)],
            "stages": plan.stages,
            "bindings": [b.as_dict() for b in plan.bindings],
            "shaders": [code.name for _, code in die.spec.shaders],
            "pipeline_statistics": stats,
            "draws": len(draws) * (2 if wireframe else 1),
            "warnings": warnings,
        }
        if plan.tessellated:
            sidecar["tessellation"] = {"inner": levels[0], "outer": levels[1],
                                       "spacing": scene.displacement.spacing,
                                       "patches_per_draw": draws[0][1] // 3}     # after the lavapipe cap
        if self.validation and self.validation_messages:
            sidecar["validation"] = [m.text for m in self.validation_messages]
        srgb = scene.view in COLOR_VIEWS
        if is_float:
            return RenderResult(image=pixels, sidecar=sidecar, srgb=srgb)
        return RenderResult(pixels=pixels, sidecar=sidecar, srgb=srgb)

    def _depth(self, scene: Scene) -> np.ndarray:
        """Eye-space depth per pixel from the depth view, inf where nothing is covered."""
        res = self._render(with_overrides(scene, view="depth", samples=1, background=[0.0, 0.0, 0.0]), "float",
                           False)
        img = res.image
        near, far = scene.camera.near, scene.camera.far
        return np.where(img[..., 3] > 0.5, near + img[..., 0] * (far - near), np.inf).astype(np.float32)

    def close(self) -> None:
        """Release every device and the instance; safe to call twice."""
        if self._closed:
            return
        self._closed = True
        for dev in self._devices.values():
            dev.close()
        self._devices.clear()
        if self._instance is not None:
            self._instance.close()

    def __enter__(self) -> Renderer:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    # ---- pieces -----------------------------------------------------------------------------------
    def _device(self, plan: Plan) -> _Device:
        if plan.features not in self._devices:
            self._devices[plan.features] = _Device(self._instance, plan.features)
            self.counters["devices_created"] += 1
        return self._devices[plan.features]

    @staticmethod
    def _tess_levels(scene: Scene, ctx: Context, warnings: list[str]) -> tuple[float, float]:
        top = float(ctx.limits.maxTessellationGenerationLevel)
        out = []
        for key in ("inner", "outer"):
            v = getattr(scene.displacement, key)
            c = min(max(v, 1.0), top)
            if c != v:
                warnings.append(f"displacement.{key} = {v:g} is outside [1, {top:g}]; clamped to {c:g}")
            out.append(c)
        return out[0], out[1]

    @staticmethod
    def _clear_color(scene: Scene) -> tuple[float, float, float, float]:
        if scene.background == "environment":
            return (0.0, 0.0, 0.0, 0.0)
        lin = srgb_decode(np.asarray(scene.background))   # scene colours are sRGB, like the images
        return (float(lin[0]), float(lin[1]), float(lin[2]), 0.0)

    def _draw_ranges(self, plan: Plan, scene: Scene, vcount: int, levels: tuple[float, float], ctx: Context,
                     warnings: list[str]) -> list[tuple[int, int]]:
        if not plan.tessellated:
            return [(0, vcount)]
        per_draw = min(scene.displacement.patches_per_draw, vcount // 3)
        if self.lavapipe_draw_cap and "llvmpipe" in ctx.device_name.lower():
            per_patch = vertex_count(levels[0], levels[1], scene.displacement.spacing)
            cap = max(1, LAVAPIPE_TES_VERTICES // per_patch)
            if per_draw > cap:
                warnings.append(f"displacement.patches_per_draw = {per_draw} would evaluate more than "
                                f"{LAVAPIPE_TES_VERTICES} vertices in one draw, which lavapipe renders wrongly; "
                                f"drawing {cap} patches per draw")
            per_draw = min(per_draw, cap)
        n = per_draw * 3
        return [(first, min(n, vcount - first)) for first in range(0, vcount, n)]

    def _target(self, dev: _Device, w: int, h: int, samples: int, fmt: int) -> RenderTarget:
        key = (w, h, samples, fmt)
        if key not in dev.targets:
            dev.targets[key] = RenderTarget(dev.ctx, w, h, samples, fmt)
        return dev.targets[key]

    def _texture(self, dev: _Device, effect: Effect, scene: Scene) -> _Uploaded:
        paths = effect.source_paths(scene)
        key = (effect.name, _file_key(paths), scene.sampler.mipmap != "none")
        if key not in dev.textures:
            source = effect.load(scene)      # only now is any file of this effect opened
            limit = dev.ctx.limits.maxImageDimension2D
            h, w = source.layers[0].shape[:2]
            if max(w, h) > limit:
                raise UserError(f"{source.paths[0]}: {w}x{h} exceeds the device limit {limit}")
            layers = [_rgba(layer) if layer.ndim == 3 else layer for layer in source.layers]
            image = upload_texture(dev.ctx, layers, source.format, mipmaps=source.mipmaps, cube=source.cube)
            dev.textures[key] = _Uploaded(image, source)
            self.counters["textures_uploaded"] += 1
        return dev.textures[key]

    def _sampler(self, dev: _Device, effect: Effect, scene: Scene) -> Sampler:
        s = scene.sampler
        if effect.name == "envmap":
            settings, cube = SamplerSettings("linear", "linear", "clamp", 1.0), True
        elif effect.name == "displacement":
            settings, cube = SamplerSettings("linear", "none", "clamp", 1.0), False
        else:
            settings, cube = SamplerSettings(s.filter, s.mipmap, s.wrap, s.anisotropy), False
        key = (settings, cube)
        if key not in dev.samplers:
            dev.samplers[key] = Sampler(dev.ctx, settings, cube=cube)
        return dev.samplers[key]

    def _descriptor_set(self, dev: _Device, plan: Plan, textures: dict, samplers: dict) -> DescriptorSet:
        key = (plan.bindings, tuple((b, id(textures[b].image), id(samplers[b])) for b in sorted(textures)))
        if key not in dev.sets:
            ds = DescriptorSet(dev.ctx, self._set_layout(dev, plan))
            ds.write((dev.ubo.buffer, dev.ubo.size),
                     {b: (textures[b].image.view, samplers[b].sampler) for b in textures})
            dev.sets[key] = ds
        return dev.sets[key]

    @staticmethod
    def _set_layout(dev: _Device, plan: Plan) -> DescriptorLayout:
        if plan.bindings not in dev.layouts:
            dev.layouts[plan.bindings] = DescriptorLayout(dev.ctx, plan.bindings)
        return dev.layouts[plan.bindings]

    def _pipeline(self, dev: _Device, plan: Plan, target: RenderTarget, *, wireframe: bool) -> GraphicsPipeline:
        key = ("die", plan.shaders, plan.specialization, plan.bindings, plan.vertex_layout, target.format,
               target.samples, wireframe)
        if key not in dev.pipelines:
            shaders = []
            for stage, src, defs in plan.shaders:
                if wireframe and stage == "fragment":
                    src, defs = "wire.frag", tuple(d for d in defs if d[0] == "NORMALMAP")
                shaders.append((stage, self.shaders.get(src, dict(defs))))
            spec = PipelineSpec(tuple(shaders), plan.vertex_layout, 3 if plan.tessellated else 0,
                                wireframe=wireframe, depth_bias=wireframe, depth_write=not wireframe,
                                specialization=plan.specialization)
            dev.pipelines[key] = GraphicsPipeline(dev.ctx, spec, self._set_layout(dev, plan).layout,
                                                  target.render_pass, target.samples)
            self.counters["pipelines_created"] += 1
        return dev.pipelines[key]

    def _background_pipeline(self, dev: _Device, plan: Plan, target: RenderTarget) -> GraphicsPipeline:
        key = ("background", plan.bindings, target.format, target.samples)
        if key not in dev.pipelines:
            spec = PipelineSpec((("vertex", self.shaders.get("background.vert", {})),
                                 ("fragment", self.shaders.get("background.frag", {}))), None,
                                cull_back=False, depth_test=False, depth_write=False)
            dev.pipelines[key] = GraphicsPipeline(dev.ctx, spec, self._set_layout(dev, plan).layout,
                                                  target.render_pass, target.samples)
            self.counters["pipelines_created"] += 1
        return dev.pipelines[key]

    def _mesh(self, scene: Scene) -> Mesh:
        if scene.mesh == "d20":
            key = ("d20",)
        else:
            path = scene.resolve(scene.mesh)
            key = _file_key([path])
        if key not in self._meshes:
            self._meshes[key] = d20() if scene.mesh == "d20" else read_obj(scene.resolve(scene.mesh))
        return self._meshes[key]

    def _mesh_buffer(self, dev: _Device, mesh: Mesh, tangents: bool) -> tuple[Buffer, int]:
        key = (id(mesh), tangents)
        if key not in dev.meshes:
            data = mesh.vertex_data(tangents)
            buf = Buffer(dev.ctx, data.nbytes, vk.VK_BUFFER_USAGE_VERTEX_BUFFER_BIT)
            buf.write(data)
            dev.meshes[key] = (buf, len(data))
        return dev.meshes[key]


def _rgba(layer: np.ndarray) -> np.ndarray:
    return layer if layer.shape[2] == 4 else np.concatenate(
        [layer, np.full(layer.shape[:2] + (1,), 255, layer.dtype)], axis=2)

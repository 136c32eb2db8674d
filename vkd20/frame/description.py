"""A frame, described without an API: what the Vulkan renderer and its GL twin both draw.

    planner = FramePlanner()
    frame = planner.prepare(scene, max_level=64.0, vertex_cap=LAVAPIPE_TES_VERTICES)

From a scene: the plan (stages, variants, bindings, vertex layout), the scene and matrices in GPU units
(relative to the eye, in mesh sizes: vkd20/scene/world.py) beside the world's matrices, the fixed tessellation
levels, the mesh (refined into patches) and its patch info, the predicted tessellation work
per patch, the patch classes and draw lists (vkd20/relief/drawlists.py), and the warnings. The back ends only
turn it into API calls (vkd20/renderer/, vkd20/gl/renderer.py) and cache their own device objects by
the keys it carries (`mesh_key`, `patch_info_key`). CPU meshes are cached here, a few at a time.
"""

from __future__ import annotations

import dataclasses
import time
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from vkd20 import limits
from vkd20.assets.files import file_key
from vkd20.colour import srgb_decode
from vkd20.effects import Effect, unused_keys
from vkd20.errors import UserError
from vkd20.frame.cache import Cache
from vkd20.frame.plan import Plan, make_plan, respecialized
from vkd20.model.loaders import read_mesh
from vkd20.model.materials import applied
from vkd20.model.mesh import Mesh, d20, placement, refine
from vkd20.model.normals import shading_normals
from vkd20.model.up import made_y_up
from vkd20.relief import drawlists
from vkd20.relief.adaptive import PatchGeometry
from vkd20.relief.drawlists import DrawLists
from vkd20.scene.camera import effective_up
from vkd20.scene.framing import model_scene
from vkd20.scene.schema import AUTO_EFFECTS, Scene
from vkd20.scene.world import GpuWorld, to_gpu, world_matrices
from vkd20.textures import derived

DEFAULT_SCENE = Scene()     # what a scene key left alone is: a mesh's material fills those (vkd20/model/materials.py)


def names_other_version(key, stamp: tuple) -> bool:
    """Whether a cache key holds a file stamp (path, mtime, size) of stamp's path but not stamp itself."""
    if isinstance(key, tuple):
        if len(key) == 3 and key[0] == stamp[0] and isinstance(key[1], int | None):
            return key != stamp
        return any(names_other_version(k, stamp) for k in key)
    return False


def timed(phases: Counter, phase: str, create: Callable) -> Callable:
    """create, with its time added to phases[phase] (ms): one-time work a frame paid for (the sidecar's
    timings, `render --profile`)."""
    def run():
        t = time.perf_counter()
        try:
            return create()
        finally:
            phases[phase] += (time.perf_counter() - t) * 1e3
    return run


def clear_color(scene: Scene) -> tuple[float, float, float, float]:
    """The linear RGBA the die is drawn over: the scene's sRGB background colour, or transparent black
    where a named background (an effect's, e.g. the environment) is drawn instead."""
    if isinstance(scene.background, str):
        return (0.0, 0.0, 0.0, 0.0)
    lin = srgb_decode(np.asarray(scene.background))
    return (float(lin[0]), float(lin[1]), float(lin[2]), 0.0)


@dataclass
class Frame:
    scene: Scene                            # as the user gave it (the sidecar's)
    gpu: GpuWorld                           # the scene and matrices in GPU units: what every stage reads
    plan: Plan
    matrices: dict[str, np.ndarray]         # in world units (the sidecar's: clip = P V [world point, 1])
    levels: tuple[float, float]             # the fixed inner/outer levels (clamped), or (1, 1)
    mesh_key: tuple
    mesh: Mesh
    patch_info_key: tuple | None = None
    patch_info: np.ndarray | None = None    # (3F, 4) per vertex, where a mode needs it
    owner: Effect | None = None             # the effect that tessellates
    work: tuple[np.ndarray, np.ndarray] | None = None   # predicted triangles, TES vertices per patch
    draws: DrawLists | None = None          # None: one plain draw of the whole stream
    warnings: list[str] = field(default_factory=list)
    files: dict[str, tuple] = field(default_factory=dict)   # effect -> file_key of its source files
    # A mesh of several materials: one frame per part (Mesh.parts), each with its own scene, plan, textures,
    # uniforms and vertex stream, in draw order (draw_order); this frame is the first part's. [] for one material.
    parts: list[Frame] = field(default_factory=list)
    part: int | None = None                 # which part of the mesh this frame draws (None: all of it)

    def draw_parts(self) -> list[Frame]:
        """The frames a back end draws, in order, into one render pass: the parts, or this frame alone."""
        return self.parts or [self]

    def texture_key(self, effect: Effect) -> tuple:
        return texture_key(effect, self.scene, self.gpu.scene, self.files[effect.name])

    @property
    def vertex_key(self) -> tuple:
        """What decides the vertex stream: the mesh, which attributes it carries (vertex_data's), and the patch
        info's own key."""
        needs = self.plan.vertex_needs
        return (self.mesh_key, self.plan.needs_tangents, self.patch_info_key, "colors" in needs, "jacobian" in needs)

    def vertex_data(self) -> np.ndarray:
        needs = self.plan.vertex_needs
        return self.mesh.vertex_data(self.plan.needs_tangents, self.patch_info, "jacobian" in needs, "colors" in needs)

    def tessellation(self) -> dict | None:
        """The sidecar's "tessellation" entry (None without tessellation)."""
        if self.owner is None:
            return None
        per_draw = self.draws.relief[0][1] // 3 if self.draws.relief else 0
        out = self.owner.tessellation.describe(self.scene, self.levels, self.mesh.face_count, self.draws.triangles,
                                               self.draws.tes_vertices, per_draw)
        return {**out, "classes": self.draws.describe()}


def texture_key(effect: Effect, scene: Scene, gpu_scene: Scene, files: tuple) -> tuple:
    """What decides an effect's uploaded texels: its files (file_key, as they are now), mips, the variant."""
    return ("image", effect.name, files, scene.sampler.for_map(effect.name).mipmap != "none",
            effect.texture_variant(gpu_scene))


def part_plans(scenes: list[Scene], extra_features: frozenset[str] = frozenset()) -> list[Plan]:
    """The plan of each part's scene, all with the features any of them needs (one device draws them all)."""
    plans = [make_plan(s, extra_features) for s in scenes]
    features = frozenset().union(*(p.features for p in plans))
    return [p if p.features == features else make_plan(s, features) for s, p in zip(scenes, plans, strict=True)]


def draw_order(frames: list[Frame]) -> list[Frame]:
    """The parts' draw order: the opaque (and MASK) parts in file order, then the BLEND parts far to near by
    the view depth of their vertices' mean, so each is blended over what lies behind it, as the Khronos
    Sample Viewer sorts its transparent primitives (per primitive, not per triangle: a part that overlaps
    itself is blended in its file order)."""
    def depth(f: Frame) -> float:
        m = f.gpu.matrices
        centre = np.append(f.mesh.positions.mean(axis=0), 1.0)
        return float((m["view"] @ m["model"] @ centre)[2])     # eye space looks down -z: far is most negative

    opaque = [f for f in frames if not f.plan.blend]
    return opaque + sorted((f for f in frames if f.plan.blend), key=depth)


def joined_draw_lists(parts: list[Frame]) -> tuple[np.ndarray | None, list[int]]:
    """The parts' draw lists' indices in one array for the frame's one index buffer (None: no part has
    any), and each part's first index in it."""
    lists = [f.draws.indices for f in parts if f.draws is not None]
    bases = np.cumsum([0] + [len(f.draws.indices) if f.draws is not None else 0 for f in parts[:-1]]).tolist()
    return (lists[0] if len(lists) == 1 else np.concatenate(lists)) if lists else None, bases


def cpu_bytes(value) -> int:
    """Bytes of what the planner keeps: arrays, meshes (their vertex attributes) and whatever says its nbytes
    (PatchGeometry, a relief mesh's ReliefPatches)."""
    if isinstance(value, np.ndarray):
        return value.nbytes
    if isinstance(value, Mesh):
        return sum(a.nbytes for a in (value.positions, value.normals, value.uvs, value.jacobian, value.colors)
                   if a is not None)
    return int(getattr(value, "nbytes", 0))


FRAMING_POSES = 9       # poses sampled across an animation run to frame it once
MAX_FRAMINGS = 8


class FramePlanner:
    """Scene -> Frame, with the CPU meshes (parsed, refined, patch info) kept for the next frame."""

    def __init__(self):
        self.meshes: Cache = Cache("CPU meshes", max_items=limits.MAX_CPU_MESHES, max_cost=limits.CPU_MESH_BUDGET,
                                   cost=cpu_bytes, close=lambda m: None)
        self.phases: Counter = Counter()      # one-time work (ms) the last frame paid for: see timed()
        self._own_scene_phases: Counter = Counter()    # own_scene's (the model's parse), for the next prepare
        self._framings: dict[tuple, Mesh] = {}         # an animation run's placement over its poses (bounded)

    def timed(self, phase: str, create: Callable):
        return timed(self.phases, phase, create)

    def prepare(self, scene: Scene, *, max_level: float, vertex_cap: int | None = None,
                plan: Plan | None = None, on_stale: Callable[[Callable], None] = lambda stale: None,
                on_plan: Callable[[Plan, Scene, Scene, dict], None] = lambda plan, scene, gpu_scene, files: None,
                parts: list[tuple[Scene, Plan]] | None = None) -> Frame:
        """vertex_cap: at most this many evaluated vertices per tessellated draw (lavapipe's limit); plan:
        the scene's, if the caller made it already; on_stale(predicate): a mesh file changed, drop whatever
        the back end made from its old version; on_plan(plan, scene, gpu scene, files): the plan, the scenes
        and the effects' file keys (Frame.files) are final, before the patch info and the per-view
        prediction (a back end starts what needs only them: vkd20/gpu/warmup.py, vkd20/gl/textures.py);
        called once per part. parts: (scene, plan) per part of a mesh of several materials (frame_scenes,
        part_plans); without them every part gets this scene, each with its own material."""
        self.phases, self._own_scene_phases = self._own_scene_phases, Counter()   # a model's parse is this frame's
        self.meshes.begin_frame()
        _, file_mesh = self._file_mesh(scene, on_stale)
        if not file_mesh.parts:
            return self._prepare_part(scene, plan, None, max_level, vertex_cap, on_stale, on_plan)
        if parts is None:
            plan = plan if plan is not None else make_plan(scene)
            parts = [(scene, plan)] * len(file_mesh.parts)
        frames = [self._prepare_part(s, p, i, max_level, vertex_cap, on_stale, on_plan)
                  for i, (s, p) in enumerate(parts)]
        frame = frames[0]
        frame.parts = draw_order(frames)
        frame.warnings = list(dict.fromkeys(w for f in frames for w in f.warnings))
        return frame

    def frame_scenes(self, scene: Scene, on_stale: Callable[[Callable], None] = lambda stale: None) -> list[Scene]:
        """own_scene() for each part of the scene's mesh: one scene for a mesh of one material (or the d20); for
        a mesh of several, one per part, whose `effects = "auto"` each part's material resolves (a part
        with a base colour texture gets `texture`, one without none), all framed alike."""
        resolved = self.own_scene(scene, on_stale)
        if scene.mesh == "d20":
            return [resolved]
        mesh = self._file_mesh(scene, on_stale)[1]
        if not mesh.parts:
            return [resolved]
        if scene.effects != (AUTO_EFFECTS,):
            return [resolved] * len(mesh.parts)
        framing = self.framing_mesh(scene, on_stale)        # every part framed as the whole
        return [model_scene(scene, framing, part.material) for part in mesh.parts]

    def _prepare_part(self, scene: Scene, plan: Plan | None, part: int | None, max_level: float,
                      vertex_cap: int | None, on_stale, on_plan) -> Frame:
        plan = plan if plan is not None else make_plan(scene)
        owner = next((e for e in plan.active if e.tessellation), None) if plan.tessellated else None
        warnings: list[str] = list(unused_keys(scene))
        up, fell_back = effective_up(scene.camera)
        if fell_back:
            warnings.append(f"camera.up is parallel to the viewing direction: the view uses up = {list(up)} "
                            "(the limit of an orbit at azimuth 0)")
        levels = owner.tessellation.levels(scene, max_level, warnings) if owner else (1.0, 1.0)
        mesh_key, mesh = self._mesh(scene, owner, on_stale, part)
        with_material = applied(scene, mesh.material, DEFAULT_SCENE, warnings)   # an MTL's or glTF's own
        if scene.camera.gltf != "":                  # (the file's cameras listed, one of them picked)
            from vkd20.model.gltf.nodes import CAMERAS_HINT

            warnings[:] = [w for w in warnings if not w.endswith(CAMERAS_HINT)]
        if with_material is not scene:
            scene, plan = with_material, make_plan(with_material, plan.features)
        gpu = to_gpu(scene, mesh, warnings)
        plan = respecialized(plan, gpu.scene, len(gpu.lights))     # constants that are lengths, in mesh sizes
        files = {e.name: file_key(e.source_paths(scene)) for e in plan.active}
        on_plan(plan, scene, gpu.scene, files)
        builder = next((e for e in plan.active if e.build_mesh is not None), None)
        draws = None
        if builder is not None:                    # a mesh made for this frame's view (a relief mesh)
            mesh_key, mesh, draws = builder.build_mesh(gpu.scene, mesh, mesh_key, gpu.matrices,
                                                       lambda key, create: self.meshes.get(key, self.timed(
                                                           f"{builder.name} mesh", create)))
        if scene.material.vertex_colors and ("colors" not in plan.vertex_needs or builder is not None):
            warnings.append("material.vertex_colors: vertex colours are not drawn with tessellated displacement "
                            "or the relief mesh: the material's base colour is used")
        frame = Frame(scene, gpu, plan, world_matrices(scene), levels, mesh_key, mesh, owner=owner,
                      warnings=warnings, files=files, part=part)
        frame.draws = draws
        if plan.needs_patch_info:
            frame.patch_info_key, frame.patch_info = self._patch_info(frame)
        if owner is not None:
            self._draw_lists(frame, max_level, vertex_cap)
        return frame

    def own_scene(self, scene: Scene, on_stale: Callable[[Callable], None] = lambda stale: None) -> Scene:
        """A model's scene with its `effects = "auto"` and `camera.fit` resolved from its mesh (vkd20/scene/framing.py),
        before anything is planned from it; other scenes as they are. on_stale as for prepare()."""
        if scene.effects != (AUTO_EFFECTS,) and not scene.camera.fit and scene.camera.gltf == "":
            return scene
        self.phases = self._own_scene_phases = Counter()        # prepare() carries them into the frame's
        return model_scene(scene, self.framing_mesh(scene, on_stale))

    def framing_mesh(self, scene: Scene, on_stale=lambda stale: None) -> Mesh:
        """The mesh a model's camera is fitted to: the scene's own pose for a still; for an animation run
        (animation.span), one placement over the poses sampled across the run (FRAMING_POSES times), so every
        frame of it, and every part, is framed by one camera."""
        anim = scene.animation
        if anim.name == "" or not anim.span:
            return self._file_mesh(scene, on_stale)[1]
        rest_key, rest = self._file_mesh(dataclasses.replace(scene, animation=type(anim)()), on_stale)
        key = (*rest_key, ("framing", anim.name, anim.span, scene.model.up))
        if key not in self._framings:
            points = []
            for t in np.linspace(anim.span[0], anim.span[1], FRAMING_POSES):
                posed = self._file_mesh(dataclasses.replace(scene, animation=type(anim)(anim.name, float(t))),
                                        on_stale)[1]
                points.append(posed.world_positions())
            origin, unit = placement(Path(scene.mesh), np.concatenate(points))
            while len(self._framings) >= MAX_FRAMINGS:
                self._framings.pop(next(iter(self._framings)))
            self._framings[key] = dataclasses.replace(rest, origin=origin, unit=unit)
        return self._framings[key]

    def _file_mesh(self, scene: Scene, on_stale) -> tuple[tuple, Mesh]:
        """The scene's mesh as its file has it (parsed, not refined or re-normalled), cached by the file's stamp."""
        if scene.mesh == "d20":
            return ("d20",), self.meshes.get(("d20",), self.timed("mesh", d20))
        path = scene.resolve(scene.mesh)
        stamp, anim, up = file_key([path]), scene.animation, scene.model.up
        key = stamp if anim.name == "" else (*stamp, ("pose", anim.name, float(anim.time)))   # one mesh per pose
        key = key if up == "+Y" else (*key, ("up", up))
        # The file changed on disk: whatever was made from its old version (parsed, refined, patch
        # info, vertex buffers) can never be asked for again.
        if key not in self.meshes:           # a new stamp (or pose) makes a new key
            stale = lambda k: names_other_version(k, stamp[0])  # noqa: E731
            self.meshes.discard(stale)
            on_stale(stale)
        return key, self.meshes.get(key, self.timed("mesh", lambda: made_y_up(read_mesh(path, anim.name, anim.time),
                                                                              up)))

    def _mesh(self, scene: Scene, owner: Effect | None, on_stale, part: int | None = None) -> tuple[tuple, Mesh]:
        key, mesh = self._file_mesh(scene, on_stale)
        # The d20 is flat at the default crease (its faces meet at 41.8 degrees): nothing to compute.
        if not (scene.mesh == "d20" and scene.normals in ("auto", "flat")):
            base, key = mesh, (*key, "normals", scene.normals, scene.crease_angle)
            mesh = self.meshes.get(key, self.timed("mesh", lambda: shading_normals(base, scene.normals,
                                                                                   scene.crease_angle)))
        if part is not None:       # smooth normals are the whole model's: its parts are cut after them
            whole, key = mesh, (*key, "part", part)
            mesh = self.meshes.get(key, self.timed("mesh", lambda: whole.part(part)))
        k = owner.tessellation.subdivide(scene) if owner else 1
        if k > 1:
            if mesh.face_count * k * k > limits.MAX_PATCHES:
                raise UserError(f"{owner.name}.subdivide = {k} makes {mesh.face_count * k * k:,} patches of "
                                f"{mesh.face_count:,} triangles, above the budget of {limits.MAX_PATCHES:,}: lower it"
                                + ("" if scene.mesh == "d20" else
                                   f" (the default {owner.name} engraves the d20's numbers; for your own model "
                                   f"leave it out: --effects texture,envmap, or set {owner.name}.subdivide = 1)"))
            key, base = (*key, "refined", k), mesh
            mesh = self.meshes.get(key, self.timed("mesh", lambda: refine(base, k)))
        return key, mesh

    def _patch_info(self, frame: Frame):
        """The per-patch vertex stream of the effect that asks for one (cached with the mesh and its files)."""
        scene = frame.gpu.scene
        (effect,) = [e for e in frame.plan.active if "patch_info" in e.mode(scene).needs]
        key = ("patch_info", effect.name, frame.mesh_key, frame.files[effect.name], effect.texture_variant(scene))
        return key, self.meshes.get(key, self.timed("mesh", lambda: derived.patch_info(effect, scene, frame.mesh)))

    def _draw_lists(self, frame: Frame, max_level: float, vertex_cap: int | None) -> None:
        tess, scene = frame.owner.tessellation, frame.gpu.scene
        geometry = (self.meshes.get(("geometry", frame.mesh_key), self.timed("mesh", lambda: PatchGeometry(
            frame.mesh.positions, frame.mesh.normals))) if frame.patch_info is not None else None)
        frame.work = tess.work(scene, frame.mesh, frame.levels, frame.patch_info, frame.gpu.matrices, max_level,
                               limits.MAX_TESS_TRIANGLES, geometry)
        tris, verts = frame.work
        hybrid = frame.plan.flat_shaders is not None
        cls = drawlists.classify(frame.patch_info, tris, hybrid,
                                 geometry.flagged(frame.patch_info).index if geometry is not None else None)
        per_draw = min(tess.patches_per_draw(scene), frame.mesh.face_count)
        frame.draws = drawlists.build(cls, tris, verts, per_draw, vertex_cap)
        if frame.draws.split:
            frame.warnings.append(
                f"{frame.owner.name}.patches_per_draw = {per_draw} would evaluate more than {vertex_cap} "
                f"vertices in one draw, which lavapipe renders wrongly; split into {len(frame.draws.relief)} "
                "draws")

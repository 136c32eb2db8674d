"""One module per technique. Each declares, in its `EFFECT`, everything the technique adds to a frame, and
the rest of the renderer is derived from these declarations (no effect is named in scene/schema.py, frame/plan.py,
frame/spirv.py or renderer/):

- scene keys: `keys` (shared tables, e.g. "textures.albedo" or "material.reflectivity", with default and
  check) and `section` (a table of its own, named after the effect, e.g. [displacement]);
  `background` (a background value it provides, e.g. "environment"); `default_on` (in the `full` preset);
- shaders: `modes` (every combination of per-stage defines it can ask for, which is what `make spv`
  compiles) and `mode(scene)` (the one a scene asks for); a mode also says what it needs in the vertex
  stream ("tangents", "patch_info") and whether it brings the tessellation stages;
- `specialization(scene)`: specialization constants per stage, for values that steer loops and branches;
- `binding`: its descriptor (binding number, GLSL name, stages), checked against the SPIR-V reflection;
- `load(scene)`: the texels it uploads and their format (sRGB or linear) and mips; `texture_variant`: what
  besides the files decides them (cache key); `sampler(scene)`: how they are read (default: [sampler]);
- `uniforms`: the members of the Frame uniform block it fills (the block is declared once, in
  shaders/glsl/frame.glsl and vkd20/frame_uniforms.FIELDS, and checked against the SPIR-V reflection);
- `check(scene, origin)`: rules across its own keys (one-line UserError); `unused(scene)`: the keys a scene
  sets that the effect's current mode ignores (a warning each, on stderr and in the sidecar);
- `features(scene)`: device features it needs; `patch_info(scene, mesh)`: per-vertex data for "patch_info";
  `tessellation`: how its patches are refined, counted, budgeted and split into draws.

A new technique is one module here (found by `registry()`), its shader code, a preset, tests and a golden.
"""

from __future__ import annotations

import dataclasses
import functools
import importlib
import itertools
import pkgutil
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

from vkd20.gpu.spec import BindingSpec, TextureSource

if TYPE_CHECKING:
    from vkd20.scene.schema import Scene

STAGES = ("vertex", "tessellation_control", "tessellation_evaluation", "fragment")
SOURCES = {"vertex": "d20.vert", "tessellation_control": "d20.tesc", "tessellation_evaluation": "d20.tese",
           "fragment": "d20.frag"}       # the die's GLSL file per stage (shaders/glsl/)
# What the vertex stream can carry beyond position, normal, uv: the define that declares the attribute
# and its varyings, and the stages that see it.
STREAM = {"tangents": ("TANGENTS", STAGES), "patch_info": ("PATCH_INFO", ("vertex",)),
          "jacobian": ("MESH_JACOBIAN", ("vertex",)), "colors": ("VERTEX_COLOR", ("vertex", "fragment"))}

Defines = tuple[tuple[str, str], ...]    # sorted (name, value) pairs


@dataclass(frozen=True)
class Mode:
    """One way an effect compiles: defines per stage, what it needs in the vertex stream, and whether it
    brings the two tessellation stages. A mode that tessellates may name a `flat` mode: how the patches
    that need no tessellation are drawn instead, by a plain vertex + fragment pipeline over the same
    vertex stream (vkd20/relief/drawlists.py)."""

    defines: tuple[tuple[str, Defines], ...] = ()
    needs: frozenset[str] = frozenset()
    tessellates: bool = False
    flat: Mode | None = None

    @staticmethod
    def of(defines: dict[str, tuple[str, ...] | dict[str, str]], needs=(), tessellates: bool = False,
           flat: Mode | None = None) -> Mode:
        norm = []
        for stage, names in defines.items():
            pairs = names.items() if isinstance(names, dict) else ((n, "1") for n in names)
            norm.append((stage, tuple(sorted(pairs))))
        return Mode(tuple(norm), frozenset(needs), tessellates, flat)

    def stage(self, stage: str) -> Defines:
        return dict(self.defines).get(stage, ())


# A model's vertex colours (glTF COLOR_0, scene key material.vertex_colors): no effect's, the plan adds this
# mode to any frame without tessellation (vkd20/frame/plan.py; the variants: vkd20/frame/spirv.py).
VERTEX_COLORS = Mode.of({}, needs=("colors",))


Check = Callable[[str, Any], Any]


@dataclass(frozen=True)
class Tessellation:
    """How the renderer draws the patches of an effect whose mode tessellates (names in its own keys)."""

    subdivide: Callable[[Scene], int]                  # k: each triangle into k x k patches first
    levels: Callable[..., tuple[float, float]]         # (scene, max level, warnings) -> fixed inner, outer
    work: Callable[..., tuple]                         # (scene, mesh, levels, patch info, matrices, max level,
                                                       #  triangle budget, geometry) -> (triangles, TES
                                                       #  vertices) per patch; geometry: PatchGeometry
    patches_per_draw: Callable[[Scene], int]
    describe: Callable[..., dict]                      # the sidecar's "tessellation" entry


@dataclass(frozen=True)
class Effect:
    name: str
    order: int                                   # pipeline order: the fragment code runs in this order
    binding: BindingSpec
    modes: tuple[Mode, ...]
    mode: Callable[[Scene], Mode]
    load: Callable[[Scene], TextureSource]
    source_paths: Callable[[Scene], tuple[Path, ...]]
    keys: dict[str, tuple[Any, Check]] = field(default_factory=dict)     # "table.key": (default, check)
    section: tuple[type, dict[str, Check]] | None = None                 # its own table: dataclass, checks
    # Keys of its own table that are lengths in world units: divided by the mesh's size before they reach
    # the GPU, the mesh's own units (vkd20/scene/world.py).
    lengths: tuple[str, ...] = ()
    excludes: tuple[str, ...] = ()           # effects that cannot be on with it (no variants compiled)
    # it marches rays from the eye point or sizes its work by the distance to it: refused with an orthographic
    # camera (camera.projection)
    perspective_only: bool = False
    requires: tuple[str, ...] = ()           # effects that must be on with it (ibl lights pbr's BRDF)
    # Builds the frame's mesh from the scene's, per frame (a relief mesh displaced on the CPU, its level of
    # detail chosen from the view): (scene in GPU units, mesh, mesh key, GPU matrices, get(key, create))
    # -> (key, mesh, DrawLists of its plain draw); get is the frame planner's bounded cache of CPU meshes.
    build_mesh: Callable | None = None
    background: str | None = None
    default_on: bool = False
    features: Callable[[Scene], frozenset[str]] = lambda scene: frozenset()
    specialization: Callable[[Scene], tuple[tuple[str, tuple[tuple[int, str, float], ...]], ...]] = (
        lambda scene: ())
    texture_variant: Callable[[Scene], tuple] = lambda scene: ()
    sampler: Callable[[Scene], tuple] | None = None
    patch_info: Callable | None = None      # (scene, mesh) -> per-vertex (3F, 4) floats, for "patch_info"
    tessellation: Tessellation | None = None  # with a mode that tessellates
    check: Callable[[Scene, str], None] | None = None   # rules across its own keys: raise UserError
    unused: Callable[[Scene], list[str]] | None = None  # keys set that its current mode ignores (warnings)
    # Members (or one component, "material.z") of the Frame uniform block this effect fills:
    # (scene, frame facts {"tess_levels", "max_level", "files"}) -> value (vkd20/frame/uniforms.py)
    uniforms: dict[str, Callable[[Scene, dict], Any]] = field(default_factory=dict)

    def sampler_settings(self, scene: Scene) -> tuple:
        """(SamplerSettings, cube) for this effect's texture."""
        if self.sampler is not None:
            return self.sampler(scene)
        from vkd20.gpu.memory import SamplerSettings

        s = scene.sampler.for_map(self.name)
        return SamplerSettings(s.filter, s.mipmap, s.wrap, s.anisotropy, s.min_filter, s.wrap_t), False

    @property
    def scene_keys(self) -> tuple[str, ...]:
        """Every scene key this effect reads: its shared keys and its own table's."""
        own = tuple(f"{self.name}.{k}" for k in self.section[1]) if self.section else ()
        return (*self.keys, *own)


@functools.cache
def registry() -> dict[str, Effect]:
    """Every module of this package that declares an EFFECT, in pipeline order."""
    effects = []
    for info in pkgutil.iter_modules(__path__):
        module = importlib.import_module(f"{__name__}.{info.name}")
        if hasattr(module, "EFFECT"):
            effects.append(module.EFFECT)
    effects.sort(key=lambda e: e.order)
    return {e.name: e for e in effects}


def combine(modes: list[Mode]) -> tuple[list[str], dict[str, Defines]]:
    """(stages, defines per stage) of a frame whose effects compile in `modes`; the vertex-stream defines
    (TANGENTS, PATCH_INFO) follow from what the modes need."""
    tess = any(m.tessellates for m in modes)
    stages = [s for s in STAGES if tess or s not in ("tessellation_control", "tessellation_evaluation")]
    defines: dict[str, set[tuple[str, str]]] = {s: set() for s in stages}
    for m in modes:
        for stage, pairs in m.defines:
            if stage in defines:
                defines[stage] |= set(pairs)
        for need in m.needs:
            name, where = STREAM[need]
            for stage in where:
                if stage in defines:
                    defines[stage].add((name, "1"))
    return stages, {s: tuple(sorted(d)) for s, d in defines.items()}


def flat_modes(modes: list[Mode]) -> list[Mode] | None:
    """The modes of the plain pipeline that draws a frame's flat patches (each tessellating mode replaced
    by its `flat` mode), or None if the frame has no such pipeline."""
    if not any(m.tessellates and m.flat is not None for m in modes):
        return None
    return [m.flat if m.tessellates and m.flat is not None else m for m in modes]


def all_combinations() -> list[tuple[list[str], dict[str, Defines]]]:
    """Every (stages, defines) any scene can ask for: each subset of the effects, each in each of its modes,
    with vertex colours too where nothing tessellates, and the plain pipeline of the flat patches where a
    mode has one."""
    effects = list(registry().values())
    out = []
    for k in range(len(effects) + 1):
        for subset in itertools.combinations(effects, k):
            names = {e.name for e in subset}
            if any(x in names for e in subset for x in e.excludes):
                continue
            if any(x not in names for e in subset for x in e.requires):
                continue
            for modes in itertools.product(*(e.modes for e in subset)):
                out.append(combine(list(modes)))
                if not any(m.tessellates for m in modes):
                    out.append(combine([*modes, VERTEX_COLORS]))
                flat = flat_modes(list(modes))
                if flat is not None:
                    out.append(combine(flat))
    return out


def unused_keys(scene: Scene) -> tuple[str, ...]:
    """One line per key the scene sets (to a value other than its default) that this frame cannot use:
    a key of an effect that is not on, or one its effect's current mode ignores (`Effect.unused`). No
    effect key is a camera key, so the answer is cached per scene with its camera left out: a turntable
    or a camera path asks once."""
    return _unused_keys(dataclasses.replace(scene, camera=type(scene.camera)()))


@functools.lru_cache(maxsize=16)       # per scene (frozen, hashable)
def _unused_keys(scene: Scene) -> tuple[str, ...]:
    data = scene.as_dict()

    def value(key: str):
        table, _, name = key.partition(".")
        return data.get(table, {}).get(name)

    out = []
    for e in registry().values():
        if e.name in scene.effects:
            out += e.unused(scene) if e.unused is not None else []
            continue
        defaults = dict(e.keys)
        if e.section is not None:
            defaults |= {f"{e.name}.{f.name}": (f.default, None) for f in dataclasses.fields(e.section[0])}
        changed = [k for k, (default, _) in defaults.items() if value(k) != _plain(default)]
        if changed:
            out.append(f"{', '.join(changed)} set, but {e.name} is not among the effects: "
                       f"{'it has' if len(changed) == 1 else 'they have'} no effect on this frame")
    return tuple(out)


def _plain(v):
    return list(v) if isinstance(v, tuple) else v

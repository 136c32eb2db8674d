"""Scene -> plan: the effect set decides stages, variants, bindings, vertex layout and features.

Every fact comes from the effects' declarations (vkd20/effects/): which defines each stage compiles
with (vkd20.effects.combine, shared with `make spv`), which bindings and features, what the vertex stream
carries. An effect whose mode tessellates brings the two tessellation stages.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

from vkd20.effects import SOURCES, VERTEX_COLORS, Effect, combine, flat_modes, registry
from vkd20.gpu.pipeline import VertexLayout
from vkd20.gpu.spec import BindingSpec
from vkd20.gpu.vk import vk
from vkd20.scene.schema import Scene

BASE_FEATURES = frozenset({"pipelineStatisticsQuery"})   # every frame reports pipeline statistics
# Optional vertex attributes after position (0), normal (1), uv (2): location, components, name.
EXTRA_ATTRIBUTES = ((3, 4, "tangents"), (4, 4, "patch_info"), (5, 4, "jacobian"), (6, 4, "jacobian"),
                    (7, 4, "colors"))


@dataclass(frozen=True)
class Plan:
    effects: tuple[str, ...]
    shaders: tuple[tuple[str, str, tuple[tuple[str, str], ...]], ...]   # (stage, source, defines)
    bindings: tuple[BindingSpec, ...]
    features: frozenset[str]
    vertex_layout: VertexLayout
    tessellated: bool
    background: bool          # a named background (an effect's, e.g. the environment) is drawn behind
    # Specialization constants per stage. Why not uniforms: Mesa 22.3's lavapipe "inlines" uniforms that
    # steer branches and loops by compiling a new shader at every descriptor bind, and never frees the
    # old one (measured: +0.34 MB and +9 ms per displacement frame; lvp_execute.c update_inline_shader_state).
    specialization: tuple[tuple[str, tuple[tuple[int, str, float], ...]], ...] = ()
    vertex_needs: frozenset[str] = frozenset()
    # The plain pipeline (vertex + fragment) that draws the patches needing no tessellation, over the same
    # vertex stream and descriptor set; None where every patch is tessellated (vkd20/relief/drawlists.py).
    flat_shaders: tuple[tuple[str, str, tuple[tuple[str, str], ...]], ...] | None = None
    reversed_depth: bool = True     # camera.depth: the depth test's direction and the depth clear value
    double_sided: bool = False      # material.double_sided: the die's pipelines cull no face
    # material.alpha_blend (glTF's BLEND): colour blended over what is behind ("over", in linear light), no
    # depth written, drawn after the opaque parts (vkd20/frame/description.py::draw_order)
    blend: bool = False

    @property
    def stages(self) -> list[str]:
        return [s for s, _, _ in self.shaders]

    @property
    def needs_tangents(self) -> bool:
        return "tangents" in self.vertex_needs

    @property
    def needs_patch_info(self) -> bool:
        return "patch_info" in self.vertex_needs

    @property
    def active(self) -> list[Effect]:
        reg = registry()
        return [reg[e] for e in self.effects]


def make_plan(scene: Scene, extra_features: frozenset[str] = frozenset()) -> Plan:
    reg = registry()
    on = [reg[e] for e in scene.effects]
    features = set(BASE_FEATURES) | set(extra_features)
    for e in on:
        features |= e.features(scene)
    modes = [e.mode(scene) for e in on]
    if scene.material.vertex_colors and not any(m.tessellates for m in modes):
        modes.append(VERTEX_COLORS)          # (with tessellation they are not drawn: FramePlanner warns)
    stages, defines = combine(modes)
    tess = "tessellation_control" in stages
    shaders = tuple((s, SOURCES[s], defines[s]) for s in stages)
    bindings = (BindingSpec(0, "Frame", "uniform", tuple(stages)), *(e.binding for e in on))
    needs = frozenset().union(*(m.needs for m in modes))
    f32 = 4
    attrs = [(0, vk.VK_FORMAT_R32G32B32_SFLOAT, 0), (1, vk.VK_FORMAT_R32G32B32_SFLOAT, 3 * f32),
             (2, vk.VK_FORMAT_R32G32_SFLOAT, 6 * f32)]
    offset = 8
    for location, size, name in EXTRA_ATTRIBUTES:
        if name in needs:
            attrs.append((location, vk.VK_FORMAT_R32G32B32A32_SFLOAT, offset * f32))
            offset += size
    layout = VertexLayout(stride=offset * f32, attributes=tuple(attrs))
    special = _merged([*(item for e in on for item in e.specialization(scene)), material_constants(scene)])
    flat = flat_modes(modes)
    flat_shaders = None
    if flat is not None:
        flat_stages, flat_defines = combine(flat)
        flat_shaders = tuple((s, SOURCES[s], flat_defines[s]) for s in flat_stages)
    return Plan(tuple(scene.effects), shaders, bindings, frozenset(features), layout, tess,
                isinstance(scene.background, str), special, needs, flat_shaders, scene.camera.depth == "reversed",
                bool(scene.material.double_sided), bool(scene.material.alpha_blend))


def respecialized(plan: Plan, scene: Scene, lights: int = 0) -> Plan:
    """The plan with its specialization constants taken from `scene`: the frame's scene in GPU units,
    whose lengths (parallax.scale) are in mesh sizes (vkd20/scene/world.py); lights: how many of the model's
    punctual lights pbr draws (GpuWorld.lights)."""
    special = _merged([*(item for e in plan.active for item in e.specialization(scene)),
                       material_constants(scene, lights)])
    return plan if special == plan.specialization else dataclasses.replace(plan, specialization=special)


def material_constants(scene: Scene, lights: int = 0) -> tuple:
    """d20.frag's constants of the material's glTF switches: double-sided (30), the MASK cutoff (31), BLEND
    (32: the fragment's alpha written, for the blend state to use), and the number of the file's punctual
    lights (33: the bound of pbr's light loop; a constant, as every loop bound here is (see Plan), so that a
    model without lights compiles no loop at all)."""
    m = scene.material
    return ("fragment", ((30, "i", int(bool(m.double_sided))), (31, "f", float(m.alpha_cutoff)),
                         (32, "i", int(bool(m.alpha_blend))), (33, "i", int(lights))))


def _merged(items) -> tuple:
    """One (stage, constants) entry per stage: two effects may both set constants of the fragment stage
    (parallax's and the normal map's), each under its own constant_id."""
    stages: dict[str, list] = {}
    for stage, constants in items:
        stages.setdefault(stage, []).extend(constants)
    ids = [(s, cid) for s, constants in stages.items() for cid, _, _ in constants]
    assert len(ids) == len(set(ids)), f"two effects set the same constant_id: {ids}"
    return tuple((stage, tuple(constants)) for stage, constants in stages.items())

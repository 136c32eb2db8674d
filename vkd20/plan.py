"""Scene -> plan: the one place where the effect set decides stages, variants, bindings and features."""

from __future__ import annotations

from dataclasses import dataclass

from vkd20.effects import Effect, registry
from vkd20.gpu.pipeline import BindingSpec, VertexLayout
from vkd20.gpu.vk import vk
from vkd20.scene import SPACINGS, Scene

BASE_FEATURES = frozenset({"pipelineStatisticsQuery"})   # every frame reports pipeline statistics


@dataclass(frozen=True)
class Plan:
    effects: tuple[str, ...]
    shaders: tuple[tuple[str, str, tuple[tuple[str, str], ...]], ...]   # (stage, source, defines)
    bindings: tuple[BindingSpec, ...]
    features: frozenset[str]
    vertex_layout: VertexLayout
    tessellated: bool
    background: bool
    # Specialization constants per stage. Why not uniforms: Mesa 22.3's lavapipe "inlines" uniforms that
    # steer branches and loops by compiling a new shader at every descriptor bind, and never frees the
    # old one (measured: +0.34 MB and +9 ms per displacement frame; lvp_execute.c update_inline_shader_state).
    specialization: tuple[tuple[str, tuple[tuple[int, str, float], ...]], ...] = ()

    @property
    def stages(self) -> list[str]:
        return [s for s, _, _ in self.shaders]

    @property
    def needs_tangents(self) -> bool:
        """Tangent frames are computed and uploaded for normal mapping only."""
        return "normalmap" in self.effects

    @property
    def active(self) -> list[Effect]:
        reg = registry()
        return [reg[e] for e in self.effects]


def _defines(*names: str, **values: str) -> tuple[tuple[str, str], ...]:
    return tuple(sorted([(n, "1") for n in names] + list(values.items())))


def make_plan(scene: Scene, extra_features: frozenset[str] = frozenset()) -> Plan:
    reg = registry()
    on = [reg[e] for e in scene.effects]
    names = {e.define for e in on}
    tess = "DISPLACEMENT" in names
    nm = "NORMALMAP" in names
    vert = _defines(*sorted(names & {"DISPLACEMENT", "NORMALMAP"}))
    frag = _defines(*sorted(names & {"TEXTURE", "ENVMAP", "NORMALMAP"}))
    shaders = [("vertex", "d20.vert", vert)]
    if tess:
        shaders.append(("tessellation_control", "d20.tesc", _defines(*(["NORMALMAP"] if nm else []))))
        shaders.append(("tessellation_evaluation", "d20.tese",
                        _defines(*(["NORMALMAP"] if nm else []), SPACING=SPACINGS[scene.displacement.spacing])))
    shaders.append(("fragment", "d20.frag", frag))
    ubo_stages = tuple(s for s, _, _ in shaders)
    bindings = (BindingSpec(0, "Frame", "uniform", ubo_stages), *(e.binding for e in on))
    features = set(BASE_FEATURES) | set(extra_features)
    for e in on:
        features |= e.features(scene)
    f32 = 4
    attrs = [(0, vk.VK_FORMAT_R32G32B32_SFLOAT, 0), (1, vk.VK_FORMAT_R32G32B32_SFLOAT, 3 * f32),
             (2, vk.VK_FORMAT_R32G32_SFLOAT, 6 * f32)]
    if nm:
        attrs.append((3, vk.VK_FORMAT_R32G32B32A32_SFLOAT, 8 * f32))
    layout = VertexLayout(stride=(12 if nm else 8) * f32, attributes=tuple(attrs))
    special = tuple(item for e in on for item in e.specialization(scene))
    return Plan(tuple(scene.effects), tuple(shaders), bindings, frozenset(features), layout, tess,
                scene.background == "environment", special)

"""Issue 10: the shader interface is declared once on the Python side and checked against the compiled
GLSL: glslang's reflection of every SPIR-V variant gives each sampler's binding and stage, and each Frame
member's std140 offset."""

from __future__ import annotations

import re

import pytest

from vkd20.effects import registry
from vkd20.frame import uniforms
from vkd20.frame.spirv import variant_name, variants
from vkd20.gpu.pipeline import STAGE_BITS

_LINE = re.compile(r"^(?P<name>[\w.]+): offset (?P<offset>-?\d+), type \w+, size \d+, index -?\d+, "
                   r"binding (?P<binding>-?\d+), stages (?P<stages>\d+)")


@pytest.fixture(scope="module")
def reflection(built_spirv):
    """glslang's reflection of every variant, from the one build the tests share (conftest.built_spirv)."""
    out = []
    for source, defines in variants():
        section = None
        for line in (built_spirv / f"{variant_name(source, defines)}.reflection").read_text().splitlines():
            if line.endswith("reflection:"):
                section = line[:-1]
                continue
            m = _LINE.match(line)
            if m and section in ("Uniform reflection", "Uniform block reflection"):
                out.append((source, defines, section, m["name"], int(m["offset"]), int(m["binding"]),
                            int(m["stages"]), line))
    return out


def test_every_frame_member_sits_where_the_packing_puts_it(reflection):
    members = [r for r in reflection if r[2] == "Uniform reflection" and r[3].startswith("Frame.")]
    assert len({r[3] for r in members}) >= 12
    for source, defines, _, name, offset, _, _, _ in members:
        assert uniforms.OFFSETS[name.split(".", 1)[1]] == offset, (source, defines, name)
    blocks = [r for r in reflection if r[2] == "Uniform block reflection" and r[3] == "Frame"]
    assert blocks and all(r[5] == 0 for r in blocks)
    sizes = {int(re.search(r"size (\d+)", r[7]).group(1)) for r in blocks}
    assert sizes == {uniforms.SIZE}


def test_every_sampler_is_declared_by_its_effect(reflection):
    declared, stages_of = {}, {}
    for e in registry().values():       # two effects may share a binding (displacement's map, the relief mesh's)
        if e.binding.name in declared:
            assert declared[e.binding.name].binding == e.binding.binding, e.name
        declared[e.binding.name] = e.binding
        stages_of.setdefault(e.binding.name, set()).update(e.binding.stages)
    seen = set()
    for source, defines, section, name, offset, binding, stages, _ in reflection:
        if section != "Uniform reflection" or offset != -1:
            continue                                        # block members, not samplers
        assert name in declared, (source, name)
        spec = declared[name]
        assert binding == spec.binding, (source, defines, name, binding)
        allowed = sum(STAGE_BITS[s] for s in stages_of[name])
        assert stages & ~allowed == 0, (source, name, stages, spec.stages)
        seen.add(name)
    assert seen == set(declared)                            # no declaration without a shader using it


def test_every_effect_fills_members_the_block_declares():
    from vkd20.effects import registry
    from vkd20.frame.uniforms import FIELDS

    kinds = dict(FIELDS)
    owned: dict[str, str] = {}
    for effect in registry().values():
        for key in effect.uniforms:
            name, _, comp = key.partition(".")
            assert name in kinds and kinds[name] != "mat4", key
            assert comp in ("", "x", "y", "z", "w"), key
            assert key not in owned, f"{key} filled by {owned.get(key)} and {effect.name}"
            owned[key] = effect.name

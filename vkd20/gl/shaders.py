"""The Vulkan GLSL of shaders/glsl as OpenGL 4.5 GLSL: the same files, rewritten at load.

Every difference between the two dialects that our shaders meet, in the order `to_gl` applies them:

1. `#include` (GL_GOOGLE_include_directive, resolved by glslangValidator) is inlined: GL's compiler
   takes one string per stage (the lab's glShaderSource).
2. `layout(set = 0, binding = N)`: GL has no descriptor sets; `binding = N` is the texture unit or the
   uniform-block binding point.
3. `layout(constant_id = N) const T NAME = D;` (a specialization constant, set at pipeline creation
   through VkSpecializationInfo) becomes a plain constant with the scene's value: GL compiles the
   program again instead.
4. `gl_VertexIndex` is `gl_VertexID` in GL: both include the draw's first vertex and an indexed draw's
   base vertex (GL 4.6 / ARB_shader_draw_parameters' gl_BaseVertex is what tells them apart from the
   index). The pair that differs is gl_InstanceIndex (includes firstInstance) and gl_InstanceID (does not);
   our shaders read neither.
5. The tessellation evaluation stage's winding: Vulkan's tessellation domain has its origin in the
   upper left, GL's in the lower left, so the same triangles are `cw` in Vulkan and `ccw` in GL.
6. The defines of each variant (`glslangValidator -DNAME`) become `#define` lines after `#version`.

What needs no change: `#version 450`, `layout(location = N)` on every input and output (mandatory in
Vulkan GLSL, allowed in GL 4.5), the std140 uniform block, `precise` on variables (GLSL 4.00).
"""

from __future__ import annotations

import re

from vkd20.resources import GLSL_DIR

_INCLUDE = re.compile(r'^\s*#\s*include\s+"([^"]+)"\s*$', re.MULTILINE)
_EXTENSION = re.compile(r"^\s*#\s*extension\s+GL_GOOGLE_include_directive\s*:\s*\w+\s*$", re.MULTILINE)
_SET = re.compile(r"\bset\s*=\s*\d+\s*,\s*")
_CONSTANT = re.compile(r"layout\s*\(\s*constant_id\s*=\s*(\d+)\s*\)\s*const\s+(\w+)\s+(\w+)\s*=\s*([^;]+);")


def _inline(source: str, seen: tuple[str, ...] = ()) -> str:
    def sub(m: re.Match) -> str:
        name = m.group(1)
        if name in seen:
            return ""
        return _inline((GLSL_DIR / name).read_text(), (*seen, name))

    return _INCLUDE.sub(sub, source)


def _literal(kind: str, value: float) -> str:
    if kind == "bool":
        return "true" if value else "false"
    if kind == "float":
        return repr(float(value))
    return str(int(value))


def to_gl(name: str, defines: dict[str, str], constants: dict[int, float]) -> str:
    """GL GLSL for one Vulkan variant: `defines` as for glslangValidator, `constants` the stage's
    specialization constants by constant_id."""
    text = _inline((GLSL_DIR / name).read_text(), (name,))
    text = _EXTENSION.sub("", text)
    text = _SET.sub("", text)

    def constant(m: re.Match) -> str:
        cid, kind, cname, default = int(m.group(1)), m.group(2), m.group(3), m.group(4)
        value = _literal(kind, constants[cid]) if cid in constants else default.strip()
        return f"const {kind} {cname} = {value};"

    text = _CONSTANT.sub(constant, text)
    if name.endswith(".tese"):
        text = re.sub(r"(layout\s*\(\s*triangles[^)]*)\bcw\s*\)", r"\1ccw)", text)
    lines = [f"#define {k} {v}" for k, v in sorted(defines.items())] + ["#define gl_VertexIndex gl_VertexID"]
    version, _, rest = text.partition("\n")
    if not version.startswith("#version"):
        raise ValueError(f"{name}: the first line must be #version")
    return "\n".join([version, *lines, rest])

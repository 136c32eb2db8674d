"""The hand-written port (examples/port/) as docs/porting.md quotes it: each program's numbered steps as links to
their lines, each step's diff on the one before, and the programs' lengths, all read from the files when the
docs are generated (`{{ port.lines("lab3_1_vk.py", 5) }}`), so the page cannot point at lines that moved.

A step is a comment line `# ---- N. Title ----` (or `# ---- N-M. Title`, one section for several steps) and
runs to the next such line.
"""

from __future__ import annotations

import difflib
import re
from pathlib import Path
from types import SimpleNamespace

PORT = Path(__file__).resolve().parents[2] / "examples" / "port"
LINK_BASE = "../examples/port/"          # from docs/porting.md
_STEP = re.compile(r"^# ---- (\d+)(?:-(\d+))?\. ")


def steps(program: str) -> dict[int, tuple[int, int]]:
    """{step number: (first line, last line)}, 1-based, of one program under examples/port/."""
    text = (PORT / program).read_text().splitlines()
    marks = [(i + 1, m) for i, line in enumerate(text) if (m := _STEP.match(line))]
    out = {}
    for k, (at, m) in enumerate(marks):
        end = marks[k + 1][0] - 1 if k + 1 < len(marks) else len(text)
        while end > at and not text[end - 1].strip():
            end -= 1
        first, last = int(m.group(1)), int(m.group(2) or m.group(1))
        for step in range(first, last + 1):
            out[step] = (at, end)
    return out


def lines(program: str, step: int) -> str:
    """A markdown link to the lines of `step` in `program`, or an em dash where it has no such step."""
    found = steps(program).get(step)
    if found is None:
        return "—"
    a, b = found
    return f"[{a}–{b}]({LINK_BASE}{program}#L{a}-L{b})"


def diff(a: str, b: str, context: int = 1) -> str:
    """`diff -u a b` of two files under examples/port/, as a fenced block (the files' own line numbers)."""
    old, new = ((PORT / p).read_text().splitlines() for p in (a, b))
    body = difflib.unified_diff(old, new, a, b, n=context, lineterm="")
    return "```diff\n" + "\n".join(body) + "\n```"


def length(program: str) -> int:
    return len((PORT / program).read_text().splitlines())


def preset(name: str):
    """The scene a port program draws (its numbers: `port.preset("lab3-2-envmap").material.reflectivity`)."""
    from vkd20.scene.schema import load_scene

    return load_scene(name)


def facts() -> SimpleNamespace:
    """What the docs generator offers its templates as `port`: the programs' lines, diffs and lengths, the presets
    they draw, the tessellator's counts and lavapipe's cap on TES vertices in one draw."""
    from vkd20.relief.tessellator import triangle_count, vertex_count
    from vkd20.renderer.vulkan_renderer import LAVAPIPE_TES_VERTICES

    return SimpleNamespace(lines=lines, diff=diff, length=length, steps=steps, preset=preset,
                           triangles=triangle_count, vertices=vertex_count, tes_vertex_cap=LAVAPIPE_TES_VERTICES)

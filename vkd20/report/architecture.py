"""docs/img/architecture.png: the package's stages and who imports whom, read from the source with `ast`.

Left, the stages in the order of the data flow (the foundation at the bottom, the command line at the top),
each with its modules; right, the stage-by-stage import matrix: a dot where the row's stage imports from the
column's. Every dot lies left of the diagonal because each stage imports only from the ones below it
(tests/test_layout.py holds the same order and checks it module by module)."""

from __future__ import annotations

import ast
from pathlib import Path

from vkd20.resources import PACKAGE_DIR

FOUNDATION = ("errors", "colour", "resources", "limits", "atomic", "progress", "checks")
# lowest first; "" is the package's __init__ (the public API)
STAGES = ("gpu", "model", "assets", "relief", "textures", "effects", "scene", "frame", "output", "renderer", "",
          "gl", "batch", "studies", "report", "bench", "cli", "__main__")
ROLES = {"gpu": "thin Vulkan layer", "model": "meshes, materials, normals, tangents",
         "assets": "procedural data/, image reading", "relief": "levels, counts, draw lists, CPU relief",
         "textures": "derived texels, mips, disk cache", "effects": "one module per technique",
         "scene": "keys, camera, world, framing, motion", "frame": "plan, frame, uniforms, SPIR-V, caches",
         "output": "result, sidecar, image and animation files", "renderer": "Vulkan back end",
         "": "public API (vkd20.Renderer, ...)", "gl": "the OpenGL twin",
         "batch": "many jobs on a pool or a Dask cluster", "studies": "bench --study NAME",
         "report": "figures, diagrams, docs", "bench": "bench's options", "cli": "the command line",
         "__main__": "python -m vkd20"}


def stage_of(parts: tuple[str, ...]) -> str:
    """The stage of a module given as its path parts below vkd20/ ("foundation" for the shared modules)."""
    top = parts[0].removesuffix(".py") if parts else ""
    top = "" if top == "__init__" else top
    return "foundation" if top in FOUNDATION else top


def _imported_modules(tree: ast.Module) -> list[str]:
    """vkd20 modules a source imports anywhere, except under `if TYPE_CHECKING:`."""
    skip = {id(n) for node in ast.walk(tree) if isinstance(node, ast.If) and "TYPE_CHECKING" in ast.unparse(node.test)
            for b in node.body for n in ast.walk(b)}
    out = []
    for node in ast.walk(tree):
        if id(node) in skip:
            continue
        if isinstance(node, ast.Import):
            out += [a.name for a in node.names if a.name.startswith("vkd20")]
        elif isinstance(node, ast.ImportFrom) and node.module and node.module.startswith("vkd20") and not node.level:
            # `from vkd20 import limits` names a module of the foundation, not the public API
            out += ([f"vkd20.{a.name}" for a in node.names] if node.module == "vkd20" else [node.module])
    return out


def stage_graph(package: Path = PACKAGE_DIR) -> tuple[dict[str, list[str]], set[tuple[str, str]]]:
    """(modules per stage, {(importer stage, imported stage)}) over the package's source."""
    modules: dict[str, list[str]] = {s: [] for s in ("foundation", *STAGES)}
    edges: set[tuple[str, str]] = set()
    for path in sorted(package.rglob("*.py")):
        parts = path.relative_to(package).parts
        here = stage_of(parts)
        if parts[-1] != "__init__.py" or len(parts) == 1:
            modules[here].append("/".join(parts))
        for name in _imported_modules(ast.parse(path.read_text())):
            there = stage_of(tuple(name.split(".")[1:]) or ("__init__",))
            if there != here and there in modules:
                edges.add((here, there))
    return modules, edges


def _label(stage: str) -> str:
    return {"": "vkd20 (__init__)", "foundation": "foundation"}.get(stage, stage)


def _module_list(stage: str, modules: list[str]) -> str:
    names = [m.removesuffix(".py").split("/")[-1] if "/" in m else m.removesuffix(".py") for m in modules]
    names = [n for n in names if n != "__init__"] or [stage or "__init__"]
    text, line = [], ""
    for n in names:
        if len(line) + len(n) > 100:
            text.append(line.rstrip(", "))
            line = ""
        line += n + ", "
    return "\n".join([*text, line.rstrip(", ")])


def architecture(path: Path) -> Path:
    from vkd20.studies.plots import grid, save_figure

    modules, edges = stage_graph()
    order = ["foundation", *STAGES]
    fig, ((left, right),) = grid(12.0, 9.0, 1, 2, width_ratios=(1.6, 1.0))
    for i, stage in enumerate(order):
        y = i
        left.add_patch(_rect(0.0, y - 0.42, 1.0, 0.84, "0.93" if stage != "foundation" else "0.85"))
        left.text(0.02, y + 0.16, f"{_label(stage)}  ({ROLES.get(stage, 'shared by every stage')})", fontsize=6.5,
                  weight="bold", va="center")
        left.text(0.02, y - 0.16, _module_list(stage, modules[stage]), fontsize=5.2, va="center", color="0.2")
    left.annotate("", xy=(1.04, len(order) - 1), xytext=(1.04, 0), arrowprops={"arrowstyle": "->", "lw": 1.0})
    left.text(1.06, len(order) / 2, "built on what lies below: a scene's frame is planned upwards, drawn by a back "
              "end, written by output", rotation=90, va="center", fontsize=6.5)
    left.set(xlim=(0, 1.12), ylim=(-0.6, len(order) - 0.4))
    left.axis("off")
    left.set_title("vkd20's stages, lowest first (each imports only from those below it)", fontsize=8)
    index = {s: i for i, s in enumerate(order)}
    for a, b in sorted(edges):
        right.plot(index[b], index[a], "o", ms=4.5, color="tab:blue" if index[b] < index[a] else "tab:red")
    right.plot([-0.5, len(order) - 0.5], [-0.5, len(order) - 0.5], color="0.7", lw=0.6)
    right.set_xticks(range(len(order)), [_label(s) for s in order], rotation=90, fontsize=6)
    right.set_yticks(range(len(order)), [_label(s) for s in order], fontsize=6)
    right.set(xlim=(-0.5, len(order) - 0.5), ylim=(-0.6, len(order) - 0.4))
    right.grid(True, lw=0.3, color="0.9")
    right.set_title("imports: row's stage → column's stage (from the source, with ast)", fontsize=8)
    save_figure(fig, path)
    return path


def _rect(x, y, w, h, color):
    from matplotlib.patches import FancyBboxPatch

    return FancyBboxPatch((x, y), w, h, boxstyle="round,pad=0.01", fc=color, ec="0.4", lw=0.6)

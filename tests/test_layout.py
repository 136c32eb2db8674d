"""Issue 19: the package's layout, read from its source with `ast` as a new reviewer would -- each layer uses
only the ones below it (no import cycle, at module or function level), no module takes another's private
names, and no function or class grows past what one reading holds."""

from __future__ import annotations

import ast
from pathlib import Path

PACKAGE = Path(__file__).resolve().parent.parent / "vkd20"
MAX_FUNCTION_LINES = 60
MAX_CLASS_LINES = 250


def _module_name(path: Path) -> str:
    parts = path.relative_to(PACKAGE.parent).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _modules() -> dict[str, ast.Module]:
    return {_module_name(p): ast.parse(p.read_text(), str(p)) for p in sorted(PACKAGE.rglob("*.py"))}


def _type_checking_nodes(tree: ast.Module) -> set[int]:
    """ids of the import nodes under `if TYPE_CHECKING:` (annotations only: never executed)."""
    out = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.If) and "TYPE_CHECKING" in ast.unparse(node.test):
            out |= {id(n) for b in node.body for n in ast.walk(b)}
    return out


def _imports(name: str, tree: ast.Module, known: set[str]):
    """(imported module, [names], line) for every import in the module, wherever it is, resolved to the
    package's modules (a `from package import module` counts as importing that module)."""
    skip = _type_checking_nodes(tree)
    package = name if (PACKAGE.parent / Path(*name.split(".")) / "__init__.py").exists() else name.rpartition(".")[0]
    for node in ast.walk(tree):
        if id(node) in skip:
            continue
        if isinstance(node, ast.Import):
            for alias in node.names:
                if alias.name in known:
                    yield alias.name, [], node.lineno
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = ".".join(package.split(".")[: len(package.split(".")) - node.level + 1])
                mod = f"{base}.{node.module}" if node.module else base
            else:
                mod = node.module or ""
            if mod not in known:
                continue
            names = [a.name for a in node.names]
            for n in names:
                if f"{mod}.{n}" in known:
                    yield f"{mod}.{n}", [], node.lineno
            yield mod, [n for n in names if f"{mod}.{n}" not in known], node.lineno


def test_the_import_graph_has_no_cycle():
    mods = _modules()
    known = set(mods)
    graph = {m: {dep for dep, _, _ in _imports(m, t, known) if dep != m} for m, t in mods.items()}
    # a package's __init__ is imported by its submodules implicitly; only explicit edges count
    state: dict[str, int] = {}
    cycles = []

    def visit(m: str, path: list[str]) -> None:
        state[m] = 1
        for dep in sorted(graph[m]):
            if state.get(dep) == 1:
                cycles.append(" -> ".join(path[path.index(dep):] + [dep]))
            elif dep not in state:
                visit(dep, path + [dep])
        state[m] = 2

    for m in sorted(graph):
        if m not in state:
            visit(m, [m])
    assert not cycles, "import cycles:\n" + "\n".join(cycles)


def test_no_module_imports_a_private_name_from_another():
    mods = _modules()
    known = set(mods)
    bad = [f"{m}:{line} takes {dep}.{n}" for m, t in mods.items() for dep, names, line in _imports(m, t, known)
           for n in names if n.startswith("_") and not n.endswith("__") and dep != m]
    assert not bad, "\n".join(bad)


def test_functions_and_classes_stay_short():
    long = []
    for m, tree in _modules().items():
        for node in ast.walk(tree):
            if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef | ast.ClassDef):
                limit = MAX_CLASS_LINES if isinstance(node, ast.ClassDef) else MAX_FUNCTION_LINES
                start = min([node.lineno] + [d.lineno for d in node.decorator_list])
                lines = node.end_lineno - start + 1
                if lines > limit:
                    long.append(f"{m}.{node.name}: {lines} lines (limit {limit})")
    assert not long, "\n".join(long)


# ---- issue 37: packages by stage of the data flow ------------------------------------------------------
# The modules any stage may use (they import only each other), then the stages, lowest first: each may import
# from the foundation and the stages before it (module-level and function-level imports alike; `if
# TYPE_CHECKING:` imports aside, and the CLI and bench at the top import whatever they run). "" is the
# package's own __init__, the public API (it imports lazily: nothing at module level).
FOUNDATION = ("errors", "colour", "resources", "limits", "atomic", "progress", "checks")
STAGES = ("gpu", "model", "assets", "relief", "textures", "effects", "scene", "frame", "output", "renderer", "",
          "gl", "batch", "studies", "report", "bench", "cli", "__main__")
MAX_TOP_LEVEL_MODULES = 12
# The public API, pinned: what `import vkd20` offers, and where each name lives.
PUBLIC_API = {
    "Renderer": "vkd20.renderer", "RenderResult": "vkd20.output.result", "Scene": "vkd20.scene.schema",
    "load_scene": "vkd20.scene.schema", "with_overrides": "vkd20.scene.schema", "preset_names": "vkd20.scene.schema",
    "orbit_eye": "vkd20.scene.camera", "turntable": "vkd20.scene.motion", "UserError": "vkd20.errors",
    "RenderError": "vkd20.errors",
}


def _stage(module: str) -> int:
    """-1 for the foundation, else the stage's index in STAGES."""
    parts = module.split(".")
    top = parts[1] if len(parts) > 1 else ""
    return -1 if top in FOUNDATION else STAGES.index(top)


def test_every_module_is_in_a_declared_stage():
    unknown = []
    for m in _modules():
        parts = m.split(".")
        top = parts[1] if len(parts) > 1 else ""
        if top not in FOUNDATION and top not in STAGES:
            unknown.append(m)
    assert not unknown, f"modules outside FOUNDATION and STAGES: {unknown}"


def test_each_stage_imports_only_from_the_stages_below_it():
    mods = _modules()
    known = set(mods)
    bad = []
    for m, tree in mods.items():
        for dep, names, line in _imports(m, tree, known):
            if dep == m or m.split(".")[:2] == dep.split(".")[:2]:
                continue                                     # within one stage
            if dep == "vkd20" and not names:
                continue                                     # `from vkd20 import limits`: the module only
            here, there = _stage(m), _stage(dep)
            if (here == -1 and there != -1) or (here != -1 and there > here):
                bad.append(f"{m}:{line} imports {dep} (stage {STAGES[there] if there >= 0 else 'foundation'!r} "
                           f"is above {STAGES[here] if here >= 0 else 'the foundation'!r})")
    assert not bad, "\n".join(bad)


def test_the_top_level_holds_at_most_twelve_modules():
    top = sorted(p.name for p in PACKAGE.glob("*.py"))
    assert len(top) <= MAX_TOP_LEVEL_MODULES, top
    packages = {p.name for p in PACKAGE.iterdir() if (p / "__init__.py").exists()}
    assert packages >= {"gpu", "model", "assets", "relief", "textures", "effects", "scene", "frame", "output", "gl",
                        "studies", "report"}
    for name in packages:                # each package says what its stage is
        assert ast.get_docstring(ast.parse((PACKAGE / name / "__init__.py").read_text())), name


def _stem_of(name: str) -> str:
    """A module name as a newcomer hears it: no underscores, no plural, no -io/-ion/-er/-ner/-e endings."""
    s = name.replace("_", "")
    for _ in range(3):
        for ending in ("io", "ner", "ion", "er", "s", "e"):
            if s.endswith(ending) and len(s) > len(ending) + 2:
                s = s[: -len(ending)]
                break
    return s


def test_no_two_modules_of_one_package_have_names_a_newcomer_would_confuse():
    """frame.py beside frames.py, animate / animation / animation_io, plan beside planner: within one folder
    (the top level counts its modules and sub-packages) no two names reduce to the same stem."""
    assert _stem_of("frames") == _stem_of("frame") and _stem_of("animation_io") == _stem_of("animate")
    assert _stem_of("planner") == _stem_of("plan") and _stem_of("mesh") != _stem_of("meshrelief")
    clashes = []
    for folder in [PACKAGE, *(p for p in PACKAGE.rglob("*") if (p / "__init__.py").exists())]:
        names = [p.stem for p in folder.glob("*.py") if p.stem != "__init__"]
        names += [p.name for p in folder.iterdir() if (p / "__init__.py").exists()]
        seen: dict[str, str] = {}
        for n in sorted(names):
            if _stem_of(n) in seen:
                clashes.append(f"{folder.relative_to(PACKAGE.parent)}: {seen[_stem_of(n)]} and {n}")
            seen.setdefault(_stem_of(n), n)
    assert not clashes, "\n".join(clashes)


def test_the_public_api_is_pinned():
    import importlib

    import vkd20

    assert set(vkd20.__all__) == {"__version__", *PUBLIC_API}
    for name, module in PUBLIC_API.items():
        assert getattr(vkd20, name) is getattr(importlib.import_module(module), name), name


def test_the_architecture_diagram_draws_the_declared_stages_and_every_import_goes_down():
    """docs/img/architecture.png (vkd20/report/architecture.py) is drawn with this file's order, and the
    stage graph it reads from the source has every edge below the diagonal (the test above, per stage)."""
    from vkd20.report import architecture

    assert architecture.STAGES == STAGES and architecture.FOUNDATION == FOUNDATION
    modules, edges = architecture.stage_graph()
    order = ["foundation", *STAGES]
    assert all(order.index(b) < order.index(a) for a, b in edges), sorted(edges)
    assert sum(len(m) for m in modules.values()) == len([p for p in PACKAGE.rglob("*.py")
                                                         if p.name != "__init__.py" or p.parent == PACKAGE])

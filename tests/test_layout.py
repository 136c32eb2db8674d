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

"""Issue 52: every `file.py::name` a page of docs/ names resolves against the code (a module-level function,
class or constant, or a class's method or attribute), so that a student who looks it up finds it."""

from __future__ import annotations

import ast
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
NAMED = re.compile(r"`((?:[\w.-]+/)*[\w-]+\.py)::([A-Za-z_][\w.]*)")


def _module_file(path: str) -> Path | None:
    for base in (ROOT / "vkd20", ROOT):
        if (base / path).is_file():
            return base / path
    return None


def _names(body: list[ast.stmt]) -> dict[str, ast.AST]:
    out: dict[str, ast.AST] = {}
    for node in body:
        if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef | ast.ClassDef):
            out[node.name] = node
        elif isinstance(node, ast.Assign):
            for t in node.targets:
                if isinstance(t, ast.Name):
                    out[t.id] = node
        elif isinstance(node, ast.AnnAssign) and isinstance(node.target, ast.Name):
            out[node.target.id] = node
    return out


def _resolves(file: Path, dotted: str) -> bool:
    scope = _names(ast.parse(file.read_text()).body)
    parts = dotted.split(".")
    for i, part in enumerate(parts):
        node = scope.get(part)
        if node is None:
            return False
        if i < len(parts) - 1:
            if not isinstance(node, ast.ClassDef):
                return False
            scope = _names(node.body)
    return True


@pytest.mark.parametrize("doc", sorted((ROOT / "docs").glob("*.md")), ids=lambda p: p.name)
def test_every_file_and_name_a_page_names_resolves(doc):
    found = NAMED.findall(doc.read_text())
    bad = []
    for path, dotted in found:
        file = _module_file(path)
        if file is None or not _resolves(file, dotted):
            bad.append(f"{path}::{dotted}")
    assert not bad, f"{doc.name} names what the code does not have: {sorted(set(bad))}"


def test_the_resolver_tells_a_missing_name():
    assert _resolves(ROOT / "vkd20" / "gpu" / "memory.py", "Buffer.write")
    assert not _resolves(ROOT / "vkd20" / "gpu" / "memory.py", "Buffer.no_such_method")
    assert not _resolves(ROOT / "vkd20" / "gl" / "shaders.py", "gl_source")

"""Mutation testing of the geometry, loaders and writers: which single-point bugs pass the tests meant to catch them.

`make mutate` (or `python tools/mutate.py [--module NAME] [--sample N] [--seed S]`) copies the working tree into a
temporary folder, and for each mutant of a listed module (one operator, comparison, constant, boolean or min/max
changed at one place of the source, everything else byte for byte the same) runs that module's targeted tests
there (`pytest -x`, a fresh disk cache each run as the suite's conftest makes it). A mutant is *killed* when the
tests fail or time out, *survives* when they pass; the survivors are listed with their line, the original and the
mutated text. The checkout itself is never written to.

Why not mutmut: mutmut 3 forks its test process once per mutant after a clean run of the whole suite in the same
process, and a child forked from a process that has created a Vulkan instance (lavapipe's threads, the
validation layer's state) is not fork-safe; our tests are also only meaningful per module (the suite is 4 min on
2 cores, a mutant must cost seconds). The mutation operators are mutmut's own core set.
"""

from __future__ import annotations

import argparse
import ast
import os
import random
import re
import shutil
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent

# module -> the tests that are meant to catch its bugs (a module's own tests, and the files tests that read it).
TARGETS: dict[str, list[str]] = {
    "vkd20/relief/displaced.py": ["tests/test_meshrelief.py", "tests/test_mutants.py"],
    "vkd20/model/normals.py": ["tests/test_frames.py", "tests/test_mutants.py", "tests/test_models.py"],
    "vkd20/model/tangents.py": ["tests/test_frames.py", "tests/test_mutants.py"],
    "vkd20/model/mesh.py": ["tests/test_models.py", "tests/test_mutants.py", "tests/test_own_models.py"],
    "vkd20/model/obj.py": ["tests/test_models.py", "tests/test_malformed.py", "tests/test_hard_cases.py"],
    "vkd20/model/gltf/nodes.py": ["tests/test_models.py", "tests/test_mutants.py", "tests/test_malformed.py"],
    "vkd20/model/gltf/references.py": ["tests/test_malformed.py", "tests/test_models.py"],
    "vkd20/model/gltf/buffers.py": ["tests/test_malformed.py", "tests/test_models.py"],
    "vkd20/relief/tessellator.py": ["tests/test_displacement.py"],
    "vkd20/textures/mipmaps.py": ["tests/test_startup.py", "tests/test_mutants.py"],     # (the CPU chain vs the GPU's)
    "vkd20/output/animations.py": ["tests/test_animation.py", "tests/test_mutants.py"],
    "vkd20/atomic.py": ["tests/test_cli.py", "tests/test_mutants.py"],
    "vkd20/output/images.py": ["tests/test_hard_cases.py", "tests/test_mutants.py"],
}

_COMPARE = {ast.Lt: ast.LtE, ast.LtE: ast.Lt, ast.Gt: ast.GtE, ast.GtE: ast.Gt, ast.Eq: ast.NotEq,
            ast.NotEq: ast.Eq, ast.Is: ast.IsNot, ast.IsNot: ast.Is, ast.In: ast.NotIn, ast.NotIn: ast.In}
_BINARY = {ast.Add: ast.Sub, ast.Sub: ast.Add, ast.Mult: ast.Div, ast.Div: ast.Mult, ast.FloorDiv: ast.Div,
           ast.Mod: ast.FloorDiv, ast.Pow: ast.Mult, ast.LShift: ast.RShift, ast.RShift: ast.LShift,
           ast.BitAnd: ast.BitOr, ast.BitOr: ast.BitAnd}
_CALLS = {"min": "max", "max": "min", "floor": "ceil", "ceil": "floor", "any": "all", "all": "any",
          "minimum": "maximum", "maximum": "minimum"}


@dataclass(frozen=True)
class Mutant:
    module: str
    line: int
    start: tuple[int, int]      # (line, col) of the replaced source segment
    end: tuple[int, int]
    original: str
    mutated: str

    def describe(self) -> str:
        return f"{self.module}:{self.line}: {self.original!r} -> {self.mutated!r}"


def _variants(node: ast.AST) -> list[ast.AST]:
    """The single-point changes of one node (a copy each), none that merely rewrites the same code."""
    out: list[ast.AST] = []

    def changed(**fields) -> ast.AST:
        new = ast.parse(ast.unparse(node), mode="eval").body if isinstance(node, ast.expr) else None
        for name, value in fields.items():
            setattr(new, name, value)
        return new

    if isinstance(node, ast.Compare) and len(node.ops) == 1 and type(node.ops[0]) in _COMPARE:
        out.append(changed(ops=[_COMPARE[type(node.ops[0])]()]))
    elif isinstance(node, ast.BinOp) and type(node.op) in _BINARY:
        out.append(changed(op=_BINARY[type(node.op)]()))
    elif isinstance(node, ast.BoolOp):
        out.append(changed(op=ast.Or() if isinstance(node.op, ast.And) else ast.And()))
    elif isinstance(node, ast.UnaryOp) and isinstance(node.op, (ast.Not, ast.USub)):
        out.append(ast.parse(ast.unparse(node.operand), mode="eval").body)
    elif isinstance(node, ast.Constant) and type(node.value) is bool:
        out.append(ast.Constant(not node.value))
    elif isinstance(node, ast.Constant) and type(node.value) is int:
        out.append(ast.Constant(node.value + 1))
    elif isinstance(node, ast.Constant) and type(node.value) is float:
        out.append(ast.Constant(node.value * 2 if node.value else 1.0))
    elif isinstance(node, ast.Call):
        f = node.func
        name = f.id if isinstance(f, ast.Name) else f.attr if isinstance(f, ast.Attribute) else None
        if name in _CALLS:
            new = changed()
            if isinstance(new.func, ast.Name):
                new.func.id = _CALLS[name]
            else:
                new.func.attr = _CALLS[name]
            out.append(new)
    return out


def _docstrings(tree: ast.AST) -> set[int]:
    ids = set()
    for node in ast.walk(tree):
        if isinstance(node, (ast.Module, ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)) and node.body:
            first = node.body[0]
            if isinstance(first, ast.Expr) and isinstance(first.value, ast.Constant):
                ids.add(id(first.value))
    return ids


def mutants(module: str) -> list[Mutant]:
    """Every mutant of a module, in source order: expressions inside functions only (not annotations, not
    docstrings, not the `__all__`-style constants a module exports), and no line marked `# no mutate`."""
    source = (ROOT / module).read_text()
    lines = source.splitlines()
    tree = ast.parse(source)
    skip = _docstrings(tree)
    for node in ast.walk(tree):
        if isinstance(node, ast.JoinedStr):     # positions inside f-strings are not reliable before 3.12
            skip.update(id(n) for n in ast.walk(node))
    annotations = set()
    for node in ast.walk(tree):
        for ann in (getattr(node, "annotation", None), getattr(node, "returns", None)):
            if ann is not None:
                annotations.update(id(n) for n in ast.walk(ann))
    found: list[Mutant] = []
    for fn in ast.walk(tree):
        if not isinstance(fn, (ast.FunctionDef, ast.AsyncFunctionDef)):
            continue
        for node in ast.walk(fn):
            if id(node) in skip or id(node) in annotations or not isinstance(node, ast.expr):
                continue
            if node.lineno != node.end_lineno or "no mutate" in lines[node.lineno - 1]:
                continue
            for new in _variants(node):
                original = ast.get_source_segment(source, node)
                mutated = ast.unparse(new)
                if original is None or ast.unparse(node) == mutated:
                    continue
                if isinstance(node, ast.Constant) or isinstance(node, ast.Name):
                    text = mutated
                else:
                    text = f"({mutated})"
                found.append(Mutant(module, node.lineno, (node.lineno, node.col_offset),
                                    (node.end_lineno, node.end_col_offset), original, text))
    unique = {(m.start, m.end, m.mutated): m for m in found}     # ast.walk of nested functions sees nodes twice
    return sorted(unique.values(), key=lambda m: (m.start, m.end, m.mutated))


def apply(source: str, m: Mutant) -> str:
    lines = source.splitlines(keepends=True)
    row = lines[m.start[0] - 1].encode()
    # col offsets are UTF-8 byte offsets
    new = row[:m.start[1]] + m.mutated.encode() + row[m.end[1]:]
    lines[m.start[0] - 1] = new.decode()
    return "".join(lines)


def _copy_tree(dest: Path) -> None:
    ignore = shutil.ignore_patterns(".venv", ".git", "__pycache__", ".pytest_cache", ".ruff_cache", "failures",
                                    "vkd20-bench", "vkd20-figures", "mutants")
    shutil.copytree(ROOT, dest, ignore=ignore, dirs_exist_ok=True)


def _run_tests(tree: Path, tests: list[str], timeout: float) -> tuple[str, float]:
    env = dict(os.environ, PYTHONPATH=str(tree), PYTHONDONTWRITEBYTECODE="1")
    env.pop("VKD20_CACHE_DIR", None)
    t0 = time.perf_counter()
    try:
        proc = subprocess.run([sys.executable, "-m", "pytest", "-x", "-q", "-p", "no:cacheprovider", *tests],
                              cwd=tree, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                              timeout=timeout)
    except subprocess.TimeoutExpired:
        return "timeout", time.perf_counter() - t0
    return ("survived" if proc.returncode == 0 else "killed"), time.perf_counter() - t0


def _sample(modules: list[str], sample: int, seed: int) -> dict[str, list[Mutant]]:
    rng = random.Random(seed)
    chosen: dict[str, list[Mutant]] = {}
    for name in modules:
        every = mutants(name)
        chosen[name] = every if sample <= 0 or sample >= len(every) else sorted(
            rng.sample(every, sample), key=lambda m: m.start)
        print(f"{name}: {len(chosen[name])} of {len(every)} mutants", flush=True)
    return chosen


_LOGGED = re.compile(r"survived\s+[\d.]+ s  (\S+?):(\d+): (.+) -> (.+)$")


def _survivors(log: Path) -> dict[str, list[Mutant]]:
    chosen: dict[str, list[Mutant]] = {}
    for line in log.read_text().splitlines():
        m = _LOGGED.search(line)
        if not m:
            continue
        module, at, original, mutated = m.group(1), int(m.group(2)), ast.literal_eval(m.group(3)), \
            ast.literal_eval(m.group(4))
        same = [c for c in mutants(module) if c.original == original and c.mutated == mutated]
        if same:
            chosen.setdefault(module, []).append(min(same, key=lambda c: abs(c.line - at)))
        else:
            print(f"  gone      {module}:{at}: {original!r} (the code changed)")
    return chosen


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--module", action="append", help="a module of TARGETS (default: all)")
    ap.add_argument("--sample", type=int, default=12, help="mutants per module, a seeded random sample "
                    "(0: all of them)")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--list", action="store_true", help="print the mutants and exit")
    ap.add_argument("--rerun", metavar="LOG", help="run again the survivors a previous run printed (matched by "
                    "module and text, the nearest line: the source may have moved)")
    args = ap.parse_args(argv)
    modules = args.module or list(TARGETS)
    for name in modules:
        if name not in TARGETS:
            print(f"error: {name} is not one of {', '.join(TARGETS)}", file=sys.stderr)
            return 2
    chosen = _survivors(Path(args.rerun)) if args.rerun else _sample(modules, args.sample, args.seed)
    if args.list:
        for ms in chosen.values():
            for m in ms:
                print("  " + m.describe())
        return 0
    survivors: list[Mutant] = []
    totals = {"killed": 0, "timeout": 0, "survived": 0}
    with tempfile.TemporaryDirectory(prefix="vkd20-mutate-") as tmp:
        tree = Path(tmp)
        _copy_tree(tree)
        for name, ms in chosen.items():
            tests = TARGETS[name]
            status, clean_s = _run_tests(tree, tests, timeout=900)
            if status != "survived":
                print(f"error: {' '.join(tests)} fail without a mutant: fix them first", file=sys.stderr)
                return 1
            source = (tree / name).read_text()
            for m in ms:
                (tree / name).write_text(apply(source, m))
                status, took = _run_tests(tree, tests, timeout=3 * clean_s + 30)
                (tree / name).write_text(source)
                totals[status] += 1
                print(f"  {status:8s} {took:5.1f} s  {m.describe()}", flush=True)
                if status == "survived":
                    survivors.append(m)
    print(f"killed {totals['killed']}, timed out {totals['timeout']}, survived {totals['survived']}")
    for m in survivors:
        print("survivor: " + m.describe())
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

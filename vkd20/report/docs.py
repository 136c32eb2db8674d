"""The docs that quote measurements, generated from their templates and the committed CSVs.

`docs/src/NAME.md` is the text; every number in it that a study measured is written as a placeholder
`{{ expression }}` or `{{ expression :format }}`, evaluated against the CSVs of docs/bench, and the result
is `docs/NAME.md`. So no number in those docs can disagree with its CSV: `make docs` re-runs the studies
and then this, and a test renders every template from the committed CSVs and compares.

In an expression each CSV is a table named after its file (`accuracy`, `relief`, `convergence_cameras`);
`accuracy["inner 16"]` is the row whose key columns read "inner 16" (see KEYS), and `.gpu_ms_median` its
value, as a number where it is one. `table("relief", where={"camera": "default"})` writes a markdown table,
`rows("accuracy")` gives every row (a `where` value that is a tuple matches any of its values); `code` holds
numbers the code decides (code_facts); `port` the hand-written port's line ranges, diffs and
lengths (vkd20/report/port.py).

    python -m vkd20.report.docs            # write docs/*.md from docs/src/*.md
    python -m vkd20.report.docs --check    # exit 1 if any generated doc is out of date
"""

from __future__ import annotations

import csv
import re
import sys
from pathlib import Path
from types import SimpleNamespace

DOCS = Path(__file__).resolve().parents[2] / "docs"
KEYS = {"accuracy": ("knob", "setting"), "relief": ("camera", "technique"), "search": ("config",),
        "effects": ("scene",), "convergence": ("preset", "config"), "convergence_cameras": ("distance",),
        "overhead": ("scene", "size", "precision"), "draws": ("patches", "patches_per_draw"),
        "memory": ("frame",), "mesh": ("case",), "gl": ("preset",), "limits": ("question",),
        "profile": ("phase",), "relief_cameras": ("camera",), "hybrid": ("case", "size"),
        "turntable": ("preset",), "turntable_processes": ("case",), "models": ("case",), "meshrelief": ("case",),
        "pixelrelief": ("camera", "size", "config"), "pbr": ("shading",), "pbr_tables": ("table", "setting"),
        "pbr_furnace": ("metallic", "roughness"),
        "processes": ("process", "api", "disk_cache"), "batch": ("case",), "batch_memory": ("jobs",),
        "light": ("knob", "setting"), "light_tonemap": ("tonemap",), "light_reference": ("samples",)}
_PLACEHOLDER = re.compile(r"\{\{(.+?)\}\}", re.DOTALL)
_SPEC = re.compile(r"^\s*[<>=^]?[+\- ]?#?0?\d*[,_]?(\.\d+)?[bcdeEfFgGnosxX%]?\s*$")


def _value(text: str):
    if text in ("True", "False"):
        return text == "True"
    try:
        return int(text)
    except ValueError:
        pass
    try:
        return float(text)
    except ValueError:
        return text


class Table:
    def __init__(self, name: str, path: Path):
        with open(path, newline="") as f:
            reader = csv.DictReader(f)
            self.columns = list(reader.fieldnames or [])
            self.rows = [{k: _value(v) for k, v in r.items()} for r in reader]
        self.name, self.key = name, KEYS.get(name, (self.columns[0],))

    def __getitem__(self, key: str) -> SimpleNamespace:
        found = [r for r in self.rows if " ".join(str(r[c]) for c in self.key) == key]
        if len(found) != 1:
            raise KeyError(f"{self.name}.csv has {len(found)} rows keyed {key!r} (key columns {self.key})")
        return SimpleNamespace(**found[0])


def code_facts() -> SimpleNamespace:
    """Numbers the pages quote that the code decides, read from it (`{{ code.uniform_bytes }}`), so that no page
    can state another."""
    from vkd20.frame import uniforms
    from vkd20.gpu.vk import VK_API_1_1, vk

    return SimpleNamespace(
        uniform_bytes=uniforms.SIZE, push_mvp_bytes=uniforms.PUSH_MVP_BYTES,
        api_version=f"{vk.VK_VERSION_MAJOR(VK_API_1_1)}.{vk.VK_VERSION_MINOR(VK_API_1_1)}")


def namespace(bench: Path) -> dict:
    from vkd20.studies.common import markdown_table

    tables = {p.stem.replace("-", "_"): Table(p.stem.replace("-", "_"), p) for p in sorted(bench.glob("*.csv"))}

    def table(name: str, columns: list[str] | None = None, where: dict | None = None) -> str:
        t = tables[name]
        def ok(value, want) -> bool:       # a tuple or list: any of its values
            return value in want if isinstance(want, tuple | list) else value == want

        sel = [r for r in t.rows if all(ok(r.get(k), v) for k, v in (where or {}).items())]
        return markdown_table(sel, columns or t.columns).rstrip("\n")

    def rows(name: str) -> list[SimpleNamespace]:
        return [SimpleNamespace(**r) for r in tables[name].rows]

    def distinct(items, key):
        """The items whose key was not seen before, in order (configurations that are the same scene)."""
        seen, out = set(), []
        for item in items:
            if key(item) not in seen:
                seen.add(key(item))
                out.append(item)
        return out

    def paired(name: str, by: tuple[str, ...], column: str, a: str, b: str) -> list[tuple]:
        """(key, row where column == a, row where column == b) for each key of the `by` columns that has both."""
        got: dict[tuple, dict[str, SimpleNamespace]] = {}
        for r in rows(name):
            got.setdefault(tuple(getattr(r, c) for c in by), {})[getattr(r, column)] = r
        return [(k, v[a], v[b]) for k, v in got.items() if a in v and b in v]

    from vkd20.report import port

    return {**tables, "code": code_facts(), "port": port.facts(), "table": table, "rows": rows, "distinct": distinct,
            "paired": paired, "min": min, "max": max, "len": len, "sum": sum, "sorted": sorted, "str": str, "abs": abs,
            "round": round}


def render(text: str, bench: Path, source: str = "template") -> str:
    ns = namespace(bench)

    def sub(m: re.Match) -> str:
        body = m.group(1)
        expr, fmt = body, ""
        if ":" in body:
            head, tail = body.rsplit(":", 1)
            if _SPEC.match(tail):
                expr, fmt = head, tail.strip()
        try:
            value = eval(expr, {"__builtins__": {}, **ns})    # our own templates, nothing from outside
        except Exception as exc:
            raise SystemExit(f"{source}: {{{{{body.strip()}}}}}: {type(exc).__name__}: {exc}") from None
        return format(value, fmt)

    note = f"<!-- Generated from {source} and the CSVs of docs/bench by `python -m vkd20.report.docs`: edit that. -->\n"
    return note + _PLACEHOLDER.sub(sub, text)


def generate(docs: Path = DOCS) -> dict[Path, str]:
    """{output path: text} for every template."""
    return {docs / t.name: render(t.read_text(), docs / "bench", f"docs/src/{t.name}")
            for t in sorted((docs / "src").glob("*.md"))}


def main(argv: list[str] | None = None) -> int:
    from vkd20.atomic import atomic_write_text

    check = "--check" in (argv if argv is not None else sys.argv[1:])
    stale = []
    for path, text in generate().items():
        if check:
            if not path.exists() or path.read_text() != text:
                stale.append(path.name)
        else:
            atomic_write_text(path, text)
            print(path)
    if stale:
        print(f"out of date (run python -m vkd20.report.docs): {', '.join(stale)}", file=sys.stderr)
        return 1
    if check:
        print("docs are current")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

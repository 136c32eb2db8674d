"""The docs cannot drift from what they quote: numbers from the committed CSVs (docs/src templates rendered
by vkd20.report.docs), tables in docs/bench from their CSVs, and code quoted from the sources."""

from __future__ import annotations

import csv
import re
from pathlib import Path

import pytest

from vkd20.report.docs import DOCS, _value, generate

ROOT = DOCS.parent
QUOTE = re.compile(r"<!-- quote: (\S+) -->\n```\w*\n(.*?)\n```", re.DOTALL)


@pytest.mark.parametrize("path,text", sorted(generate().items()), ids=lambda v: v.name if isinstance(v, Path) else "")
def test_generated_docs_match_their_templates_and_csvs(path, text):
    assert path.read_text() == text, f"{path.name} is out of date: run python -m vkd20.report.docs"


def test_every_template_number_names_its_csv_row():
    from vkd20.report.docs import KEYS

    # code: a number the code decides (docs.code_facts); port: the hand-written port's lines (report/port.py)
    names = "|".join([*KEYS, "table", "rows", "code", "port"])
    for t in (DOCS / "src").glob("*.md"):
        for m in re.finditer(r"\{\{(.+?)\}\}", t.read_text(), re.DOTALL):
            assert re.search(rf"\b({names})\b", m.group(1)), m.group(0)


@pytest.mark.parametrize("csv_path", sorted((DOCS / "bench").glob("*.csv")), ids=lambda p: p.name)
def test_bench_tables_are_their_csvs(csv_path):
    from vkd20.studies.common import markdown_table

    # a CSV without a markdown of its own is shown by another page
    md = {"convergence-cameras": DOCS / "bench" / "convergence.md", "limits": DOCS / "porting.md",
           "processes": DOCS / "bench" / "profile.md",
           "turntable-processes": DOCS / "bench" / "turntable.md"}.get(
        csv_path.stem, csv_path.with_suffix(".md"))
    with open(csv_path, newline="") as f:
        rows = [{k: _value(v) for k, v in r.items()} for r in csv.DictReader(f)]
    text = md.read_text()
    table = markdown_table(rows, list(rows[0])).splitlines()
    body = [line for line in table[2:]]
    shown = [line for line in body if line in text]
    # a table may show every row or a sample of them (memory.md shows every 10th frame)
    assert len(shown) >= min(len(body), 5), f"{md.name} does not show the rows of {csv_path.name}"


@pytest.mark.parametrize("doc", sorted(DOCS.glob("*.md")), ids=lambda p: p.name)
def test_quoted_code_exists_in_the_file_it_names(doc):
    for m in QUOTE.finditer(doc.read_text()):
        source = (ROOT / m.group(1)).read_text().splitlines()
        stripped = [line.strip() for line in source]
        at = 0
        for line in m.group(2).splitlines():
            if not line.strip() or line.strip() == "...":
                continue
            try:
                at = stripped.index(line.strip(), at) + 1
            except ValueError:
                pytest.fail(f"{doc.name} quotes a line that {m.group(1)} no longer has (in order): {line.strip()}")


def test_the_docs_check_command_passes_on_the_committed_docs(capsys):
    from vkd20.report.docs import main

    assert main(["--check"]) == 0


_LINK = re.compile(r"\]\(([^)#\s]+)(?:#[^)]*)?\)")


def _pages() -> list[Path]:
    return [ROOT / "README.md", *sorted(DOCS.glob("*.md")), *sorted((DOCS / "bench").glob("*.md"))]


def test_every_link_resolves():
    broken = []
    for page in _pages():
        for target in _LINK.findall(page.read_text()):
            if "://" in target:
                continue
            if not (page.parent / target).exists():
                broken.append(f"{page.relative_to(ROOT)} -> {target}")
    assert not broken, "\n".join(broken)


def test_every_figure_and_bench_page_is_linked():
    linked = set()
    for page in _pages():
        linked |= {(page.parent / t).resolve() for t in _LINK.findall(page.read_text()) if "://" not in t}
    files = [*sorted((DOCS / "img").iterdir()), *sorted((DOCS / "bench").glob("*.md"))]
    missing = [str(f.relative_to(ROOT)) for f in files if f.resolve() not in linked]
    assert not missing, "linked from no page: " + ", ".join(missing)

"""Issue 26: the README as a newcomer runs it, and (issue 37) docs/usage.md, the reference it links to. Every
shell command and Python block of both runs as written in a scratch folder (a block marked
`<!-- readme-test: skip: reason -->` is excluded, with its reason), the command synopsis names only
sub-commands and options the parser has, the scene block is the default scene, and the README stays a first
screen."""

from __future__ import annotations

import re
import shutil
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

from vkd20.cli import build_parser
from vkd20.scene.schema import Scene, load_scene

ROOT = Path(__file__).resolve().parent.parent
README = (ROOT / "README.md").read_text()
USAGE = (ROOT / "docs" / "usage.md").read_text()
MAX_README_LINES = 120          # the first screen; the reference lives in docs/usage.md
BLOCK = re.compile(r"(<!-- readme-test: skip: (?P<reason>[^>]+?) -->\n)?```(?P<lang>\w*)\n(?P<body>.*?)\n```", re.S)
BLOCKS = [(m["lang"], m["body"], m["reason"]) for text in (README, USAGE) for m in BLOCK.finditer(text)]


def _commands(body: str) -> list[str]:
    return [line.split("  #")[0].strip() for line in body.splitlines() if line.strip() and not line.startswith("#")]


def test_every_shell_block_runs_or_says_why_not():
    for lang, body, reason in BLOCKS:
        if lang == "sh" and reason is None:
            assert all(c.startswith("python -m vkd20 ") for c in _commands(body)), body


@pytest.mark.parametrize("body", [b for lang, b, reason in BLOCKS if lang == "sh" and reason is None])
def test_shell_commands_run_as_written(tmp_path, body):
    shutil.copy(ROOT / "data" / "numberline_hires.png", tmp_path / "my_labels.png")   # "your own texture"
    for cmd in _commands(body):
        argv = [sys.executable, *cmd.split()[1:]]
        res = subprocess.run(argv, cwd=tmp_path, capture_output=True, text=True, timeout=300)
        assert res.returncode == 0, f"{cmd}: {res.stderr}"
        written = res.stdout.split()
        assert written and all((tmp_path / w).exists() for w in written), f"{cmd} wrote {written}"


@pytest.mark.parametrize("body", [b for lang, b, reason in BLOCKS if lang == "python" and reason is None])
def test_python_blocks_run_as_written(tmp_path, body):
    res = subprocess.run([sys.executable, "-c", body], cwd=tmp_path, capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stderr
    printed = [line for line in res.stdout.splitlines() if line.strip()]
    assert printed and all(line.startswith("<RenderResult 512x512 shaded") for line in printed), res.stdout


def test_the_synopsis_names_real_commands_and_options():
    (synopsis,) = [b for lang, b, _ in BLOCKS if lang == "" and "python -m vkd20 render" in b]
    parser = build_parser()
    subs = next(a for a in parser._actions if a.__class__.__name__ == "_SubParsersAction").choices
    command = None
    for line in synopsis.splitlines():
        m = re.match(r"python -m vkd20 ([\w-]+)", line)
        if m:
            command = m.group(1)
            assert command in subs, line
        if line.startswith(("python -m vkd20.", "make ")):
            command = None
            continue
        options = {o for a in subs[command]._actions for o in a.option_strings} if command else set()
        text = re.sub(r"^python -m vkd20 [\w-]+", "", line.split("#")[0])
        for flag in re.findall(r"(?<![\w-])(--?[a-z][\w-]*)", text):
            assert flag in options, f"{command}: {flag} ({line.strip()})"


def test_the_scene_block_is_the_default_scene(tmp_path):
    (body,) = [b for lang, b, _ in BLOCKS if lang == "toml"]
    tomllib.loads(body)                                        # valid TOML as shown
    (tmp_path / "s.toml").write_text(body)
    assert load_scene(str(tmp_path / "s.toml")).as_dict() == Scene().as_dict()


def test_the_readme_is_a_first_screen_that_links_the_reference():
    assert len(README.splitlines()) <= MAX_README_LINES
    for link in ("docs/usage.md", "docs/architecture.md", "docs/porting.md", "docs/models.md"):
        assert f"]({link})" in README, link
    (first,) = [b for lang, b, reason in BLOCKS if lang == "sh" and "make render" in b]
    assert "make test" in first
    nexts = [b for lang, b, reason in BLOCKS if lang == "sh" and reason is None and b in README]
    (body,) = nexts                    # the next commands: a preset, a camera, a turntable, a model, the GL twin
    for flag in ("--scene", "--camera", "--turntable", "export-mesh", "--api gl"):
        assert flag in body, flag

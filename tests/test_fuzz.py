"""Fuzzing the model loaders through the command line: a mutated glTF, GLB or OBJ renders, or is refused
with one line naming the file, exit 2; never a traceback, an "internal failure", a validation message or a
partial file (tests/fuzzing.py makes the cases).

`make test` runs a short, fixed-seed run (VKD20_FUZZ_EXAMPLES, default 40 cases); `make fuzz` a long one
(2000). Every crash a run has found is a named test in tests/test_malformed.py.
"""

from __future__ import annotations

import contextlib
import io
import os
import tempfile
from collections import Counter
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from tests import fuzzing
from vkd20.cli import main

EXAMPLES = int(os.environ.get("VKD20_FUZZ_EXAMPLES", "40"))
OUTCOMES: Counter = Counter()
_FOLDER = Path(tempfile.mkdtemp(prefix="vkd20-fuzz-"))
SEEDS = fuzzing.seeds(_FOLDER)
RAW = {name: path.read_bytes() for name, path in SEEDS.items()}


@st.composite
def cases(draw) -> tuple[str, bytes, bytes | None]:
    """(seed name, the mutated model's bytes, the mutated MTL's bytes or None)."""
    name = draw(st.sampled_from(sorted(SEEDS)))
    if name.endswith(".obj"):
        mtl = (_FOLDER / "cube.mtl").read_text()
        if draw(st.integers(0, 3)) == 0:
            return name, RAW[name], draw(fuzzing.text_case(mtl)).encode()
        return name, draw(fuzzing.text_case(RAW[name].decode())).encode(), None
    return name, draw(fuzzing.gltf_case(RAW[name], name.endswith(".glb"))), None


def render_case(folder: Path, name: str, data: bytes, mtl: bytes | None) -> tuple[int, str, Path]:
    """The case written beside its resources and rendered by `vkd20 render` in this process."""
    model = folder / name
    model.write_bytes(data)
    if name.endswith(".obj"):
        (folder / "cube.mtl").write_bytes(mtl if mtl is not None else (_FOLDER / "cube.mtl").read_bytes())
    out = folder / "out" / "x.png"
    out.parent.mkdir(exist_ok=True)
    err = io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
        rc = main(["render", str(model), "-o", str(out), "--size", "32x32", "--samples", "1", "--validate"])
    return rc, err.getvalue(), out


def check_outcome(name: str, rc: int, err: str, out: Path) -> str:
    """What the promise allows, asserted; the outcome's name for the run's tally."""
    assert "Traceback" not in err and "internal failure" not in err, err
    errors = [line for line in err.splitlines() if line.startswith("error:")]
    if rc == 0:
        assert out.is_file() and out.stat().st_size > 0 and not errors, err
        return "rendered"
    assert rc == 2, (rc, err)
    assert len(errors) == 1 and err.rstrip().splitlines()[-1] == errors[0], err
    stem = Path(name).stem
    assert stem in errors[0] or "cube.mtl" in errors[0], f"the error does not name the file: {errors[0]}"
    assert not any(out.parent.iterdir()), f"left behind: {list(out.parent.iterdir())}"
    return "refused"


@settings(max_examples=EXAMPLES, derandomize=True, deadline=None, database=None,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
@given(case=cases())
def test_a_mutated_model_renders_or_is_refused_with_one_line(case, tmp_path_factory):
    name, data, mtl = case
    folder = tmp_path_factory.mktemp("case")
    rc, err, out = render_case(folder, name, data, mtl)
    OUTCOMES[(name.rsplit(".", 1)[1], check_outcome(name, rc, err, out))] += 1


@pytest.fixture(scope="module", autouse=True)
def _tally():
    yield
    report = os.environ.get("VKD20_FUZZ_REPORT")
    if report:
        Path(report).write_text("".join(f"{kind}\t{outcome}\t{n}\n" for (kind, outcome), n in sorted(OUTCOMES.items())))

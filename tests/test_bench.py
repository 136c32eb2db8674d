"""Issue 7: the accuracy-versus-time study on a small grid, and its refusal of nonsense."""

from __future__ import annotations

import csv

import numpy as np
import pytest

from tests.test_cli import assert_one_line_error, run_cli
from vkd20.bench import COLUMNS, LAB, Config, accuracy_study, flip_error, pareto_front, psnr
from vkd20.scene import load_scene


@pytest.fixture(scope="module")
def rows(renderer):
    cfgs = ([Config("default", "default"), Config("sub", "16", (("displacement.subdivide", 16),))]
            + [Config("inner", f"{v}", (*LAB, ("displacement.inner", v))) for v in (8, 24, 64)])
    return accuracy_study(renderer, load_scene("full"), cfgs, (96, 96), repeats=1, warmup=0)


def test_error_falls_as_the_tessellation_level_rises(rows):
    by = {r["setting"]: r for r in rows if r["knob"] == "inner"}
    assert by["8"]["flip_mean"] > by["24"]["flip_mean"] > by["64"]["flip_mean"]
    assert by["8"]["depth_err_mean"] > by["24"]["depth_err_mean"] > by["64"]["depth_err_mean"]
    assert by["8"]["triangles"] < by["24"]["triangles"] < by["64"]["triangles"]
    for r in rows:
        assert np.isfinite(r["flip_mean"]) and r["gpu_ms_median"] > 0 and r["wall_ms_median"] > 0


def test_identical_configurations_give_identical_error(rows):
    default = rows[0]
    same = next(r for r in rows if r["knob"] == "sub" and r["setting"] == "16")     # the default's own value
    assert default["flip_mean"] == same["flip_mean"] and default["psnr_db"] == same["psnr_db"]
    assert default["depth_err_mean"] == same["depth_err_mean"]


def test_reference_against_itself_is_zero():
    rng = np.random.default_rng(1)
    img = rng.random((32, 32, 3)).astype(np.float32)
    assert flip_error(img, img) == 0.0
    assert psnr(img, img) == float("inf")
    assert flip_error(img, np.clip(img + 0.2, 0, 1).astype(np.float32)) > 0


def test_pareto_front_is_noise_aware():
    def row(t, e, spread=0.1):
        return {"gpu_ms_median": t, "gpu_ms_p25": t - spread, "gpu_ms_p75": t + spread, "flip_mean": e}
    rows = [row(1, 0.5), row(2, 0.2), row(3, 0.3), row(4, 0.1), row(2, 0.2),
            row(4.05, 0.1002),         # a tie with row 3 in both time (overlapping IQR) and error (< 1%)
            row(10, 0.05)]             # slow but the most accurate
    assert pareto_front(rows) == {0, 1, 3, 4, 5, 6}
    assert 2 not in pareto_front(rows)  # slower and worse than row 1


def test_cli_writes_the_documented_files(tmp_path, capsys):
    code, out, err = run_cli(capsys, "bench", "--quick", "--knobs", "inner,msaa", "--levels", "4,16",
                             "--size", "48x48", "--repeats", "1", "--warmup", "0", "-o", str(tmp_path))
    assert code == 0, err
    with open(tmp_path / "accuracy.csv") as f:
        reader = csv.DictReader(f)
        assert reader.fieldnames == COLUMNS
        got = list(reader)
    assert [r["knob"] for r in got] == ["default", "inner", "inner", "msaa", "msaa"]
    assert sum(r["pareto"] == "True" for r in got) >= 1
    assert (tmp_path / "accuracy.md").read_text().count("\n|") >= 6
    assert (tmp_path / "accuracy.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


@pytest.mark.parametrize("argv,expect", [
    (["--knobs", "bogus"], "unknown knob 'bogus'"),
    (["--knobs", ","], "empty list"),
    (["--levels", "8:4"], "is empty"),
    (["--levels", ""], "is empty"),
    (["--levels", "0,4"], "must lie in [1, 64]"),
    (["--levels", "a,b"], "expected numbers"),
    (["--repeats", "0"], "--repeats"),
    (["--study", "speed"], "unknown study"),
    (["--size", "0x4"], "size[0]"),
])
def test_bench_refuses_nonsense(tmp_path, capsys, argv, expect):
    code, _, err = run_cli(capsys, "bench", *argv, "-o", str(tmp_path / "out"))
    assert_one_line_error(code, err, expect)
    assert not (tmp_path / "out" / "accuracy.csv").exists()


def test_the_search_front_is_plain_dominance_and_transitive():
    from vkd20.report.search import dominates, front

    rng = np.random.default_rng(2)
    rows = [{"gpu_ms": float(g), "flip": float(f)} for g, f in rng.uniform(1, 100, (60, 2))]
    rows += [dict(rows[0])]                                   # an exact tie is not domination
    on = front(rows)
    assert (0 in on) == (len(rows) - 1 in on)                  # twins share their fate
    for i, a in enumerate(rows):
        beaten = any(dominates(b, a) for j, b in enumerate(rows) if j != i)
        assert (i in on) == (not beaten)
    for a in rows:                                            # transitivity of the rule itself
        for b in rows:
            for c in rows:
                if dominates(a, b) and dominates(b, c):
                    assert dominates(a, c)

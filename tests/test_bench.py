"""Issue 7: the accuracy-versus-time study on a small grid, and its refusal of nonsense."""

from __future__ import annotations

import csv

import numpy as np
import pytest

from tests.test_cli import assert_one_line_error, run_cli
from vkd20.scene.schema import load_scene
from vkd20.studies.accuracy import COLUMNS, Config, accuracy_study, pareto_front
from vkd20.studies.common import LAB, RELIEF, flip_error, psnr


@pytest.fixture(scope="module")
def rows(renderer):
    cfgs = ([Config("default", "default"), Config("sub", "16", (("displacement.subdivide", 16),))]
            + [Config("inner", f"{v}", (*LAB, ("displacement.inner", v))) for v in (8, 24, 64)]
            + [Config("relief", name, ch) for name, ch in RELIEF if name in ("flat (no relief)", "parallax 8-32")])
    return accuracy_study(renderer, load_scene("tessellated"), cfgs, (96, 96), repeats=1, warmup=0)


def test_error_falls_as_the_tessellation_level_rises(rows):
    by = {r["setting"]: r for r in rows if r["knob"] == "inner"}
    assert by["8"]["flip_mean"] > by["24"]["flip_mean"] > by["64"]["flip_mean"]
    assert by["8"]["depth_err_mean"] > by["24"]["depth_err_mean"] > by["64"]["depth_err_mean"]
    assert by["8"]["triangles"] < by["24"]["triangles"] < by["64"]["triangles"]
    for r in rows:
        assert np.isfinite(r["flip_mean"]) and r["gpu_ms_median"] > 0 and r["wall_ms_median"] > 0
        assert r["gpu_ms_float_median"] > 0          # the float path, timed beside the 8-bit one


def test_relief_techniques_are_measured_against_the_same_truth(rows):
    by = {r["setting"]: r for r in rows if r["knob"] == "relief"}
    assert by["parallax 8-32"]["flip_mean"] < by["flat (no relief)"]["flip_mean"]
    assert by["parallax 8-32"]["triangles"] == by["flat (no relief)"]["triangles"] == 20
    assert by["parallax 8-32"]["depth_err_mean"] == ""            # depth is only compared for displacement


def test_relief_study_writes_one_row_per_camera_and_technique(tmp_path, capsys):
    code, out, err = run_cli(capsys, "bench", "--study", "relief", "--quick", "--size", "48x48", "--repeats", "1",
                             "--warmup", "0", "-o", str(tmp_path))
    assert code == 0, err
    with open(tmp_path / "relief.csv") as f:
        got = list(csv.DictReader(f))
    assert len(got) == 4 * len(RELIEF)
    assert all(np.isfinite(float(r["flip"])) and float(r["gpu_ms"]) > 0 for r in got)
    grazing = {r["technique"]: float(r["flip"]) for r in got if r["camera"] == "close-up 80 deg"}
    assert grazing["displacement (default)"] < grazing["flat (no relief)"]
    assert "Cheapest within" in (tmp_path / "relief.md").read_text()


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


def test_the_accuracy_front_is_plain_dominance():
    def row(t, e):
        return {"gpu_ms_median": t, "flip_mean": e}
    rows = [row(1, 0.5), row(2, 0.2), row(3, 0.3), row(4, 0.1), row(2, 0.2), row(4.05, 0.1002), row(10, 0.05)]
    # 2 is slower and worse than 1; 5 is slower and worse than 3; the twins 1 and 4 both stay
    assert pareto_front(rows) == {0, 1, 3, 4, 6}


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
    from vkd20.studies.search import dominates, front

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


def test_bench_output_that_is_a_file_is_one_line(tmp_path, capsys):
    (tmp_path / "out").write_text("mine")
    code, _, err = run_cli(capsys, "bench", "--study", "profile", "-o", str(tmp_path / "out"))
    assert_one_line_error(code, err, "cannot make the output folder")
    assert (tmp_path / "out").read_text() == "mine"

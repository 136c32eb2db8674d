"""Issue 49: `vkd20 batch` renders a folder or a manifest of jobs on a pool of workers (or a Dask cluster) with
the pixels `vkd20 render` gives, each job exactly once even when a worker is killed, a bad file one record,
a re-run skipping what is done, Ctrl-C leaving a whole report and no partial file."""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from tests.test_cli import assert_one_line_error
from vkd20.cli import main

MODELS = Path(__file__).resolve().parent / "models"
SMALL = ["--size", "64x64", "--samples", "1"]


def _folder(tmp_path: Path, names=("BoxTextured.glb", "cube.OBJ", "rabbit.obj", "rabbit.mtl")) -> Path:
    folder = tmp_path / "assets"
    (folder / "sub").mkdir(parents=True)
    for n in names:
        shutil.copy(MODELS / n, folder / ("sub" if n.startswith("rabbit") else "") / n)
    return folder


def _records(out: Path) -> tuple[list[dict], dict]:
    lines = [json.loads(line) for line in (out / "report.jsonl").read_text().splitlines()]
    return [r for r in lines if "summary" not in r], lines[-1]["summary"]


def _pixels(path: Path) -> np.ndarray:
    return np.asarray(Image.open(path).convert("RGB")).astype(int)


def _no_temporaries(out: Path) -> None:
    assert not [p for p in out.rglob(".*") if ".tmp" in p.name or ".old" in p.name], list(out.rglob(".*"))


def test_the_pool_and_a_local_dask_cluster_render_what_render_renders(tmp_path, capsys):
    """A manifest of four jobs (three models, one die scene, with their own flags): the local pool of 2 and a
    Dask LocalCluster of 2 processes write the pixels `vkd20 render` writes for each job, sidecars with the
    job's key, outputs named after the models."""
    folder = _folder(tmp_path)
    manifest = tmp_path / "jobs.toml"
    manifest.write_text(f'''[defaults]
size = "64x64"
samples = 1
[[job]]
model = "{folder / 'BoxTextured.glb'}"
camera = "30,20,4"
[[job]]
model = "{folder / 'cube.OBJ'}"
[[job]]
model = "{folder / 'sub' / 'rabbit.obj'}"
output = "sub/rabbit-side.png"
camera = "90,10,4"
[[job]]
scene = "lab3-1-texture"
output = "die.png"
set = {{ "camera.fov_y" = 30.0 }}
''')
    pool, dask = tmp_path / "pool", tmp_path / "dask"
    assert main(["batch", str(manifest), "-o", str(pool), "--workers", "2"]) == 0
    assert main(["batch", str(manifest), "-o", str(dask), "--cluster", "local:2"]) == 0
    capsys.readouterr()
    singles = {"BoxTextured.png": [str(folder / "BoxTextured.glb"), "--camera", "30,20,4"],
               "cube.png": [str(folder / "cube.OBJ")],
               "sub/rabbit-side.png": [str(folder / "sub" / "rabbit.obj"), "--camera", "90,10,4"],
               "die.png": ["--scene", "lab3-1-texture", "--set", "camera.fov_y=30.0"]}
    for name, argv in singles.items():
        one = tmp_path / "one.png"
        assert main(["render", *argv, *SMALL, "-o", str(one)]) == 0
        for out in (pool, dask):
            assert np.abs(_pixels(out / name) - _pixels(one)).max() <= 1, (out, name)
            assert len(json.loads((out / f"{name}.json").read_text())["batch"]["key"]) == 64
    records, summary = _records(pool)
    assert summary["done"] == 4 and summary["failed"] == 0 and len({r["worker"] for r in records}) <= 2
    # each record says what its worker's renderer holds beside its RSS: after the die, its atlas (28 MiB with mips)
    for r in records + _records(dask)[0]:
        assert r["rss_mb"] > r["held_mb"] >= 0 and (r["held_mb"] > 25 or r["outputs"] != ["die.png"]), r
    assert (pool / "contact.png").is_file() and (dask / "contact.png").is_file()
    capsys.readouterr()


def test_a_corrupt_model_among_good_ones_is_its_one_record_and_exit_1(tmp_path, capsys):
    folder = _folder(tmp_path)
    (folder / "cut.glb").write_bytes((MODELS / "BoxTextured.glb").read_bytes()[:3000])
    out = tmp_path / "out"
    code = main(["batch", str(folder / "**" / "*"), "-o", str(out), *SMALL, "--workers", "2"])
    err = capsys.readouterr().err
    assert code == 1
    records, summary = _records(out)
    failed = [r for r in records if r["status"] == "failed"]
    assert [r["job"] for r in failed] == ["cut.png"] and "truncated" in failed[0]["error"]
    assert str(folder / "cut.glb") in failed[0]["error"]
    assert sorted(r["job"] for r in records if r["status"] == "done") == ["BoxTextured.png", "cube.png",
                                                                          "sub/rabbit.png"]
    assert (out / "sub" / "rabbit.png").is_file() and not (out / "cut.png").exists()
    assert "failed: cut.png: " in err and summary["failed_jobs"][0].startswith("cut.png: ")
    _no_temporaries(out)


def test_a_second_run_skips_everything_in_a_tenth_of_the_time_and_a_changed_input_is_rendered_again(tmp_path,
                                                                                                 capsys):
    folder = _folder(tmp_path)
    out = tmp_path / "out"
    argv = ["batch", str(folder / "**" / "*.*"), "-o", str(out), *SMALL, "--workers", "2"]
    t0 = time.perf_counter()
    assert main(argv) == 0
    first = time.perf_counter() - t0
    t0 = time.perf_counter()
    assert main(argv) == 0
    second = time.perf_counter() - t0
    _, summary = _records(out)
    assert summary["skipped"] == 3 and summary["done"] == 0
    assert second < 0.1 * first, (first, second)
    mtl = folder / "sub" / "rabbit.mtl"                      # an input the model names: its key changes
    mtl.write_text(mtl.read_text().replace("Kd 1.00000 0.00000 1.00000", "Kd 0 1 0"))
    assert main(argv) == 0
    records, _ = _records(out)
    assert {r["job"]: r["status"] for r in records} == {"BoxTextured.png": "skipped", "cube.png": "skipped",
                                                        "sub/rabbit.png": "done"}
    g = _pixels(out / "sub" / "rabbit.png")
    assert (g[..., 1] > g[..., 0] + 40).sum() > 100           # green now
    assert main([*argv, "--force"]) == 0
    assert _records(out)[1]["done"] == 3
    capsys.readouterr()


def test_a_killed_worker_leaves_every_job_done_exactly_once_and_no_partial_file(tmp_path, capsys):
    """os.kill(SIGKILL) of a worker after its first job, as it renders the next one it was sent: the pool
    replaces it, tries that job once more elsewhere and queues again the one sent ahead; every job's record
    comes once, done; no temporary is left."""
    import dataclasses

    import vkd20.batch as batch
    from vkd20.batch.jobs import glob_jobs

    folder = _folder(tmp_path)
    views = glob_jobs(str(folder / "**" / "*.*"), ["--turntable", "8", "--size", "96x96", "--samples", "1"])
    jobs = [dataclasses.replace(j, name=f"{v}/{j.name}", output=f"{v}/{j.output}", argv=(*j.argv, "--camera",
                                                                                       f"{v * 90},20,4"))
            for v in range(2) for j in views]                # each worker has jobs queued when one is killed
    out = tmp_path / "out"
    pools, records = [], []
    for record in batch.run(jobs, out, workers=2, on_start=pools.append):
        records.append(record)
        if len(records) == 1:
            os.kill(record["worker"], signal.SIGKILL)
    assert sorted(r["job"] for r in records) == sorted(j.name for j in jobs)      # each once
    assert all(r["status"] == "done" for r in records), records
    assert max(r["attempts"] for r in records) == 2 and pools[0].replaced == 1
    for j in jobs:
        with Image.open(out / j.output) as im:
            assert im.n_frames == 8
    _no_temporaries(out)
    capsys.readouterr()


def test_ctrl_c_leaves_a_whole_report_and_no_partial_file_and_a_rerun_completes(tmp_path):
    folder = _folder(tmp_path)
    out = tmp_path / "out"
    argv = [sys.executable, "-m", "vkd20", "batch", str(folder / "**" / "*.*"), "-o", str(out), "--turntable", "12",
            "--size", "96x96", "--samples", "1", "--workers", "1"]
    proc = subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline:               # the first job's record written: the second is under way
        tmp = list(out.glob(".report.jsonl.tmp*")) if out.is_dir() else []
        if tmp and tmp[0].read_text().count("\n") >= 1:
            break
        time.sleep(0.05)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, err
    assert "interrupted" in err and "Traceback" not in err
    records, summary = _records(out)
    assert summary["interrupted"] and 1 <= summary["done"] < 3 and summary["not_run"] >= 1
    _no_temporaries(out)
    for r in records:                                # what is there is whole
        with Image.open(out / r["outputs"][0]) as im:
            assert im.n_frames == 12
    again = subprocess.run(argv, capture_output=True, text=True, timeout=300)
    assert again.returncode == 0, again.stderr
    records, summary = _records(out)
    assert summary["done"] + summary["skipped"] == 3 and summary["skipped"] >= 1


@pytest.mark.parametrize("content,message", [
    ('[[job]]\nmodel = "a.glb"\nzoom = 2\n', "job 1: unknown key 'zoom'"),
    ('[[job]]\nmodel = "a.glb"\n[[job]]\nmodel = "b/a.glb"\n', "two jobs write a.png"),
    ('[[job]]\noutput = "x.png"\n', "job 1: a job names a model or a scene"),
    ('[[job]]\nmodel = "a.glb"\noutput = "../x.png"\n', "expected a path inside the output folder"),
    ('[[job]]\nmodel = "a.glb"\nsize = "big"\n', "--size: expected WxH"),
    ("[job\n", "not TOML"),
])
def test_a_bad_manifest_is_one_line_and_exit_2(tmp_path, capsys, content, message):
    manifest = tmp_path / "jobs.toml"
    manifest.write_text(content)
    code = main(["batch", str(manifest), "-o", str(tmp_path / "out")])
    assert_one_line_error(code, capsys.readouterr().err, message)
    assert not (tmp_path / "out").exists()


def test_a_jsonl_manifest_and_a_glob_that_finds_nothing(tmp_path, capsys):
    manifest = tmp_path / "jobs.jsonl"
    manifest.write_text(json.dumps({"model": str(MODELS / "cube.OBJ"), "size": "32x32", "samples": 1,
                                    "set": {"light.intensity": 0.3}}) + "\n\n" + "{not json\n")
    assert_one_line_error(main(["batch", str(manifest), "-o", str(tmp_path / "o")]), capsys.readouterr().err,
                          "jobs.jsonl:3: not JSON")
    manifest.write_text(manifest.read_text().split("\n\n")[0] + "\n")
    assert main(["batch", str(manifest), "-o", str(tmp_path / "o"), "--workers", "1"]) == 0
    side = json.loads((tmp_path / "o" / "cube.png.json").read_text())
    assert side["scene"]["light"]["intensity"] == 0.3 and side["size"] == [32, 32]
    capsys.readouterr()
    assert_one_line_error(main(["batch", str(tmp_path / "none" / "*.glb"), "-o", str(tmp_path / "o")]),
                          capsys.readouterr().err, "no .glb, .gltf or .obj file matches")


def test_outputs_to_an_fsspec_url_are_the_folders_and_a_rerun_skips_them(tmp_path, capsys):
    """-o file:///...: each job rendered into a local temporary and uploaded (image, then sidecar), the report
    and the contact sheet after; the same pixels as a folder's, and a re-run reads the keys back."""
    folder = _folder(tmp_path, ("BoxTextured.glb", "cube.OBJ"))
    url, local = f"file://{tmp_path / 'remote'}", tmp_path / "local"
    for target in (url, str(local)):
        assert main(["batch", str(folder / "*"), "-o", target, *SMALL, "--workers", "1"]) == 0
    for name in ("BoxTextured.png", "cube.png"):
        assert np.array_equal(_pixels(tmp_path / "remote" / name), _pixels(local / name))
    assert (tmp_path / "remote" / "contact.png").is_file()
    assert main(["batch", str(folder / "*"), "-o", url, *SMALL, "--workers", "1"]) == 0
    assert _records(tmp_path / "remote")[1]["skipped"] == 2
    _no_temporaries(tmp_path / "remote")
    capsys.readouterr()

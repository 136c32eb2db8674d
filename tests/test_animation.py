"""Issue 20: many frames from one process -- `render --turntable N` / `--path`, every container, one sidecar,
atomic like single frames, bad input refused before the first frame, memory flat, and Renderer.render_many."""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

import vkd20.renderer as renderer_module
from tests.test_cli import assert_one_line_error, run_cli
from vkd20.errors import UserError
from vkd20.output.animations import AnimationWriter
from vkd20.scene.motion import MAX_FRAMES, turntable
from vkd20.scene.schema import load_scene, with_overrides

SMALL = ["--size", "48x48", "--samples", "1"]


def _frames(path: Path) -> list[np.ndarray]:
    im = Image.open(path)
    out = []
    for i in range(getattr(im, "n_frames", 1)):
        im.seek(i)
        out.append(np.asarray(im.convert("RGB")).copy())
    return out


def _leftovers(folder: Path) -> list[str]:
    return sorted(p.name for p in folder.iterdir() if p.name.startswith("."))


def test_turntable_webp_has_distinct_frames_and_frame_0_is_the_single_render(tmp_path, capsys):
    out = tmp_path / "spin.webp"
    code, stdout, err = run_cli(capsys, "render", "--turntable", "12", *SMALL, "-o", str(out))
    assert code == 0, err
    assert stdout.strip() == str(out)
    frames = _frames(out)
    assert len(frames) == 12
    assert len({f.tobytes() for f in frames}) == 12                     # every frame is another view
    single = tmp_path / "one.png"
    assert run_cli(capsys, "render", *SMALL, "-o", str(single))[0] == 0
    ref = np.asarray(Image.open(single).convert("RGB")).astype(int)
    assert np.abs(frames[0].astype(int) - ref).max() <= 1                # lossless: the same pixels
    side = json.loads((tmp_path / "spin.webp.json").read_text())
    assert side["animation"]["frames"] == 12 and side["animation"]["kind"] == "webp"
    assert side["animation"]["frames_per_second"] > 0
    assert [f["frame"] for f in side["frames"]] == list(range(12))
    assert all("gpu_ms" in f["timings"] for f in side["frames"])
    eyes = np.array([f["camera"]["eye"] for f in side["frames"]])
    target = np.array(side["scene"]["camera"]["target"])
    radii = np.linalg.norm(eyes - target, axis=1)
    assert np.allclose(radii, radii[0]) and np.allclose(eyes[:, 1], eyes[0, 1])   # an orbit about +Y
    assert _leftovers(tmp_path) == []


@pytest.mark.parametrize("suffix,count", [(".png", 6), (".gif", 6)])
def test_apng_and_gif_hold_every_frame(tmp_path, capsys, suffix, count):
    out = tmp_path / f"spin{suffix}"
    code, _, err = run_cli(capsys, "render", "--turntable", str(count), *SMALL, "-o", str(out))
    assert code == 0, err
    frames = _frames(out)
    assert len(frames) == count and len({f.tobytes() for f in frames}) == count


def test_npy_is_one_float_array_and_a_folder_holds_numbered_pngs(tmp_path, capsys):
    arr = tmp_path / "spin.npy"
    assert run_cli(capsys, "render", "--turntable", "4", *SMALL, "-o", str(arr))[0] == 0
    a = np.load(arr)
    assert a.shape == (4, 48, 48, 4) and a.dtype == np.float32 and np.isfinite(a).all()
    folder = tmp_path / "frames"
    code, _, err = run_cli(capsys, "render", "--turntable", "4", *SMALL, "-o", f"{folder}/")
    assert code == 0, err
    names = sorted(p.name for p in folder.iterdir())
    assert names == ["animation.json", "frame_0000.png", "frame_0001.png", "frame_0002.png", "frame_0003.png"]
    png0 = np.asarray(Image.open(folder / "frame_0000.png").convert("RGB")).astype(float) / 255
    from vkd20.colour import srgb_encode

    assert np.abs(srgb_encode(a[0, ..., :3]) - png0).max() < 2.5 / 255     # the same frame, two encodings
    assert _leftovers(tmp_path) == []


def test_a_camera_path_with_interpolation(tmp_path, capsys):
    path = tmp_path / "cams.toml"
    path.write_text("frames_between = 2\n[[camera]]\neye = [3.0, 1.0, 2.0]\n[[camera]]\neye = [0.0, 1.0, 3.5]\n"
                    "fov_y = 30.0\n")
    out = tmp_path / "p.webp"
    code, _, err = run_cli(capsys, "render", "--path", str(path), *SMALL, "-o", str(out))
    assert code == 0, err
    side = json.loads((tmp_path / "p.webp.json").read_text())
    eyes = [f["camera"]["eye"] for f in side["frames"]]
    assert len(eyes) == 4 and eyes[0] == [3.0, 1.0, 2.0] and eyes[-1] == [0.0, 1.0, 3.5]
    assert np.allclose(eyes[1], [2.0, 1.0, 2.5])                           # a third of the way
    assert side["frames"][-1]["camera"]["fov_y"] == 30.0


def test_turntable_through_the_gl_twin(tmp_path, capsys):
    out = tmp_path / "gl.webp"
    code, _, err = run_cli(capsys, "render", "--api", "gl", "--turntable", "4", *SMALL, "-o", str(out))
    assert code == 0, err
    assert len(_frames(out)) == 4
    assert json.loads((tmp_path / "gl.webp.json").read_text())["api"] == "gl"


@pytest.mark.parametrize("argv,expect", [
    (["--turntable", "0"], f"from 1 to {MAX_FRAMES}"),
    (["--turntable", "-3"], f"from 1 to {MAX_FRAMES}"),
    (["--turntable", str(MAX_FRAMES + 1)], f"from 1 to {MAX_FRAMES}"),
    (["--turntable", "4", "--fps", "0"], "--fps"),
    (["--turntable", "4", "--fps", "nan"], "--fps"),
    (["--turntable", "4", "--path", "x.toml"], "give one"),
    (["--path", "missing.toml"], "no such file"),
    (["--turntable", "4", "-o", "spin.jpg"], "an animation is written as"),
    (["--turntable", "4", "--profile"], "single frames"),
])
def test_bad_animation_input_is_refused_before_any_frame(tmp_path, capsys, monkeypatch, argv, expect):
    monkeypatch.chdir(tmp_path)
    rendered = []
    monkeypatch.setattr(renderer_module.Renderer, "render", lambda *a, **k: rendered.append(1))
    args = argv if "-o" in argv else [*argv, "-o", "spin.webp"]
    code, _, err = run_cli(capsys, "render", *SMALL, *args)
    assert_one_line_error(code, err, expect)
    assert rendered == [] and sorted(os.listdir(tmp_path)) == []


@pytest.mark.parametrize("text,expect", [
    ("[[camera]\neye = [1, 2, 3]\n", "not valid TOML"),
    ("frames_between = 1\n", "at least one [[camera]]"),
    ("[[camera]]\neye = [1, 2, 3]\nzoom = 2\n", "camera[0].zoom is not a camera key"),
    ("[[camera]]\neye = [1, 2, 3]\n[[camera]]\neye = [0, 0, 0]\n", "camera[1]"),
    ("frames_between = -1\n[[camera]]\neye = [1, 2, 3]\n", "frames_between"),
    ("speed = 3\n[[camera]]\neye = [1, 2, 3]\n", "unknown key 'speed'"),
])
def test_bad_path_files_name_the_key(tmp_path, capsys, monkeypatch, text, expect):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "cams.toml").write_text(text)
    code, _, err = run_cli(capsys, "render", "--path", "cams.toml", *SMALL, "-o", "p.webp")
    assert_one_line_error(code, err, expect)
    assert sorted(os.listdir(tmp_path)) == ["cams.toml"]


def test_a_folder_output_that_is_not_empty_is_refused(tmp_path, capsys):
    folder = tmp_path / "frames"
    folder.mkdir()
    (folder / "keep.txt").write_text("mine")
    code, _, err = run_cli(capsys, "render", "--turntable", "2", *SMALL, "-o", f"{folder}/")
    assert_one_line_error(code, err, "not an empty folder")
    assert sorted(os.listdir(folder)) == ["keep.txt"]


@pytest.mark.parametrize("suffix", [".webp", ".gif", "/"])
@pytest.mark.parametrize("failure", [KeyboardInterrupt, RuntimeError])
def test_an_interrupted_animation_leaves_nothing(tmp_path, capsys, monkeypatch, suffix, failure):
    real = renderer_module.Renderer.render_many

    def render_many(self, scenes, **k):          # fails at the third frame, with the fourth in flight
        for i, result in enumerate(real(self, scenes, **k)):
            if i == 2:
                raise failure("stop")
            yield result

    monkeypatch.setattr(renderer_module.Renderer, "render_many", render_many)
    out = f"{tmp_path / 'spin'}{suffix}"
    code, _, err = run_cli(capsys, "render", "--turntable", "6", *SMALL, "-o", out)
    assert code == (130 if failure is KeyboardInterrupt else 1), err
    assert sorted(os.listdir(tmp_path)) == []                              # no file, no temporary, no folder


def test_render_many_and_the_turntable_helper(renderer):
    scene = with_overrides(load_scene("lab3-1-texture"), size=[32, 32], samples=1)
    scenes = turntable(scene, 8)
    assert scenes[0].camera == scene.camera
    assert np.allclose(turntable(scene, 4)[2].camera.eye[0], -scene.camera.eye[0])      # half way round
    results = renderer.render_many(scenes, precision="8bit")
    assert not isinstance(results, list)                                   # made when asked for
    images = [r.rgba8 for r in results]
    assert len(images) == 8 and np.array_equal(images[0], renderer.render(scene, precision="8bit").rgba8)


def test_memory_stays_flat_over_200_frames(renderer, tmp_path):
    """A 200-frame WebP turntable: the encoder takes each frame as it comes, so only the compressed stream
    grows (RSS after the first 50 frames against after 200)."""
    from vkd20.studies.memory import rss_mb

    scene = with_overrides(load_scene("full"), size=[48, 48], samples=1)
    scenes = turntable(scene, 200)
    grown = []
    with AnimationWriter(tmp_path / "long.webp", "webp", len(scenes), 24.0) as w:
        for i, result in enumerate(renderer.render_many(scenes, precision="8bit")):
            w.add(result)
            if i in (49, 199):
                grown.append(rss_mb())
        w.finish({"frames": len(scenes)})
    assert grown[1] - grown[0] < 8.0, grown
    assert len(_frames(tmp_path / "long.webp")) == 200


def _mixed_scenes() -> list:
    """Frames that change what the GPU holds between them: size, effects (another device), precision-relevant
    views, a tessellated and a relief-mesh frame, a moving camera."""
    full = with_overrides(load_scene("full"), size=[48, 48], samples=1)
    spin = turntable(full, 3)
    return [spin[0], with_overrides(load_scene("lab3-1-texture"), size=[32, 40], samples=1), spin[1],
            with_overrides(load_scene("meshrelief"), size=[48, 48], samples=4), with_overrides(spin[2], view="normal"),
            with_overrides(load_scene("lab3-2-envmap"), size=[24, 24], samples=1)]


@pytest.mark.parametrize("precision", ["8bit", "float"])
def test_render_many_with_a_frame_in_flight_gives_render_s_images(renderer, precision):
    """One frame in flight while the next is prepared: every frame as render() draws it alone, whatever the
    frames before it left on the GPU (validation silent: nothing rewritten or freed while in use)."""
    scenes = _mixed_scenes()
    many = [(r.pixels if precision == "8bit" else r.image).copy()
            for r in renderer.render_many(scenes, precision=precision)]
    for scene, got in zip(scenes, many, strict=True):
        alone = renderer.render(scene, precision=precision)
        np.testing.assert_array_equal(got, alone.pixels if precision == "8bit" else alone.image)


def test_an_abandoned_or_failing_render_many_leaves_the_renderer_usable(renderer):
    scenes = turntable(with_overrides(load_scene("full"), size=[40, 40], samples=1), 6)
    gen = renderer.render_many(scenes, precision="8bit")
    first = next(gen)
    next(gen)
    gen.close()                                    # the third frame was in flight: it finishes, nothing leaks
    bad = [scenes[0], with_overrides(scenes[1], size=[16384, 16384], samples=4)]    # refused with frame 0 in flight
    with pytest.raises(UserError, match="GiB of frame memory"):
        list(renderer.render_many(bad, precision="8bit"))
    np.testing.assert_array_equal(renderer.render(scenes[0], precision="8bit").pixels, first.pixels)


def test_one_in_flight_prepares_the_next_frame_before_finishing_this_one():
    """The order of the steps (vkd20/frame/inflight.py): frame i+1 prepared while frame i is in flight, started
    before frame i is handed out; a loop stopped early or failing abandons the frame in flight, once."""
    from vkd20.frame.inflight import one_in_flight

    log = []

    def steps(fail_at=None):
        def prepare(s):
            log.append(f"prepare {s}")
            if s == fail_at:
                raise ValueError(s)
            return s

        return (prepare, lambda s: log.append(f"start {s}") or s, lambda s: log.append(f"finish {s}") or s,
                lambda s: log.append(f"abandon {s}"))

    out = []
    for r in one_in_flight([0, 1, 2], *steps()):
        log.append(f"got {r}")
        out.append(r)
    assert out == [0, 1, 2]
    assert log == ["prepare 0", "start 0", "prepare 1", "finish 0", "start 1", "got 0", "prepare 2", "finish 1",
                   "start 2", "got 1", "finish 2", "got 2"]
    log.clear()
    gen = one_in_flight([0, 1, 2], *steps())
    next(gen)
    gen.close()
    assert log == ["prepare 0", "start 0", "prepare 1", "finish 0", "start 1", "abandon 1"]
    log.clear()
    with pytest.raises(ValueError):
        list(one_in_flight([0, 1, 2], *steps(fail_at=2)))
    assert log[-2:] == ["prepare 2", "abandon 1"]

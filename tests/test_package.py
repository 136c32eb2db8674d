"""Issue 15: the package as a pip user meets it: a wheel that renders anywhere, metadata, CLI and Python API."""

from __future__ import annotations

import io
import json
import os
import subprocess
import sys
import tarfile
import tomllib
import zipfile
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

import vkd20
from tests.test_cli import run_cli
from vkd20.cli import build_parser
from vkd20.colour import srgb_decode
from vkd20.errors import RenderError, UserError
from vkd20.renderer import Renderer
from vkd20.scene.schema import Camera, Scene, load_scene, with_overrides

ROOT = Path(__file__).resolve().parent.parent
PYGLM_LOWER_BOUND = "2.8.0"


def _run(cmd, **kw) -> subprocess.CompletedProcess:
    res = subprocess.run(cmd, capture_output=True, text=True, timeout=300, **kw)
    assert res.returncode == 0, f"{cmd} failed:\n{res.stdout}\n{res.stderr}"
    return res


@pytest.fixture(scope="module")
def wheel(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("wheel")
    res = _run([sys.executable, "-m", "pip", "wheel", "--no-deps", "-q", "-w", str(out), str(ROOT)])
    assert "deprecat" not in (res.stdout + res.stderr).lower(), res.stdout + res.stderr   # our metadata is clean
    (whl,) = out.glob("vkd20-*.whl")
    return whl


def test_wheel_ships_data_shaders_and_types(wheel):
    names = set(zipfile.ZipFile(wheel).namelist())
    for want in ("vkd20/_data/scenes/full.toml", "vkd20/_data/numberline_hires.png", "vkd20/_data/cube-room_posx.png",
                 "vkd20/_shaders/spv/manifest.json", "vkd20/_shaders/glsl/d20.frag", "vkd20/py.typed"):
        assert want in names, want
    manifest = json.loads(zipfile.ZipFile(wheel).read("vkd20/_shaders/spv/manifest.json"))
    assert all(f"vkd20/_shaders/spv/{name}" in names for name in manifest["variants"])
    assert not any("__pycache__" in n or n.startswith("tests/") for n in names)


def test_wheel_renders_from_an_unrelated_directory(wheel, tmp_path):
    """Fresh venv, non-editable install with pyglm at its lower bound, run from a folder with no data/."""
    venv = tmp_path / "venv"
    _run([sys.executable, "-m", "venv", str(venv)])
    py = venv / "bin" / "python"
    _run([str(py), "-m", "pip", "install", "-q", str(wheel), f"pyglm=={PYGLM_LOWER_BOUND}"])
    work = tmp_path / "elsewhere"
    work.mkdir()
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "VKD20_SPV_DIR")}

    def vkd20_cli(*args, ok=True):
        res = subprocess.run([str(py), "-m", "vkd20", *args], capture_output=True, text=True, cwd=work, env=env,
                             timeout=300)
        if ok:
            assert res.returncode == 0, res.stderr
        return res

    assert vkd20_cli("--version").stdout.strip() == f"vkd20 {vkd20.__version__}"
    vkd20_cli("render", "--size", "96x96", "-o", "default.png")
    vkd20_cli("render", "--scene", "lab3-3-normalmap", "--size", "64x64", "-o", "preset.npy")
    img = np.asarray(Image.open(work / "default.png"))
    assert img.shape == (96, 96, 3) and img.std() > 5          # a die on the room, not a blank frame
    side = json.loads((work / "default.png.json").read_text())
    assert side["effects"] == ["texture", "envmap", "pixelrelief"]
    assert all("site-packages" in f for t in side["textures"] for f in t["files"])   # the packaged data
    arr = np.load(work / "preset.npy")
    assert arr.shape == (64, 64, 4) and np.isfinite(arr).all() and arr[..., 3].max() == 1
    # A scene file outside data/ keeping the default environment finds the packaged cube map.
    (work / "mine.toml").write_text('effects = ["texture", "envmap"]\nsize = [48, 48]\n')
    vkd20_cli("render", "--scene", "mine.toml", "-o", "mine.png")
    # Installed, nothing tells a pip user to run make, and the package data is never written.
    res = vkd20_cli("assets", ok=False)
    assert res.returncode == 2 and "-o" in res.stderr and len(res.stderr.strip().splitlines()) == 1
    site = Path(_run([str(py), "-c", "import vkd20, pathlib; print(pathlib.Path(vkd20.__file__).parent)"],
                     env=env, cwd=work).stdout.strip())
    frag = site / "_shaders" / "glsl" / "d20.frag"
    frag.write_text(frag.read_text() + "\n// edited\n")
    res = vkd20_cli("render", "--size", "16x16", "-o", "stale.png", ok=False)
    assert res.returncode == 2 and "reinstall vkd20" in res.stderr and "make" not in res.stderr, res.stderr
    assert not (work / "stale.png").exists()


def test_sdist_carries_what_the_tests_need(tmp_path):
    _run([sys.executable, "-m", "build", "--sdist", "--outdir", str(tmp_path), str(ROOT)])
    (sdist,) = tmp_path.glob("vkd20-*.tar.gz")
    names = {n.split("/", 1)[1] for n in tarfile.open(sdist).getnames() if "/" in n}
    for want in ("tests/conftest.py", "tests/oracle.py", "tests/__init__.py", "data/scenes/full.toml",
                 "shaders/spv/manifest.json", "Makefile", "LICENSE", "pyproject.toml", "examples/port/lab3_1_vk.py",
                 "examples/port/d20.obj", "examples/port/shaders/lab3_4.tese"):
        assert want in names, want
    assert any(n.startswith("tests/golden/") and n.endswith(".png") for n in names)


def test_metadata_bounds_and_license():
    meta = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    assert meta["license"] == "MIT"                                   # an SPDX expression, not a table
    assert f"pyglm>={PYGLM_LOWER_BOUND.rsplit('.', 1)[0]}" in "".join(meta["dependencies"]).replace(" ", "")
    bench = " ".join(meta["optional-dependencies"]["bench"])
    assert all(p in bench for p in ("flip-evaluator", "matplotlib", "tqdm"))
    assert not any(p in " ".join(meta["dependencies"]) for p in ("flip", "matplotlib", "tqdm"))


# ---- the Python API ------------------------------------------------------------------------------
def test_public_names():
    for name in ("Renderer", "RenderResult", "Scene", "load_scene", "with_overrides", "orbit_eye", "__version__"):
        assert name in vkd20.__all__ and name in dir(vkd20)
        assert getattr(vkd20, name) is not None
    with pytest.raises(AttributeError):
        vkd20.no_such_thing  # noqa: B018


def test_closed_renderer_raises_instead_of_crashing():
    r = Renderer()
    r.close()
    r.close()                                           # idempotent
    with pytest.raises(RenderError, match="closed"):
        r.render(load_scene("lab3-1-texture"))
    with pytest.raises(RenderError, match="closed"):
        r.device_info()
    assert "closed" in repr(r)


def test_scene_defaults_are_the_full_preset():
    assert Scene() == load_scene("full")
    assert Scene(effects=("texture",)).background == (0.10, 0.10, 0.12)    # no envmap: the plain colour


def test_overrides_without_dotted_strings():
    s = load_scene("full")
    a = s.replace(camera_eye=(0, 1, 4), displacement={"inner": 8}, size=(32, 48))
    b = with_overrides(s, **{"camera.eye": [0, 1, 4], "displacement.inner": 8, "size": [32, 48]})
    c = s.replace(camera=Camera(eye=(0, 1, 4)), displacement_inner=8, size=(32, 48))
    assert a == b == c and a.camera.eye == (0.0, 1.0, 4.0) and a.size == (32, 48)
    assert s.replace(effects=["texture"]).background == (0.10, 0.10, 0.12)     # environment follows envmap
    with pytest.raises(UserError, match="camera.fov_y"):
        s.replace(camera_fov_y=-1)
    with pytest.raises(UserError, match="unknown key"):
        s.replace(colour=1)


def test_render_result(renderer, tmp_path):
    scene = load_scene("lab3-1-texture").replace(size=(40, 30), samples=1)
    res = renderer.render(scene, precision="8bit", depth=True)
    px = res.rgba8
    assert px.dtype == np.uint8 and px.shape == (30, 40, 4) and res.size == (40, 30)
    # .image is the float64 formula's result exactly, though computed by table
    want = px.astype(np.float64) / 255
    want[..., :3] = srgb_decode(want[..., :3])
    assert res.image.dtype == np.float32 and np.array_equal(res.image, want.astype(np.float32))
    assert res.depth.shape == (30, 40) and res.depth.dtype == np.float32
    covered = px[..., 3] > 0
    dist = np.linalg.norm(scene.camera.eye)
    assert np.all(np.isinf(res.depth[~covered])) and covered.any()
    assert np.all((res.depth[covered] > dist - 1.0) & (res.depth[covered] < dist))   # circumradius 1, front half
    assert np.array_equal(np.asarray(res.to_pil()), px[..., :3]) and res.to_pil(alpha=True).mode == "RGBA"
    assert np.array_equal(np.asarray(Image.open(io.BytesIO(res._repr_png_()))), px[..., :3])
    out = res.save(tmp_path / "x.png")
    assert np.array_equal(np.asarray(Image.open(out)), px[..., :3])
    assert json.loads(Path(f"{out}.json").read_text())["size"] == [40, 30]
    r = repr(res)
    assert r.startswith("<RenderResult 40x30 shaded texture 8-bit") and len(r) < 100
    flt = renderer.render(scene)
    assert flt.depth is None and flt.pixels is None
    assert np.abs(flt.rgba8.astype(int) - px.astype(int)).max() <= 3     # float frame encoded like the target


# ---- the command line ----------------------------------------------------------------------------
def test_every_option_has_help():
    parser = build_parser()
    subs = next(a for a in parser._actions if a.__class__.__name__ == "_SubParsersAction")
    for name, sub in subs.choices.items():
        for action in sub._actions:
            assert action.help, f"{name} {action.option_strings or action.dest} has no help"
    render_help = subs.choices["render"].format_help()
    assert "OUT.png.json" in render_help and "(default: d20.png)" in render_help


def test_set_reaches_top_level_keys(tmp_path, capsys):
    from vkd20.model.mesh import d20
    from vkd20.model.obj import write_obj

    obj = tmp_path / "die.obj"
    write_obj(d20(), obj)
    out = tmp_path / "o.png"
    code, _, err = run_cli(capsys, "render", "-o", str(out), "--set", f"mesh='{obj}'", "--set", 'effects=["texture"]',
                           "--set", "size=[24, 20]", "--set", "samples=1")
    assert code == 0, err
    side = json.loads(Path(f"{out}.json").read_text())
    assert side["scene"]["mesh"] == str(obj) and side["effects"] == ["texture"] and side["size"] == [24, 20]


def test_cube_prefix_found_in_packaged_data_from_a_scene_elsewhere(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "s.toml").write_text('effects = ["envmap"]\nsize = [24, 24]\nsamples = 1\n')
    code, _, err = run_cli(capsys, "render", "--scene", "s.toml", "-o", "o.png")
    assert code == 0, err
    side = json.loads((tmp_path / "o.png.json").read_text())
    assert side["textures"][0]["files"][0].endswith("cube-room_posx.png")


def test_progress_lines_when_not_a_terminal(capsys):
    from vkd20.progress import iterate

    assert list(iterate(["a", "b"], "work")) == ["a", "b"]
    err = capsys.readouterr().err.splitlines()
    assert err == ["work [1/2] a", "work [2/2] b"]


def test_a_scene_built_in_python_is_checked_like_a_file(renderer):
    from vkd20.scene.schema import Camera

    with pytest.raises(UserError, match=r"camera.eye\[2\]: must lie within"):
        renderer.render(Scene(camera=Camera(eye=(0.0, 0.0, 1e151))))
    with pytest.raises(UserError, match="expected a vkd20 Scene"):
        renderer.render({"effects": ["texture"]})

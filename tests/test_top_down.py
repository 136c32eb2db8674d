"""Issue 23 (in part): top-down and bottom-up views render, oriented as docs/robustness.md says: an up
vector parallel to the viewing direction falls back to the limit of the orbit (a warning says so), and
`--camera AZ,+-90,D` keeps the azimuth as the view's roll."""

from __future__ import annotations

import json

import numpy as np
import pytest

from tests.test_cli import run_cli
from vkd20.scene.camera import effective_up
from vkd20.scene.schema import load_scene, with_overrides


def _screen(side: dict, point) -> np.ndarray:
    """Pixel (x, y) of a world point, row 0 at the top, from the sidecar's matrices."""
    m = side["matrices"]
    clip = np.array(m["projection"]) @ np.array(m["view"]) @ np.array(m["model"]) @ np.array([*point, 1.0])
    w, h = side["size"]
    return np.array([(clip[0] / clip[3] + 1) * w / 2, (clip[1] / clip[3] + 1) * h / 2])


@pytest.mark.parametrize("eye,far_side", [((0.0, 4.0, 0.0), (0.0, 0.0, -1.0)), ((0.0, -4.0, 0.0), (0.0, 0.0, 1.0))])
def test_straight_down_or_up_with_the_usual_up_renders(render, eye, far_side):
    res = render({"effects": ["texture"], "size": [64, 64], "samples": 1, "camera": {"eye": list(eye)}})
    side = res.sidecar
    assert any("parallel to the viewing direction" in w for w in side["warnings"])
    assert res.image[32, 32, 3] == 1.0                               # the die covers the centre
    x, y = _screen(side, far_side)
    assert y < 32 and abs(x - 32) < 1                                # the far side is up on the screen
    assert np.isfinite(np.array(side["matrices"]["view"])).all()


def test_effective_up_keeps_a_usable_up():
    cam = load_scene("full").camera
    assert effective_up(cam) == (tuple(cam.up), False)
    top = with_overrides(load_scene("full"), camera_eye=[0.0, 3.0, 0.0]).camera
    assert effective_up(top) == ((0.0, 0.0, -1.0), True)
    side = with_overrides(load_scene("full"), camera_eye=[3.0, 0.0, 0.0], camera_up=[1.0, 0.0, 0.0]).camera
    assert effective_up(side) == ((0.0, 1.0, 0.0), True)


@pytest.mark.parametrize("az", [0, 90])
def test_camera_flag_at_90_degrees_keeps_the_azimuth(tmp_path, capsys, az):
    out = tmp_path / "top.png"
    code, _, err = run_cli(capsys, "render", "--camera", f"{az},90,4", "--size", "48x48", "--samples", "1",
                           "--effects", "texture", "-o", str(out))
    assert code == 0, err
    side = json.loads((tmp_path / "top.png.json").read_text())
    assert side["warnings"] == []                                    # the flag gives a defined up itself
    away = (-np.sin(np.radians(az)), 0.0, -np.cos(np.radians(az)))  # the far side from the eye's azimuth
    x, y = _screen(side, away)
    assert y < 24 and abs(x - 24) < 1
    code, _, err = run_cli(capsys, "render", "--camera", f"{az},-90,4", "--size", "48x48", "--samples", "1",
                           "--effects", "texture", "-o", str(out))
    assert code == 0, err


def test_camera_flag_beyond_90_degrees_is_refused(tmp_path, capsys):
    code, _, err = run_cli(capsys, "render", "--camera", "0,91,4", "-o", str(tmp_path / "x.png"))
    assert code == 2 and "within -90 and 90" in err


# ---- inputs a user has (issue 23): every common image mode where an 8-bit image is accepted -----------
@pytest.mark.parametrize("mode", ["L", "LA", "P", "RGB", "CMYK", "I;16"])
def test_albedo_in_any_common_mode_renders_like_its_rgb(render, tmp_path, mode):
    from PIL import Image

    rng = np.random.default_rng(3)
    grey = rng.integers(0, 256, (32, 64), dtype=np.uint8)
    rgb = Image.fromarray(np.dstack([grey, grey, grey]))
    if mode == "I;16":
        img = Image.fromarray(grey.astype(np.uint16) * 257)
    elif mode == "P":
        img = rgb.convert("P", palette=Image.Palette.ADAPTIVE, colors=256)
    else:
        img = Image.fromarray(grey).convert(mode)
    path = tmp_path / f"albedo.{'tif' if mode == 'CMYK' else 'png'}"
    img.save(path)
    rgb.save(tmp_path / "ref.png")
    scene = {"effects": ["texture"], "size": [48, 48], "samples": 1}
    a = render({**scene, "textures": {"albedo": str(path)}}, precision="8bit").rgba8
    b = render({**scene, "textures": {"albedo": str(tmp_path / "ref.png")}}, precision="8bit").rgba8
    tol = 40 if mode == "P" else 2          # a palette quantises the colours
    assert np.abs(a.astype(int) - b.astype(int)).max() <= tol, mode


def test_a_sigma_below_the_floor_is_no_filter(render):
    from vkd20.effects.displacement import gaussian_filtered

    h = (np.random.default_rng(1).random((16, 16)) * 65535).astype(np.uint16)
    assert np.array_equal(gaussian_filtered(h, 2, 0.0), h.astype(np.float32) * np.float32(1 / 65535))
    res = render({"effects": ["displacement"], "size": [32, 32], "samples": 1, "displacement": {"sigma": 0.0}})
    assert res.image[16, 16, 3] == 1.0

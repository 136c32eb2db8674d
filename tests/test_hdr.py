"""HDR environments (.hdr, .exr panoramas) and the [output] tone mapping: the panorama's mapping against the
glTF Sample Viewer's formula, the cube against the function the panorama was made of, the white furnace lit
by an .exr, radiance above 1 kept through both effects, and the PNG as the operator of the .npy's radiance."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from vkd20.assets import hdr
from vkd20.assets.cubes import face_directions
from vkd20.colour import encode_rgba8, tonemap
from vkd20.errors import UserError
from vkd20.scene.schema import scene_from_dict


def _panorama(f, width: int) -> np.ndarray:
    """f(directions) sampled at the texel centres of a width x width/2 panorama, by the Sample Viewer's
    mapping inverted: u = 1/2 + atan2(z, x) / 2pi, v = acos(y) / pi."""
    h = width // 2
    u, v = np.meshgrid((np.arange(width) + 0.5) / width, (np.arange(h) + 0.5) / h)
    phi, theta = (u - 0.5) * 2 * np.pi, v * np.pi
    d = np.stack([np.sin(theta) * np.cos(phi), np.cos(theta), np.sin(theta) * np.sin(phi)], axis=-1)
    return f(d).astype(np.float32)


def _write(path: Path, image: np.ndarray) -> Path:
    oiio = pytest.importorskip("OpenImageIO")
    h, w, c = image.shape
    out = oiio.ImageOutput.create(str(path))
    assert out is not None and out.open(str(path), oiio.ImageSpec(w, h, c, "float"))
    assert out.write_image(np.ascontiguousarray(image, np.float32))
    out.close()
    return path


def _smooth(d: np.ndarray) -> np.ndarray:
    return np.stack([1.5 + d[..., 0], 1.2 + 0.8 * d[..., 1] ** 2, 2.0 + d[..., 2] * d[..., 0]], axis=-1)


# ---- the mapping and the conversion ------------------------------------------------------------------
def test_the_panorama_mapping_is_the_sample_viewers():
    """+X at the centre, +Z at u = 3/4, -Z at 1/4, -X on the seam, +Y the top row, -Y the bottom."""
    d = np.array([[1, 0, 0], [0, 0, 1], [0, 0, -1], [-1, 0, 1e-9], [0, 1, 0], [0, -1, 0], [1, 1, 0]], float)
    u, v = hdr.direction_to_uv(d)
    np.testing.assert_allclose(u[:4], [0.5, 0.75, 0.25, 1.0], atol=1e-9)
    np.testing.assert_allclose(v, [0.5, 0.5, 0.5, 0.5, 0.0, 1.0, 0.25], atol=1e-9)


@pytest.mark.parametrize("suffix, step", [(".exr", 0.0), (".hdr", 2.0**-7)])
def test_a_panoramas_cube_holds_the_function_it_was_made_of(tmp_path, suffix, step):
    """A smooth radiance written as a 512 x 256 panorama and read back: every cube texel within 2e-3 of the
    function at its direction (relative), plus for Radiance's RGBE the step of its 8-bit mantissas, which
    share the largest channel's exponent (up to 2^-7 of that channel, truncated)."""
    path = _write(tmp_path / f"env{suffix}", _panorama(_smooth, 512))
    from vkd20.textures.environment import linear_cube

    cube = linear_cube([path])
    assert cube.shape == (6, 128, 128, 3) and cube.dtype == np.float32 and np.isfinite(cube).all()
    want = np.stack([_smooth(d / np.linalg.norm(d, axis=-1, keepdims=True)) for d in
                     (face_directions(f, 128) for f in range(6))])
    bound = 2e-3 * want + step * want.max(axis=-1, keepdims=True)
    excess = np.abs(cube - want) / bound
    assert np.quantile(excess, 0.999) < 1 and excess.max() < 2, (np.quantile(excess, 0.999), excess.max())



def _patterned(d: np.ndarray) -> np.ndarray:
    """Bright at +Y (4.5), dim at -Y (0.5); a steep but continuous ramp across the panorama's seam (-X); and 24
    stripes around the vertical axis."""
    phi = np.arctan2(d[..., 2], d[..., 0])
    ramp = 0.5 * np.tanh(20 * np.sin(phi)) * (1 - d[..., 1] ** 2)
    stripes = 0.25 * np.sin(24 * phi) * (1 - d[..., 1] ** 2)
    return np.repeat((2.5 + 2 * d[..., 1] + ramp + stripes)[..., None], 3, axis=-1)


def test_a_panoramas_seam_poles_and_detail_survive_the_conversion(tmp_path):
    """A ramp across the seam (u wraps there: clamped, the seam's column of texels reads one side twice), poles of
    different radiance (v clamps there: unclamped, the top row reads the bottom one) and stripes 21 texels apart
    (a panorama halved once more than it needs blurs them): every cube texel within 0.5% of the function."""
    path = _write(tmp_path / "stripes.exr", _panorama(_patterned, 512))
    from vkd20.textures.environment import linear_cube

    cube = linear_cube([path])
    want = np.stack([_patterned(d / np.linalg.norm(d, axis=-1, keepdims=True)) for d in
                     (face_directions(f, 128) for f in range(6))])
    rel = np.abs(cube - want) / want
    assert rel.max() < 0.005, float(rel.max())

def test_a_bright_spot_lands_on_the_face_the_spec_picks(tmp_path):
    """A sun of radiance 50 at direction (0.3, 0.2, 0.93) in a dark panorama: the cube's brightest texel is on
    +Z (layer 4: |z| largest), where the face table puts that direction, and radiance above 1 is kept."""
    sun = np.array([0.3, 0.2, 0.93]) / np.linalg.norm([0.3, 0.2, 0.93])
    pano = _panorama(lambda d: np.where((d @ sun > 0.999)[..., None], 50.0, 0.01) * np.ones(3), 1024)
    cube = hdr.equirect_to_cube(pano)
    face = np.unravel_index(np.argmax(cube[..., 0]), cube.shape[:3])[0]
    assert face == 4 and cube.max() > 10
    d = face_directions(4, cube.shape[1])
    d = d / np.linalg.norm(d, axis=-1, keepdims=True)
    centre = (d * np.maximum(cube[4, ..., :1] - 1, 0)).sum(axis=(0, 1))     # the sun-weighted mean direction
    assert np.degrees(np.arccos(centre @ sun / np.linalg.norm(centre))) < 0.5


def test_a_large_panorama_is_area_filtered_not_aliased():
    """A 4096-wide panorama of 1-texel stripes (0 and 2 alternating columns) converts to 512 faces of 1
    (to 2%): each cube texel averages the panorama texels under it (point sampling gives 0s and 2s)."""
    pano = np.zeros((2048, 4096, 3), np.float32)
    pano[:, ::2] = 2.0
    cube = hdr.equirect_to_cube(pano)
    assert cube.shape[1] == hdr.MAX_FACE
    side = cube[:4, 128:384, 128:384]       # the side faces' middles, where columns are not squeezed
    assert np.abs(side - 1.0).max() < 0.02


def test_face_size_follows_the_panorama_within_bounds():
    assert [hdr.face_size(w) for w in (32, 512, 1000, 2048, 8192)] == [16, 128, 128, 512, 512]


# ---- bad input ------------------------------------------------------------------------------------------
def test_bad_panoramas_are_one_line_errors(tmp_path):
    (tmp_path / "bad.hdr").write_bytes(b"#?RADIANCE\ngarbage")
    with pytest.raises(UserError, match="cannot decode HDR image .*bad.hdr"):
        hdr.read_equirect(tmp_path / "bad.hdr")
    with pytest.raises(UserError, match="environment not found"):
        hdr.read_equirect(tmp_path / "missing.exr")
    _write(tmp_path / "square.exr", np.ones((32, 32, 3), np.float32))
    with pytest.raises(UserError, match="twice as wide as high"):
        hdr.read_equirect(tmp_path / "square.exr")
    nan = np.ones((16, 32, 3), np.float32)
    nan[3, 4, 1] = np.nan
    _write(tmp_path / "nan.exr", nan)
    with pytest.raises(UserError, match="non-finite"):
        hdr.read_equirect(tmp_path / "nan.exr")


def test_without_openimageio_the_error_says_what_to_install(tmp_path, monkeypatch):
    monkeypatch.setitem(sys.modules, "OpenImageIO", None)       # import fails as if not installed
    with pytest.raises(UserError, match=r"pip install 'vkd20\[hdr\]'"):
        hdr.read_equirect(_write_plain(tmp_path))


def _write_plain(tmp_path: Path) -> Path:
    p = tmp_path / "x.hdr"
    p.write_bytes(b"#?RADIANCE\n")
    return p


def test_the_cli_refuses_a_corrupt_panorama_in_one_line(tmp_path):
    (tmp_path / "bad.exr").write_bytes(b"v/1\x01 not an exr")
    out = tmp_path / "o.png"
    p = subprocess.run([sys.executable, "-m", "vkd20", "render", "--set", "effects=[\"texture\",\"envmap\"]",
                        "--set", f"textures.environment=\"{tmp_path / 'bad.exr'}\"", "--set", "size=[32,32]",
                        "-o", str(out)], capture_output=True, text=True, timeout=120)
    assert p.returncode != 0 and "Traceback" not in p.stderr, p.stderr
    assert "bad.exr" in p.stderr and len(p.stderr.strip().splitlines()) == 1, p.stderr
    assert not out.exists()


# ---- in the frame -----------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def sphere(tmp_path_factory) -> Path:
    from vkd20.assets import samples
    from vkd20.model.obj import write_obj

    path = tmp_path_factory.mktemp("hdr") / "sphere.obj"
    write_obj(samples.sphere(20, 40), path, normals=False)
    return path


@pytest.mark.parametrize("metallic, roughness", [(1.0, 0.5), (0.0, 1.0)])
def test_a_white_furnace_of_an_exr_panorama_is_white(renderer, sphere, tmp_path, metallic, roughness):
    """The furnace of test_pbr with its environment a uniform 1.0 .exr panorama instead of six PNGs."""
    env = _write(tmp_path / "white.exr", np.ones((32, 64, 3), np.float32))
    s = scene_from_dict({"mesh": str(sphere), "effects": ["pbr", "ibl"], "size": [96, 96], "samples": 1,
                         "background": [0, 0, 0], "normals": "smooth",
                         "camera": {"eye": [0, 0, 3.5], "target": [0, 0, 0]},
                         "light": {"intensity": 0.0, "ambient": [0, 0, 0]}, "ibl": {"environment": str(env)},
                         "material": {"base_color": [1, 1, 1], "metallic": metallic, "roughness": roughness}})
    img = renderer.render(s).image
    cover = img[..., 3] > 0.5
    assert np.isfinite(img).all() and cover.mean() > 0.3
    assert 0.97 <= float(img[cover][:, :3].mean()) <= 1.03


def _die_in(env: Path, **keys) -> dict:
    return {"effects": ["texture", "envmap"], "size": [64, 64], "samples": 1,
            "textures": {"environment": str(env)}, **keys}


def test_an_hdr_environment_keeps_radiance_above_one(renderer, tmp_path):
    """A uniform panorama of 4.0 behind the die: the float frame's background is 4.0 (an 8-bit cube would
    hold 1), the envmap texture is a float cube, and the ibl prefiltered cube is float too."""
    from vkd20.effects import envmap, ibl

    env = _write(tmp_path / "four.exr", np.full((32, 64, 3), 4.0, np.float32))
    s = scene_from_dict(_die_in(env))
    img = renderer.render(s).image
    bg = img[..., 3] < 0.5
    assert bg.mean() > 0.2
    np.testing.assert_allclose(img[bg][:, :3], 4.0, rtol=1e-4)
    from vkd20.gpu.vk import vk

    assert envmap.load(s).format == vk.VK_FORMAT_R32G32B32A32_SFLOAT
    assert ibl.load(scene_from_dict({"effects": ["pbr", "ibl"], "ibl": {"environment": str(env)}})).format == \
        vk.VK_FORMAT_R32G32B32A32_SFLOAT


# ---- tone mapping ---------------------------------------------------------------------------------------
def test_pbr_neutral_is_the_khronos_formula_at_known_points():
    """Khronos PBR Neutral by hand: grey 0.5 -> 0.46 (the 0.04 offset, below the shoulder); grey 0.05 ->
    0.05 - (0.05 - 6.25 x 0.05^2) = 0.015625; grey 1 -> 1 - 0.24^2 / (0.96 + 0.24 - 0.76); saturated red
    stays red; very bright goes to white, never above 1."""
    grey = lambda g: np.full(3, g)  # noqa: E731
    np.testing.assert_allclose(tonemap(grey(0.5), "pbr-neutral"), 0.46, atol=1e-12)
    np.testing.assert_allclose(tonemap(grey(0.05), "pbr-neutral"), 0.015625, atol=1e-12)
    np.testing.assert_allclose(tonemap(grey(1.0), "pbr-neutral"), 1 - 0.24**2 / 0.44, atol=1e-12)
    red = tonemap(np.array([3.0, 0.1, 0.1]), "pbr-neutral")
    assert red[0] > 0.9 and red[1] < red[0] and red.max() <= 1.0
    np.testing.assert_allclose(tonemap(grey(1e4), "pbr-neutral"), 1.0, atol=1e-3)


@pytest.mark.parametrize("op", ["pbr-neutral", "aces"])
def test_tone_mappings_are_monotone_and_bounded(op):
    g = np.linspace(0, 50, 2001)[:, None] * np.ones(3)
    out = tonemap(g, op)
    assert (np.diff(out[:, 0]) >= -1e-12).all() and out.min() >= 0 and out.max() <= 1
    assert out[0].max() < 1e-3 and out[-1].min() > 0.97


def test_exposure_scales_before_the_operator():
    c = np.array([0.2, 0.3, 0.4])
    np.testing.assert_allclose(tonemap(c, "aces", 2.0), tonemap(2 * c, "aces"))
    np.testing.assert_allclose(tonemap(c, "none", 4.0), [0.8, 1.0, 1.0])


@pytest.mark.parametrize("op, exposure", [("pbr-neutral", 1.0), ("aces", 0.5), ("none", 2.0)])
def test_the_png_is_the_operator_applied_to_the_radiance(renderer, tmp_path, op, exposure):
    """One scene rendered at both precisions: the 8-bit pixels are the operator of the float frame's
    radiance, encoded (to 1 LSB), the float image is untouched radiance (above 1 where the panorama is),
    and both sidecars say what was applied."""
    env = _write(tmp_path / "sky.exr", _panorama(lambda d: (0.5 + 3.5 * np.clip(d[..., 1:2], 0, 1)) * np.ones(3), 128))
    s = scene_from_dict(_die_in(env, output={"tonemap": op, "exposure": exposure}))
    radiance = renderer.render(s, precision="float")
    shown = renderer.render(s, precision="8bit")
    assert radiance.image[..., :3].max() > 1.5
    want = encode_rgba8(np.concatenate([tonemap(radiance.image[..., :3], op, exposure), radiance.image[..., 3:]], -1),
                        True)
    assert np.abs(shown.pixels.astype(int) - want.astype(int)).max() <= 1
    assert np.array_equal(radiance.rgba8, want)
    assert shown.sidecar["tonemap"]["operator"] == op and radiance.sidecar["tonemap"]["exposure"] == exposure
    plain = renderer.render(s.replace(output={"tonemap": "none", "exposure": 1.0}), precision="8bit")
    assert "tonemap" not in plain.sidecar and plain.pixels[..., :3].max() == 255


def test_a_data_view_is_never_tone_mapped(renderer, tmp_path):
    env = _write(tmp_path / "four.exr", np.full((16, 32, 3), 4.0, np.float32))
    s = scene_from_dict(_die_in(env, view="normal", output={"tonemap": "aces"}))
    r = renderer.render(s, precision="8bit")
    assert "tonemap" not in r.sidecar


def test_the_panorama_lookup_wraps_at_the_seam_and_clamps_at_the_poles():
    """The bilinear lookup's two edges, at their texel-centre offsets: at u = 0 (the seam) halfway between the first
    and the last column, which are neighbours on the sphere; at v = 0 and 1 (the poles) the edge row alone, never
    the opposite pole's row."""
    img = np.full((8, 16, 3), 0.5, np.float32)
    img[:, 0], img[:, -1] = 0.0, 1.0
    img[0, 1:-1], img[-1, 1:-1] = 4.0, 2.0
    u = np.array([0.0, 1.0, 0.5 / 16, 15.5 / 16, 0.5, 0.5])
    v = np.array([0.5, 0.5, 0.5, 0.5, 0.0, 1.0])
    got = hdr.sample_equirect(img, u, v)[:, 0]
    np.testing.assert_allclose(got, [0.5, 0.5, 0.0, 1.0, 4.0, 2.0], atol=1e-6)

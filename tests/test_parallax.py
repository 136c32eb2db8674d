"""Parallax occlusion mapping (issue 10's fifth technique): what it hits, checked against the ray-marched
height field of tests/heightfield.py; what it costs (no tessellation, one more sampler); and its keys."""

from __future__ import annotations

import numpy as np
import pytest

from tests.heightfield import Face
from tests.oracle import interior, pixel_rays, raycast
from tests.test_cli import assert_scene_fails
from vkd20.effects.parallax import height_texels
from vkd20.model.mesh import d20
from vkd20.scene.schema import load_scene
from vkd20.studies.convergence import close_up_camera

FACE = 19
PCT = 99            # percentile of the errors: the march may step over a thin feature in a few pixels
FLAT = {"effects": ["texture"], "samples": 1, "size": [96, 96], "sampler": {"mipmap": "none"}}


def _scene(angle: float, **parallax) -> dict:
    return {"effects": ["texture", "parallax"], "samples": 1, "size": [128, 128],
            "camera": close_up_camera(angle, 1.2, FACE), "parallax": parallax}


def _uv_error(render, angle: float, **parallax) -> tuple[float, float, int]:
    """(PCT-th percentile uv error in texels, and of the normal error in degrees, pixels) on face 19
    against the exact first hit of each pixel ray with the relief."""
    scene = _scene(angle, **parallax)
    uvs = render({**scene, "view": "uv"})
    nrm = render({**scene, "view": "normal"})
    s = load_scene().replace(**{k: v for k, v in scene.items()})
    hmap = height_texels(s).astype(np.float64) / 65535
    mesh = d20()
    face = Face(mesh.positions[3 * FACE:3 * FACE + 3], mesh.uvs[3 * FACE:3 * FACE + 3], hmap, s.parallax.scale)
    o, d = pixel_rays(uvs.sidecar)
    flat = raycast(mesh.positions, o, d)
    hit, _, _, uv_true = face.hit(o.reshape(-1, 3), d.reshape(-1, 3))
    ok = hit & interior(flat["face"], 2).ravel() & (flat["face"].ravel() == FACE)
    uv = uvs.image[..., :2].reshape(-1, 2)
    err = np.abs(uv - uv_true) * np.array(hmap.shape[::-1])
    n = nrm.image[..., :3].reshape(-1, 3) * 2 - 1
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    ang = np.degrees(np.arccos(np.clip(np.sum(n * face.normal(uv_true), axis=1), -1, 1)))
    return float(np.percentile(err.max(axis=1)[ok], PCT)), float(np.percentile(ang[ok], PCT)), int(ok.sum())


@pytest.mark.parametrize("angle", [0, 45, 70])
def test_the_march_finds_the_relief_the_ray_hits(render, angle):
    err, ang, n = _uv_error(render, angle, min_steps=16, max_steps=64, refine=6)
    assert n > 3000
    assert err < 0.05, f"uv error p99 {err:.3f} texels at {angle} degrees"
    assert ang < 0.5, f"normal error p99 {ang:.2f} degrees at {angle} degrees"


def test_more_steps_march_closer_to_the_truth(render):
    coarse, _, _ = _uv_error(render, 70, min_steps=2, max_steps=2, refine=0)
    fine, _, _ = _uv_error(render, 70, min_steps=16, max_steps=64, refine=6)
    assert fine < coarse / 4, (coarse, fine)


def test_face_on_rays_are_not_shifted(render):
    cam = close_up_camera(0, 1.2, FACE)
    # a narrow view straight down the normal: the shift (a, b) z / vn vanishes with the ray's slope
    got = render({**_scene(0), "camera": {**cam, "fov_y": 2.0}, "view": "uv"}).image
    want = render({**FLAT, "size": [128, 128], "camera": {**cam, "fov_y": 2.0}, "view": "uv"}).image
    assert np.abs(got[..., :2] - want[..., :2]).max() < 1e-3


def test_scale_zero_is_the_flat_die(render):
    flat = render(FLAT, precision="8bit").pixels
    pom = render({**FLAT, "effects": ["texture", "parallax"], "parallax": {"scale": 0.0}}, precision="8bit").pixels
    assert np.abs(flat.astype(int) - pom.astype(int)).max() <= 1


def test_parallax_builds_no_tessellation_and_one_more_sampler(render):
    res = render("parallax", size=[48, 48])
    s = res.sidecar
    assert s["stages"] == ["vertex", "fragment"]
    assert "tessellationShader" not in s["device"]["features"]
    st = s["pipeline_statistics"]
    assert st["tessellation_evaluation_shader_invocations"] == 0
    assert st["clipping_invocations"] == st["input_assembly_primitives"] == 20
    height = next(b for b in s["bindings"] if b["name"] == "height_map")
    assert height == {"binding": 5, "name": "height_map", "type": "sampler2D", "stages": ["fragment"]}
    tex = next(t for t in s["textures"] if t["name"] == "height")
    assert tex["format"] == "R16_UNORM"
    assert [t["name"] for t in s["textures"]] == ["albedo", "environment", "height"]


@pytest.mark.parametrize("toml,expect", [
    ("[parallax]\nmin_steps = 0", "parallax.min_steps: must be >= 1"),
    ("[parallax]\nmin_steps = 40\nmax_steps = 10", "parallax.min_steps (40) must not exceed parallax.max_steps (10)"),
    ("[parallax]\nmax_steps = 1000", "parallax.max_steps: must be <= 256"),
    ("[parallax]\nrefine = 2.5", "parallax.refine: expected an integer"),
    ("[parallax]\nscale = nan", "parallax.scale: must be finite"),
    ("[parallax]\nbogus = 1", "unknown key parallax.bogus"),
    ('effects = ["parallax"]\n[textures]\nheight = ""', "textures.height: expected a non-empty string"),
    ('effects = ["parallax"]\n[textures]\nheight = "missing.png"', "missing.png"),
])
def test_bad_parallax_keys_are_one_line_errors(tmp_path, capsys, toml, expect):
    assert_scene_fails(tmp_path, capsys, toml, expect)

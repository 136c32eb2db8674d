"""Issue 51: glTF's light against the truth. The reference (vkd20/studies/light.py: Appendix B's BRDF integrated
over an analytic environment by Monte Carlo, written from the specification, not from the shaders) is shown right
on its own first (a white furnace, a mirror, its convergence), then vkd20's frame of a sphere in environments that
see direction is compared with it, per 6 x 6 block of pixels (the block means leave the reference's own error
below 1% of the radiance), within bounds measured and stated here."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from tests.oracle import srgb_encode
from tests.test_pbr import shaded_hits
from vkd20.colour import srgb_decode
from vkd20.studies import light as study
from vkd20.studies import light_reference as light
from vkd20.studies.light import ENVIRONMENTS, block_means

SIZE, SAMPLES = 48, 384


def _white(d: np.ndarray) -> np.ndarray:
    return np.ones_like(d)


# ---- the reference on its own ------------------------------------------------------------------------------
@pytest.mark.parametrize("roughness", [0.2, 0.6, 1.0])
def test_the_reference_keeps_a_white_furnace_white(roughness):
    """A white metal in a uniform environment of radiance 1: single scattering keeps only the lobe's directional
    albedo (0.29 to 0.48 at roughness 1); with the multiple-scattering lobe all of it comes back."""
    n, v = light.random_views(60, min_n_dot_v=0.05)
    single, err = light.environment_light(n, v, np.ones(3), 1.0, roughness, _white, 1024)
    multiple, _ = light.environment_light(n, v, np.ones(3), 1.0, roughness, _white, 1024, multiple=True)
    assert np.isfinite(single).all() and np.all(single <= 1 + 4 * err + 1e-9)
    assert abs(float(multiple.mean()) - 1) < 0.015 and np.abs(multiple - 1).max() < 0.06
    if roughness == 1.0:
        assert single.mean() < 0.6


def test_a_mirror_reflects_the_environment_exactly():
    """A white metal at roughness 0.02 under the sky: L(reflect(-v, n)), Fresnel 1, within 0.5%."""
    n, v = light.random_views(200, seed=3, min_n_dot_v=0.2)
    sky = ENVIRONMENTS["sky"]
    got, _ = light.environment_light(n, v, np.ones(3), 1.0, 0.02, sky, 256)
    r = 2 * np.sum(n * v, axis=1, keepdims=True) * n - v
    np.testing.assert_allclose(got, sky(r), rtol=5e-3, atol=1e-3)


def test_the_reference_converges_at_its_stated_rate():
    """A rough coloured dielectric under the lobe: the error against a 4096-sample run halves with every 4x the
    samples, and stays within four of its own stated standard errors (95% of the values: the lobe makes
    the cosine-sampled estimate heavy-tailed at 64 samples)."""
    n, v = light.random_views(80, seed=5, min_n_dot_v=0.05)
    args = (np.array([0.6, 0.3, 0.1]), 0.0, 0.7, ENVIRONMENTS["lobe"])
    truth, _ = light.environment_light(n, v, *args, samples=4096, seed=99)
    rms = []
    for samples in (64, 256, 1024):
        got, err = light.environment_light(n, v, *args, samples=samples, seed=samples)
        assert (np.abs(got - truth) <= 4 * err + 1e-4).mean() > 0.95      # heavy-tailed at 64: the lobe
        rms.append(float(np.sqrt(np.mean((got - truth) ** 2))))
    assert 0.3 < rms[1] / rms[0] < 0.7 and 0.3 < rms[2] / rms[1] < 0.75, rms


def test_the_prefiltered_cube_s_level_0_is_the_mirror_at_its_size():
    """Roughness 0 reads level 0: the environment itself, each texel the mean of the 2 x 2 source texels it covers
    (a level taken from the wrong mip of the source would blur or alias the mirror)."""
    from vkd20.textures.ibl import prefiltered

    faces = np.random.default_rng(4).uniform(0, 4, (6, 32, 32, 3))
    level0 = prefiltered(faces, size=16, samples=4)[0]
    np.testing.assert_allclose(level0, faces.reshape(6, 16, 2, 16, 2, 3).mean(axis=(2, 4)), atol=1e-9)


def test_the_reference_s_point_light_is_appendix_b_with_glTF_s_window():
    """punctual_light against test_pbr's line-by-line Appendix B (written apart from it) times the candela over
    d^2 and the range window clamp(1 - (d / range)^4, 0, 1): the same numbers, and black beyond the range."""
    from tests.test_pbr import appendix_b

    n, v = light.random_views(300, seed=8, min_n_dot_v=0.05)
    p = np.random.default_rng(9).uniform(-1, 1, (len(n), 3))
    light_at, base = np.array([0.5, 2.0, 1.5]), np.array([0.7, 0.4, 0.2])
    got = light.punctual_light(n, v, p, base, 0.3, 0.6, light_at, (1.0, 0.9, 0.8), 5.0, range_=3.0)
    d = light_at - p
    dist = np.linalg.norm(d, axis=1)
    to_light = d / dist[:, None]
    e = 5.0 * np.clip(1 - (dist / 3.0) ** 4, 0, 1) / dist ** 2 * np.clip(np.sum(n * to_light, axis=1), 0, None)
    want = appendix_b(n, v, to_light, base, 0.3, 0.6) * np.array([1.0, 0.9, 0.8]) * e[:, None]
    np.testing.assert_allclose(got, want, rtol=1e-9, atol=1e-12)
    assert (dist > 3.0).any() and np.all(got[dist > 3.0] == 0)


# ---- vkd20 against the reference ---------------------------------------------------------------------------
@pytest.fixture(scope="module")
def environments(tmp_path_factory) -> dict[str, Path]:
    pytest.importorskip("OpenImageIO")
    return study.write_environments(tmp_path_factory.mktemp("light"))


# bench --study light's five materials (vkd20/studies/light.py::CASES) and the blocks' median and largest relative
# error allowed for each, about 1.3x what this machine measures (0.014/0.072, 0.011/0.075, 0.023/0.091,
# 0.012/0.061, 0.037/0.083). The rough metal under one bright lobe was the split sum's worst (0.146/0.271 read at
# the mirror direction, ibl.dominant_direction = false: test_the_dominant_direction_is_what_the_rough_metal_needs).
BOUNDS = [(0.02, 0.10), (0.015, 0.10), (0.03, 0.12), (0.02, 0.08), (0.05, 0.11)]
CASES = [(*case, *bound) for case, bound in zip(study.CASES, BOUNDS, strict=True)]


def _block_errors(renderer, sphere_mesh, environments, env, metallic, roughness, base, **ibl) -> np.ndarray:
    """vkd20's frame of the sphere against the reference: the relative error of each 6 x 6 block."""
    mesh, path = sphere_mesh
    res = renderer.render(study.sphere_scene(path, environments[env], SIZE, metallic, roughness, base, ibl))
    inside, _, n, v = shaded_hits(mesh, res.sidecar)
    want, err = light.environment_light(n, v, srgb_decode(np.array(base)), metallic, roughness, ENVIRONMENTS[env],
                                        SAMPLES, multiple=True)
    got = res.image[inside][:, :3]
    assert np.isfinite(res.image).all() and inside.sum() > 1000
    g, w = block_means(got, inside), block_means(want, inside)
    # the reference's own error: a block mean's standard error, about sqrt(mean se^2 / BLOCK^2)
    assert np.median(np.sqrt(block_means(err ** 2, inside)) / study.BLOCK / (w + 0.02)) < 0.01
    return np.abs(g - w) / (w + 0.02)


@pytest.mark.parametrize("env, metallic, roughness, base, median, worst", CASES,
                         ids=[f"{c[0]}-m{c[1]:g}-r{c[2]:g}" for c in CASES])
def test_vkd20_s_environment_light_is_the_reference_s(renderer, sphere_mesh, environments, env, metallic, roughness,
                                                       base, median, worst):
    rel = _block_errors(renderer, sphere_mesh, environments, env, metallic, roughness, base)
    assert np.median(rel) <= median and rel.max() <= worst, (float(np.median(rel)), float(rel.max()))


def test_the_dominant_direction_is_what_the_rough_metal_needs(renderer, sphere_mesh, environments):
    """ibl.dominant_direction's reason: the rough metal under one bright lobe read at the mirror direction (the
    split sum as the Khronos Sample Viewer reads it) errs about 15% on the median block at this size; at the
    lobe's dominant direction (the default) under 5%."""
    case = study.CASES[-1]
    mirror = float(np.median(_block_errors(renderer, sphere_mesh, environments, *case, dominant_direction=False)))
    dominant = float(np.median(_block_errors(renderer, sphere_mesh, environments, *case)))
    assert mirror > 0.10 and dominant < 0.05, (mirror, dominant)


@pytest.fixture(scope="module")
def sphere_mesh(tmp_path_factory):
    return study.write_sphere(tmp_path_factory.mktemp("light-sphere"))


def _cube_radiance(faces: np.ndarray):
    """The radiance of six linear faces (6, n, n, 3) at directions, read bilinearly by the Vulkan spec's face table
    (tests/oracle.py's, not vkd20's), each face clamped at its edges."""
    from tests.oracle import cube_select

    size = faces.shape[1]

    def radiance(d: np.ndarray) -> np.ndarray:
        face, s, t = cube_select(d)
        x, y = np.clip(s * size - 0.5, 0, size - 1), np.clip(t * size - 0.5, 0, size - 1)
        x0, y0 = np.floor(x).astype(int), np.floor(y).astype(int)
        x1, y1 = np.minimum(x0 + 1, size - 1), np.minimum(y0 + 1, size - 1)
        fx, fy = (x - x0)[:, None], (y - y0)[:, None]
        top = faces[face, y0, x0] * (1 - fx) + faces[face, y0, x1] * fx
        bottom = faces[face, y1, x0] * (1 - fx) + faces[face, y1, x1] * fx
        return top * (1 - fy) + bottom * fy
    return radiance


# bounds about 1.3x what this machine measures: 0.014/0.032 and 0.0075/0.164
@pytest.mark.parametrize("metallic, roughness, median, worst", [(0.0, 0.9, 0.02, 0.05), (1.0, 0.4, 0.02, 0.21)])
def test_an_ldr_cube_s_light_is_the_reference_s(renderer, sphere_mesh, tmp_path, metallic, roughness, median, worst):
    """The 8-bit path: the sky over the ground as six sRGB PNG faces (64 texels a face), decoded to linear for the
    light and its prefiltered levels kept as 8-bit sRGB; the reference lit by the same decoded faces."""
    from PIL import Image

    from vkd20.assets.cubes import face_directions

    sky = ENVIRONMENTS["sky"]
    codes = []
    for f, name in enumerate(("posx", "negx", "posy", "negy", "posz", "negz")):
        d = face_directions(f, 64)
        lin = sky(d / np.linalg.norm(d, axis=-1, keepdims=True))
        code = np.round(np.clip(srgb_encode(lin), 0, 1) * 255).astype(np.uint8)
        Image.fromarray(code).save(tmp_path / f"sky_{name}.png")
        codes.append(code)
    faces = srgb_decode(np.stack(codes) / 255.0)
    mesh, path = sphere_mesh
    base = (0.8, 0.5, 0.3)
    res = renderer.render(study.sphere_scene(path, tmp_path / "sky", SIZE, metallic, roughness, base, {}))
    inside, _, n, v = shaded_hits(mesh, res.sidecar)
    want, _ = light.environment_light(n, v, srgb_decode(np.array(base)), metallic, roughness, _cube_radiance(faces),
                                      SAMPLES, multiple=True)
    g, w = block_means(res.image[inside][:, :3], inside), block_means(want, inside)
    rel = np.abs(g - w) / (w + 0.02)
    assert np.median(rel) <= median and rel.max() <= worst, (float(np.median(rel)), float(rel.max()))

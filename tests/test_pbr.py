"""glTF's metallic-roughness BRDF and image-based lighting (the pbr and ibl effects), against numpy written
here from the glTF 2.0 specification's Appendix B and brute-force integrals, not against vkd20's own numpy."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from tests.oracle import pixel_rays
from vkd20.errors import UserError
from vkd20.model.loaders import read_mesh
from vkd20.scene.schema import scene_from_dict
from vkd20.textures import ibl

FACES = ("posx", "negx", "posy", "negy", "posz", "negz")


@pytest.fixture(scope="module")
def sphere(tmp_path_factory) -> Path:
    from vkd20.assets import samples
    from vkd20.model.obj import write_obj

    path = tmp_path_factory.mktemp("pbr") / "sphere.obj"
    write_obj(samples.sphere(20, 40), path, normals=False)      # 1 600 triangles, smooth-shaded
    return path


def shaded_hits(mesh, side: dict) -> tuple:
    """A numpy ray cast of mesh's triangles through every pixel of the sidecar's camera: which pixels to
    compare (off the rim), their hit points, unit normals interpolated as the rasteriser does, and view
    directions (vkd20/studies/light_reference.py::surface_points)."""
    from vkd20.studies.light_reference import surface_points

    return surface_points(mesh, side)


@pytest.fixture(scope="module")
def sphere_hits(sphere):
    """shaded_hits of the sphere through _scene's camera (one ray cast for all the BRDF cases)."""
    from vkd20.model.normals import shading_normals
    from vkd20.scene.camera import matrices

    s = scene_from_dict(_scene(sphere))
    side = {"size": list(s.size), "matrices": {k: v.tolist() for k, v in matrices(s.camera, *s.size).items()}}
    return shaded_hits(shading_normals(read_mesh(sphere), "smooth", 30.0), side)


def _cube(folder: Path, name: str, faces: list[np.ndarray]) -> Path:
    for f, img in zip(FACES, faces, strict=True):
        Image.fromarray(img).save(folder / f"{name}_{f}.png")
    return folder / name


def _scene(sphere: Path, **keys) -> dict:
    return {"mesh": str(sphere), "effects": ["pbr", "ibl"], "size": [128, 128], "samples": 1, "background": [0, 0, 0],
            "normals": "smooth", "camera": {"eye": [0.0, 0.0, 3.5], "target": [0.0, 0.0, 0.0]}, **keys}


# ---- the white furnace ------------------------------------------------------------------------------------
@pytest.mark.parametrize("metallic, roughness, lo, hi", [(1.0, 0.1, 0.97, 1.03), (1.0, 0.5, 0.97, 1.03),
                                                         (1.0, 1.0, 0.97, 1.03), (0.0, 0.5, 0.90, 1.03),
                                                         (0.0, 1.0, 0.90, 1.03)])
def test_a_white_sphere_in_a_white_furnace_is_white(renderer, sphere, tmp_path, metallic, roughness, lo, hi):
    """Base colour 1 inside a uniform environment of radiance 1, no other light: an energy-keeping BRDF
    gives back all of it. Rough metals do not darken (the multiple-scattering compensation: without it
    the GGX lobe alone keeps 0.31 of the light at roughness 1 face-on, dfg_lut's A + B)."""
    white = _cube(tmp_path, "white", [np.full((16, 16, 3), 255, np.uint8)] * 6)
    s = scene_from_dict(_scene(sphere, light={"intensity": 0.0, "ambient": [0.0, 0.0, 0.0]},
                               material={"base_color": [1.0, 1.0, 1.0], "metallic": metallic, "roughness": roughness},
                               ibl={"environment": str(white)}))
    img = renderer.render(s).image
    cover = img[..., 3] > 0.5
    assert np.isfinite(img).all() and cover.mean() > 0.5
    mean = float(img[cover][:, :3].mean())
    assert lo <= mean <= hi, mean
    assert np.abs(img[cover][:, :3] - mean).max() < 0.02          # uniform over the sphere, grazing rim too
    lut = ibl.dfg_lut(32, 512)
    assert lut[-1, -1].sum() < 0.4                                  # what the compensation makes up for


# ---- the BRDF under a point light ---------------------------------------------------------------------------
def appendix_b(n, v, to_light, base, metallic, roughness):
    """glTF 2.0 Appendix B, line by line (arrays of unit vectors (N, 3))."""
    h = to_light + v
    h /= np.linalg.norm(h, axis=1, keepdims=True)
    dot = lambda a, b: np.clip(np.sum(a * b, axis=1), 0.0, None)  # noqa: E731
    n_l, n_v, n_h, v_h = dot(n, to_light), dot(n, v), dot(n, h), dot(v, h)
    a2 = roughness**4                                               # alpha = roughness^2
    d = a2 / (np.pi * (n_h**2 * (a2 - 1) + 1) ** 2)
    vis = 0.5 / (n_l * np.sqrt(n_v**2 * (1 - a2) + a2) + n_v * np.sqrt(n_l**2 * (1 - a2) + a2))
    specular = (vis * d)[:, None]
    fc = ((1 - v_h) ** 5)[:, None]
    metal = specular * (base + (1 - base) * fc)
    f_mix = 0.04 + 0.96 * fc
    dielectric = (base / np.pi) * (1 - f_mix) + specular * f_mix
    return (1 - metallic) * dielectric + metallic * metal


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_the_brdf_under_a_point_light_is_appendix_b(renderer, sphere, sphere_hits, seed):
    """A sphere at random metalness, roughness and base colour under the scene's point light (no
    environment): every interior pixel is f(n, v, l) E (n.l) with n, v, l from a numpy ray cast of the
    same triangles (the normal interpolated as the rasteriser does), within 1% + 2e-3 (99.5% of them:
    a pixel centre on an edge may be either triangle's)."""
    rng = np.random.default_rng(seed)
    metallic, roughness = float(rng.uniform()), float(rng.uniform(0.2, 1.0))
    base_srgb = rng.uniform(0.2, 1.0, 3)
    light = rng.normal(size=3)
    light = 4.0 * light / np.linalg.norm(light) + [0.0, 0.0, 2.0]
    s = scene_from_dict(_scene(sphere, effects=["pbr"], light={"position": light.tolist(), "intensity": 3.0,
                                                                "ambient": [0.0, 0.0, 0.0]},
                               material={"base_color": base_srgb.tolist(), "metallic": metallic,
                                         "roughness": roughness}))
    img = renderer.render(s).image
    inside, p, n, v = sphere_hits
    lv = light - p
    lv /= np.linalg.norm(lv, axis=1, keepdims=True)
    from vkd20.colour import srgb_decode

    base = srgb_decode(base_srgb)
    want = appendix_b(n, v, lv, base, metallic, roughness) * 3.0 * np.clip(np.sum(n * lv, axis=1), 0, None)[:, None]
    got = img[inside][:, :3]
    assert inside.sum() > 3000 and np.isfinite(img).all()
    err = np.abs(got - want) - (0.01 * np.abs(want) + 2e-3)
    assert (err <= 0).mean() > 0.995, (float(err.max()), metallic, roughness)


# ---- the tables against brute force -------------------------------------------------------------------------
def _smooth_env(size: int = 8) -> np.ndarray:
    """A small linear environment with structure at every scale of the lobes tested."""
    from vkd20.assets.cubes import face_directions

    out = []
    for f in range(6):
        d = face_directions(f, size)
        d = d / np.linalg.norm(d, axis=-1, keepdims=True)
        out.append(np.stack([1 + 0.8 * d[..., 0], 1 + 0.6 * d[..., 1] * d[..., 2], 0.5 + np.maximum(d[..., 2], 0) ** 4],
                            axis=-1))
    return np.stack(out)


def _all_texels(faces: np.ndarray):
    from vkd20.assets.cubes import face_directions

    s = faces.shape[1]
    dirs = np.stack([face_directions(f, s) for f in range(6)]).reshape(-1, 3)
    dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
    omega = np.broadcast_to(ibl.texel_solid_angles(s), (6, s, s)).reshape(-1)
    return dirs, omega, faces.reshape(-1, faces.shape[-1])


def test_the_prefiltered_levels_are_the_ggx_convolution(tmp_path):
    """Each prefiltered level against the integral over every source texel of L(l) D(h) (n.l) dOmega (the
    split sum's prefilter with n = v = r), normalised, at up to 40 of its texels per level: within 3%."""
    env = _smooth_env(16)
    levels = ibl.prefiltered(env, size=8, samples=256)
    dirs, omega, radiance = _all_texels(env)
    from vkd20.assets.cubes import face_directions

    for m in range(1, len(levels)):
        alpha = (m / (len(levels) - 1)) ** 2
        size = levels[m].shape[1]
        probe = np.stack([face_directions(f, size) for f in range(6)]).reshape(-1, 3)
        probe /= np.linalg.norm(probe, axis=1, keepdims=True)
        got = levels[m].reshape(-1, 3)
        for k in np.linspace(0, len(probe) - 1, min(40, len(probe))).astype(int):
            n = probe[k]
            h = dirs + n
            h /= np.linalg.norm(h, axis=1, keepdims=True)
            w = ibl.ggx_d(np.clip(h @ n, 0, 1), alpha) * np.clip(dirs @ n, 0, None) * omega
            want = (w[:, None] * radiance).sum(axis=0) / w.sum()
            assert np.abs(got[k] - want).max() < 0.03 * want.max(), (m, k, got[k], want)


def test_the_irradiance_harmonics_are_the_cosine_convolution():
    """E(n) / pi of a band-limited environment (degree <= 2: nine harmonics hold it exactly) against the
    brute-force sum of L(l) (n.l)+ dOmega / pi over a 32^2 cube: within 1%."""
    env = _smooth_env(32)
    env[..., 2] = 0.7                          # (the z^4 lobe is not band-limited: replaced by a constant)
    sh = ibl.irradiance_sh(env)
    dirs, omega, radiance = _all_texels(env)
    rng = np.random.default_rng(3)
    for n in rng.normal(size=(20, 3)):
        n /= np.linalg.norm(n)
        want = (np.clip(dirs @ n, 0, None)[:, None] * omega[:, None] * radiance).sum(axis=0) / np.pi
        got = ibl.sh_basis(n) @ sh
        np.testing.assert_allclose(got, want, rtol=0.01)


def test_the_split_sum_table_is_the_lobes_directional_albedo():
    """(A, B) against a midpoint quadrature over the hemisphere of l of D V (n.l) (1 - Fc) and Fc, at a few
    (n.v, roughness): within 0.01."""
    lut = ibl.dfg_lut(32, 512)
    theta = (np.arange(256) + 0.5) / 256 * np.pi / 2
    phi = (np.arange(512) + 0.5) / 512 * 2 * np.pi
    T, P = np.meshgrid(theta, phi, indexing="ij")
    ldir = np.stack([np.sin(T) * np.cos(P), np.sin(T) * np.sin(P), np.cos(T)], axis=-1).reshape(-1, 3)
    d_omega = (np.sin(T) * (np.pi / 2 / 256) * (2 * np.pi / 512)).reshape(-1)
    for i, j in ((4, 20), (16, 16), (28, 10), (31, 31), (8, 24)):      # lobes the grid resolves (alpha > 0.1)
        n_v, rough = (i + 0.5) / 32, (j + 0.5) / 32
        v = np.array([np.sqrt(1 - n_v**2), 0.0, n_v])
        h = ldir + v
        h /= np.linalg.norm(h, axis=1, keepdims=True)
        a = rough**2
        f = ibl.ggx_d(h[:, 2], a) * ibl.smith_correlated(n_v, ldir[:, 2], a) * ldir[:, 2] * d_omega
        fc = (1 - np.clip(h @ v, 0, 1)) ** 5
        np.testing.assert_allclose(lut[j, i], [(f * (1 - fc)).sum(), (f * fc).sum()], atol=0.01)


# ---- what a scene calls for, the twin, the keys ---------------------------------------------------------------
def test_pbr_alone_uploads_no_environment_and_ibl_adds_one_cube(renderer, sphere):
    a = renderer.render(scene_from_dict(_scene(sphere, effects=["pbr"]))).sidecar
    b = renderer.render(scene_from_dict(_scene(sphere))).sidecar
    assert [t["name"] for t in a["textures"]] == ["brdf_lut"]
    assert sorted(t["name"] for t in b["textures"]) == ["brdf_lut", "prefiltered"]
    cube = next(t for t in b["textures"] if t["name"] == "prefiltered")
    assert cube["layers"] == 6 and cube["mip_levels"] == 7 and cube["format"] == "R8G8B8A8_SRGB"   # an LDR room


def test_the_gl_twin_shades_pbr_and_ibl_alike(renderer, sphere):
    from vkd20.gl.renderer import GLRenderer

    s = scene_from_dict(_scene(sphere, material={"base_color": [0.9, 0.6, 0.2], "metallic": 0.7, "roughness": 0.35}))
    with GLRenderer() as gl:
        a = gl.render(s, precision="8bit").rgba8.astype(int)
    b = renderer.render(s, precision="8bit").rgba8.astype(int)
    assert (b[..., 3] > 0).mean() > 0.5
    diff = np.abs(a - b).max(axis=-1)
    assert diff.max() <= 4 and (diff > 2).mean() < 0.002


@pytest.mark.parametrize("keys, message", [
    ({"effects": ["ibl"]}, "ibl lights glTF's BRDF: add pbr"),
    ({"effects": ["pbr", "displacement"]}, "pbr and displacement"),
    ({"effects": ["pbr", "ibl"], "ibl": {"size": 48}}, "ibl.size must be a power of two"),
    ({"effects": ["pbr"], "material": {"roughness": 1.5}}, "material.roughness"),
])
def test_bad_pbr_scenes_are_one_line_errors(keys, message):
    with pytest.raises(UserError, match=message):
        scene_from_dict(keys)


# ---- glTF's metallicRoughnessTexture and occlusionTexture (orm) ---------------------------------------------
@pytest.fixture(scope="module")
def quad(tmp_path_factory) -> Path:
    from vkd20.assets import samples
    from vkd20.model.obj import write_obj

    path = tmp_path_factory.mktemp("orm") / "quad.obj"
    write_obj(samples.orientation_quad(), path)
    return path


def _quad_scene(quad: Path, **keys) -> dict:
    return {"mesh": str(quad), "size": [96, 96], "samples": 1, "background": [0, 0, 0], "normals": "flat",
            "camera": {"eye": [0.3, -0.2, 2.6], "target": [0.0, 0.0, 0.0], "fov_y": 60.0},
            "sampler": {"filter": "linear", "mipmap": "none"}, **keys}


def test_the_metallic_roughness_texture_scales_the_factors(renderer, quad, tmp_path):
    """metallicRoughnessTexture: roughness = factor x G, metalness = factor x B. A quad whose left half is a
    rough dielectric (G 255, B 0) and right half a smoother metal (G 77, B 255), under a point light: each
    half's pixels (away from the seam the filter blends) are Appendix B of its texel's values, within 1% +
    2e-3, against the ray through each pixel meeting the quad's plane."""
    img = np.zeros((64, 64, 3), np.uint8)
    img[:, :32] = (0, 255, 0)
    img[:, 32:] = (0, 77, 255)
    Image.fromarray(img).save(tmp_path / "mr.png")
    light = np.array([0.5, 1.0, 1.5])
    mr = {"metallic_roughness": str(tmp_path / "mr.png")}
    s = scene_from_dict(_quad_scene(quad, effects=["pbr", "orm"], textures=mr,
                                    light={"position": light.tolist(), "intensity": 3.0, "ambient": [0, 0, 0]},
                                    material={"base_color": [0.8, 0.5, 0.3], "metallic": 1.0, "roughness": 1.0}))
    res = renderer.render(s)
    origin, direction = pixel_rays(res.sidecar)
    t = -origin[..., 2] / direction[..., 2]
    p = origin + direction * t[..., None]
    u = (p[..., 0] + 1) / 2
    inside = (np.abs(p[..., 0]) < 0.97) & (np.abs(p[..., 1]) < 0.97) & (np.abs(u - 0.5) > 0.05)
    from vkd20.colour import srgb_decode

    base = srgb_decode(np.array([0.8, 0.5, 0.3]))
    n = np.tile([0.0, 0.0, 1.0], (inside.sum(), 1))
    v = -direction[inside]
    to_light = light - p[inside]
    to_light /= np.linalg.norm(to_light, axis=1, keepdims=True)
    right = u[inside] > 0.5
    want = np.empty((inside.sum(), 3))
    for half, (metal, rough) in ((~right, (0.0, 1.0)), (right, (1.0, 77 / 255))):
        want[half] = appendix_b(n[half], v[half], to_light[half], base, metal, rough) * 3.0 * to_light[half, 2:3]
    got = res.image[inside][:, :3]
    assert inside.sum() > 3000 and right.sum() > 1000 and (~right).sum() > 1000
    err = np.abs(got - want) - (0.01 * np.abs(want) + 2e-3)
    assert (err <= 0).mean() > 0.995, float(err.max())


@pytest.mark.parametrize("strength, want", [(1.0, 128 / 255), (0.5, 1 - 0.5 * (1 - 128 / 255)), (0.0, 1.0)])
def test_occlusion_darkens_the_environments_light_by_its_strength(renderer, quad, tmp_path, strength, want):
    """occlusionTexture (R, linear) on the environment's light only: a white quad in the white furnace reads
    1 + strength x (R - 1) (R = 128 / 255), exactly; the direct light is left alone (glTF)."""
    white = _cube(tmp_path, "white", [np.full((16, 16, 3), 255, np.uint8)] * 6)
    Image.fromarray(np.full((8, 8, 3), 128, np.uint8)).save(tmp_path / "ao.png")
    ao = {"occlusion": str(tmp_path / "ao.png")}
    s = scene_from_dict(_quad_scene(quad, effects=["pbr", "ibl", "orm"], textures=ao,
                                    light={"intensity": 0.0, "ambient": [0, 0, 0]}, ibl={"environment": str(white)},
                                    material={"base_color": [1, 1, 1], "metallic": 1.0, "roughness": 0.5,
                                              "occlusion_strength": strength}))
    img = renderer.render(s).image
    cover = img[..., 3] > 0.5
    assert cover.mean() > 0.3
    np.testing.assert_allclose(img[cover][:, :3], want, atol=2e-3)


def test_a_gltf_with_metal_roughness_and_occlusion_textures_gets_orm(tmp_path):
    """The glTF reader takes both textures (and the occlusion's strength) into the material, says nothing
    about them, and the model scene turns orm on."""
    import pygltflib

    from vkd20.assets import samples
    from vkd20.model.gltf import read_gltf, write_gltf
    from vkd20.scene.framing import auto_effects

    Image.fromarray(np.full((8, 8, 3), 200, np.uint8)).save(tmp_path / "mr.png")
    path = tmp_path / "q.gltf"
    write_gltf(samples.orientation_quad(), path, albedo=tmp_path / "mr.png")
    g = pygltflib.GLTF2().load(str(path))
    pbr = g.materials[0].pbrMetallicRoughness
    pbr.metallicRoughnessTexture = pygltflib.TextureInfo(index=pbr.baseColorTexture.index)
    g.materials[0].occlusionTexture = pygltflib.OcclusionTextureInfo(index=pbr.baseColorTexture.index, strength=0.7)
    g.save(str(path))
    m = read_gltf(path).material
    assert m.metallic_roughness is not None and m.occlusion is not None and m.occlusion_strength == 0.7
    assert not [w for w in m.warnings if "occlusion" in w or "metal" in w]
    assert auto_effects(m)["effects"] == ("texture", "pbr", "ibl", "orm")
    with pytest.raises(UserError, match="orm needs textures"):
        scene_from_dict({"effects": ["pbr", "orm"]})


def test_the_emissive_texture_times_the_factor_is_what_a_dark_quad_shows(renderer, tmp_path):
    """glTF's emissiveTexture (sRGB) times emissiveFactor x strength, read from the file by the model scene
    (which turns `emission` on): with no light and no environment each half of the quad is its texel's
    linear colour times the factor, to 2e-3 in the float readback."""
    import pygltflib

    from vkd20.assets import samples
    from vkd20.colour import srgb_decode
    from vkd20.model.gltf import write_gltf
    from vkd20.scene.schema import load_scene, with_overrides

    img = np.zeros((16, 16, 3), np.uint8)
    img[:, :8], img[:, 8:] = (200, 60, 20), (30, 90, 220)
    Image.fromarray(img).save(tmp_path / "glow.png")
    path = tmp_path / "glow.gltf"
    write_gltf(samples.orientation_quad(), path, albedo=tmp_path / "glow.png", emissive=(1.0, 0.5, 1.0))
    g = pygltflib.GLTF2().load(str(path))
    albedo = g.materials[0].pbrMetallicRoughness.baseColorTexture.index
    g.materials[0].emissiveTexture = pygltflib.TextureInfo(index=albedo)
    g.save(str(path))
    s = with_overrides(load_scene("model"), mesh=str(path), size=[64, 64], samples=1, background=[0.0, 0.0, 0.0],
                       camera={"fit": False, "eye": [0.0, 0.0, 3.0], "target": [0.0, 0.0, 0.0], "fov_y": 60.0},
                       light={"ambient": [0.0, 0.0, 0.0], "intensity": 0.0}, ibl={"intensity": 0.0},
                       sampler={"mipmap": "none"})
    res = renderer.render(s)
    assert "emission" in res.sidecar["scene"]["effects"]
    side, image = res.sidecar, res.image
    origin, direction = pixel_rays(side)
    p = origin + direction * (-origin[..., 2] / direction[..., 2])[..., None]
    for texel, half in (((200, 60, 20), p[..., 0] < -0.2), ((30, 90, 220), p[..., 0] > 0.2)):
        mask = half & (np.abs(p[..., 0]) < 0.9) & (np.abs(p[..., 1]) < 0.9)
        want = srgb_decode(np.array(texel) / 255.0) * [1.0, 0.5, 1.0]
        assert mask.sum() > 200
        np.testing.assert_allclose(image[mask][:, :3], np.tile(want, (mask.sum(), 1)), atol=2e-3)


# ---- KHR_lights_punctual ------------------------------------------------------------------------------------
def _lit_sphere(tmp_path: Path) -> tuple[Path, list[dict]]:
    """The sphere as glTF, scaled 10x by its node, with a point light (range 100), a spot light aimed at
    it and a directional light (KHR_lights_punctual on three more nodes)."""
    import pygltflib

    from vkd20.assets import samples
    from vkd20.model.gltf import write_gltf
    from vkd20.model.normals import shading_normals

    path = tmp_path / "lit.gltf"
    write_gltf(shading_normals(samples.sphere(20, 40), "smooth", 30.0), path)
    g = pygltflib.GLTF2().load(str(path))
    g.nodes[0].scale = [10.0, 10.0, 10.0]
    lights = [{"type": "point", "color": [1.0, 0.9, 0.8], "intensity": 2500.0, "range": 100.0, "at": [0.0, 30.0, 20.0]},
              {"type": "spot", "color": [0.6, 0.8, 1.0], "intensity": 4000.0, "at": [25.0, 0.0, 25.0],
               "spot": {"innerConeAngle": 0.1, "outerConeAngle": 0.3}},
              {"type": "directional", "color": [1.0, 1.0, 1.0], "intensity": 0.8, "at": [0.0, 0.0, 0.0]}]
    g.extensions = {"KHR_lights_punctual": {"lights": [{k: v for k, v in x.items() if k != "at"} for x in lights]}}
    g.extensionsUsed = ["KHR_lights_punctual"]
    rotations = [[0.0, 0.0, 0.0, 1.0],
                 [0.0, 0.3826834, 0.0, 0.9238795],              # -Z turned 45 degrees about +Y: towards -x, -z
                 [-0.3535534, 0.3535534, 0.1464466, 0.8535534]]  # some direction from above
    for k, (x, rot) in enumerate(zip(lights, rotations, strict=True)):
        g.nodes.append(pygltflib.Node(translation=x["at"], rotation=rot,
                                      extensions={"KHR_lights_punctual": {"light": k}}))
        g.scenes[0].nodes.append(len(g.nodes) - 1)
    g.save(str(path))
    return path, lights


def _lit_scene(path: Path, eye: list[float], material: dict):
    """The lit sphere's file in pbr alone (its own lights only), 128x128, looked at from `eye`."""
    return scene_from_dict({"mesh": str(path), "effects": ["pbr"], "size": [128, 128], "samples": 1,
                            "background": [0, 0, 0], "camera": {"eye": eye, "target": [0.0, 0.0, 0.0], "far": 1000.0},
                            "light": {"intensity": 0.0, "ambient": [0, 0, 0]}, "material": material})


def test_a_files_punctual_lights_are_drawn_as_gltf_defines_them(renderer, tmp_path):
    """KHR_lights_punctual: a point light (candela over d^2, in world units whatever the model's scale, with
    the range window), a spot (its smooth cone) and a directional light (lux) on the sphere scaled 10x:
    every interior pixel is the sum of Appendix B's f E (n.l) over the three, within 1% + 2e-3."""

    path, lights = _lit_sphere(tmp_path)
    mesh = read_mesh(path)
    assert [x["type"] for x in mesh.lights] == ["point", "spot", "directional"]
    s = _lit_scene(path, [0.0, 0.0, 35.0], {"base_color": [0.9, 0.7, 0.5], "metallic": 0.3, "roughness": 0.45})
    res = renderer.render(s)
    inside, p, n, v = shaded_hits(mesh, res.sidecar)
    from vkd20.colour import srgb_decode

    base = srgb_decode(np.array([0.9, 0.7, 0.5]))
    want = np.zeros_like(p)
    for light in mesh.lights:
        e = np.asarray(light["color"]) * light["intensity"]
        if light["type"] == "directional":
            to_light = np.tile(-np.asarray(light["direction"]), (len(p), 1))
            falloff = np.ones(len(p))
        else:
            d = np.asarray(light["position"]) - p
            dist = np.linalg.norm(d, axis=1)
            to_light = d / dist[:, None]
            falloff = 1 / dist**2
            if light["range"]:
                falloff *= np.clip(1 - (dist / light["range"]) ** 4, 0, 1)
            if light["type"] == "spot":
                scale = 1 / max(1e-3, np.cos(light["inner"]) - np.cos(light["outer"]))
                cd = np.clip((to_light @ -np.asarray(light["direction"]) - np.cos(light["outer"])) * scale, 0, 1)
                falloff *= cd * cd
        n_l = np.clip(np.sum(n * to_light, axis=1), 0, None)
        want += appendix_b(n, v, to_light, base, 0.3, 0.45) * e * (falloff * n_l)[:, None]
    got = res.image[inside][:, :3]
    assert inside.sum() > 3000 and np.isfinite(res.image).all() and want.max() > 0.1
    err = np.abs(got - want) - (0.01 * np.abs(want) + 2e-3)
    assert (err <= 0).mean() > 0.995, float(err.max())
    # the spot's cone leaves part of the sphere in its shadow-free dark: the falloff is drawn, not ignored
    assert res.sidecar["scene"]["light"]["file_lights"] is True


def test_the_gl_twin_draws_the_files_lights_alike(renderer, tmp_path):
    from vkd20.gl.renderer import GLRenderer

    path, _ = _lit_sphere(tmp_path)
    s = scene_from_dict({"mesh": str(path), "effects": ["pbr"], "size": [96, 96], "samples": 1,
                         "camera": {"eye": [0.0, 0.0, 35.0], "target": [0.0, 0.0, 0.0], "far": 1000.0},
                         "light": {"intensity": 0.0}, "material": {"metallic": 0.3, "roughness": 0.45}})
    with GLRenderer() as gl:
        a = gl.render(s, precision="8bit").rgba8.astype(int)
    b = renderer.render(s, precision="8bit").rgba8.astype(int)
    assert b[..., :3].max() > 100                       # lit by the file's lights alone
    assert np.abs(a - b).max() <= 3
    off = renderer.render(scene_from_dict({**s.as_dict(), "light": {"intensity": 0.0, "file_lights": False,
                                                                    "ambient": [0.0, 0.0, 0.0]}}), precision="8bit")
    covered = off.rgba8[..., 3] > 0
    assert covered.mean() > 0.2 and off.rgba8[covered][:, :3].max() == 0     # light.file_lights = false: none


def test_a_lit_pbr_frame_holds_memory_flat(tmp_path):
    """The file's lights and the environment through 60 frames: the process's memory stays flat (no table,
    upload or shader variant is made again per frame)."""
    from tests.test_memory import rss_growth_mb

    path, _ = _lit_sphere(tmp_path)
    s = scene_from_dict({"mesh": str(path), "effects": ["pbr", "ibl"], "size": [32, 32], "samples": 1,
                         "camera": {"eye": [0.0, 0.0, 35.0], "target": [0.0, 0.0, 0.0], "far": 1000.0}})
    grown = rss_growth_mb(s)
    assert grown < 2.0, f"RSS grew {grown:.1f} MB over 60 lit pbr frames"


# ---- issue 51: tests that see what the furnace and the tables alone let through -------------------------------
def test_an_ldr_environment_lights_in_linear_radiance(renderer, sphere, tmp_path):
    """A uniform grey LDR cube (sRGB 128 on every face) is radiance srgb_decode(128/255) = 0.216: the white
    furnace gives back exactly that, not the encoded 0.502 (the white furnace itself cannot see the decode:
    1 is 1 either way)."""
    from vkd20.colour import srgb_decode

    grey = _cube(tmp_path, "grey", [np.full((16, 16, 3), 128, np.uint8)] * 6)
    s = scene_from_dict(_scene(sphere, light={"intensity": 0.0, "ambient": [0.0, 0.0, 0.0]},
                               material={"base_color": [1.0, 1.0, 1.0], "metallic": 1.0, "roughness": 0.5},
                               ibl={"environment": str(grey)}))
    img = renderer.render(s).image
    cover = img[..., 3] > 0.5
    want = float(srgb_decode(np.float64(128 / 255)))
    assert abs(float(np.median(img[cover][:, :3])) - want) < 0.03 * want


def test_aces_is_hills_fit_as_his_row_major_matrices_say():
    """Hill's ACESFitted (BakingLab, HLSL): color = mul(ACESInputMat, color), the RRT/ODT fit, then
    mul(ACESOutputMat, color), the matrices as he writes them (rows). A transposed matrix fails on colour."""
    from vkd20.colour import tonemap

    inp = np.array([[0.59719, 0.35458, 0.04823], [0.07600, 0.90834, 0.01566], [0.02840, 0.13383, 0.83777]])
    out = np.array([[1.60475, -0.53108, -0.07367], [-0.10208, 1.10813, -0.00605], [-0.00327, -0.07276, 1.07602]])
    c = np.array([[0.9, 0.3, 0.05], [0.02, 0.4, 1.7], [3.0, 3.0, 3.0]])
    v = c @ inp.T
    v = (v * (v + 0.0245786) - 0.000090537) / (v * (0.983729 * v + 0.4329510) + 0.238081)
    want = np.clip(v @ out.T, 0.0, 1.0)
    np.testing.assert_allclose(tonemap(c, "aces"), want, atol=1e-6)


def test_the_gltf_defaults_a_reader_may_get_wrong(tmp_path):
    """A primitive without a material gets glTF's default material, metallic 1 and roughness 1 (not a
    dielectric); a spot light that gives no cone has inner 0 and outer pi/4 (not pi/2); a node camera's
    axes are its matrix's columns, normalised (a non-uniform scale on the node leaves them orthonormal)."""
    import json

    from vkd20.model.gltf import read_gltf, write_gltf
    from vkd20.model.mesh import d20

    path = tmp_path / "defaults.gltf"
    write_gltf(d20(), path)
    g = json.loads(path.read_text())
    del g["meshes"][0]["primitives"][0]["material"]
    g.pop("materials", None)
    g["extensionsUsed"] = ["KHR_lights_punctual"]
    g["extensions"] = {"KHR_lights_punctual": {"lights": [{"type": "spot", "intensity": 5.0}]}}
    g["cameras"] = [{"type": "perspective", "perspective": {"yfov": 0.7, "znear": 0.1}}]
    g["nodes"] += [{"extensions": {"KHR_lights_punctual": {"light": 0}}, "translation": [0, 3, 0]},
                   {"camera": 0, "rotation": [0.0, np.sin(np.pi / 8), 0.0, np.cos(np.pi / 8)], "scale": [3.0, 0.5, 2.0],
                    "translation": [4, 0, 0]}]
    g["scenes"][0]["nodes"] += [len(g["nodes"]) - 2, len(g["nodes"]) - 1]
    path.write_text(json.dumps(g))
    mesh = read_gltf(path)
    assert (mesh.material.metallic, mesh.material.roughness) == (1.0, 1.0)
    (light,) = mesh.lights
    assert light["inner"] == 0.0 and light["outer"] == pytest.approx(np.pi / 4)
    (cam,) = [c for c in mesh.cameras if c["index"] == 0]
    forward = np.subtract(cam["target"], cam["eye"])
    forward /= np.linalg.norm(forward)
    np.testing.assert_allclose(forward, [-np.sqrt(0.5), 0.0, -np.sqrt(0.5)], atol=1e-9)   # -Z turned 45 deg about Y
    np.testing.assert_allclose(cam["up"], [0.0, 1.0, 0.0], atol=1e-9)
    # the target on the axis as deep as the model's centre (what turntables orbit): unit axes, not scaled ones
    depth = float(np.dot(np.subtract(mesh.origin, cam["eye"]), forward))
    assert np.linalg.norm(np.subtract(cam["target"], cam["eye"])) == pytest.approx(depth, rel=1e-9)


def test_a_texture_transform_is_translation_rotation_scale_in_that_order():
    """KHR_texture_transform: uv' = T(offset) R(rotation) S(scale) uv on glTF's uvs (v down), R = [[cos, sin],
    [-sin, cos]]; ours are v up, F(u, v) = (u, 1 - v) on both sides. Written out here, against
    material.py::uv_transform, with a rotation and a non-uniform scale (T S R or R T S differ)."""
    from vkd20.model.gltf import uv_transform

    ext = {"offset": [0.1, 0.25], "rotation": 0.4, "scale": [2.0, 0.5]}
    m = np.array(uv_transform(ext)).reshape(2, 3)
    c, s = np.cos(0.4), np.sin(0.4)
    for u, v in ((0.0, 0.0), (0.3, 0.7), (1.0, 0.2)):
        gu, gv = u, 1 - v                                       # ours -> glTF's
        su, sv = 2.0 * gu, 0.5 * gv                             # S
        ru, rv = c * su + s * sv, -s * su + c * sv              # R
        tu, tv = ru + 0.1, rv + 0.25                            # T
        np.testing.assert_allclose(m @ [u, v, 1.0], [tu, 1 - tv], atol=1e-12)


def test_a_cubicspline_rotation_is_a_unit_quaternion_between_keys():
    """The Hermite curve between two unit quaternions with tangents is not unit: glTF says normalise it."""
    from vkd20.model.animation import Channel, sample

    s = np.sqrt(0.5)
    values = np.array([[[0.0, 0.0, 0.0, 0.0], [0.0, 0.0, 0.0, 1.0], [0.0, 2.0, 0.0, 0.0]],
                       [[0.0, 2.0, 0.0, 0.0], [0.0, s, 0.0, s], [0.0, 0.0, 0.0, 0.0]]])
    q = sample(Channel(0, "rotation", "CUBICSPLINE", np.array([0.0, 1.0]), values), 0.5)
    assert abs(np.linalg.norm(q) - 1.0) < 1e-12


def test_the_file_hash_memo_sees_a_rewritten_file(tmp_path):
    """diskcache.file_hash remembers by (path, mtime, size): a file rewritten with the same size but another
    mtime is hashed again (a memo keyed by the path alone would serve the old content's key)."""
    import os

    from vkd20.textures import diskcache

    p = tmp_path / "env.png"
    p.write_bytes(b"a" * 64)
    first = diskcache.file_hash(p)
    p.write_bytes(b"b" * 64)
    st = p.stat()
    os.utime(p, ns=(st.st_atime_ns, st.st_mtime_ns + 10**9))
    assert diskcache.file_hash(p) != first


def test_every_ibl_knob_is_in_the_prefiltered_cubes_cache_key():
    """The prefiltered levels are kept in the disk cache by their inputs' hashes and the texture variant:
    the face size and the GGX sample count are both in it (a key without the samples served a 96-sample
    cube to a 4096-sample request)."""
    from vkd20.effects import registry
    from vkd20.scene.schema import load_scene, with_overrides

    ibl_effect = registry()["ibl"]
    base = load_scene("model")
    keys = {ibl_effect.texture_variant(with_overrides(base, ibl=changes))
            for changes in ({}, {"samples": 32}, {"size": 32}, {"samples": 32, "size": 32})}
    assert len(keys) == 4


def _sky_ground(folder: Path, n: int = 16) -> Path:
    """A cube lit from above: +Y white, -Y black, each side face white above its horizon (rows of t < 0.5: y
    > 0 in the Vulkan face table) and black below."""
    white, black = np.full((n, n, 3), 255, np.uint8), np.zeros((n, n, 3), np.uint8)
    side = np.concatenate([white[: n // 2], black[n // 2:]])
    return _cube(folder, "sky", [side, side, white, black, side, side])      # +X -X +Y -Y +Z -Z


@pytest.mark.parametrize("metallic, roughness", [(1.0, 0.0), (0.0, 1.0)])
def test_the_environments_light_comes_from_where_it_is(renderer, sphere, tmp_path, metallic, roughness):
    """Under a sky (white above, black below), a mirror sphere reflects the sky in its upper half and the ground
    in its lower half (the prefiltered cube read at reflect(-v, n): at reflect(v, n) it is the other way); a
    rough white sphere's irradiance (the harmonics' band 1 y) is bright on top and dark below, the same left and
    right (band 1's x and y swapped light it from the side)."""
    s = scene_from_dict(_scene(sphere, light={"intensity": 0.0, "ambient": [0.0, 0.0, 0.0]},
                               material={"base_color": [1.0, 1.0, 1.0], "metallic": metallic, "roughness": roughness},
                               ibl={"environment": str(_sky_ground(tmp_path))}))
    img = renderer.render(s).image
    cover = img[..., 3] > 0.5
    ys, xs = np.nonzero(cover)
    cy, cx, r = ys.mean(), xs.mean(), (ys.max() - ys.min()) / 2
    lum = img[..., :3].mean(-1)
    band = lambda m: lum[cover & m].mean()  # noqa: E731
    yy, xx = np.indices(lum.shape)
    top, bottom = band(yy < cy - 0.3 * r), band(yy > cy + 0.3 * r)
    left, right = band(xx < cx - 0.3 * r), band(xx > cx + 0.3 * r)
    assert top > 0.5 and bottom < 0.5 * top, (top, bottom)
    assert abs(left - right) < 0.05 * top, (left, right)


def test_a_point_lights_range_ends_its_light_where_glTF_says(renderer, tmp_path):
    """A point light of range 40 (world units) 36 from the centre of the sphere scaled 10x: its surface spans
    26 to 46 from the light, so the window clamp(1 - (d / range)^4, 0, 1) runs from 0.82 to 0 across it, and
    every point beyond 40 is black (a window dropped, or a range left in world units while the GPU's lengths
    are in the mesh's size, lights them). Each interior pixel against glTF's formula, within 1% + 2e-3."""
    import pygltflib

    path, _ = _lit_sphere(tmp_path)
    g = pygltflib.GLTF2().load(str(path))
    g.extensions["KHR_lights_punctual"]["lights"] = [{"type": "point", "color": [1.0, 1.0, 1.0], "intensity": 2000.0,
                                                      "range": 40.0}]
    g.nodes = g.nodes[:2]
    g.scenes[0].nodes = g.scenes[0].nodes[:2]
    g.save(str(path))
    mesh = read_mesh(path)
    s = _lit_scene(path, [35.0, 10.0, 0.0], {"base_color": [1.0, 1.0, 1.0], "metallic": 0.0, "roughness": 0.8})
    res = renderer.render(s)
    inside, p, n, v = shaded_hits(mesh, res.sidecar)
    (light,) = mesh.lights
    d = np.asarray(light["position"]) - p
    dist = np.linalg.norm(d, axis=1)
    to_light = d / dist[:, None]
    falloff = np.clip(1 - (dist / 40.0) ** 4, 0, 1) / dist**2
    n_l = np.clip(np.sum(n * to_light, axis=1), 0, None)
    want = appendix_b(n, v, to_light, np.ones(3), 0.0, 0.8) * 2000.0 * (falloff * n_l)[:, None]
    got = res.image[inside][:, :3]
    beyond = dist > 40.0
    assert beyond.sum() > 200 and (n_l[~beyond] > 0.1).sum() > 200
    assert np.abs(got[beyond]).max() < 2e-3
    assert np.all(np.abs(got - want) <= 0.01 * want + 2e-3)

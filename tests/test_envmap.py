"""Issue 3: environment mapping checked per pixel against the Vulkan spec's cube face selection."""

from __future__ import annotations

import numpy as np
import pytest
from PIL import Image

from tests.oracle import cube_direction, cube_select, interior, pixel_rays, raycast, srgb_encode
from tests.test_cli import assert_scene_fails
from vkd20.assets.cubes import FACES, TEST_COLORS, direction, select_face
from vkd20.model.mesh import d20
from vkd20.scene.camera import orbit_eye
from vkd20.scene.schema import DATA_DIR

N = 64   # face size of the coded cube


@pytest.fixture(scope="module")
def coded_cube(tmp_path_factory):
    """Texels encode (face, s, t): R = s, G = t at the texel centre, B = 40 * face + 20."""
    d = tmp_path_factory.mktemp("coded")
    c = np.round((np.arange(N) + 0.5) / N * 255).astype(np.uint8)
    s, t = np.meshgrid(c, c)
    for i, name in enumerate(FACES):
        img = np.stack([s, t, np.full_like(s, 40 * i + 20)], axis=-1)
        Image.fromarray(img).save(d / f"{name}.png")
    return d


def grazing_eye(face: int, angle_deg: float, dist: float = 3.5):
    m = d20()
    n = m.normals[3 * face]
    t = m.positions[3 * face + 1] - m.positions[3 * face]
    t -= n * np.dot(n, t)
    t /= np.linalg.norm(t)
    a = np.radians(angle_deg)
    centre = m.positions[3 * face:3 * face + 3].mean(axis=0)
    return list(centre + dist * (np.cos(a) * n + np.sin(a) * t)), list(centre)


def mirror_oracle(sidecar):
    mesh = d20()
    o, d = pixel_rays(sidecar)
    hit = raycast(mesh.positions, o, d)
    n = mesh.normals[3 * np.maximum(hit["face"], 0)]
    r = d - 2 * np.sum(d * n, axis=-1, keepdims=True) * n
    face, s, t = cube_select(r)
    return hit, face, s, t


POSES = [{"camera.eye": orbit_eye(25, 20, 4.0)}, {"camera.eye": orbit_eye(160, -40, 3.5)},
         {"camera.eye": orbit_eye(-80, 70, 3.0)}]
GRAZING = [(3, 80.0), (11, 84.0)]


def _eye_for(pose):
    if isinstance(pose, tuple):
        eye, target = grazing_eye(*pose)
        return {"camera.eye": eye, "camera.target": target}
    return pose


@pytest.mark.parametrize("pose", POSES + GRAZING, ids=["front", "below", "above", "graze80", "graze84"])
def test_mirror_matches_spec_face_selection_per_pixel(render, coded_cube, pose):
    res = render({"effects": ["envmap"], "samples": 1, "size": [200, 160], "background": [0, 0, 0],
                  "material": {"reflectivity": 1.0}, "textures": {"environment": str(coded_cube)}},
                 **_eye_for(pose))
    hit, face, s, t = mirror_oracle(res.sidecar)
    ok = interior(hit["face"], 1)
    margin = 1.5 / N        # seamless filtering blends across cube edges within a texel
    ok &= (s > margin) & (s < 1 - margin) & (t > margin) & (t < 1 - margin)
    assert ok.sum() > (30 if isinstance(pose, tuple) else 1500), ok.sum()
    enc = srgb_encode(res.image[..., :3])
    got_face = np.round((enc[..., 2] * 255 - 20) / 40)
    assert np.mean(got_face[ok] == face[ok]) > 0.999
    err_s = np.abs(enc[..., 0] - s)[ok]
    err_t = np.abs(enc[..., 1] - t)[ok]
    assert err_s.max() < 2.5 / N and err_t.max() < 2.5 / N, (err_s.max(), err_t.max())
    assert np.median(err_s) < 0.5 / N and np.median(err_t) < 0.5 / N


def _classify(rgb: np.ndarray) -> np.ndarray:
    """Nearest base hue; -1 for unsaturated pixels (the white labels, the dark grid)."""
    base = np.array([TEST_COLORS[f] for f in FACES])
    mx = np.maximum(rgb.max(axis=-1, keepdims=True), 1e-6)
    hue = rgb / mx
    bh = base / base.max(axis=-1, keepdims=True)
    cls = np.argmin(np.linalg.norm(hue[..., None, :] - bh, axis=-1), axis=-1)
    saturated = (rgb.max(axis=-1) - rgb.min(axis=-1)) / mx[..., 0] > 0.5
    return np.where(saturated & (mx[..., 0] > 0.2), cls, -1)


@pytest.mark.parametrize("pose", POSES[:2])
def test_debug_cube_each_face_reflects_the_predicted_colour(render, pose):
    res = render({"effects": ["envmap"], "samples": 1, "size": [240, 240], "background": [0, 0, 0],
                  "material": {"reflectivity": 1.0}, "textures": {"environment": "cube-test"}}, **pose)
    hit, face, _, _ = mirror_oracle(res.sidecar)
    ok = interior(hit["face"], 2)
    got = _classify(srgb_encode(res.image[..., :3]))
    checked = 0
    for f in np.unique(hit["face"][ok]):
        sel = ok & (hit["face"] == f) & (got >= 0)
        if sel.sum() < 50:
            continue
        want = np.bincount(face[sel], minlength=6).argmax()
        have = np.bincount(got[sel], minlength=6).argmax()
        assert have == want, f"die face {f}: reflects {FACES[have]}, spec says {FACES[want]}"
        assert np.mean(got[sel] == face[sel]) > 0.9
        checked += 1
    assert checked >= 5


def test_cube_room_is_continuous_across_seams():
    """Each edge texel against the texel one step across the seam, found through the spec's table."""
    faces = [np.asarray(Image.open(DATA_DIR / f"cube-room_{f}.png")).astype(np.float64) / 255 for f in FACES]
    size = faces[0].shape[0]
    assert size >= 512 and all(f.shape == (size, size, 3) for f in faces)
    c = (np.arange(size) + 0.5) / size * 2 - 1
    across = 1 + 1.0 / size                    # the next texel centre past the edge
    edges = {  # (rows, cols) of the edge texels, and the (sc, tc) just beyond them
        "top": ((0, slice(None)), (c, -across)), "bottom": ((-1, slice(None)), (c, across)),
        "left": ((slice(None), 0), (-across, c)), "right": ((slice(None), -1), (across, c)),
    }
    diffs = []
    for i in range(6):
        for rows_cols, (sc, tc) in edges.values():
            f2, s2, t2 = cube_select(cube_direction(i, sc, tc))
            assert np.all(f2 != i)
            col = np.clip((s2 * size).astype(int), 0, size - 1)
            row = np.clip((t2 * size).astype(int), 0, size - 1)
            neighbour = np.array([faces[f][r, cc] for f, r, cc in zip(f2, row, col, strict=True)])
            diffs.append(np.abs(neighbour - faces[i][rows_cols]).max(axis=-1))
    diffs = np.concatenate(diffs)
    # Two texels apart on a smooth image: tiny, except where a plank joint or a frame edge passes.
    assert np.median(diffs) < 2 / 255 and np.percentile(diffs, 99) < 0.15, (np.median(diffs),
                                                                            np.percentile(diffs, 99))


def test_sidecar_lists_the_cube_and_only_when_asked(render):
    with_env = render("lab3-2-envmap", size=[32, 32])
    cube = [t for t in with_env.sidecar["textures"] if t["name"] == "environment"]
    assert len(cube) == 1
    assert cube[0]["layers"] == 6 and cube[0]["format"] == "R8G8B8A8_SRGB"
    assert cube[0]["mip_levels"] == int(cube[0]["width"]).bit_length()
    assert [f.rsplit("_", 1)[1] for f in cube[0]["files"]] == [f"{f}.png" for f in FACES]
    plain = render("lab3-1-texture", size=[32, 32])
    assert all(t["name"] != "environment" for t in plain.sidecar["textures"])


def test_environment_stays_put_while_the_camera_orbits(render):
    """The background is the cube itself: pixel rays sampled in world space, whatever the pose."""
    for pose in POSES[:2]:
        res = render({"effects": ["envmap"], "samples": 1, "size": [96, 96], "background": "environment",
                      "textures": {"environment": "cube-test"}}, **pose)
        _, d = pixel_rays(res.sidecar)
        face, _, _ = cube_select(d)
        got = _classify(srgb_encode(res.image[..., :3]))
        bg = (res.image[..., 3] < 0.5) & (got >= 0)
        assert bg.sum() > 2000
        assert np.mean(got[bg] == face[bg]) > 0.95


def _faces(tmp_path, sizes, mode="RGB", skip=None):
    d = tmp_path / "cube"
    d.mkdir()
    for name, (w, h) in zip(FACES, sizes, strict=True):
        if name != skip:
            Image.new(mode, (w, h), 128).save(d / f"{name}.png")
    return d


@pytest.mark.parametrize("case,expect", [
    ("missing", "image not found"),
    ("nonsquare", "cube face negy"),
    ("mismatched", "is 32x32 but posx is 16x16"),
])
def test_bad_cube_faces_are_one_line_errors(tmp_path, capsys, case, expect):
    sizes = [(16, 16)] * 6
    if case == "nonsquare":
        sizes[3] = (16, 8)
    if case == "mismatched":
        sizes[4] = (32, 32)
    d = _faces(tmp_path, sizes, skip="posz" if case == "missing" else None)
    assert_scene_fails(tmp_path, capsys, f'effects = ["envmap"]\n[textures]\nenvironment = "{d}"\n', expect)


def test_cube_faces_of_mixed_modes_are_converted_to_one(render, tmp_path):
    """Grey, palette and RGB faces of the same grey render exactly like six RGB faces (issue 23)."""
    rgb, mixed = tmp_path / "rgb", tmp_path / "mixed"
    rgb.mkdir()
    mixed.mkdir()
    for i, name in enumerate(FACES):
        img = Image.new("RGB", (16, 16), (128, 128, 128))
        img.save(rgb / f"{name}.png")
        other = img.convert("L") if i % 3 == 1 else img.convert("P", palette=Image.Palette.ADAPTIVE) if i % 3 else img
        other.save(mixed / f"{name}.png")
    common = {"effects": ["envmap"], "samples": 1, "size": [32, 32], "material": {"reflectivity": 1.0}}
    a = render({**common, "textures": {"environment": str(rgb)}}, precision="8bit")
    b = render({**common, "textures": {"environment": str(mixed)}}, precision="8bit")
    assert np.array_equal(a.rgba8, b.rgba8)


def test_six_listed_face_files_work_like_a_folder(render, coded_cube):
    files = [str(coded_cube / f"{f}.png") for f in FACES]
    common = {"effects": ["envmap"], "samples": 1, "size": [64, 64], "material": {"reflectivity": 1.0}}
    a = render({**common, "textures": {"environment": str(coded_cube)}})
    b = render({**common, "textures": {"environment": files}})
    assert np.array_equal(a.image, b.image)
    assert [t["files"] for t in b.sidecar["textures"]] == [files]


def test_package_face_selection_agrees_with_the_spec_table():
    """vkd20.assets.cubes (used to bake the cube faces) against the tests' own copy of the spec's table."""
    rng = np.random.default_rng(3)
    r = rng.normal(size=(20000, 3))
    r[:100] = np.sign(r[:100]) * 1.0                     # exact ties: x, then y, then z
    want, got = cube_select(r), select_face(r)
    assert np.array_equal(want[0], got[0]) and np.allclose(want[1], got[1]) and np.allclose(want[2], got[2])
    sc, tc = rng.uniform(-1, 1, (2, 500))
    for face in range(6):
        assert np.allclose(direction(face, sc, tc), cube_direction(face, sc, tc))


def test_one_environment_flag_lights_and_backs_a_model_and_backs_a_die_without_reflection(tmp_path, capsys,
                                                                                        coded_cube):
    """`--environment DIR`: a model's ibl light and its background (envmap added as the backdrop: every
    background pixel shows the cube face the spec selects for its ray), and a die scene without envmap gets
    the backdrop only (material.reflectivity 0: no reflection compiled; the die's pixels are unchanged)."""
    import json

    from tests.test_cli import run_cli
    from tests.test_public_models import MODELS

    def box(*extra: str) -> np.ndarray:
        out = tmp_path / "box.png"
        code, _, err = run_cli(capsys, "render", str(MODELS / "BoxTextured.glb"), "--environment", str(coded_cube),
                               "--size", "96x96", "--samples", "1", "-o", str(out), *extra)
        assert code == 0, err
        return np.asarray(Image.open(out))[..., :3].astype(int)

    magenta, img = box("--background", "1,0,1"), box()
    side = json.loads((tmp_path / "box.png.json").read_text())
    scene = side["scene"]
    assert (scene["ibl"]["environment"], scene["textures"]["environment"]) == (str(coded_cube), str(coded_cube))
    assert scene["background"] == "environment" and {"pbr", "ibl", "envmap"} <= set(scene["effects"])
    behind = (magenta == [255, 0, 255]).all(-1)          # the same light, the background alone differs
    assert 0.3 < behind.mean() < 0.9 and (img[~behind] == magenta[~behind]).all()
    _, d = pixel_rays(side)
    face, s, t = cube_select(d)
    inside = interior(np.where(behind, 0, -1), 1) & (np.minimum(np.minimum(s, 1 - s), np.minimum(t, 1 - t)) > 2 / N)
    assert inside.sum() > 2000
    assert np.mean(np.abs(img[..., 2][inside] - (40 * face[inside] + 20)) <= 3) > 0.99

    def die(*extra: str) -> np.ndarray:
        code, _, err = run_cli(capsys, "render", "--scene", "lab3-1-texture", "--size", "64x64", "--samples", "1",
                               "-o", str(tmp_path / "die.png"), *extra)
        assert code == 0, err
        return np.asarray(Image.open(tmp_path / "die.png")).astype(int)

    plain, backed = die(), die("--environment", str(coded_cube))
    side = json.loads((tmp_path / "die.png.json").read_text())
    assert side["scene"]["effects"] == ["texture", "envmap"] and side["scene"]["material"]["reflectivity"] == 0.0
    assert side["shaders"] == ["d20.vert.spv", "d20.frag.TEXTURE.spv"]          # no ENVMAP variant
    hit = raycast(d20().positions, *pixel_rays(side))["face"] >= 0
    drawn = interior(np.where(hit, 0, -1), 1)
    assert np.abs(plain[drawn] - backed[drawn]).max() <= 1                  # the die as without it
    behind = interior(np.where(hit, -1, 0), 1)
    assert np.abs(plain[behind] - backed[behind]).mean() > 20               # the cube behind it

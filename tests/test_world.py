"""Issue 23: numerically stable at any scale. The GPU sees the world relative to the eye and in units of
the mesh's size (vkd20/scene/world.py), and depth is reversed (vkd20/scene/camera.py): a uniformly scaled or
translated world renders the same image, near/far ranges far beyond a standard depth buffer's resolve the
die's faces, and two close surfaces far away do not z-fight."""

from __future__ import annotations

import math
import re
from pathlib import Path

import numpy as np
import pytest

from tests.conftest import save_failure
from tests.oracle import interior, pixel_rays, raycast
from vkd20.errors import UserError
from vkd20.frame.description import FramePlanner
from vkd20.model.mesh import Mesh, d20
from vkd20.model.obj import read_obj, write_obj
from vkd20.scene.camera import depth_of, projection_matrix
from vkd20.scene.schema import Camera, load_scene, scene_from_dict, with_overrides

SIZE = [72, 72]
# One scene per technique the issue names, each on alone (the relief depths are world lengths, scaled).
TECHNIQUES = {
    "texture": {"effects": ["texture"]},
    "envmap": {"effects": ["texture", "envmap"]},
    "normalmap": {"effects": ["texture", "normalmap"]},
    "parallax": {"effects": ["texture", "parallax"]},
    "displacement": {"effects": ["texture", "displacement"], "displacement": {"subdivide": 4}},
}


def _world(folder: Path, scale: float, offset: float, technique: str) -> dict:
    """The full scene's die as an OBJ, with its mesh, camera, light and relief depths scaled by `scale`
    and moved by `offset` along (1, 1, 1)."""
    shift = np.full(3, offset)
    path = folder / f"d20-{scale:g}-{offset:g}.obj"
    if not path.exists():
        m = d20()
        write_obj(Mesh(m.positions, m.normals, m.uvs, m.face_names, origin=shift, unit=scale), path)
    base = load_scene("full")
    cam, light = base.camera, base.light
    place = lambda p: [float(x) for x in np.asarray(p) * scale + shift]  # noqa: E731
    data = {"mesh": str(path), "size": SIZE, "samples": 1, **TECHNIQUES[technique],
            "camera": {"eye": place(cam.eye), "target": place(cam.target), "near": cam.near * scale,
                       "far": cam.far * scale},
            "light": {"position": place(light.position)},
            "parallax": {"scale": base.parallax.scale * scale}}     # (the derived normal map's depth too)
    data["displacement"] = {**data.get("displacement", {}), "scale": base.displacement.scale * scale}
    return data


@pytest.fixture(scope="module")
def unit_images(renderer, tmp_path_factory):
    folder = tmp_path_factory.mktemp("world")
    images = {t: renderer.render(scene_from_dict(_world(folder, 1.0, 0.0, t)), precision="8bit").pixels
              for t in TECHNIQUES}
    return folder, images


def _compare(name: str, got: np.ndarray, want: np.ndarray, exact: bool = True) -> None:
    """Mean display-encoded difference <= 0.01; where the world's float64 numbers are exact, <= 1 LSB
    everywhere, else at most 2 % of the pixels above it."""
    diff = np.abs(got.astype(np.int16) - want.astype(np.int16))
    mean, off = diff.mean() / 255, (diff.max(axis=2) > 1).mean()
    if mean > 0.01 or off > (0 if exact else 0.02):
        save_failure(name, got=got, want=want, diff=np.minimum(diff * 40, 255).astype(np.uint8))
    assert mean <= 0.01, f"{name}: mean display-encoded difference {mean:.4f}"
    assert off <= (0 if exact else 0.02), f"{name}: max difference {diff.max()} LSB at {off:.2%} of the pixels"


@pytest.mark.parametrize("technique", list(TECHNIQUES))
@pytest.mark.parametrize("k", range(-30, 31, 6))
def test_a_scaled_world_renders_the_same_image(renderer, unit_images, technique, k):
    folder, images = unit_images
    res = renderer.render(scene_from_dict(_world(folder, 10.0 ** k, 0.0, technique)), precision="8bit")
    _compare(f"world-scale-1e{k}-{technique}", res.pixels, images[technique])


@pytest.mark.parametrize("technique", list(TECHNIQUES))
@pytest.mark.parametrize("k", [3, 6, 9, 12])
def test_a_translated_world_renders_the_same_image(renderer, unit_images, technique, k):
    folder, images = unit_images
    res = renderer.render(scene_from_dict(_world(folder, 1.0, 10.0 ** k, technique)), precision="8bit")
    # float64 spaces 1e9 by 1.2e-7 and 1e12 by 1.2e-4 of the die's size: the file's own coordinates move
    # its edges by up to 0.003 pixels here, so at 1e12 the image is equal in the mean, not to the LSB
    _compare(f"world-offset-1e{k}-{technique}", res.pixels, images[technique], exact=k <= 9)
    assert res.sidecar["warnings"] == []          # 1e12 is within float64's fine range for a unit die


def test_the_gpu_sees_the_same_numbers_at_any_scale(tmp_path):
    """The frame's GPU scene and matrices of a world scaled by 1e-30 or 1e30, or moved by 1e6, equal the
    unit world's to float64 rounding: the float32 the GPU gets is the same."""
    planner = FramePlanner()
    frames = [planner.prepare(scene_from_dict(_world(tmp_path, s, o, "displacement")), max_level=64.0)
              for s, o in ((1.0, 0.0), (1e-30, 0.0), (1e30, 0.0), (1.0, 1e6))]
    want = frames[0].gpu
    for f in frames[1:]:
        g = f.gpu
        for key in ("model", "view", "projection"):
            np.testing.assert_allclose(g.matrices[key], want.matrices[key], rtol=1e-9, atol=1e-9)
        np.testing.assert_allclose(g.scene.light.position, want.scene.light.position, rtol=1e-9)
        assert g.scene.camera.eye == (0.0, 0.0, 0.0)
        assert math.isclose(g.scene.displacement.scale, want.scene.displacement.scale, rel_tol=1e-9)
        np.testing.assert_allclose(f.mesh.positions, frames[0].mesh.positions, atol=1e-9)


def test_mesh_loading_subtracts_the_centre_in_float64(tmp_path):
    m = d20()
    path = tmp_path / "far.obj"
    write_obj(Mesh(m.positions, m.normals, m.uvs, m.face_names, origin=np.array([1e9, -3e8, 7.0]), unit=1e-3),
              path)
    got = read_obj(path)
    np.testing.assert_allclose(got.origin, [1e9, -3e8, 7.0], rtol=0, atol=1e-6)
    # float64 spaces 1e9 by 1.2e-7, 1.2e-4 of this die's size: its shape in its own units is that exact
    assert math.isclose(got.unit, 1e-3, rel_tol=3e-4)
    np.testing.assert_allclose(got.positions, m.positions, atol=3e-4)
    assert np.linalg.norm(got.positions, axis=1).max() == pytest.approx(1.0, abs=1e-15)


# ---- depth -------------------------------------------------------------------------------------------
@pytest.mark.parametrize("cam", [Camera(), Camera(far=math.inf), Camera(depth="standard"),
                                 Camera(near=1e-6, far=1e6), Camera(near=1e-6, far=math.inf)])
def test_projection_depth_is_the_stated_mapping(cam):
    p = projection_matrix(cam, 1.5)
    for d in (cam.near, 1.0, 7.5, 1e5):
        clip = p @ [0.3, -0.2, -d, 1.0]
        assert math.isclose(clip[2] / clip[3], float(depth_of(cam, d)), rel_tol=1e-12, abs_tol=1e-15)
    near = float(depth_of(cam, cam.near))
    assert near == pytest.approx(1.0 if cam.depth == "reversed" else 0.0, abs=1e-12)
    if not math.isinf(cam.far):
        assert float(depth_of(cam, cam.far)) == pytest.approx(0.0 if cam.depth == "reversed" else 1.0, abs=1e-12)


def test_reversed_depth_resolves_what_standard_depth_cannot():
    """float32 depth of two surfaces 1e6 away and 100 apart, near plane at 1: equal with standard depth,
    a million float32 steps apart with reversed depth (relative resolution about 2^-23 everywhere)."""
    for depth, distinct in (("standard", False), ("reversed", True)):
        cam = Camera(near=1.0, far=2e6, depth=depth)
        a, b = np.float32(depth_of(cam, 1e6 - 100)), np.float32(depth_of(cam, 1e6))
        assert (a != b) == distinct
    cam = Camera(near=1e-6, far=math.inf)
    d = np.geomspace(1e-5, 1e12, 200)
    z = depth_of(cam, d).astype(np.float32)
    step = np.abs(np.spacing(z)) / np.abs(np.gradient(depth_of(cam, d), d))   # distance per float32 step
    assert (step / d).max() < 2.5e-7


def _face_ids(image: np.ndarray, mesh: Mesh) -> np.ndarray:
    """The d20 face each pixel's uv (the uv view) lies in: the atlas triangles are disjoint."""
    uv = image[..., :2].reshape(-1, 2)
    tri = mesh.uvs.reshape(-1, 3, 2)
    out = np.full(len(uv), -1)
    for f, (a, b, c) in enumerate(tri):
        m = np.array([b - a, c - a]).T
        s, t = np.linalg.solve(m, (uv - a).T)
        inside = (s >= -1e-4) & (t >= -1e-4) & (s + t <= 1 + 1e-4)
        out[inside] = f
    return out.reshape(image.shape[:2])


@pytest.mark.parametrize("near,far", [(1e-6, 1e6), (1e-6, math.inf), (1e-3, 1e12), (0.1, math.inf)])
def test_near_far_ranges_resolve_the_faces(render, near, far):
    res = render({"effects": [], "view": "uv", "samples": 1, "size": [96, 96],
                  "camera": {"near": near, "far": far}})
    mesh = d20()
    o, d = pixel_rays(res.sidecar)
    hit = raycast(mesh.positions, o, d)
    ok = interior(hit["face"], 1)
    assert ok.sum() > 2000
    got = _face_ids(res.image, mesh)
    assert (got[ok] == hit["face"][ok]).all(), f"{(got[ok] != hit['face'][ok]).sum()} pixels on the wrong face"


def _quads(path: Path, gap: float) -> None:
    """Two 2e5-wide squares facing +z: the front one (uv 0.25) `gap` in front of the back one (uv 0.75),
    which comes second in the file, so it wins wherever the depth test cannot tell them apart."""
    h = 1e5
    corners = [(-h, -h), (h, -h), (h, h), (-h, -h), (h, h), (-h, h)]
    lines = []
    for z, uv in ((gap, 0.25), (0.0, 0.75)):
        lines += [f"v {x:.17g} {y:.17g} {z:.17g}" for x, y in corners]
        lines += [f"vt {uv} {uv}"] * 6
    lines += [f"f {i}/{i} {i + 1}/{i + 1} {i + 2}/{i + 2}" for i in range(1, 13, 3)]
    path.write_text("\n".join(lines) + "\n")


@pytest.mark.parametrize("depth", ["standard", "reversed"])
def test_two_close_surfaces_far_away(render, tmp_path, depth):
    """At 1e6 with the near plane at 1, surfaces 100 apart (1e-4 of the distance): standard depth cannot
    tell them apart (the back one, drawn last, shows through), reversed depth always can."""
    path = tmp_path / "quads.obj"
    _quads(path, 100.0)
    res = render({"effects": [], "view": "uv", "samples": 1, "size": [64, 64], "mesh": str(path),
                  "camera": {"eye": [0.0, 0.0, 1e6], "near": 1.0, "far": 2e6, "depth": depth}})
    covered = res.image[..., 3] > 0.5
    assert covered.sum() > 300
    back = np.isclose(res.image[..., 0], 0.75, atol=1e-3) & covered
    if depth == "reversed":
        assert back.sum() == 0
    else:
        assert back.sum() > 0.5 * covered.sum()        # z-fighting: the standard buffer loses the gap


def test_depth_readback_keeps_its_meaning_at_any_range(renderer):
    base = load_scene("full")
    for cam in ({}, {"far": math.inf}, {"near": 1e-6, "far": 1e9}, {"depth": "standard"}):
        s = with_overrides(base, effects=[], size=[48, 48], samples=1, camera=cam)
        res = renderer.render(s, depth=True)
        o, d = pixel_rays(res.sidecar)
        hit = raycast(d20().positions, o, d)
        ok = interior(hit["face"], 1)
        view = np.array(res.sidecar["matrices"]["view"])
        p = o + d * hit["t"][..., None]
        z = -(p[ok] @ view[:3, :3].T + view[:3, 3])[:, 2]
        assert np.isfinite(res.depth[ok]).all() and np.isinf(res.depth[hit["face"] < 0]).all()
        np.testing.assert_allclose(res.depth[ok], z, rtol=2e-5)


# ---- limits ------------------------------------------------------------------------------------------
@pytest.mark.parametrize("data,message", [
    ({"camera": {"eye": [1e151, 0, 0]}}, r"within \+-1e\+150"),
    ({"camera": {"near": 1e-200}}, "magnitude at least 1e-150"),
    ({"camera": {"depth": "standard", "far": math.inf}}, "standard depth cannot resolve"),
    ({"camera": {"fov_y": 5e-4}}, "must be >= 0.001"),
    ({"camera": {"far": -math.inf}}, "must be finite"),
])
def test_what_the_arithmetic_cannot_hold_is_refused(data, message):
    with pytest.raises(UserError, match=message):
        scene_from_dict(data)


@pytest.mark.parametrize("camera,message", [
    ({"eye": [0.0, 0.0, 2e9]}, "covers less than a pixel"),
    ({"near": 1e-31}, "float32 depth underflows"),
])
def test_placements_beyond_float32_are_one_line_errors(camera, message):
    with pytest.raises(UserError, match=message):
        FramePlanner().prepare(scene_from_dict({"effects": [], "camera": camera}), max_level=64.0)


def test_the_narrowest_and_widest_fields_of_view_render(render):
    c = d20().positions[:3].mean(axis=0)
    above_a_face = (c * (1 + 0.005 / np.linalg.norm(c))).tolist()     # 0.005 above face 0's centre
    for cam in ({"fov_y": 1e-3, "eye": [0.0, 0.0, 2e5], "near": 1e5, "far": math.inf},
                {"fov_y": 179.0, "eye": above_a_face, "near": 1e-3}):
        res = render({"effects": ["texture"], "size": [32, 32], "samples": 1, "camera": cam})
        assert res.image[16, 16, 3] == 1.0 and res.image[0, 0, 3] == 0.0      # the die at the centre only


@pytest.mark.parametrize("camera", [{"far": math.inf}, {"depth": "standard"}, {"near": 1e-6, "far": 1e12}])
def test_the_depth_mapping_changes_nothing_in_front_of_the_camera(renderer, camera):
    """The full scene (displacement, hybrid draw lists, envmap background): the same image with an
    infinite far plane, with standard depth, or with far/near = 1e18."""
    base = with_overrides(load_scene("full"), size=[96, 96])
    want = renderer.render(base, precision="8bit").pixels
    got = renderer.render(with_overrides(base, camera=camera), precision="8bit").pixels
    _compare(f"depth-mapping-{'-'.join(camera)}", got, want)


def test_a_camera_path_keeps_an_infinite_far_plane_and_the_depth_mode(tmp_path):
    from vkd20.scene.motion import camera_path

    path = tmp_path / "cams.toml"
    path.write_text('frames_between = 2\n[[camera]]\neye = [0, 0, 4]\nfar = inf\ndepth = "standard"\nnear = 1\n'
                    '[[camera]]\neye = [4, 0, 0]\nfar = inf\ndepth = "standard"\nnear = 1\n'
                    '[[camera]]\neye = [0, 4, 1]\nfar = 30\nnear = 0.1\n')
    with pytest.raises(UserError, match="standard depth cannot resolve"):
        camera_path(load_scene("full"), path)
    path.write_text(path.read_text().replace('depth = "standard"\n', ""))
    cams = [s.camera for s in camera_path(load_scene("full"), path)]
    assert len(cams) == 7 and all(math.isinf(c.far) for c in cams[:6]) and cams[6].far == 30
    assert all(c.depth == "reversed" for c in cams)


@pytest.mark.parametrize("depth", ["reversed", "standard"])
def test_an_orthographic_projection_keeps_sizes_at_any_distance_and_depth_linear(depth):
    """x and y scaled by 1 / (ymag aspect) and -1 / ymag (Vulkan's y down) whatever the distance, w = 1, and
    depth (far - d) / (far - n) reversed or (d - n) / (far - n) standard: depth_of agrees with the matrix."""
    cam = Camera(eye=(0.0, 0.0, 0.0), target=(0.0, 0.0, -1.0), projection="orthographic", ymag=2.0,
                 near=0.5, far=10.5, depth=depth)
    p = projection_matrix(cam, 2.0)
    for d in (0.5, 1.0, 9.0, 10.5):
        clip = p @ [1.0, 1.0, -d, 1.0]
        assert clip[3] == 1.0
        np.testing.assert_allclose(clip[:2], [0.25, -0.5])
        linear = (d - 0.5) / 10.0
        np.testing.assert_allclose(clip[2], 1 - linear if depth == "reversed" else linear, atol=1e-15)
        np.testing.assert_allclose(depth_of(cam, d), clip[2], atol=1e-15)


def test_an_orthographic_world_scaled_and_moved_renders_the_same(renderer, tmp_path):
    """ymag is a length: the GPU gets it in mesh sizes like near and far, so a world 1e6 times larger and far
    from the origin draws the same orthographic image (and the refusals: an infinite far plane, relief)."""
    images = []
    for scale, offset in ((1.0, 0.0), (1e6, 3e7)):
        data = _world(tmp_path, scale, offset, "envmap")
        data["camera"].update(projection="orthographic", ymag=1.3 * scale)
        images.append(renderer.render(scene_from_dict(data), precision="8bit").rgba8.astype(int))
    assert np.abs(images[0] - images[1]).max() <= 3
    for bad, says in (({"camera": {"projection": "orthographic", "far": math.inf}}, "needs a finite camera.far"),
                      ({"camera": {"projection": "orthographic"}}, "pixelrelief march(es) perspective rays")):
        with pytest.raises(UserError, match=re.escape(says)):
            scene_from_dict(bad)

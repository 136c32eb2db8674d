"""Issue 2: the textured d20 on lavapipe, checked against analytic projections and ray casts."""

from __future__ import annotations

import numpy as np
import pytest

from tests.conftest import assert_images_close
from tests.oracle import convex_hull, interior, pixel_rays, polygon_mask, project, raycast
from vkd20.assets.images import read_rgba8
from vkd20.colour import srgb_encode
from vkd20.model import layout
from vkd20.model.mesh import d20, icosahedron_vertices
from vkd20.scene.camera import orbit_eye
from vkd20.scene.schema import DATA_DIR

POSES = [(25, 20, 4.0), (0, 0, 3.2), (140, -35, 5.0), (-70, 60, 3.0), (200, 10, 2.4)]
SIZES = [(160, 160), (240, 120), (100, 180)]


def test_device_is_lavapipe(renderer):
    assert "llvmpipe" in renderer.device_info().name


@pytest.mark.parametrize("pose", POSES)
@pytest.mark.parametrize("size", SIZES)
def test_silhouette_matches_projected_icosahedron(render, pose, size):
    res = render("lab3-1-texture", samples=1, size=list(size), **{"camera.eye": orbit_eye(*pose)})
    mask = res.image[..., 3] > 0.5
    hull = convex_hull(project(icosahedron_vertices(), res.sidecar))
    want = polygon_mask(hull, *size)
    iou = (mask & want).sum() / (mask | want).sum()
    assert iou > 0.985, f"IoU {iou:.4f}"
    # Only pixels straddling the outline may disagree.
    strict_in = polygon_mask(hull, *size, erode=1.0)
    strict_out = ~polygon_mask(hull, *size, erode=-1.0)
    assert mask[strict_in].all() and not mask[strict_out].any()


@pytest.mark.parametrize("pose", POSES[:3])
def test_uv_view_matches_raycast_uvs(render, pose):
    res = render({"effects": [], "view": "uv", "samples": 1, "size": [160, 120]},
                 **{"camera.eye": orbit_eye(*pose)})
    mesh = d20()
    o, d = pixel_rays(res.sidecar)
    hit = raycast(mesh.positions, o, d)
    ok = interior(hit["face"], 1)
    assert ok.sum() > 1000
    f = hit["face"][ok]
    b = hit["bary"][ok]
    uv_tri = mesh.uvs.reshape(-1, 3, 2)[f]
    want = np.einsum("nk,nkc->nc", b, uv_tri)
    got = res.image[ok][:, :2]
    err = np.abs(got - want).max()
    assert err < 2e-4, f"max uv error {err}"
    assert np.all(res.image[ok][:, 2] == 0)


def test_opposite_faces_sum_to_21():
    mesh = d20()
    c = mesh.positions.reshape(20, 3, 3).mean(axis=1)
    numbers = [int(n[1:]) for n in mesh.face_names]
    assert sorted(numbers) == list(range(1, 21))
    for i in range(20):
        j = int(np.argmin(np.linalg.norm(c + c[i], axis=1)))
        assert numbers[i] + numbers[j] == 21


def test_mesh_is_a_unit_icosahedron_wound_outward():
    mesh = d20()
    assert mesh.positions.shape == (60, 3)
    assert np.allclose(np.linalg.norm(mesh.positions, axis=1), 1.0)
    tri = mesh.positions.reshape(20, 3, 3)
    n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    assert np.all(np.einsum("ij,ij->i", n, tri.mean(axis=1)) > 0)      # CCW seen from outside
    edges = np.linalg.norm(tri - np.roll(tri, 1, axis=1), axis=2)
    assert np.allclose(edges, edges[0, 0])


def _ink(rgb: np.ndarray) -> np.ndarray:
    return 1.0 - rgb[..., :3].mean(axis=-1)


def test_every_face_shows_its_own_number(render):
    """Face-on albedo renders correlate best with their own atlas cell."""
    mesh = d20()
    atlas = read_rgba8(DATA_DIR / "numberline_hires.png").astype(np.float64) / 255
    # Sample points on a barycentric grid inside the triangle, away from the edges.
    g = np.linspace(0.05, 0.9, 40)
    A, B = np.meshgrid(g, g)
    keep = (A + B) <= 0.95
    bary = np.stack([1 - A[keep] - B[keep], A[keep], B[keep]], axis=1)
    cells = np.array([layout.triangle_pixels(k) for k in range(1, 21)])
    cell_ink = np.array([_ink(atlas[np.clip(np.round(bary @ c - 0.5).astype(int), 0, None)[:, 1],
                                    np.clip(np.round(bary @ c - 0.5).astype(int), 0, None)[:, 0]])
                         for c in cells])
    for f, name in enumerate(mesh.face_names):
        corners = mesh.positions[3 * f:3 * f + 3]
        n = mesh.normals[3 * f]
        top = corners[2] - corners.mean(axis=0)
        res = render({"effects": ["texture"], "view": "albedo", "samples": 4, "size": [200, 200],
                      "camera": {"eye": list(n * 3.0), "target": [0, 0, 0], "up": list(top)}})
        img = res.image
        px = project(corners, res.sidecar)
        pts = bary @ px
        got = _ink(img[np.clip(pts[:, 1].astype(int), 0, 199), np.clip(pts[:, 0].astype(int), 0, 199)])
        corr = [np.corrcoef(got, cell_ink[k])[0, 1] for k in range(20)]
        best = int(np.argmax(corr)) + 1
        assert best == int(name[1:]), f"face {name} looks most like {best} (corr {max(corr):.3f})"
        assert max(corr) > 0.9


def test_mipmaps_bring_minified_renders_closer_to_a_supersampled_reference(render):
    base = {"effects": ["texture"], "view": "albedo", "camera": {"eye": [0.4, 0.3, 9.0]}}
    ref = render(base, size=[512, 512], samples=4).image
    ref = ref.reshape(64, 8, 64, 8, 4).mean(axis=(1, 3))
    err = {}
    for mip in ("linear", "none"):
        img = render(base, size=[64, 64], samples=1, **{"sampler.mipmap": mip}).image
        both = (img[..., 3] > 0.99) & (ref[..., 3] > 0.99)
        err[mip] = np.sqrt(np.mean((img[both, :3] - ref[both, :3]) ** 2))
    assert err["linear"] < 0.8 * err["none"], err


def test_renders_are_bit_identical(render):
    a = render("lab3-1-texture", size=[128, 96], precision="8bit")
    b = render("lab3-1-texture", size=[128, 96], precision="8bit")
    assert np.array_equal(a.pixels, b.pixels)
    assert np.array_equal(render("full", size=[96, 96]).image, render("full", size=[96, 96]).image)


def test_sidecar_matrices_map_the_die_to_vulkan_clip_space(render):
    res = render("lab3-1-texture", size=[200, 100], samples=1)
    s = res.sidecar
    for key in ("scene", "effects", "view", "size", "matrices", "device", "timings", "textures"):
        assert key in s
    assert set(s["matrices"]) == {"model", "view", "projection"}
    assert s["size"] == [200, 100]
    assert s["timings"]["gpu_ms"] > 0 and s["timings"]["wall_ms"] > 0
    # +Y is up on screen: the topmost vertex projects to a smaller row than the lowest one.
    px = project(np.array([[0, 1.0, 0], [0, -1.0, 0]]), s)
    assert px[0, 1] < px[1, 1]
    tex = s["textures"][0]
    assert tex["name"] == "albedo" and tex["format"] == "R8G8B8A8_SRGB"
    assert tex["mip_levels"] == int(max(tex["width"], tex["height"])).bit_length()


def test_png_and_npy_agree(render):
    a = render("lab3-1-texture", size=[96, 96], precision="8bit")
    b = render("lab3-1-texture", size=[96, 96], precision="float")
    enc = np.round(srgb_encode(b.image[..., :3]) * 255)
    # At MSAA edges the 8-bit sRGB resolve rounds differently from the float one: a few LSB.
    assert_images_close("png-vs-npy", a.pixels[..., :3], enc, atol=3, max_outliers=0.002)


def test_lavapipe_honours_anisotropy_on_or_off_but_not_its_level(render):
    """Why anisotropy 2, 4, 8 and 16 score identically in the accuracy study: Mesa 22.3's llvmpipe
    (gallivm lp_bld_sample.c, lp_build_pmin) clamps pmin only where pmin^2 > pmin^2 * maxAniso^2, which
    never holds, so the level never limits the footprint: any maxAnisotropy > 1 takes the same
    anisotropic path. Our sampler does pass the level (the sidecar shows the scene's value). A canary:
    if a driver update starts honouring the level, this fails and the study needs re-running."""
    from vkd20.report.figures import grazing_camera

    imgs = {}
    for a in (1, 2, 16):
        res = render("lab3-1-texture", size=[128, 128], samples=1, precision="8bit",
                     **{"sampler.anisotropy": a, "sampler.mipmap": "linear", **grazing_camera(19, 83.0)})
        assert res.sidecar["scene"]["sampler"]["anisotropy"] == a
        imgs[a] = res.pixels[..., :3]
    assert np.mean(np.any(imgs[1] != imgs[2], axis=-1)) > 0.01        # on: a different filter
    assert np.array_equal(imgs[2], imgs[16])                          # the level: ignored by the driver


@pytest.mark.parametrize("grey", [40, 128, 230])
def test_lab_specular_mode_is_blinn_phong_with_the_exponent_from_the_texture(render, tmp_path, grey):
    """specular_mode = "lab": exponent 1 + tex.r * 100 (tex.r linear, after the sRGB decode). On a uniform
    texture that is Blinn-Phong with that shininess, pixel for pixel."""
    from PIL import Image

    from vkd20.colour import srgb_decode

    path = tmp_path / "grey.png"
    Image.fromarray(np.full((64, 64, 3), grey, np.uint8)).save(path)
    base = {"effects": ["texture"], "size": [96, 96], "samples": 1, "textures": {"albedo": str(path)},
            "material": {"specular": 1.0}}
    lab = render({**base, "material": {**base["material"], "specular_mode": "lab"}}, precision="8bit").pixels
    shininess = 1.0 + 100.0 * float(srgb_decode(np.array([grey / 255.0]))[0])
    bp = render({**base, "material": {**base["material"], "shininess": shininess}}, precision="8bit").pixels
    other = render({**base, "material": {**base["material"], "shininess": 48.0}}, precision="8bit").pixels
    assert np.abs(lab.astype(int) - bp.astype(int)).max() <= 1
    assert np.abs(lab.astype(int) - other.astype(int)).max() > 10      # the exponent really changed

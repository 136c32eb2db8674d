"""Issue 14: displacement beyond the lab -- sub-patches, adaptive levels, per-pixel normals, the Gaussian
paid once -- checked against a ray-marched height field (tests/heightfield.py) and the tessellator."""

from __future__ import annotations

import numpy as np
import pytest

from tests.heightfield import Face, bilinear_height
from tests.oracle import convex_hull, interior, pixel_rays, polygon_mask, project, raycast
from tests.test_cli import assert_scene_fails
from vkd20.effects.displacement import gaussian_filtered, height_texels
from vkd20.model.mesh import d20, icosahedron_vertices, refine, subdivide
from vkd20.model.obj import write_obj
from vkd20.scene.camera import orbit_eye
from vkd20.scene.schema import load_scene
from vkd20.studies.convergence import close_up_camera

ADAPTIVE = {"levels": "adaptive", "normals": "pixel", "patches_per_draw": 64}


def test_refined_patches_share_edge_points_bit_for_bit():
    for k in (2, 3, 4):
        m = refine(d20(), k)
        assert m.face_count == 20 * k * k
        p = m.positions.astype(np.float32)                  # as uploaded
        key = np.round(p.astype(np.float64), 5)
        order = np.lexsort(key.T[::-1])
        same = np.all(key[order][1:] == key[order][:-1], axis=1)
        assert np.array_equal(p[order][1:][same], p[order][:-1][same])   # equal where they meet: exactly
        tri = m.positions.reshape(-1, 3, 3)
        c = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
        assert np.all(np.einsum("fi,fi->f", c, m.normals[0::3]) > 0)        # wound like the parent


def test_the_gaussian_paid_once_equals_the_taps():
    """Bilinear taps at whole-texel offsets, weighted (the TES of old) == one tap of the filtered map,
    except within half a texel of the map's border, where clamping differs (the atlas is 0 there)."""
    rng = np.random.default_rng(5)
    raw = (rng.random((40, 56)) ** 3 * 65535).astype(np.uint16)
    x = raw.astype(np.float64) / 65535
    radius, sigma = 2, 1.0
    texel = 1.0 / np.array([56, 40])
    uv = rng.uniform(0.5 * texel, 1 - 0.5 * texel, (500, 2))
    w = {(i, j): np.exp(-(i * i + j * j) / (2 * sigma * sigma)) for i in range(-2, 3) for j in range(-2, 3)}
    taps = sum(wt * bilinear_height(x, uv + np.array([i, j]) * texel) for (i, j), wt in w.items()) / sum(w.values())
    filtered = gaussian_filtered(raw, radius, sigma)
    assert filtered.dtype == np.float32                 # no full-size float64 copy of a 5120x1024 map
    once = bilinear_height(filtered.astype(np.float64), uv)
    assert np.abs(taps - once).max() < 1e-6             # float32's rounding, 1/15 of one R16 step
    stored = np.round(filtered.astype(np.float64) * 65535) / 65535    # what R16_UNORM keeps
    assert np.abs(bilinear_height(stored, uv) - taps).max() <= 0.5 / 65535 + 1e-6


CRACK_POSES = [(25, 20, 3.4), (100, -30, 3.0), (210, 55, 2.8), (310, 5, 2.2)]


def _holes(res) -> int:
    inside = polygon_mask(convex_hull(project(icosahedron_vertices(), res.sidecar)), 180, 180, erode=1.0)
    return int((inside & ((res.image[..., 3] < 1.0) | (res.image[..., :3].min(axis=-1) < 0.999))).sum())


@pytest.mark.parametrize("levels", ["fixed", "adaptive"])
@pytest.mark.parametrize("subdivide", [1, 2, 4])
def test_no_cracks_with_sub_patches_and_adaptive_levels(render, levels, subdivide):
    disp = ({**ADAPTIVE, "pixels_per_segment": 3.0} if levels == "adaptive"
            else {"levels": "fixed", "inner": 16, "outer": 16, "patches_per_draw": 64})
    for pose in CRACK_POSES:
        res = render({"effects": ["displacement"], "view": "albedo", "samples": 1, "size": [180, 180],
                      "background": [0, 0, 0], "material": {"base_color": [1, 1, 1]},
                      "displacement": {**disp, "subdivide": subdivide}, "camera": {"eye": list(orbit_eye(*pose))}})
        assert _holes(res) == 0, f"background pixels inside the silhouette at {pose}"


def test_no_cracks_on_an_obj_whose_patch_edges_cross_the_engraving(render, tmp_path):
    obj = tmp_path / "split.obj"
    write_obj(subdivide(d20()), obj)          # midpoint splits: every new edge runs across a digit
    for pose in CRACK_POSES:
        res = render({"effects": ["displacement"], "mesh": str(obj), "view": "albedo", "samples": 1,
                      "size": [180, 180], "background": [0, 0, 0], "material": {"base_color": [1, 1, 1]},
                      "displacement": {**ADAPTIVE, "subdivide": 1, "pixels_per_segment": 3.0},
                      "camera": {"eye": list(orbit_eye(*pose))}})
        assert _holes(res) == 0, pose
        assert res.sidecar["tessellation"]["patches"] == 80


@pytest.mark.parametrize("subdivide", [1, 4])
def test_adaptive_counts_match_the_pipeline_statistics(render, subdivide):
    for pose in CRACK_POSES:
        res = render({"effects": ["texture", "displacement"], "size": [200, 150], "samples": 1,
                      "displacement": {**ADAPTIVE, "subdivide": subdivide, "pixels_per_segment": 2.5},
                      "camera": {"eye": list(orbit_eye(*pose))}})
        st, tess = res.sidecar["pipeline_statistics"], res.sidecar["tessellation"]
        classes = {name: c["patches"] for name, c in tess["classes"].items()}
        assert sum(classes.values()) == 20 * subdivide ** 2
        # the hybrid draw (vkd20/relief/drawlists.py): only relief patches reach the TCS, flat ones are plain triangles
        assert st["tessellation_control_shader_patches"] == classes["relief"], pose
        assert st["input_assembly_primitives"] == classes["relief"] + classes["flat"], pose
        assert st["clipping_invocations"] == tess["predicted_triangles"], pose
        assert st["tessellation_evaluation_shader_invocations"] == tess["predicted_tes_vertices"], pose


def test_adaptive_levels_follow_the_camera(render):
    """Monotone in distance; the back half of the die and what is off screen are discarded."""
    tris = []
    for dist in (2.0, 3.0, 4.5, 7.0, 11.0):
        res = render({"effects": ["displacement"], "size": [160, 160], "samples": 1,
                      "displacement": {**ADAPTIVE, "subdivide": 4, "pixels_per_segment": 2.0},
                      "camera": {"eye": list(orbit_eye(25, 20, dist))}})
        tris.append(res.sidecar["pipeline_statistics"]["clipping_invocations"])
    assert all(a > b for a, b in zip(tris, tris[1:], strict=False)), tris
    fixed = render({"effects": ["displacement"], "size": [160, 160], "samples": 1,
                    "displacement": {"levels": "fixed", "subdivide": 4, "inner": 16, "outer": 16,
                                     "normals": "pixel", "patches_per_draw": 64}})
    assert tris[2] < fixed.sidecar["pipeline_statistics"]["clipping_invocations"] / 4


# ---- against the ray-marched surface ---------------------------------------------------------------
FACE = 19


def _errors(render, scene_dict: dict) -> tuple[float, float, int]:
    """(95th-percentile depth error, 95th-percentile normal error in degrees, pixels) on face 19."""
    mesh = d20()
    dep = render({**scene_dict, "view": "depth"})
    nrm = render({**scene_dict, "view": "normal"})
    scene = load_scene("full").replace(**{k: v for k, v in scene_dict.items() if k != "view"})
    hmap = height_texels(scene).astype(np.float64) / 65535
    face = Face(mesh.positions[3 * FACE:3 * FACE + 3], mesh.uvs[3 * FACE:3 * FACE + 3], hmap, scene.displacement.scale)
    o, d = pixel_rays(dep.sidecar)
    flat = raycast(mesh.positions, o, d)
    hit, _, x, uv = face.hit(o.reshape(-1, 3), d.reshape(-1, 3))
    ok = hit & interior(flat["face"], 2).ravel() & (flat["face"].ravel() == FACE) & (dep.image[..., 3].ravel() > 0.99)
    view = np.array(dep.sidecar["matrices"]["view"])
    z_true = -(np.c_[x, np.ones(len(x))] @ view.T)[:, 2]
    near, far = scene.camera.near, scene.camera.far
    z = near + dep.image[..., 0].ravel() * (far - near)
    n = nrm.image[..., :3].reshape(-1, 3) * 2 - 1
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    ang = np.degrees(np.arccos(np.clip(np.sum(n * face.normal(uv), axis=1), -1, 1)))
    return float(np.percentile(np.abs(z - z_true)[ok], 95)), float(np.percentile(ang[ok], 95)), int(ok.sum())


def test_the_oracle_is_the_depth_view_at_scale_zero(render):
    mesh = d20()
    scene = {"effects": ["displacement"], "samples": 1, "size": [96, 96], "camera": close_up_camera(70, 1.2, FACE),
             "displacement": {"scale": 0.0}, "view": "depth"}
    dep = render(scene)
    face = Face(mesh.positions[3 * FACE:3 * FACE + 3], mesh.uvs[3 * FACE:3 * FACE + 3], np.ones((8, 8)), -1e-9)
    o, d = pixel_rays(dep.sidecar)
    hit, _, x, _ = face.hit(o.reshape(-1, 3), d.reshape(-1, 3))
    flat = raycast(mesh.positions, o, d)
    ok = hit & interior(flat["face"], 1).ravel() & (flat["face"].ravel() == FACE)
    view = np.array(dep.sidecar["matrices"]["view"])
    z_true = -(np.c_[x, np.ones(len(x))] @ view.T)[:, 2]
    z = 0.05 + dep.image[..., 0].ravel() * (20 - 0.05)
    assert ok.sum() > 2000 and np.abs(z - z_true)[ok].max() < 1e-5


@pytest.mark.parametrize("angle", [0, 80])
def test_beyond_the_lab_converges_on_the_true_surface(render, angle):
    """At 96x96, pixels_per_segment 1 and 16 x 16 patches sample the close-up as densely as
    pixels_per_segment 8 does at 800x800: per-pixel normals within 5 degrees and depth within 1.5e-3
    (95th percentiles), where the lab's method (fixed 64/1, vertex normals) is several times off."""
    common = {"effects": ["displacement"], "samples": 1, "size": [96, 96],
              "camera": close_up_camera(angle, 1.4 if angle == 0 else 1.2, FACE)}
    lab_depth, lab_normal, n_lab = _errors(render, {**common, "displacement": {
        "levels": "fixed", "subdivide": 1, "normals": "vertex", "inner": 64, "outer": 1, "patches_per_draw": 1}})
    new_depth, new_normal, n_new = _errors(render, {**common, "displacement": {
        **ADAPTIVE, "subdivide": 16, "pixels_per_segment": 1.0}})
    assert min(n_lab, n_new) > 1500
    assert new_depth <= 1.5e-3 and new_normal <= 5.0, (new_depth, new_normal)
    assert lab_depth > 3 * new_depth and lab_normal > 3 * new_normal, (lab_depth, lab_normal, new_depth, new_normal)


# ---- bad values ------------------------------------------------------------------------------------
@pytest.mark.parametrize("line, expect", [
    ("subdivide = 0", "displacement.subdivide: must be >= 1"),
    ("subdivide = 33", "displacement.subdivide: must be <= 32"),
    ("subdivide = 2.5", "displacement.subdivide: expected an integer"),
    ("pixels_per_segment = 0", "displacement.pixels_per_segment: must be >= 0.25"),
    ("pixels_per_segment = -1", "displacement.pixels_per_segment"),
    ("pixels_per_segment = nan", "displacement.pixels_per_segment: must be finite"),
    ('levels = "auto"', "displacement.levels: must be one of fixed, adaptive"),
    ('normals = "face"', "displacement.normals: must be one of vertex, pixel"),
])
def test_bad_displacement_values_are_one_line_errors(tmp_path, capsys, line, expect):
    assert_scene_fails(tmp_path, capsys, f"[displacement]\n{line}\n", expect)


def test_a_patch_count_beyond_the_budget_is_refused(tmp_path, capsys):
    obj = tmp_path / "fine.obj"
    write_obj(subdivide(subdivide(subdivide(d20()))), obj)            # 1280 triangles
    assert_scene_fails(tmp_path, capsys, f'effects = ["displacement"]\nmesh = "{obj}"\n[displacement]\nsubdivide = 8\n'
                       'levels = "adaptive"\n',
                       "displacement.subdivide = 8 makes 81,920 patches")

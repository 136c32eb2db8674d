"""Issue 5: tessellation displacement: analytic primitive counts, no cracks, depth, winding, sampling."""

from __future__ import annotations

import numpy as np
import pytest

from tests.oracle import convex_hull, interior, pixel_rays, polygon_mask, project, raycast
from tests.test_cli import assert_scene_fails, run_cli
from tests.test_normalmap import bilinear, face_on
from vkd20.assets.images import read_gray16
from vkd20.model.mesh import d20, icosahedron_vertices
from vkd20.relief.tessellator import triangle_count, vertex_count
from vkd20.scene.camera import orbit_eye
from vkd20.scene.schema import DATA_DIR

DISP = read_gray16(DATA_DIR / "numberline_df_inv.png").astype(np.float64)[..., None] / 65535

# The lab's method, which these tests pin down (the scene defaults go beyond it: tests/test_convergence.py).
LAB = {"levels": "fixed", "subdivide": 1, "normals": "vertex", "patches_per_draw": 1}

LEVELS = [(1, 1), (1, 4), (3, 1), (4, 7), (7, 4), (2.5, 1.5), (64, 1), (64, 64), (16, 64), (33.3, 2.7)]


@pytest.mark.parametrize("spacing", ["equal", "fractional_even", "fractional_odd"])
def test_primitive_counts_match_the_tessellator(render, spacing):
    for inner, outer in LEVELS:
        res = render({"effects": ["displacement"], "size": [24, 24], "samples": 1,
                      "displacement": {**LAB, "inner": inner, "outer": outer, "spacing": spacing}})
        st = res.sidecar["pipeline_statistics"]
        assert st["tessellation_control_shader_patches"] == 20
        want = 20 * triangle_count(inner, outer, spacing)
        assert st["clipping_invocations"] == want, (inner, outer, spacing)
        assert st["tessellation_evaluation_shader_invocations"] == 20 * vertex_count(inner, outer, spacing)
        assert st["input_assembly_primitives"] == 20


def test_uniform_level_count_is_3l2_over_2():
    for level in range(1, 65):
        assert triangle_count(level, level) == (3 * level * level) // 2


CRACK_POSES = [(25, 20, 3.4), (100, -30, 3.0), (210, 55, 2.8), (310, 5, 2.5)]


@pytest.mark.parametrize("outer", [1, 7, 64])
@pytest.mark.parametrize("spacing", ["equal", "fractional_even", "fractional_odd"])
def test_no_cracks(render, outer, spacing):
    for pose in CRACK_POSES:
        res = render({"effects": ["displacement"], "view": "albedo", "samples": 1, "size": [180, 180],
                      "background": [0, 0, 0], "material": {"base_color": [1, 1, 1]},
                      "displacement": {**LAB, "inner": 64, "outer": outer, "spacing": spacing},
                      "camera": {"eye": list(orbit_eye(*pose))}})
        inside = polygon_mask(convex_hull(project(icosahedron_vertices(), res.sidecar)), 180, 180, erode=1.0)
        holes = inside & ((res.image[..., 3] < 1.0) | (res.image[..., :3].min(axis=-1) < 0.999))
        assert not holes.any(), f"{holes.sum()} background pixels inside the silhouette at {pose}"


def test_displaced_depth_head_on(render):
    mesh = d20()
    face = 19
    common = {"view": "depth", "samples": 1, "size": [300, 300], **face_on(mesh, face, dist=2.0)}
    flat = render({**common, "effects": []})
    disp = render({**common, "effects": ["displacement"],
                   "displacement": {**LAB, "sampling": "bilinear", "inner": 64, "outer": 1}})
    cam = flat.sidecar["scene"]["camera"]
    span = cam["far"] - cam["near"]
    delta = (disp.image[..., 0] - flat.image[..., 0]) * span          # extra eye-space depth
    o, d = pixel_rays(flat.sidecar)
    hit = raycast(mesh.positions, o, d)
    ok = interior(hit["face"], 2) & (hit["face"] == face)
    uv = np.einsum("nk,nkc->nc", hit["bary"][ok], mesh.uvs.reshape(-1, 3, 2)[hit["face"][ok]])
    want = np.zeros_like(delta)
    want[ok] = 0.1 * bilinear(DISP, uv)[:, 0]                         # scale -0.1: engraved, away from eye
    # The tessellated surface interpolates linearly between vertices ~4 px apart: compare where the map
    # is zero over a neighbourhood (must be flat exactly) and the overall shape.
    nz = want > 0
    near_nz = np.zeros_like(nz)
    for dy in range(-6, 7):
        for dx in range(-6, 7):
            near_nz |= np.roll(np.roll(nz, dy, 0), dx, 1)
    far = ok & ~near_nz
    assert far.sum() > 5000 and np.abs(delta[far]).max() < 1e-4
    assert (ok & nz).sum() > 1000
    corr = np.corrcoef(delta[ok], want[ok])[0, 1]
    assert corr > 0.97, corr
    deep = ok & (want > 0.08)
    ratio = np.median(delta[deep] / want[deep])
    assert 0.9 < ratio < 1.1, ratio
    assert delta[ok].min() > -1e-4          # engraved: never raised toward the eye


def test_front_faces_survive_back_face_culling(render):
    """The TES emits the patch's own (CCW) winding: the surfaces we see face the camera."""
    res = render({"effects": ["displacement"], "view": "normal", "samples": 1, "size": [160, 160],
                  "displacement": {**LAB, "scale": 0.0}})
    o, d = pixel_rays(res.sidecar)
    n = res.image[..., :3] * 2 - 1
    covered = res.image[..., 3] > 0.5
    facing = np.sum(n * -d, axis=-1)
    assert covered.sum() > 5000 and np.all(facing[covered] > 0)
    # And the same silhouette and depth as the untessellated die: the near side, not the far side.
    flat = render({"effects": [], "view": "depth", "samples": 1, "size": [160, 160]})
    tess = render({"effects": ["displacement"], "view": "depth", "samples": 1, "size": [160, 160],
                   "displacement": {**LAB, "scale": 0.0}})
    both = (flat.image[..., 3] > 0.5) & (tess.image[..., 3] > 0.5)
    assert np.abs(flat.image[both, 0] - tess.image[both, 0]).max() < 1e-5


def hf_energy(img: np.ndarray, mask: np.ndarray) -> float:
    """Mean squared residual after a 3x3 box blur: the energy at the finest (pixel) scale."""
    k = np.pad(img, ((1, 1), (1, 1), (0, 0)), mode="edge")
    blur = sum(k[1 + dy:k.shape[0] - 1 + dy, 1 + dx:k.shape[1] - 1 + dx] for dy in (-1, 0, 1) for dx in (-1, 0, 1))
    return float(np.sum((img - blur / 9) ** 2, axis=-1)[mask].mean())


@pytest.fixture(scope="module")
def coarse_map(tmp_path_factory):
    """The lab's situation: an 8-bit map 8x coarser than ours (the figure's map), where one lookup shows texels."""
    from vkd20.report.figures import coarse_displacement_map

    return coarse_displacement_map(tmp_path_factory.mktemp("coarse") / "df8.png")


def test_gaussian_sampling_is_smoother_than_one_lookup(render, coarse_map):
    mesh = d20()
    common = {"effects": ["displacement"], "view": "normal", "samples": 1, "size": [300, 300],
              "textures": {"displacement": str(coarse_map)}, **face_on(mesh, 19, dist=2.0)}
    energy = {}
    for sampling in ("nearest", "bilinear", "gaussian"):
        res = render({**common, "displacement": {**LAB, "sampling": sampling, "kernel_radius": 2, "sigma": 1.0}})
        n = res.image[..., :3] * 2 - 1
        engraved = (res.image[..., 3] > 0.5) & (1 - np.abs(n @ mesh.normals[3 * 19]) > 0.01)
        assert engraved.sum() > 5000
        energy[sampling] = hf_energy(res.image[..., :3], engraved)
    assert energy["gaussian"] < energy["bilinear"] < 0.7 * energy["nearest"], energy


def test_draw_grouping_changes_time_not_pixels(render):
    a = render("lab3-4-as-written", size=[96, 96], **{"displacement.patches_per_draw": 1})
    b = render("lab3-4-as-written", size=[96, 96], **{"displacement.patches_per_draw": 20})
    assert a.sidecar["draws"] == 20 and b.sidecar["draws"] == 1
    assert np.array_equal(a.image, b.image)
    assert a.sidecar["pipeline_statistics"] == b.sidecar["pipeline_statistics"]


@pytest.mark.parametrize("key,value,clamped", [("inner", 0, 1), ("inner", -3, 1), ("outer", 65, 64),
                                               ("outer", 1e6, 64)])
def test_out_of_range_levels_are_clamped_with_a_warning(render, tmp_path, capsys, key, value, clamped):
    res = render("lab3-4-as-written", size=[24, 24], **{f"displacement.{key}": value})
    assert res.sidecar["tessellation"][key] == clamped
    assert any(f"displacement.{key}" in w and "clamped" in w for w in res.sidecar["warnings"])
    out = tmp_path / "o.png"
    code, _, err = run_cli(capsys, "render", "--scene", "lab3-4-as-written", "--size", "24x24", "-o", str(out),
                           "--set", f"displacement.{key}={value}")
    assert code == 0 and out.exists()
    assert err.startswith("warning:") and "clamped" in err and len(err.strip().splitlines()) == 1


@pytest.mark.parametrize("value,expect", [("nan", "must be finite"), ("'abc'", "expected a number"),
                                          ("inf", "must be finite"), ("[1, 2]", "expected a number")])
def test_bad_levels_are_one_line_errors(tmp_path, capsys, value, expect):
    assert_scene_fails(tmp_path, capsys, f'effects = ["displacement"]\n[displacement]\ninner = {value}\n', expect)


def test_displacement_map_is_16_bit_and_zero_at_every_face_border():
    raw = read_gray16(DATA_DIR / "numberline_df_inv.png")
    assert raw.dtype == np.uint16 and len(np.unique(raw)) > 1000      # more levels than 8 bits hold
    mesh = d20()
    # Sample every face's border band (the outer 4% of the triangle) through the mesh's own UVs.
    g = np.linspace(0, 1, 200)
    for f in range(20):
        uv = mesh.uvs[3 * f:3 * f + 3]
        for a, b in ((0, 1), (1, 2), (2, 0)):
            for inset in (0.0, 0.02, 0.04):
                c = uv.mean(axis=0)
                pa = uv[a] + (c - uv[a]) * inset
                pb = uv[b] + (c - uv[b]) * inset
                pts = pa + (pb - pa) * g[:, None]
                assert bilinear(DISP, pts).max() == 0.0


def test_sidecar_reports_tessellation(render):
    res = render("lab3-4-as-written", size=[32, 32])
    s = res.sidecar
    assert s["stages"] == ["vertex", "tessellation_control", "tessellation_evaluation", "fragment"]
    assert "tessellationShader" in s["device"]["features"]
    disp = [t for t in s["textures"] if t["name"] == "displacement"][0]
    assert disp["format"] == "R16_UNORM"
    assert s["tessellation"] == {"levels": "fixed", "inner": 64.0, "outer": 1.0, "spacing": "equal", "subdivide": 1,
                                 "normals": "vertex", "patches": 20, "predicted_triangles": 20 * 5955,
                                 "predicted_tes_vertices": 20 * 2980, "patches_per_draw": 1, "draw": "tessellated",
                                 "classes": {"invisible": {"patches": 0, "triangles": 0},
                                             "flat": {"patches": 0, "triangles": 0},
                                             "relief": {"patches": 20, "triangles": 20 * 5955}}}
    assert s["pipeline_statistics"]["clipping_invocations"] == 20 * 5955


def test_big_tessellated_draws_are_split_below_lavapipes_limit(render, tmp_path):
    """80 patches at level 64 in one draw would be 253 520 TES vertices: lavapipe garbles that."""
    from vkd20.model.mesh import subdivide
    from vkd20.model.obj import write_obj

    obj = tmp_path / "split.obj"
    write_obj(subdivide(d20()), obj)
    res = render({"effects": ["displacement"], "mesh": str(obj), "size": [64, 64], "samples": 1,
                  "displacement": {**LAB, "inner": 64, "outer": 64, "patches_per_draw": 80}})
    st = res.sidecar["pipeline_statistics"]
    assert st["clipping_invocations"] == 80 * 6144
    assert st["clipping_primitives"] == st["clipping_invocations"]     # nothing garbled away
    assert res.sidecar["draws"] == 4                                    # 20 patches (63 380 vertices) each
    assert any("lavapipe" in w for w in res.sidecar["warnings"])


@pytest.mark.parametrize("spacing", ["equal", "fractional_even", "fractional_odd"])
def test_closed_form_counts_equal_the_tessellator(spacing):
    from vkd20.relief.tessellator import counts

    rng = np.random.default_rng(11)
    inner = np.concatenate([rng.uniform(0.5, 70, 400), [1, 1, 1, 64, 2, 3]])
    outer = np.concatenate([rng.uniform(0.5, 70, (400, 3)), [[1, 1, 1], [1, 2, 1], [64, 64, 64], [1, 1, 1],
                                                             [0, 3, 3], [1, 1, 1]]])
    tris, verts = counts(inner, outer, spacing)
    for i in range(len(inner)):
        if outer[i].min() <= 0:
            assert tris[i] == 0 and verts[i] == 0
            continue
        assert tris[i] == triangle_count(inner[i], tuple(outer[i]), spacing), (inner[i], outer[i])
        assert verts[i] == vertex_count(inner[i], tuple(outer[i]), spacing), (inner[i], outer[i])

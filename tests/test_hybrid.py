"""Issue 24: the hybrid draw -- invisible patches not drawn, flat ones through a plain pipeline, only relief
tessellated (vkd20/relief/drawlists.py) -- draws the all-tessellated frame's pixels, crack-free, and its patch
flags are conservative wherever the TES's bilinear reads can see relief (tests that fail for the two
plausible bugs the d20 alone hides: unshared edge flags, and flags from the undilated mask)."""

from __future__ import annotations

import numpy as np
import pytest
from PIL import Image

from tests.conftest import save_failure
from tests.test_convergence import CRACK_POSES, _holes
from vkd20.model.mesh import Mesh
from vkd20.model.obj import write_obj
from vkd20.relief import adaptive, drawlists
from vkd20.scene.camera import orbit_eye
from vkd20.scene.schema import load_scene, with_overrides

TESSELLATED = {"displacement.draw": "tessellated"}


def _lsb_outliers(a: np.ndarray, b: np.ndarray) -> tuple[int, float]:
    d = np.abs(a.astype(int) - b.astype(int)).max(axis=-1)
    return int(d.max()), float((d > 1).mean())


@pytest.mark.parametrize("size", [(160, 120), (256, 256), (333, 250)])
def test_hybrid_frame_equals_the_all_tessellated_frame(renderer, size):
    for pose in CRACK_POSES:
        scene = with_overrides(load_scene("tessellated"), size=list(size), **{"camera.eye": list(orbit_eye(*pose))})
        hybrid = renderer.render(scene, precision="8bit")
        every = renderer.render(with_overrides(scene, **TESSELLATED), precision="8bit")
        worst, outliers = _lsb_outliers(hybrid.rgba8, every.rgba8)
        if outliers > 1e-4:
            save_failure(f"hybrid-{size[0]}x{size[1]}-{pose[0]}", hybrid=hybrid.rgba8, tessellated=every.rgba8,
                         diff=np.abs(hybrid.rgba8.astype(int) - every.rgba8.astype(int)).astype(np.uint8) * 64)
        assert outliers <= 1e-4, f"{pose}: {outliers:.2e} of the pixels differ by more than 1 LSB (max {worst})"
        hs, es = hybrid.sidecar["pipeline_statistics"], every.sidecar["pipeline_statistics"]
        classes = hybrid.sidecar["tessellation"]["classes"]
        assert hs["tessellation_control_shader_patches"] == classes["relief"]["patches"]
        assert es["tessellation_control_shader_patches"] == 20 * 16 ** 2
        assert hs["clipping_invocations"] == es["clipping_invocations"]     # the same triangles reach the clipper


def test_default_camera_tessellates_at_most_1280_patches(renderer):
    res = renderer.render(with_overrides(load_scene("tessellated"), size=[512, 512]), precision="8bit")
    st, tess = res.sidecar["pipeline_statistics"], res.sidecar["tessellation"]
    c = tess["classes"]
    assert st["tessellation_control_shader_patches"] == c["relief"]["patches"] <= 1280
    assert c["invisible"]["patches"] + c["flat"]["patches"] + c["relief"]["patches"] == tess["patches"] == 5120
    assert c["flat"]["triangles"] == c["flat"]["patches"] > 0 and c["invisible"]["triangles"] == 0
    drawn = c["flat"]["triangles"] + c["relief"]["triangles"]
    assert st["clipping_invocations"] == tess["predicted_triangles"] == drawn
    assert st["tessellation_evaluation_shader_invocations"] == tess["predicted_tes_vertices"]
    assert st["input_assembly_primitives"] == c["relief"]["patches"] + c["flat"]["patches"]


def test_the_scene_key_sends_every_patch_through_the_tessellator(renderer):
    res = renderer.render(with_overrides(load_scene("tessellated"), size=[128, 128], **TESSELLATED), precision="8bit")
    c = res.sidecar["tessellation"]["classes"]
    assert c["relief"]["patches"] == 5120 and c["flat"]["patches"] == c["invisible"]["patches"] == 0
    assert res.sidecar["pipeline_statistics"]["tessellation_control_shader_patches"] == 5120
    assert "d20.tesc" in " ".join(res.sidecar["shaders"])


def test_fixed_levels_keep_the_labs_draw(renderer):
    """The lab's method has no per-patch flags to classify by: every patch is tessellated, as written."""
    res = renderer.render(with_overrides(load_scene("lab3-4-as-written"), size=[96, 96]), precision="8bit")
    assert res.sidecar["pipeline_statistics"]["tessellation_control_shader_patches"] == 20
    assert res.sidecar["tessellation"]["classes"]["relief"]["patches"] == 20


# ---- the flags are conservative: an oracle of the TES's bilinear reads ------------------------------
def _bilinear(h: np.ndarray, uv: np.ndarray) -> np.ndarray:
    """GL/Vulkan bilinear filtering of h (rows along +v), clamped to the edge, at uv (N, 2)."""
    rows, cols = h.shape
    x = uv[:, 0] * cols - 0.5
    y = uv[:, 1] * rows - 0.5
    x0, y0 = np.floor(x).astype(int), np.floor(y).astype(int)
    fx, fy = x - x0, y - y0

    def at(yy, xx):
        return h[np.clip(yy, 0, rows - 1), np.clip(xx, 0, cols - 1)]

    return ((1 - fy) * ((1 - fx) * at(y0, x0) + fx * at(y0, x0 + 1))
            + fy * ((1 - fx) * at(y0 + 1, x0) + fx * at(y0 + 1, x0 + 1)))


def _separate_triangles(uvs: np.ndarray) -> Mesh:
    """Triangles far apart in space (no shared edges), with the given UVs (F, 3, 2)."""
    f = len(uvs)
    base = np.array([[0.0, 0, 0], [1, 0, 0], [0, 1, 0]])
    pos = (base[None] + 10.0 * np.arange(f)[:, None, None] * np.array([1.0, 0.3, 0.7])).reshape(-1, 3)
    n = np.tile([0.0, 0.0, 1.0], (3 * f, 1))
    return Mesh(pos, n, uvs.reshape(-1, 2), [f"n{i}" for i in range(f)])


def test_patch_flags_cover_every_texel_the_tes_can_read():
    """Wherever bilinear filtering of the map is non-zero on a patch's edge (or inside it), its flag is set:
    a flag from the undilated mask misses the reads half a texel outside a non-zero texel."""
    rng = np.random.default_rng(24)
    rows, cols = 24, 32
    h = np.zeros((rows, cols), np.uint16)
    h[rng.integers(0, rows, 6), rng.integers(0, cols, 6)] = 40000
    uvs = rng.uniform(0.0, 1.0, (400, 1, 2)) + rng.normal(0, 0.08, (400, 3, 2))
    uvs = np.clip(uvs, 0.0, 1.0)
    mesh = _separate_triangles(uvs)
    info = adaptive.patch_info(mesh.positions, mesh.uvs, h).reshape(-1, 3, 4)[:, 0]
    hf = h.astype(np.float64)
    t = np.linspace(0.0, 1.0, 257)
    missed_edges = missed_inside = 0
    for f, tri in enumerate(uvs):
        for e, (a, b) in enumerate(adaptive.EDGES):
            seen = _bilinear(hf, tri[a] * (1 - t[:, None]) + tri[b] * t[:, None]).max() > 0
            missed_edges += bool(seen and not info[f, e])
        w = rng.dirichlet([1, 1, 1], 400)
        seen = _bilinear(hf, w @ tri).max() > 0
        missed_inside += bool(seen and not info[f, 3])
    assert missed_edges == 0 and missed_inside == 0


def test_flat_class_needs_every_flag_off():
    info = np.repeat(np.array([[0, 0, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1], [0, 0, 0, 0]], np.float32), 3, axis=0)
    tris = np.array([1, 5, 9, 0])
    cls = drawlists.classify(info, tris, hybrid=True)
    assert cls.tolist() == [drawlists.FLAT, drawlists.RELIEF, drawlists.RELIEF, drawlists.INVISIBLE]
    lists = drawlists.build(cls, tris, np.array([3, 9, 12, 0]), patches_per_draw=1, vertex_cap=None)
    assert lists.indices.tolist() == [3, 4, 5, 6, 7, 8, 0, 1, 2]            # relief first, then flat
    assert lists.relief == ((0, 3), (3, 3)) and lists.flat == (6, 3)
    assert lists.counts["flat"] == {"patches": 1, "triangles": 1}
    assert lists.counts["relief"] == {"patches": 2, "triangles": 14} and lists.tes_vertices == 21


def test_levels_from_the_cached_flags_equal_a_fresh_geometry_and_follow_a_new_patch_info():
    """levels() keeps the flagged patches per (mesh, patch info) (adaptive.Flagged): the same bits as a fresh
    PatchGeometry at several cameras (flat and smooth patches, engraved and raised), and another info array
    is never served the last one's flags."""
    from vkd20.model.mesh import d20, refine, subdivide
    from vkd20.model.normals import shading_normals
    from vkd20.scene.camera import matrices
    from vkd20.scene.schema import Camera

    rng = np.random.default_rng(7)
    smooth = shading_normals(subdivide(d20()), "smooth", 60.0)       # 60 > 41.8 degrees: no crease left
    for mesh in (refine(d20(), 4), smooth):
        g = adaptive.PatchGeometry(mesh.positions, mesh.normals)
        assert g.all_flat == (mesh is not smooth)
        for _ in range(6):
            info = np.repeat((rng.random((mesh.face_count, 4)) < 0.3).astype(np.float32), 3, axis=0)
            eye = tuple(float(x) for x in rng.normal(size=3) * 3)
            mats = matrices(Camera(eye=eye), 200, 150)
            for scale in (-0.05, 0.05):
                args = (mesh.positions, mesh.normals, info, mats, (200, 150), 3.0, 64.0, eye, scale, 0.1)
                fresh, cached = adaptive.levels(*args), adaptive.levels(*args, g)
                assert fresh[0].tobytes() == cached[0].tobytes() and fresh[1].tobytes() == cached[1].tobytes()
            index = np.flatnonzero(info.reshape(-1, 3, 4)[:, 0].any(axis=1))
            assert g.flagged(info).index.tolist() == index.tolist()
            tris = rng.integers(0, 3, mesh.face_count)
            assert (drawlists.classify(info, tris, True, g.flagged(info).index).tolist()
                    == drawlists.classify(info, tris, True).tolist())


# ---- a UV seam: one shared edge, relief next to it on one side only --------------------------------
SEAM_ROW = 8          # the edge runs along the centre of this (zero) row of the map on side A


def _seam_map() -> np.ndarray:
    h = np.zeros((32, 32), np.uint16)
    h[SEAM_ROW + 1:SEAM_ROW + 6, 4:28] = 50000        # relief just beside side A's edge, inside A
    return h


def _seam_mesh() -> Mesh:
    """Two triangles sharing the edge (0,0,0)-(1,0,0). Side A maps it along texel row SEAM_ROW's centre
    (bilinear reads there see that zero row only, but the row is next to the relief: flagged); side B maps
    it into an empty corner of the map. Both sides displace the edge by zero, so only the flags differ."""
    v = (SEAM_ROW + 0.5) / 32
    pos = np.array([[0.0, 0, 0], [1, 0, 0], [0.5, 0.8, 0],          # A, above the edge
                    [1, 0, 0], [0, 0, 0], [0.5, -0.8, 0]])          # B, below it (same winding)
    uvs = np.array([[0.1, v], [0.9, v], [0.5, v + 0.25],
                    [0.9, 0.02], [0.1, 0.02], [0.5, 0.01]])
    return Mesh(pos, np.tile([0.0, 0.0, 1.0], (6, 1)), uvs, ["a", "b"])


def test_a_uv_seam_edge_gets_one_flag_on_both_sides():
    """The flag of an edge is the OR over both patches: without it side A tessellates the shared edge and
    side B (then a flat patch, drawn without tessellation) does not, and a T-junction opens a crack."""
    mesh = _seam_mesh()
    info = adaptive.patch_info(mesh.positions, mesh.uvs, _seam_map()).reshape(-1, 3, 4)[:, 0]
    # edge 2 of A (corners 0-1) and edge 2 of B (corners 3-4) are the shared one
    assert info[0, 2] == info[1, 2] == 1
    cls = drawlists.classify(np.repeat(info, 3, axis=0), np.array([10, 1]), hybrid=True)
    assert cls.tolist() == [drawlists.RELIEF, drawlists.RELIEF]


def test_a_uv_seam_obj_renders_crack_free_and_like_the_tessellated_draw(renderer, tmp_path):
    """The seam mesh on the GPU with its own map: no background pixel inside the quad, and the hybrid frame
    equal to the all-tessellated one."""
    mesh = _seam_mesh()
    obj, png = tmp_path / "seam.obj", tmp_path / "seam.png"
    write_obj(mesh, obj)
    Image.fromarray(_seam_map()[::-1].copy()).save(png)          # the file's row 0 is v = 1
    scene = load_scene("tessellated").replace(mesh=str(obj), size=[200, 200], samples=1, background=[0, 0, 0],
                                       effects=("displacement",), view="albedo")
    scene = with_overrides(scene, **{"textures.displacement": str(png), "displacement.subdivide": 8,
                                     "displacement.pixels_per_segment": 2.0, "material.base_color": [1, 1, 1],
                                     "camera.eye": [0.5, 0.0, 2.2], "camera.target": [0.5, 0.0, 0.0]})
    hybrid = renderer.render(scene, precision="float")
    every = renderer.render(with_overrides(scene, **TESSELLATED), precision="float")
    c = hybrid.sidecar["tessellation"]["classes"]
    assert c["flat"]["patches"] > 0 and c["relief"]["patches"] > 0
    inside = every.image[..., 3] > 0.5
    assert inside.mean() > 0.2
    holes = inside & (hybrid.image[..., 3] < 0.5)
    assert int(holes.sum()) == 0
    worst, outliers = _lsb_outliers(np.round(hybrid.image * 255), np.round(every.image * 255))
    assert outliers <= 1e-4, worst


def test_crack_poses_have_no_holes_in_the_hybrid_draw(render):
    for pose in CRACK_POSES:
        res = render({"effects": ["displacement"], "view": "albedo", "samples": 1, "size": [180, 180],
                      "background": [0, 0, 0], "material": {"base_color": [1, 1, 1]},
                      "displacement": {"levels": "adaptive", "subdivide": 16, "pixels_per_segment": 3.0},
                      "camera": {"eye": list(orbit_eye(*pose))}})
        assert res.sidecar["tessellation"]["classes"]["flat"]["patches"] > 0
        assert _holes(res) == 0, pose

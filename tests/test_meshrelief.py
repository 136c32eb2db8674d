"""Issue 22: relief as a mesh, displaced once on the CPU (vkd20/reliefmesh.py) and drawn as plain triangles:
no tessellation stages, the same surface and per-pixel normals as the tessellated displacement, crack-free,
its level of detail following the view, only the visible sub-patches drawn."""

from __future__ import annotations

import numpy as np
import pytest

from tests.test_convergence import CRACK_POSES, _holes
from vkd20.adaptive import patch_info
from vkd20.camera import orbit_eye
from vkd20.effects.meshrelief import height_texels
from vkd20.errors import UserError
from vkd20.frame import FramePlanner
from vkd20.mesh import d20
from vkd20.plan import make_plan
from vkd20.reliefmesh import LODS, ReliefPatches, bilinear, jacobians
from vkd20.scene import load_scene, scene_from_dict, with_overrides


def test_the_relief_mesh_builds_no_tessellation_stages(renderer):
    scene = with_overrides(load_scene("meshrelief"), size=[96, 96], samples=1)
    plan = make_plan(scene)
    assert plan.stages == ["vertex", "fragment"] and "tessellationShader" not in plan.features
    side = renderer.render(scene).sidecar
    stats = side["pipeline_statistics"]
    assert stats["tessellation_control_shader_patches"] == 0
    assert stats["tessellation_evaluation_shader_invocations"] == 0
    assert "tessellation" not in side and side["stages"] == ["vertex", "fragment"]


def test_the_mesh_is_the_displaced_surface():
    scene = load_scene("meshrelief")
    texels = height_texels(scene)
    patches = ReliefPatches(d20(), texels, 16)
    mesh = patches.build(texels, -0.1, 4)
    base = d20()
    # every vertex is its base point plus s h(uv) along the face normal: recover the base point and check it
    # lies on its face's plane, and that the offset is -0.1 h
    h = bilinear(texels, mesh.uvs)
    back = mesh.positions - mesh.normals * (-0.1 * h)[:, None]
    face = {name: i for i, name in enumerate(base.face_names)}
    n0 = base.normals[[3 * face[n] for n in mesh.face_names for _ in range(3)]]
    p0 = base.positions[[3 * face[n] for n in mesh.face_names for _ in range(3)]]
    # (stored as float32: h at the float32 uv differs by the map's slope, up to ~500 per unit of uv, times
    # float32's 6e-8)
    assert np.abs(np.einsum("ij,ij->i", back - p0, n0)).max() < 1e-5
    assert (h > 0).any() and np.isfinite(mesh.positions).all()
    # the per-vertex Jacobian is the base face's, as the TES computes it
    jac = jacobians(base)
    want = jac[[face[n] for n in mesh.face_names]]
    np.testing.assert_allclose(mesh.jacobian[0::3, 0:3], want[:, 0], rtol=1e-6, atol=1e-6)
    np.testing.assert_allclose(mesh.jacobian[0::3, 4:7], want[:, 1], rtol=1e-6, atol=1e-6)


def test_flat_sub_patches_stay_one_undisplaced_triangle():
    scene = load_scene("meshrelief")
    texels = height_texels(scene)
    patches = ReliefPatches(d20(), texels, 16)
    mesh = patches.build(texels, -0.1, 6)
    first, count = mesh.patch_ranges.T
    assert (count[patches.relief] == 36).all() and mesh.face_count == count.sum()
    # a flat sub-patch: one triangle, or a fan over the edge points of its relief neighbours, undisplaced
    lone = ~patches.relief & (count == 1)
    assert lone.sum() > 1000 and set(count[~patches.relief & ~lone]) <= {6 + 1 + 1, 6 + 6 + 1, 6 + 6 + 6}
    rows = np.concatenate([np.arange(3 * f, 3 * f + 3) for f in first[lone][:200]])
    np.testing.assert_array_equal(mesh.positions[rows], patches.patches.positions.reshape(-1, 3, 3)[
        np.flatnonzero(lone)[:200]].reshape(-1, 3).astype(np.float32))
    info = patch_info(patches.patches.positions, patches.patches.uvs, texels).reshape(-1, 3, 4)[:, 0]
    assert not info[~patches.relief].any()
    # every edge point a relief sub-patch puts on an edge it shares with a flat one is a vertex of the flat
    # one's fan, bit for bit: no T-junction
    fan = np.flatnonzero(~patches.relief & (count > 1))
    fan_rows = np.concatenate([np.arange(3 * first[f], 3 * (first[f] + count[f])) for f in fan])
    fan_points = {tuple(x) for x in mesh.positions[fan_rows].tolist()}
    relief_rows = np.concatenate([np.arange(3 * first[f], 3 * (first[f] + count[f]))
                                  for f in np.flatnonzero(patches.relief)])
    relief_points = {tuple(x) for x in mesh.positions[relief_rows].tolist()}
    flat_edges = fan_points - {tuple(x) for x in mesh.positions[fan_rows[0::3]].tolist()}    # not centres
    assert len(flat_edges & relief_points) > 0.9 * len(flat_edges)


@pytest.mark.parametrize("normals", ["pixel", "vertex"])
def test_crack_poses_have_no_holes(render, normals):
    for pose in CRACK_POSES:
        res = render({"effects": ["meshrelief"], "view": "albedo", "samples": 1, "size": [180, 180],
                      "background": [0, 0, 0], "material": {"base_color": [1, 1, 1]},
                      "meshrelief": {"pixels_per_segment": 3.0, "normals": normals},
                      "camera": {"eye": list(orbit_eye(*pose))}})
        assert _holes(res) == 0, pose


def test_the_level_of_detail_follows_the_view():
    planner = FramePlanner()
    base = with_overrides(load_scene("meshrelief"), size=[256, 256])
    lods, tris = [], []
    for dist in (2.2, 3.4, 6.0, 12.0):
        f = planner.prepare(with_overrides(base, camera={"eye": list(orbit_eye(25, 20, dist))}), max_level=64.0)
        lods.append(f.mesh_key[-2])
        tris.append(len(f.draws.indices) // 3)
    assert lods == sorted(lods, reverse=True) and lods[0] > lods[-1] and set(lods) <= set(LODS)
    assert tris == sorted(tris, reverse=True)
    big = planner.prepare(with_overrides(base, size=[800, 800]), max_level=64.0)
    small = planner.prepare(base, max_level=64.0)
    assert big.mesh_key[-2] > small.mesh_key[-2]


def test_only_visible_sub_patches_are_drawn(renderer):
    scene = with_overrides(load_scene("meshrelief"), size=[128, 128], samples=1)
    f = FramePlanner().prepare(scene, max_level=64.0)
    drawn = len(f.draws.indices) // 3
    assert drawn < f.mesh.face_count * 0.7            # the back of the die is not drawn at all
    side = renderer.render(scene).sidecar
    assert side["pipeline_statistics"]["clipping_invocations"] == drawn
    assert side["draws"] == 1


@pytest.mark.parametrize("camera", [None, {"eye": list(orbit_eye(80, 10, 2.4))}])
def test_the_same_surface_as_the_tessellated_displacement(renderer, camera):
    """The depth view of both techniques at the same camera: the same surface within a fraction of the
    engraving's depth on all but the pixels along edges and silhouettes."""
    base = with_overrides(load_scene("full"), size=[160, 160], samples=1, view="depth",
                          **({"camera": camera} if camera else {}))
    tess = renderer.render(base).image
    mesh = renderer.render(with_overrides(base, effects=["texture", "envmap", "meshrelief"])).image
    both = (tess[..., 3] > 0.5) & (mesh[..., 3] > 0.5)
    d = np.abs(tess[..., 0] - mesh[..., 0])[both] * (20 - 0.1)          # world units along the view
    assert both.sum() > 3000 and np.median(d) < 1e-4 and (d > 0.02).mean() < 0.01


def test_shading_matches_the_tessellated_default(renderer):
    base = with_overrides(load_scene("full"), size=[160, 160])
    tess = renderer.render(base, precision="8bit").rgba8.astype(int)
    mesh = renderer.render(with_overrides(base, effects=["texture", "envmap", "meshrelief"]), precision="8bit")
    diff = np.abs(mesh.rgba8.astype(int) - tess)[..., :3].mean() / 255
    assert diff < 0.01, diff


def test_it_cannot_be_on_with_displacement_or_parallax():
    for other in ("displacement", "parallax"):
        with pytest.raises(UserError, match="two ways to draw the same relief"):
            scene_from_dict({"effects": ["texture", "meshrelief", other]})

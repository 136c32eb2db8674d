"""Issue 22: relief as a mesh, displaced once on the CPU (vkd20/relief/displaced.py) and drawn as plain triangles:
no tessellation stages, the same surface and per-pixel normals as the tessellated displacement, crack-free,
its level of detail following the view, only the visible sub-patches drawn."""

from __future__ import annotations

import numpy as np
import pytest

from tests.test_convergence import CRACK_POSES, _holes
from vkd20.effects.meshrelief import height_texels
from vkd20.errors import UserError
from vkd20.frame.description import FramePlanner
from vkd20.frame.plan import make_plan
from vkd20.model.mesh import d20
from vkd20.relief.adaptive import EDGES, levels, patch_info
from vkd20.relief.displaced import Levels, ReliefPatches, bilinear, jacobians
from vkd20.scene.camera import orbit_eye
from vkd20.scene.schema import load_scene, scene_from_dict, with_overrides
from vkd20.studies.convergence import close_up_camera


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
    mesh = patches.build(texels, -0.1, patches.uniform(4))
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


def _closed(mesh) -> tuple[int, int]:
    """(directed edges without their opposite, degenerate triangles) of a triangle soup, by exact float32
    positions: a closed mesh with no T-junction and no crack has every edge once each way."""
    corners = mesh.positions.reshape(-1, 3, 3)
    keys = {tuple(p) for p in mesh.positions.tolist()}
    index = {p: i for i, p in enumerate(sorted(keys))}
    ids = np.array([index[tuple(p)] for p in mesh.positions.tolist()]).reshape(-1, 3)
    degenerate = int(((ids[:, 0] == ids[:, 1]) | (ids[:, 1] == ids[:, 2]) | (ids[:, 2] == ids[:, 0])).sum())
    directed = {(int(a), int(b)) for tri in ids for a, b in ((tri[0], tri[1]), (tri[1], tri[2]), (tri[2], tri[0]))}
    assert len(directed) == 3 * len(corners) - 3 * degenerate or degenerate        # no edge twice one way
    return sum((b, a) not in directed for a, b in directed), degenerate


def _edge_hash_levels(patches: ReliefPatches, top: int, seed: int) -> Levels:
    """Every sub-patch drawn at levels that differ from edge to edge and from grid to grid: an edge's level
    from a hash of its mid-point (the same on both sides, as the TCS's rule is), 1 where unflagged, the grid
    at least its largest edge and up to twice it."""
    tri = patches.patches.positions.reshape(-1, 3, 3)
    mids = np.stack([(tri[:, a] + tri[:, b]) / 2 for a, b in ((0, 1), (1, 2), (2, 0))], axis=1)
    h = np.abs(np.sin(mids @ np.array([12.9898, 78.233, 37.719]) * 43758.5453 + seed))
    flagged = patches.info.reshape(-1, 3, 4)[:, 0, [2, 0, 1]] > 0
    edges = np.where(flagged, 1 + (h * top).astype(int) % top, 1).astype(np.int32)
    extra = np.random.default_rng(seed).integers(0, top + 1, len(edges))
    level = np.where(patches.relief, np.minimum(edges.max(axis=1) + extra, 2 * top), 1).astype(np.int32)
    return Levels(np.ones(len(edges), bool), level, edges)


@pytest.mark.parametrize("seed", [0, 1])
def test_mixed_levels_leave_the_mesh_closed(seed):
    """The d20 is closed, so its relief mesh must be: with every edge at its own level and every grid at its
    own, each edge of each triangle has its opposite, bit for bit (no crack, no T-junction), and no
    zero-area triangle is left where a coarser edge merges a finer grid's points."""
    scene = load_scene("meshrelief")
    texels = height_texels(scene)
    patches = ReliefPatches(d20(), texels, 16)
    lv = _edge_hash_levels(patches, 7, seed)
    assert len(np.unique(lv.edges[lv.edges > 1])) == 6 and (lv.level > lv.edges.max(axis=1)).sum() > 300
    mesh = patches.build(texels, -0.1, lv)
    assert _closed(mesh) == (0, 0)
    assert np.isfinite(mesh.positions).all()
    # and so is a view's own mesh (levels from the TCS's rule) with the invisible sub-patches put back
    cam = close_up_camera(80.0, 1.2)
    frame = FramePlanner().prepare(with_overrides(scene, size=[400, 400], camera=cam), max_level=64.0)
    m = frame.gpu.scene.meshrelief
    seen = patches.view(frame.gpu.matrices, (400, 400), m.pixels_per_segment, frame.gpu.scene.camera.eye, m.scale,
                        frame.gpu.scene.camera.near, 64)
    assert seen.level.max() >= 8 and len(np.unique(seen.level[patches.relief & seen.visible])) >= 4
    # (an invisible sub-patch is not drawn, so its edges are level 1: give each edge its largest level)
    tri = patches.patches.positions.reshape(-1, 3, 3)
    ends = np.concatenate([np.sort(np.stack([tri[:, a], tri[:, b]], axis=1).round(12).view(
        [("x", float), ("y", float), ("z", float)]).reshape(-1, 2), axis=1).view(float).reshape(-1, 6)
        for a, b in ((0, 1), (1, 2), (2, 0))])
    _, group = np.unique(ends, axis=0, return_inverse=True)
    top = np.zeros(group.max() + 1, np.int32)
    np.maximum.at(top, group.ravel(), seen.edges.T.ravel())
    edges = top[group.ravel()].reshape(3, -1).T.astype(np.int32)
    everything = Levels(np.ones_like(seen.visible), np.maximum(seen.level, edges.max(axis=1)), edges)
    assert (edges != seen.edges).any()
    assert _closed(patches.build(texels, -0.1, everything)) == (0, 0)


def test_an_edge_at_level_one_beside_relief_is_the_flat_neighbours_edge():
    """A relief sub-patch's unflagged edge is cut into one segment: its grid's points there merge into the
    two corners, which are the flat neighbour's own corners (the map is zero there: not displaced)."""
    scene = load_scene("meshrelief")
    texels = height_texels(scene)
    patches = ReliefPatches(d20(), texels, 16)
    mesh = patches.build(texels, -0.1, patches.uniform(6))
    flat = ~patches.relief
    assert flat.sum() > 1000
    # the flat sub-patches are the mesh's last triangles, as they are (float32)
    np.testing.assert_array_equal(mesh.positions[-3 * flat.sum():],
                                  patches.patches.positions.reshape(-1, 3, 3)[flat].reshape(-1, 3).astype(np.float32))
    info = patch_info(patches.patches.positions, patches.patches.uvs, texels).reshape(-1, 3, 4)[:, 0]
    assert not info[~patches.relief].any()
    # relief sub-patches with an unflagged edge exist (else this test shows nothing), and the mesh is closed
    assert ((info[patches.relief, :3] == 0).any(axis=1)).sum() > 50
    assert _closed(mesh) == (0, 0)


def test_levels_are_the_tessellators_per_edge():
    """The mesh is nowhere coarser than the tessellated surface: each visible relief sub-patch's edges in
    the TCS's outer level rounded up (equal spacing), its grid at least its inner level rounded up."""
    scene = with_overrides(load_scene("meshrelief"), size=[300, 300])
    texels = height_texels(scene)
    patches = ReliefPatches(d20(), texels, 16)
    frame = FramePlanner().prepare(scene, max_level=64.0)
    g, m = frame.gpu, frame.gpu.scene.meshrelief
    lv = patches.view(g.matrices, (300, 300), m.pixels_per_segment, g.scene.camera.eye, m.scale,
                      g.scene.camera.near, 64)
    inner, outer = levels(patches.patches.positions, patches.patches.normals, patches.info, g.matrices, (300, 300),
                          m.pixels_per_segment, 64.0, g.scene.camera.eye, m.scale, g.scene.camera.near)
    shown = patches.relief & lv.visible
    assert np.array_equal(lv.visible, inner > 0) and shown.sum() > 500
    order = [next(i for i, e in enumerate(EDGES) if set(e) == set(pair)) for pair in ((0, 1), (1, 2), (2, 0))]
    np.testing.assert_array_equal(lv.edges[shown], np.ceil(outer[shown][:, order]))
    assert (lv.level[shown] >= np.ceil(inner[shown])).all() and (lv.level[shown] >= lv.edges[shown].max(1)).all()
    assert (lv.level[~shown] == 1).all() and (lv.edges[~shown] == 1).all()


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
        lods.append(f.draws.counts["relief sub-patches"]["largest level"])
        tris.append(len(f.draws.indices) // 3)
    assert lods == sorted(lods, reverse=True) and lods[0] > lods[-1]
    assert tris == sorted(tris, reverse=True) and tris[0] > 3 * tris[-1]
    big = planner.prepare(with_overrides(base, size=[800, 800]), max_level=64.0)
    small = planner.prepare(base, max_level=64.0)
    assert big.draws.counts["relief sub-patches"]["largest level"] > small.draws.counts["relief sub-patches"][
        "largest level"]
    # a still camera builds once: the same key, the same cached mesh
    again = planner.prepare(base, max_level=64.0)
    assert again.mesh_key == small.mesh_key and again.mesh is small.mesh


def test_only_visible_sub_patches_are_drawn(renderer):
    scene = with_overrides(load_scene("meshrelief"), size=[128, 128], samples=1)
    f = FramePlanner().prepare(scene, max_level=64.0)
    drawn = len(f.draws.indices) // 3
    assert drawn == f.mesh.face_count
    culled = f.draws.counts["culled sub-patches"]["patches"]
    assert culled > 0.4 * 5120                      # the back of the die is not built at all
    side = renderer.render(scene).sidecar
    assert side["pipeline_statistics"]["clipping_invocations"] == drawn
    assert side["draws"] == 1


@pytest.mark.parametrize("camera", [None, {"eye": list(orbit_eye(80, 10, 2.4))}])
def test_the_same_surface_as_the_tessellated_displacement(renderer, camera):
    """The depth view of both techniques at the same camera: the same surface within a fraction of the
    engraving's depth on all but the pixels along edges and silhouettes."""
    base = with_overrides(load_scene("tessellated"), size=[160, 160], samples=1, view="depth",
                          **({"camera": camera} if camera else {}))
    tess = renderer.render(base).image
    mesh = renderer.render(with_overrides(base, effects=["texture", "envmap", "meshrelief"])).image
    both = (tess[..., 3] > 0.5) & (mesh[..., 3] > 0.5)
    d = np.abs(tess[..., 0] - mesh[..., 0])[both] * (20 - 0.1)          # world units along the view
    assert both.sum() > 3000 and np.median(d) < 1e-4 and (d > 0.02).mean() < 0.01


def test_shading_matches_the_tessellated_default(renderer):
    base = with_overrides(load_scene("tessellated"), size=[160, 160])
    tess = renderer.render(base, precision="8bit").rgba8.astype(int)
    mesh = renderer.render(with_overrides(base, effects=["texture", "envmap", "meshrelief"]), precision="8bit")
    diff = np.abs(mesh.rgba8.astype(int) - tess)[..., :3].mean() / 255
    assert diff < 0.01, diff


def test_it_cannot_be_on_with_displacement_or_parallax():
    for other in ("displacement", "parallax"):
        with pytest.raises(UserError, match="two ways to draw the same relief"):
            scene_from_dict({"effects": ["texture", "meshrelief", other]})


def test_a_moving_camera_holds_the_cpu_meshes_within_their_budget(monkeypatch):
    """Every view of a moving camera builds its own relief mesh (tens of MB close up): the planner's CPU
    meshes stay within their byte budget, the least recently used going first."""
    from vkd20 import limits

    monkeypatch.setattr(limits, "CPU_MESH_BUDGET", 24 << 20)
    planner = FramePlanner()
    base = with_overrides(load_scene("meshrelief"), size=[400, 400])
    held = []
    for a in (0.0, 20.0, 40.0, 60.0, 80.0):
        planner.prepare(with_overrides(base, camera=close_up_camera(a, 1.2)), max_level=64.0)
        held.append(planner.meshes.total_cost)
    assert planner.meshes.evicted >= 2 and max(held) <= 24 << 20 and held[-1] > 12 << 20


def test_the_vertex_buffer_key_tells_a_stream_with_the_jacobian_from_one_without():
    """A back end caches vertex buffers by Frame.vertex_key: two frames of one mesh whose streams differ only
    in the Jacobian (two attributes more per vertex) must not share one, or the second reads the first's
    stride. Both keys from the same frame, its plan with and without the need (the relief mesh is the one
    mesh that carries a Jacobian today, under a key of its own: this is what keeps a future one apart)."""
    import dataclasses

    frame = FramePlanner().prepare(with_overrides(load_scene("full"), effects=["texture"]), max_level=64.0)
    with_jacobian = dataclasses.replace(frame.plan, vertex_needs=frame.plan.vertex_needs | {"jacobian"})
    other = dataclasses.replace(frame, plan=with_jacobian)
    assert other.vertex_key != frame.vertex_key and other.vertex_key[:-1] == frame.vertex_key[:-1]

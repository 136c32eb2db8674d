"""Issue 36: a test for each single-point bug a hand-mutation audit found passing the whole suite (each named
here by the bug it catches), and for the two caught only by luck. Each asserts the right answer from first
principles: the nearest point of an edge's level, the crease's half angle, glTF's T R S and its minFilter
codes, the handedness a mirror flips, the material `usemtl` names, an animation's loop and frame time, the
bilinear weights at texel centres and midpoints, one disk-cache entry per texture variant."""

from __future__ import annotations

import base64
import math
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from vkd20.model.gltf import MIN_FILTER, read_gltf, write_gltf
from vkd20.model.loaders import read_mesh
from vkd20.model.mesh import d20, grid, grid_layout
from vkd20.model.normals import face_normals, smooth_normals, vertex_tangents
from vkd20.relief.displaced import bilinear

# ---- 1. the relief mesh's edge points: the nearest point of the edge's level, not the one below ---------

@pytest.mark.parametrize("k,level", [(4, 3), (5, 2), (6, 4), (7, 3), (16, 5), (16, 11)])
def test_edge_points_snap_to_the_nearest_point_of_their_level(k, level):
    tri_p = np.array([[[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]]])
    tri_n = np.tile([0.0, 0.0, 1.0], (1, 3, 1))
    pts, _, _, _ = grid(tri_p, tri_p[..., :2].copy(), tri_n, k, edge_levels=np.full((1, 3), level))
    ii, jj, _ = grid_layout(k)
    # edge A-B (j = 0) runs along x, edge C-A (i = 0) along y: grid point s of k lands on a point of the
    # level (j / level) and on one nearest to s / k (a tie may go either way, the same on both faces)
    ends = np.arange(level + 1) / level
    for on_edge, steps, axis in ((jj == 0, ii, 0), (ii == 0, jj, 1)):
        got, exact = pts[0, on_edge, axis], steps[on_edge] / k
        assert np.abs(got[:, None] - ends[None, :]).min(axis=1).max() < 1e-15        # on the level's points
        nearest = np.abs(exact[:, None] - ends[None, :]).min(axis=1)
        assert (np.abs(got - exact) <= nearest + 1e-12).all(), (got * level, exact * level)


# ---- 2. smooth normals: the mean is taken where the faces are within half the crease of it ----------

def _hinge(angle_deg: float) -> np.ndarray:
    """Two triangles sharing the edge (0,0,0)-(1,0,0), their normals angle_deg apart."""
    a = math.radians(angle_deg)
    return np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.5, 1.0, 0.0],
                     [1.0, 0.0, 0.0], [0.0, 0.0, 0.0], [0.5, -math.cos(a), math.sin(a)]])


@pytest.mark.parametrize("angle,smoothed", [(29.0, True), (31.0, False), (45.0, False), (59.0, False)])
def test_faces_just_within_the_crease_are_smoothed_and_just_beyond_it_are_not(angle, smoothed):
    p = _hinge(angle)
    fn = face_normals(p)
    assert math.degrees(math.acos(np.clip(fn[0] @ fn[3], -1, 1))) == pytest.approx(angle)
    n = smooth_normals(p, fn, 30.0)
    shared = [0, 1, 3, 4]                       # the corners on the shared edge
    if smoothed:
        np.testing.assert_allclose(n[0], n[4], atol=1e-12)
        assert abs(n[0] @ fn[0] - math.cos(math.radians(angle / 2))) < 1e-9
    else:
        np.testing.assert_allclose(n[shared], fn[shared], atol=1e-12)


# ---- 3. a glTF node's T R S with a non-uniform scale -----------------------------------------------------

def test_a_non_uniform_node_scale_is_applied_before_the_rotation(tmp_path):
    path = tmp_path / "squashed.gltf"
    half = math.sqrt(0.5)
    write_gltf(d20(), path, node={"translation": [1.0, 2.0, 3.0], "rotation": [0.0, half, 0.0, half],
                                  "scale": [2.0, 3.0, 4.0]})
    p = d20().positions
    # S first: (2x, 3y, 4z); then a quarter turn about +y: (x, y, z) -> (z, y, -x); then T
    want = np.stack([4 * p[:, 2], 3 * p[:, 1], -2 * p[:, 0]], axis=1) + [1.0, 2.0, 3.0]
    np.testing.assert_allclose(read_gltf(path).world_positions(), want, atol=1e-6)


# ---- 4. glTF's six minFilter codes ------------------------------------------------------------------------

# The glTF specification's sampler.minFilter values are OpenGL's enums (GL/gl.h).
GL_MIN_FILTERS = {9728: ("nearest", "none"),                 # NEAREST
                  9729: ("linear", "none"),                  # LINEAR
                  9984: ("nearest", "nearest"),              # NEAREST_MIPMAP_NEAREST
                  9985: ("linear", "nearest"),               # LINEAR_MIPMAP_NEAREST
                  9986: ("nearest", "linear"),               # NEAREST_MIPMAP_LINEAR
                  9987: ("linear", "linear")}                # LINEAR_MIPMAP_LINEAR


@pytest.mark.parametrize("code", sorted(GL_MIN_FILTERS))
def test_every_gltf_min_filter_code_reads_as_its_gl_name(tmp_path, code):
    assert MIN_FILTER[code] == GL_MIN_FILTERS[code]
    from vkd20.assets import samples

    samples.quadrant_texture(tmp_path / "four.png")
    path = tmp_path / "quad.gltf"
    write_gltf(samples.orientation_quad(), path, albedo=tmp_path / "four.png",
               sampler={"wrapS": 33071, "wrapT": 33071, "minFilter": code})
    s = read_gltf(path).material.sampler
    assert (s["min_filter"], s["mipmap"]) == GL_MIN_FILTERS[code]       # (magnification: magFilter, apart)


# ---- 5. a file's TANGENT under a mirroring node transform ---------------------------------------------

def _with_tangents(path, tangents: np.ndarray) -> None:
    """Add a TANGENT accessor (VEC4 float, in its own embedded buffer) to write_gltf's .gltf file."""
    from pygltflib import GLTF2, Accessor, Buffer, BufferView

    g = GLTF2().load(str(path))
    blob = tangents.astype(np.float32).tobytes()
    g.buffers.append(Buffer(byteLength=len(blob),
                            uri="data:application/octet-stream;base64," + base64.b64encode(blob).decode()))
    g.bufferViews.append(BufferView(buffer=len(g.buffers) - 1, byteOffset=0, byteLength=len(blob), target=34962))
    g.accessors.append(Accessor(bufferView=len(g.bufferViews) - 1, componentType=5126, count=len(tangents),
                                type="VEC4"))
    g.meshes[0].primitives[0].attributes.TANGENT = len(g.accessors) - 1
    path.write_text(g.to_json())


@pytest.mark.parametrize("scale", [(1, 1, 1), (-1, 1, 1), (1, -1, 1), (1, 1, -1), (-1, -1, 1), (-1, -1, -1)])
def test_a_files_tangents_keep_their_handedness_under_a_mirror(tmp_path, scale):
    from vkd20.assets import samples

    quad = samples.sphere(6, 12)                     # smooth normals, a UV map with one handedness
    ours = vertex_tangents(quad.positions, quad.normals, quad.uvs)
    # in the file: glTF's v runs down, so its bitangent is ours reversed: w_file = -w_ours
    path = tmp_path / "tangents.gltf"
    write_gltf(quad, path, node={"scale": [float(s) for s in scale]})
    _with_tangents(path, np.concatenate([ours[:, :3] * quad.unit, -ours[:, 3:]], axis=1))
    mesh = read_gltf(path)
    got = mesh.tangents()
    # the truth: the tangents of the transformed mesh, computed from its own positions, normals and uvs
    want = vertex_tangents(mesh.positions, mesh.normals, mesh.uvs)
    ok = np.abs(want[:, 3]) > 0
    np.testing.assert_array_equal(got[ok, 3], want[ok, 3])
    assert np.all(np.einsum("ij,ij->i", got[ok, :3], want[ok, :3]) > 0.999)


# ---- 6. MTL: the material `usemtl` names, not the file's first -------------------------------------------

def test_usemtl_picks_the_named_material(tmp_path):
    (tmp_path / "two.mtl").write_text("newmtl red\nKd 1 0 0\n\nnewmtl green\nKd 0 1 0\n")
    lines = ["mtllib two.mtl", "v 0 0 0", "v 1 0 0", "v 0 1 0", "vt 0 0", "vt 1 0", "vt 0 1", "usemtl green",
             "f 1/1 2/2 3/3"]
    (tmp_path / "m.obj").write_text("\n".join(lines) + "\n")
    m = read_mesh(tmp_path / "m.obj").material
    assert m.name == "green" and m.base_color == pytest.approx((0.0, 1.0, 0.0))
    assert not m.warnings


# ---- 7. an animation's loop and frame duration, read back -------------------------------------------------

@pytest.mark.parametrize("suffix", [".gif", ".png"])
def test_animated_files_loop_forever_at_the_frame_rate(tmp_path, capsys, suffix):
    from tests.test_cli import run_cli

    out = tmp_path / f"spin{suffix}"
    code, _, err = run_cli(capsys, "render", "--scene", "lab3-1-texture", "--turntable", "3", "--fps", "20",
                           "--size", "24x24", "--samples", "1", "-o", str(out))
    assert code == 0, err
    with Image.open(out) as im:
        assert im.format == {".gif": "GIF", ".png": "PNG"}[suffix]     # by its content, not only its name
        assert getattr(im, "n_frames", 1) == 3
        assert im.info.get("loop") == 0                    # 0: for ever
        durations = []
        for i in range(3):
            im.seek(i)
            durations.append(im.info["duration"])
        assert durations == [50] * 3                       # 1000 / 20 ms


# ---- 8. the relief mesh's bilinear taps: exact at texel centres and midpoints ------------------------

def test_the_bilinear_taps_are_exact_at_texel_centres_and_midpoints():
    rng = np.random.default_rng(11)
    h, w = 5, 7
    texels = rng.integers(0, 65536, (h, w), dtype=np.uint16)
    f = texels.astype(np.float64) / 65535
    yy, xx = np.meshgrid(np.arange(h), np.arange(w), indexing="ij")
    centres = np.stack([(xx.ravel() + 0.5) / w, (yy.ravel() + 0.5) / h], axis=1)
    np.testing.assert_array_equal(bilinear(texels, centres), f.ravel())
    # midway between horizontal and vertical neighbours: their means
    mx = np.stack([(xx[:, :-1].ravel() + 1.0) / w, (yy[:, :-1].ravel() + 0.5) / h], axis=1)
    np.testing.assert_allclose(bilinear(texels, mx), (f[:, :-1] + f[:, 1:]).ravel() / 2, rtol=0, atol=1e-15)
    my = np.stack([(xx[:-1].ravel() + 0.5) / w, (yy[:-1].ravel() + 1.0) / h], axis=1)
    np.testing.assert_allclose(bilinear(texels, my), (f[:-1] + f[1:]).ravel() / 2, rtol=0, atol=1e-15)


# ---- 9. two texture variants are two disk-cache entries -----------------------------------------------

def test_two_texture_variants_are_two_cache_entries_in_one_fresh_cache(tmp_path):
    from vkd20.effects import registry
    from vkd20.scene.schema import load_scene, with_overrides
    from vkd20.textures import derived, diskcache

    cache = diskcache.DiskCache(tmp_path)
    effect = registry()["pixelrelief"]
    # (sigmas no other test renders: a texture prefetched by an earlier in-process CLI run is taken
    # without the cache, vkd20/textures/derived.py::prefetch)
    a = with_overrides(load_scene("full"), pixelrelief={"sigma": 1.5})
    b = with_overrides(a, pixelrelief={"sigma": 2.0})
    ta = derived.texels(effect, a, cache)
    tb = derived.texels(effect, b, cache)
    assert cache.misses == 2 and cache.hits == 0
    assert len([p for p in tmp_path.iterdir() if p.is_file()]) == 2
    assert not np.array_equal(ta.layers[0], tb.layers[0])          # a different filter: different texels
    again = derived.texels(effect, b, cache)
    assert cache.hits == 1 and np.array_equal(again.layers[0], tb.layers[0])



# ---- faces that name vn (or vt) indices the file does not have ----------------------------------------

def _triangle_obj(path, extra: list[str], face: str) -> None:
    path.write_text("\n".join(["v 0 0 0", "v 1 0 0", "v 0 1 0", *extra, face]) + "\n")


def test_faces_naming_vn_a_file_lacks_get_computed_normals_and_one_warning(render, tmp_path):
    obj = tmp_path / "dangling.obj"
    _triangle_obj(obj, ["vt 0 0", "vt 1 0", "vt 0 1", "# no vn lines"], "f 1/1/1 2/2/2 3/3/3\nf 1/1/1 3/3/3 2/2/2")
    mesh = read_mesh(obj)
    assert not mesh.file_normals
    np.testing.assert_allclose(mesh.normals[:3], [[0.0, 0.0, 1.0]] * 3)       # the face's own
    (warning,) = mesh.material.warnings
    assert warning == f"{obj}:8: faces name vn indices but the file has no vn lines: normals are computed"
    res = render({"mesh": str(obj), "effects": ["texture"], "samples": 1, "size": [32, 32]})
    assert res.sidecar["warnings"].count(warning) == 1


def test_faces_naming_vt_a_file_lacks_get_texture_coordinates_0(tmp_path):
    obj = tmp_path / "novt.obj"
    _triangle_obj(obj, ["vn 0 0 1"], "f 1/1/1 2/2/1 3/3/1")
    mesh = read_mesh(obj)
    assert (mesh.uvs == 0).all() and mesh.file_normals
    assert [w.split(": ", 1)[1] for w in mesh.material.warnings] == [
        "faces name vt indices but the file has no vt lines: texture coordinates are 0"]


@pytest.mark.parametrize("extra,face", [(["vt 0 0", "vt 1 0", "vt 0 1", "vn 0 0 1"], "f 1/1/1 2/2/2 3/3/3"),
                                        (["vt 0 0", "vt 1 0"], "f 1/1 2/2 3/3")])
def test_an_index_beyond_lines_the_file_has_stays_an_error(tmp_path, extra, face):
    from vkd20.errors import UserError

    obj = tmp_path / "beyond.obj"
    _triangle_obj(obj, extra, face)
    with pytest.raises(UserError, match=rf"{obj.name}:{len(extra) + 4}: bad OBJ line .*index \d+ is out of range"):
        read_mesh(obj)


# ---- survivors of `make mutate` (tools/mutate.py), each a test that kills it ---------------------------

def test_displaced_normals_on_a_ramp_are_the_analytic_normal():
    """reliefmesh.displaced_normals (the relief mesh's vertex normals): on a linear ramp h = u the surface
    P + s h N over a unit square has the normal (-s, 0, 1) / |.|, at every point, whatever the normal's length
    before normalising (a slope of 0.3 or 3)."""
    from vkd20.relief.displaced import displaced_normals

    n = 64
    ramp = np.round(np.tile(np.linspace(0, 1, n), (n, 1)) * 65535).astype(np.uint16)   # h = u, rows along v
    rng = np.random.default_rng(3)
    uvs = rng.uniform(0.1, 0.9, (50, 2))
    base = np.tile([0.0, 0.0, 1.0], (50, 1))
    pu, pv = np.tile([1.0, 0.0, 0.0], (50, 1)), np.tile([0.0, 1.0, 0.0], (50, 1))
    for s in (0.3, 3.0, -0.5):
        for k in (0.25, 1.0, 4.0):           # the face k units a side: the unnormalised normal is short or long
            # the map's h per texel rises 1 / (n - 1) across n columns of the unit square: slope n / (n - 1)
            slope = s * n / (n - 1) / k
            want = np.array([-slope, 0.0, 1.0]) / np.hypot(slope, 1.0)
            got = displaced_normals(ramp, uvs, base, k * pu, k * pv, s)
            np.testing.assert_allclose(got, np.tile(want, (50, 1)), atol=2e-3)


def test_relief_mesh_vertex_normals_are_the_displaced_surfaces_normals():
    """ReliefPatches.build(vertex_normals=True): each vertex's normal is displaced_normals at its uv with its
    face's base frame; where the map is flat that is the face's own normal, and somewhere it is not."""
    from vkd20.effects.meshrelief import height_texels
    from vkd20.relief.displaced import ReliefPatches, displaced_normals, jacobians
    from vkd20.scene.schema import load_scene

    texels = height_texels(load_scene("meshrelief"))
    base = d20()
    patches = ReliefPatches(base, texels, 4)
    mesh = patches.build(texels, -0.1, patches.uniform(4), vertex_normals=True)
    face = {name: i for i, name in enumerate(base.face_names)}
    idx = np.array([face[n] for n in mesh.face_names])
    jac = jacobians(base)[idx]                                   # (T, 2, 3): dP/du, dP/dv of each face
    n0 = base.normals[3 * idx]
    want = displaced_normals(texels, mesh.uvs, np.repeat(n0, 3, axis=0), np.repeat(jac[:, 0], 3, axis=0),
                             np.repeat(jac[:, 1], 3, axis=0), -0.1)
    np.testing.assert_allclose(mesh.normals, want, atol=1e-3)       # (the mesh holds float32 grid points)
    tilted = np.einsum("ij,ij->i", mesh.normals, np.repeat(n0, 3, axis=0)) < 0.999
    assert 0.01 < tilted.mean() < 0.9


def test_any_perpendicular_is_perpendicular_for_every_axis():
    from vkd20.model.normals import _any_perpendicular

    n = np.array([[1.0, 0, 0], [0, 1.0, 0], [0, 0, 1.0], [-1.0, 0, 0], [0.6, 0.8, 0], [0.95, 0.0, 0.312]])
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    p = _any_perpendicular(n)
    np.testing.assert_allclose(np.linalg.norm(p, axis=1), 1.0, atol=1e-12)
    np.testing.assert_allclose(np.einsum("ij,ij->i", p, n), 0.0, atol=1e-12)


def test_orthonormal_basis_is_orthonormal_and_right_handed_for_random_normals():
    from vkd20.model.tangents import orthonormal_basis

    rng = np.random.default_rng(7)
    for n in [*rng.normal(size=(200, 3)), [0, 0, -1.0], [0, 0, 1.0], [1.0, 0, 0], [0, -1.0, 1e-12]]:
        n = np.asarray(n, float) / np.linalg.norm(n)
        b1, b2 = orthonormal_basis(n)
        m = np.array([b1, b2, n])
        np.testing.assert_allclose(m @ m.T, np.eye(3), atol=1e-12)
        np.testing.assert_allclose(np.cross(b1, b2), n, atol=1e-12)


def test_the_shared_grid_layout_is_read_only():
    from vkd20.model.mesh import grid_layout

    for a in grid_layout(4):
        with pytest.raises(ValueError):
            a[0] = a[0]


def test_placement_is_the_bounding_box_centre_and_the_farthest_vertex():
    from vkd20.model.mesh import placement

    p = np.array([[1.0, 2.0, 3.0], [5.0, -2.0, 3.0], [1.0, 0.0, 7.0]])
    origin, unit = placement(Path("x"), p)
    np.testing.assert_array_equal(origin, [3.0, 0.0, 5.0])
    assert unit == pytest.approx(np.sqrt(4 + 4 + 4))


def test_an_obj_with_line_continuations_reads_like_the_joined_lines(tmp_path):
    from vkd20.model.obj import read_obj

    plain = "v 0 0 0\nv 1 0 0\nv 0 1 0\nvt 0 0\nvt 1 0\nvt 0 1\nf 1/1 2/2 3/3\n"
    continued = "v 0 0 0\nv 1 \\\n 0 0\nv 0 1 0\nvt 0 0\nvt 1 0\nvt 0 1\nf 1/1 \\\n2/2 3/3\n"
    a, b = tmp_path / "a.obj", tmp_path / "b.obj"
    a.write_text(plain)
    b.write_text(continued)
    ma, mb = read_obj(a), read_obj(b)
    np.testing.assert_array_equal(ma.world_positions(), mb.world_positions())
    np.testing.assert_array_equal(ma.uvs, mb.uvs)


def test_obj_groups_name_the_faces_that_follow_them(tmp_path):
    from vkd20.model.obj import read_obj

    v = "v 0 0 0\nv 1 0 0\nv 0 1 0\nv 1 1 0\nvt 0 0\nvt 1 0\nvt 0 1\nvt 1 1\n"
    text = v + "f 1/1 2/2 3/3\ng top\nf 2/2 4/4 3/3\nf 1/1 2/2 4/4\ng bottom\nf 1/1 4/4 3/3\n"
    path = tmp_path / "g.obj"
    path.write_text(text)
    assert list(read_obj(path).face_names) == ["g0", "top", "top", "bottom"]


def test_normalized_integer_texture_coordinates_are_scaled_to_0_1(tmp_path):
    """glTF accessors with normalized = true: an UNSIGNED_SHORT TEXCOORD_0 reads value / 65535."""
    import pygltflib

    from vkd20.model.gltf import read_gltf

    pos = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0]], np.float32)
    uv = np.array([[0, 0], [65535, 0], [0, 32768]], np.uint16)
    blob = pos.tobytes() + uv.tobytes()
    g = pygltflib.GLTF2(
        scene=0, scenes=[pygltflib.Scene(nodes=[0])], nodes=[pygltflib.Node(mesh=0)],
        meshes=[pygltflib.Mesh(primitives=[pygltflib.Primitive(attributes=pygltflib.Attributes(POSITION=0,
                                                                                                TEXCOORD_0=1))])],
        accessors=[pygltflib.Accessor(bufferView=0, componentType=pygltflib.FLOAT, count=3, type="VEC3",
                                      min=[0, 0, 0], max=[1, 1, 0]),
                   pygltflib.Accessor(bufferView=1, componentType=pygltflib.UNSIGNED_SHORT, count=3, type="VEC2",
                                      normalized=True)],
        bufferViews=[pygltflib.BufferView(buffer=0, byteOffset=0, byteLength=pos.nbytes),
                     pygltflib.BufferView(buffer=0, byteOffset=pos.nbytes, byteLength=uv.nbytes)],
        buffers=[pygltflib.Buffer(byteLength=len(blob))])
    g.set_binary_blob(blob)
    path = tmp_path / "n.glb"
    g.save_binary(str(path))
    mesh = read_gltf(path)
    # glTF's v runs down the image: vkd20's v = 1 - v
    np.testing.assert_allclose(sorted(map(tuple, mesh.uvs.round(6))), sorted([(0, 1), (1, 1), (0, 1 - 32768 / 65535)]),
                               atol=1e-6)


@pytest.mark.parametrize("metallic,roughness", [(0.0, 1.0), (1.0, 0.25), (None, None)])
def test_a_gltf_materials_metallic_and_roughness_are_read(tmp_path, metallic, roughness):
    import pygltflib

    from vkd20.assets import samples

    path = tmp_path / "m.gltf"
    write_gltf(samples.sphere(4, 8), path)
    g = pygltflib.GLTF2().load(str(path))
    pbr = g.materials[0].pbrMetallicRoughness
    pbr.metallicFactor, pbr.roughnessFactor = metallic, roughness
    g.save(str(path))
    m = read_gltf(path).material
    assert m.metallic == (1.0 if metallic is None else metallic)     # glTF's defaults: 1 and 1
    assert m.roughness == (1.0 if roughness is None else roughness)


def test_an_animation_folder_must_be_new_or_empty(tmp_path):
    from vkd20.errors import UserError
    from vkd20.output.animations import animation_kind

    assert animation_kind(tmp_path / "frames/") == "folder"
    (tmp_path / "empty").mkdir()
    assert animation_kind(tmp_path / "empty") == "folder"
    (tmp_path / "full").mkdir()
    (tmp_path / "full" / "x.png").write_bytes(b"")
    (tmp_path / "plainfile").write_bytes(b"")
    for taken in ("full", "plainfile"):
        with pytest.raises(UserError, match="not an empty folder"):
            animation_kind(tmp_path / taken)


def test_held_animations_are_refused_beyond_the_budget_before_any_frame():
    from vkd20.errors import UserError
    from vkd20.output.animations import MAX_HELD_BYTES, check_size

    side = 1024
    fits = MAX_HELD_BYTES // (side * side * 3)
    check_size("gif", fits, side, side)                       # exactly at the budget: accepted
    with pytest.raises(UserError, match="held at once"):
        check_size("gif", fits + 1, side, side)
    with pytest.raises(UserError, match="held at once"):
        check_size("npy", fits // 5 + 1, side, side)          # 16 bytes a pixel
    check_size("webp", 10 * fits, side, side)                 # streamed: no budget


def test_a_failed_sidecar_rename_leaves_no_new_image(tmp_path, monkeypatch, renderer):
    """commit_files without old files to put back: the image already renamed into place is removed again."""
    from vkd20.errors import RenderError
    from vkd20.output import images
    from vkd20.scene.schema import load_scene, with_overrides

    result = renderer.render(with_overrides(load_scene("lab3-1-texture"), size=[8, 8]), precision="8bit")
    real_replace = images.os.replace

    def replace(src, dst):
        if str(dst).endswith(".json"):
            raise OSError(28, "No space left on device")
        real_replace(src, dst)

    monkeypatch.setattr(images.os, "replace", replace)
    with pytest.raises(RenderError, match="No space left"):
        images.write_render(tmp_path / "new.png", result)
    assert sorted(p.name for p in tmp_path.iterdir()) == []


def test_write_timings_are_the_encode_and_the_write(tmp_path, renderer):
    import time

    from vkd20.output import images
    from vkd20.scene.schema import load_scene, with_overrides

    result = renderer.render(with_overrides(load_scene("lab3-1-texture"), size=[256, 256]), precision="8bit")
    timings: dict = {}
    t0 = time.perf_counter()
    images.write_render(tmp_path / "t.png", result, timings=timings)
    wall_ms = (time.perf_counter() - t0) * 1e3
    assert set(timings) == {"encode_ms", "write_ms"}
    assert 0 < timings["encode_ms"] and 0 < timings["write_ms"]
    assert timings["encode_ms"] + timings["write_ms"] <= wall_ms
    assert timings["encode_ms"] > 0.01 * wall_ms            # a 256x256 PNG's deflate is a real part of it
    assert timings["write_ms"] > 1e-3                       # milliseconds: a file written and renamed takes > 1 us


def test_an_odd_level_is_the_bilinear_sample_at_each_new_texel_centre():
    """mipmaps.mip_chain on odd sides (7x5 -> 3x2 -> 1x1): each texel is the source sampled bilinearly at its
    centre, edges clamped, as a linear blit does; UNORM data (srgb=False), a ramp in x and y."""
    from vkd20.textures.mipmaps import mip_chain

    h, w = 5, 7
    y, x = np.mgrid[0:h, 0:w]
    level0 = np.stack([x * 30, y * 50, (x + y) * 20, np.full_like(x, 255)], -1).astype(np.uint8)
    level1 = mip_chain(level0, srgb=False)[0]
    assert level1.shape[:2] == (2, 3)

    def bilinear(img, sx, sy):
        x0, y0 = int(np.floor(sx)), int(np.floor(sy))
        fx, fy = sx - x0, sy - y0
        px = lambda xx, yy: img[min(max(yy, 0), img.shape[0] - 1), min(max(xx, 0), img.shape[1] - 1)]  # noqa: E731
        top = px(x0, y0) * (1 - fx) + px(x0 + 1, y0) * fx
        bottom = px(x0, y0 + 1) * (1 - fx) + px(x0 + 1, y0 + 1) * fx
        return top * (1 - fy) + bottom * fy

    src = level0.astype(np.float64)
    for j in range(2):
        for i in range(3):
            want = bilinear(src, (i + 0.5) * w / 3 - 0.5, (j + 0.5) * h / 2 - 0.5)
            np.testing.assert_allclose(level1[j, i].astype(float), want, atol=0.51)


def test_exported_gltf_materials_are_dielectric_and_rough_and_read_without_a_metal_warning(tmp_path):
    """write_gltf's material: metallic 0, roughness 1 (a matte die in any viewer), and reading it back says
    nothing about metal-roughness shading."""
    import pygltflib

    path = tmp_path / "d20.gltf"
    write_gltf(d20(), path)
    pbr = pygltflib.GLTF2().load(str(path)).materials[0].pbrMetallicRoughness
    assert (pbr.metallicFactor, pbr.roughnessFactor) == (0.0, 1.0)
    assert pbr.baseColorFactor == [1.0, 1.0, 1.0, 1.0]       # no base colour given: white, glTF's default
    mesh = read_gltf(path)
    assert not [w for w in mesh.material.warnings if "metal-roughness" in w]
    write_gltf(d20(), path, base_color=(0.5, 0.25, 1.0))          # sRGB, as a scene gives it
    factor = pygltflib.GLTF2().load(str(path)).materials[0].pbrMetallicRoughness.baseColorFactor
    np.testing.assert_allclose(factor, [0.21404, 0.05087, 1.0, 1.0], atol=1e-5)     # glTF's factor is linear
    np.testing.assert_allclose(read_gltf(path).material.base_color, (0.5, 0.25, 1.0), atol=1e-9)


def test_sidecar_json_keeps_finite_numbers_and_spells_the_others():
    import json

    from vkd20.atomic import json_text

    back = json.loads(json_text({"a": 1.5, "b": [float("inf"), -float("inf"), float("nan"), 0.0, -2.0], "c": 3}))
    assert back == {"a": 1.5, "b": ["inf", "-inf", "nan", 0.0, -2.0], "c": 3}
    # a sidecar reads top-down in the order it was built (what was asked, what ran, what it cost), two
    # spaces per level, one trailing newline
    assert json_text({"scene": {"z": 1}, "a": 2}) == '{\n  "scene": {\n    "z": 1\n  },\n  "a": 2\n}\n'


def test_remove_quietly_ignores_a_missing_file(tmp_path):
    from vkd20.atomic import remove_quietly

    remove_quietly(tmp_path / "never-was")          # no error
    (tmp_path / "f").write_bytes(b"x")
    remove_quietly(tmp_path / "f")
    assert not (tmp_path / "f").exists()


def test_output_kind_names_the_format_by_suffix_in_any_case(tmp_path):
    from vkd20.output.images import output_kind

    assert output_kind(tmp_path / "d20.png") == "png" and output_kind(tmp_path / "D20.PNG") == "png"
    assert output_kind(tmp_path / "d20.npy") == "npy"


def test_what_a_gltf_asks_for_and_is_not_drawn_is_one_warning_each(tmp_path):
    """The file's cameras and animations, an alphaMode that is not glTF's: never silence (issue 35); doubleSided,
    emissiveFactor x KHR_materials_emissive_strength, MASK's cutoff, BLEND and COLOR_0 are read into the material
    (drawn), with no warning."""
    import pygltflib

    path = tmp_path / "d20.gltf"
    write_gltf(d20(), path)
    g = pygltflib.GLTF2().load(str(path))
    for prim in g.meshes[0].primitives:
        prim.attributes.COLOR_0 = prim.attributes.NORMAL          # a VEC3 float accessor, as COLOR_0 may be
    g.materials[0].doubleSided = True
    g.materials[0].emissiveFactor = [1.0, 0.5, 0.0]
    g.materials[0].extensions = {"KHR_materials_emissive_strength": {"emissiveStrength": 3.0}}
    g.extensionsUsed = ["KHR_materials_emissive_strength"]
    g.materials[0].alphaMode, g.materials[0].alphaCutoff = "MASK", 0.25
    g.cameras = [pygltflib.Camera(type="perspective", perspective=pygltflib.Perspective(yfov=0.8, znear=0.1))]
    g.nodes.append(pygltflib.Node(camera=0, name="eye", translation=[0.0, 0.0, 4.0]))
    g.scenes[0].nodes.append(len(g.nodes) - 1)
    g.accessors.append(pygltflib.Accessor(bufferView=0, componentType=5126, count=3, type="SCALAR"))   # key times
    g.animations = [pygltflib.Animation(
        channels=[pygltflib.AnimationChannel(sampler=0, target=pygltflib.AnimationChannelTarget(
            node=len(g.nodes) - 1, path="translation"))],
        samplers=[pygltflib.AnimationSampler(input=len(g.accessors) - 1, output=0)])]
    g.save(str(path))
    material = read_gltf(path).material
    assert material.double_sided and material.emissive == (3.0, 1.5, 0.0) and material.alpha_cutoff == 0.25
    assert material.vertex_colors
    warnings = material.warnings
    assert not [w for w in warnings if any(k in w for k in ("doubleSided", "emissive", "alphaMode", "extension",
                                                            "COLOR_0"))]
    for what in ("the file has 1 camera(s) ('eye'): camera.gltf = INDEX or NAME picks one", "1 animation(s)"):
        assert len([w for w in warnings if what in w]) == 1, (what, warnings)
    g.materials[0].alphaMode = "BLEND"
    g.save(str(path))
    blend = read_gltf(path).material
    assert blend.alpha_blend and not [w for w in blend.warnings if "alphaMode" in w]
    g.materials[0].alphaMode = "ADDITIVE"          # not glTF's: one warning, drawn opaque
    g.save(str(path))
    assert len([w for w in read_gltf(path).material.warnings if "'ADDITIVE' is not a glTF alphaMode" in w]) == 1
    write_gltf(d20(), path)                                       # none of them: none of those warnings
    plain = read_gltf(path).material
    assert plain.emissive is None and plain.alpha_cutoff is None and not plain.double_sided
    assert not plain.vertex_colors
    assert not [w for w in plain.warnings if any(k in w for k in ("COLOR_0", "alphaMode", "camera", "animation"))]

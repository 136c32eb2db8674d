"""Issue 36: a test for each single-point bug a hand-mutation audit found passing the whole suite (each named
here by the bug it catches), and for the two caught only by luck. Each asserts the right answer from first
principles: the nearest point of an edge's level, the crease's half angle, glTF's T R S and its minFilter
codes, the handedness a mirror flips, the material `usemtl` names, an animation's loop and frame time, the
bilinear weights at texel centres and midpoints, one disk-cache entry per texture variant."""

from __future__ import annotations

import base64
import math

import numpy as np
import pytest
from PIL import Image

from vkd20.gltf import MIN_FILTER, read_gltf, write_gltf
from vkd20.loaders import read_mesh
from vkd20.mesh import d20, grid, grid_layout
from vkd20.normals import face_normals, smooth_normals, vertex_tangents
from vkd20.reliefmesh import bilinear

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
    assert (s["filter"], s["mipmap"]) == GL_MIN_FILTERS[code]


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
    from vkd20 import derived, diskcache
    from vkd20.effects import registry
    from vkd20.scene import load_scene, with_overrides

    cache = diskcache.DiskCache(tmp_path)
    effect = registry()["pixelrelief"]
    a = load_scene("full")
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
    with pytest.raises(UserError, match=rf"{obj.name}:{len(extra) + 4}: bad OBJ line .*index out of range"):
        read_mesh(obj)

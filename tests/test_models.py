"""Issue 21: a user's own model. Smooth normals (angle-weighted, with a crease angle) or the file's own,
per-vertex tangents in the MikkTSpace convention, MTL materials, glTF 2.0 with node transforms, materials
and samplers; each checked by what it is meant to show (vkd20/assets/samples.py), not by goldens."""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from tests.oracle import interior, pixel_rays, raycast
from vkd20.assets import samples
from vkd20.errors import UserError
from vkd20.model.gltf import read_gltf, write_gltf
from vkd20.model.loaders import read_mesh
from vkd20.model.mesh import Mesh, d20, refine
from vkd20.model.normals import shading_normals, smooth_normals, vertex_tangents
from vkd20.model.obj import read_obj, write_obj
from vkd20.model.tangents import tangent_frames
from vkd20.resources import DATA_DIR
from vkd20.scene.schema import load_scene, scene_from_dict, with_overrides

SMALL = {"size": [96, 96], "samples": 1}


def _front(mesh_path: Path, **extra) -> dict:
    """A scene looking at a unit-sized model from +Z."""
    return {"mesh": str(mesh_path), **SMALL, "camera": {"eye": [0.0, 0.0, 3.2], "target": [0.0, 0.0, 0.0]},
            **extra}


# ---- normals ----------------------------------------------------------------------------------------
def test_the_d20_stays_faceted_and_exact():
    m = d20()
    out = shading_normals(m, "auto", 30.0)
    assert np.array_equal(out.normals, m.normals)                 # 41.8 degrees between faces > 30
    smooth = shading_normals(m, "smooth", 80.0).normals
    assert np.allclose(np.linalg.norm(smooth, axis=1), 1)
    # with a crease above 70.5 degrees (the five faces around a vertex differ by 41.8 or 70.5) every corner
    # is the mean of its five faces: the direction to the vertex
    assert np.allclose(smooth, m.positions / np.linalg.norm(m.positions, axis=1, keepdims=True), atol=1e-9)


def test_smooth_normals_are_angle_weighted_and_respect_the_crease():
    # a corner shared by a face of angle 90 degrees and two of 45 (normals +z, +x, +x): weights 90, 45, 45
    p = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0],           # +z, angle 90 at the origin
                  [0, 0, 0], [0, 1, 0], [0, 1, 1],           # +x (x = 0 plane), angle 45
                  [0, 0, 0], [0, 1, 1], [0, 0, 1]], float)   # +x, angle 45
    faces = np.repeat(np.array([[0, 0, 1], [-1, 0, 0], [-1, 0, 0]], float), 3, axis=0)
    n = smooth_normals(p, faces, 100.0)
    want = np.array([-np.pi / 4 - np.pi / 4, 0, np.pi / 2])
    assert np.allclose(n[0], want / np.linalg.norm(want))
    sharp = smooth_normals(p, faces, 30.0)
    assert np.array_equal(sharp[0], faces[0]) and np.allclose(sharp[3], faces[3])


def test_a_sphere_without_vn_renders_smooth_and_flat_on_request(render, tmp_path):
    path = tmp_path / "sphere.obj"
    write_obj(samples.sphere(12, 24), path, normals=False)
    views = {mode: render(_front(path, effects=[], view="normal", normals=mode)).image for mode in ("auto", "flat")}
    for mode, img in views.items():
        inside = img[..., 3] > 0.5
        both = inside[:, 1:] & inside[:, :-1]
        same = (np.abs(img[:, 1:, :3] - img[:, :-1, :3]).max(axis=2) < 1e-6)[both].mean()
        # flat: neighbours inside one face have the same normal; smooth: it varies from pixel to pixel
        assert (same < 0.05) if mode == "auto" else (same > 0.5), (mode, same)


def test_the_files_own_vn_are_the_ones_used(render, tmp_path):
    m = samples.sphere(8, 16)
    tilted = np.tile([0.6, 0.0, 0.8], (len(m.positions), 1))        # no computed normal is this everywhere
    path = tmp_path / "vn.obj"
    write_obj(Mesh(m.positions, tilted, m.uvs, m.face_names), path)
    got = read_obj(path)
    assert got.file_normals and np.allclose(got.normals, tilted)
    img = render(_front(path, effects=[], view="normal")).image
    inside = img[..., 3] > 0.5
    assert np.allclose(img[inside][:, :3], [0.8, 0.5, 0.9], atol=2e-3)
    with pytest.raises(UserError, match="no normals of its own"):
        shading_normals(read_obj(_written(tmp_path, m, normals=False)), "file", 30.0)


def _written(folder: Path, mesh: Mesh, **kw) -> Path:
    path = folder / "m.obj"
    write_obj(mesh, path, **kw)
    return path


def test_refinement_interpolates_smooth_normals_canonically():
    m = shading_normals(samples.sphere(6, 12), "smooth", 60.0)      # its faces meet at about 30 degrees
    r = refine(m, 4)
    assert np.allclose(np.linalg.norm(r.normals, axis=1), 1)
    # every corner at the same position has the same normal, bit for bit: displacement cannot crack
    _, group = np.unique(r.positions, axis=0, return_inverse=True)
    group = group.ravel()
    for g in np.unique(group)[:400]:
        rows = r.normals[group == g]
        assert (rows == rows[0]).all()
    assert np.array_equal(refine(d20(), 4).normals, np.repeat(d20().normals[0::3], 48, axis=0))


def test_smooth_displacement_is_crack_free(render, tmp_path):
    grey = tmp_path / "grey.png"
    from PIL import Image

    Image.fromarray(np.full((64, 64), 40000, np.uint16)).save(grey)
    path = _written(tmp_path, samples.sphere(10, 20), normals=False)
    res = render(_front(path, effects=["displacement"], view="normal", **{
        "displacement": {"scale": 0.05, "subdivide": 2, "draw": "tessellated"},
        "textures": {"displacement": str(grey)}}))
    covered = res.image[..., 3] > 0.5
    ys, xs = np.nonzero(covered)
    c, r = np.array([ys.mean(), xs.mean()]), (ys.max() - ys.min()) / 2
    yy, xx = np.mgrid[:covered.shape[0], :covered.shape[1]]
    well_inside = np.hypot(yy - c[0], xx - c[1]) < r - 2
    assert covered[well_inside].all(), f"{(~covered[well_inside]).sum()} holes"


# ---- tangents ---------------------------------------------------------------------------------------
def test_vertex_tangents_equal_the_per_face_frames_on_a_flat_mesh():
    m = d20()
    per_face = np.repeat(tangent_frames(m.positions.reshape(-1, 3, 3), m.uvs.reshape(-1, 3, 2), m.normals[0::3]),
                         3, axis=0)
    np.testing.assert_allclose(vertex_tangents(m.positions, m.normals, m.uvs), per_face, atol=1e-9)


def test_mirrored_uvs_get_the_opposite_handedness_and_the_same_bump(render, tmp_path):
    m = samples.mirror_quads()
    t = vertex_tangents(m.positions, m.normals, m.uvs)
    assert (t[:6, 3] == -1).all() and (t[6:, 3] == 1).all()
    assert np.allclose(t[:6, :3], [-1, 0, 0]) and np.allclose(t[6:, :3], [1, 0, 0])
    samples.dome_normal_map(tmp_path / "dome.png")
    path = tmp_path / "mirror.gltf"
    write_gltf(m, path, normal=tmp_path / "dome.png")
    img = render({"mesh": str(path), "size": [128, 64], "samples": 1, "effects": ["normalmap"], "view": "normal",
                  "camera": {"eye": [0.0, 0.0, 2.2], "fov_y": 40.0}}).image
    n = img[..., :3] * 2 - 1
    mirrored = n[:, ::-1] * [-1, 1, 1]                    # the left half, reflected in x = 0
    inside = (img[..., 3] > 0.5) & (img[:, ::-1, 3] > 0.5)
    assert np.abs(n - mirrored)[inside].max() < 0.03      # a bump on both halves, not a bump and a dent
    right = n[:, 64:][inside[:, 64:]]
    assert right[:, 0].max() > 0.15 and right[:, 0].min() < -0.15   # the dome tilts both ways on each half


# ---- MTL ----------------------------------------------------------------------------------------------
def _mtl_die(folder: Path, mtl: str | None, texture: bool = True) -> Path:
    if texture:
        samples.quadrant_texture(folder / "four.png")
    path = folder / "die.obj"
    write_obj(d20(), path, mtllib="die.mtl")
    if mtl is not None:
        (folder / "die.mtl").write_text(mtl)
    return path


def test_the_mtl_texture_and_colour_are_used_unless_the_scene_names_its_own(renderer, tmp_path):
    path = _mtl_die(tmp_path, "newmtl die\nKd 0.5 0.25 1\nmap_Kd -bm 1 four.png\n")
    scene = scene_from_dict({"mesh": str(path), "effects": ["texture"], **SMALL})
    side = renderer.render(scene).sidecar
    assert side["scene"]["textures"]["albedo"] == str(tmp_path / "four.png")
    assert side["scene"]["material"]["base_color"] == [0.5, 0.25, 1.0]
    own = renderer.render(with_overrides(scene, textures={"albedo": "numberline_df_inv.png"})).sidecar
    assert own["scene"]["textures"]["albedo"] == "numberline_df_inv.png"


@pytest.mark.parametrize("mtl,warning", [(None, "No such file"), ("newmtl die\nmap_Kd gone.png\n", "is missing")])
def test_a_missing_mtl_or_texture_is_a_warning(renderer, tmp_path, mtl, warning):
    path = _mtl_die(tmp_path, mtl, texture=False)
    res = renderer.render(scene_from_dict({"mesh": str(path), "effects": ["texture"], **SMALL}))
    assert any(warning in w for w in res.sidecar["warnings"]), res.sidecar["warnings"]
    assert res.sidecar["scene"]["textures"]["albedo"] == load_scene("full").textures.albedo


# ---- glTF ---------------------------------------------------------------------------------------------
@pytest.mark.parametrize("suffix", [".gltf", ".glb"])
def test_the_d20_as_gltf_renders_like_the_lab_texture_preset(renderer, tmp_path, suffix):
    lab = load_scene("lab3-1-texture")
    atlas = Path(lab.resolve(lab.textures.albedo))
    shutil.copy(atlas, tmp_path / atlas.name)
    path = tmp_path / f"d20{suffix}"
    write_gltf(d20(), path, albedo=tmp_path / atlas.name)
    got = read_gltf(path)
    assert np.allclose(got.world_positions(), d20().positions, atol=1e-6) and got.file_normals
    want = renderer.render(with_overrides(lab, size=[128, 128]), precision="8bit")
    res = renderer.render(with_overrides(lab, size=[128, 128], mesh=str(path),
                                         textures={"albedo": "numberline_df_inv.png"}), precision="8bit")
    # the scene's own albedo wins; without it the glTF's is used, the same atlas
    assert res.sidecar["scene"]["textures"]["albedo"] == "numberline_df_inv.png"
    res = renderer.render(with_overrides(lab, size=[128, 128], mesh=str(path)), precision="8bit")
    diff = np.abs(res.rgba8.astype(int) - want.rgba8.astype(int)).mean() / 255
    assert diff < 0.01, diff


def test_gltf_texture_coordinates_start_at_the_images_top_left(render, tmp_path):
    samples.quadrant_texture(tmp_path / "four.png")
    path = tmp_path / "quad.gltf"
    write_gltf(samples.orientation_quad(), path, albedo=tmp_path / "four.png")
    img = render({"mesh": str(path), **SMALL, "effects": ["texture"], "view": "albedo",
                  "camera": {"eye": [0.0, 0.0, 3.0], "fov_y": 45.0}}, precision="8bit").rgba8
    for name, (y, x) in {"top left": (30, 30), "top right": (30, 66), "bottom left": (66, 30),
                         "bottom right": (66, 66)}.items():
        assert np.abs(img[y, x, :3].astype(int) - samples.QUADRANTS[name]).max() <= 3, name


def test_a_mirroring_node_transform_keeps_the_die_outward(render, tmp_path):
    lab = load_scene("lab3-1-texture")
    plain, mirrored = tmp_path / "plain.gltf", tmp_path / "mirrored.gltf"
    write_gltf(d20(), plain)
    write_gltf(d20(), mirrored, node={"scale": [-1.0, 1.0, 1.0]})
    cam = {"eye": [0.0, 0.4, 3.6], "target": [0.0, 0.0, 0.0]}
    a = render(with_overrides(lab, mesh=str(plain), view="albedo", camera=cam, **SMALL)).image
    b = render(with_overrides(lab, mesh=str(mirrored), view="albedo", camera=cam, **SMALL)).image
    assert (a[..., 3] > 0.5).sum() > 2000
    # culling keeps the front faces of the mirror image: the same picture, reflected
    assert np.abs(a[:, ::-1] - b)[..., 3].mean() < 0.01 and np.abs(a[:, ::-1] - b)[..., :3].mean() < 0.02


def test_gltf_samplers_and_unsupported_features_are_said(renderer, tmp_path):
    samples.quadrant_texture(tmp_path / "four.png")
    path = tmp_path / "quad.gltf"
    write_gltf(samples.orientation_quad(), path, albedo=tmp_path / "four.png",
               sampler={"wrapS": 33648, "wrapT": 33648, "magFilter": 9728, "minFilter": 9728})
    res = renderer.render(scene_from_dict({"mesh": str(path), "effects": ["texture"], **SMALL}))
    s = res.sidecar["scene"]["sampler"]
    assert (s["wrap"], s["filter"], s["mipmap"]) == ("mirror", "nearest", "none")
    text = path.read_text().replace('"asset"', '"extensionsUsed": ["KHR_materials_sheen"], "asset"', 1)
    path.write_text(text)
    res = renderer.render(scene_from_dict({"mesh": str(path), "effects": ["texture"], **SMALL}))
    assert sum("extensionsUsed" in w and "KHR_materials_sheen" in w for w in res.sidecar["warnings"]) == 1


@pytest.mark.parametrize("content,message", [(b"not json", "not a glTF 2.0 file"),
                                             (b'{"asset": {"version": "2.0"}}', "no triangle primitives")])
def test_bad_gltf_files_are_one_line_errors(tmp_path, content, message):
    path = tmp_path / "bad.gltf"
    path.write_bytes(content)
    with pytest.raises(UserError, match=message):
        read_mesh(path)
    with pytest.raises(UserError, match="unknown format"):
        read_mesh(tmp_path / "model.fbx")


def test_the_patch_budget_says_how_to_leave_displacement_out(tmp_path):
    from vkd20.frame.description import FramePlanner

    path = _written(tmp_path, samples.sphere(40, 80))
    with pytest.raises(UserError, match="--effects texture,envmap"):
        FramePlanner().prepare(scene_from_dict({"mesh": str(path), "effects": ["texture", "envmap", "displacement"]}),
                               max_level=64.0)


def test_gl_twin_reads_the_same_gltf(tmp_path):
    pytest.importorskip("moderngl")
    from vkd20.gl.renderer import GLRenderer

    path = tmp_path / "d20.glb"
    write_gltf(d20(), path)
    try:
        gl = GLRenderer()
    except UserError as exc:
        pytest.skip(str(exc))
    try:
        res = gl.render(scene_from_dict({"mesh": str(path), "effects": ["texture"], **SMALL}))
    finally:
        gl.close()
    o, d = pixel_rays(res.sidecar)
    hit = raycast(d20().positions, o, d)
    ok = interior(hit["face"], 1)
    assert ((res.image[..., 3] > 0.5) == (hit["face"] >= 0))[ok].all()


def test_data_dir_has_the_lab_atlas():
    assert (DATA_DIR / "numberline_df_inv.png").is_file()


def test_export_mesh_writes_gltf_with_the_atlas(tmp_path, capsys):
    """The die as .glb embeds the atlas (the file alone, moved anywhere, has it) and as .gltf too (a data URI:
    the packaged atlas does not lie beside it); a wrong suffix is refused."""
    from tests.test_cli import run_cli

    atlas = (DATA_DIR / load_scene("full").textures.albedo).read_bytes()
    for name in ("die.glb", "die.gltf"):
        out = tmp_path / name
        code, _, err = run_cli(capsys, "export-mesh", "-o", str(out))
        assert code == 0, err
        moved = tmp_path / "elsewhere" / name
        moved.parent.mkdir(exist_ok=True)
        out.replace(moved)
        m = read_gltf(moved)
        assert m.face_count == 20 and m.material.albedo.read_bytes() == atlas
    code, _, err = run_cli(capsys, "export-mesh", "-o", str(tmp_path / "die.fbx"))
    assert code == 2 and "the format follows the suffix" in err


def test_export_mesh_converts_a_users_model_and_renders_the_same(tmp_path, capsys, renderer):
    """export-mesh --mesh: a vendored Khronos model through vkd20 to a self-contained .glb, moved away from
    everything, renders the same image in its own scene; a .gltf beside its image references it by name."""
    import pygltflib

    from tests.conftest import assert_images_close
    from tests.test_cli import run_cli
    source = Path(__file__).resolve().parent / "models" / "BoxTextured.glb"
    out = tmp_path / "box.glb"
    code, _, err = run_cli(capsys, "export-mesh", "--mesh", str(source), "-o", str(out))
    assert code == 0, err
    moved = tmp_path / "away" / "box.glb"
    moved.parent.mkdir()
    out.replace(moved)
    g = pygltflib.GLTF2().load(str(moved))
    assert [im.uri for im in g.images] == [None] and g.images[0].bufferView is not None     # embedded
    images = []
    for path in (source, moved):
        res = renderer.render(with_overrides(load_scene("model"), mesh=str(path), size=[96, 96]), precision="8bit")
        assert "texture" in res.sidecar["effects"]
        images.append(res.rgba8[..., :3].astype(np.float64))
    assert_images_close("export-box", images[1], images[0], atol=3, max_outliers=0.002)
    assert images[0].std() > 5                                            # a textured box, not a blank frame
    beside = tmp_path / "beside"
    beside.mkdir()
    (beside / "tex.png").write_bytes(read_gltf(source).material.albedo.read_bytes())
    write_gltf(read_gltf(source), beside / "box.gltf", albedo=beside / "tex.png")
    assert pygltflib.GLTF2().load(str(beside / "box.gltf")).images[0].uri == "tex.png"
    code, _, err = run_cli(capsys, "export-mesh", "--mesh", str(tmp_path / "none.glb"), "-o", str(out))
    assert code == 2 and "no such file" in err


def test_gltf_normal_texture_scale_is_applied(renderer, tmp_path):
    samples.dome_normal_map(tmp_path / "dome.png")
    tilt = {}
    for scale in (0.0, 1.0, 2.0):
        path = tmp_path / f"quads-{scale:g}.gltf"
        write_gltf(samples.mirror_quads(), path, normal=tmp_path / "dome.png", normal_scale=scale)
        res = renderer.render(scene_from_dict({"mesh": str(path), "size": [128, 64], "samples": 1,
                                               "effects": ["normalmap"], "view": "normal",
                                               "camera": {"eye": [0.0, 0.0, 2.2], "fov_y": 40.0}}))
        assert res.sidecar["scene"]["material"]["normal_scale"] == scale
        img = res.image
        n = img[..., :3][img[..., 3] > 0.5] * 2 - 1
        tilt[scale] = np.abs(n[:, 0]).max()
    assert tilt[0.0] < 1e-3 < tilt[1.0] < tilt[2.0]            # 0: the flat quad; 2: twice the slope


def test_gltf_node_translation_rotation_and_scale_compose(tmp_path):
    """T R S of a node (glTF's order), in float64: a quarter turn about +y maps +x to -z."""
    path = tmp_path / "turned.gltf"
    half = np.sqrt(0.5)
    write_gltf(d20(), path, node={"translation": [5.0, 0.0, 0.0], "rotation": [0.0, half, 0.0, half],
                                  "scale": [2.0, 2.0, 2.0]})
    p = d20().positions
    want = np.stack([2 * p[:, 2], 2 * p[:, 1], -2 * p[:, 0]], axis=1) + [5.0, 0.0, 0.0]
    np.testing.assert_allclose(read_gltf(path).world_positions(), want, atol=1e-6)


def _checker_quad(tmp_path, sampler: dict | None, repeats: float = 1.0, texels: int = 1) -> Path:
    """A face-on quad with a 4x4 black-and-white checker (each cell `texels` texels), its uvs 0..repeats."""
    img = (((np.indices((4 * texels, 4 * texels)) // texels).sum(0) % 2) * 255).astype(np.uint8)
    Image.fromarray(np.repeat(img[..., None], 3, axis=2)).save(tmp_path / "checker.png")
    quad = samples.orientation_quad()
    quad.uvs = quad.uvs * repeats
    path = tmp_path / "checker.gltf"
    write_gltf(quad, path, albedo=tmp_path / "checker.png", sampler=sampler, metallic=0.0, roughness=1.0)
    return path


def _face_on(renderer, path: Path) -> np.ndarray:
    """The quad's middle in a 64x64 view of its albedo (the sampled texture itself), 8-bit."""
    scene = scene_from_dict({"mesh": str(path), "effects": ["texture"], "size": [64, 64], "samples": 1,
                             "view": "albedo", "camera": {"eye": [0, 0, 2.2], "fov_y": 40.0}})
    return renderer.render(scene, precision="8bit").rgba8[..., :3].astype(np.float64)[12:52, 12:52].mean(-1)


def test_a_magnified_texture_is_filtered_by_its_mag_filter_not_its_min_filter(renderer, tmp_path):
    """Duck.glb's eye: magFilter LINEAR with minFilter NEAREST_MIPMAP_LINEAR was magnified with nearest texels
    (the min filter was used for both). A 4x4 checker filling the view: bilinear magnification puts at least a
    quarter of the pixels between the two colours; nearest puts almost none there."""
    linear = _face_on(renderer, _checker_quad(tmp_path, {"magFilter": 9729, "minFilter": 9986}))
    lo, hi = np.percentile(linear, 2), np.percentile(linear, 98)
    between = ((linear > lo + 0.1 * (hi - lo)) & (linear < hi - 0.1 * (hi - lo))).mean()
    assert between >= 0.25, between
    nearest = _face_on(renderer, _checker_quad(tmp_path, {"magFilter": 9728, "minFilter": 9987}))
    lo, hi = np.percentile(nearest, 2), np.percentile(nearest, 98)
    assert ((nearest > lo + 0.1 * (hi - lo)) & (nearest < hi - 0.1 * (hi - lo))).mean() < 0.1


def test_a_texture_without_a_sampler_repeats_and_wraps_follow_each_axis(renderer, tmp_path):
    """glTF's default sampler wraps REPEAT (the scene's clamp drew the edge texel instead); wrapS and wrapT are
    each axis's own."""
    img = _face_on(renderer, _checker_quad(tmp_path, None, repeats=2.0, texels=16))
    half = img.shape[1] // 2
    left, right = img[:, :half], img[:, half:]
    assert np.abs(left - right).mean() < 4 and left.std() > 40       # the checker again, not one smeared texel
    mesh = read_gltf(_checker_quad(tmp_path, {"wrapS": 10497, "wrapT": 33071, "magFilter": 9728}, 2.0, 16))
    assert (mesh.material.sampler["wrap"], mesh.material.sampler["wrap_t"]) == ("repeat", "clamp")
    img = _face_on(renderer, _checker_quad(tmp_path, {"wrapS": 10497, "wrapT": 33071, "magFilter": 9728}, 2.0, 16))
    top, bottom = img[:img.shape[0] // 2], img[img.shape[0] // 2:]       # v > 1 at the top: clamped there
    assert np.abs(top - bottom).mean() > 20 and top.std(axis=0).mean() < 0.5 * bottom.std(axis=0).mean()


def test_a_sampler_key_the_user_names_overrides_the_files_and_a_presets_yields_to_it(renderer, tmp_path, capsys):
    """`--set sampler.filter=linear` wins over a file's magFilter NEAREST although linear is the default (the
    file used to win: only keys that differ from the defaults counted as the user's); the model preset's own
    trilinear mipmap yields to a file whose minFilter has no mips."""
    import json

    from vkd20.cli import main

    path = _checker_quad(tmp_path, {"magFilter": 9728, "minFilter": 9729})
    for extra, want in (([], ("nearest", "none")), (["--set", "sampler.filter=linear"], ("linear", "none")),
                        (["--set", "sampler.mipmap=linear"], ("nearest", "linear"))):
        out = tmp_path / "s.png"
        assert main(["render", str(path), "--size", "16x16", "--samples", "1", "-o", str(out), *extra]) == 0
        sampler = json.loads(out.with_name("s.png.json").read_text())["scene"]["sampler"]
        assert (sampler["filter"], sampler["mipmap"]) == want, (extra, sampler)
    capsys.readouterr()
    scene = load_scene("model")
    assert scene.given == frozenset()                           # a preset names nothing of the user's
    assert "sampler.filter" in with_overrides(scene, sampler={"filter": "linear"}).given


def test_a_scene_built_in_python_keeps_the_sampler_it_sets(renderer, tmp_path):
    """Scene(...) made directly names no keys; what it sets to other than the defaults counts as the user's,
    so a file's sampler does not replace it."""
    import dataclasses

    from vkd20.scene.schema import SamplerOptions, Scene

    path = _checker_quad(tmp_path, {"magFilter": 9729, "minFilter": 9729})
    scene = dataclasses.replace(Scene(), mesh=str(path), effects=("texture",), background=(0.0, 0.0, 0.0),
                                size=(16, 16), samples=1,
                                sampler=SamplerOptions(filter="nearest"))
    res = renderer.render(scene)
    assert res.sidecar["scene"]["sampler"]["filter"] == "nearest"
    assert res.sidecar["scene"]["sampler"]["wrap"] == "repeat"            # (what it left alone: the file's)


def test_each_texture_is_sampled_by_its_own_sampler(renderer, tmp_path):
    """glTF gives every texture its own sampler: the emissive checker's NEAREST is kept beside the base colour's
    LINEAR (every map used to take the base colour texture's). A black, emissive quad face-on: its pixels are the
    emissive texture magnified, hard-edged with its own sampler, a quarter or more between with the albedo's."""
    import json

    def quad(emissive_sampler: dict) -> Path:
        path = _checker_quad(tmp_path, {"magFilter": 9729, "minFilter": 9729})
        g = json.loads(path.read_text())
        g["samplers"].append(emissive_sampler)
        g["textures"].append({"source": 0, "sampler": 1})
        g["materials"][0]["pbrMetallicRoughness"]["baseColorFactor"] = [0.0, 0.0, 0.0, 1.0]
        g["materials"][0]["emissiveTexture"] = {"index": len(g["textures"]) - 1}
        g["materials"][0]["emissiveFactor"] = [1.0, 1.0, 1.0]
        path.write_text(json.dumps(g))
        return path

    def between(sampler: dict) -> float:
        scene = with_overrides(load_scene("model"), mesh=str(quad(sampler)), size=(64, 64), samples=1,
                               camera={"fit": False, "eye": [0, 0, 2.2], "target": [0, 0, 0], "fov_y": 40.0})
        img = renderer.render(scene, precision="8bit").rgba8[..., :3].astype(np.float64)[12:52, 12:52].mean(-1)
        lo, hi = np.percentile(img, 2), np.percentile(img, 98)
        assert hi - lo > 100, (lo, hi)                     # the checker, its light over the faint reflection
        return float(((img > lo + 0.1 * (hi - lo)) & (img < hi - 0.1 * (hi - lo))).mean())

    mesh = read_gltf(quad({"magFilter": 9728, "minFilter": 9728}))
    assert mesh.material.sampler["filter"] == "linear" and mesh.material.map_samplers["emission"]["filter"] == "nearest"
    assert between({"magFilter": 9728, "minFilter": 9728}) < 0.1
    assert between({"magFilter": 9729, "minFilter": 9729}) >= 0.25

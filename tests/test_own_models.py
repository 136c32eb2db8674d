"""Issue 35: a user's model gets its own scene (vkd20/scene/framing.py): the effects its materials call for, nothing
of the die's, and a camera that frames it wherever it is and whatever its size."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from vkd20.cli import main
from vkd20.model.loaders import read_mesh
from vkd20.model.materials import MeshMaterial, map_file, read_obj_materials
from vkd20.model.mesh import Mesh
from vkd20.model.obj import write_obj
from vkd20.scene.camera import orbit_eye
from vkd20.scene.framing import auto_effects
from vkd20.scene.schema import load_scene, with_overrides

MODELS = Path(__file__).resolve().parent / "models"


def _render_cli(capsys, *argv: str) -> tuple[int, str]:
    code = main(list(argv))
    _, err = capsys.readouterr()
    return code, err


def _coverage(img: np.ndarray, background) -> np.ndarray:
    return np.abs(img[..., :3].astype(np.float64) - np.asarray(background, np.float64)[:3]).sum(-1) > 3


def _fill(mask: np.ndarray) -> float:
    """The model's extent over the image's shorter side (the larger of its width and height)."""
    rows, cols = np.flatnonzero(mask.any(1)), np.flatnonzero(mask.any(0))
    return max(rows[-1] - rows[0] + 1, cols[-1] - cols[0] + 1) / min(mask.shape)


@pytest.mark.parametrize("name", ["BoxTextured.glb", "CesiumMilkTruck.glb", "AlphaBlendModeTest.glb",
                                  "BoxVertexColors.gltf"])
def test_render_model_frames_it_in_its_own_scene(tmp_path, capsys, name):
    """Every vendored model: `vkd20 render MODEL` exits 0, its own textures, glTF's BRDF, framed to 40-95% of
    the image's shorter side."""
    out = tmp_path / "m.png"
    code, err = _render_cli(capsys, "render", str(MODELS / name), "--size", "128x128", "-o", str(out))
    assert code == 0, err
    img = np.asarray(Image.open(out).convert("RGB"))
    side = json.loads(Path(f"{out}.json").read_text())
    scene = side["scene"]
    assert "pixelrelief" not in scene["effects"] and "displacement" not in scene["effects"]
    assert {"pbr", "ibl"} <= set(scene["effects"])              # glTF's BRDF, the texture where there is one
    assert ("texture" in scene["effects"]) == (name != "BoxVertexColors.gltf")
    if "texture" in scene["effects"]:
        assert "numberline" not in scene["textures"]["albedo"]     # the model's own texture, not the die's atlas
    bg = np.round(np.asarray(load_scene("model").background) * 255)     # (sRGB, as the scene says it)
    mask = _coverage(img, img[0, 0])
    assert np.abs(img[0, 0].astype(float) - bg).max() <= 1
    assert 0.40 <= _fill(mask) <= 0.95, _fill(mask)


def test_render_model_names_its_output_after_the_model(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    code, err = _render_cli(capsys, "render", str(MODELS / "BoxTextured.glb"), "--size", "32x32")
    assert code == 0, err
    assert (tmp_path / "BoxTextured.png").exists() and (tmp_path / "BoxTextured.png.json").exists()
    code, err = _render_cli(capsys, "render", str(MODELS / "BoxTextured.glb"), "--size", "24x24", "--turntable", "2")
    assert code == 0, err               # a turntable too: a second model's must not overwrite the first's
    assert (tmp_path / "BoxTextured.webp").exists() and not (tmp_path / "d20.webp").exists()


def test_set_mesh_without_a_scene_is_the_models_scene_and_a_named_scene_is_kept(tmp_path, capsys):
    for argv, effects in ((["--set", f"mesh={MODELS / 'BoxTextured.glb'}"], ["texture", "pbr", "ibl"]),
                          (["--scene", "full", "--set", f"mesh={MODELS / 'BoxTextured.glb'}"], None)):
        out = tmp_path / "o.png"
        code, err = _render_cli(capsys, "render", *argv, "--size", "32x32", "-o", str(out))
        if effects is None:        # the die's scene, asked for by name: its relief on the box, as before
            side = json.loads(Path(f"{out}.json").read_text())
            assert "pixelrelief" in side["scene"]["effects"]
        else:
            assert code == 0, err
            assert json.loads(Path(f"{out}.json").read_text())["scene"]["effects"] == effects


def test_the_die_keeps_its_scene(tmp_path, capsys):
    out = tmp_path / "d.png"
    code, err = _render_cli(capsys, "render", "--size", "32x32", "-o", str(out))
    assert code == 0, err
    assert json.loads(Path(f"{out}.json").read_text())["scene"]["effects"] == list(load_scene("full").effects)


def _moved(mesh: Mesh, scale: float, offset) -> Mesh:
    p = mesh.world_positions() * scale + np.asarray(offset, np.float64)
    return Mesh(p, mesh.normals, mesh.uvs, mesh.face_names)


def test_the_fitted_frame_does_not_depend_on_where_the_model_is_or_its_size(renderer, tmp_path):
    """The same asymmetric model at its place, 1000x larger far from the origin, and 1e-3x smaller: the
    fitted camera sees the same pixels (an orbit and a turntable frame too)."""
    box = read_mesh(MODELS / "CesiumMilkTruck.glb")
    images = {}
    for label, scale, offset in (("as is", 1.0, (0, 0, 0)), ("big, far", 1000.0, (5e4, -2e4, 3e4)),
                                 ("small", 1e-3, (0.2, 0.1, -0.3))):
        path = tmp_path / f"{label.replace(', ', '-')}.obj"
        write_obj(_moved(box, scale, offset), path)
        scene = with_overrides(load_scene("model"), mesh=str(path), size=[96, 96])
        for cam in ("fitted", "orbit"):
            s = scene if cam == "fitted" else with_overrides(scene, camera_eye=(2.0, 1.0, -3.0))
            img = renderer.render(s).image
            assert np.isfinite(img).all()
            images[label, cam] = img
    for cam in ("fitted", "orbit"):
        ref = images["as is", cam]
        for label in ("big, far", "small"):
            diff = np.abs(images[label, cam][..., :3] - ref[..., :3])
            assert (diff > 2 / 255).mean() < 0.002, (label, cam, float(diff.max()))
    assert np.abs(images["as is", "orbit"] - images["as is", "fitted"]).mean() > 0.01


def test_a_turntable_orbits_the_models_centre(renderer, tmp_path):
    from vkd20.scene.motion import turntable

    path = tmp_path / "far.obj"
    write_obj(_moved(read_mesh(MODELS / "BoxTextured.glb"), 40.0, (300.0, 50.0, -80.0)), path)
    scene = with_overrides(load_scene("model"), mesh=str(path), size=[64, 64])
    for frame in turntable(scene, 4):
        img = renderer.render(frame).image
        mask = _coverage(np.round(img * 255), np.round(img[0, 0] * 255))
        rows, cols = np.flatnonzero(mask.any(1)), np.flatnonzero(mask.any(0))
        centre = ((rows[0] + rows[-1]) / 2, (cols[0] + cols[-1]) / 2)
        assert abs(centre[0] - 31.5) < 8 and abs(centre[1] - 31.5) < 8, centre
        assert 0.4 <= _fill(mask) <= 0.95


def test_a_model_without_a_material_is_drawn_in_its_colour_without_the_dies_textures(renderer, tmp_path):
    path = tmp_path / "plain.obj"
    write_obj(read_mesh(MODELS / "BoxTextured.glb"), path)
    result = renderer.render(with_overrides(load_scene("model"), mesh=str(path), size=[64, 64], view="albedo",
                                             samples=1))
    assert result.sidecar["scene"]["effects"] == []
    img = result.image[..., :3]
    mask = _coverage(np.round(img * 255), np.round(img[0, 0] * 255))
    assert np.allclose(img[mask], 1.0, atol=1e-3)             # the default base colour, white as glTF's


@pytest.mark.parametrize("metallic,roughness,pbr", [
    (0.0, 0.5, True), (1.0, 1.0, True), (1.0, 0.0, True), (None, None, False)])
def test_a_gltf_material_is_shaded_by_gltfs_brdf_in_the_environments_light(metallic, roughness, pbr):
    """Every glTF material is metallic-roughness: pbr and ibl; an MTL's material (no metallic, no roughness) keeps
    the lab's Blinn-Phong; both under the scene's key light (the model preset's: the light is not the
    material's to choose)."""
    got = auto_effects(MeshMaterial("m", metallic=metallic, roughness=roughness))
    assert ("pbr" in got["effects"] and "ibl" in got["effects"]) == pbr
    assert "envmap" not in got["effects"] and "light_intensity" not in got


def test_a_users_own_light_is_kept_in_a_pbr_model_scene(tmp_path):
    from vkd20.frame.description import FramePlanner

    path = MODELS / "BoxTextured.glb"
    planner = FramePlanner()
    (lit,) = planner.frame_scenes(with_overrides(load_scene("model"), mesh=str(path), light={"intensity": 2.0}))
    (keyed,) = planner.frame_scenes(with_overrides(load_scene("model"), mesh=str(path)))
    assert lit.light.intensity == 2.0 and keyed.light.intensity == 0.6          # the preset's key light
    assert lit.effects == keyed.effects == ("texture", "pbr", "ibl")
    import json

    from tests import fuzzing

    own = tmp_path / "lit.gltf"                   # a file with its own KHR_lights_punctual point light
    own.write_text(json.dumps(fuzzing.synthetic_gltf()))
    (by_file,) = planner.frame_scenes(with_overrides(load_scene("model"), mesh=str(own)))
    (both,) = planner.frame_scenes(with_overrides(load_scene("model"), mesh=str(own), light={"intensity": 2.0}))
    assert by_file.light.intensity == 0.0 and both.light.intensity == 2.0


def test_material_textures_choose_the_effects(tmp_path):
    a, n = tmp_path / "a.png", tmp_path / "n.png"
    assert auto_effects(MeshMaterial("m", albedo=a, normal=n, metallic=0.0))["effects"] == ("texture", "normalmap",
                                                                                               "pbr", "ibl")
    assert auto_effects(MeshMaterial("m", albedo=a))["effects"] == ("texture",)        # an MTL's
    assert auto_effects(None)["effects"] == ()


@pytest.mark.parametrize("words,name", [
    (["fuze", "uv.jpg"], "fuze uv.jpg"), (["-o", "0.5", "0.5", "my", "map.png"], "my map.png"),
    (["-s", "2", "-clamp", "on", "tex.png"], "tex.png"), (["-bm", "0.3", "-o", "1", "bump.png"], "bump.png"),
    (["-mm", "0", "1", "-blendu", "off", "a", "b", "c.png"], "a b c.png")])
def test_mtl_map_names_may_hold_spaces_and_follow_options(words, name):
    assert map_file(words) == name


def test_an_obj_whose_map_kd_names_a_file_with_spaces_gets_it(tmp_path):
    Image.new("RGB", (4, 4), (200, 10, 10)).save(tmp_path / "fuze uv.png")
    (tmp_path / "m.mtl").write_text("newmtl skin\nKd 1 1 1\nmap_Kd -o 0 0 fuze uv.png\n")
    obj = tmp_path / "m.obj"
    obj.write_bytes(b"mtllib m.mtl\nusemtl skin\n")
    (material,) = read_obj_materials(obj, obj.read_bytes(), ["skin"]).values()
    assert material.albedo == tmp_path / "fuze uv.png" and not material.warnings


def test_the_gl_twin_draws_a_model_in_its_own_scene_alike(renderer):
    from vkd20.gl.renderer import GLRenderer

    scene = with_overrides(load_scene("model"), mesh=str(MODELS / "CesiumMilkTruck.glb"), size=[96, 96])
    vk_img = renderer.render(scene, precision="8bit").rgba8[..., :3].astype(int)
    with GLRenderer() as gl:
        result = gl.render(scene, precision="8bit")
    gl_img = result.rgba8[..., :3].astype(int)
    assert result.sidecar["scene"]["effects"] == ["texture", "pbr", "ibl"]
    diff = np.abs(vk_img - gl_img)
    assert (diff > 3).mean() < 0.005, float((diff > 3).mean())


# ---- glTF's doubleSided ---------------------------------------------------------------------------------

def _quad_scene(tmp_path, double_sided: bool, eye_z: float):
    """The orientation quad (facing +Z, its four coloured quadrants) as glTF, seen from +Z or -Z with the
    light at the eye."""
    from vkd20.assets import samples
    from vkd20.model.gltf import write_gltf

    samples.quadrant_texture(tmp_path / "four.png")
    path = tmp_path / f"quad-{int(double_sided)}.gltf"
    write_gltf(samples.orientation_quad(), path, albedo=tmp_path / "four.png", double_sided=double_sided)
    # glTF's BRDF under a point light at the eye (no environment: its light differs front and back)
    return with_overrides(load_scene("model"), mesh=str(path), size=[64, 64], samples=1, effects=["texture", "pbr"],
                          camera={"fit": False, "eye": [0.0, 0.0, eye_z], "target": [0.0, 0.0, 0.0], "fov_y": 60.0},
                          light={"position": [0.0, 0.0, 2 * eye_z], "intensity": 3.0}, background=[0.0, 0.0, 0.0])


def test_a_double_sided_material_draws_its_back_face_lit_with_the_normal_reversed(renderer, tmp_path):
    """glTF doubleSided: from behind, the quad is drawn (culled without it), mirrored (its texture seen
    from the back), and as bright as its front seen from the front with the light behind the eye there:
    the back face's normal is reversed, as the Khronos Sample Viewer lights it."""
    single = renderer.render(_quad_scene(tmp_path, False, -3.0), precision="float")
    assert single.image[..., 3].max() == 0                              # back faces culled
    back = renderer.render(_quad_scene(tmp_path, True, -3.0), precision="float")
    assert back.sidecar["scene"]["material"]["double_sided"] is True    # from the file's material
    front = renderer.render(_quad_scene(tmp_path, True, 3.0), precision="float")
    assert np.isfinite(back.image).all() and np.isfinite(front.image).all()
    cover = front.image[..., 3] > 0.5
    assert cover.mean() > 0.2 and np.array_equal(back.image[..., 3] > 0.5, cover[:, ::-1])
    # seen from behind, left and right swap: the back view is the front view mirrored, in colour and light
    np.testing.assert_allclose(back.image[..., :3], front.image[:, ::-1, :3], atol=2e-3)
    assert back.image[..., :3][cover[:, ::-1]].mean() > 0.2             # lit, not the ambient term alone


def test_gl_draws_a_double_sided_back_face_like_vulkan(renderer, tmp_path):
    from vkd20.gl.renderer import GLRenderer

    s = _quad_scene(tmp_path, True, -3.0)
    with GLRenderer() as gl:
        a = gl.render(s, precision="8bit").rgba8.astype(int)
    b = renderer.render(s, precision="8bit").rgba8.astype(int)
    assert (b[..., 3] > 0).mean() > 0.2
    assert np.abs(a - b).max() <= 3


# ---- glTF's emission and alphaMode MASK -----------------------------------------------------------------

def _face_on(path, **material):
    """Face-on, no light at all: neither the scene's nor the environment's."""
    return with_overrides(load_scene("model"), mesh=str(path), size=[64, 64], samples=1, background=[0.0, 0.0, 0.0],
                          camera={"fit": False, "eye": [0.0, 0.0, 3.0], "target": [0.0, 0.0, 0.0], "fov_y": 60.0},
                          light={"intensity": 0.0, "ambient": [0.0, 0.0, 0.0]}, ibl={"intensity": 0.0}, **material)


def test_emission_is_added_after_the_lighting_in_linear_light(renderer, tmp_path):
    """emissiveFactor x KHR_materials_emissive_strength: with no light at all, the quad is its emission,
    exactly, in the float readback (above 1 too); and export-mesh writes it back (strength for > 1)."""
    from vkd20.assets import samples
    from vkd20.model.gltf import read_gltf, write_gltf

    path = tmp_path / "glow.gltf"
    write_gltf(samples.orientation_quad(), path, emissive=(2.0, 1.0, 0.25))
    assert read_gltf(path).material.emissive == (2.0, 1.0, 0.25)         # factor (1, .5, .125) x strength 2
    res = renderer.render(_face_on(path), precision="float")
    cover = res.image[..., 3] > 0.5
    assert np.isfinite(res.image).all() and cover.mean() > 0.3
    np.testing.assert_allclose(res.image[..., :3][cover], np.tile([2.0, 1.0, 0.25], (cover.sum(), 1)), atol=1e-5)
    assert res.sidecar["scene"]["material"]["emissive"] == [2.0, 1.0, 0.25]


def _ramp_quad(tmp_path, cutoff):
    """The quad with an RGBA texture whose alpha runs 0 -> 1 from left to right (u), MASK at `cutoff`."""
    from vkd20.assets import samples
    from vkd20.model.gltf import write_gltf

    n = 64
    rgba = np.full((n, n, 4), 255, np.uint8)
    rgba[..., 3] = np.round(np.linspace(0, 255, n))[None, :]
    Image.fromarray(rgba, "RGBA").save(tmp_path / "ramp.png")
    path = tmp_path / f"mask-{cutoff}.gltf"
    write_gltf(samples.orientation_quad(), path, albedo=tmp_path / "ramp.png", emissive=(1.0, 1.0, 1.0),
               alpha_cutoff=cutoff)
    return path


def test_alpha_mask_draws_only_the_texels_at_or_above_the_cutoff_in_both_apis(renderer, tmp_path):
    """alphaMode MASK: of a quad whose alpha ramps 0 -> 1 left to right, cutoff 0.5 keeps the right half
    (to a column, at 64 pixels), cutoff 0.75 the right quarter; without a cutoff it is all drawn; the GL
    twin covers the same pixels."""
    from vkd20.gl.renderer import GLRenderer

    full = renderer.render(_face_on(_ramp_quad(tmp_path, None)), precision="8bit").rgba8[..., 3] > 0
    cols = np.flatnonzero(full.any(axis=0))
    width = cols[-1] + 1 - cols[0]
    for cutoff in (0.5, 0.75):
        s = _face_on(_ramp_quad(tmp_path, cutoff))
        got = renderer.render(s, precision="8bit").rgba8[..., 3] > 0
        kept = np.flatnonzero(got.any(axis=0))
        assert got[:, kept[0]:].sum() == got.sum() and got.sum() < full.sum()     # one cut, left of it empty
        assert abs((kept[0] - cols[0]) / width - cutoff) <= 1.5 / width, (kept[0], cols[0], width)
        assert np.array_equal(got[:, kept[0] + 1:], full[:, kept[0] + 1:])           # right of it all drawn
        with GLRenderer() as gl:
            other = gl.render(s, precision="8bit").rgba8[..., 3] > 0
        assert np.mean(other != got) < 0.002


# ---- glTF's vertex colours (COLOR_0) --------------------------------------------------------------------

def _append_accessor(g, data: bytes, component_type: int, kind: str, count: int, normalized=None) -> int:
    """An accessor over data appended to a .gltf's one embedded (base64) buffer; its index."""
    import base64

    import pygltflib

    blob = base64.b64decode(g.buffers[0].uri.split(",", 1)[1])
    g.bufferViews.append(pygltflib.BufferView(buffer=0, byteOffset=len(blob), byteLength=len(data)))
    g.accessors.append(pygltflib.Accessor(bufferView=len(g.bufferViews) - 1, componentType=component_type,
                                          count=count, type=kind, normalized=normalized))
    blob += data
    g.buffers[0].uri = "data:application/octet-stream;base64," + base64.b64encode(blob).decode()
    g.buffers[0].byteLength = len(blob)
    return len(g.accessors) - 1


def _coloured_quad(tmp_path, kind: str):
    """The quad as glTF with COLOR_0 on its corners (red bottom left, green bottom right, blue top right,
    white top left), as VEC3 floats or as normalized VEC4 unsigned bytes (both glTF allows)."""
    import pygltflib

    from vkd20.assets import samples
    from vkd20.model.gltf import write_gltf

    path = tmp_path / f"colours-{kind}.gltf"
    write_gltf(samples.orientation_quad(), path)
    g = pygltflib.GLTF2().load(str(path))
    corner = {(-1, -1): (1, 0, 0), (1, -1): (0, 1, 0), (1, 1): (0, 0, 1), (-1, 1): (1, 1, 1)}
    p = samples.orientation_quad().world_positions()
    rgb = np.array([corner[(round(x), round(y))] for x, y, _ in p], np.float32)
    if kind == "float":
        data, ctype, typ, normalized = rgb.tobytes(), 5126, "VEC3", None
    else:
        rgba = np.concatenate([rgb, np.ones((len(rgb), 1), np.float32)], axis=1)
        data, ctype, typ, normalized = np.round(rgba * 255).astype(np.uint8).tobytes(), 5121, "VEC4", True
    g.meshes[0].primitives[0].attributes.COLOR_0 = _append_accessor(g, data, ctype, typ, len(rgb), normalized)
    g.save(str(path))
    return path


@pytest.mark.parametrize("kind", ["float", "ubyte"])
def test_vertex_colours_multiply_the_base_colour_interpolated_across_the_face(renderer, tmp_path, kind):
    """COLOR_0 (linear) times the base colour, interpolated: the albedo view of the quad face-on is red,
    green, blue and white at its corners and their bilinear-on-triangles blend between; the GL twin draws
    the same; a frame without vertex colours has no such attribute."""
    from vkd20.gl.renderer import GLRenderer
    from vkd20.model.gltf import read_gltf

    path = _coloured_quad(tmp_path, kind)
    mesh = read_gltf(path)
    assert mesh.material.vertex_colors and mesh.colors.shape == (6, 4)
    s = with_overrides(_face_on(path), view="albedo")
    res = renderer.render(s, precision="float")
    assert res.sidecar["scene"]["material"]["vertex_colors"] is True
    img, cover = res.image[..., :3], res.image[..., 3] > 0.5
    # the oracle: each pixel centre on the quad (face-on, 60 degrees from 3 away: the image's half-height
    # is 3 tan 30 at the quad), its colour the corners' blend on its triangle (affine: the quad is face-on)
    n = img.shape[0]
    c = (np.arange(n) + 0.5) / (n / 2) - 1.0
    x, y = np.meshgrid(c * 3 * np.tan(np.radians(30)), -c * 3 * np.tan(np.radians(30)))
    u, v = (x + 1) / 2, (y + 1) / 2                                   # 0..1 across the quad
    lower = u >= v                                                    # the triangle (bl, br, tr)
    red, green, blue, white = (np.array(k, float) for k in ((1, 0, 0), (0, 1, 0), (0, 0, 1), (1, 1, 1)))
    want = np.where(lower[..., None], (1 - u)[..., None] * red + (u - v)[..., None] * green + v[..., None] * blue,
                    (1 - v)[..., None] * red + (v - u)[..., None] * white + u[..., None] * blue)
    inside = (np.abs(x) < 0.95) & (np.abs(y) < 0.95)
    assert np.array_equal(cover[inside], np.ones(inside.sum(), bool))
    tol = 0.01 if kind == "float" else 0.01 + 1 / 255
    assert np.abs(img - want)[inside].max() < tol, np.abs(img - want)[inside].max()
    with GLRenderer() as gl:
        other = gl.render(s, precision="float").image[..., :3]
    assert np.abs(other - img)[cover].max() < 0.01
    assert any("VERTEX_COLOR" in x for x in res.sidecar["shaders"])
    plain = renderer.render(with_overrides(load_scene("lab3-1-texture"), size=[32, 32]), precision="8bit")
    assert not any("VERTEX_COLOR" in x for x in plain.sidecar["shaders"])      # the die has none


def test_vertex_colours_with_tessellation_are_one_warning(renderer, tmp_path):
    path = _coloured_quad(tmp_path, "float")
    s = with_overrides(_face_on(path), effects=["texture", "displacement"], displacement={"subdivide": 1})
    res = renderer.render(s, precision="8bit")
    assert [w for w in res.sidecar["warnings"] if "vertex colours are not drawn" in w]
    assert not any("VERTEX_COLOR" in x for x in res.sidecar["shaders"])


# ---- a glTF's own cameras (camera.gltf) -----------------------------------------------------------------

def _die_with_cameras(tmp_path):
    """The die as glTF with two perspective camera nodes: 'front' at (0, 0, 5) looking down -Z, and 'side'
    at (5, 0, 0) turned 90 degrees about Y (its -Z then points down -X), yfov 0.6 rad, planes 0.1 and 100."""
    import math

    import pygltflib

    from vkd20.model.gltf import write_gltf
    from vkd20.model.mesh import d20

    path = tmp_path / "die-cameras.gltf"
    write_gltf(d20(), path)
    g = pygltflib.GLTF2().load(str(path))
    g.cameras = [pygltflib.Camera(name=n, type="perspective",
                                  perspective=pygltflib.Perspective(yfov=0.6, znear=0.1, zfar=100.0))
                 for n in ("front", "side")]
    s = math.sin(math.pi / 4)
    g.nodes += [pygltflib.Node(camera=0, translation=[0.0, 0.0, 5.0]),
                pygltflib.Node(camera=1, translation=[5.0, 0.0, 0.0], rotation=[0.0, s, 0.0, s])]
    g.scenes[0].nodes = [0, 1, 2]
    g.save(str(path))
    return path


@pytest.mark.parametrize("pick,eye", [(0, (0.0, 0.0, 5.0)), ("side", (5.0, 0.0, 0.0))])
def test_a_gltf_camera_picked_by_index_or_name_is_the_scene_camera_it_describes(renderer, tmp_path, pick, eye):
    """camera.gltf: the node's position, its -Z and +Y, yfov and planes make the same frame as that camera
    written out as scene keys; the target lies on its axis at the model's depth."""
    path = _die_with_cameras(tmp_path)
    base = with_overrides(load_scene("model"), mesh=str(path), size=[64, 64], samples=1)
    got = renderer.render(with_overrides(base, camera={"gltf": pick}), precision="8bit")
    cam = got.sidecar["scene"]["camera"]
    np.testing.assert_allclose(cam["eye"], eye, atol=1e-9)
    np.testing.assert_allclose(cam["target"], (0.0, 0.0, 0.0), atol=1e-9)       # the die's centre, on the axis
    assert abs(cam["fov_y"] - np.degrees(0.6)) < 1e-9 and cam["near"] == 0.1 and cam["far"] == 100.0
    want = renderer.render(with_overrides(base, camera={"fit": False, "eye": list(eye), "target": [0.0, 0.0, 0.0],
                                                        "up": [0.0, 1.0, 0.0], "fov_y": float(np.degrees(0.6)),
                                                        "near": 0.1, "far": 100.0},
                                          light={"position": got.sidecar["scene"]["light"]["position"]}),
                           precision="8bit")
    assert np.abs(got.rgba8.astype(int) - want.rgba8.astype(int)).max() <= 1
    assert (got.rgba8[..., 3] > 0).mean() > 0.05


def test_a_camera_the_model_does_not_have_is_a_one_line_error(tmp_path, capsys):
    path = _die_with_cameras(tmp_path)
    code = main(["render", str(path), "--set", "camera.gltf=7", "--size", "32x32", "-o", str(tmp_path / "x.png")])
    err = capsys.readouterr().err
    assert code == 2 and "camera.gltf: the model has no camera 7 placed by a node (its 2: 0: 'front', 1: 'side')" in err
    assert len(err.strip().splitlines()) == 1 and not (tmp_path / "x.png").exists()


def test_a_models_parse_counts_in_its_frames_mesh_phase(renderer, tmp_path):
    """`render MODEL` reads the mesh before the frame is planned (its effects and framing come from it):
    that parse is still the frame's one-time mesh work in the sidecar and --profile (it was lost, 0.003 ms)."""
    from vkd20.assets import samples
    from vkd20.model.gltf import write_gltf

    path = tmp_path / "sphere.glb"
    write_gltf(samples.sphere(48, 96), path)                 # 9 k triangles: milliseconds to read
    res = renderer.render(with_overrides(load_scene("model"), mesh=str(path), size=[32, 32]), precision="8bit")
    assert res.sidecar["timings"]["mesh_ms"] > 1.0
    again = renderer.render(with_overrides(load_scene("model"), mesh=str(path), size=[32, 32]), precision="8bit")
    assert again.sidecar["timings"].get("mesh_ms", 0.0) < res.sidecar["timings"]["mesh_ms"] / 10   # cached


# ---- KHR_texture_transform ------------------------------------------------------------------------------

@pytest.mark.parametrize("ext", [{"offset": [0.5, 0.0], "scale": [0.5, 1.0]},
                                 {"offset": [0.0, 1.0], "rotation": 1.5707963267948966},
                                 {"offset": [0.25, 0.25], "rotation": 0.5, "scale": [0.5, 0.5]}])
def test_the_base_colour_textures_transform_is_the_extensions_matrix(renderer, tmp_path, ext):
    """KHR_texture_transform on baseColorTexture: each pixel of the face-on quad shows the texel that the
    extension's own matrix (offset x rotation x scale on glTF's top-left uvs, computed here without our
    v-up conversion) maps its uv to; the four colours' quadrants of the texture, away from their borders."""
    import pygltflib

    from vkd20.assets import samples
    from vkd20.model.gltf import write_gltf

    samples.quadrant_texture(tmp_path / "four.png")
    path = tmp_path / "transformed.gltf"
    write_gltf(samples.orientation_quad(), path, albedo=tmp_path / "four.png")
    g = pygltflib.GLTF2().load(str(path))
    g.materials[0].pbrMetallicRoughness.baseColorTexture.extensions = {"KHR_texture_transform": ext}
    g.extensionsUsed = ["KHR_texture_transform"]
    g.save(str(path))
    res = renderer.render(with_overrides(_face_on(path), view="albedo", sampler={"filter": "nearest"}),
                          precision="8bit")
    assert not [w for w in res.sidecar.get("warnings", []) if "KHR_texture_transform" in w]
    rgb = res.rgba8[..., :3].astype(int)
    n = rgb.shape[0]
    c = (np.arange(n) + 0.5) / (n / 2) - 1.0
    x, y = np.meshgrid(c * 3 * np.tan(np.radians(30)), -c * 3 * np.tan(np.radians(30)))
    gu, gv = (x + 1) / 2, 1 - (y + 1) / 2                               # glTF's uv: v down from the top
    (ox, oy), r = ext.get("offset", (0, 0)), ext.get("rotation", 0.0)
    sx, sy = ext.get("scale", (1, 1))
    cr, sr = np.cos(r), np.sin(r)
    s = cr * sx * gu + sr * sy * gv + ox                                # T = translation rotation scale
    t = -sr * sx * gu + cr * sy * gv + oy
    inside = (np.abs(x) < 0.95) & (np.abs(y) < 0.95) & (s > 0.02) & (s < 0.98) & (t > 0.02) & (t < 0.98)
    inside &= (np.abs(s - 0.5) > 0.03) & (np.abs(t - 0.5) > 0.03)
    assert inside.sum() > 200
    q = samples.QUADRANTS
    want = np.where(((t < 0.5) & (s < 0.5))[..., None], q["top left"],
                    np.where(((t < 0.5) & (s >= 0.5))[..., None], q["top right"],
                             np.where((s < 0.5)[..., None], q["bottom left"], q["bottom right"])))
    assert np.abs(rgb - want)[inside].max() <= 3


def test_a_base_colour_texture_that_names_texcoord_1_is_read_through_it(renderer, tmp_path):
    """baseColorTexture.texCoord = 1: the mesh's uvs are TEXCOORD_1 (here the real mapping, TEXCOORD_0 all
    zero), so the quad renders as the plain TEXCOORD_0 quad does; with texCoord 0 it is one texel's colour."""

    import pygltflib

    from vkd20.assets import samples
    from vkd20.model.gltf import write_gltf

    samples.quadrant_texture(tmp_path / "four.png")
    plain = tmp_path / "plain.gltf"
    write_gltf(samples.orientation_quad(), plain, albedo=tmp_path / "four.png")
    g = pygltflib.GLTF2().load(str(plain))
    zeros = _append_accessor(g, np.zeros((6, 2), np.float32).tobytes(), 5126, "VEC2", 6)
    attrs = g.meshes[0].primitives[0].attributes
    attrs.TEXCOORD_1, attrs.TEXCOORD_0 = attrs.TEXCOORD_0, zeros      # the mapping moved to set 1
    two = tmp_path / "two.gltf"
    g.materials[0].pbrMetallicRoughness.baseColorTexture.texCoord = 1
    g.save(str(two))
    want = renderer.render(with_overrides(_face_on(plain), view="albedo"), precision="8bit")
    got = renderer.render(with_overrides(_face_on(two), view="albedo"), precision="8bit")
    assert not [w for w in got.sidecar.get("warnings", []) if "TEXCOORD" in w]
    assert np.abs(got.rgba8.astype(int) - want.rgba8.astype(int)).max() <= 1
    g.materials[0].pbrMetallicRoughness.baseColorTexture.texCoord = 0
    g.save(str(two))
    flat = renderer.render(with_overrides(_face_on(two), view="albedo"), precision="8bit").rgba8
    cover = flat[..., 3] > 0
    assert flat[..., :3][cover].std(axis=0).max() < 1.0                  # every pixel reads uv (0, 0)


def test_camera_gltf_indexes_the_files_own_cameras_array_and_draws_an_orthographic_one(renderer, tmp_path):
    """Cameras.gltf's case: camera 0 orthographic, camera 1 perspective. `camera.gltf = 1` is the file's camera
    1 (not the second perspective one), and 0 is drawn orthographic: a sphere of radius 1 under ymag 2 covers
    a disc of radius H/4 pixels however far the camera is (a perspective one's shrinks with distance), with
    depth linear in the distance (znear 0, which glTF allows for these, included)."""
    import pygltflib

    from vkd20.assets import samples
    from vkd20.model.gltf import write_gltf

    path = tmp_path / "sphere-cameras.gltf"
    write_gltf(samples.sphere(48, 96), path)
    g = pygltflib.GLTF2().load(str(path))
    g.cameras = [pygltflib.Camera(type="orthographic", name="plan",
                                  orthographic=pygltflib.Orthographic(xmag=2.0, ymag=2.0, znear=0.0, zfar=50.0)),
                 pygltflib.Camera(type="perspective", name="side",
                                  perspective=pygltflib.Perspective(yfov=0.6, znear=0.1, zfar=100.0)),
                 pygltflib.Camera(type="orthographic", name="far plan",
                                  orthographic=pygltflib.Orthographic(xmag=2.0, ymag=2.0, znear=0.1, zfar=50.0))]
    g.nodes += [pygltflib.Node(camera=0, translation=[0.0, 0.0, 5.0]),
                pygltflib.Node(camera=1, translation=[5.0, 0.0, 0.0], rotation=[0.0, 0.7071068, 0.0, 0.7071068]),
                pygltflib.Node(camera=2, translation=[0.0, 0.0, 20.0])]
    g.scenes[0].nodes = [0, 1, 2, 3]
    g.save(str(path))
    base = with_overrides(load_scene("model"), mesh=str(path), size=[96, 96], samples=1)
    got = renderer.render(with_overrides(base, camera={"gltf": 1}), precision="8bit")
    np.testing.assert_allclose(got.sidecar["scene"]["camera"]["eye"], (5.0, 0.0, 0.0), atol=1e-6)
    assert got.sidecar["scene"]["camera"]["projection"] == "perspective"
    discs = []
    for pick, eye_z in ((0, 5.0), ("far plan", 20.0)):
        res = renderer.render(with_overrides(base, camera={"gltf": pick}), precision="8bit", depth=True)
        assert (res.sidecar["scene"]["camera"]["projection"], res.sidecar["scene"]["camera"]["ymag"]) == (
            "orthographic", 2.0)
        covered = res.rgba8[..., 3] > 127
        discs.append(covered)
        assert abs(covered.sum() - np.pi * 24.0 ** 2) < 0.02 * np.pi * 24.0 ** 2, covered.sum()   # r = 96 / 2 / 2
        assert np.isfinite(res.depth[covered]).all() and np.isinf(res.depth[~covered]).all()   # (inf: no surface)
        ys, xs = np.nonzero(covered)
        r2 = ((xs + 0.5 - 48) ** 2 + (ys + 0.5 - 48) ** 2) / 24.0 ** 2
        inner = r2 < 0.8
        # orthographic: the sphere's depth at (x, y) is eye_z - sqrt(1 - x^2 - y^2), exactly
        np.testing.assert_allclose(res.depth[ys[inner], xs[inner]], eye_z - np.sqrt(1 - r2[inner]), atol=0.03)
    assert (discs[0] != discs[1]).mean() < 0.002                    # the same disc at 5 and at 20


@pytest.mark.parametrize("camera", [{}, {"fit": False, "eye": [3.0, 1.0, 2.0]}, {"gltf": "side"}])
def test_the_resolved_model_scene_cache_gives_what_resolving_gives(tmp_path, camera):
    """model_scene keeps its result per scene without its view (eye, target, up, the light's position) and
    sets the view on it: for any view, the same scene as resolving it from scratch (_model_scene), fitted, not
    fitted and with a file camera; two scenes apart only in base_dir (which eq leaves out) are not mixed."""
    import dataclasses

    from vkd20.scene import framing

    path = _die_with_cameras(tmp_path)
    mesh = read_mesh(path)
    base = with_overrides(load_scene("model"), mesh=str(path), camera=camera)
    for az in (0, 50, 130):
        scene = with_overrides(base, **{"camera.eye": orbit_eye(az, 25, 3.0 + az / 100), "light.position": [az, 2, 1],
                                        "camera.up": [az / 500, 1.0, 0.0], "camera.target": [0.0, az / 200, 0.0]})
        assert framing.model_scene(scene, mesh) == framing._model_scene(scene, mesh)
    other = dataclasses.replace(base, base_dir=str(tmp_path))
    assert framing.model_scene(other, mesh).base_dir == str(tmp_path)
    assert framing.model_scene(base, mesh).base_dir == base.base_dir

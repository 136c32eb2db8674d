"""Public OBJ and glTF files as a user brings them (tests/models/README.md): `vkd20 render MODEL` with nothing else
exits 0, frames the model inside the image, clips at most 2% of it to white, and shows what the file says."""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from vkd20.cli import main
from vkd20.model.loaders import read_mesh

MODELS = Path(__file__).resolve().parent / "models"


def _render(tmp_path, capsys, name: str) -> tuple[np.ndarray, np.ndarray, str]:
    out = tmp_path / "m.png"
    code = main(["render", str(MODELS / name), "--size", "128x128", "-o", str(out)])
    _, err = capsys.readouterr()
    assert code == 0, err
    img = np.asarray(Image.open(out).convert("RGB"))
    mask = np.abs(img.astype(np.float64) - img[0, 0]).sum(-1) > 3          # not the background
    return img, mask, err


@pytest.mark.parametrize("name", ["cube.OBJ", "polygonfaces.obj", "textured_tetrahedron.obj", "rabbit.obj",
                                  "quadknot.obj", "fuze.obj", "mode5.gltf", "SimpleSparseAccessor.gltf",
                                  "Cameras.gltf"])
def test_a_public_obj_renders_framed_inside_the_image_without_clipping(tmp_path, capsys, name):
    """(textured_tetrahedron.obj's white face clipped 11.9% of its pixels under the die's light at intensity 1,
    quadknot.obj's white knot 21%; the model scene's key light is 0.6)"""
    img, mask, _ = _render(tmp_path, capsys, name)
    rows, cols = np.flatnonzero(mask.any(1)), np.flatnonzero(mask.any(0))
    fill = max(rows[-1] - rows[0] + 1, cols[-1] - cols[0] + 1) / min(mask.shape)
    assert 0.40 <= fill <= 0.95, fill
    assert not (mask[0].any() or mask[-1].any() or mask[:, 0].any() or mask[:, -1].any())     # inside
    clipped = float((img[mask] == 255).all(-1).mean())
    assert clipped <= 0.02, clipped


def test_rabbit_obj_is_magenta_from_its_mtl(tmp_path, capsys):
    """Its faces are `f v//vn` (no vt) and its MTL says Kd 1 0 1."""
    img, mask, err = _render(tmp_path, capsys, "rabbit.obj")
    lit = img[mask].astype(np.float64)
    lit = lit[lit.sum(-1) > 120]
    r, g, b = np.median(lit, axis=0)
    assert len(lit) > 500 and g < 0.3 * r and abs(r - b) < 0.15 * r, (r, g, b)
    assert "vt" not in err                       # no texture map: nothing to say about missing uvs


def test_cube_obj_is_six_outward_faces():
    """cube.OBJ: eight vertices, `f a b c` triangles only (no vt, no vn): two triangles on each of the six
    faces of the unit cube, every one wound counter-clockwise seen from outside."""
    mesh = read_mesh(MODELS / "cube.OBJ")
    p = mesh.world_positions().reshape(-1, 3, 3)
    assert len(p) == 12
    n = np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0])
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    centre = p.mean(axis=1)
    assert (np.einsum("ij,ij->i", n, centre) > 0).all()              # outward
    axes = {tuple(np.round(v).astype(int)) for v in n}
    assert axes == {(1, 0, 0), (-1, 0, 0), (0, 1, 0), (0, -1, 0), (0, 0, 1), (0, 0, -1)}
    for a in axes:
        assert sum(tuple(np.round(v).astype(int)) == a for v in n) == 2


def test_polygonfaces_obj_is_its_pentagon_fanned_and_its_missing_mtl_one_warning():
    mesh = read_mesh(MODELS / "polygonfaces.obj")       # `f 1// 2// 3// 4// 5//`: empty vt and vn fields
    p = mesh.world_positions().reshape(-1, 3, 3)
    assert len(p) == 3 and (p[:, 0] == p[0, 0]).all()                 # one fan around the first corner
    said = [w for w in mesh.material.warnings if "surface.mtl" in w]
    assert len(said) == 1 and "without the file's materials" in said[0], mesh.material.warnings


def test_textured_tetrahedron_obj_keeps_its_uvs_and_normals():
    mesh = read_mesh(MODELS / "textured_tetrahedron.obj")
    assert mesh.face_count == 4 and mesh.file_normals
    assert mesh.uvs.min() >= 0 and mesh.uvs.max() <= 1 and len(np.unique(mesh.uvs, axis=0)) == 6


def _turned(text: str, r: np.ndarray) -> str:
    """An OBJ's text with every v and vn rotated by r."""
    out = []
    for line in text.splitlines():
        words = line.split()
        if words and words[0] in ("v", "vn"):
            x = r @ np.array([float(w) for w in words[1:4]])
            line = f"{words[0]} {x[0]:.9f} {x[1]:.9f} {x[2]:.9f}"
        out.append(line)
    return "\n".join(out) + "\n"


@pytest.mark.parametrize("up", ["+Z", "-X"])
def test_a_z_up_file_named_so_renders_as_the_y_up_one(renderer, tmp_path, up):
    """rabbit.obj written as a CAD tool would (its up along +Z, or -X): with `[model] up` it renders the
    pixels of the Y-up original, framed alike; without it, the rabbit lies on its side."""
    from vkd20.model.up import up_rotation
    from vkd20.scene.schema import load_scene, with_overrides

    (tmp_path / "rabbit.mtl").write_text((MODELS / "rabbit.mtl").read_text())
    turned = tmp_path / "rabbit.obj"
    turned.write_text(_turned((MODELS / "rabbit.obj").read_text(), up_rotation(up).T))
    base = with_overrides(load_scene("model"), size=(64, 64), samples=1)
    want = renderer.render(with_overrides(base, mesh=str(MODELS / "rabbit.obj")), precision="8bit")
    got = renderer.render(with_overrides(base, mesh=str(turned), model={"up": up}), precision="8bit")
    lying = renderer.render(with_overrides(base, mesh=str(turned)), precision="8bit")
    assert got.sidecar["scene"]["model"]["up"] == up
    diff = np.abs(got.rgba8.astype(int) - want.rgba8.astype(int))
    assert diff.max() <= 3 and (diff > 1).mean() < 0.002, (diff.max(), (diff > 1).mean())
    assert np.abs(lying.rgba8.astype(int) - want.rgba8.astype(int)).mean() > 5


@pytest.mark.parametrize("kind", ["glb", "obj"])
def test_a_white_matte_sphere_in_the_model_scene_is_white_bright_and_unclipped(renderer, tmp_path, kind):
    """The model scene's light (a neutral studio and a white key light): a white Lambertian sphere, as glTF
    (metallic 0, roughness 1) and as an OBJ with `Kd 1 1 1`, shows a median display value of 0.55-0.95, a
    median chroma (max - min of the display RGB) of at most 0.04, and at most 2% of its pixels at white.
    In the die's room (the previous model light) its chroma was 0.043 and its colours warm and cold by side."""
    from vkd20.assets import samples
    from vkd20.model.gltf import write_gltf
    from vkd20.model.obj import write_obj
    from vkd20.scene.schema import load_scene, with_overrides

    sphere = samples.sphere(48, 96)
    path = tmp_path / f"white.{kind}"
    if kind == "glb":
        write_gltf(sphere, path, metallic=0.0, roughness=1.0)
    else:
        (tmp_path / "white.mtl").write_text("newmtl white\nKd 1 1 1\n")
        write_obj(sphere, path, normals=False, mtllib="white.mtl")
    res = renderer.render(with_overrides(load_scene("model"), mesh=str(path), size=(128, 128)), precision="8bit")
    img = res.rgba8[..., :3].astype(np.float64) / 255
    v = img[np.abs(img - img[0, 0]).sum(-1) > 3 / 255]
    assert len(v) > 4000
    assert 0.55 <= np.median(v.max(-1)) <= 0.95, np.median(v.max(-1))
    assert np.median(v.max(-1) - v.min(-1)) <= 0.04
    assert (v >= 1.0).all(-1).mean() <= 0.02


def _as_triangle_list(path: Path, out: Path) -> int:
    """The glTF with every TRIANGLE_STRIP primitive rewritten as the TRIANGLES it stands for (glTF 2.0 3.7.2.1:
    triangle i is (i, i + 1, i + 2), every odd one (i + 1, i, i + 2) to keep the winding), in a new buffer;
    the number of triangles."""
    import base64
    import json

    g = json.loads(path.read_text())
    blobs = [base64.b64decode(b["uri"].split(",", 1)[1]) for b in g["buffers"]]
    extra, total = bytearray(), 0
    for mesh in g["meshes"]:
        for prim in mesh["primitives"]:
            if prim.get("mode") != 5:
                continue
            acc = g["accessors"][prim["indices"]]
            view = g["bufferViews"][acc["bufferView"]]
            start = view.get("byteOffset", 0) + acc.get("byteOffset", 0)
            strip = np.frombuffer(blobs[view["buffer"]], {5121: np.uint8, 5123: np.uint16, 5125: np.uint32}[
                acc["componentType"]], acc["count"], start).astype(np.uint32)
            tris = [(strip[i + 1], strip[i], strip[i + 2]) if i % 2 else tuple(strip[i:i + 3])
                    for i in range(len(strip) - 2)]
            data = np.asarray(tris, np.uint32).tobytes()
            g["bufferViews"].append({"buffer": len(g["buffers"]), "byteOffset": len(extra), "byteLength": len(data)})
            g["accessors"].append({"bufferView": len(g["bufferViews"]) - 1, "componentType": 5125,
                                   "count": 3 * len(tris), "type": "SCALAR"})
            prim["indices"], prim["mode"] = len(g["accessors"]) - 1, 4
            extra += data
            total += len(tris)
    g["buffers"].append({"byteLength": len(extra),
                         "uri": "data:application/octet-stream;base64," + base64.b64encode(bytes(extra)).decode()})
    out.write_text(json.dumps(g))
    return total


def test_mode5_gltf_strips_cover_what_the_same_triangles_as_a_list_cover(tmp_path, capsys):
    """trimesh's mode5.gltf (412 TRIANGLE_STRIP primitives of a CAD bracket) was "no triangle primitives"; drawn
    as strips it covers the pixels its triangles written as a list cover, in the same shading."""
    count = _as_triangle_list(MODELS / "mode5.gltf", tmp_path / "list.gltf")
    assert count > 1000
    assert len(read_mesh(MODELS / "mode5.gltf").positions) == len(read_mesh(tmp_path / "list.gltf").positions)
    strips, strip_mask, _ = _render(tmp_path, capsys, "mode5.gltf")
    out = tmp_path / "l.png"
    assert main(["render", str(tmp_path / "list.gltf"), "--size", "128x128", "-o", str(out)]) == 0
    capsys.readouterr()
    listed = np.asarray(Image.open(out).convert("RGB"))
    assert strip_mask.mean() > 0.1
    assert np.abs(strips.astype(int) - listed.astype(int)).max() <= 2


def test_simple_sparse_accessor_raises_its_three_vertices():
    """Khronos' SimpleSparseAccessor: 14 vertices in two rows (y 0 and 1), a sparse accessor substitutes
    vertices 8, 10 and 12 with y 2, 3 and 4: three peaks over the strip's top row."""
    p = read_mesh(MODELS / "SimpleSparseAccessor.gltf").world_positions()
    top = {tuple(np.round(v, 6)) for v in p if v[1] > 0.5}
    assert {(1.0, 2.0, 0.0), (3.0, 3.0, 0.0), (5.0, 4.0, 0.0)} <= top
    assert {(0.0, 1.0, 0.0), (2.0, 1.0, 0.0), (4.0, 1.0, 0.0), (6.0, 1.0, 0.0)} <= top
    assert not {(1.0, 1.0, 0.0), (3.0, 1.0, 0.0), (5.0, 1.0, 0.0)} & top          # the substituted ones


def test_cameras_gltf_draws_its_orthographic_camera_by_its_index(tmp_path, capsys):
    """Khronos' Cameras.gltf: camera 1 is orthographic (ymag 1, at z = 3) looking at a unit quad turned 45
    degrees about x: 1 by cos 45 units, so 64 by 45 pixels of a 128-pixel view 2 units high, centred at the
    quad's (0.5, 0.35) offset from the camera's axis through (0.5, 0.5)."""
    out = tmp_path / "c.png"
    code = main(["render", str(MODELS / "Cameras.gltf"), "--set", "camera.gltf=1", "--size", "128x128",
                 "--samples", "1", "-o", str(out)])
    _, err = capsys.readouterr()
    assert code == 0, err
    assert "camera.gltf = INDEX" not in err                       # (the hint is for a run that picks none)
    img = np.asarray(Image.open(out).convert("RGB")).astype(int)
    mask = np.abs(img - img[0, 0]).sum(-1) > 3
    rows, cols = np.flatnonzero(mask.any(1)), np.flatnonzero(mask.any(0))
    assert abs(len(cols) - 64) <= 1 and abs(len(rows) - 64 * np.cos(np.pi / 4)) <= 1.5, (len(cols), len(rows))
    # the quad spans x 0..1 (the camera's axis at x 0.5: centred) and y 0..0.707 at z 0..-0.707 (below the axis)
    assert abs((cols[0] + cols[-1]) / 2 - 63.5) <= 1
    assert abs(rows[0] - (64 - (0.707 - 0.5) * 64)) <= 1.5, rows[0]


def test_fuze_obj_stands_up_with_its_z_up_named_and_keeps_its_texture(tmp_path, capsys):
    """Meshlab's fuze.obj is Z up (a bottle lying on its side without --up) and its MTL names `map_Kd fuze uv.jpg`
    (a space in the name). With `--up +Z` it stands: taller than wide; its label's colours come from the jpg.
    Without the jpg it still renders, and the warning names the MTL's line and the missing file."""
    out = tmp_path / "fuze.png"
    code = main(["render", str(MODELS / "fuze.obj"), "--up", "+Z", "--size", "128x128", "-o", str(out)])
    _, err = capsys.readouterr()
    assert code == 0 and "missing" not in err, err
    img = np.asarray(Image.open(out).convert("RGB")).astype(np.float64)
    mask = np.abs(img - img[0, 0]).sum(-1) > 3
    rows, cols = np.flatnonzero(mask.any(1)), np.flatnonzero(mask.any(0))
    assert (rows[-1] - rows[0]) > 2.2 * (cols[-1] - cols[0]), (rows, cols)
    assert _median_chroma(img, mask) > 0.15                  # the label's reds and blues, not a white bottle
    for name in ("fuze.obj", "fuze.obj.mtl"):
        shutil.copy(MODELS / name, tmp_path / name)
    code = main(["render", str(tmp_path / "fuze.obj"), "--size", "64x64", "-o", str(tmp_path / "bare.png")])
    _, err = capsys.readouterr()
    assert code == 0
    assert "fuze.obj.mtl:13: map_Kd 'fuze uv.jpg' is missing" in err, err
    bare = np.asarray(Image.open(tmp_path / "bare.png").convert("RGB")).astype(np.float64)
    assert _median_chroma(bare, np.abs(bare - bare[0, 0]).sum(-1) > 3) < 0.03        # its white Kd alone


def _median_chroma(img: np.ndarray, mask: np.ndarray) -> float:
    return float(np.median((img[mask].max(-1) - img[mask].min(-1)) / 255))

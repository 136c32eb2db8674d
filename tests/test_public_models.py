"""Public OBJ files as a user brings them (tests/models/README.md): `vkd20 render MODEL` with nothing else
exits 0, frames the model inside the image, clips at most 2% of it to white, and shows what the file says."""

from __future__ import annotations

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


@pytest.mark.parametrize("name", ["cube.OBJ", "polygonfaces.obj", "textured_tetrahedron.obj", "rabbit.obj"])
def test_a_public_obj_renders_framed_inside_the_image_without_clipping(tmp_path, capsys, name):
    """(textured_tetrahedron.obj's white face clipped 11.9% of its pixels under the die's light at intensity 1;
    the model scene's key light is 0.6)"""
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

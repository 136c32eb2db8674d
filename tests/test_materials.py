"""Every material of a model: one draw per (primitive, material), each with its own descriptor set; glTF's
alphaMode BLEND drawn after the opaque parts, far to near; the GL twin alike."""

from __future__ import annotations

import base64
from pathlib import Path

import numpy as np
import pytest

from tests.oracle import interior, pixel_rays, polygon_mask, project, raycast, srgb_encode
from vkd20.colour import srgb_decode
from vkd20.model.loaders import read_mesh
from vkd20.scene.schema import load_scene, with_overrides

MODELS = Path(__file__).parent / "models"


def _quads_gltf(path: Path, quads: list[dict]) -> Path:
    """One primitive per quad (facing +Z, centred at `centre`, half side `half`), each with its material
    (`color`: linear RGBA baseColorFactor, `mode`: alphaMode) or none (`color` None)."""
    import pygltflib as g

    blob, views, accessors, meshes_prims, materials = b"", [], [], [], []

    def accessor(data: np.ndarray, kind: str, ctype: int, minmax: bool = False) -> int:
        nonlocal blob
        raw = data.tobytes()
        views.append(g.BufferView(buffer=0, byteOffset=len(blob), byteLength=len(raw)))
        extra = dict(min=data.min(axis=0).tolist(), max=data.max(axis=0).tolist()) if minmax else {}
        accessors.append(g.Accessor(bufferView=len(views) - 1, componentType=ctype, count=len(data), type=kind,
                                    **extra))
        blob += raw + bytes(-len(raw) % 4)
        return len(accessors) - 1

    corners = np.array([[-1, -1, 0], [1, -1, 0], [1, 1, 0], [-1, 1, 0]], np.float64)
    for q in quads:
        p = (np.asarray(q["centre"]) + q["half"] * corners).astype(np.float32)
        n = np.tile(np.array([0, 0, 1], np.float32), (4, 1))
        idx = np.array([0, 1, 2, 0, 2, 3], np.uint16)
        attrs = g.Attributes(POSITION=accessor(p, "VEC3", 5126, True), NORMAL=accessor(n, "VEC3", 5126))
        material = None
        if q.get("color") is not None:
            materials.append(g.Material(name=q["name"], alphaMode=q.get("mode", "OPAQUE"),
                                        pbrMetallicRoughness=g.PbrMetallicRoughness(
                                            baseColorFactor=list(q["color"]), metallicFactor=0.0)))
            material = len(materials) - 1
        meshes_prims.append(g.Primitive(attributes=attrs, indices=accessor(idx, "SCALAR", 5123), material=material))
    doc = g.GLTF2(asset=g.Asset(version="2.0"), scene=0, scenes=[g.Scene(nodes=[0])], nodes=[g.Node(mesh=0)],
                  meshes=[g.Mesh(name="quads", primitives=meshes_prims)], materials=materials,
                  accessors=accessors, bufferViews=views,
                  buffers=[g.Buffer(byteLength=len(blob),
                                    uri="data:application/octet-stream;base64," + base64.b64encode(blob).decode())])
    doc.save(str(path))
    return path


def _face_on(path: Path, eye_z: float = 6.0, view: str = "albedo", **extra):
    """The albedo view of a model scene seen straight down -Z: what each pixel shows is its material's base
    colour (factor x texture x vertex colour), as a viewer's debug view does."""
    return with_overrides(load_scene("model"), mesh=str(path), size=[96, 96], samples=1, view=view,
                          background=[0.0, 0.0, 0.0],
                          camera={"fit": False, "eye": [0.0, 0.0, eye_z], "target": [0.0, 0.0, 0.0],
                                  "fov_y": 40.0}, **extra)


def _mask(sidecar: dict, centre, half: float) -> np.ndarray:
    corners = np.asarray(centre) + half * np.array([[-1, -1, 0], [1, -1, 0], [1, 1, 0], [-1, 1, 0]])
    w, h = sidecar["size"]
    return polygon_mask(project(corners, sidecar), w, h, erode=1.0)


RGB = {"red": (0.8, 0.05, 0.05, 1.0), "green": (0.05, 0.6, 0.1, 1.0), "blue": (0.1, 0.2, 0.9, 1.0)}


def test_each_primitive_is_drawn_in_its_own_material(renderer, tmp_path):
    """Four primitives side by side, three materials and one without: each quad's pixels are its own
    material's base colour (linear, float readback), the one without a material glTF's default (white); one
    draw and one descriptor set each; the sidecar lists the parts."""
    quads = [{"name": name, "centre": (x, 0.0, 0.0), "half": 0.45, "color": RGB[name]}
             for name, x in (("red", -1.5), ("green", -0.5), ("blue", 0.5))]
    quads.append({"name": "none", "centre": (1.5, 0.0, 0.0), "half": 0.45, "color": None})
    path = _quads_gltf(tmp_path / "four.gltf", quads)
    assert len(read_mesh(path).parts) == 4
    res = renderer.render(_face_on(path), precision="float")
    img = res.image
    assert np.isfinite(img).all()
    default = np.ones(3)                      # glTF's default material: white
    for q in quads:
        mask = _mask(res.sidecar, q["centre"], q["half"])
        assert mask.sum() > 50
        want = np.asarray(q["color"][:3]) if q["color"] is not None else default
        np.testing.assert_allclose(img[mask][:, :3], np.tile(want, (mask.sum(), 1)), atol=2e-3, err_msg=q["name"])
    parts = res.sidecar["parts"]
    assert [p["material"] for p in parts] == ["red", "green", "blue", "glTF default material"]
    assert res.sidecar["draws"] == 4 and all(p["effects"] == ["pbr", "ibl"] for p in parts)
    # a descriptor set per part, each naming its own uniform slot
    slots = {names[-1][2] for d in renderer._devices.values() for _, names in d.sets.keys()
             if names and names[-1][:2] == ("uniforms", d.uniforms.generation)}
    assert {0, 1, 2, 3} <= slots


def _stack(tmp_path: Path) -> tuple[Path, list[dict]]:
    """An opaque red quad at z = 0 behind two BLEND quads (green at z = 0.5, blue at z = 1, alpha 0.5),
    listed front first in the file: drawn in file order the green would be blended over the blue."""
    quads = [{"name": "blue", "centre": (0.0, 0.0, 1.0), "half": 0.3, "color": (*RGB["blue"][:3], 0.5),
              "mode": "BLEND"},
             {"name": "green", "centre": (0.0, 0.0, 0.5), "half": 0.6, "color": (*RGB["green"][:3], 0.5),
              "mode": "BLEND"},
             {"name": "red", "centre": (0.0, 0.0, 0.0), "half": 1.0, "color": RGB["red"]}]
    return _quads_gltf(tmp_path / "stack.gltf", quads), quads


def test_blended_primitives_are_drawn_after_the_opaque_far_to_near(renderer, tmp_path):
    """alphaMode BLEND: "over" in linear light, in the order far to near whatever the file's order: the
    centre is blue over green over red, the ring green over red, the rim red; alpha is the coverage."""
    path, quads = _stack(tmp_path)
    res = renderer.render(_face_on(path), precision="float")
    img, side = res.image, res.sidecar
    assert np.isfinite(img).all()
    assert [p["material"] for p in side["parts"]] == ["red", "green", "blue"]       # opaque, then far to near
    assert [p["alpha_mode"] for p in side["parts"]] == ["OPAQUE", "BLEND", "BLEND"]
    red, green, blue = (np.asarray(RGB[k][:3]) for k in ("red", "green", "blue"))
    over = lambda top, under: 0.5 * top + 0.5 * under  # noqa: E731
    centre = _mask(side, quads[0]["centre"], quads[0]["half"])
    ring = _mask(side, quads[1]["centre"], quads[1]["half"]) & ~_mask(side, quads[0]["centre"], quads[0]["half"] + 0.05)
    rim = _mask(side, quads[2]["centre"], quads[2]["half"]) & ~_mask(side, quads[1]["centre"], quads[1]["half"] + 0.05)
    for mask, want in ((centre, over(blue, over(green, red))), (ring, over(green, red)), (rim, red)):
        assert mask.sum() > 30
        np.testing.assert_allclose(img[mask][:, :3], np.tile(want, (mask.sum(), 1)), atol=2e-3)
        np.testing.assert_allclose(img[mask][:, 3], 1.0, atol=1e-6)
    # the file's order would have put green over blue: a different colour, so the order is what was tested
    assert np.abs(over(green, over(blue, red)) - over(blue, over(green, red))).max() > 0.05


def test_a_blended_primitive_over_the_background_covers_it_by_its_alpha(renderer, tmp_path):
    """Over the transparent background a BLEND quad's alpha is its own (0.5): a PNG composited over any
    colour shows it half covered."""
    quads = [{"name": "green", "centre": (0.0, 0.0, 0.0), "half": 0.8, "color": (*RGB["green"][:3], 0.5),
              "mode": "BLEND"}]
    path = _quads_gltf(tmp_path / "one.gltf", quads)
    res = renderer.render(_face_on(path), precision="float")
    mask = _mask(res.sidecar, quads[0]["centre"], quads[0]["half"])
    np.testing.assert_allclose(res.image[mask][:, 3], 0.5, atol=1e-6)
    np.testing.assert_allclose(res.image[mask][:, :3], np.tile(0.5 * np.asarray(RGB["green"][:3]), (mask.sum(), 1)),
                               atol=2e-3)


def test_the_gl_twin_draws_every_part_and_blends_alike(renderer, tmp_path):
    from vkd20.gl.renderer import GLRenderer

    path, _ = _stack(tmp_path)
    for view in ("albedo", "shaded"):
        s = _face_on(path, view=view)
        with GLRenderer() as gl:
            a = gl.render(s, precision="8bit")
        b = renderer.render(s, precision="8bit")
        assert a.sidecar["parts"] == b.sidecar["parts"] and a.sidecar["draws"] == b.sidecar["draws"] == 3
        assert np.abs(a.rgba8.astype(int) - b.rgba8.astype(int)).max() <= 3


@pytest.fixture(scope="module")
def truck_oracle():
    """The vendored CesiumMilkTruck's triangles, and the part of each."""
    mesh = read_mesh(MODELS / "CesiumMilkTruck.glb")
    part_of_face = np.concatenate([np.full(p.count // 3, k) for k, p in enumerate(mesh.parts)])
    return mesh, part_of_face


def test_the_milk_truck_draws_each_part_in_its_material(renderer, truck_oracle):
    """CesiumMilkTruck's four materials (body texture, glass, window trim, wheels): in the albedo view every
    pixel a numpy ray caster puts on the glass or the trim (away from edges) is that material's base colour,
    and the textured parts are not (they were drawn with the body's before: the glass came out white)."""
    mesh, part_of_face = truck_oracle
    names = [p.material.name for p in mesh.parts]
    assert names == ["truck", "glass", "window_trim", "wheels"]
    scene = with_overrides(load_scene("model"), mesh=str(MODELS / "CesiumMilkTruck.glb"), size=[112, 112],
                           samples=1, view="albedo")
    res = renderer.render(scene, precision="8bit")
    rgb = res.rgba8[..., :3].astype(int)
    origin, direction = pixel_rays(res.sidecar)
    hit = raycast(mesh.world_positions(), origin, direction)
    part = np.where(hit["face"] >= 0, part_of_face[np.maximum(hit["face"], 0)], -1)
    # one sample per pixel, at its centre: the ray caster's pixel (a centre on an edge may go either way)
    inside = interior(part, 0)
    for k in (1, 2):                             # glass and trim: their factor alone
        want = np.round(srgb_encode(srgb_decode(np.asarray(mesh.parts[k].material.base_color))) * 255)
        mask = inside & (part == k)
        assert mask.sum() > 20, names[k]
        close = np.abs(rgb[mask] - want).max(axis=1) <= 2
        assert close.mean() > 0.95, (names[k], close.mean())
    glass = np.round(np.asarray(mesh.parts[1].material.base_color) * 255)
    for k in (0, 3):
        mask = inside & (part == k)
        assert mask.sum() > 50 and (np.abs(rgb[mask] - glass).max(axis=1) <= 2).mean() < 0.05, names[k]


def test_an_obj_with_several_usemtl_draws_each_group_in_its_mtl_colour(renderer, tmp_path):
    """OBJ `usemtl` groups are parts as glTF primitives are: each quad its MTL Kd (sRGB, as the MTL's colours
    are read), faces before the first `usemtl` the scene's material."""
    (tmp_path / "two.mtl").write_text("newmtl left\nKd 0.9 0.2 0.1\n\nnewmtl right\nKd 0.1 0.3 0.8\n")
    lines = ["mtllib two.mtl", "vt 0 0"]
    faces = []
    for k, x in enumerate((-1.5, 0.0, 1.5)):
        lines += [f"v {x - 0.6} -0.6 0", f"v {x + 0.6} -0.6 0", f"v {x + 0.6} 0.6 0", f"v {x - 0.6} 0.6 0"]
        faces.append(f"f {4 * k + 1}/1 {4 * k + 2}/1 {4 * k + 3}/1 {4 * k + 4}/1")
    lines += [faces[0], "usemtl left", faces[1], "usemtl right", faces[2]]
    obj = tmp_path / "three.obj"
    obj.write_text("\n".join(lines) + "\n")
    mesh = read_mesh(obj)
    assert [(p.start, p.count, getattr(p.material, "name", None)) for p in mesh.parts] == [
        (0, 6, None), (6, 6, "left"), (12, 6, "right")]
    res = renderer.render(_face_on(obj, view="albedo"), precision="8bit")
    rgb = res.rgba8[..., :3].astype(int)
    default = load_scene("model").material.base_color
    for x, want in ((-1.5, default), (0.0, (0.9, 0.2, 0.1)), (1.5, (0.1, 0.3, 0.8))):
        mask = _mask(res.sidecar, (x, 0.0, 0.0), 0.6)
        assert mask.sum() > 30
        assert np.abs(rgb[mask] - np.round(np.asarray(want) * 255)).max() <= 2, (x, want)


def test_alpha_blend_mode_test_shows_what_its_readme_says(renderer, tmp_path):
    """Khronos's AlphaBlendModeTest (vendored): OPAQUE ignores the texture's alpha (its box all drawn), each
    MASK box keeps the part of its alpha ramp at or above its cutoff (0.25, 0.5 default, 0.75: drawn
    fractions 1 - cutoff to 0.06, measured by where the depth readback meets a numpy ray cast of that
    box), and the BLEND box is "over" the bed by its alpha ramp: against the same file with the box made
    OPAQUE and without it, each row's alpha climbs from its top to its bottom; the BLEND parts are drawn
    last."""
    path = MODELS / "AlphaBlendModeTest.glb"
    mesh = read_mesh(path)
    names = [p.material.name for p in mesh.parts]
    part_of_face = np.concatenate([np.full(p.count // 3, k) for k, p in enumerate(mesh.parts)])
    scene = with_overrides(load_scene("model"), mesh=str(path), size=[200, 200], samples=1,
                           camera={"eye": [0.0, 0.35, 3.0]})
    res = renderer.render(scene, precision="float", depth=True)
    side = res.sidecar
    assert np.isfinite(res.image).all()
    modes = [p["alpha_mode"] for p in side["parts"]]
    assert modes[-2:] == ["BLEND", "BLEND"] and "BLEND" not in modes[:-2]
    origin, direction = pixel_rays(side)
    hit = raycast(mesh.world_positions(), origin, direction)
    eye_depth = hit["t"] * (direction @ -np.array(side["matrices"]["view"])[2, :3])
    part = np.where(hit["face"] >= 0, part_of_face[np.maximum(hit["face"], 0)], -1)
    inside = interior(part, 1)

    def drawn(name: str) -> float:
        m = inside & (part == names.index(name))
        assert m.sum() > 500, name
        return float(np.mean(np.abs(res.depth[m] - eye_depth[m]) < 1e-3 * eye_depth[m]))

    assert drawn("MatOpaque") > 0.99
    for name, cutoff in (("MatCutoff25", 0.25), ("MatCutoffDefault", 0.5), ("MatCutoff75", 0.75)):
        assert abs(drawn(name) - (1 - cutoff)) < 0.06, (name, drawn(name))
    # "over": the blend box's pixel is alpha x (the box drawn OPAQUE) + (1 - alpha) x (the bed without the
    # box); alpha per row, by least squares, follows the texture's ramp, low at its top, high at its bottom
    import pygltflib

    def variant(name: str, change) -> np.ndarray:
        g = pygltflib.GLTF2().load(str(path))
        blend = {i for i, mat in enumerate(g.materials) if mat.alphaMode == "BLEND"}
        change(g, blend)
        g.save(str(tmp_path / name))
        return renderer.render(with_overrides(scene, mesh=str(tmp_path / name)), precision="float").image[..., :3]

    def opaque(g, blend):
        for i in blend:
            g.materials[i].alphaMode = "OPAQUE"

    def removed(g, blend):          # (a glTF mesh has at least one primitive: an emptied one's nodes let go of it)
        for m in g.meshes:
            m.primitives = [p for p in m.primitives if p.material not in blend] or m.primitives
        for n in g.nodes:
            if n.mesh is not None and all(p.material in blend for p in g.meshes[n.mesh].primitives):
                n.mesh = None

    solid, bed = variant("opaque.glb", opaque), variant("removed.glb", removed)
    m = inside & (part == names.index("MatBlend"))
    ys = np.flatnonzero(m.sum(axis=1) > 5)
    ys = ys[len(ys) // 10: -len(ys) // 10]          # inside the ramp's black border
    alpha = []
    for y in ys:
        a, b = (res.image[y][m[y]][:, :3] - bed[y][m[y]]).ravel(), (solid[y][m[y]] - bed[y][m[y]]).ravel()
        alpha.append(float(a @ b / (b @ b)))
    # (the stripes' colours make each row's estimate swing; its thirds still climb, and stay within 0..1:
    # drawn OPAQUE every row would be 1, not drawn 0)
    thirds = [float(np.mean(a)) for a in np.array_split(np.array(alpha), 3)]
    assert len(ys) > 20 and thirds[0] < thirds[1] < thirds[2] and thirds[2] - thirds[0] > 0.2, thirds
    assert 0.0 < min(alpha) and max(alpha) < 1.0, alpha


def test_box_vertex_colors_shows_each_points_coordinates_as_its_colour(renderer):
    """Khronos's BoxVertexColors (vendored): COLOR_0 at each corner is its coordinates, so with the file's
    default material (white) the albedo view at every point of the cube is that point's (x, y, z): every
    interior pixel of a numpy ray cast within 2e-3 of its hit point, in the float readback; the three
    faces seen meet at the white corner."""
    path = MODELS / "BoxVertexColors.gltf"
    mesh = read_mesh(path)
    assert mesh.material.name == "glTF default material" and mesh.colors is not None
    scene = with_overrides(load_scene("model"), mesh=str(path), size=[96, 96], samples=1, view="albedo")
    res = renderer.render(scene)
    origin, direction = pixel_rays(res.sidecar)
    hit = raycast(mesh.world_positions(), origin, direction)
    inside = interior(hit["face"], 1)
    points = origin[inside] + direction[inside] * hit["t"][inside][:, None]
    assert inside.sum() > 1500 and np.isfinite(res.image).all()
    np.testing.assert_allclose(res.image[inside][:, :3], points, atol=2e-3)
    assert np.abs(res.image[inside][:, :3].max(axis=0) - 1.0).max() < 0.05      # the (1, 1, 1) corner's white


def test_blend_parts_test_depth_but_do_not_write_it(renderer, tmp_path):
    """Per-primitive sorting can put a BLEND part that is in front first: seen from the side, quad A (z = 1, left)
    has the farther centre along the view and is drawn before quad B (z = 0.5, right), though A covers B where
    they overlap. Without depth writes B still blends there, over A over the opaque red (what the Sample Viewer
    shows); a BLEND pipeline writing depth would cut B out of the overlap. Both still test depth: neither shows
    through the opaque red quad from behind it, and the overlap is drawn at all."""
    from vkd20.scene.schema import with_overrides

    quads = [{"name": "red", "centre": (0.0, 0.0, 0.0), "half": 2.5, "color": RGB["red"]},
             {"name": "green", "centre": (-1.0, 0.0, 1.0), "half": 1.2, "color": (*RGB["green"][:3], 0.5),
              "mode": "BLEND"},
             {"name": "blue", "centre": (0.5, 0.0, 0.5), "half": 1.2, "color": (*RGB["blue"][:3], 0.5),
              "mode": "BLEND"}]
    path = _quads_gltf(tmp_path / "side.gltf", quads)
    scene = with_overrides(_face_on(path), camera={"eye": [3.0, 0.0, 4.5], "target": [0.0, 0.0, 0.5]})
    res = renderer.render(scene, precision="float")
    side = res.sidecar
    assert [p["material"] for p in side["parts"]] == ["red", "green", "blue"]       # green (in front) drawn first
    origin, direction = pixel_rays(side)
    hits, missed = {}, {}
    for q in quads:      # each quad's pixels, and the pixels it misses, a pixel clear of its edges either way
        corners = np.asarray(q["centre"]) + q["half"] * np.array([[-1, -1, 0], [1, -1, 0], [1, 1, 0], [-1, 1, 0]])
        hit = raycast(corners[[0, 1, 2, 0, 2, 3]], origin, direction)["face"] >= 0
        hits[q["name"]], missed[q["name"]] = interior(np.where(hit, 0, -1), 1), interior(np.where(hit, -1, 0), 1)
    red, green, blue = (np.asarray(RGB[k][:3]) for k in ("red", "green", "blue"))
    over = lambda top, under: 0.5 * top + 0.5 * under  # noqa: E731
    both = hits["red"] & hits["green"] & hits["blue"]
    only_blue = hits["red"] & hits["blue"] & missed["green"]
    assert both.sum() > 40 and only_blue.sum() > 40
    want = over(blue, over(green, red))
    np.testing.assert_allclose(res.image[both][:, :3], np.tile(want, (both.sum(), 1)), atol=2e-3)
    np.testing.assert_allclose(res.image[only_blue][:, :3], np.tile(over(blue, red), (only_blue.sum(), 1)), atol=2e-3)

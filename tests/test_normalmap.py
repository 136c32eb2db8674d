"""Issue 4: tangent-space normal mapping checked against an analytic TBN built from the UV Jacobian."""

from __future__ import annotations

import functools

import numpy as np
import pytest

from tests.oracle import interior, pixel_rays, raycast
from vkd20.assets import atlas
from vkd20.assets.images import read_rgba8
from vkd20.model import layout
from vkd20.model.mesh import Mesh, d20
from vkd20.model.obj import write_obj
from vkd20.scene.schema import DATA_DIR

NMAP = read_rgba8(DATA_DIR / "numberline_nmap_hires.png")[..., :3].astype(np.float64) / 255


def bilinear(img: np.ndarray, uv: np.ndarray) -> np.ndarray:
    """Sample like a linear, no-mip Vulkan sampler; uv with v up (the upload flips rows)."""
    h, w = img.shape[:2]
    flipped = img[::-1]
    x = uv[:, 0] * w - 0.5
    y = uv[:, 1] * h - 0.5
    x0, y0 = np.floor(x).astype(int), np.floor(y).astype(int)
    fx, fy = (x - x0)[:, None], (y - y0)[:, None]
    def at(yy, xx):
        return flipped[np.clip(yy, 0, h - 1), np.clip(xx, 0, w - 1)]
    return ((1 - fx) * (1 - fy) * at(y0, x0) + fx * (1 - fy) * at(y0, x0 + 1)
            + (1 - fx) * fy * at(y0 + 1, x0) + fx * fy * at(y0 + 1, x0 + 1))


def uv_axes(mesh: Mesh, f: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Unit d(position)/du, d(position)/dv and the face normal, from the UV Jacobian of each face."""
    p = mesh.positions.reshape(-1, 3, 3)[f]
    uv = mesh.uvs.reshape(-1, 3, 2)[f]
    e = np.stack([p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]], axis=1)          # (n, 2, 3)
    duv = np.stack([uv[:, 1] - uv[:, 0], uv[:, 2] - uv[:, 0]], axis=1)    # (n, 2, 2): rows = edges
    jac = np.linalg.solve(duv, e)                                         # rows: dp/du, dp/dv
    tu = jac[:, 0] / np.linalg.norm(jac[:, 0], axis=1, keepdims=True)
    tv = jac[:, 1] / np.linalg.norm(jac[:, 1], axis=1, keepdims=True)
    n = mesh.normals[3 * f]
    return tu, tv, n


def face_on(mesh: Mesh, face: int, dist: float = 2.2):
    c = mesh.positions[3 * face:3 * face + 3]
    n = mesh.normals[3 * face]
    return {"camera": {"eye": list(c.mean(axis=0) + dist * n), "target": list(c.mean(axis=0)),
                       "up": list(c[2] - c.mean(axis=0))}}


def oracle(res, mesh: Mesh):
    o, d = pixel_rays(res.sidecar)
    hit = raycast(mesh.positions, o, d)
    ok = interior(hit["face"], 1)
    f = hit["face"][ok]
    uv = np.einsum("nk,nkc->nc", hit["bary"][ok], mesh.uvs.reshape(-1, 3, 2)[f])
    tu, tv, n = uv_axes(mesh, f)
    m = bilinear(NMAP, uv) * 2 - 1
    want = m[:, :1] * tu + m[:, 1:2] * tv + m[:, 2:3] * n
    want /= np.linalg.norm(want, axis=1, keepdims=True)
    got = res.image[ok][:, :3] * 2 - 1
    return ok, f, uv, tu, tv, n, want, got


# The lab-style 8-bit raised map, whose file the oracles read (the default derives the map from the
# displacement instead: test_derived_normal_map_* below).
LAB_MAP = {"textures": {"normal": "numberline_nmap_hires.png"}}
BASE = {"effects": ["normalmap"], "samples": 1, "size": [240, 240], "background": [0, 0, 0],
        "sampler": {"mipmap": "none"}, **LAB_MAP}


def mirrored_d20() -> Mesh:
    """Each face's UVs mirrored left-right inside its cell: handedness -1 everywhere."""
    m = d20()
    uv = m.uvs.copy().reshape(20, 3, 2)
    for f in range(20):
        centre_u = uv[f, :, 0].mean()
        uv[f, :, 0] = 2 * centre_u - uv[f, :, 0]
        uv[f, [0, 1]] = uv[f, [1, 0]]      # keep (bottom-left, bottom-right, top) naming honest
    pos = m.positions.copy().reshape(20, 3, 3)
    pos[:, [0, 1]] = pos[:, [1, 0]]        # the same swap keeps each corner with its UV ...
    uv2 = uv.copy()
    uv2[:, [0, 1]] = uv[:, [1, 0]]         # ... and the winding CCW
    pos[:, [0, 1]] = pos[:, [1, 0]]
    return Mesh(pos.reshape(-1, 3), m.normals.copy(), uv2.reshape(-1, 2), list(m.face_names))


@pytest.fixture(scope="module")
def mirrored_obj(tmp_path_factory):
    path = tmp_path_factory.mktemp("mesh") / "mirrored.obj"
    write_obj(mirrored_d20(), path)
    return path


def test_mirrored_mesh_really_has_negative_handedness():
    m = mirrored_d20()
    assert np.all(m.tangents()[:, 3] == -1.0)
    assert np.all(d20().tangents()[:, 3] == 1.0)


@pytest.mark.parametrize("which", ["d20", "mirrored"])
def test_normal_view_equals_the_analytic_tbn(render, mirrored_obj, which):
    mesh = d20() if which == "d20" else mirrored_d20()
    scene = dict(BASE, view="normal", mesh="d20" if which == "d20" else str(mirrored_obj))
    for face in (19, 4):     # faces "20" and "5"
        res = render({**scene, **face_on(mesh, face)})
        ok, f, uv, tu, tv, n, want, got = oracle(res, mesh)
        cos = np.sum(want * got, axis=1) / np.linalg.norm(got, axis=1)
        angle = np.degrees(np.arccos(np.clip(cos, -1, 1)))
        assert np.percentile(angle, 99) < 2.0 and np.median(angle) < 0.5, (np.percentile(angle, 99),)
        # Where the map is flat the normal is the face normal.
        flat = np.all(np.abs(bilinear(NMAP, uv) - [0.5, 0.5, 1.0]) < 0.004, axis=1)
        assert flat.sum() > 1000
        # 8 bits cannot store 0.5 exactly: (128, 128, 255) decodes to a 0.3 degree tilt.
        dev = np.linalg.norm(got[flat] - n[flat], axis=1)
        assert dev.max() < 0.02 and np.median(dev) < 0.008, (dev.max(), np.median(dev))


@functools.cache
def cell_gradient(number: int) -> tuple[np.ndarray, np.ndarray]:
    gy, gx = np.gradient(atlas.cell_maps(number)["height"])
    return gy, gx


def downhill(uv: np.ndarray, tu: np.ndarray, tv: np.ndarray) -> np.ndarray:
    """-grad(height) of the raised digits, as a 3D direction in the face plane (not normalised)."""
    out = np.zeros((len(uv), 3))
    px = uv * [layout.WIDTH, layout.HEIGHT]
    x = px[:, 0]
    y = layout.HEIGHT - px[:, 1]                     # atlas rows, y down
    cells = (x // layout.CELL).astype(int) + layout.COLS * (y // layout.CELL).astype(int)
    for cell in np.unique(cells):
        sel = cells == cell
        gy, gx = cell_gradient(int(cell) + 1)
        cx = np.clip((x[sel] % layout.CELL).astype(int), 0, layout.CELL - 1)
        cy = np.clip((y[sel] % layout.CELL).astype(int), 0, layout.CELL - 1)
        # d/du follows +x, d/dv follows -y (v up).
        out[sel] = -(gx[cy, cx][:, None] * tu[sel] - gy[cy, cx][:, None] * tv[sel])
    return out


@pytest.mark.parametrize("which", ["d20", "mirrored"])
def test_flanks_tilt_away_from_the_raised_digits(render, mirrored_obj, which):
    mesh = d20() if which == "d20" else mirrored_d20()
    res = render({**BASE, "view": "normal", "mesh": "d20" if which == "d20" else str(mirrored_obj),
                  **face_on(mesh, 19)})
    ok, f, uv, tu, tv, n, want, got = oracle(res, mesh)
    down = downhill(uv, tu, tv)
    slope = np.linalg.norm(down, axis=1)
    flank = slope > 0.3 * slope.max()
    assert flank.sum() > 200
    tilt = got - n * np.sum(got * n, axis=1, keepdims=True)
    agree = np.sum(tilt[flank] * down[flank], axis=1) > 0
    assert agree.mean() > 0.97, agree.mean()


@pytest.mark.parametrize("which", ["d20", "mirrored"])
@pytest.mark.parametrize("bumps", ["out", "in"])
def test_lit_flank_faces_the_light(render, mirrored_obj, which, bumps):
    mesh = d20() if which == "d20" else mirrored_d20()
    face = 19
    corners = mesh.positions[3 * face:3 * face + 3]
    centre, n = corners.mean(axis=0), mesh.normals[3 * face]
    side = corners[1] - corners[0]
    side /= np.linalg.norm(side)
    scene = {**BASE, "view": "shaded", "mesh": "d20" if which == "d20" else str(mirrored_obj),
             "light": {"position": list(centre + 6 * side + 1.5 * n), "ambient": [0, 0, 0]},
             "material": {"specular": 0.0, "bumps": bumps}, **face_on(mesh, face)}
    res = render(scene)
    ok, f, uv, tu, tv, n_, want, got = oracle(res, mesh)
    down = downhill(uv, tu, tv)
    slope = np.linalg.norm(down, axis=1)
    flank = slope > 0.3 * slope.max()
    lum = res.image[ok][:, :3].mean(axis=1)
    toward = flank & (down @ side > 0.5 * slope)     # raised digit: this flank faces the light
    away = flank & (down @ side < -0.5 * slope)
    assert toward.sum() > 50 and away.sum() > 50
    ratio = lum[toward].mean() / lum[away].mean()
    if bumps == "out":
        assert ratio > 1.3, ratio
    else:
        assert ratio < 1 / 1.3, ratio


def test_grazing_views_stay_finite(render):
    mesh = d20()
    for face, angle in ((19, 88.0), (2, 89.5)):
        c = mesh.positions[3 * face:3 * face + 3].mean(axis=0)
        n = mesh.normals[3 * face]
        t = mesh.positions[3 * face + 1] - mesh.positions[3 * face]
        t -= n * np.dot(n, t)
        t /= np.linalg.norm(t)
        a = np.radians(angle)
        eye = c + 3 * (np.cos(a) * n + np.sin(a) * t)
        for view in ("shaded", "normal", "tangent"):
            res = render({"effects": ["texture", "normalmap"], **LAB_MAP, "view": view, "size": [96, 96],
                          "camera": {"eye": list(eye), "target": list(c)}})
            assert np.isfinite(res.image).all()
            covered = res.image[..., 3] > 0
            assert covered.any()


def test_tangent_view_shows_the_uv_u_direction(render):
    mesh = d20()
    res = render({**BASE, "view": "tangent", **face_on(mesh, 19)})
    ok, f, uv, tu, tv, n, want, got = oracle(res, mesh)
    assert np.abs(got - tu).max() < 0.01


def test_normal_map_is_uploaded_as_unorm(render):
    res = render("lab3-3-normalmap", size=[32, 32], **{"textures.normal": "numberline_nmap_hires.png"})
    nm = [t for t in res.sidecar["textures"] if t["name"] == "normal"]
    assert nm and nm[0]["format"] == "R8G8B8A8_UNORM" and nm[0]["mip_levels"] > 1
    derived = render("lab3-3-normalmap", size=[32, 32]).sidecar["textures"]
    nm = [t for t in derived if t["name"] == "normal"]
    assert nm[0]["format"] == "R16G16B16A16_UNORM" and nm[0]["files"][0].endswith("numberline_df_inv.png")


def test_derived_normal_map_is_the_displacement_relief_at_16_bits():
    """Its normals are those of S = P + s h N on the d20 (the same relief as lab 3.4), and a smooth
    groove wall takes far more distinct values than the 256 levels of an 8-bit map."""
    from vkd20.effects.displacement import height_texels
    from vkd20.effects.normalmap import _d20_texels_per_unit, derived_normals
    from vkd20.scene.schema import load_scene

    scene = load_scene("lab3-3-normalmap")
    height = height_texels(scene)
    tpu = _d20_texels_per_unit(height.shape)
    m = derived_normals(height, scene.displacement.scale, tpu).astype(np.float64) / 65535 * 2 - 1
    # The analytic check in one cell: tangent-space normal of the height field through numpy's gradient.
    rows, cols = slice(100, 400), slice(100, 400)
    h = height.astype(np.float64)[rows, cols] / 65535
    gy, gx = np.gradient(h)
    want = np.stack([-scene.displacement.scale * gx * tpu[0], -scene.displacement.scale * gy * tpu[1],
                     np.ones_like(h)], axis=-1)
    want /= np.linalg.norm(want, axis=-1, keepdims=True)
    assert np.abs(m[rows, cols, :3] - want)[1:-1, 1:-1].max() < 1e-4
    wall = np.abs(m[rows, cols, 0]) > 0.05
    assert wall.sum() > 1000 and len(np.unique(m[rows, cols, 0][wall])) > 2000
    # Engraved (scale < 0): the normal tilts towards the groove's centre, like the displaced surface.
    assert scene.displacement.scale < 0


@pytest.mark.parametrize("effects", [["texture", "normalmap"], ["texture", "envmap", "normalmap"]])
def test_vertex_stage_tbn_matches_the_fragment_stage_on_flat_faces(render, effects):
    """Lab 3.3's alternative: light and view moved to tangent space per vertex. On the d20 every face is
    flat with one frame, so the tangent-space vectors are linear across it and interpolate exactly:
    the image is the fragment-stage TBN's within rounding (docs/porting.md measures the cost)."""
    from vkd20.scene.schema import load_scene, with_overrides

    base = with_overrides(load_scene("lab3-3-normalmap"), size=[128, 128], effects=effects)
    a = render(base, precision="8bit").pixels.astype(int)
    b = render(with_overrides(base, **{"material.tbn": "vertex"}), precision="8bit")
    assert "d20.vert.TANGENTS.TBN_VERTEX.spv" in b.sidecar["shaders"]
    assert np.abs(a - b.pixels.astype(int)).max() <= 1


def test_vertex_stage_tbn_is_refused_with_displacement(tmp_path, capsys):
    from tests.test_cli import assert_scene_fails

    assert_scene_fails(tmp_path, capsys, 'effects = ["normalmap", "displacement"]\n[material]\ntbn = "vertex"',
                       "material.tbn = 'vertex' needs the vertex stage")

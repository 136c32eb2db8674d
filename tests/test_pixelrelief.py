"""Issue 34: relief ray-cast per pixel (vkd20/effects/pixelrelief.py, shaders/glsl/pixelrelief.glsl): the min-depth
quadtree is conservative and exact, the GPU's hits are the numpy ray caster's on the same bilinear surface (uv and
depth readback), a flat map is the flat frame, the depth buffer sees the engraving in both depth modes, and the
frame is the flat die's: 20 triangles, no tessellation, the same fragment invocations."""

from __future__ import annotations

import numpy as np
import pytest
from PIL import Image

from tests.heightfield import Face, bilinear_height
from tests.oracle import interior, pixel_rays, raycast
from tests.test_cli import assert_scene_fails
from vkd20.colour import srgb_decode
from vkd20.effects.pixelrelief import EFFECT, cell_min, hierarchy, mode, relief_texels
from vkd20.effects.pixelrelief import height_texels as relief_height
from vkd20.frame.plan import make_plan
from vkd20.model.loaders import read_mesh
from vkd20.model.mesh import d20
from vkd20.scene.schema import VIEWS, load_scene, scene_from_dict, with_overrides
from vkd20.studies.common import downsample
from vkd20.studies.convergence import close_up_camera

FACE = 19


# ---- the quadtree, on the CPU --------------------------------------------------------------------------

def _brute_node(depth: np.ndarray, level: int, x: int, y: int, shape: tuple[int, int]) -> int:
    """The least depth of the bilinear patches of every cell that node (x, y) of `level` spans (the last node
    of a row or column: everything beyond), from the texels directly."""
    h, w = depth.shape
    k = 1 << level
    x1 = w if x == shape[1] - 1 else (x + 1) * k
    y1 = h if y == shape[0] - 1 else (y + 1) * k
    # cell (i, j) has corners i..i+1, j..j+1, clamped at the last texel
    xs = np.clip(np.arange(x * k, x1 + 1), 0, w - 1)
    ys = np.clip(np.arange(y * k, y1 + 1), 0, h - 1)
    return int(depth[np.ix_(ys, xs)].min())


@pytest.mark.parametrize("shape", [(1, 1), (1, 7), (5, 3), (16, 16), (12, 40), (33, 17), (64, 320)])
def test_every_node_is_the_least_depth_of_the_cells_it_spans(shape):
    rng = np.random.default_rng(sum(shape))
    depth = rng.integers(0, 65536, shape, dtype=np.uint16)
    levels = hierarchy(depth)
    w, h = shape[1], shape[0]
    # a mip chain's sizes: floor halving, at least 1, down to 1 x 1
    want = [(max(1, h >> k), max(1, w >> k)) for k in range(int(np.log2(max(w, h))) + 1)]
    assert [lv.shape for lv in levels] == want
    for k, lv in enumerate(levels):
        for y in range(lv.shape[0]):
            for x in range(lv.shape[1]):
                assert lv[y, x] == _brute_node(depth, k, x, y, lv.shape), (shape, k, x, y)


def test_a_cell_bounds_its_bilinear_patch_from_below():
    rng = np.random.default_rng(3)
    depth = rng.integers(0, 65536, (9, 11), dtype=np.uint16)
    lo = cell_min(depth).astype(np.float64) / 65535
    h = depth.astype(np.float64) / 65535
    # random points of random cells, the bilinear patch as the sampler reads it (clamped): never below the bound
    cx, cy = rng.integers(-1, 11, 4000), rng.integers(-1, 9, 4000)
    fx, fy = rng.random(4000), rng.random(4000)
    uv = np.stack([(cx + fx + 0.5) / 11, (cy + fy + 0.5) / 9], axis=-1)
    got = bilinear_height(h, uv)
    assert (got >= lo[np.clip(cy, 0, 8), np.clip(cx, 0, 10)] - 1e-12).all()


def test_the_uploaded_texture_keeps_displacement_s_map_and_the_quadtree_in_alpha():
    from vkd20.relief.heightfield import with_gradient

    rng = np.random.default_rng(5)
    height = rng.integers(0, 65536, (24, 40), dtype=np.uint16)
    for engraved in (True, False):
        base, chain = relief_texels(height, engraved)
        assert np.array_equal(base[..., :3], with_gradient(height)[..., :3])       # the same per-pixel normals
        depth = height if engraved else 65535 - height
        levels = hierarchy(depth)
        assert np.array_equal(base[..., 3], levels[0])
        assert [c.shape[:2] for c in chain] == [lv.shape for lv in levels[1:]]
        assert all(np.array_equal(c[..., 3], lv) for c, lv in zip(chain, levels[1:], strict=True))


# ---- the GPU's hits against the numpy ray caster -------------------------------------------------------

def _write_map(path, height: np.ndarray) -> None:
    Image.fromarray(np.ascontiguousarray(height[::-1])).save(path)     # row 0 of the file at v = 1


SQUARE = [(-1, -1, 0, 0), (1, -1, 1, 0), (1, 1, 1, 1), (-1, -1, 0, 0), (1, 1, 1, 1), (-1, 1, 0, 1)]   # x y u v


def _squares(path, squares) -> None:
    """An OBJ of squares facing +z, two triangles each: squares is [(six corners (x, y, u, v), z), ...]."""
    corners = [(x, y, z, u, v) for six, z in squares for x, y, u, v in six]
    lines = [f"v {x} {y} {z}" for x, y, z, _, _ in corners] + [f"vt {u} {v}" for *_, u, v in corners]
    lines += [f"f {i}/{i} {i + 1}/{i + 1} {i + 2}/{i + 2}" for i in range(1, len(corners) + 1, 3)]
    path.write_text("\n".join(lines) + "\n")


def _quad(path) -> None:
    """A 2 x 2 square facing +z, uv [0, 1]^2: a user's map reaches every edge of it."""
    _squares(path, [(SQUARE, 0)])


def _hits_against_the_oracle(render, scene: dict, faces: list[int]):
    """(uv error in texels, depth error in world units, pixels compared) of the uv view and the depth
    readback against tests/heightfield.py's first hit on the same filtered map, over `faces`' interiors."""
    s = scene_from_dict(scene)
    hmap = relief_height(s).astype(np.float64) / 65535
    uvs = render({**scene, "view": "uv"})
    depth = render.renderer.render(s, depth=True).depth
    mesh = d20() if s.mesh == "d20" else read_mesh(s.resolve(s.mesh))
    positions = mesh.world_positions()
    o, d = pixel_rays(uvs.sidecar)
    flat = raycast(positions, o, d)
    uv_err, z_err = [], []
    view = np.array(uvs.sidecar["matrices"]["view"]) @ np.array(uvs.sidecar["matrices"]["model"])
    for f in faces:
        face = Face(positions[3 * f:3 * f + 3], mesh.uvs[3 * f:3 * f + 3], hmap, s.pixelrelief.scale)
        hit, _, x, uv_true = face.hit(o.reshape(-1, 3), d.reshape(-1, 3))
        ok = hit & interior(flat["face"], 2).ravel() & (flat["face"].ravel() == f)
        uv = uvs.image[..., :2].reshape(-1, 2)
        uv_err.append((np.abs(uv - uv_true) * np.array(hmap.shape[::-1])).max(axis=1)[ok])
        z_true = -(np.c_[x, np.ones(len(x))] @ view.T)[:, 2]
        z_err.append(np.abs(depth.reshape(-1) - z_true)[ok])
    return np.concatenate(uv_err), np.concatenate(z_err)


@pytest.fixture
def render_with_renderer(render, renderer):
    render.renderer = renderer
    return render


@pytest.mark.parametrize("angle", [0, 45, 70])
def test_the_rays_meet_the_bilinear_surface_the_oracle_meets(render_with_renderer, angle):
    scene = {"effects": ["texture", "pixelrelief"], "samples": 1, "size": [128, 128],
             "camera": close_up_camera(angle, 1.2, FACE)}
    uv_err, z_err = _hits_against_the_oracle(render_with_renderer, scene, [FACE])
    assert len(uv_err) > 3000
    # exact per cell: float32 rounding only, up to the few rays that graze a ridge (a different first hit)
    assert np.percentile(uv_err, 50) < 0.01, np.percentile(uv_err, 50)
    assert np.percentile(uv_err, 99) < 0.05, np.percentile(uv_err, 99)
    assert np.percentile(z_err, 99) < 2e-4, np.percentile(z_err, 99)      # world units; the engraving is 0.1 deep
    assert (z_err > 1e-3).mean() < 0.005


@pytest.mark.parametrize("scale,depth_mode", [(-0.15, "reversed"), (0.15, "reversed"), (-0.15, "standard"),
                                              (0.15, "standard")])
def test_random_rays_on_a_random_map_that_reaches_the_edges(render_with_renderer, tmp_path, scale, depth_mode):
    """A user's map whose relief reaches every edge of a square mapped to uv [0, 1]^2: the sampler clamps it and
    so does the ray, engraved and raised, with either depth mapping."""
    rng = np.random.default_rng(7)
    coarse = rng.random((6, 6))
    fine = np.kron(coarse, np.ones((8, 8)))[:40, :40]           # plateaus and steps, blurred by the load's Gaussian
    _write_map(tmp_path / "map.png", (fine * 65535).astype(np.uint16))
    _quad(tmp_path / "quad.obj")
    scene = {"effects": ["pixelrelief"], "samples": 1, "size": [112, 112], "mesh": str(tmp_path / "quad.obj"),
             "textures": {"pixel_relief": str(tmp_path / "map.png")}, "pixelrelief": {"scale": scale},
             "camera": {"eye": [1.3, -0.9, 2.2], "target": [0.0, 0.0, 0.0], "fov_y": 60.0, "depth": depth_mode}}
    uv_err, z_err = _hits_against_the_oracle(render_with_renderer, scene, [0, 1])
    assert len(uv_err) > 2500
    assert np.percentile(uv_err, 50) < 0.01
    assert np.percentile(uv_err, 98) < 0.05, np.percentile(uv_err, 98)
    assert np.percentile(z_err, 98) < 2e-4, np.percentile(z_err, 98)


# ---- what the frame is -----------------------------------------------------------------------------

FLAT = {"effects": ["texture", "envmap"], "samples": 1, "size": [96, 96], "sampler": {"mipmap": "none"}}


def test_a_map_of_zeros_is_the_flat_frame(render, renderer, tmp_path):
    _write_map(tmp_path / "zeros.png", np.zeros((64, 320), np.uint16))
    flat = render(FLAT, precision="8bit").pixels
    scene = {**FLAT, "effects": ["texture", "envmap", "pixelrelief"],
             "textures": {"pixel_relief": str(tmp_path / "zeros.png")}}
    got = render(scene, precision="8bit").pixels
    assert np.abs(flat.astype(int) - got.astype(int)).max() <= 1
    d_flat = renderer.render(scene_from_dict(FLAT), depth=True).depth
    d_got = renderer.render(scene_from_dict(scene), depth=True).depth
    assert np.array_equal(np.isinf(d_flat), np.isinf(d_got))
    fin = np.isfinite(d_flat)
    assert np.abs(d_flat[fin] - d_got[fin]).max() < 1e-5


@pytest.mark.parametrize("effect", ["pixelrelief", "displacement", "meshrelief"])
def test_a_level_map_leaves_the_face_s_normal_exactly(render, tmp_path, effect):
    """A map of one height has a zero gradient everywhere: each technique's per-pixel normal (read from the
    map's encoded gradient, vkd20.relief.heightfield.with_gradient) is the face's own, to float rounding.
    A decode half a 16-bit code off (0.5 for the 32768 that encodes zero) tilts it by ~1e-4 at this size."""
    obj = tmp_path / "square.obj"
    _quad(obj)
    _write_map(tmp_path / "level.png", np.full((1024, 1024), 20000, np.uint16))
    key = {"pixelrelief": "pixel_relief", "displacement": "displacement", "meshrelief": "relief_mesh"}[effect]
    res = render({"mesh": str(obj), "effects": [effect], "view": "normal", "samples": 1, "size": [64, 64],
                  "textures": {key: str(tmp_path / "level.png")},
                  "camera": {"eye": [1.0, -1.5, 2.5], "target": [0.0, 0.0, 0.0], "fov_y": 60.0}})
    covered = res.image[..., 3] > 0.5
    n = res.image[..., :3][covered] * 2.0 - 1.0
    assert covered.sum() > 1000
    err = np.abs(n - [0.0, 0.0, 1.0])
    # pixelrelief's frame is the screen derivatives' Jacobian: float rounding up to ~1.2e-5 at single pixels
    assert err.max() < 3e-5 and err.mean() < 3e-6, (err.max(), err.mean())


def test_scale_zero_is_the_flat_frame(render):
    flat = render(FLAT, precision="8bit").pixels
    got = render({**FLAT, "effects": ["texture", "envmap", "pixelrelief"], "pixelrelief": {"scale": 0.0}},
                 precision="8bit").pixels
    assert np.abs(flat.astype(int) - got.astype(int)).max() <= 1


def test_the_frame_is_the_flat_die_s_draw(render):
    res = render("pixelrelief", size=[96, 96])
    flat = render({**FLAT, "samples": 4}, size=[96, 96])
    s = res.sidecar
    assert s["stages"] == ["vertex", "fragment"]
    assert "tessellationShader" not in s["device"]["features"]
    st = s["pipeline_statistics"]
    assert st["tessellation_evaluation_shader_invocations"] == 0
    assert st["clipping_invocations"] == st["input_assembly_primitives"] == 20
    assert st["fragment_shader_invocations"] == flat.sidecar["pipeline_statistics"]["fragment_shader_invocations"]
    binding = next(b for b in s["bindings"] if b["name"] == "relief_map")
    assert binding == {"binding": 6, "name": "relief_map", "type": "sampler2D", "stages": ["fragment"]}
    tex = next(t for t in s["textures"] if t["name"] == "pixel relief")
    assert tex["format"] == "R16G16B16A16_UNORM"
    assert tex["mip_levels"] == 13                       # 5120 x 1024 down to 1 x 1: the quadtree
    assert [t["name"] for t in s["textures"]] == ["albedo", "environment", "pixel relief"]


def test_the_depth_readback_sees_the_engraving_as_the_tessellated_surface(renderer):
    """The depth readback (render(depth=True): the depth view of the shaded point, not the depth buffer, which
    the test with a square under the relief checks) at a close-up and at the default camera against the
    converged tessellated surface (the reference of every study): the same engraving, within a small fraction
    of its depth."""
    from vkd20.studies.common import converged

    for cam in (close_up_camera(60, 1.2, FACE), None):
        base = with_overrides(load_scene("full"), size=[128, 128], samples=1,
                              effects=["texture", "envmap", "displacement"])
        if cam is not None:
            base = with_overrides(base, camera=cam)
        ref = renderer.render(with_overrides(converged(base), samples=1), depth=True).depth
        got = renderer.render(with_overrides(base, effects=["texture", "envmap", "pixelrelief"]), depth=True).depth
        flat = renderer.render(with_overrides(base, effects=["texture", "envmap"]), depth=True).depth
        both = np.isfinite(ref) & np.isfinite(got) & np.isfinite(flat)
        ref, got, flat = ref[both], got[both], flat[both]
        engraved = ref - flat > 0.02                           # where the engraving is deep
        assert engraved.sum() > 100
        err = np.abs(got - ref)
        assert np.median(err) < 1e-3 and np.percentile(err, 95) < 0.01, (np.median(err), np.percentile(err, 95))
        assert np.median((got - flat)[engraved]) > 0.02        # behind the face, as deep as the reference


def test_rays_entering_a_flat_cell_take_no_turn_of_the_loop(render, renderer):
    """The entry test before the loop: a ray whose first cell has four heights 0 is the face at once (0 turns,
    its uv the face's own), and every hit in a cell with relief came through the loop (at least 1 turn)."""
    scene = {"effects": ["texture", "pixelrelief"], "samples": 1, "size": [128, 128]}
    s = scene_from_dict(scene)
    turns = np.rint(render({**scene, "view": "steps"}).image[..., 0] * s.pixelrelief.max_steps)
    uv = render({**scene, "view": "uv"}).image[..., :2].astype(np.float64)
    die = np.isfinite(renderer.render(s, depth=True).depth)
    depth = relief_height(s)                      # engraved: the depth below the face is the height itself
    h, w = depth.shape
    cell = np.floor(uv * [w, h] - 0.5).astype(int)
    x0, x1 = np.clip(cell[..., 0], 0, w - 1), np.clip(cell[..., 0] + 1, 0, w - 1)
    y0, y1 = np.clip(cell[..., 1], 0, h - 1), np.clip(cell[..., 1] + 1, 0, h - 1)
    flat_cell = (depth[y0, x0] == 0) & (depth[y0, x1] == 0) & (depth[y1, x0] == 0) & (depth[y1, x1] == 0)
    no_turn = die & (turns == 0)
    relief = die & ~flat_cell
    assert no_turn.sum() > 0.4 * die.sum() and relief.sum() > 300, (no_turn.sum(), relief.sum(), die.sum())
    assert flat_cell[no_turn].mean() > 0.995          # (a few uvs on a cell's border round to its neighbour)
    assert (turns[relief] >= 1).mean() > 0.995


@pytest.mark.parametrize("depth_mode", ["reversed", "standard"])
def test_the_depth_buffer_holds_the_hit_a_surface_inside_the_engraving_shows_through(render, tmp_path, depth_mode):
    """gl_FragDepth itself, through the depth test: a second square lies under the relief square, half as deep as
    the engraving's floor. It must show exactly where the ray's hit (the numpy oracle's) lies behind it, which it
    cannot where the depth buffer holds the face (as parallax leaves it) or a wrong depth."""
    depth = np.zeros((64, 64))
    depth[20:44, 16:48] = 1.0                                     # one engraved box, blurred by the load
    _write_map(tmp_path / "box.png", (depth * 65535).astype(np.uint16))
    under = [(0.8 * x, 0.8 * y, 0.02, 0.02) for x, y, _, _ in SQUARE]   # one uv where the map is 0: a flat square
    _squares(tmp_path / "two.obj", [(SQUARE, 0), (under, -0.1)])
    mesh = read_mesh(tmp_path / "two.obj")
    positions = mesh.world_positions()
    gap = positions[0, 2] - positions[6, 2]                     # the second square's depth under the first
    centre = positions[6:, :2].mean(axis=0)
    half = 0.95 * np.abs(positions[6:, :2] - centre).max()
    scene = {"effects": ["pixelrelief"], "samples": 1, "size": [112, 112], "mesh": str(tmp_path / "two.obj"),
             "textures": {"pixel_relief": str(tmp_path / "box.png")}, "pixelrelief": {"scale": float(-2 * gap)},
             "camera": {"eye": [0.5, -0.7, 2.6], "target": [0.0, 0.0, 0.0], "fov_y": 50.0, "depth": depth_mode}}
    s = scene_from_dict(scene)
    uvs = render({**scene, "view": "uv"})
    shows = (np.abs(uvs.image[..., :2] - 0.02) < 0.004).all(axis=-1).ravel()      # the second square's uv
    o, d = pixel_rays(uvs.sidecar)
    hmap = relief_height(s).astype(np.float64) / 65535
    behind = np.zeros(shows.shape, bool)
    sure = np.zeros(shows.shape, bool)
    for f in (0, 1):
        face = Face(positions[3 * f:3 * f + 3], mesh.uvs[3 * f:3 * f + 3], hmap, s.pixelrelief.scale)
        hit, _, x, _ = face.hit(o.reshape(-1, 3), d.reshape(-1, 3))
        inside = (np.abs(x[:, :2] - centre) < half).all(axis=1)     # the ray's hit over the second square
        below = positions[0, 2] - x[:, 2]                      # how deep the hit lies under the face
        behind |= hit & inside & (below > gap)
        sure |= hit & inside & (np.abs(below - gap) > 0.1 * gap)   # not where the wall crosses the square's plane
    assert behind.sum() > 400 and (sure & ~behind).sum() > 2000, (behind.sum(), (sure & ~behind).sum())
    assert (shows[sure] == behind[sure]).mean() > 0.995, (shows[sure] != behind[sure]).sum()


def test_the_declared_depth_direction_follows_the_relief_and_the_depth_mapping():
    def defines(scale, depth):
        s = with_overrides(load_scene("pixelrelief"), camera={"depth": depth}, pixelrelief={"scale": scale})
        return dict(mode(s).stage("fragment"))

    assert "RELIEF_DEPTH_LESS" in defines(-0.1, "reversed")          # behind the face: smaller reversed depth
    assert "RELIEF_DEPTH_GREATER" in defines(-0.1, "standard")
    assert "RELIEF_DEPTH_GREATER" in defines(0.1, "reversed")        # bumps: in front of the face
    assert "RELIEF_DEPTH_LESS" in defines(0.1, "standard")


def test_out_of_steps_the_ray_stops_where_it_got_and_stays_finite(render):
    res = render("pixelrelief", size=[64, 64], pixelrelief={"max_steps": 1})
    assert np.isfinite(res.image).all()
    plan = make_plan(with_overrides(load_scene("pixelrelief"), pixelrelief={"max_steps": 1}))
    assert plan.stages == ["vertex", "fragment"]


def test_the_effect_is_in_the_registry_and_excludes_the_other_relief_techniques():
    assert set(EFFECT.excludes) == {"displacement", "parallax", "meshrelief"}


@pytest.mark.parametrize("toml,expect", [
    ('effects = ["pixelrelief", "displacement"]', "pixelrelief and displacement are two ways"),
    ('effects = ["pixelrelief", "meshrelief"]', "pixelrelief and meshrelief are two ways"),
    ("[pixelrelief]\nmax_steps = 0", "pixelrelief.max_steps: must be >= 1"),
    ("[pixelrelief]\nstart_level = 2.5", "pixelrelief.start_level: expected an integer"),
    ("[pixelrelief]\nscale = nan", "pixelrelief.scale: must be finite"),
    ("[pixelrelief]\nrim_rays = 4", "pixelrelief.rim_rays: expected true or false"),
    ('effects = ["pixelrelief"]\n[textures]\npixel_relief = "missing.png"', "missing.png"),
])
def test_bad_pixelrelief_keys_are_one_line_errors(tmp_path, capsys, toml, expect):
    assert_scene_fails(tmp_path, capsys, toml, expect)


def test_rim_rays_move_rim_pixels_towards_the_supersampled_image(renderer):
    """Where rim rays change a pixel, it is closer to the same view rendered at twice the size and averaged
    2x2 (the ray cast supersampled) than one ray per pixel is: mean error at those pixels at most 0.7x (about
    0.47x at the 0 and 80 degree close-ups; sampling outside the pixel or dropping rays raises it)."""
    for cam in (0, 80):
        base = with_overrides(load_scene("full"), size=[256, 256], camera=close_up_camera(cam, 1.2))
        one = renderer.render(base).image[..., :3]
        rim = renderer.render(with_overrides(base, **{"pixelrelief.rim_rays": True})).image[..., :3]
        ss = downsample(renderer.render(with_overrides(base, size=[512, 512])).image, 2)[..., :3]
        assert np.isfinite(one).all() and np.isfinite(rim).all() and np.isfinite(ss).all()
        changed = np.abs(rim - one).max(axis=-1) > 1e-6
        assert changed.sum() > 100, (cam, changed.sum())
        ratio = np.abs(rim - ss)[changed].mean() / np.abs(one - ss)[changed].mean()
        assert ratio < 0.7, (cam, ratio)


@pytest.mark.parametrize("view", [v for v in VIEWS if v != "shaded"])
def test_rim_rays_leave_the_data_views_alone(renderer, view):
    """A view other than the shaded one is data (or, for albedo, the material alone): rim rays, which average
    four rays' shading across a rim, are for the shaded view only, so at a close-up where they change the
    shaded image every other view is the one without them, bit for bit."""
    base = with_overrides(load_scene("full"), size=[256, 256], camera=close_up_camera(80, 1.2))
    rim = with_overrides(base, **{"pixelrelief.rim_rays": True})
    off = renderer.render(with_overrides(base, view=view)).image
    on = renderer.render(with_overrides(rim, view=view)).image
    assert np.isfinite(off).all() and np.isfinite(on).all()
    assert np.array_equal(off, on), (view, int((off != on).any(axis=-1).sum()))


def test_rim_rays_change_only_pixels_at_occluding_rims_of_magnified_views(renderer):
    """pixelrelief.rim_rays: four more rays only where the hit's distance jumps inside a 2x2 quad, the colour
    steps there (PR_RIM_CONTRAST, 0.02 linear) and the view magnifies the map. At the default camera (no pixel
    magnifies it) the image is the one without them, bit for bit; at two close-ups some pixels change, every one
    of them next to a jump in the depth readback (several times the die's median step between neighbours) and
    in a quad whose colours, without rim rays, step by more than the gate less 8-bit rounding; the depth readback
    itself does not change (the pixel's own ray alone writes it)."""
    for cam in (None, 0, 80):
        base = with_overrides(load_scene("full"), size=[256, 256])
        if cam is not None:
            base = with_overrides(base, camera=close_up_camera(cam, 1.2))
        rim = with_overrides(base, **{"pixelrelief.rim_rays": True})
        off = renderer.render(base, precision="8bit").rgba8.astype(int)
        on = renderer.render(rim, precision="8bit").rgba8.astype(int)
        depth, depth_rim = renderer.render(base, depth=True).depth, renderer.render(rim, depth=True).depth
        assert np.array_equal(np.isfinite(depth), np.isfinite(depth_rim))
        die = np.isfinite(depth)
        assert np.array_equal(depth[die], depth_rim[die])
        changed = np.abs(on - off).max(axis=-1) > 0
        if cam is None:
            assert not changed.any(), changed.sum()
            continue
        assert changed.sum() > 100, (cam, changed.sum())
        d = np.where(die, depth, 0.0)
        step = np.zeros_like(d)                     # the largest depth step to a 4-neighbour, then widened by 1 px
        dx, dy = np.abs(np.diff(d, axis=1)), np.abs(np.diff(d, axis=0))
        step[:, :-1] = np.maximum(step[:, :-1], dx)      # (one by one: the slices overlap)
        step[:, 1:] = np.maximum(step[:, 1:], dx)
        step[:-1] = np.maximum(step[:-1], dy)
        step[1:] = np.maximum(step[1:], dy)
        near = step.copy()
        for shift in ((1, 0), (-1, 0), (0, 1), (0, -1)):
            near = np.maximum(near, np.roll(step, shift, axis=(0, 1)))
        assert near[changed].min() > 2.5 * np.median(step[die]), (cam, near[changed].min(), np.median(step[die]))
        # the colour gate: the step to the pixel's neighbours in its 2x2 quad (x ^ 1, y ^ 1), linear, as dFdx
        # and dFdy see it; two 8-bit roundings move it by up to 0.009 near white
        lin = srgb_decode(off[..., :3] / 255.0)
        ys, xs = np.indices(changed.shape)
        contrast = np.maximum(np.abs(lin - lin[ys, xs ^ 1]), np.abs(lin - lin[ys ^ 1, xs])).max(axis=-1)
        assert contrast[changed].min() > 0.02 - 0.01, (cam, contrast[changed].min())

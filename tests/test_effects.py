"""Issue 6: a scene pays only for the effects it names, provably (sidecar, statistics, files, counters)."""

from __future__ import annotations

import numpy as np
import pytest
from PIL import Image

from tests.test_cli import assert_one_line_error, assert_scene_fails, run_cli
from vkd20.frame.spirv import SPV_DIR
from vkd20.renderer import Renderer
from vkd20.scene.schema import DATA_DIR, load_scene, preset_names, with_overrides
from vkd20.textures import diskcache

EXPECT = {
    "lab3-1-texture": (["vertex", "fragment"], ["Frame", "albedo_map"], ["albedo"]),
    "lab3-2-envmap": (["vertex", "fragment"], ["Frame", "albedo_map", "environment"], ["albedo", "environment"]),
    "lab3-3-normalmap": (["vertex", "fragment"], ["Frame", "albedo_map", "normal_map"], ["albedo", "normal"]),
    "lab3-4-displacement": (["vertex", "tessellation_control", "tessellation_evaluation", "fragment"],
                            ["Frame", "albedo_map", "environment", "displacement_map"],
                            ["albedo", "environment", "displacement"]),
    "lab3-4-as-written": (["vertex", "tessellation_control", "tessellation_evaluation", "fragment"],
                          ["Frame", "albedo_map", "environment", "displacement_map"],
                          ["albedo", "environment", "displacement"]),
    "parallax": (["vertex", "fragment"], ["Frame", "albedo_map", "environment", "height_map"],
                 ["albedo", "environment", "height"]),
    "tessellated": (["vertex", "tessellation_control", "tessellation_evaluation", "fragment"],
                    ["Frame", "albedo_map", "environment", "displacement_map"],
                    ["albedo", "environment", "displacement"]),
    "full": (["vertex", "fragment"], ["Frame", "albedo_map", "environment", "relief_map"],
             ["albedo", "environment", "pixel relief"]),
}


def test_presets_are_shipped():
    assert set(preset_names()) >= set(EXPECT)
    assert load_scene(None) == load_scene("full")


@pytest.mark.parametrize("preset", sorted(EXPECT))
def test_sidecar_lists_exactly_what_the_effects_need(render, preset):
    res = render(preset, size=[48, 48])
    s = res.sidecar
    stages, bindings, textures = EXPECT[preset]
    assert s["stages"] == stages
    assert [b["name"] for b in s["bindings"]] == bindings
    assert [t["name"] for t in s["textures"]] == textures
    tess = "displacement" in s["effects"]
    assert ("tessellationShader" in s["device"]["features"]) == tess
    st = s["pipeline_statistics"]
    if not tess:
        assert st["tessellation_control_shader_patches"] == 0
        assert st["tessellation_evaluation_shader_invocations"] == 0
        assert st["clipping_invocations"] == st["input_assembly_primitives"] == 20
    else:
        assert st["tessellation_evaluation_shader_invocations"] > 0
    # Only the compiled code of the enabled effects is in the pipeline: the SPIR-V carries no name of
    # a disabled effect's sampler.
    frag = next(n for n in s["shaders"] if n.startswith("d20.frag"))
    code = (SPV_DIR / frag).read_bytes()
    for effect, name in (("texture", b"albedo_map"), ("envmap", b"environment"), ("normalmap", b"normal_map"),
                         ("parallax", b"height_map")):
        assert (name in code) == (effect in s["effects"]), (frag, name)


NEUTRAL = [
    ("envmap", {"material.reflectivity": 0.0}, 0),
    ("normalmap", {"textures.normal": "FLAT"}, 3),
    ("displacement", {"displacement.scale": 0.0}, 1),
]


@pytest.fixture(scope="module")
def flat_normal_map(tmp_path_factory):
    p = tmp_path_factory.mktemp("flat") / "flat.png"
    Image.new("RGB", (64, 64), (128, 128, 255)).save(p)
    return p


@pytest.mark.parametrize("effect,neutral,atol", NEUTRAL, ids=[n[0] for n in NEUTRAL])
def test_a_neutralised_effect_leaves_the_texture_only_pixels_alone(render, flat_normal_map, effect, neutral,
                                                                   atol):
    base = with_overrides(load_scene("lab3-1-texture"), size=[160, 160], samples=1)
    ref = render(base, precision="8bit")
    neutral = {k: (str(flat_normal_map) if v == "FLAT" else v) for k, v in neutral.items()}
    got = render(base, precision="8bit", effects=["texture", effect], **neutral)
    a, b = ref.pixels.astype(int), got.pixels.astype(int)
    diff = np.abs(a - b).max(axis=-1)
    assert np.mean(diff > atol) < 0.003, (effect, np.mean(diff > atol), diff.max())


def test_unused_asset_paths_are_never_opened(render, tmp_path, monkeypatch):
    corrupt = tmp_path / "corrupt.png"
    corrupt.write_bytes(b"not a png at all")
    opened = []
    real_open = Image.open
    monkeypatch.setattr(Image, "open", lambda p, *a, **k: (opened.append(str(p)), real_open(p, *a, **k))[1])
    scene = with_overrides(load_scene("lab3-1-texture"), size=[32, 32], **{
        "textures.normal": str(corrupt), "textures.displacement": str(tmp_path / "missing.png"),
        "textures.environment": str(tmp_path / "no-such-cube"),
        "textures.albedo": str(DATA_DIR / "numberline_hires.png")})
    monkeypatch.setenv("VKD20_CACHE_DIR", str(tmp_path / "cache"))     # an empty disk cache: the albedo is decoded
    diskcache.reset_shared()
    fresh = Renderer()          # its own texture cache, so the albedo really is read again
    try:
        res = fresh.render(scene)
    finally:
        fresh.close()
        diskcache.reset_shared()
    assert np.isfinite(res.image).all()
    assert [p.rsplit("/", 1)[1] for p in opened] == ["numberline_hires.png"]


def test_a_corrupt_asset_fails_once_an_effect_uses_it(tmp_path, capsys):
    corrupt = tmp_path / "corrupt.png"
    corrupt.write_bytes(b"not a png at all")
    scene = tmp_path / "s.toml"
    scene.write_text(f'effects = ["texture"]\n[textures]\nnormal = "{corrupt}"\n')
    out = tmp_path / "ok.png"
    code, _, err = run_cli(capsys, "render", "--scene", str(scene), "-o", str(out), "--size", "16x16")
    assert code == 0 and out.exists(), err
    out2 = tmp_path / "bad.png"
    code, _, err = run_cli(capsys, "render", "--scene", str(scene), "-o", str(out2), "--size", "16x16",
                           "--effects", "texture,normalmap")
    assert_one_line_error(code, err, "cannot decode image")
    assert not out2.exists()


def test_frames_reuse_pipelines_textures_and_devices():
    from vkd20.scene.camera import orbit_eye

    scene = with_overrides(load_scene("tessellated"), size=[48, 48], samples=1)
    with Renderer() as r:
        for i in range(6):
            r.render(with_overrides(scene, **{"camera.eye": orbit_eye(60 * i, 20, 4.0)}))
        c = dict(r.counters)
    assert c["frames"] == 6
    assert c["devices_created"] == 1
    assert c["pipelines_created"] == 3            # the die, its flat patches' plain pipeline, the background
    assert c["textures_uploaded"] == 3            # albedo, environment, displacement


def test_each_feature_set_gets_its_own_device():
    with Renderer() as r:
        a = r.render(with_overrides(load_scene("lab3-1-texture"), size=[16, 16]))
        b = r.render(with_overrides(load_scene("lab3-4-displacement"), size=[16, 16]))
        r.render(with_overrides(load_scene("lab3-1-texture"), size=[16, 16]))
        assert r.counters["devices_created"] == 2
    assert a.sidecar["device"]["features"] == ["pipelineStatisticsQuery"]
    assert "tessellationShader" in b.sidecar["device"]["features"]


def test_a_scene_can_name_an_obj_mesh(render, tmp_path, capsys):
    obj = tmp_path / "tri.obj"
    obj.write_text("v -1 -1 0\nv 1 -1 0\nv 0 1 0\nvt 0 0\nvt 1 0\nvt 0.5 1\nf 1/1 2/2 3/3\n")
    res = render({"effects": ["texture", "normalmap"], "mesh": str(obj), "size": [64, 64], "samples": 1,
                  "camera": {"eye": [0, 0, 3]}})
    assert res.sidecar["pipeline_statistics"]["input_assembly_primitives"] == 1
    assert (res.image[..., 3] > 0.5).sum() > 300


@pytest.mark.parametrize("text,expect", [
    ("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 0\n", "vertex index 0 (OBJ counts from 1"),
    ("v 0 0\n", "v needs 3 numbers"),
    ("v 0 0 0\nvt 0 0\nf 1/1 2/1 9/1\n", "vertex index 2 is out of range (1 v lines before this one)"),
    ("# nothing\n", "no faces"),
    ("v a b c\n", "bad OBJ line"),
])
def test_bad_obj_is_a_one_line_error(tmp_path, capsys, text, expect):
    obj = tmp_path / "bad.obj"
    obj.write_text(text)
    assert_scene_fails(tmp_path, capsys, f'effects = ["texture"]\nmesh = "{obj}"\n', expect)


def _dialects(m) -> dict[str, str]:
    """One mesh in several OBJ dialects: the numpy reader takes the regular ones, the line reader the rest."""
    n = len(m.positions)
    v = "".join(f"v {x!r} {y!r} {z!r}\n" for x, y, z in m.positions.tolist())
    vt = "".join(f"vt {u!r} {w!r}\n" for u, w in m.uvs.tolist())
    vn = "".join(f"vn {x!r} {y!r} {z!r}\n" for x, y, z in m.normals.tolist())
    tri = range(1, n, 3)
    return {
        "v/vt": v + vt + "".join(f"f {i}/{i} {i + 1}/{i + 1} {i + 2}/{i + 2}\n" for i in tri),
        "v/vt/vn": v + vt + vn + "".join(f"f {i}/{i}/{i} {i + 1}/{i + 1}/{i + 1} {i + 2}/{i + 2}/{i + 2}\n"
                                         for i in tri),
        "crlf+comments": ("# a comment line\r\n" + (v + vt).replace("\n", "\r\n")
                          + "".join(f"f {i}/{i} {i + 1}/{i + 1} {i + 2}/{i + 2}\r\n" for i in tri)),
        "inline-comment": v.replace("\n", " # c\n", 1) + vt + "".join(
            f"f {i}/{i} {i + 1}/{i + 1} {i + 2}/{i + 2}\n" for i in tri),
        "relative": v + vt + "".join(f"f {i - n - 1}/{i - n - 1} {i - n}/{i - n} {i - n + 1}/{i - n + 1}\n"
                                     for i in tri),
        "vt-uvw": v + vt.replace("\n", " 0\n") + "".join(f"f {i}/{i} {i + 1}/{i + 1} {i + 2}/{i + 2}\n"
                                                         for i in tri),
    }


@pytest.mark.parametrize("dialect", ["v/vt", "v/vt/vn", "crlf+comments", "inline-comment", "relative", "vt-uvw"])
def test_obj_dialects_read_the_same(tmp_path, dialect):
    from vkd20.model.mesh import d20
    from vkd20.model.obj import read_obj

    m = d20()
    path = tmp_path / "m.obj"
    path.write_bytes(_dialects(m)[dialect].encode())
    got = read_obj(path)
    assert np.array_equal(got.positions, m.positions) and np.array_equal(got.uvs, m.uvs)
    assert np.allclose(got.normals, m.normals, atol=1e-12)


def test_obj_groups_name_the_faces(tmp_path):
    from vkd20.model.mesh import d20
    from vkd20.model.obj import read_obj, write_obj

    path = tmp_path / "d20.obj"
    write_obj(d20(), path)
    assert read_obj(path).face_names == d20().face_names
    path.write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nvt 0 0\nvt 1 0\nvt 0 1\nf 1/1 2/2 3/3\ng top\nf 1/1 2/2 3/3\n"
                    "g\nf 1/1 2/2 3/3\n")
    assert read_obj(path).face_names == ["g0", "top", "top"]


def test_no_effect_is_named_outside_its_module():
    """scene, plan, spirv and the renderer are derived from the registry: no effect's name appears in
    their code (as a string or an identifier; comments may name them)."""
    import ast
    import io
    import tokenize
    from pathlib import Path

    import vkd20
    from vkd20.effects import registry

    names = set(registry())
    assert {"texture", "envmap", "normalmap", "parallax", "displacement"} <= names
    root = Path(vkd20.__file__).parent
    modules = ("scene/schema.py", "frame/plan.py", "frame/spirv.py",
               *(str(p.relative_to(root)) for p in sorted((root / "renderer").glob("*.py"))))
    for module in modules:
        found = []
        for tok in tokenize.generate_tokens(io.StringIO((root / module).read_text()).readline):
            if tok.type == tokenize.NAME and tok.string in names:
                found.append((tok.start[0], tok.string))
            elif tok.type == tokenize.STRING and not tok.string.startswith(('"""', "f")):
                value = ast.literal_eval(tok.string)
                if isinstance(value, str) and any(value == n or value.startswith(f"{n}.") for n in names):
                    found.append((tok.start[0], tok.string))
        assert not found, f"{module} names effects: {found}"


def test_every_declared_key_is_a_scene_key_with_its_check(tmp_path, capsys):
    from vkd20.effects import registry
    from vkd20.scene.schema import Scene

    s = Scene()
    for effect in registry().values():
        for key in effect.scene_keys:
            table, _, name = key.partition(".")
            assert hasattr(getattr(s, table), name), key
        for key, (default, _) in effect.keys.items():
            table, _, name = key.partition(".")
            assert getattr(getattr(s, table), name) == default
    # a declared check is the one that runs
    assert_scene_fails(tmp_path, capsys, "[material]\nreflectivity = 2", "material.reflectivity: must be <= 1")


def test_info_keys_lists_every_declared_key(capsys):
    code, out, err = run_cli(capsys, "info", "--keys")
    assert code == 0, err
    for line in ("parallax.max_steps = 32", "textures.height = 'numberline_df_inv.png'",
                 "material.reflectivity = 0.25", "displacement.subdivide = 16"):
        assert line in out

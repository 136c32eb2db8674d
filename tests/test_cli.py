"""The command line: outputs, sidecars, and one-line errors (exit 2, no traceback, no file) on bad input."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from vkd20.cli import main
from vkd20.frame.spirv import SPV_DIR, stale_variants
from vkd20.model.mesh import d20
from vkd20.model.obj import read_obj

ROOT = Path(__file__).resolve().parent.parent


def run_cli(capsys, *argv: str) -> tuple[int, str, str]:
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def assert_one_line_error(code: int, err: str, expect: str, want_code: int = 2) -> None:
    assert code == want_code, err
    lines = [line for line in err.splitlines() if line.strip()]
    assert len(lines) == 1, err
    assert lines[0].startswith("error:") and "Traceback" not in err
    assert expect in lines[0], lines[0]


def assert_scene_fails(tmp_path: Path, capsys, toml_text: str, expect: str, *argv: str) -> None:
    """Render a scene file: exit 2, a one-line error containing `expect`, and no output file."""
    scene = tmp_path / "s.toml"
    scene.write_text(toml_text)
    out = tmp_path / "o.png"
    code, _, err = run_cli(capsys, "render", "--scene", str(scene), "-o", str(out), "--size", "16x16", *argv)
    assert_one_line_error(code, err, expect)
    assert not out.exists() and not Path(f"{out}.json").exists()


def test_render_writes_png_and_sidecar(tmp_path, capsys):
    out = tmp_path / "die.png"
    code, stdout, err = run_cli(capsys, "render", "-o", str(out), "--size", "120x90", "--scene", "lab3-1-texture",
                                "--camera", "30,20,4", "--samples", "1")
    assert code == 0, err
    assert stdout.strip() == str(out)
    img = np.asarray(Image.open(out))
    assert img.shape == (90, 120, 3) and img.dtype == np.uint8
    side = json.loads((tmp_path / "die.png.json").read_text())
    for key in ("scene", "effects", "view", "size", "matrices", "device", "timings", "textures"):
        assert key in side
    assert side["size"] == [120, 90] and side["effects"] == ["texture"]
    assert side["device"]["name"].startswith("llvmpipe") and "Mesa" in side["device"]["driver"]
    assert np.array(side["matrices"]["projection"]).shape == (4, 4)


def test_render_npy_is_float_linear_rgba_with_row_zero_on_top(tmp_path, capsys):
    out = tmp_path / "die.npy"
    code, _, err = run_cli(capsys, "render", "-o", str(out), "--size", "64x48", "--effects", "none",
                           "--view", "uv", "--background", "0,0,0", "--set", "camera.target=[0, -0.9, 0]")
    assert code == 0, err
    a = np.load(out)
    assert a.shape == (48, 64, 4) and a.dtype == np.float32 and np.isfinite(a).all()
    rows = np.where(a[..., 3] > 0.5)[0]
    # Looking below the die puts it in the upper half of the image: row 0 is the top only if so.
    # (measured: rows 0..24 of 48, mean 10.8; upside down they would be 23..47).
    assert rows.max() <= 26 and rows.mean() < 14, (rows.min(), rows.max(), rows.mean())


def test_export_mesh_round_trips(tmp_path, capsys):
    out = tmp_path / "d20.obj"
    code, _, err = run_cli(capsys, "export-mesh", "-o", str(out))
    assert code == 0, err
    text = out.read_text()
    assert [ln for ln in text.splitlines() if ln.startswith("g ")] == [f"g n{i}" for i in range(1, 21)]
    m = read_obj(out)
    ref = d20()
    assert np.allclose(m.positions, ref.positions, atol=1e-8)
    assert np.allclose(m.uvs, ref.uvs, atol=1e-8)
    assert np.allclose(m.normals, ref.normals, atol=1e-8)
    assert m.face_names == ref.face_names
    # every corner names its normal (v/vt/vn), so importers keep the vn lines
    corners = [c for ln in text.splitlines() if ln.startswith("f ") for c in ln.split()[1:]]
    assert len(corners) == 60 and all(len(c.split("/")) == 3 for c in corners)
    assert {int(c.split("/")[2]) for c in corners} == set(range(1, 61))


def test_keys_the_frame_cannot_use_are_warnings(tmp_path, capsys):
    out = tmp_path / "w.png"
    code, _, err = run_cli(capsys, "render", "--scene", "tessellated", "--size", "24x24", "--samples", "1",
                           "--set", "displacement.inner=16",
                           "--set", "material.bumps=in", "-o", str(out))
    assert code == 0, err
    lines = [ln for ln in err.splitlines() if ln.startswith("warning:")]
    assert len(lines) == 2
    assert "material.bumps" in lines[0] and "normalmap is not among the effects" in lines[0]
    assert "displacement.inner" in lines[1] and "levels = 'fixed'" in lines[1]
    side = json.loads((tmp_path / "w.png.json").read_text())
    assert [f"warning: {w}" for w in side["warnings"]] == lines


def test_presets_set_no_key_they_cannot_use():
    from vkd20.effects import unused_keys
    from vkd20.scene.schema import load_scene, preset_names

    assert {p: unused_keys(load_scene(p)) for p in preset_names()} == {p: () for p in preset_names()}


def test_info_answers_the_labs_questions(capsys):
    code, out, _ = run_cli(capsys, "info")
    assert code == 0
    assert "llvmpipe" in out
    assert "maxPerStageDescriptorSamplers" in out and "maxTessellationGenerationLevel): 64" in out


BAD = [
    ("missing png", '[textures]\nalbedo = "MISSING"\n', "image not found"),
    ("not toml", "this is = = not toml", "not valid TOML"),
    ("unknown key", "[material]\nshiny = 3\n", "unknown key material.shiny"),
    ("unknown top key", "colour = 3\n", "unknown key 'colour'"),
    ("bad range", "[material]\nreflectivity = 1.5\n", "material.reflectivity"),
    ("negative size", "size = [-4, 10]\n", "size[0]"),
    ("unknown view", 'view = "xray"\n', "view: must be one of"),
    ("unknown effect", 'effects = ["texture", "glow"]\n', "unknown effect 'glow'"),
    ("near far", "[camera]\nnear = 5.0\nfar = 1.0\n", "camera.far"),
    ("nan", "[camera]\nfov_y = nan\n", "camera.fov_y: must be finite"),
    ("aniso without mips", '[sampler]\nanisotropy = 4\nmipmap = "none"\n', "needs mipmaps"),
]


@pytest.mark.parametrize("name,text,expect", BAD, ids=[b[0] for b in BAD])
def test_bad_scene_is_a_one_line_error(tmp_path, capsys, name, text, expect):
    assert_scene_fails(tmp_path, capsys, text.replace("MISSING", str(tmp_path / "nope.png")), expect,
                       "--effects", "texture")


def test_corrupt_png_is_a_one_line_error(tmp_path, capsys):
    bad = tmp_path / "corrupt.png"
    bad.write_bytes(b"\x89PNG\r\n\x1a\n" + b"garbage" * 20)
    assert_scene_fails(tmp_path, capsys, f'effects = ["texture"]\n[textures]\nalbedo = "{bad}"\n',
                       "cannot decode image")


@pytest.mark.parametrize("argv,expect", [
    (["--size", "0x10"], "--size[0]"),            # a flag's error names the flag, not a scene key
    (["--size", "axb"], "--size: expected WxH"),
    (["--size", "100"], "--size: expected WxH"),
    (["--view", "xray"], "--view: expected one of"),
    (["--effects", "texture,glow"], "--effects: unknown effect 'glow'"),
    (["--samples", "3"], "invalid choice"),
    (["--camera", "1,2"], "--camera"),
    (["--background", "1,2,3"], "--background[1]"),
    (["--background", "red"], "--background:"),
    (["--set", "samples=true"], "--set: samples: must be 1 or 4"),
    (["--set", "colour=1"], "--set: unknown key 'colour'"),
    (["--scene", "no-such-preset"], "no scene file or preset"),
    (["-o", "x.jpg"], "must end in .png or .npy"),
    (["--set", "displacement.inner=abc"], "displacement.inner: expected a number"),
    (["--set", "material.bogus=1"], "material.bogus"),
])
def test_bad_options_are_one_line_errors(tmp_path, capsys, monkeypatch, argv, expect):
    monkeypatch.chdir(tmp_path)
    code, _, err = run_cli(capsys, "render", *argv)
    assert_one_line_error(code, err, expect)
    assert not list(tmp_path.iterdir())


def test_committed_spirv_is_current():
    assert stale_variants() == []


@pytest.mark.skipif(shutil.which("glslangValidator") is None, reason="glslang-tools not installed")
def test_make_spv_reproduces_the_committed_spirv(built_spirv):
    """Compiling (and spirv-val'ing) every variant again gives the committed bytes exactly."""
    committed = json.loads((SPV_DIR / "manifest.json").read_text())
    fresh = json.loads((built_spirv / "manifest.json").read_text())
    assert fresh == committed


def test_stale_spirv_is_a_one_line_error(tmp_path, capsys, monkeypatch):
    spv = tmp_path / "spv"
    shutil.copytree(SPV_DIR, spv)
    manifest = json.loads((spv / "manifest.json").read_text())
    for entry in manifest["variants"].values():
        if entry["source"] == "d20.frag":
            entry["source_sha256"] = "0" * 64          # as if d20.frag changed after `make spv`
    (spv / "manifest.json").write_text(json.dumps(manifest))
    monkeypatch.setenv("VKD20_SPV_DIR", str(spv))
    out = tmp_path / "o.png"
    code, _, err = run_cli(capsys, "render", "-o", str(out), "--size", "16x16")
    assert_one_line_error(code, err, "stale SPIR-V")
    assert "make spv" in err and not out.exists()
    (spv / "manifest.json").unlink()
    code, _, err = run_cli(capsys, "render", "-o", str(out), "--size", "16x16")
    assert_one_line_error(code, err, "missing SPIR-V")


def test_validate_flag_runs_clean_in_its_own_process(tmp_path):
    out = tmp_path / "v.png"
    p = subprocess.run([sys.executable, "-m", "vkd20", "render", "--validate", "-o", str(out), "--size", "64x64"],
                       capture_output=True, text=True, cwd=tmp_path, timeout=120)
    assert p.returncode == 0, p.stderr
    assert out.exists() and p.stderr == ""


def test_no_vulkan_driver_names_the_package(tmp_path):
    env = {"PATH": "/usr/bin:/bin", "VK_ICD_FILENAMES": str(tmp_path / "none.json"),
           "VK_DRIVER_FILES": str(tmp_path / "none.json"), "HOME": str(tmp_path)}
    p = subprocess.run([sys.executable, "-m", "vkd20", "render", "-o", str(tmp_path / "x.png")],
                       capture_output=True, text=True, env=env, cwd=ROOT, timeout=120)
    assert p.returncode == 2, p.stderr
    assert "mesa-vulkan-drivers" in p.stderr and "Traceback" not in p.stderr
    assert len(p.stderr.strip().splitlines()) == 1


LEAK = """
from vkd20.gpu.context import Context, Instance
from vkd20.gpu.memory import Buffer
from vkd20.gpu.vk import vk
inst = Instance(validation=True)
ctx = Context(inst)
Buffer(ctx, 256, vk.VK_BUFFER_USAGE_UNIFORM_BUFFER_BIT)   # never closed
ctx.close()
inst.close()
print("\\n".join(m.severity + ": " + m.text for m in inst.log.problems()))
"""


def test_validation_catches_objects_leaked_at_device_destruction():
    """The teardown check in conftest relies on this: a leaked VkBuffer is reported at vkDestroyDevice."""
    p = subprocess.run([sys.executable, "-c", LEAK], capture_output=True, text=True, timeout=120)
    assert p.returncode == 0, p.stderr
    assert "error:" in p.stdout and "VkBuffer" in p.stdout, p.stdout


UNDECLARED_BINDING = """
from vkd20.gpu.context import Context, Instance
from vkd20.gpu.pipeline import BindingSpec, DescriptorLayout, GraphicsPipeline, PipelineSpec
from vkd20.gpu.target import RenderTarget
from vkd20.gpu.vk import vk
from vkd20.frame.plan import make_plan
from vkd20.scene.schema import load_scene
from vkd20.frame.spirv import ShaderLibrary

class Echo(list):   # print each message as it arrives: the invalid call may crash the driver afterwards
    def append(self, m):
        print(m.severity + ": " + m.text, flush=True)
        super().append(m)


inst = Instance(validation=True)
inst.log.messages = Echo()
ctx = Context(inst, frozenset({"pipelineStatisticsQuery"}))
lib = ShaderLibrary()
plan = make_plan(load_scene("lab3-1-texture"))
# The fragment shader samples binding 1 (the albedo), but this layout declares only binding 0.
layout = DescriptorLayout(ctx, (BindingSpec(0, "Frame", "uniform", ("vertex", "fragment")),))
target = RenderTarget(ctx, 8, 8, 1, vk.VK_FORMAT_R8G8B8A8_SRGB)
spec = PipelineSpec((("vertex", lib.get("d20.vert", {})), ("fragment", lib.get("d20.frag", {"TEXTURE": "1"}))),
                    plan.vertex_layout)
try:
    GraphicsPipeline(ctx, spec, layout.layout, target.render_pass, 1).close()
except Exception as exc:
    print("raised", type(exc).__name__)
target.close()
layout.close()
ctx.close()
inst.close()
"""


def test_a_binding_the_layout_does_not_declare_is_a_validation_error():
    """docs/porting.md 3.1: GL's wrong texture unit samples black; Vulkan's wrong binding fails validation."""
    p = subprocess.run([sys.executable, "-c", UNDECLARED_BINDING], capture_output=True, text=True, timeout=120)
    # The layer reports, then passes the invalid call on: lavapipe may crash on it (undefined behaviour,
    # exactly what validation is for), so death by a signal after the report is an accepted outcome.
    assert p.returncode == 0 or p.returncode < 0, p.stderr
    assert "error:" in p.stdout and "VUID-VkGraphicsPipelineCreateInfo-layout-00756" in p.stdout, p.stdout
    assert "Set 0 Binding 1" in p.stdout and "not declared in pipeline layout" in p.stdout


def test_written_files_are_the_rendered_pixels(renderer, tmp_path, capsys):
    """PNG and NPY on disk against the in-memory frame, pixel for pixel: catches a flip or a channel swap."""
    from vkd20.scene.schema import load_scene

    toml = tmp_path / "s.toml"
    toml.write_text('effects = ["texture"]\nsize = [72, 40]\nsamples = 1\n[camera]\ntarget = [0.7, -0.5, 0]\n'
                    "[material]\nbase_color = [1.0, 0.6, 0.2]\n")
    scene = load_scene(toml)
    want8 = renderer.render(scene, precision="8bit").rgba8[..., :3]
    wantf = renderer.render(scene).image
    assert np.any(want8 != want8[::-1]) and np.any(want8 != want8[:, ::-1])        # not symmetric ...
    assert np.any(want8[..., 0] != want8[..., 2])                                   # ... nor grey
    for name in ("o.png", "o.npy"):
        code, _, err = run_cli(capsys, "render", "--scene", str(toml), "-o", str(tmp_path / name))
        assert code == 0, err
    assert np.array_equal(np.asarray(Image.open(tmp_path / "o.png")), want8)
    assert np.array_equal(np.load(tmp_path / "o.npy"), wantf)


def test_sampler_filter_nearest_is_blocky_where_linear_is_smooth(render):
    """Magnified about 6x: nearest repeats each texel over a block of pixels, linear interpolates."""
    from tests.test_normalmap import face_on

    mesh = d20()
    cam = face_on(mesh, 19, dist=0.5)
    cam["camera"]["fov_y"] = 5.0
    scene = {"effects": ["texture"], "size": [128, 128], "samples": 1, "view": "albedo", **cam}
    near = render({**scene, "sampler": {"filter": "nearest", "mipmap": "none"}}).image[..., :3]
    lin = render({**scene, "sampler": {"filter": "linear", "mipmap": "none"}}).image[..., :3]
    assert np.abs(near - lin).max() > 0.2
    dn = np.abs(np.diff(near, axis=1)).max(axis=-1)
    dl = np.abs(np.diff(lin, axis=1)).max(axis=-1)
    ramp = dl > 1e-3                      # where linear changes from pixel to pixel (a glyph's edge)
    assert ramp.sum() > 300
    assert np.mean(dn[ramp] == 0) > 0.6, np.mean(dn[ramp] == 0)      # nearest: flat inside each texel


def test_profile_breaks_the_process_down(tmp_path, capsys):
    out = tmp_path / "p.png"
    code, stdout, err = run_cli(capsys, "render", "--profile", "--size", "64x64", "-o", str(out))
    assert code == 0 and stdout.strip() == str(out) and out.exists()
    lines = err.strip().splitlines()
    end = next(i for i, line in enumerate(lines) if line.split()[:1] == ["memory"])      # then the memory rows
    rows = dict(line.rsplit(None, 1) for line in lines[1:end])
    for phase in ("interpreter and imports (process start to main)", "textures: decode, filter, upload, mips",
                  "first frame on the GPU (its code built ahead: vkd20/gpu/warmup.py)", "PNG encode",
                  "write image and sidecar", "total"):
        assert phase in rows, phase
    values = {k: float(v) for k, v in rows.items()}
    assert all(v >= 0 for k, v in values.items() if k != "per-frame set-up (plan, uniforms, prediction)")
    assert abs(values["total"] - sum(v for k, v in values.items() if k != "total")) < 0.5


FAILURE_INJECTION = """
import vulkan as vk_module
from vkd20.gpu.context import Context, Instance
from vkd20.gpu.memory import Buffer, Image, ImageSpec
from vkd20.gpu.pipeline import BindingSpec, DescriptorLayout, DescriptorSet, GraphicsPipeline, PipelineSpec
from vkd20.gpu.target import RenderTarget
from vkd20.gpu.vk import vk
from vkd20.frame.plan import make_plan
from vkd20.scene.schema import load_scene
from vkd20.frame.spirv import ShaderLibrary

inst = Instance(validation=True)
ctx = Context(inst)
plan = make_plan(load_scene("lab3-1-texture"))
lib = ShaderLibrary()
shaders = tuple((s, lib.get(src, dict(d))) for s, src, d in plan.shaders)
layout = DescriptorLayout(ctx, plan.bindings)
target = RenderTarget(ctx, 8, 8, 4, vk.VK_FORMAT_R8G8B8A8_SRGB)
spec = PipelineSpec(shaders, plan.vertex_layout)
builds = {
    "Buffer": lambda: Buffer(ctx, 256, vk.VK_BUFFER_USAGE_UNIFORM_BUFFER_BIT),
    "Image": lambda: Image(ctx, ImageSpec(8, 8, vk.VK_FORMAT_R8G8B8A8_UNORM, vk.VK_IMAGE_USAGE_SAMPLED_BIT)),
    "RenderTarget": lambda: RenderTarget(ctx, 8, 8, 4, vk.VK_FORMAT_R8G8B8A8_SRGB),
    "DescriptorSet": lambda: DescriptorSet(ctx, layout),
    "GraphicsPipeline": lambda: GraphicsPipeline(ctx, spec, layout.layout, target.render_pass, 4),
}
steps = ["vkAllocateMemory", "vkBindBufferMemory", "vkBindImageMemory", "vkCreateImageView", "vkCreateFramebuffer",
         "vkCreateRenderPass", "vkAllocateDescriptorSets", "vkCreatePipelineLayout", "vkCreateGraphicsPipelines"]
failed = 0
for name, build in builds.items():
    for step in steps:
        for nth in (1, 2, 3):
            real = getattr(vk_module, step)
            calls = [0]

            def fail(*args, real=real, calls=calls, nth=nth, **kw):
                calls[0] += 1
                if calls[0] == nth:
                    raise vk_module.VkErrorOutOfDeviceMemory("injected")
                return real(*args, **kw)

            setattr(vk_module, step, fail)
            try:
                build().close()
            except vk_module.VkErrorOutOfDeviceMemory:
                failed += 1
            finally:
                setattr(vk_module, step, real)
target.close()
layout.close()
ctx.close()
inst.close()
print("failures injected:", failed)
print("\\n".join(m.severity + ": " + m.text for m in inst.log.problems()))
"""


def test_gpu_constructors_release_what_they_made_when_a_step_fails():
    """Each gpu/ constructor, with each of its Vulkan steps failing in turn: 0 objects leaked at
    vkDestroyDevice (validation reports any)."""
    p = subprocess.run([sys.executable, "-c", FAILURE_INJECTION], capture_output=True, text=True, timeout=120,
                       cwd=ROOT)
    assert p.returncode == 0, p.stderr
    lines = p.stdout.strip().splitlines()
    assert int(lines[0].split(":")[1]) >= 20, p.stdout         # the injections really hit constructors
    assert lines[1:] == [], p.stdout


def test_a_missing_input_names_every_place_looked(tmp_path, capsys, monkeypatch):
    work = tmp_path / "work"
    work.mkdir()
    monkeypatch.chdir(work)
    scene = tmp_path / "scenes" / "s.toml"
    scene.parent.mkdir()
    scene.write_text('mesh = "my.obj"\n')
    code, _, err = run_cli(capsys, "render", "--scene", str(scene), "--size", "16x16", "-o", str(tmp_path / "o.png"))
    assert_one_line_error(code, err, "looked for it in")
    for place in (scene.parent / "my.obj", work / "my.obj", ROOT / "data" / "my.obj"):
        assert str(place) in err


def test_a_mistyped_section_gets_a_suggestion(tmp_path, capsys):
    code, _, err = run_cli(capsys, "render", "--set", "camra.eye=[1, 2, 3]", "-o", str(tmp_path / "o.png"))
    assert_one_line_error(code, err, "did you mean 'camera'?")

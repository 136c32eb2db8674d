"""Issue 52: the lab ported by hand (examples/port/): for each step 3.1-3.4 an OpenGL program with the lab's own
calls and a Vulkan program with the bare `vulkan` binding. Each runs as a student runs it (its own process),
under the validation layer it enables itself, and draws vkd20's preset of its step: the same pixels within the
GL twin's tolerance (FLIP 0.005, one sample), and within 3 of 255 at all but 0.1% of the pixels, in both APIs.
The size is 256 x 256: the port's shaders round differently from vkd20's (a sky ray divided per pixel, not
multiplied by a matrix made in float64), which leaves 1-2 LSB over a sixth of the pixels, and FLIP reads that
noise as 0.005-0.007 at 160 x 160 but 0.001-0.003 at 256 x 256."""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from vkd20.scene.schema import load_scene, with_overrides
from vkd20.studies.common import flip_error

PORT = Path(__file__).resolve().parent.parent / "examples" / "port"
SIZE = 256
# step -> vkd20's preset and the keys that make it the lab's (3.3: the lab's 8-bit normal map, not the preset's
# map derived from the displacement's 16-bit height field)
STEPS = {"3_1": ("lab3-1-texture", {}), "3_2": ("lab3-2-envmap", {}),
         "3_3": ("lab3-3-normalmap", {"textures": {"normal": "numberline_nmap_hires.png"}}),
         "3_4": ("lab3-4-as-written", {})}
# 3.3: the port builds the normal map's mips on the GPU (vkCmdBlitImage, glGenerateMipmap), whose 8-bit UNORM
# filter rounds up where vkd20's CPU chain rounds to nearest (tests/test_startup.py): a level-1 texel a step
# higher tilts a normal enough to move the highlight on the glyphs' rims by up to 8 (0.2% of the pixels).
OUTLIERS = {"3_3": 0.005}
RUNS = [(step, api, ()) for step in STEPS for api in ("gl", "vk")] + [("3_1", "vk", ("--dynamic-rendering",))]


@pytest.fixture(scope="module")
def ported(tmp_path_factory):
    """Every program started at once (they are independent processes), then each one's (rc, out, err, image)."""
    out = tmp_path_factory.mktemp("port")
    procs = {}
    for step, api, extra in RUNS:
        png = out / f"lab{step}_{api}{'_'.join(('',) + extra)}.png"
        cmd = [sys.executable, str(PORT / f"lab{step}_{api}.py"), "-o", str(png), "--size", str(SIZE), *extra]
        procs[step, api, extra] = (subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                                    text=True), png)
    results = {}
    for key, (proc, png) in procs.items():
        stdout, stderr = proc.communicate(timeout=180)
        image = np.asarray(Image.open(png).convert("RGBA")) if png.exists() else None
        results[key] = (proc.returncode, stdout, stderr, image)
    return results


def _ran_clean(result) -> np.ndarray:
    rc, stdout, stderr, image = result
    assert rc == 0 and not stderr.strip(), stderr
    assert image is not None and image.shape == (SIZE, SIZE, 4)
    return image


@pytest.mark.parametrize("step", STEPS)
def test_each_ported_step_draws_vkd20_s_preset_in_both_apis(ported, renderer, step):
    preset, keys = STEPS[step]
    scene = with_overrides(load_scene(preset), size=[SIZE, SIZE], samples=1, **keys)
    want = renderer.render(scene, precision="8bit").rgba8
    covered = want[..., 3] > 0
    assert 0.2 < covered.mean() < 0.6
    images = {}
    for api in ("gl", "vk"):
        image = images[api] = _ran_clean(ported[step, api, ()])
        err = flip_error(want[..., :3] / 255.0, image[..., :3] / 255.0)
        assert err <= 0.005, f"lab{step}_{api}.py: FLIP {err:.5f} against vkd20's {preset}"
        off = np.abs(image[..., :3].astype(int) - want[..., :3]).max(axis=-1) > 3
        assert off.mean() < OUTLIERS.get(step, 0.001), f"lab{step}_{api}.py: {off.mean():.2%} more than 3 off"
        assert np.mean((image[..., 3] > 0) != covered) < 0.002       # the same silhouette, to a few edge pixels
    assert "validation messages: 0" in ported[step, "vk", ()][1]
    assert flip_error(images["gl"][..., :3] / 255.0, images["vk"][..., :3] / 255.0) <= 0.005


def test_dynamic_rendering_draws_the_render_pass_s_pixels(ported):
    """vkCmdBeginRendering and vkCmdPipelineBarrier2 (Vulkan 1.3) in place of the render pass: the same frame."""
    assert np.array_equal(_ran_clean(ported["3_1", "vk", ("--dynamic-rendering",)]),
                          _ran_clean(ported["3_1", "vk", ()]))


def test_the_port_s_mesh_is_vkd20_s_die(tmp_path):
    """examples/port/d20.obj stands in for the lab skeleton's arrays: it must be what `vkd20 export-mesh` writes."""
    from vkd20.model.mesh import d20
    from vkd20.model.obj import write_obj

    write_obj(d20(), tmp_path / "d20.obj")
    assert (PORT / "d20.obj").read_text() == (tmp_path / "d20.obj").read_text(), \
        "regenerate it: python -m vkd20 export-mesh -o examples/port/d20.obj"


@pytest.mark.parametrize("program", sorted(p.name for p in PORT.glob("lab3_*.py")))
def test_a_port_program_stands_alone(program):
    """No vkd20 import: a student reads every line that runs; the GL ones use PyOpenGL, not moderngl."""
    tree = ast.parse((PORT / program).read_text())
    modules = {a.name.split(".")[0] for n in ast.walk(tree) if isinstance(n, ast.Import) for a in n.names}
    modules |= {n.module.split(".")[0] for n in ast.walk(tree) if isinstance(n, ast.ImportFrom) and n.module}
    assert "vkd20" not in modules and "moderngl" not in modules
    assert ("OpenGL" in modules) == program.endswith("_gl.py") and ("vulkan" in modules) == program.endswith("_vk.py")


def test_a_shader_error_is_one_line_and_no_image(tmp_path):
    """A student's typo in a shader: glslang's message, exit 1, no partial PNG."""
    broken = tmp_path / "port"
    (broken / "shaders").mkdir(parents=True)
    data = f"Path({str(PORT.parent.parent / 'data')!r})"
    program = (PORT / "lab3_1_vk.py").read_text().replace('HERE.parent.parent / "data"', data)
    (broken / "lab3_1_vk.py").write_text(program)
    (broken / "d20.obj").write_text((PORT / "d20.obj").read_text())
    (broken / "shaders" / "lab3_1.vert").write_text((PORT / "shaders" / "lab3_1.vert").read_text())
    frag = (PORT / "shaders" / "lab3_1.frag").read_text()
    (broken / "shaders" / "lab3_1.frag").write_text(frag.replace("normalize(l + v)", "normalise(l + v)"))
    out = tmp_path / "x.png"
    run = subprocess.run([sys.executable, str(broken / "lab3_1_vk.py"), "-o", str(out), "--size", "32"],
                         capture_output=True, text=True, timeout=60)
    assert run.returncode == 1 and "lab3_1.frag" in run.stderr and "normalise" in run.stderr
    assert len(run.stderr.strip().splitlines()) == 1, run.stderr
    assert not out.exists() and not list(tmp_path.glob("*.partial"))


def test_an_object_left_alive_fails_the_vulkan_program(tmp_path):
    """The program's own validation check can fail: without the sampler's vkDestroySampler the layer reports
    it at vkDestroyDevice, and the program says so and exits 1."""
    program = (PORT / "lab3_1_vk.py").read_text()
    leak = "    cleanup.append(lambda: vk.vkDestroySampler(device, sampler, None))\n"
    assert program.count(leak) == 1
    copy = PORT / "_leaky_lab3_1_vk.py"            # beside the original: the same shaders and data
    try:
        copy.write_text(program.replace(leak, ""))
        run = subprocess.run([sys.executable, str(copy), "-o", str(tmp_path / "x.png"), "--size", "32"],
                             capture_output=True, text=True, timeout=60)
    finally:
        copy.unlink()
    assert run.returncode == 1
    assert "VUID-vkDestroyDevice-device-00378" in run.stderr and "VK_OBJECT_TYPE_SAMPLER" in run.stderr
    assert "validation messages: 1" in run.stdout


@pytest.mark.parametrize(("before", "after"), [("3_1", "3_2"), ("3_1", "3_3"), ("3_2", "3_4")])
@pytest.mark.parametrize("api", ["gl", "vk"])
def test_each_later_step_is_a_small_diff_on_the_one_before(before, after, api):
    """The programs repeat each other on purpose (each stands alone, read top to bottom); what a step adds is
    its diff, shown in docs/porting.md: a few dozen lines, not a rewrite."""
    import difflib

    old, new = ((PORT / f"lab{s}_{api}.py").read_text().splitlines() for s in (before, after))
    changed = [line for line in difflib.unified_diff(old, new, lineterm="", n=0)
               if line[:1] in "+-" and not line.startswith(("+++", "---"))]
    assert 10 < len(changed) <= 80, (before, after, api, len(changed))


@pytest.mark.parametrize("program, argv, message", [
    ("lab3_1_vk.py", ["--size", "0"], "--size: a whole number of pixels from 16 to 4096, got '0'"),
    ("lab3_4_gl.py", ["--size", "big"], "--size: a whole number of pixels from 16 to 4096, got 'big'"),
    ("lab3_2_gl.py", ["--size", "32", "-o", "{missing}/x.png"], "cannot write {missing}/x.png: No such file"),
])
def test_a_port_program_refuses_bad_input_in_one_line(tmp_path, program, argv, message):
    missing = str(tmp_path / "no-such-folder")
    argv = [a.replace("{missing}", missing) for a in argv]
    run = subprocess.run([sys.executable, str(PORT / program), *argv], capture_output=True, text=True, timeout=60)
    assert run.returncode == 1 and run.stderr.strip().splitlines() == [run.stderr.strip()], run.stderr
    assert run.stderr.startswith(message.replace("{missing}", missing))
    assert not list(tmp_path.rglob("*.png")) and not list(tmp_path.rglob("*.partial"))

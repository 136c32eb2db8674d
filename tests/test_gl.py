"""Issue 13: the OpenGL twin renders every preset like the Vulkan renderer -- same pixels within FLIP
0.005 at 1x, the same primitive counts (GL_PRIMITIVES_GENERATED against the pipeline statistics) -- from
the same GLSL files. Without an EGL device these tests fail, naming the packages, rather than skip."""

from __future__ import annotations

import json
import re

import numpy as np
import pytest

from tests.test_cli import assert_one_line_error, run_cli
from tests.test_goldens import PRESETS
from vkd20.gl.renderer import GL_MAX_COMBINED_TEXTURE_IMAGE_UNITS, GL_MAX_TEXTURE_IMAGE_UNITS, GL_PACKAGES
from vkd20.gl.shaders import to_gl
from vkd20.scene.schema import load_scene, with_overrides
from vkd20.studies.common import flip_error


@pytest.fixture(scope="module")
def gl():
    from vkd20.errors import UserError
    from vkd20.gl.renderer import GLRenderer

    try:
        r = GLRenderer()
    except UserError as exc:
        pytest.fail(f"{exc} (the Makefile's deps installs {GL_PACKAGES})")
    yield r
    r.close()


@pytest.mark.parametrize("preset", PRESETS)
def test_gl_and_vulkan_draw_the_same_preset(gl, renderer, preset):
    scene = with_overrides(load_scene(preset), size=[160, 160], samples=1)
    a = gl.render(scene, precision="8bit")
    b = renderer.render(scene, precision="8bit")
    err = flip_error(b.rgba8[..., :3] / 255.0, a.rgba8[..., :3] / 255.0)
    assert err <= 0.005, f"{preset}: FLIP {err:.5f} between GL and Vulkan"
    assert a.sidecar["pipeline_statistics"]["primitives_generated"] == \
        b.sidecar["pipeline_statistics"]["clipping_invocations"]
    assert a.sidecar["stages"] == b.sidecar["stages"]
    if b.sidecar.get("tessellation") is not None:     # the same frame description: the same patch classes
        assert a.sidecar["tessellation"]["classes"] == b.sidecar["tessellation"]["classes"]
    assert np.array_equal(a.rgba8[..., 3] > 0, b.rgba8[..., 3] > 0) or \
        np.mean((a.rgba8[..., 3] > 0) != (b.rgba8[..., 3] > 0)) < 0.002      # coverage: a few edge pixels


@pytest.mark.parametrize("depth", ["reversed", "standard"])
def test_gl_and_vulkan_draw_an_orthographic_view_alike(gl, renderer, depth):
    """camera.projection = "orthographic" (a glTF file's orthographic camera): the same matrices in both APIs,
    the view vector the direction to the eye (eye.w = 0) in the shared GLSL, GL's depth remap affine too."""
    scene = with_overrides(load_scene("lab3-2-envmap"), size=[96, 96], samples=1,
                           camera={"projection": "orthographic", "ymag": 1.3, "depth": depth})
    a, b = gl.render(scene, precision="8bit"), renderer.render(scene, precision="8bit")
    assert flip_error(b.rgba8[..., :3] / 255.0, a.rgba8[..., :3] / 255.0) <= 0.005
    assert np.mean((a.rgba8[..., 3] > 0) != (b.rgba8[..., 3] > 0)) < 0.002


def test_gl_float_path_and_msaa_agree_too(gl, renderer):
    scene = with_overrides(load_scene("full"), size=[128, 128])                       # 4x MSAA
    a, b = gl.render(scene), renderer.render(scene)
    assert np.isfinite(a.image).all()
    assert flip_error(b.rgba8[..., :3] / 255.0, a.rgba8[..., :3] / 255.0) <= 0.01


def test_gl_draws_pixelrelief_s_rim_rays_as_vulkan_does(gl, renderer):
    """The rim rays' loop (d20.frag main()) from the same GLSL: at a close-up that magnifies the map the two
    APIs agree as closely as without them, and both change the same image the same way."""
    from vkd20.studies.convergence import close_up_camera

    base = with_overrides(load_scene("full"), size=[256, 256], samples=1, camera=close_up_camera(80, 1.2))
    rim = with_overrides(base, **{"pixelrelief.rim_rays": True})
    a, b = gl.render(rim, precision="8bit"), renderer.render(rim, precision="8bit")
    assert flip_error(b.rgba8[..., :3] / 255.0, a.rgba8[..., :3] / 255.0) <= 0.005
    changed_vk = np.abs(b.rgba8.astype(int) - renderer.render(base, precision="8bit").rgba8).max(axis=-1) > 0
    changed_gl = np.abs(a.rgba8.astype(int) - gl.render(base, precision="8bit").rgba8).max(axis=-1) > 0
    assert changed_vk.sum() > 100
    assert (changed_vk == changed_gl).mean() > 0.999, ((changed_vk != changed_gl).sum(), changed_vk.sum())


def test_the_lab_texture_unit_question_in_gl(gl):
    # GL_MAX_TEXTURE_IMAGE_UNITS per stage, GL_MAX_COMBINED_TEXTURE_IMAGE_UNITS over all stages
    assert gl.get_integer(GL_MAX_TEXTURE_IMAGE_UNITS) >= 16
    assert gl.get_integer(GL_MAX_COMBINED_TEXTURE_IMAGE_UNITS) >= 80


def test_the_gl_dialect_rewrites():
    frag = to_gl("d20.frag", {"PARALLAX": "1", "TEXTURE": "1"}, {0: 4, 1: 12, 2: 3, 3: -0.05})
    assert "set =" not in frag and "constant_id" not in frag and "#include" not in frag
    assert "uniform Frame" in frag                                  # frame.glsl inlined
    assert "const int POM_MAX_STEPS = 12;" in frag and "const float POM_SCALE = -0.05;" in frag
    assert frag.splitlines()[0] == "#version 450" and "#define PARALLAX 1" in frag
    tese = to_gl("d20.tese", {"SPACING": "equal_spacing"}, {})
    assert re.search(r"layout\(triangles, SPACING, ccw\) in;", tese)
    assert "const int SAMPLING = 1;" in tese                        # the default when not specialized
    assert "#define gl_VertexIndex gl_VertexID" in to_gl("background.vert", {}, {})


def test_render_api_gl_writes_image_and_sidecar(tmp_path, capsys):
    out = tmp_path / "gl.png"
    code, stdout, err = run_cli(capsys, "render", "--api", "gl", "--scene", "lab3-2-envmap", "--size", "64x48",
                                "-o", str(out))
    assert code == 0, err
    side = json.loads((tmp_path / "gl.png.json").read_text())
    assert side["api"] == "gl" and side["size"] == [64, 48] and "llvmpipe" in side["renderer"]
    assert side["pipeline_statistics"]["primitives_generated"] == 20


def test_gl_refuses_vulkan_only_flags(tmp_path, capsys):
    code, _, err = run_cli(capsys, "render", "--api", "gl", "--validate", "-o", str(tmp_path / "x.png"))
    assert_one_line_error(code, err, "--validate is for --api vulkan")
    assert not (tmp_path / "x.png").exists()


@pytest.mark.parametrize("wrap", ["repeat", "mirror", "clamp", "border"])
def test_wrap_modes_outside_the_unit_square_agree_across_the_apis(gl, renderer, tmp_path, wrap):
    """The lab's "texels outside [0, 1]": a square with UVs from -1 to 2 (3 x 3 tiles), face-on."""
    from vkd20.report.figures import wrap_scene

    scene = with_overrides(load_scene("lab3-1-texture"), **wrap_scene(tmp_path, wrap, size=120, samples=1))
    rgba = renderer.render(scene, precision="8bit").rgba8
    v = rgba[..., :3].astype(int)
    g = gl.render(scene, precision="8bit").rgba8[..., :3].astype(int)
    assert flip_error(v / 255.0, g / 255.0) <= 0.001
    # the 3 x 3 tiles of the quad's footprint (its coverage); the middle one has u, v in [0, 1]
    cols = np.flatnonzero(rgba[..., 3].max(axis=0))
    lo, third = cols[0], (cols[-1] + 1 - cols[0]) / 3
    centre = [int(lo + third * (k + 0.5)) for k in range(3)]
    tile = {(i, j): v[centre[j] - 6:centre[j] + 6, centre[i] - 6:centre[i] + 6] for i in range(3) for j in range(3)}
    mid = tile[1, 1]
    if wrap == "repeat":
        assert np.median(np.abs(tile[0, 0] - mid)) <= 3 and np.median(np.abs(tile[2, 1] - mid)) <= 3
    elif wrap == "mirror":       # the tile to the right is the middle one flipped left-right
        assert np.median(np.abs(tile[2, 1] - mid[:, ::-1])) <= 4 and np.abs(tile[2, 1] - mid).mean() > 10
    elif wrap == "border":       # opaque black outside
        assert tile[0, 0].max() == 0 and tile[2, 2].max() == 0 and mid.max() > 100
    else:                        # clamp: the edge texels stretched, a flat colour in the corner tiles
        assert tile[0, 0].std(axis=(0, 1)).max() < 1.5 and tile[2, 2].std(axis=(0, 1)).max() < 1.5


def test_no_egl_is_one_line_naming_the_packages(tmp_path):
    """Without a usable EGL library the GL twin says which Debian packages to install (exit 2, no file)."""
    import os
    import subprocess
    import sys

    out = tmp_path / "x.png"
    env = {**os.environ, "GLCONTEXT_LINUX_LIBEGL": str(tmp_path / "libEGL-missing.so")}
    p = subprocess.run([sys.executable, "-m", "vkd20", "render", "--api", "gl", "--size", "16x16", "-o", str(out)],
                       capture_output=True, text=True, env=env, timeout=120)
    assert p.returncode == 2, p.stderr
    lines = [line for line in p.stderr.splitlines() if line.strip()]
    assert len(lines) == 1 and "libegl1" in lines[0] and "Traceback" not in p.stderr, p.stderr
    assert not out.exists()


def test_the_gl_sidecar_holds_the_frame_like_vulkans(gl, renderer):
    """One schema for the frame's facts (sidecar.frame_part): a GL frame can be reproduced from its sidecar."""
    scene = with_overrides(load_scene("tessellated"), size=[40, 40], samples=1)
    a, b = gl.render(scene, precision="8bit").sidecar, renderer.render(scene, precision="8bit").sidecar
    for key in ("scene", "effects", "view", "size", "samples", "matrices", "stages", "bindings", "warnings",
                "tessellation"):
        assert a[key] == b[key], key
    assert "gl_time_elapsed_ms" in a["timings"] and "wall_ms" in a["timings"]["note"]


@pytest.mark.parametrize("depth", ["standard", "reversed"])
def test_gl_reversed_depth_tells_close_surfaces_apart_too(gl, tmp_path, depth):
    """glClipControl(GL_LOWER_LEFT, GL_ZERO_TO_ONE) and a 32-bit float depth buffer: the twin passes the
    z-fighting case of tests/test_world.py with reversed depth; with GL's defaults (-1..1, 24-bit) it fails."""
    from tests.test_world import _quads
    from vkd20.scene.schema import scene_from_dict

    path = tmp_path / "quads.obj"
    _quads(path, 100.0)
    res = gl.render(scene_from_dict({"effects": [], "view": "uv", "samples": 4, "size": [64, 64], "mesh": str(path),
                                     "camera": {"eye": [0.0, 0.0, 1e6], "near": 1.0, "far": 2e6, "depth": depth}}))
    covered = res.image[..., 3] > 0.99
    back = np.isclose(res.image[..., 0], 0.75, atol=1e-3) & covered
    assert covered.sum() > 300
    assert (back.sum() == 0) if depth == "reversed" else (back.sum() > 0.5 * covered.sum())


def test_gl_render_many_gives_render_s_images(gl):
    """The twin's frame in flight (frame i+1 prepared while GL draws frame i): the images of render()."""
    from tests.test_animation import _mixed_scenes

    scenes = _mixed_scenes()
    many = [r.pixels.copy() for r in gl.render_many(scenes, precision="8bit")]
    for scene, got in zip(scenes, many, strict=True):
        np.testing.assert_array_equal(got, gl.render(scene, precision="8bit").pixels)


def test_textures_uploaded_on_the_shared_context_are_the_inline_ones(monkeypatch):
    """The default scene's three textures go to the upload worker's shared context (vkd20/gl/textures.py)
    and draw the pixels they draw when uploaded on the renderer's own context (no EGL extensions)."""
    import vkd20.gl.textures as textures
    from vkd20.gl.renderer import GLRenderer

    scene = with_overrides(load_scene("full"), size=[96, 96])
    with GLRenderer() as r:
        r.render(with_overrides(scene, effects=[]))          # no texture: no worker, no second context
        assert r._textures.uploads.pool is None and r._textures.uploads.shared is None
        shared = r.render(scene, precision="8bit").pixels
        uploads = r._textures.uploads
        assert uploads.pool is not None and uploads.started == 3 and not uploads.pending

    def missing(self):
        raise OSError("no EGL extensions (test)")

    monkeypatch.setattr(textures.SharedContext, "__init__", missing)
    with GLRenderer() as r:
        inline = r.render(scene, precision="8bit").pixels
        assert r._textures.uploads.pool is None and not r._textures.uploads.available
        assert r._textures.uploads.started == 0
    np.testing.assert_array_equal(shared, inline)


def test_an_upload_that_fails_on_the_worker_is_the_frames_error_and_nothing_is_left(monkeypatch, tmp_path):
    """A texture the worker cannot read fails the frame with the loader's one-line error; the next frame
    draws; an upload started and never taken is deleted (glIsTexture in the renderer's context)."""
    import ctypes

    from vkd20.effects import registry
    from vkd20.errors import UserError
    from vkd20.gl.renderer import GLRenderer
    from vkd20.textures import derived

    scene = with_overrides(load_scene("lab3-1-texture"), size=[64, 64])
    real = derived.texels

    def failing(effect, s, cache=None):
        raise UserError(f"{effect.name}: unreadable (test)")

    with GLRenderer() as r:
        monkeypatch.setattr(derived, "texels", failing)
        with pytest.raises(UserError, match="unreadable"):
            r.render(scene)
        monkeypatch.setattr(derived, "texels", real)
        assert r.render(scene, precision="8bit").pixels.any()
        with r.ctx:
            uploads = r._textures.uploads
            uploads.start(("orphan",), lambda: real(registry()["texture"], scene))
            glo = uploads.pending[("orphan",)].result().glo
            r._gl.glIsTexture.argtypes, r._gl.glIsTexture.restype = [ctypes.c_uint], ctypes.c_ubyte
            assert r._gl.glIsTexture(glo)
            uploads.discard()
            assert not r._gl.glIsTexture(glo) and not uploads.pending

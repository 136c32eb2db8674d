"""The MVP in push constants (Renderer(mvp="push"), docs/porting.md's alternative to the uniform block): the
same pixels and depth as the block, validation clean (the warm-up draw too: a pipeline that reads push
constants must have them set before it draws, VUID-vkCmdDraw-maintenance4-06425), on the plain, tangent,
tessellated and pixel-relief pipelines. A validated Renderer in a child process, since this process already
has the suite's messenger."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from tests.conftest import assert_images_close
from vkd20.frame.uniforms import PUSH_MVP_BYTES, pack_push_mvp
from vkd20.renderer import Renderer

ROOT = Path(__file__).resolve().parents[1]
PRESETS = ("lab3-1-texture", "lab3-3-normalmap", "lab3-4-displacement", "full")

CHILD = r"""
import json, sys
import numpy as np
from vkd20 import Renderer, load_scene
from vkd20.scene.schema import with_overrides
out, arrays = {}, {}
with Renderer(validation=True, mvp="push") as push, Renderer(mvp="uniform") as block:
    for preset in sys.argv[2].split(","):
        scene = with_overrides(load_scene(preset), size=[96, 96])
        got = push.render(scene, precision="float", depth=True)
        want = block.render(scene, precision="float", depth=True)
        arrays[preset + ":push"], arrays[preset + ":uniform"] = got.image, want.image
        arrays[preset + ":push_depth"], arrays[preset + ":uniform_depth"] = got.depth, want.depth
        out[preset] = {"messages": [m.text[:300] for m in push.validation_messages],
                       "push_shaders": got.sidecar["shaders"], "uniform_shaders": want.sidecar["shaders"]}
        push._instance.log.messages.clear()
np.savez(sys.argv[1], **arrays)
print(json.dumps(out))
"""


@pytest.fixture(scope="module")
def rendered(tmp_path_factory):
    path = tmp_path_factory.mktemp("push") / "frames.npz"
    p = subprocess.run([sys.executable, "-c", CHILD, str(path), ",".join(PRESETS)], capture_output=True,
                       text=True, cwd=ROOT, timeout=300)
    assert p.returncode == 0, p.stderr[-2000:]
    return json.loads(p.stdout.strip().splitlines()[-1]), dict(np.load(path))


@pytest.mark.parametrize("preset", PRESETS)
def test_push_constants_draw_the_uniform_blocks_pixels_validation_clean(rendered, preset):
    facts, arrays = rendered
    assert facts[preset]["messages"] == []
    vertex = [s for s in facts[preset]["push_shaders"] if s.startswith("d20.vert")]
    assert len(vertex) == 1 and "PUSH_MVP" in vertex[0]
    assert not any("PUSH_MVP" in s for s in facts[preset]["uniform_shaders"])
    got, want = arrays[preset + ":push"], arrays[preset + ":uniform"]
    assert np.all(np.isfinite(got)) and np.all(np.isfinite(want))
    assert_images_close(f"push-{preset}", np.clip(got[..., :3], 0, 1) * 255, np.clip(want[..., :3], 0, 1) * 255,
                        atol=3, max_outliers=0.002)
    gd, wd = arrays[preset + ":push_depth"], arrays[preset + ":uniform_depth"]
    assert not np.isnan(gd).any() and not np.isnan(wd).any()      # inf only where no die covers the pixel
    die = np.isfinite(wd)
    assert 0.1 < die.mean() < 0.9 and np.mean(np.isfinite(gd) == die) > 0.998
    both = die & np.isfinite(gd)
    assert np.mean(np.abs(gd[both] - wd[both]) <= 1e-5 * wd[both]) > 0.998
    assert got[..., :3].std() > 0.01        # a frame with a die in it, not two blank images


def test_push_block_is_the_guaranteed_128_bytes_and_column_major():
    model = np.arange(16.0).reshape(4, 4)
    view = np.diag([1.0, 2.0, 3.0, 1.0])
    proj = np.eye(4)
    proj[0, 3] = 5.0
    data = np.frombuffer(pack_push_mvp({"model": model, "view": view, "projection": proj}), np.float32)
    assert len(data) * 4 == PUSH_MVP_BYTES == 128
    np.testing.assert_array_equal(data[:16].reshape(4, 4).T, model)        # GLSL reads columns
    np.testing.assert_array_equal(data[16:].reshape(4, 4).T, proj @ view)   # projection after view


def test_an_unknown_mvp_source_is_refused():
    with pytest.raises(ValueError, match="mvp must be one of uniform, push"):
        Renderer(mvp="ssbo")

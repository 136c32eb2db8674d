"""Issue 36: the Khronos layer's synchronization validation (VK_VALIDATION_FEATURE_ENABLE_SYNCHRONIZATION_
VALIDATION_EXT, `Renderer(validation="sync")`) over one frame of each pipeline shape -- plain, tessellated,
the relief mesh, the ray-cast relief -- and a turntable with one frame in flight, the textures written in
place: no hazard. The same check reports the hazards of a barrier that waits for nothing, so it is on.
Each runs in a child process: one debug-utils messenger per process, and the suite's renderer holds it."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

CHILD = r"""
import json, sys
from vkd20 import Renderer, load_scene, turntable
from vkd20.scene.schema import with_overrides
if sys.argv[1] == "careless":       # every image barrier made to wait for nothing
    from vkd20.gpu import memory
    from vkd20.gpu.vk import vk
    barrier = memory.Image.barrier
    def careless(self, cb, old, new, src_access, dst_access, src_stage, dst_stage, base_mip=0, mips=None):
        barrier(self, cb, old, new, 0, 0, vk.VK_PIPELINE_STAGE_TOP_OF_PIPE_BIT,
                vk.VK_PIPELINE_STAGE_BOTTOM_OF_PIPE_BIT, base_mip, mips)
    memory.Image.barrier = careless
out = {}
with Renderer(validation="sync") as r:
    for preset in sys.argv[2].split(","):
        scene = with_overrides(load_scene(preset), size=[40, 40])
        if sys.argv[1] == "turntable":
            frames = list(r.render_many(turntable(with_overrides(scene, samples=1), 3)))
            assert len(frames) == 3
        else:
            r.render(scene, precision="8bit")
        out[preset] = [m.text[:300] for m in r.validation_messages]
        r._instance.log.messages.clear()        # each preset's own
print(json.dumps(out))
"""


def _child(mode: str, presets: str) -> dict:
    p = subprocess.run([sys.executable, "-c", CHILD, mode, presets], capture_output=True, text=True, cwd=ROOT,
                       timeout=300)
    assert p.returncode == 0, p.stderr[-2000:]
    return json.loads(p.stdout.strip().splitlines()[-1])


@pytest.mark.parametrize("mode,presets", [("frame", "lab3-1-texture,tessellated,meshrelief,full"),
                                          ("turntable", "full,tessellated")])
def test_synchronization_validation_finds_no_hazard(mode, presets):
    found = _child(mode, presets)
    assert set(found) == set(presets.split(","))
    assert all(not msgs for msgs in found.values()), found


def test_synchronization_validation_reports_a_barrier_that_waits_for_nothing():
    found = _child("careless", "lab3-2-envmap")
    assert any("SYNC-HAZARD" in m for m in found["lab3-2-envmap"]), found

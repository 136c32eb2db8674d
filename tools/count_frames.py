"""Count the instructions llvmpipe spends per frame on a scene: steadier than time where the machine's speed
moves between processes (docs/tessellation.md, "Counted per thread").

    python tools/count_frames.py --effects texture,envmap,pixelrelief [--camera 60] [--size 512]

Runs the scene under valgrind's callgrind with one rasterizer thread (LP_NUM_THREADS=1) and one file per
thread, once with 1 and once with 3 frames after a first one, and prints the rasterizer thread's instructions
per frame: the difference of the two runs over 2 frames (what stays is the frames' own work: triangle setup,
binning, shading, resolve; Python, the driver and LLVM's compiles run on other threads). The rasterizer thread
is the one whose count grows with the frames. The first run after a shader change compiles under valgrind's
CPU (another shader cache key than the host's), so a warm-up run comes first. Needs valgrind.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

RENDER = """
import json, sys
from vkd20.renderer import Renderer
from vkd20.scene.schema import load_scene, with_overrides
from vkd20.studies.convergence import close_up_camera
frames, angle, size, overrides = int(sys.argv[1]), sys.argv[2], int(sys.argv[3]), json.loads(sys.argv[4])
scene = with_overrides(load_scene("full"), size=[size, size])
if angle != "default":
    scene = with_overrides(scene, camera=close_up_camera(float(angle), 1.2))
scene = with_overrides(scene, **overrides)
with Renderer(validation=False) as r:
    for _ in range(1 + frames):
        r.render(scene, precision="8bit")
"""


def thread_totals(frames: int, camera: str, size: int, overrides: dict) -> dict[str, int]:
    """Every thread's instruction total of one process that renders 1 + frames frames, by callgrind's thread
    number (threads start in the same order in every run)."""
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "cg.out"
        env = dict(os.environ, LP_NUM_THREADS="1")
        cmd = ["valgrind", "--tool=callgrind", "--separate-threads=yes", f"--callgrind-out-file={out}",
               sys.executable, "-c", RENDER, str(frames), camera, str(size), json.dumps(overrides)]
        subprocess.run(cmd, env=env, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        totals = {}
        for f in Path(tmp).glob("cg.out*"):
            line = next((x for x in f.read_text().splitlines() if x.startswith(("totals:", "summary:"))), None)
            if line:
                totals[f.name.rpartition("-")[2]] = int(line.split()[1])
        return totals


def per_frame(camera: str, size: int, overrides: dict) -> float:
    thread_totals(0, camera, size, overrides)                  # warm: compiles for valgrind's CPU
    one, three = thread_totals(1, camera, size, overrides), thread_totals(3, camera, size, overrides)
    growth = [three[t] - one[t] for t in one if t in three]
    return max(growth) / 2                                    # the rasterizer thread: it grows with frames


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--effects", default="texture,envmap,pixelrelief")
    ap.add_argument("--camera", default="default", help="default, or a close-up angle in degrees")
    ap.add_argument("--size", type=int, default=512)
    ap.add_argument("--set", default="{}", help="more scene overrides as JSON, e.g. "
                    '\'{"pixelrelief": {"max_steps": 1}}\'')
    a = ap.parse_args()
    overrides = {"effects": a.effects.split(","), **json.loads(a.set)}
    print(f"{per_frame(a.camera, a.size, overrides) / 1e6:.2f} M instructions per frame")


if __name__ == "__main__":
    main()

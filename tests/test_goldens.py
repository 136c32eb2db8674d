"""Each preset against a committed 8-bit golden, with a tolerance: lavapipe differs by a few LSB across CPUs.

Compares decoded pixels (never PNG bytes): at most 1% of pixels may differ by more than 3 levels in any
channel; on failure got/want/diff images land in tests/failures/. Regenerate deliberately with
VKD20_UPDATE_GOLDENS=1 after a change that is meant to alter the look, and say so in the commit.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from tests.conftest import assert_images_close
from vkd20.scene.schema import load_scene, with_overrides

GOLDEN = Path(__file__).resolve().parent / "golden"
PRESETS = ["lab3-1-texture", "lab3-2-envmap", "lab3-3-normalmap", "lab3-4-displacement", "lab3-4-as-written", "full",
           "tessellated", "parallax", "meshrelief", "pixelrelief"]


@pytest.mark.parametrize("preset", PRESETS)
def test_preset_matches_its_golden(render, preset):
    res = render(with_overrides(load_scene(preset), size=[160, 160]), precision="8bit")
    got = res.pixels[..., :3]
    path = GOLDEN / f"{preset}.png"
    if os.environ.get("VKD20_UPDATE_GOLDENS"):
        Image.fromarray(got).save(path, optimize=True)
        pytest.skip(f"golden written to {path}: nothing was compared")   # never a pass against itself
    want = np.asarray(Image.open(path).convert("RGB"))
    assert_images_close(f"golden-{preset}", got, want, atol=3, max_outliers=0.01)

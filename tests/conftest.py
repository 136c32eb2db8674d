"""Shared fixtures: one validated Renderer for the session; every test must leave validation silent."""

from __future__ import annotations

import atexit
import os
import shutil
import tempfile
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from vkd20.renderer import Renderer
from vkd20.scene.schema import load_scene, scene_from_dict, with_overrides

ROOT = Path(__file__).resolve().parent.parent
FAILURES = ROOT / "tests" / "failures"

# The disk cache of derived data (vkd20/textures/diskcache.py) lives in a folder of the test session's own, shared by
# the CLI processes the tests start, and removed at the end: tests never read or fill the user's cache.
_CACHE_DIR = tempfile.mkdtemp(prefix="vkd20-test-cache-")
os.environ["VKD20_CACHE_DIR"] = _CACHE_DIR
os.environ.pop("VKD20_CACHE", None)
atexit.register(shutil.rmtree, _CACHE_DIR, ignore_errors=True)


@pytest.fixture(scope="session")
def renderer():
    r = Renderer(validation=True)
    yield r
    log = r._instance.log
    r.close()   # vkDestroyDevice reports leaked objects through the messenger, which is still alive
    problems = log.problems()
    assert not problems, "validation at teardown:\n" + "\n".join(m.text for m in problems)


@pytest.fixture(autouse=True)
def _validation_is_law(request):
    yield
    if "renderer" in request.fixturenames:
        r = request.getfixturevalue("renderer")
        problems = r.validation_messages
        r._instance.log.messages.clear()
        assert not problems, "validation:\n" + "\n".join(f"{m.severity}: {m.text}" for m in problems)


@pytest.fixture
def render(renderer):
    """render(preset_or_dict, **overrides) -> RenderResult with a finite float image."""
    def _render(scene=None, precision="float", wireframe=False, **overrides):
        if isinstance(scene, dict):
            s = scene_from_dict(scene)
        elif scene is None or isinstance(scene, str):
            s = load_scene(scene or "full")
        else:
            s = scene
        if overrides:
            s = with_overrides(s, **overrides)
        res = renderer.render(s, precision=precision, wireframe=wireframe)
        assert np.all(np.isfinite(res.image)), "non-finite values in a float readback"
        return res
    return _render


def save_failure(name: str, **images: np.ndarray) -> Path:
    """Write images (float 0..1 or uint8) under tests/failures/ for a human to look at."""
    FAILURES.mkdir(parents=True, exist_ok=True)
    for key, img in images.items():
        a = np.asarray(img)
        if a.dtype != np.uint8:
            a = np.round(np.clip(a, 0, 1) * 255).astype(np.uint8)
        if a.ndim == 3 and a.shape[2] == 4:
            a = a[..., :3]
        Image.fromarray(a).save(FAILURES / f"{name}-{key}.png")
    return FAILURES


def assert_images_close(name: str, got: np.ndarray, want: np.ndarray, atol: float = 3, max_outliers: float = 0.002):
    """Decoded 8-bit pixels equal within atol, except a bounded fraction; diff images on failure."""
    g, w = got.astype(np.int32), want.astype(np.int32)
    bad = np.abs(g - w).max(axis=-1) > atol
    if bad.mean() > max_outliers:
        diff = np.clip(np.abs(g - w) * 8, 0, 255).astype(np.uint8)
        where = save_failure(name, got=got.astype(np.uint8), want=want.astype(np.uint8), diff=diff)
        raise AssertionError(f"{bad.mean():.3%} of pixels differ by more than {atol}; images in {where}")


os.environ.setdefault("VKD20_TEST", "1")


@pytest.fixture(scope="session")
def built_spirv(tmp_path_factory) -> Path:
    """Every variant compiled and spirv-val'ed once (`make spv` into a temporary folder), with glslang's
    reflection of each beside it: the committed-bytes test and the shader-interface tests share it."""
    from vkd20.frame.spirv import build

    out = tmp_path_factory.mktemp("built-spv")
    assert build(out_dir=out, reflection=True) == 0
    return out

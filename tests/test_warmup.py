"""The first uses submitted ahead of a frame (vkd20/gpu/warmup.py) and the deferred layout change of an
in-place upload (Context.defer): what lavapipe keys a variant by is kept by the stand-ins, the frames
drawn after a warm-up are the frames drawn without one, and nothing is left behind when a frame fails
after its warm-up was submitted."""

from __future__ import annotations

import numpy as np
import pytest

from vkd20.effects import registry
from vkd20.errors import RenderError
from vkd20.gpu.memory import mip_count, read_level, upload_texture
from vkd20.gpu.vk import vk
from vkd20.gpu.warmup import WarmUp, stand_in_layers, stand_in_side
from vkd20.renderer import Renderer
from vkd20.scene.schema import load_scene, with_overrides
from vkd20.textures import derived


def _pot(n: int) -> bool:
    return n & (n - 1) == 0


@pytest.mark.parametrize("n", [1, 2, 3, 4, 5, 6, 7, 8, 600, 1000, 1024, 5120, 8192])
def test_a_stand_in_side_is_small_with_the_same_power_of_two_ness(n):
    m = stand_in_side(n)
    assert 1 <= m <= 4 and _pot(m) == _pot(n)
    assert (mip_count(m, m) > 1) == (mip_count(n, n) > 1)


@pytest.mark.parametrize("preset", ["full", "lab3-3-normalmap", "parallax"])
def test_a_stand_in_keeps_what_llvmpipe_keys_a_texture_by(preset):
    """Per texture of the preset: format (dtype, channels), layer count, cube-ness, whether there is more
    than one level, and each side's power-of-two-ness (lp_static_texture_state), with sides of at most 4."""
    scene = load_scene(preset)
    for name in scene.effects:
        effect = registry()[name]
        if effect.load is None:
            continue
        real = derived.texels(effect, scene)
        layers, chain = stand_in_layers(real)
        h, w = real.layers[0].shape[:2]
        sh, sw = layers[0].shape[:2]
        assert len(layers) == len(real.layers) and max(sh, sw) <= 4
        assert all(a.dtype == real.layers[0].dtype and a.shape[2:] == real.layers[0].shape[2:] for a in layers)
        assert (_pot(sw), _pot(sh)) == (_pot(w), _pot(h)) and (sw == sh if real.cube else True)
        assert (chain is not None) == real.mipmaps
        if real.mipmaps:
            assert (mip_count(sw, sh) > 1) == (mip_count(w, h) > 1)
            assert all(len(c) == mip_count(sw, sh) - 1 for c in chain)
            assert [a.shape[:2] for a in chain[0]] == [(max(1, sh >> k), max(1, sw >> k))
                                                      for k in range(1, mip_count(sw, sh))]
        assert not any(a.any() for a in layers)


def _frames(scene, monkeypatch=None, n: int = 2):
    """n frames of scene from a new validated renderer: (pixels per frame, counters, validation)."""
    with Renderer(validation=True) as r:
        frames = [r.render(scene, precision="8bit").pixels for _ in range(n)]
        counters = dict(r.counters)
    return frames, counters, [m.text for m in r.validation_messages]


def test_the_first_frame_warms_up_its_new_pipelines_and_draws_the_same_pixels(monkeypatch):
    """One warm-up (the target's first use and one draw per new pipeline) in the first frame and none in
    the second; its pixels are the second frame's and those of a renderer that warms nothing up."""
    scene = with_overrides(load_scene("tessellated"), size=[96, 96])
    frames, counters, problems = _frames(scene)
    assert not problems
    assert counters["warm_ups"] == 1 and counters["warm_up_draws"] == counters["pipelines_created"] == 3
    np.testing.assert_array_equal(frames[0], frames[1])
    monkeypatch.setattr(WarmUp, "draw", lambda self, pipe, layout: None)
    monkeypatch.setattr(WarmUp, "target_first_use", lambda self: None)
    cold, _, problems = _frames(scene, n=1)
    assert not problems
    np.testing.assert_array_equal(cold[0], frames[0])


def test_a_new_size_warms_up_its_target_and_known_pipelines_are_not_drawn_again():
    """A second size is a new target (its first use submitted) with the same pipelines: no new draw."""
    scene = with_overrides(load_scene("lab3-1-texture"), size=[64, 48])
    with Renderer(validation=True) as r:
        r.render(scene)
        drawn = r.counters["warm_up_draws"]
        r.render(with_overrides(scene, size=[80, 40]))
        assert r.counters["warm_ups"] == 2 and r.counters["warm_up_draws"] == drawn
        assert not r.validation_messages
    assert not r.validation_messages          # nothing leaked at vkDestroyDevice


def test_a_frame_that_fails_after_its_warm_up_leaves_nothing_behind(monkeypatch):
    """The upload fails after the warm-up was submitted: the error is the upload's, the next frame is
    drawn right, and closing the renderer reports no leaked object."""
    import vkd20.renderer.device as renderer_module

    scene = with_overrides(load_scene("full"), size=[64, 64])
    real_upload = renderer_module.upload_texture

    def failing(*args, **kwargs):
        raise RenderError("upload failed (test)")

    with Renderer(validation=True) as r:
        monkeypatch.setattr(renderer_module, "upload_texture", failing)
        with pytest.raises(RenderError, match="upload failed"):
            r.render(scene)
        assert r.counters["warm_ups"] == 1
        monkeypatch.setattr(renderer_module, "upload_texture", real_upload)
        again = r.render(scene, precision="8bit").pixels
        assert not r.validation_messages
    assert not r.validation_messages
    with Renderer() as fresh:
        np.testing.assert_array_equal(fresh.render(scene, precision="8bit").pixels, again)


def test_an_in_place_upload_changes_its_layout_in_the_next_submission_or_not_at_all():
    """The layout change of a texture written in place goes into the next command buffer submitted (a
    read-back here: the same texels) and is dropped with the image if it closes first."""
    with Renderer(validation=True) as r:
        r.device_info()
        ctx = next(iter(r._devices.values())).ctx
        texels = np.arange(8 * 4 * 4, dtype=np.uint8).reshape(8, 4, 4)
        image = upload_texture(ctx, [texels], vk.VK_FORMAT_R8G8B8A8_UNORM, mipmaps=False)
        try:
            assert ctx._deferred
            np.testing.assert_array_equal(read_level(ctx, image, 0, 0, np.uint8, 4), texels)
            assert not ctx._deferred
        finally:
            image.close()
        dropped = upload_texture(ctx, [texels], vk.VK_FORMAT_R8G8B8A8_UNORM, mipmaps=False)
        dropped.close()
        assert not ctx._deferred
        ctx.run(lambda cb: None)
        assert not r.validation_messages
    assert not r.validation_messages

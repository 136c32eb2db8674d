"""Issue 12: a long-lived Renderer holds memory flat; its caches are bounded and drop what a changed file made.

The full RSS curve (500 frames of the full scene on a moving camera) is `python -m vkd20 bench --study
memory`; these tests check the mechanisms quickly and would have caught each leak that was found.
"""

from __future__ import annotations

import os
import shutil

from vkd20 import limits
from vkd20.renderer import Renderer
from vkd20.resources import DATA_DIR
from vkd20.scene.schema import load_scene


def _rss_mb() -> float:
    return int(open("/proc/self/statm").read().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 2**20


def rss_growth_mb(scene, warm_up: int = 10, frames: int = 60) -> float:
    """How much the process's resident memory grows over `frames` renders of scene after `warm_up` ones."""
    with Renderer() as r:
        for _ in range(warm_up):
            r.render(scene)
        before = _rss_mb()
        for _ in range(frames):
            r.render(scene)
        return _rss_mb() - before


def test_displacement_frames_do_not_grow_native_memory():
    """lavapipe 22.3 re-compiled the TES at every descriptor bind while its sampling mode and kernel were
    uniforms (+0.34 MB per frame, about 20 MB here); as specialization constants nothing grows."""
    scene = load_scene("lab3-4-displacement").replace(size=(32, 32), samples=1, displacement_inner=4)
    grown = rss_growth_mb(scene)
    assert grown < 2.0, f"RSS grew {grown:.1f} MB over 60 displacement frames"


def test_a_new_albedo_file_per_frame_stays_within_the_texture_budget(tmp_path, monkeypatch):
    budget = 64 << 20                      # two albedo atlases with their mips (28 MiB each)
    monkeypatch.setattr(limits, "TEXTURE_BUDGET", budget)
    scene = load_scene("lab3-1-texture").replace(size=(16, 16), samples=1)
    with Renderer() as r:
        for i in range(6):
            path = tmp_path / f"albedo{i}.png"
            shutil.copy(DATA_DIR / "numberline_hires.png", path)
            r.render(scene.replace(textures_albedo=str(path)))
        (dev,) = r._devices.values()
        assert dev.textures.total_cost <= budget and len(dev.textures) == 2 and dev.textures.evicted == 4
        live = set(dev.textures.keys()) | set(dev.samplers.keys()) | {dev.uniforms.key(0)}
        for set_key in dev.sets.keys():      # an evicted image takes the descriptor sets naming it along
            assert all(k in live for k in set_key[1]), "a descriptor set names a freed image"
        assert r.counters["textures_uploaded"] == 6


def test_rewriting_a_texture_file_drops_its_old_upload(renderer, tmp_path):
    path = tmp_path / "albedo.png"
    shutil.copy(DATA_DIR / "numberline_hires.png", path)
    scene = load_scene("lab3-1-texture").replace(size=(16, 16), samples=1, textures_albedo=str(path))
    renderer.render(scene)
    stat = os.stat(path)
    os.utime(path, ns=(stat.st_atime_ns, stat.st_mtime_ns + 10**9))      # "rewritten": a new mtime
    renderer.render(scene)
    dev = next(d for d in renderer._devices.values() if any(str(path) in str(k) for k in d.textures.keys()))
    mine = [k for k in dev.textures.keys() if str(path) in str(k)]
    assert len(mine) == 1 and mine[0][2][0][1] == stat.st_mtime_ns + 10**9


def test_a_new_output_size_per_frame_keeps_a_bounded_number_of_targets(renderer):
    scene = load_scene("lab3-1-texture").replace(samples=1)
    for i in range(limits.MAX_TARGETS + 4):
        res = renderer.render(scene.replace(size=(20 + i, 16)))
        assert res.image.shape == (16, 20 + i, 4)
    for dev in renderer._devices.values():
        assert len(dev.targets) <= limits.MAX_TARGETS


def test_a_refined_obj_is_parsed_refined_and_uploaded_once(renderer, tmp_path):
    """Frames after the first reuse the OBJ's parse, its refinement, patch info and vertex buffer."""
    from vkd20.model.mesh import d20
    from vkd20.model.obj import write_obj

    obj = tmp_path / "die.obj"
    write_obj(d20(), obj)
    scene = load_scene("lab3-4-displacement").replace(size=(24, 24), samples=1, mesh=str(obj),
                                                      displacement_subdivide=2)
    first = renderer.render(scene).sidecar["timings"]
    again = [renderer.render(scene).sidecar["timings"] for _ in range(2)]
    assert first.get("mesh_ms", 0) > 0
    assert all("mesh_ms" not in t and "upload_ms" not in t for t in again), again
    os.utime(obj, ns=(os.stat(obj).st_atime_ns, os.stat(obj).st_mtime_ns + 10**9))     # rewritten
    assert renderer.render(scene).sidecar["timings"].get("mesh_ms", 0) > 0

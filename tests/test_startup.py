"""The first image fast and lean: the disk cache of derived data, the CPU mip chain against lavapipe's
blits, the in-memory caches' eviction order, the vectorised per-mesh work, and what `render` imports."""

from __future__ import annotations

import json
import multiprocessing
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from vkd20.colour import srgb_decode, srgb_encode
from vkd20.effects import registry
from vkd20.effects.displacement import gaussian_filtered
from vkd20.frame.cache import Cache
from vkd20.relief import adaptive
from vkd20.scene.schema import load_scene, with_overrides
from vkd20.textures import derived, diskcache
from vkd20.textures.mipmaps import encode_srgb8, mip_chain

ROOT = Path(__file__).resolve().parent.parent


# ---- the disk cache --------------------------------------------------------------------------------
def _arrays(seed: int = 0) -> dict[str, np.ndarray]:
    rng = np.random.default_rng(seed)
    return {"a": rng.integers(0, 65535, (37, 53, 4), dtype=np.uint16), "b": rng.random((5, 3)).astype(np.float32),
            "empty": np.zeros((0, 4), np.uint8)}


def _builder(calls: list, seed: int = 0):
    def build():
        calls.append(1)
        return {"seed": seed}, _arrays(seed)
    return build


def test_an_entry_round_trips_exactly_and_is_built_once(tmp_path):
    cache, calls = diskcache.DiskCache(tmp_path), []
    meta, first = cache.get_or_build(("k", 1), _builder(calls))
    meta2, second = cache.get_or_build(("k", 1), _builder(calls))
    assert calls == [1] and meta == meta2 == {"seed": 0}
    for name, a in _arrays().items():
        assert second[name].dtype == a.dtype and second[name].shape == a.shape
        assert np.array_equal(second[name], a) and np.array_equal(first[name], a)
    assert (cache.hits, cache.misses, cache.rebuilt) == (1, 1, 0)
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".tmp-")]


@pytest.mark.parametrize("damage", ["truncate", "flip a data byte", "flip a header byte", "empty", "garbage"])
def test_a_damaged_entry_is_detected_and_rebuilt(tmp_path, damage):
    cache, calls = diskcache.DiskCache(tmp_path), []
    cache.get_or_build(("k",), _builder(calls))
    path = cache.path(("k",))
    raw = bytearray(path.read_bytes())
    if damage == "truncate":
        raw = raw[:len(raw) - 100]
    elif damage == "flip a data byte":
        raw[-200] ^= 0x10
    elif damage == "flip a header byte":
        raw[20] ^= 0x01
    elif damage == "empty":
        raw = bytearray()
    else:
        raw = bytearray(b"not a cache entry at all" * 10)
    path.write_bytes(bytes(raw))
    _, arrays = cache.get_or_build(("k",), _builder(calls))
    assert calls == [1, 1] and cache.rebuilt == 1
    assert np.array_equal(arrays["a"], _arrays()["a"])
    _, again = diskcache.DiskCache(tmp_path).get_or_build(("k",), _builder(calls))     # the rebuilt entry is whole
    assert calls == [1, 1] and np.array_equal(again["a"], _arrays()["a"])


def test_the_least_recently_used_entries_go_first(tmp_path):
    cache = diskcache.DiskCache(tmp_path)
    size = None
    for i, key in enumerate(("a", "b", "c")):
        cache.get_or_build((key,), _builder([], i))
        os.utime(cache.path((key,)), (1000 + i, 1000 + i))      # a, then b, then c, by last use
        size = cache.path((key,)).stat().st_size
    cache.read(cache.path(("a",)))                                 # a is used again: now the most recent
    cache.max_bytes = 2 * size + 10
    cache.trim()
    assert [cache.path((k,)).exists() for k in ("a", "b", "c")] == [True, False, True]


def test_the_key_holds_the_code_version(tmp_path, monkeypatch):
    cache = diskcache.DiskCache(tmp_path)
    before = cache.path(("k",))
    monkeypatch.setattr(diskcache, "code_version", lambda: "another version")
    assert cache.path(("k",)) != before


def test_an_unwritable_cache_is_skipped_and_leaves_nothing(tmp_path):
    root = tmp_path / "ro"
    root.mkdir()
    root.chmod(0o500)
    try:
        if os.access(root, os.W_OK):           # root ignores permission bits: use a path under a file
            root = tmp_path / "file"
            root.write_text("x")
        cache, calls = diskcache.DiskCache(root), []
        _, arrays = cache.get_or_build(("k",), _builder(calls))
        assert calls == [1] and cache.write_failures == 1 and np.array_equal(arrays["a"], _arrays()["a"])
    finally:
        (tmp_path / "ro").chmod(0o700)
    assert not list((tmp_path / "ro").iterdir())


def test_the_environment_turns_it_off_and_moves_it(tmp_path, monkeypatch):
    monkeypatch.setenv("VKD20_CACHE", "0")
    assert not diskcache.DiskCache.from_environment().enabled
    monkeypatch.setenv("VKD20_CACHE", "1")
    monkeypatch.setenv("VKD20_CACHE_DIR", str(tmp_path / "here"))
    monkeypatch.setenv("VKD20_CACHE_MAX_MB", "3")
    c = diskcache.DiskCache.from_environment()
    assert c.root == tmp_path / "here" and c.max_bytes == 3 << 20


def _hammer(root: str, seed: int, out) -> None:
    cache = diskcache.DiskCache(Path(root))
    sums = []
    for _ in range(20):
        _, arrays = cache.get_or_build(("shared key",), lambda: ({}, _arrays(0)))
        sums.append(int(arrays["a"].astype(np.int64).sum()))
    out.put(sums)


def test_concurrent_processes_read_and_write_one_key_safely(tmp_path):
    ctx = multiprocessing.get_context("spawn")
    q = ctx.Queue()
    procs = [ctx.Process(target=_hammer, args=(str(tmp_path), i, q)) for i in range(4)]
    for p in procs:
        p.start()
    results = [q.get(timeout=60) for _ in procs]
    for p in procs:
        p.join(timeout=60)
        assert p.exitcode == 0
    expected = int(_arrays(0)["a"].astype(np.int64).sum())
    assert all(s == expected for r in results for s in r)
    assert [p.name for p in tmp_path.iterdir()] == [diskcache.DiskCache(tmp_path).path(("shared key",)).name]


@pytest.mark.parametrize("preset,patch_info", [("tessellated", 1), ("full", 0)])
def test_a_cached_render_is_the_same_frame(renderer, tmp_path, monkeypatch, preset, patch_info):
    """A scene from a cold cache, then from its entries (a new renderer, so nothing in memory): the same bits,
    and the second build reads every texture (pixelrelief's: the height map and its quadtree) and the patch
    info (displacement's) from disk."""
    from vkd20.renderer import Renderer

    monkeypatch.setenv("VKD20_CACHE_DIR", str(tmp_path))
    diskcache.reset_shared()
    try:
        scene = load_scene(preset)
        frames = []
        for _ in range(2):
            with Renderer(validation=True) as r:
                frames.append(r.render(scene, precision="8bit").pixels)
                assert not r.validation_messages
        cache = diskcache.shared()
        textures = [e for e in registry().values() if e.name in scene.effects]
        assert cache.misses == len(textures) + patch_info and cache.hits == len(textures) + patch_info
        assert np.array_equal(frames[0], frames[1])
    finally:
        diskcache.reset_shared()


def test_cached_texels_and_patch_info_equal_the_fresh_ones(tmp_path):
    scene = load_scene("full")
    cache = diskcache.DiskCache(tmp_path)
    for effect in (e for e in registry().values() if e.name in scene.effects):
        fresh = derived.texels(effect, scene, diskcache.DiskCache(None))
        derived.texels(effect, scene, cache)
        again = derived.texels(effect, scene, cache)
        assert again.format == fresh.format and again.cube == fresh.cube and again.mipmaps == fresh.mipmaps
        for a, b in zip(fresh.layers, again.layers, strict=True):
            assert np.array_equal(a, b)
        for ca, cb in zip(fresh.chain, again.chain, strict=True):
            assert all(np.array_equal(a, b) for a, b in zip(ca, cb, strict=True))
    assert cache.hits == cache.misses == 3


# ---- the mip chain -------------------------------------------------------------------------------
def test_srgb_encoding_rounds_exactly():
    lin = np.concatenate([np.linspace(0, 1, 200_001), srgb_decode((np.arange(256) + 0.5) / 255) + 1e-9,
                          srgb_decode((np.arange(256) - 0.5).clip(0) / 255) - 1e-9]).astype(np.float32)
    exact = np.round(srgb_encode(lin.astype(np.float64)) * 255)
    assert np.array_equal(encode_srgb8(lin), exact.astype(np.uint8))


@pytest.mark.parametrize("srgb", [True, False])
def test_even_levels_are_the_exact_mean_of_four(srgb):
    rng = np.random.default_rng(3)
    level0 = rng.integers(0, 256, (64, 128, 4), dtype=np.uint8)
    chain = mip_chain(level0, srgb)
    assert [c.shape[:2] for c in chain] == [(32, 64), (16, 32), (8, 16), (4, 8), (2, 4), (1, 2), (1, 1)]
    prev = level0
    for level in chain:
        h, w = level.shape[:2]
        x = prev.astype(np.float64) / 255
        if srgb:
            x[..., :3] = srgb_decode(x[..., :3])
        mean = x.reshape(h, prev.shape[0] // h, w, prev.shape[1] // w, 4).mean(axis=(1, 3))
        if srgb:
            mean[..., :3] = srgb_encode(mean[..., :3])
        assert np.abs(level.astype(np.float64) - mean * 255).max() <= 0.5 + 1e-6
        prev = level


@pytest.mark.parametrize(("shape", "fmt", "srgb"), [((64, 320, 4), "R8G8B8A8_SRGB", True),
                                                     ((37, 70, 4), "R8G8B8A8_SRGB", True),
                                                     ((33, 50, 4), "R8G8B8A8_UNORM", False),
                                                     ((40, 24, 4), "R16G16B16A16_UNORM", False)])
def test_the_cpu_chain_matches_lavapipes_blits(renderer, shape, fmt, srgb):
    """Level by level against vkCmdBlitImage's linear chain (what glGenerateMipmap does): within 2 steps,
    and on level 1 within 0.6 on average. lavapipe's 8-bit UNORM blit rounds up where the exact mean rounds
    to nearest (mean signed difference +0.47 on level 1), and its chain drifts up from level to level by
    that much; the exact chain is test_even_levels_are_the_exact_mean_of_four's."""
    from vkd20.frame.plan import make_plan
    from vkd20.gpu.memory import read_level, upload_texture
    from vkd20.gpu.vk import vk
    from vkd20.scene.schema import Scene

    ctx = renderer._device(make_plan(Scene(effects=()))).ctx
    dtype = np.uint16 if "16" in fmt else np.uint8
    level0 = np.random.default_rng(11).integers(0, np.iinfo(dtype).max + 1, shape, dtype=dtype)
    vk_fmt = getattr(vk, f"VK_FORMAT_{fmt}")
    chain = mip_chain(level0, srgb)
    gpu = upload_texture(ctx, [level0], vk_fmt, mipmaps=True)
    cpu = upload_texture(ctx, [level0], vk_fmt, mipmaps=True, chain=[chain])
    try:
        assert gpu.spec.mip_levels == cpu.spec.mip_levels == len(chain) + 1
        step = 257 if dtype == np.uint16 else 1       # 16-bit: compare in 8-bit steps
        for lv in range(1, gpu.spec.mip_levels):
            blit = read_level(ctx, gpu, lv, 0, dtype, 4).astype(np.int64)
            ours = read_level(ctx, cpu, lv, 0, dtype, 4).astype(np.int64)
            assert np.array_equal(ours, chain[lv - 1])               # uploaded as made
            diff = np.abs(blit - ours) / step
            assert diff.max() <= 2 and (lv > 1 or diff.mean() <= 0.6), (lv, diff.max(), diff.mean())
    finally:
        gpu.close()
        cpu.close()


# ---- the in-memory caches ------------------------------------------------------------------------
class _Closable:
    def __init__(self, name: str, closed: list):
        self.name, self._closed = name, closed

    def close(self) -> None:
        self._closed.append(self.name)


def test_the_renderer_cache_evicts_the_least_recently_used_entry():
    closed: list[str] = []
    cache: Cache = Cache("t", max_items=2)
    for key in ("a", "b"):
        cache.get(key, lambda key=key: _Closable(key, closed))
    cache.begin_frame()
    cache.get("a", lambda: _Closable("a again", closed))          # a is used: b is now the oldest
    cache.begin_frame()
    cache.get("c", lambda: _Closable("c", closed))
    assert closed == ["b"] and cache.keys() == ["a", "c"]
    cache.begin_frame()
    cache.get("d", lambda: _Closable("d", closed))
    assert closed == ["b", "a"] and cache.keys() == ["c", "d"]


def test_the_cost_budget_evicts_the_least_recently_used_too():
    closed: list[str] = []
    cache: Cache = Cache("t", max_cost=30, cost=lambda v: 10)
    for key in ("a", "b", "c"):
        cache.begin_frame()
        cache.get(key, lambda key=key: _Closable(key, closed))
    cache.begin_frame()
    cache.get("a", lambda: None)
    cache.begin_frame()
    cache.get("d", lambda: _Closable("d", closed))
    assert closed == ["b"]


# ---- vectorised per-mesh and texture work -------------------------------------------------------
def test_the_summed_area_table_and_the_dilation_are_exact():
    rng = np.random.default_rng(2)
    mask = rng.random((61, 97)) < 0.05
    mask[10:20] = False
    sat = adaptive.summed_area(mask)
    ref = np.zeros((62, 98), np.int64)
    ref[1:, 1:] = mask.cumsum(0).cumsum(1)
    assert np.array_equal(sat, ref)
    height = np.where(mask, 7, 0).astype(np.uint16)
    grown = adaptive.dilated_nonzero(height)
    pad = np.pad(mask, 1)
    ref_grown = np.zeros_like(mask)
    for dy in (-1, 0, 1):
        for dx in (-1, 0, 1):
            ref_grown |= pad[1 + dy:1 + dy + mask.shape[0], 1 + dx:1 + dx + mask.shape[1]]
    assert np.array_equal(grown, ref_grown)


def test_the_gaussian_skips_only_rows_it_cannot_change():
    rng = np.random.default_rng(4)
    raw = (rng.random((50, 40)) ** 3 * 65535).astype(np.uint16)
    raw[:12] = 0
    raw[30:41] = 0
    x = raw.astype(np.float64) / 65535
    k = np.arange(-2, 3)
    w = np.exp(-(k * k) / 2.0)
    w /= w.sum()
    for axis in (0, 1):
        pad = [(0, 0), (0, 0)]
        pad[axis] = (2, 2)
        xp = np.pad(x, pad, mode="edge")
        n = x.shape[axis]
        x = sum(wi * (xp[i:i + n] if axis == 0 else xp[:, i:i + n]) for i, wi in enumerate(w))
    assert np.abs(gaussian_filtered(raw, 2, 1.0) - x).max() < 1e-6


def test_render_imports_none_of_the_study_packages(tmp_path):
    code = ("import sys; from vkd20.cli import main; rc = main(['render', '--size', '64x64', '-o', sys.argv[1]]);"
            "print(sorted({m.split('.')[0] for m in sys.modules} & {'matplotlib', 'flip_evaluator', 'tqdm', "
            "'moderngl'})); sys.exit(rc)")
    env = dict(os.environ, VKD20_CACHE_DIR=str(tmp_path / "cache"))
    p = subprocess.run([sys.executable, "-c", code, str(tmp_path / "x.png")], capture_output=True, text=True,
                       env=env, cwd=ROOT, timeout=120)
    assert p.returncode == 0, p.stderr
    assert p.stdout.strip().splitlines()[-1] == "[]"


def test_profile_reports_peak_rss_and_the_bytes_held(tmp_path):
    env = dict(os.environ, VKD20_CACHE_DIR=str(tmp_path / "cache"))
    p = subprocess.run([sys.executable, "-m", "vkd20", "render", "--scene", "tessellated", "--size", "96x96",
                        "--profile", "-o", str(tmp_path / "x.png")], capture_output=True, text=True, env=env, cwd=ROOT,
                       timeout=120)
    assert p.returncode == 0, p.stderr
    lines = p.stderr.splitlines()
    at = next(i for i, line in enumerate(lines) if line.split()[:1] == ["memory"])
    rows = {line[:64].strip(): float(line[64:]) for line in lines[at + 1:]}
    assert 50 < rows["peak RSS of the process"] < 2000
    sidecar = json.loads((tmp_path / "x.png.json").read_text())
    uploaded = sum(t["width"] * t["height"] * t["layers"] for t in sidecar["textures"])
    assert rows["held after the frame: textures"] * 2**20 >= uploaded            # at least one byte per texel
    assert rows["held after the frame: render targets"] * 2**20 == pytest.approx(
        96 * 96 * (4 * (4 + 4) + 4 + 2 * 4), abs=0.06 * 2**20)
    assert rows["held after the frame: vertex buffers"] > 0


def test_a_small_child_of_a_big_process_is_measured_small():
    """The process study's peak RSS is the child's own (VmHWM), not the rusage that counts the parent's
    memory at fork: with 400 MB held here, `vkd20 --version` still measures as the small process it is."""
    import sys

    from vkd20.studies.profile import _run_measured

    held = bytearray(400 * 2**20)
    held[::4096] = b"\1" * len(held[::4096])
    _, peak = _run_measured([sys.executable, "-m", "vkd20", "--version"], dict(os.environ))
    assert 5 < peak < 150, peak
    del held


def test_textures_are_written_in_place_with_the_same_pixels(renderer, monkeypatch):
    """On a unified-memory device (lavapipe) every texture with its CPU mip chain is a linear image written
    in place, with no staging buffer or copy; each preset draws the same pixels, bit for bit, as through
    the staging copy."""
    import vkd20.gpu.memory as memory
    from vkd20.renderer import Renderer

    scenes = [with_overrides(load_scene(p), size=[96, 96]) for p in ("full", "lab3-2-envmap", "lab3-3-normalmap",
                                                                    "parallax", "meshrelief")]
    placed = [renderer.render(s) for s in scenes]
    for res in placed:
        assert {t["upload"] for t in res.sidecar["textures"]} == {"in place"}
    monkeypatch.setattr(memory, "_writable_in_place", lambda ctx, spec: False)
    with Renderer(validation=True) as staged:
        for scene, res in zip(scenes, placed, strict=True):
            other = staged.render(scene)
            assert {t["upload"] for t in other.sidecar["textures"]} == {"staging"}
            np.testing.assert_array_equal(other.image, res.image)
        assert not staged.validation_messages


def test_prefetched_texels_are_the_same_and_taken_once(tmp_path, monkeypatch):
    """derived.prefetch reads the texels on a worker thread (what `render` does while it makes the instance
    and device): texels() takes each result once, equal to the texels read without it, and reads the disk
    cache only through the worker (a miss each, then no second read)."""
    monkeypatch.setenv("VKD20_CACHE_DIR", str(tmp_path))
    diskcache.reset_shared()
    try:
        scene = load_scene("full")
        effects = [registry()[e] for e in scene.effects]
        derived.prefetch(effects, scene)
        got = [derived.texels(e, scene) for e in effects]
        cache = diskcache.shared()
        assert cache.misses == len(effects) and cache.hits == 0 and not derived._AHEAD
        for e, src in zip(effects, got, strict=True):
            want = derived.texels(e, scene, diskcache.DiskCache(None))
            assert all(np.array_equal(a, b) for a, b in zip(src.layers, want.layers, strict=True))
            assert all(np.array_equal(a, b) for c, d in zip(src.chain, want.chain, strict=True)
                       for a, b in zip(c, d, strict=True))
        assert cache.hits == 0                      # the checks above read no entry of this cache
    finally:
        diskcache.reset_shared()


def test_a_failing_prefetch_is_repeated_and_reported_by_texels(tmp_path, monkeypatch):
    """A file that breaks after the prefetch read it (or a prefetch that failed) changes nothing: texels()
    does the work itself and its error is the one a user sees."""
    from vkd20.errors import UserError

    monkeypatch.setenv("VKD20_CACHE", "0")
    diskcache.reset_shared()
    try:
        bad = tmp_path / "bad.png"
        bad.write_bytes(b"not a png")
        scene = with_overrides(load_scene("lab3-1-texture"), **{"textures.albedo": str(bad)})
        effect = registry()["texture"]
        derived.prefetch([effect], scene)
        with pytest.raises(UserError, match="bad.png"):
            derived.texels(effect, scene)
        assert not derived._AHEAD
    finally:
        diskcache.reset_shared()

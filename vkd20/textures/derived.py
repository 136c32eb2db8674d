"""What both APIs derive from a scene's files before anything is uploaded, kept in the disk cache.

- `texels(effect, scene)`: an effect's decoded (and derived) layers, opaque RGBA where the image had no
  alpha, with their mip chain made on the CPU. Both back ends (vkd20/renderer/, vkd20/gl/renderer.py)
  upload it as it is, every level in one copy: no GPU blits (glGenerateMipmap / vkCmdBlitImage), which
  lavapipe pays a shader compile for in every process (vkd20/textures/mipmaps.py).
- `patch_info(effect, scene, mesh)`: the per-patch flags of adaptive tessellation.
"""

from __future__ import annotations

import concurrent.futures
import threading
from dataclasses import replace
from typing import TYPE_CHECKING

import numpy as np

from vkd20.gpu.spec import TextureSource
from vkd20.gpu.vk import vk
from vkd20.textures import diskcache
from vkd20.textures.mipmaps import mip_chain

if TYPE_CHECKING:
    from vkd20.effects import Effect
    from vkd20.scene.schema import Scene

SRGB_FORMATS = frozenset({vk.VK_FORMAT_R8G8B8A8_SRGB})


def rgba(layer: np.ndarray) -> np.ndarray:
    """An RGB layer with an opaque alpha channel (the formats uploaded are 1- or 4-channel)."""
    if layer.ndim == 2 or layer.shape[2] == 4:
        return layer
    return np.concatenate([layer, np.full(layer.shape[:2] + (1,), np.iinfo(layer.dtype).max, layer.dtype)], axis=2)


def _input_hashes(effect: Effect, scene: Scene) -> tuple[str, ...] | None:
    """The content hash of every file the effect reads; None if one cannot be read (the effect's own
    loader then says which, and nothing is cached)."""
    try:
        return tuple(diskcache.file_hash(p) for p in effect.source_paths(scene))
    except OSError:
        return None


def _cached(cache: diskcache.DiskCache | None, key, build):
    """(meta, arrays) through the process's (or the given) disk cache, or straight from build(). key() is
    asked only when the cache is on (hashing the inputs is the cache's cost); None means: do not cache."""
    cache = diskcache.shared() if cache is None else cache
    k = key() if cache.enabled else None
    return build() if k is None else cache.get_or_build(k, build)


# Texels read ahead on a worker thread (prefetch), taken once by texels(): key -> Future of (meta, arrays).
_AHEAD: dict[tuple, concurrent.futures.Future] = {}
_AHEAD_LOCK = threading.Lock()


def prefetch(effects: list[Effect], scene: Scene) -> None:
    """Start reading these effects' texels (from the disk cache, or decoding and filtering them) on a worker
    thread, so that a process's first frame overlaps them with what does not need them: the Vulkan instance
    and device, the mesh. texels() takes a result whose key matches its own and otherwise works as without
    it; a failure here is not reported (texels() repeats the work and reports it). What is not taken is
    dropped by the next prefetch: at most one scene's texels are held."""
    jobs = [(k, (lambda e=e: _texels_entry(e, scene, None, ahead=False)[1]))
            for e in effects if e.load is not None and (k := _texels_key(e, scene)) is not None]
    if not jobs:
        return
    pool = concurrent.futures.ThreadPoolExecutor(max_workers=1, thread_name_prefix="vkd20-prefetch")
    with _AHEAD_LOCK:
        _AHEAD.clear()
        _AHEAD.update({k: pool.submit(job) for k, job in jobs})
    pool.shutdown(wait=False)            # the thread ends with its last job


def _texels_key(effect: Effect, scene: Scene):
    inputs = _input_hashes(effect, scene)
    return None if inputs is None else ("texels", effect.name, inputs, effect.texture_variant(scene),
                                        scene.sampler.for_map(effect.name).mipmap != "none")


def _texels_entry(effect: Effect, scene: Scene, cache: diskcache.DiskCache | None, ahead: bool = True):
    """(key, (meta, arrays)) through the disk cache, or (ahead) a prefetched result with the same key."""
    cache = diskcache.shared() if cache is None else cache
    k = _texels_key(effect, scene) if cache.enabled or (ahead and _AHEAD) else None
    with _AHEAD_LOCK:
        ready = _AHEAD.pop(k, None) if ahead and k is not None else None
    if ready is not None:
        try:
            return k, ready.result()
        except Exception:        # noqa: BLE001  (the work is repeated below and its error reported there)
            pass

    def build():
        src = _build(effect, scene)
        arrays = {f"l{i}": a for i, a in enumerate(src.layers)}
        arrays |= {f"l{i}m{m}": a for i, c in enumerate(src.chain) for m, a in enumerate(c)}
        meta = {"name": src.name, "format": src.format, "cube": src.cube, "mipmaps": src.mipmaps,
                "layers": len(src.layers), "levels": len(src.chain[0]) if src.chain else 0}
        return meta, arrays

    return k, _cached(cache, lambda: k, build)


def texels(effect: Effect, scene: Scene, cache: diskcache.DiskCache | None = None) -> TextureSource:
    """The effect's texture with every level, from the disk cache when its inputs were seen before (or from
    prefetch()). The key: the content of every file, the effect's variant and whether mips are made."""
    _, (meta, arrays) = _texels_entry(effect, scene, cache)
    layers = tuple(arrays[f"l{i}"] for i in range(meta["layers"]))
    chain = tuple(tuple(arrays[f"l{i}m{m}"] for m in range(meta["levels"])) for i in range(meta["layers"]))
    return TextureSource(meta["name"], effect.source_paths(scene), layers, meta["format"], cube=meta["cube"],
                         mipmaps=meta["mipmaps"], chain=chain if meta["mipmaps"] else ())


def _build(effect: Effect, scene: Scene) -> TextureSource:
    src = effect.load(scene)       # only now is any file of this effect opened
    layers = tuple(rgba(layer) for layer in src.layers)
    if not src.mipmaps:
        chain = ()
    elif src.chain:            # the effect made its own levels (pixelrelief's min-depth quadtree)
        chain = src.chain
    else:
        chain = tuple(tuple(mip_chain(layer, src.format in SRGB_FORMATS)) for layer in layers)
    return replace(src, layers=layers, chain=chain)


def nbytes(src: TextureSource) -> int:
    return sum(a.nbytes for a in src.layers) + sum(a.nbytes for c in src.chain for a in c)


def patch_info(effect: Effect, scene: Scene, mesh, cache: diskcache.DiskCache | None = None) -> np.ndarray:
    """effect.patch_info(scene, mesh), from the disk cache when the same mesh and files were seen before."""
    def key():
        inputs = _input_hashes(effect, scene)
        return None if inputs is None else ("patch_info", effect.name, inputs, effect.texture_variant(scene),
                                            diskcache.array_hash(mesh.positions, mesh.uvs))

    _, arrays = _cached(cache, key, lambda: ({}, {"info": effect.patch_info(scene, mesh)}))
    return arrays["info"]

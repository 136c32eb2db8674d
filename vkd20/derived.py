"""What both APIs derive from a scene's files before anything is uploaded, kept in the disk cache.

- `texels(effect, scene)`: an effect's decoded (and derived) layers, opaque RGBA where the image had no
  alpha, with their mip chain made on the CPU. Both back ends (vkd20/renderer.py, vkd20/gl/renderer.py)
  upload it as it is, every level in one copy: no GPU blits (glGenerateMipmap / vkCmdBlitImage), which
  lavapipe pays a shader compile for in every process (vkd20/mipmaps.py).
- `patch_info(effect, scene, mesh)`: the per-patch flags of adaptive tessellation.
"""

from __future__ import annotations

from dataclasses import replace
from typing import TYPE_CHECKING

import numpy as np

from vkd20 import diskcache
from vkd20.effects import Effect, TextureSource
from vkd20.gpu.vk import vk
from vkd20.mipmaps import mip_chain

if TYPE_CHECKING:
    from vkd20.scene import Scene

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


def texels(effect: Effect, scene: Scene, cache: diskcache.DiskCache | None = None) -> TextureSource:
    """The effect's texture with every level, from the disk cache when its inputs were seen before. The key:
    the content of every file, the effect's variant and whether mips are made."""
    def key():
        inputs = _input_hashes(effect, scene)
        return None if inputs is None else ("texels", effect.name, inputs, effect.texture_variant(scene),
                                            scene.sampler.mipmap != "none")

    def build():
        src = _build(effect, scene)
        arrays = {f"l{i}": a for i, a in enumerate(src.layers)}
        arrays |= {f"l{i}m{m}": a for i, c in enumerate(src.chain) for m, a in enumerate(c)}
        meta = {"name": src.name, "format": src.format, "cube": src.cube, "mipmaps": src.mipmaps,
                "layers": len(src.layers), "levels": len(src.chain[0]) if src.chain else 0}
        return meta, arrays

    meta, arrays = _cached(cache, key, build)
    layers = tuple(arrays[f"l{i}"] for i in range(meta["layers"]))
    chain = tuple(tuple(arrays[f"l{i}m{m}"] for m in range(meta["levels"])) for i in range(meta["layers"]))
    return TextureSource(meta["name"], effect.source_paths(scene), layers, meta["format"], cube=meta["cube"],
                         mipmaps=meta["mipmaps"], chain=chain if meta["mipmaps"] else ())


def _build(effect: Effect, scene: Scene) -> TextureSource:
    src = effect.load(scene)       # only now is any file of this effect opened
    layers = tuple(rgba(layer) for layer in src.layers)
    chain = tuple(tuple(mip_chain(layer, src.format in SRGB_FORMATS)) for layer in layers) if src.mipmaps else ()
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

"""One module per lab technique. Each declares everything the technique adds to a frame:

- `define`: the shader define that compiles its code in (a SPIR-V variant, not a runtime branch);
- `defines(scene)`: the defines per stage (default: `define` in the fragment stage); stages the plan does
  not build (the tessellation stages without displacement) are ignored;
- `texture_variant(scene)`: what besides the files decides the uploaded texels (part of the cache key);
- `vertex_needs(scene)`: what it needs in the vertex stream beyond position, normal, uv ("tangents",
  "patch_info");
- `binding`: the descriptor it adds (binding number, GLSL name, stages);
- `features`: device features it needs;
- `scene_keys`: the scene keys it reads;
- `load(scene)`: the image(s) it reads, decodes and uploads; only called when the effect is on;
- `specialization(scene)`: specialization constants per stage, for values that steer loops and branches;
- `sampler(scene)`: how its texture is sampled, (SamplerSettings, cube) -- default: the scene's [sampler].
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from vkd20.gpu.pipeline import BindingSpec
from vkd20.scene import EFFECTS, Scene


@dataclass(frozen=True)
class TextureSource:
    """Decoded texels ready to upload (row 0 first in memory), plus what the sidecar reports."""

    name: str
    paths: tuple[Path, ...]
    layers: tuple[np.ndarray, ...] = field(compare=False)
    format: int
    cube: bool = False
    mipmaps: bool = True


@dataclass(frozen=True)
class Effect:
    name: str
    define: str
    binding: BindingSpec
    scene_keys: tuple[str, ...]
    load: Callable[[Scene], TextureSource]
    source_paths: Callable[[Scene], tuple[Path, ...]]
    features: Callable[[Scene], frozenset[str]] = lambda scene: frozenset()
    specialization: Callable[[Scene], tuple[tuple[str, tuple[tuple[int, str, float], ...]], ...]] = (
        lambda scene: ())
    defines: Callable[[Scene], dict[str, tuple[str, ...]]] | None = None
    texture_variant: Callable[[Scene], tuple] = lambda scene: ()
    vertex_needs: Callable[[Scene], frozenset[str]] = lambda scene: frozenset()
    sampler: Callable[[Scene], tuple] | None = None
    patch_info: Callable | None = None      # (scene, mesh) -> per-vertex (3F, 4) floats, for "patch_info"

    def sampler_settings(self, scene: Scene) -> tuple:
        """(SamplerSettings, cube) for this effect's texture."""
        if self.sampler is not None:
            return self.sampler(scene)
        from vkd20.gpu.memory import SamplerSettings

        s = scene.sampler
        return SamplerSettings(s.filter, s.mipmap, s.wrap, s.anisotropy), False

    def stage_defines(self, scene: Scene) -> dict[str, tuple[str, ...]]:
        return self.defines(scene) if self.defines is not None else {"fragment": (self.define,)}


def registry() -> dict[str, Effect]:
    from vkd20.effects import displacement, envmap, normalmap, texture

    effects = {m.EFFECT.name: m.EFFECT for m in (texture, envmap, normalmap, displacement)}
    assert tuple(effects) == EFFECTS
    return effects

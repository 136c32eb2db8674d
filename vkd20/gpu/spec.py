"""Plain descriptions of what a pipeline binds and is built from, importable without the Vulkan loader: the
effects declare their bindings with them (vkd20.gpu.pipeline turns them into descriptor set layouts), their
textures' texels, and the SPIR-V of a shader variant."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np


@dataclass(frozen=True)
class BindingSpec:
    binding: int
    name: str
    kind: str                 # uniform | sampler2D | samplerCube
    stages: tuple[str, ...]

    def as_dict(self) -> dict:
        return {"binding": self.binding, "name": self.name, "type": self.kind, "stages": list(self.stages)}


@dataclass(frozen=True)
class TextureSource:
    """Decoded texels ready to upload (row 0 first in memory), plus what the sidecar reports."""

    name: str
    paths: tuple[Path, ...]
    layers: tuple[np.ndarray, ...] = field(compare=False)
    format: int
    cube: bool = False
    mipmaps: bool = True
    chain: tuple[tuple[np.ndarray, ...], ...] = field(default=(), compare=False)   # levels 1.. per layer


@dataclass(frozen=True)
class ShaderCode:
    """One compiled variant (vkd20/frame/spirv.py's ShaderLibrary reads them)."""

    name: str
    code: bytes

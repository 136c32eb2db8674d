"""Plain descriptions of what a pipeline binds, importable without the Vulkan loader (the effects declare
their bindings with it; vkd20.gpu.pipeline turns them into descriptor set layouts)."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class BindingSpec:
    binding: int
    name: str
    kind: str                 # uniform | sampler2D | samplerCube
    stages: tuple[str, ...]

    def as_dict(self) -> dict:
        return {"binding": self.binding, "name": self.name, "type": self.kind, "stages": list(self.stages)}

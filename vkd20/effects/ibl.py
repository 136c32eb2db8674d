"""Image-based lighting for glTF's BRDF (with `pbr`): the environment cube as the light, split-sum style.

    specular = (F0 A + B) prefiltered(r, roughness) + Fms Ems irradiance(n)
    diffuse  = base (1 - metallic) (1 - (F0 A + B) - Fms Ems) irradiance(n)

prefiltered(): the cube convolved with the GGX lobe, one mip level per roughness; irradiance(): 9
spherical-harmonic coefficients (uniforms sh0..sh8); (A, B): pbr's table. Ess = A + B, Ems = 1 - Ess,
Favg = F0 + (1 - F0) / 21, Fms = (F0 A + B) Favg / (1 - Ems Favg): the energy the single-scattering lobe
loses at high roughness given back (Fdez-Aguera 2019, as Filament does), so a white furnace stays white.
All computed in numpy once per environment (vkd20/textures/ibl.py) and kept in the disk cache.

GL -> Vulkan: a cube with its own mip chain (R8G8B8A8_SRGB for an LDR environment, else R32G32B32A32_SFLOAT),
binding 8.
Scene keys: [ibl] environment, intensity, size, samples, dominant_direction. Shader: IBL in d20.frag.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from vkd20.assets.files import file_key
from vkd20.checks import bool_check, in_range, string_check
from vkd20.effects import Effect, Mode, TextureSource
from vkd20.effects.pbr import RELIEF
from vkd20.gpu.spec import BindingSpec

if TYPE_CHECKING:
    from vkd20.scene.schema import Scene


@dataclass(frozen=True)
class Ibl:
    """The [ibl] table."""

    environment: str = "cube-room"      # a cube's prefix or folder (as textures.environment), or a .hdr/.exr
    intensity: float = 1.0              # scales the environment's radiance
    size: int = 64                      # the prefiltered cube's level-0 face (level m: roughness m / log2 size)
    samples: int = 96                   # GGX samples per prefiltered texel
    # Read the prefiltered cube at the lobe's dominant direction, between the mirror direction and the normal as
    # roughness grows (Lagarde and de Rousiers 2014), not at the mirror direction the split sum assumes: against
    # the converged reference a rough metal under a bright lobe errs about a quarter as much on the median block
    # (docs/light.md, bench --study light). false: the mirror direction, as the Khronos Sample Viewer reads it.
    dominant_direction: bool = True


def _power_of_two(key: str, v) -> int:
    from vkd20.errors import UserError

    n = in_range(4, 512, integer=True)(key, v)
    if n & (n - 1):
        raise UserError(f"{key} must be a power of two (one mip level per halving), got {n}")
    return n


CHECKS = {"environment": string_check, "intensity": in_range(0, 1e6), "size": _power_of_two,
          "samples": in_range(1, 4096, integer=True), "dominant_direction": bool_check}


def paths(scene: Scene):
    from vkd20.assets.images import cube_exists, cube_face_paths

    return tuple(cube_face_paths(scene.resolve(scene.ibl.environment, exists=cube_exists)))


def linear_faces(scene: Scene) -> np.ndarray:
    """(6, n, n, 3) linear radiance of the environment: six faces sRGB-decoded, or a panorama converted."""
    from vkd20.textures.environment import linear_cube

    return linear_cube(list(paths(scene)))


def load(scene: Scene) -> TextureSource:
    """The prefiltered levels: 8-bit sRGB where every value is at most 1 (an LDR environment: llvmpipe
    filters 8-bit texels on its fast path, and sRGB keeps the dark end's precision), else 32-bit float."""
    from vkd20.colour import srgb_encode
    from vkd20.gpu.vk import vk
    from vkd20.textures.ibl import prefiltered

    levels = prefiltered(linear_faces(scene), scene.ibl.size, scene.ibl.samples)
    if max(float(lv.max()) for lv in levels) <= 1.0:
        fmt = vk.VK_FORMAT_R8G8B8A8_SRGB
        rgba = [np.concatenate([np.round(srgb_encode(lv) * 255), np.full(lv.shape[:3] + (1,), 255.0)],
                               axis=3).astype(np.uint8) for lv in levels]
    else:
        fmt = vk.VK_FORMAT_R32G32B32A32_SFLOAT
        rgba = [np.concatenate([lv, np.ones(lv.shape[:3] + (1,))], axis=3).astype(np.float32) for lv in levels]
    return TextureSource("prefiltered", paths(scene), tuple(rgba[0]), fmt, cube=True, mipmaps=True,
                         chain=tuple(tuple(lv[f] for lv in rgba[1:]) for f in range(6)))


def sampler(scene: Scene):
    """Trilinear, clamped, a cube: the level is the roughness."""
    from vkd20.gpu.memory import SamplerSettings

    return SamplerSettings("linear", "linear", "clamp", 1.0), True


def irradiance(scene: Scene, stamps: tuple | None = None) -> np.ndarray:
    """(9, 3) SH coefficients of E / pi times the intensity. stamps: the faces' (path, mtime, size), as the
    frame found them (Frame.files["ibl"]; found here without); computed once per process for them, else
    through the disk cache by the faces' content."""
    if stamps is None:
        stamps = file_key(paths(scene))
    return _irradiance(stamps) * scene.ibl.intensity


@functools.lru_cache(maxsize=8)
def _irradiance(stamps: tuple) -> np.ndarray:
    from vkd20.textures import diskcache
    from vkd20.textures.ibl import irradiance_sh

    files = tuple(Path(path) for path, _, _ in stamps)

    def build():
        from vkd20.textures.environment import linear_cube

        faces = linear_cube(list(files))
        return {}, {"sh": irradiance_sh(faces)}

    cache = diskcache.shared()
    if cache.enabled:
        _, arrays = cache.get_or_build(("ibl-sh", tuple(diskcache.file_hash(p) for p in files)), build)
    else:
        _, arrays = build()
    out = np.array(arrays["sh"])
    out.flags.writeable = False
    return out


def _sh(k: int):
    def value(scene: Scene, frame: dict):
        if not scene.has("ibl"):
            return (0.0, 0.0, 0.0, 0.0)
        return (*irradiance(scene, frame["files"].get("ibl"))[k], 0.0)
    return value


def check(scene: Scene, origin: str) -> None:
    from vkd20.errors import UserError

    if scene.has("ibl") and not scene.has("pbr"):
        raise UserError(f"{origin}: ibl lights glTF's BRDF: add pbr to the effects")


MODE = Mode.of({"fragment": ("IBL",)})

EFFECT = Effect(
    name="ibl", order=36, excludes=RELIEF, requires=("pbr",),
    binding=BindingSpec(8, "prefiltered", "samplerCube", ("fragment",)),
    section=(Ibl, CHECKS),
    modes=(MODE,), mode=lambda scene: MODE,
    load=load, source_paths=paths, sampler=sampler, check=check,
    texture_variant=lambda scene: (scene.ibl.size, scene.ibl.samples),
    uniforms={"ibl": lambda scene, frame: (scene.ibl.intensity, float(np.log2(scene.ibl.size)),
                                           1.0 if scene.ibl.dominant_direction else 0.0, 0.0),
              **{f"sh{k}": _sh(k) for k in range(9)}})

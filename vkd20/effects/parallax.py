"""Beyond the lab, parallax occlusion mapping: the relief of lab 3.4 seen through a flat face.

The fragment stage marches the view ray through the height field S = P + s h N in the face's own frame
(Pu, Pv, N from screen derivatives, exact on flat faces), from the relief's top plane to its bottom in
`min_steps` (face-on) to `max_steps` (grazing) steps, bisects the last step `refine` times and takes the
secant; texture and normal lookups then use the uv it hit, and without the normal map the shading
normal is the relief's own (central differences of the height). Silhouettes and depth stay the flat
face's: only what is seen through a face moves. No tessellation, no extra vertex data.

GL -> Vulkan: nothing new beyond lab 3.3 (one more sampler, binding 5); the loop bounds and the scale are
specialization constants (VkSpecializationInfo) where GL would use uniforms or #defines.
Scene keys: textures.height, [parallax]. Shader: PARALLAX in d20.frag.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from vkd20.assets.files import file_stamp
from vkd20.checks import in_range, length_check, string_check
from vkd20.effects import Effect, Mode, TextureSource
from vkd20.errors import UserError
from vkd20.gpu.spec import BindingSpec

if TYPE_CHECKING:
    from vkd20.scene.schema import Scene

MAX_STEPS = 256


@dataclass(frozen=True)
class Parallax:
    """The [parallax] table."""

    scale: float = -0.1          # s, world units: the displacement's default (negative: engraved)
    min_steps: int = 8           # march steps face-on ...
    max_steps: int = 32          # ... and at grazing angles
    refine: int = 5              # bisections of the step that crossed the surface
    sigma: float = 1.0           # texels: the Gaussian applied at load, as the displacement's default


CHECKS = {"scale": length_check, "min_steps": in_range(1, MAX_STEPS, integer=True),
          "max_steps": in_range(1, MAX_STEPS, integer=True), "refine": in_range(0, 16, integer=True),
          "sigma": in_range(0, 64)}


def paths(scene: Scene):
    return (scene.resolve(scene.textures.height),)


def height_texels(scene: Scene) -> np.ndarray:
    """The uploaded map: uint16, row 0 at v = 0, filtered with the Gaussian of `sigma` (radius 2 sigma) --
    decoded and filtered once, by the displacement's cache of the same map."""
    from vkd20.effects.displacement import decoded_height

    (path,) = paths(scene)
    sigma = scene.parallax.sigma
    return decoded_height(str(path), file_stamp(path), True, max(1, int(np.ceil(2 * sigma))), sigma)


def load(scene: Scene) -> TextureSource:
    from vkd20.gpu.vk import vk

    (path,) = paths(scene)
    texels = height_texels(scene)
    # Level 0 only: the march reads with textureLod (its uv jumps between steps, so derivatives mean little).
    return TextureSource("height", (path,), (texels,), vk.VK_FORMAT_R16_UNORM, mipmaps=False)


def sampler(scene: Scene):
    """Bilinear, clamped, level 0 (the height is data)."""
    from vkd20.gpu.memory import SamplerSettings

    return SamplerSettings("linear", "none", "clamp", 1.0), False


def check(scene: Scene, origin: str) -> None:
    p = scene.parallax
    if p.min_steps > p.max_steps:
        raise UserError(f"{origin}: parallax.min_steps ({p.min_steps}) must not exceed parallax.max_steps "
                        f"({p.max_steps}): min_steps is the face-on count, max_steps the grazing one")


def specialization(scene: Scene):
    p = scene.parallax
    return (("fragment", ((0, "i", p.min_steps), (1, "i", p.max_steps), (2, "i", p.refine), (3, "f", p.scale))),)


MODE = Mode.of({"fragment": ("PARALLAX",)})

EFFECT = Effect(
    name="parallax", perspective_only=True, order=40,
    binding=BindingSpec(5, "height_map", "sampler2D", ("fragment",)),
    keys={"textures.height": ("numberline_df_inv.png", string_check)},
    section=(Parallax, CHECKS), lengths=("scale",), check=check,
    modes=(MODE,), mode=lambda scene: MODE,
    load=load, source_paths=paths, sampler=sampler, specialization=specialization,
    texture_variant=lambda scene: ("gaussian", scene.parallax.sigma))

"""Relief as a mesh (beyond the lab): the displaced surface built once on the CPU from the same filtered height
map as displacement, drawn as plain triangles by a vertex + fragment pipeline, shaded with the same
per-pixel normals (vkd20/relief/displaced.py).

Why: lavapipe runs the tessellation stages in software, and a tessellated triangle costs about twice a plain
one, plus about 3.4 us per patch (docs/tessellation.md). A user who knows that displaces the mesh once and
draws plain triangles; this is that technique, measured beside the tessellated one in the relief study.

GL -> Vulkan: nothing new, no tessellation stages and no tessellationShader feature: a vertex buffer with
two more attributes (the base surface's UV Jacobian, locations 5 and 6) and the displacement map at
binding 4 for the fragment stage only. Scene keys: textures.relief_mesh, [meshrelief]. Shaders:
MESH_JACOBIAN in d20.vert, PIXEL_NORMALS in d20.frag.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

from vkd20.assets.files import file_stamp
from vkd20.checks import choice, in_range, length_check, string_check
from vkd20.effects import Effect, Mode, TextureSource
from vkd20.gpu.spec import BindingSpec

if TYPE_CHECKING:
    from vkd20.scene.schema import Scene


@dataclass(frozen=True)
class MeshRelief:
    """The [meshrelief] table."""

    scale: float = -0.1               # world units: displacement's default (negative: engraved)
    sigma: float = 1.0                # texels: the Gaussian applied at load, as displacement's default
    subdivide: int = 16               # each triangle into k x k sub-patches, as displacement's default
    pixels_per_segment: float = 3.0   # finer than displacement's 4: a plain triangle costs about half a tessellated one
    max_lod: int = 64                 # a relief sub-patch's grid at most max_lod x max_lod (the tessellator's 64)
    normals: str = "pixel"            # per pixel from the map, as the tessellated default, or "vertex"


CHECKS = {"scale": length_check, "sigma": in_range(0, 64), "subdivide": in_range(1, 32, integer=True),
          "pixels_per_segment": in_range(0.25, 1024), "max_lod": in_range(1, 256, integer=True),
          "normals": choice("pixel", "vertex")}


def paths(scene: Scene):
    return (scene.resolve(scene.textures.relief_mesh),)


def height_texels(scene: Scene):
    """The map as uploaded and as the mesh is displaced by: uint16, Gaussian-filtered (radius 2 sigma),
    decoded and filtered once (displacement's cache of the same file)."""
    import numpy as np

    from vkd20.effects.displacement import decoded_height

    (path,) = paths(scene)
    sigma = scene.meshrelief.sigma
    return decoded_height(str(path), file_stamp(path), True, max(1, int(np.ceil(2 * sigma))), sigma)


def load(scene: Scene) -> TextureSource:
    from vkd20.gpu.vk import vk
    from vkd20.relief.heightfield import with_gradient

    return TextureSource("relief mesh height", paths(scene), (with_gradient(height_texels(scene)),),
                         vk.VK_FORMAT_R16G16B16A16_UNORM, mipmaps=False)


def sampler(scene: Scene):
    from vkd20.gpu.memory import SamplerSettings

    return SamplerSettings("linear", "none", "clamp", 1.0), False


def build_mesh(scene: Scene, mesh, mesh_key: tuple, mats: dict, get):
    """(key, the relief mesh for this view, its draw list): the sub-patches once per mesh and map, the mesh
    once per distinct set of levels (a still camera reuses it; a moving one builds its view's)."""
    import numpy as np

    from vkd20.relief.displaced import ReliefPatches
    from vkd20.relief.drawlists import DrawLists
    from vkd20.textures import derived

    m = scene.meshrelief
    texels = height_texels(scene)
    (path,) = paths(scene)
    base_key = (mesh_key, "meshrelief", str(path), file_stamp(path), m.sigma, m.subdivide)
    # the sub-patches' flags through the disk cache, as displacement's (the same map and grid: the same flags)
    patches = get(base_key, lambda: ReliefPatches(mesh, texels, m.subdivide,
                                                  info_of=lambda refined: derived.patch_info(EFFECT, scene, refined)))
    lv = patches.view(mats, scene.size, m.pixels_per_segment, scene.camera.eye, m.scale, scene.camera.near,
                      m.max_lod)
    key = (*base_key, m.scale, m.normals, lv.key())
    built = get(key, lambda: patches.build(texels, m.scale, lv, vertex_normals=m.normals == "vertex"))
    indices = np.arange(3 * built.face_count, dtype=np.uint32)
    relief, flat = int((lv.visible & patches.relief).sum()), int((lv.visible & ~patches.relief).sum())
    counts = {"relief sub-patches": {"patches": relief, "triangles": built.face_count - flat,
                                     "largest level": int(lv.level.max())},
              "flat sub-patches": {"patches": flat, "triangles": flat},       # one undisplaced triangle each
              "culled sub-patches": {"patches": int((~lv.visible).sum()), "triangles": 0}}
    return key, built, DrawLists(indices, (), (0, len(indices)), counts)


def patch_info(scene: Scene, mesh):
    """The refined mesh's per-patch flags from the filtered map (vkd20.relief.adaptive.patch_info): what the relief
    mesh is built from, cached on disk like displacement's."""
    from vkd20.relief.adaptive import patch_info as flags

    return flags(mesh.positions, mesh.uvs, height_texels(scene))


def check(scene: Scene, origin: str) -> None:
    from vkd20.errors import UserError

    for other in EFFECT.excludes:
        if scene.has("meshrelief") and scene.has(other):
            raise UserError(f"{origin}: meshrelief and {other} are two ways to draw the same relief: choose one")


MODES = {"pixel": Mode.of({"fragment": ("PIXEL_NORMALS",)}, needs=("jacobian",)),
         "vertex": Mode.of({})}        # the displaced surface's normal per vertex, interpolated

EFFECT = Effect(
    name="meshrelief", perspective_only=True, order=55,
    binding=BindingSpec(4, "displacement_map", "sampler2D", ("fragment",)),
    keys={"textures.relief_mesh": ("numberline_df_inv.png", string_check)},
    section=(MeshRelief, CHECKS), lengths=("scale",), excludes=("displacement", "parallax"),
    modes=tuple(MODES.values()), mode=lambda scene: MODES[scene.meshrelief.normals], load=load, source_paths=paths,
    sampler=sampler,
    texture_variant=lambda scene: ("gaussian", scene.meshrelief.sigma), build_mesh=build_mesh, check=check,
    patch_info=patch_info,
    uniforms={"tess.z": lambda scene, frame: scene.meshrelief.scale})

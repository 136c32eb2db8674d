"""The world as the GPU sees it: relative to the eye, in units of the mesh's size.

Scenes and meshes stay float64 on the CPU. Before anything reaches float32, every point is taken relative
to the eye and every length divided by the mesh's size (`Mesh.unit`, the largest distance of a vertex from
its centre): the eye sits at the origin, the mesh's centre at (centre - eye) / unit (a model matrix that is
a pure translation of order 1..1e9), the light at (light - eye) / unit, near and far and the relief's depths
(each effect's `lengths`) divided by unit. This is the "relative to eye" technique of large-world renderers
(Cesium, Unreal's large world coordinates), plus a normalised scale. A uniformly scaled or translated world
gives the GPU the same numbers to float64's rounding, so the same image; float32 only ever holds numbers
of order 1, however large or small the world.

    gpu = to_gpu(scene, mesh, warnings)
    gpu.scene, gpu.matrices      # what the uniforms, the TCS mirror, the textures and the plan read

The limits here follow from the arithmetic, not from caution: see each constant.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from vkd20.checks import MAX_VALUE
from vkd20.effects import registry
from vkd20.errors import UserError
from vkd20.model.mesh import Mesh
from vkd20.scene.camera import matrices
from vkd20.scene.schema import Scene

# Beyond MAX_EYE_DISTANCE sizes from the eye the mesh covers less than a pixel at any allowed view: at the
# narrowest field of view (1e-3 degrees) and the largest image (16384 rows) its radius is 0.94 pixels at
# 1e9 sizes, and float32 squares of such distances (1e18) are still finite.
MAX_EYE_DISTANCE = 1e9
# A point light farther than this many sizes is moved along its direction to this distance: its direction
# over the mesh changes by less than 1e-12 radians, far below float32's 6e-8, and the shaders' squared
# distances to it stay finite.
MAX_LIGHT_DISTANCE = 1e12
# The near plane in sizes: below MIN_NEAR the projection's depth numbers (near / distance) leave float32's
# normal range (1.2e-38) for the die's distances; above MAX_VALUE nothing of the mesh is in front of it.
MIN_NEAR = 1e-30
# Far from the world's origin float64 itself is coarse: at FAR_SIZES sizes it spaces numbers a thousandth
# of the size apart (float64 spaces 1e12 by 1.2e-4), so the scene's own coordinates carry that error.
FAR_SIZES = 4e12


@dataclass(frozen=True)
class GpuWorld:
    scene: Scene                      # the scene in GPU units: eye at 0, lengths in mesh sizes
    matrices: dict[str, np.ndarray]   # model (a translation), view (a rotation), projection: float64
    unit: float                       # world units per GPU unit: the mesh's size
    origin: tuple[float, float, float]   # the world point at the GPU's origin: the eye
    lights: tuple = ()                # the file's punctual lights drawn (gpu_lights), at most MAX_FILE_LIGHTS

    def describe(self) -> dict:
        """The sidecar's "gpu_space" entry."""
        return {"origin": list(self.origin), "unit": self.unit}


def to_gpu(scene: Scene, mesh: Mesh, warnings: list[str]) -> GpuWorld:
    """The scene and matrices in GPU units; bad placements raise UserError, coarse ones add warnings."""
    cam = scene.camera
    eye, unit = np.asarray(cam.eye, np.float64), float(mesh.unit)

    def rel(p) -> np.ndarray:
        return (np.asarray(p, np.float64) - eye) / unit

    centre, target = rel(mesh.origin), rel(cam.target)
    distance = float(np.linalg.norm(centre))
    if distance > MAX_EYE_DISTANCE:
        raise UserError(f"the mesh is {distance:.3g} of its sizes from camera.eye, beyond {MAX_EYE_DISTANCE:g}: "
                        "there it covers less than a pixel at any field of view and size")
    near, far = cam.near / unit, cam.far / unit
    if not MIN_NEAR <= near <= MAX_VALUE:
        raise UserError(f"camera.near is {near:.3g} of the mesh's size ({unit:.3g}): it must lie within "
                        f"{MIN_NEAR:g}..{MAX_VALUE:g} sizes (below, float32 depth underflows; above, the "
                        "mesh is behind it)")
    # (a far light or target is harmless: only their directions matter, and those stay exact)
    far_out = max(float(np.abs(eye).max()), float(np.abs(mesh.origin).max())) / unit
    if far_out > FAR_SIZES:
        warnings.append(f"the camera or the mesh is {far_out:.3g} mesh sizes from the world's origin, where float64 "
                        f"spaces coordinates {np.spacing(far_out):.2g} sizes apart: move the scene towards the origin")
    light = rel(scene.light.position)
    reach = float(np.linalg.norm(light))
    if reach > MAX_LIGHT_DISTANCE:
        light *= MAX_LIGHT_DISTANCE / reach
    gpu_cam = dataclasses.replace(cam, eye=(0.0, 0.0, 0.0), target=_tuple(target / np.linalg.norm(target)),
                                  near=near, far=far, ymag=cam.ymag / unit)
    sections = {}
    for effect in registry().values():
        if effect.lengths:
            table = getattr(scene, effect.name)
            values = {k: getattr(table, k) / unit for k in effect.lengths}
            for k, v in values.items():       # (an effect that is off may still lend a length: the
                if abs(v) > MAX_VALUE and scene.has(effect.name):      # derived normal map's depth)
                    raise UserError(f"{effect.name}.{k} is {v:.3g} of the mesh's size: at most {MAX_VALUE:g}")
            sections[effect.name] = dataclasses.replace(table, **values)
    gpu_scene = dataclasses.replace(scene, camera=gpu_cam, light=dataclasses.replace(scene.light,
                                    position=_tuple(light)), **sections)
    model = np.eye(4)
    model[:3, 3] = centre
    return GpuWorld(gpu_scene, matrices(gpu_cam, *scene.size, model), unit, _tuple(eye),
                    gpu_lights(scene, mesh, rel, unit, warnings))


MAX_FILE_LIGHTS = 4


def gpu_lights(scene: Scene, mesh: Mesh, rel, unit: float, warnings: list[str]) -> tuple:
    """A glTF's KHR_lights_punctual lights as pbr draws them, in GPU units: positions relative to the eye and
    ranges in mesh sizes; a point or spot light's candela over unit^2, so that I / d^2 with d in mesh sizes
    is the irradiance at world distance d x unit (a directional light's lux are what they are)."""
    lights = getattr(mesh, "lights", None) or []
    if not (lights and scene.light.file_lights and scene.has("pbr")):
        return ()
    if len(lights) > MAX_FILE_LIGHTS:
        warnings.append(f"the model has {len(lights)} punctual lights: the first {MAX_FILE_LIGHTS} are drawn")
    out = []
    for light in lights[:MAX_FILE_LIGHTS]:
        local = light["type"] != "directional"
        out.append({**light, "position": _tuple(rel(light["position"])),
                    "intensity": light["intensity"] / (unit * unit) if local else light["intensity"],
                    "range": light["range"] / unit if light["range"] else None})
    return tuple(out)


def world_matrices(scene: Scene) -> dict[str, np.ndarray]:
    """The same camera in world units (model = identity): the sidecar's matrices, for clip = P V [x, 1]
    of a world point."""
    return matrices(scene.camera, *scene.size)


def _tuple(v) -> tuple[float, float, float]:
    return tuple(float(x) for x in v)  # type: ignore[return-value]


"""A user's model in its own scene: the effects its materials call for, and a camera that frames it.

The die's scene (`full`) engraves the d20's numbers and reflects a room; a model brought by a user gets the
`model` preset instead (`vkd20 render MODEL`, or `--set mesh=MODEL` without `--scene`), whose two keys this
module resolves once the mesh is loaded, before the frame is planned:

- `effects = "auto"`: `texture` where the material has a base-colour texture, `normalmap` where it has a
  normal texture; a glTF material (every glTF material is metallic-roughness) adds `pbr` and `ibl`: glTF's
  BRDF lit by the preset's neutral studio environment and its white key light (a file's own
  KHR_lights_punctual lights replace the key light), an MTL material keeps the lab's Blinn-Phong under the
  same key light. Nothing of the die's: no atlas, no engraving, no room.
- `camera.fit = true`: the eye, target, near and far planes and the light's position are measured from the
  centre of the mesh's bounding sphere (`Mesh.origin`, the centre of its bounding box) in units of its radius
  (`Mesh.unit`), so `--camera AZ,EL,DIST` orbits the model with DIST in radii and a turntable orbits its
  centre. The preset's eye is 3.8 radii away: at its 35 degree field of view the sphere fills 86% of the
  image's height, the model itself less, never more.

The resolved scene has world coordinates and a list of effects, so the sidecar says what was drawn.
"""

from __future__ import annotations

import collections
import dataclasses
import functools
import weakref

import numpy as np

from vkd20.errors import UserError
from vkd20.model.materials import MeshMaterial
from vkd20.model.mesh import Mesh
from vkd20.scene.schema import AUTO_EFFECTS, Scene, with_overrides

DEFAULT_IBL_ENVIRONMENT = Scene().ibl.environment


MODEL_ENVIRONMENT = "cube-studio"     # a model's image-based light: a neutral studio, not the die's room


@functools.cache
def preset_light_intensity() -> float:
    """The model preset's key light (data/scenes/model.toml): a scene that keeps it lets a file's own
    KHR_lights_punctual lights replace it; any other intensity is the user's, and stays."""
    from vkd20.scene.schema import load_scene

    return load_scene("model").light.intensity


def auto_effects(material: MeshMaterial | None) -> dict:
    """The scene keys `effects = "auto"` stands for, from the mesh's material (or none)."""
    if material is None:
        return {"effects": ()}
    effects = [name for name, has in (("texture", material.albedo is not None),
                                      ("normalmap", material.normal is not None)) if has]
    if material.metallic is not None or material.roughness is not None:
        # a glTF material: glTF's BRDF, lit by the environment and the scene's key light
        orm = {f"textures_{k}": str(getattr(material, k)) for k in ("metallic_roughness", "occlusion")
               if getattr(material, k) is not None}      # (the maps' files, named now: the scene checks them)
        glow = {"textures_emissive": str(material.emissive_map)} if material.emissive_map is not None else {}
        return {"effects": (*effects, "pbr", "ibl", *(("orm",) if orm else ()), *(("emission",) if glow else ())),
                **orm, **glow}
    return {"effects": tuple(effects)}          # an MTL's: the lab's Blinn-Phong under the scene's light


def fitted_camera(scene: Scene, mesh: Mesh) -> dict:
    """The camera and light of a `camera.fit` scene in world units (keys for with_overrides)."""
    cam, origin, unit = scene.camera, np.asarray(mesh.origin, np.float64), float(mesh.unit)

    def world(p) -> tuple[float, float, float]:
        return tuple(float(x) for x in origin + unit * np.asarray(p, np.float64))

    lens = {"camera_ymag": cam.ymag * unit} if cam.projection == "orthographic" else {}
    return {"camera_eye": world(cam.eye), "camera_target": world(cam.target), "camera_near": cam.near * unit,
            "camera_far": cam.far * unit, "camera_fit": False, "light_position": world(scene.light.position),
            **lens}


def file_camera(scene: Scene, mesh: Mesh) -> dict:
    """`camera.gltf`: the model's own camera, by its index in the file's `cameras` array or by name, as scene
    keys (world units; no fit): a perspective or an orthographic one (its ymag; the width is the image's,
    xmag is not used: viewers fit the image's aspect alike)."""
    wanted = scene.camera.gltf
    if isinstance(wanted, int):
        found = next((c for c in mesh.cameras if c["index"] == wanted), None)
    else:
        found = next((c for c in mesh.cameras if c["name"] == wanted), None)
    if found is None:
        names = [f"{c['index']}: {c['name']!r}" for c in mesh.cameras]
        has = f"its {len(names)}: {', '.join(names)}" if names else "it places none"
        raise UserError(f"camera.gltf: the model has no camera {wanted!r} placed by a node ({has})")
    if "type" in found:
        raise UserError(f"camera.gltf: camera {found['index']} ({found['name']!r}) has no {found['type']} table")
    return {**{f"camera_{k}": v for k, v in found.items() if k not in ("name", "index", "xmag")},
            "camera_fit": False}


def backdrop(scene: Scene, effects: tuple[str, ...], environment) -> dict:
    """Keys that put the environment behind a scene whose effects lack envmap: envmap added as a backdrop
    over `environment` (the ibl's, unless the user named textures.environment), with material.reflectivity 0
    (no reflection compiled) unless the user named one; pbr mixes no reflection by it anyway."""
    if "envmap" in effects:
        return {}
    out: dict = {"effects": (*effects, "envmap")}
    if "material.reflectivity" not in scene.given and "pbr" not in effects:
        out["material_reflectivity"] = 0.0
    if "textures.environment" not in scene.given:
        out["textures_environment"] = environment
    return out


def with_environment(scene: Scene, environment: str, background: bool = True) -> Scene:
    """`--environment FILE` (a cube's prefix or folder, a .hdr or .exr): the environment that lights the scene
    (the die's envmap reflection, a model's ibl) and, with `background`, backs it; a scene whose effects
    lack envmap gets it as the backdrop. A model's effects ("auto") are resolved with its mesh: model_scene
    adds the backdrop then."""
    auto = scene.effects == (AUTO_EFFECTS,)
    changes: dict = {}
    if auto or scene.has("envmap") or background:
        changes["textures_environment"] = environment
    if auto or scene.has("ibl"):
        changes["ibl_environment"] = environment
    if background:
        changes["background"] = "environment"
        if not auto:
            changes.update({k: v for k, v in backdrop(scene, scene.effects, environment).items()
                            if k != "textures_environment"})
    return with_overrides(scene, origin="--environment", **changes) if changes else scene


# model_scene's results by (the scene without its view, the mesh, the material): a turntable's or a batch's
# views of one model differ in camera.eye, target and up (and the light's position) alone, which are then set
# on the cached scene instead of validating the whole scene again for every frame and part.
_RESOLVED: collections.OrderedDict = collections.OrderedDict()
MAX_RESOLVED = 32
_VIEW = {"eye": (0.0, 0.0, 1.0), "target": (0.0, 0.0, 0.0), "up": (0.0, 1.0, 0.0)}


def model_scene(scene: Scene, mesh: Mesh, material: MeshMaterial | None = None) -> Scene:
    """The scene with its model's keys resolved (itself when it has none to resolve); material: a part's,
    for its effects (the mesh's own otherwise); the framing is the whole mesh's."""
    cam = scene.camera
    neutral = dataclasses.replace(scene, camera=dataclasses.replace(cam, **_VIEW),
                                  light=dataclasses.replace(scene.light, position=(0.0, 0.0, 0.0)))
    key = (neutral, scene.base_dir, scene.given, id(mesh), id(material))     # (the two fields eq leaves out)
    hit = _RESOLVED.get(key)
    if hit is None or hit[0]() is not mesh or (material is not None and hit[1]() is not material):
        # (weak references: the cache keeps no mesh alive, and an id reused by a new mesh is no hit)
        hit = (weakref.ref(mesh), weakref.ref(material) if material is not None else None,
               _model_scene(neutral, mesh, material))
        _RESOLVED[key] = hit
        while len(_RESOLVED) > MAX_RESOLVED:
            _RESOLVED.popitem(last=False)
    _RESOLVED.move_to_end(key)
    resolved = hit[2]
    if resolved is neutral:
        return scene
    if cam.gltf != "":                    # the file's camera: the scene's view does not enter it
        view = resolved.camera
    elif cam.fit:                         # the view measured from the mesh's centre in its radii, as fitted_camera
        origin, unit = np.asarray(mesh.origin, np.float64), float(mesh.unit)
        view = dataclasses.replace(resolved.camera, up=cam.up, **{
            k: tuple(float(x) for x in origin + unit * np.asarray(getattr(cam, k), np.float64))
            for k in ("eye", "target")})
    else:
        view = cam
    if cam.fit:
        light = tuple(float(x) for x in np.asarray(mesh.origin, np.float64)
                      + float(mesh.unit) * np.asarray(scene.light.position, np.float64))
    else:
        light = scene.light.position
    return dataclasses.replace(resolved, camera=view, light=dataclasses.replace(resolved.light, position=light))


def _model_scene(scene: Scene, mesh: Mesh, material: MeshMaterial | None = None) -> Scene:
    changes: dict = {}
    if scene.effects == (AUTO_EFFECTS,):
        changes.update(auto_effects(material if material is not None else mesh.material))
        if mesh.lights and scene.light.intensity == preset_light_intensity():
            changes["light_intensity"] = 0.0         # a file lit by its own lights: the key light steps aside
        if "ibl" in changes["effects"] and scene.ibl.environment == DEFAULT_IBL_ENVIRONMENT \
                and "ibl.environment" not in scene.given:
            changes["ibl_environment"] = MODEL_ENVIRONMENT          # (a scene's own environment stays)
        if scene.background == "environment":
            changes.update(backdrop(scene, changes["effects"], changes.get("ibl_environment", scene.ibl.environment)))
    if scene.camera.gltf != "":
        changes.update(file_camera(scene, mesh))
        if scene.camera.fit:              # the light as fitted; the file's camera replaces the fitted one
            changes["light_position"] = fitted_camera(scene, mesh)["light_position"]
    elif scene.camera.fit:
        changes.update(fitted_camera(scene, mesh))
    return with_overrides(scene, origin="the model's scene", **changes) if changes else scene

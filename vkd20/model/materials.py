"""A mesh file's own material (an OBJ's MTL, a glTF material), and how it fills a scene's keys.

What a file names is used unless the scene names its own (a key left at its default):

    MTL          glTF                                     scene key
    map_Kd       baseColorTexture                         textures.albedo
    Kd           baseColorFactor (linear, made sRGB)       material.base_color (sRGB)
    map_Bump,    normalTexture                            textures.normal (an 8-bit tangent-space map)
    bump, norm   normalTexture.scale                      material.normal_scale
    -            the texture's sampler                    sampler.filter, sampler.mipmap, sampler.wrap
    -            the other textures' samplers             sampler.maps (where they differ from it)

Paths are resolved next to the MTL (or the glTF). A missing MTL file or a missing texture it names is a
warning (the mesh's geometry is fine; the scene's own texture is used instead, as a viewer would do).
"""

from __future__ import annotations

import dataclasses
import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from vkd20.colour import srgb_encode


@dataclass(frozen=True)
class MeshMaterial:
    name: str
    albedo: Path | None = None
    normal: Path | None = None
    base_color: tuple[float, float, float] | None = None     # sRGB, as the scene's
    sampler: dict = field(default_factory=dict)               # filter / mipmap / wrap (glTF)
    warnings: tuple[str, ...] = ()
    normal_scale: float | None = None                        # glTF normalTexture.scale
    metallic: float | None = None                            # glTF metallicFactor (its default: 1)
    roughness: float | None = None                           # glTF roughnessFactor (its default: 1)
    double_sided: bool = False                               # glTF doubleSided
    emissive: tuple[float, float, float] | None = None       # linear: emissiveFactor x emissiveStrength
    alpha: float | None = None                               # baseColorFactor's alpha
    alpha_cutoff: float | None = None                        # alphaMode MASK's alphaCutoff (None: opaque)
    alpha_blend: bool = False                                # alphaMode BLEND
    metallic_roughness: Path | None = None                   # glTF metallicRoughnessTexture (G roughness, B metal)
    occlusion: Path | None = None                            # glTF occlusionTexture (R)
    occlusion_strength: float | None = None                  # its strength
    emissive_map: Path | None = None                         # glTF emissiveTexture (sRGB; times `emissive`)
    vertex_colors: bool = False                              # the mesh has COLOR_0 (Mesh.colors)
    uv_transform: tuple[float, ...] | None = None            # the albedo's KHR_texture_transform, our uvs
    map_samplers: dict = field(default_factory=dict)          # effect -> the sampler of its texture (glTF)


def used_materials(raw: bytes) -> list[str]:
    """The names an OBJ's `usemtl` lines give, each once, in file order."""
    return list(dict.fromkeys(u.decode("latin-1").strip()
                              for u in re.findall(rb"^[ \t]*usemtl[ \t]+([^\r\n#]+)", raw, re.M)))


def read_obj_materials(obj_path: Path, raw: bytes, uses: list[str]) -> dict[str | None, MeshMaterial]:
    """The materials of the OBJ's `mtllib` by the `usemtl` names `uses` (the MTL's first under None when
    the file uses none); {} without an mtllib; a missing MTL file is one material of warnings."""
    lib = re.search(rb"^[ \t]*mtllib[ \t]+([^\r\n#]+)", raw, re.M)
    if lib is None:
        return {}
    name = lib.group(1).decode("latin-1").strip()
    path = obj_path.resolve().parent / name
    try:
        text = path.read_text(encoding="latin-1")
    except OSError as exc:
        missing = MeshMaterial(name, warnings=(f"{obj_path}: mtllib {name}: {exc.strerror}: drawn in the scene's "
                                               "own colour, without the file's materials",))
        return {u: missing for u in uses or [None]}
    return {u: _parse_mtl(path, text, [u] if u is not None else []) for u in uses or [None]}


def _parse_mtl(path: Path, text: str, uses: list[str]) -> MeshMaterial:
    wanted = uses[0] if uses else None
    blocks: dict[str, dict[str, tuple[list[str], int, str]]] = {}   # name -> key -> (words, line, keyword)
    current = None
    for lineno, line in enumerate(text.splitlines(), 1):
        parts = line.split("#", 1)[0].split()
        if not parts:
            continue
        if parts[0] == "newmtl":
            current = " ".join(parts[1:])
            blocks.setdefault(current, {})
        elif current is not None:
            blocks[current][parts[0].lower()] = (parts[1:], lineno, parts[0])
    if not blocks:
        return MeshMaterial(path.name, warnings=(f"{path}: no materials (newmtl) in the MTL file",))
    name = wanted if wanted in blocks else next(iter(blocks))
    keys, notes = blocks[name], []
    if wanted is not None and wanted not in blocks:
        notes.append(f"{path}: no material {wanted!r} (usemtl): {name!r} is used")

    def texture(*names: str) -> Path | None:
        for key in names:
            if key in keys and keys[key][0]:
                words, lineno, keyword = keys[key]
                name = map_file(words).replace("\\", "/")          # (Windows exporters write tex\a.png)
                file = path.parent / name
                if name and file.is_file():
                    return file
                notes.append(f"{path}:{lineno}: {keyword} {name!r} is missing: material {current_name!r} is drawn "
                             "without it")
                return None
        return None

    current_name = name
    kd = None
    kd_words, kd_line, _ = keys.get("kd", ([], 0, "Kd"))
    if len(kd_words) >= 3:
        try:
            kd = tuple(min(1.0, max(0.0, float(x))) for x in kd_words[:3])
        except ValueError:
            notes.append(f"{path}:{kd_line}: Kd {' '.join(kd_words)} is not three numbers: ignored")
    return MeshMaterial(name, texture("map_kd"), texture("map_bump", "bump", "norm"), kd,  # type: ignore[arg-type]
                        warnings=tuple(notes))


# MTL map options and how many arguments each takes (Wavefront's MTL spec; -o/-s/-t take 1 to 3 numbers)
_MAP_OPTIONS = {"-blendu": 1, "-blendv": 1, "-boost": 1, "-mm": 2, "-texres": 1, "-clamp": 1, "-bm": 1,
                "-imfchan": 1, "-type": 1, "-cc": 1, "-o": 3, "-s": 3, "-t": 3}


def map_file(words: list[str]) -> str:
    """The file name of an MTL map statement's words: its -options skipped, the rest (which may hold
    spaces, as in `map_Kd fuze uv.jpg`) joined."""
    i = 0
    while i < len(words) and words[i].lower() in _MAP_OPTIONS:
        n = _MAP_OPTIONS[words[i].lower()]
        i += 1
        if n == 3:                        # 1 to 3 numbers
            for _ in range(3):
                try:
                    float(words[i])
                except (IndexError, ValueError):
                    break
                i += 1
        else:
            i += n
    return " ".join(words[i:])


def linear_to_srgb(rgb) -> tuple[float, float, float]:
    """glTF's baseColorFactor is linear; the scene's base_color is sRGB like its images."""
    return tuple(round(float(x), 9) for x in srgb_encode(np.asarray(rgb, np.float64)))  # type: ignore[return-value]


# the effect drawing each of a material's other textures: ([textures] key, MeshMaterial field) of its files
_MAP_TEXTURES = {"normalmap": (("normal", "normal"),),
                 "orm": (("metallic_roughness", "metallic_roughness"), ("occlusion", "occlusion")),
                 "emission": (("emissive", "emissive_map"),)}


def _map_samplers(material: MeshMaterial, textures, base, given: frozenset) -> tuple:
    """sampler.maps of a file's textures that the scene draws (`textures`: the scene's [textures], the file's
    images, not the user's own) whose sampler differs from the albedo's `base`, in the keys the user did not
    name."""
    out = {}
    for effect, settings in material.map_samplers.items():
        if not any(getattr(material, own) is not None and getattr(textures, key) == str(getattr(material, own))
                   for key, own in _MAP_TEXTURES[effect]):
            continue
        own = {k: v for k, v in settings.items() if f"sampler.{k}" not in given and v != getattr(base, k)}
        if own:
            out[effect] = tuple(sorted(own.items()))
    return tuple(sorted(out.items()))


def applied(scene, material: MeshMaterial | None, defaults, warnings: list[str]):
    """The scene with the file's material in the keys the scene leaves at their defaults (`defaults`: a
    Scene() to compare with), and the file's sampler in every [sampler] key the user did not name
    (Scene.given: a preset's sampler, the model preset's trilinear one, yields to the file's); the
    material's warnings added."""
    if material is None:
        return scene
    warnings.extend(material.warnings)
    textures, mat, sampler = {}, {}, {}
    if material.albedo is not None and scene.textures.albedo == defaults.textures.albedo:
        textures["albedo"] = str(material.albedo)
    if material.normal is not None and scene.textures.normal == defaults.textures.normal:
        textures["normal"] = str(material.normal)
    for key, file in (("metallic_roughness", material.metallic_roughness), ("occlusion", material.occlusion),
                      ("emissive", material.emissive_map)):
        if file is not None and getattr(scene.textures, key) == getattr(defaults.textures, key):
            textures[key] = str(file)
    if material.base_color is not None and tuple(scene.material.base_color) == tuple(defaults.material.base_color):
        mat["base_color"] = material.base_color
    if material.normal_scale is not None and scene.material.normal_scale == defaults.material.normal_scale:
        mat["normal_scale"] = material.normal_scale
    for key in ("double_sided", "vertex_colors", "alpha_blend"):
        if getattr(material, key) and getattr(scene.material, key) == getattr(defaults.material, key):
            mat[key] = True
    for key in ("emissive", "alpha", "alpha_cutoff", "uv_transform", "metallic", "roughness", "occlusion_strength"):
        value = getattr(material, key)
        if value is not None and getattr(scene.material, key) == getattr(defaults.material, key):
            mat[key] = value
    for key, value in material.sampler.items():       # the file's sampler, unless the user named the key
        if f"sampler.{key}" not in scene.given:
            sampler[key] = value
    final = dataclasses.replace(scene.sampler, **sampler)
    if "sampler.maps" not in scene.given:
        maps = _map_samplers(material, dataclasses.replace(scene.textures, **textures), final, scene.given)
        if maps != final.maps:
            sampler["maps"] = maps
    changes = {}
    if textures:
        changes["textures"] = dataclasses.replace(scene.textures, **textures)
    if mat:
        changes["material"] = dataclasses.replace(scene.material, **mat)
    if sampler:
        changes["sampler"] = dataclasses.replace(scene.sampler, **sampler)
    return dataclasses.replace(scene, **changes) if changes else scene

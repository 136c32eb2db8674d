"""glTF 2.0 meshes (.gltf with external or embedded buffers, .glb) through pygltflib.

Every triangle primitive of the default scene (or of scene 0, or of every root node without scenes), with
its node transforms composed in float64; POSITION, NORMAL, TANGENT, the base colour texture's TEXCOORD set
(0 or 1), COLOR_0 and the indices. glTF's
texture coordinates start at the image's top left and ours at its bottom left (v up), so v becomes 1 - v.
A mirroring transform (negative determinant) flips the winding back to counter-clockwise and the
tangents' handedness with it. The material (vkd20/model/materials.py): baseColorTexture and baseColorFactor
become albedo and base colour, normalTexture the normal map, the base colour texture's sampler the
scene's sampler. What the renderer does not draw (skins, morph targets, a second texture coordinate set,
metal-roughness and the other PBR maps, alphaMode BLEND, the emissive and occlusion textures, extensions,
animations) is said once, in one warning each, and so are the file's cameras (camera.gltf picks one:
Mesh.cameras). doubleSided, emissiveFactor (with KHR_materials_emissive_strength), the base colour's alpha,
alphaMode MASK, KHR_texture_transform and COLOR_0 (Mesh.colors) become material keys.
Embedded images (data URIs, buffer views) are written to a folder of this process's, removed at exit.
"""

from __future__ import annotations

import atexit
import base64
import dataclasses
import hashlib
import shutil
import tempfile
from pathlib import Path

import numpy as np
from pyglm import glm

from vkd20.errors import UserError
from vkd20.model.materials import MeshMaterial, linear_to_srgb
from vkd20.model.mesh import MAX_COORDINATE, Mesh, MeshPart, placed, placement

COMPONENTS = {5120: np.int8, 5121: np.uint8, 5122: np.int16, 5123: np.uint16, 5125: np.uint32, 5126: np.float32}
WIDTH = {"SCALAR": 1, "VEC2": 2, "VEC3": 3, "VEC4": 4, "MAT2": 4, "MAT3": 9, "MAT4": 16}
WRAP = {10497: "repeat", 33648: "mirror", 33071: "clamp"}
MIN_FILTER = {9728: ("nearest", "none"), 9729: ("linear", "none"), 9984: ("nearest", "nearest"),
              9985: ("linear", "nearest"), 9986: ("nearest", "linear"), 9987: ("linear", "linear")}
_IMAGES: list[Path] = []
EMISSIVE_STRENGTH = "KHR_materials_emissive_strength"
TEXTURE_TRANSFORM = "KHR_texture_transform"
LIGHTS = "KHR_lights_punctual"
SUPPORTED_EXTENSIONS = frozenset({EMISSIVE_STRENGTH, TEXTURE_TRANSFORM, LIGHTS})


def read_gltf(path: Path, animation: str = "", time: float = 0.0) -> Mesh:
    """The file's triangles in its scene's rest pose, or posed by `animation` (a name or an index, as
    text) at `time` seconds (vkd20/model/animation.py)."""
    try:
        from pygltflib import GLTF2
    except ImportError:
        raise UserError("glTF meshes need pygltflib: pip install pygltflib") from None
    try:
        g = GLTF2().load(str(path))
    except OSError as exc:
        raise UserError(f"cannot read mesh {path}: {exc.strerror or exc}") from None
    except Exception as exc:                # pygltflib raises what json and dataclasses raise
        raise UserError(f"{path}: not a glTF 2.0 file ({type(exc).__name__}: {str(exc)[:120]})") from None
    if g is None:
        raise UserError(f"{path}: not a glTF 2.0 file")
    reader = _Reader(g, path, animation, time)
    notes: list[str] = []
    parts = reader.triangles(notes)
    if not parts:
        raise UserError(f"{path}: no triangle primitives in the glTF's scene")
    p = np.concatenate([x["p"] for x in parts])
    names = [n for x in parts for n in [x["name"]] * len(x["p"])]
    if not np.isfinite(p).all():
        raise UserError(f"{path}: non-finite vertex position (nan or inf)")
    if np.abs(p).max() > MAX_COORDINATE:
        raise UserError(f"{path}: vertex position {np.abs(p).max():.3g} is beyond the supported range "
                        f"+-{MAX_COORDINATE:g}")
    normals = None
    if all(x["n"] is not None for x in parts):
        normals = np.concatenate([x["n"] for x in parts]).reshape(-1, 3)
    elif any(x["n"] is not None for x in parts):
        notes.append(f"{path}: some primitives have no NORMAL: normals computed for the whole mesh")
    origin, unit = placement(path, p.reshape(-1, 3))
    # one material per glTF material index the primitives name (None: none named), each with its uv set
    materials = {i: reader.material(i, notes) for i in dict.fromkeys(x["material"] for x in parts)}
    uv = _uv_sets(parts, materials, notes, path)
    runs = _runs(parts, materials)
    material = runs[0].material
    mesh = placed(p, uv, names, origin, unit, normals, material)
    mesh.parts = runs if len(runs) > 1 else ()
    if normals is not None and all(x["t"] is not None for x in parts):
        mesh._tangents = np.concatenate([x["t"] for x in parts]).reshape(-1, 4)
    mesh.cameras = [_camera_keys(c, mesh) for c in reader.cameras]
    mesh.lights = reader.lights
    if any(x["c"] is not None for x in parts):        # white where a primitive has none
        mesh.colors = np.concatenate([x["c"] if x["c"] is not None else np.ones(x["p"].shape[:2] + (4,))
                                      for x in parts]).reshape(-1, 4)
        if not mesh.parts:
            m = mesh.material or MeshMaterial(path.name)
            mesh.material = dataclasses.replace(m, vertex_colors=True)
    notes = list(dict.fromkeys(notes))      # (materials share what they lack)
    if notes:                     # the file's notes, said once: with the first part's material
        m = mesh.material or MeshMaterial(path.name)
        mesh.material = dataclasses.replace(m, warnings=(*m.warnings, *notes))
        if mesh.parts:
            mesh.parts = (dataclasses.replace(mesh.parts[0], material=mesh.material), *mesh.parts[1:])
    return mesh


def _uv_sets(parts: list[dict], materials: dict, notes: list[str], path: Path) -> np.ndarray:
    """Each primitive's uvs: the set its material's base colour texture reads (0 where it lacks set 1)."""
    textured = lambda x: (m := materials[x["material"]][0]) is not None and (m.albedo or m.normal)  # noqa: E731
    if any(x["no_uv"] and textured(x) for x in parts):
        notes.append(f"{path}: a textured primitive has no TEXCOORD_0: its texture coordinates are 0")
    missing_uv1 = [x for x in parts if materials[x["material"]][1] == 1 and x["uv1"] is None]
    if missing_uv1:
        notes.append(f"{path}: the base colour texture reads TEXCOORD_1, which a primitive lacks: its "
                     "TEXCOORD_0 is used there")
    return np.concatenate([x["uv1"] if materials[x["material"]][1] == 1 and x["uv1"] is not None else x["uv"]
                         for x in parts])


def _runs(parts: list[dict], materials: dict) -> tuple[MeshPart, ...]:
    """The primitives as runs of consecutive vertices of one material each (neighbours of the same material
    merged), in file order; a run whose primitives have COLOR_0 draws it."""
    runs: list[list] = []
    start = 0
    for x in parts:
        count = 3 * len(x["p"])
        if runs and runs[-1][2] == x["material"]:
            runs[-1][1] += count
            runs[-1][3] |= x["c"] is not None
        else:
            runs.append([start, count, x["material"], x["c"] is not None])
        start += count
    out = []
    for first, count, index, colors in runs:
        m = materials[index][0]
        if colors:
            m = dataclasses.replace(m or MeshMaterial(f"primitive at vertex {first}"), vertex_colors=True)
        out.append(MeshPart(first, count, m))
    return tuple(out)


class _Reader:
    def __init__(self, g, path: Path, animation: str = "", time: float = 0.0):
        """animation, time: the nodes posed by that animation at that time (none: the rest pose)."""
        self.g, self.path = g, path
        self._buffers: dict[int, bytes] = {}
        self.cameras: list[dict] = []         # the scene's perspective camera nodes (_camera)
        self.lights: list[dict] = []          # the scene's KHR_lights_punctual lights (_light), world units
        self.uv_set = 0                       # the texture coordinate set the base colour texture reads
        self.pose: dict = {}                  # node -> animated {translation, rotation, scale} (an animation's)
        if animation != "":
            from vkd20.model import animation as anim

            self.pose = anim.pose(anim.channels(g, self, anim.find(g, animation, path)), float(time))

    # ---- data ------------------------------------------------------------------------------------
    def buffer(self, index: int) -> bytes:
        if index not in self._buffers:
            b = self.g.buffers[index]
            if b.uri is None:
                data = self.g.binary_blob()
                if data is None:
                    raise UserError(f"{self.path}: buffer {index} has no data (a .glb without its BIN chunk)")
            elif b.uri.startswith("data:"):
                data = base64.b64decode(b.uri.split(",", 1)[1])
            else:
                file = self.path.parent / b.uri
                try:
                    data = file.read_bytes()
                except OSError as exc:
                    raise UserError(f"{self.path}: buffer {b.uri}: {exc.strerror}") from None
            self._buffers[index] = data
        return self._buffers[index]

    def view(self, index: int) -> tuple[bytes, int, int | None]:
        v = self.g.bufferViews[index]
        return self.buffer(v.buffer), v.byteOffset or 0, v.byteStride

    def accessor(self, index: int) -> np.ndarray:
        a = self.g.accessors[index]
        dtype, width = np.dtype(COMPONENTS[a.componentType]), WIDTH[a.type]
        if a.sparse is not None:
            raise UserError(f"{self.path}: accessor {index} is sparse, which vkd20 does not read")
        if a.bufferView is None:
            return np.zeros((a.count, width))
        data, offset, stride = self.view(a.bufferView)
        start = offset + (a.byteOffset or 0)
        stride = stride or dtype.itemsize * width
        need = start + stride * (a.count - 1) + dtype.itemsize * width
        if a.count and need > len(data):
            raise UserError(f"{self.path}: accessor {index} reads past the end of its buffer")
        rows = np.ndarray((a.count, width), dtype, buffer=data, offset=start, strides=(stride, dtype.itemsize))
        out = rows.astype(np.float64)
        if a.normalized and dtype.kind in "iu":
            info = np.iinfo(dtype)
            out = np.maximum(out / info.max, -1.0)
        return out

    # ---- geometry ---------------------------------------------------------------------------------
    def nodes(self):
        """(node, world matrix float64) of every node of the scene, depth first."""
        g = self.g
        if g.scenes:
            roots = g.scenes[g.scene if g.scene is not None else 0].nodes or []
        else:
            children = {c for n in g.nodes for c in (n.children or [])}
            roots = [i for i in range(len(g.nodes)) if i not in children]
        stack = [(i, np.eye(4)) for i in reversed(roots)]
        seen = 0
        while stack:
            i, parent = stack.pop()
            seen += 1
            if seen > 100_000:
                raise UserError(f"{self.path}: the node hierarchy has a cycle")
            node = g.nodes[i]
            world = parent @ _local(node, self.pose.get(i, {}))
            yield node, world
            stack.extend((c, world) for c in reversed(node.children or []))

    def _camera(self, node, world: np.ndarray, once) -> None:
        """A perspective camera node as the scene's camera keys: the eye at the node, looking down its -Z
        with its +Y up (glTF's convention), yfov in degrees, znear, zfar (none: an infinite far plane)."""
        cam = self.g.cameras[node.camera]
        if cam.type != "perspective" or cam.perspective is None:
            once(f"camera{node.camera}", f"camera {node.camera} is {cam.type}: only perspective cameras are used")
            return
        axes = world[:3, :3] / np.maximum(np.linalg.norm(world[:3, :3], axis=0), 1e-300)   # scale left out
        p = cam.perspective
        self.cameras.append({"name": cam.name or node.name or f"camera {len(self.cameras)}",
                             "eye": world[:3, 3].copy(), "forward": -axes[:, 2], "up": axes[:, 1],
                             "fov_y": float(np.degrees(p.yfov)), "near": float(p.znear),
                             "far": float(p.zfar) if p.zfar is not None else float("inf")})

    def triangles(self, notes: list[str]) -> list[dict]:
        parts, said = [], set()

        def once(key: str, text: str) -> None:
            if key not in said:
                said.add(key)
                notes.append(f"{self.path}: {text}")

        for node, world in self.nodes():
            if node.camera is not None:
                self._camera(node, world, once)
            if LIGHTS in (node.extensions or {}) and (light := _light(self.g, node, world, once)) is not None:
                self.lights.append(light)
            if node.skin is not None:
                once("skin", "skins are not supported: the mesh is drawn in its bind pose")
            if node.mesh is None:
                continue
            mesh = self.g.meshes[node.mesh]
            for k, prim in enumerate(mesh.primitives):
                part = self._primitive(prim, world, once)
                if part is not None:
                    part["name"] = mesh.name or node.name or f"mesh{node.mesh}.{k}"
                    parts.append(part)
        for ext in self.g.extensionsUsed or []:
            if ext not in SUPPORTED_EXTENSIONS:
                once(ext, f"extension {ext} is not supported: ignored")
        if self.cameras:
            names = ", ".join(repr(c["name"]) for c in self.cameras)
            once("cameras", f"the file has {len(self.cameras)} camera(s) ({names}): the scene's camera is used "
                            "unless camera.gltf names one")
        if self.g.animations and not self.pose:
            names = ", ".join(repr(a.name or f"animation {i}") for i, a in enumerate(self.g.animations))
            once("animations", f"the file has {len(self.g.animations)} animation(s) ({names}): the rest pose is "
                               "drawn unless animation.name picks one (render --animate NAME|INDEX)")
        return parts

    def _primitive(self, prim, world: np.ndarray, once) -> dict | None:
        mode = 4 if prim.mode is None else prim.mode
        if mode != 4:
            once(f"mode{mode}", f"primitives of mode {mode} (points, lines or strips) are not drawn: only triangles")
            return None
        if prim.targets:
            once("targets", "morph targets are not supported: the base shape is drawn")
        a = prim.attributes
        if a.POSITION is None:
            return None
        pos = self.accessor(a.POSITION)
        idx = (self.accessor(prim.indices).astype(np.int64).ravel() if prim.indices is not None
               else np.arange(len(pos)))
        if len(idx) % 3 or (len(idx) and (idx.min() < 0 or idx.max() >= len(pos))):
            raise UserError(f"{self.path}: a primitive's indices are not whole triangles within its vertices")
        tri = idx.reshape(-1, 3)
        m3 = world[:3, :3]
        mirrored = np.linalg.det(m3) < 0
        if mirrored:
            tri = tri[:, [0, 2, 1]]            # keep the triangles counter-clockwise seen from outside
        p = pos @ m3.T + world[:3, 3]
        if a.TEXCOORD_0 is not None:
            uv = self.accessor(a.TEXCOORD_0)[:, :2] * [1.0, -1.0] + [0.0, 1.0]     # glTF's v is down
        else:                    # (said where its material has a texture: read_gltf)
            uv = None
        out = {"p": p[tri], "uv": uv[tri] if uv is not None else np.zeros(tri.shape + (2,)), "n": None, "t": None,
               "material": prim.material, "c": None, "uv1": None, "no_uv": uv is None}
        if getattr(a, "TEXCOORD_1", None) is not None:       # read where the base colour texture names it
            out["uv1"] = (self.accessor(a.TEXCOORD_1)[:, :2] * [1.0, -1.0] + [0.0, 1.0])[tri]
        if getattr(a, "COLOR_0", None) is not None:        # linear RGB or RGBA (normalized integers read as 0..1)
            c = self.accessor(a.COLOR_0).astype(np.float64)
            out["c"] = np.concatenate([c[:, :4], np.ones((len(c), 4 - min(c.shape[1], 4)))], axis=1)[tri]
        if a.NORMAL is not None:
            normal_matrix = np.linalg.inv(m3).T
            n = self.accessor(a.NORMAL) @ normal_matrix.T
            n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-300)
            out["n"] = n[tri]
            if a.TANGENT is not None:
                t4 = self.accessor(a.TANGENT)
                t = t4[:, :3] @ m3.T
                t /= np.maximum(np.linalg.norm(t, axis=1, keepdims=True), 1e-300)
                w = np.where(t4[:, 3] < 0, -1.0, 1.0) * (-1.0 if mirrored else 1.0)
                # v flipped: the bitangent's direction in our UVs is the opposite of glTF's
                out["t"] = np.concatenate([t, -w[:, None]], axis=1)[tri]
        return out

    # ---- material ---------------------------------------------------------------------------------
    def material(self, index: int | None, notes: list[str]) -> tuple[MeshMaterial | None, int]:
        """glTF material `index` (None: a primitive without one, which glTF draws with its default material:
        white, metallic 1, roughness 1), and the texture coordinate set its base colour texture reads."""
        if index is None:
            return MeshMaterial("glTF default material", metallic=1.0, roughness=1.0), 0
        mat = self.g.materials[index]
        name = mat.name or f"material {index}"
        self.uv_set = 0
        pbr = mat.pbrMetallicRoughness
        albedo = sampler = transform = None
        maps: dict = {}
        base = None
        metallic = roughness = 1.0                     # glTF's defaults, with or without the pbr table
        if pbr is not None:
            if pbr.baseColorFactor is not None:
                base = linear_to_srgb(pbr.baseColorFactor[:3])
            if pbr.baseColorTexture is not None:
                self.uv_set = 1 if pbr.baseColorTexture.texCoord == 1 else 0
                albedo, sampler = self._texture(pbr.baseColorTexture, "baseColorTexture", notes)
                transform = uv_transform((pbr.baseColorTexture.extensions or {}).get(TEXTURE_TRANSFORM))
            metallic = 1.0 if pbr.metallicFactor is None else float(pbr.metallicFactor)
            roughness = 1.0 if pbr.roughnessFactor is None else float(pbr.roughnessFactor)
            if pbr.metallicRoughnessTexture is not None:
                maps["metallic_roughness"], _ = self._texture(pbr.metallicRoughnessTexture, "metallicRoughnessTexture",
                                                              notes)
        normal, normal_scale = None, None
        if mat.normalTexture is not None:
            normal, _ = self._texture(mat.normalTexture, "normalTexture", notes)
            if TEXTURE_TRANSFORM in (mat.normalTexture.extensions or {}):
                notes.append(f"{self.path}: normalTexture's {TEXTURE_TRANSFORM} is not applied (only the base "
                             "colour texture's is)")
            normal_scale = float(mat.normalTexture.scale if mat.normalTexture.scale is not None else 1.0)
        if mat.occlusionTexture is not None:
            maps["occlusion"], _ = self._texture(mat.occlusionTexture, "occlusionTexture", notes)
            strength = mat.occlusionTexture.strength
            maps["occlusion_strength"] = float(1.0 if strength is None else strength)
        if mat.emissiveTexture is not None:
            maps["emissive_map"], _ = self._texture(mat.emissiveTexture, "emissiveTexture", notes)
        return MeshMaterial(name, albedo, normal, base, sampler or {}, normal_scale=normal_scale, metallic=metallic,
                            roughness=roughness, double_sided=bool(mat.doubleSided), uv_transform=transform,
                            **maps, **_surface(mat, self.path, notes)), self.uv_set

    def _texture(self, info, what: str, notes: list[str]) -> tuple[Path | None, dict | None]:
        if (info.texCoord or 0) not in (0, 1) or (info.texCoord or 0) != self.uv_set:
            notes.append(f"{self.path}: {what} uses TEXCOORD_{info.texCoord}: the mesh has one set of texture "
                         f"coordinates, the base colour texture's TEXCOORD_{self.uv_set}, used instead")
        tex = self.g.textures[info.index]
        if tex.source is None:
            return None, None
        image = self.g.images[tex.source]
        try:
            if image.uri is not None and not image.uri.startswith("data:"):
                from urllib.parse import unquote

                file = self.path.resolve().parent / unquote(image.uri)
            elif image.uri is not None:
                file = _embedded(base64.b64decode(image.uri.split(",", 1)[1]), image.uri[5:].split(";")[0])
            else:
                data, offset, _ = self.view(image.bufferView)
                length = self.g.bufferViews[image.bufferView].byteLength
                file = _embedded(data[offset:offset + length], image.mimeType or "image/png")
        except (ValueError, IndexError):
            notes.append(f"{self.path}: {what}'s image cannot be decoded: the scene's texture is used")
            return None, None
        if not file.is_file():
            notes.append(f"{self.path}: {what} {file.name} is missing: the scene's texture is used")
            return None, None
        return file, (_sampler(self.g.samplers[tex.sampler], notes, self.path) if tex.sampler is not None else {})


def _light(g, node, world: np.ndarray, once) -> dict | None:
    """A KHR_lights_punctual light node: its type, linear colour, intensity (lux for directional, candela
    for point and spot), range (None: infinite) and cone angles, at the node's position, shining down
    its -Z, in world units."""
    try:
        light = dict(((g.extensions or {})[LIGHTS]["lights"])[int(node.extensions[LIGHTS]["light"])])
    except (KeyError, IndexError, TypeError, ValueError):
        once("light-index", f"a node names a {LIGHTS} light the file does not define: ignored")
        return None
    kind = light.get("type")
    if kind not in ("directional", "point", "spot"):
        once(f"light-{kind}", f"{LIGHTS} light type {kind!r} is not one of directional, point, spot: ignored")
        return None
    direction = -world[:3, 2] / max(float(np.linalg.norm(world[:3, 2])), 1e-300)
    spot = light.get("spot") or {}
    return {"name": light.get("name") or node.name or "light", "type": kind,
            "color": tuple(float(c) for c in light.get("color", (1.0, 1.0, 1.0))),
            "intensity": float(light.get("intensity", 1.0)),
            "range": float(light["range"]) if light.get("range") else None,
            "position": tuple(float(x) for x in world[:3, 3]), "direction": tuple(float(x) for x in direction),
            "inner": float(spot.get("innerConeAngle", 0.0)), "outer": float(spot.get("outerConeAngle", np.pi / 4))}


def _surface(mat, path: Path, notes: list[str]) -> dict:
    """Emission (emissiveFactor x KHR_materials_emissive_strength, linear), the base colour's alpha,
    alphaMode MASK's cutoff and BLEND, as MeshMaterial fields."""
    out: dict = {}
    strength = ((mat.extensions or {}).get(EMISSIVE_STRENGTH) or {}).get("emissiveStrength", 1.0)
    if mat.emissiveFactor is not None and max(mat.emissiveFactor) > 0:
        out["emissive"] = tuple(float(c) * float(strength) for c in mat.emissiveFactor)
    pbr = mat.pbrMetallicRoughness
    if pbr is not None and pbr.baseColorFactor is not None and len(pbr.baseColorFactor) == 4:
        out["alpha"] = float(pbr.baseColorFactor[3])
    if mat.alphaMode == "MASK":
        out["alpha_cutoff"] = float(0.5 if mat.alphaCutoff is None else mat.alphaCutoff)
    elif mat.alphaMode == "BLEND":
        out["alpha_blend"] = True
    elif mat.alphaMode not in (None, "OPAQUE"):
        notes.append(f"{path}: alphaMode {mat.alphaMode!r} is not glTF's: drawn opaque")
    return out


def uv_transform(ext: dict | None) -> tuple[float, ...] | None:
    """KHR_texture_transform's offset, rotation and scale as the 2x3 map of our v-up uvs (material.uv_transform).

    The extension's matrix acts on glTF's uvs (v down): T = translation(offset) rotation(r) scale(s), with
    rotation [[cos r, sin r], [-sin r, cos r]]. Ours are F(glTF's), F: (u, v) -> (u, 1 - v), its own inverse,
    so our map is F T F."""
    if not ext:
        return None
    (ox, oy), r, (sx, sy) = ext.get("offset", (0.0, 0.0)), float(ext.get("rotation", 0.0)), ext.get("scale", (1, 1))
    c, s = np.cos(r), np.sin(r)
    t = np.array([[1, 0, ox], [0, 1, oy], [0, 0, 1]]) @ np.array([[c, s, 0], [-s, c, 0], [0, 0, 1]]) \
        @ np.diag([sx, sy, 1.0])
    flip = np.array([[1.0, 0, 0], [0, -1, 1], [0, 0, 1]])
    m = flip @ t @ flip
    return tuple(float(x) for x in m[:2].ravel())


def _camera_keys(c: dict, mesh: Mesh) -> dict:
    """A file camera as scene camera keys; the target on its axis, as deep as the model's centre (what
    --camera and turntables orbit), or one unit ahead where the model is behind it."""
    depth = float(np.dot(np.asarray(mesh.origin) - c["eye"], c["forward"]))
    target = c["eye"] + c["forward"] * (depth if depth > 0 else 1.0)
    return {"name": c["name"], "eye": tuple(map(float, c["eye"])), "target": tuple(map(float, target)),
            "up": tuple(map(float, c["up"])), "fov_y": c["fov_y"], "near": c["near"], "far": c["far"]}


def _local(node, animated: dict | None = None) -> np.ndarray:
    """The node's local matrix: its matrix, or T R S with any of them replaced by an animation's value."""
    animated = animated or {}
    if node.matrix is not None and not animated:
        return np.array(node.matrix, np.float64).reshape(4, 4).T      # glTF stores columns
    rotation, scale, translation = (animated.get(k, getattr(node, k)) for k in ("rotation", "scale", "translation"))
    m = np.eye(4)
    if rotation is not None:          # glTF's quaternion is (x, y, z, w), glm's constructor (w, x, y, z)
        x, y, z, w = (float(c) for c in rotation)
        m[:3, :3] = np.array(glm.mat3_cast(glm.dquat(w, x, y, z)), np.float64)   # row-major through numpy
    if scale is not None:
        m[:3, :3] = m[:3, :3] @ np.diag(np.asarray(scale, np.float64))
    if translation is not None:
        m[:3, 3] = translation
    return m


def _sampler(s, notes: list[str], path: Path) -> dict:
    out = {}
    wrap_s, wrap_t = WRAP.get(s.wrapS or 10497), WRAP.get(s.wrapT or 10497)
    if wrap_s != wrap_t:
        notes.append(f"{path}: wrapS {wrap_s} and wrapT {wrap_t} differ: vkd20's sampler has one wrap, "
                     f"{wrap_s} is used")
    if wrap_s:
        out["wrap"] = wrap_s
    if s.minFilter in MIN_FILTER:
        out["filter"], out["mipmap"] = MIN_FILTER[s.minFilter]
    elif s.magFilter in (9728, 9729):
        out["filter"] = "nearest" if s.magFilter == 9728 else "linear"
    return out


def gltf_sampler(settings: dict) -> dict:
    """A material's sampler settings (wrap, filter, mipmap: what the reader made of a glTF sampler) back in
    glTF's numbers, for write_gltf."""
    out = {}
    if "wrap" in settings:
        wrap = {v: k for k, v in WRAP.items()}.get(settings["wrap"])
        if wrap is not None:
            out["wrapS"] = out["wrapT"] = wrap
    if "filter" in settings:
        out["magFilter"] = 9728 if settings["filter"] == "nearest" else 9729
        key = (settings["filter"], settings.get("mipmap", "linear"))
        out["minFilter"] = {v: k for k, v in MIN_FILTER.items()}.get(key, out["magFilter"])
    return out


def _embedded(data: bytes, mime: str) -> Path:
    """An embedded image as a file (content-addressed) in this process's folder, removed at exit."""
    if not _IMAGES:
        folder = Path(tempfile.mkdtemp(prefix="vkd20-gltf-images-"))
        atexit.register(shutil.rmtree, folder, ignore_errors=True)
        _IMAGES.append(folder)
    suffix = {"image/png": ".png", "image/jpeg": ".jpg"}.get(mime, ".img")
    file = _IMAGES[0] / f"{hashlib.sha256(data).hexdigest()[:24]}{suffix}"
    if not file.exists():
        file.write_bytes(data)
    return file


def write_gltf(mesh: Mesh, path: Path, albedo: Path | None = None, normal: Path | None = None,
               sampler: dict | None = None, node: dict | None = None, base_color=None,
               normal_scale: float = 1.0, metallic: float = 0.0, roughness: float = 1.0,
               double_sided: bool = False, emissive=None, alpha_cutoff: float | None = None) -> None:
    """The mesh as glTF 2.0 (.gltf with an embedded buffer, or .glb by the suffix): world positions,
    normals, TEXCOORD_0 (v flipped to glTF's top-left origin), one material (base_color in sRGB, as a scene
    gives it, written as glTF's linear baseColorFactor; metallic and roughness factors) whose textures are the
    given image files, an optional sampler (glTF numbers) and node properties (translation, rotation, scale or
    matrix). A .glb embeds its images in its binary chunk (self-contained); a .gltf references an image that
    lies beside it by name and embeds any other as a data URI (never a path that may not exist elsewhere).
    Written atomically."""
    from pygltflib import GLTF2, Accessor, Asset, Attributes, Buffer, BufferView, Node, Primitive, Scene
    from pygltflib import Mesh as GMesh

    from vkd20.atomic import atomic_write_bytes

    p = mesh.world_positions().astype(np.float32)
    n = mesh.normals.astype(np.float32)
    uv = (mesh.uvs * [1.0, -1.0] + [0.0, 1.0]).astype(np.float32)
    blob = p.tobytes() + n.tobytes() + uv.tobytes()
    views = [BufferView(buffer=0, byteOffset=0, byteLength=p.nbytes, target=34962),
             BufferView(buffer=0, byteOffset=p.nbytes, byteLength=n.nbytes, target=34962),
             BufferView(buffer=0, byteOffset=p.nbytes + n.nbytes, byteLength=uv.nbytes, target=34962)]
    accessors = [Accessor(bufferView=0, componentType=5126, count=len(p), type="VEC3",
                          min=p.min(axis=0).tolist(), max=p.max(axis=0).tolist()),
                 Accessor(bufferView=1, componentType=5126, count=len(n), type="VEC3"),
                 Accessor(bufferView=2, componentType=5126, count=len(uv), type="VEC2")]
    glb = path.suffix.lower() == ".glb"
    images = []
    for file in (albedo, normal):
        if file is None:
            continue
        if glb:                  # the image's bytes in the binary chunk, 4-byte aligned, through a buffer view
            data = Path(file).read_bytes()
            blob += b"\0" * (-len(blob) % 4)
            views.append(BufferView(buffer=0, byteOffset=len(blob), byteLength=len(data)))
            blob += data
            images.append({"bufferView": len(views) - 1, "mimeType": _mime(file)})
        elif Path(file).resolve().parent == path.resolve().parent:
            images.append({"uri": Path(file).name})
        else:
            data = Path(file).read_bytes()
            images.append({"uri": f"data:{_mime(file)};base64," + base64.b64encode(data).decode()})
    g = GLTF2(asset=Asset(generator="vkd20"), scene=0, scenes=[Scene(nodes=[0])],
              nodes=[Node(mesh=0, name=path.stem, **(node or {}))],
              meshes=[GMesh(name=path.stem, primitives=[Primitive(attributes=Attributes(POSITION=0, NORMAL=1,
                                                                                        TEXCOORD_0=2),
                                                                  material=0, mode=4)])],
              accessors=accessors, bufferViews=views, buffers=[Buffer(byteLength=len(blob))])
    _material(g, images, albedo is not None, normal is not None, sampler,
              (base_color, normal_scale, metallic, roughness, double_sided, emissive, alpha_cutoff))
    if glb:
        g.set_binary_blob(blob)
        data = b"".join(g.save_to_bytes())
    else:
        g.buffers[0].uri = "data:application/octet-stream;base64," + base64.b64encode(blob).decode()
        data = g.to_json().encode()
    atomic_write_bytes(path, data)


def _mime(file: Path) -> str:
    """glTF's two image types, by the file's content (an embedded image keeps its bytes)."""
    from PIL import Image as PILImage

    try:
        with PILImage.open(file) as im:
            kind = im.format
    except OSError as exc:
        raise UserError(f"{file}: cannot embed the image: {exc}") from None
    if kind not in ("PNG", "JPEG"):
        raise UserError(f"{file}: glTF images are PNG or JPEG, this is {kind}")
    return "image/png" if kind == "PNG" else "image/jpeg"


def _material(g, images: list[dict], has_albedo: bool, has_normal: bool, sampler: dict | None, factors) -> None:
    """write_gltf's one material over its images (uri or buffer view each)."""
    from pygltflib import Image, Material, NormalMaterialTexture, PbrMetallicRoughness, Sampler, Texture, TextureInfo

    from vkd20.colour import srgb_decode

    base_color, normal_scale, metallic, roughness, double_sided, emissive, alpha_cutoff = factors
    textures = [Texture(source=k, sampler=0 if sampler else None) for k in range(len(images))]
    base = [float(c) for c in srgb_decode(np.asarray(base_color, np.float64))] if base_color is not None else [1.0] * 3
    pbr = PbrMetallicRoughness(baseColorFactor=[*base, 1.0], metallicFactor=float(metallic),
                               roughnessFactor=float(roughness),
                               baseColorTexture=TextureInfo(index=0) if has_albedo else None)
    mat = Material(name="material", pbrMetallicRoughness=pbr, doubleSided=bool(double_sided),
                   normalTexture=(NormalMaterialTexture(index=len(textures) - 1, scale=normal_scale)
                                  if has_normal else None))
    if emissive is not None:          # linear; above 1 through KHR_materials_emissive_strength
        strength = max(1.0, *(float(c) for c in emissive))
        mat.emissiveFactor = [float(c) / strength for c in emissive]
        if strength > 1.0:
            mat.extensions = {EMISSIVE_STRENGTH: {"emissiveStrength": strength}}
            g.extensionsUsed = [EMISSIVE_STRENGTH]
    if alpha_cutoff is not None:
        mat.alphaMode, mat.alphaCutoff = "MASK", float(alpha_cutoff)
    g.images, g.textures, g.materials = [Image(**im) for im in images], textures, [mat]
    g.samplers = [Sampler(**sampler)] if sampler else []

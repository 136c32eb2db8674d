"""A glTF material as a MeshMaterial (vkd20/model/materials.py): baseColorTexture and baseColorFactor become
albedo and base colour, normalTexture the normal map, the metallic-roughness, occlusion and emissive
textures the PBR maps, the base colour texture's sampler the scene's sampler, KHR_texture_transform the
albedo's uv transform, emissiveFactor x KHR_materials_emissive_strength the emission, alphaMode its cutoff
or blend. Embedded images (data URIs, buffer views) are written to a folder of this process's, removed at
exit; an embedded image that does not decode is refused naming its JSON pointer, not the temporary file.
"""

from __future__ import annotations

import atexit
import hashlib
import shutil
import tempfile
from pathlib import Path

import numpy as np

from vkd20.model.gltf.buffers import Buffers, data_uri, local_file
from vkd20.model.materials import MeshMaterial, linear_to_srgb

WRAP = {10497: "repeat", 33648: "mirror", 33071: "clamp"}
MIN_FILTER = {9728: ("nearest", "none"), 9729: ("linear", "none"), 9984: ("nearest", "nearest"),
              9985: ("linear", "nearest"), 9986: ("nearest", "linear"), 9987: ("linear", "linear")}
EMISSIVE_STRENGTH = "KHR_materials_emissive_strength"
TEXTURE_TRANSFORM = "KHR_texture_transform"
_IMAGES: list[Path] = []


class Materials:
    """The materials of one checked document (g: its pygltflib view; buffers: its bytes)."""

    def __init__(self, g, buffers: Buffers):
        self.g, self.buffers, self.doc = g, buffers, buffers.doc
        self.path = self.doc.path
        self.uv_set = 0                       # the texture coordinate set the base colour texture reads

    def material(self, index: int | None, notes: list[str]) -> tuple[MeshMaterial | None, int]:
        """glTF material `index` (None: a primitive without one, which glTF draws with its default material:
        white, metallic 1, roughness 1), and the texture coordinate set its base colour texture reads."""
        if index is None:
            return MeshMaterial("glTF default material", metallic=1.0, roughness=1.0), 0
        mat = self.g.materials[index]
        name = mat.name or f"material {index}"
        where = f"/materials/{index}"
        self.uv_set = 0
        pbr = mat.pbrMetallicRoughness
        albedo = sampler = transform = None
        maps: dict = {}
        own: dict = {}                               # each other texture's own sampler, by the effect drawing it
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
                maps["metallic_roughness"], own["orm"] = self._texture(pbr.metallicRoughnessTexture,
                                                                       "metallicRoughnessTexture", notes)
        normal, normal_scale = None, None
        if mat.normalTexture is not None:
            normal, own["normalmap"] = self._texture(mat.normalTexture, "normalTexture", notes)
            if TEXTURE_TRANSFORM in (mat.normalTexture.extensions or {}):
                notes.append(f"{self.path}: {where}/normalTexture: its {TEXTURE_TRANSFORM} is not applied (only "
                             "the base colour texture's is)")
            normal_scale = float(mat.normalTexture.scale if mat.normalTexture.scale is not None else 1.0)
        if mat.occlusionTexture is not None:
            maps["occlusion"], occlusion_sampler = self._texture(mat.occlusionTexture, "occlusionTexture", notes)
            own["orm"] = own.get("orm") or occlusion_sampler     # (one texture: metallicRoughness's sampler first)
            strength = mat.occlusionTexture.strength
            maps["occlusion_strength"] = float(1.0 if strength is None else strength)
        if mat.emissiveTexture is not None:
            maps["emissive_map"], own["emission"] = self._texture(mat.emissiveTexture, "emissiveTexture", notes)
        return MeshMaterial(name, albedo, normal, base, sampler or {}, normal_scale=normal_scale, metallic=metallic,
                            roughness=roughness, double_sided=bool(mat.doubleSided), uv_transform=transform,
                            map_samplers={k: v for k, v in own.items() if v}, **maps, **_surface(mat)), self.uv_set

    def _texture(self, info, what: str, notes: list[str]) -> tuple[Path | None, dict | None]:
        if (info.texCoord or 0) not in (0, 1) or (info.texCoord or 0) != self.uv_set:
            notes.append(f"{self.path}: {what} uses TEXCOORD_{info.texCoord}: the mesh has one set of texture "
                         f"coordinates, the base colour texture's TEXCOORD_{self.uv_set}, used instead")
        tex = self.g.textures[info.index]
        if tex.source is None:
            notes.append(f"{self.path}: /textures/{info.index} has no source image: {what} is left out")
            return None, None
        file = self.image(tex.source, what, notes)
        if file is None:
            return None, None
        return file, (_sampler(self.g.samplers[tex.sampler]) if tex.sampler is not None else dict(DEFAULT_SAMPLER))

    def image(self, index: int, what: str, notes: list[str]) -> Path | None:
        """Image `index` as a file: the one beside the model, or the embedded bytes written out (checked)."""
        image = self.doc.json["images"][index]
        pointer = f"/images/{index}"
        uri = image.get("uri")
        if uri is not None and not uri.startswith("data:"):
            file = local_file(self.doc, uri)
            if not file.is_file():
                notes.append(f"{self.path}: {pointer}: {what}'s image {uri} is missing: the part is drawn "
                             "without it")
                return None
            return file
        if uri is not None:
            data, mime = data_uri(self.doc, f"{pointer}/uri", uri), uri[5:].split(";")[0].split(",")[0]
        else:
            data, mime = bytes(self.buffers.view_bytes(image["bufferView"])), image.get("mimeType", "image/png")
        _check_image(self.doc, pointer, data)
        return _embedded(data, mime)


def _check_image(doc, pointer: str, data: bytes) -> None:
    """Embedded image bytes that PIL opens and whose structure it verifies (a PNG's chunks and CRCs)."""
    import io

    from PIL import Image, UnidentifiedImageError

    try:
        with Image.open(io.BytesIO(data)) as im:
            im.verify()
    except (UnidentifiedImageError, OSError, SyntaxError, ValueError) as exc:
        text = " ".join(str(exc).split())[:80] or type(exc).__name__
        raise doc.fail(pointer, f"the embedded image does not decode ({text})") from None


def _surface(mat) -> dict:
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


# glTF 2.0 section 5.26: a texture without a sampler repeats, its filtering left to the viewer (as viewers do:
# linear, trilinear when minified).
DEFAULT_SAMPLER = {"filter": "linear", "min_filter": "linear", "mipmap": "linear", "wrap": "repeat", "wrap_t": "repeat"}


def _sampler(s) -> dict:
    """A glTF sampler as sampler settings: magFilter the magnification filter, minFilter the minification
    filter and its mip mode, wrapS and wrapT each axis's wrap; what it leaves out, glTF's default."""
    out = dict(DEFAULT_SAMPLER)
    out["wrap"], out["wrap_t"] = WRAP.get(s.wrapS or 10497, "repeat"), WRAP.get(s.wrapT or 10497, "repeat")
    if s.magFilter in (9728, 9729):
        out["filter"] = "nearest" if s.magFilter == 9728 else "linear"
    if s.minFilter in MIN_FILTER:
        out["min_filter"], out["mipmap"] = MIN_FILTER[s.minFilter]
    return out


def gltf_sampler(settings: dict) -> dict:
    """A material's sampler settings (what the reader made of a glTF sampler) back in glTF's numbers, for
    write_gltf."""
    out = {}
    to_wrap = {v: k for k, v in WRAP.items()}
    if "wrap" in settings and settings["wrap"] in to_wrap:
        out["wrapS"] = out["wrapT"] = to_wrap[settings["wrap"]]
        if settings.get("wrap_t") in to_wrap:
            out["wrapT"] = to_wrap[settings["wrap_t"]]
    if "filter" in settings:
        out["magFilter"] = 9728 if settings["filter"] == "nearest" else 9729
        key = (settings.get("min_filter") or settings["filter"], settings.get("mipmap", "linear"))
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

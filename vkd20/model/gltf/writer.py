"""A Mesh written as glTF 2.0 (.gltf with an embedded buffer, or .glb): what `vkd20 export-mesh` writes and
the tests build their models with. pygltflib assembles the document; the file is written atomically."""

from __future__ import annotations

import base64
from pathlib import Path

import numpy as np

from vkd20.errors import UserError
from vkd20.model.gltf.material import EMISSIVE_STRENGTH
from vkd20.model.mesh import Mesh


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

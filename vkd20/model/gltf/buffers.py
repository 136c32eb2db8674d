"""A checked glTF's bytes: buffers (the GLB's BIN chunk, data URIs, files beside the model), buffer views and
accessors as float64 arrays.

An accessor reads its buffer view at its byteOffset and stride (the bounds were checked by
vkd20/model/gltf/references.py); normalized integers become [0, 1] (unsigned) or [-1, 1] (signed, the most
negative value clamped, as glTF 2.0 section 3.11 says); an accessor without a buffer view is zeros; a sparse
accessor's indices (strictly increasing, below the count) replace those elements with its values. What the
document cannot know until the bytes are there is checked here: a buffer's data at least its byteLength, a
data URI that decodes, index values below the vertex count.
"""

from __future__ import annotations

import base64
import binascii
from pathlib import Path
from urllib.parse import unquote

import numpy as np

from vkd20.model.gltf.document import Document
from vkd20.model.gltf.references import WIDTH

COMPONENTS = {5120: np.int8, 5121: np.uint8, 5122: np.int16, 5123: np.uint16, 5125: np.uint32, 5126: np.float32}


def data_uri(doc: Document, pointer: str, uri: str) -> bytes:
    """The bytes of a base64 data URI (`data:[mime][;base64],DATA`)."""
    head, _, data = uri.partition(",")
    if not head.endswith(";base64"):
        raise doc.fail(pointer, f"a data URI that is not base64 ({head[:40]!r})")
    try:
        return base64.b64decode(data, validate=True)
    except (binascii.Error, ValueError) as exc:
        raise doc.fail(pointer, f"its base64 data does not decode ({exc})") from None


def local_file(doc: Document, uri: str) -> Path:
    """A relative URI as the file beside the model (percent-escapes decoded; Windows separators accepted)."""
    return doc.path.resolve().parent / unquote(uri).replace("\\", "/")


class Buffers:
    def __init__(self, doc: Document):
        self.doc = doc
        self._buffers: dict[int, bytes] = {}
        self._accessors: dict[int, np.ndarray] = {}

    def buffer(self, index: int) -> bytes:
        if index not in self._buffers:
            doc, b = self.doc, self.doc.json["buffers"][index]
            pointer = f"/buffers/{index}"
            uri = b.get("uri")
            if uri is None:
                if index != 0 or doc.bin is None:
                    where = "a .gltf buffer needs a uri" if doc.bin is None else "only buffer 0 is the GLB's BIN chunk"
                    raise doc.fail(pointer, f"the buffer has no uri and no data ({where})")
                data, what = doc.bin, "the GLB's BIN chunk"
            elif uri.startswith("data:"):
                data, what = data_uri(doc, f"{pointer}/uri", uri), "its data URI"
            else:
                file = local_file(doc, uri)
                try:
                    data = file.read_bytes()
                except OSError as exc:
                    raise doc.fail(f"{pointer}/uri", f"cannot read {uri}: {exc.strerror or exc}") from None
                what = uri
            if len(data) < b["byteLength"]:
                raise doc.fail(f"{pointer}/byteLength", f"{b['byteLength']} bytes, but {what} has {len(data)}: "
                                                        "truncated?")
            self._buffers[index] = data
        return self._buffers[index]

    def view_bytes(self, index: int) -> memoryview:
        v = self.doc.json["bufferViews"][index]
        start = v.get("byteOffset", 0)
        return memoryview(self.buffer(v["buffer"]))[start:start + v["byteLength"]]

    def _rows(self, view: int, offset: int, count: int, component: int, width: int, stride: int | None) -> np.ndarray:
        dtype = np.dtype(COMPONENTS[component]).newbyteorder("<")
        stride = stride or dtype.itemsize * width
        return np.ndarray((count, width), dtype, buffer=self.view_bytes(view), offset=offset,
                          strides=(stride, dtype.itemsize))

    def accessor(self, index: int) -> np.ndarray:
        """(count, width) float64; normalized integers as glTF maps them."""
        if index in self._accessors:
            return self._accessors[index]
        a = self.doc.json["accessors"][index]
        width, component = WIDTH[a["type"]], a["componentType"]
        if "bufferView" in a:
            stride = self.doc.json["bufferViews"][a["bufferView"]].get("byteStride")
            out = self._rows(a["bufferView"], a.get("byteOffset", 0), a["count"], component, width,
                             stride).astype(np.float64)
        else:
            out = np.zeros((a["count"], width))
        if "sparse" in a:
            s = a["sparse"]
            ind, val = s["indices"], s["values"]
            where = self._rows(ind["bufferView"], ind.get("byteOffset", 0), s["count"], ind["componentType"], 1,
                               None)[:, 0].astype(np.int64)
            if len(where) and (where.max() >= a["count"] or np.any(np.diff(where) <= 0)):
                raise self.doc.fail(f"/accessors/{index}/sparse/indices",
                                    f"sparse indices must increase strictly and stay below the count {a['count']}")
            out[where] = self._rows(val["bufferView"], val.get("byteOffset", 0), s["count"], component, width,
                                    None).astype(np.float64)
        if a.get("normalized"):
            info = np.iinfo(COMPONENTS[component])
            out = np.maximum(out / info.max, -1.0)
        self._accessors[index] = out
        return out

    def draco(self, pointer: str, ext: dict) -> dict[str, np.ndarray]:
        """A KHR_draco_mesh_compression primitive decoded by DracoPy: {semantic: (N, k) float64, "indices":
        (3F,) int64}, the attributes found by the unique ids the extension gives (Draco may reorder the
        vertices: its own indices go with its own attributes)."""
        import DracoPy

        view = ext.get("bufferView")
        attributes = ext.get("attributes")
        if not isinstance(view, int) or isinstance(view, bool) or not 0 <= view < len(self.doc.json.get(
                "bufferViews") or []):
            raise self.doc.fail(f"{pointer}/bufferView", f"{view!r} is not a bufferView of the file")
        if not isinstance(attributes, dict) or not all(isinstance(v, int) for v in attributes.values()):
            raise self.doc.fail(f"{pointer}/attributes", "not an object of attribute ids")
        try:
            mesh = DracoPy.decode(bytes(self.view_bytes(view)))
        except Exception as exc:              # DracoPy raises its own and ValueError/RuntimeError by cause
            raise self.doc.fail(pointer, f"the Draco data does not decode ({type(exc).__name__})") from None
        faces = getattr(mesh, "faces", None)          # (a DracoPointCloud has none)
        faces = None if faces is None else np.asarray(faces)
        if faces is None or faces.ndim != 2 or faces.shape[1] != 3:
            raise self.doc.fail(pointer, "the Draco data is a point cloud, not a triangle mesh")
        by_id = {a["unique_id"]: np.asarray(a["data"], np.float64) for a in mesh.attributes}
        out: dict[str, np.ndarray] = {}
        for semantic, uid in attributes.items():
            if uid not in by_id:
                raise self.doc.fail(f"{pointer}/attributes/{semantic}", f"the Draco data has no attribute {uid}")
            data = by_id[uid]
            out[semantic] = data.reshape(len(data), -1)
        if "POSITION" not in out:
            raise self.doc.fail(f"{pointer}/attributes", "no POSITION attribute")
        idx = faces.astype(np.int64).ravel()
        if len(idx) and (idx.min() < 0 or idx.max() >= len(out["POSITION"])):
            raise self.doc.fail(pointer, "the Draco faces name vertices it does not have")
        out["indices"] = idx
        return out

    def indices(self, pointer: str, index: int, vertices: int) -> np.ndarray:
        """A primitive's indices as int64, each below its vertex count."""
        idx = self.accessor(index).astype(np.int64).ravel()
        if len(idx) and idx.max() >= vertices:
            k = int(np.argmax(idx >= vertices))
            raise self.doc.fail(pointer, f"index {int(idx[k])} (element {k} of accessor {index}) is not below the "
                                         f"primitive's {vertices} vertices")
        return idx

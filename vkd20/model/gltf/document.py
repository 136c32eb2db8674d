"""A glTF 2.0 file as its JSON document and binary chunk, checked against the glTF 2.0 JSON schema.

The container first: a .glb's 12-byte header (magic `glTF`, version 2, a length that is the file's), its
chunks (JSON first, then an optional BIN) each within the file; a .gltf is UTF-8 JSON. Then the document
against Khronos' own schema files (data/gltf-schema, vendored unchanged) with `jsonschema`, and the
extension objects vkd20 reads against their extensions' schemas. Two readings are stricter than plain
JSON Schema, as glTF means them: an integer is a whole number below 2^53 (a float 7.0 is read as 7; 1e18 is
no index), and a number is finite (Python's json reads 1e999 as inf and accepts NaN: neither reaches the
renderer). Every refusal is one line: the file, the JSON pointer, what is wrong.
"""

from __future__ import annotations

import functools
import json
import math
import struct
from dataclasses import dataclass, field
from pathlib import Path

from vkd20.errors import UserError, show
from vkd20.resources import DATA_DIR

SCHEMA_DIR = DATA_DIR / "gltf-schema"
GLB_MAGIC = b"glTF"
JSON_CHUNK, BIN_CHUNK = 0x4E4F534A, 0x004E4942
MAX_SAFE_INTEGER = 2 ** 53
# The extension objects checked against their own schema, by where they sit (a JSON pointer pattern).
EXTENSION_SCHEMAS = {
    ("", "KHR_lights_punctual"): "glTF.KHR_lights_punctual.schema.json",
    ("nodes", "KHR_lights_punctual"): "node.KHR_lights_punctual.schema.json",
    ("materials", "KHR_materials_emissive_strength"): "material.KHR_materials_emissive_strength.schema.json",
}


@dataclass
class Document:
    """A checked glTF: its JSON (a dict), the GLB's BIN chunk (None for a .gltf or a GLB without one), and
    what the checks said that is not an error."""

    path: Path
    json: dict
    bin: bytes | None = None
    notes: list[str] = field(default_factory=list)

    def fail(self, pointer: str, text: str) -> UserError:
        return UserError(f"{self.path}: {pointer or '/'}: {text}")


def read_document(path: Path) -> Document:
    """The file's document, its container and schema checked; a one-line UserError for anything wrong."""
    try:
        raw = Path(path).read_bytes()
    except OSError as exc:
        raise UserError(f"cannot read mesh {path}: {exc.strerror or exc}") from None
    doc = Document(Path(path), {})
    if raw[:4] == GLB_MAGIC:
        text, doc.bin = _glb_chunks(doc, raw)
    elif Path(path).suffix.lower() == ".glb":
        raise UserError(f"{path}: not a GLB file: it starts with {raw[:4]!r}, not b'glTF'")
    else:
        text = raw
    doc.json = parse_json(doc, text)
    check_schema(doc)
    return doc


def _glb_chunks(doc: Document, raw: bytes) -> tuple[bytes, bytes | None]:
    """The JSON and BIN chunks of a GLB (glTF 2.0 section 4.4), every length checked against the file."""
    path = doc.path
    if len(raw) < 20:
        raise UserError(f"{path}: a GLB of {len(raw)} bytes is too short for its header and JSON chunk (20)")
    _, version, length = struct.unpack_from("<4sII", raw, 0)
    if version != 2:
        raise UserError(f"{path}: GLB version {version}: vkd20 reads glTF 2.0 (version 2)")
    if length > len(raw):
        raise UserError(f"{path}: the GLB header says {length} bytes but the file has {len(raw)}: it is truncated")
    if length < len(raw):
        doc.notes.append(f"{path}: {len(raw) - length} bytes after the GLB's declared length {length}: ignored")
    chunks, offset = [], 12
    while offset < length:
        if length - offset < 8:
            raise UserError(f"{path}: a GLB chunk header at byte {offset} is cut off by the file's end")
        size, kind = struct.unpack_from("<II", raw, offset)
        if size > length - offset - 8:
            raise UserError(f"{path}: the GLB chunk at byte {offset} says {size} bytes, past the file's end "
                            f"({length - offset - 8} left): it is truncated")
        chunks.append((kind, raw[offset + 8:offset + 8 + size]))
        offset += 8 + size            # (a chunk's length includes its padding to 4 bytes)
    if chunks[0][0] != JSON_CHUNK:
        raise UserError(f"{path}: the GLB's first chunk is of type 0x{chunks[0][0]:08x}, not JSON (0x4e4f534a)")
    bins = [data for kind, data in chunks[1:] if kind == BIN_CHUNK]
    if len(bins) > 1 or (bins and chunks[1][0] != BIN_CHUNK):
        raise UserError(f"{path}: a GLB has at most one BIN chunk, right after the JSON chunk")
    return chunks[0][1], (bins[0] if bins else None)


def _number(text: str):
    """JSON numbers with a fraction or exponent: whole ones (7.0, 1e3) below 2^53 become ints."""
    value = float(text)
    return int(value) if value.is_integer() and abs(value) < MAX_SAFE_INTEGER else value


def _no_constant(name: str):
    raise ValueError(f"{name} is not a JSON number")


def parse_json(doc: Document, text: bytes) -> dict:
    try:
        decoded = text.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        raise UserError(f"{doc.path}: the glTF's JSON is not UTF-8 (byte {exc.start})") from None
    try:
        value = json.loads(decoded, parse_float=_number, parse_constant=_no_constant)
    except json.JSONDecodeError as exc:
        raise UserError(f"{doc.path}: not a glTF 2.0 file: not JSON ({exc.msg}, line {exc.lineno} column "
                        f"{exc.colno})") from None
    except ValueError as exc:            # NaN, Infinity
        raise UserError(f"{doc.path}: not a glTF 2.0 file: not JSON ({exc})") from None
    except RecursionError:
        raise UserError(f"{doc.path}: not a glTF 2.0 file: its JSON is nested too deeply") from None
    if not isinstance(value, dict):
        raise UserError(f"{doc.path}: not a glTF 2.0 file: its JSON is a {type(value).__name__}, not an object")
    return value


def _is_integer(checker, value) -> bool:
    return isinstance(value, int) and not isinstance(value, bool)


def _is_number(checker, value) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)


@functools.cache
def _validators():
    """(the document's validator, {extension schema file: its validator}), over one registry of every
    vendored schema file, each found by its file name as its $refs name it."""
    try:
        import jsonschema
        from referencing import Registry, Resource
        from referencing.jsonschema import DRAFT4, DRAFT202012
    except ImportError:
        raise UserError("checking glTF files needs jsonschema: pip install jsonschema") from None
    resources = []
    for file in sorted(SCHEMA_DIR.rglob("*.schema.json")):
        contents = json.loads(file.read_text(encoding="utf-8"))
        # (the dialect given here, not by "$schema": jsonschema would give a $ref'd schema that names its
        # dialect a stock validator, without the strict integer and finite number above)
        spec = DRAFT4 if "draft-04" in contents.pop("$schema", "") else DRAFT202012
        resources.append((file.name, Resource(contents=contents, specification=spec)))
    registry = Registry().with_resources(resources)

    def strict(base):
        checker = base.TYPE_CHECKER.redefine_many({"integer": _is_integer, "number": _is_number})
        return jsonschema.validators.extend(base, type_checker=checker)

    root = strict(jsonschema.Draft202012Validator)(registry.contents("glTF.schema.json"), registry=registry)
    draft4 = strict(jsonschema.Draft4Validator)
    names = [*EXTENSION_SCHEMAS.values(), "textureInfo.KHR_texture_transform.schema.json"]
    extensions = {name: draft4(registry.contents(name), registry=registry) for name in names}
    return root, extensions


def check_schema(doc: Document) -> None:
    """The document against glTF.schema.json, then each extension object vkd20 reads against its own."""
    root, extensions = _validators()
    _raise_first(doc, root.iter_errors(doc.json), "")
    data = doc.json
    for (where, name), schema in EXTENSION_SCHEMAS.items():
        items = [("", data)] if where == "" else [(f"/{where}/{i}", x) for i, x in enumerate(data.get(where, []))]
        for pointer, item in items:
            ext = (item.get("extensions") or {}).get(name)
            if ext is not None:
                _raise_first(doc, extensions[schema].iter_errors(ext), f"{pointer}/extensions/{name}")
    transform = extensions["textureInfo.KHR_texture_transform.schema.json"]
    for pointer, info in _texture_infos(data):
        ext = (info.get("extensions") or {}).get("KHR_texture_transform")
        if ext is not None:
            _raise_first(doc, transform.iter_errors(ext), f"{pointer}/extensions/KHR_texture_transform")


def _texture_infos(data: dict):
    """(pointer, textureInfo object) of every texture a material names."""
    for i, m in enumerate(data.get("materials") or []):
        pbr = m.get("pbrMetallicRoughness") or {}
        for key in ("baseColorTexture", "metallicRoughnessTexture"):
            if isinstance(pbr.get(key), dict):
                yield f"/materials/{i}/pbrMetallicRoughness/{key}", pbr[key]
        for key in ("normalTexture", "occlusionTexture", "emissiveTexture"):
            if isinstance(m.get(key), dict):
                yield f"/materials/{i}/{key}", m[key]


def _raise_first(doc: Document, errors, prefix: str) -> None:
    from jsonschema.exceptions import best_match

    error = best_match(errors)
    if error is None:
        return
    pointer = prefix + "".join(f"/{p}" for p in error.absolute_path)
    raise doc.fail(pointer, _message(error))


def _message(error) -> str:
    """jsonschema's message in glTF's words, one short line: a value's repr cut, non-finite numbers named."""
    value = error.instance
    if error.validator == "type" and error.validator_value in ("number", "integer") and isinstance(value, float):
        if not math.isfinite(value):
            return f"{value} is not a finite number"
        return f"{value:g} is not an integer{' below 2^53' if value.is_integer() else ''}"
    if error.validator == "type":
        return f"{show(value)} is not of type {error.validator_value!r}"
    consts = [x["const"] for x in error.validator_value if "const" in x] if error.validator == "anyOf" else []
    if consts:                 # glTF's enumerations: a const per value, and a bare type open for extensions
        return f"{show(value)} is not one of {', '.join(map(repr, consts))}"
    if error.validator in ("oneOf", "anyOf", "not"):
        return f"{show(value)} does not match the glTF schema here ({error.validator})"
    text = error.message
    return text if len(text) <= 160 else text[:157] + "..."

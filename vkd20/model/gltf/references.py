"""What the glTF 2.0 schema cannot state, checked before anything is read (the specification's MUSTs that the
Khronos glTF-Validator reports as errors):

- every index in range: the scene, scene and child nodes, meshes, cameras, skins, accessors (attributes,
  indices, morph targets, animation samplers, skins), materials, textures, samplers, images, buffer views,
  buffers, KHR_lights_punctual lights;
- enumerations the schema leaves open (componentType, accessor type, primitive mode, sampler filters and
  wraps, alphaMode, camera type, animation paths and interpolations);
- accessors: normalized only on 8- and 16-bit integers, byteOffset only with a buffer view and a multiple of
  the component's size, byteStride at least the element's size, the last element inside the buffer view and
  the view inside its buffer; sparse counts, index types and both sparse views' extents;
- attributes: each semantic's types (glTF 2.0's table, widened as KHR_mesh_quantization widens it), one
  count for every attribute of a primitive, indices unsigned and not normalized;
- the node hierarchy a forest: a node has at most one parent, no cycles, a scene's nodes are roots;
- camera zfar beyond znear, animation inputs scalar floats, extensionsRequired among extensionsUsed.

A violation raises one line, `FILE: /json/pointer: what is wrong`. Warnings (the specification's): objects
nothing uses, listed once. Values inside buffers (index values, sparse indices) are checked where they are
read (vkd20/model/gltf/buffers.py), as the validator does.
"""

from __future__ import annotations

from vkd20.model.gltf.document import Document

COMPONENT_SIZE = {5120: 1, 5121: 1, 5122: 2, 5123: 2, 5125: 4, 5126: 4}
COMPONENT_NAME = {5120: "BYTE", 5121: "UNSIGNED_BYTE", 5122: "SHORT", 5123: "UNSIGNED_SHORT", 5125: "UNSIGNED_INT",
                  5126: "FLOAT"}
WIDTH = {"SCALAR": 1, "VEC2": 2, "VEC3": 3, "VEC4": 4, "MAT2": 4, "MAT3": 9, "MAT4": 16}
MODES = range(7)
MAG_FILTERS = (9728, 9729)
MIN_FILTERS = (9728, 9729, 9984, 9985, 9986, 9987)
WRAPS = (33071, 33648, 10497)
ALPHA_MODES = ("OPAQUE", "MASK", "BLEND")
INTERPOLATIONS = ("LINEAR", "STEP", "CUBICSPLINE")
PATHS = ("translation", "rotation", "scale", "weights")
LIGHTS = "KHR_lights_punctual"
QUANTIZATION = "KHR_mesh_quantization"
DRACO = "KHR_draco_mesh_compression"
# An accessor with no buffer view is zeros (or sparse): its size is the file's word alone, so it is bounded.
MAX_ZERO_ELEMENTS = 1 << 24

F, UB, US, B, S = "f", "ub", "us", "b", "s"          # float, (un)signed byte/short; "n": normalized
# Each semantic: allowed accessor types and (component, normalized) pairs, glTF 2.0 section 3.7.2.1.
SEMANTICS = {
    "POSITION": (("VEC3",), {(5126, False)}),
    "NORMAL": (("VEC3",), {(5126, False)}),
    "TANGENT": (("VEC4",), {(5126, False)}),
    "TEXCOORD": (("VEC2",), {(5126, False), (5121, True), (5123, True)}),
    "COLOR": (("VEC3", "VEC4"), {(5126, False), (5121, True), (5123, True)}),
    "JOINTS": (("VEC4",), {(5121, False), (5123, False)}),
    "WEIGHTS": (("VEC4",), {(5126, False), (5121, True), (5123, True)}),
}
# KHR_mesh_quantization's additions (its specification's table).
QUANTIZED = {
    "POSITION": {(c, n) for c in (5120, 5121, 5122, 5123) for n in (False, True)},
    "NORMAL": {(5120, True), (5122, True)},
    "TANGENT": {(5120, True), (5122, True)},
    "TEXCOORD": {(c, n) for c in (5120, 5121, 5122, 5123) for n in (False, True)},
}


def check_references(doc: Document) -> None:
    """Every rule above over doc.json; unused objects added to doc.notes as one warning."""
    _Checker(doc).run()


class _Checker:
    def __init__(self, doc: Document):
        self.doc, self.g = doc, doc.json
        self.used: dict[str, set[int]] = {k: set() for k in ("accessors", "bufferViews", "materials", "textures",
                                                             "images", "samplers", "meshes")}

    # ---- helpers ----------------------------------------------------------------------------------
    def items(self, key: str):
        return enumerate(self.g.get(key) or [])

    def ref(self, pointer: str, value, key: str, count: int | None = None) -> None:
        """value (already an integer, by the schema) indexes the document's `key` array."""
        n = len(self.g.get(key) or []) if count is None else count
        if value >= n:
            has = f"{n} {key}" if n else f"the file has no {key}"
            raise self.doc.fail(pointer, f"{value} is out of range ({has})")
        if key in self.used:
            self.used[key].add(value)

    def one_of(self, pointer: str, value, allowed, what: str, warn: str = "") -> None:
        """An enumeration: a value outside it is an error, or (warn: what is done instead) a warning, where the
        schema leaves the enumeration open for extensions and the reader has a fallback."""
        if value not in allowed:
            text = f"{value!r} is not a glTF {what} (one of {', '.join(map(repr, allowed))})"
            if not warn:
                raise self.doc.fail(pointer, text)
            self.doc.notes.append(f"{self.doc.path}: {pointer}: {text}: {warn}")

    # ---- the checks -------------------------------------------------------------------------------
    def run(self) -> None:
        g = self.g
        self.extensions()
        if "scene" in g:
            self.ref("/scene", g["scene"], "scenes")
        self.buffer_views()
        self.accessors()
        for i, image in self.items("images"):
            if "bufferView" in image:
                self.ref(f"/images/{i}/bufferView", image["bufferView"], "bufferViews")
        for i, s in self.items("samplers"):
            for key, allowed in (("magFilter", MAG_FILTERS), ("minFilter", MIN_FILTERS), ("wrapS", WRAPS),
                                 ("wrapT", WRAPS)):
                if key in s:
                    self.one_of(f"/samplers/{i}/{key}", s[key], allowed, f"sampler {key}", "glTF's default used")
        for i, t in self.items("textures"):
            if "sampler" in t:
                self.ref(f"/textures/{i}/sampler", t["sampler"], "samplers")
            if "source" in t:
                self.ref(f"/textures/{i}/source", t["source"], "images")
        self.materials()
        self.meshes()
        _cameras(self)
        _nodes(self)
        _skins(self)
        _animations(self)
        self.unused()

    def extensions(self) -> None:
        used, required = self.g.get("extensionsUsed") or [], self.g.get("extensionsRequired") or []
        for k, name in enumerate(required):
            if name not in used:
                raise self.doc.fail(f"/extensionsRequired/{k}", f"{name} is required but not in extensionsUsed")

    def buffer_views(self) -> None:
        buffers = self.g.get("buffers") or []
        for i, v in self.items("bufferViews"):
            self.ref(f"/bufferViews/{i}/buffer", v["buffer"], "buffers")
            end = v.get("byteOffset", 0) + v["byteLength"]
            size = buffers[v["buffer"]]["byteLength"]
            if end > size:
                raise self.doc.fail(f"/bufferViews/{i}", f"bytes {v.get('byteOffset', 0)}..{end} lie past the end "
                                                         f"of buffer {v['buffer']} ({size} bytes)")

    def accessors(self) -> None:
        views = self.g.get("bufferViews") or []
        for i, a in self.items("accessors"):
            p = f"/accessors/{i}"
            self.one_of(f"{p}/componentType", a["componentType"], tuple(COMPONENT_SIZE), "componentType")
            self.one_of(f"{p}/type", a["type"], tuple(WIDTH), "accessor type")
            size = COMPONENT_SIZE[a["componentType"]]
            element = size * WIDTH[a["type"]]
            if a.get("normalized") and a["componentType"] in (5125, 5126):
                raise self.doc.fail(f"{p}/normalized", f"a {COMPONENT_NAME[a['componentType']]} accessor cannot be "
                                                       "normalized (only 8- and 16-bit integers)")
            offset = a.get("byteOffset", 0)
            if "bufferView" not in a:
                if "byteOffset" in a:
                    raise self.doc.fail(f"{p}/byteOffset", "an accessor without a bufferView has no byteOffset")
                if a["count"] * WIDTH[a["type"]] > MAX_ZERO_ELEMENTS:
                    raise self.doc.fail(f"{p}/count", f"{a['count']} elements without a bufferView is beyond "
                                                      f"vkd20's limit of {MAX_ZERO_ELEMENTS} values")
            else:
                self.ref(f"{p}/bufferView", a["bufferView"], "bufferViews")
                view = views[a["bufferView"]]
                if offset % size:
                    raise self.doc.fail(f"{p}/byteOffset", f"{offset} is not a multiple of the component's size "
                                                           f"({size})")
                stride = view.get("byteStride", element)
                if stride < element:
                    raise self.doc.fail(f"/bufferViews/{a['bufferView']}/byteStride",
                                        f"{stride} is less than accessor {i}'s element size ({element})")
                self.extent(p, offset + stride * (a["count"] - 1) + element, a["bufferView"])
            if "sparse" in a:
                self.sparse(p, a, element)

    def extent(self, pointer: str, end: int, view: int) -> None:
        self.used["bufferViews"].add(view)
        length = self.g["bufferViews"][view]["byteLength"]
        if end > length:
            raise self.doc.fail(pointer, f"reads bytes up to {end}, past the end of bufferView {view} "
                                         f"({length} bytes)")

    def sparse(self, p: str, a: dict, element: int) -> None:
        s = a["sparse"]
        if s["count"] > a["count"]:
            raise self.doc.fail(f"{p}/sparse/count", f"{s['count']} is more than the accessor's count ({a['count']})")
        ind, val = s["indices"], s["values"]
        self.one_of(f"{p}/sparse/indices/componentType", ind["componentType"], (5121, 5123, 5125),
                    "sparse index componentType")
        for part, obj, size in (("indices", ind, COMPONENT_SIZE[ind["componentType"]]), ("values", val, element)):
            self.ref(f"{p}/sparse/{part}/bufferView", obj["bufferView"], "bufferViews")
            if "byteStride" in self.g["bufferViews"][obj["bufferView"]]:
                raise self.doc.fail(f"/bufferViews/{obj['bufferView']}/byteStride",
                                    "a sparse accessor's buffer view has no byteStride")
            self.extent(f"{p}/sparse/{part}", obj.get("byteOffset", 0) + size * s["count"], obj["bufferView"])

    def materials(self) -> None:
        for i, m in self.items("materials"):
            p = f"/materials/{i}"
            pbr = m.get("pbrMetallicRoughness") or {}
            infos = [(f"{p}/pbrMetallicRoughness/{k}", pbr[k]) for k in ("baseColorTexture",
                                                                         "metallicRoughnessTexture") if k in pbr]
            infos += [(f"{p}/{k}", m[k]) for k in ("normalTexture", "occlusionTexture", "emissiveTexture") if k in m]
            for pointer, info in infos:
                self.ref(f"{pointer}/index", info["index"], "textures")
            if "alphaMode" in m:
                self.one_of(f"{p}/alphaMode", m["alphaMode"], ALPHA_MODES, "alphaMode", "drawn opaque")

    def meshes(self) -> None:
        quantized = QUANTIZATION in (self.g.get("extensionsUsed") or [])
        accessors = self.g.get("accessors") or []
        for i, mesh in self.items("meshes"):
            for k, prim in enumerate(mesh["primitives"]):
                p = f"/meshes/{i}/primitives/{k}"
                self.one_of(f"{p}/mode", prim.get("mode", 4), MODES, "primitive mode", "not drawn")
                if "material" in prim:
                    self.ref(f"{p}/material", prim["material"], "materials")
                draco = (prim.get("extensions") or {}).get(DRACO)
                if isinstance(draco, dict) and isinstance(draco.get("bufferView"), int):
                    self.ref(f"{p}/extensions/{DRACO}/bufferView", draco["bufferView"], "bufferViews")
                counts = {}
                sets = [(f"{p}/attributes", prim["attributes"])]
                sets += [(f"{p}/targets/{t}", target) for t, target in enumerate(prim.get("targets") or [])]
                for where, attributes in sets:
                    for name, index in attributes.items():
                        self.ref(f"{where}/{name}", index, "accessors")
                        counts[f"{where}/{name}"] = accessors[index]["count"]
                        if where.endswith("/attributes"):
                            self.semantic(f"{where}/{name}", name, accessors[index], quantized)
                if len(set(counts.values())) > 1:
                    listed = ", ".join(f"{k.rsplit('/', 1)[1]} {v}" for k, v in counts.items())
                    raise self.doc.fail(p, f"its attributes differ in count ({listed}): glTF needs one count")
                if "indices" in prim:
                    self.ref(f"{p}/indices", prim["indices"], "accessors")
                    a = accessors[prim["indices"]]
                    if a["type"] != "SCALAR" or a["componentType"] not in (5121, 5123, 5125) or a.get("normalized"):
                        raise self.doc.fail(f"{p}/indices", f"accessor {prim['indices']} is {a['type']} "
                                            f"{COMPONENT_NAME[a['componentType']]}"
                                            f"{' normalized' if a.get('normalized') else ''}: indices are SCALAR "
                                            "UNSIGNED_BYTE, UNSIGNED_SHORT or UNSIGNED_INT")

    def semantic(self, pointer: str, name: str, a: dict, quantized: bool) -> None:
        base = name.split("_", 1)[0] if name[:1] != "_" else None
        if base not in SEMANTICS or (base in ("TEXCOORD", "COLOR", "JOINTS", "WEIGHTS")) != ("_" in name):
            return                        # an application-specific (_NAME) or unknown attribute: not read
        types, pairs = SEMANTICS[base]
        if quantized:
            pairs = pairs | QUANTIZED.get(base, set())
        got = (a["componentType"], bool(a.get("normalized")))
        if a["type"] not in types or got not in pairs:
            allowed = ", ".join(sorted(f"{COMPONENT_NAME[c]}{' normalized' if n else ''}" for c, n in pairs))
            raise self.doc.fail(pointer, f"{name} is {a['type']} {COMPONENT_NAME[got[0]]}"
                                         f"{' normalized' if got[1] else ''}; glTF allows {'/'.join(types)} of "
                                         f"{allowed}" + ("" if quantized else f" ({QUANTIZATION} not used)"))

    def unused(self) -> None:
        """glTF's UNUSED_OBJECT: objects of the kinds a renderer loads that nothing references."""
        counts = []
        for key, used in self.used.items():
            n = len(self.g.get(key) or [])
            if key == "meshes":
                used = {node["mesh"] for _, node in self.items("nodes") if "mesh" in node}
            if n - len(used) > 0:
                counts.append(f"{n - len(used)} of {n} {key}")
        if counts:
            self.doc.notes.append(f"{self.doc.path}: unused objects (nothing references them): {', '.join(counts)}")


def _cameras(c: _Checker) -> None:
    for i, cam in c.items("cameras"):
        kind = cam["type"]
        c.one_of(f"/cameras/{i}/type", kind, ("perspective", "orthographic"), "camera type", "not used")
        if kind in ("perspective", "orthographic") and kind not in cam:
            raise c.doc.fail(f"/cameras/{i}", f"a camera of type {kind} needs its {kind!r} object")
        proj = cam.get(kind) or {}
        if "zfar" in proj and "znear" in proj and proj["zfar"] <= proj["znear"]:
            raise c.doc.fail(f"/cameras/{i}/{kind}/zfar", f"{proj['zfar']} is not beyond znear {proj['znear']}")


def _nodes(c: _Checker) -> None:
    g = c.g
    lights = len(((g.get("extensions") or {}).get(LIGHTS) or {}).get("lights") or [])
    parent: dict[int, int] = {}
    for i, node in c.items("nodes"):
        p = f"/nodes/{i}"
        for key, target in (("mesh", "meshes"), ("camera", "cameras"), ("skin", "skins")):
            if key in node:
                c.ref(f"{p}/{key}", node[key], target)
        for k, child in enumerate(node.get("children") or []):
            c.ref(f"{p}/children/{k}", child, "nodes")
            if child == i:
                raise c.doc.fail(f"{p}/children/{k}", f"node {i} is its own child")
            if child in parent:
                raise c.doc.fail(f"{p}/children/{k}", f"node {child} already has a parent (node "
                                                         f"{parent[child]}): glTF's nodes form a forest")
            parent[child] = i
        ext = (node.get("extensions") or {}).get(LIGHTS)
        if ext is not None:
            c.ref(f"{p}/extensions/{LIGHTS}/light", ext["light"], "lights", lights)
    for i in range(len(g.get("nodes") or [])):       # a cycle: walking up from i comes back to i
        seen, k = {i}, i
        while k in parent:
            k = parent[k]
            if k in seen:
                raise c.doc.fail(f"/nodes/{k}/children", f"the node hierarchy has a cycle through node {k}")
            seen.add(k)
    for s, scene in c.items("scenes"):
        for k, n in enumerate(scene.get("nodes") or []):
            c.ref(f"/scenes/{s}/nodes/{k}", n, "nodes")
            if n in parent:
                raise c.doc.fail(f"/scenes/{s}/nodes/{k}", f"node {n} is a child of node {parent[n]}: a "
                                                              "scene's nodes are roots")


def _skins(c: _Checker) -> None:
    for i, skin in c.items("skins"):
        if "inverseBindMatrices" in skin:
            c.ref(f"/skins/{i}/inverseBindMatrices", skin["inverseBindMatrices"], "accessors")
        if "skeleton" in skin:
            c.ref(f"/skins/{i}/skeleton", skin["skeleton"], "nodes")
        for k, joint in enumerate(skin["joints"]):
            c.ref(f"/skins/{i}/joints/{k}", joint, "nodes")


def _animations(c: _Checker) -> None:
    accessors = c.g.get("accessors") or []
    for i, anim in c.items("animations"):
        p = f"/animations/{i}"
        for k, smp in enumerate(anim["samplers"]):
            c.ref(f"{p}/samplers/{k}/input", smp["input"], "accessors")
            c.ref(f"{p}/samplers/{k}/output", smp["output"], "accessors")
            c.one_of(f"{p}/samplers/{k}/interpolation", smp.get("interpolation", "LINEAR"), INTERPOLATIONS,
                        "interpolation")
            a = accessors[smp["input"]]
            if a["type"] != "SCALAR" or a["componentType"] != 5126:
                raise c.doc.fail(f"{p}/samplers/{k}/input", f"accessor {smp['input']} is {a['type']} "
                                    f"{COMPONENT_NAME[a['componentType']]}: key times are SCALAR FLOAT")
        for k, ch in enumerate(anim["channels"]):
            c.ref(f"{p}/channels/{k}/sampler", ch["sampler"], "samplers", len(anim["samplers"]))
            target = ch["target"]
            c.one_of(f"{p}/channels/{k}/target/path", target["path"], PATHS, "animation path", "ignored")
            if "node" in target:
                c.ref(f"{p}/channels/{k}/target/node", target["node"], "nodes")
            out = accessors[anim["samplers"][ch["sampler"]]["output"]]
            want = {"translation": ("VEC3",), "scale": ("VEC3",), "rotation": ("VEC4",),
                    "weights": ("SCALAR",)}.get(target["path"], (out["type"],))
            if out["type"] not in want:
                raise c.doc.fail(f"{p}/samplers/{ch['sampler']}/output",
                                    f"accessor {anim['samplers'][ch['sampler']]['output']} is {out['type']}: "
                                    f"a {target['path']} channel's values are {want[0]}")

"""A checked glTF's scene graph: the nodes of the default scene (or scene 0, or every root without scenes)
with their world matrices composed in float64 (posed by an animation where one is asked for), each
mesh's primitives as triangles in the world, its cameras (perspective and orthographic) and its
KHR_lights_punctual lights.

Triangle strips and fans become lists (a strip's every other triangle reversed, so all wind as the
first); points and lines are said once and not drawn. glTF's texture coordinates start at the image's
top left and ours at its bottom left, so v becomes 1 - v. A mirroring transform (negative determinant)
flips the winding back to counter-clockwise and the tangents' handedness with it.
"""

from __future__ import annotations

import numpy as np
from pyglm import glm

from vkd20.model.gltf.buffers import Buffers
from vkd20.model.gltf.material import EMISSIVE_STRENGTH, TEXTURE_TRANSFORM, Materials
from vkd20.model.gltf.references import DRACO, LIGHTS, QUANTIZATION
from vkd20.model.mesh import Mesh

MODE_NAMES = {0: "POINTS", 1: "LINES", 2: "LINE_LOOP", 3: "LINE_STRIP", 4: "TRIANGLES", 5: "TRIANGLE_STRIP",
              6: "TRIANGLE_FAN"}
DRAWN_MODES = (4, 5, 6)
SUPPORTED_EXTENSIONS = frozenset({EMISSIVE_STRENGTH, TEXTURE_TRANSFORM, LIGHTS, QUANTIZATION})


def draco_available() -> bool:
    """KHR_draco_mesh_compression is read where the `draco` extra (DracoPy, Google's decoder) is installed."""
    import importlib.util

    return importlib.util.find_spec("DracoPy") is not None


def supported_extensions() -> frozenset[str]:
    return SUPPORTED_EXTENSIONS | ({DRACO} if draco_available() else frozenset())


def triangle_list(idx: np.ndarray, mode: int) -> np.ndarray | None:
    """(T, 3) vertex indices of a TRIANGLES, TRIANGLE_STRIP or TRIANGLE_FAN primitive's index sequence (None: a
    list whose length is no multiple of 3). A strip's odd triangles swap their first two corners, so every
    triangle winds as the first does (glTF 2.0 section 3.7.2.1); a strip's or fan's degenerate triangles (a
    repeated index: how strips join) are dropped."""
    if mode == 4:
        return idx.reshape(-1, 3) if len(idx) % 3 == 0 else None
    n = max(len(idx) - 2, 0)
    k = np.arange(n)
    if mode == 5:
        odd = k % 2 == 1
        tri = np.stack([np.where(odd, idx[k + 1], idx[k]), np.where(odd, idx[k], idx[k + 1]), idx[k + 2]], axis=1)
    else:
        tri = np.stack([np.full(n, idx[0] if len(idx) else 0), idx[k + 1], idx[k + 2]], axis=1)
    keep = (tri[:, 0] != tri[:, 1]) & (tri[:, 1] != tri[:, 2]) & (tri[:, 0] != tri[:, 2])
    return tri[keep].reshape(-1, 3)


class Reader:
    def __init__(self, g, buffers: Buffers, animation: str = "", time: float = 0.0):
        """g: the checked document's pygltflib view; animation, time: the nodes posed by that animation at
        that time (none: the rest pose)."""
        self.g, self.buffers, self.path = g, buffers, buffers.doc.path
        self.materials = Materials(g, buffers)
        self.cameras: list[dict] = []         # the scene's camera nodes (_camera)
        self.unusable_cameras: list[dict] = []   # those without their type's table: index, name, type
        self.lights: list[dict] = []          # the scene's KHR_lights_punctual lights (_light), world units
        self.pose: dict = {}                  # node -> animated {translation, rotation, scale} (an animation's)
        if animation != "":
            from vkd20.model import animation as anim

            chs = [ch for i in anim.selected(g, animation, self.path) for ch in anim.channels(g, self, i)]
            self.pose = anim.pose(chs, float(time))

    def accessor(self, index: int) -> np.ndarray:
        return self.buffers.accessor(index)


    # ---- geometry ---------------------------------------------------------------------------------
    def nodes(self):
        """(node index, node, world matrix float64) of every node of the scene, depth first (a forest: the
        document's checks saw to that)."""
        g = self.g
        if g.scenes:
            roots = g.scenes[g.scene if g.scene is not None else 0].nodes or []
        else:
            children = {c for n in g.nodes or [] for c in (n.children or [])}
            roots = [i for i in range(len(g.nodes or [])) if i not in children]
        stack = [(i, np.eye(4)) for i in reversed(roots)]
        while stack:
            i, parent = stack.pop()
            node = g.nodes[i]
            world = parent @ _local(node, self.pose.get(i, {}))
            yield i, node, world
            stack.extend((c, world) for c in reversed(node.children or []))

    def _camera(self, node, world: np.ndarray, once) -> None:
        """A camera node as the scene's camera keys: the eye at the node, looking down its -Z with its +Y up
        (glTF's convention), yfov in degrees, znear, zfar (none: an infinite far plane); an orthographic one
        its ymag (the width follows the image, as viewers do; an xmag / ymag unlike the image's aspect is
        said) and znear 0 moved to a millionth of zfar (the scene's near is positive; its depth is linear,
        so nothing is lost). "index" is its place in the file's `cameras` array, which camera.gltf names."""
        cam = self.g.cameras[node.camera]
        name = cam.name or node.name or f"camera {node.camera}"
        p = cam.perspective if cam.type == "perspective" else cam.orthographic
        if p is None:                     # (the schema requires the table its type names: kept for safety)
            self.unusable_cameras.append({"index": node.camera, "name": name, "type": cam.type})
            return
        axes = world[:3, :3] / np.maximum(np.linalg.norm(world[:3, :3], axis=0), 1e-300)   # scale left out
        entry = {"name": name, "index": node.camera, "eye": world[:3, 3].copy(), "forward": -axes[:, 2],
                 "up": axes[:, 1]}
        if cam.type == "perspective":
            entry.update(projection="perspective", fov_y=float(np.degrees(p.yfov)), near=float(p.znear),
                         far=float(p.zfar) if p.zfar is not None else float("inf"))
        else:
            far = float(p.zfar)
            entry.update(projection="orthographic", ymag=abs(float(p.ymag)), xmag=abs(float(p.xmag)),
                         near=float(p.znear) if p.znear > 0 else far * 1e-6, far=far)
        self.cameras.append(entry)

    def triangles(self, notes: list[str]) -> list[dict]:
        parts, said = [], set()
        skipped: dict[int, int] = {}          # mode -> primitives not drawn

        def once(key: str, text: str) -> None:
            if key not in said:
                said.add(key)
                notes.append(f"{self.path}: {text}")

        for _, node, world in self.nodes():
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
                mode = 4 if prim.mode is None else prim.mode
                if mode not in DRAWN_MODES:
                    skipped[mode] = skipped.get(mode, 0) + 1
                    continue
                part = self._primitive(prim, world, once, f"/meshes/{node.mesh}/primitives/{k}")
                if part is not None:
                    part["name"] = mesh.name or node.name or f"mesh{node.mesh}.{k}"
                    parts.append(part)
        if skipped:
            listed = ", ".join(f"{n} of {MODE_NAMES.get(m, f'mode {m}')}" for m, n in sorted(skipped.items()))
            once("modes", f"primitives not drawn (vkd20 draws triangles, strips and fans): {listed}")
        unsupported = [e for e in self.g.extensionsUsed or [] if e not in supported_extensions()]
        if unsupported:
            once("extensions", f"extensionsUsed names what vkd20 does not draw, ignored: {', '.join(unsupported)}")
        if self.cameras:
            names = ", ".join(repr(c["name"]) for c in self.cameras)
            once("cameras", f"the file has {len(self.cameras)} camera(s) ({names}){CAMERAS_HINT}")
        if self.g.animations and not self.pose:
            names = ", ".join(repr(a.name or f"animation {i}") for i, a in enumerate(self.g.animations))
            once("animations", f"the file has {len(self.g.animations)} animation(s) ({names}): the rest pose is "
                               "drawn unless animation.name picks one (render --animate NAME|INDEX)")
        for i, anim in enumerate(self.buffers.doc.json.get("animations") or []):
            for k, ch in enumerate(anim["channels"]):
                if "node" not in ch["target"]:     # (glTF 1.0 named it "id"; 2.0 leaves it to extensions)
                    old = " (glTF 1.0's \"id\" is not glTF 2.0's \"node\")" if "id" in ch["target"] else ""
                    once(f"target{i}.{k}", f"/animations/{i}/channels/{k}/target has no node{old}: the channel is "
                                           "ignored")
        return parts

    def _primitive(self, prim, world: np.ndarray, once, pointer: str) -> dict | None:
        if prim.targets:
            once("targets", "morph targets are not supported: the base shape is drawn")
        a = prim.attributes
        if a.POSITION is None:
            return None
        draco = (prim.extensions or {}).get(DRACO)
        if draco is not None and draco_available():
            decoded = self.buffers.draco(f"{pointer}/extensions/{DRACO}", draco)
            idx = decoded.pop("indices")
        else:
            decoded = {}

        def read(semantic: str) -> np.ndarray:          # an attribute: Draco's decoded data, or its accessor
            return decoded[semantic] if semantic in decoded else self.accessor(getattr(a, semantic))

        pos = read("POSITION")
        if not decoded:
            idx = (self.buffers.indices(f"{pointer}/indices", prim.indices, len(pos)) if prim.indices is not None
                   else np.arange(len(pos)))
        tri = triangle_list(idx, 4 if prim.mode is None else prim.mode)
        if tri is None:
            raise self.buffers.doc.fail(pointer, f"{len(idx)} indices are not whole triangles (mode TRIANGLES "
                                                 "takes 3 per triangle)")
        m3 = world[:3, :3]
        mirrored = np.linalg.det(m3) < 0
        if mirrored:
            tri = tri[:, [0, 2, 1]]            # keep the triangles counter-clockwise seen from outside
        p = pos @ m3.T + world[:3, 3]
        if a.TEXCOORD_0 is not None:
            uv = read("TEXCOORD_0")[:, :2] * [1.0, -1.0] + [0.0, 1.0]     # glTF's v is down
        else:                    # (said where its material has a texture: read_gltf)
            uv = None
        out = {"p": p[tri], "uv": uv[tri] if uv is not None else np.zeros(tri.shape + (2,)), "n": None, "t": None,
               "material": prim.material, "c": None, "uv1": None, "no_uv": uv is None}
        if getattr(a, "TEXCOORD_1", None) is not None:       # read where the base colour texture names it
            out["uv1"] = (read("TEXCOORD_1")[:, :2] * [1.0, -1.0] + [0.0, 1.0])[tri]
        if getattr(a, "COLOR_0", None) is not None:        # linear RGB or RGBA (normalized integers read as 0..1)
            c = read("COLOR_0").astype(np.float64)
            out["c"] = np.concatenate([c[:, :4], np.ones((len(c), 4 - min(c.shape[1], 4)))], axis=1)[tri]
        if a.NORMAL is not None:
            normal_matrix = np.linalg.inv(m3).T
            n = read("NORMAL") @ normal_matrix.T
            n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-300)
            out["n"] = n[tri]
            if a.TANGENT is not None:
                t4 = read("TANGENT")
                t = t4[:, :3] @ m3.T
                t /= np.maximum(np.linalg.norm(t, axis=1, keepdims=True), 1e-300)
                w = np.where(t4[:, 3] < 0, -1.0, 1.0) * (-1.0 if mirrored else 1.0)
                # v flipped: the bitangent's direction in our UVs is the opposite of glTF's
                out["t"] = np.concatenate([t, -w[:, None]], axis=1)[tri]
        return out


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


# the end of the note that lists a file's cameras: left out of a frame whose scene picks one (camera.gltf)
CAMERAS_HINT = ": camera.gltf = INDEX or NAME picks one, the scene's camera otherwise"


def camera_keys(c: dict, mesh: Mesh) -> dict:
    """A file camera as scene camera keys; the target on its axis, as deep as the model's centre (what
    --camera and turntables orbit), or one unit ahead where the model is behind it."""
    depth = float(np.dot(np.asarray(mesh.origin) - c["eye"], c["forward"]))
    target = c["eye"] + c["forward"] * (depth if depth > 0 else 1.0)
    lens = {"fov_y": c["fov_y"]} if c["projection"] == "perspective" else {"ymag": c["ymag"], "xmag": c["xmag"]}
    return {"name": c["name"], "index": c["index"], "eye": tuple(map(float, c["eye"])),
            "target": tuple(map(float, target)), "up": tuple(map(float, c["up"])),
            "projection": c["projection"], "near": c["near"], "far": c["far"], **lens}


def _local(node, animated: dict | None = None) -> np.ndarray:
    """The node's local matrix: its matrix, or T R S with any of them replaced by an animation's value."""
    animated = animated or {}
    if node.matrix is not None and not animated:
        return np.array(node.matrix, np.float64).reshape(4, 4).T      # glTF stores columns
    rotation, scale, translation = (animated.get(k, getattr(node, k)) for k in ("rotation", "scale", "translation"))
    m = np.eye(4)
    if rotation is not None:          # glTF's quaternion is (x, y, z, w), glm's constructor (w, x, y, z)
        x, y, z, w = (float(c) for c in rotation)
        norm = float(np.sqrt(x * x + y * y + z * z + w * w)) or 1.0      # glTF's are unit: rounding only
        x, y, z, w = x / norm, y / norm, z / norm, w / norm
        m[:3, :3] = np.array(glm.mat3_cast(glm.dquat(w, x, y, z)), np.float64)   # row-major through numpy
    if scale is not None:
        m[:3, :3] = m[:3, :3] @ np.diag(np.asarray(scale, np.float64))
    if translation is not None:
        m[:3, 3] = translation
    return m



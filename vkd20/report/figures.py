"""`python -m vkd20 figures`: the documentation's figures, rendered from the shipped presets."""

from __future__ import annotations

import tempfile
from pathlib import Path

import numpy as np
from PIL import Image, ImageDraw

from vkd20.assets.images import read_gray16
from vkd20.atomic import atomic_write_bytes, png_bytes
from vkd20.colour import srgb_encode
from vkd20.report.tessellation import closeup
from vkd20.resources import DATA_DIR
from vkd20.scene.schema import load_scene, with_overrides


def _u8(img: np.ndarray) -> np.ndarray:
    return np.round(srgb_encode(img[..., :3]) * 255).astype(np.uint8)


def _labelled(images: list[tuple[str, np.ndarray]], cols: int) -> np.ndarray:
    h, w = images[0][1].shape[:2]
    rows = (len(images) + cols - 1) // cols
    sheet = Image.new("RGB", (cols * w, rows * (h + 18)), (255, 255, 255))
    draw = ImageDraw.Draw(sheet)
    for k, (label, img) in enumerate(images):
        x, y = (k % cols) * w, (k // cols) * (h + 18)
        sheet.paste(Image.fromarray(img), (x, y + 18))
        draw.text((x + 4, y + 3), label, fill=(0, 0, 0))
    return np.asarray(sheet)


def coarse_displacement_map(path: Path) -> Path:
    """An 8-bit map 8x coarser than ours: the lab's situation, where one lookup shows texels."""
    raw = read_gray16(DATA_DIR / "numberline_df_inv.png").astype(np.float32) / 65535
    small = Image.fromarray(raw).resize((raw.shape[1] // 8, raw.shape[0] // 8), Image.BILINEAR)
    Image.fromarray(np.round(np.asarray(small) * 255).astype(np.uint8)).save(path)
    return path


def grazing_camera(face: int, angle_deg: float, dist: float = 1.6) -> dict:
    """A camera that sees one face at angle_deg from its normal (90 = edge-on)."""
    from vkd20.model.mesh import d20

    m = d20()
    c = m.positions[3 * face:3 * face + 3]
    centre, n = c.mean(axis=0), m.normals[3 * face]
    t = c[2] - centre
    t -= n * np.dot(n, t)
    t /= np.linalg.norm(t)
    a = np.radians(angle_deg)
    return {"camera.eye": list(centre + dist * (np.cos(a) * n - np.sin(a) * t)), "camera.target": list(centre),
            "camera.fov_y": 40.0}


FIGURE_COUNT = 27    # the save() calls below, the turntable and the depth plot, for the progress report
WRAPS = ("repeat", "mirror", "clamp", "border")


def wrap_quad(path: Path, lo: float = -1.0, hi: float = 2.0) -> Path:
    """A unit square facing +Z with UVs from lo to hi: the lab's "texels outside [0, 1]"."""
    from vkd20.model.mesh import Mesh
    from vkd20.model.obj import write_obj

    p = np.array([[-1, -1, 0], [1, -1, 0], [1, 1, 0], [-1, -1, 0], [1, 1, 0], [-1, 1, 0]], dtype=np.float64)
    uv = (p[:, :2] + 1) / 2 * (hi - lo) + lo
    write_obj(Mesh(p, np.tile([0.0, 0.0, 1.0], (6, 1)), uv, ["quad", "quad"]), path)
    return path


def wrap_scene(folder: Path, wrap: str, size: int = 256, samples: int = 4) -> dict:
    """Scene overrides (on lab3-1-texture) for the wrap-mode figure and its test: the quad face-on, the
    arrow texture, even light, no specular, level 0 only."""
    return {"effects": ["texture"], "mesh": str(wrap_quad(folder / "quad.obj")),
            "textures.albedo": str(arrow_texture(folder / "arrow.png")), "samples": samples, "size": [size, size],
            "camera.eye": [0.0, 0.0, 3.2], "camera.target": [0.0, 0.0, 0.0], "camera.fov_y": 40.0,
            "light.position": [0.0, 0.0, 1e4], "material.specular": 0.0, "sampler.mipmap": "none",
            "sampler.wrap": wrap, "background": [1.0, 1.0, 1.0]}


def arrow_texture(path: Path, n: int = 64) -> Path:
    """An asymmetric picture (an arrow up and to the right on a gradient) whose wraps tell apart."""
    y, x = np.mgrid[0:n, 0:n] / (n - 1)
    img = np.stack([0.25 + 0.6 * x, 0.3 + 0.5 * (1 - y), np.full_like(x, 0.35)], axis=-1)
    shaft = (np.abs(x - y) < 0.06) & (x > 0.15) & (x < 0.75)
    head = (x > 0.55) & (y < 0.45) & (x - 0.55 > y - 0.1) & (x < 0.9) & (y > 0.1)
    img[shaft | head] = (0.95, 0.95, 0.95)
    Image.fromarray(np.round(img * 255).astype(np.uint8)[::-1]).save(path)     # row 0 at the top: v = 1
    return path


def make_figures(out: Path, size: int = 512) -> list[Path]:
    from vkd20.progress import Progress
    from vkd20.renderer import Renderer

    out.mkdir(parents=True, exist_ok=True)
    written = []
    progress = Progress("figures", FIGURE_COUNT)

    def save(name: str, pixels: np.ndarray) -> None:
        p = out / name
        atomic_write_bytes(p, png_bytes(pixels, compress_level=9))
        written.append(p)
        progress.step(name)

    sz = {"size": [size, size]}
    with Renderer() as r, tempfile.TemporaryDirectory() as tmp:
        shot = lambda scene, **kw: _u8(r.render(with_overrides(scene, **{**sz, **kw})).image)  # noqa: E731
        tmpdir = Path(tmp)
        _lab_figures(shot, save, tmpdir)
        _views_and_wraps(r, shot, save, tmpdir)
        _comparisons(r, shot, save)
        _porting_gallery(r, save)
        save("models.png", own_models(r, tmpdir))
        save("real-models.png", real_models(r))
        save("pbr-spheres.png", pbr_spheres(r, tmpdir))
        save("hdr-tonemaps.png", hdr_tonemaps(r, tmpdir))
        written.append(relief_turntable(r, out / "relief-turntable.webp"))
        progress.step("relief-turntable.webp")
        written.append(animated_truck(r, out / "truck-animated.webp"))
        progress.step("truck-animated.webp")
    written.append(depth_precision(out / "depth-precision.png"))
    progress.step("depth-precision.png")
    from vkd20.report.diagrams import DIAGRAMS

    for name, make in DIAGRAMS.items():
        written.append(make(out / name))
        progress.step(name)
    progress.close()
    return written


RELIEF_TECHNIQUES = (("no relief", {"effects": ["texture", "envmap"]}),
                     ("normal map", {"effects": ["texture", "envmap", "normalmap"]}),
                     ("parallax occlusion", {"effects": ["texture", "envmap", "parallax"]}),
                     ("ray-cast relief", {"effects": ["texture", "envmap", "pixelrelief"]}),
                     ("displacement", {"effects": ["texture", "envmap", "displacement"]}))


def relief_turntable(r, path: Path, size: int = 160, frames: int = 24) -> Path:
    """The relief techniques side by side on one turntable (the same cameras): a normal map never changes
    the silhouette, parallax flattens at grazing angles, the ray-cast relief keeps the flat silhouette with
    the engraving inside it, displacement cuts the profile."""
    from vkd20.output.animations import AnimationWriter
    from vkd20.scene.motion import turntable

    base = with_overrides(load_scene("full"), size=[size, size])
    rows = [turntable(with_overrides(base, **changes), frames) for _, changes in RELIEF_TECHNIQUES]
    with AnimationWriter(path, "webp", frames, 12.0) as w:
        for i in range(frames):
            panels = [(label, r.render(row[i], precision="8bit").rgba8[..., :3])
                      for (label, _), row in zip(RELIEF_TECHNIQUES, rows, strict=True)]
            w.add_pixels(_labelled(panels, 5))
        w.finish(None)
    return path


def animated_truck(r, path: Path, size: int = 200, frames: int = 24, fps: float = 24.0) -> Path:
    """docs/models.md: the vendored CesiumMilkTruck on a turntable with its own animation played (its wheels
    turn): `render MODEL --turntable 24 --animate 0`, in its own scene (glTF's BRDF in the room's light)."""
    from vkd20.output.animations import AnimationWriter
    from vkd20.scene.motion import turntable

    base = with_overrides(load_scene("model"), mesh=str(REAL_MODELS / "CesiumMilkTruck.glb"), size=[size, size])
    scenes = [with_overrides(s, animation={"name": "0", "time": k / fps})
              for k, s in enumerate(turntable(base, frames))]
    with AnimationWriter(path, "webp", frames, fps) as w:
        for result in r.render_many(scenes, precision="8bit"):
            w.add_pixels(result.rgba8[..., :3])
        w.finish(None)
    return path


def _lab_figures(shot, save, tmp: Path) -> None:
    """The lab's four tasks, and its displacement map's sampling and relief against the normal map."""
    save("lab3-1-texture.png", shot(load_scene("lab3-1-texture")))
    env = load_scene("lab3-2-envmap")
    save("lab3-2-envmap.png", _labelled([
        ("cube-test, reflectivity 0.6", shot(env, **{"textures.environment": "cube-test",
                                                   "material.reflectivity": 0.6})),
        ("cube-room, reflectivity 0.45", shot(env))], 2))
    save("lab3-3-normalmap.png", shot(load_scene("lab3-3-normalmap")))
    coarse = coarse_displacement_map(tmp / "coarse.png")
    close = closeup()
    cam = {"camera.eye": close["eye"], "camera.target": close["target"], "camera.up": close["up"],
           "camera.fov_y": close["fov_y"]}
    disp = with_overrides(load_scene("lab3-4-as-written"), **cam)
    panels = []
    for label, mp in (("our 16-bit map", None), ("coarse 8-bit map", str(coarse))):
        for sampling in ("nearest", "gaussian"):
            extra = {"displacement.sampling": sampling}
            if mp:
                extra["textures.displacement"] = mp
            how = "one lookup (Fig. 4b)" if sampling == "nearest" else "Gaussian 5x5 (Fig. 4a)"
            panels.append((f"{label}: {how}", shot(disp, **extra)))
    save("lab3-4-sampling.png", _labelled(panels, 2))
    graze = grazing_camera(19, 83.0)
    disp_scene = load_scene("lab3-4-displacement")
    bump_scene = with_overrides(disp_scene, effects=["texture", "envmap", "normalmap"])
    save("lab3-4-vs-normalmap.png", _labelled([
        ("normal map at 83 degrees: the face stays flat", shot(bump_scene, **graze)),
        ("displacement at 83 degrees: the engraving cuts the profile", shot(disp_scene, **graze))], 2))
    # The same close-up before and after: the lab's method (one patch per face at 64/1, TES normals)
    # and the converged default (16 x 16 patches, adaptive levels, per-pixel normals).
    panels = []
    for label, preset in (("the lab's method (lab3-4-as-written)", "lab3-4-as-written"),
                          ("beyond the lab (lab3-4-displacement)", "lab3-4-displacement")):
        for where, cam in (("close-up", {"camera.eye": close["eye"], "camera.target": close["target"],
                                         "camera.up": close["up"], "camera.fov_y": close["fov_y"]}),
                           ("83 degrees", graze)):
            panels.append((f"{label}, {where}", shot(load_scene(preset), **cam)))
    save("lab3-4-before-after.png", _labelled(panels, 2))


def _views_and_wraps(r, shot, save, tmp: Path) -> None:
    """The default scene, every --view, and the wrap modes through both APIs."""
    save("full.png", shot(load_scene("full")))
    base = with_overrides(load_scene("full"), size=[256, 256], background=[0, 0, 0],
                          effects=["texture", "envmap", "normalmap", "displacement"])   # all six views
    views = []
    for view in ("shaded", "albedo", "normal", "uv", "depth", "tangent"):
        img = r.render(with_overrides(base, view=view)).image
        raw = np.round(np.clip(img[..., :3], 0, 1) * 255).astype(np.uint8)
        px = _u8(img) if view in ("shaded", "albedo") else raw
        views.append((f"--view {view}", px))
    save("views.png", _labelled(views, 3))
    # The porting study's figures: the same sampler settings through Vulkan and through the GL twin.
    lab = load_scene("lab3-1-texture")
    wraps = [(f"Vulkan {w}", _u8(r.render(with_overrides(lab, **wrap_scene(tmp, w))).image)) for w in WRAPS]
    try:
        from vkd20.gl.renderer import GLRenderer

        with GLRenderer() as gl:
            wraps += [(f"OpenGL {w}", _u8(gl.render(with_overrides(lab, **wrap_scene(tmp, w))).image))
                      for w in WRAPS]
    except Exception as exc:                     # the figure still shows the Vulkan row
        print(f"figures: no GL row in wrap-modes.png ({exc})")
    save("wrap-modes.png", _labelled(wraps, 4))


def _comparisons(r, shot, save) -> None:
    """The specular modes, TBN in the vertex or fragment stage, and the relief techniques at 80 degrees."""
    tex = load_scene("lab3-1-texture")
    save("specular-modes.png", _labelled([
        ("Blinn-Phong, shininess 48", shot(tex, size=[384, 384])),
        ("lab: exponent 1 + tex.r * 100", shot(tex, size=[384, 384], **{"material.specular_mode": "lab"}))], 2))
    nm = with_overrides(load_scene("lab3-3-normalmap"), size=[384, 384])
    a = r.render(nm, precision="8bit").rgba8[..., :3]
    b = r.render(with_overrides(nm, **{"material.tbn": "vertex"}), precision="8bit").rgba8[..., :3]
    diff = np.clip(np.abs(a.astype(int) - b.astype(int)) * 64, 0, 255).astype(np.uint8)
    save("tbn-vertex-vs-fragment.png", _labelled([("TBN in the fragment stage", a), ("TBN in the vertex stage", b),
                                                  ("difference x 64", diff)], 3))
    from vkd20.studies.convergence import close_up_camera

    cams = {f"camera.{k}": v for k, v in close_up_camera(80.0, 1.2).items()}
    full = load_scene("full")
    save("relief-80-degrees.png", _labelled([
        (label, shot(full, size=[384, 384], **cams, **dict(changes)))
        for label, changes in (("normal map", {"effects": ["texture", "envmap", "normalmap"]}),
                               ("parallax occlusion", {"effects": ["texture", "envmap", "parallax"]}),
                               ("ray-cast relief (default)", {"effects": ["texture", "envmap", "pixelrelief"]}),
                               ("displacement", {"effects": ["texture", "envmap", "displacement"]}))], 4))


def _porting_gallery(r, save) -> None:
    """docs/porting.md: three porting mistakes made on purpose, and the two APIs' difference image."""
    from vkd20.gl.renderer import GLRenderer
    from vkd20.report.mistakes import difference, gallery

    panels = [(label, _u8(img)) for label, img in gallery(r, GLRenderer)]
    save("porting-mistakes.png", _labelled(panels, 5))
    save("gl-vs-vulkan.png", _labelled(difference(r, GLRenderer), 3))


def depth_resolution(distance: np.ndarray, near: float, far: float, convention: str) -> np.ndarray:
    """The smallest distance step a depth buffer tells apart at each distance, relative to the distance:
    one step of the stored number divided by how fast the depth changes there.

    conventions: "gl" (GL's default: NDC -1..1, window 0..1 in a 24-bit fixed-point buffer), "gl-float"
    (the same into a float32 buffer), "standard" (0 near, 1 far, float32: Vulkan's clip space),
    "reversed" (1 near, 0 far, float32), "reversed-gl" (reversed, but through GL's -1..1 NDC, i.e.
    without glClipControl)."""
    from vkd20.scene.camera import depth_of
    from vkd20.scene.schema import Camera

    cam = Camera(near=near, far=far, depth="standard" if convention in ("gl", "gl-float", "standard") else "reversed")
    d = np.asarray(distance, np.float64)
    depth = depth_of(cam, d)
    slope = near / (d * d * (1 - near / far))               # |d depth / d distance|, either direction
    if convention == "gl":
        step = np.full_like(d, 2.0 ** -24)
    elif convention in ("gl-float", "reversed-gl"):          # NDC rounds to float32, then window = (ndc + 1) / 2
        ndc = (2 * depth - 1).astype(np.float32)
        step = np.maximum(np.abs(np.spacing(ndc)).astype(np.float64) / 2,
                          np.abs(np.spacing(depth.astype(np.float32))).astype(np.float64))
    else:
        step = np.abs(np.spacing(depth.astype(np.float32))).astype(np.float64)
    return step / slope / d


def depth_precision(path: Path) -> Path:
    """docs/porting.md's figure: relative depth resolution over distance for GL's and Vulkan's standard
    depth and for reversed depth, near = 0.1, far = 1e6 (an infinite far plane for reversed 0..1)."""
    from vkd20.studies.plots import figure, save

    near, far = 0.1, 1e6
    d = np.geomspace(near * 1.0001, far * 0.99, 2000)
    fig, ax = figure(6.4, 3.8)
    for convention, label, style in (
            ("gl", "GL default: -1..1, 24-bit fixed point (under the blue line)", "C3-"),
            ("gl-float", "GL -1..1 into a float32 buffer", "C1--"),
            ("standard", "standard 0..1, float32 (Vulkan's clip space)", "C0-"),
            ("reversed-gl", "reversed through GL's -1..1 (no glClipControl)", "C4:"),
            ("reversed", "reversed 0..1, float32 (vkd20's default)", "C2-")):
        ax.loglog(d, depth_resolution(d, near, far, convention), style, label=label,
                  lw=4.0 if convention == "gl" else 1.4, alpha=0.5 if convention == "gl" else 1.0)
    inf = depth_resolution(d, near, np.inf, "reversed")
    ax.loglog(d, inf, "k:", lw=1.0, label="reversed 0..1, float32, infinite far plane")
    ax.set_xlabel("distance from the eye (near plane 0.1, far plane 1e6)")
    ax.set_ylabel("smallest resolvable step / distance")
    ax.grid(True, which="major", alpha=0.3)
    save(fig, ax, path, "Depth precision over distance: standard against reversed depth")
    return path


REAL_MODELS = Path(__file__).resolve().parents[2] / "tests" / "models"     # vendored, with their licences


def real_models(r, size: int = 256) -> np.ndarray:
    """docs/models.md: public glTF sample models as `vkd20 render MODEL` draws them (the `model` preset)."""
    panels = []
    for name in ("BoxTextured.glb", "CesiumMilkTruck.glb", "AlphaBlendModeTest.glb", "BoxVertexColors.gltf"):
        scene = with_overrides(load_scene("model"), mesh=str(REAL_MODELS / name), size=[size, size])
        panels.append((name, _u8(r.render(scene).image)))
    return _labelled(panels, 2)


def pbr_spheres(r, tmp: Path, size: int = 160) -> np.ndarray:
    """docs/models.md: glTF's BRDF with the environment's light (pbr + ibl, no other light) on spheres of
    one base colour, dielectric (top) and metal (bottom), roughness 0 to 1 left to right."""
    from vkd20.assets import samples
    from vkd20.model.obj import write_obj
    from vkd20.scene.schema import scene_from_dict

    write_obj(samples.sphere(48, 96), tmp / "pbr-sphere.obj", normals=False)
    panels = []
    for metallic in (0.0, 1.0):
        for roughness in (0.0, 0.25, 0.5, 0.75, 1.0):
            s = scene_from_dict({"mesh": str(tmp / "pbr-sphere.obj"), "effects": ["pbr", "ibl"], "size": [size, size],
                                 "normals": "smooth", "light": {"intensity": 0.0},
                                 "material": {"base_color": [0.95, 0.64, 0.54], "metallic": metallic,
                                              "roughness": roughness},
                                 "camera": {"eye": [0.0, 0.0, 3.4], "target": [0.0, 0.0, 0.0], "fov_y": 40.0}})
            panels.append((f"metallic {metallic:g}, roughness {roughness:g}", _u8(r.render(s).image)))
    return _labelled(panels, 5)


def hdr_tonemaps(r, tmp: Path, size: int = 192) -> np.ndarray:
    """docs/models.md: a polished metal and a rough dielectric sphere lit by the room as an HDR panorama
    (its lamp 8, the sun 10: unclipped, so their highlights carry that light), the PNG through each
    [output] tonemap."""
    from vkd20.assets import cubes, hdr, samples
    from vkd20.model.obj import write_obj
    from vkd20.scene.schema import scene_from_dict

    env = hdr.write_panorama(tmp / "room.exr", cubes.room_radiance(hdr.panorama_directions(1024)))
    write_obj(samples.sphere(48, 96), tmp / "hdr-sphere.obj", normals=False)
    panels = []
    for op in ("none", "pbr-neutral", "aces"):
        for metallic, roughness in ((1.0, 0.15), (0.0, 0.6)):
            s = scene_from_dict({"mesh": str(tmp / "hdr-sphere.obj"), "effects": ["pbr", "ibl"],
                                 "size": [size, size], "normals": "smooth", "light": {"intensity": 0.0},
                                 "ibl": {"environment": str(env)}, "output": {"tonemap": op},
                                 "material": {"base_color": [0.95, 0.93, 0.88], "metallic": metallic,
                                              "roughness": roughness},
                                 "camera": {"eye": [0.0, 0.4, 3.4], "target": [0.0, 0.0, 0.0], "fov_y": 40.0}})
            kind = "metal 0.15" if metallic else "dielectric 0.6"
            panels.append((f"{op}: {kind}", r.render(s, precision="8bit").rgba8[..., :3]))
    return _labelled(panels, 6)


def own_models(r, tmp: Path, size: int = 224) -> np.ndarray:
    """docs/models.md's sheet: the sample models of vkd20/assets/samples.py as vkd20 renders them, each
    beside what it is meant to show."""
    from vkd20.assets import samples
    from vkd20.model.gltf import write_gltf
    from vkd20.model.mesh import d20
    from vkd20.model.obj import write_obj
    from vkd20.scene.schema import scene_from_dict

    write_obj(samples.sphere(16, 32), tmp / "sphere.obj", normals=False)
    samples.dome_normal_map(tmp / "dome.png")
    write_gltf(samples.mirror_quads(), tmp / "mirror.gltf", normal=tmp / "dome.png")
    samples.quadrant_texture(tmp / "four.png")
    write_gltf(samples.orientation_quad(), tmp / "quad.gltf", albedo=tmp / "four.png")
    atlas = DATA_DIR / load_scene("full").textures.albedo
    write_gltf(d20(), tmp / "d20.gltf", albedo=atlas, node={"scale": [-1.0, 1.0, 1.0]})
    front = {"eye": [0.0, 0.0, 3.2], "target": [0.0, 0.0, 0.0]}
    light = {"position": [-2.0, 2.0, 4.0]}
    far = {**front, "eye": [0.0, 0.0, 4.6]}
    cases = [
        ("sphere.obj, no vn: smooth (auto)", {"mesh": str(tmp / "sphere.obj"), "effects": ["envmap"], "camera": far}),
        ("the same, normals = flat", {"mesh": str(tmp / "sphere.obj"), "effects": ["envmap"], "normals": "flat",
                                      "camera": far}),
        ("mirrored UVs: two domes", {"mesh": str(tmp / "mirror.gltf"), "effects": ["normalmap"],
                                     "camera": {**front, "eye": [0.0, 0.0, 2.4]},
                                     "light": {"position": [-4.0, 1.0, 1.5]}}),
        ("glTF uv origin: red top left", {"mesh": str(tmp / "quad.gltf"), "effects": ["texture"],
                                          "camera": {**front, "fov_y": 45.0}}),
        ("d20.gltf, node scale -1 in x", {"mesh": str(tmp / "d20.gltf"), "effects": ["texture"]}),
    ]
    panels = []
    for label, data in cases:
        scene = scene_from_dict({"size": [size, size], "camera": front, "light": light, **data})   # data wins
        panels.append((label, r.render(scene, precision="8bit").rgba8[..., :3]))
    return _labelled(panels, 5)

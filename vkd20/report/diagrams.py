"""docs/porting.md's diagrams, drawn with matplotlib by `vkd20 figures`.

- coordinate-spaces.png: an asymmetric glyph through clip space, the framebuffer and the rows in memory for
  GL, Vulkan with GL's matrix, Vulkan with vkd20's (row 1 negated, vkd20/scene/camera.py) and the GL twin, computed
  with vkd20's projection and each API's conventions (`screen_and_memory`), not drawn by hand;
- frame-sync.png: the layouts and barriers of one frame (`FRAME_SYNC`, which tests/test_porting.py checks
  against the barriers a real frame records);
- descriptors-vs-units.png, tess-domain-origin.png, one-in-flight.png: the three pictures the prose needed;
- architecture.png (docs/architecture.md): the package's stages and their imports, vkd20/report/architecture.py.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from vkd20.report.architecture import architecture

# ---- coordinate spaces ----------------------------------------------------------------------------------

# An "F" in the plane z = 0, 1 unit tall: which way is up, and which way is right, can be read off it.
GLYPH = np.array([[-0.3, -0.5], [-0.3, 0.5], [0.3, 0.5], [None, None], [-0.3, 0.05], [0.15, 0.05]], dtype=object)


def screen_and_memory(ndc_y: np.ndarray, height: int, api: str) -> tuple[np.ndarray, np.ndarray]:
    """(window y in the API's own convention, read-back row) of points at NDC y.

    Both APIs put NDC y at (y + 1) / 2 * H from their window origin: GL's is the lower left, so its window y
    counts up, and glReadPixels's row 0 is the bottom row; Vulkan's is the upper left, so its y counts down,
    and the copied image's row 0 is the top. Either way the row index is the window y."""
    y = (np.asarray(ndc_y, np.float64) + 1.0) / 2.0 * height
    return y, y


@dataclass(frozen=True)
class Path2:
    name: str
    flip: bool             # the projection's row 1 negated (vkd20's Vulkan matrix)
    api: str               # "gl" or "vulkan": the window convention


PATHS = (Path2("GL (the lab)", False, "gl"), Path2("Vulkan, GL's matrix", False, "vulkan"),
         Path2("Vulkan, vkd20's matrix", True, "vulkan"), Path2("GL twin, vkd20's matrix", True, "gl"))


def _glyph_ndc(flip: bool) -> np.ndarray:
    """The glyph through a view at z = 3 and vkd20's projection (camera.projection_matrix), flipped or not."""
    from vkd20.scene.camera import projection_matrix
    from vkd20.scene.schema import Camera

    p = projection_matrix(Camera(eye=(0.0, 0.0, 3.0)), 1.0)
    if not flip:
        p[1, 1] = -p[1, 1]
    out = []
    for x, y in GLYPH:
        if x is None:
            out.append((np.nan, np.nan))
            continue
        clip = p @ np.array([x, y, -3.0, 1.0])
        out.append((clip[0] / clip[3], clip[1] / clip[3]))
    return np.array(out, np.float64)


def coordinate_spaces(path: Path) -> Path:
    from vkd20.studies.plots import grid, save_figure

    fig, axes = grid(9.0, 9.6, len(PATHS), 3)
    h = 8
    for row, route in zip(axes, PATHS, strict=True):
        ndc = _glyph_ndc(route.flip)
        window_y, rows = screen_and_memory(ndc[:, 1], h, route.api)
        x_win = (ndc[:, 0] + 1.0) / 2.0 * h
        row[0].plot(ndc[:, 0], ndc[:, 1], lw=3)
        row[0].set(xlim=(-1, 1), ylim=(-1, 1), title=f"{route.name}: NDC (y up on the page)")
        row[1].plot(x_win, window_y, lw=3, color="C1")
        row[1].plot(0, 0, "ko", ms=7, clip_on=False)                     # the origin, where its ticks start
        up = route.api == "gl"
        row[1].set(xlim=(0, h), ylim=(0, h) if up else (h, 0),
                   title=f"window / framebuffer: y {'up' if up else 'down'} from the dot")
        # memory: row 0 drawn at the top of the panel, as an image viewer shows the array; the ticks count rows
        row[2].plot(x_win, rows, lw=3, color="C2")
        row[2].set(xlim=(0, h), ylim=(h, 0), title="read-back rows (row 0 at the top)")
        for ax in row:
            ax.set_aspect("equal")
            ax.tick_params(labelsize=6)
            ax.title.set_fontsize(7)
    save_figure(fig, path)
    return path


# ---- the layouts and barriers of one frame -----------------------------------------------------------------

@dataclass(frozen=True)
class Barrier:
    when: str
    obj: str
    old: str | None          # None: a buffer, which has no layout
    new: str | None
    src: tuple[str, str]     # (stage, access)
    dst: tuple[str, str]


# In the order a frame meets them. The upload takes one of two paths: "copied" is the portable one (a staging
# buffer), "in place" lavapipe's (unified memory: a linear image written through a mapping). The render pass
# makes its transitions itself, from each attachment's initialLayout to its subpass layout when it begins (with
# no dependency from VK_SUBPASS_EXTERNAL, the implicit one: after nothing, before the attachment's use) and to
# its finalLayout when it ends (after the colour writes, before the copy: its one explicit dependency).
FRAME_SYNC = (
    Barrier("upload, copied", "texture (staging copy)", "UNDEFINED", "TRANSFER_DST_OPTIMAL", ("TOP_OF_PIPE", "0"),
            ("TRANSFER", "TRANSFER_WRITE")),
    Barrier("upload, copied", "texture (staging copy)", "TRANSFER_DST_OPTIMAL", "SHADER_READ_ONLY_OPTIMAL",
            ("TRANSFER", "TRANSFER_WRITE"), ("ALL_GRAPHICS", "SHADER_READ")),
    Barrier("upload, in place", "texture (in place)", "PREINITIALIZED", "SHADER_READ_ONLY_OPTIMAL",
            ("HOST", "HOST_WRITE"), ("ALL_GRAPHICS", "SHADER_READ")),
    Barrier("render pass begins", "colour / resolve", "UNDEFINED", "COLOR_ATTACHMENT_OPTIMAL", ("TOP_OF_PIPE", "0"),
            ("ALL_COMMANDS", "COLOR_ATTACHMENT_WRITE")),
    Barrier("render pass begins", "depth", "UNDEFINED", "DEPTH_STENCIL_ATTACHMENT_OPTIMAL", ("TOP_OF_PIPE", "0"),
            ("ALL_COMMANDS", "DEPTH_STENCIL_ATTACHMENT_WRITE")),
    Barrier("render pass ends", "colour / resolve", "COLOR_ATTACHMENT_OPTIMAL", "TRANSFER_SRC_OPTIMAL",
            ("COLOR_ATTACHMENT_OUTPUT", "COLOR_ATTACHMENT_WRITE"), ("TRANSFER", "TRANSFER_READ")),
    Barrier("readback", "readback buffer", None, None, ("TRANSFER", "TRANSFER_WRITE"), ("HOST", "HOST_READ")),
)


def _columns() -> list[float]:
    """Each barrier's x: the copied upload's two steps side by side, the in-place one between them on its own
    lane (the other path, not a later step), and the render pass's transitions of one moment in one column."""
    xs, x, last = [], -1.0, None
    for b in FRAME_SYNC:
        if b.when == "upload, in place":
            xs.append(0.5)
            continue
        if b.when != last or b.when == "upload, copied":
            x += 1.0
        xs.append(x)
        last = b.when
    return xs


def frame_sync(path: Path) -> Path:
    from vkd20.studies.plots import grid, save_figure

    fig, ((ax,),) = grid(12.5, 4.8, 1, 1)
    objects = list(dict.fromkeys(b.obj for b in FRAME_SYNC))[::-1]     # the upload's lanes at the top
    xs = _columns()
    for b, x in zip(FRAME_SYNC, xs, strict=True):
        y = objects.index(b.obj)
        ax.annotate("", xy=(x + 0.85, y), xytext=(x + 0.15, y),
                    arrowprops={"arrowstyle": "->", "lw": 2, "color": f"C{y}"})
        ax.text(x + 0.5, y + 0.12, f"{b.old}\n→ {b.new}" if b.old else "(a buffer: no layout)",
                ha="center", va="bottom", fontsize=6)
        implicit = "\n(the implicit dependency)" if b.when == "render pass begins" else ""
        label = f"after {b.src[0]}/{b.src[1]}\nbefore {b.dst[0]}/{b.dst[1]}{implicit}"
        ax.text(x + 0.5, y - 0.4 if implicit else y - 0.3, label, ha="center", fontsize=6, color="0.3")
    heads: dict[str, list[float]] = {}     # each moment's columns; the two upload paths under one head
    for b, x in zip(FRAME_SYNC, xs, strict=True):
        when = "upload: copied, or in place" if b.when.startswith("upload") else b.when
        heads.setdefault(when, []).extend((x, x + 1.0))
    for text, span in heads.items():
        ax.text((min(span) + max(span)) / 2, len(objects) - 0.35, text, ha="center", fontsize=7, weight="bold")
    ax.axhline(len(objects) - 1.5, xmax=2.0 / (xs[-1] + 1), color="0.7", lw=0.8, ls="--")   # between the paths
    ax.text(0.05, len(objects) - 1.5, "or", va="center", fontsize=7, style="italic", color="0.4",
            backgroundcolor="white")
    ax.set(xlim=(0, xs[-1] + 1), ylim=(-0.7, len(objects) - 0.1), yticks=range(len(objects)),
           yticklabels=objects, xticks=[])
    ax.tick_params(labelsize=7)
    ax.set_title("one frame's layout changes and barriers (then the fence, then the host reads)", fontsize=8)
    save_figure(fig, path)
    return path


# ---- descriptor sets and texture units ---------------------------------------------------------------

def _box(ax, x, y, w, h, text, color="0.9"):
    from matplotlib.patches import FancyBboxPatch

    ax.add_patch(FancyBboxPatch((x, y), w, h, boxstyle="round,pad=0.02", fc=color, ec="0.3", lw=0.8))
    ax.text(x + w / 2, y + h / 2, text, ha="center", va="center", fontsize=6.5)


def _arrow(ax, a, b, text=""):
    ax.annotate("", xy=b, xytext=a, arrowprops={"arrowstyle": "->", "lw": 0.9, "color": "0.25"})
    if text:
        ax.text((a[0] + b[0]) / 2, (a[1] + b[1]) / 2 + 0.08, text, ha="center", fontsize=5.5, color="0.2")


def descriptors_vs_units(path: Path) -> Path:
    from vkd20.studies.plots import grid, save_figure

    fig, ((gl, vk),) = grid(10.0, 4.2, 1, 2)
    for i, name in enumerate(("atlas", "room cube", "normal map")):
        _box(gl, 0.0, 2.4 - i * 0.9, 1.2, 0.5, f"texture object\n{name}")
        _box(gl, 2.0, 2.4 - i * 0.9, 1.0, 0.5, f"unit {i + 1}", "0.8")
        _arrow(gl, (1.2, 2.65 - i * 0.9), (2.0, 2.65 - i * 0.9), "glActiveTexture\n+ glBindTexture")
        _arrow(gl, (3.0, 2.65 - i * 0.9), (3.7, 1.75), "")
    _box(gl, 3.7, 1.3, 1.2, 0.9, "program:\nsampler uniforms\nset by glUniform1i", "0.95")
    gl.set_title("GL: global units, chosen at run time", fontsize=8)
    items = ("image view + sampler\n(atlas)", "image view + sampler\n(room cube)", "image view + sampler\n(normal map)")
    for i, name in enumerate(items):
        _box(vk, 0.0, 2.4 - i * 0.9, 1.3, 0.5, name)
        _arrow(vk, (1.3, 2.65 - i * 0.9), (2.0, 1.75), "")
    _box(vk, 2.0, 1.0, 1.3, 1.5, "descriptor set\nbinding 0: uniforms\n1: atlas  2: cube\n3: normal map\n"
                                 "(vkUpdateDescriptorSets)", "0.8")
    _box(vk, 2.0, 0.0, 1.3, 0.6, "set layout\n(bindings, types, stages)", "0.95")
    _box(vk, 3.9, 0.0, 1.1, 0.6, "pipeline layout\n→ pipeline", "0.95")
    _arrow(vk, (3.3, 0.3), (3.9, 0.3), "")
    _arrow(vk, (2.65, 0.6), (2.65, 1.0), "allocated for")
    _box(vk, 3.9, 1.3, 1.1, 0.9, "command buffer:\nvkCmdBind-\nDescriptorSets", "0.95")
    _arrow(vk, (3.3, 1.75), (3.9, 1.75), "")
    vk.set_title("Vulkan: bindings fixed in the shader and the layout, a set bound per draw", fontsize=8)
    for ax in (gl, vk):
        ax.set(xlim=(-0.1, 5.1), ylim=(-0.2, 3.0))
        ax.axis("off")
    save_figure(fig, path)
    return path


# ---- the tessellation domain's origin ---------------------------------------------------------------

def tess_domain_origin(path: Path) -> Path:
    from vkd20.studies.plots import grid, save_figure

    fig, (axes,) = grid(8.0, 3.6, 1, 2)
    # gl_TessCoord (u, v, w) corners of the triangle domain; GL's origin lower left, Vulkan's upper left:
    # the same corners land mirrored in y, so the emitted triangles' winding reverses.
    for ax, (name, sign, winding) in zip(axes, (("GL: origin lower left, the lab's `ccw`", 1.0, "ccw"),
                                               ("Vulkan: origin upper left, vkd20's `cw`", -1.0, "cw")),
                                         strict=True):
        corners = {"u = 1": (1.0, 0.0), "v = 1": (0.0, 1.0), "w = 1": (0.0, 0.0)}
        pts = {k: (x, sign * y) for k, (x, y) in corners.items()}
        tri = [pts["u = 1"], pts["v = 1"], pts["w = 1"], pts["u = 1"]]
        ax.plot(*zip(*tri, strict=True), lw=2)
        for k, (x, y) in pts.items():
            ax.text(x + 0.04, y + 0.04 * sign, k, fontsize=8)
        for a, b in (("u = 1", "v = 1"), ("v = 1", "w = 1"), ("w = 1", "u = 1")):    # the corners' order
            (ax0, ay0), (bx0, by0) = pts[a], pts[b]
            ax.annotate("", xy=(ax0 + 0.6 * (bx0 - ax0), ay0 + 0.6 * (by0 - ay0)),
                        xytext=(ax0 + 0.4 * (bx0 - ax0), ay0 + 0.4 * (by0 - ay0)),
                        arrowprops={"arrowstyle": "-|>", "lw": 1.5, "color": "C3"})
        ax.text(0.3, 0.3 * sign, f"u → v → w on the screen:\n{'counter-clockwise' if sign > 0 else 'clockwise'}"
                f"\n(`{winding}`)", fontsize=7, ha="center")
        ax.set(xlim=(-0.2, 1.3), ylim=(-0.2, 1.2) if sign > 0 else (-1.2, 0.2))
        ax.set_aspect("equal")
        ax.set_title(name, fontsize=8)
        ax.tick_params(labelsize=6)
    save_figure(fig, path)
    return path


# ---- one frame in flight -------------------------------------------------------------------------------

def one_in_flight(path: Path, frames: int = 4) -> Path:
    """vkd20/frame/inflight.py's loop: prepare k+1 on the CPU while the GPU draws k, then finish k and hand it out."""
    from vkd20.studies.plots import grid, save_figure

    fig, ((ax,),) = grid(10.0, 2.4, 1, 1)
    prep, start, gpu, finish, write = 1.0, 0.2, 2.0, 0.3, 0.8
    t = gpu_end = 0.0
    for k in range(frames):
        ax.barh(1, prep, left=t, color="C0", edgecolor="k")
        ax.text(t + prep / 2, 1, f"prepare {k}", ha="center", va="center", fontsize=6)
        if k > 0:
            t_wait = max(t + prep, gpu_end)
            ax.barh(1, t_wait - (t + prep), left=t + prep, color="0.85", edgecolor="k")
            ax.barh(1, finish, left=t_wait, color="C3", edgecolor="k")
            ax.text(t_wait + finish / 2, 1.48, f"finish {k - 1}", ha="center", fontsize=5.5)
            t = t_wait + finish
        else:
            t += prep
        ax.barh(1, start, left=t, color="C2", edgecolor="k")
        gpu_start = t + start
        ax.barh(0, gpu, left=gpu_start, color="C1", edgecolor="k")
        ax.text(gpu_start + gpu / 2, 0, f"frame {k}", ha="center", va="center", fontsize=6)
        gpu_end = gpu_start + gpu
        t += start
        if k > 0:
            ax.barh(1, write, left=t, color="C4", edgecolor="k")
            ax.text(t + write / 2, 1, f"write {k - 1}", ha="center", va="center", fontsize=6)
            t += write
    ax.set(yticks=[0, 1], yticklabels=["GPU (lavapipe's queue)", "CPU (Python)"], xticks=[], ylim=(-0.6, 1.75))
    ax.tick_params(labelsize=7)
    ax.set_title("one frame in flight: blue prepare, green submit, grey wait on the fence, red finish "
                 "(read back), purple encode and write", fontsize=7)
    save_figure(fig, path)
    return path


DIAGRAMS = {"coordinate-spaces.png": coordinate_spaces, "frame-sync.png": frame_sync,
            "descriptors-vs-units.png": descriptors_vs_units, "tess-domain-origin.png": tess_domain_origin,
            "one-in-flight.png": one_in_flight, "architecture.png": architecture}


def make_diagrams(out: Path) -> list[Path]:
    return [make(out / name) for name, make in DIAGRAMS.items()]

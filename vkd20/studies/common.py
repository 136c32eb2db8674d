"""What every study measures with: the converged reference, downsampling, FLIP and PSNR, the timing loop
(GPU timestamps and whole calls, medians after warm-up), CSV and markdown tables, progress, and the run's
settings (`StudyRun`: output folder, size, repeats, the shared Renderer) that `bench` hands each study."""

from __future__ import annotations

import contextlib
import csv
import io
import math
import statistics
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from vkd20 import limits
from vkd20.atomic import atomic_write_text
from vkd20.colour import srgb_encode
from vkd20.progress import iterate
from vkd20.scene.schema import with_overrides

# The reference: the converged surface (docs/tessellation.md shows it is: its FLIP to a finer setting is
# 0.0003, a hundredth of the lab's method's error), rendered at twice the size and averaged down.
# (The relief of the base scene, whichever technique draws it, replaced by displacement: converged().)
HIGHEST = (("displacement.levels", "adaptive"), ("displacement.subdivide", 16),
           ("displacement.pixels_per_segment", 1.0), ("displacement.normals", "pixel"),
           ("displacement.patches_per_draw", 64), ("sampler.filter", "linear"), ("sampler.mipmap", "linear"),
           ("sampler.anisotropy", 16), ("samples", 4))
# The lab's method, for the knobs that only exist there (inner, outer, spacing).
LAB = (("displacement.levels", "fixed"), ("displacement.subdivide", 1), ("displacement.normals", "vertex"),
       ("displacement.patches_per_draw", 1))
# The relief techniques against the same truth (the lab's question: when is displacement better than
# normal mapping?). Each keeps the scene's texture and environment.
RELIEF = (("flat (no relief)", (("effects", ["texture", "envmap"]),)),
          ("normal map", (("effects", ["texture", "envmap", "normalmap"]),)),
          ("parallax 8-32", (("effects", ["texture", "envmap", "parallax"]),)),
          ("parallax 16-64", (("effects", ["texture", "envmap", "parallax"]), ("parallax.min_steps", 16),
                              ("parallax.max_steps", 64), ("parallax.refine", 6))),
          ("displacement, lab 64/1", (("effects", ["texture", "envmap", "displacement"]), *LAB)),
          ("displacement (default)", (("effects", ["texture", "envmap", "displacement"]),)),
          ("pixel relief (ray-cast)", (("effects", ["texture", "envmap", "pixelrelief"]),)),
          ("relief mesh (CPU), pixel normals", (("effects", ["texture", "envmap", "meshrelief"]),)),
          ("relief mesh (CPU), vertex normals", (("effects", ["texture", "envmap", "meshrelief"]),
                                                 ("meshrelief.normals", "vertex"))))


@dataclass
class StudyRun:
    """One `bench` invocation's settings, as every study's run() receives them."""

    out: Path
    size: tuple[int, int]
    repeats: int
    warmup: int
    quick: bool
    device: str
    renderer: object                 # the shared vkd20.Renderer (studies that need their own make it)
    scene: str = "tessellated"      # the accuracy study's: displacement's knobs
    knobs: tuple[str, ...] = ()
    levels: tuple[float, ...] = ()

    def header(self, size: tuple[int, int] | None = None) -> str:
        w, h = size or self.size
        return f"Measured on {self.device}, {w}x{h}, {self.repeats} timed frames after {self.warmup} warm-up.\n\n"

    def write(self, name: str, rows: list[dict], columns: list[str], markdown: str | None = None) -> Path:
        """name.csv (and name.md when given) in the output folder, atomically."""
        path = self.out / f"{name}.csv"
        write_csv(rows, path, columns)
        if markdown is not None:
            atomic_write_text(self.out / f"{name}.md", markdown)
        print(path)
        return path


@dataclass
class Timing:
    gpu_ms: list[float] = field(default_factory=list)
    wall_ms: list[float] = field(default_factory=list)        # the whole render() call
    gpu_ms_float: list[float] = field(default_factory=list)   # the same frame on the float path

    def row(self) -> dict[str, float]:
        g = sorted(self.gpu_ms)
        q = statistics.quantiles(g, n=4) if len(g) > 1 else [g[0], g[0], g[0]]
        out = {"gpu_ms_median": statistics.median(g), "gpu_ms_p25": q[0], "gpu_ms_p75": q[2],
               "wall_ms_median": statistics.median(self.wall_ms)}
        if self.gpu_ms_float:
            out["gpu_ms_float_median"] = statistics.median(self.gpu_ms_float)
        return out

    def timed(self, renderer, scene, precision: str = "float"):
        """Render one frame and record its whole-call and GPU time."""
        w0 = time.perf_counter()
        result = renderer.render(scene, precision=precision)
        self.wall_ms.append((time.perf_counter() - w0) * 1e3)
        self.gpu_ms.append(result.sidecar["timings"]["gpu_ms"])
        return result


def measure(renderer, scene, repeats: int, warmup: int, precision: str = "8bit"):
    """Warm up (pipeline compile, uploads), then time `repeats` frames on the 8-bit path users run.
    Returns (Timing, last result)."""
    for _ in range(warmup):
        result = renderer.render(scene, precision=precision)
    t = Timing()
    for _ in range(repeats):
        result = t.timed(renderer, scene, precision)
    return t, result


def progress(items, desc: str):
    return iterate(items, desc, label=lambda item: str(item[0]) if isinstance(item, tuple) else str(item))


def srgb(img: np.ndarray) -> np.ndarray:
    """Linear RGB(A) -> sRGB-encoded RGB, float32 (what FLIP compares)."""
    return srgb_encode(img[..., :3]).astype(np.float32)


def downsample(img: np.ndarray, k: int) -> np.ndarray:
    """The mean of each k x k block (a 2x-supersampled reference to the compared size)."""
    h, w = img.shape[0] // k, img.shape[1] // k
    return img[:h * k, :w * k].reshape(h, k, w, k, -1).mean(axis=(1, 3))


def resize(img: np.ndarray, w: int, h: int) -> np.ndarray:
    from PIL import Image

    return np.stack([np.asarray(Image.fromarray(img[..., c].astype(np.float32), mode="F").resize(
        (w, h), Image.BILINEAR)) for c in range(img.shape[2])], axis=-1)


def supersampled(renderer, scene, size: tuple[int, int], **changes) -> np.ndarray:
    """The scene (with changes) rendered at twice `size` and averaged down to it, sRGB-encoded."""
    big = with_overrides(scene, size=[2 * size[0], 2 * size[1]], **changes)
    return srgb(downsample(renderer.render(big).image, 2))


def depth_reference(renderer, best, size: tuple[int, int]) -> tuple[np.ndarray, np.ndarray]:
    """(depth, covered) of the converged surface at 2x size, averaged down over the covered samples."""
    w, h = size
    d = renderer.render(with_overrides(best, view="depth", samples=1, size=[2 * w, 2 * h])).image
    cover = downsample(d[..., 3:4], 2)[..., 0]
    return downsample(d[..., :1] * d[..., 3:4], 2)[..., 0] / np.maximum(cover, 1e-9), cover > 0.999


def depth_error(renderer, scene, ref_depth, size: tuple[int, int], span: float) -> float:
    """Mean absolute depth error (world units) where both cover the pixel."""
    dimg = renderer.render(with_overrides(scene, view="depth", samples=1)).image
    if tuple(scene.size) != tuple(size):
        dimg = resize(dimg, *size)
    both = ref_depth[1] & (dimg[..., 3] > 0.999)
    return float(np.mean(np.abs(dimg[..., 0] - ref_depth[0])[both]) * span)


RELIEF_EFFECTS = ("displacement", "meshrelief", "parallax", "pixelrelief", "normalmap")


def converged(base):
    """The converged surface of a scene: its relief (whichever technique draws it, or none) as displacement at
    HIGHEST, its other effects as they are."""
    effects = [e for e in base.effects if e not in RELIEF_EFFECTS] + ["displacement"]
    return with_overrides(base, effects=effects, **dict(HIGHEST))


def moves(scene) -> bool:
    """Whether a scene's relief moves what the depth buffer sees (the others' depth is the flat die's)."""
    return scene.has("displacement") or scene.has("meshrelief") or scene.has("pixelrelief")


def reference(renderer, base, size: tuple[int, int]) -> np.ndarray:
    """The converged reference of a scene: converged(base), supersampled (2x2)."""
    return supersampled(renderer, converged(base), size)


def flip_error(reference_srgb: np.ndarray, test_srgb: np.ndarray) -> float:
    import flip_evaluator as flip

    _, mean, _ = flip.evaluate(np.ascontiguousarray(reference_srgb), np.ascontiguousarray(test_srgb), "LDR",
                               applyMagma=False)
    return float(mean)


def psnr(reference_srgb: np.ndarray, test_srgb: np.ndarray) -> float:
    mse = float(np.mean((reference_srgb - test_srgb) ** 2))
    return float("inf") if mse == 0 else 10 * math.log10(1.0 / mse)


@contextlib.contextmanager
def reference_budget(triangles: int = 30_000_000):
    """Raise the frame's triangle budget (vkd20/frame/description.py) while a study renders its converged references."""
    budget = limits.MAX_TESS_TRIANGLES
    limits.MAX_TESS_TRIANGLES = triangles
    try:
        yield
    finally:
        limits.MAX_TESS_TRIANGLES = budget


def write_csv(rows: list[dict], path: Path, columns: list[str]) -> None:
    buf = io.StringIO()
    wr = csv.DictWriter(buf, fieldnames=columns, extrasaction="ignore", lineterminator="\n")
    wr.writeheader()
    for r in rows:
        wr.writerow({k: (f"{v:.6g}" if isinstance(v, float) else v) for k, v in r.items()})
    atomic_write_text(path, buf.getvalue())


def _cell(v) -> str:
    if isinstance(v, bool):
        return "yes" if v else ""
    if isinstance(v, float):
        return f"{float(f'{v:.6g}'):.4g}"      # through the CSV's precision: tables from CSVs read the same
    return str(v)


def markdown_table(rows: list[dict], columns: list[str]) -> str:
    lines = ["| " + " | ".join(columns) + " |", "|" + "---|" * len(columns)]
    lines += ["| " + " | ".join(_cell(r.get(c, "")) for c in columns) + " |" for r in rows]
    return "\n".join(lines) + "\n"


def write_indexed_obj(path: Path, mesh, normals: bool = False, number: str = "%.9g",
                      decimals: int | None = None) -> int:
    """An indexed OBJ (shared v, vt and, with normals, vn) of a mesh, as modelling tools write them, for the
    loading studies; returns its triangle count. number: the format of each coordinate; decimals: round
    before sharing (points a float64 computation made equal only to that many decimals)."""
    def shared(a):
        return np.unique(a if decimals is None else np.round(a, decimals), axis=0, return_inverse=True)

    (p, ip), (uv, iu) = shared(mesh.positions), shared(mesh.uvs)
    parts = [(f"v {number} {number} {number}\n" * len(p)) % tuple(p.ravel()),
             (f"vt {number} {number}\n" * len(uv)) % tuple(uv.ravel())]
    index = [ip.ravel() + 1, iu.ravel() + 1]
    if normals:
        n, i_n = shared(mesh.normals)
        parts.append((f"vn {number} {number} {number}\n" * len(n)) % tuple(n.ravel()))
        index.append(i_n.ravel() + 1)
    corners = np.stack(index, axis=1).ravel().tolist()
    corner = "/".join(["%d"] * len(index))
    triangles = len(corners) // (3 * len(index))
    parts.append((f"f {corner} {corner} {corner}\n" * triangles) % tuple(corners))
    atomic_write_text(path, "".join(parts))
    return triangles

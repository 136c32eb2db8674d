"""Which patches a frame draws, and through which pipeline: the same lists for Vulkan and GL.

Per frame, from the tessellation prediction that already runs on the CPU (vkd20/relief/adaptive.py):
  invisible -- the TCS would discard it (outside the frustum, or an engraving facing away): not drawn;
  flat      -- the map is zero along all three edges and inside (the patch info's flags all off): at
               levels 1/1 the TES would emit the patch's own triangle, undisplaced, so a plain vertex +
               fragment pipeline draws it instead, at a third of the cost;
  relief    -- everything else: the tessellated pipeline, as before.
Crack-free by construction: a flat patch's edges have their flag off, and a flag is the OR over both
patches sharing the edge, so its relief neighbour tessellates that edge at level 1 too, along the same
straight line between the same two corners, whose displacement is zero.

Both lists index the mesh's unindexed vertex stream (patch k is vertices 3k..3k+2): one index buffer per
frame, relief patches first. Relief draws are split every `patches_per_draw` patches and, on lavapipe,
below its limit of evaluated vertices per draw.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from vkd20.relief.adaptive import flagged_patches

INVISIBLE, FLAT, RELIEF = 0, 1, 2
CLASS_NAMES = ("invisible", "flat", "relief")


@dataclass(frozen=True)
class DrawLists:
    indices: np.ndarray                     # uint32: the relief patches' vertices, then the flat ones'
    relief: tuple[tuple[int, int], ...]     # (first index, index count) per tessellated draw
    flat: tuple[int, int] | None            # (first index, index count) of the plain draw, None if none
    counts: dict[str, dict[str, int]]       # class -> {"patches", "triangles"} drawn (predicted)
    tes_vertices: int = 0                   # evaluated by the relief draws (predicted)
    split: bool = False                     # a draw was split below the per-draw vertex limit

    @property
    def triangles(self) -> int:
        return sum(c["triangles"] for c in self.counts.values())

    @property
    def draw_count(self) -> int:
        return len(self.relief) + (self.flat is not None)

    def describe(self) -> dict[str, dict[str, int]]:
        """The sidecar's tessellation "classes" entry."""
        return {name: dict(c) for name, c in self.counts.items()}


def classify(info: np.ndarray | None, triangles: np.ndarray, hybrid: bool,
             flagged: np.ndarray | None = None) -> np.ndarray:
    """Class per patch. info: the (3F, 4) patch info (edge flags, content) or None (fixed levels: no flags,
    every patch is relief); triangles: predicted per patch, 0 where the TCS discards it; flagged: the
    patches with a flag, if known already (vkd20.relief.adaptive.Flagged.index)."""
    cls = np.full(len(triangles), RELIEF, np.int8)
    if info is None or not hybrid:
        return cls
    if flagged is None:
        flagged = np.flatnonzero(flagged_patches(info))
    cls[:] = FLAT
    cls[flagged] = RELIEF
    cls[triangles == 0] = INVISIBLE
    return cls


def build(cls: np.ndarray, triangles: np.ndarray, tes_vertices: np.ndarray, patches_per_draw: int,
          vertex_cap: int | None) -> DrawLists:
    """The index buffer and draws for one frame. vertex_cap: at most this many evaluated vertices per
    tessellated draw (None: no cap); a patch above it alone is still drawn on its own."""
    relief = np.flatnonzero(cls == RELIEF)
    flat = np.flatnonzero(cls == FLAT)
    patches = np.concatenate([relief, flat]).astype(np.uint32)
    indices = (patches[:, None] * np.uint32(3) + np.arange(3, dtype=np.uint32)).reshape(-1)
    draws, split = _split(tes_vertices[relief], max(1, patches_per_draw), vertex_cap)
    # A flat patch is drawn as its own triangle (at levels 1/1 the tessellator may emit more: fractional
    # even spacing rounds 1 up to 2).
    counts = {"invisible": {"patches": int((cls == INVISIBLE).sum()), "triangles": 0},
              "flat": {"patches": len(flat), "triangles": len(flat)},
              "relief": {"patches": len(relief), "triangles": int(triangles[relief].sum())}}
    return DrawLists(indices, tuple((3 * a, 3 * n) for a, n in draws),
                     (3 * len(relief), 3 * len(flat)) if len(flat) else None, counts,
                     int(tes_vertices[relief].sum()), split)


def _split(verts: np.ndarray, per_draw: int, cap: int | None) -> tuple[list[tuple[int, int]], bool]:
    """(first patch, patch count) per draw over patches with these evaluated vertex counts: at most
    per_draw patches, and at most cap vertices unless one patch alone is above it (one running sum,
    searched per draw)."""
    draws, first, split = [], 0, False
    total = np.cumsum(verts) if cap is not None else None
    while first < len(verts):
        last = min(first + per_draw, len(verts))
        if total is not None:
            before = total[first - 1] if first else 0
            fits = max(1, int(np.searchsorted(total[first:last], before + cap, side="right")))
            split |= fits < last - first
            last = first + fits
        draws.append((first, last - first))
        first = last
    return draws, split

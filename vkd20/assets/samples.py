"""Small procedural models, each made to show one thing about a user's mesh (in the spirit of Khronos's
glTF-Sample-Models test files, which are not vendored: see docs/models.md), used by the tests and the
figures of docs/models.md.

- `sphere`: a UV sphere whose faces meet at a few degrees: smooth normals make it round.
- `mirror_quads` + `dome_normal_map`: two quads, the left one's u mirrored (NormalTangentMirrorTest's
  point: a bump in the normal map must look like the same bump on both halves, so the tangent frame's
  handedness has to follow the UVs).
- `orientation_quad` + `quadrant_texture`: a quad whose texture shows which image corner lands where
  (TextureCoordinateTest's point: glTF's texture origin is the image's top left).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
from PIL import Image

from vkd20.atomic import atomic_write_bytes, png_bytes
from vkd20.model.mesh import Mesh
from vkd20.model.normals import face_normals


def _mesh(p: np.ndarray, uv: np.ndarray, name: str) -> Mesh:
    """Triangles (F, 3, 3) and UVs (F, 3, 2) as a Mesh with flat normals."""
    p = p.reshape(-1, 3)
    return Mesh(p, face_normals(p), uv.reshape(-1, 2), [name] * (len(p) // 3))


def sphere(stacks: int = 24, slices: int = 48, radius: float = 1.0) -> Mesh:
    """A UV sphere (u around, v from the south pole up), counter-clockwise seen from outside; corners at
    the same place have bit-identical positions, so smoothing welds them."""
    theta = np.linspace(0.0, math.pi, stacks + 1)          # from the north pole
    phi = np.linspace(0.0, 2 * math.pi, slices + 1)
    phi[-1] = 0.0                                          # the seam: the same float positions as phi = 0
    T, P = np.meshgrid(theta, phi, indexing="ij")
    pts = radius * np.stack([np.sin(T) * np.sin(P), np.cos(T), np.sin(T) * np.cos(P)], axis=-1)
    pts[0], pts[-1] = [0.0, radius, 0.0], [0.0, -radius, 0.0]
    uv = np.stack(np.meshgrid(np.linspace(0, 1, stacks + 1), np.linspace(0, 1, slices + 1), indexing="ij"),
                  axis=-1)[..., ::-1]
    uv[..., 1] = 1.0 - uv[..., 1]
    tris, tuv = [], []
    for i in range(stacks):
        for j in range(slices):
            a, b, c, d = (i, j), (i + 1, j), (i + 1, j + 1), (i, j + 1)
            for tri in ((a, b, c), (a, c, d)):
                corners = [pts[k] for k in tri]
                if np.linalg.norm(np.cross(corners[1] - corners[0], corners[2] - corners[0])) < 1e-12:
                    continue                               # the poles' collapsed triangles
                tris.append(corners)
                tuv.append([uv[k] for k in tri])
    return _mesh(np.array(tris), np.array(tuv), "sphere")


def mirror_quads() -> Mesh:
    """Two unit quads facing +Z side by side (x in -1..0 and 0..1); the right one maps u = 0..1 left to
    right, the left one u = 1..0 (mirrored); v = 0..1 bottom to top on both."""
    def quad(x0: float, x1: float, u0: float, u1: float):
        p = np.array([[x0, -0.5, 0], [x1, -0.5, 0], [x1, 0.5, 0], [x0, -0.5, 0], [x1, 0.5, 0], [x0, 0.5, 0]], float)
        uv = np.array([[u0, 0], [u1, 0], [u1, 1], [u0, 0], [u1, 1], [u0, 1]], float)
        return p, uv
    (pl, ul), (pr, ur) = quad(-1.0, 0.0, 1.0, 0.0), quad(0.0, 1.0, 0.0, 1.0)
    return _mesh(np.concatenate([pl, pr]).reshape(-1, 3, 3), np.concatenate([ul, ur]).reshape(-1, 3, 2), "quads")


def dome_normal_map(path: Path, n: int = 128) -> Path:
    """An 8-bit tangent-space normal map of one dome in the middle of the image (+x right, +y up in the
    texture, as OpenGL and glTF store them): each texel's normal tilts away from the centre."""
    y, x = np.mgrid[0:n, 0:n]
    dx, dy = (x + 0.5) / n - 0.5, 0.5 - (y + 0.5) / n       # image row 0 is the top: +y up in the texture
    r = np.hypot(dx, dy)
    slope = np.where(r < 0.4, 2.0 * np.maximum(0.0, 1 - r / 0.4), 0.0)
    nrm = np.stack([dx * slope, dy * slope, np.ones_like(dx)], axis=-1)
    nrm /= np.linalg.norm(nrm, axis=-1, keepdims=True)
    atomic_write_bytes(path, png_bytes(np.round((nrm * 0.5 + 0.5) * 255).astype(np.uint8)))
    return path


def orientation_quad() -> Mesh:
    """A unit quad facing +Z whose UVs cover the whole texture: (0, 0) at its bottom left (ours, v up)."""
    p = np.array([[-1, -1, 0], [1, -1, 0], [1, 1, 0], [-1, -1, 0], [1, 1, 0], [-1, 1, 0]], float)
    uv = np.array([[0, 0], [1, 0], [1, 1], [0, 0], [1, 1], [0, 1]], float)
    return _mesh(p.reshape(-1, 3, 3), uv.reshape(-1, 3, 2), "quad")


QUADRANTS = {"top left": (230, 40, 40), "top right": (40, 200, 40), "bottom left": (40, 60, 230),
             "bottom right": (240, 220, 40)}


def quadrant_texture(path: Path, n: int = 64) -> Path:
    """Four colours, one per image quadrant (QUADRANTS), row 0 at the top as images are stored."""
    img = np.zeros((n, n, 3), np.uint8)
    h = n // 2
    img[:h, :h], img[:h, h:] = QUADRANTS["top left"], QUADRANTS["top right"]
    img[h:, :h], img[h:, h:] = QUADRANTS["bottom left"], QUADRANTS["bottom right"]
    Image.fromarray(img).save(path)
    return path

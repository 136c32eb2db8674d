"""Model, view and projection matrices for Vulkan's clip space (y down, depth 0..1).

Matrices are numpy float64, row-major, for column vectors: clip = P @ V @ M @ [x, y, z, 1].

Depth (camera.depth): "reversed" maps the near plane to 1 and the far plane (or infinity) to 0, "standard"
the near plane to 0 and the far one to 1. A float32 depth buffer holds numbers near 0 far more finely
than numbers near 1; standard depth spends that fine end on the near plane, where 1/z already changes
fastest, and leaves the far end a few thousand steps. Reversed, the two non-uniformities cancel: the
relative depth resolution is about 2^-23 at every distance (Reed, "Depth Precision Visualized", 2015), so
far/near of 1e12 or an infinite far plane still tells close surfaces apart. docs/porting.md has the figure.
"""

from __future__ import annotations

import math

import numpy as np
from pyglm import glm

from vkd20.scene.schema import Camera


def _to_numpy(m: glm.mat4) -> np.ndarray:
    # pyglm stores columns, but its buffer protocol hands numpy the matrix in row-major order.
    return np.array(m, dtype=np.float64)


def effective_up(cam: Camera) -> tuple[tuple[float, float, float], bool]:
    """(the up vector the view uses, whether it replaced camera.up). An up parallel to the viewing direction
    (a top-down or bottom-up view with the usual +Y up) defines no roll; the fallback is the limit of an
    orbit at azimuth 0: screen up towards -Z looking down, towards +Z looking up, +Y for any other view."""
    # Plain floats: three 3-vectors, every frame (numpy's per-call cost is most of this at that size).
    d = [float(e) - float(t) for e, t in zip(cam.eye, cam.target, strict=True)]
    u = [float(c) for c in cam.up]
    cross = (d[1] * u[2] - d[2] * u[1], d[2] * u[0] - d[0] * u[2], d[0] * u[1] - d[1] * u[0])
    norm_d = math.hypot(*d)
    if math.hypot(*cross) >= 1e-9 * norm_d * math.hypot(*u):
        return tuple(cam.up), False
    vertical = abs(d[1]) >= 0.5 * norm_d
    fallback = ((0.0, 0.0, -1.0) if d[1] > 0 else (0.0, 0.0, 1.0)) if vertical else (0.0, 1.0, 0.0)
    return fallback, True


def view_matrix(cam: Camera) -> np.ndarray:
    up, _ = effective_up(cam)
    return _to_numpy(glm.lookAtRH(glm.dvec3(*cam.eye), glm.dvec3(*cam.target), glm.dvec3(*up)))


def projection_matrix(cam: Camera, aspect: float) -> np.ndarray:
    """Right-handed perspective to Vulkan's clip space: depth 0..1 (GL's -1..1 would waste half of it),
    reversed or standard, with a finite or infinite far plane; y flipped for Vulkan's y-down clip space.
    An orthographic camera: x and y scaled by 1 / (ymag aspect) and 1 / ymag, w = 1, depth linear."""
    if cam.projection == "orthographic":
        return _orthographic(cam, aspect)
    f = 1.0 / math.tan(math.radians(cam.fov_y) / 2)
    n, r = cam.near, cam.near / cam.far          # r = 0 for an infinite far plane; no n * far to overflow
    p = np.zeros((4, 4))
    p[0, 0], p[1, 1], p[3, 2] = f / aspect, -f, -1.0      # -f: the flip that keeps the image upright
    if cam.depth == "reversed":        # depth = n (far - d) / (d (far - n)) at distance d: n / d for far = inf
        p[2, 2], p[2, 3] = r / (1 - r), n / (1 - r)
    else:                              # glm's perspectiveRH_ZO: depth = far (d - n) / (d (far - n))
        p[2, 2], p[2, 3] = -1 / (1 - r), -n / (1 - r)
    return p


def _orthographic(cam: Camera, aspect: float) -> np.ndarray:
    """glm's orthoRH_ZO with y flipped, or with depth reversed: (far - d) / (far - n) at distance d."""
    n, f = cam.near, cam.far
    p = np.zeros((4, 4))
    p[0, 0], p[1, 1], p[3, 3] = 1 / (cam.ymag * aspect), -1 / cam.ymag, 1.0
    if cam.depth == "reversed":        # view z = -d
        p[2, 2], p[2, 3] = 1 / (f - n), f / (f - n)
    else:
        p[2, 2], p[2, 3] = -1 / (f - n), -n / (f - n)
    return p


def depth_of(cam: Camera, distance) -> np.ndarray:
    """The depth-buffer value (float64) of a point `distance` in front of the camera."""
    d = np.asarray(distance, np.float64)
    if cam.projection == "orthographic":
        linear = (d - cam.near) / (cam.far - cam.near)
        return 1 - linear if cam.depth == "reversed" else linear
    n, r = cam.near, cam.near / cam.far
    if cam.depth == "reversed":
        return (n / d) * (1 - d / cam.far) / (1 - r)
    return (1 - n / d) / (1 - r)


def orbit_eye(azimuth_deg: float, elevation_deg: float, distance: float) -> tuple[float, float, float]:
    """--camera AZ,EL,DIST: orbit around the origin, +Y up, azimuth 0 looking from +Z."""
    az, el = math.radians(azimuth_deg), math.radians(elevation_deg)
    return (distance * math.cos(el) * math.sin(az), distance * math.sin(el), distance * math.cos(el) * math.cos(az))


def matrices(cam: Camera, width: int, height: int, model: np.ndarray | None = None) -> dict[str, np.ndarray]:
    return {"model": np.eye(4) if model is None else model, "view": view_matrix(cam),
            "projection": projection_matrix(cam, width / height)}

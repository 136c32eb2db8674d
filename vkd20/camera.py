"""Model, view and projection matrices for Vulkan's clip space (y down, depth 0..1).

Matrices are numpy float64, row-major, for column vectors: clip = P @ V @ M @ [x, y, z, 1].
"""

from __future__ import annotations

import math

import numpy as np
from pyglm import glm

from vkd20.scene import Camera


def _to_numpy(m: glm.mat4) -> np.ndarray:
    # pyglm stores columns, but its buffer protocol hands numpy the matrix in row-major order.
    return np.array(m, dtype=np.float64)


def effective_up(cam: Camera) -> tuple[tuple[float, float, float], bool]:
    """(the up vector the view uses, whether it replaced camera.up). An up parallel to the viewing direction
    (a top-down or bottom-up view with the usual +Y up) defines no roll; the fallback is the limit of an
    orbit at azimuth 0: screen up towards -Z looking down, towards +Z looking up, +Y for any other view."""
    d = np.subtract(cam.eye, cam.target, dtype=np.float64)
    up = np.asarray(cam.up, np.float64)
    if np.linalg.norm(np.cross(d, up)) >= 1e-9 * np.linalg.norm(d) * np.linalg.norm(up):
        return tuple(cam.up), False
    vertical = abs(d[1]) >= 0.5 * np.linalg.norm(d)
    fallback = ((0.0, 0.0, -1.0) if d[1] > 0 else (0.0, 0.0, 1.0)) if vertical else (0.0, 1.0, 0.0)
    return fallback, True


def view_matrix(cam: Camera) -> np.ndarray:
    up, _ = effective_up(cam)
    return _to_numpy(glm.lookAtRH(glm.dvec3(*cam.eye), glm.dvec3(*cam.target), glm.dvec3(*up)))


def projection_matrix(cam: Camera, aspect: float) -> np.ndarray:
    # perspectiveRH_ZO maps depth to 0..1 as Vulkan wants; GL's -1..1 would waste half the depth range.
    p = _to_numpy(glm.perspectiveRH_ZO(math.radians(cam.fov_y), aspect, cam.near, cam.far))
    p[1] *= -1.0    # Vulkan clip-space y points down; flipping it keeps the image upright
    return p


def orbit_eye(azimuth_deg: float, elevation_deg: float, distance: float) -> tuple[float, float, float]:
    """--camera AZ,EL,DIST: orbit around the origin, +Y up, azimuth 0 looking from +Z."""
    az, el = math.radians(azimuth_deg), math.radians(elevation_deg)
    return (distance * math.cos(el) * math.sin(az), distance * math.sin(el), distance * math.cos(el) * math.cos(az))


def matrices(cam: Camera, width: int, height: int) -> dict[str, np.ndarray]:
    return {"model": np.eye(4), "view": view_matrix(cam), "projection": projection_matrix(cam, width / height)}

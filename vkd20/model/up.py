"""A file's up axis made the scene's +Y (`[model] up`, `render --up`), before anything frames the model.

Most CAD tools and many OBJ exporters write Z up; glTF and this renderer are Y up. Naming the file's up axis
rotates its mesh (positions about the world origin, normals, tangents, its cameras and lights) by the
rotation that takes that axis to +Y, a proper rotation (determinant +1), so the winding and the tangents'
handedness stay as they were.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from vkd20.model.mesh import Mesh

UP_AXES = ("+Y", "-Y", "+Z", "-Z", "+X", "-X")
# The rotation taking each axis to +Y: about X for +-Z, about Z for +-X, a half turn about X for -Y.
_ROTATIONS = {
    "+Y": np.eye(3),
    "-Y": np.diag([1.0, -1.0, -1.0]),
    "+Z": np.array([[1.0, 0, 0], [0, 0, 1], [0, -1, 0]]),      # (x, y, z) -> (x, z, -y)
    "-Z": np.array([[1.0, 0, 0], [0, 0, -1], [0, 1, 0]]),      # (x, y, z) -> (x, -z, y)
    "+X": np.array([[0, 1.0, 0], [-1, 0, 0], [0, 0, 1]]),      # (x, y, z) -> (y, -x, z)
    "-X": np.array([[0, -1.0, 0], [1, 0, 0], [0, 0, 1]]),      # (x, y, z) -> (-y, x, z)
}


def up_rotation(up: str) -> np.ndarray:
    """The 3x3 rotation taking the axis `up` to +Y."""
    return _ROTATIONS[up]


def made_y_up(mesh: Mesh, up: str) -> Mesh:
    """The mesh as seen with its `up` axis as +Y (the same mesh for "+Y")."""
    if up == "+Y":
        return mesh
    r = up_rotation(up)
    turn = lambda v: None if v is None else tuple(float(x) for x in r @ np.asarray(v, np.float64))  # noqa: E731
    out = dataclasses.replace(mesh, positions=mesh.positions @ r.T, normals=mesh.normals @ r.T,
                              origin=r @ np.asarray(mesh.origin, np.float64))
    if mesh._tangents is not None:
        out._tangents = np.concatenate([mesh._tangents[:, :3] @ r.T, mesh._tangents[:, 3:]], axis=1)
    if mesh.jacobian is not None:
        j = mesh.jacobian.reshape(-1, 2, 4)
        out.jacobian = np.concatenate([j[..., :3] @ r.T, j[..., 3:]], axis=-1).reshape(-1, 8)
    out.cameras = [{**c, **{k: turn(c[k]) for k in ("eye", "target", "up") if k in c}} for c in mesh.cameras]
    out.lights = [{**li, **{k: turn(li[k]) for k in ("position", "direction") if k in li}} for li in mesh.lights]
    return out

"""Many frames of one scene: a turntable around the camera's target, or a path of cameras from a file.

    scenes = turntable(load_scene("full"), 24)             # 24 cameras through 360 degrees
    with Renderer() as r:
        for result in r.render_many(scenes):
            ...

The turntable keeps the scene camera's distance and elevation above the plane normal to its up vector and
turns its azimuth; the path file is TOML:

    frames_between = 8          # optional: frames interpolated (linearly) between consecutive cameras
    [[camera]]
    eye = [3, 1, 2]             # every key of [camera] (eye, target, up, fov_y, near, far, depth); the scene's
    [[camera]]                  # camera gives what a camera leaves out
    eye = [0, 1, 3.5]
"""

from __future__ import annotations

import math
import tomllib
from pathlib import Path

import numpy as np

from vkd20.errors import UserError, show
from vkd20.scene.schema import Scene, with_overrides

MAX_FRAMES = 3600          # two minutes at 30 fps: a bounded run and a bounded sidecar
CAMERA_KEYS = ("eye", "target", "up", "fov_y", "near", "far", "depth")


def check_frames(n: int, what: str = "--turntable") -> int:
    if isinstance(n, bool) or not isinstance(n, int) or not 1 <= n <= MAX_FRAMES:
        raise UserError(f"{what}: the number of frames must be an integer from 1 to {MAX_FRAMES}, got {show(n)}")
    return n


def turntable(scene: Scene, n: int) -> list[Scene]:
    """n scenes whose camera orbits the target through 360 degrees (frame 0 is the scene's own camera)."""
    check_frames(n)
    cam = scene.camera
    eye, target = np.asarray(cam.eye, float), np.asarray(cam.target, float)
    up = np.asarray(cam.up, float)
    up /= np.linalg.norm(up)
    offset = eye - target
    out = []
    for i in range(n):
        a = 2.0 * math.pi * i / n
        # Rodrigues' rotation of the eye's offset about the up axis through the target
        rotated = (offset * math.cos(a) + np.cross(up, offset) * math.sin(a)
                   + up * np.dot(up, offset) * (1.0 - math.cos(a)))
        out.append(with_overrides(scene, origin="--turntable", camera_eye=tuple((target + rotated).tolist())))
    return out


def camera_path(scene: Scene, path: Path) -> list[Scene]:
    """The scenes of a camera path file (see the module docstring); errors name the file and the key."""
    try:
        data = tomllib.loads(Path(path).read_text())
    except FileNotFoundError:
        raise UserError(f"--path: no such file {path}") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise UserError(f"--path: cannot read {path}: {exc}") from None
    except tomllib.TOMLDecodeError as exc:
        raise UserError(f"--path: {path} is not valid TOML: {exc}") from None
    unknown = sorted(set(data) - {"camera", "frames_between"})
    if unknown:
        raise UserError(f"--path: {path}: unknown key {unknown[0]!r} (known: camera, frames_between)")
    cams = data.get("camera")
    if not isinstance(cams, list) or not cams or not all(isinstance(c, dict) for c in cams):
        raise UserError(f"--path: {path} needs at least one [[camera]] table")
    between = data.get("frames_between", 0)
    if isinstance(between, bool) or not isinstance(between, int) or not 0 <= between <= MAX_FRAMES:
        raise UserError(f"--path: {path}: frames_between must be an integer from 0 to {MAX_FRAMES}, "
                        f"got {show(between)}")
    keys = []
    for i, c in enumerate(cams):
        bad = sorted(set(c) - set(CAMERA_KEYS))
        if bad:
            raise UserError(f"--path: {path}: camera[{i}].{bad[0]} is not a camera key ({', '.join(CAMERA_KEYS)})")
        # each camera through the scene's own checks, so a bad value is named as camera[i].key
        with_overrides(scene, origin=f"--path {path}: camera[{i}]", camera=c)
        keys.append(c)
    frames = _interpolated(scene, keys, between)
    check_frames(len(frames), f"--path {path}")
    return [with_overrides(scene, origin=f"--path {path}", camera=c) for c in frames]


def _interpolated(scene: Scene, cams: list[dict], between: int) -> list[dict]:
    """Every camera, with `between` cameras linearly interpolated between neighbours (numeric keys only)."""
    base = {k: getattr(scene.camera, k) for k in CAMERA_KEYS}
    full = [{**base, **c} for c in cams]
    out = []
    for a, b in zip(full, full[1:], strict=False):
        for j in range(between + 1):
            t = j / (between + 1)
            out.append({k: _lerp(a[k], b[k], t) for k in CAMERA_KEYS})
    out.append(full[-1])
    return out


def _lerp(a, b, t: float):
    if isinstance(a, list | tuple):
        return [_lerp(x, y, t) for x, y in zip(a, b, strict=True)]
    if isinstance(a, str) or a == b:       # camera.depth, or an infinite far plane on both sides (inf - inf)
        return a
    if math.isinf(a) or math.isinf(b):     # from or to an infinite far plane: infinite until the end
        return b if t == 1 else math.inf
    return a + (b - a) * t

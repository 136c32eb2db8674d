"""glTF node animations: a channel's translation, rotation or scale sampled at a time, as the glTF 2.0
specification's "Animations" section and its Appendix C (interpolation) define them.

- STEP: the value of the last key at or before t.
- LINEAR: lerp between the two keys around t; a rotation by slerp along the shorter arc (quaternions q and
  -q are one rotation), normalised.
- CUBICSPLINE: each key has (in-tangent, value, out-tangent); between keys k and k+1, with td = t(k+1) - t(k)
  and s = (t - t(k)) / td, the Hermite curve p(s) = (2s^3 - 3s^2 + 1) v(k) + td (s^3 - 2s^2 + s) b(k)
  + (-2s^3 + 3s^2) v(k+1) + td (s^3 - s^2) a(k+1), a rotation normalised after.

Before the first key a channel holds its first value, after the last its last (the specification leaves
the rest to the player; this one does not loop). `pose()` gives every animated node's local (T, R, S).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from vkd20.errors import UserError

PATHS = ("translation", "rotation", "scale")


@dataclass(frozen=True)
class Channel:
    node: int
    path: str                     # translation | rotation | scale
    interpolation: str            # LINEAR | STEP | CUBICSPLINE
    times: np.ndarray             # (K,) seconds, increasing
    values: np.ndarray            # (K, 3|4), or (K, 3, 3|4) for CUBICSPLINE (in-tangent, value, out-tangent)


def sample(channel: Channel, t: float) -> np.ndarray:
    """The channel's value at time t (seconds)."""
    times, values = channel.times, channel.values
    cubic = channel.interpolation == "CUBICSPLINE"
    if t <= times[0] or len(times) == 1:
        v = values[0][1] if cubic else values[0]
        return _finish(channel, v)
    if t >= times[-1]:
        v = values[-1][1] if cubic else values[-1]
        return _finish(channel, v)
    k = int(np.searchsorted(times, t, side="right")) - 1
    td = float(times[k + 1] - times[k])
    s = (t - float(times[k])) / td
    if channel.interpolation == "STEP":
        return _finish(channel, values[k])
    if cubic:
        v0, b0 = values[k][1], values[k][2]
        v1, a1 = values[k + 1][1], values[k + 1][0]
        s2, s3 = s * s, s * s * s
        v = ((2 * s3 - 3 * s2 + 1) * v0 + td * (s3 - 2 * s2 + s) * b0 + (-2 * s3 + 3 * s2) * v1
             + td * (s3 - s2) * a1)
        return _finish(channel, v)
    if channel.path == "rotation":
        return slerp(values[k], values[k + 1], s)
    return (1 - s) * values[k] + s * values[k + 1]


def _finish(channel: Channel, v: np.ndarray) -> np.ndarray:
    v = np.asarray(v, np.float64)
    return v / np.linalg.norm(v) if channel.path == "rotation" else v


def slerp(q0: np.ndarray, q1: np.ndarray, s: float) -> np.ndarray:
    """Unit quaternions (x, y, z, w) interpolated along the shorter great arc."""
    q0, q1 = np.asarray(q0, np.float64), np.asarray(q1, np.float64)
    d = float(np.dot(q0, q1))
    if d < 0:
        q1, d = -q1, -d
    if d > 0.9995:                              # nearly equal: lerp (slerp's limit), normalised
        q = q0 + s * (q1 - q0)
        return q / np.linalg.norm(q)
    theta = np.arccos(min(d, 1.0))
    q = (np.sin((1 - s) * theta) * q0 + np.sin(s * theta) * q1) / np.sin(theta)
    return q / np.linalg.norm(q)


def channels(g, reader, index: int) -> list[Channel]:
    """Animation `index` of a checked document (vkd20/model/gltf/references.py: indices, types and paths) as
    Channels (weights channels, the morph targets', left out: morph targets are not drawn). What needs the
    accessors' data is checked here, each failure naming the sampler's JSON pointer."""
    anim = g.animations[index]
    out = []
    for ch in anim.channels:
        if ch.target is None or ch.target.node is None or ch.target.path not in PATHS:
            continue
        smp = anim.samplers[ch.sampler]
        where = f"{reader.path}: /animations/{index}/samplers/{ch.sampler}"
        times = reader.accessor(smp.input)[:, 0]
        values = reader.accessor(smp.output)
        interp = smp.interpolation or "LINEAR"
        if interp == "CUBICSPLINE":
            if len(values) != 3 * len(times):
                raise UserError(f"{where}: a CUBICSPLINE sampler needs 3 values per key ({len(values)} for "
                                f"{len(times)} keys)")
            values = values.reshape(len(times), 3, -1)
        elif len(values) != len(times):
            raise UserError(f"{where}: {len(values)} values for {len(times)} keys")
        if len(times) == 0 or np.any(np.diff(times) <= 0):
            raise UserError(f"{where}/input: the key times do not increase")
        out.append(Channel(int(ch.target.node), ch.target.path, interp, times, values))
    return out


ALL = "all"     # every animation of the file at once, as viewers play them (BoxAnimated needs both of its)


def selected(g, wanted: str | int, path) -> list[int]:
    """The animations `wanted` names: "all" (unless one is named so) every one, else the one find() finds."""
    anims = g.animations or []
    names = [a.name or f"animation {i}" for i, a in enumerate(anims)]
    if wanted == ALL and ALL not in names:
        if not anims:
            raise UserError(f"animation.name: {path} has no animations to play")
        return list(range(len(anims)))
    return [find(g, wanted, path)]


def find(g, wanted: str | int, path) -> int:
    """The index of the animation named `wanted` (or with that index); a one-line error naming those there are."""
    anims = g.animations or []
    names = [a.name or f"animation {i}" for i, a in enumerate(anims)]
    if isinstance(wanted, int) or (isinstance(wanted, str) and wanted.isdigit()):
        k = int(wanted)
        if k < len(anims):
            return k
    elif wanted in names:
        return names.index(wanted)
    has = f"its {len(names)}: {', '.join(map(repr, names))}" if names else "it has none"
    raise UserError(f"animation.name: {path} has no animation {wanted!r} ({has})")


def pose(chs: list[Channel], t: float) -> dict[int, dict[str, np.ndarray]]:
    """node -> {path: value} at time t."""
    out: dict[int, dict[str, np.ndarray]] = {}
    for ch in chs:
        out.setdefault(ch.node, {})[ch.path] = sample(ch, t)
    return out


def duration(chs: list[Channel]) -> float:
    return max((float(ch.times[-1]) for ch in chs), default=0.0)

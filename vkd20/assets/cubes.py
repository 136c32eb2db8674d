"""Cube-map faces computed per direction, using the Vulkan specification's face-selection table.

Face order (= array layer): +X, -X, +Y, -Y, +Z, -Z, file names posx, negx, posy, negy, posz, negz.
For a direction r the spec picks the major axis and (sc, tc, ma) as in FACE_AXES; then
s = (sc/|ma| + 1)/2, t = (tc/|ma| + 1)/2, with t = 0 the first (top) row of the face image.
"""

from __future__ import annotations

import numpy as np

from vkd20.colour import srgb_encode, to_u8

FACES = ("posx", "negx", "posy", "negy", "posz", "negz")


def face_directions(face: int, size: int, supersample: int = 1) -> np.ndarray:
    """Unnormalised direction through each (sub)texel centre of a face: (size*ss, size*ss, 3)."""
    n = size * supersample
    c = (np.arange(n) + 0.5) / n * 2 - 1
    sc, tc = np.meshgrid(c, c)          # sc varies along columns, tc along rows
    return direction(face, sc, tc)


def direction(face: int, sc: np.ndarray, tc: np.ndarray) -> np.ndarray:
    """Inverse of the face table: the direction whose major axis is `face` with these (sc, tc) in [-1, 1]."""
    sc, tc = np.broadcast_arrays(np.asarray(sc, dtype=np.float64), np.asarray(tc, dtype=np.float64))
    one = np.ones_like(sc)
    d = {
        0: (one, -tc, -sc),
        1: (-one, -tc, sc),
        2: (sc, one, tc),
        3: (sc, -one, -tc),
        4: (sc, -tc, one),
        5: (-sc, -tc, -one),
    }[face]
    return np.stack(d, axis=-1)


def select_face(r: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The spec's table applied to directions (..., 3): (face index, s, t). Ties go x, then y, then z."""
    r = np.asarray(r, dtype=np.float64)
    ax, ay, az = np.abs(r[..., 0]), np.abs(r[..., 1]), np.abs(r[..., 2])
    x, y, z = r[..., 0], r[..., 1], r[..., 2]
    use_x = (ax >= ay) & (ax >= az)
    use_y = ~use_x & (ay >= az)
    face = np.where(use_x, np.where(x >= 0, 0, 1), np.where(use_y, np.where(y >= 0, 2, 3),
                                                           np.where(z >= 0, 4, 5)))
    sc = np.select([face == 0, face == 1, face == 2, face == 3, face == 4], [-z, z, x, x, x], -x)
    tc = np.select([face == 0, face == 1, face == 2, face == 3, face == 4], [-y, -y, z, -z, -y], -y)
    ma = np.select([use_x, use_y], [ax, ay], az)
    return face, 0.5 * (sc / ma + 1), 0.5 * (tc / ma + 1)


# ---- cube-test ----------------------------------------------------------------------------------
TEST_COLORS = {  # sRGB base colours
    "posx": (0.85, 0.10, 0.10), "negx": (0.10, 0.80, 0.80), "posy": (0.15, 0.75, 0.15),
    "negy": (0.80, 0.15, 0.80), "posz": (0.15, 0.25, 0.90), "negz": (0.90, 0.85, 0.10),
}
LABELS = {"posx": "+X", "negx": "-X", "posy": "+Y", "negy": "-Y", "posz": "+Z", "negz": "-Z"}
# A viewer inside the cube looking at each face: (forward, up). Right = forward x up.
VIEWER = {0: ((1, 0, 0), (0, 1, 0)), 1: ((-1, 0, 0), (0, 1, 0)), 2: ((0, 1, 0), (0, 0, 1)),
          3: ((0, -1, 0), (0, 0, -1)), 4: ((0, 0, 1), (0, 1, 0)), 5: ((0, 0, -1), (0, 1, 0))}


def cube_test_faces(size: int = 256) -> dict[str, np.ndarray]:
    from vkd20.assets.glyphs import distance_to_segments, text_segments

    out = {}
    c = (np.arange(size) + 0.5) / size
    s, t = np.meshgrid(c, c)
    px = 1.0 / size
    for i, name in enumerate(FACES):
        img = np.ones((size, size, 3)) * TEST_COLORS[name]
        # Grid every 1/8 of the face in (s, t): dark lines, 1.5 px.
        gs = np.abs(((s * 8 + 0.5) % 1) - 0.5) / 8
        gt = np.abs(((t * 8 + 0.5) % 1) - 0.5) / 8
        grid = np.clip(1.0 - (np.minimum(gs, gt) - 0.75 * px) / px, 0, 1)
        img = img * (1 - 0.7 * grid[..., None])
        # Label in the inside viewer's own frame, so it reads correctly from inside the cube.
        fwd, up = np.array(VIEWER[i][0], float), np.array(VIEWER[i][1], float)
        right = np.cross(fwd, up)
        d = face_directions(i, size)
        xv, yv = d @ right, d @ up          # |d . fwd| = 1 on a face
        segs = text_segments(LABELS[name], 0.5, (0.0, 0.0))
        segs[..., 1] *= -1                  # text_segments is y-down; the viewer frame is y-up
        dist = distance_to_segments(np.stack([xv, yv], axis=-1), segs)
        ink = np.clip(0.5 - (dist - 0.035) / (2 * px), 0, 1)
        outline = np.clip(0.5 - (dist - 0.06) / (2 * px), 0, 1)
        img = img * (1 - outline[..., None]) + 0.0 * outline[..., None]
        img = img * (1 - ink[..., None]) + 1.0 * ink[..., None]
        out[name] = to_u8(img)
    return out


# ---- cube-room ----------------------------------------------------------------------------------
ROOM_MIN = np.array([-2.8, -1.0, -3.5])   # no room corner on a cube seam (|x| != |z|)
ROOM_MAX = np.array([3.4, 2.4, 3.1])
SUN = np.array([0.35, 0.45, -0.82]) / np.linalg.norm([0.35, 0.45, -0.82])


def _hash(i: np.ndarray) -> np.ndarray:
    return (np.sin(i * 12.9898 + 78.233) * 43758.5453) % 1.0


def _sky(d: np.ndarray) -> np.ndarray:
    d = d / np.linalg.norm(d, axis=-1, keepdims=True)
    up = np.clip(d[..., 1:2], 0, 1)
    sky = np.array([0.75, 0.85, 1.0]) * (1 - up) + np.array([0.18, 0.38, 0.85]) * up
    ground = np.array([0.30, 0.35, 0.22])
    col = np.where(d[..., 1:2] > -0.02, sky, ground)
    cosang = np.clip(d @ SUN, -1, 1)
    sun = np.clip((cosang - 0.9990) / 0.0004, 0, 1)[..., None]
    glow = np.power(np.clip(cosang, 0, 1), 64)[..., None] * 0.6
    return col + glow * np.array([1.0, 0.9, 0.6]) + sun * 10.0


def room_radiance(d: np.ndarray) -> np.ndarray:
    """Linear radiance seen from the room's centre (the die) along directions d (..., 3)."""
    with np.errstate(divide="ignore", invalid="ignore"):
        tx = np.where(d[..., 0] > 0, ROOM_MAX[0], ROOM_MIN[0]) / d[..., 0]
        ty = np.where(d[..., 1] > 0, ROOM_MAX[1], ROOM_MIN[1]) / d[..., 1]
        tz = np.where(d[..., 2] > 0, ROOM_MAX[2], ROOM_MIN[2]) / d[..., 2]
    tx, ty, tz = (np.where(np.isfinite(v) & (v > 0), v, np.inf) for v in (tx, ty, tz))
    t = np.minimum(np.minimum(tx, ty), tz)
    p = d * t[..., None]
    x, y, z = p[..., 0], p[..., 1], p[..., 2]
    col = np.zeros(d.shape)

    # Floor: oak planks along x, 0.25 wide, staggered joints, a little grain.
    floor = (ty <= tx) & (ty <= tz) & (d[..., 1] < 0)
    plank = np.floor(z / 0.25)
    offset = _hash(plank) * 2.0
    seg = np.floor((x + offset) / 1.6)
    tone = 0.75 + 0.35 * _hash(plank * 7.0 + seg)
    grain = 0.92 + 0.08 * np.sin((x + offset) * 40.0 + 3.0 * np.sin(z * 9.0 + plank))
    wood = np.array([0.45, 0.25, 0.11])[None, None] * (tone * grain)[..., None]
    joint = ((np.abs(((z / 0.25) % 1) - 0.5) > 0.47) | (np.abs((((x + offset) / 1.6) % 1) - 0.5) > 0.495))
    wood = np.where(joint[..., None], wood * 0.35, wood)
    # Rug: a red and gold rectangle in the middle of the floor.
    rug = (np.abs(x) < 1.4) & (np.abs(z + 0.3) < 1.0)
    border = rug & ~((np.abs(x) < 1.2) & (np.abs(z + 0.3) < 0.8))
    rugcol = np.where(border[..., None], np.array([0.75, 0.55, 0.12]), np.array([0.55, 0.06, 0.08]))
    wood = np.where(rug[..., None], rugcol, wood)
    col = np.where(floor[..., None], wood, col)

    # Ceiling: off-white with a bright square light.
    ceil = (ty <= tx) & (ty <= tz) & (d[..., 1] > 0)
    lamp = (np.abs(x) < 0.6) & (np.abs(z) < 0.6)
    ceilcol = np.where(lamp[..., None], np.array([8.0, 7.6, 6.8]), np.array([0.80, 0.80, 0.78]))
    col = np.where(ceil[..., None], ceilcol, col)

    # Walls: painted, with a dark skirting board.
    wall_x = (tx < ty) & (tx <= tz)
    wall_z = (tz < ty) & (tz < tx)
    paint_pos_x = np.array([0.20, 0.45, 0.50])   # teal
    paint_neg_x = np.array([0.70, 0.45, 0.25])   # terracotta
    paint_z = np.array([0.78, 0.74, 0.62])       # warm white
    wall = np.where((d[..., 0] > 0)[..., None], paint_pos_x, paint_neg_x)
    wall = np.where(wall_z[..., None], paint_z, wall)
    skirting = y < ROOM_MIN[1] + 0.15
    wall = np.where(skirting[..., None], np.array([0.12, 0.10, 0.09]), wall)
    # Window in the -Z wall showing sky and sun; a painting on the +Z wall.
    window = wall_z & (d[..., 2] < 0) & (np.abs(x) < 1.6) & (y > 0.1) & (y < 1.9)
    frame = window & ~((np.abs(x) < 1.5) & (y > 0.2) & (y < 1.8) & (np.abs(x) > 0.04) & (np.abs(y - 1.0) > 0.04))
    painting = wall_z & (d[..., 2] > 0) & (np.abs(x + 0.5) < 1.0) & (np.abs(y - 1.0) < 0.6)
    stripes = np.stack([0.5 + 0.45 * np.sin(x * 6 + 0.0), 0.5 + 0.45 * np.sin(x * 6 + 2.1 + y * 3),
                        0.5 + 0.45 * np.sin(x * 6 + 4.2 - y * 2)], axis=-1)
    wall = np.where(painting[..., None], stripes, wall)
    is_wall = wall_x | wall_z
    col = np.where(is_wall[..., None], wall, col)
    col = np.where(window[..., None], _sky(d), col)
    col = np.where(frame[..., None], np.array([0.9, 0.9, 0.88]), col)
    # Soft light falloff toward the floor corners makes the room read as a room.
    shade = 0.55 + 0.45 * np.clip((y - ROOM_MIN[1]) / (ROOM_MAX[1] - ROOM_MIN[1]), 0, 1)
    shade = np.where(ceil | window, 1.0, shade)
    return col * shade[..., None]


def cube_room_faces(size: int = 512, supersample: int = 2) -> dict[str, np.ndarray]:
    out = {}
    for i, name in enumerate(FACES):
        d = face_directions(i, size, supersample)
        lin = room_radiance(d)
        # Box-filter the supersamples in linear space, then encode.
        lin = np.clip(lin, 0, 1).reshape(size, supersample, size, supersample, 3).mean(axis=(1, 3))
        out[name] = to_u8(srgb_encode(lin))
    return out


# The model scene's environment (data/scenes/model.toml): a neutral photo studio, as model-viewer's and the
# glTF Sample Viewer's "neutral" environments are: grey, brighter above, three white soft boxes (key, fill,
# top) and no colour anywhere, so that a model's own colours are what its surfaces show.
SOFT_BOXES = (  # (centre direction, angular radius in radians, radiance)
    (np.array([-0.55, 0.55, 0.63]), 0.50, 1.0),     # key: in front, up and to the left of the default eye
    (np.array([0.85, 0.25, 0.10]), 0.40, 0.8),      # fill: to the right
    (np.array([0.0, 1.0, 0.0]), 0.55, 1.0),         # top
)


def studio_radiance(d: np.ndarray) -> np.ndarray:
    """Linear grey (R = G = B) radiance along directions d (..., 3): 0.12 below the horizon rising to 0.40
    overhead, and the soft boxes with smooth edges."""
    d = d / np.linalg.norm(d, axis=-1, keepdims=True)
    t = np.clip((d[..., 1] + 0.35) / 1.1, 0, 1)
    value = 0.12 + 0.28 * t * t * (3 - 2 * t)
    for centre, radius, radiance in SOFT_BOXES:
        angle = np.arccos(np.clip(d @ (centre / np.linalg.norm(centre)), -1, 1))
        edge = np.clip((radius - angle) / (0.25 * radius), 0, 1)
        value = np.maximum(value, radiance * edge * edge * (3 - 2 * edge))
    return np.repeat(value[..., None], 3, axis=-1)


def cube_studio_faces(size: int = 256, supersample: int = 2) -> dict[str, np.ndarray]:
    out = {}
    for i, name in enumerate(FACES):
        lin = np.clip(studio_radiance(face_directions(i, size, supersample)), 0, 1)
        out[name] = to_u8(srgb_encode(lin.reshape(size, supersample, size, supersample, 3).mean(axis=(1, 3))))
    return out

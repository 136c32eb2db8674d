"""glTF node animations (vkd20/model/animation.py): the samplers against the specification's formulas written
out here, a file's pose at three times against numpy's transform of its rest pose, and the CLI that plays one."""

from __future__ import annotations

import base64
import json
import math
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from tests.test_cli import assert_one_line_error, run_cli
from vkd20.errors import UserError
from vkd20.model.animation import Channel, sample
from vkd20.model.loaders import read_mesh

MODELS = Path(__file__).parent / "models"


def _quat_z(deg: float) -> np.ndarray:
    h = math.radians(deg) / 2
    return np.array([0.0, 0.0, math.sin(h), math.cos(h)])


@pytest.mark.parametrize("t, want", [(0.5, [0.5, 1.0, 0.0]), (1.25, [1.25, 1.0, 0.0]), (3.0, [2.0, 1.0, 0.0]),
                                     (-1.0, [0.0, 1.0, 0.0])])
def test_linear_translation_is_the_lerp_and_holds_its_ends(t, want):
    ch = Channel(0, "translation", "LINEAR", np.array([0.0, 2.0]), np.array([[0.0, 1.0, 0.0], [2.0, 1.0, 0.0]]))
    np.testing.assert_allclose(sample(ch, t), want, atol=1e-12)


def test_step_holds_the_last_key_at_or_before_t():
    ch = Channel(0, "scale", "STEP", np.array([0.0, 1.0, 2.0]), np.array([[1.0] * 3, [2.0] * 3, [3.0] * 3]))
    for t, want in ((0.0, 1.0), (0.99, 1.0), (1.0, 2.0), (1.5, 2.0), (2.5, 3.0)):
        np.testing.assert_allclose(sample(ch, t), [want] * 3)


@pytest.mark.parametrize("s", [0.25, 0.5, 0.9])
def test_linear_rotation_is_the_slerp_along_the_shorter_arc(s):
    """0 -> 90 degrees about z: at s the rotation of 90 s degrees; the second key given as -q (the same
    rotation) changes nothing."""
    times = np.array([0.0, 1.0])
    for end in (_quat_z(90), -_quat_z(90)):
        ch = Channel(0, "rotation", "LINEAR", times, np.stack([_quat_z(0), end]))
        got = sample(ch, s)
        want = _quat_z(90 * s)
        assert min(np.abs(got - want).max(), np.abs(got + want).max()) < 1e-12


@pytest.mark.parametrize("t", [0.2, 0.5, 0.8])
def test_cubicspline_is_appendix_cs_hermite(t):
    """Keys at 0 and 2 with in/out tangents: p(s) of the specification, written out (td = 2)."""
    v0, b0, a1, v1 = np.array([0.0, 0, 0]), np.array([1.0, 0, -1]), np.array([0.5, 2, 0]), np.array([1.0, 1, 1])
    values = np.stack([np.stack([np.zeros(3), v0, b0]), np.stack([a1, v1, np.zeros(3)])])
    ch = Channel(0, "translation", "CUBICSPLINE", np.array([0.0, 2.0]), values)
    td, s = 2.0, t / 2.0
    want = ((2 * s**3 - 3 * s**2 + 1) * v0 + td * (s**3 - 2 * s**2 + s) * b0 + (-2 * s**3 + 3 * s**2) * v1
            + td * (s**3 - s**2) * a1)
    np.testing.assert_allclose(sample(ch, t), want, atol=1e-12)


def _animated_quad(tmp_path: Path) -> Path:
    """The orientation quad under a node with three channels: translation LINEAR (0, 0, 0) -> (2, 0, 0) over
    2 s, rotation LINEAR 0 -> 90 degrees about z, scale STEP 1 then 2 from 1 s."""
    import pygltflib

    from vkd20.assets import samples
    from vkd20.model.gltf import write_gltf

    path = tmp_path / "slide.gltf"
    write_gltf(samples.orientation_quad(), path)
    g = pygltflib.GLTF2().load(str(path))
    blob = base64.b64decode(g.buffers[0].uri.split(",", 1)[1])

    def accessor(a: np.ndarray, kind: str) -> int:
        nonlocal blob
        raw = a.astype(np.float32).tobytes()
        g.bufferViews.append(pygltflib.BufferView(buffer=0, byteOffset=len(blob), byteLength=len(raw)))
        extra = {"min": [float(a.min())], "max": [float(a.max())]} if kind == "SCALAR" else {}
        g.accessors.append(pygltflib.Accessor(bufferView=len(g.bufferViews) - 1, componentType=5126,
                                              count=len(a), type=kind, **extra))
        blob += raw
        return len(g.accessors) - 1

    t = accessor(np.array([0.0, 2.0]), "SCALAR")
    t3 = accessor(np.array([0.0, 1.0]), "SCALAR")
    samplers = [pygltflib.AnimationSampler(input=t, output=accessor(np.array([[0, 0, 0], [2, 0, 0]]), "VEC3")),
                pygltflib.AnimationSampler(input=t, output=accessor(np.stack([_quat_z(0), _quat_z(90)]), "VEC4")),
                pygltflib.AnimationSampler(input=t3, output=accessor(np.array([[1, 1, 1], [2, 2, 2]]), "VEC3"),
                                           interpolation="STEP")]
    channels = [pygltflib.AnimationChannel(sampler=k, target=pygltflib.AnimationChannelTarget(node=0, path=p))
                for k, p in enumerate(("translation", "rotation", "scale"))]
    g.animations = [pygltflib.Animation(name="slide", samplers=samplers, channels=channels)]
    g.buffers[0].uri = "data:application/octet-stream;base64," + base64.b64encode(blob).decode()
    g.buffers[0].byteLength = len(blob)
    g.save(str(path))
    return path


@pytest.mark.parametrize("t", [0.5, 1.0, 1.5])
def test_a_files_pose_at_a_time_is_its_nodes_animated_transform(tmp_path, t):
    """The posed mesh's world positions are T(t) R(t) S(t) of the rest positions, by name and by index."""
    path = _animated_quad(tmp_path)
    rest = read_mesh(path).world_positions()
    a = math.radians(90 * t / 2)
    rot = np.array([[math.cos(a), -math.sin(a), 0], [math.sin(a), math.cos(a), 0], [0, 0, 1]])
    scale = 2.0 if t >= 1.0 else 1.0
    want = rest * scale @ rot.T + [t, 0.0, 0.0]
    for name in ("slide", "0"):
        np.testing.assert_allclose(read_mesh(path, name, t).world_positions(), want, atol=1e-6)


def test_the_milk_trucks_animation_turns_its_wheels_and_nothing_else():
    """CesiumMilkTruck's one animation rotates its two wheel nodes: posed half-way through, the wheels' vertices
    move and the body's do not."""
    path = MODELS / "CesiumMilkTruck.glb"
    rest, posed = read_mesh(path), read_mesh(path, "0", 0.625)
    a, b = rest.world_positions(), posed.world_positions()
    moved = np.linalg.norm(a - b, axis=1) > 1e-6
    wheels = np.array([n.startswith("Wheels") for n in rest.face_names]).repeat(3)
    assert moved.any() and not moved[~wheels].any() and moved[wheels].mean() > 0.5


def test_an_animation_the_file_does_not_have_or_an_obj_is_a_one_line_error(tmp_path):
    path = _animated_quad(tmp_path)
    with pytest.raises(UserError, match=r"no animation 'walk' \(its 1: 'slide'\)"):
        read_mesh(path, "walk", 0.0)
    from vkd20.model.mesh import d20
    from vkd20.model.obj import write_obj

    write_obj(d20(), tmp_path / "d20.obj")
    with pytest.raises(UserError, match="an OBJ, which has no animations"):
        read_mesh(tmp_path / "d20.obj", "0", 0.0)


def test_render_animate_plays_the_animation_over_a_turntables_frames(tmp_path, capsys):
    """`render MODEL --turntable 3 --animate slide --fps 2`: frame k posed at k / 2 s (the sidecar says so),
    framed in the rest pose (one camera target for every frame); an unknown name is a one-line error."""
    path = _animated_quad(tmp_path)
    out = tmp_path / "frames"
    code, _, err = run_cli(capsys, "render", str(path), "--turntable", "3", "--animate", "slide", "--fps", "2",
                           "--size", "48x48", "-o", f"{out}/")
    assert code == 0, err
    side = json.loads((out / "animation.json").read_text())
    assert [f["animation_time"] for f in side["frames"]] == [0.0, 0.5, 1.0]
    assert side["scene"]["animation"] == {"name": "slide", "time": 0.0, "span": [0.0, 1.0]}   # framed over [0, 1] s
    assert "animation 'slide' at 2 fps" in side["animation"]["cameras"]
    frames = [np.asarray(Image.open(out / f"frame_{k:04d}.png")) for k in range(3)]
    assert np.abs(frames[0].astype(int) - frames[2].astype(int)).max() > 50       # the quad moved
    code, _, err = run_cli(capsys, "render", str(path), "--turntable", "2", "--animate", "walk", "--size", "16x16",
                           "-o", str(tmp_path / "x.webp"))
    assert_one_line_error(code, err, "no animation 'walk'")


def test_animate_without_frames_is_a_one_line_error(tmp_path, capsys):
    path = _animated_quad(tmp_path)
    code, _, err = run_cli(capsys, "render", str(path), "--animate", "slide", "-o", str(tmp_path / "x.png"))
    assert_one_line_error(code, err, "--animate plays an animation over --turntable or --path frames")
    assert not (tmp_path / "x.png").exists()


def _inside(png: Path) -> tuple[bool, float]:
    """(the model lies inside the image, its extent over the shorter side)."""
    a = np.asarray(Image.open(png).convert("RGB")).astype(int)
    m = np.abs(a - a[0, 0]).sum(-1) > 3
    rows, cols = np.flatnonzero(m.any(1)), np.flatnonzero(m.any(0))
    touches = m[0].any() or m[-1].any() or m[:, 0].any() or m[:, -1].any()
    return not touches and len(rows) > 0, max(rows[-1] - rows[0] + 1, cols[-1] - cols[0] + 1) / min(m.shape)


def test_an_animation_run_is_framed_once_over_its_poses(tmp_path, capsys):
    """The slide quad moves 2 units and doubles in size over 2 s. Framed in its rest pose (before), frames
    1-4 of a fixed camera left the image; framed once over the poses the run draws (animation.span, set by
    --animate), every frame lies inside it, with one camera for the run."""
    path = _animated_quad(tmp_path)
    (tmp_path / "cams.toml").write_text('[[camera]]\neye = [0.0, 0.0, 3.8]\n' * 5)
    out = tmp_path / "frames"
    code, _, err = run_cli(capsys, "render", str(path), "--path", str(tmp_path / "cams.toml"), "--animate", "slide",
                           "--fps", "2", "--size", "48x48", "-o", f"{out}/")
    assert code == 0, err
    side = json.loads((out / "animation.json").read_text())
    assert side["scene"]["animation"]["span"] == [0.0, 2.0]
    for k in range(5):
        inside, _ = _inside(out / f"frame_{k:04d}.png")
        assert inside, k


def test_a_posed_still_is_framed_on_its_pose(tmp_path, capsys):
    """animation.time = 2 (the quad 2 units to the right, twice its size): framed on that pose, inside the image
    and 40-95% of its shorter side (framed on the rest pose it left the image)."""
    path = _animated_quad(tmp_path)
    out = tmp_path / "still.png"
    code, _, err = run_cli(capsys, "render", str(path), "--set", "animation.name=slide", "--set", "animation.time=2.0",
                           "--size", "64x64", "-o", str(out))
    assert code == 0, err
    inside, fill = _inside(out)
    assert inside and 0.40 <= fill <= 0.95, fill


def test_all_of_a_files_animations_play_together(tmp_path):
    """BoxAnimated's case: its channels split over two animations. "all" (what --animate plays by default)
    poses the nodes by both; one of them alone moves only its own channels."""
    import pygltflib

    path = _animated_quad(tmp_path)
    g = pygltflib.GLTF2().load(str(path))
    a = g.animations[0]
    g.animations = [pygltflib.Animation(name="move", samplers=a.samplers, channels=[a.channels[0]]),
                    pygltflib.Animation(name="turn", samplers=a.samplers, channels=a.channels[1:])]
    g.save(str(path))
    both = read_mesh(path, "all", 1.5).world_positions()
    move = read_mesh(path, "move", 1.5).world_positions()
    rest = read_mesh(path).world_positions()
    (tmp_path / "whole").mkdir()
    whole = _animated_quad(tmp_path / "whole")          # the same channels as one animation
    np.testing.assert_allclose(both, read_mesh(whole, "slide", 1.5).world_positions(), atol=1e-9)
    np.testing.assert_allclose(move - rest, np.tile([1.5, 0.0, 0.0], (len(rest), 1)), atol=1e-9)

"""Issue 4: tangent frames from UV deltas, including the hard cases (never NaN, never parallel to n)."""

from __future__ import annotations

import numpy as np
import pytest

from vkd20.model.tangents import orthonormal_basis, tangent_frame

REGULAR_P = np.array([[0.0, 0, 0], [1, 0, 0], [0.5, np.sqrt(3) / 2, 0]])
REGULAR_UV = np.array([[0.0, 0], [1, 0], [0.5, np.sqrt(3) / 2]])


def check(t: np.ndarray, w: float, n: np.ndarray) -> None:
    assert np.all(np.isfinite(t)) and w in (1.0, -1.0)
    assert abs(np.linalg.norm(t) - 1) < 1e-5
    assert abs(np.dot(t, n)) < 1e-5
    b = w * np.cross(n, t)
    assert abs(np.linalg.norm(b) - 1) < 1e-5 and abs(np.dot(b, t)) < 1e-5


def geometric_normal(p):
    c = np.cross(p[1] - p[0], p[2] - p[0])
    return c / np.linalg.norm(c)


def test_regular_triangle_gives_u_direction():
    t, w = tangent_frame(REGULAR_P, REGULAR_UV)
    assert np.allclose(t, [1, 0, 0]) and w == 1.0
    check(t, w, np.array([0, 0, 1.0]))


def test_formula_is_the_inverse_jacobian_not_the_labs_erratum():
    # Non-uniform UV scale: t must follow d(position)/du, i.e. e = [t b] [du; dv] solved exactly.
    uv = REGULAR_UV * [3.0, 0.25] + [0.2, 0.7]
    p = REGULAR_P
    t, w = tangent_frame(p, uv)
    (du1, dv1), (du2, dv2) = uv[1] - uv[0], uv[2] - uv[0]
    jac = np.linalg.solve(np.array([[du1, du2], [dv1, dv2]]).T, np.array([p[1] - p[0], p[2] - p[0]]))
    want = jac[0] / np.linalg.norm(jac[0])
    assert np.allclose(t, want) and w == 1.0


def _labs_tangents(p, uv):
    """Eqs. (5)-(7) as the lab writes them: r = 1 / det, then t = (dv2 e1 - dv1 e2) / r."""
    e1, e2 = p[1] - p[0], p[2] - p[0]
    (du1, dv1), (du2, dv2) = uv[1] - uv[0], uv[2] - uv[0]
    r = 1.0 / (du1 * dv2 - dv1 * du2)
    return (dv2 * e1 - dv1 * e2) / r, (du1 * e2 - du2 * e1) / r


@pytest.mark.parametrize("formula", ["ours", "lab"])
def test_the_unnormalised_frame_rebuilds_the_edges_and_the_labs_does_not(formula):
    # [e1 e2] = [t b] [[du1 du2], [dv1 dv2]]: the tangents are the UV Jacobian, lengths included. Only an
    # unnormalised comparison tells the lab's formula (off by det^2) from the right one.
    from vkd20.model.tangents import uv_jacobian

    uv = REGULAR_UV * [3.0, 0.25] + [0.2, 0.7]
    t, b = (uv_jacobian if formula == "ours" else _labs_tangents)(REGULAR_P, uv)
    (du1, dv1), (du2, dv2) = uv[1] - uv[0], uv[2] - uv[0]
    rebuilt = [t * du1 + b * dv1, t * du2 + b * dv2]
    ok = np.allclose(rebuilt, [REGULAR_P[1] - REGULAR_P[0], REGULAR_P[2] - REGULAR_P[0]], atol=1e-12)
    assert ok == (formula == "ours")


def test_mirrored_uvs_have_handedness_minus_one():
    uv = REGULAR_UV * [-1.0, 1.0]
    t, w = tangent_frame(REGULAR_P, uv)
    assert w == -1.0 and np.allclose(t, [-1, 0, 0])
    check(t, w, np.array([0, 0, 1.0]))
    # The frame's bitangent still follows +v.
    assert np.dot(w * np.cross([0, 0, 1.0], t), [0, 1, 0]) > 0.99


@pytest.mark.parametrize("uv", [
    np.zeros((3, 2)),                                       # zero UV area: all corners equal
    np.array([[0.0, 0], [1, 1], [2, 2]]),                   # collinear UVs
    np.array([[0.0, 0], [1, 0], [1 + 1e-12, 1e-12]]),       # sliver
    np.array([[0.3, 0.3], [0.3, 0.3], [0.9, 0.1]]),         # two corners share a UV
])
def test_degenerate_uvs_fall_back_to_a_stable_basis(uv):
    n = geometric_normal(REGULAR_P)
    t, w = tangent_frame(REGULAR_P, uv)
    check(t, w, n)


@pytest.mark.parametrize("scale", [1e-6, 1.0, 1e6])
@pytest.mark.parametrize("uv_scale", [1e-6, 1.0, 1e6])
def test_scale_invariance(scale, uv_scale):
    t, w = tangent_frame(REGULAR_P * scale, REGULAR_UV * uv_scale)
    assert np.allclose(t, [1, 0, 0], atol=1e-6) and w == 1.0


def test_sliver_triangle_in_space_is_still_orthonormal():
    p = np.array([[0.0, 0, 0], [1, 0, 0], [0.5, 1e-9, 0]])
    t, w = tangent_frame(p, REGULAR_UV)
    check(t, w, geometric_normal(p))


@pytest.mark.parametrize("n", [[0, 0, 1.0], [0, 0, -1.0], [1e-9, 0, -1.0], [0, 1e-7, -1.0], [0, 0, 1 - 1e-12],
                               [1.0, 0, 0], [0.6, 0.0, -0.8]])
def test_orthonormal_basis_near_and_at_poles(n):
    n = np.array(n) / np.linalg.norm(n)
    b1, b2 = orthonormal_basis(n)
    m = np.stack([b1, b2, n])
    assert np.all(np.isfinite(m))
    assert np.allclose(m @ m.T, np.eye(3), atol=1e-5)


def test_tangent_parallel_to_the_given_normal_falls_back():
    # The UV-derived tangent is (1, 0, 0); hand in a normal along it (a bad vertex normal).
    t, w = tangent_frame(REGULAR_P, REGULAR_UV, n=np.array([1.0, 0, 0]))
    check(t, w, np.array([1.0, 0, 0]))


def test_d20_frames_are_orthonormal_and_right_handed():
    from vkd20.model.mesh import d20

    m = d20()
    tg = m.tangents()
    for i in range(0, 60, 3):
        check(tg[i, :3], tg[i, 3], m.normals[i])
        assert tg[i, 3] == 1.0


def test_vectorised_frames_equal_the_one_triangle_version():
    """Mesh.tangents uses tangent_frames; it must take the same branch as tangent_frame everywhere."""
    from vkd20.model.tangents import tangent_frames

    rng = np.random.default_rng(7)
    cases = []
    for _ in range(300):
        p, uv = rng.normal(size=(3, 3)), rng.normal(size=(3, 2))
        kind = rng.integers(6)
        if kind == 1:
            uv[2] = uv[0]                                   # zero-area UV triangle
        elif kind == 2:
            uv[2] = uv[0] + 2.5 * (uv[1] - uv[0])           # collinear UVs
        elif kind == 3:
            p *= 1e-6 if rng.integers(2) else 1e6          # tiny and huge dice
        elif kind == 4:
            uv[:, 0] *= -1                                  # mirrored
        elif kind == 5:
            p[2] = p[0] + 1e-9 * rng.normal(size=3)         # sliver
        cases.append((p, uv, geometric_normal(p) if kind != 5 else np.array([0.0, 0.0, -1.0])))
    got = tangent_frames(np.array([c[0] for c in cases]), np.array([c[1] for c in cases]),
                         np.array([c[2] for c in cases]))
    for (p, uv, n), row in zip(cases, got, strict=True):
        t, w = tangent_frame(p, uv, n)
        assert row[3] == w and np.allclose(row[:3], t, atol=1e-12), (p, uv, n)

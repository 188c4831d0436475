"""Dual-quaternion carry of tracked-skin vertices (flesh.carry, Kavan et al. 2007).

Oracles: rigid motions in closed form (Rodrigues), and the property that sets dual
quaternions apart from blending the carried points: halfway between a frame at rest and the
same frame turned by theta about a joint, a point is turned by theta / 2 about that joint,
at its rest distance from it (a blend of the points would bring it cos(theta / 2) as close).
"""

import numpy as np
import oracles
import pytest
from oracles import dq_blend

from flesh.carry import blend_into, frame_motions


def blend(real, dual, frames, weights, x0, n0):
    """The compiled carry of every point: ((M, 3) points, (M, 3) unit normals)."""
    x, n = np.empty_like(x0), np.empty_like(n0)
    blend_into(real, dual, np.ascontiguousarray(frames), np.ascontiguousarray(weights, float),
               np.ascontiguousarray(x0, float), np.ascontiguousarray(n0, float),
               np.arange(len(x0)), x, n)
    return x, n


def _rot(axis, theta):
    a = np.asarray(axis, float) / np.linalg.norm(axis)
    K = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
    return np.eye(3) + np.sin(theta) * K + (1 - np.cos(theta)) * K @ K


@pytest.mark.parametrize("seed", [0, 1])
def test_one_frame_is_its_rigid_motion(seed):
    rng = np.random.default_rng(seed)
    R0, R1 = _rot(rng.normal(size=3), 0.7), _rot(rng.normal(size=3), 2.9)
    p0, p1 = rng.normal(size=3), rng.normal(size=3)
    real, dual = frame_motions(p0[None], R0[None], p1[None], R1[None])
    x0, n0 = rng.normal(size=(5, 3)), rng.normal(size=(5, 3))
    x, n = blend(real, dual, np.zeros((5, 1), np.int64), np.ones((5, 1)), x0, n0)
    R = R1 @ R0.T
    np.testing.assert_allclose(x, (x0 - p0) @ R.T + p1, atol=1e-12)
    n_ref = n0 @ R.T
    np.testing.assert_allclose(n, n_ref / np.linalg.norm(n_ref, axis=1)[:, None], atol=1e-12)


@pytest.mark.parametrize("theta", [0.5, 1.85, 3.0])
def test_halfway_turns_half_about_the_joint(theta):
    c = np.array([0.1, -0.2, 0.3])           # the joint
    axis = np.array([0.0, -1.0, 0.0])
    R = _rot(axis, theta)
    pos0 = np.array([c, c])                  # frame origins at the joint
    mat0 = np.array([np.eye(3), np.eye(3)])
    real, dual = frame_motions(pos0, mat0, np.array([c, c]), np.array([np.eye(3), R]))
    x0 = c + np.array([[0.0, 0.0, -0.05], [0.04, 0.01, 0.0]])
    x, _ = blend(real, dual, np.array([[0, 1], [0, 1]]), np.full((2, 2), 0.5), x0, x0 * 0 + 1)
    np.testing.assert_allclose(x, (x0 - c) @ _rot(axis, theta / 2).T + c, atol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(x - c, axis=1), np.linalg.norm(x0 - c, axis=1),
                               rtol=1e-12)


def test_compiled_blend_equals_the_numpy_oracle():
    """Random frames, up to 3 per point with random weights: the compiled carry equals the
    NumPy dual-quaternion blend (its normals normalised) to 1e-12."""
    rng = np.random.default_rng(3)
    F, M, K = 6, 200, 3
    R0 = np.array([_rot(rng.normal(size=3), rng.uniform(0, 3)) for _ in range(F)])
    R1 = np.array([_rot(rng.normal(size=3), rng.uniform(0, 3)) for _ in range(F)])
    real, dual = frame_motions(rng.normal(size=(F, 3)), R0, rng.normal(size=(F, 3)), R1)
    fr = rng.integers(0, F, size=(M, K))
    w = rng.uniform(0.05, 1, size=(M, K))
    w /= w.sum(axis=1, keepdims=True)
    x0, n0 = rng.normal(size=(M, 3)), rng.normal(size=(M, 3))
    x, n = blend(real, dual, fr, w, x0, n0)
    xr, nr = dq_blend(real, dual, fr, w, x0, n0)
    np.testing.assert_allclose(x, xr, atol=1e-12)
    np.testing.assert_allclose(n, nr / np.linalg.norm(nr, axis=1)[:, None], atol=1e-12)


@pytest.mark.parametrize("seed", [0, 1])
def test_compiled_frame_motions_equal_the_numpy_oracle(seed):
    """The frames' dual quaternions (compiled) against their NumPy form (tests/oracles.py),
    at random rest and current poses, still frames and half turns included: the same to a
    few units in the last place (the oracle's einsum sums its products in another order)."""
    rng = np.random.default_rng(seed)
    F = 400
    R0 = np.array([_rot(rng.normal(size=3), rng.uniform(0, np.pi)) for _ in range(F)])
    R1 = np.array([_rot(rng.normal(size=3), rng.uniform(0, np.pi)) for _ in range(F)])
    R1[:20] = R0[:20]  # still
    R1[20:40] = R0[20:40] @ np.diag([1.0, -1.0, -1.0])  # half turns: a diagonal branch
    p0, p1 = rng.normal(size=(F, 3)), rng.normal(size=(F, 3))
    real, dual = frame_motions(p0, R0, p1, R1)
    real_o, dual_o = oracles.frame_motions(p0, R0, p1, R1)
    np.testing.assert_allclose(real, real_o, rtol=0, atol=4e-16)
    np.testing.assert_allclose(dual, dual_o, rtol=0, atol=4e-15)
    np.testing.assert_allclose(real[:20], np.tile([1.0, 0, 0, 0], (20, 1)), rtol=0, atol=1e-15)


def test_rotation_quaternions_equal_scipys():
    """carry's matrix -> quaternion (NumPy, to keep SciPy's spatial package out of a run's
    start) against ``scipy.spatial.transform`` at random rotations and the 180-degree turns
    about each axis, where the largest diagonal term picks the branch."""
    from scipy.spatial.transform import Rotation

    from flesh.carry import _mat_to_quat

    rng = np.random.default_rng(7)
    q = rng.normal(size=(5000, 4))
    R = Rotation.from_quat(q[:, [1, 2, 3, 0]]).as_matrix()
    R = np.concatenate([R, np.eye(3)[None], np.diag([1.0, -1, -1])[None],
                        np.diag([-1.0, 1, -1])[None], np.diag([-1.0, -1, 1])[None]])
    got = _mat_to_quat(R)
    ref = Rotation.from_matrix(R).as_quat()[:, [3, 0, 1, 2]]
    err = np.minimum(np.abs(got - ref).max(axis=1), np.abs(got + ref).max(axis=1))
    assert err.max() < 1e-12
    assert np.all(got[:, 0] >= 0.0)
    np.testing.assert_allclose(np.linalg.norm(got, axis=1), 1.0, atol=1e-15)


def test_rotation_quaternions_near_half_turns_equal_scipys():
    """Near a half turn (w -> 0) about any axis the branch is a diagonal term's, and
    1 + tr -> 0: carry's quaternions against SciPy's, and back to the same matrices."""
    from scipy.spatial.transform import Rotation

    from flesh.carry import _mat_to_quat

    rng = np.random.default_rng(11)
    axis = rng.normal(size=(3000, 3))
    axis /= np.linalg.norm(axis, axis=1, keepdims=True)
    angle = np.pi - 10.0 ** rng.uniform(-16.0, -1.0, len(axis))
    angle[:500] = np.pi
    R = Rotation.from_rotvec(axis * angle[:, None]).as_matrix()
    got = _mat_to_quat(R)
    ref = Rotation.from_matrix(R).as_quat()[:, [3, 0, 1, 2]]
    err = np.minimum(np.abs(got - ref).max(axis=1), np.abs(got + ref).max(axis=1))
    assert err.max() < 1e-12
    assert np.all(got[:, 0] >= 0.0)
    back = Rotation.from_quat(got[:, [1, 2, 3, 0]]).as_matrix()
    assert np.abs(back - R).max() < 1e-12


def test_rigid_carry_and_binding_equal_numpy_einsum():
    """A vertex riding one frame (the tracked skin without a blend): the compiled carry and
    binding give NumPy's einsum formulas bit for bit, and binding then carrying returns the
    points (to rounding)."""
    from scipy.spatial.transform import Rotation

    from flesh.carry import local_into, rigid_into

    rng = np.random.default_rng(3)
    F, V = 5, 400
    mat = Rotation.random(F, random_state=4).as_matrix()
    pos = rng.normal(size=(F, 3))
    vframe = rng.integers(0, F, V)
    x, n = rng.normal(size=(V, 3)), rng.normal(size=(V, 3))
    loc, nloc = np.empty((V, 3)), np.empty((V, 3))
    local_into(pos, mat, vframe, x, n, loc, nloc)
    M, t = mat[vframe], pos[vframe]
    assert np.array_equal(loc, np.einsum("vji,vj->vi", M, x - t))
    assert np.array_equal(nloc, np.einsum("vji,vj->vi", M, n))
    back, nback = np.empty((V, 3)), np.empty((V, 3))
    rigid_into(pos, mat, vframe, loc, nloc, back, nback)
    assert np.array_equal(back, np.einsum("vij,vj->vi", M, loc) + t)
    assert np.array_equal(nback, np.einsum("vij,vj->vi", M, nloc))
    assert np.abs(back - x).max() < 1e-14 and np.abs(nback - n).max() < 1e-14

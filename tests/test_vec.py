"""flesh.vec against NumPy and MuJoCo: the per-step cross products and quaternion rotations."""

import mujoco
import numpy as np
import pytest

from flesh.vec import cross, rotate


@pytest.mark.parametrize("shapes", [((7, 3), (7, 3)), ((3,), (3,)), ((5, 3), (3,)),
                                    ((3,), (4, 3)), ((2, 6, 3), (6, 3))])
def test_cross_is_numpys_bit_for_bit(shapes):
    rng = np.random.default_rng(len(shapes[0]) + len(shapes[1]))
    a, b = rng.normal(size=shapes[0]), rng.normal(size=shapes[1])
    np.testing.assert_array_equal(cross(a, b), np.cross(a, b))


def test_rotate_is_mujocos_rotation():
    rng = np.random.default_rng(3)
    q = rng.normal(size=(20, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    v = rng.normal(size=(20, 3))
    out = rotate(q, v)
    for qi, vi, oi in zip(q, v, out, strict=True):
        ref = np.zeros(3)
        mujoco.mju_rotVecQuat(ref, vi, qi)
        np.testing.assert_allclose(oi, ref, rtol=0, atol=1e-14)
        np.testing.assert_allclose(rotate(qi, vi), ref, rtol=0, atol=1e-14)  # one row
    # the identity, and a half turn about z
    np.testing.assert_array_equal(rotate(np.array([1.0, 0, 0, 0]), v[0]), v[0])
    np.testing.assert_allclose(rotate(np.array([0.0, 0, 0, 1]), np.array([1.0, 2, 3])),
                               [-1.0, -2, 3], atol=1e-15)

"""MuJoCo as the oracle: forces written through point_forces_to_wrenches + write_xfrc give
the same qacc as mj_applyFT at the same points."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from flesh.coupling import add_side_wrenches, point_forces_to_wrenches, write_xfrc
from flesh.errors import SpecError

QACC_RTOL = 1e-9  # both paths are the same linear algebra; differences are round-off

XML = """
<mujoco>
  <option gravity="0 0 -9.81"/>
  <worldbody>
    <body name="box" pos="0 0 1" euler="10 20 30">
      <freejoint/>
      <geom type="box" size="0.1 0.2 0.05" pos="0.03 0 0" mass="1.3"/>
      <geom type="sphere" size="0.05" pos="0 0.15 0" mass="0.4"/>
    </body>
    <body name="ball" pos="1 0 1">
      <freejoint/>
      <geom type="sphere" size="0.1" mass="0.7" pos="0 0.02 0"/>
    </body>
    <body name="upper" pos="0 1 1">
      <joint name="h0" type="hinge" axis="0 1 0"/>
      <geom type="capsule" fromto="0 0 0 0.4 0 0" size="0.04"/>
      <body name="lower" pos="0.4 0 0">
        <joint name="h1" type="hinge" axis="0 0 1"/>
        <geom type="capsule" fromto="0 0 0 0.3 0.1 0" size="0.03"/>
        <body name="hand" pos="0.3 0.1 0">
          <joint name="h2" type="hinge" axis="1 0 0"/>
          <geom type="box" size="0.05 0.03 0.02" pos="0.05 0 0"/>
        </body>
      </body>
    </body>
  </worldbody>
</mujoco>
"""


@pytest.fixture(scope="module")
def model():
    return mujoco.MjModel.from_xml_string(XML)


def _state(model, seed):
    data = mujoco.MjData(model)
    rng = np.random.default_rng(seed)
    data.qpos[:] = model.qpos0
    data.qpos[[7 + 7, 7 + 8, 7 + 9]] += rng.normal(size=3)  # hinge angles
    data.qvel[:] = rng.normal(size=model.nv)
    mujoco.mj_forward(model, data)
    return data


@pytest.mark.parametrize("seed", [0, 1, 2, 3, 4])
def test_xfrc_matches_mj_applyFT(model, seed):
    rng = np.random.default_rng(1000 + seed)
    data = _state(model, seed)
    k = 6
    body_id = rng.integers(1, model.nbody, size=k)
    body_id[1] = body_id[0]  # at least two forces on one body
    point = data.xpos[body_id] + rng.normal(scale=0.3, size=(k, 3))
    force = rng.normal(scale=5.0, size=(k, 3))

    wrench = point_forces_to_wrenches(data.xipos, body_id, point, force)
    owned = np.arange(1, model.nbody)
    write_xfrc(data, owned, wrench)
    mujoco.mj_forward(model, data)
    qacc_xfrc = data.qacc.copy()
    assert not any(w.number for w in data.warning)

    oracle = _state(model, seed)
    for b, p, f in zip(body_id, point, force, strict=True):
        mujoco.mj_applyFT(model, oracle, f, np.zeros(3), p, int(b), oracle.qfrc_applied)
    mujoco.mj_forward(model, oracle)

    scale = np.max(np.abs(oracle.qacc))
    np.testing.assert_allclose(qacc_xfrc, oracle.qacc, rtol=0, atol=QACC_RTOL * scale)
    # and the forces matter: without them qacc differs by far more than the tolerance
    free = _state(model, seed)
    assert np.max(np.abs(free.qacc - oracle.qacc)) > 1e3 * QACC_RTOL * scale


def test_write_xfrc_clears_owned_rows_and_keeps_others(model):
    data = _state(model, 0)
    data.xfrc_applied[:] = 7.0
    w = np.zeros((model.nbody, 6))
    w[2, 0] = 1.5
    write_xfrc(data, [1, 2], w)
    np.testing.assert_array_equal(data.xfrc_applied[1], np.zeros(6))
    np.testing.assert_array_equal(data.xfrc_applied[2], w[2])
    np.testing.assert_array_equal(data.xfrc_applied[3:], 7.0)
    w[4, 1] = 1.0
    before = data.xfrc_applied.copy()
    with pytest.raises(SpecError, match="does not own"):
        write_xfrc(data, [1, 2], w)
    np.testing.assert_array_equal(data.xfrc_applied, before)  # nothing written
    with pytest.raises(SpecError, match="owned body ids"):
        write_xfrc(data, [1, model.nbody], np.zeros((model.nbody, 6)))


def test_wrench_sum_and_errors():
    rng = np.random.default_rng(5)
    xipos = rng.normal(size=(3, 3))
    p, f = rng.normal(size=(4, 3)), rng.normal(size=(4, 3))
    w = point_forces_to_wrenches(xipos, np.array([1, 1, 2, 1]), p, f)
    np.testing.assert_allclose(w[1, :3], f[[0, 1, 3]].sum(0), atol=1e-14)
    torque = sum(np.cross(p[i] - xipos[1], f[i]) for i in (0, 1, 3))
    np.testing.assert_allclose(w[1, 3:], torque, atol=1e-14)
    np.testing.assert_array_equal(w[0], 0.0)
    with pytest.raises(SpecError, match="body_id"):
        point_forces_to_wrenches(xipos, np.array([3]), p[:1], f[:1])
    with pytest.raises(SpecError, match="shape"):
        point_forces_to_wrenches(xipos, np.array([1]), p[:2], f[:1])


def test_side_wrenches_are_the_checked_sum_of_the_non_world_forces():
    """The engine's per-side accumulation equals ``wrench += point_forces_to_wrenches`` of the
    forces on bodies > 0 (the world takes none), bit for bit, side after side."""
    rng = np.random.default_rng(6)
    xipos = rng.normal(size=(5, 3))
    wrench = rng.normal(size=(5, 6))
    expected = wrench.copy()
    scratch = np.empty_like(wrench)
    for _ in range(3):
        body = rng.integers(0, 5, size=9)
        p, f = rng.normal(size=(9, 3)), rng.normal(size=(9, 3))
        keep = body > 0
        expected += point_forces_to_wrenches(xipos, body[keep], p[keep], f[keep])
        add_side_wrenches(xipos, body, p, f, wrench, scratch)
        np.testing.assert_array_equal(wrench, expected)
    before = wrench.copy()  # a side on the world only adds nothing
    add_side_wrenches(xipos, np.zeros(2, dtype=np.int64), p[:2], f[:2], wrench, scratch)
    np.testing.assert_array_equal(wrench, before)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_body_velocities_match_mj_objectVelocity(model, seed):
    """The vectorised cvel reading gives MuJoCo's own point velocities (oracle: mj_objectVelocity
    of each body at its origin, and mj_objectVelocity of a site-free point via the rigid field)."""
    from flesh.coupling import body_velocities

    data = _state(model, seed)
    mujoco.mj_forward(model, data)
    bodies = np.arange(model.nbody)
    rows = body_velocities(model, data, bodies)
    np.testing.assert_array_equal(body_velocities(model, data, np.array([-1, 1]))[0], 0.0)
    with pytest.raises(SpecError, match="nbody"):
        body_velocities(model, data, np.array([model.nbody]))
    vel6 = np.zeros(6)
    for b in bodies:
        v, w, o = rows[b, 0:3], rows[b, 3:6], rows[b, 6:9]
        # mjOBJ_BODY is the inertial frame (xipos), mjOBJ_XBODY the body frame (xpos)
        for obj, point in ((mujoco.mjtObj.mjOBJ_BODY, data.xipos[b]),
                           (mujoco.mjtObj.mjOBJ_XBODY, data.xpos[b])):
            mujoco.mj_objectVelocity(model, data, obj, int(b), vel6, 0)
            assert np.allclose(w, vel6[0:3], atol=1e-12)
            assert np.allclose(v + np.cross(w, point - o), vel6[3:6], atol=1e-12)

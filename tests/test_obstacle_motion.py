"""The obstacles' poses and velocities flesh reads every step (``coupling.read_obstacles``),
against MuJoCo itself: ``geom_xpos``/``geom_xmat`` and ``mj_objectVelocity`` of each geom
(world frame, at the geom's centre)."""

import math

import mujoco
import numpy as np
import pytest

from flesh import coupling
from flesh.scene import load_scene
from flesh.sim import Simulation


@pytest.fixture(scope="module")
def moving_ball():
    sim = Simulation(load_scene("block"), recorder=None)  # figure 3: a rigid ball falls in
    while not sim.patches:  # the ball presses into the block: a moving obstacle
        sim.step()
    return sim


def test_poses_and_velocities_are_mujocos(moving_ball):
    sim = moving_ball
    m, d = sim.model, sim.data
    obs = coupling.read_obstacles(m, d, sim.obstacle_desc)
    assert len(obs) == len(sim.obstacle_desc.geom_id) >= 1
    moving = 0.0
    for ob, g in zip(obs, sim.obstacle_desc.geom_id, strict=True):
        np.testing.assert_array_equal(ob.pos, d.geom_xpos[g])
        np.testing.assert_array_equal(ob.mat, d.geom_xmat[g].reshape(3, 3))
        res = np.zeros(6)
        mujoco.mj_objectVelocity(m, d, mujoco.mjtObj.mjOBJ_GEOM, int(g), res, 0)
        np.testing.assert_allclose(ob.angvel, res[0:3], rtol=0, atol=1e-12)
        np.testing.assert_allclose(ob.vel, res[3:6], rtol=0, atol=1e-12)
        moving = max(moving, float(np.linalg.norm(res[3:6])))
    assert moving > 0.01  # the check saw a moving obstacle (m/s)


def test_records_are_fresh_arrays_each_step(moving_ball):
    """A record handed out is never written again: the next read gives new arrays."""
    sim = moving_ball
    cache = []
    first = coupling.read_obstacles(sim.model, sim.data, sim.obstacle_desc, cache)
    kept = first[0].pos
    before = kept.copy()
    sim.step()
    again = coupling.read_obstacles(sim.model, sim.data, sim.obstacle_desc, cache)
    assert again is cache and again[0].pos is not kept
    np.testing.assert_array_equal(kept, before)


@pytest.mark.parametrize("which", ["pos", "mat", "vel", "angvel"])
@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
def test_pose_valid_rejects_any_non_finite_entry(which, bad):
    arrays = dict(pos=np.zeros(3), mat=np.eye(3), vel=np.ones(3), angvel=np.ones(3))
    assert coupling.pose_valid(**arrays, bound=10.0)
    a = arrays[which]
    a.reshape(-1)[a.size - 1] = bad
    assert not coupling.pose_valid(**arrays, bound=10.0)


def test_pose_valid_bounds_the_position_only():
    pos, mat, vel = np.array([0.0, 10.0, -10.0]), np.eye(3), np.full(3, 1e30)
    assert coupling.pose_valid(pos, mat, vel, vel, 10.0)
    assert not coupling.pose_valid(np.array([0.0, 0.0, -10.5]), mat, vel, vel, 10.0)

"""The grip scene (models/grip.xml + grip.toml): two fleshy finger pads pinch a rigid
capsule and lift it against gravity by Coulomb friction alone (issue 9).

Oracles: the capsule's height against its start (lifted), its height relative to the hand
over a 1 s hold (no slip), and the Coulomb bound: the friction carrying the capsule within
mu times the normal force, at least its weight.
"""

import mujoco
import numpy as np
import pytest

from flesh.scene import load_scene
from flesh.sim import Simulation

LIFT_MIN = 0.05  # m: the capsule lifted at least this (brief)
SLIP_TOL = 0.005  # m: relative motion of the capsule and the hand over the hold (brief)
HOLD = (1.4, 2.4)  # s: keys "lift" (1.3 s) to "hold" (2.5 s) of models/grip.xml, 1 s
G = 9.81
NEWTON_TOL = 0.02  # of m g: the pads' force on the bar against m (g + a) (explicit step lag)
FRICTION_SHARE = 0.95  # friction's part of the vertical force (flat pads, horizontal normals)


@pytest.fixture(scope="module")
def run():
    sc = load_scene("grip")
    sim = Simulation(sc, fps=50)
    m, d = sim.model, sim.data
    bar = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "bar")
    hand = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "hand")
    z0 = float(d.xpos[bar, 2])
    rows = []
    while d.time < HOLD[1]:
        patches = sim.step()
        on_bar = [p for p in patches if p.side2[0] == "obstacle"
                  and sim.obstacle_desc.names[p.side2[1]] == "bar"]
        # forces on the bar (side 2 of each patch receives -force)
        fric = -sum(float(p.friction_force[2]) for p in on_bar)
        total = -sum(float(p.force[2]) for p in on_bar)
        bound = all(np.linalg.norm(p.friction_force) <= p.mu * np.sum(p.areas * p.pressure)
                    + 1e-12 for p in on_bar)
        mu = min((p.mu for p in on_bar), default=0.0)
        rows.append((float(d.time), float(d.xpos[bar, 2]) - z0,
                     float(d.xpos[bar, 2] - d.xpos[hand, 2]), len(on_bar), fric, total,
                     float(bound), mu, float(d.cvel[bar, 5])))
    return np.array(rows), float(m.body_subtreemass[bar]), sim


def test_the_pads_lift_the_capsule_and_hold_it_without_slip(run):
    rows, mass, sim = run
    t, lift, rel = rows[:, 0], rows[:, 1], rows[:, 2]
    hold = (t >= HOLD[0]) & (t <= HOLD[1])
    slip = float(np.ptp(rel[hold]))
    print(f"\ncapsule lifted {lift[hold].min() * 1e3:.1f}-{lift[hold].max() * 1e3:.1f} mm over "
          f"the hold; slip relative to the hand {slip * 1e3:.3f} mm; pad patches "
          f"{int(rows[hold, 3].min())}-{int(rows[hold, 3].max())}")
    assert np.all(rows[hold, 3] == 2)  # both pads on the capsule all along
    assert lift[hold].min() >= LIFT_MIN
    assert slip <= SLIP_TOL
    assert sim.summary.warnings == 0


def test_friction_carries_the_weight_within_the_coulomb_bound(run):
    """Newton's second law on the bar (MuJoCo's own motion the oracle): the pads' total
    vertical force is m (g + a), a from the bar's velocity; friction carries it (flat pads:
    their normals are horizontal), within the Coulomb bound mu N of every patch."""
    rows, mass, sim = run
    t = rows[:, 0]
    dt = float(sim.model.opt.timestep)
    acc = np.gradient(rows[:, 8], dt)
    hold = (t >= HOLD[0]) & (t <= HOLD[1])
    fric, total, bound, mu = rows[hold, 4], rows[hold, 5], rows[hold, 6], rows[hold, 7]
    want = mass * (G + acc[hold])
    print(f"\nhold: pads' vertical force {total.mean():.4f} N, m (g + a) {want.mean():.4f} N, "
          f"friction {fric.mean():.4f} N; mu {mu.min()}")
    assert np.all(mu == 1.0)  # the geoms' friction by MuJoCo's rule
    assert np.all(bound == 1.0)
    assert np.max(np.abs(total - want)) <= NEWTON_TOL * mass * G
    assert np.all(fric >= FRICTION_SHARE * total)

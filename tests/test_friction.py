"""Oracles for Coulomb friction (flesh.friction through flesh.contact and flesh.sim):
analytic sliding, sticking and rolling on slopes, a pushed block, Newton's third law for
tangential forces and torques, dissipation, MuJoCo's friction combination."""

from __future__ import annotations

import math

import numpy as np
import pytest
from oracles import patch_friction

from flesh import coupling
from flesh.blending import build_graph
from flesh.contact import ContactSolver, Material
from flesh.errors import SpecError
from flesh.field import Layer
from flesh.friction import combine_mu, patch_tractions, stable_gains
from flesh.kernels import make_kernel
from flesh.obstacles import Obstacle
from flesh.scene import load_scene
from flesh.sim import Simulation
from flesh.skeletons import make_skeleton

G = 9.81
DT = 0.002
STICK_TOL = 0.03  # m in 2 s on 15 degrees (brief; plain MuJoCo creeps 1.5 cm)
SLIDE_TOL = 0.05  # relative acceleration error, sliding and deceleration (brief)
ROLL_TOL = 0.10  # relative error of 5/7 g sin: the soft patch lowers the rolling radius
SPIN_TOL = 0.05  # omega against v / rolling radius (brief)
THIRD_LAW_TOL = 1e-9
ENERGY_RISE_TOL = 1e-3  # frame-to-frame rise of mechanical energy, of the initial kinetic
STOP_SPEED = 0.01  # m/s: "stopped"


def _slope_xml(path, deg, mu, kind):
    """A 1 kg box (long axis downhill) or ball on a plane tilted by deg about y."""
    th = math.radians(deg)
    if kind == "box":
        geom, h = '<geom name="block" type="box" size="0.1 0.04 0.04" mass="1"', 0.04
    else:
        geom, h = '<geom name="ball" type="sphere" size="0.05" mass="1"', 0.05
    p = np.array([math.sin(th), 0.0, math.cos(th)]) * (0.95 * h)
    fr = f'friction="{mu} 0.005 0.0001"'
    path.write_text(
        f'<mujoco><option timestep="{DT}" integrator="implicitfast"/><worldbody>'
        f'<geom name="slope" type="plane" size="5 5 0.1" euler="0 {deg} 0" {fr}/>'
        f'<body name="b" pos="{p[0]} 0 {p[2]}" euler="0 {deg} 0"><freejoint/>{geom} {fr}/>'
        f'</body></worldbody></mujoco>')
    return path


def _run(path, steps, push=None, settle=0):
    """Step a scene; per step: time, position, velocity, angular velocity, mechanical
    energy (kinetic + potential + contact elastic) and the friction power on the bodies."""
    sim = Simulation(load_scene(path), fps=50)
    d, m = sim.data, sim.model
    for _ in range(settle):
        sim.step()
    if push is not None:
        d.qvel[:3] += push
    rows = []
    for _ in range(steps):
        patches = sim.step()
        kin, pot = coupling.mechanical_energy(m, d)
        power = 0.0
        for p in patches:
            vel = coupling.body_velocities(m, d, np.array([1]))[0]
            v1 = vel[0:3] + np.cross(vel[3:6], p.points - vel[6:9])
            power += float(np.sum(p.areas[:, None] * p.friction * v1))
        rows.append((d.time, *d.qpos[:3], *d.qvel[:6], kin + pot, power,
                     sum(len(p.areas) for p in patches)))
    return np.array(rows)


@pytest.fixture(scope="module")
def stick(tmp_path_factory):
    return _run(_slope_xml(tmp_path_factory.mktemp("stick") / "s.xml", 15, 1.0, "box"), 1000)


@pytest.fixture(scope="module")
def slide(tmp_path_factory):
    return _run(_slope_xml(tmp_path_factory.mktemp("slide") / "s.xml", 40, 0.5, "box"), 400)


@pytest.fixture(scope="module")
def roll(tmp_path_factory):
    return _run(_slope_xml(tmp_path_factory.mktemp("roll") / "s.xml", 20, 1.0, "ball"), 400)


def _along(r, deg):
    """Position and speed along the downhill direction of a slope tilted by deg."""
    th = math.radians(deg)
    d = np.array([math.cos(th), 0.0, -math.sin(th)])
    return r[:, 1:4] @ d, r[:, 4:7] @ d


def test_block_sticks_on_a_15_degree_slope(stick):
    x, _ = _along(stick, 15)
    moved = float(np.ptp(x[25:]))  # after the first 50 ms of settling on the slope
    print(f"moved {moved * 1e3:.3f} mm in {stick[-1, 0] - stick[25, 0]:.2f} s")
    assert stick[:, -1].min() > 0  # in contact all along
    assert moved <= STICK_TOL


def test_block_slides_at_40_degrees_with_g_sin_minus_mu_cos(slide):
    th = math.radians(40)
    t = slide[:, 0]
    _, v = _along(slide, 40)
    late = t > 0.3  # past the landing transient
    a = np.polyfit(t[late], v[late], 1)[0]
    exact = G * (math.sin(th) - 0.5 * math.cos(th))
    print(f"a = {a:.4f} m/s^2, g (sin - mu cos) = {exact:.4f}")
    assert abs(a - exact) <= SLIDE_TOL * exact


def test_friction_never_adds_energy_while_sliding(slide):
    t, E, power = slide[:, 0], slide[:, 10], slide[:, 11]
    late = t > 0.3
    kin0 = 0.5 * float(np.sum(slide[late][0, 4:7] ** 2))
    frames = E[late][::10]  # a frame every 10 steps (50 fps)
    rise = float(np.max(np.diff(frames)))
    print(f"largest frame-to-frame rise {rise:.3e} J, kinetic {kin0:.3f} J, "
          f"friction power max {power[late].max():.3e} W")
    assert np.all(power[late] <= 0.0)
    assert rise <= ENERGY_RISE_TOL * kin0


def test_ball_rolls_down_20_degrees_at_five_sevenths_g_sin(roll):
    th = math.radians(20)
    t = roll[:, 0]
    _, v = _along(roll, 20)
    late = t > 0.2
    a = np.polyfit(t[late], v[late], 1)[0]
    exact = 5.0 / 7.0 * G * math.sin(th)
    # rolling radius: the centre's distance from the slope (the soft patch flattens the ball)
    n = np.array([math.sin(th), 0.0, math.cos(th)])
    radius = roll[late, 1:4] @ n
    omega = roll[late, 8]  # about +y, the axis a ball rolling down +x turns about
    ratio = omega * radius / v[late]
    print(f"a = {a:.4f} (5/7 g sin = {exact:.4f}, {a / exact - 1:+.1%}); rolling radius "
          f"{radius.mean() * 1e3:.2f} mm; omega r / v in [{ratio.min():.4f}, {ratio.max():.4f}]")
    assert abs(a - exact) <= ROLL_TOL * exact
    assert np.all(np.abs(ratio[v[late] > 0.2] - 1.0) <= SPIN_TOL)


@pytest.fixture(scope="module")
def pushed(tmp_path_factory):
    path = tmp_path_factory.mktemp("push") / "p.xml"
    path.write_text(
        f'<mujoco><option timestep="{DT}" integrator="implicitfast"/><worldbody>'
        '<geom name="floor" type="plane" size="5 5 0.1" friction="0.5 0.005 0.0001"/>'
        '<body name="b" pos="0 0 0.038"><freejoint/><geom name="block" type="box" '
        'size="0.1 0.04 0.04" mass="1" friction="0.5 0.005 0.0001"/></body></worldbody>'
        '</mujoco>')
    return _run(path, 400, push=np.array([1.0, 0.0, 0.0]), settle=150)


def test_pushed_block_decelerates_at_mu_g_and_stops(pushed):
    t, x, v = pushed[:, 0], pushed[:, 1], pushed[:, 4]
    sl = (v > 0.2) & (v < 0.8)
    a = -np.polyfit(t[sl], v[sl], 1)[0]
    print(f"deceleration {a:.4f} m/s^2, mu g = {0.5 * G:.4f}; final speed {v[-1]:.2e} m/s, "
          f"last 0.3 s moved {np.ptp(x[-150:]) * 1e3:.3f} mm")
    assert abs(a - 0.5 * G) <= SLIDE_TOL * 0.5 * G
    assert np.all(np.abs(v[-150:]) <= STOP_SPEED)
    assert np.ptp(x[-150:]) <= 0.002


# -- the solver alone --------------------------------------------------------------------
C = 0.5


def _point_mobility(mass):
    """mobility of independent point masses (body -> kg): sum_b w_b^2 / m_b I."""
    def mobility(body, weight, point):
        return np.eye(3) * float(sum(w * w / mass[int(b)] for b, w in zip(body, weight,
                                                                            strict=True)))
    return mobility


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_tangential_forces_and_torques_obey_newtons_third_law(seed):
    rng = np.random.default_rng(seed)
    k = make_kernel("poly", c=C, e=0.03)
    a = [make_skeleton(f"a{i}", "point", [0.012 * i, 0, 0], k, body=1 + i % 2) for i in range(4)]
    b = [make_skeleton(f"b{i}", "point", [0.012 * i + 0.003, 0.05, 0.002 * rng.normal()], k,
                       body=3 + i % 2) for i in range(4)]
    names = [s.name for s in a + b]
    L = Layer(a + b, build_graph(names, groups={"A": names[:4], "B": names[4:]}))
    S = ContactSolver([L], materials=[Material(1e4, 10.0, None, friction=0.7)])
    vel = rng.normal(size=(L.n_skeletons, 9)) * 0.1
    mass = {1: 0.3, 2: 0.5, 3: 0.2, 4: 0.4}
    (p,) = S.step([vel], dt=DT, mobility=_point_mobility(mass))
    assert np.linalg.norm(p.friction_force) > 0
    # tangential: the tractions lie in the contact plane and obey the Coulomb bound
    assert np.all(np.abs(np.einsum("ij,ij->i", p.friction, p.normals))
                  <= 1e-9 * np.linalg.norm(p.friction, axis=1) + 1e-300)
    assert np.all(np.linalg.norm(p.friction, axis=1) <= 0.7 * p.pressure * (1 + 1e-12))
    F1, F2 = p.forces1, p.forces2
    scale = np.abs(F1.force).sum()
    assert np.linalg.norm(F1.force.sum(0) + F2.force.sum(0)) <= THIRD_LAW_TOL * scale
    for _ in range(3):
        o = rng.normal(size=3) * 0.1
        t = np.cross(F1.point - o, F1.force).sum(0) + np.cross(F2.point - o, F2.force).sum(0)
        assert np.linalg.norm(t) <= THIRD_LAW_TOL * scale * 0.2


def test_friction_opposes_slip_and_is_bounded_by_mu_n():
    """A sphere sliding fast on a plane: the friction is mu N against the slip."""
    k = make_kernel("poly", c=C, e=0.05)
    L = Layer([make_skeleton("a", "point", [0, 0, 0.045], k, body=1)])
    floor = Obstacle("plane", [1, 1, 0.1], name="floor", friction=0.4, body=0)
    S = ContactSolver([L], [floor], materials=[Material(1e4)], friction=[np.array([[0.2, 0]])])
    v = np.array([[3.0, 1.0, 0, 0, 0, 0, 0, 0, 0.045]])
    (p,) = S.step([v], dt=DT, mobility=_point_mobility({1: 1.0}))
    assert p.mu == 0.4  # MuJoCo: the larger of 0.2 and 0.4 at equal priority
    N = float(np.sum(p.areas * p.pressure))
    f = p.friction_force
    assert abs(np.linalg.norm(f) - 0.4 * N) <= 1e-9 * N
    assert np.allclose(f / np.linalg.norm(f), -np.array([3.0, 1.0, 0]) / math.sqrt(10), atol=1e-9)


def test_mujoco_friction_combination_and_overrides():
    assert combine_mu(0.3, 0, 0.9, 0) == 0.9
    assert combine_mu(0.3, 2, 0.9, 1) == 0.3
    assert combine_mu(0.3, 0, 0.9, 1) == 0.9
    k = make_kernel("poly", c=C, e=0.05)
    L = Layer([make_skeleton("a", "point", [0, 0, 0.045], k, body=1)])
    floor = Obstacle("plane", [1, 1, 0.1], name="floor", friction=0.4, priority=0)
    high = Obstacle("plane", [1, 1, 0.1], name="ice", friction=0.05, priority=3)
    S = ContactSolver([L], [floor, high], materials=[Material(1e4)],
                      friction=[np.array([[0.8, 1]])])
    assert S.pair_mu(0, 0, -1, 0, floor) == 0.8  # the skeleton's geom has priority 1
    assert S.pair_mu(0, 0, -1, 1, high) == 0.05
    S = ContactSolver([L], [floor], materials=[Material(1e4)], friction=[np.array([[0.8, 1]])],
                      pair_friction={frozenset((L.graph.group_names[0], "floor")): 0.25})
    assert S.pair_mu(0, 0, -1, 0, floor) == 0.25
    S = ContactSolver([L], [floor], materials=[Material(1e4, friction=0.6)])
    assert S.pair_mu(0, 0, -1, 0, floor) == 0.6


def test_stability_region_of_the_gains():
    assert stable_gains(0.5, 0.09) and stable_gains(0.5 * 3.5, 0.09 * 3.5)
    assert not stable_gains(0.5 * 4, 0.09 * 4)
    assert not stable_gains(0.5, 3.2)
    k = make_kernel("poly", c=C, e=0.05)
    L = Layer([make_skeleton("a", "point", [0, 0, 0], k, body=1)])
    with pytest.raises(SpecError, match="stability"):
        ContactSolver([L], materials=[Material(1e4, friction_damping=1.9,
                                               friction_stiffness=0.5)])


def test_contacts_in_mujocos_vocabulary_and_summary(tmp_path):
    """A 1 kg ball resting on a floor, then pushed: flesh's contact reads like MuJoCo's
    (normal force m g as mj_contactForce gives it), the summary has the friction and slip."""
    import mujoco

    xml = (f'<mujoco><option timestep="{DT}" integrator="implicitfast"/><worldbody>'
           '<geom name="floor" type="plane" size="5 5 0.1" friction="0.5 0.005 0.0001"/>'
           '<body name="b" pos="0 0 0.038"><freejoint/><geom name="block" type="box" '
           'size="0.1 0.04 0.04" mass="1" friction="0.5 0.005 0.0001"/></body></worldbody>'
           '</mujoco>')
    (tmp_path / "c.xml").write_text(xml)
    sim = Simulation(load_scene(tmp_path / "c.xml"), fps=50)
    for _ in range(500):  # 1 s: settled
        sim.step()
    # the auto-coated block chatters at rest (contact in 2 steps of 5, 0.04 mm): average
    normal = []
    for _ in range(50):
        sim.step()
        normal.append(sum(c.force[0] for c in sim.contacts()))
    (c,) = sim.contacts() or [None]
    if c is None:
        sim.step()
        (c,) = sim.contacts()
    plain = mujoco.MjModel.from_xml_path(str(tmp_path / "c.xml"))
    pd = mujoco.MjData(plain)
    mujoco.mj_step(plain, pd, 500)
    f6 = np.zeros(6)
    total = 0.0
    for i in range(pd.ncon):
        mujoco.mj_contactForce(plain, pd, i, f6)
        total += f6[0]
    mean = float(np.mean(normal))
    print(f"flesh normal force {mean:.4f} N (mean), MuJoCo {total:.4f} N, frame {c.frame[0]}")
    assert abs(mean - total) <= 0.02 * total
    assert np.allclose(c.frame[0], [0, 0, -1], atol=1e-6)  # from the block (1) to the floor
    assert np.allclose(c.frame @ c.frame.T, np.eye(3), atol=1e-12)
    assert (c.geom1, c.geom2, c.body1, c.body2) == (1, 0, 1, 0)
    assert np.linalg.norm(c.force[1:]) <= 1e-3 * c.force[0]
    sim.data.qvel[0] = 1.0
    for _ in range(10):
        sim.render_frame()
    s = sim.summary
    print(f"largest friction {s.max_friction:.4f} N, slip {s.max_slip:.4f} m/s")
    # peaks, not means (the chatter above): within the Coulomb bound of the largest patch
    # force, and at least the mean kinetic friction mu m g
    assert (1 - SLIDE_TOL) * 0.5 * G <= s.max_friction <= 0.5 * s.max_force
    assert 0.9 <= s.max_slip <= 1.05


REST_DRIFT_TOL = 0.02  # m of horizontal centre-of-mass drift after settling (brief)
SETTLE_S, REST_S = 2.5, 3.0  # s: dropped and settled by 2.5 s, then the brief's 3 s window


def test_dm_humanoid_comes_to_rest_on_the_floor():
    """The dm_control humanoid, auto-coated, dropped on its floor: it falls, settles and
    stays (without friction it skates away): drift over 3 s after settling."""
    from pathlib import Path

    sim = Simulation(load_scene(Path(__file__).parent / "data" / "dm_humanoid.xml"), fps=50)
    dt = float(sim.model.opt.timestep)
    for _ in range(round(SETTLE_S / dt)):
        sim.step()
    com0 = sim.data.subtree_com[1].copy()
    top = 0.0
    for _ in range(round(REST_S / dt)):
        sim.step()
        top = max(top, float(np.linalg.norm(sim.data.subtree_com[1, :2] - com0[:2])))
    kin, _ = coupling.mechanical_energy(sim.model, sim.data)
    print(f"COM at rest {com0.round(4)}; largest horizontal drift over {REST_S} s "
          f"{top * 1e3:.3f} mm; kinetic {kin:.2e} J; {len(sim.patches)} patches")
    assert sim.patches  # lying on the floor
    assert top <= REST_DRIFT_TOL


def _random_patch(rng, K, regime):
    """A patch of K samples around a random mean normal: areas, pressures (a few zero),
    slip velocities and an SPD inverse inertia; the anchor sized so the patch sticks
    (``"stick"``), slips at the cone's edge (``"slip"``) or is new (``"new"``)."""
    n0 = rng.normal(size=3)
    n0 /= np.linalg.norm(n0)
    n = n0 + 0.3 * rng.normal(size=(K, 3))
    n /= np.linalg.norm(n, axis=1)[:, None]
    areas = rng.uniform(1e-5, 1e-4, K)
    pressure = rng.uniform(0.0, 5e3, K) * (rng.uniform(size=K) > 0.1)
    vrel = rng.normal(scale=0.05, size=(K, 3))
    J = rng.normal(size=(3, 3))
    Ainv = J @ J.T / rng.uniform(0.5, 5.0)
    anchor = {"new": None, "stick": rng.normal(scale=1e-6, size=3),
              "slip": rng.normal(scale=1e-2, size=3)}[regime]
    return n, areas, pressure, vrel, Ainv, anchor


@pytest.mark.parametrize("regime", ["new", "stick", "slip"])
def test_compiled_tractions_equal_the_numpy_law(regime):
    """The compiled law (flesh.friction.patch_tractions) against the NumPy oracle on random
    patches: tractions, anchor and slip speed to 1e-12 of their scale; the Coulomb bound
    per sample holds; the cases without friction agree (-1 / None)."""
    rng = np.random.default_rng({"new": 1, "stick": 2, "slip": 3}[regime])
    clipped = 0
    for _ in range(40):
        K = int(rng.integers(1, 60))
        n, areas, pressure, vrel, Ainv, anchor = _random_patch(rng, K, regime)
        mu, beta, gamma, h = rng.uniform(0.1, 1.5), 0.5, 0.09, DT
        x = rng.normal(size=(K, 3))  # unused by the law: the samples' positions
        want = patch_friction(mu, beta, gamma, h, x, n, areas, pressure, vrel, Ainv, anchor)
        tau = np.full((K, 3), np.nan)
        s_new = np.full(3, np.nan)
        slip = patch_tractions(mu, beta, gamma, h, n, areas, pressure, vrel, Ainv,
                               np.zeros(3) if anchor is None else anchor, anchor is not None,
                               np.empty((3, 3)), tau, s_new)
        if want is None:
            assert slip == -1.0
            continue
        t_ref, s_ref, slip_ref = want
        scale = max(float(np.abs(t_ref).max()), 1e-300)
        assert np.abs(tau - t_ref).max() <= 1e-12 * scale
        assert np.abs(s_new - s_ref).max() <= 1e-12 * max(float(np.abs(s_ref).max()), 1e-300)
        assert slip == pytest.approx(slip_ref, rel=1e-12, abs=1e-300)
        mag = np.linalg.norm(tau, axis=1)
        assert np.all(mag <= mu * pressure * (1 + 1e-12) + 1e-300)
        clipped += int(np.any(mag >= mu * pressure * (1 - 1e-9)) and pressure.max() > 0)
    if regime == "slip":
        assert clipped > 0  # the cone was reached: the clipping branch was compared too
    # no normal force, or neither side mobile: no friction
    n, areas, pressure, vrel, Ainv, anchor = _random_patch(rng, 5, regime)
    pressure = pressure + 1.0
    prev = np.zeros(3) if anchor is None else anchor
    for P, A in ((np.zeros(5), Ainv), (pressure, np.zeros((3, 3)))):
        assert patch_friction(1.0, 0.5, 0.09, DT, n, n, areas, P, vrel, A, anchor) is None
        assert patch_tractions(1.0, 0.5, 0.09, DT, n, areas, P, vrel, A, prev,
                               anchor is not None, np.empty((3, 3)), np.empty((5, 3)),
                               np.empty(3)) == -1.0
    # mobile only along the mean normal (a ball on a slide along it): the tangential mass is
    # infinite and every slipping sample gets kinetic friction against its own slip; the
    # rounding noise of the tangent plane's mobility must not pick a direction instead
    nbar = (areas * pressure) @ n
    nbar /= np.linalg.norm(nbar)
    tau = np.empty((5, 3))
    slip = patch_tractions(0.7, 0.5, 0.09, DT, n, areas, pressure, vrel,
                           3.0 * np.outer(nbar, nbar), prev, anchor is not None,
                           np.empty((3, 3)), tau, np.empty(3))
    u = vrel - n * np.einsum("ij,ij->i", vrel, n)[:, None]
    want = -(0.7 * pressure / np.linalg.norm(u, axis=1))[:, None] * u
    assert np.abs(tau - want).max() <= 1e-12 * np.abs(want).max()
    ref = patch_friction(0.7, 0.5, 0.09, DT, n, n, areas, pressure, vrel,
                         3.0 * np.outer(nbar, nbar), anchor)
    assert np.abs(ref[0] - want).max() <= 1e-12 * np.abs(want).max()
    assert slip == pytest.approx(ref[2], rel=1e-12)


def test_pair_mu_follows_reassigned_materials_friction_and_pairs():
    """pair_mu is cached per pair: reassigning the solver's materials, per-skeleton friction
    or named pairs after construction must be seen (and checked as the constructor checks
    them)."""
    k = make_kernel("poly", c=C, e=0.05)
    L = Layer([make_skeleton("a", "point", [0, 0, 0.045], k, body=1)])
    floor = Obstacle("plane", [1, 1, 0.1], name="floor", friction=0.4, priority=0)
    S = ContactSolver([L], [floor], materials=[Material(1e4)], friction=[np.array([[0.8, 1]])])
    assert S.pair_mu(0, 0, -1, 0, floor) == 0.8
    S.friction = [np.array([[0.3, 1]])]
    assert S.pair_mu(0, 0, -1, 0, floor) == 0.3
    S.materials = [Material(1e4, friction=0.6)]
    assert S.pair_mu(0, 0, -1, 0, floor) == 0.6
    S.pair_friction = {frozenset((L.graph.group_names[0], "floor")): 0.25}
    assert S.pair_mu(0, 0, -1, 0, floor) == 0.25
    with pytest.raises(SpecError, match="friction\\[0\\]"):
        S.friction = [np.array([[-0.3, 1]])]
    with pytest.raises(SpecError, match="materials\\[0\\].pressure"):
        S.materials = [Material(-1.0)]
    with pytest.raises(SpecError, match="expected 1 materials"):
        S.materials = []
    assert S.pair_mu(0, 0, -1, 0, floor) == 0.25  # a refused assignment changes nothing


@pytest.mark.parametrize("seed", range(4))
def test_side_bodies_equal_the_numpy_reference(seed):
    """flesh.friction.side_bodies (compiled sums around NumPy's matmul) gives the NumPy
    reference's bodies, signed weights and points bit for bit: one or many columns (one
    column's sum is NumPy's pairwise one, several are summed row by row), bodies repeated
    and unsorted, the world (0, -1) left out, columns that get no weight, pressures of
    -0.0 and patches from 1 to 300 samples."""
    from oracles import side_bodies as reference

    from flesh.friction import side_bodies

    rng = np.random.default_rng(seed)
    for _ in range(40):
        K = int(rng.choice([1, 2, 7, 9, 64, 129, 300]))
        s = int(rng.integers(1, 12))
        bodies = rng.integers(-1, 5, s).astype(np.int64)
        w = rng.random((K, s)) * (rng.random((K, s)) < 0.7)
        w[:, rng.random(s) < 0.2] = 0.0
        load = rng.random(K) ** 2
        load[rng.random(K) < 0.1] = -0.0
        c = load / max(load.sum(), 1e-300)
        x = rng.normal(size=(K, 3))
        sign = float(rng.choice([1.0, -1.0]))
        got, want = side_bodies(bodies, w, c, x, sign), reference(bodies, w, c, x, sign)
        for a, b in zip(got, want, strict=True):
            assert a.dtype == b.dtype and a.shape == b.shape
            assert np.array_equal(a, b)

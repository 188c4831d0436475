"""MuJoCo's collision rules in flesh's contacts (<exclude>, contype/conaffinity, <pair>),
height-field obstacles, flex bodies left to MuJoCo; each against MuJoCo or geometry."""

from __future__ import annotations

import logging

import mujoco
import numpy as np
import pytest

from flesh.obstacles import Obstacle
from flesh.scene import load_scene
from flesh.sim import Simulation

HEIGHT_TOL = 0.01  # of the ball's thickness: hfield rest height against a plane's (brief)
FLEX_TOL = 0.005  # m: the ball on the flex block against plain MuJoCo (brief)


def _two_balls(path, extra="", ct_a="", ct_b=""):
    """Two overlapping free balls A and B (a patch at once unless a rule forbids it)."""
    path.write_text(
        '<mujoco><option timestep="0.002" gravity="0 0 0"/><worldbody>'
        f'<body name="A" pos="0 0 0"><freejoint/><geom type="sphere" size="0.05" {ct_a}/>'
        '</body>'
        f'<body name="B" pos="0.09 0 0"><freejoint/><geom type="sphere" size="0.05" {ct_b}/>'
        f'</body></worldbody>{extra}</mujoco>')
    return path


def _pairs(path, steps=3):
    sim = Simulation(load_scene(path), fps=50)
    out = []
    for _ in range(steps):
        out += [(p.side1, p.side2) for p in sim.step()]
    return out


def test_exclude_is_honoured(tmp_path):
    assert _pairs(_two_balls(tmp_path / "plain.xml"))  # control: they touch
    excl = '<contact><exclude body1="A" body2="B"/></contact>'
    assert _pairs(_two_balls(tmp_path / "excl.xml", excl)) == []


def test_contype_conaffinity_are_honoured(tmp_path):
    assert _pairs(_two_balls(tmp_path / "match.xml", ct_a='contype="1" conaffinity="2"',
                             ct_b='contype="2" conaffinity="4"'))  # 1 & 4 = 0 but 2 & 2
    assert _pairs(_two_balls(tmp_path / "miss.xml", ct_a='contype="1" conaffinity="2"',
                             ct_b='contype="4" conaffinity="4"')) == []


def test_explicit_pair_friction_and_collision(tmp_path):
    """A <pair> makes two masked-out geoms collide, with its friction."""
    xml = ('<mujoco><option timestep="0.002" gravity="0 0 0"/><worldbody>'
           '<body name="A"><freejoint/><geom name="a" type="sphere" size="0.05" '
           'contype="1" conaffinity="2"/></body>'
           '<body name="B" pos="0.09 0 0"><freejoint/><geom name="b" type="sphere" '
           'size="0.05" contype="4" conaffinity="4"/></body></worldbody>'
           '<contact><pair geom1="a" geom2="b" friction="0.3 0.3 0.005 0.0001 0.0001"/>'
           '</contact></mujoco>')
    (tmp_path / "pair.xml").write_text(xml)
    sc = load_scene(tmp_path / "pair.xml")
    assert sc.pair_friction == {frozenset(("A", "B")): 0.3}
    sim = Simulation(sc, fps=50)
    (p,) = sim.step()
    assert p.mu == 0.3


PAIR_FORCE_TOL = 0.02  # of m g: the resting ball's contact force, flesh against MuJoCo
REST_STEPS = 250  # 0.5 s: the ball has settled on the floor


def _plain(path):
    """(model, data, weight of body 1 in N) of plain MuJoCo after REST_STEPS: the oracle."""
    plain = mujoco.MjModel.from_xml_path(str(path))
    pd = mujoco.MjData(plain)
    mujoco.mj_step(plain, pd, REST_STEPS)
    return plain, pd, float(plain.body_subtreemass[1] * 9.81)


def test_a_pair_is_handled_once(tmp_path):
    """A ball on the floor joined only by a <pair> (their masks miss): plain MuJoCo makes one
    contact carrying m g; with flesh MuJoCo makes none (its copy is off) and flesh's patch
    alone carries m g with the pair's friction. Handled twice, MuJoCo's rigid contact would
    carry part of the weight and data.ncon would be 1."""
    (tmp_path / "p.xml").write_text(
        '<mujoco><option timestep="0.002"/><worldbody>'
        '<geom name="floor" type="plane" size="1 1 0.1" contype="1" conaffinity="1"/>'
        '<body name="ball" pos="0 0 0.047"><freejoint/><geom name="ball" type="sphere" '
        'size="0.05" mass="1" contype="2" conaffinity="2"/></body></worldbody>'
        '<contact><pair geom1="floor" geom2="ball" friction="0.3 0.3"/></contact></mujoco>')
    plain, pd, weight = _plain(tmp_path / "p.xml")
    f6 = np.zeros(6)
    mujoco.mj_contactForce(plain, pd, 0, f6)
    assert pd.ncon == 1 and abs(f6[0] - weight) <= PAIR_FORCE_TOL * weight  # the oracle
    sim = Simulation(load_scene(tmp_path / "p.xml"), fps=50)
    fz, ncon = [], []
    for i in range(REST_STEPS):
        patches = sim.step()
        ncon.append(sim.data.ncon)
        if i >= 200:
            assert len(patches) == 1 and patches[0].mu == 0.3
            fz.append(float(patches[0].force[2]))
    print(f"MuJoCo alone: {pd.ncon} contact, {f6[0]:.4f} N; with flesh: MuJoCo contacts "
          f"{max(ncon)}, flesh force {np.mean(fz):.4f} N (m g = {weight:.4f} N)")
    assert max(ncon) == 0
    assert abs(np.mean(fz) - weight) <= PAIR_FORCE_TOL * weight


def test_touch_sensors_read_flesh_contacts(tmp_path):
    """MuJoCo touch sensors on a coated ball resting on the floor: the site around its
    bottom reads m g and the one on its top 0, as in plain MuJoCo (the oracle)."""
    (tmp_path / "t.xml").write_text(
        '<mujoco><option timestep="0.002"/><worldbody>'
        '<geom name="floor" type="plane" size="1 1 0.1"/>'
        '<body name="ball" pos="0 0 0.047"><freejoint/><geom type="sphere" size="0.05" '
        'mass="1"/><site name="below" pos="0 0 -0.05" size="0.03"/>'
        '<site name="above" pos="0 0 0.05" size="0.03"/></body></worldbody>'
        '<sensor><touch name="below" site="below"/><touch name="above" site="above"/>'
        '</sensor></mujoco>')
    _, pd, weight = _plain(tmp_path / "t.xml")
    assert abs(pd.sensordata[0] - weight) <= PAIR_FORCE_TOL * weight and pd.sensordata[1] == 0
    sim = Simulation(load_scene(tmp_path / "t.xml"), fps=50)
    got = []
    for i in range(REST_STEPS):
        sim.step()
        if i >= 200:
            got.append(sim.data.sensordata.copy())
    got = np.array(got)
    print(f"touch below/above: MuJoCo {pd.sensordata.round(4)}, flesh {got.mean(axis=0).round(4)}"
          f" (MuJoCo contacts with flesh: {sim.data.ncon})")
    assert sim.data.ncon == 0  # flesh's contacts only
    assert abs(got[:, 0].mean() - weight) <= PAIR_FORCE_TOL * weight
    assert np.all(got[:, 1] == 0.0)


def _hfield_scene(path, terrain):
    path.write_text(
        '<mujoco><option timestep="0.002"/><asset>'
        '<hfield name="t" nrow="5" ncol="5" size="1 1 0.2 0.1" '
        f'elevation="{terrain}"/></asset><worldbody>'
        '<geom name="terrain" type="hfield" hfield="t"/>'
        '<body name="ball" pos="0 0 0.246"><freejoint/>'
        '<geom type="sphere" size="0.05" mass="1"/></body></worldbody></mujoco>')
    return path


def _rest_height(path, steps=500):
    sim = Simulation(load_scene(path), fps=50)
    for _ in range(steps):
        sim.step()
    return float(sim.data.qpos[2]), sim


def test_hfield_carries_a_coated_ball(tmp_path):
    """A plateau at 0.2 m (MuJoCo normalises the elevations: border 0, inner nodes 0.2 m):
    the ball rests on it as on a plane at 0.2 m."""
    plateau = np.zeros((5, 5))
    plateau[1:4, 1:4] = 1.0
    z_h, sim = _rest_height(_hfield_scene(tmp_path / "hf.xml",
                                          " ".join(f"{v:g}" for v in plateau.ravel())))
    assert sim.patches and sim.patches[0].side2[0] == "obstacle"
    (tmp_path / "pl.xml").write_text(
        '<mujoco><option timestep="0.002"/><worldbody>'
        '<geom name="floor" type="plane" size="1 1 0.1" pos="0 0 0.2"/>'
        '<body name="ball" pos="0 0 0.246"><freejoint/>'
        '<geom type="sphere" size="0.05" mass="1"/></body></worldbody></mujoco>')
    z_p, _ = _rest_height(tmp_path / "pl.xml")
    print(f"rest height on the hfield {z_h:.5f} m, on the plane {z_p:.5f} m")
    assert abs(z_h - z_p) <= HEIGHT_TOL * 0.05


def test_hfield_distance_on_a_ramp():
    """Bilinear cells of a ramp are planar: the distance is exact there."""
    H = np.array([[0.0, 0.1, 0.2]] * 3)  # z = 0.1 (x + 1) over x in [-1, 1]
    o = Obstacle("hfield", [1.0, 1.0, 0.1], name="ramp", heights=H)
    rng = np.random.default_rng(0)
    P = np.c_[rng.uniform(-0.8, 0.8, 50), rng.uniform(-0.8, 0.8, 50), rng.uniform(0, 0.4, 50)]
    d, g = o.sdf(P)
    n = np.array([-0.1, 0.0, 1.0]) / np.sqrt(1.01)
    exact = (P - [0, 0, 0.1]) @ n
    assert np.allclose(d, exact, atol=1e-12)
    assert np.allclose(g, n, atol=1e-12)


def test_flex_contacts_stay_mujocos():
    """block_flex: the coated ball rests on MuJoCo's flex block as in plain MuJoCo."""
    sc = load_scene("block_flex")
    sim = Simulation(sc, fps=50)
    plain = mujoco.MjModel.from_xml_path(str(sc.xml_path))
    pd = mujoco.MjData(plain)
    steps = 2400  # 1.2 s at 0.5 ms: the ball has landed and settled
    for _ in range(steps):
        sim.step()
    mujoco.mj_step(plain, pd, steps)
    ball = mujoco.mj_name2id(plain, mujoco.mjtObj.mjOBJ_BODY, "ball")
    z, z0 = float(sim.data.xpos[ball, 2]), float(pd.xpos[ball, 2])
    print(f"ball height with flesh {z:.4f} m, plain MuJoCo {z0:.4f} m")
    assert z0 > 0.1  # the oracle rests on the block
    assert abs(z - z0) <= FLEX_TOL


def test_unmodelled_geom_types_warn_once_and_stay_mujocos(tmp_path, caplog):
    """A geom flesh cannot model (an sdf here) keeps MuJoCo's contacts: one warning."""
    from flesh import scene as scene_mod

    (tmp_path / "s.xml").write_text(
        '<mujoco><worldbody><geom name="floor" type="plane" size="1 1 0.1"/>'
        '<body name="ball" pos="0 0 0.2"><freejoint/><geom type="sphere" size="0.05"/>'
        '</body></worldbody></mujoco>')
    model = mujoco.MjModel.from_xml_path(str(tmp_path / "s.xml"))
    model.geom_type[0] = int(mujoco.mjtGeom.mjGEOM_SDF)  # as if an sdf plugin geom
    with caplog.at_level(logging.WARNING, logger="flesh.scene"):
        spec = scene_mod.default_spec()
        coated, obst = scene_mod._collisions(model, spec, "s.xml", np.array([1]))
    assert obst.size == 0 and coated.tolist() == [1]
    assert sum("stay MuJoCo's" in r.message for r in caplog.records) == 1
    bit = int(model.geom_conaffinity[1])
    assert bit and model.geom_contype[0] & bit  # MuJoCo still collides them


@pytest.mark.parametrize("scene", ["character"])
def test_feet_touch_the_floor_at_frame_0(scene):
    from flesh.polygonize import skin_part

    sc = load_scene(scene)
    sim = Simulation(sc, fps=50)
    floor = mujoco.mj_name2id(sc.model, mujoco.mjtObj.mjOBJ_GEOM, "floor")
    z_floor = float(sim.data.geom_xpos[floor][2])
    low = min(float(skin_part(sim.layer, p.index, 96).vertices[:, 2].min())
              for p in sim.layer.parts)
    print(f"lowest skin vertex {low:.4f} m, floor {z_floor:.4f} m")
    assert low >= z_floor - 0.002
    assert low <= z_floor + 0.01  # touching, not floating

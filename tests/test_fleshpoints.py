"""Flesh points simulated in MuJoCo: after a step of their anchor they ring at the damped
frequency with the damping ratio they were built with, and settle on the anchor (minus the
gravity sag m g / k)."""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest

from flesh.coupling import resolve_anchors, write_anchors
from flesh.errors import SceneError, SpecError
from flesh.fleshpoints import add_flesh_points, spring_constants

DT = 5e-4  # s; 2 pi f dt <= 0.03 for f <= 10 Hz: integration error well under 1 %
REL_TOL = 0.05  # the brief's 5 % on period and damping ratio
G = 9.81


def _peaks(t, y):
    """Times and heights of the local maxima of y, refined by a parabola through 3 samples."""
    i = np.flatnonzero((y[1:-1] > y[:-2]) & (y[1:-1] >= y[2:])) + 1
    a, b, c = y[i - 1], y[i], y[i + 1]
    den = a - 2 * b + c
    off = np.where(den != 0, 0.5 * (a - c) / den, 0.0)
    return t[i] + off * (t[1] - t[0]), b - 0.25 * (a - c) * off


def _measure(t, y, npk=4):
    """(damped period s, damping ratio) from successive peaks (logarithmic decrement)."""
    tp, yp = _peaks(t, y)
    keep = yp > 1e-3 * yp[0]  # above the noise floor of a decayed oscillation
    tp, yp = tp[keep][:npk], yp[keep][:npk]
    assert tp.size >= 3, f"too few peaks: {tp.size}"
    period = np.mean(np.diff(tp))
    delta = np.mean(np.log(yp[:-1] / yp[1:]))
    return period, delta / math.sqrt(4 * math.pi**2 + delta**2)


def _assert_no_warning(data):
    bad = {mujoco.mjtWarning(i).name: w.number for i, w in enumerate(data.warning) if w.number}
    assert not bad, bad


MOCAP_XML = f"""
<mujoco>
  <option timestep="{DT}" integrator="implicitfast" gravity="0 0 -{G}"/>
  <default><joint damping="3" armature="0.2" range="-1 1" limited="true"/></default>
  <worldbody>
    <body name="cp" mocap="true" pos="0.2 -0.1 1.0"/>
    <body name="cp2" mocap="true" pos="0 0 1" quat="0.7071067811865476 0 0 0.7071067811865476"/>
  </worldbody>
</mujoco>
"""


@pytest.mark.parametrize("f,zeta", [(4.0, 0.08), (10.0, 0.3)])
def test_mocap_flesh_point_step_response(f, zeta):
    m = 0.05
    xml, pts = add_flesh_points(MOCAP_XML, [dict(
        name="fp", parent="cp", pos=(0, 0, 0), mass=m, frequency=f, damping_ratio=zeta)])
    model = mujoco.MjModel.from_xml_string(xml)
    data = mujoco.MjData(model)
    (p,) = pts
    assert p.mocap and p.stiffness == pytest.approx(m * (2 * math.pi * f) ** 2)
    bid = model.body(p.name).id
    anchors = resolve_anchors(model, pts)
    # the defaults (damping 3, armature 0.2, limited) must not leak into the point's joints
    jid = [model.joint(n).id for n in p.joint_names]
    np.testing.assert_allclose(model.jnt_stiffness[jid], p.stiffness)
    np.testing.assert_allclose(model.dof_damping[model.jnt_dofadr[jid]], p.damping)
    assert np.all(model.dof_armature[model.jnt_dofadr[jid]] == 0.0)
    assert not np.any(model.jnt_limited[jid])

    sag = m * G / p.stiffness
    anchor0 = np.array([0.2, -0.1, 1.0])
    mujoco.mj_resetData(model, data)
    np.testing.assert_allclose(data.qpos[model.jnt_qposadr[jid]], anchor0)  # qpos = world
    data.qpos[model.jnt_qposadr[jid[2]]] -= sag  # start at the sagged equilibrium
    step = np.array([0.05, 0.0, 0.0])
    data.mocap_pos[model.body_mocapid[model.body("cp").id]] = anchor0 + step
    n = int(4.0 / DT)  # >= 16 periods; the step decays by exp(-2 pi f zeta 4 s) <= 3.3e-4
    xs = np.empty((n, 3))
    for i in range(n):
        write_anchors(model, data, anchors)
        mujoco.mj_step(model, data)
        xs[i] = data.xpos[bid]
    _assert_no_warning(data)
    t = np.arange(1, n + 1) * DT
    period, z = _measure(t, xs[:, 0] - (anchor0[0] + step[0]))
    assert period == pytest.approx(1 / (f * math.sqrt(1 - zeta**2)), rel=REL_TOL)
    assert z == pytest.approx(zeta, rel=REL_TOL)
    # z never left the sagged equilibrium (the motion is linear and decoupled per axis)
    assert np.max(np.abs(xs[:, 2] - (anchor0[2] - sag))) < 1e-9
    # settles on the control point, offset by the gravity sag m g / k
    rest = anchor0 + step - [0, 0, sag]
    assert np.max(np.abs(xs[-1] - rest)) < 1e-3 * np.linalg.norm(step)


def test_mocap_anchor_rotation_and_relative_damping():
    """An offset in a rotated control point's frame; a moving anchor with anchor_vel given
    is tracked without the d v / k lag that absolute joint damping gives."""
    m, f, zeta = 0.05, 5.0, 0.5
    xml, pts = add_flesh_points(MOCAP_XML, [dict(
        name="fp", parent="cp2", pos=(0.1, 0, 0), mass=m, frequency=f, damping_ratio=zeta,
        gravcomp=1.0)])
    model = mujoco.MjModel.from_xml_string(xml)
    (p,) = pts
    np.testing.assert_allclose(p.anchor0, [0, 0.1, 1], atol=1e-12)  # x local -> y world
    anchors = resolve_anchors(model, pts)
    v = np.array([0.2, 0.0, 0.0])
    lag = {}
    for relative in (False, True):
        data = mujoco.MjData(model)
        bid, mid = model.body("fp").id, model.body_mocapid[model.body("cp2").id]
        for i in range(int(3.0 / DT)):
            data.mocap_pos[mid] = np.array([0, 0, 1.0]) + v * (i * DT)
            write_anchors(model, data, anchors, anchor_vel=v[None] if relative else None)
            mujoco.mj_step(model, data)
        _assert_no_warning(data)
        anchor = data.mocap_pos[mid] + [0, 0.1, 0]
        lag[relative] = anchor - data.xpos[bid]
    np.testing.assert_allclose(lag[False], p.damping * v / p.stiffness, rtol=1e-3, atol=1e-9)
    # one step behind the anchor at most (the anchor moves v dt per step)
    assert np.max(np.abs(lag[True])) < 1.01 * np.linalg.norm(v) * DT


BODY_XML = f"""
<mujoco>
  <option timestep="{DT}" integrator="implicitfast" gravity="0 0 0"/>
  <worldbody>
    <body name="fixed" pos="0 0 1"><geom type="box" size="0.1 0.1 0.1"/></body>
    <body name="bone" pos="0 1 1">
      <joint name="bone_x" type="slide" axis="1 0 0"/>
      <geom type="box" size="0.1 0.1 0.1" mass="{{M}}"/>
    </body>
  </worldbody>
</mujoco>
"""


@pytest.mark.parametrize("parent,armature", [("fixed", 0.0), ("fixed", 0.02),
                                             ("bone", 0.0), ("bone", 0.02)])
def test_body_flesh_point_oscillation(parent, armature):
    m, big_m, f, zeta = 0.05, 0.4, 6.0, 0.1
    pos = np.array([0.15, 0.0, 0.05])
    xml, pts = add_flesh_points(BODY_XML.replace("{M}", repr(big_m)), [dict(
        name="fp", parent=parent, pos=pos, mass=m, frequency=f, damping_ratio=zeta,
        armature=armature)])
    model = mujoco.MjModel.from_xml_string(xml)
    data = mujoco.MjData(model)
    (p,) = pts
    assert not p.mocap
    k, d = spring_constants(m, f, zeta, armature)
    assert (p.stiffness, p.damping) == (k, d)
    jx = model.joint(p.joint_names[0]).id
    # effective mass of the relative coordinate: m + armature on an immovable parent; on a
    # parent sliding along x with mass M, the Schur complement (m + a) - m^2 / (M + m)
    m_eff = m + armature if parent == "fixed" else m + armature - m * m / (big_m + m)
    w_eff = math.sqrt(k / m_eff)
    zeta_eff = d / (2 * math.sqrt(k * m_eff))
    x0 = 0.02
    data.qpos[model.jnt_qposadr[jx]] = x0
    n = int(4.0 / DT)
    r = np.empty(n)
    for i in range(n):
        mujoco.mj_step(model, data)
        r[i] = data.qpos[model.jnt_qposadr[jx]]
    _assert_no_warning(data)
    t = np.arange(1, n + 1) * DT
    period, z = _measure(t, r)
    assert period == pytest.approx(2 * math.pi / (w_eff * math.sqrt(1 - zeta_eff**2)),
                                   rel=REL_TOL)
    assert z == pytest.approx(zeta_eff, rel=REL_TOL)
    if parent == "fixed" and armature == 0.0:  # the point alone: exactly what was asked
        assert period == pytest.approx(1 / (f * math.sqrt(1 - zeta**2)), rel=REL_TOL)
        assert z == pytest.approx(zeta, rel=REL_TOL)
    # comes to rest at pos in the parent frame
    mujoco.mj_forward(model, data)
    pb = model.body(parent).id
    np.testing.assert_allclose(data.xpos[model.body("fp").id], data.xpos[pb] + pos,
                               atol=1e-4 * x0)


def test_body_flesh_point_gravity_sag():
    m, f = 0.05, 6.0
    xml, pts = add_flesh_points(BODY_XML.replace("{M}", "1").replace(
        'gravity="0 0 0"', f'gravity="0 0 -{G}"'), [dict(
            name="fp", parent="fixed", pos=(0, 0, 0.2), mass=m, frequency=f,
            damping_ratio=0.7)])
    model = mujoco.MjModel.from_xml_string(xml)
    data = mujoco.MjData(model)
    for _ in range(int(3.0 / DT)):
        mujoco.mj_step(model, data)
    _assert_no_warning(data)
    jz = model.joint(pts[0].joint_names[2]).id
    assert data.qpos[model.jnt_qposadr[jz]] == pytest.approx(-m * G / pts[0].stiffness,
                                                             rel=1e-4)


def test_injection_errors():
    with pytest.raises(SceneError, match="not found"):
        add_flesh_points(MOCAP_XML, [dict(name="a", parent="nope", mass=1, frequency=1,
                                          damping_ratio=0.1)])
    with pytest.raises(SceneError, match="already exists"):
        add_flesh_points(MOCAP_XML, [dict(name="cp", parent="cp", mass=1, frequency=1,
                                          damping_ratio=0.1)])
    with pytest.raises(SpecError, match="frequency"):
        add_flesh_points(MOCAP_XML, [dict(name="a", parent="cp", mass=1, frequency=-1,
                                          damping_ratio=0.1)])

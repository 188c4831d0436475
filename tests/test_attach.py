"""flesh in the user's own loop (:func:`flesh.attach`): MuJoCo's ``mj_step`` with ``nstep``
against flesh's own step (``flesh run``), MuJoCo's ``mj_applyFT`` as the oracle of the summed
wrench, the integrators refused in one line, the process-global callback shared and given
back."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest
from flesh.models import __file__ as _models_init

import flesh
from flesh.scene import load_scene
from flesh.sim import Simulation

MODELS = __import__("pathlib").Path(_models_init).parent
BALL_XML, BALL_TOML = MODELS / "ball.xml", MODELS / "ball.toml"
STEPS = 200  # 0.4 s: the ball falls 0.2 m onto the floor (first contact near step 100)
NSTEP = 5  # mj_step(nstep=...) of the user's loop
QPOS_TOL = 1e-10  # the bound; both paths make the same calls in the same order
QACC_RTOL = 1e-9  # the same linear algebra through xfrc_applied or mj_applyFT: round-off
VISCOSITY = 0.5  # Pa s of the medium: a velocity-dependent force implicitfast linearises
# and Euler does not (joint damping would not do: Euler treats it implicitly too)
INTEGRATORS = {"Euler": mujoco.mjtIntegrator.mjINT_EULER,
               "implicitfast": mujoco.mjtIntegrator.mjINT_IMPLICITFAST}


def _own_model(integrator):
    m = mujoco.MjModel.from_xml_path(str(BALL_XML))
    m.opt.integrator = integrator
    m.opt.viscosity = VISCOSITY
    return m


@pytest.fixture(scope="module", params=sorted(INTEGRATORS))
def both_runs(request):
    """(flesh run's qpos every step, its skins, the user's loop qpos every NSTEP, its skins,
    contact seen) for one integrator."""
    integ = INTEGRATORS[request.param]
    sc = load_scene(BALL_XML)
    sc.model.opt.integrator = integ
    sc.model.opt.viscosity = VISCOSITY
    sim = Simulation(sc)
    ref, touched = [], False
    for _ in range(STEPS):
        touched |= bool(sim.step())
        ref.append(sim.data.qpos.copy())
    ref_skins = sim.meshes()
    m = _own_model(integ)
    d = mujoco.MjData(m)
    coat = flesh.attach(m, d, BALL_TOML)
    own = []
    try:
        for _ in range(STEPS // NSTEP):
            mujoco.mj_step(m, d, nstep=NSTEP)
            own.append(d.qpos.copy())
        skins = coat.meshes()
    finally:
        coat.detach()
    return request.param, np.array(ref), ref_skins, np.array(own), skins, touched, coat


def test_own_loop_with_nstep_follows_flesh_run(both_runs):
    name, ref, ref_skins, own, skins, touched, coat = both_runs
    assert touched and coat.step_count == STEPS, "the run must reach the contact"
    err = np.abs(ref[NSTEP - 1::NSTEP] - own).max()
    assert err <= QPOS_TOL, f"{name}: qpos differs by {err:g}"
    assert ref[-1, 2] < 0.3 - 0.15, "the ball fell and rests on its flesh"
    assert set(skins) == set(ref_skins)
    for part, mesh in skins.items():
        assert mesh.vertices.shape == ref_skins[part].vertices.shape
        assert np.array_equal(mesh.faces, ref_skins[part].faces)
        assert np.abs(mesh.vertices - ref_skins[part].vertices).max() <= QPOS_TOL


def test_euler_and_implicitfast_are_different_runs(both_runs):
    """The two parametrisations are not the same trajectory twice (the drag matters)."""
    runs = {}
    name, ref, *_ = both_runs
    runs[name] = ref
    other = "Euler" if name == "implicitfast" else "implicitfast"
    sc = load_scene(BALL_XML)
    sc.model.opt.integrator = INTEGRATORS[other]
    sc.model.opt.viscosity = VISCOSITY
    sim = Simulation(sc)
    for _ in range(20):
        sim.step()
    assert np.abs(sim.data.qpos - ref[19]).max() > 1e-12


def _in_contact(integ=mujoco.mjtIntegrator.mjINT_IMPLICITFAST):
    m = _own_model(integ)
    d = mujoco.MjData(m)
    coat = flesh.attach(m, d, BALL_TOML)
    while not coat.patches:
        mujoco.mj_step(m, d, nstep=10)
    return m, d, coat


def test_user_xfrc_and_flesh_wrench_are_both_applied():
    """A 30 N push with a torque on the coated ball, written by the user, and flesh's contact
    forces: the qacc MuJoCo computes equals mj_applyFT of the user's force plus every flesh
    point force, on a copy of the state with no flesh attached."""
    m, d, coat = _in_contact()
    try:
        b = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "ball")
        user = np.array([30.0, -4.0, 2.0, 0.3, -0.2, 0.1])
        d.xfrc_applied[b] = user
        mujoco.mj_step(m, d)  # flesh's step at this time, with the user's push
        assert np.array_equal(coat.user_xfrc[b], user)
        assert np.linalg.norm(coat.flesh_xfrc[b, :3]) > 1.0, "flesh pushes back"
        assert np.allclose(d.xfrc_applied[b], user + coat.flesh_xfrc[b], rtol=0, atol=1e-12)
        # the state of the next step, with flesh's forces of that step
        mujoco.mj_forward(m, d)
        patches = coat.patches
        d2 = mujoco.MjData(m)  # not attached: no callback acts on it
        d2.qpos[:], d2.qvel[:], d2.time = d.qpos, d.qvel, d.time
        d2.qfrc_applied[:] = d.qfrc_applied
        mujoco.mj_forward(m, d2)
        q = np.zeros(m.nv)
        mujoco.mj_applyFT(m, d2, user[:3], user[3:], d2.xipos[b], b, q)
        for p in patches:
            for side in (p.forces1, p.forces2):
                for body, pt, f in zip(side.body, side.point, side.force, strict=True):
                    if body > 0:
                        mujoco.mj_applyFT(m, d2, f, np.zeros(3), pt, int(body), q)
        d2.qfrc_applied[:] += q
        mujoco.mj_forward(m, d2)
        scale = np.abs(d.qacc).max()
        assert np.abs(d.qacc - d2.qacc).max() <= QACC_RTOL * scale
        # without the user's push the motion differs: the push is really in
        d.xfrc_applied[b] = 0.0
        mujoco.mj_forward(m, d)
        assert np.abs(d.qacc - d2.qacc).max() > 1.0
        # a partial assignment replaces only what it writes
        d.xfrc_applied[b, 0] = 5.0
        mujoco.mj_forward(m, d)
        assert np.array_equal(coat.user_xfrc[b], [5.0, 0, 0, 0, 0, 0])
        assert np.allclose(d.xfrc_applied[b], coat.user_xfrc[b] + coat.flesh_xfrc[b],
                           rtol=0, atol=1e-12)
    finally:
        coat.detach()
    assert np.array_equal(d.xfrc_applied[b], [5.0, 0, 0, 0, 0, 0]), "detach leaves the user's"


def test_rk4_is_refused_in_one_line():
    m = _own_model(mujoco.mjtIntegrator.mjINT_RK4)
    d = mujoco.MjData(m)
    with pytest.raises(flesh.SceneError) as e:
        flesh.attach(m, d, BALL_TOML)
    msg = str(e.value)
    assert "RK4" in msg and "\n" not in msg
    assert mujoco.get_mjcb_control() is None and not flesh.attached()


ON_SURFACE_REL = 1e-6  # |f - c| / |grad f| in thicknesses: the projection's target
UV_TOL = 1e-7  # the OBJ's UVs as trimesh reads them back


def test_an_artist_mesh_is_worn_in_the_users_loop(tmp_path):
    """[render].mesh in an attached description: coat.meshes() is the artist's mesh (its
    faces, vertex order and UVs) projected onto the deformed layer while the ball rests on
    the floor; oracle: the engine's field at that pose, the file's UVs."""
    import trimesh

    from flesh.polygonize import skin_part

    ball = load_scene(BALL_XML)
    m0 = skin_part(Simulation(ball).layer, 0, 24)
    trimesh.smoothing.filter_taubin(m0, iterations=5)
    v0 = np.asarray(m0.vertices)
    uv = (v0[:, :2] - v0[:, :2].min(0)) / np.ptp(v0[:, :2], axis=0)
    trimesh.Trimesh(v0, m0.faces, process=False,
                    visual=trimesh.visual.TextureVisuals(uv=uv)).export(tmp_path / "body.obj")
    toml = tmp_path / "ball.toml"
    toml.write_text(BALL_TOML.read_text().replace('skin = "marching_cubes"',
                                                  'skin = "tracked"\nmesh = "body.obj"'))
    m = _own_model(mujoco.mjtIntegrator.mjINT_IMPLICITFAST)
    d = mujoco.MjData(m)
    coat = flesh.attach(m, d, toml)
    try:
        touched = False
        for _ in range(STEPS // NSTEP):
            mujoco.mj_step(m, d, nstep=NSTEP)
            touched |= bool(coat.patches)
        (mesh,) = coat.meshes().values()
        f, g = coat.layer.field(mesh.vertices, 0)
        dist = np.abs(f - coat.layer.c) / np.linalg.norm(g, axis=1)
    finally:
        coat.detach()
    assert touched and coat.patches  # resting on the floor: the skin is deformed
    assert len(mesh.vertices) == len(v0) and np.array_equal(mesh.faces, m0.faces)
    assert dist.max() <= ON_SURFACE_REL * float(coat.layer.e.min())
    assert mesh.vertices[:, 2].min() < v0[:, 2].min() - 0.1  # it fell with the ball
    assert np.abs(mesh.visual.uv - uv).max() <= UV_TOL


def test_the_callback_is_shared_keyed_and_given_back():
    """Two attached models step independently; a user callback set before keeps running;
    models still compile while attached; after the last detach MuJoCo has the user's
    callback again."""
    calls = []

    def mine(m, d):
        calls.append(float(d.time))

    ma, da, ea = _in_contact()
    mb = _own_model(mujoco.mjtIntegrator.mjINT_IMPLICITFAST)
    db = mujoco.MjData(mb)
    ea.detach()
    mujoco.set_mjcb_control(mine)  # (a Python callback: no model compiles while it is set)
    try:
        ea = flesh.attach(ma, da, BALL_TOML)
        eb = flesh.attach(mb, db, BALL_TOML)
        assert flesh.attached() == [ea, eb]
        n_a, n = ea.step_count, len(calls)
        mujoco.mj_step(mb, db, nstep=3)
        assert eb.step_count == 3 and ea.step_count == n_a and len(calls) == n + 3
        with pytest.raises(flesh.SceneError, match="already"):
            flesh.attach(mb, db, BALL_TOML)
        with pytest.raises(flesh.SimulationError, match="attached"):
            eb.step()
        ea.detach()
        eb.detach()
        assert mujoco.get_mjcb_control() is mine and not flesh.attached()
        mujoco.mj_step(mb, db)
        assert eb.step_count == 3 and len(calls) == n + 4
    finally:
        mujoco.set_mjcb_control(None)


def test_an_error_inside_mj_step_is_kept_and_raised_by_check():
    """MuJoCo's callback cannot raise into mj_step: a model compiles while attached, and an
    integrator switched to RK4 after attach stops flesh with the error kept."""
    m, d, coat = _in_contact()
    try:
        mujoco.MjModel.from_xml_path(str(BALL_XML))  # compiling calls the callback too
        assert coat.error is None
        m.opt.integrator = mujoco.mjtIntegrator.mjINT_RK4
        mujoco.mj_step(m, d)
        assert isinstance(coat.error, flesh.SceneError) and "RK4" in str(coat.error)
        with pytest.raises(flesh.SceneError, match="RK4"):
            coat.meshes()
        b = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "ball")
        assert not d.xfrc_applied[b].any(), "flesh's part is removed after the failure"
    finally:
        coat.detach()


def test_load_scene_takes_a_model_or_an_mjspec():
    spec = mujoco.MjSpec.from_file(str(BALL_XML))
    sc = load_scene(spec, spec=flesh.load_spec(BALL_TOML))
    ref = load_scene(BALL_XML)
    assert sc.name == "ball" and sc.xml_path is None
    assert np.array_equal(sc.model.geom_contype, ref.model.geom_contype)
    assert np.array_equal(sc.layer.prims, ref.layer.prims)
    with pytest.raises(flesh.SceneError, match="MjModel"):
        load_scene(3.5)

"""Exports read back by other tools: the USD stage with ``pxr`` (time samples, skins equal to
the engine's at each frame, body and geom transforms equal to MuJoCo's), the GLB scene with
trimesh (+Y up, rigid geoms present with their MJCF colours)."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest
import trimesh

from flesh.cli import main
from flesh.export import Z_UP_TO_Y_UP
from flesh.record import Recorder
from flesh.scene import load_scene
from flesh.sim import Simulation

pxr = pytest.importorskip("pxr")  # the test extra installs usd-core
from pxr import Usd, UsdGeom  # noqa: E402

FRAMES = 3
POINT_TOL = 1e-6  # m: USD points are float32 (7 digits at about 0.3 m)
POSE_TOL = 1e-6  # m, and rotation-matrix units: transforms are authored in doubles


def _run(tmp_path, skin, fmt, scene="block", frames=FRAMES, recorder=None):
    sim = Simulation(load_scene(scene), skin=skin, resolution=24, export_dir=tmp_path,
                     export_format=fmt, recorder=recorder)
    states = []
    for _ in range(frames):
        sim.render_frame()
        skins = {n: (s.vertices.copy(), s.faces.copy()) for n, s in sim.skin_frames(
            sim._skins()).items()}
        states.append((skins, sim.data.geom_xpos.copy(), sim.data.geom_xmat.copy()))
    sim.close()
    return sim, states


@pytest.fixture(scope="module", params=["tracked", "marching_cubes"])
def usd_run(request, tmp_path_factory):
    tmp = tmp_path_factory.mktemp(f"usd_{request.param}")
    with Recorder(tmp / "run.rrd") as rec:  # for `flesh export RUN.rrd`
        sim, states = _run(tmp, request.param, "usd", recorder=rec)
    return sim, states, Usd.Stage.Open(str(tmp / f"{sim.body_tree.model}.usdc")), tmp


def test_usd_stage_units_axis_and_time_range(usd_run):
    sim, states, stage, _ = usd_run
    assert UsdGeom.GetStageUpAxis(stage) == UsdGeom.Tokens.z
    assert UsdGeom.GetStageMetersPerUnit(stage) == 1.0
    assert stage.GetTimeCodesPerSecond() == sim.fps
    assert (stage.GetStartTimeCode(), stage.GetEndTimeCode()) == (0, FRAMES - 1)


def test_usd_skins_are_the_engines_at_every_frame(usd_run):
    sim, states, stage, _ = usd_run
    root = stage.GetDefaultPrim().GetPath()
    for part in states[0][0]:
        mesh = UsdGeom.Mesh(stage.GetPrimAtPath(root.AppendPath(f"skins/{part}")))
        pts = mesh.GetPointsAttr()
        assert pts.GetTimeSamples() == list(range(FRAMES))
        idx = mesh.GetFaceVertexIndicesAttr()
        # a tracked skin's topology is authored once; marching cubes' per sample
        assert len(idx.GetTimeSamples()) == (0 if sim.skin_kind == "tracked" else FRAMES)
        for k, (skins, *_) in enumerate(states):
            v, f = skins[part]
            got = np.asarray(pts.Get(k))
            assert got.shape == v.shape
            assert np.abs(got - v).max() <= POINT_TOL
            assert np.array_equal(np.asarray(idx.Get(k)).reshape(-1, 3), f)
            assert len(mesh.GetNormalsAttr().Get(k)) == len(v)


def test_usd_has_one_prim_per_rigid_geom_posed_as_mujoco(usd_run):
    sim, states, stage, _ = usd_run
    tree = sim.body_tree
    gprims = {p.GetName(): p for p in stage.Traverse() if p.IsA(UsdGeom.Gprim)
              and "skins" not in str(p.GetPath())}
    assert sorted(gprims) == sorted(g.name for g in tree.geoms) and gprims
    for g in tree.geoms:
        prim = gprims[g.name]
        assert prim.GetParent().GetName() == tree.frames[g.body]  # under its body
        color = UsdGeom.Gprim(prim).GetDisplayColorAttr().Get()[0]
        assert np.allclose(color, g.rgba[:3], atol=1e-6)
        xf = UsdGeom.Xformable(prim)
        for k, (_, gpos, gmat) in enumerate(states):
            M = np.array(xf.ComputeLocalToWorldTransform(k)).T  # USD: row vectors
            scale = np.linalg.norm(M[:3, :3], axis=0)  # boxes and ellipsoids are scaled
            assert np.allclose(M[:3, 3], gpos[g.id], atol=POSE_TOL)
            assert np.allclose(M[:3, :3] / scale, gmat[g.id].reshape(3, 3), atol=POSE_TOL)
    moving = [g for g in tree.geoms if g.body in set(tree.moving_bodies.tolist())]
    assert moving  # the ball: its body's transform is time-sampled, one sample per frame
    body = gprims[moving[0].name].GetParent()
    assert UsdGeom.Xformable(body).GetTimeSamples() == list(range(FRAMES))


def test_flesh_export_of_the_recording_gives_the_runs_stage(usd_run, tmp_path):
    """``flesh export RUN.rrd --format usd``: the same samples, skins and geom poses as the
    stage written during the run (the recording stores float32)."""
    sim, states, stage, folder = usd_run
    assert main(["export", str(folder / "run.rrd"), "--format", "usd", "-o", str(tmp_path)]) == 0
    got = Usd.Stage.Open(str(tmp_path / f"{sim.body_tree.model}.usdc"))
    assert (got.GetStartTimeCode(), got.GetEndTimeCode()) == (0, FRAMES - 1)
    assert got.GetTimeCodesPerSecond() == sim.fps
    root = stage.GetDefaultPrim().GetPath()
    for part in states[0][0]:
        a = UsdGeom.Mesh(stage.GetPrimAtPath(root.AppendPath(f"skins/{part}")))
        b = UsdGeom.Mesh(got.GetPrimAtPath(root.AppendPath(f"skins/{part}")))
        for k in range(FRAMES):
            assert np.abs(np.asarray(a.GetPointsAttr().Get(k))
                          - np.asarray(b.GetPointsAttr().Get(k))).max() <= POINT_TOL
            assert np.array_equal(a.GetFaceVertexIndicesAttr().Get(k),
                                  b.GetFaceVertexIndicesAttr().Get(k))
    for g in sim.body_tree.geoms:
        pa = [p for p in stage.Traverse() if p.GetName() == g.name][0]
        pb = got.GetPrimAtPath(pa.GetPath())
        for k in range(FRAMES):
            ma = np.array(UsdGeom.Xformable(pa).ComputeLocalToWorldTransform(k))
            mb = np.array(UsdGeom.Xformable(pb).ComputeLocalToWorldTransform(k))
            assert np.allclose(ma, mb, atol=1e-6)


def test_flesh_export_of_a_recording_without_its_source_says_why(tmp_path, capsys):
    with Recorder(tmp_path / "bare.rrd") as rec:
        rec.log_skin("x", np.eye(3), [[0, 1, 2]])
    assert main(["export", str(tmp_path / "bare.rrd"), "-o", str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "does not name the MJCF" in err[0]


@pytest.fixture(scope="module")
def glb_run(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("glb")
    sim, states = _run(tmp, "marching_cubes", "glb", scene="character", frames=1)
    return sim, states, trimesh.load(tmp / f"{sim.body_tree.model}_00000.glb", force="scene")


def test_glb_is_y_up_with_rigid_geoms_and_colours(glb_run):
    sim, states, scene = glb_run
    skins, gpos, _ = states[0]
    names = set(scene.geometry)
    # the character's height (flesh's +z) is glTF's +y
    skin = trimesh.util.concatenate([scene.geometry[n] for n in names if n.startswith("skin_")])
    ext = skin.bounds[1] - skin.bounds[0]
    assert ext[1] > 2.0 * max(ext[0], ext[2])
    v, _ = skins["torso"]
    assert np.allclose(scene.geometry["skin_torso"].vertices, v @ Z_UP_TO_Y_UP.T, atol=1e-6)
    # the floor: present, horizontal in glTF (its normal +y), coloured by its material
    assert "floor" in names
    floor = scene.geometry["floor"]
    assert np.allclose(floor.vertices[:, 1], floor.vertices[0, 1])
    m = sim.model
    g = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "floor")
    want = np.round(m.mat_rgba[m.geom_matid[g]] * 255)
    assert np.allclose(floor.visual.material.baseColorFactor, want, atol=1)
    assert np.isclose(floor.vertices[0, 1], gpos[g][2])  # z of the floor is glTF's y

"""Recordings in Rerun's MJCF layout: the oracle is ``rerun.mjcf.MjcfTree`` (Rerun's own MJCF
loader) for the names and frame graph, and MuJoCo for the poses and the applied wrenches."""

from __future__ import annotations

from pathlib import Path

import mujoco
import numpy as np
import pytest
from rerun.chunk import RrdReader
from rerun.mjcf import MjcfTree

from flesh import bodytree
from flesh.record import STATIC, Recorder, read_rrd_components, read_rrd_transforms
from flesh.scene import bundled_scenes, load_scene
from flesh.sim import Simulation

DATA = Path(__file__).parent / "data"
POSE_TOL = 2e-6  # m and quaternion units: the recording stores float32 (7 digits), composed
# along a chain of at most 3 links of about 1 m


def _mjcf_tree(xml: Path):
    """(frame edges child -> parent, geom entity paths) as Rerun's MJCF loader logs them."""
    tree = MjcfTree.from_file_path(xml)
    edges, paths = {}, set()
    for chunk in tree.stream():
        batch = chunk.to_record_batch()
        if "Transform3D:child_frame" in batch.schema.names:
            for c, p in zip(batch.column("Transform3D:child_frame").to_pylist(),
                            batch.column("Transform3D:parent_frame").to_pylist(), strict=True):
                edges[c[0]] = p[0]
    for b in tree.bodies():
        paths |= set(tree.get_visual_geometry_paths(b)) | set(tree.get_collision_geometry_paths(b))
    return tree.name, edges, {p.lstrip("/") for p in paths}


XMLS = [DATA / "tree_names.xml", *(bundled_scenes()[n] for n in ("character", "pliers", "lips"))]


@pytest.mark.parametrize("xml", XMLS, ids=lambda p: Path(p).stem)
def test_body_tree_names_and_frames_are_mjcftrees(xml):
    """Model name, frame graph (joint frames included) and geom paths: those of MjcfTree."""
    name, edges, paths = _mjcf_tree(xml)
    model = mujoco.MjModel.from_xml_path(str(xml))
    tree = bodytree.body_tree(model, bodytree.model_name(model, Path(xml).stem))
    assert tree.model == name
    assert {k.child: k.parent for k in tree.links} == edges
    assert {"/".join(g.path) for g in tree.geoms} == paths


def test_relative_poses_compose_back_to_mujocos():
    model = mujoco.MjModel.from_xml_path(str(DATA / "tree_names.xml"))
    data = mujoco.MjData(model)
    rng = np.random.default_rng(3)
    data.qpos[:] = rng.normal(size=model.nq)
    data.mocap_pos[:] = rng.normal(size=(model.nmocap, 3))
    mujoco.mj_forward(model, data)
    tree = bodytree.body_tree(model, "t")
    p, q = bodytree.relative_poses(data.xpos, data.xquat, tree.parent, np.arange(model.nbody))
    xpos, xquat = bodytree.world_poses(tree, p, q)
    assert np.allclose(xpos, data.xpos, atol=1e-12)
    assert np.allclose(np.abs(np.sum(xquat * data.xquat, axis=1)), 1.0, atol=1e-12)


@pytest.mark.parametrize("n", [1, 2, 5, 16, 40])
def test_relative_poses_equal_the_numpy_expressions(n):
    """The compiled relative poses are the NumPy expressions' (tests/oracles.py) bit for bit,
    on random trees and poses of 1 to 40 bodies (and a subset of the bodies)."""
    from oracles import relative_poses

    rng = np.random.default_rng(n)
    parent = np.array([0] + [int(rng.integers(0, b)) for b in range(1, n)])
    xpos = rng.normal(size=(n, 3)) * rng.uniform(0.01, 10.0, size=(n, 1))
    xquat = rng.normal(size=(n, 4))
    xquat /= np.linalg.norm(xquat, axis=1, keepdims=True)
    for bodies in (np.arange(n), rng.permutation(n)[: max(1, n // 2)]):
        p, q = bodytree.relative_poses(xpos, xquat, parent, bodies)
        p0, q0 = relative_poses(xpos, xquat, parent, bodies)
        assert np.array_equal(p, p0) and np.array_equal(q, q0)


FRAMES = 3
BALL_START = -0.15  # m, the ball's slide below its rest height 0.3: in the block at frame 0


@pytest.fixture(scope="module")
def block_run(tmp_path_factory):
    """The block scene (static body, a sliding ball prop, a floor) for a few frames, with
    MuJoCo's poses and wrenches after each frame."""
    path = tmp_path_factory.mktemp("layout") / "block.rrd"
    scene = load_scene("block")
    states = []
    with Recorder(path) as rec:
        sim = Simulation(scene, recorder=rec, skin="tracked", resolution=24)
        sim.data.qpos[0] = BALL_START  # touching the block already: wrenches from frame 0
        mujoco.mj_forward(sim.model, sim.data)
        for _ in range(FRAMES):
            sim.render_frame()
            states.append((sim.data.xpos.copy(), sim.data.xquat.copy(),
                           sim.data.xipos.copy(), sim.data.xfrc_applied.copy()))
    return sim, states, path


def test_recording_has_mjcftrees_geoms_frames_and_mujocos_poses(block_run):
    sim, states, path = block_run
    name, edges, paths = _mjcf_tree(sim.scene.xml_path)
    comps = read_rrd_components(path)
    coated = {"/".join(g.path) for g in bodytree.body_tree(
        sim.model, name).geoms if g.id in set(sim.scene.coated_geoms.tolist())}
    recorded = {e for e in comps if "_geometries/" in e}
    assert recorded == paths - coated and recorded
    # shapes and their frames are logged once, static
    for e in recorded:
        assert all(fr == {STATIC} for fr in comps[e].values()), e
    frame_of = {}
    for chunk in RrdReader(path).stream():
        batch = chunk.to_record_batch()
        if "CoordinateFrame:frame" in batch.schema.names:
            for v in batch.column("CoordinateFrame:frame").to_pylist():
                if v:
                    frame_of[chunk.entity_path.lstrip("/")] = v[0]
    for e in recorded:
        assert frame_of[e] == e.split("/")[-2]  # the body MjcfTree puts the geom under
    tf = read_rrd_transforms(path)
    assert {c: p for c, (p, _) in tf.items() if not c.startswith("geoms/")} == edges
    # composed along the tree at each frame: MuJoCo's body poses
    tree = sim.body_tree
    for k, (xpos, xquat, *_) in enumerate(states):
        p, q = np.zeros((len(tree.frames), 3)), np.tile([1.0, 0, 0, 0], (len(tree.frames), 1))
        for b in range(1, len(tree.frames)):
            poses = tf[tree.frames[b]][1]
            pose = poses.get(k, poses.get(STATIC))
            p[b], q[b] = pose[:3], pose[3:]
        wp, wq = bodytree.world_poses(tree, p, q)
        assert np.allclose(wp, xpos, atol=POSE_TOL)
        assert np.allclose(np.abs(np.sum(wq * xquat, axis=1)), 1.0, atol=POSE_TOL)
    moving = {tree.frames[b] for b in tree.moving_bodies}
    assert moving == {"ball"}  # the slide joint; the block body is fixed: static only
    assert set(tf["ball"][1]) == set(range(FRAMES)) and set(tf["block"][1]) == {STATIC}


def test_xfrc_applied_is_drawn_at_each_bodys_centre_of_mass(block_run):
    sim, states, path = block_run
    owned = sim.owned_bodies
    assert any(np.any(st[3][owned] != 0) for st in states)  # the ball presses on the block
    rows = {}
    for chunk in RrdReader(path).stream():
        if chunk.entity_path == "/world/xfrc" and not chunk.is_static:
            batch = chunk.to_record_batch()
            for fr, o, v in zip(batch.column("frame").to_pylist(),
                                batch.column("Arrows3D:origins").to_pylist(),
                                batch.column("Arrows3D:vectors").to_pylist(), strict=True):
                if o is not None:
                    rows[fr] = (np.array(o), np.array(v))
    e = float(np.median(sim.layer.e))
    scale = sim._force_scale(e)
    tscale = scale / e
    for k, (_, _, xipos, xfrc) in enumerate(states):
        origins, vectors = rows[k]  # B force arrows, then B torque arrows
        force, torque = vectors[:len(owned)], vectors[len(owned):]
        assert np.allclose(origins, np.concatenate([xipos[owned]] * 2), atol=1e-6)
        assert np.allclose(force, xfrc[owned, :3] * scale, rtol=1e-5, atol=1e-7)
        assert np.allclose(torque, xfrc[owned, 3:] * tscale, rtol=1e-5, atol=1e-7)

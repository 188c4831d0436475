"""What the viewer is given: colours as MuJoCo resolves them, the skin's colour from the TOML,
a camera per scene. Read back from the recording (rerun.chunk.RrdReader via flesh.record)."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from flesh.errors import SceneError
from flesh.record import Recorder, read_rrd_colors
from flesh.scene import load_scene
from flesh.sim import Simulation, geom_color
from flesh.spec import parse_spec


def _rgba8(rgba):
    return np.round(np.clip(np.asarray(rgba, float), 0, 1) * 255).astype(np.uint8)


def _record(name, tmp_path, frames=1):
    path = tmp_path / f"{name}.rrd"
    with Recorder(path) as rec:
        sim = Simulation(load_scene(name), recorder=rec, skin="marching_cubes", resolution=16)
        for _ in range(frames):
            sim.render_frame()
    return sim, read_rrd_colors(path)


def _geom_path(sim, geom):
    """The entity path Rerun's own MJCF loader gives ``geom`` (the recording uses it)."""
    from rerun.mjcf import MjcfTree

    tree = MjcfTree.from_file_path(sim.scene.xml_path)
    paths = [p for b in tree.bodies() for p in tree.get_visual_geometry_paths(b)]
    (path,) = [p for p in paths if p.rsplit("/", 1)[1] == geom]
    return path.lstrip("/")


def test_character_floor_has_its_material_colour_not_the_default_class(tmp_path):
    """The character's default class gives every geom rgba 0.8 0.6 0.5 0.25; the floor's
    material (mat_rgba) is what MuJoCo draws it with, and so must the recording."""
    sim, colors = _record("character", tmp_path)
    m = sim.model
    g = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "floor")
    assert m.geom_matid[g] >= 0
    assert not np.allclose(m.geom_rgba[g], m.mat_rgba[m.geom_matid[g]])  # the pitfall
    fill = colors[_geom_path(sim, "floor")][0]  # the plane's box (alpha capped: translucent)
    want = _rgba8(m.mat_rgba[m.geom_matid[g]])
    assert np.array_equal(fill[:3], want[:3])
    # the skin: the TOML gives no colour, the recorder's default
    from flesh.record import DEFAULT_SKIN_COLOR

    assert np.array_equal(colors["world/skin/torso"][0], _rgba8(DEFAULT_SKIN_COLOR))


def test_block_prop_has_its_geom_colour(tmp_path):
    sim, colors = _record("block", tmp_path)
    m = sim.model
    g = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "ball")
    assert m.geom_matid[g] < 0
    assert np.array_equal(colors[_geom_path(sim, "ball")][0], _rgba8(m.geom_rgba[g]))
    assert np.array_equal(geom_color(m, g), m.geom_rgba[g])


def test_render_color_and_camera_keys():
    spec = parse_spec({"render": {"color": [0.2, 0.4, 0.6], "camera": [[1, 2, 3], [0, 0, 1]]}})
    assert spec.render.color == (0.2, 0.4, 0.6)
    assert spec.render.camera == ((1.0, 2.0, 3.0), (0.0, 0.0, 1.0))
    for bad in ({"color": [1.5, 0, 0]}, {"color": "red"}, {"camera": [[1, 2, 3]]},
                {"camera": [[1, 2], [0, 0, 0]]}):
        with pytest.raises(SceneError, match=r"\[render\]"):
            parse_spec({"render": bad})


def test_default_camera_frames_the_flesh():
    """An auto-coated model (no [render] camera): the look-at point is the centre of the
    flesh's support boxes and every box corner lies inside a 60 degree view cone."""
    sim = Simulation(load_scene("ball"), resolution=16)
    eye, target = sim.default_camera()
    los, his = zip(*(sim.layer.part_bounds(p.index) for p in sim.layer.parts), strict=True)
    lo, hi = np.min(los, axis=0), np.max(his, axis=0)
    assert np.allclose(target, 0.5 * (lo + hi))
    corners = np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1])
                        for z in (lo[2], hi[2])])
    view = (target - eye) / np.linalg.norm(target - eye)
    d = corners - eye
    cos = d @ view / np.linalg.norm(d, axis=1)
    assert np.all(cos > np.cos(np.radians(30)))


def test_skin_takes_the_render_color(tmp_path):
    import dataclasses

    scene = load_scene("ball")
    want = (0.1, 0.5, 0.9, 1.0)
    scene = dataclasses.replace(scene, render=dataclasses.replace(scene.render, color=want))
    path = tmp_path / "c.rrd"
    with Recorder(path) as rec:
        sim = Simulation(scene, recorder=rec, resolution=16)
        sim.render_frame()
    colors = read_rrd_colors(path)
    part = sim.layer.parts[0].name
    assert np.array_equal(colors[f"world/skin/{part}"][0], _rgba8(want))


def test_lips_camera_sees_the_lips_before_the_teeth():
    """Issue 13: the lips scene opened with the camera behind the teeth. Its blueprint eye
    now lies in front: the sight line from the eye to the look-at point misses both teeth
    boxes (a slab test on MuJoCo's own geom boxes), and the lips' centre is nearer the eye than
    either box's along the sight line."""
    sc = load_scene("lips")
    m = sc.model
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    eye, target = (np.array(v) for v in sc.spec.render.camera)
    ray = target - eye
    lips = np.array([d.xpos[b] for b in range(m.nbody)  # the lips' control points
                     if (mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_BODY, b) or "")
                     .startswith(("upper_", "lower_"))])
    assert len(lips) >= 14  # 7 per lip (and the flesh bodies riding them)
    for name in ("teeth_upper", "teeth_lower"):
        g = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, name)
        R = d.geom_xmat[g].reshape(3, 3)
        o, half = R.T @ (eye - d.geom_xpos[g]), m.geom_size[g]
        r = R.T @ ray
        with np.errstate(divide="ignore"):
            t0, t1 = (-half - o) / r, (half - o) / r
        enter, leave = np.max(np.minimum(t0, t1)), np.min(np.maximum(t0, t1))
        assert not (enter <= leave and leave >= 0 and enter <= 1), name
        depth = (d.geom_xpos[g] - eye) @ ray / np.linalg.norm(ray)
        assert (lips.mean(axis=0) - eye) @ ray / np.linalg.norm(ray) < depth, name

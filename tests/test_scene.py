"""Scene loading: the bundled ball, auto-coating a humanoid, the TOML round trip, errors."""

import mujoco  # noqa: E402
import numpy as np
import pytest

from flesh.errors import SceneError  # noqa: E402
from flesh.scene import bundled_scenes, coat_description, load_scene  # noqa: E402

HUMANOID = """<mujoco model="tiny_humanoid">
  <worldbody>
    <geom name="floor" type="plane" size="5 5 0.1"/>
    <body name="torso" pos="0 0 1.2">
      <freejoint/>
      <geom name="torso" type="capsule" fromto="0 0 -0.2 0 0 0.2" size="0.1"/>
      <body name="head" pos="0 0 0.4">
        <joint name="neck" type="hinge" axis="0 1 0"/>
        <geom name="head" type="sphere" size="0.1"/>
      </body>
      <body name="upper_arm_l" pos="0 0.15 0.15">
        <joint name="shoulder_l" type="hinge" axis="1 0 0"/>
        <geom name="upper_arm_l" type="capsule" fromto="0 0 0 0 0.25 0" size="0.04"/>
        <body name="hand_l" pos="0 0.25 0">
          <joint name="elbow_l" type="hinge" axis="1 0 0"/>
          <geom name="hand_l" type="capsule" fromto="0 0 0 0 0.25 0" size="0.035"/>
        </body>
      </body>
      <body name="upper_arm_r" pos="0 -0.15 0.15">
        <joint name="shoulder_r" type="hinge" axis="1 0 0"/>
        <geom name="upper_arm_r" type="capsule" fromto="0 0 0 0 -0.25 0" size="0.04"/>
        <body name="hand_r" pos="0 -0.25 0">
          <joint name="elbow_r" type="hinge" axis="1 0 0"/>
          <geom name="hand_r" type="capsule" fromto="0 0 0 0 -0.25 0" size="0.035"/>
        </body>
      </body>
      <body name="thigh_l" pos="0 0.08 -0.3">
        <joint name="hip_l" type="hinge" axis="0 1 0"/>
        <geom name="thigh_l" type="capsule" fromto="0 0 0 0 0 -0.35" size="0.05"/>
        <body name="shin_l" pos="0 0 -0.35">
          <joint name="knee_l" type="hinge" axis="0 1 0"/>
          <geom name="shin_l" type="capsule" fromto="0 0 0 0 0 -0.35" size="0.04"/>
        </body>
      </body>
      <body name="thigh_r" pos="0 -0.08 -0.3">
        <joint name="hip_r" type="hinge" axis="0 1 0"/>
        <geom name="thigh_r" type="capsule" fromto="0 0 0 0 0 -0.35" size="0.05"/>
        <body name="shin_r" pos="0 0 -0.35">
          <joint name="knee_r" type="hinge" axis="0 1 0"/>
          <geom name="shin_r" type="capsule" fromto="0 0 0 0 0 -0.35" size="0.04"/>
        </body>
      </body>
    </body>
  </worldbody>
</mujoco>
"""

BALL_XML = """<mujoco>
  <worldbody>
    <geom name="floor" type="plane" size="1 1 0.1"/>
    <body name="ball" pos="0 0 0.3">
      <freejoint/>
      <geom name="ball_geom" type="sphere" size="0.1"/>
      <site name="flesh_ball" type="sphere" size="0.1"/>
    </body>
  </worldbody>
</mujoco>
"""


@pytest.fixture
def humanoid(tmp_path):
    p = tmp_path / "tiny_humanoid.xml"
    p.write_text(HUMANOID)
    return p


def _ball(tmp_path, toml: str):
    x = tmp_path / "ball.xml"
    x.write_text(BALL_XML)
    (tmp_path / "ball.toml").write_text(toml)
    return x


def _group_pairs(g, matrix):
    a, b = np.nonzero(np.triu(matrix, k=1))
    return {frozenset((g.group_names[i], g.group_names[j])) for i, j in zip(a, b, strict=True)}


# ------------------------------------------------------------------ the bundled ball
def test_bundled_ball_loads():
    assert "ball" in bundled_scenes()
    sc = load_scene("ball")
    assert sc.name == "ball" and sc.toml_path is not None
    assert sc.model.opt.timestep == pytest.approx(0.002)
    (s,) = sc.layer.skeletons
    assert s.kind == "point" and s.kernel.e == pytest.approx(0.1)
    ball = mujoco.mj_name2id(sc.model, mujoco.mjtObj.mjOBJ_BODY, "ball")
    assert s.body == ball and sc.frame_body.tolist() == [ball]
    floor = mujoco.mj_name2id(sc.model, mujoco.mjtObj.mjOBJ_GEOM, "floor")
    ball_geom = mujoco.mj_name2id(sc.model, mujoco.mjtObj.mjOBJ_GEOM, "ball_geom")
    assert sc.obstacle_geoms.tolist() == [floor]
    assert sc.coated_geoms.tolist() == [ball_geom]
    # MuJoCo's own ball-floor contact is off: the ball falls through the floor without flesh
    d = mujoco.MjData(sc.model)
    for _ in range(500):
        mujoco.mj_step(sc.model, d)
    assert d.ncon == 0 and d.qpos[2] < 0.0


def test_bundled_ball_by_path_and_toml_path():
    p = bundled_scenes()["ball"]
    assert load_scene(p).layer.n_skeletons == 1
    assert load_scene(p.with_suffix(".toml")).layer.n_skeletons == 1


# ------------------------------------------------------------------ auto-coat
def test_autocoat_humanoid(humanoid):
    sc = load_scene(humanoid)
    m = sc.model
    assert sc.toml_path is None
    n_body_geoms = int(np.sum(m.geom_bodyid != 0))
    assert sc.layer.n_skeletons == n_body_geoms == 10
    g = sc.layer.graph
    assert set(g.group_names) == {mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_BODY, b)
                                  for b in range(1, m.nbody)}
    edges = {frozenset((mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_BODY, b),
                        mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_BODY, m.body_parentid[b])))
             for b in range(2, m.nbody)}
    assert _group_pairs(g, g.adjacency) == edges
    contacts = {frozenset((g.group_names[a], g.group_names[b])) for a, b in g.contact_pairs()}
    assert frozenset(("hand_l", "torso")) in contacts
    assert frozenset(("upper_arm_l", "torso")) not in contacts
    # a capsule from fromto becomes a segment of the same ends (body frame) and radius
    s = sc.layer.skeletons[sc.layer.names.index("hand_l")]
    assert s.kind == "segment" and s.kernel.e == pytest.approx(0.035)
    np.testing.assert_allclose(sorted(s.points_local[:, 1]), [0.0, 0.25], atol=1e-12)
    head = sc.layer.skeletons[sc.layer.names.index("head")]
    assert head.kind == "point" and head.kernel.e == pytest.approx(0.1)
    # collisions: flesh handles body-floor and body-body; MuJoCo none of them
    floor = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "floor")
    assert sc.obstacle_geoms.tolist() == [floor]
    assert np.all(m.geom_contype[sc.coated_geoms] == 0)


def test_coat_description_round_trips(humanoid):
    ref = load_scene(humanoid)
    text = coat_description(humanoid)
    humanoid.with_suffix(".toml").write_text(text)
    sc = load_scene(humanoid)
    assert sc.toml_path == humanoid.with_suffix(".toml")
    assert sc.layer.names == ref.layer.names
    for a, b in zip(sc.layer.skeletons, ref.layer.skeletons, strict=True):
        assert (a.kind, a.body, a.frame, a.kernel) == (b.kind, b.body, b.frame, b.kernel)
        np.testing.assert_array_equal(a.points_local, b.points_local)
        np.testing.assert_array_equal(a.radii, b.radii)
    ga, gb = sc.layer.graph, ref.layer.graph
    assert ga.group_names == gb.group_names
    assert all(np.array_equal(x, y) for x, y in zip(ga.groups, gb.groups, strict=True))
    np.testing.assert_array_equal(ga.adjacency, gb.adjacency)
    np.testing.assert_array_equal(sc.frame_body, ref.frame_body)


# ------------------------------------------------------------------ TOML features
def test_explicit_skeletons_groups_and_flesh_points(tmp_path):
    x = _ball(tmp_path, """
[[skeleton]]
name = "bump"
kind = "segment"
body = "ball"
points = [[0, 0, 0], [0.05, 0, 0]]
radii = [0.05, 0.03]

[[flesh_point]]
name = "jiggle"
parent = "ball"
pos = [0, 0, 0.05]
mass = 0.05
frequency = 4.0
damping_ratio = 0.3
thickness = 0.03

[groups]
core = ["flesh_ball", "bump"]
""")
    sc = load_scene(x)
    assert sc.layer.names == ("flesh_ball", "bump", "jiggle")
    g = sc.layer.graph
    assert set(g.group_names) == {"core", "ball"}
    # the flesh point's skeleton is in its parent's group "ball", which blends with "core"
    assert _group_pairs(g, g.adjacency) == {frozenset(("core", "ball"))}
    assert len(sc.flesh_points) == 1 and sc.model.nbody == 3
    assert sc.layer.n_frames == 2 and sc.base_qpos_adr.tolist() == list(range(7))
    bump = sc.layer.skeletons[1]
    assert bump.kernel.e == pytest.approx(0.05) and bump.radii.tolist() == [0.05, 0.03]


def test_obstacles_none_keeps_mujoco_contact(tmp_path):
    x = _ball(tmp_path, '[contact]\nobstacles = "none"\n')
    sc = load_scene(x)
    assert sc.obstacle_geoms.size == 0
    d = mujoco.MjData(sc.model)
    for _ in range(500):
        mujoco.mj_step(sc.model, d)
    assert d.qpos[2] > 0.05  # resting on the floor through MuJoCo's contact


def test_relative_mesh_paths_resolve_with_flesh_points(tmp_path):
    (tmp_path / "assets").mkdir()
    (tmp_path / "assets" / "tet.obj").write_text(
        "v 0 0 0\nv 0.1 0 0\nv 0 0.1 0\nv 0 0 0.1\nf 1 3 2\nf 1 2 4\nf 1 4 3\nf 2 3 4\n")
    x = tmp_path / "m.xml"
    x.write_text("""<mujoco><compiler meshdir="assets"/>
<asset><mesh name="tet" file="tet.obj"/></asset>
<worldbody><body name="b"><freejoint/><geom type="mesh" mesh="tet"/>
<site name="flesh_b" size="0.05"/></body></worldbody></mujoco>""")
    x.with_suffix(".toml").write_text("""[[flesh_point]]
name = "p"
parent = "b"
mass = 0.01
frequency = 5.0
damping_ratio = 0.5
""")
    sc = load_scene(x)
    assert sc.model.nmesh == 1 and len(sc.flesh_points) == 1


# ------------------------------------------------------------------ errors
def test_missing_file(tmp_path):
    with pytest.raises(SceneError, match="nope.xml"):
        load_scene(tmp_path / "nope.xml")
    with pytest.raises(SceneError, match="bundled scenes: .*ball"):
        load_scene("bal")


def test_malformed_mjcf_carries_mujoco_line(tmp_path):
    x = tmp_path / "bad.xml"
    x.write_text('<mujoco>\n<worldbody>\n<body>\n<geom type="sphere" size="x"/>\n'
                 "</body></worldbody></mujoco>")
    with pytest.raises(SceneError) as e:
        load_scene(x)
    msg = str(e.value)
    assert "bad.xml" in msg and "line 4" in msg and "size" in msg


def test_unknown_body(tmp_path):
    x = _ball(tmp_path, '[[skeleton]]\nname = "s"\nbody = "bal"\nradius = 0.1\n')
    with pytest.raises(SceneError) as e:
        load_scene(x)
    msg = str(e.value)
    assert "ball.toml" in msg and "[[skeleton]][0].body" in msg and "'ball'" in msg


def test_wrong_type(tmp_path):
    x = _ball(tmp_path, '[contact]\npressure = "hard"\n')
    with pytest.raises(SceneError) as e:
        load_scene(x)
    assert str(e.value).endswith(
        'ball.toml: [contact].pressure: expected a number > 0, got "hard"')


def test_bad_points_shape(tmp_path):
    x = _ball(tmp_path, '[[skeleton]]\nname = "s"\nkind = "segment"\nbody = "ball"\n'
                        'points = [[0, 0], [1, 0, 0]]\nradius = 0.1\n')
    with pytest.raises(SceneError, match=r"ball.toml: \[\[skeleton\]\]\[0\].points: expected"):
        load_scene(x)


@pytest.mark.parametrize("toml, key", [
    ("[contact]\npresure = 1.0\n", "[contact]"),
    ("[contactt]\n", "top level"),
    ("[layer]\nisovalue = 0.5\nkernal = \"poly\"\n", "[layer]"),
])
def test_unknown_key(tmp_path, toml, key):
    x = _ball(tmp_path, toml)
    with pytest.raises(SceneError) as e:
        load_scene(x)
    msg = str(e.value)
    assert "ball.toml" in msg and key in msg and "unknown key" in msg and "valid keys" in msg


def test_unknown_obstacle_and_group(tmp_path):
    x = _ball(tmp_path, '[contact]\nobstacles = ["flor"]\n')
    with pytest.raises(SceneError, match=r"\[contact\]\.obstacles\[0\].*'floor'"):
        load_scene(x)
    x = _ball(tmp_path, '[exclude]\npairs = [["ball", "nothing"]]\n')
    with pytest.raises(SceneError, match=r"ball.toml: \[exclude\]\.pairs: unknown group"):
        load_scene(x)


def test_toml_syntax_error(tmp_path):
    x = _ball(tmp_path, "[contact\n")
    with pytest.raises(SceneError, match="ball.toml: TOML syntax error.*line 1"):
        load_scene(x)

"""Posing the base kinematically (section 2.3's last paragraph): a motion clip drives qpos, the
reaction forces no longer move the base, yet the layer still detects contacts and deforms, and
flesh points still jiggle. Also the per-frame mesh export."""

import numpy as np

from flesh.scene import load_scene
from flesh.sim import Simulation

XML = """<!-- A ball pushed into the floor by a motion clip. -->
<mujoco model="kball">
  <option timestep="0.002" integrator="implicitfast" gravity="0 0 -9.81"/>
  <worldbody>
    <geom name="floor" type="plane" size="1 1 0.1"/>
    <body name="ball" pos="0 0 0.3">
      <freejoint/>
      <geom type="sphere" size="0.1" mass="1"/>
      <site name="flesh_ball" type="sphere" size="0.1"/>
    </body>
  </worldbody>
</mujoco>
"""

TOML = """
[contact]
pressure = 1.25e5
damping = 1.2e4
[[flesh_point]]
name = "jiggle"
parent = "ball"
pos = [0.0, 0.0, 0.05]
mass = 0.05
frequency = 4.0
damping_ratio = 0.1
thickness = 0.04
[tracks]
motion = "clip.npy"
fps = 50.0
kinematic = true
interp = "linear"
[render]
skin = "marching_cubes"
resolution = 24
"""


def clip(n=50, fps=50.0):
    """The ball goes from 0.3 m down to 0.08 m (2 cm into the floor) in 0.6 s, then stays."""
    t = np.arange(n) / fps
    z = np.interp(t, [0.0, 0.6], [0.3, 0.08])
    q = np.zeros((n, 7))
    q[:, 2] = z
    q[:, 3] = 1.0
    return q


def test_kinematic_clip_poses_the_base_and_the_layer_still_deforms(tmp_path):
    (tmp_path / "kball.xml").write_text(XML)
    (tmp_path / "kball.toml").write_text(TOML)
    np.save(tmp_path / "clip.npy", clip())
    scene = load_scene(tmp_path / "kball.xml")
    sim = Simulation(scene, export_dir=tmp_path / "meshes", export_format="obj")
    adr = scene.base_qpos_adr
    jiggle = []
    contact_force = 0.0
    for _ in range(54):  # 0.9 s
        sim.render_frame()
        t = sim.data.time
        # the base sits where the clip says, whatever the (large) reaction force of the floor:
        # flesh does not move it
        assert np.allclose(sim.data.qpos[adr], scene.motion.sample(t), atol=1e-9)
        fp = sim.data.xpos[sim.model.body("jiggle").id] - sim.data.xpos[sim.model.body("ball").id]
        jiggle.append(fp[2])
        contact_force = max(contact_force, sum(float(p.force[2]) for p in sim.patches))
    # contact detected and large: the clip pushes 2 cm into the floor
    assert contact_force > 50.0
    # the flesh point lags the clip's motion and rings: its offset from the ball is not constant
    assert np.ptp(jiggle) > 1e-4
    # and each rendered frame wrote its skin
    files = sorted((tmp_path / "meshes").glob("ball_*.obj"))
    assert len(files) == 54
    import trimesh

    mesh = trimesh.load(files[-1], force="mesh")
    assert len(mesh.faces) > 100 and mesh.bounds[0][2] > -0.002  # flat on the floor, not below

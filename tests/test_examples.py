"""The README's own-loop snippet and every script in examples/ run here (headless; the
passive viewer itself only where a display exists), with their results held to physics."""

from __future__ import annotations

import importlib.util
import os
import re
import subprocess
import sys
from pathlib import Path

import mujoco
import numpy as np
import pytest

import flesh

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = ROOT / "examples"
BALL_E = 0.1  # m: the ball's flesh thickness (models/ball.toml)
VOLUME_TOL = 0.05  # the skin's volume against the rest volume of the layer: a resting
# contact flattens the ball by ~2 % (volume control off), marching cubes at 48^3 add ~1 %


def _example(name):
    spec = importlib.util.spec_from_file_location(f"example_{name}", EXAMPLES / f"{name}.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def readme_snippet() -> str:
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    section = text[text.index("## Python"):]
    return re.search(r"```python\n(.*?)```", section, re.S).group(1)


def test_readme_own_loop_snippet_runs(capsys):
    code = readme_snippet()
    assert "mj_step(model, data, nstep=" in code and len(code.splitlines()) <= 16
    ns = {}
    exec(compile(code, "README.md", "exec"), ns)  # noqa: S102 - the README's own code
    data, coat = ns["data"], ns["coat"]
    assert not flesh.attached() and mujoco.get_mjcb_control() is None, "detached"
    assert coat.step_count == 200 and coat.patches, "the ball reached the floor in 0.4 s"
    z = float(data.qpos[2])
    assert 0.0 < BALL_E - z < 0.5 * BALL_E, "resting on its flesh, sunk less than half of it"
    assert float(data.qpos[0]) > 0.0, "the user's push is in"
    assert abs(ns["skins"]["ball"].volume / coat.rest_part_volume.sum() - 1) < VOLUME_TOL
    assert capsys.readouterr().out.strip()


def test_own_loop_example():
    out = _example("own_loop").main(["--steps", "160", "--nstep", "10"])
    assert 0.0 < out["penetration"] < 0.5 * BALL_E, "in contact, sunk less than half"
    assert out["height"] < BALL_E + 0.01 and out["x"] > 0.0, "fell 0.2 m, pushed along +x"
    assert abs(out["skin_volume"] / out["rest_volume"] - 1.0) < VOLUME_TOL


@pytest.fixture(scope="module")
def ball_skin():
    xml = flesh.bundled_scenes()["ball"]
    model = mujoco.MjModel.from_xml_path(str(xml))
    data = mujoco.MjData(model)
    coat = flesh.attach(model, data, xml.with_suffix(".toml"))
    try:
        mujoco.mj_step(model, data, nstep=20)
        meshes = coat.meshes()
    finally:
        coat.detach()
    return model, data, meshes


def test_viewer_example_draws_the_skin_triangles(ball_skin):
    """Every triangle of the skin becomes one MuJoCo triangle geom with the mesh's corners."""
    draw = _example("viewer").draw_skins
    model, _, meshes = ball_skin
    mesh = meshes["ball"]
    scn = mujoco.MjvScene(model, maxgeom=len(mesh.faces) + 10)
    scn.ngeom = 5  # something was there: a user scene is replaced
    assert draw(scn, meshes) == len(mesh.faces)
    for i in (0, len(mesh.faces) // 2, len(mesh.faces) - 1):
        g = scn.geoms[i]
        mat = np.asarray(g.mat, dtype=float).reshape(3, 3)
        corners = [g.pos, g.pos + mat[:, 0] * g.size[0], g.pos + mat[:, 1] * g.size[1]]
        assert np.allclose(corners, mesh.vertices[mesh.faces[i]], atol=1e-6)  # float32 geoms
    small = mujoco.MjvScene(model, maxgeom=7)
    assert draw(small, meshes) == 7, "a full scene stops, no overflow"


@pytest.mark.skipif(not os.environ.get("DISPLAY"), reason="the passive viewer needs a display")
def test_viewer_example_runs_with_a_display():
    r = subprocess.run([sys.executable, str(EXAMPLES / "viewer.py"), "--seconds", "0.2"],
                       env={**os.environ, "PYTHONPATH": str(ROOT)}, capture_output=True,
                       text=True, timeout=600)
    assert r.returncode == 0, r.stderr


def test_gym_env_example():
    pytest.importorskip("gymnasium")
    mod = _example("gym_env")
    env = mod.FleshBallEnv(frame_skip=5)
    try:
        assert not env.coat.error
        obs, _ = env.reset(seed=0)
        assert obs.shape == (16,) and env.action_space.shape == (2,)
        up = []
        for _ in range(30):  # 0.3 s: the fall and the first contact (from 0.2 s)
            obs, reward, terminated, truncated, info = env.step(np.array([1.0, 0.0]))
            up.append(obs[15] if info["patches"] else 0.0)
        assert not terminated and max(up) > 0.0, "flesh pushed the ball up"
        m = float(np.sum(env.model.body_mass[1:]))
        assert max(up) < 20 * m * 9.81, "an impact force of the order of the weight"
        assert obs[0] > 0.0, "the agent's push moves the ball along +x"
    finally:
        env.close()
    assert mujoco.get_mjcb_control() is None
    assert mod.main(["--episodes", "1", "--steps", "2"])

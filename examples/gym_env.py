"""A gymnasium MuJoCo environment with flesh (``pip install flesh[gym]``): the soft ball,
pushed sideways by the agent, rolling and squashing on its flesh.

    python examples/gym_env.py [--episodes N] [--steps N]

The environment is an ordinary :class:`gymnasium.envs.mujoco.MujocoEnv`: gymnasium steps
MuJoCo with ``mj_step(model, data, nstep=frame_skip)``; flesh, attached once, computes its
contact forces inside every step. The observation carries flesh's contact force.
"""

from __future__ import annotations

import argparse

import mujoco
import numpy as np
from gymnasium import spaces
from gymnasium.envs.mujoco.mujoco_env import MujocoEnv

import flesh

PUSH = 2.0  # N: the largest sideways force of an action
TARGET_X = 0.3  # m: where the agent is rewarded for rolling the ball to


class FleshBallEnv(MujocoEnv):
    """Observation: ball qpos (7), qvel (6), flesh's contact force on the ball (3, N).
    Action: a horizontal force on the ball, in units of ``PUSH`` (2,)."""

    metadata = {"render_modes": ["human", "rgb_array", "depth_array"], "render_fps": 50}

    def __init__(self, frame_skip: int = 10, **kwargs):
        xml = flesh.bundled_scenes()["ball"]
        obs = spaces.Box(-np.inf, np.inf, shape=(16,), dtype=np.float64)
        timestep = mujoco.MjSpec.from_file(str(xml)).option.timestep
        self.metadata = {**self.metadata, "render_fps": round(1.0 / (timestep * frame_skip))}
        MujocoEnv.__init__(self, str(xml), frame_skip, obs, **kwargs)
        self.coat = flesh.attach(self.model, self.data, xml.with_suffix(".toml"))
        self.ball = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_BODY, "ball")

    def _set_action_space(self):
        self.action_space = spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float32)
        return self.action_space

    def step(self, action):
        self.data.xfrc_applied[self.ball, :2] = PUSH * np.clip(action, -1.0, 1.0)
        self.do_simulation(np.zeros(self.model.nu), self.frame_skip)
        self.coat.check()
        obs = self._get_obs()
        reward = -abs(float(self.data.qpos[0]) - TARGET_X)
        return obs, reward, False, False, {"patches": len(self.coat.patches)}

    def _get_obs(self):
        force = np.zeros(3)
        for p in self.coat.patches:
            for side in (p.forces1, p.forces2):
                force += side.force[side.body == self.ball].sum(axis=0)
        return np.concatenate([self.data.qpos, self.data.qvel, force])

    def reset_model(self):
        # contact state persists in the engine only while a contact lasts: the reset pose
        # (in the air) starts the next episode without one
        return self._get_obs()

    def close(self):
        self.coat.detach()
        super().close()


def main(argv=None) -> list[float]:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--episodes", type=int, default=2)
    ap.add_argument("--steps", type=int, default=50, help="env steps per episode")
    args = ap.parse_args(argv)
    env = FleshBallEnv()
    returns = []
    try:
        for ep in range(args.episodes):
            obs, _ = env.reset(seed=ep)
            total = 0.0
            for _ in range(args.steps):
                obs, reward, *_ = env.step(np.array([1.0, 0.0]))
                total += reward
            returns.append(total)
            print(f"episode {ep}: return {total:.3f}, contact force {obs[13:16].round(2)} N")
    finally:
        env.close()
    return returns


if __name__ == "__main__":
    main()

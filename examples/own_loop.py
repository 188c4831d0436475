"""flesh in a plain MuJoCo loop: the user owns the model, the data and the stepping.

    python examples/own_loop.py [--steps N] [--nstep K]

The bundled soft ball falls onto the floor; flesh's contact forces are computed inside every
``mj_step`` (MuJoCo's control callback) and added to the user's own ``xfrc_applied`` (here a
sideways push the user applies after the first contact).
"""

from __future__ import annotations

import argparse

import mujoco
import numpy as np

import flesh


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=500, help="physics steps (2 ms each)")
    ap.add_argument("--nstep", type=int, default=10, help="steps per mj_step call")
    args = ap.parse_args(argv)

    xml = flesh.bundled_scenes()["ball"]
    model = mujoco.MjModel.from_xml_path(str(xml))
    data = mujoco.MjData(model)
    coat = flesh.attach(model, data, xml.with_suffix(".toml"))
    ball = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "ball")
    deepest = 0.0
    for _ in range(args.steps // args.nstep):
        mujoco.mj_step(model, data, nstep=args.nstep)
        coat.check()  # an error inside mj_step (a diverged state) is raised here
        if coat.patches:
            deepest = max(deepest, max(p.max_penetration for p in coat.patches))
            data.xfrc_applied[ball, 0] = 0.5  # the user's own push, N along +x
    skins = coat.meshes()
    coat.detach()
    out = {"time": float(data.time), "height": float(data.qpos[2]), "x": float(data.qpos[0]),
           "penetration": deepest, "skin_volume": float(skins["ball"].volume),
           "rest_volume": float(np.sum(coat.rest_part_volume))}
    print(f"t = {out['time']:.3f} s: ball centre at z = {out['height']:.4f} m, pushed to "
          f"x = {out['x']:.4f} m; deepest contact {1e3 * deepest:.2f} mm; skin volume "
          f"{1e6 * out['skin_volume']:.0f} cm^3 (rest {1e6 * out['rest_volume']:.0f} cm^3)")
    return out


if __name__ == "__main__":
    main()

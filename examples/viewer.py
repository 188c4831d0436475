"""flesh in MuJoCo's own viewer: the user steps, the skins are drawn into the viewer's user
scene (``mujoco.viewer.launch_passive``). Needs a display.

    python examples/viewer.py [--seconds S]
"""

from __future__ import annotations

import argparse
import time

import mujoco
import numpy as np

import flesh

SKIN_RGBA = np.array([0.9, 0.55, 0.45, 1.0], dtype=np.float32)


def draw_skins(scene: mujoco.MjvScene, meshes: dict, rgba=SKIN_RGBA, append: bool = False
               ) -> int:
    """Draw the skins' triangles into a scene: the viewer's user scene (``viewer.user_scn``,
    replacing what was there) or, with ``append``, after the geoms already in a scene (a
    ``mujoco.Renderer``'s); returns the scene's geom count (at most its ``maxgeom``).

    A MuJoCo triangle geom spans ``pos``, ``pos + mat[:, 0] size[0]`` and
    ``pos + mat[:, 1] size[1]``: with size 1 and the edges as the first two columns of
    ``mat``, it is the mesh triangle itself.
    """
    if not append:
        scene.ngeom = 0
    for mesh in meshes.values():
        tri = mesh.vertices[mesh.faces]  # (F, 3, 3) world m
        for a, b, c in tri:
            if scene.ngeom >= scene.maxgeom:
                return scene.ngeom
            e1, e2 = b - a, c - a
            n = np.cross(e1, e2)
            n /= max(float(np.linalg.norm(n)), 1e-12)
            mat = np.column_stack([e1, e2, n])
            mujoco.mjv_initGeom(scene.geoms[scene.ngeom], mujoco.mjtGeom.mjGEOM_TRIANGLE,
                                np.ones(3), a, mat.ravel(), rgba)
            scene.ngeom += 1
    return scene.ngeom


def main(argv=None) -> None:
    import mujoco.viewer

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=10.0, help="simulated seconds")
    args = ap.parse_args(argv)
    xml = flesh.bundled_scenes()["ball"]
    model = mujoco.MjModel.from_xml_path(str(xml))
    data = mujoco.MjData(model)
    coat = flesh.attach(model, data, xml.with_suffix(".toml"))
    frame = 1.0 / 60.0
    with mujoco.viewer.launch_passive(model, data) as viewer:
        while viewer.is_running() and data.time < args.seconds:
            start = time.perf_counter()
            mujoco.mj_step(model, data, nstep=max(1, round(frame / model.opt.timestep)))
            coat.check()
            with viewer.lock():
                draw_skins(viewer.user_scn, coat.meshes())
            viewer.sync()
            time.sleep(max(0.0, frame - (time.perf_counter() - start)))
    coat.detach()


if __name__ == "__main__":
    main()

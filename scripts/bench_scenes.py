"""Scene benchmarks (issues 5.3/5.4): a 1000-particle soft substance rendered with a 64^3
marching-cubes skin and recorded, and the figure-3 block against a MuJoCo flexcomp 3D soft
body of 8x8x8 nodes (``models/block_flex.xml``) measured in the same run.

``bench_scenes() -> list[dict]`` rows ``{"name", "flesh_ms", "baseline_ms", "value",
"target", "ok"}``:

* ``substance_1000``: ms per rendered frame (physics steps + separation + volumes + skin +
  Rerun recording to a file); value = frames/s, target >= 30. No baseline (None).
* ``block_vs_flex``: ms of physics per 1/60 s of simulated time while the sphere is in the
  block: flesh = ``Simulation.step`` x steps_per_frame (contact, deformation, reaction
  forces; the block's volumes and skin are rendering, not dynamics), baseline = ``mj_step``
  of the flexcomp scene for 1/60 s; value = baseline / flesh, target >= 10. A second row
  ``block_frame`` gives the whole flesh frame (with volumes and skin) for reference.
"""

from __future__ import annotations

import itertools
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))


def substance_files(folder: Path, n_side=(10, 10, 10), s=0.03) -> Path:
    """Write a cube of n particles (MJCF + TOML like models/pliers) into folder."""
    bodies = []
    names = []
    n = np.asarray(n_side)
    for ijk in itertools.product(*(range(k) for k in n_side)):
        p = (np.asarray(ijk) - (n - 1) / 2) * s + np.array([0, 0, 0.013 + (n[2] - 1) / 2 * s])
        nm = f"p{ijk[0]}_{ijk[1]}_{ijk[2]}"
        names.append(nm)
        bodies.append(f'<body name="{nm}" pos="{p[0]:.5f} {p[1]:.5f} {p[2]:.5f}" '
                      f'childclass="particle"><joint name="{nm}_x" axis="1 0 0"/>'
                      f'<joint name="{nm}_y" axis="0 1 0"/><joint name="{nm}_z" axis="0 0 1"/>'
                      f'<geom/><site name="flesh_{nm}"/></body>')
    xml = f"""<mujoco model="substance1000"><option timestep="0.002"/>
<default><default class="particle"><joint type="slide"/>
<geom type="sphere" size="0.012" mass="0.01"/><site type="sphere" size="{s}"/>
</default></default>
<worldbody><geom name="floor" type="plane" size="2 2 0.05"/>{''.join(bodies)}</worldbody>
</mujoco>"""
    toml = f"""[layer]
influence = 2.5
[groups]
dough = [{', '.join(f'"flesh_{x}"' for x in names)}]
[blend]
auto = false
[contact]
pressure = 2000.0
obstacles = []
[volume]
enabled = true
alpha = 0.2
[substance]
groups = ["dough"]
stiffness = 100.0
rest = {s}
friction = 0.2
[render]
resolution = 64
"""
    (folder / "substance1000.xml").write_text(xml)
    (folder / "substance1000.toml").write_text(toml)
    return folder / "substance1000.xml"


def bench_substance(frames=5):
    from flesh.record import Recorder  # noqa: F401  (fails loudly if rerun is missing)
    from flesh.scene import load_scene
    from flesh.sim import Simulation

    with tempfile.TemporaryDirectory() as tmp:
        path = substance_files(Path(tmp))
        sc = load_scene(path)
        try:
            from flesh.record import Recorder
            rec = Recorder(Path(tmp) / "s.rrd")
        except Exception:  # noqa: BLE001  (a recorder with another signature: bench without)
            rec = None
        sim = Simulation(sc, recorder=rec)
        sim.render_frame()  # compile
        t = time.perf_counter()
        for _ in range(frames):
            sim.render_frame()
        ms = (time.perf_counter() - t) / frames * 1e3
    fps = 1e3 / ms
    return {"name": "substance_1000", "flesh_ms": ms, "baseline_ms": None, "value": fps,
            "target": 30.0, "ok": fps >= 30.0, "recorded": rec is not None}


def bench_block(frames=6):
    import mujoco

    from flesh.scene import load_scene
    from flesh.sim import Simulation

    sim = Simulation(load_scene("block"))
    while not sim.patches:  # run until the sphere is in the block
        sim.step()
    t = time.perf_counter()
    for _ in range(frames * sim.steps_per_frame):
        sim.step()
    flesh_ms = (time.perf_counter() - t) / frames * 1e3
    t = time.perf_counter()
    for _ in range(frames):
        sim.render_frame()
    frame_ms = (time.perf_counter() - t) / frames * 1e3
    m = mujoco.MjModel.from_xml_path(str(HERE.parent / "models" / "block_flex.xml"))
    d = mujoco.MjData(m)
    n = round(1 / 60 / m.opt.timestep)
    for _ in range(200):  # ball reaches the block
        mujoco.mj_step(m, d)
    t = time.perf_counter()
    for _ in range(frames * n):
        mujoco.mj_step(m, d)
    flex_ms = (time.perf_counter() - t) / frames * 1e3
    ratio = flex_ms / flesh_ms
    return [{"name": "block_vs_flex", "flesh_ms": flesh_ms, "baseline_ms": flex_ms,
             "value": ratio, "target": 10.0, "ok": ratio >= 10.0},
            {"name": "block_frame", "flesh_ms": frame_ms, "baseline_ms": flex_ms,
             "value": flex_ms / frame_ms, "target": None, "ok": None}]


def bench_scenes() -> list[dict]:
    os.environ.setdefault("NUMBA_NUM_THREADS", "1")
    return [*bench_block(), bench_substance()]


if __name__ == "__main__":
    for row in bench_scenes():
        print(row)

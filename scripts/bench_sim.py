"""Issue-4 targets: the coupled loop on the bundled character while its hand presses the belly.

Rows:
- flesh's own cost per physics step (layer pose, obstacles, contacts with deformation and
  forces, xfrc_applied), skins excluded, against MuJoCo's own mj_step1 + mj_step2 of the same
  steps; volume control runs at the render rate (not in this row);
- a whole rendered frame (8 physics steps, contacts, local volumes and their controllers, a
  ~20k-vertex tracked skin, the Rerun recording).
"""

from __future__ import annotations

import tempfile
import time
from pathlib import Path

import mujoco
import numpy as np

PRESS_TIME = 2.4  # s: the right hand is in the belly (models/character_keys.json)
SKIN_VERTICES = 20_000


def _advance(sim, t):
    while sim.data.time < t:
        sim.step()


def bench_sim(repeat_steps=200, repeat_frames=30):
    from flesh.record import Recorder
    from flesh.scene import load_scene
    from flesh.sim import Simulation

    scene = load_scene("character")
    sim = Simulation(scene)
    _advance(sim, PRESS_TIME)
    assert sim.patches, "the character's hand is not in contact at the press time"
    n_skel = sim.layer.n_skeletons
    m, d = sim.model, sim.data
    t_mj, t_all = [], []
    for _ in range(repeat_steps):
        t0 = time.perf_counter()
        sim.step()
        t_all.append(time.perf_counter() - t0)
        # MuJoCo alone on the same state (a copy, so flesh's run is untouched)
        d2 = mujoco.MjData(m)
        mujoco.mj_copyData(d2, m, d)
        t0 = time.perf_counter()
        mujoco.mj_step1(m, d2)
        mujoco.mj_step2(m, d2)
        t_mj.append(time.perf_counter() - t0)
    step_ms = float(np.median(t_all) * 1e3)
    mj_ms = float(np.median(t_mj) * 1e3)
    own_ms = step_ms - mj_ms
    rows = [dict(name=f"character step in contact ({n_skel} skeletons), flesh's own",
                 flesh_ms=own_ms, baseline_ms=mj_ms, value=len(sim.patches),
                 target="<= 0.6 ms per physics step", ok=own_ms <= 0.6)]

    # a whole frame with a ~20k-vertex tracked skin and recording
    with tempfile.TemporaryDirectory() as tmp:
        res = _resolution_for(scene, SKIN_VERTICES)
        rec = Recorder(Path(tmp) / "bench.rrd")
        sim = Simulation(scene, recorder=rec, skin="tracked", resolution=res, fps=62.5)
        nverts = sum(len(s.vertices) for s in sim.skins.values())
        _advance(sim, PRESS_TIME)
        ts = []
        for _ in range(repeat_frames):
            t0 = time.perf_counter()
            sim.render_frame()
            ts.append(time.perf_counter() - t0)
        rec.close()
    frame_ms = float(np.median(ts) * 1e3)
    rows.append(dict(name=f"character frame: {sim.steps_per_frame} steps + {nverts} vertex "
                          "tracked skin + volumes + recording",
                     flesh_ms=frame_ms, baseline_ms=None, value=1e3 / frame_ms,
                     target="<= 10 ms (>= 100 frames/s)", ok=frame_ms <= 10.0))
    rows += bench_lips(repeat_frames)
    return rows


def bench_lips(frames=60):
    """Issue-5 target: the lips with skins and recording, frames/s of 60 fps animation,
    timed over the utterance (visemes PP and aa: lip-lip contacts) after a warm-up frame."""
    from flesh.record import Recorder
    from flesh.scene import load_scene
    from flesh.sim import Simulation

    with tempfile.TemporaryDirectory() as tmp:
        rec = Recorder(Path(tmp) / "lips.rrd")
        sim = Simulation(load_scene("lips"), recorder=rec, fps=60.0)
        sim.render_frame()
        ts = []
        for _ in range(frames):
            t0 = time.perf_counter()
            sim.render_frame()
            ts.append(time.perf_counter() - t0)
        rec.close()
    ms = float(np.median(ts) * 1e3)
    return [dict(name=f"lips frame ({sim.skin_kind} skin + recording, "
                      f"{sim.steps_per_frame} steps)", flesh_ms=ms, baseline_ms=None,
                 value=1e3 / ms, target=">= 120 frames/s", ok=1e3 / ms >= 120.0)]


def _resolution_for(scene, n_vertices):
    """The tracked-skin resolution whose rest mesh has about n_vertices vertices."""
    from flesh.polygonize import skin_part

    layer = scene.layer
    r0 = 64
    v0 = sum(len(skin_part(layer, p.index, r0).vertices) for p in layer.parts)
    return int(round(r0 * np.sqrt(n_vertices / max(v0, 1))))


if __name__ == "__main__":
    for r in bench_sim():
        print(r)

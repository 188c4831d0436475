"""Runs that fail or stop keep everything: faults injected at a step (exit 3 naming the step,
the time and the quantity; recording verified; summary of the failing frame), compiled code
under Numba's bounds checking, the energy watchdog, exact frame times, snapshot keys,
signals at any moment, and determinism."""

import json
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import pytest
from faults import KINDS, handles_sigterm, inject

from flesh.cli import main
from flesh.record import read_rrd
from flesh.scene import load_scene
from flesh.sim import Simulation

ROOT = Path(__file__).resolve().parents[1]
BALL = ROOT / "models" / "ball.xml"
DT = 0.002  # the ball's timestep
FPS = 60.0  # the ball's render rate: 1 / (FPS DT) = 8.33 steps per frame
WORDS = {  # what the error line must name, per injected quantity (NaN/inf; 1e300)
    "qpos": ("qpos[0] of joint 'ball_free'", "qpos[0] of joint 'ball_free' = 1e+300"),
    "qvel": ("qvel[0] of joint 'ball_free'", "qvel[0] of joint 'ball_free' = 1e+300"),
    "eps": ("eps of skeleton 'flesh_ball'", "eps of skeleton 'flesh_ball'"),
    "frames": ("frame of body 'ball'", "frame of body 'ball'"),
    "wrench": ("xfrc_applied[1] of body 'ball'", "mjWARN_BADQACC"),
    "obstacle": ("obstacle 'floor' at [0.0, 0.0, 0.0] m has an invalid pose or velocity",
                 "obstacle 'floor' at [1e+300, 1e+300, 1e+300] m has an invalid pose"),
}


def _ball(dirpath: Path, name="b", xml_edit=None) -> str:
    xml = BALL.read_text()
    (dirpath / f"{name}.xml").write_text(xml_edit(xml) if xml_edit else xml)
    shutil.copy(BALL.with_suffix(".toml"), dirpath / f"{name}.toml")
    return f"{name}.xml"


def _frames_before(step: int) -> int:
    """Frames fully rendered before physics step ``step`` (1-based) runs: frame j - 1
    renders after round(j / (FPS DT)) steps."""
    j = 0
    while round((j + 1) / (FPS * DT)) <= step - 1:
        j += 1
    return j


def _error_line(err: str) -> list:
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert "Traceback" not in err
    assert len(lines) == 1 and lines[0].startswith("flesh: error: "), err
    return lines[0]


def _verify(rrd: Path) -> None:
    res = subprocess.run(["rerun", "rrd", "verify", str(rrd)], capture_output=True, text=True,
                         timeout=120)
    assert res.returncode == 0, res.stderr


CASES = [(k, v) for k in KINDS for v in ("nan", "inf", "1e300")]


@pytest.mark.parametrize("kind,value", CASES)
def test_fault_at_a_step_stops_with_its_step_time_and_quantity(tmp_path, monkeypatch, capsys,
                                                              kind, value):
    step = int(np.random.default_rng(CASES.index((kind, value))).integers(2, 34))
    monkeypatch.chdir(tmp_path)
    scene = _ball(tmp_path)
    with inject(kind, float(value), step):
        rc = main(["run", scene, "--frames", "5", "--out", "f.rrd", "--summary", "f.json",
                   "--no-progress"])
    line = _error_line(capsys.readouterr().err)
    assert rc == 3
    assert f"at step {step} (t = {(step - 1) * DT:.4f} s)" in line, line
    assert WORDS[kind][value == "1e300"] in line, line
    s = json.loads((tmp_path / "f.json").read_text())
    assert s["stopped_step"] == step and s["steps"] == step
    assert s["stopped_time"] == pytest.approx((step - 1) * DT, abs=1e-12)
    assert s["frames"] == _frames_before(step)
    _verify(tmp_path / "f.rrd")
    got = read_rrd(tmp_path / "f.rrd")
    assert got.get("world/skin/ball", set()) == set(range(s["frames"]))


def test_the_failing_frame_is_summarised(tmp_path, monkeypatch, capsys):
    """A wrench of 1e300 N after the ball landed: the summary's largest force is the contact
    force of the failing frame's steps (the ball rests on the floor: about its weight)."""
    monkeypatch.chdir(tmp_path)
    scene = _ball(tmp_path)
    step = 330  # the ball touches the floor at about step 160
    with inject("wrench", 1e300, step):
        rc = main(["run", scene, "--frames", "60", "--out", "w.rrd", "--summary", "w.json",
                   "--no-progress"])
    assert rc == 3
    line = _error_line(capsys.readouterr().err)
    assert f"at step {step} (t = {(step - 1) * DT:.4f} s)" in line and "BADQACC" in line
    s = json.loads((tmp_path / "w.json").read_text())
    assert s["steps"] == step and s["frames"] == _frames_before(step)
    assert s["max_force"] > 9.81 * 0.5  # the contact held the 1 kg ball up


def test_energy_watchdog_stops_a_run_that_gains_energy(tmp_path, monkeypatch, capsys):
    """A steady 50 N push up on the 1 kg ball does work 50 N x 20 m/s^2 t^2 (1000 t^2 J), far
    more than the scene's inputs (none) inject: the run stops with exit 3 once that exceeds
    the watchdog's bound (about 77 J for the ball: t ~ 0.28 s, frame ~16); the same scene
    unpushed runs to the end."""
    from flesh import sim as sim_mod

    monkeypatch.chdir(tmp_path)
    scene = _ball(tmp_path)
    orig = sim_mod.Simulation._wrenches

    def pushed(self, patches):
        w = orig(self, patches)
        w[self.owned_bodies, 2] += 50.0
        return w

    monkeypatch.setattr(sim_mod.Simulation, "_wrenches", pushed)
    rc = main(["run", scene, "--frames", "40", "--out", "e.rrd", "--summary", "e.json",
               "--no-progress"])
    line = _error_line(capsys.readouterr().err)
    assert rc == 3 and "mechanical energy rose" in line, line
    s = json.loads((tmp_path / "e.json").read_text())
    t = s["stopped_time"]
    assert 1000.0 * t**2 > 77.0 > 1000.0 * (t - 2.0 / FPS) ** 2  # stopped within a frame
    monkeypatch.setattr(sim_mod.Simulation, "_wrenches", orig)
    rc = main(["run", scene, "--frames", "40", "--out", "e2.rrd", "--no-progress"])
    assert rc == 0


def test_frames_render_at_exact_times_k_over_fps():
    """60 fps with a 2 ms step: frame k at the step nearest (k + 1) / 60 (8 or 9 steps
    apart), never drifting (the old rounding gave 62.5 fps)."""
    sim = Simulation(load_scene("ball"), resolution=16)
    times = np.array([sim.render_frame().time for _ in range(13)])
    want = (np.arange(13) + 1) / FPS
    assert np.all(np.abs(times - want) <= DT / 2 + 1e-12), times - want
    steps = np.diff(np.round(np.concatenate([[0.0], times]) / DT))
    assert set(steps) == {8.0, 9.0}
    assert sim.step_count == round(13 / (FPS * DT))


def test_render_rate_beyond_the_physics_rate_is_refused():
    from flesh.errors import SpecError

    with pytest.raises(SpecError, match="physics rate"):
        Simulation(load_scene("ball"), fps=1000.0)


def test_snapshot_keys_at_time_zero_run(tmp_path, monkeypatch, capsys):
    """``<size nkey="5"/>`` gives five keys at t = 0 (community models ship them): poses, not
    an animation."""
    monkeypatch.chdir(tmp_path)
    scene = _ball(tmp_path, xml_edit=lambda x: x.replace("<worldbody>",
                                                         '<size nkey="5"/>\n  <worldbody>'))
    rc = main(["run", scene, "--frames", "2", "--out", "k.rrd", "--no-progress"])
    assert rc == 0, capsys.readouterr().err
    sim = Simulation(load_scene(tmp_path / scene), resolution=16)
    assert sim.model.nkey == 5 and not sim.channels.ctrl and not sim.channels.mocap


def test_determinism_summaries_and_exported_meshes(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    scene = _ball(tmp_path)
    out = []
    for run in ("a", "b"):
        assert main(["run", scene, "--frames", "24", "--out", f"{run}.rrd", "--export", run,
                     "--summary", f"{run}.json", "--no-progress"]) == 0
        s = json.loads((tmp_path / f"{run}.json").read_text())
        for k in ("wall_time", "real_time_factor", "frames_per_second", "recording"):
            s.pop(k)
        files = sorted((tmp_path / run).iterdir())
        out.append((s, [f.name for f in files], [f.read_bytes() for f in files]))
    assert out[0][0] == out[1][0]
    assert out[0][1] == out[1][1] and len(out[0][1]) == 24
    assert out[0][2] == out[1][2]


BOUNDSCHECK_DRIVER = r"""
import sys
import numpy as np
sys.path.insert(0, sys.argv[1])
from faults import inject
from flesh.cli import main
from flesh.errors import SpecError
from flesh.field import build_grid, eval_points
from flesh.polygonize import skin_part
from flesh.scene import load_scene

L = load_scene("ball").layer
pts = np.array([[0.0, 0.0, 0.5], [np.nan, 0.0, 0.0], [1e300, -1e300, 0.0]])
for bad in (np.nan, np.inf, 1e300, -1e300):
    prims = L.prims.copy()
    prims[:, 1:4] = bad
    eps = np.full(L.n_skeletons, bad)
    for p, e in ((prims, L.eps), (L.prims, eps), (prims, eps)):
        grid = build_grid(p, L.prim_skel, L.kern, e, np.zeros(len(p)), 0.5, 48)
        assert grid[1].min() >= 1 and grid[1].max() <= 49, grid[1]
        slot = np.zeros(L.n_skeletons, dtype=np.int64)
        eval_points(pts, *grid, p, L.prim_skel, L.kern, e, slot, 1)
    L.eps[:] = bad  # bypassing set_eps, as the issue did
    L._update_grid()
    try:
        skin_part(L, 0, 16)
    except SpecError as exc:
        print("skin refused:", exc)
    L.eps[:] = 0.0
    L._update_grid()
print("grid ok")
print("rc", main(["run", "m.xml", "--track", "huge.csv", "--frames", "4", "--out", "bc2.rrd",
                  "--no-progress"]))
"""
# bounds-checked kernels are cached apart from the normal ones (same source, other flags):
# the first session compiles them (about 1.5 min of CPU), later ones reuse them
BOUNDSCHECK_CACHE = Path(tempfile.gettempdir()) / "flesh-numba-boundscheck-cache"


def test_faults_under_numba_boundscheck(tmp_path):
    """The original heap corruption (a mocap track from 1.7e308 to -1.7e308, through the
    command), and eps = NaN written past ``set_eps`` with the grid builder, the field and the
    skin fed NaN, inf and +-1e300 directly. Under ``NUMBA_BOUNDSCHECK=1`` an out-of-bounds
    index raises instead of corrupting memory. (One subprocess, one scenario per kind: the
    in-process fault tests cover the other quantities.)"""
    _ball(tmp_path)
    _ball(tmp_path, "m", lambda x: x.replace(
        "</worldbody>", '  <body name="target" mocap="true" pos="0.5 0 1"/>\n  </worldbody>'))
    (tmp_path / "huge.csv").write_text(
        "time,channel,value\n0.0,mocap/target/x,1.7e308\n1.0,mocap/target/x,-1.7e308\n")
    env = dict(os.environ, NUMBA_BOUNDSCHECK="1", NUMBA_CACHE_DIR=str(BOUNDSCHECK_CACHE),
               NUMBA_NUM_THREADS="1", MUJOCO_GL="egl",
               PYTHONPATH=os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")]))
    res = subprocess.run([sys.executable, "-c", BOUNDSCHECK_DRIVER, str(Path(__file__).parent)],
                         cwd=tmp_path, capture_output=True, text=True, env=env, timeout=1200)
    assert res.returncode == 0, res.stderr[-3000:]
    assert "grid ok" in res.stdout and "IndexError" not in res.stderr
    # NaN, inf, -1e300 eps: no grid to sample (1e300 gives a finite box and an empty skin)
    assert res.stdout.count("skin refused") == 3, res.stdout
    assert res.stdout.count("rc 3") == 1, res.stdout
    errs = [ln for ln in res.stderr.splitlines() if ln.startswith("flesh: error:")]
    assert "at step 1 (t = 0.0000 s)" in errs[0] and "mocap_pos[0] of body 'target'" in errs[0]
    _verify(tmp_path / "bc2.rrd")


SIGNALS = [(s, t) for s in ("SIGINT", "SIGTERM") for t in (0.5, 0.9, 1.5, "mid")]


@pytest.mark.parametrize("sig,when", SIGNALS)
def test_signal_at_any_moment_keeps_recording_and_summary(tmp_path, sig, when):
    _ball(tmp_path)
    env = dict(os.environ, NUMBA_NUM_THREADS="1", MUJOCO_GL="egl",
               PYTHONPATH=os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")]))
    rrd = tmp_path / "s.rrd"
    proc = subprocess.Popen([sys.executable, "-m", "flesh.cli", "run", "b.xml", "--frames",
                             "100000", "--out", "s.rrd", "--summary", "s.json",
                             "--no-progress"], cwd=tmp_path, env=env,
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    t0 = time.perf_counter()
    # before flesh's handler is installed the interpreter is still starting (Python's own
    # SIGINT behaviour): on a loaded machine that can outlast 0.5 s, so wait for it
    while proc.poll() is None and not handles_sigterm(proc.pid):
        time.sleep(0.01)
    if when == "mid":  # frames are being written
        while proc.poll() is None and (not rrd.exists() or rrd.stat().st_size < 200_000):
            time.sleep(0.05)
    else:
        time.sleep(max(0.0, when - (time.perf_counter() - t0)))
    proc.send_signal(getattr(signal, sig))
    t1 = time.perf_counter()
    _, err = proc.communicate(timeout=300)
    print(f"{sig} at {when}: ended {time.perf_counter() - t1:.2f} s after the signal")
    assert proc.returncode == {"SIGINT": 130, "SIGTERM": 143}[sig], err
    assert "Traceback" not in err
    s = json.loads((tmp_path / "s.json").read_text())
    assert s["stopped"] == "interrupted"
    if when == "mid":
        assert s["frames"] > 0
    _verify(rrd)
    assert read_rrd(rrd).get("world/skin/ball", set()) == set(range(s["frames"]))


@pytest.mark.parametrize("skin", ["marching_cubes", "tracked"])
def test_earlier_frames_skins_are_freed_in_a_long_run(skin):
    """A ``trimesh.Trimesh`` refers to itself and is freed only by Python's cycle collector,
    which reaches the old generation a frame's skins end up in rarely (a long run's memory
    grew by them). A frame's skins are plain arrays (:class:`flesh.polygonize.SkinArrays`),
    for marching cubes as for a tracked skin: with automatic collection off (and no
    collection by the engine), only the last frame's arrays are alive after 121 frames, the
    earlier ones freed as soon as the next frame replaced them."""
    import gc
    import weakref

    sim = Simulation(load_scene("ball"), recorder=None, skin=skin, resolution=24)
    sim.render_frame()  # a first frame compiles what a cold cache lacks (its garbage is cyclic)
    n = 121
    refs = []
    gc.collect()
    gc.disable()
    try:
        for _ in range(n):
            sim.render_frame()
            refs.append([weakref.ref(a) for m in sim.last_meshes.values()  # (tracked:
                         for a in (m.vertices, m.vertex_normals)  # faces are fixed)
                         + ((m.faces,) if skin == "marching_cubes" else ())])
        alive = [k for k, frame in enumerate(refs) if any(r() is not None for r in frame)]
    finally:
        gc.enable()
    assert all(refs)  # every frame had a skin
    assert alive == [n - 1]

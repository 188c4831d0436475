"""The flesh command as a user types it: default run, auto-coat, bad input, divergence."""

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from flesh.record import read_rrd

DATA = Path(__file__).parent / "data"
BALL = Path(__file__).parents[1] / "models" / "ball.xml"


def flesh(*args, cwd):
    env = dict(os.environ, NUMBA_NUM_THREADS="1", MUJOCO_GL="egl")
    return subprocess.run([sys.executable, "-m", "flesh.cli", *map(str, args)], cwd=cwd,
                          capture_output=True, text=True, env=env, timeout=600)


def one_error_line(res):
    lines = [ln for ln in res.stderr.splitlines() if ln.strip()]
    assert res.returncode == 2, (res.returncode, res.stderr)
    assert "Traceback" not in res.stderr
    assert len(lines) == 1 and lines[0].startswith("flesh: error: "), res.stderr
    return lines[0]


def test_run_with_no_argument_writes_flesh_rrd(tmp_path):
    res = flesh("run", "--frames", "6", cwd=tmp_path)
    assert res.returncode == 0, res.stderr
    rrd = tmp_path / "flesh.rrd"
    assert rrd.is_file()
    got = read_rrd(rrd)
    skins = [k for k in got if k.startswith("world/skin/")]
    assert skins and all(got[k] == set(range(6)) for k in skins)
    assert "real-time factor" in res.stdout


def test_the_command_skips_the_teardown_after_writing_everything(tmp_path):
    # `flesh run` as the command (main() reading sys.argv) leaves with os._exit once the
    # recording, the summary and the table are written: an atexit handler never runs, yet the
    # file holds every frame of the plots and body transforms (buffered until
    # Recorder.close) and stdout the summary table
    code = ("import atexit, sys; atexit.register(lambda: print('TEARDOWN', flush=True)); "
            "from flesh.cli import main; sys.exit(main())")
    env = dict(os.environ, NUMBA_NUM_THREADS="1", MUJOCO_GL="egl")
    res = subprocess.run([sys.executable, "-c", code, "run", "ball", "--frames", "4", "--out",
                          "b.rrd", "--summary", "b.json"], cwd=tmp_path, capture_output=True,
                         text=True, env=env, timeout=600)
    assert res.returncode == 0, res.stderr
    assert "TEARDOWN" not in res.stdout
    assert "real-time factor" in res.stdout and "b.rrd" in res.stdout
    assert json.loads((tmp_path / "b.json").read_text())["frames"] == 4
    got = read_rrd(tmp_path / "b.rrd")
    for key in ("plots/energy/kinetic", "plots/volume/total", "ball/tf", "world/skin/ball"):
        assert got[key] == set(range(4)), key
    # in-process (main(argv)) the caller's interpreter goes on
    probe = subprocess.run([sys.executable, "-c", code.replace("main()", "main(sys.argv[1:])"),
                            "run", "ball", "--frames", "1", "--out", "c.rrd"], cwd=tmp_path,
                           capture_output=True, text=True, env=env, timeout=600)
    assert probe.returncode == 0 and "TEARDOWN" in probe.stdout, probe.stderr


def test_run_auto_coats_an_unmodified_humanoid(tmp_path):
    shutil.copytree(DATA, tmp_path / "data")
    res = flesh("run", "data/dm_humanoid.xml", "--frames", "5", "--out", "h.rrd",
                "--summary", "h.json", cwd=tmp_path)
    assert res.returncode == 0, res.stderr
    summary = json.loads((tmp_path / "h.json").read_text())
    assert summary["frames"] == 5 and summary["warnings"] == 0
    assert any(k.startswith("world/skin/") for k in read_rrd(tmp_path / "h.rrd"))


def test_scenes_lists_the_bundled_scenes(tmp_path):
    res = flesh("scenes", cwd=tmp_path)
    assert res.returncode == 0
    assert "ball" in res.stdout and "(default)" in res.stdout


def test_coat_writes_a_loadable_description(tmp_path):
    shutil.copytree(DATA, tmp_path / "data")
    res = flesh("coat", "data/dm_humanoid.xml", "-o", "data/dm_humanoid.toml", cwd=tmp_path)
    assert res.returncode == 0, res.stderr
    text = (tmp_path / "data" / "dm_humanoid.toml").read_text()
    assert "[[skeleton]]" in text
    res = flesh("run", "data/dm_humanoid.xml", "--frames", "2", "--out", "c.rrd", cwd=tmp_path)
    assert res.returncode == 0, res.stderr


def ball_scene(tmp_path, toml_edit=None, xml_edit=None):
    xml = BALL.read_text()
    toml = BALL.with_suffix(".toml").read_text()
    if xml_edit:
        xml = xml_edit(xml)
    if toml_edit:
        toml = toml_edit(toml)
    (tmp_path / "b.xml").write_text(xml)
    (tmp_path / "b.toml").write_text(toml)
    return "b.xml"


BAD = {
    "missing file": (lambda p: "nowhere.xml", ["nowhere.xml"]),
    "malformed MJCF": (lambda p: ball_scene(p, xml_edit=lambda x: x.replace("</worldbody>", "")),
                       ["b.xml", "Line number=14"]),
    "unknown body": (lambda p: ball_scene(p, toml_edit=lambda t: t + '\n[[flesh_point]]\nname = '
                                          '"j"\nparent = "bal"\nmass = 0.1\nfrequency = 2.0\n'
                                          'damping_ratio = 0.2\n'), ["b.toml", "bal"]),
    "wrong TOML type": (lambda p: ball_scene(p, toml_edit=lambda t: t.replace(
        "pressure = 1.25e5", 'pressure = "hard"')), ["b.toml", "pressure", "hard"]),
    "unknown scene": (lambda p: "baal", ["baal", "ball"]),
}


@pytest.mark.parametrize("case", sorted(BAD))
def test_bad_input_gives_exit_2_and_one_clear_line(tmp_path, case):
    make, words = BAD[case]
    res = flesh("run", make(tmp_path), "--frames", "2", "--out", "x.rrd", cwd=tmp_path)
    line = one_error_line(res)
    for w in words:
        assert w in line, line


def test_bad_track_files_give_exit_2(tmp_path):
    (tmp_path / "t.csv").write_text(
        "time,channel,value\n0.0,ctrl/a,1\n0.5,ctrl/a,2\n0.4,ctrl/a,3\n")
    line = one_error_line(flesh("run", "ball", "--track", "t.csv", "--frames", "2", cwd=tmp_path))
    assert "t.csv" in line and "increasing" in line
    (tmp_path / "v.json").write_text(json.dumps(
        {"keys": [{"time": 0.0, "viseme": "PP", "weight": 1.0},
                  {"time": 0.2, "viseme": "XX", "weight": 1.0}]}))
    line = one_error_line(flesh("run", "ball", "--track", "v.json", "--frames", "2", cwd=tmp_path))
    assert "XX" in line
    (tmp_path / "u.csv").write_text("time,channel,value\n0.0,ctrl/nope,1\n0.5,ctrl/nope,2\n")
    line = one_error_line(flesh("run", "ball", "--track", "u.csv", "--frames", "2", cwd=tmp_path))
    assert "nope" in line


def test_wrong_arguments_exit_2(tmp_path):
    res = flesh("run", "--frames", "-3", cwd=tmp_path)
    assert res.returncode == 2 and "--frames" in res.stderr and "Traceback" not in res.stderr
    res = flesh("run", "--fps", "abc", cwd=tmp_path)
    assert res.returncode == 2 and "--fps" in res.stderr


def test_divergence_stops_with_step_and_time_and_keeps_the_recording(tmp_path):
    # a 50 ms step: the contact (omega ~ 63 rad/s) is beyond the explicit stability limit
    # omega dt < 2 (absurd pressures such as 1e20 are now refused at load, exit 2)
    scene = ball_scene(tmp_path, xml_edit=lambda x: x.replace('timestep="0.002"',
                                                                'timestep="0.05"'))
    res = flesh("run", scene, "--frames", "60", "--fps", "20", "--out", "d.rrd", cwd=tmp_path)
    assert res.returncode == 3, res.stderr
    assert "Traceback" not in res.stderr
    line = [ln for ln in res.stderr.splitlines() if ln.startswith("flesh: error:")][0]
    assert "step" in line and "t = " in line and "d.rrd" in line
    frames = read_rrd(tmp_path / "d.rrd")["world/skin/ball"]
    assert len(frames) > 0 and frames == set(range(len(frames)))

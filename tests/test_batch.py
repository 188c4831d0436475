"""``flesh batch``: a plan of clips x parameter values run on worker processes or Ray gives
what ``flesh run`` gives for each run; failures, crashes, kills and bad plans are contained.

The scene is the bundled figure-3 ``block``; each clip is a tiny track file written here that
poses the sphere's slide joint a few centimetres into the block, so every run is in contact
from its first step and lasts 3 frames.
"""

import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from flesh import batch
from flesh.cli import main

BLOCK = Path(__file__).parents[1] / "models" / "block.xml"
FRAMES = 3
PRESSURES = (4000.0, 8000.0)
DEPTHS = (0.14, 0.15, 0.16)  # slide joint offsets, m: 2-4 cm into the block
RESOLUTION = 32  # a coarse skin keeps each run well under a second of simulation
FORCE_RTOL = 1e-9  # posed kinematically, the contact region does not depend on the pressure
KILL_TIMEOUT = 600  # s, generous: the machine is shared and the first worker loads Numba


def write_clip(path, depth, channel="qpos/ball_slide"):
    path.write_text(f"time,channel,value\n0.0,{channel},{-depth}\n1.0,{channel},{-depth}\n")
    return path


def write_plan(folder, clips="clips/*.csv", pressures=PRESSURES, out="runs", extra=""):
    values = ", ".join(repr(p) for p in pressures)
    text = (f'scene = "{BLOCK}"\nframes = {FRAMES}\nout = "{out}"\n'
            f'outputs = ["summary", "export"]\nclips = {json.dumps(clips)}\n{extra}\n'
            f'[set]\n"render.resolution" = {RESOLUTION}\n'
            f'[sweep]\n"contact.pressure" = [{values}]\n')
    plan = folder / "plan.toml"
    plan.write_text(text)
    return plan


def comparable(summary: dict) -> dict:
    """A summary without what measures the machine or names a path (the recording; the
    scene file, which the serial runs read from a copy beside their edited TOML)."""
    return {k: v for k, v in summary.items()
            if k not in batch.WALL_FIELDS + ("recording", "scene_file")}


def meshes(folder: Path) -> dict:
    return {p.name: p.read_bytes() for p in sorted(folder.glob("*.ply"))}


@pytest.fixture(scope="module")
def local(tmp_path_factory):
    """The 6-run plan (3 clips x 2 pressures) on 2 local workers."""
    root = tmp_path_factory.mktemp("batch")
    (root / "clips").mkdir()
    for i, d in enumerate(DEPTHS):
        write_clip(root / "clips" / f"press{i}.csv", d)
    plan = write_plan(root)
    rc = main(["batch", str(plan), "--workers", "2", "--no-progress"])
    table = json.loads((root / "runs" / "results.json").read_text())
    return root, plan, rc, table["runs"]


def test_local_batch_of_six_runs_equals_flesh_run_of_each(local, tmp_path):
    root, plan, rc, rows = local
    assert rc == 0 and len(rows) == 6 and all(r["status"] == "ok" for r in rows)
    toml = BLOCK.with_suffix(".toml").read_text()
    for r in rows:
        # the same run by hand: a copy of the scene whose TOML holds the swept value
        pressure = r["params"]["contact.pressure"]
        here = tmp_path / r["run"]
        here.mkdir()
        shutil.copy(BLOCK, here / "block.xml")
        edited = toml.replace("pressure = 4000.0", f"pressure = {pressure!r}").replace(
            "resolution = 64", f"resolution = {RESOLUTION}")
        assert edited.count(f"resolution = {RESOLUTION}") == 1
        (here / "block.toml").write_text(edited)
        assert main(["run", str(here / "block.xml"), "--track", str(root / "clips" / r["clip"]),
                     "--frames", str(FRAMES), "--out", str(here / "r.rrd"), "--summary",
                     str(here / "s.json"), "--export", str(here / "m"), "--no-progress"]) == 0
        serial = json.loads((here / "s.json").read_text())
        mine = json.loads(Path(r["summary"]).read_text())
        assert comparable(mine) == comparable(serial)
        got, want = meshes(Path(r["export"])), meshes(here / "m")
        assert len(want) == FRAMES and got == want
        assert serial["frames"] == FRAMES and serial["max_compression"] > 0.01
    # the sweep reached the contact model: reaction force = pressure * (f - c) over the
    # same (kinematically posed) contact region, so it doubles with the pressure
    by = {(r["clip"], r["params"]["contact.pressure"]): r for r in rows}
    for i in range(len(DEPTHS)):
        lo, hi = by[(f"press{i}.csv", PRESSURES[0])], by[(f"press{i}.csv", PRESSURES[1])]
        assert hi["max_force"] == pytest.approx(2 * lo["max_force"], rel=FORCE_RTOL)
        assert hi["max_compression"] == lo["max_compression"]
    # deeper clips press harder
    forces = [by[(f"press{i}.csv", PRESSURES[0])]["max_force"] for i in range(len(DEPTHS))]
    assert forces == sorted(forces) and forces[0] < forces[-1]
    csv_lines = (root / "runs" / "results.csv").read_text().splitlines()
    assert len(csv_lines) == 7 and "contact.pressure" in csv_lines[0]


def test_ray_engine_gives_the_same_table(local, tmp_path):
    ray = pytest.importorskip("ray", reason="the 'ray' extra is not installed")
    root, _, _, rows = local
    (tmp_path / "clips").symlink_to(root / "clips")
    plan = write_plan(tmp_path)  # the same runs, writing elsewhere
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    try:
        got = batch.execute(batch.load_plan(plan), engine="ray")
    finally:
        ray.shutdown()
    assert [r["run"] for r in got] == [r["run"] for r in rows]
    for a, b in zip(got, rows, strict=True):
        assert a["status"] == "ok", a["reason"]
        assert comparable(json.loads(Path(a["summary"]).read_text())) == comparable(
            json.loads(Path(b["summary"]).read_text()))
        assert meshes(Path(a["export"])) == meshes(Path(b["export"]))
        keep = set(a) - {"wall_time", "real_time_factor", "folder", "summary", "export"}
        assert {k: a[k] for k in keep} == {k: b[k] for k in keep}


def test_a_broken_clip_fails_alone_with_its_reason(tmp_path):
    (tmp_path / "clips").mkdir()
    write_clip(tmp_path / "clips" / "good.csv", DEPTHS[0])
    write_clip(tmp_path / "clips" / "broken.csv", DEPTHS[0], channel="qpos/no_such_joint")
    plan = write_plan(tmp_path, pressures=PRESSURES[:1])
    assert main(["batch", str(plan), "--no-progress"]) == 1
    rows = {r["clip"]: r for r in json.loads((tmp_path / "runs" / "results.json").read_text())
            ["runs"]}
    assert rows["broken.csv"]["status"] == "failed"
    assert "no_such_joint" in rows["broken.csv"]["reason"]
    assert "\n" not in rows["broken.csv"]["reason"]
    good = rows["good.csv"]
    assert good["status"] == "ok" and good["frames"] == FRAMES and good["max_force"] > 0
    assert len(meshes(Path(good["export"]))) == FRAMES


def die_on_two(x):
    """A task whose worker process dies (as a segfault or an OOM kill would)."""
    if x == 2:
        os._exit(7)
    return {"item": x, "pid": os.getpid()}


def test_a_dead_worker_costs_only_its_own_task():
    got = []
    batch.map_local(die_on_two, [1, 2, 3, 4, 5], 2, got.append,
                    crashed=lambda item, why: {"item": item, "crashed": why})
    by = {r["item"]: r for r in got}
    assert sorted(by) == [1, 2, 3, 4, 5] and len(got) == 5
    assert set(by[2]) == {"item", "crashed"} and "died (exit code 7)" in by[2]["crashed"]
    assert all("pid" in by[i] for i in (1, 3, 4, 5))


def test_local_workers_are_reused():
    got = []
    batch.map_local(die_on_two, [1, 3, 4, 5, 6, 7], 2, got.append)
    assert sorted(r["item"] for r in got) == [1, 3, 4, 5, 6, 7]
    assert len({r["pid"] for r in got}) <= 2


def test_resume_after_a_killed_batch_runs_only_the_missing_runs(tmp_path):
    (tmp_path / "clips").mkdir()
    for i, d in enumerate(DEPTHS):
        write_clip(tmp_path / "clips" / f"press{i}.csv", d)
    plan = write_plan(tmp_path, pressures=PRESSURES[:1])  # 3 runs, one at a time
    env = dict(os.environ, NUMBA_NUM_THREADS="1", MUJOCO_GL="egl")
    proc = subprocess.Popen([sys.executable, "-m", "flesh.cli", "batch", str(plan),
                             "--workers", "1", "--no-progress"], cwd=tmp_path, env=env,
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                            start_new_session=True)
    markers = lambda: sorted((tmp_path / "runs").glob(f"*/{batch.MARKER}"))
    t0 = time.monotonic()
    try:
        while not markers() and proc.poll() is None:
            assert time.monotonic() - t0 < KILL_TIMEOUT, "the batch made no progress"
            time.sleep(0.05)
    finally:
        os.killpg(proc.pid, signal.SIGKILL)  # the batch, its forkserver and its workers
        proc.wait()
    done = {m.parent.name: m.stat().st_mtime_ns for m in markers()}
    assert 1 <= len(done) < 3, done
    assert not (tmp_path / "runs" / "results.json").exists()  # it did not get to the end
    assert main(["batch", str(plan), "--resume", "--workers", "2", "--no-progress"]) == 0
    rows = json.loads((tmp_path / "runs" / "results.json").read_text())["runs"]
    assert len(rows) == 3 and all(r["status"] == "ok" for r in rows)
    assert {r["run"] for r in rows if r["resumed"]} == set(done)
    for name, mtime in done.items():  # the finished runs were not run again
        assert (tmp_path / "runs" / name / batch.MARKER).stat().st_mtime_ns == mtime
    assert len(markers()) == 3


BAD_PLANS = {
    "unknown plan key": ('framez = 3\n', ["framez", "frames"]),
    "sweep over a key not in the schema": ('[sweep]\n"contact.presure" = [1.0, 2.0]\n',
                                           ["[sweep]", "contact.presure", "pressure"]),
    "sweep over a table not in the schema": ('[sweep]\n"contcat.pressure" = [1.0]\n',
                                             ["contcat.pressure", "contact"]),
    "a value the schema refuses": ('[sweep]\n"contact.pressure" = [1.0, -2.0]\n',
                                   ["contact.pressure", "-2.0"]),
    "a key into an array of tables": ('[set]\n"skeleton.radius" = 0.1\n',
                                      ["skeleton.radius", "array of tables"]),
    "an empty glob": ('clips = "nothing/*.csv"\n', ["clips", "nothing/*.csv"]),
}


@pytest.mark.parametrize("case", sorted(BAD_PLANS))
def test_bad_plans_exit_2_with_one_line_naming_the_file_and_key(tmp_path, capsys, case):
    text, words = BAD_PLANS[case]
    plan = tmp_path / "bad.toml"
    plan.write_text(f'scene = "{BLOCK}"\nframes = 2\n{text}')
    assert main(["batch", str(plan), "--no-progress"]) == 2
    lines = [ln for ln in capsys.readouterr().err.splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith(f"flesh: error: {plan}: "), lines
    for w in words:
        assert w in lines[0], lines[0]
    assert not (tmp_path / "bad-runs").exists()  # nothing ran


def test_sweeps_are_products_or_zips_with_one_folder_per_run(tmp_path):
    (tmp_path / "c").mkdir()
    for name in ("a", "b"):
        write_clip(tmp_path / "c" / f"{name}.csv", DEPTHS[0])
    body = (f'scene = "{BLOCK}"\nclips = "c"\n{{mode}}\n[sweep]\n"contact.pressure" = '
            f'[1000.0, 2000.0, 3000.0]\ncontact.damping = [0.0, 10.0, 20.0]\n')
    (tmp_path / "p.toml").write_text(body.format(mode=""))
    product = batch.load_plan(tmp_path / "p.toml")
    (tmp_path / "z.toml").write_text(body.format(mode='sweep_mode = "zip"'))
    zipped = batch.load_plan(tmp_path / "z.toml")
    assert len(product.runs) == 2 * 9 and len(zipped.runs) == 2 * 3
    assert [r.params for r in zipped.runs[:3]] == [
        (("contact.pressure", p), ("contact.damping", d))
        for p, d in ((1000.0, 0.0), (2000.0, 10.0), (3000.0, 20.0))]
    for plan in (product, zipped):
        folders = [r.folder for r in plan.runs]
        assert len(set(folders)) == len(folders)
        assert len({r.digest for r in plan.runs}) == len(plan.runs)
    # the overrides reach the scene, in memory: the user's TOML is untouched
    before = BLOCK.with_suffix(".toml").read_bytes()
    scene = batch.scene_for(zipped.runs[2])
    assert (scene.contact.pressure, scene.contact.damping) == (3000.0, 20.0)
    assert BLOCK.with_suffix(".toml").read_bytes() == before

"""The first run's helper process (flesh.prewarm): it must compile what the run's step
needs, with the run's own types, or the run compiles it again."""

from __future__ import annotations

import json
import os
import select
import subprocess
import sys

import pytest

from flesh import prewarm

STEP_MODULES = ("flesh.contact", "flesh.friction", "flesh.volume", "flesh.coupling")

_SIGNATURES = """
import json, sys, numba
from numba.core.registry import CPUDispatcher
{work}
out = {{}}
for mod in {mods!r}:
    m = sys.modules.get(mod)
    for name, obj in vars(m or object()).items():
        if isinstance(obj, CPUDispatcher) and obj.signatures:
            out[mod + "." + name] = sorted(str(s) for s in obj.signatures)
print(json.dumps(out))
"""


def _signatures(work: str) -> dict:
    """Every compiled signature of the step modules' kernels after ``work`` in a fresh
    interpreter (with Numba's cache warm, only the kernels called from Python appear: a
    kernel loaded from the cache does not compile its callees)."""
    code = _SIGNATURES.format(work=work, mods=STEP_MODULES)
    env = {**os.environ, prewarm.ENV: "0"}
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env,
                       check=True, timeout=900)
    return json.loads(r.stdout.strip().splitlines()[-1])


@pytest.fixture(scope="module")
def helper_and_run():
    helper = _signatures("from flesh import prewarm\nprewarm.warm('character')")
    # 140 frames: the first contact patch forms at step 1065 (frame 133)
    run = _signatures("from flesh.scene import load_scene\nfrom flesh.sim import Simulation\n"
                      "sim = Simulation(load_scene('character'))\n"
                      "for _ in range(140):\n    sim.render_frame()")
    return helper, run


def test_helper_compiles_every_step_kernel_the_run_calls(helper_and_run):
    """Each kernel of contact, friction, volumes and coupling that the default run calls up
    to its first contact patches, with each signature it calls it with, is one the helper
    compiled: the run finds them in Numba's cache."""
    helper, run = helper_and_run
    assert "flesh.contact._surface_kernel" in run  # a patch formed
    assert any(k.startswith("flesh.friction.") for k in run)
    assert any(k.startswith("flesh.volume.") for k in run)
    missing = {k: sorted(set(v) - set(helper.get(k, ()))) for k, v in run.items()}
    missing = {k: v for k, v in missing.items() if v}
    assert not missing, f"the run compiles kernels the helper does not: {missing}"


def test_spawn_obeys_the_opt_out(monkeypatch):
    monkeypatch.setenv(prewarm.ENV, "0")
    assert prewarm.spawn("character") is None


def test_helper_process_exits_by_itself(monkeypatch):
    """``python -m flesh.prewarm SCENE`` as spawn starts it ends on its own: 0 once a scene's
    step ran, 1 for a name that is no scene (the run reports that error itself)."""
    monkeypatch.delenv(prewarm.ENV, raising=False)
    monkeypatch.setattr(prewarm, "_cpus", lambda: 2)
    good = prewarm.spawn("ball")
    bad = prewarm.spawn("no_such_scene_anywhere")
    assert good is not None and bad is not None
    assert good.wait(timeout=900) == 0
    assert bad.wait(timeout=900) == 1
    prewarm.stop()  # both ended: nothing left to stop
    assert not prewarm._running


def _fake_helper(script: str) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-c", script], stdin=subprocess.DEVNULL,
                            stdout=subprocess.PIPE, stderr=subprocess.DEVNULL)


def test_wait_stepped_returns_on_the_helpers_line_its_end_or_the_timeout():
    """The run waits for the helper's line (the helper still runs afterwards), for its end
    when it ends without one, and never past the timeout."""
    told = _fake_helper("import sys, time\nsys.stdout.write('stepped\\n')\nsys.stdout.flush()\n"
                        "time.sleep(60)")
    silent_end = _fake_helper("import sys, time\ntime.sleep(0.5)\nsys.exit(1)")
    silent = _fake_helper("import time\ntime.sleep(60)")
    try:
        prewarm.wait_stepped(told, timeout=50.0)
        assert told.poll() is None  # returned on the line, not at the helper's end
        prewarm.wait_stepped(silent_end, timeout=50.0)
        ready, _, _ = select.select([silent_end.stdout], [], [], 0.0)
        assert ready and silent_end.stdout.read() == b""  # returned at its end (EOF)
        prewarm.wait_stepped(silent, timeout=0.3)
        assert silent.poll() is None  # the timeout, not an end
        prewarm.wait_stepped(None)  # no helper: nothing to wait for
    finally:
        for p in (told, silent_end, silent):
            p.kill()
            p.wait()

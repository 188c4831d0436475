"""How long ``flesh run`` takes to end after SIGINT/SIGTERM (the README's reliability numbers).

    python scripts/signal_latency.py [SCENE] [--at 0.5 0.9 1.5 mid] [--repeat N] [--trace]

Starts ``flesh run SCENE --frames 100000`` as a subprocess, sends each signal at each moment
(seconds after the process started, or ``mid``: once frames are being written), and prints
the time from the signal to the process's exit, its exit code, and whether the recording
verifies (``rerun rrd verify``) and the summary says ``stopped = "interrupted"``. With
``--trace`` the child prints, to stderr, when it received the signal and when each stage of
the shutdown ended (frame, recording closed, summary written, exit). Not a test: the numbers
depend on the machine's load.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))
from faults import handles_sigterm  # noqa: E402  (the signal tests' readiness probe)

TRACE = r"""
import sys, time, signal
t0 = time.perf_counter()
def say(what):
    print(f"trace {time.perf_counter() - t0:.3f} {what}", file=sys.stderr, flush=True)
import flesh.cli as cli, flesh.record as record, flesh.sim as sim
handle = cli._Interrupt._handle
def _handle(self, signum, frame):
    say(f"signal {signum}")
    handle(self, signum, frame)
cli._Interrupt._handle = _handle
close = record.Recorder.close
def _close(self):
    if self._rec is not None:
        say("recorder close starts")
        close(self)
        say("recorder closed")
record.Recorder.close = _close
run = sim.Simulation.run
def _run(self, *a, **k):
    s = run(self, *a, **k)
    say(f"frame loop left after {s.frames} frames")
    return s
sim.Simulation.run = _run
import atexit
atexit.register(lambda: say("interpreter shutdown (atexit)"))
code = cli.main()
say(f"main returned {code}")
sys.exit(code)
"""


def one(scene: str, sig: signal.Signals, when, tmp: Path, trace: bool) -> dict:
    """One run: signal ``sig`` at ``when`` (s after start, or "mid"); the measured outcome."""
    rrd, js = tmp / "s.rrd", tmp / "s.json"
    for p in (rrd, js):
        p.unlink(missing_ok=True)
    env = dict(os.environ, NUMBA_NUM_THREADS="1", MUJOCO_GL="egl",
               PYTHONPATH=os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")]))
    argv = ["run", scene, "--frames", "100000", "--out", str(rrd), "--summary", str(js),
            "--no-progress"]
    cmd = [sys.executable, "-c", TRACE, *argv] if trace else [sys.executable, "-m",
                                                               "flesh.cli", *argv]
    proc = subprocess.Popen(cmd, cwd=tmp, env=env, stdout=subprocess.DEVNULL,
                            stderr=subprocess.PIPE, text=True)
    t0 = time.perf_counter()
    if when == "mid":
        while proc.poll() is None and (not rrd.exists() or rrd.stat().st_size < 200_000):
            time.sleep(0.02)
    else:
        while proc.poll() is None and not handles_sigterm(proc.pid):
            time.sleep(0.005)
        time.sleep(max(0.0, float(when) - (time.perf_counter() - t0)))
    sent = time.perf_counter() - t0
    proc.send_signal(sig)
    t1 = time.perf_counter()
    _, err = proc.communicate(timeout=300)
    latency = time.perf_counter() - t1
    ok = shutil.which("rerun") is not None and subprocess.run(
        ["rerun", "rrd", "verify", str(rrd)], capture_output=True).returncode == 0
    stopped = json.loads(js.read_text()).get("stopped") if js.exists() else None
    return {"signal": sig.name, "at": when, "sent": sent, "latency": latency,
            "code": proc.returncode, "verified": ok, "stopped": stopped,
            "trace": [ln for ln in err.splitlines() if ln.startswith("trace ")]}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("scene", nargs="?", default="ball")
    ap.add_argument("--at", nargs="+", default=["0.5", "0.9", "1.5", "mid"])
    ap.add_argument("--signals", nargs="+", default=["SIGINT", "SIGTERM"])
    ap.add_argument("--repeat", type=int, default=1)
    ap.add_argument("--trace", action="store_true", help="print the child's shutdown stages")
    args = ap.parse_args()
    worst = 0.0
    with tempfile.TemporaryDirectory(prefix="flesh-signal-") as d:
        for _ in range(args.repeat):
            for name in args.signals:
                for when in args.at:
                    r = one(args.scene, signal.Signals[name], when
                            if when == "mid" else float(when), Path(d), args.trace)
                    worst = max(worst, r["latency"])
                    print(f"{r['signal']:>7} at {str(r['at']):>4} (sent {r['sent']:.2f} s): "
                          f"ended {r['latency']:.2f} s later, exit {r['code']}, recording "
                          f"{'verified' if r['verified'] else 'NOT verified'}, summary "
                          f"stopped={r['stopped']!r}", flush=True)
                    for ln in r["trace"]:
                        print("    " + ln)
    print(f"worst: {worst:.2f} s")


if __name__ == "__main__":
    main()

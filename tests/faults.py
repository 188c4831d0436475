"""Fault injection for the reliability tests: corrupt one quantity at one physics step.

Run as ``python tests/faults.py KIND VALUE STEP -- FLESH-RUN-ARGS...`` (a subprocess, e.g.
under ``NUMBA_BOUNDSCHECK=1``), or call :func:`inject` in-process before ``flesh.cli.main``.
"""

from __future__ import annotations

import contextlib
import signal
import sys
from pathlib import Path

import numpy as np

KINDS = ("qpos", "qvel", "eps", "frames", "wrench", "obstacle")


def handles_sigterm(pid: int) -> bool:
    """True once process ``pid`` catches SIGTERM (Linux: the SigCgt mask of
    /proc/PID/status): flesh's handler is installed, so a signal now tests flesh, not the
    interpreter's start-up. For the signal tests and ``scripts/signal_latency.py``."""
    try:
        status = Path(f"/proc/{pid}/status").read_text()
    except OSError:
        return False
    mask = int(next(ln for ln in status.splitlines() if ln.startswith("SigCgt:")).split()[1], 16)
    return bool(mask >> (signal.SIGTERM - 1) & 1)


@contextlib.contextmanager
def inject(kind: str, value: float, step: int):
    """While active, every Simulation writes ``value`` into ``kind`` at physics step ``step``
    (1-based): MuJoCo's qpos/qvel before the step, the layer's eps (bypassing ``set_eps``),
    the frames read from MuJoCo, the wrenches written to ``xfrc_applied``, or the first
    obstacle read from MuJoCo (its angular velocity for NaN and inf, its position for a
    finite value: velocities have no bound)."""
    from flesh import coupling, sim

    if kind not in KINDS:
        raise ValueError(f"kind must be one of {KINDS}, got {kind!r}")
    orig_step, orig_frames, orig_wrench = (sim.Simulation._step, coupling.read_frames,
                                           sim.Simulation._wrenches)
    orig_obstacles = coupling.read_obstacles
    state = {"now": False}

    def _step(self):
        state["now"] = self.step_count + 1 == step
        if state["now"] and kind in ("qpos", "qvel"):
            getattr(self.data, kind)[:] = value
        if state["now"] and kind == "eps":
            self.layer.eps[:] = value
        return orig_step(self)

    def read_frames(data, frame_body):
        pos, mat = orig_frames(data, frame_body)
        if state["now"] and kind == "frames":
            pos = np.full_like(pos, value)
        return pos, mat

    def _wrenches(self, patches):
        w = orig_wrench(self, patches)
        if state["now"] and kind == "wrench":
            w = w.copy()
            w[self.owned_bodies] = value
        return w

    def read_obstacles(*args):
        out = orig_obstacles(*args)
        if state["now"] and kind == "obstacle" and out:
            ob = out[0]  # the engine's cache: the next step reads fresh poses into it
            if np.isfinite(value):
                ob.pos = np.full(3, value)
            else:
                ob.angvel = np.full(3, value)
        return out

    sim.Simulation._step, coupling.read_frames = _step, read_frames
    sim.Simulation._wrenches, coupling.read_obstacles = _wrenches, read_obstacles
    try:
        yield
    finally:
        sim.Simulation._step, coupling.read_frames = orig_step, orig_frames
        sim.Simulation._wrenches, coupling.read_obstacles = orig_wrench, orig_obstacles


if __name__ == "__main__":
    from flesh.cli import main

    kind, value, step = sys.argv[1], float(sys.argv[2]), int(sys.argv[3])
    with inject(kind, value, step):
        sys.exit(main(sys.argv[5:]))

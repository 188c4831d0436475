"""The first run's compilation on a second core: a helper process that compiles the step's
kernels while the run compiles its skin's.

On a first run Numba compiles every kernel flesh uses (115-123 s for the default scene with
both caches empty on the 2-core development machine, 69-78 s with this helper). A run
compiles them in the order it needs them: scene, skins (the rest mesh's band and marching
cubes, the tracked skin's projection), then the step's (local volumes, contact with
friction, coupling). :func:`spawn` starts one helper process (``python -m flesh.prewarm
SCENE``) that builds the same scene's engine without a skin and steps it, so the volumes'
and contact's kernels land in Numba's on-disk cache while the run itself is busy with its
skins; when the run reaches them, Numba loads them from the cache instead of compiling.
Before its first step the run waits for the helper's first steps (:func:`wait_stepped`)
rather than compile the same kernels beside it. The helper's results are only files in
Numba's cache, which Numba writes by atomic renames: a kernel both processes compile is
simply compiled twice, and whichever is written last is kept.

Used only when the cache is cold, more than one CPU is available to the process, and
``FLESH_PREWARM`` is not ``0``. The helper prints nothing, stops by itself within
:data:`TIME_LIMIT` seconds, and is terminated when the run's interpreter exits.
"""

from __future__ import annotations

import atexit
import os
import select
import signal
import subprocess
import sys
import time
import traceback

ENV = "FLESH_PREWARM"  # "0": never start the helper
TIME_LIMIT = 600.0  # s: the helper gives up after this long (a first compile is ~100 s)
FIRST_STEPS = 2  # steps after which the helper tells the run (wait_stepped)
WAIT_LIMIT = 120.0  # s: the run waits at most this long for them
MAX_STEPS = 5000  # physics steps the helper takes at most, waiting for a first contact
AFTER_CONTACT = 2  # steps after the first contact patch (the next one reads its anchors)


_running: list[subprocess.Popen] = []  # helpers started by spawn and not yet stopped


def _cpus() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not Linux
        return os.cpu_count() or 1


def spawn(scene: str) -> subprocess.Popen | None:
    """Start the helper compiling ``scene``'s step kernels (a bundled scene's name or a
    path, as ``flesh run`` takes it), unless ``FLESH_PREWARM=0`` or only one CPU is
    available. Returns the process (terminated at interpreter exit) or None."""
    if os.environ.get(ENV, "1") == "0" or _cpus() < 2:
        return None
    try:
        proc = subprocess.Popen([sys.executable, "-m", "flesh.prewarm", scene],
                                stdin=subprocess.DEVNULL, stdout=subprocess.PIPE,
                                stderr=subprocess.DEVNULL)
    except OSError:
        return None
    if not _running:
        atexit.register(stop)
    _running.append(proc)
    return proc


def stop() -> None:
    """Terminate the helpers still running (at interpreter exit, or before ``os._exit``).
    A helper in the run's process group also gets the terminal's Ctrl-C."""
    while _running:
        proc = _running.pop()
        if proc.poll() is None:
            proc.terminate()
            try:
                proc.wait(timeout=5.0)
            except subprocess.TimeoutExpired:
                proc.kill()


def wait_stepped(proc: subprocess.Popen | None, timeout: float = WAIT_LIMIT) -> None:
    """Before a run's first step: wait until the helper has taken its first steps (their
    kernels are then in Numba's cache), has ended, or ``timeout`` s passed. The helper
    began on them while the run built its skins, so it is normally nearer done with them
    than a compilation started here would be."""
    if proc is None or proc.stdout is None or os.name != "posix":
        return
    deadline = time.monotonic() + timeout
    while proc.poll() is None:
        left = deadline - time.monotonic()
        if left <= 0.0:
            return
        ready, _, _ = select.select([proc.stdout], [], [], min(left, 1.0))
        if ready:
            proc.stdout.readline()  # its line, or b"" at its end
            return


def _tell_stepped() -> None:
    try:
        sys.stdout.write("stepped\n")
        sys.stdout.flush()
    except (OSError, ValueError):  # the run has gone: carry on filling the cache
        pass


def warm(scene: str) -> None:
    """Compile ``scene``'s step kernels in the order a run needs them: its engine without a
    skin (the local volumes at rest), its first steps (broad phase, coupling, volume
    control), then steps until a contact patch has formed and :data:`AFTER_CONTACT` more
    (contact surface, forces, friction, deformed fields), at most :data:`MAX_STEPS`."""
    from flesh.engine import Engine
    from flesh.scene import load_scene

    engine = Engine(load_scene(scene), skin="marching_cubes")  # skins are built at render
    left = None
    for k in range(MAX_STEPS):
        patches = engine.step()
        if k + 1 == FIRST_STEPS:
            _tell_stepped()
        if left is None and patches:
            left = AFTER_CONTACT
        elif left is not None:
            left -= 1
            if left == 0:
                return


def main(argv: list[str]) -> int:
    """The helper's entry: ``python -m flesh.prewarm SCENE``. Any failure ends it quietly
    (the run it helps compiles whatever is missing itself)."""
    if len(argv) != 1:
        return 2
    if hasattr(os, "nice"):
        os.nice(1)  # the run's own compiles come first where both want the core
    if hasattr(signal, "SIGALRM"):
        signal.alarm(int(TIME_LIMIT))  # its default action ends the process
    try:
        warm(argv[0])
    except BaseException:  # noqa: BLE001 - a helper: the run itself reports real errors
        traceback.print_exc()  # to the run's choice of stderr (normally none)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))

"""Issue-8 targets not covered by the other bench scripts: whole runs and the first run.

Rows ``{"name", "flesh_ms", "baseline_ms", "value", "target", "ok"}``:

* ``flesh run`` of the default scene, warm, in-process (the CLI's own loop: tracked skin,
  volumes, recording): value = real-time factor (target >= 2), and the recording's bytes per
  frame (target <= 120 kB);
* the field evaluation on the bench character layout (the character at rest, query points
  within one thickness of its skin): ns per query point (target <= 25), against a baseline
  of the same points through the undeformed single-skeleton loop (``skeleton_fields``);
* the fusion scene (volume control at the physics rate): frames/s (target >= 30);
* the auto-coated dm_control humanoid of tests/data: real-time factor (target >= 1);
* the warm start, ``flesh run character --frames 1`` in a subprocess (Numba's and the rest
  mesh's caches filled by a first run off the clock): median wall seconds of 5 runs, and
  their median CPU seconds (target about 1.7 s, issue 8 item 4);
* the cold first run, ``flesh run --frames 1`` in a subprocess with an empty Numba cache
  (``NUMBA_CACHE_DIR``) and rest-mesh cache (``FLESH_CACHE_DIR``), as from a fresh clone:
  wall seconds, compilation included (target <= 30 s).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent


def _run_summary(argv: list[str]) -> dict:
    from flesh.cli import main

    with tempfile.TemporaryDirectory() as tmp:
        out, summ = Path(tmp) / "run.rrd", Path(tmp) / "run.json"
        code = main([*argv, "--out", str(out), "--summary", str(summ)])
        if code not in (0, None):
            raise RuntimeError(f"flesh {' '.join(argv)} exited {code}")
        s = json.loads(summ.read_text())
        s["rrd_bytes"] = out.stat().st_size
    return s


def bench_run_default(duration=4.0):
    _run_summary(["run", "character", "--frames", "2"])  # warm the cache
    s = _run_summary(["run", "character", "--duration", str(duration)])
    rtf = s["real_time_factor"]
    kb = s["rrd_bytes"] / max(s["frames"], 1) / 1e3
    return [dict(name="flesh run default scene, warm: real-time factor",
                 flesh_ms=s["wall_time"] / max(s["frames"], 1) * 1e3, baseline_ms=None,
                 value=rtf, target=">= 2 (real-time factor)", ok=rtf >= 2.0),
            dict(name="recording bytes per character frame (kB)", flesh_ms=None,
                 baseline_ms=None, value=kb, target="<= 120 kB", ok=kb <= 120.0)]


def bench_field_character(repeat=7):
    from bench import median_ms

    from flesh.polygonize import skin_part
    from flesh.scene import load_scene

    layer = load_scene("character").layer
    rng = np.random.default_rng(0)
    verts = np.vstack([skin_part(layer, p.index, 64).vertices for p in layer.parts])
    e = float(np.median(layer.e))
    Q = np.ascontiguousarray(verts[rng.integers(0, len(verts), 100_000)]
                             + rng.normal(scale=0.5 * e, size=(100_000, 3)))
    t_part = median_ms(lambda: [layer.field(Q, p.index) for p in layer.parts], repeat)
    t_base = median_ms(lambda: layer.skeleton_fields(Q, [0]), repeat)
    ns = t_part * 1e6 / len(Q)
    return [dict(name=f"field, bench character ({layer.n_skeletons} skeletons, "
                      f"{len(layer.parts)} parts): ns per query point",
                 flesh_ms=t_part, baseline_ms=t_base, value=ns, target="<= 25 ns per point",
                 ok=ns <= 25.0)]


def _frames_per_second(scene, frames):
    from flesh.scene import load_scene
    from flesh.sim import Simulation

    sim = Simulation(load_scene(scene))
    sim.render_frame()
    t = time.perf_counter()
    for _ in range(frames):
        sim.render_frame()
    ms = (time.perf_counter() - t) / frames * 1e3
    return ms, sim


def bench_fusion(frames=10):
    ms, _ = _frames_per_second("fusion", frames)
    return [dict(name="fusion scene (volume control at the physics rate): frames/s",
                 flesh_ms=ms, baseline_ms=None, value=1e3 / ms, target=">= 30 frames/s",
                 ok=1e3 / ms >= 30.0)]


def bench_humanoid(duration=1.0):
    path = ROOT / "tests" / "data" / "dm_humanoid.xml"
    _run_summary(["run", str(path), "--frames", "2"])
    s = _run_summary(["run", str(path), "--duration", str(duration)])
    rtf = s["real_time_factor"]
    return [dict(name="auto-coated dm_control humanoid: real-time factor",
                 flesh_ms=s["wall_time"] / max(s["frames"], 1) * 1e3, baseline_ms=None,
                 value=rtf, target=">= 1 (real-time factor)", ok=rtf >= 1.0)]


def bench_warm_start(scene="character", runs=5):
    """Wall and CPU seconds of a whole warm ``flesh run SCENE --frames 1`` (interpreter start
    and exit included), medians of ``runs`` runs after one that fills the caches.

    The runs write Python's bytecode as a user's Python does: this machine's environment sets
    ``PYTHONDONTWRITEBYTECODE=1``, under which flesh's sources in an editable tree are
    compiled again at every start (0.17 s of a character start, measured by timing
    ``source_to_code``)."""
    import resource

    walls, cpus = [], []
    env = {k: v for k, v in os.environ.items() if k != "PYTHONDONTWRITEBYTECODE"}
    with tempfile.TemporaryDirectory() as tmp:
        argv = [sys.executable, "-m", "flesh", "run", scene, "--frames", "1", "--out",
                str(Path(tmp) / "warm.rrd")]
        for k in range(runs + 1):
            before = resource.getrusage(resource.RUSAGE_CHILDREN)
            t = time.perf_counter()
            subprocess.run(argv, cwd=tmp, env=env, check=True, capture_output=True)
            after = resource.getrusage(resource.RUSAGE_CHILDREN)
            if k:
                walls.append(time.perf_counter() - t)
                cpus.append(after.ru_utime - before.ru_utime + after.ru_stime - before.ru_stime)
    s = float(np.median(walls))
    return [dict(name=f"start: warm flesh run {scene} --frames 1 (s)", flesh_ms=s * 1e3,
                 baseline_ms=None, value=s, cpu_s=float(np.median(cpus)),
                 target="about 1.7 s", ok=s <= 1.7)]


def bench_cold_start():
    """Wall seconds of a first run, and the CPU seconds it used (user + system, its
    first-run helper's included: flesh.prewarm), as from a fresh clone: Numba's cache and
    the rest-mesh cache both empty (until the eleventh session the rest meshes were read
    from the warm cache, which skipped the band's compilation)."""
    import resource

    with tempfile.TemporaryDirectory() as tmp:
        env = dict(os.environ, NUMBA_CACHE_DIR=str(Path(tmp) / "numba"),
                   FLESH_CACHE_DIR=str(Path(tmp) / "rest"))
        before = resource.getrusage(resource.RUSAGE_CHILDREN)
        t = time.perf_counter()
        subprocess.run([sys.executable, "-m", "flesh.cli", "run", "--frames", "1", "--out",
                        str(Path(tmp) / "cold.rrd")], cwd=tmp, env=env, check=True,
                       capture_output=True)
        s = time.perf_counter() - t
        after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return [dict(name="cold first run, flesh run --frames 1, empty Numba cache (s)",
                 flesh_ms=s * 1e3, baseline_ms=None, value=s, cpu_s=cpu, target="<= 30 s",
                 ok=s <= 30.0)]


def bench_targets() -> list[dict]:
    os.environ.setdefault("NUMBA_NUM_THREADS", "1")
    return [*bench_field_character(), *bench_run_default(), *bench_fusion(),
            *bench_humanoid(), *bench_warm_start(), *bench_cold_start()]


if __name__ == "__main__":
    sys.path.insert(0, str(HERE))
    for row in bench_targets():
        print(row)

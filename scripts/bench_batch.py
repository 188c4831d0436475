"""Issue-12 targets: ``flesh batch`` throughput on this machine's cores, and Ray's overhead.

Rows (8 runs of the figure-3 ``block`` scene, each its own small track clip, 20 frames):
- the local engine with 2 worker processes against 1 worker: throughput ratio, target >= 1.7x
  on a 2-core machine;
- the Ray engine (a local Ray of 2 CPUs, started before the clock) against the local engine
  with 2 workers: extra wall time per run, target <= 0.5 s.

Usage: ``python scripts/bench_batch.py [--out bench_batch.json] [--runs 8] [--frames 20]``
(prints a table and writes JSON; ``scripts/bench.py`` can call :func:`bench_batch`).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))

BLOCK = HERE.parent / "models" / "block.xml"
RESOLUTION = 32  # skin resolution of the runs: the rows measure the engines, not the skin


def _clips(folder: Path, runs: int) -> None:
    clips = folder / "clips"
    clips.mkdir(parents=True)
    for i in range(runs):  # the sphere 1-4 cm into the block, a different depth per clip
        depth = 0.13 + 0.03 * i / max(1, runs - 1)
        (clips / f"c{i}.csv").write_text(f"time,channel,value\n0.0,qpos/ball_slide,{-depth}\n"
                                         f"1.0,qpos/ball_slide,{-depth}\n")


def _timed(folder: Path, frames: int, out: str, **kw) -> tuple[float, list]:
    """Wall time of one batch of the clips into ``folder/out`` (a plan of its own)."""
    from flesh import batch

    path = folder / f"{out}.toml"
    path.write_text(f'scene = "{BLOCK}"\nframes = {frames}\nclips = "clips/*.csv"\n'
                    f'out = "{out}"\n[set]\n"render.resolution" = {RESOLUTION}\n')
    plan = batch.load_plan(path)
    t0 = time.perf_counter()
    rows = batch.execute(plan, **kw)
    wall = time.perf_counter() - t0
    bad = [r for r in rows if r["status"] != "ok"]
    if bad:
        raise RuntimeError(f"{len(bad)} runs failed: {bad[0]['reason']}")
    return wall, rows


def bench_batch(runs: int = 8, frames: int = 20) -> list[dict]:
    """The two rows (see the module docstring); times in ms."""
    os.environ["NUMBA_NUM_THREADS"] = "1"
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        _clips(tmp, runs)
        _timed(tmp, frames, "warm", workers=2)  # Numba's cache filled once, off the clock
        one, _ = _timed(tmp, frames, "w1", workers=1)
        two, _ = _timed(tmp, frames, "w2", workers=2)
        rows = [dict(name=f"batch: {runs} block runs x {frames} frames, 2 local workers vs 1",
                     flesh_ms=two * 1e3, baseline_ms=one * 1e3, value=one / two,
                     target=">= 1.7x throughput", ok=one / two >= 1.7)]
        try:
            import ray
        except ImportError:
            rows.append(dict(name="batch: Ray engine overhead per run vs local (ray missing)",
                             flesh_ms=None, baseline_ms=None, value=None,
                             target="<= 0.5 s per run", ok=None))
            return rows
        t0 = time.perf_counter()
        ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
        init_s = time.perf_counter() - t0
        try:
            _timed(tmp, frames, "ray-warm", engine="ray")  # Ray's workers import flesh once
            on_ray, _ = _timed(tmp, frames, "ray", engine="ray")
        finally:
            ray.shutdown()
        per_run = (on_ray - two) / runs
        rows.append(dict(name=f"batch: Ray engine (2 CPUs, ray.init {init_s:.1f} s) vs 2 local "
                              "workers, extra per run",
                         flesh_ms=on_ray * 1e3, baseline_ms=two * 1e3, value=per_run,
                         target="<= 0.5 s per run", ok=per_run <= 0.5))
    return rows


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="bench_batch.json", help="JSON file to write")
    ap.add_argument("--runs", type=int, default=8)
    ap.add_argument("--frames", type=int, default=20)
    args = ap.parse_args(argv)
    rows = bench_batch(args.runs, args.frames)
    for r in rows:
        def f(x):
            return "-" if x is None else f"{x:.3f}"
        verdict = {True: "ok", False: "MISS", None: "-"}[r["ok"]]
        print(f"{r['name']:78s} {f(r['flesh_ms'] and r['flesh_ms'] / 1e3):>8s} s  "
              f"base {f(r['baseline_ms'] and r['baseline_ms'] / 1e3):>8s} s  "
              f"value {f(r['value']):>7s}  {r['target']:18s} {verdict}")
    meta = dict(cpus=os.cpu_count(), load_avg=os.getloadavg(),
                time=time.strftime("%Y-%m-%dT%H:%M:%S"))
    Path(args.out).write_text(json.dumps(dict(meta=meta, rows=rows), indent=2, default=float))
    print(f"wrote {args.out} (load average at the end {os.getloadavg()[0]:.1f})")


if __name__ == "__main__":
    main()

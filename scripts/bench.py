"""flesh benchmarks: every target of the issues, each against a baseline measured in the same run.

Usage: ``python scripts/bench.py [--out bench.json] [--only NAME ...] [--repeat N]``

Prints a table (median milliseconds, baseline, speedup, target, pass/miss) and writes JSON.
Runs single-threaded (``NUMBA_NUM_THREADS=1``) unless ``--threads`` says otherwise. Medians
on a shared 2-core machine are noisy (+-30%): read misses close to a target with that in mind.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))
sys.path.insert(0, str(HERE))


def median_ms(fn, repeat=7, warmup=1):
    """Median wall time of ``fn()`` in ms over ``repeat`` runs after ``warmup`` runs."""
    import numpy as np

    for _ in range(warmup):
        fn()
    ts = []
    for _ in range(repeat):
        t = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t)
    return float(np.median(ts) * 1e3)


def bench_field(repeat=7):
    """Field + gradient, 100 point skeletons, 100k query points vs a NumPy broadcast."""
    import numpy as np

    from flesh.field import Layer
    from flesh.kernels import make_kernel
    from flesh.skeletons import make_skeleton

    rng = np.random.default_rng(0)
    kern = make_kernel("poly", c=0.5, e=0.08, R=0.2)
    centres = rng.uniform(-0.5, 0.5, (100, 3))
    layer = Layer([make_skeleton(f"p{i}", "point", [c], kern) for i, c in enumerate(centres)])
    Q = rng.uniform(-0.6, 0.6, (100_000, 3))
    row = kern.packed()
    a_out, b_out, g0, g2, g3 = row[5:10]
    e, R = kern.e, kern.R

    def numpy_baseline():
        # the straightforward broadcast a NumPy user writes: all pairs, np.where per piece
        total_v = np.zeros(len(Q))
        total_g = np.zeros((len(Q), 3))
        for chunk in range(0, len(Q), 10_000):  # chunks keep the (m, n, 3) temporaries in RAM
            P = Q[chunk:chunk + 10_000]
            d = P[:, None, :] - centres[None]
            r = np.sqrt((d * d).sum(axis=2))
            s = np.clip((R - r) / (R - e), 0.0, None)
            outer_v = a_out * s**3 + b_out * s**4
            outer_d = -(3 * a_out * s**2 + 4 * b_out * s**3) / (R - e)
            v = np.where(r < e, g0 + g2 * r**2 + g3 * r**3, np.where(r < R, outer_v, 0.0))
            dv = np.where(r < e, 2 * g2 * r + 3 * g3 * r**2, np.where(r < R, outer_d, 0.0))
            total_v[chunk:chunk + 10_000] = v.sum(axis=1)
            total_g[chunk:chunk + 10_000] = ((dv / np.maximum(r, 1e-300))[..., None] * d).sum(1)
        return total_v, total_g

    v, g = layer.field(Q)
    vb, gb = numpy_baseline()
    assert np.allclose(v, vb, atol=1e-12) and np.allclose(g, gb, atol=1e-9)
    t_flesh = median_ms(lambda: layer.field(Q), repeat)
    t_base = median_ms(numpy_baseline, max(3, repeat // 2))
    pairs = 100 * len(Q)
    gps = pairs / (t_flesh * 1e-3) / 1e9
    return [
        dict(name="field+grad 100 pts x 100k (G pair-evals/s)", flesh_ms=t_flesh,
             baseline_ms=t_base, value=gps, target=">= 1 G/s and >= 25x NumPy",
             ok=gps >= 1.0 and t_base / t_flesh >= 25),
    ]


SUITES = {"field": bench_field}


def _optional_suites():
    """Benchmarks contributed by other modules' bench scripts (skins, volumes, contact, ...)."""
    out = {}
    for mod, fn in [("bench_skin", "bench_skins"), ("bench_volume", "bench_volumes"),
                    ("bench_contact", "bench_contact"), ("bench_sim", "bench_sim"),
                    ("bench_scenes", "bench_scenes"), ("bench_targets", "bench_targets"),
                    ("bench_batch", "bench_batch")]:
        try:
            m = __import__(mod)
        except ModuleNotFoundError:
            continue
        out[mod.removeprefix("bench_")] = getattr(m, fn)
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="bench.json", help="JSON file to write (default bench.json)")
    ap.add_argument("--only", nargs="*", help="suites to run (default: all)")
    ap.add_argument("--threads", type=int, default=1, help="Numba threads (default 1)")
    args = ap.parse_args(argv)
    os.environ["NUMBA_NUM_THREADS"] = str(args.threads)
    os.environ.setdefault("MUJOCO_GL", "egl")
    suites = {**SUITES, **_optional_suites()}
    unknown = set(args.only or ()) - set(suites)
    if unknown:
        ap.error(f"unknown suite(s) {sorted(unknown)}; choose from {sorted(suites)}")
    rows = []
    for name, fn in suites.items():
        if args.only and name not in args.only:
            continue
        for r in fn():
            r["suite"] = name
            rows.append(r)
            _print_row(r)
    meta = dict(python=platform.python_version(), machine=platform.machine(),
                cpus=os.cpu_count(), threads=args.threads,
                time=time.strftime("%Y-%m-%dT%H:%M:%S"))
    Path(args.out).write_text(json.dumps(dict(meta=meta, rows=rows), indent=2, default=float))
    judged = [r for r in rows if r.get("ok") is not None]
    print(f"\nwrote {args.out}: {sum(bool(r['ok']) for r in judged)}/{len(judged)} targets met")


def _print_row(r):
    def f(x):
        return "        -" if x is None else f"{x:9.3f}"

    base = r.get("baseline_ms")
    speed = (base / r["flesh_ms"]) if base else None
    verdict = {True: "ok", False: "MISS", None: "-"}[r.get("ok")]
    print(f"{r['name'][:60]:60s} flesh {f(r['flesh_ms'])} ms  base {f(base)} ms  "
          f"x{f(speed)}  value {f(r.get('value'))}  target {str(r.get('target')):24.24s} "
          f"{verdict}", flush=True)


if __name__ == "__main__":
    main()

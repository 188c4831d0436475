"""Contact benchmarks (section 3.1) for scripts/bench.py.

``bench_contact()`` returns rows ``{"name", "flesh_ms", "baseline_ms", "target"}``:

* ``contact 20x20 skeletons, ~4k points, forces``: one ``ContactSolver.step`` on two
  non-blending 20-point-skeleton groups in contact (detection, surface, forces,
  distribution, deformation records). Target <= 1 ms median, one core.
* ``contact broad phase, disjoint bounds``: one step whose only pair's boxes are disjoint.
  Target < 0.01 ms.

Run with ``NUMBA_NUM_THREADS=1``.
"""

from __future__ import annotations

import os
import statistics
import time

os.environ.setdefault("NUMBA_NUM_THREADS", "1")

import numpy as np  # noqa: E402

from flesh.blending import build_graph  # noqa: E402
from flesh.contact import ContactParams, ContactSolver, Material  # noqa: E402
from flesh.deform import DeformParams  # noqa: E402
from flesh.field import Layer  # noqa: E402
from flesh.kernels import make_kernel  # noqa: E402
from flesh.skeletons import make_skeleton  # noqa: E402


def _median_ms(fn, n=200, warm=5):
    for _ in range(warm):
        fn()
    ts = []
    for _ in range(n):
        t = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t)
    return 1e3 * statistics.median(ts)


def _scene(gap: float):
    k = make_kernel("poly", c=0.5, e=0.02)
    a = [make_skeleton(f"a{i}", "point", [0.008 * i, 0.0, 0.0], k, body=1) for i in range(20)]
    b = [make_skeleton(f"b{i}", "point", [0.008 * i, 0.0015 * i, 0.034 + gap], k, body=2)
         for i in range(20)]
    names = [s.name for s in a + b]
    L = Layer(a + b, build_graph(names, groups={"A": names[:20], "B": names[20:]}))
    S = ContactSolver([L], params=ContactParams(resolution=16),
                      materials=[Material(1e4, 10.0, DeformParams.from_fractions(0.5))])
    return L, S


def bench_contact() -> list[dict]:
    rows = []
    L, S = _scene(0.0)
    vel = [np.tile([0.0, 0.0, 0.1, 0, 0, 0, 0, 0, 0], (L.n_skeletons, 1))]
    (p,) = S.step(vel)
    t = _median_ms(lambda: S.step(vel))
    rows.append({"name": f"contact 20x20 skeletons, {p.n_points} points, forces",
                 "flesh_ms": t, "baseline_ms": None, "value": p.n_points,
                 "target": "<= 1 ms", "ok": t <= 1.0})
    L2, S2 = _scene(1.0)
    assert S2.step() == []
    t = _median_ms(S2.step, n=2000)
    rows.append({"name": "contact broad phase, disjoint bounds",
                 "flesh_ms": t, "baseline_ms": None, "target": "< 0.01 ms", "ok": t < 0.01})
    return rows


if __name__ == "__main__":
    for r in bench_contact():
        print(r)

"""Benchmark of local volumes (section 4.1): compiled ray marching vs a plain NumPy baseline.

``bench_volumes()`` returns rows ``{"name", "flesh_ms", "baseline_ms", "speedup", "target"}``
for the lead's ``scripts/bench.py``. Run alone: ``NUMBA_NUM_THREADS=1 python
scripts/bench_volume.py``. Both sides march the same rays with the same step and bisection
counts; the baseline evaluates the field by NumPy broadcasting over (rays, skeletons).
"""

from __future__ import annotations

import os

os.environ.setdefault("NUMBA_NUM_THREADS", "1")

import time  # noqa: E402

import numpy as np  # noqa: E402

from flesh.field import Layer  # noqa: E402
from flesh.kernels import evaluate, make_kernel  # noqa: E402
from flesh.skeletons import make_skeleton  # noqa: E402
from flesh.volume import LocalVolumes  # noqa: E402

TARGET_MS = 2.0  # 20 skeletons x 100 rays per physics step
E = 0.1


def _layer(kind: str, layout: str) -> Layer:
    k = make_kernel("poly", c=0.5, e=E, R=0.25)
    skels = []
    for i in range(20):  # a chain (a limb, a worm) or a dense 5 x 4 sheet, 0.12 m apart
        x, y = (0.12 * i, 0.0) if layout == "chain" else (0.12 * (i % 5), 0.12 * (i // 5))
        if kind == "point":
            skels.append(make_skeleton(f"s{i}", "point", [x, y, 0.0], k))
        else:
            skels.append(make_skeleton(f"s{i}", "segment", [[x, y, 0.0], [x, y, 0.15]], k))
    return Layer(skels)


def _numpy_volumes(layer: Layer, lv: LocalVolumes, kind: str) -> np.ndarray:
    """Plain NumPy marching of lv's rays through a broadcast field (one group, no culling)."""
    R = lv.rays
    M = layer.frame_mat[R.frame]
    o = np.einsum("nij,nj->ni", M, R.orig) + layer.frame_pos[R.frame]
    u = np.einsum("nij,nj->ni", M, R.dirs)
    A = layer.prims[:, 1:4]
    B = layer.prims[:, 4:7]
    row = layer.kern[0]
    e, c = row[2], layer.c

    def inside(t, sel):
        P = o[sel] + t[:, None] * u[sel]
        if kind == "point":
            d = np.linalg.norm(P[:, None, :] - A[None], axis=2)
        else:
            ab = B - A
            w = P[:, None, :] - A[None]
            h = np.clip(np.einsum("mpk,pk->mp", w, ab) / np.einsum("pk,pk->p", ab, ab), 0, 1)
            d = np.linalg.norm(w - h[..., None] * ab[None], axis=2)
        f, _ = evaluate(row, d - layer.eps[None, :])
        dom = np.where(f.max(axis=1) > 0, np.argmax(f, axis=1), -1)
        return (f.sum(axis=1) >= c) & (dom == R.skel[sel])

    tmax = R.tbase + R.tscale * (layer.R - e + layer.eps)[R.skel]
    h = tmax / lv.n_march
    n = R.n
    allr = np.arange(n)
    ok = inside(np.zeros(n), allr)
    lo, hi = np.zeros(n), np.full(n, -1.0)
    active = ok.copy()
    for k in range(1, 3 * lv.n_march + 1):
        sel = np.nonzero(active)[0]
        if sel.size == 0:
            break
        tt = k * h[sel]
        ins = inside(tt, sel)
        lo[sel[ins]] = tt[ins]
        hi[sel[~ins]] = tt[~ins]
        active[sel[~ins]] = False
    br = np.nonzero(ok & (hi >= 0))[0]
    for _ in range(lv.n_bisect):
        mid = 0.5 * (lo[br] + hi[br])
        ins = inside(mid, br)
        lo[br[ins]] = mid[ins]
        hi[br[~ins]] = mid[~ins]
    t = np.where(ok, np.where(hi >= 0, 0.5 * (lo + np.maximum(hi, 0)), lo), 0.0)
    vol = np.zeros(layer.n_skeletons)
    np.add.at(vol, R.skel, R.weight * t ** R.power)
    return vol


def _median_ms(fn, repeat: int) -> float:
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append((time.perf_counter() - t0) * 1e3)
    return float(np.median(times))


def bench_volumes(repeat: int = 30) -> list[dict]:
    """Local volumes of 20 skeletons x 100 rays: flesh (Numba) vs NumPy, median ms.

    Layouts: a chain (each point sees ~5 skeletons' supports, a limb) and a dense sheet (every
    point sees all 20: worst case for the field evaluator).
    """
    rows = []
    for kind, layout in (("point", "chain"), ("segment", "chain"), ("point", "sheet")):
        layer = _layer(kind, layout)
        lv = LocalVolumes(layer, n_rays=100)
        v = lv.compute(layer)  # compile / load the cache
        vb = _numpy_volumes(layer, lv, kind)
        if not np.allclose(v, vb, rtol=1e-3, atol=1e-9):
            raise AssertionError(f"baseline disagrees: {v} vs {vb}")
        flesh_ms = _median_ms(lambda layer=layer, lv=lv: lv.compute(layer), repeat)
        base_ms = _median_ms(lambda layer=layer, lv=lv, kind=kind: _numpy_volumes(layer, lv, kind),
                             max(3, repeat // 5))
        rows.append({
            "name": f"local volumes, {layout} of 20 {kind}s x {lv.rays.n // 20} rays",
            "flesh_ms": flesh_ms,
            "baseline_ms": base_ms,
            "speedup": base_ms / flesh_ms,
            "target": f"<= {TARGET_MS:g} ms",
        })
    return rows


if __name__ == "__main__":
    for r in bench_volumes():
        print(f"{r['name']:52s} flesh {r['flesh_ms']:7.3f} ms  numpy {r['baseline_ms']:8.2f} ms  "
              f"x{r['speedup']:.0f}  (target {r['target']})")

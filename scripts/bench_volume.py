"""Benchmark of local volumes (section 4.1): compiled ray marching vs a plain NumPy baseline.

``bench_volumes()`` returns rows ``{"name", "flesh_ms", "baseline_ms", "speedup", "value",
"target", "ok"}``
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


def _wave(layer: Layer, i: int, base: np.ndarray, amp: float = 0.005) -> None:
    """Frame i of a motion: each skeleton oscillates by ``amp`` (m) with its own phase, about
    0.1 e per call (a limb at a few m/s sampled at 60 Hz)."""
    ph = 0.3 * i + np.arange(layer.n_frames)
    off = amp * np.stack([np.sin(ph), 0.5 * np.cos(1.3 * ph), 0.3 * np.sin(0.7 * ph)], axis=1)
    layer.set_frames(base + off, layer.frame_mat)


def bench_volumes(repeat: int = 30) -> list[dict]:
    """Local volumes of 20 skeletons x 100 rays: flesh (Numba) vs NumPy, median ms.

    Layouts: a chain (each point sees ~5 skeletons' supports, a limb) and a dense sheet (every
    point sees all 20: worst case for the field evaluator). Per layout two rows:

    * ``moving``: the skeletons move every call (:func:`_wave`), rays warm-started from the
      previous call (the simulation's case; the target applies here). Only compute is timed.
    * ``cold``: ``warm=False``, every ray marched from its origin (the first frame).

    ``value`` is field evaluations per ray. Results are checked against the NumPy baseline.
    """
    rows = []
    for kind, layout in (("point", "chain"), ("segment", "chain"), ("point", "sheet")):
        layer = _layer(kind, layout)
        base = layer.frame_pos.copy()
        cold = LocalVolumes(layer, n_rays=100, warm=False, keep=False)  # marched every call
        v = cold.compute(layer)  # compile / load the cache
        vb = _numpy_volumes(layer, cold, kind)
        if not np.allclose(v, vb, rtol=1e-3, atol=1e-9):
            raise AssertionError(f"baseline disagrees: {v} vs {vb}")
        base_ms = _median_ms(
            lambda layer=layer, lv=cold, kind=kind: _numpy_volumes(layer, lv, kind),
            max(3, repeat // 5))
        n0 = cold.stats[0]
        cold_ms = _median_ms(lambda layer=layer, lv=cold: lv.compute(layer), repeat)
        cold_ev = (cold.stats[0] - n0) / (repeat * cold.rays.n)
        lv = LocalVolumes(layer, n_rays=100)
        lv.compute(layer)
        times = []
        n0 = lv.stats[0]
        for i in range(1, repeat + 1):
            _wave(layer, i, base)
            t0 = time.perf_counter()
            v = lv.compute(layer)
            times.append((time.perf_counter() - t0) * 1e3)
        warm_ev = (lv.stats[0] - n0) / (repeat * lv.rays.n)
        vc = cold.compute(layer)
        if not np.allclose(v, vc, rtol=1e-5, atol=1e-12):  # the bisection tolerance, ~2e-6
            raise AssertionError(f"warm start disagrees with the cold march: {v} vs {vc}")
        layer.set_frames(base, layer.frame_mat)
        moving_ms = float(np.median(times))
        label = f"local volumes, {layout} of 20 {kind}s x {lv.rays.n // 20} rays"
        rows.append({"name": f"{label}, moving", "flesh_ms": moving_ms, "baseline_ms": base_ms,
                     "speedup": base_ms / moving_ms, "value": warm_ev,
                     "target": f"<= {TARGET_MS:g} ms", "ok": moving_ms <= TARGET_MS})
        rows.append({"name": f"{label}, cold", "flesh_ms": cold_ms, "baseline_ms": base_ms,
                     "speedup": base_ms / cold_ms, "value": cold_ev,
                     "target": "first frame (none)", "ok": None})
    return rows


if __name__ == "__main__":
    for r in bench_volumes():
        print(f"{r['name']:60s} flesh {r['flesh_ms']:7.3f} ms  numpy {r['baseline_ms']:8.2f} ms  "
              f"x{r['speedup']:<4.0f} {r['value']:5.1f} evals/ray  (target {r['target']})")

"""Soak run: memory, energy and volume over a long simulation with recording.

    python scripts/soak.py [SCENE] [--seconds S] [--no-record] [--every S]
    python scripts/soak.py [SCENE] --replay N    # the recording alone: one frame N times

Prints, every ``--every`` simulated seconds, the resident memory (RSS, MB), the mechanical
energy, the total volume drift and glibc malloc's bytes in use; at the end the RSS growth
after the first 10 s and the memory mappings it went to. With
``--replay``, the scene's 30th frame is recorded N times (new frame numbers, no physics): the
growth is the recording's own. Not a test: a long run's numbers go to the README.
"""

from __future__ import annotations

import argparse
import ctypes
import os
import tempfile
import time
from pathlib import Path

os.environ.setdefault("NUMBA_NUM_THREADS", "1")
os.environ.setdefault("MUJOCO_GL", "egl")


def rss_mb() -> float:
    """Resident set size of this process, MB (Linux /proc)."""
    with open("/proc/self/statm") as f:
        pages = int(f.read().split()[1])
    return pages * os.sysconf("SC_PAGE_SIZE") / 1e6


class _Mallinfo2(ctypes.Structure):
    _fields_ = [(n, ctypes.c_size_t) for n in ("arena", "ordblks", "smblks", "hblks", "hblkhd",
                                                "usmblks", "fsmblks", "uordblks", "fordblks",
                                                "keepcost")]


def malloc_mb() -> float:
    """Bytes in use in glibc's malloc (all arenas; NumPy and Python allocate there, Rerun's
    core and pyarrow do not: they use their own mimalloc), MB."""
    libc = ctypes.CDLL("libc.so.6")
    libc.mallinfo2.restype = _Mallinfo2
    m = libc.mallinfo2()
    return (m.uordblks + m.hblkhd) / 1e6


def mappings_kb() -> dict[str, tuple[int, int]]:
    """Resident kB of each memory mapping (Linux /proc/self/smaps): "start-address name" (a
    file, [heap], or blank: anonymous, e.g. a mimalloc arena of 1 GiB) to (size, RSS) kB."""
    out: dict[str, tuple[int, int]] = {}
    key = None
    with open("/proc/self/smaps") as f:
        for line in f:
            head = line.split()
            if "-" in head[0] and not head[0].endswith(":"):
                lo, hi = (int(x, 16) for x in head[0].split("-"))
                key = f"{head[0].split('-')[0]} {head[5] if len(head) > 5 else ''}"
                out[key] = ((hi - lo) // 1024, 0)
            elif head[0] == "Rss:" and key is not None:
                out[key] = (out[key][0], int(head[1]))
    return out


def print_growth(before: dict[str, tuple[int, int]], after: dict[str, tuple[int, int]]) -> None:
    """The mappings whose resident memory grew most between two :func:`mappings_kb`."""
    grown = sorted(((after[k][1] - before.get(k, (0, 0))[1], k, after[k][0]) for k in after),
                   reverse=True)
    print("RSS growth by mapping (kB, address name, mapping size kB):")
    for d, k, size in grown[:8]:
        print(f"  {d:8d}  {k:40s} {size:10d}")
    print(f"  total {sum(g[0] for g in grown):8d} kB; new mappings: "
          f"{sum(1 for k in after if k not in before)}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("scene", nargs="?", default="ball")
    ap.add_argument("--seconds", type=float, default=120.0, help="simulated seconds")
    ap.add_argument("--every", type=float, default=10.0, help="report interval, simulated s")
    ap.add_argument("--no-record", action="store_true")
    ap.add_argument("--out", default=None, help="recording (default: a temporary file)")
    ap.add_argument("--replay", type=int, default=0, help="record one frame this many times")
    args = ap.parse_args()

    from flesh.record import Recorder
    from flesh.scene import load_scene
    from flesh.sim import Simulation

    out = Path(args.out or tempfile.mkdtemp(prefix="flesh-soak-")) / "soak.rrd"
    rec = None if args.no_record else Recorder(out)
    sim = Simulation(load_scene(args.scene), recorder=rec)
    if args.replay:
        return _replay(sim, args.replay)
    frames = round(args.seconds * sim.fps)
    every = max(1, round(args.every * sim.fps))
    t0 = time.perf_counter()
    base = None
    samples = []  # (frame, RSS MB) after the first 10 s
    e_min = e_max = None
    print(f"{'sim s':>8} {'RSS MB':>8} {'energy J':>10} {'drift %':>8} {'wall s':>8} "
          f"{'malloc MB':>9}")
    for k in range(frames):
        r = sim.render_frame()
        e_min = r.energy if e_min is None else min(e_min, r.energy)
        e_max = r.energy if e_max is None else max(e_max, r.energy)
        if (k + 1) % every == 0:
            mb = rss_mb()
            if base is None and r.time >= 10.0 - 1e-9:
                base = mb
                maps0 = mappings_kb()
            if base is not None:
                samples.append((k, mb))
            drift = 100 * sim.summary.volume_drift.get("total", 0.0)
            print(f"{r.time:8.2f} {mb:8.1f} {r.energy:10.4f} {drift:8.3f} "
                  f"{time.perf_counter() - t0:8.1f} {malloc_mb():9.1f}", flush=True)
    end = rss_mb()  # before close: the recording's memory is the run's
    if base is not None:
        print_growth(maps0, mappings_kb())
    if rec is not None:
        t = time.perf_counter()
        rec.close()
        print(f"recording closed in {time.perf_counter() - t:.2f} s")
    print(f"RSS growth after the first 10 s: {end - base:.1f} MB" if base is not None else
          f"RSS at the end: {end:.1f} MB")
    if len(samples) > 2:
        import numpy as np

        k, mb = np.array(samples).T
        print(f"RSS slope after the first 10 s (least squares): "
              f"{np.polyfit(k, mb, 1)[0] * 1e3:.2f} kB per frame")
    print(f"energy in [{e_min:.4f}, {e_max:.4f}] J; largest volume drift "
          f"{100 * sim.summary.volume_drift.get('total', 0.0):.3f} %")
    if rec is not None:
        print(f"recording {out}: {out.stat().st_size / 1e6:.1f} MB")


def _replay(sim, n: int) -> None:
    """Record the 30th frame n times: memory growth per frame of the recording path alone."""
    import gc

    for _ in range(30):
        r = sim.render_frame()
    meshes = sim._skins()
    base = None
    for k in range(n):
        r.frame += 1
        r.time += 1.0 / sim.fps
        sim._record(r, meshes)
        if k == min(500, n // 2):
            gc.collect()
            base = (k, rss_mb())
    gc.collect()
    grow = rss_mb() - base[1]
    print(f"recording only: {grow:.1f} MB over {n - base[0]} frames, "
          f"{grow / (n - base[0]) * 1e3:.2f} kB per frame")
    sim.recorder.close()


if __name__ == "__main__":
    main()

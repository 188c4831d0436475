"""Where a frame goes: per bundled scene, the share of a rendered frame spent in each stage.

Usage: ``python scripts/profile_frames.py [--frames N] [--out frames.json] [SCENE ...]``

Runs each scene (as ``flesh run`` would: its own skin kind, volumes, a Rerun recording to a
temporary file) for a few warm-up frames, then profiles ``N`` frames with cProfile and
attributes the cumulative time of the stage functions below; prints a Markdown table (ms per
frame) for the README and writes JSON. cProfile adds overhead to Python-level calls, so the
total is a little above the unprofiled frame; the compiled kernels are single calls and are
measured as they are.
"""

from __future__ import annotations

import argparse
import cProfile
import json
import os
import pstats
import sys
import tempfile
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))

# stage -> (file suffix, function name) whose cumulative time is the stage's; "~" names a
# built-in (MuJoCo's C functions), matched by substring
STAGES = {
    "physics (MuJoCo)": [("~", "mj_step1"), ("~", "mj_step2")],
    "pose + tracks": [("engine.py", "_pose_layer"), ("engine.py", "_apply_inputs")],
    "contact": [("contact.py", "step")],
    "volumes": [("volume.py", "compute"), ("volume.py", "step")],  # rays, then the PD step
    "skin": [("engine.py", "_skins")],
    "skin quality": [("engine.py", "_skin_quality")],
    "recording": [("sim.py", "_record")],
}


def _cumulative(stats: pstats.Stats, suffix: str, name: str) -> float:
    total = 0.0
    for (file, _line, fn), (_cc, _nc, _tt, ct, _callers) in stats.stats.items():
        if (suffix == "~" and file == "~" and name in fn) or (fn == name
                                                               and file.endswith(suffix)):
            total += ct
    return total


def profile_scene(name: str, frames: int) -> dict:
    from flesh.record import Recorder
    from flesh.scene import load_scene
    from flesh.sim import Simulation

    with tempfile.TemporaryDirectory() as tmp:
        sim = Simulation(load_scene(name), recorder=Recorder(Path(tmp) / "p.rrd"))
        for _ in range(3):
            sim.render_frame()
        pr = cProfile.Profile()
        pr.enable()
        for _ in range(frames):
            sim.render_frame()
        pr.disable()
        sim.recorder.close()
    st = pstats.Stats(pr)
    frame = _cumulative(st, "sim.py", "render_frame") / frames * 1e3
    row = {"scene": name, "frame_ms": frame, "steps_per_frame": sim.steps_per_frame}
    seen = 0.0
    for stage, fns in STAGES.items():
        ms = sum(_cumulative(st, f, n) for f, n in fns) / frames * 1e3
        row[stage] = ms
        seen += ms
    row["other"] = max(frame - seen, 0.0)
    return row


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("scenes", nargs="*", help="scenes (default: every bundled scene)")
    ap.add_argument("--frames", type=int, default=20)
    ap.add_argument("--out", default="frames.json")
    args = ap.parse_args(argv)
    os.environ.setdefault("NUMBA_NUM_THREADS", "1")
    from flesh.scene import bundled_scenes

    rows = [profile_scene(n, args.frames) for n in (args.scenes or sorted(bundled_scenes()))]
    cols = ["frame_ms", *STAGES, "other"]
    print("| scene | steps/frame | " + " | ".join(c.replace("_ms", " (ms)") for c in cols) + " |")
    print("|---|---|" + "---|" * len(cols))
    for r in rows:
        print(f"| {r['scene']} | {r['steps_per_frame']} | "
              + " | ".join(f"{r[c]:.1f}" for c in cols) + " |")
    Path(args.out).write_text(json.dumps(rows, indent=2))


if __name__ == "__main__":
    main()

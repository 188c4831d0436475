"""The ``flesh`` command: run scenes, list them, write auto-coat descriptions.

    flesh run [SCENE] [--duration S | --frames N] [--fps F] [--out FILE.rrd]
              [--export DIR] [--summary FILE.json] [--track FILE] [--skin KIND]
    flesh scenes
    flesh coat MODEL.xml [-o FILE.toml]
    flesh batch PLAN.toml [--engine local|ray] [--workers N] [--address ADDR] [--resume]

Exit codes: 0 success; 1 a run of a batch failed; 2 bad input (a file, a name, a parameter:
one line on stderr); 3 the simulation diverged (the recording up to the last good frame is kept).
"""

from __future__ import annotations

import argparse
import json
import logging
import math
import os
import sys
from pathlib import Path

EXIT_BAD_INPUT = 2
EXIT_DIVERGED = 3


def _parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="flesh", description="Layered deformable models with "
                                 "implicit surfaces (Cani-Gascuel 1998) on MuJoCo.")
    ap.add_argument("--debug", action="store_true", help="show tracebacks and debug logs")
    sub = ap.add_subparsers(dest="command", required=True)

    run = sub.add_parser("run", help="simulate a scene and write a Rerun recording")
    run.set_defaults(parser=run)
    run.add_argument("scene", nargs="?", default=None,
                     help="an MJCF file (a TOML layer description beside it is used) or a "
                          "bundled scene name; default: the bundled default scene")
    length = run.add_mutually_exclusive_group()
    length.add_argument("--duration", type=float, help="simulated seconds (default: scene's)")
    length.add_argument("--frames", type=int, help="number of rendered frames")
    run.add_argument("--fps", type=float, help="render rate in frames per second")
    run.add_argument("--out", default="flesh.rrd", help="Rerun recording (default flesh.rrd)")
    run.add_argument("--export", metavar="DIR", help="write each frame's skins to DIR")
    run.add_argument("--format", default="ply", choices=("ply", "glb", "obj"),
                     help="mesh export format (default ply)")
    run.add_argument("--summary", metavar="FILE.json", help="also write the summary as JSON")
    run.add_argument("--track", metavar="FILE", action="append", default=[],
                     help="extra track file (CSV/JSON channels, or a viseme JSON); repeatable")
    run.add_argument("--skin", choices=("tracked", "marching_cubes"), help="skin kind")
    run.add_argument("--no-progress", action="store_true", help="no progress bar")

    sub.add_parser("scenes", help="list the bundled scenes")

    batch = sub.add_parser("batch", help="many runs: clips x parameter sweeps (flesh.batch)")
    batch.add_argument("plan", help="the plan (TOML; schema in flesh/batch.py and the README)")
    batch.add_argument("--engine", default="local", choices=("local", "ray"),
                       help="local worker processes (default) or Ray")
    batch.add_argument("--workers", type=int, help="concurrent runs (default: one per core)")
    batch.add_argument("--address", help="Ray cluster address (default: start a local Ray)")
    batch.add_argument("--resume", action="store_true", help="skip runs already finished ok")
    batch.add_argument("--no-progress", action="store_true", help="no progress bar")

    coat = sub.add_parser("coat", help="write the auto-coat layer description of an MJCF")
    coat.add_argument("model", help="MJCF file")
    coat.add_argument("-o", "--output", help="TOML file (default: print to stdout)")
    return ap


def main(argv=None) -> int:
    ap = _parser()
    args = ap.parse_args(argv)
    logging.basicConfig(level=logging.DEBUG if args.debug else logging.WARNING,
                        format="flesh: %(levelname)s: %(message)s")
    from flesh.errors import FleshError

    _route_mujoco_warnings()
    try:
        if args.command == "scenes":
            return _scenes()
        if args.command == "coat":
            return _coat(args)
        if args.command == "batch":
            return _batch(args)
        return _run(args, args.parser)
    except FleshError as exc:
        if args.debug:
            raise
        one_line = " ".join(str(exc).split())  # MuJoCo's messages span lines; keep their words
        print(f"flesh: error: {one_line}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        print("flesh: interrupted", file=sys.stderr)
        return 130


def _route_mujoco_warnings() -> None:
    """MuJoCo prints its warnings to stderr itself; flesh reports them as one error line
    (step and time), so MuJoCo's own text goes to the debug log instead."""
    import mujoco

    mlog = logging.getLogger("flesh.mujoco")
    mujoco.set_mju_user_warning(lambda msg: mlog.debug("MuJoCo: %s", msg.strip()))


def _scenes() -> int:
    from flesh.scene import DEFAULT_SCENE, bundled_scenes, scene_description

    for name, path in sorted(bundled_scenes().items()):
        mark = " (default)" if name == DEFAULT_SCENE else ""
        print(f"{name:16s} {scene_description(path)}{mark}")
    return 0


def _coat(args) -> int:
    from flesh.scene import coat_description

    text = coat_description(args.model)
    if args.output:
        Path(args.output).write_text(text)
        print(f"wrote {args.output}", file=sys.stderr)
    else:
        sys.stdout.write(text)
    return 0


def _batch(args) -> int:
    from flesh import batch
    from flesh.errors import PlanError

    if args.workers is not None and args.workers < 1:
        raise PlanError(f"--workers must be an integer >= 1, got {args.workers}")
    plan = batch.load_plan(args.plan)
    bar = None
    if not args.no_progress and sys.stderr.isatty():
        from tqdm import tqdm

        bar = tqdm(total=len(plan.runs), unit="run", desc=plan.path.stem, file=sys.stderr)
    rows = batch.execute(plan, engine=args.engine, workers=args.workers, address=args.address,
                         resume=args.resume, progress=(lambda _r: bar.update(1)) if bar else None)
    if bar is not None:
        bar.close()
    _print_batch(rows)
    print(f"{sum(r['status'] == 'ok' for r in rows)}/{len(rows)} runs ok; table in "
          f"{plan.out / 'results.csv'} and results.json")
    return batch.exit_code(rows)


def _print_batch(rows) -> None:
    table = [("run", "status", "frames", "sim s", "wall s", "rtf", "drift %", "pen mm", "force N")]
    for r in rows:
        cells = ("-",) * 7
        if r["frames"] is not None:
            drift = 100 * r["volume_drift"].get("total", 0.0)
            cells = (f"{r['frames']}", f"{r['sim_time']:.3f}", f"{r['wall_time']:.2f}",
                     f"{r['real_time_factor']:.2f}", f"{drift:.2f}",
                     f"{r['max_penetration'] * 1e3:.3f}", f"{r['max_force']:.2f}")
        table.append((r["run"], r["status"] + (" (resumed)" if r["resumed"] else ""), *cells))
    w = [max(len(row[i]) for row in table) for i in range(len(table[0]))]
    for row in table:
        print("  ".join(c.ljust(n) for c, n in zip(row, w, strict=True)).rstrip())
    for r in rows:
        if r["reason"]:
            print(f"flesh: {r['run']}: {r['status']}: {r['reason']}", file=sys.stderr)


def _load_with_tracks(scene_arg, track_files):
    from flesh.scene import DEFAULT_SCENE, load_scene, with_track_files

    scene = load_scene(scene_arg if scene_arg is not None else DEFAULT_SCENE)
    return with_track_files(scene, track_files)


def _run(args, ap) -> int:
    os.environ.setdefault("MUJOCO_GL", "egl")
    if args.frames is not None and args.frames <= 0:
        ap.error(f"--frames must be a positive integer, got {args.frames}")
    for label, v in (("--duration", args.duration), ("--fps", args.fps)):
        if v is not None and not (math.isfinite(v) and v > 0):
            ap.error(f"{label} must be a number > 0, got {v}")
    from flesh.record import Recorder
    from flesh.sim import Simulation

    scene = _load_with_tracks(args.scene, args.track)
    out = Path(args.out)
    if out.suffix != ".rrd":
        ap.error(f"--out must name a .rrd file, got {args.out!r}")
    recorder = Recorder(out)
    recording = recorder.enabled
    try:
        sim = Simulation(scene, fps=args.fps, recorder=recorder, export_dir=args.export,
                         export_format=args.format, skin=args.skin)
        frames = args.frames
        if frames is None:  # a frame is a whole number of physics steps
            frame_dt = sim.steps_per_frame * float(sim.model.opt.timestep)
            frames = max(1, round((args.duration or scene.duration) / frame_dt))
        bar = None
        if not args.no_progress and sys.stderr.isatty():
            from tqdm import tqdm

            bar = tqdm(total=frames, unit="frame", desc=scene.name, file=sys.stderr)
        summary = sim.run(frames, progress=(lambda _f: bar.update(1)) if bar else None)
        if bar is not None:
            bar.close()
    finally:
        recorder.close()
    summary.recording = str(out) if recording else None
    _print_summary(summary)
    if args.summary:
        Path(args.summary).write_text(json.dumps(summary.as_dict(), indent=2, default=float))
    if summary.stopped:
        print(f"flesh: error: {summary.stopped}; recording kept up to frame "
              f"{summary.frames - 1} in {out}", file=sys.stderr)
        return EXIT_DIVERGED
    return 0


def _print_summary(s) -> None:
    rows = [
        ("scene", s.scene),
        ("frames", f"{s.frames}"),
        ("physics steps", f"{s.steps}"),
        ("simulated time", f"{s.sim_time:.3f} s"),
        ("wall time", f"{s.wall_time:.2f} s"),
        ("real-time factor", f"{s.real_time_factor:.2f}"),
        ("largest penetration", f"{s.max_penetration * 1e3:.3f} mm"),
        ("largest contact force", f"{s.max_force:.3f} N"),
        ("MuJoCo warnings", f"{s.warnings}"),
    ]
    rows += [(f"volume drift {k}", f"{100 * v:.2f} %") for k, v in s.volume_drift.items()]
    rows.append(("recording", s.recording or "(disabled: RERUN=off)"))
    w = max(len(k) for k, _ in rows)
    for k, v in rows:
        print(f"{k:<{w}}  {v}")


if __name__ == "__main__":
    sys.exit(main())

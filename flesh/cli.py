"""The ``flesh`` command: run scenes, list them, write auto-coat descriptions.

    flesh run [SCENE] [--duration S | --frames N] [--fps F] [--out FILE.rrd]
              [--export DIR] [--summary FILE.json] [--track FILE] [--skin KIND]
    flesh scenes
    flesh coat MODEL.xml [-o FILE.toml]

Exit codes: 0 success; 2 bad input (a file, a name, a parameter: one line on stderr);
3 the simulation diverged (the recording up to the last good frame is kept).
"""

from __future__ import annotations

import argparse
import dataclasses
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


def _load_with_tracks(scene_arg, track_files):
    from flesh.errors import SceneError
    from flesh.scene import DEFAULT_SCENE, load_scene
    from flesh.tracks import VisemeTrack, load_track_file

    scene = load_scene(scene_arg if scene_arg is not None else DEFAULT_SCENE)
    if not track_files:
        return scene
    tracks = dict(scene.tracks)
    visemes = scene.visemes
    for f in track_files:
        p = Path(f)
        if not p.is_file():
            raise SceneError(f"--track {f}: no such file")
        if p.suffix == ".json" and '"keys"' in p.read_text():
            visemes = VisemeTrack.load(p)
            if not scene.viseme_shapes:
                raise SceneError(f"--track {f}: a viseme track needs [visemes] shapes in the "
                                 f"scene {scene.name!r}, which has none")
        else:
            tracks.update(load_track_file(p))
    return dataclasses.replace(scene, tracks=tracks, visemes=visemes)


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
        ("largest friction force", f"{s.max_friction:.3f} N"),
        ("largest slip speed", f"{s.max_slip * 1e3:.2f} mm/s"),
        ("MuJoCo warnings", f"{s.warnings}"),
    ]
    rows += [(f"volume drift {k}", f"{100 * v:.2f} %") for k, v in s.volume_drift.items()]
    rows.append(("recording", s.recording or "(disabled: RERUN=off)"))
    w = max(len(k) for k, _ in rows)
    for k, v in rows:
        print(f"{k:<{w}}  {v}")


if __name__ == "__main__":
    sys.exit(main())

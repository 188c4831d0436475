"""The ``flesh`` command: run scenes, list them, write auto-coat descriptions.

    flesh [--version] [--quiet] [--debug] COMMAND ...
    flesh run [SCENE] [--duration S | --frames N] [--fps F] [--out FILE.rrd] [--no-record]
              [--spawn] [--connect ADDR] [--serve]
              [--export DIR [--format ply|obj|glb|usd]] [--summary FILE.json]
              [--track FILE] [--skin KIND] [--mesh FILE] [--quiet]
    flesh scenes
    flesh export RUN.rrd [--format usd|glb|ply|obj] [-o DIR]
    flesh coat MODEL.xml [-o FILE.toml]
    flesh batch PLAN.toml [--engine local|ray] [--workers N] [--address ADDR] [--resume]

Exit codes: 0 success; 2 bad input (a file, a name, a parameter, an output path: one line on
stderr, nothing simulated); 3 the run stopped (diverged, non-finite state, energy watchdog: one
line with the step and time; the recording up to the last good frame and the summary are
kept); 130 / 143 interrupted by SIGINT / SIGTERM (the current frame finishes, the recording is
closed, the summary says ``stopped = "interrupted"``); 1 an internal error (a bug: one line,
``--debug`` shows the traceback); ``flesh batch``: 1 when a run of the batch failed (its row
says why).
"""

from __future__ import annotations

import argparse
import json
import logging
import math
import os
import signal
import sys
from pathlib import Path

EXIT_INTERNAL = 1
EXIT_BAD_INPUT = 2
EXIT_DIVERGED = 3
EXIT_SIGNAL = {signal.SIGINT: 130, signal.SIGTERM: 143}  # 128 + signal number
MAX_FRAMES = 10_000_000  # with MAX_DURATION: loops and frame numbers stay small integers


class _Parser(argparse.ArgumentParser):
    """argparse with flesh's one-line errors (no usage block; ``--help`` shows it)."""

    def error(self, message):
        raise _ArgError(f"{self.prog}: {message}")


class _ArgError(Exception):
    """A command-line error (argparse's or a bound checked by flesh): exit 2, one line."""


class _Interrupt:
    """SIGINT/SIGTERM handling of ``flesh run``, the same at any moment.

    The handler never raises (code that catches BaseException, such as trimesh's optional
    imports, would swallow a KeyboardInterrupt, and one raised inside an extension module's
    initialisation turns into an ImportError). It remembers the signal and, while nothing is
    in progress that must finish (loading, before the first frame), calls ``exit_now``: close
    the recording, write the summary, exit. During the frame loop the current frame finishes
    and the loop stops (:meth:`stop_reason`).
    """

    def __init__(self, leave_process: bool = False):
        self.signum = None
        self.exit_now = None  # callable() -> never returns; None: only remember the signal
        # the command itself (not main(argv) called in-process): once everything is written,
        # leave without the interpreter's teardown (atexit handlers, module and extension
        # finalisers), which took 1.5-2 s of the 2 s a signal took to end a run
        self.leave_process = leave_process

    def install(self):
        for sig in EXIT_SIGNAL:
            signal.signal(sig, self._handle)

    def _handle(self, signum, _frame):
        if self.signum is None:
            self.signum = signum
        if self.exit_now is not None:
            exit_now, self.exit_now = self.exit_now, None
            exit_now()

    def stop_reason(self):
        return "interrupted" if self.signum is not None else None

    def code(self) -> int:
        return EXIT_SIGNAL.get(self.signum, 130)


def _parser() -> argparse.ArgumentParser:
    ap = _Parser(prog="flesh", description="Layered deformable models with "
                 "implicit surfaces (Cani-Gascuel 1998) on MuJoCo.")
    ap.add_argument("--debug", action="store_true", help="show tracebacks and debug logs")
    ap.add_argument("--version", action="version", version=f"flesh {_version()}")
    ap.add_argument("-q", "--quiet", action="store_true",
                    help="errors only: no progress bar, no summary table, no warnings")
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
    run.add_argument("--no-record", action="store_true", help="write no recording file")
    run.add_argument("--spawn", action="store_true", help="start a Rerun viewer and stream to it")
    run.add_argument("--connect", metavar="ADDR",
                     help="stream to a running Rerun viewer or server (HOST:PORT or a "
                          "rerun+http:// URL)")
    run.add_argument("--serve", action="store_true",
                     help="serve the run to a browser viewer (the URL is printed); after the "
                          "run, keep serving until Ctrl-C")
    run.add_argument("--export", metavar="DIR", help="write each frame's skins to DIR")
    run.add_argument("--format", default="ply", choices=("ply", "glb", "obj", "usd"),
                     help="mesh export format (default ply)")
    run.add_argument("--summary", metavar="FILE.json", help="also write the summary as JSON")
    run.add_argument("--track", metavar="FILE", action="append", default=[],
                     help="extra track file (CSV/JSON channels, or a viseme JSON); repeatable")
    run.add_argument("--skin", choices=("tracked", "marching_cubes"), help="skin kind")
    run.add_argument("--mesh", metavar="FILE",
                     help="an artist mesh (OBJ/GLB/PLY, rest pose) worn over the layer's only "
                          "part, instead of [render].mesh (e.g. the bundled "
                          "character_body.obj)")
    run.add_argument("--no-progress", action="store_true", help="no progress bar")
    run.add_argument("-q", "--quiet", action="store_true", default=argparse.SUPPRESS,
                     help="errors only (as flesh --quiet)")

    sub.add_parser("scenes", help="list the bundled scenes")

    exp = sub.add_parser("export", help="convert a recording to USD (or glb/ply/obj) after a run")
    exp.add_argument("recording", help="a .rrd written by flesh run")
    exp.add_argument("--format", default="usd", choices=("usd", "glb", "ply", "obj"),
                     help="export format (default usd)")
    exp.add_argument("-o", "--output", metavar="DIR",
                     help="folder to write to (default: the recording's folder)")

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


def _version() -> str:
    from flesh import __version__

    return __version__


def _error(message: str) -> None:
    one_line = " ".join(str(message).split())  # MuJoCo's messages span lines; keep the words
    print(f"flesh: error: {one_line}", file=sys.stderr)


def main(argv=None) -> int:
    interrupt = _Interrupt(leave_process=argv is None)
    previous = {sig: signal.getsignal(sig) for sig in EXIT_SIGNAL}
    try:
        interrupt.install()
    except ValueError:  # not the main thread (an embedding application): its own handlers
        interrupt = None
    try:
        return _main(argv, interrupt)
    finally:
        logging.captureWarnings(False)
        if interrupt is not None:
            for sig, h in previous.items():
                signal.signal(sig, h)


def _main(argv, interrupt) -> int:
    debug = argv is not None and "--debug" in argv or argv is None and "--debug" in sys.argv
    try:
        args = _parser().parse_args(argv)
        quiet = args.quiet and not args.debug
        logging.basicConfig(level=logging.DEBUG if args.debug else
                            logging.ERROR if quiet else logging.WARNING,
                            format="flesh: %(levelname)s: %(message)s")
        # numpy's RuntimeWarnings (an overflowing track...) are followed by flesh's own
        # one-line error; they show with --debug only
        logging.captureWarnings(True)
        logging.getLogger("py.warnings").setLevel(logging.DEBUG if args.debug else
                                                  logging.ERROR)
        from flesh.errors import FleshError

        try:
            if args.command == "scenes":
                return _scenes()
            if args.command == "coat":
                _route_mujoco_warnings()
                return _coat(args)
            if args.command == "batch":
                return _batch(args)
            if args.command == "export":
                return _export(args)
            return _run(args, interrupt)
        except FleshError as exc:
            if args.debug:
                raise
            _error(exc)
            return EXIT_BAD_INPUT
    except _ArgError as exc:
        _error(exc)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:  # flesh's own handler is not installed (not the main thread)
        print("flesh: interrupted", file=sys.stderr)
        return 130
    except Exception as exc:  # a bug: one line, not a traceback, unless --debug
        if debug:
            raise
        _error(f"internal error: {type(exc).__name__}: {exc} (--debug shows the traceback)")
        return EXIT_INTERNAL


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

    if args.output:
        _check_output_file(args.output, "-o")
    text = coat_description(args.model)
    if args.output:
        Path(args.output).write_text(text, encoding="utf-8")
        if not args.quiet:
            print(f"wrote {args.output}", file=sys.stderr)
    else:
        sys.stdout.write(text)
    return 0


def _export(args) -> int:
    from flesh.errors import SceneError
    from flesh.export import export_recording

    rrd = Path(args.recording)
    if not rrd.is_file():
        raise SceneError(f"{rrd}: no such recording")
    folder = Path(args.output) if args.output else (rrd.parent if str(rrd.parent) else Path("."))
    _check_output_dir(str(folder), "-o")
    export_recording(rrd, folder, args.format)
    if not args.quiet:
        print(f"wrote {args.format} export of {rrd} to {folder}", file=sys.stderr)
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


def _mesh_path(arg):
    """``--mesh``: a file, else the name of a mesh bundled with the scenes."""
    if arg is None or Path(arg).is_file():
        return arg
    from flesh.scene import bundled_scenes

    bundled = Path(next(iter(bundled_scenes().values()))).parent / arg
    return bundled if bundled.is_file() else arg  # a missing file: load_artist_mesh says so


def _load_with_tracks(scene_arg, track_files):
    from flesh.scene import DEFAULT_SCENE, load_scene, with_track_files

    scene = load_scene(scene_arg if scene_arg is not None else DEFAULT_SCENE)
    return with_track_files(scene, track_files)


def _check_output_file(path: str, flag: str) -> None:
    """Fail before simulating when ``path`` cannot be written (exit 2, one line)."""
    from flesh.errors import SceneError

    p = Path(path)
    if p.is_dir():
        raise SceneError(f"{flag} {path}: is a directory; expected a file name")
    parent = p.parent if str(p.parent) else Path(".")
    if not parent.is_dir():
        raise SceneError(f"{flag} {path}: folder {str(parent)!r} does not exist")
    if not os.access(parent, os.W_OK | os.X_OK) or (p.exists() and not os.access(p, os.W_OK)):
        raise SceneError(f"{flag} {path}: not writable (permission denied)")


def _check_output_dir(path: str, flag: str) -> None:
    """Create the export folder now (exit 2, one line, when it cannot be)."""
    from flesh.errors import SceneError

    p = Path(path)
    if p.exists() and not p.is_dir():
        raise SceneError(f"{flag} {path}: is a file; expected a folder")
    try:
        p.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise SceneError(f"{flag} {path}: cannot create the folder: {e.strerror or e}") from e
    if not os.access(p, os.W_OK | os.X_OK):
        raise SceneError(f"{flag} {path}: not writable (permission denied)")


def _check_numbers(args) -> None:
    from flesh.spec import MAX_DURATION, MAX_FPS, MIN_FPS

    if args.frames is not None and not 1 <= args.frames <= MAX_FRAMES:
        raise _ArgError(f"flesh run: --frames must be an integer in [1, {MAX_FRAMES}], "
                        f"got {args.frames}")
    if args.duration is not None and not (math.isfinite(args.duration)
                                          and 0 < args.duration <= MAX_DURATION):
        raise _ArgError(f"flesh run: --duration must be a number of seconds in (0, "
                        f"{MAX_DURATION:g}], got {args.duration:g}")
    if args.fps is not None and not (math.isfinite(args.fps) and MIN_FPS <= args.fps <= MAX_FPS):
        raise _ArgError(f"flesh run: --fps must be a number in [{MIN_FPS:g}, {MAX_FPS:g}], got "
                        f"{args.fps:g}")
    if Path(args.out).suffix != ".rrd":
        raise _ArgError(f"flesh run: --out must name a .rrd file, got {args.out!r}")


def _kernels_cold() -> bool:
    """True when Numba's cache holds none of flesh's compiled field kernels (a first run)."""
    import numba

    root = Path(numba.config.CACHE_DIR) if numba.config.CACHE_DIR else \
        Path(__file__).resolve().parent / "__pycache__"
    return not any(root.rglob("field.*.nbi"))


def _run(args, interrupt) -> int:
    # flesh draws nothing with MuJoCo's renderer: skip importing a GL context (EGL: ~40 ms)
    os.environ.setdefault("MUJOCO_GL", "disable")
    pause = None
    if interrupt is not None and interrupt.leave_process:  # flesh's own process
        from flesh.collector import LoadingPause

        pause = LoadingPause()  # ends once the simulation is built
    _check_numbers(args)
    if not args.no_record:
        _check_output_file(args.out, "--out")
    if args.summary:
        _check_output_file(args.summary, "--summary")
    if args.export:
        _check_output_dir(args.export, "--export")
    from flesh.summary import RunSummary

    out = Path(args.out)
    def stopped_loading():  # a signal while loading: an empty run, written at once
        try:
            code = _stopped_loading(args, out, interrupt)
        except Exception:  # noqa: BLE001 - e.g. rerun half imported: exit once it is loaded
            logging.getLogger(__name__).debug("empty recording not written", exc_info=True)
            return
        _leave(code)

    if interrupt is not None:
        interrupt.exit_now = stopped_loading
        if interrupt.signum is not None:
            stopped_loading()
    helper = None
    if _kernels_cold():
        from flesh import prewarm

        # the step's kernels compile on a second core while this run compiles its skins'
        helper = prewarm.spawn(args.scene or "character")
        if sys.stderr.isatty() and not args.quiet:
            print("flesh: compiling the kernels (first run only; later runs start in seconds"
                  + (", a second process helps" if helper else "") + ")", file=sys.stderr)
    from flesh.record import Recorder  # rerun: 1-2 s

    if interrupt is not None:
        interrupt.exit_now = None  # while the recorder opens: remember a signal
    recorder = Recorder(None if args.no_record else out, spawn=args.spawn,
                        connect=args.connect, serve=args.serve)
    for url in recorder.urls if not args.quiet or args.serve else ():  # --serve: the URL
        print(f"flesh: streaming to {url}", file=sys.stderr)
    state = {"summary": RunSummary(Path(args.scene or "character").stem)}
    recording = str(out) if recorder.enabled and not args.no_record else None

    def finish() -> int:
        summary = state["summary"]
        serving = args.serve and recorder.enabled and summary.stopped is None
        if not serving:
            recorder.close()
        summary.recording = recording
        _write_summary(args, summary)
        if serving and interrupt is not None:
            recorder.flush()
            print(f"flesh: run finished; still serving at {recorder.urls[-1]} (Ctrl-C stops)",
                  file=sys.stderr)
            while interrupt.signum is None:
                signal.pause()
            recorder.close()
            return 0
        recorder.close()
        if summary.stopped == "interrupted":
            print(f"flesh: interrupted; recording closed with {summary.frames} frames in {out}",
                  file=sys.stderr)
            if interrupt.leave_process:
                _leave(interrupt.code())
            return interrupt.code()
        if summary.stopped:
            kept = (f"recording kept up to frame {summary.frames - 1}" if summary.frames
                    else "no frame recorded")
            _error(f"{summary.stopped}; {kept} in {out}")
            return EXIT_DIVERGED
        return 0

    def exit_now():  # a signal before the first frame: an empty run, everything written
        state["summary"].stopped = "interrupted"
        _leave(finish())

    if interrupt is not None:
        if interrupt.signum is not None:
            exit_now()
        interrupt.exit_now = exit_now
    try:
        _route_mujoco_warnings()
        from flesh.sim import Simulation
        from flesh.spec import MAX_DURATION

        scene = _load_with_tracks(args.scene, args.track)
        state["summary"] = RunSummary(scene.name, scene_file=str(scene.xml_path))
        rate = 1.0 / float(scene.model.opt.timestep)
        if args.fps is not None and args.fps > rate:
            raise _ArgError(f"flesh run: --fps must be at most the physics rate 1/timestep = "
                            f"{rate:g} of {scene.xml_path}, got {args.fps:g}")
        sim = Simulation(scene, fps=args.fps, recorder=recorder, export_dir=args.export,
                         export_format=args.format, skin=args.skin,
                         mesh=_mesh_path(args.mesh))
        if pause is not None:
            pause.end()
        if helper is not None:
            prewarm.wait_stepped(helper)  # it compiled the step's kernels meanwhile
        frames = args.frames
        if frames is None:  # frame k renders at (k + 1) / fps
            frames = max(1, round((args.duration or scene.duration) * sim.fps))
        if frames / sim.fps > MAX_DURATION:
            raise _ArgError(f"flesh run: --frames {frames} at {sim.fps:g} fps is more than "
                            f"{MAX_DURATION:g} s of simulated time")
        bar = None
        if not args.no_progress and not args.quiet and sys.stderr.isatty():
            from tqdm import tqdm

            bar = tqdm(total=frames, unit="frame", desc=scene.name, file=sys.stderr)
        if interrupt is not None:
            interrupt.exit_now = None  # from here on: finish the frame, then stop
            if interrupt.signum is not None:
                exit_now()
        state["summary"] = sim.run(frames, progress=(lambda _f: bar.update(1)) if bar else None,
                                   stop=interrupt.stop_reason if interrupt is not None else None)
        if bar is not None:
            bar.close()
    except BaseException:
        if interrupt is not None:
            interrupt.exit_now = None
        recorder.close()
        raise
    code = finish()
    if interrupt is not None and interrupt.leave_process:
        # the command itself, everything written and closed: the interpreter's teardown
        # (Rerun's, Numba's and MuJoCo's finalisers) took 0.3-0.5 s of a 2 s run
        _leave(code)
    return code


def _write_summary(args, summary) -> None:
    """The summary table on stdout (unless ``--quiet``) and in ``--summary FILE.json``."""
    if not args.quiet:
        _print_summary(summary, args.no_record)
    if args.summary:
        Path(args.summary).write_text(json.dumps(summary.as_dict(), indent=2, default=float),
                                      encoding="utf-8")


def _stopped_loading(args, out: Path, interrupt) -> int:
    """A signal came before the recorder opened: write an empty recording (without importing
    rerun, :mod:`flesh.record_empty`) and the summary of an empty run; the exit code."""
    from flesh.record_empty import rerun_disabled, write_empty_recording
    from flesh.summary import RunSummary

    summary = RunSummary(Path(args.scene or "character").stem, stopped="interrupted")
    if not args.no_record and not rerun_disabled():
        out.parent.mkdir(parents=True, exist_ok=True)
        write_empty_recording(out)  # first: if it fails, nothing is written yet
        summary.recording = str(out)
    _write_summary(args, summary)
    print(f"flesh: interrupted while loading; recording closed with 0 frames in {out}"
          if summary.recording else "flesh: interrupted while loading", file=sys.stderr)
    return interrupt.code()


def _leave(code: int) -> None:
    """End the process now with ``code``: the outputs are written and closed; flush what the
    terminal and the log handlers still hold, skip the interpreter's teardown."""
    prewarm = sys.modules.get("flesh.prewarm")
    if prewarm is not None:  # os._exit skips atexit: stop a compiling helper here
        prewarm.stop()
    logging.shutdown()
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except (OSError, ValueError):  # a closed pipe or stream: nothing more to say there
            pass
    os._exit(code)


def _print_summary(s, no_record=False) -> None:
    rows = [
        ("scene", f"{s.scene} ({s.scene_file})" if s.scene_file else s.scene),
        ("frames", f"{s.frames}"),
        ("physics steps", f"{s.steps}"),
        ("simulated time", f"{s.sim_time:.3f} s"),
        ("wall time", f"{s.wall_time:.2f} s"),
        ("real-time factor", f"{s.real_time_factor:.2f}"),
        ("largest skin penetration", f"{s.max_penetration * 1e3:.3f} mm"),
        ("largest compression depth", f"{s.max_compression * 1e3:.3f} mm"),
        ("largest contact force", f"{s.max_force:.3f} N"),
        ("largest friction force", f"{s.max_friction:.3f} N"),
        ("largest slip speed", f"{s.max_slip * 1e3:.2f} mm/s"),
        ("MuJoCo warnings", f"{s.warnings}"),
    ]
    rows += [(f"volume drift {k}", f"{100 * v:.2f} %") for k, v in s.volume_drift.items()]
    rows.append(("recording", s.recording or ("(none: --no-record)" if no_record
                                              else "(disabled: RERUN=off)")))
    w = max(len(k) for k, _ in rows)
    for k, v in rows:
        print(f"{k:<{w}}  {v}")


if __name__ == "__main__":
    sys.exit(main())

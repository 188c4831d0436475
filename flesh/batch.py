"""Many runs (``flesh batch PLAN.toml``): a plan -> a list of runs -> an engine -> a table.

A plan names one scene and a set of runs: motion clips or track files (each run one clip)
and/or a sweep of overrides of the scene's TOML keys. A run does what ``flesh run`` does for
that scene, clip and overrides (the same :class:`~flesh.sim.Simulation`, summary JSON and
exported meshes) in its own folder. Overrides are applied to the parsed TOML in memory (no
file is edited) and validated by :func:`flesh.spec.parse_spec` itself, so a key the loader
does not accept is a bad plan before anything runs.

Engines (no scheduler of ours): ``"local"`` runs on the standard library's
:class:`~concurrent.futures.ProcessPoolExecutor`, ``workers`` processes reused across runs; a
worker that dies costs only its own run (the runs in flight with it are run again, each in a
process of its own). ``"ray"`` submits the same function to Ray (a local Ray, or a cluster at
``address``). Numba is single-threaded in every worker (one run per core).

Plan schema (every key optional but ``scene``; paths relative to the plan's folder)::

    scene = "block"          # a bundled scene name or an MJCF path (its TOML beside it)
    out = "runs"             # the results folder (default "<plan stem>-runs")
    frames = 30              # run length in frames, or duration = 0.5 (s); default the scene's
    fps = 60.0               # render rate (default the scene's)
    skin = "tracked"         # "tracked" | "marching_cubes" (default the scene's)
    outputs = ["summary"]    # any of "summary", "recording", "export"
    format = "ply"           # export format: "ply" | "glb" | "obj"
    clips = "clips/*.csv"    # a glob, a folder, or a list of them: one run per file
    clip_kind = "auto"       # "track" (like --track), "motion" ([tracks].motion), or "auto":
                             # .npy files are motion clips, the others track files
    clip_fps = 30.0          # motion clips: their frame rate ([tracks].fps)
    sweep_mode = "product"   # "product" | "zip" of the [sweep] lists

    [set]                    # TOML overrides for every run
    "render.resolution" = 32
    [sweep]                  # one run per value (per combination), times every clip
    "contact.pressure" = [5e4, 1e5, 2e5]

Each run writes into ``out/<clip>__<key>=<value>...``: ``summary.json`` (as
``flesh run --summary``), ``recording.rrd``, ``meshes/`` and, once it finished ok, the
marker ``run.json`` holding the run's digest (the plan entry plus the contents of the MJCF,
TOML and clip); ``resume=True`` skips runs whose marker digest matches and whose outputs
exist. The table goes to ``out/results.csv`` and ``out/results.json``.
"""

from __future__ import annotations

import contextlib
import copy
import csv
import dataclasses
import glob
import hashlib
import itertools
import json
import logging
import multiprocessing
import os
import re
import shutil
import time
import tomllib
from collections.abc import Callable, Iterable
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from flesh.errors import FleshError, PlanError, SceneError
from flesh.spec import _Table, close_matches, load_spec, parse_spec, show

__all__ = ["ENGINES", "Plan", "Run", "execute", "exit_code", "load_plan", "run_one",
           "scene_for"]

log = logging.getLogger(__name__)

ENGINES = ("local", "ray")
OUTPUTS = ("summary", "recording", "export")
CLIP_KINDS = ("auto", "track", "motion")
CLIP_SUFFIXES = (".csv", ".json", ".npy")  # what a clips folder contributes
SWEEP_MODES = ("product", "zip")
MARKER = "run.json"
WALL_FIELDS = ("wall_time", "real_time_factor", "frames_per_second")
"""Summary fields that measure the machine, not the run (they differ between engines)."""

WORKER_THREADS = dict(NUMBA_NUM_THREADS="1", OMP_NUM_THREADS="1", OPENBLAS_NUM_THREADS="1",
                      MKL_NUM_THREADS="1")
"""One thread per worker process (as Ray does for its workers), set before NumPy and Numba
load in it: ``workers`` runs with a thread pool each would oversubscribe the cores."""

_PLAN_KEYS = ("scene", "out", "frames", "duration", "fps", "skin", "outputs", "format", "clips",
              "clip_kind", "clip_fps", "sweep_mode", "set", "sweep")


@dataclass(frozen=True)
class Run:
    """One run of a plan: what ``flesh run`` would be given, and where it writes.

    Attributes:
        name: the folder name (clip stem, then ``key=value`` of each swept key).
        folder: the run's output folder.
        xml, toml: the scene's MJCF and TOML (None: auto-coat).
        clip: the clip file, or None.
        clip_kind: ``"track"`` or ``"motion"`` (None without a clip).
        params: the swept (key, value) pairs of this run (the table's columns).
        overrides: every (dotted TOML key, value) applied, ``[set]`` first.
        frames, duration, fps: run length (frames, else duration s, else the scene's) and
            render rate (None: the scene's).
        skin: skin kind or None (the scene's).
        outputs: subset of :data:`OUTPUTS`.
        format: mesh export format.
        digest: sha256 of all the above plus the MJCF, TOML and clip contents.
    """

    name: str
    folder: Path
    xml: Path
    toml: Path | None
    clip: Path | None
    clip_kind: str | None
    params: tuple[tuple[str, Any], ...]
    overrides: tuple[tuple[str, Any], ...]
    frames: int | None
    duration: float | None
    fps: float | None
    skin: str | None
    outputs: tuple[str, ...]
    format: str
    digest: str = ""


@dataclass(frozen=True)
class Plan:
    """A validated plan: its file, results folder, runs in table order and digest."""

    path: Path
    out: Path
    runs: tuple[Run, ...]
    digest: str


# ============================================================================ plan -> runs
def load_plan(path: str | Path) -> Plan:
    """Read and validate a plan, every override checked by the TOML loader.

    Raises:
        PlanError: one line naming the plan file and the key (an unknown plan key, a sweep
            over a key the scene's TOML schema does not accept or a value it refuses, a glob
            that matches nothing, an unreadable file).
    """
    p = Path(path)
    try:
        doc = tomllib.loads(p.read_text(encoding="utf-8"))
    except OSError as e:
        raise PlanError(f"{p}: cannot read the plan: {e.strerror or e}") from e
    except tomllib.TOMLDecodeError as e:
        raise PlanError(f"{p}: TOML syntax error: {e}") from e
    try:
        return _plan(p, doc)
    except SceneError as e:  # spec's typed getters name the plan file and key already
        raise PlanError(str(e)) from e


def _plan(p: Path, doc: dict) -> Plan:
    from flesh.scene import scene_files
    from flesh.sim import EXPORT_FORMATS

    f, base = str(p), p.resolve().parent
    unknown = [k for k in doc if k not in _PLAN_KEYS]
    if unknown:
        k = unknown[0]
        raise PlanError(f"{f}: unknown key {show(k)}{close_matches(k, _PLAN_KEYS)} "
                        f"(valid keys: {', '.join(_PLAN_KEYS)})")
    t = _Table(f, "", doc, _PLAN_KEYS)
    scene_arg = t.string("scene", required=True, nonempty=True)
    local = base / scene_arg
    try:
        xml, toml = scene_files(local if local.exists() else scene_arg)
    except SceneError as e:
        raise PlanError(f"{f}: scene: {e}") from e
    xml, toml = xml.resolve(), (toml.resolve() if toml is not None else None)
    toml_doc = _scene_doc(toml)
    frames = t.integer("frames", None, lo=1)
    duration = t.number("duration", lo=0.0, lo_open=True)
    if frames is not None and duration is not None:
        raise PlanError(f"{f}: frames, duration: expected one of them, got both")
    outputs = t.names("outputs", default=("summary",))
    for o in outputs:
        if o not in OUTPUTS:
            raise t.fail("outputs", "a list of " + ", ".join(show(x) for x in OUTPUTS), o)
    common = dict(
        frames=frames, duration=duration, fps=t.number("fps", lo=0.0, lo_open=True),
        skin=t.string("skin", None, choices=("tracked", "marching_cubes")),
        outputs=tuple(dict.fromkeys(outputs)),
        format=t.string("format", "ply", choices=EXPORT_FORMATS))
    clips = _clips(f, base, t)
    kind = t.string("clip_kind", "auto", choices=CLIP_KINDS)
    clip_fps = t.number("clip_fps", lo=0.0, lo_open=True)
    fixed = _leaves(f, "[set]", t.data.get("set", {}))
    combos = _sweep(f, t)
    out = base / t.string("out", f"{p.stem}-runs", nonempty=True)

    def motion(clip):
        if clip is None or _clip_kind(clip, kind) != "motion":
            return []
        return [("tracks.motion", str(clip))] + (
            [("tracks.fps", clip_fps)] if clip_fps is not None else [])

    first_motion = next((c for c in clips if _clip_kind(c, kind) == "motion"), None)
    for combo in combos:  # each combination once: clips differ only in the motion file
        _check(f, toml, toml_doc, fixed, motion(first_motion), combo)
    runs, names = [], set()
    for clip in clips or [None]:
        for combo in combos:
            name = _unique(_run_name(clip.stem if clip else xml.stem, combo), names)
            run = Run(name=name, folder=out / name, xml=xml, toml=toml, clip=clip,
                      clip_kind=None if clip is None else _clip_kind(clip, kind),
                      params=tuple(combo), overrides=tuple(fixed + motion(clip) + list(combo)),
                      **common)
            runs.append(_with_digest(run))
    digest = hashlib.sha256("".join(r.digest for r in runs).encode()).hexdigest()
    return Plan(path=p, out=out, runs=tuple(runs), digest=digest)


def _scene_doc(toml: Path | None) -> dict:
    """The scene's TOML document (validated as ``flesh run`` would), or the auto-coat one."""
    if toml is None:
        return {"layer": {"coat_geoms": True}}  # == flesh.spec.default_spec()
    load_spec(toml)
    return tomllib.loads(toml.read_text(encoding="utf-8"))


def _clips(f: str, base: Path, t: _Table) -> list[Path]:
    v = t.data.get("clips")
    if v is None:
        return []
    pats = [v] if isinstance(v, str) else v
    if not isinstance(pats, list) or not pats or not all(isinstance(s, str) and s for s in pats):
        raise t.fail("clips", "a glob, a folder or a list of them", v)
    out: list[Path] = []
    for pat in pats:
        q = base / pat
        if q.is_dir():
            hits = sorted(x for x in q.iterdir() if x.suffix.lower() in CLIP_SUFFIXES)
        else:
            hits = sorted(Path(x) for x in glob.glob(str(q), recursive=True) if Path(x).is_file())
        if not hits:
            raise PlanError(f"{f}: clips: {show(pat)} matches no file (in {base.resolve()})")
        out += [h.resolve() for h in hits if h.resolve() not in out]
    return out


def _clip_kind(clip: Path, kind: str) -> str:
    if kind != "auto":
        return kind
    return "motion" if clip.suffix.lower() == ".npy" else "track"


def _leaves(f: str, where: str, d: object, prefix: str = "") -> list[tuple[str, Any]]:
    """Flatten ``{"contact": {"pressure": 1}}`` and ``{"contact.pressure": 1}`` alike."""
    if not isinstance(d, dict):
        raise PlanError(f"{f}: {where}: expected a table of TOML keys, got {show(d)}")
    out = []
    for k, v in d.items():
        key = f"{prefix}{k}"
        out += _leaves(f, where, v, key + ".") if isinstance(v, dict) else [(key, v)]
    return out


def _sweep(f: str, t: _Table) -> list[tuple[tuple[str, Any], ...]]:
    """The [sweep] combinations: a product or a zip of the value lists ([()]: no sweep)."""
    mode = t.string("sweep_mode", "product", choices=SWEEP_MODES)
    keys = _leaves(f, "[sweep]", t.data.get("sweep", {}))
    for k, v in keys:
        if not isinstance(v, list) or not v:
            raise PlanError(f"{f}: [sweep] {show(k)}: expected a non-empty list of values, "
                            f"got {show(v)}")
    lists = [[(k, x) for x in v] for k, v in keys]
    if mode == "zip":
        lengths = {len(v) for _, v in keys}
        if len(lengths) > 1:
            raise PlanError(f"{f}: [sweep]: sweep_mode = \"zip\" needs lists of one length, got "
                            + ", ".join(f"{k}: {len(v)}" for k, v in keys))
        return [tuple(c) for c in zip(*lists, strict=True)] if lists else [()]
    return [tuple(c) for c in itertools.product(*lists)]


def _apply(doc: dict, overrides: Iterable[tuple[str, Any]]) -> dict:
    """A copy of ``doc`` with each dotted key set (tables created as needed).

    Raises:
        PlanError (without the file): a key that walks through a value or an array of tables.
    """
    doc = copy.deepcopy(doc)
    for key, value in overrides:
        node, parts = doc, key.split(".")
        for i, part in enumerate(parts[:-1]):
            node = node.setdefault(part, {})
            if not isinstance(node, dict):
                what = "an array of tables" if isinstance(node, list) else "a value"
                raise PlanError(f"{'.'.join(parts[:i + 1])} is {what}, not a table: a dotted "
                                f"key cannot reach into it")
        node[parts[-1]] = copy.deepcopy(value)
    return doc


def _spec(toml: Path | None, doc: dict, overrides):
    """The scene's Spec with the overrides, parsed by the loader (SceneError names the key)."""
    return parse_spec(_apply(doc, overrides), toml)


def _check(f: str, toml: Path | None, doc: dict, fixed, motion, combo) -> None:
    """Parse the scene's TOML with these overrides; on a refusal, name the first key that
    is refused on its own (else the combination) with the plan file."""
    overrides = list(fixed) + list(motion) + list(combo)
    swept, clip_keys = {k for k, _ in combo}, {k for k, _ in motion}
    for k, _ in overrides:
        if toml is None and k.split(".")[0] == "contact":
            raise PlanError(f"{f}: {_where(k, swept, clip_keys)}: the scene has no TOML and "
                            f"auto-coat derives [contact] from the model; write one with "
                            f"`flesh coat`")
    try:
        _spec(toml, doc, overrides)
        return
    except (SceneError, PlanError) as e:
        whole = e
    for k, v in overrides:
        try:
            _spec(toml, doc, [(k, v)])
        except (SceneError, PlanError) as e:
            raise PlanError(f"{f}: {_where(k, swept, clip_keys)}: {e}") from e
    where = ", ".join(f"{k} = {show(v)}" for k, v in overrides)
    raise PlanError(f"{f}: the overrides {where}: {whole}") from whole


def _where(key: str, swept: set, clip_keys: set) -> str:
    if key in swept:
        return f"[sweep] {show(key)}"
    return f"clips (as {key})" if key in clip_keys else f"[set] {show(key)}"


def _fmt(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return f"{v:g}"
    if isinstance(v, str):
        return v
    return json.dumps(v, separators=(",", ":"))


def _run_name(stem: str, combo) -> str:
    name = "__".join([stem] + [f"{k}={_fmt(v)}" for k, v in combo])
    return re.sub(r"[^A-Za-z0-9._+=-]", "_", name)


def _unique(name: str, taken: set) -> str:
    n, i = name, 2
    while n in taken:
        n, i = f"{name}-{i}", i + 1
    taken.add(n)
    return n


def _file_digest(p: Path | None) -> str | None:
    return None if p is None else hashlib.sha256(p.read_bytes()).hexdigest()


def _with_digest(run: Run) -> Run:
    what = dict(xml=_file_digest(run.xml), toml=_file_digest(run.toml),
                clip=_file_digest(run.clip), clip_name=run.clip.name if run.clip else None,
                clip_kind=run.clip_kind, overrides=run.overrides, frames=run.frames,
                duration=run.duration, fps=run.fps, skin=run.skin, outputs=run.outputs,
                format=run.format)
    d = hashlib.sha256(json.dumps(what, sort_keys=True, default=str).encode()).hexdigest()
    return dataclasses.replace(run, digest=d)


# ============================================================================ one run
def scene_for(run: Run):
    """The scene of a run: its TOML with the overrides (in memory), plus its track clip.

    Raises:
        SceneError: as :func:`flesh.scene.load_scene` and ``flesh run --track``.
    """
    from flesh.scene import load_scene, with_track_files

    spec = _spec(run.toml, _scene_doc(run.toml), run.overrides) if run.overrides else None
    scene = load_scene(run.xml, spec=spec)
    if run.clip_kind == "track":
        scene = with_track_files(scene, [run.clip], source="clip")
    return scene


def _outputs(run: Run) -> dict:
    """Output paths of a run (None: not asked for)."""
    return dict(summary=str(run.folder / "summary.json") if "summary" in run.outputs else None,
                recording=str(run.folder / "recording.rrd")
                if "recording" in run.outputs else None,
                export=str(run.folder / "meshes") if "export" in run.outputs else None)


def _row(run: Run, status: str, reason: str = "", summary: dict | None = None) -> dict:
    """A table row: the run, its parameters, status and measurements, output paths."""
    s = summary or {}
    return dict(run=run.name, clip=run.clip.name if run.clip else None,
                params={k: v for k, v in run.params}, status=status, reason=reason,
                frames=s.get("frames"), steps=s.get("steps"), sim_time=s.get("sim_time"),
                wall_time=s.get("wall_time"), real_time_factor=s.get("real_time_factor"),
                volume_drift=s.get("volume_drift"), max_penetration=s.get("max_penetration"),
                max_compression=s.get("max_compression"), max_force=s.get("max_force"),
                warnings=s.get("warnings"),
                folder=str(run.folder), **_outputs(run), resumed=False)


def _one_line(e: BaseException) -> str:
    return " ".join(str(e).split()) or type(e).__name__


def _clear(run: Run) -> None:
    """Remove a previous attempt's outputs (a shorter rerun must not keep stale meshes)."""
    for name in (MARKER, "summary.json", "recording.rrd"):
        (run.folder / name).unlink(missing_ok=True)
    shutil.rmtree(run.folder / "meshes", ignore_errors=True)


def _worker_env() -> None:
    """One Numba thread per worker (one run per core); MuJoCo without GL; MuJoCo's own warning
    text to the debug log (the run's row reports the divergence)."""
    os.environ.update(WORKER_THREADS)  # read when numba / BLAS first load in this process
    # flesh draws nothing with MuJoCo's renderer: skip importing a GL context (EGL: ~40 ms)
    os.environ.setdefault("MUJOCO_GL", "disable")
    import mujoco

    mlog = logging.getLogger("flesh.mujoco")
    mujoco.set_mju_user_warning(lambda msg: mlog.debug("MuJoCo: %s", msg.strip()))


def run_one(run: Run) -> dict:
    """Run one entry of a plan as ``flesh run`` would; never raises on a bad run.

    Returns:
        The run's table row; ``status`` is ``"ok"``, ``"diverged"`` (the simulation stopped:
        ``reason`` says where) or ``"failed"`` (``reason``: the one-line error).
    """
    _worker_env()
    try:
        summary = _simulate(run)
    except FleshError as e:
        return _row(run, "failed", _one_line(e))
    except Exception as e:  # a bug must cost only its own run; its traceback goes to the log
        log.debug("run %s failed", run.name, exc_info=True)
        return _row(run, "failed", f"{type(e).__name__}: {_one_line(e)}")
    if summary["stopped"]:
        return _row(run, "diverged", _one_line(summary["stopped"]), summary)
    row = _row(run, "ok", "", summary)
    tmp = run.folder / (MARKER + ".tmp")
    tmp.write_text(json.dumps({"digest": run.digest, "row": row}, indent=2, default=float))
    tmp.replace(run.folder / MARKER)  # atomic: a killed batch leaves no half marker
    return row


def _simulate(run: Run) -> dict:
    """The body of ``flesh run`` (cli._run) for one run: same Simulation, length, files."""
    from flesh.sim import Simulation

    run.folder.mkdir(parents=True, exist_ok=True)
    _clear(run)  # first: a run that fails must not leave an earlier attempt's files behind
    scene = scene_for(run)
    paths = _outputs(run)
    recorder = None
    if paths["recording"]:  # importing rerun takes a while: only for a run that records
        from flesh.record import Recorder

        recorder = Recorder(paths["recording"])
    try:
        sim = Simulation(scene, fps=run.fps, recorder=recorder, export_dir=paths["export"],
                         export_format=run.format, skin=run.skin)
        frames = run.frames
        if frames is None:  # a frame is a whole number of physics steps (as flesh run)
            frame_dt = sim.steps_per_frame * float(sim.model.opt.timestep)
            frames = max(1, round((run.duration or scene.duration) / frame_dt))
        summary = sim.run(frames)
    finally:
        if recorder is not None:
            recorder.close()
    summary.recording = paths["recording"] if recorder is not None and recorder.enabled else None
    d = summary.as_dict()
    if paths["summary"]:
        Path(paths["summary"]).write_text(json.dumps(d, indent=2, default=float))
    return json.loads(json.dumps(d, default=float))  # what the JSON holds, for the row


def _finished(run: Run) -> dict | None:
    """The row of a run finished ok by an earlier batch of the same plan entry, or None."""
    try:
        marker = json.loads((run.folder / MARKER).read_text())
    except (OSError, ValueError):
        return None
    row = marker.get("row", {})
    if marker.get("digest") != run.digest or row.get("status") != "ok":
        return None
    if not all(Path(row[k]).exists() for k in OUTPUTS if row.get(k)):
        return None
    return {**row, "resumed": True}


# ============================================================================ engines
_CRASH = "its worker process died ({}): killed, out of memory or a crash in native code"


def _crashed(run: Run, reason: str) -> dict:
    """The row of a run the engine lost (its worker died, or Ray could not run it)."""
    return _row(run, "crashed", reason)


@contextlib.contextmanager
def _env(**values):
    """Environment variables for the child processes started inside the block."""
    old = {k: os.environ.get(k) for k in values}
    os.environ.update(values)
    try:
        yield
    finally:
        for k, v in old.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


def _mp_context():
    if "forkserver" in multiprocessing.get_all_start_methods():
        ctx = multiprocessing.get_context("forkserver")
        # workers fork from a server that imported NumPy, MuJoCo and Numba once
        ctx.set_forkserver_preload(["flesh.sim"])
        return ctx
    return multiprocessing.get_context("spawn")


def _alone(ctx, fn: Callable, item, crashed: Callable):
    """``fn(item)`` in a worker process of its own: its result, or ``crashed(item, reason)``."""
    with ProcessPoolExecutor(1, mp_context=ctx, initializer=_worker_env) as ex:
        fut = ex.submit(fn, item)
        procs = list(getattr(ex, "_processes", {}).values())  # for the exit code only
        try:
            return fut.result()
        except BrokenProcessPool:
            # the executor's own thread reaps the dead worker; reading its exit code while
            # that thread does races on the forkserver's status pipe (the loser reads 255)
            ex.shutdown(wait=True)
            codes = [p.exitcode for p in procs if p.exitcode]
            how = "no exit code" if not codes else (
                f"exit code {codes[0]}" if codes[0] > 0 else f"signal {-codes[0]}")
            return crashed(item, _CRASH.format(how))


def map_local(fn: Callable, items: list, workers: int, on_result: Callable,
              crashed: Callable = _crashed) -> None:
    """Call ``fn(item)`` for every item on a pool of ``workers`` processes.

    The workers are reused (each loads NumPy, MuJoCo and Numba's kernels once). A worker
    that dies breaks the pool and every task in flight with it: those tasks are run again,
    each in a process of its own, so the one that kills its process gets
    ``crashed(item, reason)`` as its row and the others their results; then a fresh pool
    takes the rest. ``on_result(row)`` is called in completion order from this thread.
    """
    ctx = _mp_context()
    todo = list(reversed(items))  # popped from the end: plan order
    with _env(**WORKER_THREADS):
        pool = ProcessPoolExecutor(workers, mp_context=ctx, initializer=_worker_env)
        inflight: dict = {}
        try:
            while todo or inflight:
                while todo and len(inflight) < workers:
                    item = todo.pop()
                    inflight[pool.submit(fn, item)] = item
                done, _ = wait(inflight, return_when=FIRST_COMPLETED)
                lost = []
                for fut in done:
                    item = inflight.pop(fut)
                    try:
                        row = fut.result()
                    except BrokenProcessPool:
                        lost.append(item)
                        continue
                    on_result(row)
                if lost:  # the pool is gone with every task in flight: collect them
                    for fut in wait(inflight).done:
                        item = inflight.pop(fut)
                        if fut.exception() is None:
                            on_result(fut.result())
                        else:
                            lost.append(item)
                    pool.shutdown(wait=True)
                    for item in lost:
                        on_result(_alone(ctx, fn, item, crashed))
                    pool = ProcessPoolExecutor(workers, mp_context=ctx, initializer=_worker_env)
        finally:  # Ctrl-C included: start nothing new
            pool.shutdown(wait=False, cancel_futures=True)


def map_ray(fn: Callable, items: list, workers: int, on_result: Callable,
            crashed: Callable = _crashed, address: str | None = None) -> None:
    """The same as :func:`map_local` on Ray: a cluster at ``address``, the running Ray if
    ``ray.init`` was called, else a local Ray of ``workers`` CPUs (shut down at the end)."""
    try:
        import ray
    except ImportError as e:
        raise PlanError("--engine ray needs Ray: pip install 'flesh[ray]'") from e
    started = not ray.is_initialized()
    if started:
        ray.init(address=address, num_cpus=None if address else max(1, workers),
                 include_dashboard=False, log_to_driver=False)
    try:
        task = ray.remote(num_cpus=1, max_retries=0)(fn)
        pending = {task.remote(it): it for it in items}
        while pending:
            done, _ = ray.wait(list(pending), num_returns=1)
            for ref in done:
                item = pending.pop(ref)
                try:
                    on_result(ray.get(ref))
                except ray.exceptions.RayError as e:  # the worker died, or Ray failed it
                    on_result(crashed(item, _ray_reason(ray, e)))
    finally:
        if started:
            ray.shutdown()


def _ray_reason(ray, e: Exception) -> str:
    if isinstance(e, ray.exceptions.WorkerCrashedError | ray.exceptions.NodeDiedError):
        return _CRASH.format(type(e).__name__)
    text = re.sub(r"\x1b\[[0-9;]*m", "", str(e))  # Ray colours its messages
    lines = [ln.strip() for ln in text.splitlines() if ln.strip()]
    return f"Ray could not run it: {lines[-1] if lines else type(e).__name__}"


# ============================================================================ a batch
def default_workers() -> int:
    """One worker per core this process may use."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not Linux
        return os.cpu_count() or 1


def execute(plan: Plan, *, engine: str = "local", workers: int | None = None,
            address: str | None = None, resume: bool = False,
            progress: Callable[[dict], None] | None = None) -> list[dict]:
    """Run a plan and write its results table (``results.csv``, ``results.json``).

    Args:
        plan: from :func:`load_plan`.
        engine: ``"local"`` or ``"ray"``.
        workers: concurrent runs (local processes, or a local Ray's CPUs); default one per
            core.
        address: a Ray cluster (``engine="ray"``), e.g. ``"auto"`` or ``"ray://host:10001"``.
        resume: skip runs that an earlier batch finished ok with the same digest.
        progress: called with each row as it completes (resumed rows first).

    Returns:
        The rows in plan order.

    The local engine starts worker processes (forkserver): a script calling this needs the
    ``if __name__ == "__main__":`` guard that multiprocessing asks for.
    """
    if engine not in ENGINES:
        raise PlanError(f"engine must be one of {ENGINES}, got {engine!r}")
    workers = workers or default_workers()
    rows: dict[str, dict] = {}

    def done(row: dict) -> None:
        rows[row["run"]] = row
        if progress is not None:
            progress(row)

    todo = []
    for run in plan.runs:
        row = _finished(run) if resume else None
        if row is None:
            todo.append(run)
        else:
            done(row)
    t0 = time.perf_counter()
    if todo and engine == "local":
        map_local(run_one, todo, min(workers, len(todo)), done)
    elif todo:
        map_ray(run_one, todo, workers, done, address=address)
    log.debug("batch of %d runs took %.2f s", len(todo), time.perf_counter() - t0)
    table = [rows[r.name] for r in plan.runs]
    write_table(plan, table, engine)
    return table


def exit_code(rows: list[dict]) -> int:
    """0 when every run finished ok, 1 otherwise."""
    return 0 if all(r["status"] == "ok" for r in rows) else 1


def _csv_row(row: dict) -> dict:
    out = {}
    for k, v in row.items():
        if k == "params":
            out.update(v)
        elif isinstance(v, dict):
            out.update({f"{k}.{sub}": x for sub, x in v.items()})
        else:
            out[k] = v
    return out


def write_table(plan: Plan, rows: list[dict], engine: str) -> tuple[Path, Path]:
    """``results.json`` (plan, digest, engine, rows) and ``results.csv`` (one line per run,
    parameters and per-part volume drifts as columns) in the plan's results folder."""
    plan.out.mkdir(parents=True, exist_ok=True)
    js, cs = plan.out / "results.json", plan.out / "results.csv"
    js.write_text(json.dumps(dict(plan=str(plan.path), plan_digest=plan.digest, engine=engine,
                                  runs=rows), indent=2, default=float))
    flat = [_csv_row(r) for r in rows]
    cols = list(dict.fromkeys(k for r in flat for k in r))
    with cs.open("w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=cols)
        w.writeheader()
        w.writerows(flat)
    return cs, js

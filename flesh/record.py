"""Recording of a flesh simulation to a Rerun ``.rrd`` file.

Owns every use of ``rerun`` in flesh (no other module imports it): the recording stream, the
entity layout, the blueprint, the conversion of flesh's conventions to Rerun's (quaternions
``wxyz`` -> ``xyzw``, MuJoCo geom sizes -> Rerun primitives, RGBA floats -> 8-bit colours), and
the reading back of a file (:func:`read_rrd`) for tests and the CLI's self-checks.

Entity layout (metres; the world is z-up). The rigid model follows ``rerun.mjcf.MjcfTree``
(names in :mod:`flesh.bodytree`): bodies are transform frames, geoms live in their body's
frame, shapes are static, only the moving bodies' transforms are logged per frame. flesh's
own entities sit beside it in the frame ``world``::

    <model>                                    CoordinateFrame "world" (static)
    <model>/visual_geometries/<body>/<geom>    geom shape in frame <body> (static)
    <model>/collision_geometries/<type>/<body>/<geom>   the same for group-3 geoms
    <model>/tf_fixed/<frame>                   Transform3D parent -> <frame>, fixed link (static)
    <model>/tf                                 Transform3D rows parent -> <frame> of the moving
                                               links, all in one chunk per frame
    world                      ViewCoordinates RIGHT_HAND_Z_UP (static)
    world/geoms/<name>         a geom given without a body frame (:meth:`log_geom_poses`)
    world/skin/<part>          Mesh3D skin (full mesh, or topology once + positions per frame)
    world/skeletons/points     Points3D skeleton points with their radii
    world/skeletons/segments   LineStrips3D skeleton segments
    world/contacts/points      Points3D contact-surface samples
    world/contacts/forces      Arrows3D contact reaction forces (scaled to metres)
    world/xfrc                 Arrows3D the wrenches flesh writes to ``xfrc_applied``, at each
                               body's centre of mass: B force arrows, then B torque arrows
                               (scaled to metres; colours FORCE_COLOR, TORQUE_COLOR)
    plots/<key>                Scalars, e.g. ``plots/volume/total``
    flesh                      AnyValues ``mjcf``, ``fps`` of the run (static)

Every spatial entity of flesh carries ``CoordinateFrame("world")``: an entity with no frame
of its own would sit in an implicit frame unconnected to the body frames, and the viewer
would not draw it beside them (checked in the 0.46 viewer).

Timelines: ``frame`` (sequence, render frame index) and ``sim_time`` (duration, seconds).

Rerun 0.46 facts this module relies on (checked on rerun-sdk 0.46.1):

- ``rr.RecordingStream(app_id).save(path, default_blueprint=...)`` writes a file, no viewer.
- ``RERUN=off`` (or ``0``/``false``) in the environment makes ``is_enabled()`` false and every
  call a no-op, ``save`` included: no file appears. :class:`Recorder` warns about it.
- ``rr.Mesh3D.from_fields(vertex_positions=...)`` logs only the given components (a partial
  update), so triangle indices are not resent.
- ``rr.Scalars`` (plural) is the scalar archetype; ``rr.SeriesLines`` styles it.
- ``rr.Capsules3D`` extends from the origin to ``(0, 0, length)``, not centred;
  ``rr.Cylinders3D`` is centred.
- ``rerun.chunk.RrdReader(path).stream()`` iterates :class:`rerun.chunk.Chunk` objects
  (``entity_path`` with a leading ``/``, ``is_static``, ``to_record_batch()`` with one Arrow
  column per timeline and per component, e.g. ``"Mesh3D:vertex_positions"``); it also reads a
  truncated file up to its last complete message.
"""

from __future__ import annotations

import logging
import math
import os
import shutil
import sys
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from datetime import timedelta
from pathlib import Path
from types import TracebackType

import numpy as np
import numpy.typing as npt

from flesh.record_empty import rerun_disabled, set_allocator_env

set_allocator_env()  # before Rerun's compiled core loads (a long recording's memory)
import rerun as rr  # noqa: E402
import rerun.blueprint as rrb  # noqa: E402
from rerun.chunk import RrdReader  # noqa: E402

from flesh.bodytree import BodyTree  # noqa: E402
from flesh.errors import SpecError  # noqa: E402

__all__ = [
    "GEOM_TYPES",
    "STATIC",
    "GeomShape",
    "Recorder",
    "read_rrd",
    "read_rrd_colors",
    "read_rrd_components",
    "read_rrd_skins",
    "read_rrd_source",
    "read_rrd_transforms",
]

_log = logging.getLogger(__name__)

GEOM_TYPES = ("plane", "sphere", "capsule", "ellipsoid", "box", "cylinder", "mesh")
"""Geom types :meth:`Recorder.log_geoms_static` draws (MuJoCo's names)."""

SPAWN_PORT = 9876
"""Port of a viewer ``--spawn`` starts (Rerun's default)."""

SERVE_PORT = 9876
"""gRPC port ``--serve`` listens on (Rerun's default)."""

WEB_PORT = 9090
"""Port of the web viewer ``--serve`` starts (Rerun's default)."""

STATIC = -1
"""Frame value :func:`read_rrd_components` reports for a static component."""

INFINITE_PLANE_HALF_SIZE = 5.0
"""Half-size (m) drawn for a MuJoCo plane whose size is 0 (infinite): large for a scene of a
few metres, small enough that the viewer's automatic framing still shows the bodies."""

PLANE_GRID_LINES = 21
"""Grid lines drawn across each axis of a plane (odd, so one passes through its centre)."""

PLANE_LINE_RADIUS = 0.002
"""Radius (m) of a plane's grid lines."""

DEFAULT_SKIN_COLOR = (0.93, 0.73, 0.62, 1.0)
"""RGBA in [0, 1] of a skin when no colour is given."""

CONTACT_POINT_RADIUS = 0.004
"""Radius (m) of a drawn contact sample."""

FORCE_ARROW_RADIUS = 0.002
"""Shaft radius (m) of a drawn contact force."""

SKELETON_SEGMENT_RADIUS = 0.003
"""Radius (m) of a drawn skeleton segment."""

FORCE_COLOR = (0.95, 0.35, 0.1, 1.0)
"""RGBA of the ``xfrc_applied`` force arrows."""

TORQUE_COLOR = (0.2, 0.5, 0.95, 1.0)
"""RGBA of the ``xfrc_applied`` torque arrows."""

WORLD_FRAME = "world"
"""The transform frame of the world body (``MjcfTree``'s name), that flesh's entities use."""

FILE_FLUSH_TICK_S = 20.0
"""Rerun's batcher, when the only sink is the file: an entity's rows become one chunk at
least every this many wall seconds. The file sink keeps an index entry (about 1 kB) of every
chunk in memory until it writes the footer at close, so chunks must be few: with Rerun's
default (200 ms) a long run's memory grew by several kB per frame. Live sinks (a viewer)
keep Rerun's low-latency default."""

FILE_FLUSH_ROWS = 300
"""... or every this many rows of an entity (5 s at 60 fps). The rows waiting in the batcher
cost memory too (1-2 kB each, measured): 1200 rows a chunk made the first 20 s of a run fill
about 30 MB; 300 fill 7 MB, and a 10-minute run writes about 3000 chunks (3 MB of index)."""

FILE_FLUSH_BYTES = 2 << 20
"""... or every this many bytes of an entity (Rerun's default; a character's skin: about 9
frames a chunk). What the batcher holds is flat; 8 MiB raised the level by about 30 MB."""

TF_BUFFER_FRAMES = 300
"""Frames of the moving links' transforms sent as one chunk (``send_columns`` bypasses the
batcher: one call a frame was one chunk, and one footer entry, a frame); 1 for live sinks.
The plots' scalars are buffered as many frames and sent as one column per series: a
``log`` call per series and frame cost about 70 us each (0.9 ms a frame for the
character's 13 series). The skeletons', contacts' and wrenches' batches likewise, a chunk
per entity (or one per :data:`FILE_FLUSH_BYTES` of them): their five ``log`` calls cost
the character's frame about 0.7 ms."""

_BATCHER_ENV = {"flush_tick": "RERUN_FLUSH_TICK_SECS", "flush_num_bytes": "RERUN_FLUSH_NUM_BYTES",
                "flush_num_rows": "RERUN_FLUSH_NUM_ROWS"}
"""Rerun's environment variables of the batcher settings flesh changes; one that is set wins."""


@dataclass(frozen=True, eq=False)
class GeomShape:
    """A MuJoCo geom as :meth:`Recorder.log_geoms_static` draws it, in the geom's own frame.

    Attributes:
        name: Entity name under ``world/geoms``; must be unique and non-empty.
        type: One of :data:`GEOM_TYPES`.
        size: (3,) float, metres, as MuJoCo gives ``geom_size``: sphere ``(r, -, -)``;
            capsule ``(r, half_length, -)`` along local z; cylinder ``(r, half_height, -)``;
            box half-sizes; ellipsoid radii; plane ``(half_x, half_y, grid_spacing)`` where a
            half-size of 0 means infinite. Ignored for meshes.
        rgba: (4,) float in [0, 1].
        vertices: (V, 3) float, metres, in the geom frame; meshes only.
        faces: (F, 3) int, indices into ``vertices``; meshes only.
        path: entity path parts; None for ``world/geoms/<name>``.
        frame: transform frame the geom lives in (its body's); None for a frame of its own,
            ``geoms/<name>``, that :meth:`Recorder.log_geom_poses` moves.
        pos: (3,) geom position in ``frame``, m, or None for the frame's origin.
        quat: (4,) wxyz geom orientation in ``frame``, or None for identity.
    """

    name: str
    type: str
    size: npt.ArrayLike = field(default_factory=lambda: np.zeros(3))
    rgba: npt.ArrayLike = field(default_factory=lambda: np.array([0.5, 0.5, 0.5, 1.0]))
    vertices: npt.ArrayLike | None = None
    faces: npt.ArrayLike | None = None
    path: tuple[str, ...] | None = None
    frame: str | None = None
    pos: npt.ArrayLike | None = None
    quat: npt.ArrayLike | None = None


def _rgba8(color: npt.ArrayLike | None, default: Sequence[float]) -> np.ndarray:
    """Convert a colour to 8-bit RGBA.

    Args:
        color: (3,) or (4,) RGB(A); floats in [0, 1] or integers in [0, 255]; None for default.
        default: (4,) float RGBA in [0, 1] used when ``color`` is None.

    Returns:
        (4,) uint8 RGBA.
    """
    c = np.asarray(default if color is None else color)
    if c.shape not in ((3,), (4,)):
        raise SpecError(f"color: expected shape (3,) or (4,), got {c.shape}")
    if np.issubdtype(c.dtype, np.floating):
        c = np.round(np.clip(c, 0.0, 1.0) * 255.0)
    c = np.clip(c, 0, 255).astype(np.uint8)
    if c.shape == (3,):
        c = np.append(c, np.uint8(255))
    return c


def _array(
    name: str, value: npt.ArrayLike, shape: tuple[int | None, ...], dtype: type
) -> np.ndarray:
    """Check an array's shape (None = any length) and convert it to ``dtype``.

    Raises:
        SpecError: If the shape does not match.
    """
    a = np.asarray(value)
    if a.size == 0 and a.ndim <= 1 and len(shape) > 1:
        # An empty list or array stands for zero rows whatever the trailing shape.
        a = a.reshape((0, *[s or 0 for s in shape[1:]]))
    ok = a.ndim == len(shape) and all(
        s is None or s == n for s, n in zip(shape, a.shape, strict=True)
    )
    if not ok:
        want = "(" + ", ".join("N" if s is None else str(s) for s in shape) + ")"
        raise SpecError(f"{name}: expected shape {want}, got {a.shape}")
    return np.ascontiguousarray(a, dtype=dtype)


def _wxyz_to_xyzw(quat: np.ndarray) -> np.ndarray:
    """Reorder quaternions ``(..., 4)`` from flesh/MuJoCo ``wxyz`` to Rerun ``xyzw``."""
    return np.ascontiguousarray(quat[..., [1, 2, 3, 0]])


@dataclass
class _Topology:
    """Fixed topology of a tracked skin, sent with the next positions that need it."""

    faces: np.ndarray  # (F, 3) uint32
    nvert: int  # number of vertices the faces index (max index + 1), 0 if no faces
    pending: bool = True  # triangle indices not yet logged on the timeline


def _file_batcher() -> rr.ChunkBatcherConfig:
    """Rerun's batcher settings for a file alone (:data:`FILE_FLUSH_TICK_S`); a setting given
    in Rerun's environment variables is kept."""
    cfg = rr.ChunkBatcherConfig()  # Rerun's defaults, or the environment's values
    mine = {"flush_tick": timedelta(seconds=FILE_FLUSH_TICK_S),
            "flush_num_bytes": FILE_FLUSH_BYTES, "flush_num_rows": FILE_FLUSH_ROWS}
    for name, value in mine.items():
        if _BATCHER_ENV[name] not in os.environ:
            setattr(cfg, name, value)
    return cfg


def grpc_url(address: str) -> str:
    """A Rerun gRPC URL from ``HOST:PORT``, ``PORT`` or a full ``rerun+http://...`` URL.

    Raises:
        SpecError: For an address that is none of these.
    """
    a = address.strip()
    if a.startswith(("rerun://", "rerun+http://", "rerun+https://")):
        return a
    host, _, port = a.rpartition(":")
    if not port.isdigit() or not 0 < int(port) < 65536:
        raise SpecError(f"--connect: expected HOST:PORT, PORT or rerun+http://HOST:PORT/proxy, "
                        f"got {address!r}")
    return f"rerun+http://{host or '127.0.0.1'}:{int(port)}/proxy"


def viewer_unavailable() -> str | None:
    """Why a native Rerun viewer cannot be spawned here (no display, no ``rerun`` binary), or
    None when it can."""
    if shutil.which("rerun") is None:
        return "the rerun viewer binary is not on PATH (it comes with the rerun-sdk wheel)"
    if sys.platform.startswith("linux") and not (os.environ.get("DISPLAY")
                                                 or os.environ.get("WAYLAND_DISPLAY")):
        return "no display to open a viewer on (DISPLAY and WAYLAND_DISPLAY are unset)"
    return None


class Recorder:
    """Writes a flesh simulation to a Rerun ``.rrd`` file and/or streams it to a viewer.

    Usable as a context manager; leaving the block (also by an exception) closes the file so
    that everything logged up to the last good frame is kept and readable.

    Args:
        path: Destination ``.rrd`` file (its folder is created if missing), or None for no file.
        application_id: Rerun application id stored in the file.
        enabled: If False, every method is a no-op and nothing is written or streamed.
        spawn: Start a native Rerun viewer (port :data:`SPAWN_PORT`) and stream to it.
        connect: Stream to a running viewer or server at this address (:func:`grpc_url`).
        serve: Serve the stream over gRPC (port :data:`SERVE_PORT`) and a web viewer
            connected to it (port :data:`WEB_PORT`); :attr:`urls` says where.

    Attributes:
        urls: Where the stream goes, besides the file (viewer or server URLs).

    Example:
        >>> with Recorder("out.rrd") as rec:  # doctest: +SKIP
        ...     rec.log_geoms_static(shapes)
        ...     for i in range(n):
        ...         rec.set_time(i, i * dt)
        ...         rec.log_geom_poses(names, pos, quat)
    """

    def __init__(
        self, path: str | Path | None, application_id: str = "flesh", enabled: bool = True,
        *, spawn: bool = False, connect: str | None = None, serve: bool = False,
    ) -> None:
        self.path = Path(path) if path is not None else None
        self.urls: list[str] = []
        self._rec: rr.RecordingStream | None = None
        self._topology: dict[str, _Topology] = {}
        self._plot_groups: list[str] = []
        self._series_named: set[str] = set()
        self._camera: tuple[np.ndarray, np.ndarray] | None = None
        self._framed: set[tuple[str, ...]] = {("world",)}
        self._time: tuple[int, float] | None = None
        self._tf_frames = 1
        self._tf_rows: list[tuple[int, float, np.ndarray, np.ndarray]] = []
        self._scalar_rows: dict[tuple[str, ...], list[tuple[int, float, float]]] = {}
        self._scalar_frames = 0  # log_scalars calls (one a frame) buffered in _scalar_rows
        # skeletons and contacts: entity -> (archetype, [(frame, time, {field: array})], bytes)
        self._batch_rows: dict[str, tuple[type, list, int]] = {}
        self._tf_links: tuple[str, list[str], list[str]] | None = None  # entity, parents, children
        self._wrenches_idle = False  # the last wrenches logged were all zero
        if not enabled:
            return
        url = grpc_url(connect) if connect is not None else None
        if spawn and (why := viewer_unavailable()) is not None:
            raise SpecError(f"--spawn: cannot start a Rerun viewer: {why}; use --serve (a "
                            "browser viewer) or --connect ADDR (a viewer running elsewhere)")
        live = spawn or url is not None or serve
        # a file alone: few, big chunks (see FILE_FLUSH_TICK_S); a viewer: Rerun's default
        self._tf_frames = 1 if live else TF_BUFFER_FRAMES
        # checked before creating a stream: a disabled stream warns on stderr when dropped
        rec = None if rerun_disabled() else rr.RecordingStream(
            application_id, batcher_config=None if live else _file_batcher())
        if rec is None or not rec.is_enabled():
            _log.warning(
                "Rerun logging is disabled by the environment (RERUN=off): no recording will "
                "be written to %s; unset RERUN or set RERUN=on to record",
                self.path,
            )
            return
        sinks: list = []
        if self.path is not None:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            sinks.append(rr.FileSink(str(self.path)))
        if spawn:
            rr.spawn(port=SPAWN_PORT, connect=False, recording=rec)
            self.urls.append(f"rerun+http://127.0.0.1:{SPAWN_PORT}/proxy")
            sinks.append(rr.GrpcSink(self.urls[-1]))
        if url is not None:
            self.urls.append(url)
            sinks.append(rr.GrpcSink(url))
        if serve:
            sinks.append(rr.GrpcServerSink(port=SERVE_PORT))
            grpc = f"rerun+http://127.0.0.1:{SERVE_PORT}/proxy"
            rr.serve_web_viewer(web_port=WEB_PORT, open_browser=False, connect_to=grpc)
            self.urls.append(f"http://127.0.0.1:{WEB_PORT}/?url={grpc}")
        if not sinks:
            return
        rec.set_sinks(*sinks, default_blueprint=self._blueprint())
        rec.log("world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, rr.CoordinateFrame(WORLD_FRAME),
                static=True)
        self._rec = rec

    def set_camera(self, eye: npt.ArrayLike, target: npt.ArrayLike) -> None:
        """Frame the 3D view from ``eye`` looking at ``target`` (world, m, z up).

        Sends the blueprint again, so the viewer opens on this camera.

        Raises:
            SpecError: For shapes other than (3,), non-finite values or eye == target.
        """
        e = _array("camera eye", eye, (3,), np.float64)
        t = _array("camera target", target, (3,), np.float64)
        if not (np.all(np.isfinite(e)) and np.all(np.isfinite(t))) or np.allclose(e, t):
            raise SpecError(f"camera: expected finite eye != target, got {e} and {t}")
        self._camera = (e, t)
        if self._rec is not None:
            self._rec.send_blueprint(self._blueprint())

    # -- lifecycle --------------------------------------------------------------------------

    @property
    def enabled(self) -> bool:
        """True while the recorder writes to its file (False if disabled or closed)."""
        return self._rec is not None

    def flush(self) -> None:
        """Send everything logged so far to the file and the viewers (the stream stays open)."""
        if self._rec is not None:
            self._send_transforms()
            self._send_scalars()
            self._send_batches()
            self._rec.flush()

    def close(self) -> None:
        """Flush everything logged and close the file. Safe to call twice or after an error."""
        if self._rec is None:
            return
        try:
            try:
                self._send_transforms()
            finally:  # the scalars too when the transforms failed: they are still buffered
                try:
                    self._send_scalars()
                finally:
                    self._send_batches()
        finally:
            rec, self._rec = self._rec, None
            try:
                rec.flush()
            finally:
                rec.disconnect()

    def __enter__(self) -> Recorder:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()

    def __del__(self) -> None:
        # Last resort so a forgotten close() still leaves a complete file.
        try:
            self.close()
        except Exception:  # noqa: BLE001 - never raise from a finalizer
            pass

    def _world(self, path: str | Sequence[str]) -> list[str]:
        """``path`` as parts, its ``CoordinateFrame("world")`` logged once (static)."""
        parts = path.split("/") if isinstance(path, str) else list(path)
        key = tuple(parts)
        if key not in self._framed and self._rec is not None:
            self._framed.add(key)
            self._rec.log(parts, rr.CoordinateFrame(WORLD_FRAME), static=True)
        return parts

    # -- time -------------------------------------------------------------------------------

    def set_time(self, frame: int, sim_time: float) -> None:
        """Set the time of everything logged next.

        Args:
            frame: Render frame index (timeline ``frame``, sequence).
            sim_time: Simulated time in seconds (timeline ``sim_time``, duration).
        """
        if self._rec is None:
            return
        self._time = (int(frame), float(sim_time))
        self._rec.set_time("frame", sequence=int(frame))
        self._rec.set_time("sim_time", duration=float(sim_time))

    # -- geoms ------------------------------------------------------------------------------

    def log_geoms_static(self, geoms: Sequence[GeomShape]) -> None:
        """Log the shapes of MuJoCo geoms once (static), each at ``world/geoms/<name>``.

        Shapes are in the geom frame; :meth:`log_geom_poses` places them.

        Args:
            geoms: The geoms to draw.

        Raises:
            SpecError: For an unknown type, a wrong size, rgba or mesh array, an empty name,
                or two geoms at one entity path.
        """
        seen: set[tuple] = set()
        checked = []
        for g in geoms:
            if not g.name:
                raise SpecError(f"GeomShape.name: expected a non-empty name, got {g.name!r}")
            key = tuple(g.path) if g.path is not None else (g.name,)
            if key in seen:  # names repeat across bodies (geom_0), entity paths may not
                raise SpecError(f"GeomShape: expected unique entity paths, got {g.name!r} "
                                f"at {'/'.join(key)} twice")
            seen.add(key)
            if g.type not in GEOM_TYPES:
                raise SpecError(f"geom {g.name!r}: expected type in {GEOM_TYPES}, got {g.type!r}")
            size = _array(f"geom {g.name!r} size", g.size, (3,), np.float64)
            if np.any(size < 0) or not np.all(np.isfinite(size)):
                raise SpecError(f"geom {g.name!r} size: expected finite values >= 0, got {size}")
            color = _rgba8(_array(f"geom {g.name!r} rgba", g.rgba, (4,), np.float64), (0, 0, 0, 1))
            mesh = None
            if g.type == "mesh":
                if g.vertices is None or g.faces is None:
                    raise SpecError(f"geom {g.name!r}: type 'mesh' needs vertices and faces")
                v = _array(f"geom {g.name!r} vertices", g.vertices, (None, 3), np.float32)
                f = _array(f"geom {g.name!r} faces", g.faces, (None, 3), np.int64)
                if f.size and (f.min() < 0 or f.max() >= len(v)):
                    raise SpecError(
                        f"geom {g.name!r} faces: expected indices in [0, {len(v)}), "
                        f"got [{f.min()}, {f.max()}]"
                    )
                mesh = (v, f.astype(np.uint32))
            path = list(g.path) if g.path is not None else ["world", "geoms", g.name]
            pose = None
            if g.pos is not None or g.quat is not None:
                pos = _array(f"geom {g.name!r} pos", np.zeros(3) if g.pos is None else g.pos,
                             (3,), np.float64)
                quat = _array(f"geom {g.name!r} quat",
                              np.array([1.0, 0, 0, 0]) if g.quat is None else g.quat, (4,),
                              np.float64)
                pose = rr.InstancePoses3D(translations=[pos],
                                          quaternions=[rr.Quaternion(xyzw=_wxyz_to_xyzw(quat))])
            frame = g.frame if g.frame is not None else f"geoms/{g.name}"
            checked.append((path, frame, pose, g.type, size, color, mesh))
        if self._rec is None:
            return
        for path, frame, pose, gtype, size, color, mesh in checked:
            extra = [rr.CoordinateFrame(frame)] + ([pose] if pose is not None else [])
            self._rec.log(path, *extra, static=True)
            self._log_geom_shape(path, gtype, size, color, mesh)

    def _log_geom_shape(
        self,
        path: list[str],
        gtype: str,
        size: np.ndarray,
        color: np.ndarray,
        mesh: tuple[np.ndarray, np.ndarray] | None,
    ) -> None:
        """Log one checked geom shape (see :meth:`log_geoms_static`)."""
        assert self._rec is not None
        solid = rr.components.FillMode.Solid
        if gtype == "sphere":
            arch = rr.Ellipsoids3D(half_sizes=[[size[0]] * 3], colors=[color], fill_mode=solid)
        elif gtype == "ellipsoid":
            arch = rr.Ellipsoids3D(half_sizes=[size], colors=[color], fill_mode=solid)
        elif gtype == "box":
            arch = rr.Boxes3D(half_sizes=[size], colors=[color], fill_mode=solid)
        elif gtype == "capsule":
            # Rerun's capsule runs from the origin to +z*length; MuJoCo's is centred.
            arch = rr.Capsules3D(
                lengths=[2.0 * size[1]],
                radii=[size[0]],
                translations=[[0.0, 0.0, -size[1]]],
                colors=[color],
                fill_mode=solid,
            )
        elif gtype == "cylinder":
            arch = rr.Cylinders3D(
                lengths=[2.0 * size[1]], radii=[size[0]], colors=[color], fill_mode=solid
            )
        elif gtype == "mesh":
            assert mesh is not None
            arch = rr.Mesh3D(
                vertex_positions=mesh[0],
                triangle_indices=mesh[1],
                vertex_normals=_vertex_normals(mesh[0], mesh[1]),
                albedo_factor=color,
            )
        else:  # plane
            self._rec.log(path, *_plane(size, color), static=True)
            return
        self._rec.log(path, arch, static=True)

    def log_geom_poses(self, names: Sequence[str], pos: npt.ArrayLike, quat: npt.ArrayLike) -> None:
        """Log the world poses of geoms at the current time (Transform3D per geom).

        For geoms given without a body frame (``GeomShape.frame`` None): moves the frame
        ``geoms/<name>`` in ``world``. Geoms in body frames move with :meth:`log_body_poses`.

        Args:
            names: (G,) geom names, as given to :meth:`log_geoms_static`.
            pos: (G, 3) float, world-frame positions of the geom frames, metres.
            quat: (G, 4) float, world-frame orientations, unit quaternions ``(w, x, y, z)``.

        Raises:
            SpecError: If the array shapes do not match ``names``.
        """
        g = len(names)
        p = _array("pos", pos, (g, 3), np.float32)
        q = _wxyz_to_xyzw(_array("quat", quat, (g, 4), np.float32))
        if self._rec is None:
            return
        for i, name in enumerate(names):
            self._rec.log(
                ["world", "geoms", name],
                rr.Transform3D(translation=p[i], quaternion=rr.Quaternion(xyzw=q[i]),
                               parent_frame=WORLD_FRAME, child_frame=f"geoms/{name}"),
            )

    def log_source(self, mjcf: str | Path, fps: float) -> None:
        """Log the MJCF file and render rate of the run once (static, at ``flesh``), so that
        ``flesh export RUN.rrd`` can rebuild the rigid model."""
        if self._rec is not None:
            self._rec.log(SOURCE_ENTITY, rr.AnyValues(mjcf=str(Path(mjcf).resolve()),
                                                      fps=float(fps)), static=True)

    # -- the body tree ----------------------------------------------------------------------

    def log_body_tree(self, tree: BodyTree, pos_rel: npt.ArrayLike, quat_rel: npt.ArrayLike
                      ) -> None:
        """Log the rigid model once: its root frame, its geoms, its fixed links (static).

        Args:
            tree: the body tree (:func:`flesh.bodytree.body_tree`).
            pos_rel: (nbody, 3) each body's position in its parent's frame at rest, m.
            quat_rel: (nbody, 4) wxyz orientations in the parent's frame at rest.

        Raises:
            SpecError: For wrong shapes or geoms (see :meth:`log_geoms_static`).
        """
        n = len(tree.frames)
        p = _array("body pos_rel", pos_rel, (n, 3), np.float64)
        q = _array("body quat_rel", quat_rel, (n, 4), np.float64)
        shapes = [GeomShape(g.name, g.type, g.size, g.rgba, g.vertices, g.faces, path=g.path,
                            frame=g.frame, pos=g.pos, quat=g.quat) for g in tree.geoms]
        if self._rec is not None:
            self._rec.log(tree.model, rr.CoordinateFrame(WORLD_FRAME), static=True)
        self.log_geoms_static(shapes)
        if self._rec is None:
            return
        for link in tree.links:
            if link.moving:
                continue
            if link.body < 0:
                t = rr.Transform3D(translation=[0.0, 0.0, 0.0],
                                   quaternion=rr.Quaternion(xyzw=[0.0, 0.0, 0.0, 1.0]),
                                   parent_frame=link.parent, child_frame=link.child)
            else:
                t = rr.Transform3D(translation=p[link.body],
                                   quaternion=rr.Quaternion(xyzw=_wxyz_to_xyzw(q[link.body])),
                                   parent_frame=link.parent, child_frame=link.child)
            self._rec.log([tree.model, "tf_fixed", link.child], t, static=True)

    def log_body_poses(self, tree: BodyTree, pos_rel: npt.ArrayLike, quat_rel: npt.ArrayLike
                       ) -> None:
        """Log the moving links of the body tree at the current time.

        Args:
            tree: the body tree given to :meth:`log_body_tree`.
            pos_rel: (nbody, 3) each body's position in its parent's frame, m (rows of fixed
                bodies are ignored).
            quat_rel: (nbody, 4) wxyz orientations in the parent's frame.

        Raises:
            SpecError: For wrong shapes.
        """
        n = len(tree.frames)
        p = _array("body pos_rel", pos_rel, (n, 3), np.float32)
        q = _wxyz_to_xyzw(_array("body quat_rel", quat_rel, (n, 4), np.float32))
        if self._rec is None or self._time is None:
            return
        links = [k for k in tree.links if k.moving]
        if not links:
            return
        b = np.array([k.body for k in links])
        links_now = (f"{rr.escape_entity_path_part(tree.model)}/tf", [k.parent for k in links],
                     [k.child for k in links])
        if links_now != self._tf_links:
            self._send_transforms()  # the rows buffered so far belong to the other links
        self._tf_links = links_now
        self._tf_rows.append((*self._time, p[b], q[b]))
        if len(self._tf_rows) >= self._tf_frames:
            self._send_transforms()

    def _send_transforms(self) -> None:
        """Send the buffered frames of moving-link transforms as one chunk (a row per link and
        frame): a chunk per frame cost a footer entry per frame (see TF_BUFFER_FRAMES)."""
        rows, self._tf_rows = self._tf_rows, []
        if not rows or self._rec is None or self._tf_links is None:
            return
        entity, parents, children = self._tf_links
        n = len(parents)
        self._rec.send_columns(
            entity,
            indexes=[rr.TimeColumn("frame", sequence=np.repeat([r[0] for r in rows], n)),
                     rr.TimeColumn("sim_time", duration=np.repeat([r[1] for r in rows], n))],
            columns=rr.Transform3D.columns(translation=np.concatenate([r[2] for r in rows]),
                                           quaternion=np.concatenate([r[3] for r in rows]),
                                           parent_frame=parents * len(rows),
                                           child_frame=children * len(rows)),
        )

    def log_wrenches(self, points: npt.ArrayLike, wrenches: npt.ArrayLike, force_scale: float,
                     torque_scale: float) -> None:
        """Log the wrenches flesh writes to ``xfrc_applied`` as arrows at the bodies' centres of
        mass at ``world/xfrc``: the B force arrows, then the B torque arrows. All-zero
        wrenches after all-zero wrenches are not logged again (the view stays empty).

        Args:
            points: (B, 3) world centres of mass ``xipos``, m.
            wrenches: (B, 6) ``[force N, torque N m]``, world frame.
            force_scale: arrow length per newton, m/N.
            torque_scale: arrow length per newton metre, m/(N m).

        Raises:
            SpecError: For wrong shapes or non-finite scales.
        """
        p = _array("wrench points", points, (None, 3), np.float32)
        w = _array("wrenches", wrenches, (len(p), 6), np.float64)
        if not (math.isfinite(force_scale) and math.isfinite(torque_scale)):
            raise SpecError(f"wrench scales: expected finite floats, got {force_scale}, "
                            f"{torque_scale}")
        if self._rec is None:
            return
        idle = not np.any(w)
        if idle and self._wrenches_idle:
            return  # nothing applied, and the viewer already shows nothing: no chunk
        self._wrenches_idle = idle
        # force then torque arrows in one batch (one row per frame, not two)
        vec = np.concatenate([w[:, :3] * force_scale, w[:, 3:] * torque_scale])
        colors = np.concatenate([np.tile(_rgba8(FORCE_COLOR, FORCE_COLOR), (len(p), 1)),
                                 np.tile(_rgba8(TORQUE_COLOR, TORQUE_COLOR), (len(p), 1))])
        self._batched("world/xfrc", rr.Arrows3D, origins=np.concatenate([p, p]),
                      vectors=vec.astype(np.float32),
                      radii=np.full(2 * len(p), FORCE_ARROW_RADIUS, np.float32), colors=colors)

    # -- skins ------------------------------------------------------------------------------

    def log_skin(
        self,
        part: str,
        vertices: npt.ArrayLike,
        faces: npt.ArrayLike,
        normals: npt.ArrayLike | None = None,
        color: npt.ArrayLike | None = None,
    ) -> None:
        """Log a whole skin mesh (e.g. marching-cubes output) at ``world/skin/<part>``.

        Use this when the topology changes from frame to frame; an empty mesh (0 vertices,
        e.g. no surface found) is logged as an empty mesh and draws nothing.

        Args:
            part: Skin part name.
            vertices: (V, 3) float, world-frame positions, metres.
            faces: (F, 3) int, counter-clockwise seen from outside, indices into ``vertices``.
            normals: (V, 3) float, outward unit normals, or None to let the viewer shade flat.
            color: (4,) RGBA in [0, 1] (or uint8), or None for :data:`DEFAULT_SKIN_COLOR`.

        Raises:
            SpecError: For wrong shapes or out-of-range face indices.
        """
        v = _array(f"skin {part!r} vertices", vertices, (None, 3), np.float32)
        f = _faces(part, faces, len(v))
        n = (
            None
            if normals is None
            else _array(f"skin {part!r} normals", normals, (len(v), 3), np.float32)
        )
        rgba = _rgba8(color, DEFAULT_SKIN_COLOR)
        self._topology.pop(part, None)  # a full mesh supersedes a tracked topology
        if self._rec is None:
            return
        if len(v) == 0 or len(f) == 0:
            v, f, n = np.zeros((0, 3), np.float32), np.zeros((0, 3), np.uint32), None
        self._rec.log(
            self._world(["world", "skin", part]),
            rr.Mesh3D.from_fields(
                clear_unset=True,
                vertex_positions=v,
                triangle_indices=f,
                vertex_normals=n,
                albedo_factor=rgba,
            ),
        )

    def log_skin_topology(
        self, part: str, faces: npt.ArrayLike, color: npt.ArrayLike | None = None,
        uv: npt.ArrayLike | None = None, texture: npt.ArrayLike | None = None,
    ) -> None:
        """Set the fixed topology of a tracked skin; positions come from :meth:`log_skin_positions`.

        The triangle indices are logged once, with the next positions (at that frame), and
        again only after an empty frame or a new call of this method. The colour is static.

        Args:
            part: Skin part name.
            faces: (F, 3) int, counter-clockwise seen from outside.
            color: (4,) RGBA in [0, 1] (or uint8), or None for :data:`DEFAULT_SKIN_COLOR`.
            uv: (V, 2) float texture coordinates of an artist mesh (OBJ/USD convention: v
                up from the image's bottom), or None; logged once (static).
            texture: (H, W, 3|4) uint8 base-colour image for ``uv``, or None.

        Raises:
            SpecError: For a wrong shape or negative indices.
        """
        f = _faces(part, faces, None)
        nvert = int(f.max()) + 1 if len(f) else 0
        self._topology[part] = _Topology(faces=f, nvert=nvert)
        st = None if uv is None else _array(f"skin {part!r} uv", uv, (None, 2), np.float32)
        if st is not None and len(st) < nvert:
            raise SpecError(f"skin {part!r} uv: expected at least {nvert} rows, got {len(st)}")
        tex = None if texture is None else np.ascontiguousarray(texture, dtype=np.uint8)
        if tex is not None and (tex.ndim != 3 or tex.shape[2] not in (3, 4)):
            raise SpecError(f"skin {part!r} texture: expected (H, W, 3|4), got {tex.shape}")
        if self._rec is None:
            return
        extra = {}
        if st is not None:  # Rerun's texture origin is the top left corner
            extra["vertex_texcoords"] = np.column_stack([st[:, 0], 1.0 - st[:, 1]])
        if tex is not None:
            extra["albedo_texture_buffer"] = tex.tobytes()
            extra["albedo_texture_format"] = rr.components.ImageFormat(
                width=tex.shape[1], height=tex.shape[0],
                color_model="RGBA" if tex.shape[2] == 4 else "RGB", channel_datatype="U8")
        self._rec.log(
            self._world(["world", "skin", part]),
            rr.Mesh3D.from_fields(albedo_factor=_rgba8(color, DEFAULT_SKIN_COLOR), **extra),
            static=True,
        )

    def log_skin_positions(
        self, part: str, vertices: npt.ArrayLike, normals: npt.ArrayLike | None = None
    ) -> None:
        """Log the vertex positions (and normals) of a tracked skin at the current time.

        Args:
            part: Skin part name, whose topology :meth:`log_skin_topology` set.
            vertices: (V, 3) float, world-frame positions, metres; V must cover the topology's
                indices, or be 0 (the part is drawn empty at this frame).
            normals: (V, 3) float, outward unit normals, or None.

        Raises:
            SpecError: If the part has no topology or the shapes do not match it.
        """
        topo = self._topology.get(part)
        if topo is None:
            raise SpecError(
                f"skin {part!r}: expected log_skin_topology({part!r}, ...) before positions, "
                f"got none (parts with topology: {sorted(self._topology)})"
            )
        v = _array(f"skin {part!r} vertices", vertices, (None, 3), np.float32)
        if len(v) and len(v) < topo.nvert:
            raise SpecError(
                f"skin {part!r} vertices: expected at least {topo.nvert} rows for its topology, "
                f"got {len(v)}"
            )
        n = (
            None
            if normals is None
            else _array(f"skin {part!r} normals", normals, (len(v), 3), np.float32)
        )
        if self._rec is None:
            return
        path = self._world(["world", "skin", part])
        if len(v) == 0:
            # Empty surface: drop the triangles too so no index points past the vertices.
            # (Not needed while the topology is pending: none is on the timeline then.)
            empty = np.zeros((0, 3), np.float32)
            tri = None if topo.pending else np.zeros((0, 3), np.uint32)
            self._rec.log(
                path,
                rr.Mesh3D.from_fields(
                    vertex_positions=empty, vertex_normals=empty, triangle_indices=tri
                ),
            )
            topo.pending = True
            return
        tri = topo.faces if topo.pending else None
        self._rec.log(
            path,
            rr.Mesh3D.from_fields(vertex_positions=v, vertex_normals=n, triangle_indices=tri),
        )
        topo.pending = False

    # -- skeletons, contacts, scalars -------------------------------------------------------

    def log_skeletons(
        self, points: npt.ArrayLike, radii: npt.ArrayLike, segments: npt.ArrayLike
    ) -> None:
        """Log the skeletons at the current time under ``world/skeletons``.

        Args:
            points: (N, 3) float, world-frame point skeletons, metres.
            radii: (N,) float, drawn radius of each point (e.g. its thickness), metres.
            segments: (S, 2, 3) float, world-frame segment end points, metres.

        Raises:
            SpecError: For wrong shapes.
        """
        p = _array("skeleton points", points, (None, 3), np.float32)
        r = _array("skeleton radii", radii, (len(p),), np.float32)
        s = _array("skeleton segments", segments, (None, 2, 3), np.float32)
        if self._rec is None:
            return
        self._batched("world/skeletons/points", rr.Points3D, positions=p, radii=r)
        self._batched("world/skeletons/segments", rr.LineStrips3D, strips=s,
                      radii=np.full(len(s), SKELETON_SEGMENT_RADIUS, np.float32))

    def log_contacts(
        self, points: npt.ArrayLike, forces: npt.ArrayLike, scale: float = 0.01
    ) -> None:
        """Log contact samples and their reaction forces at the current time.

        No contact (K = 0) is normal and logs empty batches, so old arrows disappear.

        Args:
            points: (K, 3) float, world-frame contact-surface samples, metres.
            forces: (K, 3) float, world-frame reaction force at each sample, newtons.
            scale: Arrow length per unit force, metres per newton.

        Raises:
            SpecError: For wrong shapes or a non-finite scale.
        """
        p = _array("contact points", points, (None, 3), np.float32)
        f = _array("contact forces", forces, (len(p), 3), np.float64)
        if not math.isfinite(scale):
            raise SpecError(f"contact scale: expected a finite float, got {scale}")
        if self._rec is None:
            return
        self._batched("world/contacts/points", rr.Points3D, positions=p,
                      radii=np.full(len(p), CONTACT_POINT_RADIUS, np.float32))
        self._batched("world/contacts/forces", rr.Arrows3D, origins=p,
                      vectors=(f * scale).astype(np.float32),
                      radii=np.full(len(p), FORCE_ARROW_RADIUS, np.float32))

    def _batched(self, entity: str, archetype: type, **fields: np.ndarray) -> None:
        """Log one frame's batch of ``archetype`` (its fields: arrays of as many rows) at
        ``entity``, buffered as the transforms are (:data:`TF_BUFFER_FRAMES` frames, or
        :data:`FILE_FLUSH_BYTES`, in one ``send_columns`` chunk; one a frame for a live sink):
        a ``log`` call cost about 90-140 us of the frame each, the same rows read back."""
        path = self._world(entity)
        if self._time is None:  # no frame yet: on Rerun's own log timelines
            self._rec.log(path, archetype(**fields))
            return
        kind, rows, size = self._batch_rows.get(entity, (archetype, [], 0))
        if kind is not archetype:  # not buffered with rows of another kind
            self._send_batches(entity)
            kind, rows, size = archetype, [], 0
        # copies: a float32 array given is not converted, and the caller may reuse it
        rows.append((*self._time, {k: a.copy() for k, a in fields.items()}))
        size += sum(a.nbytes for a in fields.values())
        self._batch_rows[entity] = (kind, rows, size)
        if len(rows) >= self._tf_frames or size >= FILE_FLUSH_BYTES:
            self._send_batches(entity)

    def _send_batches(self, only: str | None = None) -> None:
        """Send the buffered batches (of entity ``only``, default all) as one chunk each: a
        row per frame, each row that frame's batch (``partition``)."""
        for entity in [only] if only is not None else list(self._batch_rows):
            kind, rows, _ = self._batch_rows.pop(entity, (None, [], 0))
            if not rows or self._rec is None:
                continue
            names = list(rows[0][2])
            lengths = [len(r[2][names[0]]) for r in rows]
            columns = kind.columns(**{k: np.concatenate([r[2][k] for r in rows])
                                      for k in names}).partition(lengths)
            self._rec.send_columns(
                entity,
                indexes=[rr.TimeColumn("frame", sequence=np.asarray([r[0] for r in rows],
                                                                    np.int64)),
                         rr.TimeColumn("sim_time", duration=np.asarray([r[1] for r in rows]))],
                columns=columns)

    def log_scalars(self, values: Mapping[str, float]) -> None:
        """Log scalar time series at the current time, each at ``plots/<key>``.

        The first path part of a key (``volume`` in ``volume/arm``) is its plot group; the
        blueprint shows one time-series view per group and is resent when a group appears.

        Args:
            values: Key (e.g. ``"volume/total"``, ``"force/max"``) to value (SI units).

        Raises:
            SpecError: For an empty key or a value that is not a real number.
        """
        items = []
        for key, value in values.items():
            parts = [p for p in str(key).split("/") if p]
            if not parts:
                raise SpecError(f"scalar key: expected a non-empty path, got {key!r}")
            try:
                x = float(value)
            except (TypeError, ValueError):
                raise SpecError(f"scalar {key!r}: expected a real number, got {value!r}") from None
            items.append((parts, x))
        if self._rec is None:
            return
        new_group = False
        for parts, x in items:
            if parts[0] not in self._plot_groups:
                self._plot_groups.append(parts[0])
                new_group = True
            key = "/".join(parts)
            if key not in self._series_named:
                self._series_named.add(key)
                self._rec.log(["plots", *parts], rr.SeriesLines(names=key), static=True)
            if self._time is None:  # no frame yet: on Rerun's own log timelines
                self._rec.log(["plots", *parts], rr.Scalars(x))
            else:
                self._scalar_rows.setdefault(tuple(parts), []).append((*self._time, x))
        if new_group:
            self._rec.send_blueprint(self._blueprint())
        if self._time is not None:
            self._scalar_frames += 1
            if self._scalar_frames >= self._tf_frames:
                self._send_scalars()

    def _send_scalars(self) -> None:
        """Send the buffered scalars, one column per series (see TF_BUFFER_FRAMES)."""
        rows, self._scalar_rows = self._scalar_rows, {}
        self._scalar_frames = 0
        if self._rec is None:
            return
        for parts, series in rows.items():
            frame, sim_time, value = zip(*series, strict=True)
            self._rec.send_columns(
                "/".join(["plots", *map(rr.escape_entity_path_part, parts)]),
                indexes=[rr.TimeColumn("frame", sequence=np.asarray(frame, np.int64)),
                         rr.TimeColumn("sim_time", duration=np.asarray(sim_time))],
                columns=rr.Scalars.columns(scalars=np.asarray(value, np.float64)),
            )

    # -- blueprint --------------------------------------------------------------------------

    def _blueprint(self) -> rrb.Blueprint:
        """The viewer layout: the 3D world beside the time series (one view per group)."""
        if self._plot_groups:
            plots = rrb.Grid(
                *[rrb.TimeSeriesView(origin=f"plots/{g}", name=g) for g in self._plot_groups]
            )
        else:
            plots = rrb.TimeSeriesView(origin="plots", name="plots")
        eye = None
        if self._camera is not None:
            eye = rrb.EyeControls3D(
                kind=rrb.Eye3DKind.Orbital,
                position=self._camera[0],
                look_target=self._camera[1],
                eye_up=[0.0, 0.0, 1.0],
            )
        return rrb.Blueprint(
            rrb.Horizontal(
                # origin "/": the model's tree and flesh's "world" entities side by side
                rrb.Spatial3DView(origin="/", name="world", eye_controls=eye,
                                  contents=["+ /**", "- /plots/**"]),
                plots,
                column_shares=[3, 2],
            ),
            collapse_panels=False,
        )


# -- geometry helpers -------------------------------------------------------------------------


def _faces(part: str, faces: npt.ArrayLike, nvert: int | None) -> np.ndarray:
    """Check skin faces (F, 3) and return them as uint32; ``nvert`` bounds the indices."""
    f = _array(f"skin {part!r} faces", faces, (None, 3), np.int64)
    if f.size:
        lo, hi = int(f.min()), int(f.max())
        if lo < 0 or (nvert is not None and hi >= nvert):
            bound = "N" if nvert is None else str(nvert)
            raise SpecError(
                f"skin {part!r} faces: expected indices in [0, {bound}), got [{lo}, {hi}]"
            )
    return f.astype(np.uint32)


def _vertex_normals(v: np.ndarray, f: np.ndarray) -> np.ndarray | None:
    """Area-weighted vertex normals (V, 3) of a mesh, or None if it has no faces."""
    if len(f) == 0:
        return None
    tri = v[f.astype(np.int64)].astype(np.float64)
    fn = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    vn = np.zeros((len(v), 3))
    for k in range(3):
        np.add.at(vn, f[:, k].astype(np.int64), fn)
    norm = np.linalg.norm(vn, axis=1, keepdims=True)
    return (vn / np.where(norm > 0, norm, 1.0)).astype(np.float32)


def _plane(size: np.ndarray, color: np.ndarray) -> list[rr.AsComponents]:
    """A MuJoCo plane (in its frame, normal +z) as a thin box and a grid of lines.

    Args:
        size: (3,) ``(half_x, half_y, spacing)``, metres; a half-size of 0 means infinite and
            is drawn :data:`INFINITE_PLANE_HALF_SIZE` wide.
        color: (4,) uint8 RGBA.
    """
    hx = size[0] if size[0] > 0 else INFINITE_PLANE_HALF_SIZE
    hy = size[1] if size[1] > 0 else INFINITE_PLANE_HALF_SIZE
    xs = np.linspace(-hx, hx, PLANE_GRID_LINES)
    ys = np.linspace(-hy, hy, PLANE_GRID_LINES)
    lines = [[[x, -hy, 0.0], [x, hy, 0.0]] for x in xs] + [
        [[-hx, y, 0.0], [hx, y, 0.0]] for y in ys
    ]
    fill = color.copy()
    fill[3] = min(int(fill[3]), 128)  # translucent, so what lies below stays visible
    line_color = (np.asarray(color[:3], np.float64) * 0.6).astype(np.uint8)
    return [
        rr.Boxes3D(
            half_sizes=[[hx, hy, 0.0]], colors=[fill], fill_mode=rr.components.FillMode.Solid
        ),
        rr.LineStrips3D(
            np.asarray(lines, np.float32),
            radii=np.full(len(lines), PLANE_LINE_RADIUS, np.float32),
            colors=np.append(line_color, np.uint8(255)),
        ),
    ]


# -- reading back -----------------------------------------------------------------------------


def _chunks(path: str | Path):
    """The chunks of an ``.rrd`` file (a truncated one up to its last complete message).

    Raises:
        FileNotFoundError: If the file does not exist.
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"rrd file not found: {path}")
    return RrdReader(path).stream()


def _strip(entity_path: str) -> str:
    return entity_path[1:] if entity_path.startswith("/") else entity_path


def read_rrd_components(path: str | Path) -> dict[str, dict[str, set[int]]]:
    """Read which components were logged at which frames in an ``.rrd`` file.

    Reads a truncated file (a crashed writer) up to its last complete message.

    Args:
        path: The ``.rrd`` file.

    Returns:
        Entity path (no leading ``/``, Rerun's escaping, e.g. ``"world/skin/arm"``) to
        component name (e.g. ``"Mesh3D:vertex_positions"``) to the set of ``frame`` values
        at which it was logged; a static component has :data:`STATIC` in its set.

    Raises:
        FileNotFoundError: If the file does not exist.
    """
    out: dict[str, dict[str, set[int]]] = {}
    for chunk in _chunks(path):
        comps = out.setdefault(_strip(chunk.entity_path), {})
        batch = chunk.to_record_batch()
        names = [n for n in batch.schema.names if ":" in n]  # components are "Archetype:field"
        if chunk.is_static:
            frames = {STATIC}
        elif "frame" in batch.schema.names:
            frames = {int(x) for x in batch.column("frame").to_pylist() if x is not None}
        else:
            frames = set()
        for name in names:
            col = batch.column(name)
            # A chunk can hold rows where this component is null (not logged at that row).
            if chunk.is_static or "frame" not in batch.schema.names:
                logged = frames if col.null_count < len(col) else set()
            else:
                fr = batch.column("frame").to_pylist()
                logged = {
                    int(t)
                    for t, ok in zip(fr, col.is_valid().to_pylist(), strict=True)
                    if ok and t is not None
                }
            comps.setdefault(name, set()).update(logged)
    return out


def read_rrd(path: str | Path) -> dict[str, set[int]]:
    """Read which entities an ``.rrd`` file holds and at which ``frame`` values.

    Args:
        path: The ``.rrd`` file.

    Returns:
        Entity path (no leading ``/``, e.g. ``"world/geoms/floor"``) to the set of ``frame``
        values logged there; an entity with static data only maps to an empty set.

    Raises:
        FileNotFoundError: If the file does not exist.
    """
    return {
        entity: set().union(*comps.values()) - {STATIC} if comps else set()
        for entity, comps in read_rrd_components(path).items()
    }


def read_rrd_colors(path: str | Path) -> dict[str, np.ndarray]:
    """Read the colours an ``.rrd`` file gives each entity (geoms, skins).

    Args:
        path: The ``.rrd`` file.

    Returns:
        Entity path (no leading ``/``) to a (K, 4) uint8 RGBA array of its ``*:colors`` and
        ``Mesh3D:albedo_factor`` values (static first, then by frame), in logging order.

    Raises:
        FileNotFoundError: If the file does not exist.
    """
    out: dict[str, list[int]] = {}
    chunks = sorted(_chunks(path), key=lambda c: not c.is_static)
    for chunk in chunks:
        batch = chunk.to_record_batch()
        for name in batch.schema.names:
            if name.endswith(":colors") or name.endswith(":albedo_factor"):
                for row in batch.column(name).to_pylist():
                    if row is not None:
                        out.setdefault(_strip(chunk.entity_path), []).extend(row)
    # Rerun packs a colour as one u32, 0xRRGGBBAA
    return {
        e: np.array([[(c >> 24) & 255, (c >> 16) & 255, (c >> 8) & 255, c & 255] for c in v],
                    dtype=np.uint8)
        for e, v in out.items()
    }


def read_rrd_transforms(path: str | Path) -> dict[str, tuple[str, dict[int, np.ndarray]]]:
    """Read the frame transforms (``Transform3D`` with parent and child frames) of a file.

    Args:
        path: The ``.rrd`` file.

    Returns:
        Child frame name to ``(parent frame, {frame: (7,) [tx, ty, tz, qw, qx, qy, qz]})``, a
        static transform under the key :data:`STATIC`; translations in m, quaternions wxyz.

    Raises:
        FileNotFoundError: If the file does not exist.
    """
    out: dict[str, tuple[str, dict[int, np.ndarray]]] = {}
    for chunk in _chunks(path):
        batch = chunk.to_record_batch()
        if "Transform3D:child_frame" not in batch.schema.names:
            continue
        cols = {k: batch.column(f"Transform3D:{k}").to_pylist()
                for k in ("child_frame", "parent_frame", "translation", "quaternion")}
        frames = (batch.column("frame").to_pylist() if "frame" in batch.schema.names
                  else [STATIC] * batch.num_rows)
        for i in range(batch.num_rows):
            child, parent = cols["child_frame"][i], cols["parent_frame"][i]
            if not child or not parent:
                continue
            t = (cols["translation"][i] or [[0.0, 0.0, 0.0]])[0]
            q = (cols["quaternion"][i] or [[0.0, 0.0, 0.0, 1.0]])[0]
            key = STATIC if chunk.is_static else int(frames[i])
            pose = np.array([*t, q[3], q[0], q[1], q[2]], dtype=np.float64)
            out.setdefault(child[0], (parent[0], {}))[1][key] = pose
    return out


SOURCE_ENTITY = "flesh"
"""Entity of the run's source (static ``AnyValues``: ``mjcf`` path, ``fps``), which
``flesh export RUN.rrd`` needs to rebuild the rigid model."""


def read_rrd_source(path: str | Path) -> tuple[str, float] | None:
    """The MJCF path and render rate a flesh recording was made from, or None (not recorded).

    Raises:
        FileNotFoundError: If the file does not exist.
    """
    for chunk in _chunks(path):
        if _strip(chunk.entity_path) != SOURCE_ENTITY:
            continue
        row = chunk.to_record_batch().to_pylist()[0]
        mjcf = next((v for k, v in row.items() if k.endswith("mjcf") and v), None)
        fps = next((v for k, v in row.items() if k.endswith("fps") and v), None)
        if mjcf and fps:
            return str(mjcf[0]), float(fps[0])
    return None


def read_rrd_skins(path: str | Path) -> dict[str, dict[int, dict[str, np.ndarray]]]:
    """The skins of a flesh recording, frame by frame.

    Returns:
        Part name to frame to the fields logged then (``"vertex_positions"`` (V, 3),
        ``"vertex_normals"`` (V, 3), ``"triangle_indices"`` (F, 3), ``"vertex_texcoords"``
        (V, 2), as stored: float32/uint32); static fields under :data:`STATIC`.

    Raises:
        FileNotFoundError: If the file does not exist.
    """
    out: dict[str, dict[int, dict[str, np.ndarray]]] = {}
    fields = ("vertex_positions", "vertex_normals", "triangle_indices", "vertex_texcoords")
    for chunk in _chunks(path):
        entity = _strip(chunk.entity_path)
        if not entity.startswith("world/skin/"):
            continue
        part = entity[len("world/skin/"):]
        batch = chunk.to_record_batch()
        frames = ([STATIC] * batch.num_rows if chunk.is_static
                  else batch.column("frame").to_pylist())
        for name in fields:
            col = f"Mesh3D:{name}"
            if col not in batch.schema.names:
                continue
            for fr, v in zip(frames, batch.column(col).to_pylist(), strict=True):
                if v is not None:
                    width = 2 if name == "vertex_texcoords" else 3
                    out.setdefault(part, {}).setdefault(int(fr), {})[name] = np.asarray(
                        v, dtype=np.float64).reshape(-1, width)
    return out

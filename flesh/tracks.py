"""Scripted keyframe runs: tracks, track files, viseme tracks, motion clips, MJCF keys.

This module owns everything that turns authored keys into values at a time ``t``:

- :class:`Track`: one named channel, scalar or array-valued keys, linear or smooth
  (Catmull-Rom style cubic Hermite, C1) interpolation, clamped or looping ends.
- :func:`load_track_file`: CSV (``time,channel,value``) and JSON track files.
- :class:`VisemeTrack`: weights of the 15 standard visemes over time, and the control-point
  offsets they blend.
- :class:`MotionClip`: recorded ``qpos`` rows at a frame rate, with quaternion
  renormalisation.
- :func:`keys_to_tracks`: MuJoCo ``<key>`` arrays (read by the caller from ``mjModel``) as
  tracks.

It must not import mujoco or rerun: it takes and returns NumPy arrays only. Times are in
seconds; values carry whatever unit the channel has (m for positions, rad for angles).
"""

from __future__ import annotations

import bisect
import csv
import json
import logging
import math
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path

import numpy as np

from flesh.errors import SceneError, SpecError
from flesh.spec import read_utf8

__all__ = [
    "ENDS",
    "INTERPS",
    "VISEMES",
    "MotionClip",
    "Track",
    "VisemeTrack",
    "keys_to_tracks",
    "load_track_file",
]

log = logging.getLogger(__name__)

INTERPS = ("linear", "smooth")
"""Interpolation modes: piecewise linear, or cubic Hermite with Catmull-Rom tangents (C1)."""

ENDS = ("clamp", "loop")
"""End modes: hold the first/last key outside the key range, or repeat with period
``times[-1] - times[0]`` (the last key is the seam and should equal the first)."""

VISEMES = ("sil", "PP", "FF", "TH", "DD", "kk", "CH", "SS", "nn", "RR", "aa", "E", "I", "O", "U")
"""The standard 15-viseme set (silence, then consonant and vowel mouth shapes)."""

LOOP_SEAM_RTOL = 1e-9
"""Relative tolerance below which a looping track's last key counts as equal to its first
(a larger mismatch is a visible jump at every period, so it is logged)."""


def _is_number(v: object) -> bool:
    """An int or float from a JSON document; ``true``/``false`` are not numbers."""
    return isinstance(v, int | float) and not isinstance(v, bool)


def _numbers(v: object) -> bool:
    """A number or a (nested) list of numbers, no booleans."""
    return _is_number(v) or (isinstance(v, list) and all(_numbers(x) for x in v))


def _check_mode(name: str, what: str, value: str, allowed: Sequence[str]) -> None:
    if value not in allowed:
        raise SpecError(f"track {name!r}: {what} must be one of {tuple(allowed)}, got {value!r}")


def _align_hemisphere(q: np.ndarray) -> np.ndarray:
    """Flip quaternions so each key lies in the same hemisphere as the previous one.

    Args:
        q: (K, ..., 4) quaternions, wxyz.

    Returns:
        (K, ..., 4) copy with ``dot(q[k], q[k-1]) >= 0`` for every k.
    """
    q = np.array(q, dtype=np.float64, copy=True)
    for k in range(1, q.shape[0]):
        flip = np.sum(q[k] * q[k - 1], axis=-1) < 0.0
        q[k][flip] = -q[k][flip]
    return q


def _normalize_last(x: np.ndarray) -> np.ndarray:
    n = np.linalg.norm(x, axis=-1, keepdims=True)
    return x / np.where(n > 0.0, n, 1.0)


class Track:
    """One named channel of keys, sampled at any time.

    Smooth interpolation is a cubic Hermite spline through the keys with finite-difference
    (cardinal / Catmull-Rom, non-uniform time) tangents
    ``m_k = (p[k+1] - p[k-1]) / (t[k+1] - t[k-1])``; it passes exactly through every key and
    is C1. At a clamped end the tangent is the one-sided difference; a looping track uses the
    neighbours across the seam, so it is C1 across the seam too when the last key equals the
    first.

    Attributes:
        name: Channel name, used in error messages.
        times: (K,) strictly increasing key times, s.
        values: (K, *S) key values (S = () for a scalar channel), float64.
        interp: "linear" or "smooth".
        ends: "clamp" or "loop".
        normalize: If True, samples are normalised along the last axis (quaternion channels,
            whose keys are also aligned to one hemisphere at construction).
    """

    def __init__(
        self,
        name: str,
        times: np.ndarray | Sequence[float],
        values: np.ndarray | Sequence,
        interp: str = "linear",
        ends: str = "clamp",
        normalize: bool = False,
    ) -> None:
        """Validates and stores the keys.

        Args:
            name: Channel name.
            times: (K,) key times, s, strictly increasing and finite, K >= 1.
            values: (K,) or (K, *S) key values, finite.
            interp: "linear" or "smooth".
            ends: "clamp" or "loop".
            normalize: Normalise samples along the last axis (for quaternions, wxyz).

        Raises:
            SpecError: On a bad shape, non-finite entry, non-increasing times (naming the
                index and the two times) or an unknown mode.
        """
        self.name = str(name)
        _check_mode(self.name, "interp", interp, INTERPS)
        _check_mode(self.name, "ends", ends, ENDS)
        t = np.asarray(times, dtype=np.float64)
        if t.ndim != 1 or t.size == 0:
            raise SpecError(f"track {self.name!r}: times must have shape (K,), K >= 1, "
                            f"got shape {t.shape}")
        v = np.asarray(values, dtype=np.float64)
        if v.ndim == 0 or v.shape[0] != t.shape[0]:
            raise SpecError(f"track {self.name!r}: values must have shape ({t.shape[0]}, ...) "
                            f"to match times, got shape {v.shape}")
        bad = np.flatnonzero(~np.isfinite(t))
        if bad.size:
            raise SpecError(f"track {self.name!r}: times[{bad[0]}] must be finite, "
                            f"got {t[bad[0]]}")
        bad_rows = np.flatnonzero(~np.all(np.isfinite(v.reshape(v.shape[0], -1)), axis=1))
        if bad_rows.size:
            i = int(bad_rows[0])
            raise SpecError(f"track {self.name!r}: values[{i}] must be finite, got {v[i]}")
        steps = np.flatnonzero(np.diff(t) <= 0.0)
        if steps.size:
            i = int(steps[0]) + 1
            raise SpecError(f"track {self.name!r}: times must be strictly increasing; "
                            f"times[{i}] = {t[i]!r} <= times[{i - 1}] = {t[i - 1]!r}")
        if normalize:
            if v.ndim < 2:
                raise SpecError(f"track {self.name!r}: normalize needs vector values, "
                                f"got shape {v.shape}")
            norms = np.linalg.norm(v, axis=-1)
            if np.any(norms == 0.0):
                raise SpecError(f"track {self.name!r}: normalize needs non-zero vectors, "
                                f"got a zero vector")
            v = _align_hemisphere(_normalize_last(v))
        if ends == "loop":
            if t.size < 2:
                raise SpecError(f"track {self.name!r}: ends='loop' needs at least 2 keys, "
                                f"got {t.size}")
            scale = max(1.0, float(np.max(np.abs(v))))
            if np.max(np.abs(v[-1] - v[0])) > LOOP_SEAM_RTOL * scale:
                log.warning("track %r loops but its last key %s differs from its first %s: "
                            "it jumps at every period", self.name, v[-1], v[0])
        self.times = np.ascontiguousarray(t)
        self.values = np.ascontiguousarray(v)
        self.interp = interp
        self.ends = ends
        self.normalize = bool(normalize)
        self._flat = self.values.reshape(t.size, -1)
        self._key_times = self.times.tolist()
        self._tangents = self._compute_tangents() if interp == "smooth" else None

    # ------------------------------------------------------------------ properties
    @property
    def value_shape(self) -> tuple[int, ...]:
        """Shape S of one sample (``()`` for a scalar channel)."""
        return self.values.shape[1:]

    @property
    def duration(self) -> float:
        """``times[-1] - times[0]``, s (the period of a looping track)."""
        return float(self.times[-1] - self.times[0])

    @property
    def tangents(self) -> np.ndarray | None:
        """(K, *S) key tangents of a smooth track (value unit per s), None when linear."""
        if self._tangents is None:
            return None
        return self._tangents.reshape(self.values.shape)

    # ------------------------------------------------------------------ internals
    def _compute_tangents(self) -> np.ndarray:
        t, p = self.times, self._flat
        k = t.size
        m = np.zeros_like(p)
        if k < 2:
            return m
        if k > 2:
            m[1:-1] = (p[2:] - p[:-2]) / (t[2:] - t[:-2])[:, None]
        if self.ends == "loop" and k > 2:
            seam = (p[1] - p[-2]) / ((t[1] - t[0]) + (t[-1] - t[-2]))
            m[0] = seam
            m[-1] = seam
        else:
            m[0] = (p[1] - p[0]) / (t[1] - t[0])
            m[-1] = (p[-1] - p[-2]) / (t[-1] - t[-2])
        return m

    def _wrap(self, t: np.ndarray) -> np.ndarray:
        t0, t1 = self.times[0], self.times[-1]
        if self.ends == "loop":
            w = t0 + np.mod(t - t0, t1 - t0)
            # np.mod can round up to the period itself; that is the seam, i.e. t0.
            return np.where(w >= t1, t0, w)
        return np.clip(t, t0, t1)

    def _eval(self, t: np.ndarray, derivative: bool) -> np.ndarray:
        times, p = self.times, self._flat
        k = times.size
        if k == 1:
            out = np.zeros((t.size, p.shape[1])) if derivative else np.repeat(p, t.size, 0)
            return out
        if t.size == 1:
            return self._eval_one(float(t[0]), derivative)[None]
        tw = self._wrap(t)
        i = np.clip(np.searchsorted(times, tw, side="right") - 1, 0, k - 2)
        h = (times[i + 1] - times[i])[:, None]
        return self._segment(i, ((tw - times[i]) / (times[i + 1] - times[i]))[:, None], h,
                             derivative)

    def _eval_one(self, t: float, derivative: bool) -> np.ndarray:
        """:meth:`_eval` at one time, (P,): the key search on Python floats, without the (T,)
        temporaries (a simulation samples every track at one time per step, where NumPy's
        per-call overhead was ~0.2 ms per track)."""
        times = self._key_times
        t0, t1 = times[0], times[-1]
        if self.ends == "loop":
            tw = t0 + (t - t0) % (t1 - t0)  # Python's float % rounds as np.mod does
            if tw >= t1:
                tw = t0
        else:
            tw = min(max(t, t0), t1)
        i = min(max(bisect.bisect_right(times, tw) - 1, 0), len(times) - 2)
        h = times[i + 1] - times[i]
        return self._segment(i, (tw - times[i]) / h, h, derivative)

    def _segment(self, i, s, h, derivative: bool) -> np.ndarray:
        """The polynomial of the segment from key i to key i + 1 at its parameter s in [0, 1]
        (h: the keys' spacing, s): linear, or cubic Hermite with the key tangents. ``i, s, h``
        are an int and floats (one time) or (T,), (T, 1), (T, 1) arrays."""
        p0, p1 = self._flat[i], self._flat[i + 1]
        if self.interp == "linear":
            return (p1 - p0) / h if derivative else p0 + s * (p1 - p0)
        m0, m1 = self._tangents[i], self._tangents[i + 1]
        s2, s3 = s * s, s * s * s
        if derivative:
            return ((6.0 * s2 - 6.0 * s) / h * p0 + (3.0 * s2 - 4.0 * s + 1.0) * m0
                    + (-6.0 * s2 + 6.0 * s) / h * p1 + (3.0 * s2 - 2.0 * s) * m1)
        return ((2.0 * s3 - 3.0 * s2 + 1.0) * p0 + ((s3 - 2.0 * s2 + s) * h) * m0
                + (-2.0 * s3 + 3.0 * s2) * p1 + ((s3 - s2) * h) * m1)

    # ------------------------------------------------------------------ public
    def sample(self, t: float | np.ndarray) -> np.ndarray:
        """Value of the channel at time(s) t.

        Args:
            t: Scalar or (T,) times, s.

        Returns:
            (*S) for a scalar t, (T, *S) for an array (S = ``value_shape``). Exactly the key
            value at a key time.
        """
        ta = np.asarray(t, dtype=np.float64)
        out = self._eval(ta.reshape(-1), derivative=False)
        out = out.reshape(ta.shape + self.value_shape)
        if self.normalize:
            out = _normalize_last(out)
        return out

    def derivative(self, t: float | np.ndarray) -> np.ndarray:
        """Time derivative of the interpolant (before any normalisation), value unit per s.

        Outside a clamped track the value is held, but this returns the derivative of the
        end segment's polynomial extended (not zero); callers that need the held
        derivative test ``times[0] <= t <= times[-1]`` themselves. At a key of a linear
        track it is the slope of the segment that starts there.

        Args:
            t: Scalar or (T,) times, s.

        Returns:
            (*S) or (T, *S).
        """
        ta = np.asarray(t, dtype=np.float64)
        out = self._eval(ta.reshape(-1), derivative=True)
        return out.reshape(ta.shape + self.value_shape)

    def __repr__(self) -> str:
        return (f"Track({self.name!r}, K={self.times.size}, S={self.value_shape}, "
                f"interp={self.interp!r}, ends={self.ends!r})")


# ====================================================================== track files
def load_track_file(
    path: str | Path, interp: str = "linear", ends: str = "clamp"
) -> dict[str, Track]:
    """Loads a track file.

    Formats (chosen by suffix):

    - ``.csv``: header ``time,channel,value``, one scalar value per row; a channel's rows
      are collected by name (they may interleave with other channels) and must have
      strictly increasing times. Blank lines and lines starting with ``#`` are skipped.
      ``interp`` and ``ends`` apply to every channel.
    - ``.json``: ``{"channels": {"name": {"times": [...], "values": [...],
      "interp": "smooth", "ends": "clamp"}}}``; ``values`` is a list of scalars or of
      equal-length lists; ``interp``/``ends`` default to the arguments.

    Args:
        path: File path.
        interp: Default interpolation mode.
        ends: Default end mode.

    Returns:
        Channel name -> Track.

    Raises:
        SceneError: The file cannot be read or is malformed; the message names the file
            and the line (CSV) or the key (JSON).
    """
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix == ".csv":
        return _load_csv(path, interp, ends)
    if suffix == ".json":
        return _load_json(path, interp, ends)
    raise SceneError(f"{path}: track file suffix must be .csv or .json, got {suffix!r}")


def track_file_kind(path: str | Path) -> str:
    """``"visemes"`` for a viseme JSON (an object with a ``keys`` list and no ``channels``),
    else ``"channels"``: decided by the document's structure, not by its text."""
    path = Path(path)
    if path.suffix.lower() != ".json":
        return "channels"
    doc = _load_json_obj(path)
    if isinstance(doc, dict) and "channels" not in doc and isinstance(doc.get("keys"), list):
        return "visemes"
    return "channels"


def _read_text(path: Path) -> str:
    return read_utf8(path, "track file")


def _load_csv(path: Path, interp: str, ends: str) -> dict[str, Track]:
    text = _read_text(path)
    rows: dict[str, list[tuple[float, float, int]]] = {}
    header_seen = False
    for lineno, row in enumerate(csv.reader(text.splitlines()), start=1):
        if not row or not "".join(row).strip() or row[0].lstrip().startswith("#"):
            continue
        cells = [c.strip() for c in row]
        if not header_seen:
            if cells != ["time", "channel", "value"]:
                raise SceneError(f"{path}:{lineno}: header must be 'time,channel,value', "
                                 f"got {','.join(cells)!r}")
            header_seen = True
            continue
        if len(cells) != 3:
            raise SceneError(f"{path}:{lineno}: expected 3 columns (time,channel,value), "
                             f"got {len(cells)}: {','.join(cells)!r}")
        try:
            t, v = float(cells[0]), float(cells[2])
        except ValueError as e:
            raise SceneError(f"{path}:{lineno}: time and value must be numbers, "
                             f"got time={cells[0]!r}, value={cells[2]!r}") from e
        if not (math.isfinite(t) and math.isfinite(v)):
            raise SceneError(f"{path}:{lineno}: time and value must be finite, "
                             f"got time={t}, value={v}")
        if not cells[1]:
            raise SceneError(f"{path}:{lineno}: channel name is empty")
        prev = rows.setdefault(cells[1], [])
        if prev and t <= prev[-1][0]:
            raise SceneError(f"{path}:{lineno}: channel {cells[1]!r}: times must be strictly "
                             f"increasing, got {t!r} after {prev[-1][0]!r} (line {prev[-1][2]})")
        prev.append((t, v, lineno))
    if not header_seen:
        raise SceneError(f"{path}: no header 'time,channel,value' found (empty file?)")
    tracks = {}
    for name, r in rows.items():
        arr = np.array([(a, b) for a, b, _ in r])
        try:
            tracks[name] = Track(name, arr[:, 0], arr[:, 1], interp=interp, ends=ends)
        except SpecError as e:
            raise SceneError(f"{path}: channel {name!r} (line {r[0][2]}): {e}") from e
    return tracks


def _load_json_obj(path: Path) -> object:
    text = _read_text(path)
    try:
        return json.loads(text)
    except json.JSONDecodeError as e:
        raise SceneError(f"{path}:{e.lineno}: invalid JSON: {e.msg}") from e


def _load_json(path: Path, interp: str, ends: str) -> dict[str, Track]:
    doc = _load_json_obj(path)
    if not isinstance(doc, dict) or not isinstance(doc.get("channels"), dict):
        raise SceneError(f"{path}: key 'channels' must be an object of channels")
    tracks = {}
    for name, ch in doc["channels"].items():
        key = f"channels.{name}"
        if not isinstance(ch, dict):
            raise SceneError(f"{path}: key {key!r} must be an object, got {type(ch).__name__}")
        for field in ("times", "values"):
            if field not in ch:
                raise SceneError(f"{path}: key '{key}.{field}' is missing")
        unknown = set(ch) - {"times", "values", "interp", "ends"}
        if unknown:
            raise SceneError(f"{path}: key {key!r} has unknown fields {sorted(unknown)}; "
                             f"allowed: times, values, interp, ends")
        for field in ("times", "values"):
            if not isinstance(ch[field], list) or not _numbers(ch[field]):
                raise SceneError(f"{path}: key '{key}.{field}' must be a list of numbers, got "
                                 f"{json.dumps(ch[field])[:60]}")
        try:
            times = np.asarray(ch["times"], dtype=np.float64)
            values = np.asarray(ch["values"], dtype=np.float64)
        except (TypeError, ValueError) as e:
            raise SceneError(f"{path}: key '{key}.times'/'{key}.values' must be numbers "
                             f"(values: equal-length lists): {e}") from e
        try:
            tracks[name] = Track(name, times, values, interp=ch.get("interp", interp),
                                 ends=ch.get("ends", ends))
        except SpecError as e:
            raise SceneError(f"{path}: key {key!r}: {e}") from e
    return tracks


# ====================================================================== visemes
def _viseme_index(name: str) -> int:
    try:
        return VISEMES.index(name)
    except ValueError:
        raise SpecError(f"unknown viseme {name!r}; valid visemes: {', '.join(VISEMES)}") from None


class VisemeTrack:
    """Weights of the 15 standard visemes over time, and the offsets they blend.

    Attributes:
        track: The underlying (K, 15) :class:`Track` named "visemes"; column j is the
            weight of ``VISEMES[j]`` (dimensionless).
        clip: If True, sampled weights are clipped to [0, 1] (a smooth spline overshoots
            between keys; clipping keeps weights meaningful at the cost of C1 where it
            clips).
    """

    def __init__(
        self,
        times: np.ndarray | Sequence[float],
        weights: np.ndarray | Sequence,
        interp: str = "smooth",
        ends: str = "clamp",
        clip: bool = True,
    ) -> None:
        """Builds the track from dense weights.

        Args:
            times: (K,) strictly increasing key times, s.
            weights: (K, 15) weights, columns in ``VISEMES`` order.
            interp: "smooth" (default) or "linear".
            ends: "clamp" or "loop".
            clip: Clip sampled weights to [0, 1].

        Raises:
            SpecError: Wrong shape, non-finite weights, non-increasing times, bad mode.
        """
        w = np.asarray(weights, dtype=np.float64)
        if w.ndim != 2 or w.shape[1] != len(VISEMES):
            raise SpecError(f"viseme weights must have shape (K, {len(VISEMES)}), "
                            f"got {w.shape}")
        self.track = Track("visemes", times, w, interp=interp, ends=ends)
        self.clip = bool(clip)

    @classmethod
    def from_events(
        cls,
        events: Iterable[tuple[float, str, float]],
        interp: str = "smooth",
        ends: str = "clamp",
        clip: bool = True,
    ) -> VisemeTrack:
        """Builds the track from ``(time, viseme, weight)`` events.

        Events sharing a time form one key; visemes not named at a key have weight 0.
        Naming the same viseme twice at one time is an error.

        Args:
            events: (time s, viseme name, weight) triples, in any order.
            interp: Interpolation mode.
            ends: End mode.
            clip: Clip sampled weights to [0, 1].

        Raises:
            SpecError: Unknown viseme name (lists the valid set), duplicate, no events.
        """
        keys: dict[float, np.ndarray] = {}
        for time, name, weight in events:
            j = _viseme_index(name)
            t = float(time)
            row = keys.setdefault(t, np.full(len(VISEMES), np.nan))
            if not np.isnan(row[j]):
                raise SpecError(f"viseme {name!r} is given twice at time {t}")
            row[j] = float(weight)
        if not keys:
            raise SpecError("a viseme track needs at least one event, got none")
        times = np.array(sorted(keys))
        w = np.nan_to_num(np.stack([keys[t] for t in times]), nan=0.0)
        return cls(times, w, interp=interp, ends=ends, clip=clip)

    @classmethod
    def load(cls, path: str | Path, interp: str = "smooth", ends: str = "clamp",
             clip: bool = True) -> VisemeTrack:
        """Loads ``{"fps": 30, "keys": [{"time": 0.0, "viseme": "PP", "weight": 1.0}, ...]}``.

        A key may give ``"frame"`` instead of ``"time"`` (time = frame / fps; fps is then
        required). ``fps`` is otherwise informational.

        Raises:
            SceneError: Malformed file; names the file and the key (e.g. ``keys[3].viseme``).
        """
        path = Path(path)
        doc = _load_json_obj(path)
        if not isinstance(doc, dict) or not isinstance(doc.get("keys"), list):
            raise SceneError(f"{path}: key 'keys' must be a list of "
                             f"{{time, viseme, weight}} objects")
        fps = doc.get("fps")
        if fps is not None and (not _is_number(fps) or not fps > 0):
            raise SceneError(f"{path}: key 'fps' must be a positive number, got {fps!r}")
        events = []
        for i, k in enumerate(doc["keys"]):
            key = f"keys[{i}]"
            if not isinstance(k, dict):
                raise SceneError(f"{path}: key {key!r} must be an object")
            if "time" in k:
                t = k["time"]
            elif "frame" in k:
                if fps is None:
                    raise SceneError(f"{path}: key '{key}.frame' needs a top-level 'fps'")
                t = k["frame"] / fps if _is_number(k["frame"]) else None
            else:
                raise SceneError(f"{path}: key '{key}' needs 'time' or 'frame'")
            if not _is_number(t) or not math.isfinite(t):
                raise SceneError(f"{path}: key '{key}.time' must be a finite number, got {t!r}")
            if k.get("viseme") not in VISEMES:
                raise SceneError(f"{path}: key '{key}.viseme': unknown viseme "
                                 f"{k.get('viseme')!r}; valid visemes: {', '.join(VISEMES)}")
            w = k.get("weight", 1.0)
            if not _is_number(w) or not math.isfinite(w):
                raise SceneError(f"{path}: key '{key}.weight' must be a finite number, "
                                 f"got {w!r}")
            events.append((float(t), k["viseme"], float(w)))
        try:
            return cls.from_events(events, interp=interp, ends=ends, clip=clip)
        except SpecError as e:
            raise SceneError(f"{path}: key 'keys': {e}") from e

    def weights(self, t: float | np.ndarray) -> np.ndarray:
        """Viseme weights at time(s) t: (15,) or (T, 15), ``VISEMES`` order."""
        w = self.track.sample(t)
        return np.clip(w, 0.0, 1.0) if self.clip else w

    def offsets(self, t: float | np.ndarray, shapes: Mapping[str, np.ndarray]) -> np.ndarray:
        """Blended control-point offsets ``sum_v w_v(t) * shapes[v]``.

        Args:
            t: Scalar or (T,) times, s.
            shapes: Viseme name -> (P, 3) control-point offsets, m. Visemes left out have
                zero offset (typically "sil").

        Returns:
            (P, 3) for a scalar t, (T, P, 3) for an array.

        Raises:
            SpecError: Unknown viseme name (lists the valid set), shapes of unequal or
                wrong shape, no shapes.
        """
        return self.blend(t, self.shape_basis(shapes))

    @staticmethod
    def shape_basis(shapes: Mapping[str, np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
        """The viseme shapes checked and stacked once for :meth:`blend` (a loop blending
        them every physics step): ((V,) int64 viseme indices, (V, P, 3) offsets, m).

        Raises:
            SpecError: as :meth:`offsets`.
        """
        if not shapes:
            raise SpecError("offsets needs at least one viseme shape, got none")
        idx, arrs = [], []
        for name, s in shapes.items():
            idx.append(_viseme_index(name))
            a = np.asarray(s, dtype=np.float64)
            if a.ndim != 2 or a.shape[1] != 3 or (arrs and a.shape != arrs[0].shape):
                want = arrs[0].shape if arrs else "(P, 3)"
                raise SpecError(f"viseme shape {name!r} must have shape {want}, got {a.shape}")
            arrs.append(a)
        return np.array(idx, dtype=np.int64), np.stack(arrs)

    def blend(self, t: float | np.ndarray, basis: tuple[np.ndarray, np.ndarray]) -> np.ndarray:
        """:meth:`offsets` over shapes already checked and stacked (:meth:`shape_basis`):
        (P, 3) for a scalar t, (T, P, 3) for an array."""
        idx, arr = basis
        w = self.weights(t)[..., idx]  # (..., V)
        # np.tensordot's own reshapes and 2-D dot (the same sum, without its axis checks)
        out = np.dot(w.reshape(-1, len(idx)), arr.reshape(len(idx), -1))
        return out.reshape(w.shape[:-1] + arr.shape[1:])


# ====================================================================== motion clips
class MotionClip:
    """Recorded ``qpos`` rows sampled at any time.

    Attributes:
        track: (F, nq) :class:`Track` named "qpos".
        fps: Frame rate, Hz (None when the clip was given explicit times).
    """

    def __init__(
        self,
        qpos: np.ndarray,
        fps: float | None = None,
        times: np.ndarray | None = None,
        interp: str = "linear",
        ends: str = "clamp",
        t0: float = 0.0,
    ) -> None:
        """Builds a clip from frames.

        Args:
            qpos: (F, nq) joint positions per frame (MuJoCo units: m, rad, wxyz quats).
            fps: Frame rate, Hz; frame i is at ``t0 + i / fps``. Exactly one of fps, times.
            times: (F,) explicit frame times, s, strictly increasing.
            interp: "linear" or "smooth".
            ends: "clamp" or "loop".
            t0: Time of the first frame when fps is given, s.

        Raises:
            SpecError: Bad shape, fps, times or mode.
        """
        q = np.asarray(qpos, dtype=np.float64)
        if q.ndim != 2 or q.shape[0] == 0:
            raise SpecError(f"motion clip qpos must have shape (F, nq), F >= 1, got {q.shape}")
        if (fps is None) == (times is None):
            raise SpecError("motion clip needs exactly one of fps or times")
        if fps is not None:
            if not (math.isfinite(fps) and fps > 0):
                raise SpecError(f"motion clip fps must be a positive number, got {fps!r}")
            times = t0 + np.arange(q.shape[0]) / float(fps)
        self.fps = None if fps is None else float(fps)
        self.track = Track("qpos", times, q, interp=interp, ends=ends)
        self._aligned: dict[tuple[tuple[int, int], ...], Track] = {}

    @property
    def nq(self) -> int:
        """Number of qpos entries per frame."""
        return self.track.values.shape[1]

    @property
    def times(self) -> np.ndarray:
        """(F,) frame times, s."""
        return self.track.times

    @classmethod
    def load(cls, path: str | Path, fps: float | None = None, interp: str = "linear",
             ends: str = "clamp") -> MotionClip:
        """Loads a clip from ``.npy`` (an (F, nq) array; fps required) or ``.csv``.

        CSV: an optional header row (detected as a first row that is not all numbers);
        if fps is None the first column is the frame time, s, and the rest is qpos;
        otherwise every column is qpos.

        Raises:
            SceneError: Unreadable or malformed file (names the file, and the line for CSV).
        """
        path = Path(path)
        suffix = path.suffix.lower()
        try:
            if suffix == ".npy":
                if fps is None:
                    raise SceneError(f"{path}: a .npy motion clip needs fps")
                try:
                    q = np.load(path, allow_pickle=False)
                except (OSError, ValueError) as e:
                    raise SceneError(f"{path}: cannot read .npy: {e}") from e
                return cls(q, fps=fps, interp=interp, ends=ends)
            if suffix == ".csv":
                rows, first_line = [], None
                for lineno, row in enumerate(csv.reader(_read_text(path).splitlines()), 1):
                    if not row or not "".join(row).strip() or row[0].lstrip().startswith("#"):
                        continue
                    try:
                        vals = [float(c) for c in row]
                    except ValueError:
                        if not rows and first_line is None:
                            first_line = lineno  # header
                            continue
                        raise SceneError(f"{path}:{lineno}: every cell must be a number, "
                                         f"got {','.join(row)!r}") from None
                    if rows and len(vals) != len(rows[0]):
                        raise SceneError(f"{path}:{lineno}: expected {len(rows[0])} columns, "
                                         f"got {len(vals)}")
                    first_line = first_line or lineno
                    rows.append(vals)
                if not rows:
                    raise SceneError(f"{path}: no data rows")
                a = np.array(rows)
                if fps is None:
                    if a.shape[1] < 2:
                        raise SceneError(f"{path}: first column is time, need >= 2 columns")
                    return cls(a[:, 1:], times=a[:, 0], interp=interp, ends=ends)
                return cls(a, fps=fps, interp=interp, ends=ends)
        except SpecError as e:
            raise SceneError(f"{path}: {e}") from e
        raise SceneError(f"{path}: motion clip suffix must be .npy or .csv, got {suffix!r}")

    def sample(
        self, t: float | np.ndarray, quat_slices: Sequence[tuple[int, int]] | None = None
    ) -> np.ndarray:
        """qpos at time(s) t.

        Args:
            t: Scalar or (T,) times, s.
            quat_slices: ``[(start, stop), ...]`` qpos ranges holding a quaternion (stop -
                start == 4, e.g. a free joint's ``qpos[adr+3:adr+7]``). Those keys are
                aligned to one hemisphere before interpolation and the samples are
                renormalised.

        Returns:
            (nq,) or (T, nq).

        Raises:
            SpecError: A slice that is not 4 long or lies outside [0, nq).
        """
        if not quat_slices:
            return self.track.sample(t)
        key = tuple((int(a), int(b)) for a, b in quat_slices)
        track = self._aligned.get(key)
        if track is None:
            q = self.track.values.copy()
            for a, b in key:
                if b - a != 4 or a < 0 or b > self.nq:
                    raise SpecError(f"quat slice ({a}, {b}) must span 4 entries inside "
                                    f"[0, {self.nq})")
                q[:, a:b] = _align_hemisphere(_normalize_last(q[:, a:b]))
            track = Track("qpos", self.track.times, q, self.track.interp, self.track.ends)
            self._aligned[key] = track
        out = track.sample(t)
        for a, b in key:
            out[..., a:b] = _normalize_last(out[..., a:b])
        return out


# ====================================================================== MJCF keys
def keys_to_tracks(
    times: np.ndarray,
    qpos: np.ndarray | None = None,
    ctrl: np.ndarray | None = None,
    mocap_pos: np.ndarray | None = None,
    mocap_quat: np.ndarray | None = None,
    interp: str = "linear",
    ends: str = "clamp",
) -> dict[str, Track]:
    """Turns MuJoCo ``<key time=...>`` data into tracks.

    The caller reads the arrays from ``mjModel`` (``key_time``, ``key_qpos``, ``key_ctrl``,
    ``key_mpos`` reshaped to (K, nmocap, 3), ``key_mquat`` reshaped to (K, nmocap, 4)).
    Keys are sorted by time (MJCF order is free); equal times are an error. Quaternions in
    ``qpos`` are not renormalised here (the track does not know the joint layout): use
    :class:`MotionClip` with ``quat_slices`` for that. ``mocap_quat`` is renormalised.

    Args:
        times: (K,) key times, s.
        qpos: (K, nq) or None.
        ctrl: (K, nu) or None.
        mocap_pos: (K, nmocap, 3) world positions, m, or None.
        mocap_quat: (K, nmocap, 4) world quaternions, wxyz, or None.
        interp: Interpolation mode of every track.
        ends: End mode of every track.

    Returns:
        Tracks named "qpos", "ctrl", "mocap_pos", "mocap_quat" for the arrays given
        (skipping empty ones, e.g. nu = 0).

    Raises:
        SpecError: Mismatched shapes, duplicate times, non-finite values.
    """
    t = np.asarray(times, dtype=np.float64)
    if t.ndim != 1 or t.size == 0:
        raise SpecError(f"key times must have shape (K,), K >= 1, got {t.shape}")
    order = np.argsort(t, kind="stable")
    spec = {"qpos": (qpos, 2, None), "ctrl": (ctrl, 2, None),
            "mocap_pos": (mocap_pos, 3, 3), "mocap_quat": (mocap_quat, 3, 4)}
    out = {}
    for name, (arr, ndim, last) in spec.items():
        if arr is None:
            continue
        a = np.asarray(arr, dtype=np.float64)
        if a.ndim != ndim or a.shape[0] != t.size or (last is not None and a.shape[-1] != last):
            want = f"({t.size}, n)" if ndim == 2 else f"({t.size}, nmocap, {last})"
            raise SpecError(f"key {name} must have shape {want}, got {a.shape}")
        if a[0].size == 0:
            continue
        out[name] = Track(name, t[order], a[order], interp=interp, ends=ends,
                          normalize=(name == "mocap_quat"))
    return out

"""Property-based fuzzing of the loaders: whatever the layer description, track file, viseme
file, motion clip or command-line number, only a FleshError escapes (500 generated examples
per loader, derandomized: CI sees the same examples every run)."""

from __future__ import annotations

import json
import math
import tempfile
from pathlib import Path

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from flesh.errors import FleshError
from flesh.spec import MAX_DURATION, MAX_FPS, MIN_FPS, load_spec, parse_spec
from flesh.tracks import MotionClip, VisemeTrack, load_track_file, track_file_kind

EXAMPLES = 500
FUZZ = settings(max_examples=EXAMPLES, derandomize=True, deadline=None, database=None,
                suppress_health_check=list(HealthCheck))
TMP = Path(tempfile.mkdtemp(prefix="flesh-fuzz-"))

SECTIONS = ("layer", "skeleton", "groups", "blend", "exclude", "contact", "volume",
            "flesh_point", "tracks", "visemes", "render", "simulation", "substance", "physics")
KEYS = ("isovalue", "kernel", "influence", "stiffness", "site_prefix", "site_group", "name",
        "kind", "body", "site", "points", "radius", "radii", "smooth", "pairs", "auto",
        "pressure", "damping", "c1", "bulge_height", "bulge_peak", "anisotropy", "obstacles",
        "resolution", "coarse", "enabled", "alpha", "beta", "rate", "target", "rays",
        "parent", "mass", "frequency", "damping_ratio", "pos", "thickness", "group", "files",
        "motion", "fps", "kinematic", "interp", "ends", "file", "control_points", "shapes",
        "PP", "skin", "duration", "groups", "rest", "cutoff", "friction", "torso", "bogus")
NUMBERS = st.one_of(st.integers(-10**20, 10**20), st.floats(allow_nan=True,
                                                            allow_infinity=True),
                    st.sampled_from([0, 1, -1, 0.5, 1e-300, 1e300, 2, 8, 64, 100000]))
WORDS = st.one_of(st.sampled_from(["poly", "wyvill", "segment", "point", "curve", "triangle",
                                   "ball", "flesh_ball", "uncoated", "none", "render",
                                   "physics", "linear", "smooth", "clamp", "loop",
                                   "marching_cubes", "tracked", "PP", "x.csv", ""]),
                  st.text(max_size=8))
SCALARS = st.one_of(NUMBERS, WORDS, st.booleans())
VALUES = st.recursive(SCALARS, lambda inner: st.one_of(
    st.lists(inner, max_size=4), st.dictionaries(st.sampled_from(KEYS), inner, max_size=3)),
    max_leaves=8)
TABLES = st.dictionaries(st.sampled_from(KEYS), VALUES, max_size=5)
DOCS = st.dictionaries(st.sampled_from(SECTIONS), st.one_of(
    TABLES, st.lists(TABLES, min_size=1, max_size=3), SCALARS), max_size=5)


def _only_flesh_errors(fn, *args, **kwargs):
    try:
        return fn(*args, **kwargs)
    except FleshError:
        return None


@FUZZ
@given(DOCS)
def test_layer_description_documents(doc):
    _only_flesh_errors(parse_spec, doc, TMP / "f.toml")


TOML_LINES = st.one_of(
    st.sampled_from(["[layer]", "[contact]", "[[skeleton]]", "[render]", "[tracks]", "[[",
                     "isovalue = 0.5", "pressure = 1e5", "resolution = 64", 'kernel = "poly"',
                     "fps = nan", "fps = inf", "x = ", '"unterminated', "a.b.c = 1",
                     "points = [[0,0,0],[1,", "duration = 1e309", "\x00", "\ufeff"]),
    st.text(max_size=20))


@FUZZ
@given(st.lists(TOML_LINES, max_size=8), st.booleans())
def test_layer_description_files(lines, latin1):
    p = TMP / "spec.toml"
    text = "\n".join(lines)
    p.write_bytes(text.encode("latin-1", "replace") if latin1 else text.encode("utf-8",
                                                                                "surrogatepass"))
    _only_flesh_errors(load_spec, p)


CHANNELS = st.sampled_from(["ctrl/a", "qpos/j", "mocap/b/x", "free", "", "ctlr/a", "a,b"])
CSV_CELLS = st.one_of(NUMBERS.map(str), CHANNELS, st.text(max_size=6))
CSV_ROWS = st.lists(st.lists(CSV_CELLS, max_size=4), max_size=8)


@FUZZ
@given(st.booleans(), CSV_ROWS, st.sampled_from(["linear", "smooth"]),
       st.sampled_from(["clamp", "loop"]))
def test_csv_track_files(header, rows, interp, ends):
    p = TMP / "t.csv"
    lines = (["time,channel,value"] if header else []) + [",".join(r) for r in rows]
    p.write_text("\n".join(lines), encoding="utf-8", errors="surrogatepass")
    _only_flesh_errors(load_track_file, p, interp=interp, ends=ends)


JSON_VALUES = st.recursive(
    st.one_of(st.none(), st.booleans(), NUMBERS, st.text(max_size=5)),
    lambda inner: st.one_of(st.lists(inner, max_size=4),
                            st.dictionaries(st.sampled_from(
                                ["channels", "times", "values", "interp", "ends", "keys",
                                 "time", "frame", "viseme", "weight", "fps", "a"]),
                                inner, max_size=4)), max_leaves=12)
CHANNEL_DOCS = st.fixed_dictionaries({"channels": st.dictionaries(
    st.text(max_size=5), st.fixed_dictionaries(
        {"times": st.lists(NUMBERS, max_size=5), "values": st.one_of(
            st.lists(NUMBERS, max_size=5), st.lists(st.lists(NUMBERS, max_size=3), max_size=5))},
        optional={"interp": WORDS, "ends": WORDS}), max_size=3)})


def _dump(doc) -> str:
    return json.dumps(doc, allow_nan=True)


@FUZZ
@given(st.one_of(CHANNEL_DOCS, JSON_VALUES))
def test_json_track_files(doc):
    p = TMP / "t.json"
    p.write_text(_dump(doc), encoding="utf-8")
    kind = _only_flesh_errors(track_file_kind, p)
    if kind == "visemes":
        _only_flesh_errors(VisemeTrack.load, p)
    else:
        _only_flesh_errors(load_track_file, p)


VISEME_DOCS = st.fixed_dictionaries(
    {"keys": st.lists(st.dictionaries(st.sampled_from(["time", "frame", "viseme", "weight"]),
                                      st.one_of(NUMBERS, st.booleans(), st.sampled_from(
                                          ["PP", "FF", "aa", "sil", "XX"])), max_size=4),
                      max_size=6)},
    optional={"fps": st.one_of(NUMBERS, st.booleans(), st.none())})


@FUZZ
@given(st.one_of(VISEME_DOCS, JSON_VALUES))
def test_viseme_files(doc):
    p = TMP / "v.json"
    p.write_text(_dump(doc), encoding="utf-8")
    _only_flesh_errors(VisemeTrack.load, p)


CLIP_VALUES = st.floats(allow_nan=True, allow_infinity=True, width=64)


@FUZZ
@given(st.integers(0, 3), st.integers(0, 4), st.integers(0, 8), st.lists(CLIP_VALUES,
                                                                           max_size=40),
       st.one_of(st.none(), NUMBERS), st.booleans())
def test_motion_clips(ndim, rows, cols, values, fps, as_csv):
    shape = (rows, cols, 2)[:ndim]
    n = int(np.prod(shape)) if ndim else 1
    arr = np.resize(np.array(values or [0.0]), n).reshape(shape)
    fps_arg = fps if isinstance(fps, float | int) else None
    if as_csv:
        p = TMP / "c.csv"
        rows_ = arr if arr.ndim >= 2 else np.atleast_2d(arr)
        p.write_text("\n".join(",".join(repr(float(x)) for x in np.ravel(r)) for r in rows_))
    else:
        p = TMP / "c.npy"
        np.save(p, arr)
    _only_flesh_errors(MotionClip.load, p, fps=fps_arg)


NUMBER_TEXT = st.one_of(NUMBERS.map(str), st.sampled_from(["abc", "", "1e", "0x10", "--1",
                                                           "nan", "-inf", "1_000"]))


@FUZZ
@given(st.sampled_from(["--frames", "--duration", "--fps"]), NUMBER_TEXT)
def test_command_line_numbers(capsys, flag, text):
    """Every number ends in exit 2 with one line: the flag's when the number is refused,
    else the (missing) output folder's, checked before anything is loaded."""
    from flesh.cli import MAX_FRAMES, main

    rc = main(["run", "ball", flag, text, "--out", str(TMP / "missing" / "x.rrd")])
    err = capsys.readouterr().err
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert rc == 2 and len(lines) == 1 and "Traceback" not in err, err
    try:
        v = int(text) if flag == "--frames" else float(text)
    except ValueError:
        v = None
    lo, hi = {"--frames": (1, MAX_FRAMES), "--duration": (0.0, MAX_DURATION),
              "--fps": (MIN_FPS, MAX_FPS)}[flag]
    ok = (v is not None and math.isfinite(v) and lo <= v <= hi
          and (flag != "--duration" or v > 0))
    assert (flag in lines[0]) != ok or (ok and "--out" in lines[0]), lines[0]

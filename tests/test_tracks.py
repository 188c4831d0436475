"""Tracks: exact at keys, continuous, C1 (smooth), numpy.interp (linear), loops, visemes,
track files and their error messages."""

from __future__ import annotations

import json

import numpy as np
import pytest

from flesh.errors import SceneError, SpecError
from flesh.tracks import (
    VISEMES,
    MotionClip,
    Track,
    VisemeTrack,
    keys_to_tracks,
    load_track_file,
)

KEY_ATOL = 1e-12  # a Hermite segment at s = 0 or 1 reduces to the key value exactly
EPS_T = 1e-9  # half-width, s, of the window around a key for continuity checks


def _random_keys(seed: int, k: int = 7, d: int | None = 3):
    rng = np.random.default_rng(seed)
    t = np.cumsum(rng.uniform(0.05, 0.6, size=k)) - 0.3
    v = rng.normal(size=(k,) if d is None else (k, d))
    return t, v


@pytest.mark.parametrize("seed", [0, 1, 2])
@pytest.mark.parametrize("interp", ["linear", "smooth"])
@pytest.mark.parametrize("d", [None, 3])
def test_exact_at_keys_and_continuous(seed, interp, d):
    t, v = _random_keys(seed, d=d)
    tr = Track("c", t, v, interp=interp)
    np.testing.assert_allclose(tr.sample(t), v, rtol=0, atol=KEY_ATOL)
    for i, ti in enumerate(t):
        np.testing.assert_allclose(tr.sample(ti), v[i], rtol=0, atol=KEY_ATOL)
    # continuity: a Lipschitz bound from the largest key slope (x4 for cubic overshoot)
    slope = np.max(np.abs(np.diff(v, axis=0)) / np.diff(t).reshape(-1, *([1] * (v.ndim - 1))))
    lo, hi = tr.sample(t[1:-1] - EPS_T), tr.sample(t[1:-1] + EPS_T)
    assert np.max(np.abs(hi - lo)) <= 4 * slope * 2 * EPS_T + 1e-12


@pytest.mark.parametrize("seed", [0, 1, 2, 3])
def test_linear_matches_numpy_interp(seed):
    t, v = _random_keys(seed, d=None)
    tr = Track("lin", t, v, interp="linear")
    tq = np.random.default_rng(seed + 100).uniform(t[0] - 1, t[-1] + 1, size=500)
    np.testing.assert_allclose(tr.sample(tq), np.interp(tq, t, v), rtol=0, atol=1e-12)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_smooth_is_c1_with_catmull_rom_tangents(seed):
    t, v = _random_keys(seed, k=8, d=2)
    tr = Track("s", t, v, interp="smooth")
    h = 1e-6
    # one-sided differences have O(h) error bounded by |p''| h / 2; |p''| of a Hermite
    # segment is at most 6|dp|/h_k^2 + 4(|m0|+|m1|)/h_k, evaluated on the shortest segment
    m = tr.tangents
    hk = np.diff(t).min()
    curv = 6 * np.abs(np.diff(v, axis=0)).max() / hk**2 + 8 * np.abs(m).max() / hk
    tol = curv * h / 2 * 1.5 + 1e-6  # + round-off of a difference quotient (~1e-16/h)
    for i in range(1, len(t) - 1):
        left = (tr.sample(t[i]) - tr.sample(t[i] - h)) / h
        right = (tr.sample(t[i] + h) - tr.sample(t[i])) / h
        analytic = (v[i + 1] - v[i - 1]) / (t[i + 1] - t[i - 1])
        np.testing.assert_allclose(left, right, atol=2 * tol, rtol=0)
        np.testing.assert_allclose(left, analytic, atol=tol, rtol=0)
        np.testing.assert_allclose(right, analytic, atol=tol, rtol=0)
        np.testing.assert_allclose(tr.derivative(t[i]), analytic, atol=1e-12, rtol=0)
    # the derivative itself is also continuous across keys
    dl, dr = tr.derivative(t[1:-1] - EPS_T), tr.derivative(t[1:-1] + EPS_T)
    np.testing.assert_allclose(dl, dr, atol=curv * 2 * EPS_T + 1e-9, rtol=0)


def test_smooth_reproduces_a_straight_line():
    # Catmull-Rom tangents of collinear, non-uniform keys are the line's slope: exact line
    t = np.array([0.0, 0.1, 0.5, 0.6, 1.7])
    tr = Track("line", t, 3.0 * t - 1.0, interp="smooth")
    tq = np.linspace(0, 1.7, 101)
    np.testing.assert_allclose(tr.sample(tq), 3.0 * tq - 1.0, atol=1e-12, rtol=0)


def test_clamp_holds_end_values():
    t, v = _random_keys(4, d=3)
    tr = Track("c", t, v, interp="smooth", ends="clamp")
    np.testing.assert_array_equal(tr.sample(t[0] - 5.0), v[0])
    np.testing.assert_array_equal(tr.sample(t[-1] + 5.0), v[-1])


@pytest.mark.parametrize("interp", ["linear", "smooth"])
def test_loop_is_periodic_and_c1_across_seam(interp):
    t = np.array([0.0, 0.3, 0.5, 1.1, 1.5])
    v = np.array([0.0, 1.0, -0.5, 0.7, 0.0])
    tr = Track("loop", t, v, interp=interp, ends="loop")
    period = t[-1] - t[0]
    tq = np.linspace(-3.0, 4.0, 333)
    np.testing.assert_allclose(tr.sample(tq + period), tr.sample(tq), atol=1e-9, rtol=0)
    np.testing.assert_allclose(tr.sample(tq + 3 * period), tr.sample(tq), atol=1e-9, rtol=0)
    # continuity at the seam
    assert abs(tr.sample(t[-1] - EPS_T) - tr.sample(t[-1] + EPS_T)) < 1e-7
    if interp == "smooth":
        seam = (v[1] - v[-2]) / ((t[1] - t[0]) + (t[-1] - t[-2]))
        h = 1e-6
        left = (tr.sample(t[-1]) - tr.sample(t[-1] - h)) / h
        right = (tr.sample(t[-1] + h) - tr.sample(t[-1])) / h
        assert left == pytest.approx(seam, abs=1e-3)
        assert right == pytest.approx(seam, abs=1e-3)


def test_non_increasing_times_error_names_track_index_values():
    with pytest.raises(SpecError) as e:
        Track("jaw", [0.0, 0.5, 0.5, 1.0], [0, 1, 2, 3])
    msg = str(e.value)
    assert "'jaw'" in msg and "times[2]" in msg and "0.5" in msg and "times[1]" in msg


@pytest.mark.parametrize("kwargs,word", [
    ({"values": [0.0, np.nan, 1.0]}, "finite"),
    ({"interp": "cubic"}, "interp"),
    ({"ends": "bounce"}, "ends"),
    ({"values": [0.0, 1.0]}, "shape"),
])
def test_bad_track_errors(kwargs, word):
    args = {"name": "x", "times": [0.0, 1.0, 2.0], "values": [0.0, 1.0, 2.0]} | kwargs
    with pytest.raises(SpecError, match=word):
        Track(**args)


def test_quaternion_track_normalised_and_hemisphere_aligned():
    q0 = np.array([1.0, 0.0, 0.0, 0.0])
    q1 = -np.array([np.cos(0.4), np.sin(0.4), 0.0, 0.0])  # same rotation, other sign
    tr = Track("q", [0.0, 1.0], np.stack([q0, q1]), normalize=True)
    mid = tr.sample(0.5)
    assert np.linalg.norm(mid) == pytest.approx(1.0, abs=1e-12)
    # nlerp halfway between identity and rotation 0.8 rad about x is rotation 0.4 rad
    assert 2 * np.arctan2(mid[1], mid[0]) == pytest.approx(0.4, abs=1e-12)


# ---------------------------------------------------------------------- files
def test_csv_roundtrip(tmp_path):
    p = tmp_path / "a.csv"
    p.write_text("time,channel,value\n0,jaw,0.0\n0,brow,1\n# comment\n\n0.5,jaw,1.0\n"
                 "1.0,jaw,0.25\n2,brow,3\n")
    tracks = load_track_file(p)
    assert sorted(tracks) == ["brow", "jaw"]
    np.testing.assert_allclose(tracks["jaw"].sample([0.25, 0.75]), [0.5, 0.625], atol=1e-12)
    np.testing.assert_allclose(tracks["brow"].sample(1.0), 2.0, atol=1e-12)


@pytest.mark.parametrize("body,line,word", [
    ("time,channel,value\n0,jaw,0\n0.5,jaw,oops\n", 3, "number"),
    ("time,channel,value\n0,jaw,0\n1,jaw\n", 3, "3 columns"),
    ("time,channel,value\n0,jaw,0\n1,jaw,1\n0.5,jaw,2\n", 4, "increasing"),
    ("t,c,v\n0,jaw,0\n", 1, "header"),
])
def test_bad_csv_names_file_and_line(tmp_path, body, line, word):
    p = tmp_path / "bad.csv"
    p.write_text(body)
    with pytest.raises(SceneError) as e:
        load_track_file(p)
    assert f"{p}:{line}:" in str(e.value) and word in str(e.value)


def test_json_tracks_and_key_in_errors(tmp_path):
    p = tmp_path / "t.json"
    p.write_text(json.dumps({"channels": {
        "lip": {"times": [0, 1, 2], "values": [[0, 0], [1, 2], [0, 0]], "interp": "smooth"},
        "eye": {"times": [0, 1], "values": [0, 1]}}}))
    tr = load_track_file(p)
    assert tr["lip"].interp == "smooth" and tr["lip"].value_shape == (2,)
    np.testing.assert_allclose(tr["lip"].sample(1.0), [1, 2], atol=KEY_ATOL)
    np.testing.assert_allclose(tr["eye"].sample(0.3), 0.3, atol=1e-12)
    p.write_text(json.dumps({"channels": {"lip": {"times": [0, 0], "values": [1, 2]}}}))
    with pytest.raises(SceneError) as e:
        load_track_file(p)
    assert str(p) in str(e.value) and "channels.lip" in str(e.value)


# ---------------------------------------------------------------------- visemes
def _shapes(seed, p=5):
    rng = np.random.default_rng(seed)
    return {v: rng.normal(size=(p, 3)) for v in VISEMES if v != "sil"}


@pytest.mark.parametrize("seed", [0, 1])
def test_pure_viseme_reproduces_its_shape(seed):
    shapes = _shapes(seed)
    vt = VisemeTrack.from_events([(0.0, "sil", 1.0), (0.2, "PP", 1.0), (0.4, "aa", 1.0),
                                  (0.4, "E", 0.0), (0.7, "sil", 1.0)])
    np.testing.assert_array_equal(vt.offsets(0.2, shapes), shapes["PP"])
    np.testing.assert_array_equal(vt.offsets(0.4, shapes), shapes["aa"])
    np.testing.assert_array_equal(vt.offsets(0.7, shapes), np.zeros((5, 3)))
    # between keys: the blend is linear in the shapes with the sampled weights
    t = np.array([0.1, 0.33, 0.5])
    w = vt.weights(t)
    expect = sum(w[:, VISEMES.index(n), None, None] * s for n, s in shapes.items())
    np.testing.assert_allclose(vt.offsets(t, shapes), expect, atol=1e-12)
    assert np.all((w >= 0) & (w <= 1))


def test_viseme_json_and_unknown_viseme(tmp_path):
    p = tmp_path / "v.json"
    p.write_text(json.dumps({"fps": 30, "keys": [
        {"time": 0.0, "viseme": "sil", "weight": 1.0},
        {"frame": 6, "viseme": "O", "weight": 1.0}]}))
    vt = VisemeTrack.load(p, interp="linear")
    w = vt.weights(0.1)
    assert w[VISEMES.index("O")] == pytest.approx(0.5, abs=1e-12)
    assert w[VISEMES.index("sil")] == pytest.approx(0.5, abs=1e-12)
    with pytest.raises(SpecError) as e:
        VisemeTrack.from_events([(0.0, "AH", 1.0)])
    assert "AH" in str(e.value) and all(v in str(e.value) for v in VISEMES)
    with pytest.raises(SpecError, match="valid visemes"):
        vt.offsets(0.0, {"ZZ": np.zeros((2, 3))})
    p.write_text(json.dumps({"keys": [{"time": 0.0, "viseme": "ah"}]}))
    with pytest.raises(SceneError) as e:
        VisemeTrack.load(p)
    assert str(p) in str(e.value) and "keys[0].viseme" in str(e.value)


# ---------------------------------------------------------------------- clips and keys
def _quat(axis, angle):
    a = np.asarray(axis, float) / np.linalg.norm(axis)
    return np.concatenate([[np.cos(angle / 2)], np.sin(angle / 2) * a])


def test_motion_clip_npy_csv_and_quat_renormalisation(tmp_path):
    rng = np.random.default_rng(0)
    f, fps = 6, 10.0
    q = np.zeros((f, 9))
    q[:, :3] = rng.normal(size=(f, 3))
    q[:, 3:7] = [_quat([0, 0, 1], 0.5 * i) * (-1) ** i for i in range(f)]  # sign flips
    q[:, 7:] = rng.normal(size=(f, 2))
    np.save(tmp_path / "c.npy", q)
    clip = MotionClip.load(tmp_path / "c.npy", fps=fps)
    np.testing.assert_allclose(clip.sample(np.arange(f) / fps), q, atol=KEY_ATOL)
    mid = clip.sample(0.25, quat_slices=[(3, 7)])
    assert np.linalg.norm(mid[3:7]) == pytest.approx(1.0, abs=1e-12)
    # halfway between yaw 1.0 and 1.5 rad (nlerp of equal-weight ends is exact) -> 1.25
    assert 2 * np.arctan2(mid[6], mid[3]) == pytest.approx(1.25, abs=1e-12)
    np.testing.assert_allclose(mid[:3], (q[2, :3] + q[3, :3]) / 2, atol=1e-12)
    # CSV with a header and a time column gives the same clip
    lines = ["t," + ",".join(f"q{i}" for i in range(9))]
    lines += [",".join(repr(float(x)) for x in [i / fps, *q[i]]) for i in range(f)]
    (tmp_path / "c.csv").write_text("\n".join(lines) + "\n")
    clip2 = MotionClip.load(tmp_path / "c.csv")
    tq = np.linspace(-0.1, 0.6, 37)
    np.testing.assert_allclose(clip2.sample(tq), clip.sample(tq), atol=1e-12)
    (tmp_path / "bad.csv").write_text("0,1\n0.1,x\n")
    with pytest.raises(SceneError, match=r"bad\.csv:2:"):
        MotionClip.load(tmp_path / "bad.csv")


def test_keys_to_tracks_sorts_and_shapes():
    times = np.array([1.0, 0.0, 2.0])
    qpos = np.array([[1.0, 10.0], [0.0, 0.0], [2.0, 40.0]])
    mpos = np.arange(3 * 2 * 3, dtype=float).reshape(3, 2, 3)
    mquat = np.tile([1.0, 0, 0, 0], (3, 2, 1))
    mquat[0, 1] = _quat([1, 0, 0], 1.0)
    tr = keys_to_tracks(times, qpos=qpos, ctrl=np.zeros((3, 0)), mocap_pos=mpos,
                        mocap_quat=mquat)
    assert set(tr) == {"qpos", "mocap_pos", "mocap_quat"}
    np.testing.assert_allclose(tr["qpos"].sample(0.5), [0.5, 5.0], atol=1e-12)
    np.testing.assert_allclose(tr["mocap_pos"].sample(1.0), mpos[0], atol=KEY_ATOL)
    assert tr["mocap_pos"].sample(np.array([0.1, 0.2])).shape == (2, 2, 3)
    assert np.linalg.norm(tr["mocap_quat"].sample(0.5)[1]) == pytest.approx(1.0, abs=1e-12)
    with pytest.raises(SpecError, match="strictly increasing"):
        keys_to_tracks(np.zeros(2), qpos=np.zeros((2, 1)))
    with pytest.raises(SpecError, match="shape"):
        keys_to_tracks(times, ctrl=np.zeros((2, 1)))


HERMITE_TOL = 1e-12  # SciPy's PPoly and flesh's written-out Hermite basis: round-off only


@pytest.mark.parametrize("seed", [0, 1, 2])
@pytest.mark.parametrize("ends", ["clamp", "loop"])
def test_smooth_track_is_scipys_cubic_hermite_spline(seed, ends):
    """A smooth track is scipy.interpolate.CubicHermiteSpline through its keys with its own
    tangents (values and derivatives, to round-off). flesh keeps its own evaluation: the
    last-bit differences (1e-16) change the bundled lips run's volume drift in the fourth
    digit, and flesh run's outputs are kept byte-identical."""
    from scipy.interpolate import CubicHermiteSpline

    rng = np.random.default_rng(seed)
    times = np.cumsum(rng.uniform(0.05, 0.5, 7))
    vals = rng.normal(size=(7, 3))
    tr = Track("x", times, vals, interp="smooth", ends=ends)
    ref = CubicHermiteSpline(times, vals, tr.tangents, axis=0)
    keys = times if ends == "clamp" else times[:-1]  # a loop's last key is its first
    t = np.concatenate([np.sort(rng.uniform(times[0], times[-1], 200)), keys])
    for nu in (0, 1):
        got = tr.derivative(t) if nu else tr.sample(t)
        want = ref(t, nu)
        assert np.abs(got - want).max() <= HERMITE_TOL * max(1.0, np.abs(want).max())


@pytest.mark.parametrize("interp", ["linear", "smooth"])
@pytest.mark.parametrize("ends", ["clamp", "loop"])
def test_one_time_equals_the_vectorised_sample_bit_for_bit(interp, ends):
    """A simulation samples one time per step (the float path); it must give exactly what a
    sample over many times gives, values and derivatives, inside, outside and at keys."""
    rng = np.random.default_rng(5)
    t = np.cumsum(rng.uniform(0.05, 0.3, 8))
    v = rng.normal(size=(8, 3))
    v[-1] = v[0]
    tr = Track("x", t, v, interp=interp, ends=ends)
    ts = np.concatenate([rng.uniform(t[0] - 1.0, t[-1] + 1.0, 200), t])
    for sample in (tr.sample, tr.derivative):
        many = sample(ts)
        one = np.stack([sample(float(x)) for x in ts])
        assert np.array_equal(many, one)


@pytest.mark.parametrize("interp", ["linear", "smooth"])
@pytest.mark.parametrize("ends", ["clamp", "loop"])
def test_joined_mocap_tracks_write_what_each_track_writes(interp, ends):
    """Mocap tracks with the same keys are joined into one track (flesh.coupling): written at
    any time it must put exactly what each track, sampled on its own, puts there; a channel
    that overwrites another's coordinate keeps them apart, in their order."""
    from types import SimpleNamespace

    from flesh.coupling import Channels, _merge_mocap_tracks, apply_mocap

    rng = np.random.default_rng(3)
    t = np.cumsum(rng.uniform(0.05, 0.3, 6))
    whole = [Track(f"m{i}", t, rng.normal(size=(6, 3)), interp=interp, ends=ends)
             for i in range(4)]
    comp = Track("m5/y", t, rng.normal(size=6), interp=interp, ends=ends)
    other = Track("m4", t + 0.01, rng.normal(size=(6, 3)), interp=interp, ends=ends)
    entries = [(tr, 3 * i + np.arange(3)) for i, tr in enumerate(whole)]
    entries += [(comp, np.array([16])), (other, 3 * 4 + np.arange(3))]
    joined = _merge_mocap_tracks(entries)
    assert len(joined) == 2  # the four whole tracks and the component: one; the other alone
    rest = rng.normal(size=(6, 3))
    for time in np.concatenate([rng.uniform(t[0] - 0.5, t[-1] + 0.5, 50), t]):
        want = rest.copy()
        for tr, idx in entries:
            want.reshape(-1)[idx] = np.reshape(tr.sample(float(time)), -1)
        data = SimpleNamespace(mocap_pos=np.zeros((6, 3)))
        apply_mocap(data, Channels((), (), joined), float(time), rest)
        assert np.array_equal(data.mocap_pos, want)
    clash = entries + [(comp, np.array([0]))]  # writes m0's x after m0
    assert _merge_mocap_tracks(clash) == tuple(clash)


@pytest.mark.parametrize("ends", ["clamp", "loop"])
def test_joined_control_tracks_write_what_each_track_writes(ends):
    """The same for actuator channels (flesh.coupling._merge_scalar_tracks), with a loop whose
    last key differs from its first (sampled at its last key time a loop gives its first
    key: the join takes the keys themselves)."""
    from types import SimpleNamespace

    from flesh.coupling import Channels, _merge_scalar_tracks, apply_controls

    rng = np.random.default_rng(4)
    t = np.cumsum(rng.uniform(0.05, 0.3, 6))
    entries = [(Track(f"a{i}", t, rng.normal(size=6), interp="smooth", ends=ends), i)
               for i in range(5)]
    joined = _merge_scalar_tracks(entries)
    assert len(joined) == 1
    for time in np.concatenate([rng.uniform(t[0] - 0.5, t[-1] + 0.5, 50), t]):
        data = SimpleNamespace(ctrl=np.zeros(5))
        apply_controls(data, Channels(joined, (), ()), float(time))
        assert np.array_equal(data.ctrl, [tr.sample(float(time)) for tr, _ in entries])

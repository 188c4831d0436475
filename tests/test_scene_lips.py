"""The talking-lips scene (section 5.2): models/lips.xml + lips.toml, headless.

Needs flesh.contact to detect a lens of interpenetration thinner than a fine-grid cell (the
lips touch with a lens of ~0.02 mm, cells are ~0.8 mm): without that the lip-lip contact is
found only once ~0.9 mm deep, flickers and kicks the flesh points (largest penetration 0.9 mm).

One run of the bundled scene (viseme track "papa", then the cigarette keyed between the lips)
is shared by the tests; a second, short run drives the lips by plain mocap keys instead.
Oracles: the declared viseme shapes on the control points, the thickness of the lens of
interpenetration (patch.max_penetration) and of the deformed fields, the presence or absence
of a lip-lip patch per viseme, the offsets of the flesh points from their control points.
"""

import dataclasses

import mujoco
import numpy as np
import pytest

from flesh.polygonize import skin_part
from flesh.scene import bundled_scenes, load_scene
from flesh.sim import Simulation
from flesh.tracks import VISEMES, VisemeTrack, load_track_file

THICKNESS = 0.005  # m: the flesh-point skeletons' thickness in the middle of the lips
MAX_PEN = 0.01 * THICKNESS  # the brief: interpenetration below 1 % of the thickness
PP, AA = VISEMES.index("PP"), VISEMES.index("aa")
HIGH = 0.99  # "the viseme track closes the mouth": PP weight at least this (the flesh
# points lag their control points by about 2 zeta / omega = 64 ms, so lower weights are still
# on the way in)
OPEN = 0.95  # aa weight at least this: the mouth is open
T_UTTERANCE = 2.3  # s: the utterance "papa" is over, the cigarette not yet in
T_CIGARETTE = 3.05  # s: the cigarette is between the lips (keys 3.0-3.9 s), visemes silent
SAMPLE = {"closed": 0.55, "open": 0.95, "rest": T_UTTERANCE, "cigarette": T_CIGARETTE}
MODELS = bundled_scenes()["lips"].parent


def _lip_lip(patches):
    return [p for p in patches if p.side2[0] == "layer"]


def _offsets(sim, body_ids):
    """(14,) distances of the flesh point bodies from their control points, m."""
    d = sim.data
    return np.linalg.norm(d.xpos[body_ids] - d.mocap_pos[sim.anchors.mocap_id], axis=1)


def _project(layer, part, x, iters=4):
    """Newton steps onto the part's deformed isosurface f = c."""
    for _ in range(iters):
        f, g = layer.field(x, part=part, deformed=True)
        x = x - ((f - layer.c) / np.maximum(np.einsum("ij,ij->i", g, g), 1e-30))[:, None] * g
    return x


def _deformed_overlap(layer, a, b, resolution=40):
    """Largest depth (m, first order) of part a's deformed surface inside part b's deformed
    field, and the number of surface samples that lie within b's influence."""
    mesh = skin_part(layer, layer.part(a).index, resolution)
    x = _project(layer, a, np.asarray(mesh.vertices, dtype=float))
    f, g = layer.field(x, part=b, deformed=True)
    near = f > 0.5 * layer.c
    depth = (f - layer.c) / np.maximum(np.linalg.norm(g, axis=1), 1e-30)
    return float(depth[near].max()) if near.any() else -np.inf, int(near.sum())


@pytest.fixture(scope="module")
def run():
    """Step the bundled scene to T_CIGARETTE; record what the tests check at every step."""
    sc = load_scene("lips")
    sim = Simulation(sc)
    m, d = sim.model, sim.data
    body_ids = np.array([mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, p.name)
                         for p in sc.flesh_points])
    rest = sim.mocap_rest[sc.control_mocap_id].copy()
    shapes = sc.viseme_shapes
    rec = {"t": [], "pp": [], "aa": [], "n_lip": [], "pen_lip": [], "pen_all": [],
           "cig": [], "pure_err": []}
    snaps = {}
    targets = sorted(SAMPLE.items(), key=lambda kv: kv[1])
    while d.time < T_CIGARETTE + 1e-9:
        t = float(d.time)  # the inputs of this step are written at this time
        patches = sim.step()
        w = sc.visemes.weights(t)
        lip = _lip_lip(patches)
        rec["t"].append(t)
        rec["pp"].append(w[PP])
        rec["aa"].append(w[AA])
        rec["n_lip"].append(len(lip))
        rec["pen_lip"].append(max((p.max_penetration for p in lip), default=0.0))
        rec["pen_all"].append(max((p.max_penetration for p in patches), default=0.0))
        rec["cig"].append([p.side1[2] for p in patches if p.side2[0] == "obstacle"
                           and sim.obstacle_desc.names[p.side2[1]] == "cigarette"])
        if w[PP] == 1.0 and np.all(np.delete(w, [PP, VISEMES.index("sil")]) == 0.0):
            got = d.mocap_pos[sc.control_mocap_id]
            rec["pure_err"].append(float(np.abs(got - (rest + shapes["PP"])).max()))
        while targets and d.time >= targets[0][1]:
            name = targets.pop(0)[0]
            snap = {"t": float(d.time), "offsets": _offsets(sim, body_ids),
                    "patches": patches}
            if name in ("closed", "cigarette"):
                snap["overlap"] = {
                    "upper_in_lower": _deformed_overlap(sim.layer, "upper_lip", "lower_lip"),
                    "lower_in_upper": _deformed_overlap(sim.layer, "lower_lip", "upper_lip")}
            if name == "cigarette":
                cig = [p for p in patches if p.side2[0] == "obstacle"]
                parts = [sim.layer.graph.group_names[p.side1[2]] for p in cig]
                diffs = []
                for part, p in zip(parts, cig, strict=True):
                    # the lip's field around the patch, deformed vs undeformed (section 3.2)
                    lo, hi = p.points.min(axis=0) - 0.004, p.points.max(axis=0) + 0.004
                    ax = [np.linspace(lo[i], hi[i], 24) for i in range(3)]
                    g = np.stack(np.meshgrid(*ax, indexing="ij"), -1).reshape(-1, 3)
                    fu, gu = sim.layer.field(g, part=part, deformed=False)
                    fd, _ = sim.layer.field(g, part=part, deformed=True)
                    skin = np.abs(fu - sim.layer.c) < 0.25 * sim.layer.c  # near the skin
                    shift = np.abs(fd - fu)[skin] / np.linalg.norm(gu[skin], axis=1)
                    diffs.append(float(shift.max()))
                snap["cig_parts"] = parts
                snap["cig_field_drop"] = diffs
            snaps[name] = snap
    rec = {k: np.array(v, dtype=object if k == "cig" else float) for k, v in rec.items()}
    return sc, sim, rec, snaps


def test_pure_viseme_reproduces_the_declared_shape(run):
    sc, sim, rec, _ = run
    assert len(sc.control_mocap_id) == 14 and set(sc.viseme_shapes) >= {"PP", "aa", "O", "E"}
    err = rec["pure_err"]
    print(f"\npure PP steps: {len(err)}, max |mocap - (rest + PP)| = {err.max():.2e} m")
    assert len(err) > 50
    assert err.max() < 1e-12


def test_closed_mouth_forms_a_contact_without_interpenetration(run):
    _, _, rec, snaps = run
    closed = rec["pp"] >= HIGH
    assert closed.sum() > 100
    n_missing = int(np.sum(rec["n_lip"][closed] == 0))
    pen = rec["pen_lip"][closed].max()
    print(f"\nPP >= {HIGH}: {int(closed.sum())} steps, lip-lip patch missing at {n_missing}, "
          f"max penetration {pen * 1e3:.4f} mm (1 % of thickness = {MAX_PEN * 1e3:.3f} mm); "
          f"whole run {rec['pen_all'].max() * 1e3:.4f} mm")
    assert n_missing == 0
    assert pen < MAX_PEN
    assert rec["pen_all"].max() < MAX_PEN  # transients and the cigarette too
    ov = snaps["closed"]["overlap"]
    print(f"deformed fields at t = {snaps['closed']['t']:.3f} s: upper skin into lower "
          f"{ov['upper_in_lower'][0] * 1e6:+.2f} um ({ov['upper_in_lower'][1]} samples near), "
          f"lower into upper {ov['lower_in_upper'][0] * 1e6:+.2f} um")
    for depth, n_near in ov.values():
        assert n_near > 0
        assert depth < MAX_PEN


def test_open_mouth_has_no_lip_lip_contact(run):
    _, _, rec, _ = run
    open_ = rec["aa"] >= OPEN
    n = int(np.sum(rec["n_lip"][open_] > 0))
    print(f"\naa >= {OPEN}: {int(open_.sum())} steps, lip-lip patches at {n}")
    assert open_.sum() > 100
    assert n == 0


def test_cigarette_deforms_the_lips_and_displaces_the_flesh_points(run):
    _, _, rec, snaps = run
    cig = snaps["cigarette"]
    rest = snaps["rest"]
    print(f"\ncigarette patches on {cig['cig_parts']}; largest shift of the deformed skin "
          f"near them (m): {[round(v, 6) for v in cig['cig_field_drop']]}")
    print(f"flesh point offsets from control points: rest (t = {rest['t']:.2f} s) max "
          f"{rest['offsets'].max() * 1e3:.4f} mm; with the cigarette (t = {cig['t']:.2f} s) "
          f"max {cig['offsets'].max() * 1e3:.3f} mm, mean {cig['offsets'].mean() * 1e3:.3f} mm")
    assert sorted(cig["cig_parts"]) == ["lower_lip", "upper_lip"]
    for drop in cig["cig_field_drop"]:
        assert drop > 5e-5  # m: the deformed skin differs from the undeformed one near it
    assert rest["offsets"].max() < 1e-4  # gravcomp: at rest the lips sit on their control points
    assert cig["offsets"].max() > 1e-3  # the reaction forces push the middle points by > 1 mm
    assert cig["offsets"].max() > 20 * rest["offsets"].max()
    # no cigarette contact before it is keyed in
    before = rec["t"] < 2.1
    assert not any(len(c) for c in rec["cig"][before])
    for depth, _ in cig["overlap"].values():
        assert depth < MAX_PEN


def test_plain_mocap_keys_drive_the_same_scene():
    """lips_keys.csv (mocap channels) with the silent viseme track: the keyed closure at
    0.5-0.7 s touches, the keyed opening at 0.9-1.1 s does not."""
    sc = load_scene("lips")
    tracks = load_track_file(MODELS / "lips_keys.csv")
    assert "mocap/upper_3/z" in tracks and "mocap/cigarette/y" in tracks
    sc = dataclasses.replace(sc, tracks=tracks,
                             visemes=VisemeTrack.load(MODELS / "lips_silence.json"))
    sim = Simulation(sc)
    touch, pen, opened = [], 0.0, []
    while sim.data.time < 1.1:
        t = float(sim.data.time)
        lip = _lip_lip(sim.step())
        if 0.5 <= t <= 0.7:
            touch.append(bool(lip))
            pen = max([pen] + [p.max_penetration for p in lip])
        if 0.9 <= t <= 1.1:
            opened.append(bool(lip))
    z = sim.data.mocap_pos[sc.control_mocap_id[3], 2]
    print(f"\nplain keys: lip-lip patch at {sum(touch)}/{len(touch)} closed steps "
          f"(max penetration {pen * 1e3:.4f} mm), at {sum(opened)}/{len(opened)} open steps; "
          f"upper_3 z = {z * 1e3:.3f} mm")
    assert all(touch) and not any(opened)
    assert pen < MAX_PEN


FAST_RISE = 0.03  # s: a bilabial closure of a real lip-sync export rises this fast (brief)
FAST_LENS = 0.10 * THICKNESS  # the brief: the lens of a fast closure within 10 % of it
T_CLOSED = 0.25 + FAST_RISE  # the fast track reaches PP here and holds it to T_OPEN
LAG = 0.064  # s: the flesh points lag their control points by 2 zeta / omega (module doc)
T_OPEN = 0.5


def test_fast_closure_keeps_the_lens_thin_without_flicker(tmp_path):
    """Open (aa), then PP in 30 ms, held 0.22 s: the lens of the lip-lip contact stays within
    10 % of the lips' thickness, and once the lips have arrived (PP held, plus the flesh
    points' lag) the patch never drops out. (At the impact the lips rebound: the patch drops
    out for a few steps within 25 ms of the first touch.)"""
    import json

    keys = [(0.0, "sil"), (0.15, "aa"), (0.25, "aa"), (T_CLOSED, "PP"), (T_OPEN, "PP"),
            (T_OPEN + FAST_RISE, "aa")]
    (tmp_path / "fast.json").write_text(json.dumps(
        {"fps": 60, "keys": [{"time": t, "viseme": v, "weight": 1} for t, v in keys]}))
    sc = dataclasses.replace(load_scene("lips"),
                             visemes=VisemeTrack.load(tmp_path / "fast.json"))
    sim = Simulation(sc)
    t, on, lens = [], [], []
    while sim.data.time < T_OPEN:
        t.append(float(sim.data.time))
        lip = _lip_lip(sim.step())
        on.append(bool(lip))
        lens.append(max((p.max_penetration for p in lip), default=0.0))
    t, on, lens = np.array(t), np.array(on), np.array(lens)
    first = int(np.argmax(on))
    held = t >= T_CLOSED + LAG
    print(f"\nfast closure: first lip-lip patch at {t[first]:.3f} s (PP reached at {T_CLOSED} s);"
          f" patch at {on[first:].sum()}/{len(on) - first} steps after it, at "
          f"{on[held].sum()}/{held.sum()} once the lips arrived; largest lens "
          f"{lens.max() * 1e3:.4f} mm (bound {FAST_LENS * 1e3:.3f} mm)")
    assert on.any() and t[first] < T_CLOSED  # the lips meet during the rise
    assert held.sum() > 100 and on[held].all()  # no flicker while the closure is held
    assert lens.max() <= FAST_LENS

"""The bundled character (section 5.1): hand-belly contact with a bulge, a smooth shoulder
junction, jiggling flesh points that settle, a biceps whose local volume follows the elbow.

One headless run of the clip (up to 3.9 s) is shared by the tests (module fixture); the
skin is not drawn every frame (the CLI test's and test_polygonize's business): every
measure below queries the layer's field directly, but for the tracked skin's quality,
updated and measured every ``SKIN_EVERY`` frames of the run (issue 13).

The scene runs as shipped: its [contact] sampling is what `flesh run character` uses.
"""

import json
import subprocess
import sys

import mujoco  # noqa: E402
import numpy as np
import pytest

from flesh.scene import load_scene  # noqa: E402
from flesh.sim import Simulation  # noqa: E402
from flesh.skin_quality import MAX_MIDPOINT_DEVIATION, MAX_STRETCH, measure

T_END = 3.9           # s: motion stops at 3.5 s (last pose)
PRESS = (2.35, 2.85)  # s: the right hand held in the belly
SWING = (0.3, 1.6)    # s: bouncing and swinging
BELLY_E = 0.085       # m: the belly flesh point's thickness, the "thickness" of the 1 % bound
PEN_TOL = 0.01 * BELLY_E
SKIN_EVERY = 24       # frames between tracked-skin measures (one costs a skin update)


def _surface_on_rays(L, gi, origin, dirs, tmax, deformed):
    """Where the group's field crosses c going out along each ray (bisection), (n, 3)."""
    c = L.c
    lo = np.zeros(len(dirs))
    hi = np.full(len(dirs), tmax)
    for _ in range(40):
        mid = 0.5 * (lo + hi)
        v, _, _ = L.group_sums(origin + mid[:, None] * dirs, [gi], deformed=deformed)
        inside = v[:, 0] >= c
        lo = np.where(inside, mid, lo)
        hi = np.where(inside, hi, mid)
    return origin + (0.5 * (lo + hi))[:, None] * dirs


@pytest.fixture(scope="module")
def run():
    sc = load_scene("character")
    sim = Simulation(sc)
    sim._skins = lambda: {}  # no skin in this run (see the module docstring)
    L, m, d = sim.layer, sim.model, sim.data
    gn = L.graph.group_names
    gt, gh = gn.index("torso"), gn.index("hand_r")
    bid = {n: mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, n)
           for n in ("torso", "belly", "buttock_r", "buttock_l")}
    fp = {p.name: np.array(p.pos_local) for p in sc.flesh_points}
    ib = L.names.index("biceps")
    out = dict(t=[], lag=[], pen=[], skin_pen=[], bulge=[], biceps=[], biceps_target=[],
               skin=[])
    sk = sim.skins["torso"]
    E, rest = sk.rest_edges()
    out["rest_skin"] = measure(L, sk.part, sk.vertices, sk.faces, sk.skeleton, E, rest,
                               sk.sheet, sk.sheet_drop, sk.sheet_cut)  # as built, at rest
    while sim.data.time < T_END - 1e-9:
        r = sim.render_frame()
        t = r.time
        if sim.frame % SKIN_EVERY == 0:
            sk.update(L)
            out["skin"].append((t, measure(L, sk.part, sk.vertices, sk.faces, sk.skeleton, E,
                                           rest, sk.sheet, sk.sheet_drop, sk.sheet_cut)))
        R = d.xmat[bid["torso"]].reshape(3, 3)
        out["t"].append(t)
        out["lag"].append([float(np.linalg.norm(d.xpos[bid[n]] - (d.xpos[bid["torso"]]
                                                                   + R @ fp[n])))
                           for n in ("belly", "buttock_r", "buttock_l")])
        vol = sim.volumes.compute(L)
        out["biceps"].append(vol[ib])
        out["biceps_target"].append(sim.rest_volume[ib] * sim.free_tracks["biceps_flex"].sample(t))
        pats = [p for p in sim.patches if {p.side1[2], p.side2[2]} == {gt, gh}]
        out["pen"].append(max([p.max_penetration for p in pats], default=0.0))
        if not (PRESS[0] <= t <= PRESS[1]) or not pats:
            out["skin_pen"].append(np.nan)
            out["bulge"].append(np.nan)
            continue
        p = pats[0]
        xc = np.average(p.points, axis=0, weights=p.areas)
        nrm = p.normals.mean(axis=0)
        nrm /= np.linalg.norm(nrm)
        if p.side1[2] == gt:
            nrm = -nrm  # patch normals push side 1 away: now the belly's outward normal
        # deformed skins: grid of 1 mm around the contact; depth inside both deformed groups
        ax = np.linspace(-0.012, 0.012, 25)
        g = np.stack(np.meshgrid(ax, ax, ax, indexing="ij"), -1).reshape(-1, 3) + xc
        v, gr, _ = L.group_sums(g, [gt, gh], deformed=True)
        depth = (v - L.c) / np.maximum(np.linalg.norm(gr, axis=2), 1e-12)
        out["skin_pen"].append(float(max(0.0, np.max(np.min(depth, axis=1))) * 2.0))
        # bulge: rays from inside the belly through a cone around the contact normal
        o = xc - 0.08 * nrm
        u = np.cross(nrm, [0, 0, 1.0])
        u /= np.linalg.norm(u)
        w = np.cross(nrm, u)
        ang = np.deg2rad(np.linspace(2, 45, 30))
        phi = np.linspace(0, 2 * np.pi, 24, endpoint=False)
        A, P = np.meshgrid(ang, phi, indexing="ij")
        dirs = (np.cos(A)[..., None] * nrm + np.sin(A)[..., None]
                * (np.cos(P)[..., None] * u + np.sin(P)[..., None] * w)).reshape(-1, 3)
        s0 = _surface_on_rays(L, gt, o, dirs, 0.2, deformed=False)
        s1 = _surface_on_rays(L, gt, o, dirs, 0.2, deformed=True)
        out["bulge"].append(float(np.max(np.einsum("ij,ij->i", s1 - o, dirs)
                                         - np.einsum("ij,ij->i", s0 - o, dirs))))
    out = {k: np.array(v) if k not in ("skin", "rest_skin") else v for k, v in out.items()}
    out["sim"] = sim
    return out


def test_press_no_interpenetration_and_bulge(run):
    t = run["t"]
    press = (t >= PRESS[0]) & (t <= PRESS[1])
    contact = press & (run["pen"] > 0)
    print(f"\npress: contact in {contact.sum()}/{press.sum()} frames; max lens "
          f"penetration {run['pen'][press].max() * 1e3:.3f} mm, max deformed-skin overlap "
          f"{np.nanmax(run['skin_pen']) * 1e3:.3f} mm (bound {PEN_TOL * 1e3:.3f} mm); "
          f"bulge max {np.nanmax(run['bulge']) * 1e3:.2f} mm")
    big = run["pen"] > 0.5 * PEN_TOL
    print("frames with lens > 0.5 bound (t s, mm):",
          [(round(a, 3), round(b * 1e3, 3)) for a, b in zip(t[big], run["pen"][big], strict=True)])
    assert contact.sum() >= 0.3 * press.sum()       # the contact surface forms
    assert run["pen"].max() <= PEN_TOL               # whole run, hand_r-torso lens
    assert np.nanmax(run["skin_pen"]) <= PEN_TOL
    assert np.nanmax(run["bulge"]) > 0.5e-3           # the belly rises around the hand
    assert run["sim"].summary.warnings == 0


def test_shoulder_junction_smooth(run):
    sim = run["sim"]
    L = sim.layer
    m, d = sim.model, sim.data
    b = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "upper_arm_r")
    sh = d.xpos[b].copy()
    axis = d.xmat[b].reshape(3, 3)[:, 2]  # the arm runs along -z of its body
    # no gap: along the arm axis from mid upper arm into the chest, f >= c
    chest = d.xpos[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "torso")] + [0, 0, 0.14]
    path = np.concatenate([sh - np.outer(np.linspace(0.13, 0, 30), axis),
                           sh + np.outer(np.linspace(0, 1, 30), chest - sh)])
    f, _ = L.field(path, 0)
    # no crease: the normal along a surface path over the shoulder (plane through the
    # shoulder joint, from the top of the shoulder down the outside of the arm)
    ang = np.deg2rad(np.arange(-20, 120, 1.0))
    e_y = np.array([0, -1.0, 0])
    dirs = np.cos(ang)[:, None] * np.array([0, 0, 1.0]) + np.sin(ang)[:, None] * e_y
    o = sh + np.array([0, 0.02, 0])
    lo, hi = np.zeros(len(dirs)), np.full(len(dirs), 0.12)
    for _ in range(40):
        mid = 0.5 * (lo + hi)
        v, _ = L.field(o + mid[:, None] * dirs, 0)
        lo, hi = np.where(v >= L.c, mid, lo), np.where(v >= L.c, hi, mid)
    pts = o + (0.5 * (lo + hi))[:, None] * dirs
    _, g = L.field(pts, 0)
    n = -g / np.linalg.norm(g, axis=1, keepdims=True)
    turn = np.degrees(np.arccos(np.clip(np.einsum("ij,ij->i", n[1:], n[:-1]), -1, 1)))
    step = np.linalg.norm(np.diff(pts, axis=0), axis=1)
    # finite-difference gradient at the path points vs the returned gradient
    h = 1e-5
    fd = np.stack([(L.field(pts + h * ei, 0)[0] - L.field(pts - h * ei, 0)[0]) / (2 * h)
                   for ei in np.eye(3)], axis=1)
    fd_err = np.linalg.norm(fd - g, axis=1) / np.linalg.norm(g, axis=1)
    print(f"\nshoulder: min f along arm axis into torso {f.min():.3f} (c = {L.c}); max normal "
          f"turn {turn.max():.2f} deg over {step.max() * 1e3:.1f} mm steps; max FD gradient "
          f"rel. error {fd_err.max():.2e}")
    assert f.min() >= L.c
    assert step.max() < 0.01  # one connected path over the surface
    assert turn.max() < 10.0
    assert fd_err.max() < 1e-3


def test_flesh_points_lag_then_settle(run):
    t, lag = run["t"], run["lag"] * 1e3
    swing = (t >= SWING[0]) & (t <= SWING[1])
    end = t >= T_END - 0.15
    print("\nflesh point lag (mm) peak during swing / last 0.15 s: " + ", ".join(
        f"{n} {lag[swing, i].max():.2f} / {lag[end, i].max():.3f}"
        for i, n in enumerate(("belly", "buttock_r", "buttock_l"))))
    assert np.all(lag[swing].max(axis=0) > 1.0)        # they lag behind the bouncing torso
    assert np.all(lag[end].max(axis=0) < 0.25 * lag[swing].max(axis=0))
    assert np.all(lag[end].max(axis=0) < 1.0)          # settled within 1 mm


def test_biceps_tracks_target(run):
    t, v, v0 = run["t"], run["biceps"], run["biceps_target"]
    err = np.abs(v / v0 - 1)
    held = ((t >= 2.55) & (t <= 2.85)) | (t >= 3.75)
    ratio = v / run["sim"].rest_volume[run["sim"].layer.names.index("biceps")]
    print(f"\nbiceps volume / rest: max {ratio.max():.3f}; tracking error after settling "
          f"max {100 * err[held].max():.2f} %")
    assert ratio.max() > 1.45
    assert err[held].max() < 0.03


def test_cli_run(tmp_path):
    out = tmp_path / "s.json"
    r = subprocess.run([sys.executable, "-m", "flesh.cli", "run", "character", "--frames", "10",
                        "--summary", str(out), "--out", str(tmp_path / "c.rrd"),
                        "--no-progress"], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    s = json.loads(out.read_text())
    for k in ("scene", "frames", "steps", "max_penetration", "max_force", "warnings",
              "volume_drift", "real_time_factor", "frames_per_second"):
        assert k in s
    assert s["frames"] == 10 and s["warnings"] == 0 and s["scene"] == "character"


def test_tracked_skin_joins_no_groups_that_do_not_blend(run):
    """Issue 13: the default character's tracked skin tore into webs. Measured before the
    fix (`flesh run`, 11,732 vertices, one marching-cubes rest mesh of the whole body): 212
    triangles joined groups that do not blend (forearms and hands to the hips and thighs,
    the two thighs), and as the arms swung they stretched up to 126x their rest length (656
    mm long at frame 59), edge midpoints up to 55 thicknesses off the surface. Groups that
    touch at rest without blending get their own sheets (flesh.sheets): no triangle joins
    them, whatever the pose (the binding is fixed, the graph does not change here).
    """
    from flesh.polygonize import skin_part
    from flesh.sheets import bridge_faces

    sim = run["sim"]
    L = sim.layer
    sk = sim.skins["torso"]
    adj = L.graph.adjacency
    plain = skin_part(L, 0, sim.resolution)  # the old rest mesh, at the final pose
    old = bridge_faces(plain.faces, L.skel_group[L.territories(plain.vertices, 0)], adj).sum()
    new = bridge_faces(sk.faces, L.skel_group[sk.skeleton], adj).sum()
    print(f"\ntriangles joining groups that do not blend: plain mesh {old}, tracked skin {new} "
          f"({len(sk.vertices)} vertices, {sk.open_edges} open edges)")
    assert new == 0
    assert old > 0
    assert len(run["skin"]) >= 8 and all(q.bridges == 0 for _, q in run["skin"])


# The character's worst edge stretch over its default run with the upper arms blending with
# the torso (arm and chest one surface at rest, its crease spread over the flank as the arm
# lifts): 44x, edge midpoints 5.5 thicknesses off the surface. With the arms blending with
# the shoulders only (models/character.toml), marching-cubes slivers snapped away
# (flesh.sheets.snap) and junction vertices carried by dual quaternions (flesh.carry) it is
# well below a quarter of that (measured 3.3x, at the bent elbow's crease and the seam
# between the shoulders' sheet and the arm's; 2.4x with the tangential relaxation, flesh.relax;
# see the next tests).
STRETCH_BEFORE_SHOULDERS = 44.0


def _worst(run):
    qs = [q for _, q in run["skin"]]
    return max(q.max_stretch for q in qs), max(q.max_midpoint for q in qs)


def test_tracked_skin_shoulders_do_not_spread_a_crease(run):
    stretch, mid = _worst(run)
    for t, q in run["skin"]:
        print(f"t {t:.2f} s: stretch {q.max_stretch:.2f}x, midpoint {100 * q.max_midpoint:.1f} "
              f"%, centroid {100 * q.max_centroid:.1f} % of e")
    assert stretch < STRETCH_BEFORE_SHOULDERS / 4
    assert mid < 0.5  # within half a thickness (5.5 before; measured 0.16)


def test_tracked_skin_stretch_within_the_issue_bound(run):
    """The issue's stretch bound over the default run: no edge longer than 2.5x its rest
    length. Failing measurements before the tangential relaxation (flesh.relax): session 2,
    9.8k vertices: 3.3x (the right elbow's inner crease bent 1.85 rad, the shoulders' seam);
    session 3, rest mesh refined (12.1k vertices): 3.31x (3.32x every 2nd frame). With the
    relaxation: 2.41x over every 2nd frame of the same run."""
    stretch, _ = _worst(run)
    assert stretch <= MAX_STRETCH


def test_tracked_skin_midpoints_within_the_issue_bound_at_rest(run):
    """At rest every edge midpoint lies within 2 % of the thickness of its sheet's surface.
    Before the shoulders' sheet was cut from its own neighbourhood (flesh.sheets.
    cut_neighbourhoods) 34 edges did not, up to 6.9 %, all on the seams of the shoulders'
    sheet with the torso's and the arms' (their fields stepped apart by a whole arm's or the
    torso's field there); measured now 1.8 %, off the seams 1.5 %."""
    q = run["rest_skin"]
    print(f"\nat rest: midpoint {100 * q.max_midpoint:.2f} %, centroid "
          f"{100 * q.max_centroid:.2f} % of e, stretch {q.max_stretch:.3f}x")
    assert q.max_midpoint <= MAX_MIDPOINT_DEVIATION and q.bridges == 0


@pytest.mark.xfail(strict=True, reason="issue 13 Must-show not met for the character: edge "
                   "midpoints up to 9.8 % of the thickness off the surface in the run (within "
                   "1.8 % at rest), at the bent elbow's crease, whose fillet is too curved for "
                   "its edges, and up to 8.8 % on seams between sheets as the arms move")
def test_tracked_skin_midpoints_within_the_issue_bound(run):
    """The issue's midpoint bound over the default run: midpoints <= 2 % of e.

    Failing measurements (every 24th frame): session 2, 9.8k vertices: midpoints 16 % (7 % at
    rest: marching-cubes chords on the feet, shins and hands, and seams between sheets).
    Session 3, rest mesh refined (flesh.sheets.refine, 12.1k vertices): the chords are gone
    (992 -> 34 rest edges over 2 %, all 34 on seams), midpoints 16.4 % (24 % at 0.92 s
    between the measured frames, on the shoulders' seam), 6.9 % at rest on the seams.
    Session 4 (every 2nd frame): tangential relaxation (flesh.relax): 14.7 %; the shoulders'
    sheet cut from its own neighbourhood (flesh.sheets.cut_neighbourhoods): 1.8 % at rest,
    9.8 % in the run at the elbow's crease (edges stretched 2.4x across a fillet of ~30 mm
    radius lie ~L^2 / 8r off it), 8.8 % on the seams (2.8 s). Graded seams (the dropped
    groups' sums faded in over 4 rings of vertices) made the rest worse (7.3 %): the arms'
    field is steep where the torso's and the shoulders' sheets meet.
    Session 5, measured over every 2nd frame: 363 of 36,351 edges ever pass 2 % (at most
    196 at once, 2.2-2.9 s); off the seams they are curvature (the right elbow, the belly
    under the press, the shoulders), and splitting them (a prototype: deviating edges split
    at their midpoints projected onto their sheet, 4 rounds at 2.33 s) leaves only seam
    edges among the twelve worst. The 61 on seams do not converge (6.95 % after 4 rounds):
    between the shoulders' sheet, which keeps the torso's field in its other
    neighbourhoods, and the right arm's sheet, cut from it, the arm pressed against the
    chest raises the torso's surface beside it, and the seam's two ends lie on surfaces up
    to 19 % of e apart, which no split within either sheet closes. Keeping the forearms in
    the shoulders' sheet (they are dropped as the torso's conflict partners but never reach
    the shoulders at rest) changed nothing measurable.
    Session 6: only the shoulders' seams drift (at 2.5 s with the right arm -10.5 to +9.7 mm
    between the sheets at 14 of 55 seam vertices; the five other seams within 0.5 mm): the
    crease of the shoulders' S + max(T, A) slides onto the arm's sheet (S + A). Each frame's
    mesh refined afresh brings the edges off the seams within 1.5-3.0 %; vertices moved onto
    the union of the two sheets, fields cut by the bound group's partners, or a sheet chosen
    per vertex by the groups the sheets differ by leave the seams at 4.1-26 %
    (docs/skin-history.md).
    Session 7 (every 10th frame): the run's worst, 9.84 % at 2.33 s, is inside the right
    arm's sheet (forearm edges at the bent elbow, 2.41x); the shoulders' seam with the arm
    8.47 % at 1.17 s. 160 or 192 cells with a stronger relaxation: 6.57 % and 7.08 %, then on
    the shoulders' seams. A crease-free shoulders' sheet (weights harmonic between its
    seams): the shoulders-arms seams 3.01 % over the run, but 5.07 % already at rest at the
    armpits.
    Session 8: splits kept for the run, every split vertex placed each frame: 8.84 % (all
    on the shoulders' seams; the update 9.9 -> 24.5 ms); the arm's side of those seams
    graded (the torso's row scaled by w): seams 5.47 %, but the graded band 14.9 % at rest.
    Session 9 (every 10th frame unless said): a seam edge measured against either of its
    vertices' sheets, not its first vertex's: the seams 8.84 -> 7.95 %, 13 seam edges past
    2 % at 2.33 s, 10 of them a real gap (the arm's sheet beside the shoulders' seam is the
    shoulders' capsule without the torso, sunk 9.7 mm under the shoulders' sheet as the arm
    moves away: torso 0.281, shoulders 0.395, arm 0.105 there). The rest mesh refined where
    the scene's own track poses (servo targets every 0.1 s, a contact solve at each) put
    midpoints past 1.5 %, with 12 relaxation sweeps (every 2nd frame): the right arm 1.90 %,
    but the belly under the press 4.68 % and the seams 8.27 % (12,929 vertices, a 7.2 s
    build); 8 sweeps instead of 4 alone: 8.42 %, stretch 2.41 -> 2.15x, the update 10.1 ->
    11.3 ms median.
    """
    _, mid = _worst(run)
    assert mid <= MAX_MIDPOINT_DEVIATION


def test_tracked_skin_open_edges_lie_under_another_sheet(run):
    """The rest mesh keeps open edges where sheets of different fields meet (the armpits,
    the crotch: 170 at 128 cells). They show no hole: every vertex of an open edge lies
    inside another sheet's solid or on its surface (within 2 % of its thickness), here at
    the last pose of the run (deformations included)."""
    from flesh.sheets import restricted_field

    sim = run["sim"]
    L = sim.layer
    sk = sim.skins["torso"]
    sk.update(L)
    f = sk.faces
    e = np.sort(np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]]), axis=1)
    u, count = np.unique(e, axis=0, return_counts=True)
    bv = np.unique(u[count == 1])
    assert np.sum(count == 1) == sk.open_edges > 0 and count.max() == 2  # manifold
    x = sk.vertices[bv]
    depth = np.full(len(bv), -np.inf)  # (f - c) / |grad f| of the deepest other sheet, m
    for k, drop in enumerate(sk.sheet_drop):
        fv, g = restricted_field(L, sk.part, x, drop, sk.sheet_cut[k])
        d = (fv - L.c) / np.maximum(np.linalg.norm(g, axis=1), 1e-300)
        depth = np.where(sk.sheet[bv] != k, np.maximum(depth, d), depth)
    rel = depth / L.e[sk.skeleton[bv]]
    print(f"\n{sk.open_edges} open edges, {len(bv)} vertices: inside another sheet "
          f"{np.sum(rel > 0)}, least depth {100 * rel.min():.2f} % of the thickness")
    assert rel.min() >= -MAX_MIDPOINT_DEVIATION

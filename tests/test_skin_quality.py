"""Tracked skins judged by their triangles, not only their vertices (issue 13).

A hand that rests on its hip at rest, then the arm lifts: the plain marching-cubes rest mesh
joins hand and hip (groups that do not blend) with triangles, which stretch into a web as
the arm lifts while every vertex stays on the isosurface. The tracked skin gives each its own
sheet (flesh.sheets): no triangle joins them, no edge stretches past 2.5x its rest length and
every edge midpoint stays within 2 % of the thickness of its sheet's isosurface, over the
whole lift. Oracles: the blending graph (which pairs blend), the rest mesh (lengths), the
field itself (first-order distance |f - c| / |grad f|).
"""

from __future__ import annotations

import numpy as np
import pytest

from flesh.blending import build_graph
from flesh.field import Layer
from flesh.kernels import make_kernel
from flesh.polygonize import TrackedSkin, skin_part
from flesh.sheets import bridge_faces, edges
from flesh.skeletons import make_skeleton
from flesh.skin_quality import (
    MAX_MIDPOINT_DEVIATION,
    MAX_STRETCH,
    SkinQuality,
    deviation,
    measure,
)

SHOULDER = np.array([0.0, 0.22, 0.45])
RESOLUTION = 112
LIFT = np.linspace(0.0, 1.0, 6)  # rad, abduction of the arm about the shoulder's x axis


def _hand_on_hip():
    """Torso and hip (frame 0), arm and hand (frame 1, the shoulder): hand on hip at rest.

    Blending: torso - hip, torso - arm, arm - hand; the hand does not blend with the hip (nor
    the torso): they would collide.
    """
    def k(e):
        return make_kernel(e=e)

    sk = [make_skeleton("torso", "segment", [[0, 0, 0.02], [0, 0, 0.5]], k(0.1), frame=0),
          make_skeleton("hip", "point", [0, 0.12, 0.06], k(0.07), frame=0),
          make_skeleton("arm", "segment", [[0, 0, 0], [0, 0, -0.26]], k(0.04), frame=1),
          make_skeleton("hand", "point", [0, -0.035, -0.32], k(0.045), frame=1)]
    g = build_graph([s.name for s in sk], groups={s.name: [s.name] for s in sk},
                    blend=[("torso", "hip"), ("torso", "arm"), ("arm", "hand")])
    layer = Layer(sk, g)
    _pose(layer, 0.0)
    return layer


def _pose(layer, lift):
    c, s = np.cos(lift), np.sin(lift)
    R = np.array([[1, 0, 0], [0, c, -s], [0, s, c]])  # about x: the arm swings out to +y
    layer.set_frames(np.stack([np.zeros(3), SHOULDER]), np.stack([np.eye(3), R]))


@pytest.fixture(scope="module")
def lifted():
    layer = _hand_on_hip()
    plain = skin_part(layer, 0, RESOLUTION)
    plain_sk = layer.territories(plain.vertices, 0)
    skin = TrackedSkin(layer, 0, resolution=RESOLUTION)
    E, rest = skin.rest_edges()
    out = []
    for a in LIFT:
        _pose(layer, a)
        skin.update(layer)
        out.append(measure(layer, 0, skin.vertices, skin.faces, skin.skeleton, E, rest,
                           skin.sheet, skin.sheet_drop, skin.sheet_cut))
    return dict(layer=layer, plain=plain, plain_sk=plain_sk, skin=skin, q=out)


def test_measure_equals_the_numpy_oracle(lifted):
    """The compiled gather of midpoints and centroids by sheet gives the NumPy oracle's
    record bit for bit, at rest and lifted (the skin is in its last pose), and a NaN vertex
    shows (not finite) as the oracle shows it."""
    from oracles import skin_quality

    L, skin = lifted["layer"], lifted["skin"]
    E, rest = skin.rest_edges()
    args = (L, 0, skin.vertices, skin.faces, skin.skeleton, E, rest, skin.sheet,
            skin.sheet_drop, skin.sheet_cut)
    for lift in (0.0, LIFT[-1]):
        _pose(L, lift)
        skin.update(L)
        args = (L, 0, skin.vertices, *args[3:])
        q = measure(*args)
        assert (q.max_stretch, q.max_midpoint, q.max_centroid) == skin_quality(*args)
        assert len(np.unique(skin.sheet)) > 1  # the oracle's per-sheet split is exercised
    bad = skin.vertices.copy()
    bad[skin.faces[0, 1]] = np.nan
    q = measure(L, 0, bad, *args[3:])
    got = (q.max_stretch, q.max_midpoint, q.max_centroid)
    np.testing.assert_array_equal(got, skin_quality(L, 0, bad, *args[3:]))
    assert not np.isfinite(got).any()


def test_plain_rest_mesh_bridges_hand_and_hip(lifted):
    """The failure the sheets fix: the plain mesh joins the hand to the hip at rest."""
    L = lifted["layer"]
    bad = bridge_faces(lifted["plain"].faces, L.skel_group[lifted["plain_sk"]],
                       L.graph.adjacency)
    print(f"\nplain rest mesh: {bad.sum()} triangles join groups that do not blend")
    assert bad.sum() > 0


def test_no_web_as_the_arm_lifts(lifted):
    skin, qs = lifted["skin"], lifted["q"]
    for a, q in zip(LIFT, qs, strict=True):
        print(f"lift {a:.2f} rad: stretch {q.max_stretch:.2f}x, midpoint "
              f"{100 * q.max_midpoint:.2f} %, centroid {100 * q.max_centroid:.2f} % of e, "
              f"bridges {q.bridges}")
    assert skin.open_edges == 0
    assert all(q.bridges == 0 for q in qs)
    assert max(q.max_stretch for q in qs) <= MAX_STRETCH
    assert max(q.max_midpoint for q in qs) <= MAX_MIDPOINT_DEVIATION


def test_deviation_is_the_first_order_distance():
    """On a point skeleton's sphere (radius e) the first-order distance of a point at radius
    r is |F(r) - c| / |F'(r)| (the field is radial, F(e) = c), in thicknesses."""
    e = 0.1
    kern = make_kernel(e=e)
    layer = Layer([make_skeleton("p", "point", [0, 0, 0], kern)])
    r = np.array([0.9, 0.97, 1.0, 1.05]) * e
    pts = np.stack([r, np.zeros(4), np.zeros(4)], axis=1)
    F, dF = kern.value(r), kern.derivative(r)
    expect = np.abs(F - layer.c) / np.abs(dF) / e
    got = deviation(layer, 0, pts, np.full(4, e))
    assert np.allclose(got, expect, rtol=1e-12, atol=1e-15)
    assert got[2] == 0.0


def test_measure_stretch_and_bridges_against_hand_counts():
    """A rigidly moved sphere mesh has stretch 1; scaling it by 2 gives 2; and a triangle
    whose corners lie in groups that do not blend is counted once."""
    e = 0.1
    layer = Layer([make_skeleton("p", "point", [0, 0, 0], make_kernel(e=e))])
    m = skin_part(layer, 0, 24)
    E = edges(m.faces)
    rest = np.linalg.norm(m.vertices[E[:, 0]] - m.vertices[E[:, 1]], axis=1)
    sk = np.zeros(len(m.vertices), dtype=np.int64)
    q = measure(layer, 0, m.vertices, m.faces, sk, E, rest)
    assert q.max_stretch == pytest.approx(1.0, abs=1e-12) and q.bridges == 0
    q2 = measure(layer, 0, 2 * m.vertices, m.faces, sk, E, rest)
    assert q2.max_stretch == pytest.approx(2.0, rel=1e-12)
    faces = np.array([[0, 1, 2], [0, 1, 3]])
    adj = np.array([[False, True, False], [True, False, False], [False, False, False]])
    assert bridge_faces(faces, np.array([0, 1, 1, 2]), adj).tolist() == [False, True]
    assert SkinQuality(3.0, 0.0, 0.0, 0).degraded().keys() == {"max_stretch"}


def _closed(faces):
    """Every edge used by exactly two triangles, consistently oriented (each directed edge
    once)."""
    d = np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]])
    _, n_dir = np.unique(d, axis=0, return_counts=True)
    _, n_und = np.unique(np.sort(d, axis=1), axis=0, return_counts=True)
    return bool(np.all(n_dir == 1) and np.all(n_und == 2))


def test_subdivide_keeps_an_octahedron_closed():
    """Splitting one edge, two edges of a face, or every edge keeps a closed, consistently
    wound mesh: T + 2 triangles for one edge (its two faces halve), 4 T for all, and Euler's
    V - E + T = 2 each time (oracle: a closed genus-0 surface)."""
    from flesh.sheets import _subdivide

    v = np.array([[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1]], float)
    hull = [[0, 2, 4], [2, 1, 4], [1, 3, 4], [3, 0, 4], [2, 0, 5], [1, 2, 5], [3, 1, 5],
            [0, 3, 5]]
    f = np.array(hull, dtype=np.int64)
    assert _closed(f)
    E = edges(f)
    for chosen in ([0], [0, 1], list(range(len(E)))):
        sel = E[chosen]
        stride = len(v) + len(sel)
        out = _subdivide(f, sel[:, 0] * stride + sel[:, 1], len(v), stride)
        nv = len(v) + len(sel)
        assert _closed(out) and out.max() == nv - 1
        assert nv - len(edges(out)) + len(out) == 2
        if len(chosen) == 1:
            assert len(out) == len(f) + 2
        if len(chosen) == len(E):
            assert len(out) == 4 * len(f)


@pytest.fixture(scope="module")
def coarse_sphere():
    """A point skeleton's sphere (radius e) skinned at a resolution too coarse for its
    curvature, without and with the rest refinement."""
    e = 0.05
    layer = Layer([make_skeleton("p", "point", [0, 0, 0], make_kernel(e=e))])
    plain = TrackedSkin(layer, 0, resolution=12, refine=0.0)
    fine = TrackedSkin(layer, 0, resolution=12)
    return layer, e, plain, fine


def _worst_midpoint(layer, skin):
    E, _ = skin.rest_edges()
    m = 0.5 * (skin.vertices[E[:, 0]] + skin.vertices[E[:, 1]])
    return float(deviation(layer, 0, m, layer.e[skin.skeleton[E[:, 0]]]).max())


def test_refined_rest_mesh_midpoints_on_the_sphere(coarse_sphere):
    """Marching cubes' chords at 12 cells lie several percent of the radius inside the
    sphere; the refined rest mesh's midpoints lie within REFINE of it, the mesh stays closed
    and consistently wound, and its volume comes closer to 4/3 pi e^3 (chords cut less)."""
    from flesh.sheets import REFINE

    layer, e, plain, fine = coarse_sphere
    before, after = _worst_midpoint(layer, plain), _worst_midpoint(layer, fine)
    exact = 4 / 3 * np.pi * e**3
    vol = [abs(s.mesh().volume / exact - 1) for s in (plain, fine)]
    print(f"\nsphere at 12 cells: {len(plain.vertices)} -> {len(fine.vertices)} vertices, "
          f"midpoints {100 * before:.2f} -> {100 * after:.2f} % of e, volume error "
          f"{100 * vol[0]:.2f} -> {100 * vol[1]:.2f} %")
    assert before > MAX_MIDPOINT_DEVIATION  # the failure the refinement fixes
    assert after <= REFINE
    assert _closed(fine.faces) and fine.open_edges == 0
    assert vol[1] < vol[0]
    # every vertex on the surface: |x| = e (the sphere's own oracle)
    assert np.allclose(np.linalg.norm(fine.vertices, axis=1), e, rtol=1e-6)


def test_variant_field_is_the_blended_max_without_the_dropped_groups():
    """The compiled variant field (section 5.1's max over closed neighbourhoods, some groups'
    sums removed) against its NumPy definition on sparse random sums, ties included."""
    from flesh.sheets import variant_field

    rng = np.random.default_rng(7)
    sums = rng.random((4000, 9)) * (rng.random((4000, 9)) < 0.3)
    sums[::50] = 0.0  # no group at all: 0 from the first neighbourhood
    sums[1::50, :2] = 0.25  # two groups tied
    adj = (rng.random((9, 9)) < 0.3).astype(float)
    adj = np.maximum(adj, adj.T)
    np.fill_diagonal(adj, 1.0)
    for drop in (np.zeros(9, dtype=bool), rng.random(9) < 0.4):
        blended = np.where(drop[None, :], 0.0, sums) @ adj
        want_a = np.argmax(blended, axis=1)
        val, arg = variant_field(sums, adj, drop)
        assert np.array_equal(arg, want_a)
        assert np.abs(val - blended[np.arange(len(sums)), want_a]).max() <= 1e-15


def _elbow():
    """Upper arm (frame 0) and forearm (frame 1) blending at an elbow at the origin."""
    sk = [make_skeleton("upper", "segment", [[0, 0, 0.27], [0, 0, 0]], make_kernel(e=0.045),
                        frame=0),
          make_skeleton("fore", "segment", [[0, 0, 0], [0, 0, -0.24]], make_kernel(e=0.04),
                        frame=1)]
    g = build_graph(["upper", "fore"], groups={"upper": ["upper"], "fore": ["fore"]},
                    blend=[("upper", "fore")])
    layer = Layer(sk, g)
    _bend(layer, 0.0)
    return layer


def _bend(layer, a):
    c, s = np.cos(a), np.sin(a)
    R = np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])  # about y: the forearm swings to +x
    layer.set_frames(np.zeros((2, 3)), np.stack([np.eye(3), R]))


def test_relaxation_spreads_the_elbow_crease():
    """A plain elbow (one sheet, marching cubes' unsnapped short edges kept) bent 1.85 rad:
    the blend's fillet in the crease stretches the projected edges; the tangential relaxation
    (flesh.relax) brings the worst stretch down (measured 4.42x -> 2.81x at 64 cells), no
    edge is stretched more than without it (short edges are not pulled apart by their long
    neighbours: weights 1 / L^2), every vertex stays on the surface, and the skin is stateless
    (straight again, it is the rest mesh)."""
    layer = _elbow()
    plain = TrackedSkin(layer, 0, resolution=64, relax_from=0.0)
    relaxed = TrackedSkin(layer, 0, resolution=64)
    E, rest = relaxed.rest_edges()
    x_rest = relaxed.vertices.copy()
    worst = {}
    for a in (0.9, 1.4, 1.85):
        _bend(layer, a)
        for name, sk in (("plain", plain), ("relaxed", relaxed)):
            sk.update(layer)
            st = np.linalg.norm(sk.vertices[E[:, 0]] - sk.vertices[E[:, 1]], axis=1) / rest
            worst[name] = max(worst.get(name, 0.0), st.max())
        assert relaxed.residual < 1e-6 * 0.04
    print(f"\nelbow at 64 cells, bent up to 1.85 rad: worst stretch {worst['plain']:.2f}x -> "
          f"{worst['relaxed']:.2f}x; shortest rest edge {1000 * rest.min():.2f} mm")
    assert worst["plain"] > MAX_STRETCH  # the failure the relaxation is for
    assert worst["relaxed"] < 0.7 * worst["plain"]
    _bend(layer, 0.0)
    relaxed.update(layer)
    assert np.abs(relaxed.vertices - x_rest).max() < 1e-9


def test_cut_sheet_field_is_the_larger_of_the_two_blends():
    """A chain torso - shoulders - arm whose ends touch without blending (a conflict pair):
    the shoulders' sheet keeps all three, and without its own neighbourhood (which sums them
    all) its field is S + max(T, A), section 5.1's blend of each side; a sheet that drops
    the arm keeps every neighbourhood (nothing it keeps conflicts). Oracle: the sums."""
    from flesh.sheets import cut_neighbourhoods, sheet_adjacency, variant_field

    T, S, A = 0, 1, 2
    adj = np.array([[1, 1, 0], [1, 1, 1], [0, 1, 1]], dtype=float)
    conflict = np.zeros((3, 3), dtype=bool)
    conflict[T, A] = conflict[A, T] = True
    keep_all = np.zeros(3, dtype=bool)
    cut = cut_neighbourhoods(conflict, adj, keep_all)
    assert cut.tolist() == [False, True, False]
    no_arm = np.array([False, False, True])
    assert not cut_neighbourhoods(conflict, adj, no_arm).any()
    sums = np.random.default_rng(3).random((500, 3))
    val, _ = variant_field(sums, sheet_adjacency(adj, cut), keep_all)
    want = sums[:, S] + np.maximum(sums[:, T], sums[:, A])
    assert np.abs(val - want).max() <= 1e-15
    # where the arm's sum vanishes the cut sheet's field is the arm-less sheet's: no step
    sums[:, A] = 0.0
    val, _ = variant_field(sums, sheet_adjacency(adj, cut), keep_all)
    without, _ = variant_field(sums, adj, no_arm)
    assert np.abs(val - without).max() <= 1e-15


def test_a_warning_never_reads_as_the_bound_it_passes():
    """Just past the 2 % bound the message shows two decimals ("2.03 %"), never "2.0 %"."""
    past = SkinQuality(max_midpoint=MAX_MIDPOINT_DEVIATION * 1.015).degraded()["max_midpoint"]
    assert "2.03 %" in past
    assert "9.8 %" in SkinQuality(max_midpoint=0.098).degraded()["max_midpoint"]
    assert SkinQuality(max_midpoint=MAX_MIDPOINT_DEVIATION).degraded() == {}

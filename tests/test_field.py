"""The implicit layer: gradients, analytic shapes, rigid motions, blending graph, bad input."""

import numpy as np
import pytest

from flesh.blending import build_graph
from flesh.errors import SpecError
from flesh.field import Layer
from flesh.kernels import make_kernel
from flesh.skeletons import make_skeleton

FD_H = 1e-7  # central differences on fields of O(1) with gradients O(10): error ~1e-9 rel


def fd_gradient(layer, P, part=None):
    g = np.zeros_like(P)
    for a in range(3):
        d = np.zeros(3)
        d[a] = FD_H
        g[:, a] = (layer.field(P + d, part)[0] - layer.field(P - d, part)[0]) / (2 * FD_H)
    return g


def one_of_each(family):
    k = make_kernel(family, c=0.5, e=0.1, R=0.3)
    return {
        "point": make_skeleton("p", "point", [[0.0, 0.0, 0.0]], k),
        "segment": make_skeleton("s", "segment", [[0, 0, 0], [0.4, 0.1, 0]], k),
        "tapered": make_skeleton("t", "segment", [[0, 0, 0], [0.4, 0.1, 0]], k, radii=[0.1, 0.05]),
        "curve": make_skeleton("c", "curve", [[0, 0, 0], [0.2, 0.1, 0], [0.4, 0.0, 0.05]], k,
                               radii=[0.1, 0.08, 0.06]),
        "smooth-curve": make_skeleton("sc", "curve", [[0, 0, 0], [0.2, 0.1, 0], [0.4, 0.0, 0.1],
                                                      [0.6, 0.05, 0.1]], k, smooth=True),
        "triangle": make_skeleton("tr", "triangle", [[0, 0, 0], [0.3, 0, 0], [0.1, 0.25, 0.05]], k),
    }


def sample_points(rng, skel, n):
    """Random points around a skeleton, many near the support edge and near the surface."""
    centre = skel.points_local.mean(axis=0)
    span = np.ptp(skel.points_local, axis=0).max() / 2 + skel.kernel.R
    P = centre + rng.uniform(-span, span, (n, 3))
    return P


@pytest.mark.parametrize("family", ["poly", "wyvill"])
@pytest.mark.parametrize("kind", list(one_of_each("poly")))
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_gradient_matches_finite_differences(family, kind, seed):
    rng = np.random.default_rng(seed)
    skel = one_of_each(family)[kind]
    layer = Layer([skel])
    P = sample_points(rng, skel, 4000)
    f, g = layer.field(P)
    # keep points in the support, away from the skeleton itself (distance kink, measure zero)
    # and from its edge by more than the FD step
    keep = (f > 1e-6) & (np.linalg.norm(g, axis=1) > 1e-3)
    P, g = P[keep][:300], g[keep][:300]
    assert len(P) > 100
    fd = fd_gradient(layer, P)
    err = np.linalg.norm(fd - g, axis=1) / np.linalg.norm(g, axis=1)
    assert np.max(err) <= 1e-5, f"{kind}: max rel error {np.max(err):.2e}"


@pytest.mark.parametrize("family", ["poly", "wyvill"])
def test_gradient_near_the_support_edge(family):
    skel = one_of_each(family)["segment"]
    layer = Layer([skel])
    rng = np.random.default_rng(3)
    # points whose distance to the capsule axis is just inside R
    t = rng.uniform(0, 1, 200)
    axis = skel.points_local[0] + t[:, None] * (skel.points_local[1] - skel.points_local[0])
    u = rng.normal(size=(200, 3))
    d = skel.points_local[1] - skel.points_local[0]
    u -= (u @ d)[:, None] * d / (d @ d)
    u /= np.linalg.norm(u, axis=1)[:, None]
    P = axis + u * (skel.kernel.R * (1 - rng.uniform(1e-3, 3e-2, 200)))[:, None]
    f, g = layer.field(P)
    assert np.all(f > 0)
    fd = fd_gradient(layer, P)
    err = np.linalg.norm(fd - g, axis=1) / np.linalg.norm(g, axis=1)
    assert np.max(err) <= 1e-5


@pytest.mark.parametrize("family", ["poly", "wyvill"])
def test_isolated_point_isosurface_at_thickness_with_stiffness_k(family):
    e = 0.12
    kern = make_kernel(family, c=0.6, e=e, R=0.4)
    layer = Layer([make_skeleton("p", "point", [[0.3, -0.2, 0.1]], kern)])
    centre = np.array([0.3, -0.2, 0.1])
    rng = np.random.default_rng(0)
    dirs = rng.normal(size=(64, 3))
    dirs /= np.linalg.norm(dirs, axis=1)[:, None]
    lo, hi = np.zeros(64), np.full(64, kern.R * 0.999)
    for _ in range(60):  # bisection along rays: 0.4 / 2^60 << 1e-9
        mid = (lo + hi) / 2
        inside = layer.field(centre + dirs * mid[:, None])[0] >= kern.c
        lo, hi = np.where(inside, mid, lo), np.where(inside, hi, mid)
    assert np.max(np.abs(lo - e)) <= 1e-9
    _, g = layer.field(centre + dirs * e)
    assert np.allclose(np.linalg.norm(g, axis=1), kern.k, rtol=1e-12)
    # outward normal -grad f / |grad f| points along the ray
    assert np.allclose(-g / np.linalg.norm(g, axis=1)[:, None], dirs, atol=1e-12)


def test_uniform_segment_is_an_exact_capsule():
    kern = make_kernel("poly", c=0.5, e=0.1, R=0.3)
    A, B = np.array([0.0, 0, 0]), np.array([0.5, 0.2, -0.1])
    layer = Layer([make_skeleton("s", "segment", [A, B], kern)])
    rng = np.random.default_rng(1)
    t = rng.uniform(-0.3, 1.3, 500)
    u = rng.normal(size=(500, 3))
    P = A + t[:, None] * (B - A) + u
    f, _ = layer.field(P)
    tc = np.clip(((P - A) @ (B - A)) / ((B - A) @ (B - A)), 0, 1)
    dist = np.linalg.norm(P - (A + tc[:, None] * (B - A)), axis=1)
    assert np.allclose(f, kern.value(dist), atol=1e-13)


def test_tapered_segment_surface_is_the_round_cone():
    kern = make_kernel("poly", c=0.5, e=0.1, R=0.3)
    layer = Layer([make_skeleton("t", "segment", [[0, 0, 0], [0.5, 0, 0]], kern,
                                 radii=[0.1, 0.04])])
    # tangent points of the side line on both end spheres, and the two end caps
    sin = (0.1 - 0.04) / 0.5
    n = np.array([sin, 0.0, np.sqrt(1 - sin**2)])  # outward normal of the side line
    side = [0.1 * n, np.array([0.5, 0, 0]) + 0.04 * n]
    mid = (side[0] + side[1]) / 2
    for P in side + [mid, np.array([-0.1, 0, 0]), np.array([0.54, 0, 0])]:
        assert layer.field(P[None])[0][0] == pytest.approx(0.5, abs=1e-12)
    # and the stiffness is k all along it
    assert np.linalg.norm(layer.field(mid[None])[1]) == pytest.approx(kern.k, rel=1e-12)


def rotation(rng):
    q = rng.normal(size=4)
    q /= np.linalg.norm(q)
    w, x, y, z = q
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                     [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                     [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_rigid_motion_moves_the_field_with_the_skeletons(seed):
    rng = np.random.default_rng(seed)
    skels = []
    for i, (kind, s) in enumerate(one_of_each("poly").items()):
        skels.append(make_skeleton(f"{kind}", s.kind, s.points_local + [0.3 * i, 0, 0], s.kernel,
                                   radii=s.radii if s.kind in ("segment", "curve") else None,
                                   frame=i, smooth=s.smooth))
    layer = Layer(skels)
    P_local = rng.uniform(-0.3, 2.0, (2000, 3))
    f0, g0 = layer.field(P_local)
    Rm, t = rotation(rng), rng.normal(size=3)
    layer.set_frames(np.tile(t, (layer.n_frames, 1)), np.tile(Rm, (layer.n_frames, 1, 1)))
    f1, g1 = layer.field(P_local @ Rm.T + t)
    assert np.max(np.abs(f1 - f0)) <= 1e-12
    assert np.max(np.abs(g1 - g0 @ Rm.T)) <= 1e-12 * max(1.0, np.abs(g0).max())


def arm_body_hand(hand_pos):
    k = make_kernel("poly", c=0.5, e=0.1, R=0.25)
    skels = [
        make_skeleton("torso", "segment", [[0, 0, 0], [0, 0, 0.6]], k, radii=[0.15, 0.15]),
        make_skeleton("upper_arm", "segment", [[0.12, 0, 0.5], [0.5, 0, 0.5]], k),
        make_skeleton("hand", "point", [hand_pos], k),
    ]
    groups = {"body": ["torso"], "arm": ["upper_arm"], "hand": ["hand"]}
    graph = build_graph([s.name for s in skels], groups, blend=[("body", "arm")])
    return Layer(skels, graph), skels


def test_blending_graph_arm_body_hand():
    layer, _ = arm_body_hand([0.2, 0, 0.25])  # the hand touches the torso
    names = sorted(p.name for p in layer.parts)
    assert len(layer.parts) == 2 and names == ["body", "hand"]
    body = layer.part("arm")  # the arm's part is the body's
    assert body.name == "body"
    assert ("hand" in layer.graph.group_names)
    pairs = layer.graph.contact_pairs()
    gi = {n: i for i, n in enumerate(layer.graph.group_names)}
    assert (min(gi["body"], gi["hand"]), max(gi["body"], gi["hand"])) in pairs
    assert all(gi["arm"] not in pr or gi["hand"] in pr for pr in pairs)
    # the body part's field is untouched by the hand's skeleton: compare with a layer whose
    # hand is far away
    far, _ = arm_body_hand([5.0, 5.0, 5.0])
    rng = np.random.default_rng(0)
    P = rng.uniform([-0.3, -0.3, -0.2], [0.7, 0.3, 0.8], (5000, 3))
    fb, gb = layer.field(P, "body")
    fb2, gb2 = far.field(P, "body")
    assert np.array_equal(fb, fb2) and np.array_equal(gb, gb2)
    fh = layer.field(P, "hand")[0]
    assert np.any(fh > 0) and np.any(fb[fh > 0] > 0)  # they overlap in space, yet do not blend


def test_arm_and_body_blend_into_one_smooth_surface():
    layer, skels = arm_body_hand([5.0, 5.0, 5.0])
    # at the shoulder the blended field is the sum of torso and arm contributions, and the
    # gradient is continuous: finite differences agree with the analytic gradient
    rng = np.random.default_rng(1)
    P = np.array([0.18, 0, 0.5]) + rng.uniform(-0.08, 0.08, (300, 3))
    f, g = layer.field(P, "body")
    s = layer.skeleton_fields(P, [0, 1])[0].sum(axis=1)
    assert np.allclose(f, s, atol=1e-14)
    fd = fd_gradient(layer, P, "body")
    assert np.max(np.linalg.norm(fd - g, axis=1) / np.linalg.norm(g, axis=1)) < 1e-5
    # the junction is filled: along the arm from inside the torso outward, no gap (f >= c)
    x = np.linspace(0.0, 0.5, 200)
    line = np.stack([x, np.zeros_like(x), np.full_like(x, 0.5)], axis=1)
    assert np.all(layer.field(line, "body")[0] >= layer.c)


def test_predominant_group_blending_with_three_groups():
    """max over closed neighbourhoods (section 5.1), checked against a direct computation."""
    k = make_kernel("poly", c=0.5, e=0.1, R=0.3)
    skels = [make_skeleton(n, "point", [p], k) for n, p in
             [("a", [0, 0, 0]), ("b", [0.2, 0, 0]), ("c", [0.4, 0, 0])]]
    graph = build_graph(["a", "b", "c"], {"A": ["a"], "B": ["b"], "C": ["c"]},
                        blend=[("A", "B"), ("B", "C")])
    layer = Layer(skels, graph)
    assert len(layer.parts) == 1
    assert layer.graph.contact_pairs() == [(0, 2)]  # A and C collide, though one part
    P = np.random.default_rng(2).uniform(-0.3, 0.7, (3000, 3))
    f, _ = layer.field(P)
    s = layer.skeleton_fields(P, [0, 1, 2])[0]
    expect = np.max(np.stack([s[:, 0] + s[:, 1], s.sum(axis=1), s[:, 1] + s[:, 2]]), axis=0)
    assert np.allclose(f, expect, atol=1e-14)


def test_territories_pick_the_dominant_skeleton():
    k = make_kernel("poly", c=0.5, e=0.1, R=0.3)
    layer = Layer([make_skeleton("a", "point", [[0, 0, 0]], k),
                   make_skeleton("b", "point", [[0.3, 0, 0]], k)])
    P = np.random.default_rng(4).uniform(-0.3, 0.6, (2000, 3))
    dom = layer.territories(P)
    s = layer.skeleton_fields(P, [0, 1])[0]
    expect = np.where(s.max(axis=1) > 0, np.argmax(s, axis=1), -1)
    assert np.array_equal(dom, expect)


def test_culling_grid_matches_dense_evaluation():
    rng = np.random.default_rng(5)
    k = make_kernel("poly", c=0.5, e=0.05, R=0.12)
    centres = rng.uniform(-1, 1, (150, 3))
    layer = Layer([make_skeleton(f"p{i}", "point", [c], k) for i, c in enumerate(centres)])
    P = rng.uniform(-1.2, 1.2, (5000, 3))
    f, g = layer.field(P)
    d = np.linalg.norm(P[:, None] - centres[None], axis=2)
    assert np.allclose(f, k.value(d).sum(axis=1), atol=1e-13)


@pytest.mark.parametrize(
    "call, words",
    [
        (lambda L: L.field(np.zeros((4, 2))), ["(M, 3)", "(4, 2)"]),
        (lambda L: L.field(np.array([[0.0, np.nan, 0.0]])), ["finite", "row 0", "nan"]),
        (lambda L: L.set_frames(np.zeros((2, 3)), np.zeros((2, 3, 3))), ["(1, 3)", "(2, 3)"]),
        (lambda L: L.part("elbow"), ["elbow", "parts"]),
    ],
)
def test_bad_queries_raise_clear_errors(call, words):
    k = make_kernel("poly", c=0.5, e=0.1, R=0.3)
    layer = Layer([make_skeleton("p", "point", [[0, 0, 0]], k)])
    with pytest.raises(SpecError) as err:
        call(layer)
    for w in words:
        assert w in str(err.value)


def test_bad_specs_raise_clear_errors():
    k = make_kernel("poly", c=0.5, e=0.1, R=0.3)
    with pytest.raises(SpecError, match=r"'lip'.*\(2, 3\).*\(3, 3\)"):
        make_skeleton("lip", "segment", np.zeros((3, 3)), k)
    with pytest.raises(SpecError, match=r"'x'.*finite"):
        make_skeleton("x", "point", [[0, np.inf, 0]], k)
    with pytest.raises(SpecError, match=r"'cone'.*radius difference"):
        make_skeleton("cone", "segment", [[0, 0, 0], [0.01, 0, 0]], k, radii=[0.1, 0.02])
    with pytest.raises(SpecError, match=r"'blob'.*kind"):
        make_skeleton("blob", "sphere", [[0, 0, 0]], k)
    with pytest.raises(SpecError, match=r"unknown skeleton 'elbow'"):
        build_graph(["a", "b"], {"arm": ["a", "elbow"]})
    with pytest.raises(SpecError, match=r"unknown group 'leg'"):
        build_graph(["a", "b"], None, blend=[("all", "leg")])
    k2 = make_kernel("poly", c=0.7, e=0.1, R=0.3)
    with pytest.raises(SpecError, match=r"isovalue"):
        Layer([make_skeleton("a", "point", [[0, 0, 0]], k),
               make_skeleton("b", "point", [[0, 0, 0]], k2)])


def test_support_bounds_follow_a_new_blending_graph():
    """``group_bounds`` / ``part_bounds`` after ``set_graph`` (a fusion renumbers the groups
    after the merged one, section 6) are those of a layer built with the new graph, not the
    boxes cached for the old groups' skeletons."""
    k = make_kernel("poly", c=0.5, e=0.05)
    sk = [make_skeleton(f"p{i}", "point", [0.3 * i, 0.0, 0.0], k) for i in range(4)]
    names = [s.name for s in sk]
    graph = build_graph(names, groups={n: [n] for n in names})  # four groups, four parts
    L = Layer(sk, graph)
    for g in range(graph.n_groups):
        L.group_bounds(g)
    for p in range(len(L.parts)):
        L.part_bounds(p)
    merged = graph.merge(0, 2)  # groups p0 + p2, p1, p3: indices after 2 move down
    L.set_graph(merged)
    fresh = Layer(sk, merged)
    for g in range(merged.n_groups):
        np.testing.assert_array_equal(np.stack(L.group_bounds(g)), np.stack(fresh.group_bounds(g)))
    for p in range(len(fresh.parts)):
        np.testing.assert_array_equal(np.stack(L.part_bounds(p)), np.stack(fresh.part_bounds(p)))


@pytest.mark.parametrize("fast", [False, True])
def test_culling_grid_kept_while_each_primitive_stays_within_its_margin(fast):
    """The culling grid is rebuilt only when a primitive has moved (or its eps grown) past
    its own margin, and moving primitives' margins follow their speeds: a layer whose frames
    move at very different speeds gives, at every update, the field and gradient of a layer
    built afresh at that pose (whose grid is new) bit for bit, while rebuilding far less
    often than it updates; the still frame's primitives keep the base margin. Where a frame
    moves too fast for its supports (``fast``: 60 mm a step against a 120 mm reach, as
    particles do), every margin stays the base one."""
    from flesh.field import GRID_MARGIN_REL

    rng = np.random.default_rng(11)
    k = make_kernel("poly", c=0.5, e=0.05, R=0.12)
    centres = rng.uniform(-0.5, 0.5, (40, 3))
    sk = [make_skeleton(f"p{i}", "point" if i % 3 else "segment",
                        [c] if i % 3 else [c, c + [0.05, 0.0, 0.02]], k, frame=i % 4)
          for i, c in enumerate(centres)]
    layer = Layer(sk, n_frames=4)
    # m per update: still, slow, faster, fastest
    speed = np.array([0.0, 0.0005, 0.002, 0.06 if fast else 0.004])
    builds, P = 0, rng.uniform(-0.7, 0.7, (3000, 3))
    for step in range(1, 41):
        pos = speed[:, None] * step * np.array([1.0, 0.5, -0.3])
        before = layer.grid
        layer.set_frames(pos, np.tile(np.eye(3), (4, 1, 1)))
        builds += layer.grid is not before
        eps = 0.0002 * step * (np.arange(40) % 2)  # some supports grow
        before = layer.grid
        layer.set_eps(eps)
        builds += layer.grid is not before
        fresh = Layer(sk, n_frames=4)
        fresh.set_frames(pos, np.tile(np.eye(3), (4, 1, 1)))
        fresh.set_eps(eps)
        f, g = layer.field(P)
        f0, g0 = fresh.field(P)
        np.testing.assert_array_equal(f, f0)
        np.testing.assert_array_equal(g, g0)
    width = float(np.median(layer.R - layer.e))
    margin = layer._grid_margin
    still = np.asarray([s.frame == 0 for s in sk])[layer.prim_skel]
    assert np.all(margin[still] == GRID_MARGIN_REL * width)
    if fast:
        assert np.all(margin == GRID_MARGIN_REL * width)
    else:
        assert margin[~still].max() > 2 * GRID_MARGIN_REL * width
        assert builds < 40, builds  # 80 updates; a fixed margin: every second one or more


def test_grid_drift_is_numpys_move_plus_growth():
    """The culling grid's compiled drift test (what decides a rebuild) equals the NumPy
    expression it replaced, bit for bit: each primitive's largest point move since the
    build plus its skeleton's eps growth, and True exactly when all lie within margins."""
    from flesh.field import _grid_drift

    rng = np.random.default_rng(3)
    for _ in range(50):
        prims = rng.normal(size=(40, 16)) * rng.uniform(0.01, 2.0)
        grid_pts = np.ascontiguousarray(prims[:, 1:10] + rng.normal(size=(40, 9)) * 1e-3)
        eps, skel = rng.normal(size=6) * 0.01, rng.integers(0, 6, size=40)
        grid_eps = eps + rng.normal(size=6) * 1e-3
        ref = (np.sqrt(((prims[:, 1:10] - grid_pts) ** 2).reshape(-1, 3, 3).sum(2)).max(axis=1)
               + np.maximum(eps - grid_eps, 0.0)[skel])
        margin = np.full(40, np.quantile(ref, rng.choice([0.5, 1.0])))
        drift = np.empty(40)
        within = _grid_drift(prims, grid_pts, eps, grid_eps, skel, margin, drift)
        np.testing.assert_array_equal(drift, ref)
        assert within == bool(np.all(ref <= margin))

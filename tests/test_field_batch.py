"""The batched part field (flesh.field_batch) against the per-point compiled evaluator.

``Layer.part_field`` sorts the points by culling cell and evaluates blocks of them with
branch-free vector loops; :func:`flesh.field.part_field_call` walks one point's cell with
its capsule tests and branches. Both must give the same values and gradients, on every
primitive kind and kernel family, across group boundaries and blending neighbourhoods, on
the measure-zero points where the distance functions switch formula (a segment's axis, its
end centres, a point skeleton's centre), outside the grid, and inside deformation boxes
(which the batched path leaves to the per-point one).
"""

from __future__ import annotations

import numpy as np
import pytest

from flesh.blending import build_graph
from flesh.contact import ContactSolver, Material
from flesh.deform import DeformParams
from flesh.field import Layer, _part_fields_into, part_field_call
from flesh.field_batch import make_work, sort_by_cell
from flesh.kernels import make_kernel
from flesh.layout import DEF_GROUP, DEF_HI, DEF_LO
from flesh.skeletons import make_skeleton

BATCH_TOL = 1e-12  # the same formulas in the same order: equal up to the sign of zero
C = 0.5
POLY = make_kernel("poly", c=C, e=0.05, R=0.11)
WYVILL = make_kernel("wyvill", c=C, e=0.04, R=0.1)


def _mixed_layer():
    """Every primitive kind, both kernel families, five groups in two parts."""
    sk = [make_skeleton("p0", "point", [0.0, 0.0, 0.0], POLY),
          make_skeleton("p1", "point", [0.06, 0.01, 0.0], WYVILL),
          make_skeleton("s0", "segment", [[0.0, 0.08, 0.0], [0.12, 0.1, 0.03]], POLY,
                        radii=[0.05, 0.035]),
          make_skeleton("s1", "segment", [[0.1, 0.0, -0.04], [0.1, 0.0, 0.06]], WYVILL),
          make_skeleton("c0", "curve", [[-0.1, 0.0, 0.0], [-0.1, 0.08, 0.02],
                                        [-0.05, 0.12, 0.05], [0.0, 0.15, 0.05]], POLY),
          make_skeleton("t0", "triangle", [[0.2, 0.0, 0.0], [0.3, 0.02, 0.0],
                                           [0.25, 0.09, 0.02]], POLY),
          make_skeleton("q0", "point", [0.26, 0.04, 0.07], POLY)]
    graph = build_graph([s.name for s in sk],
                        groups={"body": ["p0", "p1"], "arm": ["s0", "s1"], "tail": ["c0"],
                                "plate": ["t0"], "knob": ["q0"]},
                        blend=[("body", "arm"), ("arm", "tail"), ("plate", "knob")])
    return Layer(sk, graph)


def _special_points(layer):
    """Points where prim_sdf switches formula or divides by a zero length."""
    P = layer.prims
    out = []
    for row in P:
        a = row[1:4]
        out.append(a)  # a point's centre, a segment's first end centre, a triangle corner
        if row[0] == 1:  # segment: its other end, its axis, beyond both ends on the axis
            b = row[4:7]
            out += [b, 0.5 * (a + b), 0.3 * a + 0.7 * b, a - 0.02 * (b - a), b + 0.03 * (b - a)]
    return np.array(out)


def _scalar(layer, pts, part, deformed=True):
    F = layer.part_bundle(part, deformed)
    r = np.array([part_field_call(p[0], p[1], p[2], F) for p in pts])
    return r[:, 0], r[:, 1:]


def _assert_equal(layer, pts, part, deformed=True):
    f, g = layer.part_field(pts, part, deformed)
    fo, go = _scalar(layer, pts, part, deformed)
    assert np.all(np.isfinite(f)) and np.all(np.isfinite(g))
    assert np.abs(f - fo).max() <= BATCH_TOL * max(np.abs(fo).max(), 1.0)
    assert np.abs(g - go).max() <= BATCH_TOL * max(np.abs(go).max(), 1.0)
    return f


@pytest.mark.parametrize("seed", [0, 1])
def test_batched_part_field_equals_the_per_point_evaluator(seed):
    layer = _mixed_layer()
    rng = np.random.default_rng(seed)
    lo, hi = layer.part_bounds(0)
    for p in layer.parts[1:]:
        plo, phi_ = layer.part_bounds(p.index)
        lo, hi = np.minimum(lo, plo), np.maximum(hi, phi_)
    span = hi - lo
    pts = np.vstack([rng.uniform(lo - 0.1 * span, hi + 0.1 * span, size=(3000, 3)),
                     _special_points(layer)])
    rng.shuffle(pts)
    for part in range(len(layer.parts)):
        f = _assert_equal(layer, pts, part)
        assert (f > C).sum() > 50 and (f == 0.0).sum() > 50  # inside, and beyond the supports


def test_batched_part_field_writes_every_output():
    """Poisoned outputs: every point is written, whatever bucket it falls in."""
    layer = _mixed_layer()
    rng = np.random.default_rng(3)
    pts = np.ascontiguousarray(rng.uniform(-0.4, 0.5, size=(2000, 3)))
    F = layer.part_bundle(0)
    W = make_work(int(np.prod(F.layer.dims)), len(layer.prims), len(F.adj), len(pts))
    f = np.full(len(pts), np.nan)
    g = np.full((len(pts), 3), np.nan)
    _part_fields_into(pts, F, np.zeros((0, 6)), W, f, g)
    fo, go = _scalar(layer, pts, 0)
    assert np.array_equal(f, fo) and np.array_equal(g, go)


def test_counting_sort_buckets_match_numpy():
    """sort_by_cell's buckets and stable order against NumPy's integer cell indices: points
    inside, on cell faces, outside each side of the grid, far away, NaN, in a box."""
    layer = _mixed_layer()
    L = layer.arrays
    geo, dims = L.geo, L.dims
    h = 1.0 / geo[3]
    rng = np.random.default_rng(5)
    ext = dims * h
    faces = geo[:3] + rng.integers(0, dims + 1, size=(300, 3)) * h  # exactly on cell faces
    pts = np.vstack([geo[:3] + rng.uniform(-0.2, 1.2, size=(3000, 3)) * ext, faces,
                     [[np.nan, 0.0, 0.0], [0.0, np.inf, 0.0], [1e300, -1e300, 0.0]]])
    boxes = np.array([np.r_[geo[:3] + 0.2 * ext, geo[:3] + 0.6 * ext]])
    for bx in (np.zeros((0, 6)), boxes):
        W = make_work(int(np.prod(dims)), len(L.prims), 1, len(pts))
        sort_by_cell(pts, geo, dims, bx, W.counts, W.order, W.cell)
        ncell = int(np.prod(dims))
        with np.errstate(invalid="ignore"):
            fl = np.floor((pts - geo[:3]) * geo[3])
            inside = np.all((fl >= 0) & (fl < dims), axis=1)
        ijk = np.where(inside[:, None], fl, 0).astype(np.int64)
        want = np.where(inside, (ijk[:, 0] * dims[1] + ijk[:, 1]) * dims[2] + ijk[:, 2], ncell)
        if len(bx):
            in_box = np.all((pts >= bx[0, :3]) & (pts <= bx[0, 3:]), axis=1)
            assert in_box.sum() > 10
            want[in_box] = ncell + 1
        assert np.array_equal(W.cell, want)
        assert np.array_equal(W.order, np.argsort(want, kind="stable"))
        ends = np.cumsum(np.bincount(want, minlength=ncell + 2))
        assert np.array_equal(W.counts[:ncell + 2], ends)


@pytest.mark.parametrize("aniso", [False, True], ids=["iso", "aniso"])
def test_batched_part_field_inside_deformation_boxes(aniso):
    """Contact deformations: the points in a box take the per-point path, the others the
    batched one; the whole field equals the per-point evaluator's, deformed and not."""
    k = make_kernel("poly", c=C, e=0.05)
    sk = [make_skeleton(f"a{i}", "point", [0.03 * i, 0, 0], k) for i in range(3)]
    sk += [make_skeleton(f"b{i}", "segment", [[0.03 * i, 0.085, -0.02], [0.03 * i, 0.085, 0.02]],
                         k) for i in range(3)]
    layer = Layer(sk, build_graph([s.name for s in sk], groups={"a": ["a0", "a1", "a2"],
                                                               "b": ["b0", "b1", "b2"]}))
    params = DeformParams.from_fractions(C, c1=0.25 if aniso else 0.5, m=0.5, h=0.5,
                                         anisotropic=aniso)
    S = ContactSolver([layer], materials=[Material(1e4, 0.0, params)])
    vel = np.zeros((layer.n_skeletons, 3))
    vel[3:] = [0.0, -0.4, 0.1]
    assert len(S.step([vel])) == 1
    rows = layer.deform.rows
    rng = np.random.default_rng(5)
    pts = rng.uniform([-0.1, -0.1, -0.1], [0.2, 0.2, 0.1], size=(3000, 3))
    for p in layer.parts:
        box = rows[layer.group_part[rows[:, DEF_GROUP].astype(int)] == p.index]
        inside = np.zeros(len(pts), dtype=bool)
        for r in box:
            inside |= np.all((pts >= r[DEF_LO:DEF_LO + 3]) & (pts <= r[DEF_HI:DEF_HI + 3]), 1)
        assert 100 < inside.sum() < len(pts) - 100  # both paths are exercised
        deformed = _assert_equal(layer, pts, p.index)
        undeformed = _assert_equal(layer, pts, p.index, deformed=False)
        assert np.abs(deformed - undeformed)[inside].max() > 1e-3  # the boxes deform
        assert np.array_equal(deformed[~inside], undeformed[~inside])


def _chain_layer(n, spacing, graph_kind="chain"):
    """n point skeletons in n groups along x, blending along a chain (neighbourhoods
    {i-1, i, i+1}: overlapping, none inside another) or as a star around group 0."""
    sk = [make_skeleton(f"p{i}", "point", [spacing * i, 0.01 * (i % 3), 0.0], POLY)
          for i in range(n)]
    names = [s.name for s in sk]
    if graph_kind == "chain":
        blend = [(names[i], names[i + 1]) for i in range(n - 1)]
    else:
        blend = [(names[0], names[i]) for i in range(1, n)]
    return Layer(sk, build_graph(names, groups={nm: [nm] for nm in names}, blend=blend))


def _expected_hoods(adj, groups):
    """Brute force of the neighbourhoods the batched blend keeps in a cell holding
    ``groups``: those whose set of the cell's groups no other's strictly contains, the first
    of equal sets; the first neighbourhood (as -1 - a) if none holds a cell group."""
    sets = [frozenset(g for g in groups if adj[g, a] != 0.0) for a in range(len(adj))]
    hit = [a for a in range(len(adj)) if sets[a]]
    if not hit:
        return [-1]
    return [a for a in hit if not any(
        b != a and sets[a] <= sets[b] and (sets[a] != sets[b] or b < a) for b in hit)]


@pytest.mark.parametrize("kind", ["mixed", "chain", "star"])
def test_cell_neighbourhoods_are_the_undominated_ones(kind):
    """cell_lists' candidate neighbourhoods, cell by cell, against the brute-force set (a
    blend that kept every neighbourhood would give the same field: this checks the pruning
    itself, and that it keeps the overlapping chain neighbourhoods)."""
    from flesh.field_batch import cell_lists

    layer = _mixed_layer() if kind == "mixed" else _chain_layer(8, 0.05, kind)
    F = layer.part_bundle(0)
    L = F.layer
    W = make_work(int(np.prod(L.dims)), len(layer.prims), len(F.adj), 1)
    pruned = 0
    for c in range(int(np.prod(L.dims))):
        nr, ng, nc = cell_lists(L, F.slot, F.adj, L.cell_start[c], L.cell_start[c + 1], W)
        want = _expected_hoods(F.adj, W.lgroups[:ng].tolist())
        assert W.cands[:nc].tolist() == want, c
        pruned += len(F.adj) - nc
    assert pruned > 0


@pytest.mark.parametrize("kind", ["chain", "star"])
def test_batched_part_field_with_overlapping_neighbourhoods(kind):
    layer = _chain_layer(8, 0.05, kind)
    rng = np.random.default_rng(7)
    lo, hi = layer.part_bounds(0)
    pts = np.vstack([rng.uniform(lo - 0.02, hi + 0.02, size=(3000, 3)),
                     _special_points(layer)])
    f = _assert_equal(layer, pts, 0)
    assert (f > C).sum() > 50 and (f == 0.0).sum() > 50


def test_batched_part_field_with_more_groups_in_a_cell_than_mask_bits():
    """70 overlapping point skeletons, each its own group: a cell holds more than 62
    groups, the blend keeps every neighbourhood there (no masks)."""
    layer = _chain_layer(70, 0.0015)
    F = layer.part_bundle(0)
    assert max(len(set(layer.skel_group[layer.prim_skel[
        F.layer.cell_items[F.layer.cell_start[c]:F.layer.cell_start[c + 1]]]]))
        for c in range(int(np.prod(F.layer.dims)))) > 62
    rng = np.random.default_rng(8)
    lo, hi = layer.part_bounds(0)
    pts = rng.uniform(lo - 0.02, hi + 0.02, size=(1500, 3))
    _assert_equal(layer, pts, 0)


@pytest.mark.parametrize("kind", ["mixed", "chain", "star"])
def test_walk_neighbourhoods_are_the_undominated_ones(kind):
    """The per-point walk's candidate neighbourhoods (flesh.field.hood_candidates) for
    random sets of contributing groups, against the same brute force."""
    import numba as nb

    from flesh.field import hood_candidates

    @nb.njit(cache=False, _nrt=False, error_model="numpy")  # the package's flags (see
    def hoods(adj, groups, out, mask):  # tests/test_field_walk.py's _CALLER)
        return hood_candidates(adj, groups, groups.shape[0], out, mask)

    layer = _mixed_layer() if kind == "mixed" else _chain_layer(8, 0.05, kind)
    adj = layer.part_bundle(0).adj
    G = len(adj)
    rng = np.random.default_rng(12)
    out, mask = np.empty(G, np.int64), np.empty(G, np.int64)
    for _ in range(200):
        groups = np.sort(rng.choice(G, size=rng.integers(0, G + 1), replace=False))
        n = hoods(adj, groups.astype(np.int64), out, mask)
        want = _expected_hoods(adj, groups.tolist())
        assert out[:n].tolist() == (want if want != [-1] else [0])

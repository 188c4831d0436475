"""The contact narrow phase's grids (section 3.1) against the per-point evaluator.

The coarse and fine grids of :mod:`flesh.contact` evaluate each side's group sum over a
regular lattice (``_lattice_box``: each skeleton over the lattice rows its support can
reach), not point by point through the culling grid: the values must be
:meth:`flesh.field.Layer.group_sums`' (the per-point compiled evaluator) bit for bit, for
every primitive kind and kernel family, on lattices crossing supports and the culling
grid's border; and the fine grid's tests, mask and marching-cubes volume must be the
oracle's (tests/oracles.py) from those per-point fields.
"""

from __future__ import annotations

import numpy as np
import pytest
from oracles import fine_grid, fine_grid_rigid, lattice

from flesh.blending import build_graph
from flesh.contact import _NO_OBSTACLE, ContactSolver, _full_box, _lattice_box, _Sides
from flesh.field import Layer
from flesh.kernels import make_kernel
from flesh.skeletons import make_skeleton

C = 0.5
POLY = make_kernel("poly", c=C, e=0.03, R=0.07)
WYVILL = make_kernel("wyvill", c=C, e=0.025, R=0.06)


def _layer():
    """Two groups that do not blend, with every primitive kind and both kernel families;
    group B overlaps A (a contact)."""
    sk = [make_skeleton("a0", "point", [0.0, 0.0, 0.0], POLY),
          make_skeleton("a1", "segment", [[0.02, -0.01, 0.0], [0.08, 0.02, 0.01]], WYVILL,
                        radii=[0.02, 0.012]),
          make_skeleton("a2", "curve", [[-0.05, 0.0, 0.0], [-0.05, 0.04, 0.01],
                                        [-0.02, 0.06, 0.02]], POLY),
          make_skeleton("b0", "triangle", [[0.0, 0.0, 0.03], [0.06, 0.01, 0.035],
                                           [0.03, 0.05, 0.03]], POLY),
          make_skeleton("b1", "point", [0.04, 0.0, 0.04], WYVILL),
          make_skeleton("b2", "segment", [[-0.04, 0.02, 0.035], [-0.04, 0.02, 0.08]], POLY)]
    names = [s.name for s in sk]
    return Layer(sk, build_graph(names, groups={"A": names[:3], "B": names[3:]}))


def _one_slot(L, group):
    slot = np.full(L.n_skeletons, -1, dtype=np.int64)
    slot[L.graph.groups[group]] = 0
    return slot


def _boxes(L, rng, n):
    lo, hi = L.part_bounds(0)
    span = hi - lo
    out = [(lo, hi), (lo - 0.3 * span, lo + 0.4 * span)]  # the second crosses the grid's border
    for _ in range(n):
        a = lo + rng.uniform(-0.2, 0.9, 3) * span
        out.append((a, a + rng.uniform(0.05, 0.6, 3) * span))
    return out


def _check_lattice(L, group, lo, hi, dims):
    """_lattice_box of one group over a lattice, poisoned first, equal to the per-point
    group sums bit for bit; returns those sums (M, 1)."""
    pts = lattice(lo, hi, dims)
    f = np.full(len(pts), np.nan)
    g = np.full((len(pts), 3), np.nan)
    _lattice_box(lo, hi, *dims, _full_box(*dims), L.arrays, _one_slot(L, group), f, g)
    v, gr, _ = L.group_sums(pts, [group], deformed=False)
    assert np.array_equal(f, v[:, 0]) and np.array_equal(g, gr[:, 0])
    return v


@pytest.mark.parametrize("seed", [0, 1])
def test_lattice_sums_equal_the_per_point_group_sums(seed):
    L = _layer()
    rng = np.random.default_rng(seed)
    inside = outside = 0
    for group in (0, 1):
        for lo, hi in _boxes(L, rng, 4):
            v = _check_lattice(L, group, lo, hi, rng.integers(2, 19, 3))
            inside += int((v[:, 0] > 0).sum())
            outside += int((v[:, 0] == 0).sum())
    assert inside > 1000 and outside > 1000  # within the supports and beyond


def test_lattice_sums_equal_the_per_point_group_sums_after_small_moves_and_eps():
    """The same equality after frame moves and eps changes, some within the culling grid's
    margin (the grid is kept: the per-point evaluator culls with the capsules of its last
    build), some beyond (rebuilt), and on flat boxes (one lattice plane)."""
    L = _layer()
    rng = np.random.default_rng(5)
    kept = 0
    for trial in range(6):
        built = L.grid
        L.set_eps(L.eps + rng.uniform(-0.004, 0.0005 if trial % 2 else 0.004, L.n_skeletons))
        L.set_frames(L.frame_pos + rng.normal(0.0, 2e-4, L.frame_pos.shape), L.frame_mat)
        kept += L.grid is built
        for group in (0, 1):
            for lo, hi in _boxes(L, rng, 2):
                if trial % 3 == 0:
                    hi = np.array([hi[0], hi[1], lo[2]])
                _check_lattice(L, group, lo, hi, rng.integers(2, 15, 3))
    assert 0 < kept < 6


@pytest.mark.parametrize("seed", [0, 3])
def test_lattice_box_writes_the_whole_lattice_values_inside_its_box_only(seed):
    """The narrow phase reads side 2 only over the index box of the points its tests read:
    over a sub-box, _lattice_box must write the whole lattice's values bit for bit there
    (a point's value does not depend on the box) and nothing elsewhere (poison kept)."""
    L = _layer()
    rng = np.random.default_rng(seed)
    for group in (0, 1):
        for lo, hi in _boxes(L, rng, 3):
            dims = rng.integers(3, 17, 3)
            ref = _check_lattice(L, group, lo, hi, dims)[:, 0]
            a = np.sort(rng.integers(0, dims[:, None], (3, 2)), axis=1)
            ib = np.array([a[0, 0], a[0, 1], a[1, 0], a[1, 1], a[2, 0], a[2, 1]],
                          dtype=np.int64)
            f = np.full(len(ref), 7.0)  # finite poison: an addition outside would show
            g = np.full((len(ref), 3), 7.0)
            _lattice_box(lo, hi, *dims, ib, L.arrays, _one_slot(L, group), f, g)
            idx = np.indices(dims).reshape(3, -1)
            inside = np.all((idx >= a[:, :1]) & (idx <= a[:, 1:]), axis=0)
            assert np.array_equal(f[inside], ref[inside])
            assert (f[~inside] == 7.0).all() and (g[~inside] == 7.0).all()


def test_fine_grid_equals_the_oracle():
    """The fine kernel's counts, near box, mask and volume on the box where the two groups'
    supports overlap, at several resolutions (completed and not)."""
    L = _layer()
    S = ContactSolver([L])
    plan = S._plan(0, 0, 0, 1, False)
    sides = _Sides((L.arrays, plan.one1), (L.arrays, plan.one2), _NO_OBSTACLE, False)
    lo = np.maximum(*[L.group_bounds(g)[0] for g in (0, 1)])
    hi = np.minimum(*[L.group_bounds(g)[1] for g in (0, 1)])
    completed = set()
    for dims, min_inside in (((9, 11, 7), 8), ((17, 14, 12), 8), ((6, 5, 5), 10 ** 6),
                             ((13, 13, 13), 0)):
        dims = np.array(dims, dtype=np.int64)
        pts = lattice(lo, hi, dims)
        N = len(pts)
        sp = (hi - lo) / (dims - 1)
        msp = float(np.linalg.norm(sp))
        rh = 0.5 * msp
        W = S._work(N)
        vol = np.full(N, np.nan, dtype=np.float32)
        mask = np.zeros(N, dtype=bool)
        done = np.zeros(N, dtype=bool)
        box = np.empty(6)
        counts = np.zeros(3, dtype=np.int64)
        S._fine(lo, hi, tuple(int(d) for d in dims), rh, msp, min_inside, sides, W, vol, mask,
                done, box, counts)
        v, g, _ = L.group_sums(pts, [0, 1], deformed=False)
        o_counts, o_box, o_mask, o_done, o_vol = fine_grid(
            v[:, 0], g[:, 0], v[:, 1], g[:, 1], pts, dims, C, rh, msp, min_inside)
        assert counts[0] > 0 and counts[1] > 0  # a contact: some points inside both
        assert np.array_equal(counts, o_counts)
        assert np.array_equal(box, o_box)
        assert np.array_equal(mask, o_mask) and np.array_equal(done, o_done)
        written = ~np.isnan(o_vol)
        assert np.array_equal(vol[written], o_vol[written])
        completed.add(bool(counts[2]))
    assert completed == {True, False}


def test_rigid_fine_grid_equals_the_oracle():
    """Against an obstacle (a ball pressed into group A): the sdf everywhere, side 1's
    lattice field only where the sdf is within half a cell diagonal of 0, the tests and the
    mask (completed: also at the origins of the cells the sdf crosses), as the oracle."""
    from flesh.obstacles import Obstacle

    L = _layer()
    ball = Obstacle("sphere", np.array([0.03, 0.0, 0.0]), pos=np.array([0.05, 0.0, -0.02]))
    S = ContactSolver([L], obstacles=[ball])
    plan = S._plan(0, 0, -1, 0, True)
    sides = _Sides((L.arrays, plan.one1), (L.arrays, plan.one1), ball.compiled_args(), True)
    lo = np.maximum(L.group_bounds(0)[0], ball.pos - 0.04)
    hi = np.minimum(L.group_bounds(0)[1], ball.pos + 0.04)
    completed = set()
    for dims, min_inside in (((9, 11, 7), 8), ((17, 14, 12), 8), ((6, 5, 5), 10 ** 6),
                             ((21, 19, 23), 0)):
        pts = lattice(lo, hi, np.array(dims))
        N = len(pts)
        msp = float(np.linalg.norm((hi - lo) / (np.array(dims) - 1)))
        vol = np.full(N, np.nan, dtype=np.float32)
        mask = np.zeros(N, dtype=bool)
        done = np.zeros(N, dtype=bool)
        box = np.empty(6)
        counts = np.zeros(3, dtype=np.int64)
        S._fine(lo, hi, dims, 0.5 * msp, msp, min_inside, sides, S._work(N), vol, mask, done,
                box, counts)
        v, g, _ = L.group_sums(pts, [0], deformed=False)
        o_counts, o_box, o_mask, o_done, o_vol = fine_grid_rigid(
            v[:, 0], g[:, 0], ball.sdf(pts)[0], dims, C, 0.5 * msp, msp, min_inside, pts)
        assert counts[0] > 0 and counts[1] > 0  # the ball is inside A at some grid points
        assert np.array_equal(counts, o_counts) and np.array_equal(box, o_box)
        assert np.array_equal(mask, o_mask) and np.array_equal(done, o_done)
        assert np.array_equal(vol, o_vol)
        completed.add(bool(counts[2]))
    assert completed == {True, False}


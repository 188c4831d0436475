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
from oracles import fine_grid, fine_grid_rigid, lattice, march_surface

from flesh.blending import build_graph
from flesh.contact import (
    _NO_OBSTACLE,
    ContactSolver,
    _full_box,
    _lattice_box,
    _lattice_ring,
    _Sides,
)
from flesh.field import Layer
from flesh.kernels import make_kernel
from flesh.layout import SampleFields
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


def _scratch(L):
    """The lattice's scratch (a ContactWork), poisoned."""
    C = ContactSolver([L])._work(1)
    for a in C[:-1]:
        a[...] = np.nan
    C.runs[...] = -7
    return C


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
    _lattice_box(lo, hi, np.asarray(dims, dtype=np.int64), _full_box(*dims), L.arrays,
                 _one_slot(L, group), f, g, _scratch(L))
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


def _index_box(rng, dims):
    a = np.sort(rng.integers(0, dims[:, None], (3, 2)), axis=1)
    return a, np.array(a.reshape(-1), dtype=np.int64)


@pytest.mark.parametrize("seed", [0, 3])
def test_lattice_box_writes_the_whole_lattice_values_inside_its_box_only(seed):
    """The narrow phase reads each side only over the index box of the points its tests
    read, and skips points written before: over a box (_lattice_box) or a box less a skipped
    box (_lattice_ring, in slabs) it must write the whole lattice's values bit for bit (a
    point's value does not depend on the boxes) and nothing elsewhere (poison kept)."""
    L = _layer()
    rng = np.random.default_rng(seed)
    skipped = 0
    for group in (0, 1):
        for lo, hi in _boxes(L, rng, 3):
            dims = rng.integers(3, 17, 3)
            ref = _check_lattice(L, group, lo, hi, dims)[:, 0]
            a, ib = _index_box(rng, dims)
            b, skip = _index_box(rng, dims) if rng.uniform() < 0.7 else (None, None)
            f = np.full(len(ref), 7.0)  # finite poison: an addition outside would show
            g = np.full((len(ref), 3), 7.0)
            if b is None:
                _lattice_box(lo, hi, dims, ib, L.arrays, _one_slot(L, group), f, g, _scratch(L))
            else:
                _lattice_ring(lo, hi, dims, ib, skip, L.arrays, _one_slot(L, group), f, g,
                              _scratch(L), np.empty(6, dtype=np.int64))
            idx = np.indices(dims).reshape(3, -1)
            write = np.all((idx >= a[:, :1]) & (idx <= a[:, 1:]), axis=0)
            if b is not None:
                held = np.all((idx >= b[:, :1]) & (idx <= b[:, 1:]), axis=0)
                skipped += int((write & held).sum())
                write &= ~held
            assert np.array_equal(f[write], ref[write])
            assert (f[~write] == 7.0).all() and (g[~write] == 7.0).all()
    assert skipped > 0


@pytest.mark.parametrize("dims", [(3, 4, 150), (150, 5, 3), (4, 140, 6)])
def test_lattice_lines_longer_than_a_block(dims):
    """A lattice is read line by line along its box's longest axis, BLOCK points at a time:
    lines of more than BLOCK points along each axis, whole and less a skipped box that cuts
    every line in two, equal the per-point group sums bit for bit."""
    from flesh.layout import BLOCK

    assert max(dims) > 2 * BLOCK
    L = _layer()
    lo, hi = L.part_bounds(0)
    dims = np.array(dims, dtype=np.int64)
    for group in (0, 1):
        ref = _check_lattice(L, group, lo, hi, dims)[:, 0]
        w = int(np.argmax(dims))
        skip = _full_box(*dims)
        skip[2 * w], skip[2 * w + 1] = dims[w] // 3, dims[w] // 2
        f = np.full(len(ref), 7.0)
        g = np.full((len(ref), 3), 7.0)
        _lattice_ring(lo, hi, dims, _full_box(*dims), skip, L.arrays, _one_slot(L, group), f, g,
                      _scratch(L), np.empty(6, dtype=np.int64))
        k = np.indices(dims).reshape(3, -1)[w]
        held = (k >= skip[2 * w]) & (k <= skip[2 * w + 1])
        assert np.array_equal(f[~held], ref[~held]) and (ref[~held] > 0).sum() > 100
        assert (f[held] == 7.0).all() and (g[held] == 7.0).all()


def _fine(S, lo, hi, dims, rh, msp, min_inside, sides, W, vol, mask, done, box, counts):
    """One fine grid (_fine_pass) through the solver's GridWork, on the given arrays."""
    from flesh.contact import _fine_pass

    dims = np.asarray(dims, dtype=np.int64)
    G = S._grid_work(1)._replace(vol=vol, mask=mask, done=done, dims=dims,
                                 full=_full_box(*dims), box=box, counts=np.zeros(5, np.int64))
    _fine_pass(np.asarray(lo, dtype=float), np.asarray(hi, dtype=float), rh, msp, min_inside,
               sides, G, W)
    counts[:] = G.counts[:3]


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
        _fine(S, lo, hi, dims, rh, msp, min_inside, sides, W, vol, mask, done, box, counts)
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


def _random_contact(rng, trial):
    """A completed fine grid of a random contact (as the narrow phase makes it): layer
    1's group A against layer 2's group B moved, or one layer's B, every primitive kind;
    every third trial a sphere obstacle. Returns (S, plan, sides, same, rigid, lo, hi,
    dims, vol, mask)."""
    from flesh.obstacles import Obstacle

    L, L2 = _layer(), _layer()  # side 2: layer 2's group B, moved (or one layer's B)
    L2.set_frames(L2.frame_pos + rng.normal(0.0, 0.01, 3), L2.frame_mat)
    rigid = trial % 3 == 2
    ball = Obstacle("sphere", np.array([0.03, 0.0, 0.0]),
                    pos=np.array([0.05, 0.0, -0.02]) + rng.normal(0.0, 0.01, 3))
    S = ContactSolver([L, L2], obstacles=[ball])
    args = (0, 0, -1, 0) if rigid else (0, 0, trial % 2, 1)
    plan = S._plan(*args, rigid)
    Lb = L if rigid else S.layers[args[2]]
    sides = _Sides((L.arrays, plan.one1), (Lb.arrays, plan.one1 if rigid else plan.one2),
                   ball.compiled_args() if rigid else _NO_OBSTACLE, rigid)
    lo, hi = L.group_bounds(0)
    if rigid:
        lo, hi = np.maximum(lo, ball.pos - 0.04), np.minimum(hi, ball.pos + 0.04)
    else:
        lo = np.maximum(lo, Lb.group_bounds(1)[0])
        hi = np.minimum(hi, Lb.group_bounds(1)[1])
    dims = rng.integers(9, 24, 3)
    N = int(np.prod(dims))
    msp = float(np.linalg.norm((hi - lo) / (dims - 1)))
    vol = np.zeros(N, dtype=np.float32)
    mask = np.zeros(N, dtype=bool)
    done = np.zeros(N, dtype=bool)
    _fine(S, lo, hi, dims, 0.5 * msp, msp, 0, sides, S._work(N), vol, mask, done,
          np.empty(6), np.zeros(3, dtype=np.int64))
    return S, plan, sides, args[2] == 0, rigid, lo, hi, dims, vol, mask


@pytest.mark.parametrize("seed", range(6))
def test_narrowed_marching_cubes_mask_keeps_every_sample(seed):
    """_crossed_mask narrows marching cubes' mask to the cells it can emit from (read at a
    cell's far corner; a sign change, a 0 or a NaN among its corners): from completed fine
    grids of random contacts (another layer's group B moved, or one layer's, every
    primitive kind; an obstacle), the samples (inside both objects) must be those of the
    whole mask, bit for bit and in order, while the narrowed mask visits fewer cells."""
    from skimage.measure._marching_cubes_lewiner import _get_mc_luts
    from skimage.measure._marching_cubes_lewiner_cy import marching_cubes as _mc_lewiner

    from flesh.contact import _crossed_mask, _FineGrid

    rng = np.random.default_rng(seed)
    kept = narrowed = 0
    for trial in range(9):
        S, plan, sides, same, rigid, lo, hi, dims, vol, mask = _random_contact(rng, trial)
        if not (vol.min() <= 0.0 <= vol.max()):
            continue
        crossed = mask.copy()
        _crossed_mask(np.asarray(dims, dtype=np.int64), vol, crossed)
        luts = _get_mc_luts()  # scikit-image's own routine: the mask's meaning
        mcs = [_mc_lewiner(vol.reshape(dims), 0.0, luts, 1, False, m.reshape(dims))
               for m in (mask, crossed)]
        assert all(np.array_equal(a, c) for a, c in zip(*mcs, strict=True))  # vertices, faces
        sp = (hi - lo) / (dims - 1)
        out = []
        for m in (mask, crossed):
            grid = _FineGrid(vol.reshape(dims), m.reshape(dims), sp, lo, 0)
            out.append(S._surface_samples(grid, sides, plan, same))
        if out[0] is None:
            assert out[1] is None
            continue
        for a, c in zip(out[0], out[1], strict=True):
            assert np.array_equal(a, c)
        kept += len(out[0].x)
        narrowed += int(mask.sum() - crossed.sum())
    assert kept > 0 and narrowed > 0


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
        _fine(S, lo, hi, dims, 0.5 * msp, msp, min_inside, sides, S._work(N), vol, mask, done,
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



def _run_samples(S, la, a, lb, b, obst, x):
    """The samples kernel on points x through the solver's plan: (snapped x, f1, g1, f2,
    g2, W), outputs poisoned first."""
    from flesh.contact import _samples_kernel

    rigid = obst is not None
    plan = S._plan(la, a, lb, b, rigid)
    L1 = S.layers[la].arrays
    L2 = L1 if rigid else S.layers[lb].arrays
    K = len(x)
    out = [x.copy(), np.full(K, np.nan), np.full((K, 3), np.nan), np.full(K, np.nan),
           np.full((K, 3), np.nan), np.full((K, plan.S), np.nan)]
    _samples_kernel(out[0], rigid, la == lb and not rigid, plan.cols, L1, L2,
                    obst.compiled_args() if rigid else _NO_OBSTACLE, _scratch(S.layers[la]),
                    SampleFields(*out[1:]))
    return plan, out


@pytest.mark.parametrize("case", ["one layer", "two layers", "obstacle"])
def test_samples_equal_the_per_point_evaluator(case):
    """The contact samples' per-skeleton columns (each skeleton over its support's box, no
    culling grid) and both sides' sums at the stepped points equal the per-point
    evaluator's (``Layer.skeleton_fields``, ``Layer.group_sums``) bit for bit, at points
    inside and outside the supports."""
    from flesh.obstacles import Obstacle

    L = _layer()
    rng = np.random.default_rng(2)
    lo, hi = L.part_bounds(0)
    x = rng.uniform(lo - 0.2 * (hi - lo), hi + 0.2 * (hi - lo), (3000, 3))
    if case == "obstacle":
        ball = Obstacle("sphere", np.array([0.03, 0.0, 0.0]), pos=np.array([0.05, 0.0, -0.02]))
        S, args, obst = ContactSolver([L], obstacles=[ball]), (0, 0, -1, 0), ball
    elif case == "two layers":
        L2 = _layer()
        L2.set_frames(L2.frame_pos + np.array([0.01, 0.02, 0.015]), L2.frame_mat)
        S, args, obst = ContactSolver([L, L2]), (0, 0, 1, 1), None
    else:
        S, args, obst = ContactSolver([L]), (0, 0, 0, 1), None
    plan, (xs, f1, g1, f2, g2, W) = _run_samples(S, *args, obst, x)
    la, a, lb, b = args
    v1, w1 = S.layers[la].skeleton_fields(xs, plan.g1)
    assert np.array_equal(W[:, :len(plan.g1)], v1)
    s1, gr1, _ = S.layers[la].group_sums(xs, [a], deformed=False)
    assert np.array_equal(f1, s1[:, 0]) and np.array_equal(g1, gr1[:, 0])
    if obst is None:
        v2, _ = S.layers[lb].skeleton_fields(xs, plan.g2)
        assert np.array_equal(W[:, len(plan.g1):], v2)
        s2, gr2, _ = S.layers[lb].group_sums(xs, [b], deformed=False)
        assert np.array_equal(f2, s2[:, 0]) and np.array_equal(g2, gr2[:, 0])
    else:
        d, gd = obst.sdf(xs)
        assert np.array_equal(f2, d) and np.array_equal(g2, gd)
    live = W > 0
    assert live.any(axis=1).mean() > 0.2 and (~live).all(axis=1).mean() > 0.01


@pytest.mark.parametrize("seed", [0, 1])
def test_side_motion_equals_the_oracle(seed):
    """A patch side's normalised weights and sample velocities (one compiled pass over
    W's columns) equal the NumPy formulas bit for bit: several skeletons, samples where
    none contributes (uniform weights), one skeleton (ones), at rest (zeros)."""
    from oracles import side_motion

    from flesh.contact import _side_motion

    rng = np.random.default_rng(seed)
    K, S, n = 300, 309, 320
    W = rng.uniform(0.0, 1.0, (K, S)) * (rng.uniform(size=(K, S)) < 0.6)
    W *= 10.0 ** rng.uniform(-8, 2, (K, S))  # sums whose rounding depends on their order
    W[:7, 2:6] = 0.0  # no contribution from side 1's skeletons at these samples
    x = rng.normal(0.0, 0.1, (K, 3))
    v = rng.normal(0.0, 1.0, (n, 9))
    # NumPy sums a row pairwise (8 accumulators, halves past 128): sides of 1 to 300 columns
    for t0, t1 in ((0, 1), (2, 6), (6, 9), (9, 29), (29, 170), (9, 309)):
        sk = rng.choice(n, t1 - t0, replace=False).astype(np.int64)
        for vel in (v, None):
            wn, out = _side_motion(W, t0, t1, vel, sk, x)
            o_wn, o_out = side_motion(W, t0, t1, vel, sk, x)
            assert np.array_equal(wn, o_wn) and np.array_equal(out, o_out)
    assert (W[:7, 2:6].sum(axis=1) == 0).all()


def test_unit_normals_equal_numpys():
    """The samples' unit normals (compiled, _unit_rows) equal NumPy's
    ``g / np.maximum(np.sqrt(np.einsum("ij,ij->i", g, g)), tiny)`` bit for bit, over many
    magnitudes and at zero."""
    from flesh.contact import _TINY, _unit_rows

    rng = np.random.default_rng(6)
    g = rng.normal(size=(20000, 3)) * 10.0 ** rng.uniform(-160, 3, (20000, 1))
    g[:5] = 0.0
    ref = g / np.maximum(np.sqrt(np.einsum("ij,ij->i", g, g)), _TINY)[:, None]
    n = np.full((len(g) + 3, 3), np.nan)
    _unit_rows(g, len(g), n)
    assert np.array_equal(n[:len(g)], ref) and np.isnan(n[len(g):]).all()


@pytest.mark.parametrize("rigid", [False, True])
def test_kept_samples_equal_the_oracle(rigid):
    """The samples inside both objects, compacted in place, with their depth and normal
    direction, equal the NumPy masks bit for bit (outputs poisoned first)."""
    from oracles import inside_samples

    from flesh.contact import _keep_inside

    rng = np.random.default_rng(4)
    K, S = 500, 7
    f1, f2 = rng.uniform(0.2, 0.8, K), rng.uniform(-0.3, 0.8, K)
    g1, g2 = rng.normal(size=(K, 3)), rng.normal(size=(K, 3))
    W, x = rng.uniform(size=(K, S)), rng.normal(size=(K, 3))
    areas = rng.uniform(0.0, 1.0, K) * (rng.uniform(size=K) < 0.9)
    ref = inside_samples(rigid, C, f1, g1, f2, g2, W, x, areas)
    F = SampleFields(f1.copy(), g1.copy(), f2.copy(), g2.copy(), W.copy())
    xs, ar, depth = x.copy(), areas.copy(), np.full(K, np.nan)
    k = _keep_inside(rigid, C, F, xs, ar, depth)
    assert 0 < k < K and k == len(ref[0])
    for a, b in zip((xs[:k], ar[:k], depth[:k], F.g1[:k], F.W[:k]), ref, strict=True):
        assert np.array_equal(a, b)


@pytest.mark.parametrize("seed", range(4))
def test_surface_in_one_call_equals_its_steps(seed):
    """The contact surface's one compiled call (``_surface_kernel``: the masked cells,
    Lewiner, centroids, the Newton step and fields, the kept samples, unit normals) gives
    the samples of its steps called one by one from Python (tests/oracles.py's
    :func:`march_surface`, which lists the cells with ``np.argwhere``, then each kernel),
    bit for bit and in order, on the
    completed fine grids of random contacts; its scratch starts too small and grows."""
    from flesh.contact import (
        _crossed_mask,
        _FineGrid,
        _keep_inside,
        _samples_kernel,
        _tri_kernel,
        _unit_rows,
    )

    rng = np.random.default_rng(100 + seed)
    compared = 0
    for trial in range(9):
        S, plan, sides, same, rigid, lo, hi, dims, vol, mask = _random_contact(rng, trial)
        _crossed_mask(np.asarray(dims, dtype=np.int64), vol, mask)
        sp = (hi - lo) / (dims - 1)
        grid = _FineGrid(vol.reshape(dims), mask.reshape(dims), sp, lo, 0)
        S._swork = None
        S._surface_work(1, 1)  # a grid of one point, one column: every buffer grows
        got = S._surface_samples(grid, sides, plan, same)
        verts, faces = march_surface(grid.vol, grid.mask)
        K = len(faces) // 3
        if K == 0:
            assert got is None
            continue
        x, areas = np.empty((K, 3)), np.empty(K)
        _tri_kernel(verts, faces, sp, lo, x, areas)
        F = SampleFields(np.empty(K), np.empty((K, 3)), np.empty(K), np.empty((K, 3)),
                         np.empty((K, plan.S)))
        _samples_kernel(x, rigid, same, plan.cols, sides.a1[0], sides.a2[0],
                        sides.obst, S._work(0), F)
        depth, n = np.empty(K), np.empty((K, 3))
        k = _keep_inside(rigid, C, F, x, areas, depth)
        _unit_rows(F.g1, k, n)
        if k == 0:
            assert got is None
            continue
        want = (x[:k], areas[:k], depth[:k], n[:k], F.W[:k])
        for a, b in zip(got, want, strict=True):
            assert np.array_equal(a, b)
        compared += k
    assert compared > 0


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_patch_pressure_and_totals_equal_the_oracle(seed):
    """A patch's damped pressure, loads, forces and totals (two compiled passes) against the
    NumPy formulas: the same up to the rounding of NumPy's BLAS products (the mean approach
    ``wd @ dv``, ``n @ vbar``, the load-weighted ``wn @ dv``), which the passes sum in sample
    order; the element-wise values and the axis-0 sums, which both compute in one order,
    bit for bit where no product feeds them. Samples pulling apart get no pressure (the
    max with 0), a patch with no load averages uniformly."""
    from oracles import patch_pressure

    from flesh.contact import _NO_TAU, _patch_pressure, _patch_totals

    rng = np.random.default_rng(seed)
    damping = (0.0, 40.0, 4e4)  # 4e4: the mean approach outweighs the depth at some samples
    for i, K in enumerate((1, 2, 7, 8, 9, 130, 700)):
        areas = rng.uniform(0.0, 1e-5, K)
        depth = rng.uniform(0.0, 2e-3, K)
        n = rng.normal(size=(K, 3))
        n /= np.linalg.norm(n, axis=1, keepdims=True)
        v1, v2 = rng.normal(0.0, 0.3, (K, 3)), rng.normal(0.0, 0.3, (K, 3))
        tau = rng.normal(0.0, 500.0, (K, 3))
        P, D = 2e4, damping[i % 3]
        for t in (None, tau):
            dv, fk, pr, ld = np.empty((K, 3)), np.empty((K, 3)), np.empty(K), np.empty(K)
            _patch_pressure(areas, depth, n, v1, v2, P, D, dv, pr, ld, fk)
            sums = np.empty(9)
            _patch_totals(areas, _NO_TAU if t is None else t, t is not None, ld, dv, fk, sums)
            o_pr, o_ld, o_fk, o_tot, o_ft, o_rel = patch_pressure(areas, depth, n, v1, v2, P,
                                                                  D, t)
            np.testing.assert_array_equal(dv, v2 - v1)
            scale = P * depth.max() + abs(D) * 2.0
            np.testing.assert_allclose(pr, o_pr, rtol=1e-12, atol=1e-12 * scale)
            np.testing.assert_allclose(ld, o_ld, rtol=1e-12, atol=1e-12 * scale * 1e-5)
            np.testing.assert_allclose(fk, o_fk, rtol=1e-12, atol=1e-12 * np.abs(o_fk).max())
            np.testing.assert_allclose(sums[0:3], o_tot, rtol=1e-11,
                                       atol=1e-12 * np.abs(o_fk).sum())
            np.testing.assert_allclose(sums[6:9], o_rel, rtol=1e-11, atol=1e-12)
            np.testing.assert_array_equal(sums[3:6], o_ft)  # no product: NumPy's order
            if D == 0.0:  # no damping: the pressure is P depth exactly
                np.testing.assert_array_equal(pr, P * depth)
        if i == 5:  # K = 130 with D = 4e4: some samples pull apart, others press
            assert D == 4e4 and (pr == 0).any() and (pr > 0).any()
    # no load anywhere: side 2's relative velocity is the plain mean of dv
    z = np.zeros(5)
    dv, fk, pr, ld = np.empty((5, 3)), np.empty((5, 3)), np.empty(5), np.empty(5)
    v2 = rng.normal(size=(5, 3))
    _patch_pressure(np.ones(5), z, np.tile([0.0, 0.0, 1.0], (5, 1)), np.zeros((5, 3)), v2,
                    1e4, 0.0, dv, pr, ld, fk)
    sums = np.empty(9)
    _patch_totals(np.ones(5), _NO_TAU, False, ld, dv, fk, sums)
    np.testing.assert_allclose(sums[6:9], v2.mean(axis=0), rtol=1e-14, atol=1e-15)
    assert not pr.any() and not sums[0:6].any()


def test_count_positive_is_numpys_count():
    """The rows a patch side's distribution writes: ``np.count_nonzero(w > 0)``, with zeros,
    negative zeros and NaN (not counted) among the weights."""
    from flesh.contact import _count_positive

    rng = np.random.default_rng(4)
    w = rng.uniform(-1.0, 1.0, (97, 13)) * (rng.uniform(size=(97, 13)) < 0.4)
    w[0, :3] = (-0.0, np.nan, 5e-324)
    assert _count_positive(w) == np.count_nonzero(w > 0)
    assert _count_positive(np.zeros((0, 5))) == 0

"""The batched part field: many query points at once, a block of one culling cell at a time.

:func:`flesh.field.part_field_at` evaluates one point: it walks the point's cell, tests
each entry's bounding capsule and branches on every piece of the distance and kernel
functions, so on scattered points it runs at the speed of its mispredicted branches and
dependent loads, not of its arithmetic. Here the points are first sorted by cell (a
counting sort); then, for a block of up to ``BLOCK`` points of one cell, each skeleton
listed in the cell is evaluated at every point of the block in one branch-free loop
(selects instead of branches, so LLVM turns it into vector code), summed into the part's
groups present in the cell, and section 5.1's blended max is taken over the neighbourhoods
those groups reach.

The values are those of :func:`~flesh.field.part_field_at` bit for bit up to the sign of
zero: the same formulas in the same order; a capsule the point lies outside, which the
per-point path skips, gives an exact 0 here (its support does not reach the point); groups
and neighbourhoods absent from a cell add exact zeros there. Points inside a deformation
box are left to the per-point path (:func:`flesh.field.part_field_call`), which applies the
deformations (section 3).
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from flesh.layout import BLK_G, BLK_SD, BLK_WIDTH, BLK_X, BLOCK, INLINED, FieldWork
from flesh.skeletons import _any_perpendicular, closest_point_on_triangle

_NB = dict(cache=True, _nrt=False, error_model="numpy")
_NBI = dict(cache=True, **INLINED, error_model="numpy")
# A block's loops run over whole vectors of LANES points (AVX2 doubles): a block of n points
# is padded to the next multiple with copies of its last point, whose values are dropped, so
# no loop ends in a scalar tail (measured: a 3-point block of 6 skeletons took 635 ns, a
# 4-point one 604 ns; a block costs ~480 ns however few its points, +5.5 ns a skeleton-point).
LANES = 4


# Offsets of the block's rows in the flat scratch ``FieldWork.block``: one base array with
# constant offsets lets LLVM prove the rows disjoint and vectorize without alias checks.
_X, _Y, _Z = BLK_X * BLOCK, (BLK_X + 1) * BLOCK, (BLK_X + 2) * BLOCK
_SD = BLK_SD * BLOCK
_GX, _GY, _GZ = BLK_G * BLOCK, (BLK_G + 1) * BLOCK, (BLK_G + 2) * BLOCK


def make_work(n_cells: int, n_prims: int, n_groups: int, n_points: int) -> FieldWork:
    """Scratch for :func:`part_fields_into` (shapes in :class:`~flesh.layout.FieldWork`)."""
    i64 = np.int64
    return FieldWork(np.zeros(n_cells + 3, i64), np.zeros(n_points, i64),
                     np.zeros(n_points, i64), np.zeros(n_prims + 1, i64),
                     np.zeros(n_prims + 1, i64), np.zeros(n_prims + 1, i64),
                     np.zeros(n_groups + 1, i64), np.zeros(n_groups + 1, i64),
                     np.zeros(n_groups + 1, i64), np.zeros(BLK_WIDTH * BLOCK),
                     np.zeros(n_groups * 4 * BLOCK), np.zeros(4 * BLOCK), np.zeros(4 * BLOCK),
                     np.zeros(4 * BLOCK))


@nb.njit(**_NB)
def _in_boxes(px, py, pz, boxes):
    for r in range(boxes.shape[0]):
        if (boxes[r, 0] <= px <= boxes[r, 3] and boxes[r, 1] <= py <= boxes[r, 4]
                and boxes[r, 2] <= pz <= boxes[r, 5]):
            return True
    return False


@nb.njit(**_NB)
def sort_by_cell(points, geo, dims, boxes, counts, order, cell):
    """Counting sort of the points by the cell :func:`flesh.field.eval_point` reads.

    Buckets: the ncell cells, then ``ncell`` (outside the grid: no contribution), then
    ``ncell + 1`` (inside one of ``boxes`` (K, 6) ``[lo, hi]``: deformed). Afterwards
    ``counts[b]`` is the end of bucket b in ``order``.
    """
    ncell = dims[0] * dims[1] * dims[2]
    for c in range(ncell + 3):
        counts[c] = 0
    inv_h = geo[3]
    # the cell's indices as floats (whole numbers, exact), one conversion to int: as the int
    # indices for every finite point; one outside the grid (or NaN) fails a test either way
    d0, d1, d2 = float(dims[0]), float(dims[1]), float(dims[2])
    ox, oy, oz, out = geo[0], geo[1], geo[2], float(ncell)
    for m in range(points.shape[0]):  # no branch; the boxes and the counts in a second loop
        i = math.floor((points[m, 0] - ox) * inv_h)
        j = math.floor((points[m, 1] - oy) * inv_h)
        k = math.floor((points[m, 2] - oz) * inv_h)
        inside = (0.0 <= i) & (i < d0) & (0.0 <= j) & (j < d1) & (0.0 <= k) & (k < d2)
        cell[m] = int((i * d1 + j) * d2 + k if inside else out)
    for m in range(points.shape[0]):
        c = cell[m]
        if boxes.shape[0] and _in_boxes(points[m, 0], points[m, 1], points[m, 2], boxes):
            c = ncell + 1
            cell[m] = c
        counts[c + 1] += 1
    for c in range(ncell + 2):
        counts[c + 1] += counts[c]
    for m in range(points.shape[0]):
        c = cell[m]
        order[counts[c]] = m
        counts[c] += 1


# The distance loops below keep ``sd < SD`` (the first of equals wins, as in eval_point)
# only when ``first`` is False: the first primitive of a skeleton is written outright, as
# eval_point takes it. Inlined with a constant ``first``, that copy stores unconditionally:
# a select between a new value and the one stored at the same place becomes a masked or
# branchy scalar store, measured 3-4x slower than the arithmetic on this machine. Loads
# come before the selects that use them: Numba lowers ``a if c else b`` as a branch, and a
# load inside one is scalarized by LLVM's vectorizer.
@nb.njit(**_NBI)
def _segment_min(prim, blk, n, first):
    """:func:`flesh.skeletons.prim_sdf` of a round-cone segment at the block's points, kept
    where it is below the block's SD row (or written outright with ``first``)."""
    ax, ay, az = prim[1], prim[2], prim[3]
    bx, by, bz = prim[4], prim[5], prim[6]
    ra, rb = prim[10], prim[11]
    ux, uy, uz = prim[12], prim[13], prim[14]
    s_, c_ = prim[16], prim[17]
    Lc = prim[15] * c_
    nx, ny, nz = _any_perpendicular(ux, uy, uz)  # the radial direction on the axis
    for k in range(n):
        X, Y, Z = blk[_X + k], blk[_Y + k], blk[_Z + k]
        wx, wy, wz = X - ax, Y - ay, Z - az
        x = wx * ux + wy * uy + wz * uz
        vx, vy, vz = wx - x * ux, wy - x * uy, wz - x * uz
        y = math.sqrt(vx * vx + vy * vy + vz * vz)
        tang = x * c_ - y * s_
        at_a = tang <= 0.0
        sph = at_a | (tang >= Lc)  # nearest to the sphere at A or B, else the cone's side
        qx = wx if at_a else X - bx
        qy = wy if at_a else Y - by
        qz = wz if at_a else Z - bz
        d = math.sqrt(qx * qx + qy * qy + qz * qz)
        den = d if sph else y
        pos = den > 0.0
        inv = 1.0 / (den if pos else 1.0)
        inv = inv if pos else 0.0
        vx = vx * inv if pos else nx
        vy = vy * inv if pos else ny
        vz = vz * inv if pos else nz
        sd = d - (ra if at_a else rb) if sph else x * s_ + y * c_ - ra
        o0, o1, o2, o3 = blk[_SD + k], blk[_GX + k], blk[_GY + k], blk[_GZ + k]
        take = first or sd < o0
        blk[_SD + k] = sd if take else o0
        blk[_GX + k] = (qx * inv if sph else s_ * ux + c_ * vx) if take else o1
        blk[_GY + k] = (qy * inv if sph else s_ * uy + c_ * vy) if take else o2
        blk[_GZ + k] = (qz * inv if sph else s_ * uz + c_ * vz) if take else o3


@nb.njit(**_NBI)
def _point_min(prim, blk, n, first):
    """:func:`flesh.skeletons.prim_sdf` of a point primitive, as :func:`_segment_min`."""
    ax, ay, az, r0 = prim[1], prim[2], prim[3], prim[10]
    for k in range(n):
        dx, dy, dz = blk[_X + k] - ax, blk[_Y + k] - ay, blk[_Z + k] - az
        d = math.sqrt(dx * dx + dy * dy + dz * dz)
        pos = d > 0.0
        inv = 1.0 / (d if pos else 1.0)
        inv = inv if pos else 0.0
        sd = d - r0 if pos else -r0
        o0, o1, o2, o3 = blk[_SD + k], blk[_GX + k], blk[_GY + k], blk[_GZ + k]
        take = first or sd < o0
        blk[_SD + k] = sd if take else o0
        blk[_GX + k] = dx * inv if take else o1
        blk[_GY + k] = dy * inv if take else o2
        blk[_GZ + k] = dz * inv if take else o3


@nb.njit(**_NBI)
def _triangle_min(prim, blk, n, first):
    """:func:`flesh.skeletons.prim_sdf` of a triangle (its own lines, not the inlined
    prim_sdf: less code to compile), per point, as :func:`_segment_min`."""
    for k in range(n):
        px, py, pz = blk[_X + k], blk[_Y + k], blk[_Z + k]
        qx, qy, qz = closest_point_on_triangle(px, py, pz, prim[1], prim[2], prim[3], prim[4],
                                               prim[5], prim[6], prim[7], prim[8], prim[9])
        dx, dy, dz = px - qx, py - qy, pz - qz
        d = math.sqrt(dx * dx + dy * dy + dz * dz)
        inv = 1.0 / d if d > 0.0 else 0.0
        sd = d - prim[10] if d > 0.0 else -prim[10]
        if first or sd < blk[_SD + k]:
            blk[_SD + k] = sd
            blk[_GX + k], blk[_GY + k], blk[_GZ + k] = dx * inv, dy * inv, dz * inv


@nb.njit(**_NBI)
def prim_min(prim, blk, n, first):
    """The block's distances to one primitive of any kind (:func:`_segment_min`)."""
    if prim[0] == 1.0:
        _segment_min(prim, blk, n, first)
    elif prim[0] == 0.0:
        _point_min(prim, blk, n, first)
    else:
        _triangle_min(prim, blk, n, first)


@nb.njit(**_NBI)
def _add_at(S, blk, k, out, v, d):
    """Add a kernel value v and derivative d (0 where ``out``: beyond the support) with its
    gradient ``d grad sdf`` to point k of one group's sums S."""
    v = 0.0 if out else v
    d = 0.0 if out else d
    S[k] += v
    S[BLOCK + k] += d * blk[_GX + k]
    S[2 * BLOCK + k] += d * blk[_GY + k]
    S[3 * BLOCK + k] += d * blk[_GZ + k]


@nb.njit(**_NBI)
def poly_add(row, eps_s, blk, S, n):
    """:func:`flesh.field.kernel_eval` (poly family) of ``SD + e - eps`` at the block's
    points, added with its gradient ``F' grad sdf`` to one group's sums S (4 BLOCK,): a view
    (an offset of a runtime value in the loop's index would keep LLVM from vectorizing it)."""
    R, e, inv = row[4], row[2], row[10]
    a5, a6, a7, a8, a9 = row[5], row[6], row[7], row[8], row[9]
    for k in range(n):
        r = blk[_SD + k] + e - eps_s
        r = r if r > 0.0 else 0.0
        s = (R - r) * inv
        s2 = s * s
        inner = r < e
        v = a7 + a8 * r * r + a9 * r * r * r if inner else a5 * s2 * s + a6 * s2 * s2
        d = (2.0 * a8 * r + 3.0 * a9 * r * r if inner
             else -(3.0 * a5 * s2 + 4.0 * a6 * s2 * s) * inv)
        _add_at(S, blk, k, r >= R, v, d)


@nb.njit(**_NBI)
def wyvill_add(row, eps_s, blk, S, n):
    """:func:`flesh.field.kernel_eval` (Wyvill family), as :func:`poly_add`."""
    R, e, inv, a = row[4], row[2], row[10], row[5]
    for k in range(n):
        r = blk[_SD + k] + e - eps_s
        r = r if r > 0.0 else 0.0
        q = r * inv
        q2 = q * q
        v = a * (1.0 - 22.0 / 9.0 * q2 + 17.0 / 9.0 * q2 * q2 - 4.0 / 9.0 * q2 * q2 * q2)
        d = a * (-44.0 / 9.0 * q + 68.0 / 9.0 * q2 * q - 24.0 / 9.0 * q2 * q2 * q) * inv
        _add_at(S, blk, k, r >= R, v, d)


@nb.njit(**_NBI)
def _fill4(S, a, n):
    for k in range(n):
        S[k] = a
        S[BLOCK + k] = 0.0
        S[2 * BLOCK + k] = 0.0
        S[3 * BLOCK + k] = 0.0


@nb.njit(**_NB)
def block_sums(L, slot, W, nr, ng, n):
    """The group sums (W.sums, ``4 BLOCK`` entries per cell-local group) at the block's
    points of one cell, whose skeleton runs are ``W.run0/run1/run_s[:nr]``. A call of its
    own: LLVM vectorizes its loops only outside the big caller."""
    blk, S = W.block, W.sums
    for g in range(ng):  # the block's n points only: a fixed 4 BLOCK costs small blocks
        _fill4(S[g * 4 * BLOCK:(g + 1) * 4 * BLOCK], 0.0, n)
    for r in range(nr):
        s = W.run_s[r]
        t0, t1 = W.run0[r], W.run1[r]
        prim_min(L.prims[L.cell_items[t0]], blk, n, True)
        for t in range(t0 + 1, t1):
            prim_min(L.prims[L.cell_items[t]], blk, n, False)
        g = 0
        while W.lgroups[g] != slot[s]:
            g += 1
        Sg = S[g * 4 * BLOCK:(g + 1) * 4 * BLOCK]
        if L.kern[s, 0] == 0.0:
            poly_add(L.kern[s], L.eps[s], blk, Sg, n)
        else:
            wyvill_add(L.kern[s], L.eps[s], blk, Sg, n)


@nb.njit(**_NBI)
def _hood_sum(adj, a, W, ng, n):
    """Neighbourhood a's sums at the block's points into W.acc (a < 0: a zero one), in
    increasing group order as :func:`flesh.field.blended_max` sums them."""
    A = W.acc
    _fill4(A, 0.0, n)
    if a < 0:
        return
    for g in range(ng):
        w = adj[W.lgroups[g], a]
        if w != 0.0:  # the per-point path adds an exact 0 here
            _add_scaled(A, W.sums[g * 4 * BLOCK:(g + 1) * 4 * BLOCK], w, n)


@nb.njit(**_NBI)
def _add_scaled(A, T, w, n):
    """A += T w over the four rows (T a view: see :func:`poly_add`)."""
    for k in range(n):
        A[k] += T[k] * w
        A[BLOCK + k] += w * T[BLOCK + k]
        A[2 * BLOCK + k] += w * T[2 * BLOCK + k]
        A[3 * BLOCK + k] += w * T[3 * BLOCK + k]


@nb.njit(**_NBI)
def _keep_max(A, src, dst, n):
    """dst = A where A's value beats src's, else src (the first on a tie stays): a store to
    another buffer than the one read, so it is a plain vector store (see _segment_min)."""
    for k in range(n):
        a0, a1, a2, a3 = A[k], A[BLOCK + k], A[2 * BLOCK + k], A[3 * BLOCK + k]
        b0, b1, b2, b3 = src[k], src[BLOCK + k], src[2 * BLOCK + k], src[3 * BLOCK + k]
        take = a0 > b0
        dst[k] = a0 if take else b0
        dst[BLOCK + k] = a1 if take else b1
        dst[2 * BLOCK + k] = a2 if take else b2
        dst[3 * BLOCK + k] = a3 if take else b3


@nb.njit(**_NB)
def block_blend(adj, W, ng, nc, n):
    """Section 5.1's blended max at the block's points: the largest neighbourhood sum over
    the cell's candidates (:func:`cell_lists`), first on a tie, and its gradient; summed in
    increasing group order, as :func:`flesh.field.blended_max`. Returns which buffer holds
    it (0: W.best, 1: W.best2, 2: W.acc; ``4 BLOCK`` entries: value, gradient)."""
    if adj.shape[0] == 1:  # one group: its sum, as part_field_at returns it
        _fill4(W.best, 0.0, n)
        if ng:
            for k in range(4 * BLOCK):
                W.best[k] = W.sums[k]
        return 0
    if nc == 1:
        _hood_sum(adj, W.cands[0], W, ng, n)
        return 2
    _fill4(W.best, -np.inf, n)
    for ci in range(nc):
        _hood_sum(adj, W.cands[ci], W, ng, n)
        if ci % 2 == 0:
            _keep_max(W.acc, W.best, W.best2, n)
        else:
            _keep_max(W.acc, W.best2, W.best, n)
    return nc % 2


@nb.njit(**_NB)
def _insert_sorted(lst, n, v):
    """Insert v into the increasing list lst[:n] unless present; returns the new length."""
    i = 0
    while i < n and lst[i] < v:
        i += 1
    if i < n and lst[i] == v:
        return n
    for q in range(n, i, -1):
        lst[q] = lst[q - 1]
    lst[i] = v
    return n + 1


@nb.njit(**_NB)
def cell_lists(L, slot, adj, t0, t1, W):
    """A cell's skeleton runs (entries [t0, t1) with ``slot >= 0``; a skeleton's entries are
    adjacent), its part-local groups and the candidate neighbourhoods
    (:func:`_hood_list`). Returns (runs, groups, candidates)."""
    nr = 0
    ng = np.int64(0)  # not Literal[int](0): one specialisation of _insert_sorted
    for t in range(t0, t1):
        s = L.prim_skel[L.cell_items[t]]
        if slot[s] < 0:
            continue
        if nr > 0 and W.run_s[nr - 1] == s:
            W.run1[nr - 1] = t + 1
            continue
        W.run_s[nr], W.run0[nr], W.run1[nr] = s, t, t + 1
        nr += 1
        ng = _insert_sorted(W.lgroups, ng, slot[s])
    return nr, ng, _hood_list(adj, W, ng)


@nb.njit(**_NBI)
def _hood_list(adj, W, ng):
    """The neighbourhoods that can win the blend in a cell whose groups are
    ``W.lgroups[:ng]`` (:func:`undominated_hoods`, an all-zero one as ``-1 - a``), into
    ``W.cands``; returns their number."""
    return undominated_hoods(adj, W.lgroups, ng, W.cands, W.hmask, True)


@nb.njit(**_NBI)
def undominated_hoods(adj, groups, ng, out, mask, encode_zero):
    """The closed neighbourhoods a (section 5.1) that can win the blended max where only the
    groups ``groups[:ng]`` (increasing) are non-zero, increasing, into ``out`` (>= g,) int64
    (scratch ``mask`` (>= g,) int64); returns their number.

    Each neighbourhood is reduced to the listed groups it holds (a bit mask). Undeformed
    group sums are >= 0, so a neighbourhood whose set lies inside another's never sums more;
    where they tie, the groups in the difference are all 0 there (a kernel is 0 exactly
    where its derivative is), so the larger one has the same value and, up to the sign of
    zero, the same gradient. Kept: the neighbourhoods whose set no other one's strictly
    contains, the first of equal sets; if none holds a listed group, the first one (an exact
    0 sum; as ``-1 - a`` with ``encode_zero``). With more than 62 groups listed (masks
    overflow) every neighbourhood that holds one is kept, and the first that holds none.
    """
    nh = 0
    zero = -1
    for a in range(adj.shape[0]):
        m = np.int64(0)
        for g in range(ng):
            if adj[groups[g], a] != 0.0:
                m |= np.int64(1) << min(g, 62)
        if m != 0:
            out[nh] = a
            mask[nh] = m
            nh += 1
        elif zero < 0:
            zero = a
    code = -1 - zero if encode_zero else zero
    if nh == 0:
        out[0] = code
        return 1
    if ng > 62:  # no pruning: the zero neighbourhood keeps its place among the others
        if zero < 0:
            return nh
        i = nh
        while i > 0 and out[i - 1] > zero:
            out[i] = out[i - 1]
            i -= 1
        out[i] = code
        return nh + 1
    nc = 0
    for i in range(nh):
        mi = mask[i]
        keep = True
        for j in range(nh):
            mj = mask[j]
            if j != i and (mi & ~mj) == 0 and (mi != mj or j < i):
                keep = False
                break
        if keep:  # nc <= i: the rows not yet visited stay in place
            out[nc] = out[i]
            nc += 1
    return nc


@nb.njit(**_NB)
def _cell_fields(points, L, slot, adj, idx, t0, t1, W, out_f, out_g):
    """The part field at the points ``idx`` of one cell (entries [t0, t1)), block by block."""
    nr, ng, nc = cell_lists(L, slot, adj, t0, t1, W)
    blk = W.block
    for q0 in range(0, idx.shape[0], BLOCK):
        n = min(BLOCK, idx.shape[0] - q0)
        for k in range(n):
            m = idx[q0 + k]
            blk[_X + k], blk[_Y + k], blk[_Z + k] = points[m, 0], points[m, 1], points[m, 2]
        nv = -(-n // LANES) * LANES  # whole vectors: copies of the last point after n
        for k in range(n, nv):
            blk[_X + k], blk[_Y + k], blk[_Z + k] = blk[_X + n - 1], blk[_Y + n - 1], \
                blk[_Z + n - 1]
        block_sums(L, slot, W, nr, ng, nv)
        which = block_blend(adj, W, ng, nc, nv)
        B = W.best if which == 0 else (W.best2 if which == 1 else W.acc)
        for k in range(n):
            m = idx[q0 + k]
            out_f[m] = B[k]
            out_g[m, 0], out_g[m, 1], out_g[m, 2] = B[BLOCK + k], B[2 * BLOCK + k], \
                B[3 * BLOCK + k]


@nb.njit(**_NB)
def part_fields_into(points, L, slot, adj, boxes, W, out_f, out_g):
    """The undeformed field of a part (layer arrays L, skeleton slots ``slot``, closed
    adjacency ``adj``: the fields of a :class:`~flesh.layout.PartField`) at every point
    outside the deformation ``boxes`` (K, 6), into ``out_f`` (M,), ``out_g`` (M, 3). Takes
    the arrays, not the bundle: its nested deformation tables cost compilation here.

    Returns:
        (lo, hi): the points inside a box are ``W.order[lo:hi]``, left for the caller.
    """
    sort_by_cell(points, L.geo, L.dims, boxes, W.counts, W.order, W.cell)
    ncell = L.dims[0] * L.dims[1] * L.dims[2]
    lo = 0
    for c in range(ncell + 1):
        hi = W.counts[c]
        if c < ncell and hi > lo:
            _cell_fields(points, L, slot, adj, W.order[lo:hi], L.cell_start[c],
                         L.cell_start[c + 1], W, out_f, out_g)
        elif c == ncell:
            for m in W.order[lo:hi]:  # outside the grid: no skeleton reaches them
                out_f[m] = 0.0
                out_g[m, 0] = 0.0
                out_g[m, 1] = 0.0
                out_g[m, 2] = 0.0
        lo = hi
    return lo, W.counts[ncell + 1]

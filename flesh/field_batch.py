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

from flesh.layout import BLK_D, BLK_G, BLK_SD, BLK_V, BLK_WIDTH, BLK_X, BLOCK, INLINED, FieldWork
from flesh.skeletons import _any_perpendicular, closest_point_on_triangle

_NB = dict(cache=True, _nrt=False, error_model="numpy")
_NBI = dict(cache=True, **INLINED, error_model="numpy")


def make_work(n_cells: int, n_prims: int, n_groups: int, n_points: int) -> FieldWork:
    """Scratch for :func:`part_fields_into` (shapes in :class:`~flesh.layout.FieldWork`)."""
    i64 = np.int64
    return FieldWork(np.zeros(n_cells + 3, i64), np.zeros(n_points, i64),
                     np.zeros(n_points, i64), np.zeros(n_prims + 1, i64),
                     np.zeros(n_prims + 1, i64), np.zeros(n_prims + 1, i64),
                     np.zeros(n_groups + 1, i64), np.zeros(n_groups + 1, i64),
                     np.zeros((BLK_WIDTH, BLOCK)), np.zeros((n_groups, 4, BLOCK)),
                     np.zeros((4, BLOCK)), np.zeros((4, BLOCK)))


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
    for m in range(points.shape[0]):
        px, py, pz = points[m, 0], points[m, 1], points[m, 2]
        i = int(math.floor((px - geo[0]) * inv_h))
        j = int(math.floor((py - geo[1]) * inv_h))
        k = int(math.floor((pz - geo[2]) * inv_h))
        c = ncell
        if 0 <= i < dims[0] and 0 <= j < dims[1] and 0 <= k < dims[2]:
            c = (i * dims[1] + j) * dims[2] + k
        if boxes.shape[0] and _in_boxes(px, py, pz, boxes):
            c = ncell + 1
        cell[m] = c
        counts[c + 1] += 1
    for c in range(ncell + 2):
        counts[c + 1] += counts[c]
    for m in range(points.shape[0]):
        c = cell[m]
        order[counts[c]] = m
        counts[c] += 1


@nb.njit(**_NBI)
def _segment_min(prim, blk, n):
    """:func:`flesh.skeletons.prim_sdf` of a round-cone segment at the block's points, kept
    where it is below ``blk[BLK_SD]`` (the first of equals wins, as in eval_point)."""
    ax, ay, az = prim[1], prim[2], prim[3]
    bx, by, bz = prim[4], prim[5], prim[6]  # read before the loop: prim may alias blk
    ra, rb = prim[10], prim[11]
    ux, uy, uz = prim[12], prim[13], prim[14]
    s_, c_ = prim[16], prim[17]
    Lc = prim[15] * c_
    nx, ny, nz = _any_perpendicular(ux, uy, uz)  # the radial direction on the axis
    X, Y, Z, SD = blk[BLK_X], blk[BLK_X + 1], blk[BLK_X + 2], blk[BLK_SD]
    GX, GY, GZ = blk[BLK_G], blk[BLK_G + 1], blk[BLK_G + 2]
    for k in range(n):
        wx, wy, wz = X[k] - ax, Y[k] - ay, Z[k] - az
        x = wx * ux + wy * uy + wz * uz
        vx, vy, vz = wx - x * ux, wy - x * uy, wz - x * uz
        y = math.sqrt(vx * vx + vy * vy + vz * vz)
        tang = x * c_ - y * s_
        at_a = tang <= 0.0
        sph = at_a | (tang >= Lc)  # nearest to the sphere at A or B, else the cone's side
        qx = wx if at_a else X[k] - bx
        qy = wy if at_a else Y[k] - by
        qz = wz if at_a else Z[k] - bz
        d = math.sqrt(qx * qx + qy * qy + qz * qz)
        den = d if sph else y
        pos = den > 0.0
        inv = 1.0 / (den if pos else 1.0)
        inv = inv if pos else 0.0
        vx = vx * inv if pos else nx
        vy = vy * inv if pos else ny
        vz = vz * inv if pos else nz
        sd = d - (ra if at_a else rb) if sph else x * s_ + y * c_ - ra
        take = sd < SD[k]
        SD[k] = sd if take else SD[k]
        GX[k] = (qx * inv if sph else s_ * ux + c_ * vx) if take else GX[k]
        GY[k] = (qy * inv if sph else s_ * uy + c_ * vy) if take else GY[k]
        GZ[k] = (qz * inv if sph else s_ * uz + c_ * vz) if take else GZ[k]


@nb.njit(**_NBI)
def _point_min(prim, blk, n):
    """:func:`flesh.skeletons.prim_sdf` of a point primitive, as :func:`_segment_min`."""
    ax, ay, az, r0 = prim[1], prim[2], prim[3], prim[10]
    X, Y, Z, SD = blk[BLK_X], blk[BLK_X + 1], blk[BLK_X + 2], blk[BLK_SD]
    GX, GY, GZ = blk[BLK_G], blk[BLK_G + 1], blk[BLK_G + 2]
    for k in range(n):
        dx, dy, dz = X[k] - ax, Y[k] - ay, Z[k] - az
        d = math.sqrt(dx * dx + dy * dy + dz * dz)
        pos = d > 0.0
        inv = 1.0 / (d if pos else 1.0)
        inv = inv if pos else 0.0
        sd = d - r0 if pos else -r0
        take = sd < SD[k]
        SD[k] = sd if take else SD[k]
        GX[k] = dx * inv if take else GX[k]
        GY[k] = dy * inv if take else GY[k]
        GZ[k] = dz * inv if take else GZ[k]


@nb.njit(**_NBI)
def _triangle_min(prim, blk, n):
    """:func:`flesh.skeletons.prim_sdf` of a triangle (its own lines, not the inlined
    prim_sdf: less code to compile), per point, as :func:`_segment_min`."""
    for k in range(n):
        px, py, pz = blk[BLK_X, k], blk[BLK_X + 1, k], blk[BLK_X + 2, k]
        qx, qy, qz = closest_point_on_triangle(px, py, pz, prim[1], prim[2], prim[3], prim[4],
                                               prim[5], prim[6], prim[7], prim[8], prim[9])
        dx, dy, dz = px - qx, py - qy, pz - qz
        d = math.sqrt(dx * dx + dy * dy + dz * dz)
        inv = 1.0 / d if d > 0.0 else 0.0
        sd = d - prim[10] if d > 0.0 else -prim[10]
        if sd < blk[BLK_SD, k]:
            blk[BLK_SD, k] = sd
            blk[BLK_G, k], blk[BLK_G + 1, k], blk[BLK_G + 2, k] = dx * inv, dy * inv, dz * inv


@nb.njit(**_NBI)
def _poly_block(row, eps_s, blk, n):
    """:func:`flesh.field.kernel_eval` (poly family) of ``blk[BLK_SD] + e - eps`` into
    BLK_V, BLK_D."""
    R, e, inv = row[4], row[2], row[10]
    a5, a6, a7, a8, a9 = row[5], row[6], row[7], row[8], row[9]
    SD, V, D = blk[BLK_SD], blk[BLK_V], blk[BLK_D]
    for k in range(n):
        r = SD[k] + e - eps_s
        r = r if r > 0.0 else 0.0
        s = (R - r) * inv
        s2 = s * s
        inner = r < e
        v = a7 + a8 * r * r + a9 * r * r * r if inner else a5 * s2 * s + a6 * s2 * s2
        d = (2.0 * a8 * r + 3.0 * a9 * r * r if inner
             else -(3.0 * a5 * s2 + 4.0 * a6 * s2 * s) * inv)
        out = r >= R
        V[k] = 0.0 if out else v
        D[k] = 0.0 if out else d


@nb.njit(**_NBI)
def _wyvill_block(row, eps_s, blk, n):
    """:func:`flesh.field.kernel_eval` (Wyvill family), as :func:`_poly_block`."""
    R, e, inv, a = row[4], row[2], row[10], row[5]
    SD, V, D = blk[BLK_SD], blk[BLK_V], blk[BLK_D]
    for k in range(n):
        r = SD[k] + e - eps_s
        r = r if r > 0.0 else 0.0
        q = r * inv
        q2 = q * q
        v = a * (1.0 - 22.0 / 9.0 * q2 + 17.0 / 9.0 * q2 * q2 - 4.0 / 9.0 * q2 * q2 * q2)
        d = a * (-44.0 / 9.0 * q + 68.0 / 9.0 * q2 * q - 24.0 / 9.0 * q2 * q2 * q) * inv
        out = r >= R
        V[k] = 0.0 if out else v
        D[k] = 0.0 if out else d


@nb.njit(**_NBI)
def _fill4(S, a, n):
    for k in range(n):
        S[0, k] = a
        S[1, k] = 0.0
        S[2, k] = 0.0
        S[3, k] = 0.0


@nb.njit(**_NBI)
def _accumulate(S, blk, n):
    """Add the skeleton's value and gradient ``F' grad sdf`` to a group's sums S (4, n)."""
    V, D = blk[BLK_V], blk[BLK_D]
    GX, GY, GZ = blk[BLK_G], blk[BLK_G + 1], blk[BLK_G + 2]
    for k in range(n):
        S[0, k] += V[k]
        S[1, k] += D[k] * GX[k]
        S[2, k] += D[k] * GY[k]
        S[3, k] += D[k] * GZ[k]


@nb.njit(**_NB)
def block_sums(L, slot, W, nr, ng, n):
    """The group sums (W.sums[:ng]) at the block's points of one cell, whose skeleton runs
    are ``W.run0/run1/run_s[:nr]``. A call of its own: LLVM vectorizes its loops only
    outside the big caller."""
    blk = W.block
    for g in range(ng):
        _fill4(W.sums[g], 0.0, n)
    for r in range(nr):
        s = W.run_s[r]
        for k in range(n):
            blk[BLK_SD, k] = np.inf
        for t in range(W.run0[r], W.run1[r]):
            prim = L.prims[L.cell_items[t]]
            if prim[0] == 1.0:
                _segment_min(prim, blk, n)
            elif prim[0] == 0.0:
                _point_min(prim, blk, n)
            else:
                _triangle_min(prim, blk, n)
        if L.kern[s, 0] == 0.0:
            _poly_block(L.kern[s], L.eps[s], blk, n)
        else:
            _wyvill_block(L.kern[s], L.eps[s], blk, n)
        g = 0
        while W.lgroups[g] != slot[s]:
            g += 1
        _accumulate(W.sums[g], blk, n)


@nb.njit(**_NB)
def block_blend(adj, W, ng, nc, n):
    """Section 5.1's blended max at the block's points (into W.best): the largest
    neighbourhood sum over the cell's candidates (:func:`cell_lists`), first on a tie, and
    its gradient; summed in increasing group order, as :func:`flesh.field.blended_max`."""
    S, B = W.acc, W.best
    if adj.shape[0] == 1:  # one group: its sum, as part_field_at returns it
        _fill4(B, 0.0, n)
        if ng:
            for q in range(4):
                for k in range(n):
                    B[q, k] = W.sums[0, q, k]
        return
    _fill4(B, -np.inf, n)
    for ci in range(nc):
        a = W.cands[ci]
        _fill4(S, 0.0, n)
        if a >= 0:
            for g in range(ng):
                w = adj[W.lgroups[g], a]
                if w != 0.0:  # the per-point path adds an exact 0 here
                    T = W.sums[g]
                    for k in range(n):
                        S[0, k] += T[0, k] * w
                        S[1, k] += w * T[1, k]
                        S[2, k] += w * T[2, k]
                        S[3, k] += w * T[3, k]
        for k in range(n):
            take = S[0, k] > B[0, k]
            B[0, k] = S[0, k] if take else B[0, k]
            B[1, k] = S[1, k] if take else B[1, k]
            B[2, k] = S[2, k] if take else B[2, k]
            B[3, k] = S[3, k] if take else B[3, k]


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
    adjacent), its part-local groups and the candidate neighbourhoods: every a that one of
    those groups reaches, and the first a none reaches (``-1 - a``, an exact 0 sum: all
    the others equal it and never win a tie). Returns (runs, groups, candidates)."""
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
    nc = 0
    zero = False
    for a in range(adj.shape[0]):
        hit = False
        for g in range(ng):
            hit = hit or adj[W.lgroups[g], a] != 0.0
        if hit or not zero:
            W.cands[nc] = a if hit else -1 - a
            nc += 1
            zero = zero or not hit
    return nr, ng, nc


@nb.njit(**_NB)
def _cell_fields(points, L, slot, adj, idx, t0, t1, W, out_f, out_g):
    """The part field at the points ``idx`` of one cell (entries [t0, t1)), block by block."""
    nr, ng, nc = cell_lists(L, slot, adj, t0, t1, W)
    blk, B = W.block, W.best
    for q0 in range(0, idx.shape[0], BLOCK):
        n = min(BLOCK, idx.shape[0] - q0)
        for k in range(n):
            m = idx[q0 + k]
            blk[BLK_X, k], blk[BLK_X + 1, k], blk[BLK_X + 2, k] = (points[m, 0], points[m, 1],
                                                                   points[m, 2])
        block_sums(L, slot, W, nr, ng, n)
        block_blend(adj, W, ng, nc, n)
        for k in range(n):
            m = idx[q0 + k]
            out_f[m] = B[0, k]
            out_g[m, 0], out_g[m, 1], out_g[m, 2] = B[1, k], B[2, k], B[3, k]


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

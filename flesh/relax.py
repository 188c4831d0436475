"""Tangential relaxation of a tracked skin where its edges stretch (after the projection).

A tracked skin's vertices are carried by their frames and projected onto the isosurface one
by one (:class:`flesh.polygonize.TrackedSkin`); where the surface grows more than the carry
does (the fillet that the blend of upper arm and forearm puts in a bent elbow's crease,
section 5.1), neighbouring vertices are projected apart along diverging gradients and their
edges stretch. Implicit skinning (Vaillant et al., "Implicit skinning", SIGGRAPH 2013)
follows the projection by a tangential relaxation; here the relaxation pulls each edge
toward its rest length: near edges stretched past a threshold, a few Gauss-Seidel sweeps
move each vertex, within its tangent plane, to the weighted mean of the positions its
neighbours ask for (neighbour j asks for ``x_j + L_ij u_ji``, weight ``1 / L_ij^2`` so that
equal strains pull equally: a short edge is not overstretched by its long neighbours), and
the moved vertices are projected back onto their sheets by the caller.

Must not import mujoco, rerun, skimage or trimesh.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from flesh.layout import INLINED_NRT


def neighbours(edges: np.ndarray, rest_length: np.ndarray, n_vertices: int):
    """Each vertex's neighbours and rest lengths, compressed rows.

    Args:
        edges: (E, 2) int64 unique edges. rest_length: (E,) m. n_vertices: V.

    Returns:
        ((V + 1,) int64 row starts, (2E,) int64 neighbours, (2E,) rest lengths, m).
    """
    a = np.concatenate([edges[:, 0], edges[:, 1]])
    b = np.concatenate([edges[:, 1], edges[:, 0]])
    length = np.concatenate([rest_length, rest_length])
    order = np.lexsort((b, a))
    start = np.zeros(n_vertices + 1, dtype=np.int64)
    np.cumsum(np.bincount(a, minlength=n_vertices), out=start[1:])
    return start, np.ascontiguousarray(b[order]), np.ascontiguousarray(length[order])


def weights(rest: np.ndarray) -> np.ndarray:
    """The weight ``1 / L^2`` of each neighbour entry (:func:`neighbours`' rest lengths L),
    for :func:`sweep`: computed once, not a division per entry and sweep (the same values)."""
    with np.errstate(divide="ignore"):  # a zero rest length: inf, as the division gave
        return 1.0 / (rest * rest)


def upper(start: np.ndarray, nbr: np.ndarray) -> np.ndarray:
    """Where each vertex's row of :func:`neighbours` passes the vertex itself: (V,) int64,
    the first entry ``k`` of row v with ``nbr[k] > v`` (a row is increasing), so that
    :func:`active` measures each edge once, from its lower end, without a branch."""
    V = len(start) - 1
    row = np.repeat(np.arange(V, dtype=np.int64), np.diff(start))
    below = np.bincount(row[nbr < row], minlength=V).astype(np.int64)
    return np.ascontiguousarray(start[:-1] + below)


@nb.njit(cache=True, error_model="numpy", _nrt=True)
def active(x, start, upper, nbr, rest, threshold, rings, carried, stretched):
    """Vertices within ``rings`` edges of an edge longer than ``threshold`` times its rest
    length, (m,) int64 increasing (empty when none is).

    ``upper``: :func:`upper` of ``start``, ``nbr``. ``carried``: (V,) int64 the rigid body
    each vertex was carried with since the last call (-1: projected anew); ``stretched``:
    (V,) bool, whether each vertex had an edge past the threshold at the last call,
    rewritten for every vertex. A vertex carried with the same body as all its neighbours
    keeps its edges' lengths (up to rounding), so its flag is read, not measured (a still
    body in contact: most of the mesh).
    """
    V = start.shape[0] - 1
    measure = _to_measure(start, nbr, carried)
    hit = _long_edges(x, start, upper, nbr, rest, threshold, measure)
    mark = np.zeros(V, dtype=np.int64)  # ring + 1 at which a vertex was reached, 0: not
    front = np.empty(V, dtype=np.int64)
    nf = 0
    for v in range(V):
        if measure[v]:
            stretched[v] = hit[v]
        if stretched[v]:
            mark[v] = 1
            front[nf] = v
            nf += 1
    lo = 0
    for r in range(rings):
        hi = nf
        for t in range(lo, hi):
            v = front[t]
            for k in range(start[v], start[v + 1]):
                j = nbr[k]
                if mark[j] == 0:
                    mark[j] = r + 2
                    front[nf] = j
                    nf += 1
        lo = hi
    # increasing: the marked vertices in index order (a scan, not np.sort(front[:nf]),
    # whose compiled quicksort cost about 1.8 s of a cold first run)
    out = np.empty(nf, dtype=np.int64)
    n = 0
    for v in range(V):
        if mark[v] != 0:
            out[n] = v
            n += 1
    return out


@nb.njit(cache=True, **INLINED_NRT, error_model="numpy")
def _long_edges(x, start, upper, nbr, rest, threshold, measure):
    """Whether each vertex has an edge longer than ``threshold`` times its rest length,
    (V,) bool, for the vertices ``measure`` marks (the others' entries are False, unread).

    With every vertex measured (none carried: a moving character), each edge is measured
    once, from its lower end (``upper``), and marks both ends: its squared length from
    either end is the same number (``a - b`` is ``-(b - a)`` exactly), as is its rest
    length, so the flags are those of measuring every row whole, which is what is done
    otherwise, for the measured rows only."""
    V = start.shape[0] - 1
    hit = np.zeros(V, dtype=np.bool_)
    every = True
    for v in range(V):
        if not measure[v]:
            every = False
            break
    if every:
        for v in range(V):
            px, py, pz = x[v, 0], x[v, 1], x[v, 2]
            for k in range(upper[v], start[v + 1]):
                j = nbr[k]
                dx, dy, dz = px - x[j, 0], py - x[j, 1], pz - x[j, 2]
                if dx * dx + dy * dy + dz * dz > (threshold * rest[k]) ** 2:
                    hit[v] = True
                    hit[j] = True
        return hit
    for v in range(V):
        if not measure[v]:
            continue
        px, py, pz = x[v, 0], x[v, 1], x[v, 2]
        h = False
        for k in range(start[v], start[v + 1]):
            j = nbr[k]
            dx, dy, dz = px - x[j, 0], py - x[j, 1], pz - x[j, 2]
            h |= dx * dx + dy * dy + dz * dz > (threshold * rest[k]) ** 2
        hit[v] = h
    return hit


@nb.njit(cache=True, **INLINED_NRT, error_model="numpy")
def _to_measure(start, nbr, carried):
    """Which vertices' edges :func:`active` measures, (V,) bool: all but those carried with
    the same body as all their neighbours. With one body among the carried vertices (a
    still scene, or a part moved as a whole) these are the projected vertices and their
    neighbours, found from the projected ones alone; with none carried, every vertex."""
    V = start.shape[0] - 1
    b0, one = -1, True
    for v in range(V):
        b = carried[v]
        if b >= 0 and b != b0:
            if b0 >= 0:
                one = False
                break
            b0 = b
    measure = np.ones(V, dtype=np.bool_)
    if b0 < 0:
        return measure
    if one:
        for v in range(V):
            measure[v] = carried[v] < 0
        for v in range(V):
            if carried[v] < 0:
                for k in range(start[v], start[v + 1]):
                    measure[nbr[k]] = True
        return measure
    for v in range(V):
        b = carried[v]
        kept = b >= 0
        if kept:
            for k in range(start[v], start[v + 1]):
                kept &= carried[nbr[k]] == b
        measure[v] = not kept
    return measure


@nb.njit(cache=True, _nrt=False, error_model="numpy")
def sweep(x, n, idx, start, nbr, rest, weight, sweeps, omega):
    """Gauss-Seidel sweeps over ``idx`` toward the rest lengths, moving in the tangent plane.

    Args:
        x: (V, 3) positions, m, moved in place (rows ``idx``). n: (V, 3) unit normals.
        idx: (m,) int64 vertices to move (the others hold).
        start, nbr, rest: :func:`neighbours`; weight: their :func:`weights`.
        sweeps: passes over ``idx``. omega: fraction of the step toward the mean taken.
    """
    for _ in range(sweeps):
        for t in range(idx.shape[0]):
            v = idx[t]
            px, py, pz = x[v, 0], x[v, 1], x[v, 2]
            sx = sy = sz = sw = 0.0
            for k in range(start[v], start[v + 1]):
                j = nbr[k]
                dx, dy, dz = px - x[j, 0], py - x[j, 1], pz - x[j, 2]
                ln = math.sqrt(dx * dx + dy * dy + dz * dz)
                if ln <= 0.0:
                    continue
                w = weight[k]
                s = rest[k] / ln
                sx += w * (x[j, 0] + s * dx)
                sy += w * (x[j, 1] + s * dy)
                sz += w * (x[j, 2] + s * dz)
                sw += w
            if sw <= 0.0:
                continue
            mx, my, mz = omega * (sx / sw - px), omega * (sy / sw - py), omega * (sz / sw - pz)
            d = mx * n[v, 0] + my * n[v, 1] + mz * n[v, 2]
            x[v, 0] = px + mx - d * n[v, 0]
            x[v, 1] = py + my - d * n[v, 1]
            x[v, 2] = pz + mz - d * n[v, 2]

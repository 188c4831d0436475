"""The implicit layer: f(P), grad f(P), territories, per part (sections 2.1, 4.1, 5.1).

:class:`Layer` holds the skeletons, their packed primitives in world frame, the translations
``eps`` of the volume controllers (section 4.2), the blending graph and the active contact
deformations (section 3, applied by :mod:`flesh.deform`). Every query goes through one
compiled evaluator, :func:`eval_point`, with *spatial culling*: a uniform grid over the
skeletons' supports lists, per cell, the primitives whose support reaches it, so a point
visits only those.

Field sign as in the paper: f decreases with distance, inside is ``f >= c``, the outward
normal is ``-grad f / |grad f|``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numba as nb
import numpy as np

from flesh.blending import BlendingGraph, build_graph
from flesh.deform import anisotropic_shape_at, empty_table, phi_at
from flesh.errors import SpecError
from flesh.field_batch import _insert_sorted, make_work, part_fields_into, undominated_hoods
from flesh.kernels import KERNEL_WIDTH
from flesh.layout import (
    CULL_A,
    CULL_AB,
    CULL_INV_AB2,
    CULL_R2,
    CULL_WIDTH,
    DEF_ANISO,
    DEF_C1,
    DEF_D2,
    DEF_GROUP,
    DEF_H,
    DEF_HI,
    DEF_KAPPA,
    DEF_KIND,
    DEF_LO,
    DEF_M,
    DEF_PARTNER,
    DEF_WIDTH,
    INLINED,
    INLINED_NRT,
    NOT_INLINED,
    DeformTable,
    LayerArrays,
    PartField,
    PartnerKind,
)
from flesh.obstacles import table_sdf_inline
from flesh.skeletons import (
    PRIM_WIDTH,
    Skeleton,
    _any_perpendicular,
    prim_sdf,
    primitives,
    transform_prims,
)

_MAX_CELLS_PER_AXIS = 48  # bounds the culling grid's memory; finer buys little
_CELL_PER_RADIUS = 0.5  # cell edge / median support radius: fewer candidates per point
# Supports are grown by a margin when the culling grid is built, so it is rebuilt only after
# a primitive moved (or its eps grew) that far. Every query pays for the margin (more cell
# entries pass the culling test): at 0.25 of the median falloff width R - e for every
# primitive the 100-point field benchmark took 21-25 ms, at 0.05 16-17 ms, without 15 ms
# (one run each, this machine). So each primitive gets its own: GRID_MARGIN_REL of the
# median R - e while it is still, and while it moves what it moved per update since the
# last build times a horizon common to all (Layer._moving_margins): at 0.05 for all, the
# default character rebuilt 5.4 times a frame (8 steps), its hands and feet moving 4-8 mm
# a step. Margins past a fraction of a primitive's own support reach cost more in queries
# than the rebuilds they save: fusion's particles, 0.1-0.3 of their reach for 8 updates,
# made its frame 7-31 % slower.
GRID_MARGIN_REL = 0.05
GRID_LOOKAHEAD = 8  # updates the margins cover at most
GRID_MARGIN_MAX_REL = 0.3  # of a primitive's support reach


@nb.njit(cache=True, **INLINED, error_model="numpy")
def kernel_eval(row, r):
    """F(r), F'(r) of one packed kernel (see :mod:`flesh.kernels`); r < 0 acts as 0."""
    if r < 0.0:
        r = 0.0
    R = row[4]
    if r >= R:
        return 0.0, 0.0
    inv = row[10]  # 1 / (R - e), or 1 / R
    if int(row[0]) == 0:
        e = row[2]
        if r >= e:
            s = (R - r) * inv
            s2 = s * s
            value = row[5] * s2 * s + row[6] * s2 * s2
            return value, -(3.0 * row[5] * s2 + 4.0 * row[6] * s2 * s) * inv
        return row[7] + row[8] * r * r + row[9] * r * r * r, 2.0 * row[8] * r + 3.0 * row[9] * r * r
    q = r * inv
    q2 = q * q
    a = row[5]
    v = a * (1.0 - 22.0 / 9.0 * q2 + 17.0 / 9.0 * q2 * q2 - 4.0 / 9.0 * q2 * q2 * q2)
    d = a * (-44.0 / 9.0 * q + 68.0 / 9.0 * q2 * q - 24.0 / 9.0 * q2 * q2 * q) * inv
    return v, d


@nb.njit(cache=True, **INLINED, error_model="numpy")
def _cell_index(x, n):
    """Cell index of a grid coordinate x (cells), clamped to [0, n - 1]; NaN gives 0.

    The clamp happens on the float: casting NaN or a value beyond int64 is undefined."""
    if not x >= 0.0:
        return 0
    if x >= n - 1:
        return n - 1
    return int(x)


@nb.njit(cache=True, _nrt=True, error_model="python")
def _median(x):
    """``np.median`` of a 1-D float array (NaN-free), by a Shell sort of a copy: NumPy's
    median compiles a partition-based selection that took ~5 s to compile, for arrays of
    tens to thousands of entries here."""
    a = x.copy()
    n = a.shape[0]
    gap = n // 2
    while gap > 0:
        for i in range(gap, n):
            v = a[i]
            j = i
            while j >= gap and a[j - gap] > v:
                a[j] = a[j - gap]
                j -= gap
            a[j] = v
        gap //= 2
    if n % 2:
        return a[n // 2]
    return (a[n // 2 - 1] + a[n // 2]) / 2.0


@nb.njit(cache=True, _nrt=True, error_model="python")
def build_grid(prims, prim_skel, kern, eps, margin, cell_rel, max_cells):
    """Uniform culling grid over the primitives' supports, each grown by ``margin``.

    Args:
        prims: (P, PRIM_WIDTH) world-frame primitives.
        prim_skel: (P,) int64 skeleton of each primitive.
        kern: (n, KERNEL_WIDTH) packed kernels.
        eps: (n,) translations, m.
        margin: (P,) m added to each primitive's support reach: the grid stays valid while
            no primitive's points move, and its skeleton's eps grows, by more than its
            margin in all (:class:`Layer`).
        cell_rel: cell edge / median support reach (smaller: fewer candidates per point,
            more cell entries).
        max_cells: cells per axis at most (bounds the grid's memory).

    Returns:
        (geo, dims, cell_start, cell_items, sph): ``geo = [ox, oy, oz, inv_h]`` (origin in m,
        1/cell edge in 1/m), ``dims`` (3,) int64, CSR arrays listing primitive indices per cell
        in increasing order (the cells within the support's bounding box whose bounding
        sphere the capsule below reaches: elsewhere the primitive's field is 0), and ``sph``
        (len(cell_items), CULL_WIDTH) per cell entry, a bounding capsule of the primitive's
        support (``CULL_*`` columns: a segment ``A, B - A`` with ``1 / |B - A|^2``, 0 for a
        point, and the squared radius; a triangle's bounding sphere as a point): the cheap
        test before a distance evaluation.
    """
    P = prims.shape[0]
    lo, hi, reach, sph = _support_bounds(prims, prim_skel, kern, eps, margin)
    geo = np.zeros(4)
    dims = np.ones(3, dtype=np.int64)
    if P == 0:
        return (geo, dims, np.zeros(2, dtype=np.int64), np.zeros(0, dtype=np.int64),
                np.zeros((0, CULL_WIDTH)))
    glo = np.empty(3)
    ghi = np.empty(3)
    for a in range(3):  # loops, not lo[:, a].min(): Numba's reductions cost ~1 s to compile
        glo[a], ghi[a] = lo[0, a], hi[0, a]
        for p in range(1, P):  # a NaN stays, as in .min() / .max()
            if lo[p, a] < glo[a] or lo[p, a] != lo[p, a]:
                glo[a] = lo[p, a]
            if hi[p, a] > ghi[a] or hi[p, a] != hi[p, a]:
                ghi[a] = hi[p, a]
    h = _median(reach) * cell_rel
    span = max(ghi[0] - glo[0], max(ghi[1] - glo[1], ghi[2] - glo[2]))
    h = max(h, span / max_cells, 1e-9)
    for a in range(3):  # clamped before the cast: a NaN or inf extent gives one cell
        dims[a] = max(1, _cell_index(np.ceil((ghi[a] - glo[a]) / h), max_cells + 1))
    geo[0], geo[1], geo[2], geo[3] = glo[0], glo[1], glo[2], 1.0 / h
    counts, items = _fill_cells(lo, hi, sph, glo, h, dims)
    item_sph = np.empty((items.shape[0], CULL_WIDTH))  # per cell entry: contiguous reads
    for t in range(items.shape[0]):
        for a in range(CULL_WIDTH):  # element-wise: a row assignment compiles a shape check
            item_sph[t, a] = sph[items[t], a]
    return geo, dims, counts, items, item_sph


@nb.njit(cache=True, **INLINED_NRT, error_model="numpy")
def _support_bounds(prims, prim_skel, kern, eps, margin):
    """Each primitive's support (:func:`build_grid`): (P, 3) box corners ``lo``, ``hi``
    (grown by ``margin`` (P,) m), (P,) reach (m, without the margin) and (P, CULL_WIDTH) bounding
    capsule (the segment itself for a segment, else the bounding sphere of its points)."""
    P = prims.shape[0]
    lo = np.empty((P, 3))
    hi = np.empty((P, 3))
    reach = np.empty(P)
    sph = np.zeros((P, CULL_WIDTH))
    for p in range(P):
        s = prim_skel[p]
        # sdf < R - e + eps is where the primitive's field is non-zero
        ext = max(prims[p, 10], prims[p, 11]) + kern[s, 4] - kern[s, 2] + eps[s]
        if ext < 0.0:
            ext = 0.0
        reach[p] = ext
        ext += margin[p]
        t = int(prims[p, 0])
        npts = 1 if t == 0 else (2 if t == 1 else 3)
        for a in range(3):
            mn = prims[p, 1 + a]
            mx = mn
            for j in range(1, npts):
                v = prims[p, 1 + 3 * j + a]
                mn = min(mn, v)
                mx = max(mx, v)
            lo[p, a] = mn - ext
            hi[p, a] = mx + ext
            sph[p, a] = 0.5 * (mn + mx)
        if t == 1:  # the segment itself: its support lies within ext of it
            ab2 = 0.0
            for a in range(3):
                sph[p, CULL_A + a] = prims[p, 1 + a]
                sph[p, CULL_AB + a] = prims[p, 4 + a] - prims[p, 1 + a]
                ab2 += sph[p, CULL_AB + a] ** 2
            sph[p, CULL_INV_AB2] = 1.0 / ab2 if ab2 > 0.0 else 0.0
            sph[p, CULL_R2] = ext * ext
            continue
        rad2 = 0.0  # a point or a triangle: the bounding sphere of its points
        for j in range(npts):
            d2 = 0.0
            for a in range(3):
                d2 += (prims[p, 1 + 3 * j + a] - sph[p, a]) ** 2
            rad2 = max(rad2, d2)
        sph[p, CULL_R2] = (math.sqrt(rad2) + ext) ** 2
    return lo, hi, reach, sph


@nb.njit(cache=True, **INLINED_NRT, error_model="numpy")
def _fill_cells(lo, hi, sph, glo, h, dims):
    """The CSR lists of :func:`build_grid`: ``(ncell + 1,)`` offsets and the primitive of
    each entry, increasing within a cell (two passes over the capsule tests, counting then
    filling: measured faster than one pass that keeps its hits and sorts them)."""
    P = lo.shape[0]
    ncell = dims[0] * dims[1] * dims[2]
    cell_rad = 0.5 * math.sqrt(3.0) * h * (1.0 + 1e-9)  # a cell's bounding sphere (+ slack)
    counts = np.zeros(ncell + 1, dtype=np.int64)
    items = np.empty(0, dtype=np.int64)
    fill = counts[:-1].copy()
    for pass_ in range(2):
        if pass_ == 1:
            for c in range(ncell):
                counts[c + 1] += counts[c]
            items = np.empty(counts[ncell], dtype=np.int64)
            fill = counts[:-1].copy()
        for p in range(P):
            cap = sph[p]
            lim2 = (math.sqrt(cap[CULL_R2]) + cell_rad) ** 2
            i0 = _cell_index((lo[p, 0] - glo[0]) / h, dims[0])
            j0 = _cell_index((lo[p, 1] - glo[1]) / h, dims[1])
            k0 = _cell_index((lo[p, 2] - glo[2]) / h, dims[2])
            i1 = _cell_index((hi[p, 0] - glo[0]) / h, dims[0])
            j1 = _cell_index((hi[p, 1] - glo[1]) / h, dims[1])
            k1 = _cell_index((hi[p, 2] - glo[2]) / h, dims[2])
            for i in range(i0, i1 + 1):
                for j in range(j0, j1 + 1):
                    for k in range(k0, k1 + 1):
                        if _dist2_to_axis(glo[0] + (i + 0.5) * h, glo[1] + (j + 0.5) * h,
                                          glo[2] + (k + 0.5) * h, cap) >= lim2:
                            continue  # the capsule misses the cell's bounding sphere
                        c = (i * dims[1] + j) * dims[2] + k
                        if pass_ == 0:
                            counts[c + 1] += 1
                        else:
                            items[fill[c]] = p
                            fill[c] += 1
    return counts, items


@nb.njit(cache=True, **INLINED, error_model="numpy")
def _dist2_to_axis(px, py, pz, cap):
    """Squared distance from P to a cell entry's capsule axis (a point for points and
    triangles): the segment ``A + t (B - A)``, t clamped to [0, 1]."""
    wx, wy, wz = px - cap[CULL_A], py - cap[CULL_A + 1], pz - cap[CULL_A + 2]
    ux, uy, uz = cap[CULL_AB], cap[CULL_AB + 1], cap[CULL_AB + 2]
    t = min(max((wx * ux + wy * uy + wz * uz) * cap[CULL_INV_AB2], 0.0), 1.0)
    wx, wy, wz = wx - t * ux, wy - t * uy, wz - t * uz
    return wx * wx + wy * wy + wz * wz


@nb.njit(cache=True, **INLINED, error_model="numpy")
def _culled(px, py, pz, cap):
    """True if P lies outside a cell entry's bounding capsule (its field is 0 there)."""
    return _dist2_to_axis(px, py, pz, cap) >= cap[CULL_R2]


@nb.njit(cache=True, _nrt=False, error_model="numpy")
def all_finite(a):
    """Every entry of a flat array finite (one pass; a NaN fails the comparison)."""
    for x in a:
        if not abs(x) < math.inf:
            return False
    return True


@nb.njit(cache=True, _nrt=False, error_model="numpy")
def _grid_drift(prims, grid_prims, eps, grid_eps, prim_skel, margin, drift):
    """Each primitive's drift since the culling grid was built into ``drift`` (P,) m: the
    largest move of its three points (columns 1-9 of ``prims`` (P, PRIM_WIDTH) against
    ``grid_prims`` (P, 9)) plus how far its skeleton's eps grew; True if every drift is
    within its ``margin`` (P,) m. The sums are NumPy's ``sqrt(((a - b) ** 2).sum())`` per
    point, in its order, so a rebuild is decided as before bit for bit."""
    ok = True
    for p in range(prims.shape[0]):
        m = 0.0
        for j in range(3):
            d2 = 0.0
            for a in range(3):
                x = prims[p, 1 + 3 * j + a] - grid_prims[p, 3 * j + a]
                d2 += x * x
            d = math.sqrt(d2)
            if d > m or d != d:  # NaN propagates, as in .max()
                m = d
        s = prim_skel[p]
        m += max(eps[s] - grid_eps[s], 0.0) if eps[s] == eps[s] else eps[s]
        drift[p] = m
        if not m <= margin[p]:
            ok = False
    return ok


@nb.njit(cache=True, **INLINED, error_model="numpy")
def eval_point(px, py, pz, geo, dims, cell_start, cell_items, sph, prims, prim_skel, kern, eps,
               skel_group, vals, grads):
    """Accumulate each group's own field sum and gradient at one point.

    Args:
        px, py, pz: the point, m.
        geo, dims, cell_start, cell_items, sph: the culling grid (:func:`build_grid`).
        prims, prim_skel, kern, eps: packed layer (world frame).
        skel_group: (n,) int64 output slot of each skeleton, -1 to ignore it.
        vals: (G,) accumulated field values (zeroed by the caller).
        grads: (G, 3) accumulated gradients.

    Returns:
        (dominant skeleton index or -1, its contribution): the territory (section 4.1) among
        the evaluated skeletons.
    """
    inv_h = geo[3]
    i = int(math.floor((px - geo[0]) * inv_h))
    j = int(math.floor((py - geo[1]) * inv_h))
    k = int(math.floor((pz - geo[2]) * inv_h))
    best_s = -1
    best_v = 0.0
    if i < 0 or j < 0 or k < 0 or i >= dims[0] or j >= dims[1] or k >= dims[2]:
        return best_s, best_v
    c = (i * dims[1] + j) * dims[2] + k
    cur = -1
    cur_sd = 0.0
    cgx = 0.0
    cgy = 0.0
    cgz = 0.0
    for t in range(cell_start[c], cell_start[c + 1] + 1):
        s = -1
        if t < cell_start[c + 1]:
            p = cell_items[t]
            s = prim_skel[p]
            if skel_group[s] < 0:
                continue
            if _culled(px, py, pz, sph[t]):
                continue
        if s != cur and cur >= 0:  # flush the previous skeleton (min over its primitives)
            row = kern[cur]
            v, d = kernel_eval(row, cur_sd + row[2] - eps[cur])
            if v != 0.0 or d != 0.0:
                g = skel_group[cur]
                vals[g] += v
                grads[g, 0] += d * cgx
                grads[g, 1] += d * cgy
                grads[g, 2] += d * cgz
                if v > best_v:
                    best_v = v
                    best_s = cur
        if s < 0:
            break
        r = prim_sdf(prims[p], px, py, pz)
        if s != cur or r[0] < cur_sd:
            cur = s
            cur_sd = r[0]
            cgx = r[1]
            cgy = r[2]
            cgz = r[3]
    return best_s, best_v


@nb.njit(cache=True, _nrt=False, error_model="numpy")
def _eval_points_into(points, geo, dims, cell_start, cell_items, sph, prims, prim_skel, kern, eps,
                      skel_group, vals, grads, dom):
    # no NRT: array arguments are passed without reference counting, which otherwise costs
    # more than the field itself (measured: ~100 ns per point)
    for m in range(points.shape[0]):
        s, _ = eval_point(points[m, 0], points[m, 1], points[m, 2], geo, dims, cell_start,
                          cell_items, sph, prims, prim_skel, kern, eps, skel_group, vals[m],
                          grads[m])
        dom[m] = s


def eval_points(points, geo, dims, cell_start, cell_items, sph, prims, prim_skel, kern, eps,
                skel_group, n_groups):
    """Batched :func:`eval_point`: (M, G) sums, (M, G, 3) gradients, (M,) territories."""
    M = points.shape[0]
    vals = np.zeros((M, n_groups))
    grads = np.zeros((M, n_groups, 3))
    dom = np.empty(M, dtype=np.int64)
    _eval_points_into(points, geo, dims, cell_start, cell_items, sph, prims, prim_skel, kern, eps,
                      skel_group, vals, grads, dom)
    return vals, grads, dom


@nb.njit(cache=True, **INLINED, error_model="numpy")
def eval_layer(px, py, pz, L, slot, vals, grads):
    """:func:`eval_point` with the layer as one :class:`~flesh.layout.LayerArrays` bundle."""
    return eval_point(px, py, pz, L.geo, L.dims, L.cell_start, L.cell_items, L.sph, L.prims,
                      L.prim_skel, L.kern, L.eps, slot, vals, grads)


_LAYER = int(PartnerKind.LAYER)
_OBSTACLE = int(PartnerKind.OBSTACLE)


@nb.njit(cache=True, **NOT_INLINED, error_model="numpy")
def _partner_sums(px, py, pz, L, D, pv, pg):
    """The undeformed sums of every partner slot at one point (``D.pslot`` over this layer,
    ``D.fslot`` over the foreign layers) into ``pv`` (S,), ``pg`` (S, 3). A call of its own,
    not inlined: it runs only inside deformation boxes, and keeping the two grid walks out
    of :func:`apply_deformations` cuts that kernel's compilation several-fold."""
    for a in range(pv.shape[0]):
        pv[a] = 0.0
        pg[a, 0] = 0.0
        pg[a, 1] = 0.0
        pg[a, 2] = 0.0
    eval_layer(px, py, pz, L, D.pslot, pv, pg)
    eval_layer(px, py, pz, D.foreign, D.fslot, pv, pg)


@nb.njit(cache=True, **NOT_INLINED, error_model="numpy")
def apply_deformations(px, py, pz, c, L, gslot, D, vals, grads):
    """Add the contact deformations (section 3) to the undeformed group sums at one point.

    Each row whose owner group has a slot (``gslot``) and whose box holds the point adds
    ``phi(x)`` and ``phi'(x) grad x`` (:func:`flesh.deform.phi_at`) to its owner's slot, in
    row order: an obstacle row reads the owner's value as it stands (``x = f1 + f2 - c``,
    ``f2 = c - kappa sdf``), a layer row its partner's *undeformed* sum (``x = f2``),
    evaluated once per point for every partner slot on the first row that needs it.

    Args:
        px, py, pz: the point, m.
        c: isovalue.
        L: this layer's :class:`~flesh.layout.LayerArrays` (the partner sums of LAYER rows).
        gslot: (n_groups,) int64 slot of each group in ``vals``, -1 if not evaluated.
        D: the :class:`~flesh.layout.DeformTable` (with its partner scratch).
        vals, grads: (G,), (G, 3) group sums and gradients, updated in place.
    """
    rows = D.rows
    partners = False
    for k in range(rows.shape[0]):
        row = rows[k]
        o = gslot[int(row[DEF_GROUP])]
        if o < 0 or not _in_row_box(px, py, pz, row):
            continue
        p, dp, gx, gy, gz, partners = _row_phi(px, py, pz, c, L, D, row, vals[o], grads[o, 0],
                                               grads[o, 1], grads[o, 2], partners)
        vals[o] += p
        grads[o, 0] += dp * gx
        grads[o, 1] += dp * gy
        grads[o, 2] += dp * gz


@nb.njit(cache=True, **INLINED, error_model="numpy")
def _in_row_box(px, py, pz, row):
    """Whether a deformation row's box holds P."""
    return (row[DEF_LO] <= px <= row[DEF_HI] and row[DEF_LO + 1] <= py <= row[DEF_HI + 1]
            and row[DEF_LO + 2] <= pz <= row[DEF_HI + 2])


@nb.njit(cache=True, **INLINED, error_model="numpy")
def _row_phi(px, py, pz, c, L, D, row, fv, fx, fy, fz, partners):
    """One deformation row's term at P on its owner's sums (fv; gradient fx, fy, fz) as
    :func:`apply_deformations` adds it: (phi, phi', the gradient phi' multiplies, whether
    the partner sums are now evaluated). An obstacle's distance inlined for a sphere
    (:func:`flesh.obstacles.table_sdf_inline`, the same values); ``partners``: whether
    ``D.pval``, ``D.pgrad`` already hold P's partner sums."""
    if int(row[DEF_KIND]) == _OBSTACLE:
        d, dx, dy, dz = table_sdf_inline(px, py, pz, D.obstacles, int(row[DEF_PARTNER]))
        kap = row[DEF_KAPPA]
        f2, g2x, g2y, g2z = c - kap * d, -kap * dx, -kap * dy, -kap * dz
        x = fv + f2 - c
        gx, gy, gz = fx + g2x, fy + g2y, fz + g2z
    else:
        if not partners:
            _partner_sums(px, py, pz, L, D, D.pval, D.pgrad)
            partners = True
        ps = int(row[DEF_PARTNER])
        x, g2x, g2y, g2z = D.pval[ps], D.pgrad[ps, 0], D.pgrad[ps, 1], D.pgrad[ps, 2]
        gx, gy, gz = g2x, g2y, g2z
    c1, m, h = anisotropic_shape_at(c, row[DEF_C1], row[DEF_M], row[DEF_H],
                                    row[DEF_ANISO] != 0.0, row[DEF_D2], row[DEF_D2 + 1],
                                    row[DEF_D2 + 2], -g2x, -g2y, -g2z)
    p, dp = phi_at(x, c, c1, m, h)
    return p, dp, gx, gy, gz, partners


@nb.njit(cache=True, **INLINED, error_model="numpy")
def group_sums_at(px, py, pz, L, slot, gslot, D, c, vals, grads):
    """Deformed group sums at one point (sections 2.1 and 3): zero, sum, deform.

    Args:
        px, py, pz: the point, m.
        L: the layer's :class:`~flesh.layout.LayerArrays`.
        slot: (n,) int64 output slot of each skeleton (its group's), -1 to ignore.
        gslot: (n_groups,) int64 the same per group, for the deformation rows.
        D: the layer's :class:`~flesh.layout.DeformTable`.
        c: isovalue.
        vals, grads: (G,), (G, 3) outputs.

    Returns:
        The dominant skeleton (territory, undeformed contributions) or -1.
    """
    for a in range(vals.shape[0]):
        vals[a] = 0.0
        grads[a, 0] = 0.0
        grads[a, 1] = 0.0
        grads[a, 2] = 0.0
    dom, _ = eval_layer(px, py, pz, L, slot, vals, grads)
    if D.rows.shape[0]:
        apply_deformations(px, py, pz, c, L, gslot, D, vals, grads)
    return dom


@nb.njit(cache=True, **INLINED, error_model="numpy")
def blended_max(vals, adj, touched, nt):
    """Section 5.1's blend: the largest closed-neighbourhood sum ``sum_b vals[b] adj[b, a]``
    over a, with only the groups ``touched[:nt]`` (increasing) contributing.

    Returns:
        (the sum, its neighbourhood a: the first on a tie, like ``np.argmax``).
    """
    best = -math.inf
    ba = 0
    for a in range(adj.shape[0]):
        s = 0.0
        for i in range(nt):
            s += vals[touched[i]] * adj[touched[i], a]
        if s > best:
            best = s
            ba = a
    return best, ba


@nb.njit(cache=True, **INLINED, error_model="numpy")
def part_field_at(px, py, pz, F):
    """A part's deformed field at one point: (f, gx, gy, gz) (section 5.1 over section 3).

    Args:
        px, py, pz: the point, m.
        F: the part's :class:`~flesh.layout.PartField`.

    The value is the largest closed-neighbourhood sum of the group sums (the first on a tie,
    like ``np.argmax``) and the gradient that neighbourhood's. Only the groups that
    contribute at the point enter the sums (the others add exact zeros).

    Inlined by LLVM (``forceinline``) into the hot loops only (band evaluation, batch
    queries, mesh normals): a call passes the bundles' ~35 arrays flattened by value, ~85 of
    ~360 ns per point on the bench character. Numba types and lowers it once; each caller
    pays only LLVM's optimisation of its copy, so rare paths still use
    :func:`part_field_call`.
    """
    group_sums_at(px, py, pz, F.layer, F.slot, F.gslot, F.deform, F.c, F.vals, F.grads)
    return _part_blend(F)


@nb.njit(cache=True, **INLINED, error_model="numpy")
def _part_blend(F):
    """Section 5.1's blend of the group sums in ``F.vals``, ``F.grads``: (f, gx, gy, gz)."""
    vals, grads, adj, touched = F.vals, F.grads, F.adj, F.touched
    G = adj.shape[0]
    if G == 1:
        return vals[0], grads[0, 0], grads[0, 1], grads[0, 2]
    nt = np.int64(0)  # not Literal[int](0): that would compile blended_max twice
    for b in range(G):
        if vals[b] != 0.0 or grads[b, 0] != 0.0 or grads[b, 1] != 0.0 or grads[b, 2] != 0.0:
            touched[nt] = b
            nt += 1
    return _blend_touched(vals, grads, adj, touched, nt)


@nb.njit(cache=True, **INLINED, error_model="numpy")
def _hood_gradient(grads, adj, touched, nt, ba):
    """The gradient of neighbourhood ``ba``'s sum over the groups ``touched[:nt]``."""
    gx = gy = gz = 0.0
    for i in range(nt):
        b = touched[i]
        w = adj[b, ba]
        gx += w * grads[b, 0]
        gy += w * grads[b, 1]
        gz += w * grads[b, 2]
    return gx, gy, gz


@nb.njit(cache=True, **INLINED, error_model="numpy")
def _blend_touched(vals, grads, adj, touched, nt):
    """Section 5.1's blend over the groups ``touched[:nt]`` (increasing; any other group's
    sums are 0): (f, gx, gy, gz), :func:`blended_max` and that neighbourhood's gradient."""
    best, ba = blended_max(vals, adj, touched, nt)
    gx, gy, gz = _hood_gradient(grads, adj, touched, nt, ba)
    return best, gx, gy, gz


# -- the per-point field from a candidate list (a point that moves little: Newton) ----------
@nb.njit(cache=True, **INLINED, error_model="numpy")
def point_cell(px, py, pz, L):
    """The culling-grid cell :func:`eval_point` reads for P, or -1 outside the grid."""
    inv_h = L.geo[3]
    i = int(math.floor((px - L.geo[0]) * inv_h))
    j = int(math.floor((py - L.geo[1]) * inv_h))
    k = int(math.floor((pz - L.geo[2]) * inv_h))
    if i < 0 or j < 0 or k < 0 or i >= L.dims[0] or j >= L.dims[1] or k >= L.dims[2]:
        return -1
    return (i * L.dims[1] + j) * L.dims[2] + k


@nb.njit(cache=True, **INLINED, error_model="numpy")
def cell_candidates(px, py, pz, L, slot, pad, out, groups):
    """The primitives of P's cell (with a ``slot``) whose bounding capsule grown by ``pad``
    (m) holds P, into ``out`` (>= P,) int64, increasing (a skeleton's adjacent), and their
    slots, increasing and once each, into ``groups`` (>= G,) int64.

    Every point Q of the same cell within ``pad`` of P has all the primitives that
    :func:`eval_point` does not cull at Q in the list (the distance to a capsule's axis
    changes by at most |Q - P|), so :func:`candidate_sums` there gives eval_point's sums.

    Returns:
        (number of candidates, number of groups, P's cell or -1 outside the grid).
    """
    c = point_cell(px, py, pz, L)
    if c < 0:
        return 0, 0, c
    n = 0
    ng = np.int64(0)  # not Literal[int](0): one specialisation of _insert_sorted
    for t in range(L.cell_start[c], L.cell_start[c + 1]):
        p = L.cell_items[t]
        g = slot[L.prim_skel[p]]
        if g < 0:
            continue
        cap = L.sph[t]
        r = math.sqrt(cap[CULL_R2]) + pad
        if _dist2_to_axis(px, py, pz, cap) < r * r:
            out[n] = p
            n += 1
            if ng == 0 or groups[ng - 1] != g:
                ng = _insert_sorted(groups, ng, g)
    return n, ng, c


@nb.njit(cache=True, **INLINED, error_model="numpy")
def _point_sdf_sel(prim, px, py, pz):
    """:func:`flesh.skeletons.prim_sdf` of a point primitive (sdf, gradient), with selects
    for branches: the same arithmetic, so the same values."""
    dx, dy, dz = px - prim[1], py - prim[2], pz - prim[3]
    d = math.sqrt(dx * dx + dy * dy + dz * dz)
    pos = d > 0.0
    inv = 1.0 / (d if pos else 1.0)
    inv = inv if pos else 0.0
    return (d - prim[10] if pos else -prim[10]), dx * inv, dy * inv, dz * inv


@nb.njit(cache=True, **INLINED, error_model="numpy")
def _segment_sdf_sel(prim, px, py, pz):
    """:func:`flesh.skeletons.prim_sdf` of a round-cone segment (sdf, gradient), with
    selects for the sphere/side branches: the same arithmetic, so the same values."""
    ux, uy, uz = prim[12], prim[13], prim[14]
    s_, c_ = prim[16], prim[17]
    wx, wy, wz = px - prim[1], py - prim[2], pz - prim[3]
    x = wx * ux + wy * uy + wz * uz
    vx, vy, vz = wx - x * ux, wy - x * uy, wz - x * uz
    y = math.sqrt(vx * vx + vy * vy + vz * vz)
    tang = x * c_ - y * s_
    at_a = tang <= 0.0
    sph = at_a | (tang >= prim[15] * c_)  # nearest to the sphere at A or B, else the side
    qx = wx if at_a else px - prim[4]
    qy = wy if at_a else py - prim[5]
    qz = wz if at_a else pz - prim[6]
    d = math.sqrt(qx * qx + qy * qy + qz * qz)
    den = d if sph else y
    pos = den > 0.0
    inv = 1.0 / (den if pos else 1.0)
    inv = inv if pos else 0.0
    if not (pos or sph):  # on the axis: any radial direction (measure zero)
        vx, vy, vz = _any_perpendicular(ux, uy, uz)
    else:
        vx, vy, vz = vx * inv, vy * inv, vz * inv
    if sph:
        return d - (prim[10] if at_a else prim[11]), qx * inv, qy * inv, qz * inv
    return x * s_ + y * c_ - prim[10], s_ * ux + c_ * vx, s_ * uy + c_ * vy, s_ * uz + c_ * vz


@nb.njit(cache=True, **INLINED, error_model="numpy")
def _kernel_sel(row, r):
    """:func:`kernel_eval` with selects for the pieces: the same values."""
    r = r if r > 0.0 else 0.0
    R, inv = row[4], row[10]
    if int(row[0]) == 0:
        e = row[2]
        s = (R - r) * inv
        s2 = s * s
        inner = r < e
        v = row[7] + row[8] * r * r + row[9] * r * r * r if inner else \
            row[5] * s2 * s + row[6] * s2 * s2
        d = 2.0 * row[8] * r + 3.0 * row[9] * r * r if inner else \
            -(3.0 * row[5] * s2 + 4.0 * row[6] * s2 * s) * inv
    else:
        v, d = kernel_eval(row, r)
    out = r >= R
    return (0.0 if out else v), (0.0 if out else d)


@nb.njit(cache=True, **NOT_INLINED, error_model="numpy")
def _prim_sdf_call(prim, px, py, pz):
    """:func:`flesh.skeletons.prim_sdf` (sdf, gradient) behind a call: triangles are rare,
    and an inlined copy of every piece in each caller costs compilation."""
    r = prim_sdf(prim, px, py, pz)
    return r[0], r[1], r[2], r[3]


@nb.njit(cache=True, **INLINED, error_model="numpy")
def candidate_sums(px, py, pz, L, slot, cand, n, vals, grads, single):
    """:func:`eval_point`'s group sums at P over the primitives ``cand[:n]`` only (from
    :func:`cell_candidates`), accumulated into ``vals`` (G,), ``grads`` (G, 3); with
    ``single`` (one group) they are returned instead, (f, gx, gy, gz), the arrays untouched.

    The same sums as eval_point's wherever the list holds every primitive it does not cull
    (the same skeletons in the same order, each the minimum over its primitives; a listed
    primitive eval_point culls adds an exact 0: its support does not reach P)."""
    cur = -1
    cur_sd = cgx = cgy = cgz = 0.0
    sv = sx = sy = sz = 0.0
    for t in range(n + 1):
        s = -1
        if t < n:
            p = cand[t]
            s = L.prim_skel[p]
        if s != cur and cur >= 0:  # flush the previous skeleton (min over its primitives)
            row = L.kern[cur]
            v, d = _kernel_sel(row, cur_sd + row[2] - L.eps[cur])
            if single:
                sv += v
                sx += d * cgx
                sy += d * cgy
                sz += d * cgz
            else:
                g = slot[cur]
                vals[g] += v
                grads[g, 0] += d * cgx
                grads[g, 1] += d * cgy
                grads[g, 2] += d * cgz
        if s < 0:
            break
        prim = L.prims[p]
        if prim[0] == 1.0:
            r0, r1, r2, r3 = _segment_sdf_sel(prim, px, py, pz)
        elif prim[0] == 0.0:
            r0, r1, r2, r3 = _point_sdf_sel(prim, px, py, pz)
        else:
            r0, r1, r2, r3 = _prim_sdf_call(prim, px, py, pz)
        take = s != cur or r0 < cur_sd
        cur = s
        cur_sd = r0 if take else cur_sd
        cgx = r1 if take else cgx
        cgy = r2 if take else cgy
        cgz = r3 if take else cgz
    return sv, sx, sy, sz


@nb.njit(cache=True, **INLINED, error_model="numpy")
def hood_candidates(adj, groups, ng, out, mask):
    """The closed neighbourhoods that can win the blend where only the groups
    ``groups[:ng]`` contribute (:func:`flesh.field_batch.undominated_hoods`: the others
    never sum more than one kept, and tie only with its value and gradient), increasing,
    into ``out`` (>= g,) int64 (scratch ``mask`` (>= g,) int64); returns their number.
    :func:`blended_max` over them alone gives what it gives over all (undeformed sums)."""
    return undominated_hoods(adj, groups, ng, out, mask, False)


@nb.njit(cache=True, **INLINED, error_model="numpy")
def _blend_hoods(vals, grads, adj, touched, nt, hoods, nh):
    """:func:`_blend_touched` over the neighbourhoods ``hoods[:nh]`` only
    (:func:`hood_candidates` of ``touched[:nt]``): the same (f, gx, gy, gz)."""
    best = -math.inf
    ba = np.int64(0)  # not Literal[int](0): one specialisation of _hood_gradient
    for q in range(nh):
        a = hoods[q]
        s = 0.0
        for i in range(nt):
            s += vals[touched[i]] * adj[touched[i], a]
        if s > best:
            best = s
            ba = a
    gx, gy, gz = _hood_gradient(grads, adj, touched, nt, ba)
    return best, gx, gy, gz


@nb.njit(cache=True, **INLINED, error_model="numpy")
def _deformed_at(px, py, pz, gslot, rows):
    """True if a deformation row of an evaluated group (``gslot``) has P in its box: where
    :func:`apply_deformations` changes the sums."""
    for k in range(rows.shape[0]):
        row = rows[k]
        if gslot[int(row[DEF_GROUP])] >= 0 and _in_row_box(px, py, pz, row):
            return True
    return False


@nb.njit(cache=True, **INLINED, error_model="numpy")
def part_field_cand(px, py, pz, F, cand, n, groups, ng, hoods, nh):
    """:func:`part_field_at` with the undeformed sums from a candidate list
    (:func:`cell_candidates`, valid at P; ``groups[:ng]`` its slots, ``hoods[:nh]`` their
    :func:`hood_candidates`): the same (f, gx, gy, gz) up to the sign of zero. Outside the
    deformation boxes only the listed groups are zeroed and blended over the listed
    neighbourhoods (the others' sums are 0 there); inside, the deformations (section 3) are
    applied and blended as in part_field_at (the bench's ball pressed into the character
    puts a tenth of the skin in its box: part_field_call there cost ~0.7 ms a frame)."""
    vals, grads = F.vals, F.grads
    rows = F.deform.rows
    if not (rows.shape[0] and _deformed_at(px, py, pz, F.gslot, rows)):
        if vals.shape[0] == 1:  # one group, undeformed: the sums stay in registers
            return candidate_sums(px, py, pz, F.layer, F.slot, cand, n, vals, grads, True)
        for i in range(ng):
            g = groups[i]
            vals[g] = 0.0
            grads[g, 0] = 0.0
            grads[g, 1] = 0.0
            grads[g, 2] = 0.0
        candidate_sums(px, py, pz, F.layer, F.slot, cand, n, vals, grads, False)
        return _blend_hoods(vals, grads, F.adj, groups, ng, hoods, nh)
    if vals.shape[0] == 1:  # one group, deformed: its sums and deformations in registers
        fv, gx, gy, gz = candidate_sums(px, py, pz, F.layer, F.slot, cand, n, vals, grads, True)
        return _deform_one(px, py, pz, F, fv, gx, gy, gz)
    for a in range(vals.shape[0]):
        vals[a] = 0.0
        grads[a, 0] = 0.0
        grads[a, 1] = 0.0
        grads[a, 2] = 0.0
    candidate_sums(px, py, pz, F.layer, F.slot, cand, n, vals, grads, False)
    apply_deformations(px, py, pz, F.c, F.layer, F.gslot, F.deform, vals, grads)
    return _part_blend(F)


@nb.njit(cache=True, **INLINED, error_model="numpy")
def _deform_one(px, py, pz, F, fv, gx, gy, gz):
    """:func:`apply_deformations` of a part with one group (slot 0), its sums (fv, gx, gy,
    gz) held in registers: the same terms in the same order, so the same values."""
    rows = F.deform.rows
    partners = False
    for k in range(rows.shape[0]):
        row = rows[k]
        if F.gslot[int(row[DEF_GROUP])] < 0 or not _in_row_box(px, py, pz, row):
            continue
        p, dp, hx, hy, hz, partners = _row_phi(px, py, pz, F.c, F.layer, F.deform, row, fv,
                                               gx, gy, gz, partners)
        fv += p
        gx += dp * hx
        gy += dp * hy
        gz += dp * hz
    return fv, gx, gy, gz


@nb.njit(cache=True, forceinline=False, _nrt=False, error_model="numpy")
def part_field_call(px, py, pz, F):
    """:func:`part_field_at` behind an ordinary call, for paths that are not hot (the
    projection's bracket and bisection fallback, surface distances), so they do not carry a
    copy of its code."""
    return part_field_at(px, py, pz, F)


@nb.njit(cache=True, _nrt=False, error_model="numpy")
def _group_sums_into(points, L, slot, gslot, D, c, vals, grads, dom):
    for m in range(points.shape[0]):
        dom[m] = group_sums_at(points[m, 0], points[m, 1], points[m, 2], L, slot, gslot, D, c,
                               vals[m], grads[m])


@nb.njit(cache=True, _nrt=False, error_model="numpy")
def _part_fields_into(points, F, boxes, W, out_f, out_g):
    """A part's field at many points: the batched evaluator (:mod:`flesh.field_batch`)
    outside the deformation boxes (K, 6), the per-point one inside them (called, not
    inlined: a second copy of part_field_at tripled this kernel's compilation)."""
    lo, hi = part_fields_into(points, F.layer, F.slot, F.adj, boxes, W, out_f, out_g)
    for q in range(lo, hi):
        m = W.order[q]
        out_f[m], out_g[m, 0], out_g[m, 1], out_g[m, 2] = part_field_call(
            points[m, 0], points[m, 1], points[m, 2], F)


def bundle_field(F, pts: np.ndarray):
    """The field and gradient of a :class:`~flesh.layout.PartField` (a part's, or a tracked
    skin's sheet's) at checked points (M, 3), batched (:mod:`flesh.field_batch`):
    ((M,), (M, 3))."""
    f = np.empty(len(pts))
    g = np.empty((len(pts), 3))
    rows = F.deform.rows
    boxes = rows[F.gslot[rows[:, DEF_GROUP].astype(np.int64)] >= 0, DEF_LO:DEF_HI + 3]
    W = make_work(int(np.prod(F.layer.dims)), len(F.layer.prims), len(F.adj), len(pts))
    _part_fields_into(pts, F, np.ascontiguousarray(boxes), W, f, g)
    return f, g


def check_points(points, name: str = "points") -> np.ndarray:
    """Validate query points: (M, 3) finite floats. Returns a C-contiguous float64 array."""
    p = np.asarray(points, dtype=float)
    if p.ndim == 1 and p.shape == (3,):
        p = p.reshape(1, 3)
    if p.ndim != 2 or p.shape[1] != 3:
        raise SpecError(f"{name}: expected an array of shape (M, 3), got shape {p.shape}")
    if not np.all(np.isfinite(p)):
        bad = int(np.nonzero(~np.isfinite(p).all(axis=1))[0][0])
        raise SpecError(f"{name}: expected finite coordinates, row {bad} is {p[bad].tolist()}")
    return np.ascontiguousarray(p)


@dataclass(frozen=True)
class Part:
    """A connected component of the blending graph: one surface.

    Attributes:
        index: part index.
        name: the name of its first group (or of the only one).
        groups: (g,) int64 group indices.
        skeletons: (s,) int64 skeleton indices.
        closed_adjacency: (g, g) float64: 1 where groups blend, and on the diagonal.
    """

    index: int
    name: str
    groups: np.ndarray
    skeletons: np.ndarray
    closed_adjacency: np.ndarray


class Layer:
    """The implicit layer of one deformable model (section 2.2).

    Args:
        skeletons: the skeletons, each in its local frame; names unique; one isovalue c.
        graph: blending graph (default: everything blends, one part).
        n_frames: number of frames skeletons ride on (default ``1 + max frame index``).

    Raises:
        SpecError: no skeletons, repeated names, kernels with different isovalues, a frame
            index out of range.
    """

    def __init__(self, skeletons: Sequence[Skeleton], graph: BlendingGraph | None = None,
                 n_frames: int | None = None):
        if len(skeletons) == 0:
            raise SpecError("layer: expected at least one skeleton, got none")
        self.skeletons = tuple(skeletons)
        self.names = tuple(s.name for s in skeletons)
        cs = {s.kernel.c for s in skeletons}
        if len(cs) != 1:
            raise SpecError(f"layer: every kernel must share one isovalue c, got {sorted(cs)}")
        self.c = cs.pop()
        frames = np.array([s.frame for s in skeletons], dtype=np.int64)
        self.n_frames = int(frames.max()) + 1 if n_frames is None else int(n_frames)
        if frames.min() < 0 or frames.max() >= self.n_frames:
            raise SpecError(
                f"layer: skeleton frame indices must lie in [0, {self.n_frames}), got "
                f"{frames.min()}..{frames.max()}"
            )
        rows = [primitives(s) for s in skeletons]
        self.prims_local = np.ascontiguousarray(np.vstack(rows))
        self.prim_skel = np.concatenate(
            [np.full(len(r), i, dtype=np.int64) for i, r in enumerate(rows)])
        self.prim_frame = frames[self.prim_skel]
        self.kern = np.ascontiguousarray(np.vstack([s.kernel.packed() for s in skeletons]))
        assert self.kern.shape[1] == KERNEL_WIDTH and self.prims_local.shape[1] == PRIM_WIDTH
        self.e = self.kern[:, 2].copy()
        self.R = self.kern[:, 4].copy()
        self.k = self.kern[:, 3].copy()
        self.eps = np.zeros(len(skeletons))
        self.graph = None
        self.deform = self._undeformed = empty_table(len(skeletons))  # section 3
        self.deform_version = 0  # counts set_deformations calls: caches key on it
        self.set_graph(graph if graph is not None else build_graph(self.names))
        self.frame_pos = np.zeros((self.n_frames, 3))
        self.frame_mat = np.tile(np.eye(3), (self.n_frames, 1, 1))
        self.pose_version = 0  # counts pose and eps changes: caches key on it
        self._grid_pts = None  # primitive points and eps the culling grid was built at
        self._grid_updates = 0  # pose updates since
        self._update_world()

    # -- state ---------------------------------------------------------------------------
    @property
    def n_skeletons(self) -> int:
        return len(self.skeletons)

    def set_graph(self, graph: BlendingGraph) -> None:
        """Install a (possibly new, section 6) blending graph and recompute the parts."""
        if graph.n_skeletons != self.n_skeletons:
            raise SpecError(
                f"layer: blending graph covers {graph.n_skeletons} skeletons, layer has "
                f"{self.n_skeletons}")
        if getattr(self, "graph", None) is not None and self.deform.rows.shape[0]:
            self.clear_deformations()  # rows name groups by index, which a new graph renumbers
        self.graph = graph
        self.skel_group = graph.skeleton_group
        self._bounds_cache = {}  # keyed by group index, which a new graph renumbers
        parts = []
        for i, gs in enumerate(graph.parts()):
            g = np.array(gs, dtype=np.int64)
            A = graph.adjacency[np.ix_(g, g)].astype(float) + np.eye(len(g))
            sk = np.sort(np.concatenate([graph.groups[j] for j in g]))
            parts.append(Part(i, graph.group_names[g[0]], g, sk, A))
        self.parts = tuple(parts)
        self.group_part = np.empty(graph.n_groups, dtype=np.int64)
        for p in self.parts:
            self.group_part[p.groups] = p.index

    def set_frames(self, frame_pos, frame_mat) -> None:
        """Move the frames the skeletons ride on.

        Args:
            frame_pos: (F, 3) world positions, m.
            frame_mat: (F, 3, 3) or (F, 9) rotation matrices, local to world (MuJoCo xmat).
        """
        pos = np.asarray(frame_pos, dtype=float)
        mat = np.asarray(frame_mat, dtype=float).reshape(-1, 3, 3)
        if pos.shape != (self.n_frames, 3) or mat.shape != (self.n_frames, 3, 3):
            raise SpecError(
                f"layer.set_frames: expected frame_pos ({self.n_frames}, 3) and frame_mat "
                f"({self.n_frames}, 3, 3), got {pos.shape} and {mat.shape}")
        for what, a in (("frame_pos", pos), ("frame_mat", mat)):
            if not all_finite(a.reshape(-1)):  # compiled code bins and indexes by these
                bad = np.argwhere(~np.isfinite(a))[0]
                raise SpecError(f"layer.set_frames: expected finite {what}, got "
                                f"{a[tuple(bad)]} at frame {bad[0]}")
        self.frame_pos = pos
        self.frame_mat = mat
        self._update_world()

    def set_eps(self, eps) -> None:
        """Set the translations eps_i (m) of section 4.2, (n,)."""
        eps = np.asarray(eps, dtype=float)
        if eps.shape != (self.n_skeletons,) or not np.all(np.isfinite(eps)):
            raise SpecError(f"layer.set_eps: expected ({self.n_skeletons},) finite values, got "
                            f"shape {eps.shape}"
                            + ("" if eps.shape != (self.n_skeletons,) else
                               f" with {eps[~np.isfinite(eps)][0]} for skeleton "
                               f"{self.names[int(np.argmax(~np.isfinite(eps)))]!r}"))
        self.eps = eps.copy()
        self._update_grid()

    def set_deformations(self, table: DeformTable, *, check: bool = True) -> None:
        """Install the contact deformations of section 3 (replacing the previous ones).

        Args:
            table: a :class:`~flesh.layout.DeformTable` (:func:`flesh.deform.make_table`):
                finite rows naming groups of this layer, boxes with ``lo <= hi``.
            check: validate the table (False: its caller built it from this layer's own
                groups and slots, as :class:`~flesh.contact.ContactSolver` does each step).

        Raises:
            SpecError: a row of the wrong width, a non-finite entry, an unknown group, a
                partner slot out of range or a slot map of the wrong length.
        """
        if check:
            self._check_deformations(table)
        self.deform = table
        self.deform_version += 1

    def _check_deformations(self, table: DeformTable) -> None:
        rows = np.asarray(table.rows)
        if rows.ndim != 2 or rows.shape[1] != DEF_WIDTH:
            raise SpecError(f"layer.set_deformations: rows must have shape (K, {DEF_WIDTH}), "
                            f"got {rows.shape}")
        box = rows[:, DEF_LO:DEF_HI + 3]
        core = np.delete(rows, np.s_[DEF_LO:DEF_HI + 3], axis=1)
        if not (np.all(np.isfinite(core)) and not np.any(np.isnan(box))):
            bad = int(np.nonzero(~np.isfinite(core).all(axis=1) | np.isnan(box).any(axis=1))[0][0])
            raise SpecError(f"layer.set_deformations: row {bad} is not finite: "
                            f"{rows[bad].tolist()}")
        g = rows[:, DEF_GROUP]
        if len(rows) and (g.min() < 0 or g.max() >= self.graph.n_groups):
            raise SpecError(f"layer.set_deformations: groups must lie in [0, "
                            f"{self.graph.n_groups}), got {sorted(set(g.astype(int)))}")
        if len(table.pslot) != self.n_skeletons:
            raise SpecError(f"layer.set_deformations: pslot must have {self.n_skeletons} "
                            f"entries, got {len(table.pslot)}")
        partner = rows[rows[:, DEF_KIND] != int(PartnerKind.OBSTACLE), DEF_PARTNER]
        if len(partner) and (partner.min() < 0 or partner.max() >= table.n_partner):
            raise SpecError(f"layer.set_deformations: partner slots must lie in [0, "
                            f"{table.n_partner}), got {sorted(set(partner.astype(int)))}")

    def clear_deformations(self) -> None:
        """Remove every contact deformation."""
        self.set_deformations(self._undeformed, check=False)

    def deformation_boxes(self, part: int | None = None) -> np.ndarray:
        """(K, 6) world boxes ``[lo, hi]`` (m) of the deformations of a part's groups (all
        parts when None): outside them the field is the undeformed one."""
        rows = self.deform.rows
        if part is not None:
            rows = rows[self.group_part[rows[:, DEF_GROUP].astype(np.int64)] == part]
        return np.ascontiguousarray(rows[:, DEF_LO:DEF_HI + 3])

    def _update_world(self) -> None:
        self.prims = np.ascontiguousarray(
            transform_prims(self.prims_local, self.prim_frame, self.frame_pos, self.frame_mat))
        self._update_grid()

    def _update_grid(self) -> None:
        """Refit the culling grid to the new pose and eps, rebuilding it only when a
        primitive point has moved, or an eps grown, by more than the grid's margin since it
        was built (the grid lists each support grown by the margin, so it still covers
        them); a revision counter tells caches that the pose changed."""
        pts = self.prims[:, 1:10]
        drift = None
        within = False
        if self._grid_pts is not None:  # each primitive's, since the build: moved + grown
            drift = np.empty(len(pts))
            within = _grid_drift(self.prims, self._grid_pts, self.eps, self._grid_eps,
                                 self.prim_skel, self._grid_margin, drift)
            self._grid_updates += 1
        if not within:
            width = float(np.median(self.R - self.e))
            base = np.full(len(pts), GRID_MARGIN_REL * width)
            if drift is not None:  # margins for a common horizon of updates (see above)
                base = self._moving_margins(drift / self._grid_updates, base)
            self._grid_margin = np.ascontiguousarray(base)
            self.grid = build_grid(self.prims, self.prim_skel, self.kern, self.eps,
                                   self._grid_margin, _CELL_PER_RADIUS, _MAX_CELLS_PER_AXIS)
            self._grid_pts = pts.copy()
            self._grid_eps = self.eps.copy()
            self._grid_updates = 0
        self.arrays = LayerArrays(*self.grid, self.prims, self.prim_skel, self.kern, self.eps)
        self.pose_version += 1
        self._bounds_cache = {}

    def _moving_margins(self, speed: np.ndarray, base: np.ndarray) -> np.ndarray:
        """Each primitive's culling-grid margin (P,) m from its speed (P,) m per update: the
        margins that keep the grid valid for the same number of updates at these speeds,
        that number as large as GRID_LOOKAHEAD allows with no margin past
        GRID_MARGIN_MAX_REL of its primitive's support reach. Where that horizon is under
        two updates (a particle system, every support small against its motion), larger
        margins would only cost the queries: ``base`` is kept."""
        reach = np.maximum(np.maximum(self.prims[:, 10], self.prims[:, 11])
                           + (self.R - self.e + self.eps)[self.prim_skel], 0.0)
        cap = np.maximum(GRID_MARGIN_MAX_REL * reach, base)
        moving = speed > 0.0
        horizon = float(np.min(cap[moving] / speed[moving])) if moving.any() else 0.0
        horizon = min(horizon, GRID_LOOKAHEAD)
        if not horizon >= 2.0:
            return base
        return np.maximum(horizon * speed, base)

    # -- queries -------------------------------------------------------------------------
    def compiled_args(self, skel_slot: np.ndarray) -> tuple:
        """Arguments of :func:`eval_point` after the point, for other compiled kernels."""
        geo, dims, start, items, sph = self.grid
        return (geo, dims, start, items, sph, self.prims, self.prim_skel, self.kern, self.eps,
                skel_slot)

    def slots(self, groups: Sequence[int]) -> tuple[np.ndarray, np.ndarray]:
        """Slot maps that put the given groups in output slots 0, 1, ...

        Returns:
            ((n,) int64 slot per skeleton, (n_groups,) int64 slot per group), -1 elsewhere.
        """
        gslot = np.full(self.graph.n_groups, -1, dtype=np.int64)
        gslot[np.asarray(groups, dtype=np.int64)] = np.arange(len(groups))
        return np.ascontiguousarray(gslot[self.skel_group]), gslot

    def group_sums(self, points, groups: Sequence[int], deformed: bool = True):
        """Each group's own field sum s_a and its gradient (before blending).

        Args:
            points: (M, 3) world points, m.
            groups: group indices to evaluate.
            deformed: add the active contact deformations of these groups (section 3).

        Returns:
            ((M, g) values, (M, g, 3) gradients in 1/m, (M,) dominant skeleton or -1).
        """
        pts = check_points(points)
        groups = [int(g) for g in groups]
        slot, gslot = self.slots(groups)
        D = self.deform if deformed else self._undeformed
        vals = np.empty((len(pts), len(groups)))
        grads = np.empty((len(pts), len(groups), 3))
        dom = np.empty(len(pts), dtype=np.int64)
        _group_sums_into(pts, self.arrays, slot, gslot, D, float(self.c), vals, grads, dom)
        return vals, grads, dom

    def field(self, points, part: int | str | None = None, deformed: bool = True):
        """The layer's field f(P) and grad f(P) (section 2.1 with section 5.1's blending).

        Args:
            points: (M, 3) world points, m.
            part: a part index or name; ``None`` for the whole layer (max over parts).
            deformed: include contact deformations (section 3).

        Returns:
            ((M,) values, (M, 3) gradients in 1/m).
        """
        pts = check_points(points)
        parts = self.parts if part is None else (self.part(part),)
        best_v = best_g = None
        for p in parts:
            v, g = self.part_field(pts, p.index, deformed)
            if best_v is None:
                best_v, best_g = v, g
            else:
                take = v > best_v
                best_v = np.where(take, v, best_v)
                best_g = np.where(take[:, None], g, best_g)
        return best_v, best_g

    def part_field(self, pts: np.ndarray, part: int, deformed: bool = True):
        """One part's field and gradient at checked points (M, 3): ((M,), (M, 3))."""
        return bundle_field(self.part_bundle(part, deformed), pts)

    def part_bundle(self, part: int, deformed: bool = True) -> PartField:
        """The :class:`~flesh.layout.PartField` of one part at the current state, for
        compiled kernels (:func:`part_field_at`)."""
        p = self.parts[part]
        slot, gslot = self.slots(p.groups)
        G = len(p.groups)
        return PartField(self.arrays, slot, gslot, self.deform if deformed else self._undeformed,
                         float(self.c), np.ascontiguousarray(p.closed_adjacency), np.zeros(G),
                         np.zeros((G, 3)), np.zeros(G, dtype=np.int64))

    def part(self, part: int | str) -> Part:
        """Look a part up by index or by name (the name of its first group)."""
        if isinstance(part, (int, np.integer)):
            if not 0 <= part < len(self.parts):
                raise SpecError(f"layer: part index must lie in [0, {len(self.parts)}), got {part}")
            return self.parts[int(part)]
        for p in self.parts:
            if p.name == part or part in (self.graph.group_names[g] for g in p.groups):
                return p
        raise SpecError(f"layer: unknown part {part!r}; parts are {[p.name for p in self.parts]}")

    def skeleton_fields(self, points, skeletons: Sequence[int]):
        """Individual contributions f_i of the given skeletons (no blending, no deformation).

        Returns:
            ((M, s) values, (M, s, 3) gradients).
        """
        pts = check_points(points)
        slot = np.full(self.n_skeletons, -1, dtype=np.int64)
        slot[np.asarray(skeletons, dtype=np.int64)] = np.arange(len(skeletons))
        vals, grads, _ = eval_points(pts, *self.compiled_args(slot), len(skeletons))
        return vals, grads

    def territories(self, points, part: int | str | None = None) -> np.ndarray:
        """The skeleton whose contribution dominates at each point (section 4.1), -1 if none.

        Args:
            points: (M, 3) world points.
            part: restrict to one part's skeletons.

        Returns:
            (M,) int64 skeleton indices.
        """
        pts = check_points(points)
        slot = np.full(self.n_skeletons, -1, dtype=np.int64)
        sk = np.arange(self.n_skeletons) if part is None else self.part(part).skeletons
        slot[sk] = 0
        _, _, dom = eval_points(pts, *self.compiled_args(slot), 1)
        return dom

    def group_bounds(self, group: int) -> tuple[np.ndarray, np.ndarray]:
        """World AABB outside which the group's own field is exactly 0 (its support)."""
        key = int(group)
        if key not in self._bounds_cache:
            sk = self.graph.groups[key]
            sel = np.isin(self.prim_skel, sk)
            self._bounds_cache[key] = _prim_bounds(self.prims[sel], self.prim_skel[sel],
                                                   self.kern, self.eps)
        return self._bounds_cache[key]

    def part_bounds(self, part: int | str) -> tuple[np.ndarray, np.ndarray]:
        """World AABB of a part's support (contains its surface)."""
        p = self.part(part)
        los, his = zip(*(self.group_bounds(g) for g in p.groups), strict=True)
        return np.min(los, axis=0), np.max(his, axis=0)


def merge_layers(layers: Sequence[Layer]) -> tuple[LayerArrays, np.ndarray]:
    """One :class:`~flesh.layout.LayerArrays` over the skeletons of several layers (their
    current world primitives), for FOREIGN deformation partners.

    Returns:
        (arrays, (len(layers) + 1,) int64 skeleton offset of each layer in the merge).
    """
    off = np.concatenate([[0], np.cumsum([L.n_skeletons for L in layers])]).astype(np.int64)
    prims = np.ascontiguousarray(np.vstack([L.prims for L in layers]))
    prim_skel = np.concatenate([L.prim_skel + o for L, o in zip(layers, off, strict=False)])
    kern = np.ascontiguousarray(np.vstack([L.kern for L in layers]))
    eps = np.concatenate([L.eps for L in layers])
    grid = build_grid(prims, prim_skel, kern, eps, np.zeros(len(prims)), _CELL_PER_RADIUS,
                      _MAX_CELLS_PER_AXIS)
    return LayerArrays(*grid, prims, prim_skel, kern, eps), off


def _prim_bounds(prims, prim_skel, kern, eps):
    ext = np.maximum(prims[:, 10], prims[:, 11]) + kern[prim_skel, 4] - kern[prim_skel, 2] \
        + eps[prim_skel]
    ext = np.maximum(ext, 0.0)
    pts = prims[:, 1:10].reshape(-1, 3, 3)
    npts = np.where(prims[:, 0] == 0, 1, np.where(prims[:, 0] == 1, 2, 3))
    mask = np.arange(3)[None, :] < npts[:, None]
    lo = np.where(mask[..., None], pts, np.inf).min(axis=1) - ext[:, None]
    hi = np.where(mask[..., None], pts, -np.inf).max(axis=1) + ext[:, None]
    return lo.min(axis=0), hi.max(axis=0)

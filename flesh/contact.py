"""Contact between implicit layers and with rigid obstacles (section 3.1).

This module owns collision detection, the contact surface, the reaction forces and the
installation of the deformations of :mod:`flesh.deform` into the layers.

For each contact pair (two layer groups that do not blend, in one layer or in two; or a
layer group and an :class:`~flesh.obstacles.Obstacle`):

1. Broad phase: the AABBs of the supports (``Layer.group_bounds``, ``Obstacle.aabb``), as
   plain floats cached per layer update; disjoint boxes cost a few float comparisons. Then
   two exact prunes, each dropping only pairs whose narrow phase finds nothing: two groups
   whose supports (primitive cores grown by their reach) are disjoint, and a group whose
   field is bounded below c on an obstacle's surface (exact-distance types).
2. Narrow phase (section 3.1's inside/outside test on discretization points): a coarse grid
   (``ContactParams.coarse`` points per axis) over the overlap box finds the candidate region
   (points whose first-order cell bound may reach ``f1 >= c`` and ``f2 >= c``; rigid:
   ``sdf <= 0``; each side's field read only where the tests read it); a fine grid of
   about ``ContactParams.resolution^3`` points over the candidate box decides: no fine
   point with ``f1 >= c`` and ``f2 >= c`` means no contact.
3. Contact surface: ``{f1 = f2}`` within ``f1 >= c`` (rigid: ``{sdf = 0}``), extracted with
   Lewiner marching cubes (:func:`flesh.marching.lewiner`, scikit-image's vertices and
   faces bit for bit) of ``f1 - f2`` (rigid: ``sdf``) masked to ``f1 >= c - margin``;
   triangle centroids are snapped onto the surface with one Newton step.
4. Reaction (section 3.1, ``R1 = (f2 - c) N1 = -R2``): sample k carries area ``A_k`` (m^2), depth
   ``f_k - c`` (field units; deformable: ``(f1 + f2)/2 - c``, equal to ``f1 - c = f2 - c`` on the
   surface; rigid: ``f1 - c``) and unit normal ``n_k`` pushing side 1 away from side 2
   (deformable: ``grad(f1 - f2)/|grad(f1 - f2)|``; rigid: the obstacle's outward normal).
   Pressure ``p_k = max(0, P (f_k - c) + D v_k)`` Pa with ``P`` the pressure modulus (Pa per field
   unit, pair value = mean of the two materials; rigid: the deformable's), ``D`` the damping
   (Pa s/m, same rule) and ``v_k = (v2 - v1).n_k`` the approach speed of the two sides'
   rigid-body velocities averaged over the patch (weights ``A_k (f_k - c)``; positive when
   closing: n points from 2 into 1, so 1 approaching 2 has ``v1.n < 0``). Force on 1:
   ``A_k p_k n_k``; on 2 exactly the negative at the same points (Newton's third law holds
   to rounding, torques too). Friction
   (:mod:`flesh.friction`, when the step is given a timestep and a mobility): a tangential
   traction ``tau_k``, ``|tau_k| <= mu p_k``, from the samples' relative tangential velocity
   and the pair's anchor, added to the same sample forces ``A_k (p_k n_k + tau_k)``.
5. Each side's sample forces are split among its skeletons in proportion to their individual
   contributions ``f_i(x_k)`` (``Layer.skeleton_fields``), so they reach ``skeleton.body``.
6. A deformation row (:func:`flesh.deform.deformation_row`) is queued for each deformable
   side whose material has ``deform`` set, and each layer gets the table of this step
   (:meth:`flesh.field.Layer.set_deformations`), replacing the previous step's.

Max penetration (m), the compression depth (the overlap of the undeformed surfaces, which the
pressure follows; :meth:`ContactSolver.skin_overlap` measures the deformed skins'):
deformable ``max_k (f1 - c)/|grad f1| + (f2 - c)/|grad f2|`` (first-order thickness of the
lens through the sample); rigid ``max_k (f1 - c)/|grad f1|``.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import NamedTuple

import numba as nb
import numpy as np

from flesh import marching
from flesh.deform import DeformParams, deformation_row, make_table
from flesh.errors import SpecError
from flesh.field import all_finite, eval_layer, kernel_eval, merge_layers
from flesh.field_batch import poly_add, prim_min, wyvill_add
from flesh.friction import (
    FRICTION_DAMPING,
    FRICTION_STIFFNESS,
    combine_mu,
    pairwise_sum,
    patch_tractions,
    side_bodies,
    stable_gains,
)
from flesh.keys import default
from flesh.layout import (
    BLK_WIDTH,
    BLK_X,
    BLOCK,
    INLINED,
    ContactWork,
    GridWork,
    LayerArrays,
    MCTables,
    MCWork,
    PairColumns,
    PartnerKind,
    SampleFields,
    SurfaceWork,
)
from flesh.obstacles import Obstacle, pack_obstacles, plane_sdf, sdf_point

log = logging.getLogger(__name__)

_SQRT3 = math.sqrt(3.0)
_TINY = 1e-300
_RIGID_PAD = 0.05  # obstacle boxes are padded by this fraction of the group box for sampling
_SECOND_PASS = 0.8  # a second coarse pass when the candidates shrank the box at least this much
_REFINE = 2  # zooms of the fine grid onto a contact thinner than a few cells
_MIN_INSIDE = 8  # grid points inside both objects below which the grid zooms in
_PEN_SAMPLES = 4  # deepest samples whose penetration is root-found along the normal
_PEN_GRID = 24  # samples per ray and refinement: span / 24^3 ~ 1e-5 of the box diagonal
_GROW_RIGID = 2.0  # rigid deformation box: obstacle AABB grown by GROW c / kappa (deform.py)
_PEN_LIN = np.linspace(0.0, 1.0, _PEN_GRID)
_SKIN_GRID = 64  # samples per ray of the deformed-skin overlap (skin_overlap): 3 % of the
# compression depth


@dataclass(frozen=True)
class Material:
    """Contact material of one layer.

    Attributes:
        pressure: pressure modulus P, Pa per field unit (section 3.1's reaction scaled to a
            pressure; with stiffness k, ``P k`` is the contact stiffness in Pa/m).
        damping: D, Pa s/m (normal damping; p = P (f - c) + D v_approach, clamped >= 0).
        deform: dilation shape (:class:`~flesh.deform.DeformParams`); None: no visual
            deformation is installed (forces only).
        friction: Coulomb mu of this layer's every contact, overriding the geoms' (None:
            the solver's per-skeleton values; a pair of layers takes the larger).
        friction_damping, friction_stiffness: beta and gamma of :mod:`flesh.friction`
            (dimensionless; a pair takes the mean).
    """

    pressure: float = default("contact", "pressure")  # as [contact].pressure
    damping: float = 0.0
    deform: DeformParams | None = None
    friction: float | None = None
    friction_damping: float = FRICTION_DAMPING
    friction_stiffness: float = FRICTION_STIFFNESS


@dataclass(frozen=True)
class ContactParams:
    """Discretization of the narrow phase.

    Attributes:
        resolution: the fine grid has about ``resolution^3`` points over the candidate box.
        coarse: points per axis of the coarse detection grid over the overlap box.
    """

    resolution: int = 16
    coarse: int = 8


@dataclass(frozen=True)
class ContactForce:
    """Forces on one side of a contact, per (sample, skeleton).

    Attributes:
        layer: layer index, -1 for an obstacle.
        skeleton: (K,) int64 skeleton index in the layer (-1 for an obstacle).
        body: (K,) int64 MuJoCo body id (``skeleton.body`` or ``obstacle.body``).
        point: (K, 3) world application points, m.
        force: (K, 3) world forces, N.
    """

    layer: int
    skeleton: np.ndarray
    body: np.ndarray
    point: np.ndarray
    force: np.ndarray


@dataclass(frozen=True)
class ContactPatch:
    """One contact between side 1 and side 2 (section 3.1).

    Attributes:
        side1: ``("layer", layer, group)``.
        side2: ``("layer", layer, group)`` or ``("obstacle", index)``.
        points: (K, 3) world samples on the contact surface, m.
        areas: (K,) m^2.
        normals: (K, 3) unit normals pushing side 1 away from side 2.
        depth: (K,) ``f - c`` at the samples, field units (> 0).
        pressure: (K,) Pa.
        force: (3,) total force on side 1, N (side 2 receives ``-force``).
        max_penetration: m (module docstring).
        forces1, forces2: per-skeleton forces of each side (normal and friction).
        n_points: discretization points evaluated (coarse + fine).
        friction: (K, 3) tangential tractions on side 1, Pa (zeros without friction).
        friction_force: (3,) total friction force on side 1, N (included in ``force``).
        slip: mean tangential speed of side 1 relative to side 2 over the patch, m/s.
        mu: the pair's Coulomb coefficient.
    """

    side1: tuple
    side2: tuple
    points: np.ndarray
    areas: np.ndarray
    normals: np.ndarray
    depth: np.ndarray
    pressure: np.ndarray
    force: np.ndarray
    max_penetration: float
    forces1: ContactForce
    forces2: ContactForce
    n_points: int
    friction: np.ndarray | None = None
    friction_force: np.ndarray = field(default_factory=lambda: np.zeros(3))
    slip: float = 0.0
    mu: float = 0.0


@dataclass(frozen=True)
class Contact:
    """One flesh contact in MuJoCo's vocabulary (the fields of ``mjContact`` and
    ``mj_contactForce``), for touch sensors and contact-based rewards.

    Attributes:
        pos: (3,) world point, m: the patch's load-weighted centroid.
        frame: (3, 3) rows normal, tangent 1, tangent 2 (world); the normal points from
            side 1 (geom1) towards side 2 (geom2), as MuJoCo's.
        dist: the compression depth (the undeformed surfaces' overlap), m (MuJoCo's dist
            is its negative).
        force: (3,) in ``frame``: normal (>= 0, pushing side 2 away) and the two friction
            components, N; the force side 1 exerts on side 2 (``mj_contactForce``'s).
        mu: the pair's Coulomb coefficient.
        geom1, geom2: geom ids (-1: a flesh group whose body has no geom).
        body1, body2: body ids.
        side1, side2: flesh's own names (:class:`ContactPatch`).
    """

    pos: np.ndarray
    frame: np.ndarray
    dist: float
    force: np.ndarray
    mu: float
    geom1: int
    geom2: int
    body1: int
    body2: int
    side1: tuple
    side2: tuple


def _vnorm(v: np.ndarray) -> float:
    """``float(np.linalg.norm(v))`` of a (3,) float64 array, bit for bit (its dot and
    sqrt), without its argument handling."""
    return math.sqrt(float(v.dot(v)))


# -- compiled narrow phase ---------------------------------------------------------------
# Every kernel takes side 1 as its layer's :class:`~flesh.layout.LayerArrays` bundle and a
# skeleton slot map (L1, slot1), side 2 the same (L2, slot2; for a pair in one layer the same
# bundle with another slot map) and an obstacle as one tuple ``O = Obstacle.compiled_args()``
# (a dummy when side 2 is deformable). The coarse and fine grids read each side's field over
# the lattice first (_lattice_box, into a ContactWork): it is called only by the two grid
# passes (_coarse_pass, _fine_pass: one dispatch per grid, each pass compiling its own copy
# of what it calls), not by the tallies.
# No NRT: array arguments are passed without reference counting (see flesh.field).

_NB = dict(cache=True, _nrt=False, error_model="numpy")
_NBI = dict(cache=True, **INLINED, error_model="numpy")
# the rows of a lattice row's points in ContactWork.block (field_batch's loops read them)
_BX, _BY, _BZ = BLK_X * BLOCK, (BLK_X + 1) * BLOCK, (BLK_X + 2) * BLOCK


@nb.njit(**_NBI)
def _lin(i, n, lo, hi):
    """np.linspace(lo, hi, n)[i], bit for bit (i * step + lo, the last one exactly hi)."""
    if i == n - 1:
        return hi
    return i * ((hi - lo) / (n - 1)) + lo


_AXIS_PAD = 1e-4  # cells: the index range's pad, far above the rounding of a point or a chord
_PAD_RUN = 4  # points: a lattice run's length is rounded up to this many (AVX2's doubles)


@nb.njit(**_NBI)
def _axis_range(a, b, lo, hi, n):
    """Indices [i0, i1] of the points of ``np.linspace(lo, hi, n)`` in [a, b], widened by
    _AXIS_PAD of a cell (the rounding of the points and of the interval; a point just
    outside a support adds nothing), clipped to [0, n - 1]."""
    h = (hi - lo) / (n - 1)
    if not h > 0.0:
        return 0, n - 1
    i0 = int(math.ceil((max(a, lo) - lo) / h - _AXIS_PAD))
    i1 = int(math.floor((min(b, hi) - lo) / h + _AXIS_PAD))
    return max(i0, 0), min(i1, n - 1)


@nb.njit(**_NBI)
def _reach(L, s, p):
    """How far from primitive p's points skeleton s's field reaches (m): where it is 0
    beyond, as :func:`flesh.field.build_grid` bounds it."""
    prim = L.prims[p]
    return max(max(prim[10], prim[11]) + L.kern[s, 4] - L.kern[s, 2] + L.eps[s], 0.0)


@nb.njit(**_NBI)
def _row_reach(L, s, p0, p1, pa, pb, a, b, w):
    """The interval (za, zb) along axis w of the line parallel to w through the point whose
    a and b coordinates are pa, pb that skeleton s's support (primitives [p0, p1)) can
    reach; empty (za > zb) when the line misses. Exact for a point's sphere; a segment's
    capsule is tested in projection (its shadow on the a, b plane is the projected segment
    grown by the reach) and bounded by its extent along w; a triangle by its box."""
    za = np.inf
    zb = -np.inf
    for p in range(p0, p1):
        prim = L.prims[p]
        ext = _reach(L, s, p)
        t = prim[0]
        if t == 0.0:
            dx, dy = pa - prim[1 + a], pb - prim[1 + b]
            h2 = ext * ext - (dx * dx + dy * dy)
            if h2 >= 0.0:
                h = math.sqrt(h2)
                za = min(za, prim[1 + w] - h)
                zb = max(zb, prim[1 + w] + h)
        elif t == 1.0:
            ux, uy = prim[4 + a] - prim[1 + a], prim[4 + b] - prim[1 + b]
            wx, wy = pa - prim[1 + a], pb - prim[1 + b]
            uu = ux * ux + uy * uy
            q = min(max((wx * ux + wy * uy) / uu, 0.0), 1.0) if uu > 0.0 else 0.0
            dx, dy = wx - q * ux, wy - q * uy
            if dx * dx + dy * dy <= ext * ext:
                za = min(za, min(prim[1 + w], prim[4 + w]) - ext)
                zb = max(zb, max(prim[1 + w], prim[4 + w]) + ext)
        else:
            za = min(za, min(prim[1 + w], min(prim[4 + w], prim[7 + w])) - ext)
            zb = max(zb, max(prim[1 + w], max(prim[4 + w], prim[7 + w])) + ext)
    return za, zb


def _full_box(d0, d1, d2) -> np.ndarray:
    """The index box (i0, i1, j0, j1, k0, k1) of a whole d0 x d1 x d2 lattice."""
    return np.array([0, d0 - 1, 0, d1 - 1, 0, d2 - 1], dtype=np.int64)


@nb.njit(**_NBI)
def _ab_reach(L, s, p0, p1, a, b):
    """The extent (lo0, hi0, lo1, hi1) of skeleton s's support along the axes a and b."""
    lo0 = lo1 = np.inf
    hi0 = hi1 = -np.inf
    for p in range(p0, p1):
        ext = _reach(L, s, p)
        npts = 1 if L.prims[p, 0] == 0.0 else (2 if L.prims[p, 0] == 1.0 else 3)
        for q in range(npts):
            lo0 = min(lo0, L.prims[p, 1 + 3 * q + a] - ext)
            lo1 = min(lo1, L.prims[p, 1 + 3 * q + b] - ext)
            hi0 = max(hi0, L.prims[p, 1 + 3 * q + a] + ext)
            hi1 = max(hi1, L.prims[p, 1 + 3 * q + b] + ext)
    return lo0, hi0, lo1, hi1


@nb.njit(**_NBI)
def _skeleton_add(L, s, p0, p1, blk, S, n):
    """Skeleton s's contribution (primitives [p0, p1) of layer L) and its gradient at the
    block's n points (blk's rows) added to S's four rows: the min over its primitives, then
    its kernel (:mod:`flesh.field_batch`'s branch-free loops; an exact 0 beyond its
    support)."""
    prim_min(L.prims[p0], blk, n, True)
    for p in range(p0 + 1, p1):
        prim_min(L.prims[p], blk, n, False)
    if L.kern[s, 0] == 0.0:
        poly_add(L.kern[s], L.eps[s], blk, S, n)
    else:
        wyvill_add(L.kern[s], L.eps[s], blk, S, n)


@nb.njit(**_NBI)
def _lattice_runs(lo, hi, dims, a, b, L, slot, runs):
    """The skeleton runs of the lattice: each skeleton with ``slot >= 0`` whose support
    reaches the lattice's extent along the axes a and b, as a row (p0, p1, s, i0, i1, j0,
    j1) of runs (its primitives [p0, p1) and the index ranges along a and b of the lattice
    lines it can reach), in primitive order; returns their number."""
    P = L.prims.shape[0]
    nr = 0
    p0 = np.int64(0)  # not Literal[int](0): one specialisation of _ab_reach
    while p0 < P:
        s = L.prim_skel[p0]
        p1 = p0 + 1
        while p1 < P and L.prim_skel[p1] == s:
            p1 += 1
        if slot[s] >= 0:
            lo0, hi0, lo1, hi1 = _ab_reach(L, s, p0, p1, a, b)
            if lo0 <= hi[a] and hi0 >= lo[a] and lo1 <= hi[b] and hi1 >= lo[b] and lo0 <= hi0:
                i0, i1 = _axis_range(lo0, hi0, lo[a], hi[a], dims[a])
                j0, j1 = _axis_range(lo1, hi1, lo[b], hi[b], dims[b])
                r = runs[nr]
                r[0], r[1], r[2], r[3], r[4], r[5], r[6] = p0, p1, s, i0, i1, j0, j1
                nr += 1
        p0 = p1
    return nr


@nb.njit(**_NBI)
def _lattice_chunk(lo, hi, dims, axes, i, j, c0, n, nr, L, C):
    """The group sum and its gradient at the n lattice points c0 .. c0 + n - 1 (n <= BLOCK)
    of the line along axis w = axes[2] at index i along axes[0], j along axes[1], into
    C.acc's four rows: the runs reaching the line, each over the points its support can
    reach, in branch-free loops over the block (:mod:`flesh.field_batch`'s distance and
    kernel loops: a point beyond a support adds an exact 0)."""
    a, b, w = axes
    blk, acc = C.block, C.acc
    pa = _lin(i, dims[a], lo[a], hi[a])
    pb = _lin(j, dims[b], lo[b], hi[b])
    for k in range(n):
        blk[_BX + a * BLOCK + k] = pa
        blk[_BX + b * BLOCK + k] = pb
        blk[_BX + w * BLOCK + k] = _lin(c0 + k, dims[w], lo[w], hi[w])
        acc[k] = acc[BLOCK + k] = acc[2 * BLOCK + k] = acc[3 * BLOCK + k] = 0.0
    for r in range(nr):
        run = C.runs[r]
        if not (run[3] <= i <= run[4] and run[5] <= j <= run[6]):
            continue
        p0, p1, s = run[0], run[1], run[2]
        za, zb = _row_reach(L, s, p0, p1, pa, pb, a, b, w)
        if not za <= zb or za > hi[w] or zb < lo[w]:
            continue
        k0, k1 = _axis_range(za, zb, lo[w], hi[w], dims[w])
        k0 = max(k0, c0)
        k1 = min(k1, c0 + n - 1)
        if k0 > k1:
            continue
        # the run padded to whole vectors of _PAD_RUN points within the chunk (a point
        # beyond the support adds an exact 0): no scalar remainder in the loops
        m = min(-(-(k1 - k0 + 1) // _PAD_RUN) * _PAD_RUN, n)
        k1 = min(k0 + m - 1, c0 + n - 1)
        k0 = k1 - m + 1
        # views: the loops' rows at constant offsets (field_batch)
        _skeleton_add(L, s, p0, p1, blk[k0 - c0:], acc[k0 - c0:], m)


@nb.njit(**_NBI)
def _lattice_line(lo, hi, dims, axes, i, j, k0, k1, L, nr, C, f, g):
    """Points k0 .. k1 of one lattice line (:func:`_lattice_chunk`), written into f, g."""
    a, b, w = axes
    st = (dims[1] * dims[2], dims[2], 1)
    acc = C.acc
    for c0 in range(k0, k1 + 1, BLOCK):
        n = min(BLOCK, k1 + 1 - c0)
        _lattice_chunk(lo, hi, dims, axes, i, j, c0, n, nr, L, C)
        base = i * st[a] + j * st[b] + c0 * st[w]
        for k in range(n):
            m = base + k * st[w]
            f[m] = acc[k]
            g[m, 0] = acc[BLOCK + k]
            g[m, 1] = acc[2 * BLOCK + k]
            g[m, 2] = acc[3 * BLOCK + k]


@nb.njit(**_NB)
def _lattice_box(lo, hi, dims, ib, L, slot, f, g, C):
    """The undeformed field sum of the skeletons with ``slot >= 0`` (a group's own sum,
    section 2.1) and its gradient at the points of the lattice ``dims`` (3,) int64 over
    [lo, hi] (C order as ``np.meshgrid(indexing="ij")`` of ``np.linspace`` axes) whose
    indices lie in the box ``ib`` = (i0, i1, j0, j1, k0, k1) (inclusive), into f (N,),
    g (N, 3) (the other points are left as they are; C: a
    :class:`~flesh.layout.ContactWork`, the scratch): line by line along
    the box's longest axis, each skeleton over the points of a line its support reaches.

    The formulas and order of :func:`flesh.field.eval_point` (prim_sdf, the min over a
    skeleton's primitives, kernel_eval, skeletons in increasing order; a point beyond a
    support adds an exact 0 where eval_point skips it), bit for bit, without its culling
    grid: a point outside a support gets nothing from it either way. A point's value does
    not depend on the boxes or the lines' axis.
    """
    if ib[0] > ib[1] or ib[2] > ib[3] or ib[4] > ib[5]:
        return
    n0, n1, n2 = ib[1] - ib[0], ib[3] - ib[2], ib[5] - ib[4]
    if n2 >= n0 and n2 >= n1:  # lines along z (contiguous) unless another axis is longer
        axes = (0, 1, 2)
    elif n1 >= n0:
        axes = (0, 2, 1)
    else:
        axes = (1, 2, 0)
    a, b, w = axes
    nr = _lattice_runs(lo, hi, dims, a, b, L, slot, C.runs)
    for i in range(ib[2 * a], ib[2 * a + 1] + 1):
        for j in range(ib[2 * b], ib[2 * b + 1] + 1):
            _lattice_line(lo, hi, dims, axes, i, j, ib[2 * w], ib[2 * w + 1], L, nr, C, f, g)


@nb.njit(**_NB)
def _lattice_ring(lo, hi, dims, outer, inner, L, slot, f, g, C, slab):
    """:func:`_lattice_box` over the points of the index box ``outer`` not in ``inner``
    (already written), as up to six slabs (slab: (6,) int64 scratch), each read along its
    own longest axis: a line cut by ``inner`` into two short pieces would pay each
    skeleton's per-line tests twice for a point or two."""
    for a in range(3):
        lo_a = max(inner[2 * a], outer[2 * a])
        hi_a = min(inner[2 * a + 1], outer[2 * a + 1])
        if lo_a > hi_a:  # inner misses outer: the whole box
            _lattice_box(lo, hi, dims, outer, L, slot, f, g, C)
            return
    for q in range(6):
        slab[q] = outer[q]
    for a in range(3):  # below and above inner along axis a, the axes before it clipped
        lo_a = max(inner[2 * a], outer[2 * a])
        hi_a = min(inner[2 * a + 1], outer[2 * a + 1])
        for side in range(2):
            if side == 0:
                slab[2 * a], slab[2 * a + 1] = outer[2 * a], lo_a - 1
            else:
                slab[2 * a], slab[2 * a + 1] = hi_a + 1, outer[2 * a + 1]
            _lattice_box(lo, hi, dims, slab, L, slot, f, g, C)
        slab[2 * a], slab[2 * a + 1] = lo_a, hi_a


@nb.njit(**_NBI)
def _side(px, py, pz, L, slot, vb, gb):
    """(f, gx, gy, gz): the one-slot field sum of a layer at p (slot map: 0 or -1)."""
    vb[0] = 0.0
    gb[0, 0] = 0.0
    gb[0, 1] = 0.0
    gb[0, 2] = 0.0
    eval_layer(px, py, pz, L, slot, vb, gb)
    return vb[0], gb[0, 0], gb[0, 1], gb[0, 2]


@nb.njit(**_NBI)
def _obstacle_sdf(px, py, pz, O):
    """Signed distance of an obstacle ``O`` (``Obstacle.compiled_args()``) and its gradient."""
    t, size, pos, mat, hn, hoff, htri = O
    if t == 0:  # a plane (most scenes' floor) inlined: the lattices read it at every point
        return plane_sdf(px, py, pz, pos, mat)
    return sdf_point(px, py, pz, t, size, pos, mat, hn, hoff, htri)


@nb.njit(**_NBI)
def _grow(box, px, py, pz):
    box[0] = min(box[0], px)
    box[1] = min(box[1], py)
    box[2] = min(box[2], pz)
    box[3] = max(box[3], px)
    box[4] = max(box[4], py)
    box[5] = max(box[5], pz)


@nb.njit(**_NBI)
def _gnorm2(g, m):
    return g[m, 0] * g[m, 0] + g[m, 1] * g[m, 1] + g[m, 2] * g[m, 2]


@nb.njit(**_NBI)
def _gnorm(g, m):
    return math.sqrt(_gnorm2(g, m))


@nb.njit(**_NBI)
def _bound_holds(v, g, m, c, r):
    """``v + _gnorm(g, m) * r >= c`` (r > 0), without the square root where v >= c decides
    it alone (a norm that is not NaN: v + a non-negative >= v)."""
    s2 = _gnorm2(g, m)
    if v >= c and s2 == s2:
        return True
    return v + math.sqrt(s2) * r >= c


@nb.njit(**_NBI)
def _empty_ib(ib):
    """An empty lattice index box (i0, i1, j0, j1, k0, k1) (``_grow`` boxes are lo, hi)."""
    ib[0] = ib[2] = ib[4] = np.iinfo(np.int64).max
    ib[1] = ib[3] = ib[5] = -1


@nb.njit(**_NBI)
def _grow_ib(ib, i, j, k):
    ib[0] = min(ib[0], i)
    ib[1] = max(ib[1], i)
    ib[2] = min(ib[2], j)
    ib[3] = max(ib[3], j)
    ib[4] = min(ib[4], k)
    ib[5] = max(ib[5], k)


@nb.njit(**_NB)
def _any_near(n, c, r, C, ib):
    """The points of the coarse lattice (n^3) where f1 + |grad f1| r >= c (side 1's
    bound): their index box into ib (the only points whose side 2 the tally reads);
    whether there is one."""
    _empty_ib(ib)
    m = np.int64(0)
    for i in range(n):
        for j in range(n):
            for k in range(n):
                if _bound_holds(C.f1[m], C.g1, m, c, r):
                    _grow_ib(ib, i, j, k)
                m += 1
    return ib[1] >= 0


@nb.njit(**_NB)
def _coarse_tally(lo, hi, n, c, r, rigid, O, C, box):
    """Candidates of the coarse grid (n^3 points over [lo, hi]) from both sides' lattice
    fields (C.f1, C.g1; C.f2, C.g2 between layers): first-order cell bound of both; returns
    their count and writes their bounding box (lo, hi) into box (6,)."""
    for a in range(3):
        box[a] = np.inf
        box[3 + a] = -np.inf
    cnt = 0
    m = np.int64(0)  # not Literal[int](0): one specialisation of the callees
    for i in range(n):
        px = _lin(i, n, lo[0], hi[0])
        for j in range(n):
            py = _lin(j, n, lo[1], hi[1])
            for k in range(n):
                if _bound_holds(C.f1[m], C.g1, m, c, r):
                    pz = _lin(k, n, lo[2], hi[2])
                    if rigid:
                        f2, _gx, _gy, _gz = _obstacle_sdf(px, py, pz, O)
                        ok = f2 - r <= 0.0
                    else:
                        ok = _bound_holds(C.f2[m], C.g2, m, c, r)
                    if ok:
                        cnt += 1
                        _grow(box, px, py, pz)
                m += 1
    return cnt


@nb.njit(**_NB)
def _tally(lo, hi, dims, c, rh, msp, rigid, C, vol, mask, done, box, counts, min_inside):
    """The near and both tests at the fine grid's ``done`` points, from side 1's lattice
    field (C.f1, C.g1) and side 2's (C.f2, C.g2; rigid: C.f2 holds the sdf): counts =
    (near, both), the near points' bounding box into box; between layers vol = f1 - f2
    there, against an obstacle the mask. Returns whether vol is to be completed (a point is
    near and at least ``min_inside`` are inside both)."""
    d0, d1, d2 = dims[0], dims[1], dims[2]
    f1, g1, f2, g2 = C.f1, C.g1, C.f2, C.g2
    for a in range(3):
        box[a] = np.inf
        box[3 + a] = -np.inf
    nn = 0
    nb_ = 0
    m = np.int64(0)
    for i in range(d0):
        px = _lin(i, d0, lo[0], hi[0])
        for j in range(d1):
            py = _lin(j, d1, lo[1], hi[1])
            k0 = k1 = np.int64(-1)  # the line's first and last near points (k grows)
            for k in range(d2):
                if done[m]:
                    v1 = f1[m]
                    v2 = f2[m]
                    if rigid:
                        n1 = _gnorm(g1, m)
                        mask[m] = v1 + n1 * msp >= c
                        near = v1 + n1 * rh >= c
                        both = v1 >= c and v2 <= 0.0
                    else:
                        vol[m] = v1 - v2
                        near = _bound_holds(v1, g1, m, c, rh) and _bound_holds(v2, g2, m, c, rh)
                        both = v1 >= c and v2 >= c
                    if near:
                        nn += 1
                        if k0 < 0:
                            k0 = k
                        k1 = k
                    nb_ += both
                m += 1
            if k0 >= 0:  # the line's near points grow the box as each of them would
                _grow(box, px, py, _lin(k0, d2, lo[2], hi[2]))
                _grow(box, px, py, _lin(k1, d2, lo[2], hi[2]))
    counts[0] = nn
    counts[1] = nb_
    counts[2] = nn > 0 and nb_ >= min_inside
    return counts[2] != 0


@nb.njit(**_NBI)
def _masked_corner(mask, m, i, j, k, d1, d2):
    """Point (i, j, k) (flat m) is a corner of a cell whose origin is masked."""
    for di in range(2):
        if i - di < 0:
            continue
        for dj in range(2):
            if j - dj < 0:
                continue
            for dk in range(2):
                if k - dk >= 0 and mask[m - (di * d1 + dj) * d2 - dk]:
                    return True
    return False


@nb.njit(**_NBI)
def _sign_change(vol, m, d1, d2):
    """The cell with origin m has corners of both signs (or touching 0)."""
    pos = False
    neg = False
    for di in range(2):
        for dj in range(2):
            for dk in range(2):
                w = vol[m + (di * d1 + dj) * d2 + dk]
                if w > 0.0:
                    pos = True
                elif w < 0.0:
                    neg = True
                else:
                    pos = True
                    neg = True
    return pos and neg


@nb.njit(**_NB)
def _fine_masks(dims, c, rh, msp, C, mask, done, ib_done, ib_read):
    """The fine grid between two layer groups from side 1's lattice field (C.f1, C.g1):
    mask = f1 + |grad f1| msp >= c (the marching-cubes mask) and ``done`` = f1 + |grad f1|
    rh >= c, where side 2 is read (the near and both tests are false elsewhere); the index
    box of the done points into ib_done, of the points marching cubes may read (the corners
    of the cells with a masked origin) into ib_read. Returns the number of done points."""
    d0, d1, d2 = dims[0], dims[1], dims[2]
    _empty_ib(ib_done)
    _empty_ib(ib_read)
    nd = 0
    m = np.int64(0)
    f1, g1 = C.f1, C.g1
    for i in range(d0):
        for j in range(d1):
            # the line's extents of each box in registers (k grows along the line)
            r0 = r1 = e0 = e1 = np.int64(-1)
            for k in range(d2):
                v = f1[m]
                s2 = _gnorm2(g1, m)
                if v >= c and s2 == s2:  # both hold: v + a non-negative >= v
                    mk = dn = True
                else:
                    g = math.sqrt(s2)
                    mk = v + g * msp >= c
                    dn = v + g * rh >= c
                mask[m] = mk
                done[m] = dn
                if mk:
                    if r0 < 0:
                        r0 = k
                    r1 = k
                if dn:
                    if e0 < 0:
                        e0 = k
                    e1 = k
                    nd += 1
                m += 1
            if r0 >= 0:
                _grow_ib(ib_read, i, j, r0)
                _grow_ib(ib_read, i, j, r1)
            if e0 >= 0:
                _grow_ib(ib_done, i, j, e0)
                _grow_ib(ib_done, i, j, e1)
    if ib_read[1] >= 0:  # a masked origin's cell reaches one index further
        ib_read[1] = min(ib_read[1] + 1, d0 - 1)
        ib_read[3] = min(ib_read[3] + 1, d1 - 1)
        ib_read[5] = min(ib_read[5] + 1, d2 - 1)
    return nd


@nb.njit(**_NB)
def _fine_complete(dims, C, vol, mask, done):
    """The fine grid between two layer groups once :func:`_tally` says it is completed:
    vol (float32) = f1 - f2 also wherever a cell with a masked origin has the point as a
    corner (marching cubes reads no other value), 0 at the points it never reads; side 2's
    field (C.f2) is read only at those points."""
    d0, d1, d2 = dims[0], dims[1], dims[2]
    m = np.int64(0)
    for i in range(d0):
        for j in range(d1):
            for k in range(d2):
                if not done[m]:
                    read = _masked_corner(mask, m, i, j, k, d1, d2)
                    vol[m] = C.f1[m] - C.f2[m] if read else 0.0
                m += 1


@nb.njit(**_NB)
def _rigid_sdf(lo, hi, dims, rh, O, C, vol, mask, done, ib):
    """The fine grid against an obstacle, first part: vol = the sdf everywhere (also in
    C.f2, float64), the mask cleared, ``done`` = sdf <= rh (where side 1 is read: the near
    and both tests are false elsewhere) and, into ib, the index box of the points whose side
    1 :func:`_rigid_tally` may read: the done points and the origins of the cells around
    them (a cell the sdf crosses has a corner with sdf <= 0). Returns the number of done
    points."""
    d0, d1, d2 = dims[0], dims[1], dims[2]
    _empty_ib(ib)
    nd = 0
    m = np.int64(0)
    for i in range(d0):
        px = _lin(i, d0, lo[0], hi[0])
        for j in range(d1):
            py = _lin(j, d1, lo[1], hi[1])
            for k in range(d2):
                v2, _gx, _gy, _gz = _obstacle_sdf(px, py, _lin(k, d2, lo[2], hi[2]), O)
                C.f2[m] = v2
                vol[m] = v2
                mask[m] = False
                done[m] = v2 - rh <= 0.0
                if done[m]:
                    _grow_ib(ib, i, j, k)
                    nd += 1
                m += 1
    if nd:
        ib[0] = max(ib[0] - 1, 0)
        ib[2] = max(ib[2] - 1, 0)
        ib[4] = max(ib[4] - 1, 0)
    return nd


@nb.njit(**_NB)
def _rigid_tally(lo, hi, dims, c, rh, msp, min_inside, C, vol, mask, done, box, counts):
    """:func:`_fine_tally` against an obstacle (side 1's lattice field read, vol = sdf
    alone), after :func:`_rigid_sdf`: the mask where done and, when completed (counts[2] =
    1), at the origins of the cells whose sdf changes sign (or touches 0), the only cells
    where marching cubes reads the mask (elsewhere it stays False: no triangle either
    way)."""
    d0, d1, d2 = dims[0], dims[1], dims[2]
    if not _tally(lo, hi, dims, c, rh, msp, True, C, vol, mask, done, box, counts,
                  min_inside):
        return
    m = np.int64(0)
    for i in range(d0):
        for j in range(d1):
            for k in range(d2):
                if (not done[m] and i < d0 - 1 and j < d1 - 1 and k < d2 - 1
                        and _sign_change(vol, m, d1, d2)):
                    mask[m] = C.f1[m] + _gnorm(C.g1, m) * msp >= c
                m += 1


@nb.njit(**_NB)
def _coarse_pass(lo, hi, r, sides, G, C):
    """The coarse grid's candidates over [lo, hi] (``G.coarse`` points per axis; cell bound
    r, m), in one call: side 1's lattice field, the points that pass its bound (their index
    box into G.ib), side 2's lattice field over that box only (the tally reads it nowhere
    else) and :func:`_coarse_tally`, the candidates' box into G.box. Returns their count
    (0: G.box set to the empty box)."""
    (L1, slot1), (L2, slot2) = sides.a1, sides.a2
    _lattice_box(lo, hi, G.cdims, G.cfull, L1, slot1, C.f1, C.g1, C)
    n = G.coarse
    if not _any_near(n, G.c, r, C, G.ib):
        for a in range(3):
            G.box[a] = np.inf
            G.box[3 + a] = -np.inf
        return 0
    if not sides.rigid:
        _lattice_box(lo, hi, G.cdims, G.ib, L2, slot2, C.f2, C.g2, C)
    return _coarse_tally(lo, hi, n, G.c, r, sides.rigid, sides.obst, C, G.box)


@nb.njit(**_NB)
def _fine_pass(tlo, thi, rh, msp, min_inside, sides, G, C):
    """One fine grid (``G.dims``, ``G.full`` its whole index box) over [tlo, thi] in one
    call: :func:`_fine_masks` / :func:`_tally` / :func:`_fine_complete` between layers,
    :func:`_rigid_sdf` / :func:`_rigid_tally` against an obstacle, each side's lattice field
    only over the index box of the points the tests read (G.ib, G.ib2, G.slab: scratch)."""
    (L1, slot1), (L2, slot2) = sides.a1, sides.a2
    dims, c = G.dims, G.c
    vol, mask, done, box, counts = G.vol, G.mask, G.done, G.box, G.counts
    if sides.rigid:
        if _rigid_sdf(tlo, thi, dims, rh, sides.obst, C, vol, mask, done, G.ib):
            _lattice_box(tlo, thi, dims, G.ib, L1, slot1, C.f1, C.g1, C)
        _rigid_tally(tlo, thi, dims, c, rh, msp, min_inside, C, vol, mask, done, box, counts)
        return
    _lattice_box(tlo, thi, dims, G.full, L1, slot1, C.f1, C.g1, C)
    if _fine_masks(dims, c, rh, msp, C, mask, done, G.ib, G.ib2):
        _lattice_box(tlo, thi, dims, G.ib, L2, slot2, C.f2, C.g2, C)
    if _tally(tlo, thi, dims, c, rh, msp, False, C, vol, mask, done, box, counts, min_inside):
        # completed: marching cubes also reads f1 - f2 at the corners of masked cells (the
        # done box is written already)
        _lattice_ring(tlo, thi, dims, G.ib2, G.ib, L2, slot2, C.f2, C.g2, C, G.slab)
        _fine_complete(dims, C, vol, mask, done)


@nb.njit(**_NBI)
def _vnorm3(x, y, z):
    """:func:`_vnorm` of (x, y, z), bit for bit (BLAS's dot of three: left to right)."""
    return math.sqrt(x * x + y * y + z * z)


@nb.njit(**_NBI)
def _np_max(a, b):
    """np.maximum of two floats that are not NaN (the first of equals, as NumPy)."""
    return a if a >= b else b


@nb.njit(**_NBI)
def _np_min(a, b):
    return a if a <= b else b


@nb.njit(**_NBI)
def _fine_dims(tlo, thi, res, dims, full):
    """About res^3 points over [tlo, thi] with near-cubic cells: the lattice's dims and
    whole index box into dims, full; returns its number of points."""
    e0 = max(thi[0] - tlo[0], 1e-12)
    e1 = max(thi[1] - tlo[1], 1e-12)
    e2 = max(thi[2] - tlo[2], 1e-12)
    h = (e0 * e1 * e2 / (res - 1) ** 3) ** (1.0 / 3.0)
    h = max(h, max(e0, max(e1, e2)) / (4 * res))  # a flat box: keep the count bounded
    dims[0] = max(3, math.ceil(e0 / h) + 1)
    dims[1] = max(3, math.ceil(e1 / h) + 1)
    dims[2] = max(3, math.ceil(e2 / h) + 1)
    for a in range(3):
        full[2 * a] = 0
        full[2 * a + 1] = dims[a] - 1
    return dims[0] * dims[1] * dims[2]


@nb.njit(**_NBI)
def _coarse_cell(lo, hi, n):
    """The cell sides of an n^3 lattice over [lo, hi], m (``(hi - lo) / (n - 1)``)."""
    return (hi[0] - lo[0]) / (n - 1), (hi[1] - lo[1]) / (n - 1), (hi[2] - lo[2]) / (n - 1)


@nb.njit(**_NBI)
def _coarse_step(lo, hi, h, sides, G, C):
    """One coarse pass over [lo, hi] (cells h; lo, hi may be G.tlo, G.thi) and the box of
    its candidates grown by a cell, clipped to [lo, hi], into G.tlo, G.thi (np.maximum and
    np.minimum); False where there are none."""
    if _coarse_pass(lo, hi, _vnorm3(h[0], h[1], h[2]), sides, G, C) == 0:
        return False
    for a in range(3):
        G.tlo[a] = _np_max(G.box[a] - h[a], lo[a])
        G.thi[a] = _np_min(G.box[3 + a] + h[a], hi[a])
    return True


@nb.njit(**_NB)
def _candidates_pass(lo, hi, sides, G, C):
    """The box (G.tlo, G.thi) around the coarse grid points that may be in contact; False
    where there are none. A second coarse pass, on the candidate box with as much smaller
    cells, settles near misses (a hand hanging beside a thigh) before the fine grid."""
    h = _coarse_cell(lo, hi, G.coarse)
    if not _coarse_step(lo, hi, h, sides, G, C):
        return False
    h2 = _coarse_cell(G.tlo, G.thi, G.coarse)
    if _vnorm3(h2[0], h2[1], h2[2]) < _SECOND_PASS * _vnorm3(h[0], h[1], h[2]):
        return _coarse_step(G.tlo, G.thi, h2, sides, G, C)
    return True


@nb.njit(**_NB)
def _crossed_mask(dims, vol, mask):
    """Marching cubes' mask narrowed to the cells it can emit from: scikit-image's Lewiner
    routine reads a cell's mask at the cell's far corner (i + 1, j + 1, k + 1) and emits
    nothing from a cell whose corners are all > 0 or all < 0 (neither a sign change nor a
    0 or a NaN), so the mask is cleared there and on the lattice's first planes (no cell's
    far corner): the same vertices and triangles in the same order, bit for bit, without
    its visits of the cells that emit nothing."""
    d0, d1, d2 = dims[0], dims[1], dims[2]
    m = np.int64(0)
    for i in range(d0):
        for j in range(d1):
            for k in range(d2):
                if mask[m] and (i == 0 or j == 0 or k == 0
                                or not _sign_change(vol, m - (d1 + 1) * d2 - 1, d1, d2)):
                    mask[m] = False
                m += 1


@nb.njit(**_NB)
def _may_emit(vol, n):
    """Marching cubes can emit a triangle from vol[:n]: the values are not all > 0 or all
    < 0 (NumPy's min and max, NaN propagating, as the wrapper's check reads them)."""
    mn = mx = vol[0]
    for m in range(n):
        v = vol[m]
        if v != v:
            return True
        mn = min(mn, v)
        mx = max(mx, v)
    return not (0.0 < mn or 0.0 > mx)


@nb.njit(**_NB)
def _grids_kernel(lo, hi, a1, a2, obst, rigid, G, C, cand, given):
    """:func:`_grids` from plain tuples (Python's side of a call types a plain tuple's
    arrays in Numba's C dispatcher, a NamedTuple's in Python at ~0.15 us an array): each
    side ``(tuple(LayerArrays), slot map)``, ``tuple(GridWork)``, ``tuple(ContactWork)``;
    the bundles are rebuilt here."""
    sides = _Sides((LayerArrays(*a1[0]), a1[1]), (LayerArrays(*a2[0]), a2[1]), obst, rigid)
    return _grids(lo, hi, sides, GridWork(*G), ContactWork(*C), cand, given)


@nb.njit(**_NB)
def _grids(lo, hi, sides, G, C, cand, given):
    """The narrow phase's grids over the overlap box [lo, hi] in one call: the coarse
    candidates (:func:`_candidates_pass`; with ``given``, their box (tlo, thi) as that pass
    left it, ``cand`` (6,), from :func:`_coarse_alive`), then the fine grid of f1 - f2 (rigid: the
    obstacle's sdf) over their box (:func:`_fine_pass`), zoomed onto the near-contact
    region while fewer than _MIN_INSIDE points lie inside both objects (at most _REFINE
    times). Returns 1 with the completed grid in G (dims, vol, mask, tlo, spacing;
    G.counts[3]: marching cubes may emit, G.counts[4]: points evaluated), 0 when no point
    is inside both, or -N when a fine grid of N points does not fit G's or C's scratch
    (nothing is kept: grow them and call again)."""
    if given:
        for a in range(3):
            G.tlo[a] = cand[a]
            G.thi[a] = cand[3 + a]
    elif not _candidates_pass(lo, hi, sides, G, C):
        return 0
    tlo, thi, sp, box, counts = G.tlo, G.thi, G.spacing, G.box, G.counts
    n_points = G.coarse ** 3
    N = _fine_dims(tlo, thi, G.resolution, G.dims, G.full)
    for refine in range(_REFINE + 1):
        if N > G.vol.shape[0] or N > C.f1.shape[0]:
            return -N
        n_points += N
        for a in range(3):
            sp[a] = max(thi[a] - tlo[a], 1e-12) / (G.dims[a] - 1)
        # a lens thinner than a cell holds no grid point: test within half a cell
        # diagonal to first order (false positives die later: depth > 0 on the surface)
        msp = _vnorm3(sp[0], sp[1], sp[2])
        _fine_pass(tlo, thi, 0.5 * msp, msp, _MIN_INSIDE if refine < _REFINE else 0, sides,
                   G, C)
        if counts[0] == 0:
            return 0
        if counts[2]:  # vol completed: enough points inside both, or the last zoom
            counts[3] = _may_emit(G.vol, N)
            counts[4] = n_points
            _crossed_mask(G.dims, G.vol, G.mask)
            return 1
        # too few grid points inside both: zoom the grid onto the near-contact region
        for a in range(3):
            tlo[a] = _np_max(box[a] - sp[a], lo[a])
            thi[a] = _np_min(box[3 + a] + sp[a], hi[a])
        N = _fine_dims(tlo, thi, G.resolution, G.dims, G.full)
    return 0  # unreachable: the last zoom always completes


@nb.njit(**_NB)
def _coarse_alive(lo, hi, L1t, slots1, L2t, slots2, obst, rigid, Gt, Ct, alive, cand):
    """:func:`_candidates_pass` of several pairs of one pair of layers in one call, into
    alive (Q,) bool and, where alive, the candidates' box it leaves (G.tlo, G.thi) into
    cand (Q, 6): pair q's overlap box [lo[q], hi[q]] (Q, 3) and one-slot maps slots1[q],
    slots2[q] ((Q, n1), (Q, n2) int64), its sides as :class:`_Sides` with ``obst`` and
    ``rigid`` (the layer pairs' :data:`_NO_OBSTACLE`, False). A pair without candidates
    ends the narrow phase there (:func:`_grids_kernel` returns 0 first); this way it costs
    no dispatch of the grids' bundles. L1t, L2t, Gt, Ct: plain tuples of the layers'
    LayerArrays, the GridWork and the ContactWork (see :func:`_grids_kernel`)."""
    L1, L2 = LayerArrays(*L1t), LayerArrays(*L2t)
    G, C = GridWork(*Gt), ContactWork(*Ct)
    for q in range(lo.shape[0]):
        sides = _Sides((L1, slots1[q]), (L2, slots2[q]), obst, rigid)
        alive[q] = _candidates_pass(lo[q], hi[q], sides, G, C)
        if alive[q]:
            for a in range(3):
                cand[q, a] = G.tlo[a]
                cand[q, 3 + a] = G.thi[a]


@nb.njit(**_NBI)
def _column_boxes(L, sk, spans, boxes):
    """For each skeleton s of layer L with a column (sk[s] >= 0): its primitives' span
    [p0, p1) into spans[sk[s]] and its support's AABB (lo, hi; the cores grown by their
    reach, beyond which its field and gradient are exactly 0) into boxes[sk[s]]."""
    P = L.prims.shape[0]
    p0 = np.int64(0)
    while p0 < P:
        s = L.prim_skel[p0]
        p1 = p0 + 1
        while p1 < P and L.prim_skel[p1] == s:
            p1 += 1
        t = sk[s]
        if t >= 0:
            spans[t, 0] = p0
            spans[t, 1] = p1
            for a in range(3):
                boxes[t, a] = np.inf
                boxes[t, 3 + a] = -np.inf
            for p in range(p0, p1):
                ext = _reach(L, s, p)
                npts = 1 if L.prims[p, 0] == 0.0 else (2 if L.prims[p, 0] == 1.0 else 3)
                for q in range(npts):
                    for a in range(3):
                        boxes[t, a] = min(boxes[t, a], L.prims[p, 1 + 3 * q + a] - ext)
                        boxes[t, 3 + a] = max(boxes[t, 3 + a], L.prims[p, 1 + 3 * q + a] + ext)
        p0 = p1


@nb.njit(**_NBI)
def _block_bounds(blk, n):
    """The bounding box (lo, hi) of the block's n points."""
    x0 = x1 = blk[_BX]
    y0 = y1 = blk[_BY]
    z0 = z1 = blk[_BZ]
    for k in range(1, n):
        x0, x1 = min(x0, blk[_BX + k]), max(x1, blk[_BX + k])
        y0, y1 = min(y0, blk[_BY + k]), max(y1, blk[_BY + k])
        z0, z1 = min(z0, blk[_BZ + k]), max(z1, blk[_BZ + k])
    return x0, y0, z0, x1, y1, z1


@nb.njit(**_NBI)
def _column_block(L, t, cols, bb, blk, col, n, fresh):
    """Column t's skeleton contribution (layer L) and its gradient at the block's n points
    added to col's four rows (with ``fresh``, zeroed first: 0 + each value, as eval_point
    adds it to a zero); False, col untouched, when the block's box bb misses the support's
    box (every value is 0)."""
    b = cols.boxes[t]
    if bb[0] > b[3] or bb[3] < b[0] or bb[1] > b[4] or bb[4] < b[1] or bb[2] > b[5] \
            or bb[5] < b[2]:
        return False
    p0, p1 = cols.spans[t, 0], cols.spans[t, 1]
    s = L.prim_skel[p0]
    if fresh:
        for k in range(n):
            col[k] = col[BLOCK + k] = col[2 * BLOCK + k] = col[3 * BLOCK + k] = 0.0
    _skeleton_add(L, s, p0, p1, blk, col, n)
    return True


@nb.njit(**_NBI)
def _side_block(L, t0, order, cols, bb, C, S, W, m0, n, write):
    """One side's sum and gradient at the block's points into S's four rows: its columns
    t0 + order[q] added in that (increasing skeleton) order, as eval_point adds the
    skeletons; with ``write`` each column's values also into W[m0:m0 + n] (each column
    into a zeroed scratch first, then added: the same sums, S + (0 + v) = S + v, as S is
    never -0)."""
    col = C.acc
    dst = col if write else S  # one call site of the inlined loops
    for k in range(n):
        S[k] = S[BLOCK + k] = S[2 * BLOCK + k] = S[3 * BLOCK + k] = 0.0
    for q in range(order.shape[0]):
        t = t0 + order[q]
        if _column_block(L, t, cols, bb, C.block, dst, n, write):
            if write:
                for k in range(n):
                    S[k] += col[k]
                    S[BLOCK + k] += col[BLOCK + k]
                    S[2 * BLOCK + k] += col[2 * BLOCK + k]
                    S[3 * BLOCK + k] += col[3 * BLOCK + k]
                for k in range(n):
                    W[m0 + k, t] = col[k]
        elif write:
            for k in range(n):
                W[m0 + k, t] = 0.0


@nb.njit(**_NBI)
def _block_fields(rigid, L1, L2, O, cols, C, W, m0, n, write):
    """Both sides' sums at the block's points: side 1 into C.sums[:4 BLOCK], side 2 (the
    obstacle's sdf and its gradient) into C.sums[4 BLOCK:]. One call site of the sides'
    loops (they are inlined: compiled once)."""
    blk = C.block
    bb = _block_bounds(blk, n)
    for side in range(1 if rigid else 2):
        L = L1 if side == 0 else L2
        _side_block(L, 0 if side == 0 else cols.n1, cols.ord1 if side == 0 else cols.ord2,
                    cols, bb, C, C.sums[4 * BLOCK * side:4 * BLOCK * (side + 1)], W, m0, n,
                    write)
    if rigid:
        S2 = C.sums[4 * BLOCK:]
        for k in range(n):
            S2[k], S2[BLOCK + k], S2[2 * BLOCK + k], S2[3 * BLOCK + k] = _obstacle_sdf(
                blk[_BX + k], blk[_BY + k], blk[_BZ + k], O)


@nb.njit(**_NB)
def _samples_kernel(x, rigid, same, cols, L1, L2, O, C, out):
    """One Newton step of each sample x (K, 3) onto the contact surface (in place), then
    both sides' fields and the per-skeleton contributions at the snapped points into
    ``out`` (a :class:`~flesh.layout.SampleFields`), a block of BLOCK samples at a time.

    ``cols`` (:class:`~flesh.layout.PairColumns`) maps skeletons onto the columns of
    ``out.W`` (side 2's from ``cols.n1`` on); each column is its skeleton's contribution as
    eval_point computes it (the min over its primitives, kernel_eval; an exact 0 beyond its
    support, where eval_point skips it), and each side's sum adds its columns in increasing
    skeleton order, as eval_point adds them, so the sums equal ``Layer.group_sums`` bit for
    bit. C: a :class:`~flesh.layout.ContactWork` (its block scratch)."""
    _column_boxes(L1, cols.sk1, cols.spans, cols.boxes)
    if not rigid and not same:
        _column_boxes(L2, cols.sk2, cols.spans, cols.boxes)
    blk, S = C.block, C.sums
    for m0 in range(0, x.shape[0], BLOCK):
        n = min(BLOCK, x.shape[0] - m0)
        for k in range(n):
            blk[_BX + k], blk[_BY + k], blk[_BZ + k] = x[m0 + k, 0], x[m0 + k, 1], x[m0 + k, 2]
        for it in range(2):  # the fields, a Newton step, the fields at the stepped points
            _block_fields(rigid, L1, L2, O, cols, C, out.W, m0, n, it == 1)
            if it == 1:
                break
            _newton_block(rigid, blk, S, n)
        for k in range(n):
            m = m0 + k
            x[m, 0], x[m, 1], x[m, 2] = blk[_BX + k], blk[_BY + k], blk[_BZ + k]
            out.f1[m] = S[k]
            out.g1[m, 0], out.g1[m, 1], out.g1[m, 2] = S[BLOCK + k], S[2 * BLOCK + k], \
                S[3 * BLOCK + k]
            out.f2[m] = S[4 * BLOCK + k]
            out.g2[m, 0], out.g2[m, 1], out.g2[m, 2] = S[5 * BLOCK + k], S[6 * BLOCK + k], \
                S[7 * BLOCK + k]


@nb.njit(**_NBI)
def _newton_block(rigid, blk, S, n):
    """One Newton step of the block's points onto f1 - f2 = 0 (rigid: sdf = 0) from both
    sides' sums S."""
    for k in range(n):
        if rigid:
            s = S[4 * BLOCK + k]
            q0, q1, q2 = S[5 * BLOCK + k], S[6 * BLOCK + k], S[7 * BLOCK + k]
        else:
            s = S[k] - S[4 * BLOCK + k]
            q0 = S[BLOCK + k] - S[5 * BLOCK + k]
            q1 = S[2 * BLOCK + k] - S[6 * BLOCK + k]
            q2 = S[3 * BLOCK + k] - S[7 * BLOCK + k]
        u = s / max(q0 * q0 + q1 * q1 + q2 * q2, _TINY)
        blk[_BX + k] = blk[_BX + k] - u * q0
        blk[_BY + k] = blk[_BY + k] - u * q1
        blk[_BZ + k] = blk[_BZ + k] - u * q2


@nb.njit(**_NB)
def _keep_inside(rigid, c, F, x, areas, depth):
    """The samples inside both objects (depth > 0, area > 0), moved to the front in order
    (x, areas, F.W's rows) with their depth (f1 - c; between layers (f1 + f2)/2 - c) and,
    into F.g1's rows, the direction of their normal (g1 - g2; rigid: g2). Returns how
    many."""
    n = 0
    for m in range(x.shape[0]):
        d = F.f1[m] - c if rigid else 0.5 * (F.f1[m] + F.f2[m]) - c
        if not (d > 0.0 and areas[m] > 0.0):
            continue
        depth[n] = d
        areas[n] = areas[m]
        for a in range(3):
            x[n, a] = x[m, a]
            F.g1[n, a] = F.g2[m, a] if rigid else F.g1[m, a] - F.g2[m, a]
        for t in range(F.W.shape[1]):
            F.W[n, t] = F.W[m, t]
        n += 1
    return n


@nb.njit(**_NB)
def _exit_kernel(x0, n0, sign, span, c, lin,
                 L, slot, vb, gb, out):
    """Distance along sign*n0 from each x0 (inside the one-slot field) to where the field
    drops below c: a grid of len(lin) distances, refined twice on sub-grids (the first
    sample outside ends a scan)."""
    G = lin.shape[0]
    for m in range(x0.shape[0]):
        lo = 0.0
        width = span
        for _ in range(3):
            last = G - 1
            for j in range(G):
                t = lo + width * lin[j]
                st = sign * t
                f, _gx, _gy, _gz = _side(x0[m, 0] + st * n0[m, 0], x0[m, 1] + st * n0[m, 1],
                                        x0[m, 2] + st * n0[m, 2], L, slot, vb, gb)
                if not f >= c:
                    last = max(j - 1, 0)
                    break
            lo = lo + width * lin[last]
            width = width / (G - 1)
        out[m] = lo + 0.5 * width


@nb.njit(**_NB)
def _lens_kernel(x0, n0, rigid, span, c, lin, L1t, slot1, L2t, slot2, vb, gb, pen, pen2):
    """The penetration along -n0 from x0 out of side 1 (:func:`_exit_kernel`) into pen and,
    between layers, along +n0 out of side 2 into pen2, added to pen (the lens's thickness).
    Returns the largest. L1t, L2t: the sides' ``tuple(LayerArrays)``."""
    L1, L2 = LayerArrays(*L1t), LayerArrays(*L2t)
    _exit_kernel(x0, n0, -1.0, span, c, lin, L1, slot1, vb, gb, pen)
    if not rigid:
        _exit_kernel(x0, n0, 1.0, span, c, lin, L2, slot2, vb, gb, pen2)
        for m in range(pen.shape[0]):
            pen[m] = pen[m] + pen2[m]
    top = pen[0]  # their max (NumPy's: a NaN wins)
    for m in range(pen.shape[0]):
        if not pen[m] <= top:
            top = pen[m]
            if top != top:
                break
    return top


@nb.njit(**_NB)
def _side_kernel(W, t0, v, has_v, sk, x, Wn, out):
    """One side of a patch: its skeletons' weights Wn (K, s) at the samples, W's columns
    [t0, t0 + s) normalised by their sums (NumPy's row sums, :func:`flesh.friction.pairwise_sum`;
    uniform where no skeleton contributes; a single skeleton: all ones), and the samples'
    velocity out (K, 3) = sum_j Wn[:, j] (v_j + omega_j x (x - o_j)), rows v[sk[j]] =
    [v, omega, o], skeletons in column order (zeros without ``has_v``), skipping the
    skeletons with no weight at the sample (their terms are exact zeros). The weights' cases
    are decided per sample, outside the loops over its skeletons."""
    ns = sk.shape[0]
    for k in range(x.shape[0]):
        if ns == 1:
            Wn[k, 0] = 1.0
        else:
            t = pairwise_sum(W[k], t0, ns)
            if t > 0:
                den = max(t, _TINY)
                for j in range(ns):
                    Wn[k, j] = W[k, t0 + j] / den
            else:
                for j in range(ns):
                    Wn[k, j] = 1.0 / ns
        o0 = o1 = o2 = 0.0
        if has_v:
            for j in range(ns):
                ww = Wn[k, j]
                if ww == 0.0:  # adds an exact 0 (the velocities are finite: step checks
                    continue  # them): most of a big group's skeletons miss a sample
                r = v[sk[j]]
                dx, dy, dz = x[k, 0] - r[6], x[k, 1] - r[7], x[k, 2] - r[8]
                o0 += ww * (r[0] + (r[4] * dz - r[5] * dy))
                o1 += ww * (r[1] + (r[5] * dx - r[3] * dz))
                o2 += ww * (r[2] + (r[3] * dy - r[4] * dx))
        out[k, 0], out[k, 1], out[k, 2] = o0, o1, o2


@nb.njit(**_NB)
def _patch_pressure(areas, depth, n, v1, v2, P, D, dv, pressure, load, fk):
    """Section 3.1's pressure with damping at a patch's K samples, in one pass: dv (K, 3) =
    v2 - v1 (m/s), the patch's mean approach vbar = sum_k w_k dv_k / max(sum_k w_k, _TINY)
    with w = areas depth (their sum NumPy's pairwise one, the weighted sum in sample
    order), pressure (K,) = max(P depth + D n . vbar, 0) (Pa; NaN kept and -0 made +0, as
    ``np.maximum``), load (K,) = areas pressure (N) and fk (K, 3) = load n (N).

    Damping acts on the depth-weighted mean approach, not per sample: per-sample rigid
    velocities would make a rolling ball's leading half push harder than its trailing
    half, a rolling resistance of ~0.2 m g at auto-coat damping."""
    K = areas.shape[0]
    s0 = s1 = s2 = 0.0
    for k in range(K):
        w = areas[k] * depth[k]
        load[k] = w  # the weights, summed pairwise below (load is written again after)
        d0, d1, d2 = v2[k, 0] - v1[k, 0], v2[k, 1] - v1[k, 1], v2[k, 2] - v1[k, 2]
        dv[k, 0], dv[k, 1], dv[k, 2] = d0, d1, d2
        s0 += w * d0
        s1 += w * d1
        s2 += w * d2
    den = pairwise_sum(load, 0, K)
    den = _TINY if _TINY > den else den  # Python's max(den, _TINY), a NaN kept
    b0, b1, b2 = s0 / den, s1 / den, s2 / den
    for k in range(K):
        q = P * depth[k] + D * (n[k, 0] * b0 + n[k, 1] * b1 + n[k, 2] * b2)
        p = q if (q > 0.0 or q != q) else 0.0
        pressure[k] = p
        ld = areas[k] * p
        load[k] = ld
        fk[k, 0], fk[k, 1], fk[k, 2] = ld * n[k, 0], ld * n[k, 1], ld * n[k, 2]


@nb.njit(**_NB)
def _patch_totals(areas, tau, has_tau, load, dv, fk, out):
    """A patch's totals after friction: fk (K, 3) += areas tau (the tractions' forces, N;
    with ``has_tau``), out[0:3] = sum_k fk (N), out[3:6] = sum_k areas tau (N; zeros
    without ``has_tau``), both in sample order (NumPy's axis-0 sums), and out[6:9] = section
    3.3's relative velocity of side 2, sum_k wn_k dv_k with wn = load / sum load (pairwise;
    uniform 1/K where the load does not sum to > 0), m/s."""
    K = areas.shape[0]
    for a in range(9):
        out[a] = 0.0
    for k in range(K):
        if has_tau:
            a = areas[k]
            t0, t1, t2 = a * tau[k, 0], a * tau[k, 1], a * tau[k, 2]
            fk[k, 0], fk[k, 1], fk[k, 2] = fk[k, 0] + t0, fk[k, 1] + t1, fk[k, 2] + t2
            out[3] += t0
            out[4] += t1
            out[5] += t2
        out[0] += fk[k, 0]
        out[1] += fk[k, 1]
        out[2] += fk[k, 2]
    tot = pairwise_sum(load, 0, K)
    for k in range(K):
        wn = load[k] / tot if tot > 0 else 1.0 / K
        out[6] += wn * dv[k, 0]
        out[7] += wn * dv[k, 1]
        out[8] += wn * dv[k, 2]


@nb.njit(**_NB)
def _overlapping(boxes, rows, keep):
    """The broad phase of the layer pairs: the indices q (in order) of the pairs whose
    support boxes ``boxes[rows[q, 0]]`` and ``boxes[rows[q, 1]]`` (lo, hi) overlap, into
    keep; returns how many."""
    n = 0
    for q in range(rows.shape[0]):
        A = boxes[rows[q, 0]]
        B = boxes[rows[q, 1]]
        if not (A[0] > B[3] or B[0] > A[3] or A[1] > B[4] or B[1] > A[4] or A[2] > B[5]
                or B[2] > A[5]):
            keep[n] = q
            n += 1
    return n


@nb.njit(**_NB)
def _bounds_kernel(prims, prim_skel, kern, eps, skel_group, out):
    """Support AABB (lo, hi) of each group's primitives into out (G, 6), as
    ``Layer.group_bounds`` computes them (inf / -inf for an empty group)."""
    for g in range(out.shape[0]):
        for a in range(3):
            out[g, a] = np.inf
            out[g, 3 + a] = -np.inf
    for p in range(prims.shape[0]):
        s = prim_skel[p]
        g = skel_group[s]
        if g < 0:
            continue
        ext = max(prims[p, 10], prims[p, 11]) + kern[s, 4] - kern[s, 2] + eps[s]
        ext = max(ext, 0.0)
        t = prims[p, 0]
        npts = 1 if t == 0 else (2 if t == 1 else 3)
        for a in range(3):
            mn = prims[p, 1 + a]
            mx = mn
            for q in range(1, npts):
                mn = min(mn, prims[p, 1 + 3 * q + a])
                mx = max(mx, prims[p, 1 + 3 * q + a])
            out[g, a] = min(out[g, a], mn - ext)
            out[g, 3 + a] = max(out[g, 3 + a], mx + ext)


_MC_TABLES: list = []


def _mc_tables() -> tuple:
    """:func:`flesh.marching.tables` as a plain tuple (the compiled entries' form)."""
    if not _MC_TABLES:
        _MC_TABLES.append(tuple(marching.tables()))
    return _MC_TABLES[0]


@nb.njit(**_NB)
def _tri_kernel(verts, faces, sp, tlo, x, areas):
    """Centroids x (T, 3) and areas (T,) of the marching-cubes triangles as
    ``skimage.measure.marching_cubes(..., spacing=sp)`` returns them, from Lewiner's
    output (:func:`flesh.marching.lewiner`): verts (V, 3) float32 in index units, faces
    (3 T,) in ascent order. As the wrapper does: vertices times sp in float64, faces
    reversed (gradient_direction="descent"); then tlo (3,) added, the grid origin."""
    for t in range(x.shape[0]):
        a, b, d = faces[3 * t + 2], faces[3 * t + 1], faces[3 * t]
        ax = np.float64(verts[a, 0]) * sp[0] + tlo[0]
        ay = np.float64(verts[a, 1]) * sp[1] + tlo[1]
        az = np.float64(verts[a, 2]) * sp[2] + tlo[2]
        bx = np.float64(verts[b, 0]) * sp[0] + tlo[0]
        by = np.float64(verts[b, 1]) * sp[1] + tlo[1]
        bz = np.float64(verts[b, 2]) * sp[2] + tlo[2]
        cx = np.float64(verts[d, 0]) * sp[0] + tlo[0]
        cy = np.float64(verts[d, 1]) * sp[1] + tlo[1]
        cz = np.float64(verts[d, 2]) * sp[2] + tlo[2]
        x[t, 0] = (ax + bx + cx) / 3.0
        x[t, 1] = (ay + by + cy) / 3.0
        x[t, 2] = (az + bz + cz) / 3.0
        ux, uy, uz = bx - ax, by - ay, bz - az
        vx, vy, vz = cx - ax, cy - ay, cz - az
        nx = uy * vz - uz * vy
        ny = uz * vx - ux * vz
        nz = ux * vy - uy * vx
        areas[t] = 0.5 * math.sqrt(nx * nx + ny * ny + nz * nz)


@nb.njit(**_NB)
def _unit_rows(g, k, n):
    """n[:k] = g[:k] / max(|g|, _TINY) row by row, as NumPy's
    ``g / np.maximum(np.sqrt(np.einsum("ij,ij->i", g, g)), _TINY)[:, None]`` rounds it
    (einsum sums a row of three as (x^2 + z^2) + y^2)."""
    for m in range(k):
        gx, gy, gz = g[m, 0], g[m, 1], g[m, 2]
        d = max(math.sqrt((gx * gx + gz * gz) + gy * gy), _TINY)
        n[m, 0], n[m, 1], n[m, 2] = gx / d, gy / d, gz / d


@nb.njit(**_NBI)
def _masked_cells(mask, cells):
    """The cells whose far corner is masked, as their min corners in C order, into cells
    (what ``np.argwhere(mask[1:, 1:, 1:])`` lists: the cells scikit-image's routine visits
    for ``mask``); returns how many."""
    d0, d1, d2 = mask.shape
    n = 0
    for i in range(1, d0):
        for j in range(1, d1):
            for k in range(1, d2):
                if mask[i, j, k]:
                    cells[n, 0], cells[n, 1], cells[n, 2] = i - 1, j - 1, k - 1
                    n += 1
    return n


@nb.njit(**_NB)
def _surface_kernel(vol, mask, sp, tlo, rigid, same, c, cols, L1, L2, O, C, T, SW):
    """:func:`_surface` from plain tuples of the bundles (cols, L1, L2, C, T, SW; see
    :func:`_grids_kernel`), rebuilt here."""
    return _surface(vol, mask, sp, tlo, rigid, same, c, PairColumns(*cols), LayerArrays(*L1),
                    LayerArrays(*L2), O, ContactWork(*C), MCTables(*T), SurfaceWork(*SW))


@nb.njit(**_NB)
def _surface(vol, mask, sp, tlo, rigid, same, c, cols, L1, L2, O, C, T, SW):
    """The contact-surface samples of one fine grid (vol, mask: (n0, n1, n2); spacing sp,
    origin tlo) in one call: Lewiner marching cubes of vol at 0 over the cells whose far
    corner is masked (scikit-image's triangles for that mask, bit for bit; T:
    :func:`flesh.marching.tables`), the triangles' centroids and areas (:func:`_tri_kernel`),
    a Newton step and both sides' fields and per-skeleton weights (:func:`_samples_kernel`),
    the samples inside both objects moved to the front (:func:`_keep_inside`, their depth)
    and their unit normals. Into SW (:class:`~flesh.layout.SurfaceWork`, whose cells hold a
    row per grid point); returns how many samples, or -1 when a buffer is too small (then
    SW.need says what is needed: grow and call again)."""
    n1, n2 = vol.shape[1], vol.shape[2]
    nc = _masked_cells(mask, SW.cells)
    m = max(nc, 1)
    for a in range(3):
        SW.need[a] = 0
    if 8 * n1 * n2 > SW.layers.shape[0] or 39 * m > SW.verts.shape[0] \
            or 36 * m > SW.faces.shape[0]:
        SW.need[0], SW.need[1] = 8 * n1 * n2, m
        return -1
    W = MCWork(SW.layers[:8 * n1 * n2].reshape(2, 4 * n1 * n2),
               SW.verts[:39 * m].reshape(13 * m, 3), SW.faces[:36 * m], SW.v, SW.n)
    nv, nf = marching.lewiner(vol, SW.cells[:nc], T, W)
    if nv == 0 or nf == 0:
        return 0
    S = cols.spans.shape[0]
    if nf > SW.x.shape[0] or nf * S > SW.W.shape[0]:
        SW.need[2] = nf
        return -1
    x, areas = SW.x[:nf], SW.areas[:nf]
    F = SampleFields(SW.f1[:nf], SW.g1[:nf], SW.f2[:nf], SW.g2[:nf],
                     SW.W[:nf * S].reshape(nf, S))
    _tri_kernel(W.verts[:nv], W.faces[:3 * nf], sp, tlo, x, areas)
    _samples_kernel(x, rigid, same, cols, L1, L2, O, C, F)
    k = _keep_inside(rigid, c, F, x, areas, SW.depth[:nf])
    _unit_rows(F.g1, k, SW.nrm)
    return k


@nb.njit(**_NB)
def _count_positive(w):
    """How many entries of w (K, s) are > 0 (``np.count_nonzero(w > 0)``, without its
    (K, s) temporary): the rows :func:`_distribute_kernel` writes."""
    n = 0
    for k in range(w.shape[0]):
        for j in range(w.shape[1]):
            n += w[k, j] > 0
    return n


@nb.njit(**_NB)
def _distribute_kernel(sk, bodies, w, x, fk, o_sk, o_body, o_x, o_f):
    """Rows (sample k, skeleton j) with w[k, j] > 0, in row-major order: skeleton, body,
    point x[k] and force w[k, j] fk[k]. Returns the number of rows written."""
    n = 0
    for k in range(w.shape[0]):
        for j in range(w.shape[1]):
            ww = w[k, j]
            if ww > 0:
                s = sk[j]
                o_sk[n] = s
                o_body[n] = bodies[s]
                o_x[n, 0], o_x[n, 1], o_x[n, 2] = x[k, 0], x[k, 1], x[k, 2]
                o_f[n, 0], o_f[n, 1], o_f[n, 2] = ww * fk[k, 0], ww * fk[k, 1], ww * fk[k, 2]
                n += 1
    return n


# -- exact broad-phase prunes ----------------------------------------------------------
# Both bound each skeleton's support by its primitives' cores (point, segment; a triangle
# by its bounding sphere) grown by the reach of :func:`_reach` (beyond it the field and its
# gradient are exactly 0), so they err only on the side of keeping a pair; _PRUNE_GAP and
# _PRUNE_TOL cover the rounding of the bounds and the obstacles' rotations.
_PRUNE_GAP = 1e-6  # m, and _PRUNE_REL of the distances: an obstacle's rotation is
_PRUNE_REL = 1e-5  # orthonormal to ~1e-5 (flesh.obstacles), which bounds how far its
# distance is from 1-Lipschitz and a Newton step from its surface
_PRUNE_TOL = 1e-9  # field units: the obstacle bound's rounding is ~1e-15


@nb.njit(**_NBI)
def _core(prim):
    """A primitive's core as a segment (ax, ay, az, bx, by, bz) (a point: a = b) and an
    extra radius (a triangle: its bounding sphere about the vertex mean)."""
    t = prim[0]
    if t == 0.0:
        return prim[1], prim[2], prim[3], prim[1], prim[2], prim[3], 0.0
    if t == 1.0:
        return prim[1], prim[2], prim[3], prim[4], prim[5], prim[6], 0.0
    cx = (prim[1] + prim[4] + prim[7]) / 3.0
    cy = (prim[2] + prim[5] + prim[8]) / 3.0
    cz = (prim[3] + prim[6] + prim[9]) / 3.0
    rad = 0.0
    for q in range(3):
        dx, dy, dz = prim[1 + 3 * q] - cx, prim[2 + 3 * q] - cy, prim[3 + 3 * q] - cz
        rad = max(rad, math.sqrt(dx * dx + dy * dy + dz * dz))
    return cx, cy, cz, cx, cy, cz, rad


@nb.njit(**_NBI)
def _clamp01(x):
    return min(max(x, 0.0), 1.0)


@nb.njit(**_NBI)
def _segment_distance(ax, ay, az, bx, by, bz, cx, cy, cz, dx, dy, dz):
    """Distance between the segments [a, b] and [c, d], m (Ericson, Real-Time Collision
    Detection, 5.1.9: the closest parameters, clamped; points as zero-length segments)."""
    ux, uy, uz = bx - ax, by - ay, bz - az
    vx, vy, vz = dx - cx, dy - cy, dz - cz
    wx, wy, wz = ax - cx, ay - cy, az - cz
    a = ux * ux + uy * uy + uz * uz
    e = vx * vx + vy * vy + vz * vz
    f = vx * wx + vy * wy + vz * wz
    s = 0.0
    t = 0.0
    if a <= 0.0:
        if e > 0.0:
            t = _clamp01(f / e)
    else:
        cc = ux * wx + uy * wy + uz * wz
        if e <= 0.0:
            s = _clamp01(-cc / a)
        else:
            b = ux * vx + uy * vy + uz * vz
            den = a * e - b * b
            s = _clamp01((b * f - cc * e) / den) if den > 0.0 else 0.0
            t = (b * s + f) / e
            if t < 0.0:
                t = 0.0
                s = _clamp01(-cc / a)
            elif t > 1.0:
                t = 1.0
                s = _clamp01((b - cc) / a)
    px = wx + s * ux - t * vx
    py = wy + s * uy - t * vy
    pz = wz + s * uz - t * vz
    return math.sqrt(px * px + py * py + pz * pz)


@nb.njit(**_NB)
def _supports_apart(L1t, slot1, L2t, slot2):
    """The supports of the skeletons with slot1 >= 0 (layer L1) and slot2 >= 0 (L2) are
    disjoint: then every point of the coarse grid has f1 = |grad f1| = 0 or f2 = |grad f2|
    = 0 and the narrow phase finds no candidate (c > 0). L1t, L2t: the layers'
    ``tuple(LayerArrays)`` (plain tuples: see :func:`_grids_kernel`)."""
    L1, L2 = LayerArrays(*L1t), LayerArrays(*L2t)
    for p in range(L1.prims.shape[0]):
        s = L1.prim_skel[p]
        if slot1[s] < 0:
            continue
        a0, a1, a2, b0, b1, b2, ra = _core(L1.prims[p])
        ra += _reach(L1, s, p)
        for q in range(L2.prims.shape[0]):
            u = L2.prim_skel[q]
            if slot2[u] < 0:
                continue
            c0, c1, c2, d0, d1, d2, rb = _core(L2.prims[q])
            gap = _segment_distance(a0, a1, a2, b0, b1, b2, c0, c1, c2, d0, d1, d2)
            if gap - ra - rb - _reach(L2, u, q) <= _PRUNE_GAP:
                return False
    return True


@nb.njit(**_NB)
def _core_points(L, slot, plane, pts, rad):
    """Where the obstacle prune (:meth:`ContactSolver._skin_clear`) reads the obstacle's
    distance, per primitive of the skeletons with slot >= 0 (in primitive order, three
    rows each): against a plane (its distance is linear) the core's vertices (rad 0; a
    point's or a segment's last rows repeat one), else the core's centre and its radius
    about it (a 1-Lipschitz distance is at most that much lower on the core). Returns the
    rows written."""
    n = 0
    for p in range(L.prims.shape[0]):
        if slot[L.prim_skel[p]] < 0:
            continue
        prim = L.prims[p]
        if plane:
            nv = 1 if prim[0] == 0.0 else (2 if prim[0] == 1.0 else 3)
            for q in range(3):
                qq = min(q, nv - 1)
                pts[n + q, 0] = prim[1 + 3 * qq]
                pts[n + q, 1] = prim[2 + 3 * qq]
                pts[n + q, 2] = prim[3 + 3 * qq]
                rad[n + q] = 0.0
        else:
            a0, a1, a2, b0, b1, b2, r = _core(prim)
            hx, hy, hz = 0.5 * (b0 - a0), 0.5 * (b1 - a1), 0.5 * (b2 - a2)
            for q in range(3):
                pts[n + q, 0], pts[n + q, 1], pts[n + q, 2] = a0 + hx, a1 + hy, a2 + hz
                rad[n + q] = r + math.sqrt(hx * hx + hy * hy + hz * hz)
        n += 3
    return n


@nb.njit(**_NB)
def _clear_bound(L, slot, c, d, rad):
    """The obstacle prune's test from the distances d at :func:`_core_points`' rows (rad
    subtracted): no point within _PRUNE_GAP of the obstacle's surface is closer to a core
    than ``max(d - rad - gap, 0)``, so no skeleton's kernel there exceeds its value at that
    distance less the primitive's radius; True when their sum stays below c - _PRUNE_TOL."""
    bound = 0.0
    P = L.prims.shape[0]
    n = 0
    p0 = np.int64(0)
    while p0 < P:
        s = L.prim_skel[p0]
        p1 = p0 + 1
        while p1 < P and L.prim_skel[p1] == s:
            p1 += 1
        if slot[s] >= 0:
            lb = np.inf
            for p in range(p0, p1):
                dmin = np.inf
                for q in range(n, n + 3):
                    dmin = min(dmin, d[q] - rad[q] - _PRUNE_REL * (abs(d[q]) + rad[q]))
                n += 3
                prim = L.prims[p]
                lb = min(lb, max(dmin - _PRUNE_GAP, 0.0) - max(prim[10], prim[11]))
            row = L.kern[s]
            v, _d = kernel_eval(row, lb + row[2] - L.eps[s])
            bound += v
        p0 = p1
    return bound < c - _PRUNE_TOL


@nb.njit(**_NB)
def _skin_clear_kernel(Lt, slot, plane, c, O, pts, rad, d):
    """The obstacle prune of :meth:`ContactSolver._skin_clear` in one call: the cores'
    points (:func:`_core_points`, into pts and rad), the obstacle's distance there (into d)
    and the bound (:func:`_clear_bound`). Lt: the layer's ``tuple(LayerArrays)``."""
    L = LayerArrays(*Lt)
    m = _core_points(L, slot, plane, pts, rad)
    for q in range(m):
        d[q], _gx, _gy, _gz = _obstacle_sdf(pts[q, 0], pts[q, 1], pts[q, 2], O)
    return _clear_bound(L, slot, c, d, rad)


_NO_ANCHOR = np.zeros(3)  # a new contact's anchor (unread)
_NO_OBSTACLE = Obstacle("sphere", [1.0, 0.0, 0.0]).compiled_args()
_NO_CANDIDATES = np.zeros(6)  # _grids_kernel's cand where it runs the coarse pass itself


class _PairPlan(NamedTuple):
    """Per-pair slot maps of the narrow phase (:meth:`ContactSolver._plan`).

    g1, g2: int64 skeletons of each side's group (g2 empty against an obstacle);
    one1, one2: (n,) int64 one-slot maps (0 for the group's skeletons, -1 elsewhere) for the
    coarse/fine grids and the penetration; cols: the samples' per-skeleton columns
    (:class:`~flesh.layout.PairColumns`); S: columns in all; vb, gb: scratch of the
    penetration's kernel.
    """

    g1: np.ndarray
    g2: np.ndarray
    one1: np.ndarray
    one2: np.ndarray
    cols: PairColumns
    S: int
    vb: np.ndarray
    gb: np.ndarray


class _Sides(NamedTuple):
    """The two sides of a pair as the kernels take them: ``(LayerArrays, one-slot map)``
    each (the obstacle's layer side repeats side 1), the obstacle's compiled arguments
    (:data:`_NO_OBSTACLE` between layers) and whether side 2 is that obstacle."""

    a1: tuple
    a2: tuple
    obst: tuple
    rigid: bool


class _FineGrid(NamedTuple):
    """The narrow phase's fine grid: ``vol`` (float32, f1 - f2 or the obstacle's sdf where
    the masked cells read), ``mask``, ``spacing`` (3,) m, origin ``tlo`` (3,) m, and the
    points evaluated so far (coarse and fine)."""

    vol: np.ndarray
    mask: np.ndarray
    spacing: tuple
    tlo: np.ndarray
    n_points: int


class _Samples(NamedTuple):
    """Contact-surface samples inside both objects: points x (K, 3) m, areas (K,) m^2,
    depth (K,) field units, unit normals n (K, 3) pushing side 1 away, and the per-skeleton
    weights W (K, S) of both sides (columns of :class:`_PairPlan`)."""

    x: np.ndarray
    areas: np.ndarray
    depth: np.ndarray
    n: np.ndarray
    W: np.ndarray


def _check_velocity(v, n_skel, li):
    if v is None:
        return None
    a = np.asarray(v, dtype=float)
    if a.ndim != 2 or a.shape[0] != n_skel or a.shape[1] not in (3, 9):
        raise SpecError(f"contact: velocities[{li}] must have shape ({n_skel}, 3) or "
                        f"({n_skel}, 9) [v, w, origin], one row per skeleton, got {a.shape}")
    if not all_finite(a.reshape(-1)):  # one compiled pass when all's well
        row = int(np.nonzero(~np.isfinite(a).all(axis=1))[0][0])
        raise SpecError(f"contact: velocities[{li}] must be finite (m/s, rad/s, m), skeleton "
                        f"{row} is {a[row].tolist()}")
    if a.shape[1] == 3:
        a = np.concatenate([a, np.zeros((n_skel, 6))], axis=1)
    return a


class ContactSolver:
    """Detects contacts, computes reaction forces and installs deformations (section 3).

    Args:
        layers: the deformable layers (:class:`flesh.field.Layer`), one isovalue c.
        obstacles: rigid obstacles (may be replaced per step).
        params: discretization.
        materials: one :class:`Material` per layer (default ``Material()``).
        friction: per layer None or an (n_skeletons, 2) array ``[mu, priority]`` (MuJoCo's
            geom ``friction[0]`` and ``priority`` of the geom each skeleton coats); a group
            takes its skeletons' highest priority and, among those, the largest mu.
            None everywhere and no material ``friction``: frictionless.
        pair_friction: mu of named pairs, ``{frozenset({name1, name2}): mu}`` with group
            names and obstacle names; overrides every other rule.
        exclude: named pairs (``frozenset({group, group-or-obstacle name})``) that never
            make a patch (MuJoCo's ``<exclude>`` and contype/conaffinity, resolved by the
            scene).

    Raises:
        SpecError: layers with different isovalues, a material list of the wrong length,
            non-positive pressure or negative damping, bad deformation parameters.
    """

    def __init__(self, layers: Sequence, obstacles: Sequence[Obstacle] = (),
                 params: ContactParams | None = None,
                 materials: Sequence[Material] | None = None,
                 friction: Sequence | None = None, pair_friction=None, exclude=()):
        self.layers = list(layers)
        cs = {float(L.c) for L in self.layers}
        if len(cs) > 1:
            raise SpecError(f"contact: every layer must share one isovalue c, got {sorted(cs)}")
        self.c = cs.pop() if cs else 0.5
        self.params = params or ContactParams()
        if self.params.resolution < 4 or self.params.coarse < 2:
            raise SpecError(f"contact: resolution must be >= 4 and coarse >= 2, got "
                            f"{self.params.resolution}, {self.params.coarse}")
        self._mu: dict = {}  # pair -> (graphs, mu): pair_mu while the graphs stay
        self.materials = materials if materials is not None else [Material()] * len(self.layers)
        self.friction = friction
        self.pair_friction = pair_friction
        self.exclude = frozenset(exclude)
        self._anchors: dict = {}  # pair key -> friction anchor (3,), m
        self._seen: set = set()
        self._dt = None
        self._mobility = None
        self.obstacles = list(obstacles)
        self._installed_on: set[int] = set()
        self.clear()
        self._bounds: list = [None] * len(self.layers)
        self._graphs: list = [None] * len(self.layers)
        self._pairs: list = []
        self._pairs_exclude = None  # the exclude set self._pairs was made with (None: none yet)
        self._slots_for: list | None = None  # the pair list _slot_mats was made for
        self._slot_mats: dict = {}
        self._bodies: dict[int, np.ndarray] = {}
        self._plans: dict = {}
        self._cwork: ContactWork | None = None  # the batched grids' scratch (_work)
        self._gwork: GridWork | None = None  # the grids' scratch (_grid_work)
        self._swork: SurfaceWork | None = None  # the contact surface's (_surface_work)
        self.pruned = 0  # pairs of the last step the exact broad-phase prunes dropped
        self._core_pts = self._core_rad = self._core_d = None  # the obstacle prune's scratch

    # -- materials and friction (validated, and pair_mu's cache cleared, when assigned) ---
    @property
    def materials(self) -> list:
        """One :class:`Material` per layer."""
        return self._materials

    @materials.setter
    def materials(self, materials: Sequence[Material]) -> None:
        mats = list(materials)
        if len(mats) != len(self.layers):
            raise SpecError(f"contact: expected {len(self.layers)} materials, got {len(mats)}")
        for i, m in enumerate(mats):
            if not (math.isfinite(m.pressure) and m.pressure > 0):
                raise SpecError(f"contact: materials[{i}].pressure must be > 0 Pa, got "
                                f"{m.pressure!r}")
            if not (math.isfinite(m.damping) and m.damping >= 0):
                raise SpecError(f"contact: materials[{i}].damping must be >= 0 Pa s/m, got "
                                f"{m.damping!r}")
            if m.deform is not None:
                m.deform.check(self.c, f"materials[{i}].deform")
            if not stable_gains(m.friction_damping, m.friction_stiffness):
                raise SpecError(f"contact: materials[{i}]: friction_damping "
                                f"{m.friction_damping!r} and friction_stiffness "
                                f"{m.friction_stiffness!r} are outside the explicit stability "
                                "region (damping in [0, 2), stiffness < 4 - 2 damping)")
            if m.friction is not None and not (math.isfinite(m.friction) and m.friction >= 0):
                raise SpecError(f"contact: materials[{i}].friction must be >= 0, got "
                                f"{m.friction!r}")
        self._materials = mats
        self._mu = {}

    @property
    def friction(self) -> list:
        """Per layer None or an (n_skeletons, 2) array ``[mu, priority]``."""
        return self._skeleton_mu

    @friction.setter
    def friction(self, friction: Sequence | None) -> None:
        fr = list(friction) if friction is not None else [None] * len(self.layers)
        if len(fr) != len(self.layers):
            raise SpecError(f"contact: expected {len(self.layers)} friction entries, got "
                            f"{len(fr)}")
        for i, (f, L) in enumerate(zip(fr, self.layers, strict=True)):
            if f is not None:
                a = np.asarray(f, dtype=float)
                if a.shape != (L.n_skeletons, 2) or not np.all(np.isfinite(a)) \
                        or np.any(a[:, 0] < 0):
                    raise SpecError(f"contact: friction[{i}] must be a finite "
                                    f"({L.n_skeletons}, 2) array [mu >= 0, priority], got "
                                    f"shape {a.shape}")
                fr[i] = a
        self._skeleton_mu = fr
        self._mu = {}

    @property
    def pair_friction(self) -> dict:
        """mu of named pairs, ``{frozenset({name1, name2}): mu}``."""
        return self._pair_friction

    @pair_friction.setter
    def pair_friction(self, pairs) -> None:
        self._pair_friction = dict(pairs or {})
        self._mu = {}

    # -- bookkeeping ---------------------------------------------------------------------
    def _refresh(self) -> None:
        changed = False
        boxes_changed = False
        for li, L in enumerate(self.layers):
            key = (L.pose_version, L.graph)
            if self._bounds[li] is None or self._bounds[li][0][0] != key[0] \
                    or self._bounds[li][0][1] is not key[1]:
                # Layer.group_bounds of every group in one compiled pass
                out = np.empty((L.graph.n_groups, 6))
                _bounds_kernel(L.prims, L.prim_skel, L.kern, L.eps,
                               np.ascontiguousarray(L.graph.skeleton_group, dtype=np.int64), out)
                self._bounds[li] = (key, [tuple(row) for row in out.tolist()], out)
                boxes_changed = True
            if self._graphs[li] is not L.graph:
                self._graphs[li] = L.graph
                changed = True
                self._anchors = {}  # pair keys name groups the new graph renumbers
        # the pair list is made again only when a graph or the exclusions changed (a list
        # with no pair, a scene whose only contacts are obstacles, is kept too)
        if changed or self._pairs_exclude is not self.exclude:
            pairs = []
            for li, L in enumerate(self.layers):
                pairs += [(li, a, li, b) for a, b in L.graph.contact_pairs()]
            for la in range(len(self.layers)):
                for lb in range(la + 1, len(self.layers)):
                    for a in range(self.layers[la].graph.n_groups):
                        for b in range(self.layers[lb].graph.n_groups):
                            pairs.append((la, a, lb, b))
            if self.exclude:
                pairs = [q for q in pairs if self._named(*q) not in self.exclude]
            self._pairs = pairs
            self._pairs_exclude = self.exclude
            # each pair's rows in the layers' bounds stacked (_overlapping)
            off = np.cumsum([0] + [L.graph.n_groups for L in self.layers])
            self._pair_rows = np.array([(off[la] + a, off[lb] + b) for la, a, lb, b in pairs],
                                       dtype=np.int64).reshape(-1, 2)
            self._keep = np.empty(len(pairs), dtype=np.int64)
            boxes_changed = True
        if boxes_changed:
            self._boxes = self._bounds[0][2] if len(self.layers) == 1 else \
                np.concatenate([b[2] for b in self._bounds] + [np.zeros((0, 6))])

    def clear(self) -> None:
        """Remove the deformations this solver installed."""
        for li in self._installed_on:
            self.layers[li].clear_deformations()
        self._installed_on = set()
        self._new_rows()

    def _new_rows(self) -> None:
        """Start this step's deformation rows (the layers keep the last step's tables until
        :meth:`_install_tables` replaces them: the narrow phase reads undeformed fields)."""
        self._rows = [[] for _ in self.layers]
        self._obstacle_rows = [False] * len(self.layers)  # an OBSTACLE row among _rows[li]
        self._pslot = [np.full(L.n_skeletons, -1, dtype=np.int64) for L in self.layers]
        self._pslot_max = [-1] * len(self.layers)  # the largest of each _pslot's entries
        self._foreign = [{} for _ in self.layers]

    # -- step ----------------------------------------------------------------------------
    def step(self, velocities: Sequence | None = None,
             obstacles: Sequence[Obstacle] | None = None, *, dt: float | None = None,
             mobility=None) -> list[ContactPatch]:
        """Detect every contact, compute forces, install deformations.

        Args:
            velocities: per layer None (at rest) or, one row per skeleton, (n, 3) linear
                velocities (m/s) or (n, 9) rows ``[v, w, o]``: the rigid-body velocity field
                ``v + w x (x - o)`` of the body skeleton i rides (m/s, rad/s, m; world). A
                contact sample moves with the skeletons of its side, weighted by their field
                contributions there (as the forces are distributed).
            obstacles: replace the obstacles (new poses) for this and later steps.
            dt: the timestep the forces are integrated over, s; with ``mobility``, turns
                friction on (:mod:`flesh.friction`).
            mobility: callable(body (B,), weight (B,), point (B, 3)) -> (3, 3) inverse
                inertia, 1/kg, of the velocity ``sum_b weight_b v_b(point_b)`` under a unit
                world force (:func:`flesh.coupling.contact_mobility`).

        Returns:
            The contact patches (empty when nothing touches).

        Raises:
            SpecError: velocities of the wrong shape or not finite.
        """
        if obstacles is not None:
            self.obstacles = list(obstacles)
        if velocities is None:
            vels = [None] * len(self.layers)
        else:
            if len(velocities) != len(self.layers):
                raise SpecError(f"contact: expected {len(self.layers)} velocity entries (one "
                                f"per layer), got {len(velocities)}")
            vels = [_check_velocity(v, L.n_skeletons, i)
                    for i, (v, L) in enumerate(zip(velocities, self.layers, strict=True))]
        if dt is not None and not (math.isfinite(dt) and dt > 0):
            raise SpecError(f"contact: dt must be a number > 0 s, got {dt!r}")
        self._dt = dt if mobility is not None else None
        self._mobility = mobility
        self._new_rows()
        self._refresh()
        self._seen = set()
        patches = []
        self.pruned = 0
        n_over = _overlapping(self._boxes, self._pair_rows, self._keep)
        near = []
        for q in self._keep[:n_over].tolist():
            la, a, lb, b = self._pairs[q]
            plan = self._plan(la, a, lb, b, False)
            if _supports_apart(tuple(self.layers[la].arrays), plan.one1,
                               tuple(self.layers[lb].arrays), plan.one2):
                self.pruned += 1
                continue
            near.append(q)
        for q, cand in self._with_candidates(near):
            la, a, lb, b = self._pairs[q]
            p = self._narrow(la, a, lb, b, None, self._bounds[la][1][a], self._bounds[lb][1][b],
                             vels, cand)
            if p is not None:
                patches.append(p)
        if self.obstacles:
            boxes = [o.aabb() for o in self.obstacles]
            for la, L in enumerate(self.layers):
                for a in range(L.graph.n_groups):
                    A = self._bounds[la][1][a]
                    for oi, (lo, hi) in enumerate(boxes):
                        if self.exclude and self._named(la, a, -1, oi) in self.exclude:
                            continue
                        if (A[0] > hi[0] or lo[0] > A[3] or A[1] > hi[1] or lo[1] > A[4]
                                or A[2] > hi[2] or lo[2] > A[5]):
                            continue
                        obst = self.obstacles[oi]
                        if self._skin_clear(la, a, oi, obst):
                            self.pruned += 1
                            continue
                        # pad: the sdf must change sign inside the sampled box
                        pad = _RIGID_PAD * max(A[3] - A[0], A[4] - A[1], A[5] - A[2])
                        B = (*(lo - pad), *(hi + pad))
                        p = self._narrow(la, a, -1, oi, obst, A, B, vels)
                        if p is not None:
                            patches.append(p)
        # anchors of pairs no longer in contact are released
        self._anchors = {k: v for k, v in self._anchors.items() if k in self._seen}
        self._install_tables()
        return patches

    def _with_candidates(self, near):
        """The layer pairs ``near`` (indices into the pair list, in order) whose coarse pass
        finds candidates, as (index, their candidates' box (6,) or None): the others'
        narrow phase would end there with no patch. Two or more pairs are tested in one
        compiled call per pair of layers (:func:`_coarse_alive`); a single one is left to
        its grids' call (None: :func:`_grids_kernel` runs the pass itself)."""
        if len(near) < 2:
            return [(q, None) for q in near]
        self._grid_work(self.params.coarse ** 3)  # the scratch (_gtuple, _ctuple)
        self._work(self.params.coarse ** 3)
        qs = np.asarray(near, dtype=np.int64)
        rows = self._pair_rows[qs]
        # the overlap boxes as _narrow computes them (np.maximum, np.minimum of the bounds)
        A, B = self._boxes[rows[:, 0]], self._boxes[rows[:, 1]]
        lo, hi = np.maximum(A[:, :3], B[:, :3]), np.minimum(A[:, 3:], B[:, 3:])
        alive = np.zeros(len(qs), dtype=np.bool_)
        cand = np.empty((len(qs), 6))
        for (la, lb), (S1, S2, mine) in self._pair_slots().items():
            sel = np.flatnonzero(mine[qs])
            if len(sel):
                out, box = alive[sel], cand[sel]
                L1 = tuple(self.layers[la].arrays)
                L2 = L1 if lb == la else tuple(self.layers[lb].arrays)
                _coarse_alive(lo[sel], hi[sel], L1, S1[qs[sel]], L2, S2[qs[sel]], _NO_OBSTACLE,
                              False, self._gtuple, self._ctuple, out, box)
                alive[sel], cand[sel] = out, box
        return [(q, cand[i]) for i, q in enumerate(near) if alive[i]]

    def _pair_slots(self) -> dict:
        """Per pair of layers (la, lb): every pair's one-slot maps as rows of two matrices
        (all pairs, n_skeletons of la and lb; -1 rows for the other layers' pairs) and a
        mask of its pairs; made once per pair list (the blending graphs)."""
        if self._slots_for is self._pairs:
            return self._slot_mats
        mats = {}
        P = len(self._pairs)
        for k, (la, a, lb, b) in enumerate(self._pairs):
            if (la, lb) not in mats:
                mats[(la, lb)] = (np.full((P, self.layers[la].n_skeletons), -1, np.int64),
                                  np.full((P, self.layers[lb].n_skeletons), -1, np.int64),
                                  np.zeros(P, dtype=np.bool_))
            S1, S2, mine = mats[(la, lb)]
            plan = self._plan(la, a, lb, b, False)
            S1[k], S2[k], mine[k] = plan.one1, plan.one2, True
        self._slot_mats, self._slots_for = mats, self._pairs
        return mats

    def _skin_clear(self, la, a, oi, obst) -> bool:
        """The obstacle prune: no point within _PRUNE_GAP of the obstacle's surface can have
        group a's field f >= c (an upper bound of f there stays below c - _PRUNE_TOL). The
        narrow phase's samples are stepped onto the surface by one Newton step, exact up to
        rounding for the types whose sdf is a 1-Lipschitz distance with a unit gradient, and
        a patch needs a sample with f > c: then none can be found. Never for the other types
        (the ellipsoid's approximation, the height field)."""
        if obst.type in ("ellipsoid", "hfield"):
            return False
        L = self.layers[la]
        slot = self._plan(la, a, -1, oi, True).one1
        n = 3 * L.prims.shape[0]
        if self._core_pts is None or len(self._core_pts) < n:
            self._core_pts, self._core_rad, self._core_d = np.empty((n, 3)), np.empty(n), \
                np.empty(n)
        return bool(_skin_clear_kernel(tuple(L.arrays), slot, obst.type == "plane", self.c,
                                       obst.compiled_args(), self._core_pts, self._core_rad,
                                       self._core_d))

    # -- narrow phase --------------------------------------------------------------------
    def _plan(self, la, a, lb, b, rigid):
        """Per-pair slot maps, cached while the blending graphs stay the same objects:
        one-slot maps of each side (coarse/fine grids, penetration), per-skeleton column maps
        (samples: sums and weights in one pass) and the columns in increasing skeleton order."""
        key = (la, a, lb, b, rigid)
        L1 = self.layers[la]
        L2 = L1 if rigid else self.layers[lb]
        p = self._plans.get(key)
        if p is not None and p[0] is L1.graph and p[1] is L2.graph:
            return p[2]
        g1 = np.asarray(L1.graph.groups[a], dtype=np.int64)
        one1 = np.full(L1.n_skeletons, -1, dtype=np.int64)
        one1[g1] = 0
        sk1 = np.full(L1.n_skeletons, -1, dtype=np.int64)
        sk1[g1] = np.arange(len(g1))
        ord1 = np.argsort(g1, kind="stable").astype(np.int64)
        if rigid:
            g2 = np.zeros(0, dtype=np.int64)
            one2, sk2, ord2 = one1, sk1, np.zeros(0, dtype=np.int64)
        else:
            g2 = np.asarray(L2.graph.groups[b], dtype=np.int64)
            one2 = np.full(L2.n_skeletons, -1, dtype=np.int64)
            one2[g2] = 0
            ord2 = np.argsort(g2, kind="stable").astype(np.int64)
            if la == lb:  # one pass: both groups' skeletons in one column map
                sk1 = sk1.copy()
                sk1[g2] = len(g1) + np.arange(len(g2))
                sk2 = sk1
            else:
                sk2 = np.full(L2.n_skeletons, -1, dtype=np.int64)
                sk2[g2] = len(g1) + np.arange(len(g2))
        S = len(g1) + len(g2)
        cols = PairColumns(len(g1), sk1, sk2, ord1, ord2, np.zeros((S, 2), dtype=np.int64),
                           np.zeros((S, 6)))
        plan = _PairPlan(g1, g2, one1, one2, cols, S, np.zeros(1), np.zeros((1, 3)))
        self._plans[key] = (L1.graph, L2.graph, plan)
        return plan

    def _narrow(self, la, a, lb, b, obst, A, B, vels, cand=None):
        """One pair's contact patch (section 3.1), or None where the pair does not touch.

        Group ``a`` of layer ``la`` against group ``b`` of layer ``lb``, or against the
        obstacle ``obst`` (``lb = -1``), with world boxes ``A`` and ``B`` (lo, hi): candidate
        box, fine grid, contact surface samples, pressure and friction, forces on both sides,
        and the deformation installed for the next step.
        """
        rigid = obst is not None
        plan = self._plan(la, a, lb, b, rigid)
        L1 = self.layers[la]
        L2 = L1 if rigid else self.layers[lb]
        sides = _Sides((L1.arrays, plan.one1), (L2.arrays, plan.one2),
                       obst.compiled_args() if rigid else _NO_OBSTACLE, rigid)
        lo = np.maximum(A[:3], B[:3])
        hi = np.minimum(A[3:], B[3:])
        grid = self._fine_grid(lo, hi, sides, cand)
        if grid is None:
            return None
        s = self._surface_samples(grid, sides, plan, la == lb and not rigid)
        if s is None:
            return None
        return self._patch(la, a, lb, b, obst, A, B, lo, hi, vels, sides, plan, s,
                           grid.n_points)

    def _work(self, n_points: int) -> ContactWork:
        """The lattice fields' scratch, grown (geometrically) to n_points points and the
        layers' primitives."""
        C = self._cwork
        P = max(L.prims.shape[0] for L in self.layers)
        if C is None or len(C.f1) < n_points or len(C.runs) < P:
            N = n_points if C is None else max(n_points, 2 * len(C.f1))
            C = self._cwork = ContactWork(np.zeros(N), np.zeros((N, 3)), np.zeros(N),
                                          np.zeros((N, 3)), np.zeros(BLK_WIDTH * BLOCK),
                                          np.zeros(4 * BLOCK), np.zeros(8 * BLOCK),
                                          np.zeros((P, 7), np.int64))
            self._ctuple = tuple(C)  # the compiled entries' plain form
        return C

    def _grid_work(self, n_points: int) -> GridWork:
        """The grids' scratch (:class:`~flesh.layout.GridWork`), grown (geometrically) to
        a fine grid of n_points points."""
        G = self._gwork
        if G is None or len(G.vol) < n_points:
            N = n_points if G is None else max(n_points, 2 * len(G.vol))
            n = self.params.coarse
            i6 = [np.zeros(6, dtype=np.int64) for _ in range(3)]
            G = self._gwork = GridWork(
                self.c, n, self.params.resolution, np.zeros(N, dtype=np.float32),
                np.zeros(N, dtype=np.bool_), np.zeros(N, dtype=np.bool_),
                np.array([n, n, n], dtype=np.int64), _full_box(n, n, n),
                np.zeros(3, dtype=np.int64), np.zeros(6, dtype=np.int64), np.zeros(6),
                np.zeros(5, dtype=np.int64), *i6, np.zeros(3), np.zeros(3), np.zeros(3))
            self._gtuple = tuple(G)
        return G

    def _fine_grid(self, lo, hi, sides, cand=None):
        """The completed fine grid of the pair over the overlap box [lo, hi]
        (:func:`_grids_kernel`, one compiled call; ``cand``: the candidates' box of
        :func:`_coarse_alive`, None to find it there), or None where no point is inside
        both objects or marching cubes cannot emit."""
        n = self.params.coarse ** 3
        given = cand is not None
        cand = cand if given else _NO_CANDIDATES
        a1 = (tuple(sides.a1[0]), sides.a1[1])
        a2 = a1 if sides.a2[0] is sides.a1[0] and sides.a2[1] is sides.a1[1] else \
            (tuple(sides.a2[0]), sides.a2[1])
        while True:  # -N: a fine grid larger than any before: grow the scratch, again
            G = self._grid_work(n)
            self._work(n)
            st = _grids_kernel(lo, hi, a1, a2, sides.obst, sides.rigid, self._gtuple,
                               self._ctuple, cand, given)
            if st >= 0:
                break
            n = -st
        if st == 0 or not G.counts[3]:
            return None
        dims = tuple(G.dims.tolist())
        N = dims[0] * dims[1] * dims[2]
        return _FineGrid(G.vol[:N].reshape(dims), G.mask[:N].reshape(dims), G.spacing, G.tlo,
                         int(G.counts[4]))

    def _surface_samples(self, grid, sides, plan, same):
        """Samples of the contact surface f1 = f2 (rigid: sdf = 0) from the fine grid, one
        per marching-cubes triangle, stepped onto the surface, with both fields and the
        per-skeleton weights; only those inside both objects (depth > 0). None if none."""
        # the grid already passed skimage.measure.marching_cubes' own check that vol has
        # both signs (GridWork.counts[3]); spacing and the wrapper's flips: _tri_kernel
        SW = self._surface_work(grid.vol.size, plan.S)
        self._work(0)
        L1 = tuple(sides.a1[0])
        L2 = L1 if sides.a2[0] is sides.a1[0] else tuple(sides.a2[0])
        cols = tuple(plan.cols)
        while True:
            k = _surface_kernel(grid.vol, grid.mask, grid.spacing, grid.tlo, sides.rigid, same,
                                self.c, cols, L1, L2, sides.obst, self._ctuple, _mc_tables(),
                                self._stuple)
            if k >= 0:
                break
            SW = self._surface_work(grid.vol.size, plan.S, SW.need)
        if k == 0:
            return None
        S = plan.S
        return _Samples(SW.x[:k].copy(), SW.areas[:k].copy(), SW.depth[:k].copy(),
                        SW.nrm[:k].copy(), SW.W[:k * S].reshape(k, S).copy())

    def _surface_work(self, n_points: int, S: int, need=None) -> SurfaceWork:
        """The contact surface's scratch (:class:`~flesh.layout.SurfaceWork`), grown
        (geometrically) to a grid of n_points points and what ``need`` asks for (SW.need
        of a call that did not fit), with W room for S columns."""
        SW = self._swork
        if SW is not None and need is None and len(SW.cells) >= n_points:
            return SW
        old = SW
        nd = (0, 0, 0) if need is None else tuple(int(v) for v in need[:3])

        def size(cur, want):
            return cur if cur >= want else max(want, 2 * cur)

        cells = 1024 if old is None else len(old.cells)
        lay = 8 * 1024 if old is None else len(old.layers)
        mc = 512 if old is None else len(old.faces) // 36
        K = 512 if old is None else len(old.x)
        cells, lay, mc = size(cells, n_points), size(lay, nd[0]), size(mc, nd[1])
        K = size(K, nd[2])
        nW = size(0 if old is None else len(old.W), K * S)
        if old is not None and (cells, lay, mc, K, nW) == (
                len(old.cells), len(old.layers), len(old.faces) // 36, len(old.x), len(old.W)):
            return old
        SW = self._swork = SurfaceWork(
            np.zeros((cells, 3), np.int64), np.zeros(lay, np.int64),
            np.zeros(39 * mc, np.float32), np.zeros(36 * mc, np.int64), np.zeros(8),
            np.zeros(2, np.int64), np.zeros((K, 3)), np.zeros(K), np.zeros(K),
            np.zeros((K, 3)), np.zeros(K), np.zeros((K, 3)), np.zeros(K), np.zeros((K, 3)),
            np.zeros(nW), np.zeros(4, np.int64))
        self._stuple = tuple(SW)
        return SW

    def _patch(self, la, a, lb, b, obst, A, B, lo, hi, vels, sides, plan, s, n_points):
        """Pressure with damping, friction, forces distributed to both sides and the
        deformation installed, from the samples ``s`` of one pair's contact surface (boxes
        A, B, their overlap [lo, hi])."""
        rigid = sides.rigid
        x, areas, depth, n = s.x, s.areas, s.depth, s.n
        m1 = self.materials[la]
        if rigid:
            P, D = m1.pressure, m1.damping
        else:
            m2 = self.materials[lb]
            P, D = 0.5 * (m1.pressure + m2.pressure), 0.5 * (m1.damping + m2.damping)
        n1 = len(plan.g1)
        W1, v1 = _side_motion(s.W, 0, n1, vels[la], plan.g1, x)
        if rigid:
            v2 = obst.velocity_at(x)
        else:
            W2, v2 = _side_motion(s.W, n1, s.W.shape[1], vels[lb], plan.g2, x)
        K = len(x)
        dv, fk, pressure, load = np.empty((K, 3)), np.empty((K, 3)), np.empty(K), np.empty(K)
        _patch_pressure(areas, depth, n, v1, v2, float(P), float(D), dv, pressure, load, fk)
        fr = None if self._dt is None else self._friction(
            la, a, lb, b, obst, x, n, areas, pressure, load, v1 - v2, (plan.g1, W1),
            None if rigid else (plan.g2, W2))
        sums = np.empty(9)
        _patch_totals(areas, _NO_TAU if fr is None else fr[0], fr is not None, load, dv, fk,
                      sums)
        total = sums[0:3]
        max_pen = self._penetration(sides.a1, sides.a2, plan.vb, plan.gb, rigid, x, n, depth,
                                    lo, hi)
        F1 = self._distribute(la, plan.g1, W1, x, fk)
        if rigid:
            F2 = ContactForce(-1, np.full(len(x), -1, dtype=np.int64),
                              np.full(len(x), obst.body, dtype=np.int64), x, -fk)
        else:
            F2 = self._distribute(lb, plan.g2, W2, x, -fk)
        # section 3.3: the relative velocity of side 2, averaged over the patch by load
        self._install(la, a, lb, b, A, B, lo, hi, sums[6:9])
        side2 = ("obstacle", b) if rigid else ("layer", lb, b)
        if fr is None:
            return ContactPatch(("layer", la, a), side2, x, areas, n, depth, pressure, total,
                                max_pen, F1, F2, n_points, np.zeros_like(x))
        return ContactPatch(("layer", la, a), side2, x, areas, n, depth, pressure, total,
                            max_pen, F1, F2, n_points, fr[0], sums[3:6], fr[1], fr[2])

    def _named(self, la, a, lb, b) -> frozenset:
        """The pair's names: group names, or a group and an obstacle name (lb = -1)."""
        n1 = self.layers[la].graph.group_names[a]
        n2 = self.obstacles[b].name if lb < 0 else self.layers[lb].graph.group_names[b]
        return frozenset((n1, n2))

    # -- friction (flesh.friction) -------------------------------------------------------
    def pair_mu(self, la, a, lb, b, obst=None) -> float:
        """The Coulomb mu of a pair: a named pair override, else the materials' (the larger
        of two layers'), else MuJoCo's rule on the geoms' friction[0] and priority."""
        # cached while both blending graphs stay the same objects (an obstacle's mu and
        # priority are part of the key: obstacles are replaced every step)
        g1 = self.layers[la].graph
        g2 = g1 if obst is not None else self.layers[lb].graph
        key = (la, a, lb, b) if obst is None else \
            (la, a, lb, b, obst.name, float(obst.friction), int(obst.priority))
        hit = self._mu.get(key)
        if hit is not None and hit[0] is g1 and hit[1] is g2:
            return hit[2]
        mu = self._pair_mu(la, a, lb, b, obst)
        self._mu[key] = (g1, g2, mu)
        return mu

    def _pair_mu(self, la, a, lb, b, obst) -> float:
        L1 = self.layers[la]
        n1 = L1.graph.group_names[a]
        n2 = obst.name if obst is not None else self.layers[lb].graph.group_names[b]
        mu = self.pair_friction.get(frozenset((n1, n2)))
        if mu is not None:
            return float(mu)
        mats = [self.materials[la].friction]
        if obst is None:
            mats.append(self.materials[lb].friction)
        given = [m for m in mats if m is not None]
        if given:
            return float(max(given))
        s1 = self._group_mu(la, a)
        if s1 is None:
            return 0.0
        s2 = (float(obst.friction), int(obst.priority)) if obst is not None \
            else self._group_mu(lb, b)
        if s2 is None:
            return 0.0
        return combine_mu(s1[0], s1[1], s2[0], s2[1])

    def _group_mu(self, li, g):
        """(mu, priority) of a group from its skeletons' rows, or None."""
        f = self.friction[li]
        if f is None:
            return None
        rows = f[np.asarray(self.layers[li].graph.groups[g], dtype=np.int64)]
        top = rows[:, 1].max()
        return float(rows[rows[:, 1] == top, 0].max()), int(top)

    def _friction(self, la, a, lb, b, obst, x, n, areas, pressure, load, vrel, side1, side2):
        """(tau (K, 3) Pa, slip m/s) of one patch and its anchor updated, or None (load:
        the samples' normal loads areas pressure, N)."""
        if self._dt is None:
            return None
        mu = self.pair_mu(la, a, lb, b, obst)
        if mu <= 0.0:
            return None
        key = (la, a, lb, b)
        m1 = self.materials[la]
        m2 = m1 if obst is not None else self.materials[lb]
        beta = 0.5 * (m1.friction_damping + m2.friction_damping)
        gamma = 0.5 * (m1.friction_stiffness + m2.friction_stiffness)
        tot = float(load.sum())
        if not tot > 0.0:
            return None
        c = load / tot
        parts = [side_bodies(self._skeleton_bodies(la)[side1[0]], side1[1], c, x, 1.0)]
        if side2 is not None:
            parts.append(side_bodies(self._skeleton_bodies(lb)[side2[0]], side2[1], c, x, -1.0))
        elif obst.body > 0:
            parts.append((np.array([obst.body], dtype=np.int64), np.array([-1.0]),
                          (c @ x)[None, :]))
        bodies = tuple(np.concatenate([p[i] for p in parts]) for i in range(3))
        Ainv = np.ascontiguousarray(self._mobility(*bodies), dtype=float)
        prev = self._anchors.get(key)
        tau = np.empty_like(x)
        anchor = np.empty(3)
        slip = patch_tractions(mu, beta, gamma, self._dt, n, areas, pressure, vrel, Ainv,
                               _NO_ANCHOR if prev is None else prev, prev is not None,
                               np.empty((3, 3)), tau, anchor)
        if slip < 0.0:
            return None
        self._anchors[key] = anchor
        self._seen.add(key)
        return tau, slip, mu

    def _skeleton_bodies(self, li) -> np.ndarray:
        L = self.layers[li]
        bodies = self._bodies.get(li)
        if bodies is None or len(bodies) != L.n_skeletons:
            bodies = self._bodies[li] = np.array([s.body for s in L.skeletons], dtype=np.int64)
        return bodies

    def _penetration(self, A1, A2, vb, gb, rigid, x, n, depth, lo, hi) -> float:
        """Largest interpenetration of the undeformed objects, m, measured along the contact
        normal through the deepest samples: rigid, the distance from the obstacle's surface
        to side 1's surface (f1 = c) inside the obstacle; deformable, the thickness of the
        lens between f1 = c and f2 = c. (f - c)/|grad f| overestimates it badly where blended
        fields flatten inside a part, which is why it is root-found instead.)

        Along each ray the distance is bracketed on a grid of _PEN_GRID distances, refined
        twice on sub-grids (span / _PEN_GRID^3 resolution)."""
        top = np.argsort(depth)[-_PEN_SAMPLES:]
        x0, n0 = x[top], n[top]
        # np.linalg.norm of a vector is this sqrt of its dot, bit for bit
        span = _vnorm(hi - lo)
        pen = np.empty(len(x0))
        L1 = tuple(A1[0])
        L2 = L1 if A2[0] is A1[0] else tuple(A2[0])
        return _lens_kernel(x0, n0, rigid, span, self.c, _PEN_LIN, L1, A1[1], L2, A2[1], vb, gb,
                            pen, np.empty(len(x0)))

    def skin_overlap(self, patches: Sequence[ContactPatch]) -> float:
        """Largest overlap of the deformed skins, m: what a user sees (the undeformed
        overlap, ``ContactPatch.max_penetration``, is the compression depth).

        Along the normal through each patch's deepest samples, the length where both sides'
        deformed fields (this step's deformation tables; an obstacle's sdf) are inside, on a
        grid of ``_SKIN_GRID`` points over twice the compression depth with linear
        interpolation at the ends of the inside runs. Patches of groups renumbered since
        the step (fusion, split) count with their compression depth."""
        top = 0.0
        for p in patches:
            if not p.max_penetration > 0.0:
                continue
            sides = [p.side1[1]] + ([p.side2[1]] if p.side2[0] == "layer" else [])
            if any(self.layers[li].graph is not self._graphs[li] for li in sides):
                # a fusion or split since the step renumbered the groups and removed their
                # deformations: the skins overlap by the undeformed lens
                top = max(top, float(p.max_penetration))
                continue
            k = np.argsort(p.depth)[-_PEN_SAMPLES:]
            span = 1.5 * float(p.max_penetration)
            t = np.linspace(-span, span, _SKIN_GRID)
            pts = (p.points[k, None, :] + t[None, :, None] * p.normals[k, None, :]).reshape(-1, 3)
            _, la, a = p.side1
            g = self._inside(la, a, pts)
            if p.side2[0] == "obstacle":
                d, _ = self.obstacles[p.side2[1]].sdf(pts)
                g = np.minimum(g, -d)
            else:
                g = np.minimum(g, self._inside(p.side2[1], p.side2[2], pts))
            top = max(top, _inside_length(g.reshape(len(k), -1), t))
        return top

    def _inside(self, li, group, pts) -> np.ndarray:
        """(M,) deformed field sum of one group minus c (inside >= 0) at world points."""
        vals, _, _ = self.layers[li].group_sums(pts, [group], deformed=True)
        return vals[:, 0] - self.c

    def _distribute(self, li, sk, w, x, fk) -> ContactForce:
        """Split sample forces among skeletons by their contributions (weights w)."""
        L = self.layers[li]
        bodies = self._bodies.get(li)
        if bodies is None or len(bodies) != L.n_skeletons:
            bodies = self._bodies[li] = np.array([s.body for s in L.skeletons], dtype=np.int64)
        w = np.ascontiguousarray(w)
        m = int(_count_positive(w))  # the rows written: fresh pages cost page faults
        o_sk = np.empty(m, dtype=np.int64)
        o_body = np.empty(m, dtype=np.int64)
        o_x = np.empty((m, 3))
        o_f = np.empty((m, 3))
        _distribute_kernel(sk, bodies, w, x, fk, o_sk, o_body, o_x, o_f)
        return ContactForce(li, o_sk, o_body, o_x, o_f)

    def _install(self, la, a, lb, b, A, B, lo, hi, D2) -> None:
        """Queue the deformation rows of one patch (installed by :meth:`_install_tables`):
        side 1's group a against obstacle ``b`` (``lb = -1``) or both groups of a
        deformable pair against each other (boxes A, B; their overlap [lo, hi])."""
        c = self.c
        m1 = self.materials[la]
        if lb < 0:
            if m1.deform is None:
                return
            L1 = self.layers[la]
            kappa = float(np.mean(L1.k[L1.graph.groups[a]]))
            grow = _GROW_RIGID * c / kappa
            lo = np.maximum(A[:3], np.asarray(B[:3]) - grow)
            hi = np.minimum(A[3:], np.asarray(B[3:]) + grow)
            self._obstacle_rows[la] = True
            self._rows[la].append(deformation_row(a, PartnerKind.OBSTACLE, b, m1.deform, D2, lo,
                                                  hi, kappa))
            return
        for li, g, lj, h, D, mat in ((la, a, lb, b, D2, m1), (lb, b, la, a, -D2,
                                                              self.materials[lb])):
            if mat.deform is None:
                continue
            if li == lj:
                kind = PartnerKind.LAYER
                sk = self.layers[li].graph.groups[h]
                ps = self._pslot[li]
                if ps[sk[0]] < 0:
                    ps[sk] = n = self._n_slots(li)
                    self._pslot_max[li] = max(self._pslot_max[li], n)
                slot = int(ps[sk[0]])
            else:
                kind = PartnerKind.FOREIGN
                fo = self._foreign[li]
                if (lj, h) not in fo:
                    fo[(lj, h)] = self._n_slots(li)
                slot = fo[(lj, h)]
            self._rows[li].append(deformation_row(g, kind, slot, mat.deform, D, lo, hi))

    def _n_slots(self, li) -> int:
        """Partner slots of layer li handed out so far."""
        return self._pslot_max[li] + 1 + len(self._foreign[li])

    def _install_tables(self) -> None:
        """Give each layer its :class:`~flesh.layout.DeformTable` of this step (the
        undeformed one where this step made no rows)."""
        obst = None
        for li, L in enumerate(self.layers):
            if not self._rows[li]:
                if li in self._installed_on:
                    L.clear_deformations()
                    self._installed_on.discard(li)
                continue
            if obst is None and self.obstacles and self._obstacle_rows[li]:
                obst = pack_obstacles(self.obstacles)  # only obstacle rows read it
            foreign = fslot = None
            if self._foreign[li]:
                others = [j for j in range(len(self.layers)) if j != li]
                foreign, off = merge_layers([self.layers[j] for j in others])
                fslot = np.full(int(off[-1]), -1, dtype=np.int64)
                for (lj, h), slot in self._foreign[li].items():
                    k = others.index(lj)
                    fslot[off[k] + np.asarray(self.layers[lj].graph.groups[h])] = slot
            L.set_deformations(make_table(self._rows[li], L.n_skeletons, self._pslot[li],
                                          foreign, fslot, obst), check=False)
            self._installed_on.add(li)


def _inside_length(g: np.ndarray, t: np.ndarray) -> float:
    """Largest total length over rows of g (R, T) sampled at t (T,) where g >= 0, with the
    crossings between samples interpolated linearly."""
    a, b = g[:, :-1], g[:, 1:]
    dt = np.diff(t)[None, :]
    both = (a >= 0) & (b >= 0)
    one = (a >= 0) ^ (b >= 0)
    frac = np.where(one, np.maximum(a, b) / np.maximum(np.abs(a - b), _TINY), 0.0)
    return float(np.max(np.sum(np.where(both, dt, 0.0) + frac * dt, axis=1)))


_NO_VEL = np.zeros((1, 9))
_NO_TAU = np.zeros((0, 3))  # _patch_totals without friction


def _side_motion(W, t0, t1, v, sk, x):
    """(weights (K, s), velocities (K, 3)) of one side's samples (:func:`_side_kernel`):
    its columns [t0, t1) of W normalised, v None (at rest) or the (n, 9) table of its
    layer's rigid-body velocity fields."""
    Wn = np.empty((W.shape[0], t1 - t0))
    out = np.empty_like(x)
    _side_kernel(W, t0, _NO_VEL if v is None else v, v is not None, sk, x, Wn, out)
    return Wn, out

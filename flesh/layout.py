"""Kernel contracts: the packed row layouts and the argument bundles of compiled code.

Every array that crosses into a Numba kernel is described here, once: the columns of a
packed row as named constants, the bundles as ``NamedTuple``s of arrays (Numba passes them
as one typed argument), and the small integer codes as ``IntEnum``s. A kernel reads
``row[DEF_C1]``, never ``row[5]``.

Packed rows (float64 unless said otherwise):

* skeleton primitive, ``PRIM_WIDTH`` columns (:func:`flesh.skeletons.primitives`);
* kernel, ``KERNEL_WIDTH`` columns (:meth:`flesh.kernels.Kernel.packed`);
* contact deformation, ``DEF_WIDTH`` columns (:class:`DeformTable`, section 3);
* obstacle, ``OBS_WIDTH`` columns (:class:`ObstacleTable`).
"""

from __future__ import annotations

import enum
from typing import NamedTuple

import numpy as np

# -- culling-grid entries (flesh.field.build_grid) -------------------------------------
CULL_A = 0  # 3 columns: segment start (or bounding-sphere centre), m
CULL_AB = 3  # 3 columns: B - A, m (0 for a sphere)
CULL_INV_AB2 = 6  # 1 / |B - A|^2, 1/m^2 (0 for a sphere)
CULL_R2 = 7  # squared radius of the capsule (support reach + grid margin), m^2
CULL_WIDTH = 8

# -- block scratch of the batched evaluator (flesh.field_batch): rows of FieldWork.block,
# each BLOCK entries of one flat array (row r at [r * BLOCK, (r + 1) * BLOCK)) -------------
BLOCK = 64  # query points evaluated together (one vector loop per skeleton)
BLK_X = 0  # 3 rows: the block's points, m
BLK_SD = 3  # signed distance to the skeleton's nearest primitive, m
BLK_G = 4  # 3 rows: its unit gradient
BLK_WIDTH = 7

# -- contact deformation rows (section 3) ----------------------------------------------
DEF_GROUP = 0  # deformed (owner) group of this layer
DEF_KIND = 1  # PartnerKind
DEF_PARTNER = 2  # partner slot (LAYER, FOREIGN: DeformTable.pslot / fslot) or obstacle row
DEF_C1 = 3  # isotropic end of the propagation region, field units (section 3.2)
DEF_M = 4  # where the bulge peaks, field units
DEF_H = 5  # bulge height, field units
DEF_ANISO = 6  # 1.0: c1 varies with the relative velocity (section 3.3)
DEF_D2 = 7  # 3 columns: velocity of the partner relative to the owner, m/s, world
DEF_LO = 10  # 3 columns: world box [lo, hi] outside which the row changes nothing, m
DEF_HI = 13
DEF_KAPPA = 16  # obstacle rows: the stiffness of f2 = c - kappa sdf, field units / m
DEF_WIDTH = 17


class PartnerKind(enum.IntEnum):
    """Who deforms the owner group of a deformation row."""

    LAYER = 0  # a group of the same layer: x = f2, its undeformed sum
    OBSTACLE = 1  # a rigid obstacle: f2 = c - kappa sdf, x = f1 + f2 - c
    FOREIGN = 2  # a group of another layer: x = f2 from DeformTable.foreign


# -- obstacle rows -----------------------------------------------------------------------
OBS_TYPE = 0  # flesh.obstacles.TYPE_CODE
OBS_SIZE = 1  # 3 columns: MuJoCo geom size (half-sizes), m
OBS_POS = 4  # 3 columns: world position, m
OBS_MAT = 7  # 9 columns: rotation local -> world, row-major
OBS_HULL0 = 16  # first hull facet (mesh) in ObstacleTable.hull_*
OBS_HULL1 = 17  # one past the last
OBS_WIDTH = 18


# Numba options of a helper that only compiled code calls, inlined by LLVM into each caller:
# no CPython or C entry wrappers (unboxing every array of a bundle argument, they were about a
# fifth of the LLVM IR a first run compiles; nothing calls these helpers from Python).
# No reference counting, set here rather than inherited: a flag a function leaves unset is
# taken from the first caller that compiles it, and that one build is cached and shared by
# every caller (a signature's build does not depend on the caller's flags). A helper first
# compiled by a reference-counting kernel was counted for all of them: 4x slower field
# helpers after the test suite's kernels (docs/speed-history.md, eighth session); perhaps
# also the block's contact stage at 12-14 or 27-30 ms from one fresh cache to another
# (eleventh session, not reproduced since).
# Helpers with these options allocate nothing; one that must takes INLINED_NRT.
INLINED = dict(forceinline=True, no_cpython_wrapper=True, no_cfunc_wrapper=True, _nrt=False)
# ... and of one that stays a call (the deformations, obstacle distances, ray-march steps):
# forceinline=False, because Numba's flags are inherited by what a function compiles first.
NOT_INLINED = dict(forceinline=False, no_cpython_wrapper=True, no_cfunc_wrapper=True,
                   _nrt=False)
# An inlined helper that allocates (returns new arrays): reference counted, also set here.
INLINED_NRT = {**INLINED, "_nrt": True}


class LayerArrays(NamedTuple):
    """The arrays of one layer that :func:`flesh.field.eval_point` reads (world frame).

    Attributes:
        geo: (4,) culling grid origin (m) and 1 / cell edge (1/m).
        dims: (3,) int64 cells per axis.
        cell_start: (ncell + 1,) int64 CSR offsets into ``cell_items``.
        cell_items: (K,) int64 primitive indices per cell.
        sph: (K, CULL_WIDTH) bounding capsule of each cell entry's support (CULL_* columns).
        prims: (P, PRIM_WIDTH) world primitives.
        prim_skel: (P,) int64 skeleton of each primitive.
        kern: (n, KERNEL_WIDTH) packed kernels.
        eps: (n,) field translations (section 4.2), m.
    """

    geo: np.ndarray
    dims: np.ndarray
    cell_start: np.ndarray
    cell_items: np.ndarray
    sph: np.ndarray
    prims: np.ndarray
    prim_skel: np.ndarray
    kern: np.ndarray
    eps: np.ndarray


class ObstacleTable(NamedTuple):
    """Rigid obstacles packed for compiled signed distances (:mod:`flesh.obstacles`).

    Attributes:
        rows: (K, OBS_WIDTH) one row per obstacle.
        hull_n: (H, 3) outward unit facet normals of the mesh hulls, in each obstacle's
            local frame.
        hull_off: (H,) facet offsets: ``n . q + off`` is the signed facet distance, m.
        hull_tri: (H, 3, 3) facet triangles, local frame, m.
    """

    rows: np.ndarray
    hull_n: np.ndarray
    hull_off: np.ndarray
    hull_tri: np.ndarray


class DeformTable(NamedTuple):
    """The contact deformations of one layer as data (section 3), read by compiled code.

    Rows are applied in order to the owner group's sum; obstacle rows come first (their
    ``x = f1 + f2 - c`` reads the owner's value as it stands). A layer partner's field is its
    *undeformed* sum, evaluated through the partner slot maps.

    Attributes:
        rows: (K, DEF_WIDTH) one row per deformation.
        n_partner: number of partner slots (LAYER and FOREIGN rows together).
        pslot: (n,) int64 partner slot of each skeleton of this layer, -1 if none.
        foreign: the other layers' skeletons merged (:func:`flesh.field.merge_layers`), or an
            empty layer.
        fslot: int64 partner slot of each skeleton of ``foreign``, -1 if none.
        obstacles: the obstacles that OBSTACLE rows name.
        pval, pgrad: (max(n_partner, 1),), (max(n_partner, 1), 3) scratch for the partner
            sums at one point (written by the evaluator).
    """

    rows: np.ndarray
    n_partner: int
    pslot: np.ndarray
    foreign: LayerArrays
    fslot: np.ndarray
    obstacles: ObstacleTable
    pval: np.ndarray
    pgrad: np.ndarray


class PartField(NamedTuple):
    """One part's deformed field for compiled code (:func:`flesh.field.part_field_at`).

    Attributes:
        layer: the layer's :class:`LayerArrays`.
        slot: (n,) int64 slot of each skeleton (its group's rank in the part), -1 outside.
        gslot: (n_groups,) int64 the same per group.
        deform: the layer's :class:`DeformTable`.
        c: isovalue.
        adj: (g, g) the part's closed adjacency (section 5.1), float64.
        vals, grads: (g,), (g, 3) scratch for the group sums.
        touched: (g,) int64 scratch: the groups that contribute at a point.
    """

    layer: LayerArrays
    slot: np.ndarray
    gslot: np.ndarray
    deform: DeformTable
    c: float
    adj: np.ndarray
    vals: np.ndarray
    grads: np.ndarray
    touched: np.ndarray


# -- the narrow band's deformation rows (flesh.polygonize._band_boxes): BandBounds.boxes ----
BOX_LO = 0  # 3 columns: the row's world box [lo, hi] (DEF_LO, DEF_HI), m
BOX_HI = 3
BOX_SLOT = 6  # slot of the deformed group in the part (its rank)
BOX_KAPPA = 7  # obstacle rows with a 1-Lipschitz distance: DEF_KAPPA; -1: no lower bound
BOX_OBST = 8  # obstacle rows: the obstacle's row in BandBounds.obstacles
BOX_UP = 9  # at most what the row adds to its group's sum (the dilation's peak), >= 0
BOX_DOWN = 10  # at least what it adds outside its interpenetration region, <= 0
BOX_WIDTH = 11


class BandBounds(NamedTuple):
    """One part's field as the narrow band's interval bound reads it
    (:func:`flesh.polygonize._classify_blocks`).

    Attributes:
        layer: the layer's :class:`LayerArrays` (its primitives, kernels and eps).
        part_prims: (P,) int64 increasing primitive rows of the part.
        sc, sr: (P, 3), (P,) their supports' bounding spheres (centre, radius), m.
        slot: (n,) int64 slot of each skeleton (its group's rank in the part), -1 outside.
        adj: (g, g) the part's closed adjacency (section 5.1), float64.
        c: isovalue; margin: a box is decided only this far (field units) from c.
        boxes: (K, BOX_WIDTH) the part's deformation rows as the bound reads them (BOX_*
            columns, in the deformation table's order): a box meeting one widens its
            group's range by what the row can add or take away.
        obstacles: the deformation table's :class:`ObstacleTable` (BOX_OBST rows).
    """

    layer: LayerArrays
    part_prims: np.ndarray
    sc: np.ndarray
    sr: np.ndarray
    slot: np.ndarray
    adj: np.ndarray
    c: float
    margin: float
    boxes: np.ndarray
    obstacles: ObstacleTable


class BandWork(NamedTuple):
    """Scratch of the narrow band's classification (:func:`flesh.polygonize._classify_blocks`).

    Attributes:
        slo, shi: (g,) the bounds of each group's sum over the box being tested.
        gnz: (g,) int64 the groups whose bounds are not both zero.
        q: (levels + 2, P) int64 per octree level, the part-prim positions whose support
            meets the box being tested there; nq: (levels + 2,) int64 how many.
        cand: (P,) int64 the primitive rows of the box being tested.
        stack: (S, 4) int64 the depth-first stack of boxes to test (i, j, k, level).
    """

    slo: np.ndarray
    shi: np.ndarray
    gnz: np.ndarray
    q: np.ndarray
    nq: np.ndarray
    cand: np.ndarray
    stack: np.ndarray


class FieldWork(NamedTuple):
    """Scratch of the batched part field (:func:`flesh.field_batch.part_fields_into`).

    Attributes:
        counts: (ncell + 3,) int64 bucket ends of the counting sort (cells, then the points
            outside the grid, then those inside a deformation box).
        order: (M,) int64 point indices sorted by bucket; cell: (M,) int64 bucket of each.
        run0, run1, run_s: (P + 1,) int64 a cell's skeleton runs: entries [run0, run1) of
            skeleton run_s.
        lgroups: (g + 1,) int64 the part-local groups present in a cell, increasing.
        cands: (g + 1,) int64 the neighbourhoods that can win the blend in a cell (``-1 - a``:
            an all-zero one); hmask: (g + 1,) int64 the cell's groups each one holds (bits).
        block: (BLK_WIDTH * BLOCK,) per-point rows of the block (``BLK_*``), flat: one
            base array with constant row offsets, so LLVM vectorizes without alias checks.
        sums: (g * 4 * BLOCK,) each local group's sum and gradient at the block's points
            (group g's four rows from ``4 g BLOCK``).
        acc: (4 * BLOCK,) a neighbourhood's sum and gradient; best, best2: (4 * BLOCK,)
            the best so far, in turns (one read, the other written).
    """

    counts: np.ndarray
    order: np.ndarray
    cell: np.ndarray
    run0: np.ndarray
    run1: np.ndarray
    run_s: np.ndarray
    lgroups: np.ndarray
    cands: np.ndarray
    hmask: np.ndarray
    block: np.ndarray
    sums: np.ndarray
    acc: np.ndarray
    best: np.ndarray
    best2: np.ndarray


class RayArrays(NamedTuple):
    """A layer's volume rays for :func:`flesh.volume.march_all` (section 4.1), in their
    frames' coordinates (:class:`flesh.volume.RaySet` documents each array).

    Attributes:
        orig, dirs: (N, 3) origins (m) and unit directions.
        weight: (N,) the ray contributes ``weight * t**power`` m^3; power: (N,) int64.
        tbase, tscale: (N,) the bound ``t_max = tbase + tscale (R - e + eps)``, m and 1.
        own0, own1: (N,) int64 the primitive rows owning the ray (-1: no clipping).
        pstart: (n + 1,) int64 each skeleton's primitive rows.
        skel, frame: (N,) int64 skeleton and frame of each ray.
    """

    orig: np.ndarray
    dirs: np.ndarray
    weight: np.ndarray
    power: np.ndarray
    tbase: np.ndarray
    tscale: np.ndarray
    own0: np.ndarray
    own1: np.ndarray
    pstart: np.ndarray
    skel: np.ndarray
    frame: np.ndarray


class RayParts(NamedTuple):
    """The parts of a layer as :func:`flesh.volume.march_all` walks them (CSR lists).

    Attributes:
        rays_ptr, rays: (n_parts + 1,), (N,) int64 the rays of each part.
        skel_ptr, skels: (n_parts + 1,), (S,) int64 each part's skeletons (a skeleton's slot
            is its rank in its part's list).
        skel_group: (S,) int64 the part-local group of each listed skeleton.
        adj_ptr, adj_flat: each part's (g, g) closed adjacency (section 5.1), row-major.
        gslot: (n_parts, n_groups) int64 part-local slot of each group (-1 outside).
        has_def: (n_parts,) bool: the part has contact deformations (section 3).
        keep: (n,) bool: the skeleton's rays keep their last lengths (nothing that their
            march reads changed since, :meth:`flesh.volume.LocalVolumes.compute`).
    """

    rays_ptr: np.ndarray
    rays: np.ndarray
    skel_ptr: np.ndarray
    skels: np.ndarray
    skel_group: np.ndarray
    adj_ptr: np.ndarray
    adj_flat: np.ndarray
    gslot: np.ndarray
    has_def: np.ndarray
    keep: np.ndarray


class MarchWork(NamedTuple):
    """Preallocated buffers and counters of :func:`flesh.volume.march_all`.

    Attributes:
        gsum, ggrad: (g,), (g, 3) per-group sums (g >= the largest part's groups).
        skel_slot: (n,) int64 all -1 between calls.
        stats: (2,) int64 accumulated [field evaluations, cold marches].
        search: (flesh.volume.SEARCH_WIDTH,) the search state of the ray being marched.
        cand: (P,) int64 the candidate primitives of the ray being marched
            (:func:`flesh.volume._ray_candidates`), increasing.
        cstate: (10,) int64 [number of candidates, their culling cell (-1 outside the grid,
            -2 none yet), a listed skeleton below the ray's slot is in the cell (0/1), one
            above it (0/1), the candidates are in ``pts`` (0/1), the first of them whose
            slot is not below the ray's, that one is the ray's own skeleton (0/1), the
            part's skeletons all have one kernel row (0/1: the table holds no kernel
            columns), its first skeleton (whose row that is), the part's skeletons are each
            one point of that kernel in one group (0/1: :func:`flesh.volume._crowd_table`)].
        cpt: (5,) where the candidates were gathered (m), their pad (m), and the largest
            capsule radius of the culling grid (m, set per call).
        pts: (flesh.volume.PTS_WIDTH, P) point candidates column by column (centre, radius,
            eps and kernel of their skeleton), each quantity contiguous.
        pgroup: (P,) int64 each point candidate's part-local group.
        pval: (P,) each point candidate's field value at the evaluated point.
        gnz: (g,) int64 the groups whose sum is non-zero at the evaluated point
            (:func:`flesh.volume._hood_max`).
        caps: (P, CULL_WIDTH) each primitive's culling capsule (``CULL_*`` columns, the row
            every culling-grid entry of it copies).
    """

    gsum: np.ndarray
    ggrad: np.ndarray
    skel_slot: np.ndarray
    stats: np.ndarray
    search: np.ndarray
    cand: np.ndarray
    cstate: np.ndarray
    cpt: np.ndarray
    pts: np.ndarray
    pgroup: np.ndarray
    pval: np.ndarray
    gnz: np.ndarray
    caps: np.ndarray


def empty_obstacles() -> ObstacleTable:
    """An obstacle table with no rows."""
    return ObstacleTable(np.zeros((0, OBS_WIDTH)), np.zeros((0, 3)), np.zeros(0),
                         np.zeros((0, 3, 3)))


class ContactWork(NamedTuple):
    """Scratch of the contact narrow phase's lattice fields (:mod:`flesh.contact`), grown on
    demand to the largest grid so far (N points) and the largest layer (P primitives).

    Attributes:
        f1, g1: (N,), (N, 3) side 1's group sum and gradient at the grid points; f2, g2
            side 2's (against an obstacle f2 holds its sdf).
        block: (BLK_WIDTH * BLOCK,) one lattice row's points and distances (the ``BLK_*``
            rows of :class:`FieldWork`'s block, read by :mod:`flesh.field_batch`'s loops).
        acc: (4 * BLOCK,) the row's group sum and its gradient (four rows of BLOCK); for
            the samples, one skeleton's contribution at a block of samples.
        sums: (8 * BLOCK,) the samples' two sides' sums and gradients (four rows each).
        runs: (P, 7) int64 the skeletons reaching the lattice: their primitives [p0, p1),
            the skeleton, and the index ranges i0, i1, j0, j1 of the rows they reach.
    """

    f1: np.ndarray
    g1: np.ndarray
    f2: np.ndarray
    g2: np.ndarray
    block: np.ndarray
    acc: np.ndarray
    sums: np.ndarray
    runs: np.ndarray


class PairColumns(NamedTuple):
    """The per-skeleton columns of a contact pair's samples (:mod:`flesh.contact`'s
    ``_samples_kernel``): both sides' skeletons, side 2's after side 1's.

    Attributes:
        n1: side 1's number of columns (side 2's start there).
        sk1, sk2: (n,) int64 the column of each skeleton of side 1's layer / side 2's (-1:
            none; one map for two groups of one layer).
        ord1, ord2: int64 side 1's columns and side 2's (counted from n1) in increasing
            skeleton order: the order the sums add them.
        spans: (S, 2) int64 scratch: each column's primitives [p0, p1).
        boxes: (S, 6) scratch: each column's support box (lo, hi), m.
    """

    n1: int
    sk1: np.ndarray
    sk2: np.ndarray
    ord1: np.ndarray
    ord2: np.ndarray
    spans: np.ndarray
    boxes: np.ndarray


class SampleFields(NamedTuple):
    """What :mod:`flesh.contact`'s ``_samples_kernel`` writes at K contact samples.

    Attributes:
        f1, g1: (K,), (K, 3) side 1's group sum and its gradient.
        f2, g2: side 2's (an obstacle's sdf and its gradient).
        W: (K, S) each column's skeleton contribution (:class:`PairColumns`).
    """

    f1: np.ndarray
    g1: np.ndarray
    f2: np.ndarray
    g2: np.ndarray
    W: np.ndarray


class MCTables(NamedTuple):
    """scikit-image's Lewiner marching-cubes tables for :func:`flesh.marching.lewiner`
    (int64 copies; :func:`flesh.marching.tables`).

    Attributes:
        edges: (13, 6) the two corners of each cube edge as offsets (dx1, dx2, dy1, dy2,
            dz1, dz2); row 12 (the centre) unused.
        cases: (256, 2) case and configuration of each corner sign pattern.
        plain: (15, 2) the tiling and triangle count of each case without a test.
        test3, test4, test6, test7, test10, test12, test13, sub13: the ambiguity tests
            (scikit-image's TEST* and SUBCONFIG13).
        tiling: every TILING* table raveled, one after the other; tile_off: (38,) where
            each starts, tile_l1, tile_l2: its strides per configuration and per sub-tiling.
        face_corners: (7, 4) the corners A, B, C, D of each face test (row 0 unused).
        inner: (12, 8) the corners of each interior test's reference edge and its three
            parallel edges.
        at_offset: (8,) the corner at offset (dx, dy, dz), indexed 4 dz + 2 dy + dx.
    """

    edges: np.ndarray
    cases: np.ndarray
    plain: np.ndarray
    test3: np.ndarray
    test4: np.ndarray
    test6: np.ndarray
    test7: np.ndarray
    test10: np.ndarray
    test12: np.ndarray
    test13: np.ndarray
    sub13: np.ndarray
    tiling: np.ndarray
    tile_off: np.ndarray
    tile_l1: np.ndarray
    tile_l2: np.ndarray
    face_corners: np.ndarray
    inner: np.ndarray
    at_offset: np.ndarray


class MCWork(NamedTuple):
    """Buffers of :func:`flesh.marching.lewiner`.

    Attributes:
        layers: (2, 4 nx ny) int64 the vertex of each cube's four slots (edges 0, 3, 8 and
            its centre) in the current layer of cubes and the next.
        verts: (V, 3) float32 the vertices out, grid index units, axis order.
        faces: (3 F,) int64 the triangles out, three vertex indices each.
        v: (8,) the current cube's corner values.
        n: (2,) int64 vertices made, triangle corners written.
    """

    layers: np.ndarray
    verts: np.ndarray
    faces: np.ndarray
    v: np.ndarray
    n: np.ndarray


class GridWork(NamedTuple):
    """The contact narrow phase's grids in one compiled call (:mod:`flesh.contact`'s
    ``_grids_kernel``): the solver's discretisation and the grids' scratch, built once per
    solver and grown (geometrically) to the largest fine grid so far (N points).

    Attributes:
        c: the isovalue; coarse: points per axis of the coarse grid; resolution: about
            resolution^3 points per fine grid (:class:`~flesh.contact.ContactParams`).
        vol: (N,) float32 the fine grid's marching-cubes volume (f1 - f2, or the obstacle's
            sdf), flat in C order of its dims; mask, done: (N,) bool its marching-cubes mask
            and the points whose side 2 was read.
        cdims, cfull: (3,), (6,) int64 the coarse lattice's dims and whole index box;
        dims, full: the current fine lattice's.
        box: (6,) float64 the candidates' (coarse) or near points' (fine) box, lo then hi.
        counts: (5,) int64 the fine tally's (near, both, completed), then whether the
            volume has values of both signs (or 0, or NaN: marching cubes may emit) and the
            grid points evaluated in all.
        ib, ib2, slab: (6,) int64 lattice index boxes (i0, i1, j0, j1, k0, k1), scratch.
        tlo, thi, spacing: (3,) float64 the fine grid's box and cell sides, m.
    """

    c: float
    coarse: int
    resolution: int
    vol: np.ndarray
    mask: np.ndarray
    done: np.ndarray
    cdims: np.ndarray
    cfull: np.ndarray
    dims: np.ndarray
    full: np.ndarray
    box: np.ndarray
    counts: np.ndarray
    ib: np.ndarray
    ib2: np.ndarray
    slab: np.ndarray
    tlo: np.ndarray
    thi: np.ndarray
    spacing: np.ndarray


class SurfaceWork(NamedTuple):
    """Scratch of the contact surface in one compiled call (:mod:`flesh.contact`'s
    ``_surface_kernel``: the marched cells, :func:`flesh.marching.lewiner`'s buffers and
    the samples), built once per solver and grown (geometrically) to the largest grid and
    sample count so far; the samples are copied out of it.

    Attributes:
        cells: (N, 3) int64 the fine grid's cells whose far corner is masked (min corners,
            C order), at most one per grid point.
        layers, verts, faces: flat buffers of :class:`MCWork`'s (int64, float32, int64),
            reshaped per grid; v: (8,), n: (2,) int64 as MCWork's.
        x, areas, depth, nrm: (K, 3), (K,), (K,), (K, 3) the samples (points, areas, depth,
            unit normals); f1, g1, f2, g2: (K,), (K, 3) their fields (:class:`SampleFields`);
            W: (K S,) flat, their per-skeleton weights, reshaped (K, S) per pair.
        need: (4,) int64 what a call found too small: cells per grid (layers' 4 n1 n2 per
            plane), the cells marched and the samples; 0 where it fitted.
    """

    cells: np.ndarray
    layers: np.ndarray
    verts: np.ndarray
    faces: np.ndarray
    v: np.ndarray
    n: np.ndarray
    x: np.ndarray
    areas: np.ndarray
    depth: np.ndarray
    nrm: np.ndarray
    f1: np.ndarray
    g1: np.ndarray
    f2: np.ndarray
    g2: np.ndarray
    W: np.ndarray
    need: np.ndarray

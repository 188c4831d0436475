"""Skins of the implicit layer: narrow-band marching cubes and a tracked fixed-topology skin.

Owns the polygonization of the surface ``{P | f(P) = c}`` of each part (section 2.1: the
solid is ``f >= c``; section 2.2: the layer "coats the base structure with a smooth surface
that can be used for rendering"). Two ways:

* :func:`skin_part` / :func:`skin`: marching cubes (scikit-image, Lewiner) on a regular grid
  over the part's support, evaluated only in the *narrow band* of boxes that can straddle the
  isovalue (an interval bound, :func:`skin_part`). Topology follows the field (blending,
  separation, section 6). :func:`full_grid_skin` is the plain full-grid reference.
* :class:`TrackedSkin`: a mesh of fixed topology bound at rest to the skeletons' territories
  (section 4.1), carried rigidly by each vertex's skeleton frame (section 2.2) and projected
  back onto the current isosurface by Newton steps along grad f. Vertex order and faces never
  change, so a renderer can upload the faces once.

Meshes are ``trimesh.Trimesh`` in world frame (m), outward winding (volume > 0), vertex
normals ``-grad f / |grad f|`` from the analytic gradient. An empty surface is an empty mesh.
A frame's skins are :class:`SkinArrays` instead (:func:`skin_arrays`, ``TrackedSkin.arrays``):
the same arrays without a ``Trimesh``.

Must not import mujoco or rerun.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, NamedTuple

import numba as nb
import numpy as np
from skimage.measure import marching_cubes

from flesh import carry, marching, relax, rest_cache
from flesh import sheets as sheets_mod
from flesh.errors import SpecError
from flesh.field import (
    Layer,
    _dist2_to_axis,
    _kernel_sel,
    _part_fields_into,
    _prim_bounds,
    _prim_sdf_call,
    _support_bounds,
    cell_candidates,
    hood_candidates,
    part_field_call,
    part_field_cand,
    point_cell,
)
from flesh.field_batch import make_work
from flesh.kernels import FAMILY_POLY
from flesh.layout import (
    BOX_DOWN,
    BOX_HI,
    BOX_KAPPA,
    BOX_LO,
    BOX_OBST,
    BOX_SLOT,
    BOX_UP,
    BOX_WIDTH,
    CULL_A,
    CULL_AB,
    CULL_R2,
    DEF_ANISO,
    DEF_GROUP,
    DEF_H,
    DEF_HI,
    DEF_KAPPA,
    DEF_KIND,
    DEF_LO,
    DEF_M,
    DEF_PARTNER,
    INLINED,
    INLINED_NRT,
    NOT_INLINED,
    OBS_TYPE,
    BandBounds,
    BandWork,
    PartField,
    PartnerKind,
)
from flesh.obstacles import table_sdf
from flesh.skeletons import prim_sdf

if TYPE_CHECKING:
    import trimesh  # imported where a Trimesh is made: it loads SciPy (1-2 s of a run's start)

# Default cells across a part's largest extent. Measured: an isolated point skeleton
# (R = 2e, support box 4e wide) gives a sphere volume error of -0.23% at 64 (-0.92% at 32,
# -0.41% at 48), under the 1% the tests hold; see tests/test_polygonize.py.
DEFAULT_RESOLUTION = 64
# Cells per edge of a grid block: the grid is a whole number of blocks (its shape, hence the
# mesh, depends on it; kept at 4 so meshes are unchanged).
BLOCK = 4
# Which cells can straddle c is decided by an interval bound (:func:`_block_interval`) on
# an octree of boxes: a box decided at a coarse level skips its children's tests, and the
# primitives that reach it are the only candidates for its children. Edges in cells.
CLASSIFY_LEVELS = (16, 8, 4)
# Cells per edge of the finest boxes (sub-blocks of a block). 20-skeleton character at 128:
# Lipschitz test on 4^3 blocks (before): 2971 of 7425 blocks active, 204k points evaluated;
# interval test on 4^3: 1005 active, 76k points; on 2^3: 4077 of 59400, 45k points.
SUB_BLOCK = 2
# The interval test of a block decides only with this margin (field units, relative to c):
# it covers the rounding of the evaluated sums, which the interval arithmetic does not see.
_INTERVAL_MARGIN_REL = 1e-9
# Samples of F' over [0, R] for the bound on |F'|; the bound adds the largest change between
# consecutive samples, which covers the variation of the C1 piecewise polynomial in between.

# Tracked skin: Newton stops when the distance estimate |f - c| / |grad f| drops below
# TRACK_TOL_REL * e_min (100x below the 1e-6 e the tests ask for; 1-3 steps).
TRACK_TOL_REL = 1e-8
TRACK_NEWTON_ITERS = 30  # damped Newton iterations (a worsening step is halved) before bisection
TRACK_MAX_STEP_REL = 0.5  # a Newton step moves at most this many thicknesses e of the skeleton
TRACK_BRACKET_REL = 2.0  # the fallback searches +-this many thicknesses along the normal
_TRACK_BRACKET_SAMPLES = 16  # samples per side of the bracket search
_TRACK_BISECTIONS = 60  # halves the bracket to below 1e-18 of its length
# The Newton walks read each culling cell's candidate lists (every primitive of the cell),
# made once per projection call and cell and cached in up to this many rows (then made again)
WALK_CACHE_ROWS = 1024
_GRAD_TINY = 1e-24  # |grad f|^2 below this: no direction (deep inside a uniform core)
# Tangential relaxation after the projection (flesh.relax), where an edge passes RELAX_FROM
# times its rest length: the vertices within RELAX_RINGS edges of it, RELAX_ROUNDS rounds of
# RELAX_SWEEPS Gauss-Seidel sweeps, each round projected back. Measured on the default
# character's run (every 3rd frame): worst stretch 3.32x -> 2.41x; 5 rounds over 8 rings gave
# 2.20x at about twice the cost.
RELAX_FROM = 1.5
RELAX_RINGS = 6
RELAX_ROUNDS = 3
RELAX_SWEEPS = 4


# ---------------------------------------------------------------------------------------
# Grid and Lipschitz bounds
# ---------------------------------------------------------------------------------------
def skeleton_support_bounds(layer: Layer) -> tuple[np.ndarray, np.ndarray]:
    """World AABBs of every skeleton's support (f_i = 0 outside), (n, 3) lo and hi, m."""
    n = layer.n_skeletons
    lo = np.empty((n, 3))
    hi = np.empty((n, 3))
    for s in range(n):
        sel = layer.prim_skel == s
        lo[s], hi[s] = _prim_bounds(layer.prims[sel], layer.prim_skel[sel], layer.kern,
                                    layer.eps)
    return lo, hi


def _part_prims(layer: Layer, p) -> np.ndarray:
    """(P,) increasing rows of ``layer.prims`` of a part's skeletons."""
    mine = np.zeros(layer.n_skeletons, dtype=np.bool_)
    mine[p.skeletons] = True
    return np.nonzero(mine[layer.prim_skel])[0]


def _grid(layer: Layer, part, resolution: int, block: int, prims: np.ndarray | None = None):
    """Regular grid over a part's support, padded by one cell, a whole number of blocks.

    The support box is :meth:`Layer.part_bounds`' (the same floats: a minimum and a maximum
    over the part's primitives, :func:`_part_prims`, or ``prims`` when given), in one pass
    instead of one per group (a cache the layer clears at every pose).

    Returns:
        (origin (3,) m, h cell edge m, nblocks (3,) int): grid points are ``origin + i h`` for
        ``0 <= i <= nblocks * block``.
    """
    rows = _part_prims(layer, layer.part(part)) if prims is None else prims
    lo, hi = _prim_bounds(layer.prims[rows], layer.prim_skel[rows], layer.kern, layer.eps)
    ext = hi - lo
    h = float(ext.max()) / resolution
    if not (np.all(np.isfinite(lo)) and np.all(np.isfinite(hi)) and math.isfinite(h) and h > 0):
        # NaN or inf cast to int64 would size and index the compiled kernels' arrays
        raise SpecError(f"skin: part {layer.part(part).name!r} has a "
                        f"non-finite or empty support box {lo.tolist()}..{hi.tolist()}")
    nblocks = np.ceil(np.minimum((ext + 2.0 * h) / (h * block), resolution + 2)).astype(np.int64)
    centre = 0.5 * (lo + hi)
    origin = centre - 0.5 * nblocks * block * h
    return origin, h, nblocks


def _points(origin, h, idx):
    """World points of integer grid indices idx (M, 3): ``origin + idx h`` (m)."""
    out = idx.astype(np.float64)
    out *= h
    out += origin
    return out


def _lattice(origin, h, n):
    """All grid points, (n0 n1 n2, 3) in C order of the index (i, j, k), m."""
    out = np.empty((n[0], n[1], n[2], 3))
    for a in range(3):
        shape = [1, 1, 1]
        shape[a] = n[a]
        out[..., a] = (origin[a] + np.arange(n[a]) * h).reshape(shape)
    return out.reshape(-1, 3)


def _support_spheres(layer: Layer, prim_ids: np.ndarray):
    """Bounding spheres of the primitives' supports: (P, 3) centres (m), (P,) radii (m).

    A point outside a primitive's sphere has ``sdf >= R - e + eps`` (the kernel's argument is
    at least R: the primitive contributes nothing there), as ``flesh.field.build_grid``'s.
    """
    pr = layer.prims[prim_ids]
    s = layer.prim_skel[prim_ids]
    npts = np.where(pr[:, 0] == 0, 1, np.where(pr[:, 0] == 1, 2, 3))
    pts = pr[:, 1:10].reshape(-1, 3, 3)
    mask = (np.arange(3)[None, :] < npts[:, None])[..., None]
    lo = np.where(mask, pts, np.inf).min(axis=1)
    hi = np.where(mask, pts, -np.inf).max(axis=1)
    centre = 0.5 * (lo + hi)
    rad = np.sqrt(np.where(mask[..., 0], ((pts - centre[:, None]) ** 2).sum(axis=2), 0.0)
                  .max(axis=1))
    ext = np.maximum(np.maximum(pr[:, 10], pr[:, 11]) + layer.kern[s, 4] - layer.kern[s, 2]
                     + layer.eps[s], 0.0)
    return np.ascontiguousarray(centre), (rad + ext) * (1.0 + 1e-12) + 1e-12


@nb.njit(cache=True, **INLINED, error_model="numpy")
def _block_interval(px, py, pz, rho, hx, hy, hz, ncand, B, S):
    """Range [lower, upper] of a part's field over a box (centre P, half-extents hx, hy, hz),
    inside the ball of radius rho about P.

    Each primitive's distance over the box lies in ``[sd - rho, sd + rho]`` (sd at P: it is
    1-Lipschitz); a point primitive's exactly in ``[|A - box| - r, |A - far corner| - r]``,
    narrower (up to sqrt(3) along an axis); every primitive's shape is convex (a sphere, a
    rounded cone, a rounded triangle), so its exact signed distance is convex and above its
    tangent plane at P: ``sd >= sd(P) - sum |grad_i| h_i``, narrower than ``sd - rho``
    unless the gradient points along a diagonal. A skeleton's distance is the minimum over its
    primitives, so it lies in ``[min lo, min hi]``; F is decreasing, so its field lies in
    ``[F(dhi), F(dlo)]`` (arguments translated by e - eps); the group sums add these, and the
    blended max of section 5.1 is monotone in every sum. ``S.cand[:ncand]`` lists (in
    increasing order) every primitive of the part whose support meets the ball
    (:class:`~flesh.layout.BandBounds` ``B``, :class:`~flesh.layout.BandWork` ``S``).
    """
    prims, prim_skel, kern, eps = B.layer.prims, B.layer.prim_skel, B.layer.kern, B.layer.eps
    slo, shi = S.slo, S.shi
    G = slo.shape[0]
    for b in range(G):
        slo[b] = 0.0
        shi[b] = 0.0
    cur = -1
    cur_lo = 0.0
    cur_hi = 0.0
    for t in range(ncand + 1):
        s = -1
        p = 0
        if t < ncand:
            p = S.cand[t]
            s = prim_skel[p]
        if s != cur and cur >= 0:
            row = kern[cur]
            a = row[2] - eps[cur]
            vlo = _kernel_sel(row, cur_hi + a)[0]  # kernel_eval's values, without branches
            vhi = _kernel_sel(row, cur_lo + a)[0]
            g = B.slot[cur]
            slo[g] += vlo
            shi[g] += vhi
        if s < 0:
            break
        prim = prims[p]
        if prim[0] == 0.0:  # a point: nearest and farthest points of the box
            ex = abs(prim[1] - px)
            ey = abs(prim[2] - py)
            ez = abs(prim[3] - pz)
            nx, ny, nz = max(ex - hx, 0.0), max(ey - hy, 0.0), max(ez - hz, 0.0)
            dlo = math.sqrt(nx * nx + ny * ny + nz * nz) * (1.0 - 1e-12) - prim[10]
            dhi = math.sqrt((ex + hx) ** 2 + (ey + hy) ** 2 + (ez + hz) ** 2) * (1.0 + 1e-12) \
                - prim[10]
        else:  # convex: sd >= sd(P) + grad . (x - P); and 1-Lipschitz
            r = prim_sdf(prim, px, py, pz)
            lin = (abs(r[1]) * hx + abs(r[2]) * hy + abs(r[3]) * hz) * (1.0 + 1e-12)
            dlo = r[0] - min(lin + 1e-12 * abs(r[0]), rho)
            dhi = r[0] + rho
        if s != cur:
            cur = s
            cur_lo = dlo
            cur_hi = dhi
        else:
            cur_lo = min(cur_lo, dlo)
            cur_hi = min(cur_hi, dhi)
    if B.boxes.shape[0]:
        _deformed_bounds(px, py, pz, rho, hx, hy, hz, B, slo, shi)
    if G == 1:
        return slo[0], shi[0]
    return _hood_bounds(slo, shi, B.adj, S.gnz)


@nb.njit(cache=True, **INLINED, error_model="numpy")
def _deformed_bounds(px, py, pz, rho, hx, hy, hz, B, slo, shi):
    """Widen the group sums' ranges ``slo, shi`` over a box (centre P, half-extents hx, hy,
    hz, in the ball of radius rho) by the contact deformations whose row box meets it, in
    row order as the field applies them (section 3; :class:`~flesh.layout.BandBounds`
    ``boxes``). A row adds phi(x) to its group's sum v: at most ``BOX_UP`` (the dilation's
    peak bound), at least ``BOX_DOWN`` where ``x < c``; where ``x >= c`` (interpenetration)
    the sum becomes ``v + c - x``, which is below v, and for an obstacle ``c + kappa sdf``,
    above ``c + kappa (sdf(P) - rho)`` (a 1-Lipschitz distance); other rows' compression is
    unbounded here (a partner's sum), so their groups are never decided inside."""
    boxes = B.boxes
    for b in range(boxes.shape[0]):
        row = boxes[b]
        if px - hx > row[BOX_HI] or px + hx < row[BOX_LO] or py - hy > row[BOX_HI + 1] \
                or py + hy < row[BOX_LO + 1] or pz - hz > row[BOX_HI + 2] \
                or pz + hz < row[BOX_LO + 2]:
            continue
        g = int(row[BOX_SLOT])
        shi[g] += row[BOX_UP]
        kap = row[BOX_KAPPA]
        if kap < 0.0:
            slo[g] = _NO_LOWER
        else:
            d = table_sdf(px, py, pz, B.obstacles, int(row[BOX_OBST]))[0]
            slo[g] = min(slo[g] + row[BOX_DOWN], B.c + kap * (d - rho * (1.0 + 1e-12)))


@nb.njit(cache=True, **INLINED, error_model="numpy")
def _hood_bounds(slo, shi, adj, nz):
    """Section 5.1's blended max of the group sums' bounds: (max_a sum_b slo[b] adj[b, a],
    max_a sum_b shi[b] adj[b, a]), each sum over the groups with a non-zero bound only, in
    increasing b (listed into ``nz``): the terms left out are exact zeros, so the bounds
    are the dense G^2 loop's bit for bit (a box of the humanoid meets one to three of its
    16 groups)."""
    G = slo.shape[0]
    m = 0
    for b in range(G):
        if shi[b] != 0.0 or slo[b] != 0.0:
            nz[m] = b
            m += 1
    lower = -math.inf
    upper = -math.inf
    for a in range(G):
        u = 0.0
        w = 0.0
        for t in range(m):
            b = nz[t]
            u += shi[b] * adj[b, a]
            w += slo[b] * adj[b, a]
        upper = max(upper, u)
        lower = max(lower, w)
    return lower, upper


@nb.njit(cache=True, **INLINED, error_model="numpy")
def _test_box(lo0, lo1, lo2, hi0, hi1, hi2, lev, B, S):
    """Classify one box of octree level ``lev``: (-1 outside, +1 inside, 0 undecided; the
    number of candidates kept in ``S.q[lev + 1]``: the part-prim positions of
    ``S.q[lev, :S.nq[lev]]`` whose support meets it)."""
    px, py, pz = 0.5 * (lo0 + hi0), 0.5 * (lo1 + hi1), 0.5 * (lo2 + hi2)
    rho = 0.5 * math.sqrt((hi0 - lo0) ** 2 + (hi1 - lo1) ** 2 + (hi2 - lo2) ** 2) \
        * (1.0 + 1e-12)
    sc, sr, part_prims, cand = B.sc, B.sr, B.part_prims, S.cand
    q_in, q_out = S.q[lev], S.q[lev + 1]
    n = np.int64(0)  # not Literal[int](0): that would compile _block_interval twice
    for t in range(S.nq[lev]):
        u = q_in[t]
        dx, dy, dz = px - sc[u, 0], py - sc[u, 1], pz - sc[u, 2]
        if dx * dx + dy * dy + dz * dz < (sr[u] + rho) ** 2:
            q_out[n] = u
            cand[n] = part_prims[u]
            n += 1
    # half-extents grown like rho: the grid's points (origin + i h) may round past the box's
    # corners (origin + i (sub h)) by an ulp
    hx = 0.5 * (hi0 - lo0) + 1e-12 * (abs(px) + hi0 - lo0)
    hy = 0.5 * (hi1 - lo1) + 1e-12 * (abs(py) + hi1 - lo1)
    hz = 0.5 * (hi2 - lo2) + 1e-12 * (abs(pz) + hi2 - lo2)
    lower, upper = _block_interval(px, py, pz, rho, hx, hy, hz, n, B, S)
    if upper < B.c - B.margin:
        return -1, n
    if lower > B.c + B.margin:
        return 1, n
    return 0, n


@nb.njit(cache=True, _nrt=False, error_model="numpy")
def _classify_blocks(origin, h, sub, nsub, levels, B, S, side):
    """Which sub-blocks can straddle c: interval bounds on coarse, middle, fine boxes.

    Args:
        origin: (3,) grid origin, m; h: cell edge, m; sub: cells per sub-block edge;
        nsub: (3,) int64 sub-blocks per axis; levels: (coarse, middle) box edges in
            sub-blocks (the middle divides the coarse).
        B: the part's :class:`~flesh.layout.BandBounds`; S: :class:`~flesh.layout.BandWork`
            for it and ``levels`` (:func:`_band_work`). Compiled without reference counting:
            a bundle's array read in a loop would count a reference at every read.
        side: (nsub) int8 output: 0 active, -1 every point outside (f < c), +1 inside.
    """
    P = B.part_prims.shape[0]
    nlev = levels.shape[0]
    for t in range(P):  # a loop, not q[0, :] = np.arange(P): that array assignment compiles
        S.q[0, t] = t   # Numba's shape-mismatch message formatting (about 4 s cold)
    S.nq[0] = P
    eh = sub * h
    # depth-first over an octree of boxes: (i, j, k, level); level l has edge levels[l]
    # sub-blocks, level nlev is a single sub-block
    stack = S.stack
    L0 = levels[0]
    for ci in range(0, nsub[0], L0):
        for cj in range(0, nsub[1], L0):
            for ck in range(0, nsub[2], L0):
                stack[0, 0], stack[0, 1], stack[0, 2], stack[0, 3] = ci, cj, ck, 0
                top = 1
                while top > 0:
                    top -= 1
                    i, j, k, lev = stack[top, 0], stack[top, 1], stack[top, 2], stack[top, 3]
                    edge = levels[lev] if lev < nlev else 1
                    i1, j1, k1 = min(i + edge, nsub[0]), min(j + edge, nsub[1]), \
                        min(k + edge, nsub[2])
                    d, n = _test_box(origin[0] + i * eh, origin[1] + j * eh,
                                     origin[2] + k * eh, origin[0] + i1 * eh,
                                     origin[1] + j1 * eh, origin[2] + k1 * eh, lev, B, S)
                    if d == 1 or d == -1:
                        side[i:i1, j:j1, k:k1] = d
                        continue
                    if lev == nlev:
                        side[i, j, k] = 0
                        continue
                    S.nq[lev + 1] = n
                    ce = levels[lev + 1] if lev + 1 < nlev else 1
                    for a in range(i, i1, ce):
                        for b in range(j, j1, ce):
                            for e in range(k, k1, ce):
                                stack[top, 0], stack[top, 1], stack[top, 2] = a, b, e
                                stack[top, 3] = lev + 1
                                top += 1


@nb.njit(cache=True, _nrt=False, error_model="numpy")
def _band_grid(side, sub, origin, h, vol, idx, pts):
    """The query points of a classified grid: every corner of an active sub-block
    (``side == 0``) listed once, in sub-block order, and left NaN in ``vol`` until
    :func:`_band_scatter` writes its value. Nothing else of ``vol`` is written or read
    (marching cubes reads the corners of crossed cells only, all of them band corners).

    Args:
        side: (a, b, d) int8 classification of sub-blocks of ``sub^3`` cells (0 active, -1
            outside, +1 inside).
        sub: cells per sub-block edge; origin: (3,) m; h: cell edge, m.
        vol: (a sub + 1, b sub + 1, d sub + 1) float32, contents undefined.
        idx: (K, 3) int64 out, K >= (active sub-blocks) (sub + 1)^3: the grid indices;
        pts: (K, 3) float64 out: their world points ``origin + i h`` (m).

    Returns:
        M, the number of rows of ``idx`` and ``pts`` written.
    """
    na, nb_, nd = side.shape
    for bi in range(na):  # the band's corners not NaN first (the buffer is reused)
        for bj in range(nb_):
            for bk in range(nd):
                if side[bi, bj, bk] == 0:
                    for i in range(bi * sub, bi * sub + sub + 1):
                        for j in range(bj * sub, bj * sub + sub + 1):
                            for k in range(bk * sub, bk * sub + sub + 1):
                                vol[i, j, k] = 0.0
    M = 0
    for bi in range(na):
        for bj in range(nb_):
            for bk in range(nd):
                if side[bi, bj, bk] != 0:
                    continue
                for i in range(bi * sub, bi * sub + sub + 1):
                    for j in range(bj * sub, bj * sub + sub + 1):
                        for k in range(bk * sub, bk * sub + sub + 1):
                            if not math.isnan(vol[i, j, k]):
                                vol[i, j, k] = np.nan  # taken
                                idx[M, 0] = i
                                idx[M, 1] = j
                                idx[M, 2] = k
                                M += 1
    for m in range(M):
        for a in range(3):
            pts[m, a] = origin[a] + idx[m, a] * h
    return M


@nb.njit(cache=True, _nrt=False, error_model="numpy")
def _band_scatter(idx, f, c, vol, side, sub, cells, ks, nk):
    """``vol[idx] = float32(f - c)`` (as NumPy's cast), then the cells of active sub-blocks
    whose corners are not all on one side (``> 0`` or not: marching cubes' index 0 or 255,
    which emit nothing), listed in C order (the order marching cubes visits them).

    Args:
        cells: (K, 3) int64 out, K >= (active sub-blocks) sub^3: the crossed cells' (min
            corner) grid indices.
        ks, nk: (b, d), (b,) int64 scratch: a row of sub-blocks' active ones.

    Returns:
        The number of crossed cells listed.
    """
    for m in range(idx.shape[0]):
        vol[idx[m, 0], idx[m, 1], idx[m, 2]] = np.float32(f[m] - c)
    na, nb_, nd = side.shape
    kept = 0
    for bi in range(na):
        for bj in range(nb_):
            n = 0
            for bk in range(nd):
                if side[bi, bj, bk] == 0:
                    ks[bj, n] = bk
                    n += 1
            nk[bj] = n
        for i in range(bi * sub, bi * sub + sub):
            for bj in range(nb_):
                if nk[bj]:
                    for j in range(bj * sub, bj * sub + sub):
                        kept = _crossed_in_row(vol, i, j, ks, bj, nk[bj], sub, cells, kept)
    return kept


@nb.njit(cache=True, **INLINED, error_model="numpy")
def _crossed_in_row(vol, i, j, ks, r, nk, sub, cells, kept):
    """Lists the crossed cells (i, j, k) of the sub-blocks ``ks[r, :nk]`` (increasing) of
    one row of cells into ``cells`` from row ``kept``; returns the new count."""
    for t in range(nk):
        for k in range(ks[r, t] * sub, ks[r, t] * sub + sub):
            n_in = 0
            for a in range(2):
                for b in range(2):
                    for d in range(2):
                        if vol[i + a, j + b, k + d] > 0.0:
                            n_in += 1
            if n_in != 0 and n_in != 8:
                cells[kept, 0] = i
                cells[kept, 1] = j
                cells[kept, 2] = k
                kept += 1
    return kept


@nb.njit(cache=True, _nrt=True, error_model="python")
def _any_on_grid(verts):
    """True if a vertex has integer coordinates (a grid point at f = c)."""
    for i in range(verts.shape[0]):
        if verts[i, 0] == math.floor(verts[i, 0]) and verts[i, 1] == math.floor(verts[i, 1]) \
                and verts[i, 2] == math.floor(verts[i, 2]):
            return True
    return False


@nb.njit(cache=True, _nrt=True, error_model="python")
def _compact_mesh(verts, faces, origin, h):
    """Drop degenerate faces and unused vertices; world vertices ``origin + v h``.

    The same arrays as the numpy sequence it replaces (the kept vertices in order, faces
    renumbered, int64).
    """
    V = verts.shape[0]
    T = faces.shape[0]
    used = np.zeros(V, dtype=np.bool_)
    keep = np.zeros(T, dtype=np.bool_)
    nt = 0
    for t in range(T):
        a, b, d = faces[t, 0], faces[t, 1], faces[t, 2]
        if a != b and b != d and d != a:
            keep[t] = True
            nt += 1
            used[a] = True
            used[b] = True
            used[d] = True
    remap = np.empty(V, dtype=np.int64)
    nv = 0
    for i in range(V):
        remap[i] = nv
        if used[i]:
            nv += 1
    out_v = np.empty((nv, 3))
    for i in range(V):
        if used[i]:
            r = remap[i]
            for a in range(3):
                out_v[r, a] = origin[a] + np.float64(verts[i, a]) * h
    out_f = np.empty((nt, 3), dtype=np.int64)
    m = 0
    for t in range(T):
        if keep[t]:
            for a in range(3):
                out_f[m, a] = remap[faces[t, a]]
            m += 1
    return out_v, out_f


def _band_field(layer: Layer, part: int, pts: np.ndarray, name: str):
    """:meth:`Layer.part_field` (the deformed part field and gradient at checked points
    (M, 3), batched) into buffers kept per thread under ``name``: views ((M,), (M, 3)),
    overwritten by the next call. Fresh arrays of this size are fresh pages: about 280
    page faults at the 128^3 band's 40k points, ~0.6 ms of system time."""
    F = layer.part_bundle(part)
    M = len(pts)
    f = _scratch(name + "_f", M, np.float64)
    g = _scratch(name + "_g", 3 * M, np.float64).reshape(M, 3)
    rows = F.deform.rows
    boxes = rows[F.gslot[rows[:, DEF_GROUP].astype(np.int64)] >= 0, DEF_LO:DEF_HI + 3]
    W = make_work(int(np.prod(F.layer.dims)), len(F.layer.prims), len(F.adj), 0)._replace(
        order=_scratch(name + "_order", M, np.int64), cell=_scratch(name + "_cell", M, np.int64))
    _part_fields_into(pts, F, np.ascontiguousarray(boxes), W, f, g)
    return f, g


def _normals(layer: Layer, v: np.ndarray, part: int) -> np.ndarray:
    """Normals ``-grad f / |grad f|`` of a part at world points (M, 3): the deformed analytic
    gradient, through the batched field (:func:`_band_field`)."""
    _, g = _band_field(layer, part, np.ascontiguousarray(v, dtype=float), "normals")
    nrm = np.maximum(np.sqrt(g[:, 0] * g[:, 0] + g[:, 1] * g[:, 1] + g[:, 2] * g[:, 2]), 1e-300)
    out = g / nrm[:, None]  # then negated in place: -(g / n) is (-g) / n bit for bit, and
    np.negative(out, out=out)  # one fresh array is fewer fresh pages than two
    return out


def _check_resolution(resolution) -> int:
    if not isinstance(resolution, (int, np.integer)) or resolution < 2:
        raise SpecError(f"skin: resolution must be an integer >= 2 (cells across the part's "
                        f"largest extent), got {resolution!r}")
    return int(resolution)


# ---------------------------------------------------------------------------------------
# Marching cubes
# ---------------------------------------------------------------------------------------
def _empty_arrays() -> SkinArrays:
    return SkinArrays(np.zeros((0, 3)), np.zeros((0, 3), dtype=np.int64), np.zeros((0, 3)))


def as_trimesh(arrays: SkinArrays) -> trimesh.Trimesh:
    """A skin's arrays as a ``trimesh.Trimesh`` (the public meshes; an empty one if empty)."""
    import trimesh

    if len(arrays.faces) == 0:
        return trimesh.Trimesh()
    return trimesh.Trimesh(arrays.vertices, arrays.faces, vertex_normals=arrays.vertex_normals,
                           process=False)


def _mesh_from_volume(layer: Layer, part, vol: np.ndarray, origin, h,
                      cells: np.ndarray | None, keep: list | None = None) -> SkinArrays:
    """Marching cubes of ``vol = f - c`` (inside > 0), normals from the analytic gradient.

    ``cells``: (K, 3) the cells to visit in C order, each with corners on both sides (the
    narrow band's), marched by :func:`flesh.marching.lewiner` (scikit-image's vertices and
    faces, without its per-vertex gradients and values); None: every cell, by
    ``skimage.measure.marching_cubes`` (the reference), the volume first checked for both
    signs. ``keep``: if given, the welded index-space vertices (float32) and int64 faces
    are appended to it (copies), which :func:`_world_mesh` makes the same arrays from."""
    if cells is None:
        vmax, vmin = vol.max(), vol.min()
        if not (vmax >= 0.0 and vmin <= 0.0) or vmax == vmin:
            return _empty_arrays()
        try:
            verts, faces, _, _ = marching_cubes(np.asarray(vol, dtype=np.float32), 0.0,
                                                gradient_direction="ascent")
        except (RuntimeError, ValueError):  # no surface at the isovalue
            return _empty_arrays()
        verts = np.ascontiguousarray(verts)  # one specialisation of the kernels below
    else:
        verts, faces = marching.march(vol, cells)
    if len(faces) == 0:
        return _empty_arrays()
    # weld: a grid point exactly at f = c is emitted once per edge that meets it; only such
    # vertices (integer index coordinates) can repeat, so only they go through np.unique
    if _any_on_grid(verts):
        on_pt = np.nonzero(np.all(verts == np.rint(verts), axis=1))[0]
        u, first, inv = np.unique(verts[on_pt].astype(np.float64), axis=0, return_index=True,
                                  return_inverse=True)
        remap = np.arange(len(verts))
        remap[on_pt] = on_pt[first][inv.reshape(-1)]
        faces = remap[faces]
    # int64 faces whether or not they were welded: one compiled specialisation
    faces = np.ascontiguousarray(faces, dtype=np.int64)
    if keep is not None:
        keep += [verts.copy(), faces.copy()]
    return _world_mesh(layer, part, verts, faces, origin, h)


def _world_mesh(layer: Layer, part, verts, faces, origin, h) -> SkinArrays:
    """The skin of welded marching-cubes output (index-space vertices (V, 3), int64 faces
    (T, 3)) on the grid ``origin + i h``: degenerate faces and unused vertices dropped, world
    vertices, analytic normals (empty arrays if no face is left)."""
    v, faces = _compact_mesh(verts, faces, np.asarray(origin, float), float(h))
    if len(faces) == 0:
        return _empty_arrays()
    n = _normals(layer, v, part)
    # "ascent" with f - c larger inside gives outward winding (volume > 0; tested)
    return SkinArrays(v, faces, n)


def full_grid_skin(layer: Layer, part=0, resolution: int = DEFAULT_RESOLUTION,
                   block: int = BLOCK) -> trimesh.Trimesh:
    """Plain marching cubes of the field sampled on the whole grid (baseline and oracle).

    Same grid as :func:`skin_part` (so the meshes coincide), every grid point evaluated.

    Args:
        layer: the implicit layer (current frames, eps and deformations).
        part: part index or name.
        resolution: cells across the part's largest support extent.
        block: only shapes the grid like :func:`skin_part`'s (whole blocks).

    Returns:
        World-frame mesh (m), outward winding, analytic vertex normals; empty if no surface.
    """
    resolution = _check_resolution(resolution)
    p = layer.part(part)
    origin, h, nb_ = _grid(layer, p.index, resolution, block)
    n = nb_ * block + 1
    f, _ = layer.field(_lattice(origin, h, n), p.index)
    vol = (f - layer.c).reshape(n)
    return as_trimesh(_mesh_from_volume(layer, p.index, vol, origin, h, None))


def _scratch(name: str, n: int, dtype) -> np.ndarray:
    """The narrow band's reused buffers (:func:`flesh.marching.scratch`): a fresh band
    volume, cell and point list each call cost ~1500 page faults, 2-5 ms of system time at
    128^3."""
    return marching.scratch("band_" + name, n, dtype)


def _band_work(G: int, P: int, levels: np.ndarray) -> BandWork:
    """:class:`~flesh.layout.BandWork` for G groups, P primitives and the octree's levels
    (edges in sub-blocks). The depth-first stack holds at most every level's children at
    once: (edge / next edge)^3 each (8 when the edges halve)."""
    rows = 1
    for lev in range(len(levels)):
        ce = int(levels[lev + 1]) if lev + 1 < len(levels) else 1
        rows += ((int(levels[lev]) + ce - 1) // ce) ** 3
    nq = len(levels) + 2
    return BandWork(np.zeros(G), np.zeros(G), np.zeros(G, dtype=np.int64),
                    np.empty((nq, P), dtype=np.int64), np.zeros(nq, dtype=np.int64),
                    np.empty(P, dtype=np.int64), np.empty((rows, 4), dtype=np.int64))


# Obstacle types (flesh.obstacles.TYPE_CODE) whose signed distance is 1-Lipschitz as
# computed: plane, sphere, capsule, box, cylinder, convex hull (exact distances); not the
# ellipsoid's (an approximation) nor the height field's.
_LIPSCHITZ_OBSTACLES = (0, 1, 2, 4, 5, 6)
_NO_LOWER = -1e300  # a group sum's lower bound when none is known (finite: times 0 is 0)


def _band_boxes(layer: Layer, p) -> np.ndarray:
    """The part's deformation rows as the band's bound reads them: (K, BOX_WIDTH)
    (:class:`~flesh.layout.BandBounds` ``boxes``, :func:`_deformed_bounds`).

    The dilation b of section 3.2 (``flesh.deform.phi_at``) lies in ``[min(0, h), max(0, h)
    + 4 L / 27]`` (L = c - m: its second piece adds ``L t^2 (1 - t) <= 4 L / 27``); an
    anisotropic row's h is clipped to ``[L / 3, 2 L / 3]``. A row with ``m >= c`` is given
    no bound at all."""
    D = layer.deform
    rows = D.rows[layer.group_part[D.rows[:, DEF_GROUP].astype(np.int64)] == p.index]
    out = np.zeros((len(rows), BOX_WIDTH))
    if not len(rows):
        return out
    _, gslot = layer.slots(p.groups)
    c = float(layer.c)
    for k, row in enumerate(rows):
        out[k, BOX_LO:BOX_HI + 3] = row[DEF_LO:DEF_HI + 3]
        out[k, BOX_SLOT] = gslot[int(row[DEF_GROUP])]
        L, h = c - row[DEF_M], row[DEF_H]
        kap = -1.0
        if int(row[DEF_KIND]) == PartnerKind.OBSTACLE and row[DEF_KAPPA] >= 0.0 and int(
                D.obstacles.rows[int(row[DEF_PARTNER]), OBS_TYPE]) in _LIPSCHITZ_OBSTACLES:
            kap = row[DEF_KAPPA]
            out[k, BOX_OBST] = row[DEF_PARTNER]
        if not L > 0.0:
            out[k, BOX_UP], kap = -_NO_LOWER, -1.0
        else:
            if row[DEF_ANISO] != 0.0:
                h = max(h, 2.0 * L / 3.0)
            out[k, BOX_UP] = (max(h, 0.0) + 4.0 * L / 27.0) * (1.0 + 1e-9)
            out[k, BOX_DOWN] = min(row[DEF_H], 0.0) * (1.0 + 1e-9) if row[DEF_ANISO] == 0.0 \
                else 0.0
        out[k, BOX_KAPPA] = kap
    return out


def _classify(layer: Layer, p, origin, h, nb_, block: int, part_prims=None):
    """The sub-blocks of a part's grid (:func:`_grid`) that can straddle c
    (:func:`_classify_blocks`): (side (a, b, d) int8: 0 active, -1 outside, +1 inside, sub
    cells per sub-block edge). ``part_prims``: :func:`_part_prims` if already made."""
    if part_prims is None:
        part_prims = _part_prims(layer, p)
    sc, sr = _support_spheres(layer, part_prims)
    slot, _ = layer.slots(p.groups)
    c = float(layer.c)
    B = BandBounds(layer.arrays, part_prims, sc, sr, slot,
                   np.ascontiguousarray(p.closed_adjacency), c, _INTERVAL_MARGIN_REL * c,
                   _band_boxes(layer, p), layer.deform.obstacles)
    sub = SUB_BLOCK if block % SUB_BLOCK == 0 else block
    nsub = (nb_ * (block // sub)).astype(np.int64)
    side = np.empty(tuple(int(b) for b in nsub), dtype=np.int8)
    levels = np.array([max(1, e // sub) for e in CLASSIFY_LEVELS if e > sub], dtype=np.int64)
    _classify_blocks(origin, float(h), int(sub), nsub, levels, B,
                     _band_work(len(p.groups), len(part_prims), levels), side)
    return side, int(sub)


def skin_part(layer: Layer, part=0, resolution: int = DEFAULT_RESOLUTION,
              block: int = BLOCK, stats: dict | None = None) -> trimesh.Trimesh:
    """Narrow-band marching cubes of one part as a ``trimesh.Trimesh``
    (:func:`skin_arrays`, whose arguments it takes)."""
    return as_trimesh(skin_arrays(layer, part, resolution, block, stats))


def skin_arrays(layer: Layer, part=0, resolution: int = DEFAULT_RESOLUTION,
                block: int = BLOCK, stats: dict | None = None) -> SkinArrays:
    """Narrow-band marching cubes of one part (sections 2.1, 2.2), as plain arrays.

    A frame's skins take this path (no ``trimesh.Trimesh``: building one hashes its arrays
    and leaves a reference cycle that only the cycle collector frees).

    The grid (``resolution`` cells across the largest extent of the part's support box, a
    whole number of ``block^3`` blocks) is classified by an interval bound on an octree of
    boxes (``CLASSIFY_LEVELS`` down to ``SUB_BLOCK^3`` cells, :func:`_classify_blocks`): over
    a ball of radius rho each skeleton's field lies in ``[F(d + rho), F(d - rho)]`` (its
    distance d at the centre is 1-Lipschitz, F decreasing), the group sums and section 5.1's
    blended max are monotone in these, so a box whose range lies strictly on one side of c
    cannot straddle it. Only the corners of cells in undecided boxes are evaluated, compiled
    on the deformed field (:meth:`Layer.part_field`, batched, as ``layer.field``); marching
    cubes (:func:`flesh.marching.lewiner`) runs once over the list of the cells among them
    whose corners change sign (the others emit nothing), in C order, and reads nothing
    else. The mesh is
    *identical* to :func:`full_grid_skin`'s (tested). With contact deformations (section 3)
    a box meeting a row's box has its group's range widened by what the row can add (the
    dilation's peak) or take away (an obstacle's compression, bounded by its distance;
    a partner's, unbounded: such a box is never decided inside), :func:`_deformed_bounds`.

    Args:
        layer: the implicit layer.
        part: part index or name.
        resolution: cells across the part's largest support extent (default
            ``DEFAULT_RESOLUTION`` = 64: a point sphere's volume within 1%).
        block: cells per block edge.
        stats: if given, filled with ``active_blocks``, ``blocks``, ``evaluated_points``,
            ``crossed_cells`` (cells whose corners' values change sign: the cells marching
            cubes visits).

    Returns:
        :class:`SkinArrays` in world frame (m): welded vertices (one per crossed grid edge),
        outward winding (volume > 0), watertight for a surface inside the grid, analytic
        vertex normals; empty arrays when the part has no surface.
    """
    return _band_skin(layer, layer.part(part), _check_resolution(resolution), block, stats)[0]


def _band_skin(layer: Layer, p, resolution: int, block: int, stats: dict | None = None,
               keep: bool = False) -> tuple[SkinArrays, RestBand | None]:
    """:func:`skin_arrays` of part ``p``, and with ``keep`` its :class:`RestBand` (None
    without ``keep`` or when the part has no surface)."""
    prim_rows = _part_prims(layer, p)
    origin, h, nb_ = _grid(layer, p.index, resolution, block, prim_rows)
    c = layer.c
    side, sub = _classify(layer, p, origin, h, nb_, block, prim_rows)
    nsub = np.array(side.shape, dtype=np.int64)
    active = side == 0
    if stats is not None:
        stats.update(blocks=int(active.size), active_blocks=int(active.sum()))
    if not active.any():
        if stats is not None:
            stats["evaluated_points"] = 0
        return _empty_arrays(), None
    shape = tuple(int(b) * sub + 1 for b in nsub)
    n = int(np.prod(shape))
    vol = _scratch("vol", n, np.float32).reshape(shape)
    rows = int(active.sum()) * (sub + 1) ** 3
    idx = _scratch("idx", 3 * rows, np.int64).reshape(rows, 3)
    pts = _scratch("pts", 3 * rows, np.float64).reshape(rows, 3)
    # the band's corners through the batched field (the same values as layer.field: the
    # points are origin + i h, as the full grid's lattice)
    npts = _band_grid(side, int(sub), np.asarray(origin, float), float(h), vol, idx, pts)
    f, _ = _band_field(layer, p.index, pts[:npts], "band")
    ncell = int(active.sum()) * sub ** 3
    cells = _scratch("cells", 3 * ncell, np.int64).reshape(ncell, 3)
    crossed = _band_scatter(idx[:npts], f, float(c), vol, side, int(sub), cells,
                            _scratch("ks", nsub[1] * nsub[2], np.int64).reshape(nsub[1:]),
                            _scratch("nk", nsub[1], np.int64))
    if stats is not None:
        stats.update(evaluated_points=int(npts), crossed_cells=int(crossed))
    if crossed == 0:  # no cell changes sign: no surface
        return _empty_arrays(), None
    mesh: list | None = [] if keep else None
    out = _mesh_from_volume(layer, p.index, vol, origin, h, cells[:crossed], mesh)
    if not keep or len(out.faces) == 0:
        return out, None
    return out, RestBand(layer.prims[prim_rows], layer.eps[p.skeletons].copy(),
                         np.asarray(origin, float).copy(), float(h), nb_.copy(),
                         idx[:npts].copy(), f.copy(), *mesh)


# ---------------------------------------------------------------------------------------
# A part's band kept through ulp-sized motion (fusion's particles at rest)
# ---------------------------------------------------------------------------------------
# The band's field values are kept while the part's point primitives moved and its eps
# changed by so little that the field at every band point moved by at most ``bound`` (field
# units): ``S (m + d_eps + g) + round``, S the part's slope bound (|F_i'| capped and
# summed, times the blend's largest weight), m the largest move of a primitive, d_eps the
# largest change of eps, g the largest move of a grid point, ``round`` the rounding of two
# evaluations. Kept
# only while ``bound`` is under this share of the classification's margin, so every box the
# kept classification decided is still on its side of c (the margin covered the rounding).
_REST_MARGIN_SHARE = 0.25
# Rounding of one evaluation of a part's field at a point, in units of the unit roundoff u
# per primitive: each point primitive's term (a distance of ~4 roundings, times |F'| R <= 3,
# the kernel's polynomial ~10 roundings) <= ~25 u, and the sums over the part's P primitives
# add <= P u each (terms <= 1): |f^ - f| <= u P (25 + P); doubled for the two evaluations,
# and 4x on top.
_REST_ROUND_SAFETY = 8.0
_U = float(np.finfo(np.float64).eps) / 2.0


class RestBand(NamedTuple):
    """What a part's narrow band read and made (:func:`_band_skin` with ``keep``).

    Attributes:
        prims: (P, PRIM_WIDTH) the part's primitive rows (:func:`_part_prims`) it read.
        eps: (n_part,) its skeletons' eps, m.
        origin, h, nblocks: its grid (:func:`_grid`).
        idx: (M, 3) int64 the band's grid points; f: (M,) their field values.
        verts: (V, 3) float32 welded marching-cubes vertices, index units;
        faces: (T, 3) int64 their faces (before :func:`_world_mesh`).
    """

    prims: np.ndarray
    eps: np.ndarray
    origin: np.ndarray
    h: float
    nblocks: np.ndarray
    idx: np.ndarray
    f: np.ndarray
    verts: np.ndarray
    faces: np.ndarray


def _rest_slope(layer: Layer, p) -> float:
    """S of the rest bound: the part's field moves by at most S per m any of its
    primitives, its eps or the query point moves (:func:`kernel_slope_cap` summed)."""
    adj = float(np.max(p.closed_adjacency)) if p.closed_adjacency.size else 1.0
    return max(adj, 1.0) * sum(kernel_slope_cap(layer.kern[s]) for s in p.skeletons)


def kernel_slope_cap(row: np.ndarray) -> float:
    """An upper bound of ``|F'|`` on ``[0, R]`` from a packed kernel's coefficients (the
    triangle inequality on each polynomial piece of :func:`flesh.kernels.evaluate`; no
    sampling, so no NumPy evaluation of the kernel while frames run), field units per m.
    Looser than the sampled maximum (fusion's kernel: 111 against 22.5).

    Each skeleton's distance ``d_i`` is 1-Lipschitz (a signed distance, or a minimum of them,
    :mod:`flesh.skeletons`), and ``f_i = F_i(d_i - eps_i)`` (section 4.2) with ``F_i'(0) = 0``
    below 0, so ``|grad f_i| <= max |F_i'|``: a group's sum and the blended maximum of section
    5.1 are Lipschitz with the sum of these caps over the skeletons that reach a region."""
    key = row.tobytes()
    cap = _CAP_CACHE.get(key)
    if cap is None:
        R = float(row[4])
        if int(row[0]) == FAMILY_POLY:
            e = float(row[2])
            cap = max((3.0 * abs(row[5]) + 4.0 * abs(row[6])) / (R - e),
                      2.0 * abs(row[8]) * e + 3.0 * abs(row[9]) * e * e)
        else:
            cap = abs(row[5]) * (44.0 + 68.0 + 24.0) / 9.0 / R
        cap = _CAP_CACHE[key] = float(cap) * (1.0 + 1e-9)
    return cap


_CAP_CACHE: dict[bytes, float] = {}  # packed kernel row -> kernel_slope_cap


def _rest_round(P: int) -> float:
    """The ``round`` term of the rest bound for P primitives (field units)."""
    return _REST_ROUND_SAFETY * _U * P * (25.0 + P)


def _rest_kept(layer: Layer, p, rest: RestBand, resolution: int) -> SkinArrays | None:
    """The part's skin from its kept band if that is bit for bit the skin a fresh march
    would make now, else None.

    The field at each band point moved by at most ``bound`` (above); a point whose float32
    ``f - c`` is the same at both ends of ``f_kept +- 2 bound`` has that value now (rounding
    is monotone), the others are evaluated again (the batched field gives a point the same
    value whatever the batch). If every value is the kept one, marching cubes would read
    the same volume at the same crossed cells (the kept classification still holds: bound
    is under the margin's share), so its vertices and faces are the kept ones; only the
    world vertices (the grid may have moved by ulps) and the normals are made again."""
    rows = _part_prims(layer, p)
    prims = layer.prims[rows]
    if prims.shape != rest.prims.shape or np.any(prims[:, 0] != 0.0) \
            or not np.array_equal(prims[:, 10:], rest.prims[:, 10:]):
        return None  # not points only, or radii changed
    d = prims[:, 1:10] - rest.prims[:, 1:10]
    move = float(np.sqrt((d.reshape(-1, 3, 3) ** 2).sum(axis=2)).max())
    d_eps = float(np.abs(layer.eps[p.skeletons] - rest.eps).max())
    origin, h, nb_ = _grid(layer, p.index, resolution, BLOCK, rows)
    if not np.array_equal(nb_, rest.nblocks):
        return None
    n_max = float(nb_.max() * BLOCK)
    far = float(np.abs(origin).max()) + n_max * h
    g = float(np.abs(origin - rest.origin).max()) + n_max * abs(h - rest.h) + 8.0 * _U * far
    bound = _rest_slope(layer, p) * (move + d_eps + g) + _rest_round(len(rows))
    c = float(layer.c)
    if not bound <= _REST_MARGIN_SHARE * _INTERVAL_MARGIN_REL * c:
        return None
    M = len(rest.f)
    which = _scratch("rest_which", M, np.int64)
    nw = _unsure_f32(rest.f, c, 2.0 * bound, which)
    if nw:
        pts = _scratch("rest_pts", 3 * nw, np.float64).reshape(nw, 3)
        _gather_points(rest.idx, which[:nw], origin, float(h), pts)
        f, _ = _band_field(layer, p.index, pts, "rest")
        if not _same_f32(f, rest.f, which[:nw], c):
            return None
    return _world_mesh(layer, p.index, rest.verts, rest.faces, origin, h)


@nb.njit(cache=True, _nrt=False, error_model="numpy")
def _unsure_f32(f, c, r, which):
    """Lists into ``which`` the m whose ``float32(f' - c)`` may differ from
    ``float32(f[m] - c)`` for some ``|f' - f[m]| < r / 2`` (or is a zero, whose sign a
    change could flip); returns how many."""
    n = 0
    for m in range(f.shape[0]):
        lo = np.float32((f[m] - r) - c)
        hi = np.float32((f[m] + r) - c)
        if lo != hi or lo == 0.0:
            which[n] = m
            n += 1
    return n


@nb.njit(cache=True, _nrt=False, error_model="numpy")
def _gather_points(idx, which, origin, h, pts):
    """``pts[t] = origin + idx[which[t]] h`` as :func:`_band_grid` computes them (m)."""
    for t in range(which.shape[0]):
        for a in range(3):
            pts[t, a] = origin[a] + idx[which[t], a] * h


@nb.njit(cache=True, _nrt=False, error_model="numpy")
def _same_f32(f, f_kept, which, c):
    """True if ``float32(f[t] - c)`` is ``float32(f_kept[which[t]] - c)`` bit for bit."""
    for t in range(which.shape[0]):
        a = np.float32(f[t] - c)
        b = np.float32(f_kept[which[t]] - c)
        if a != b or (a == 0.0 and np.signbit(a) != np.signbit(b)):
            return False
    return True


def skin(layer: Layer, resolution: int = DEFAULT_RESOLUTION) -> dict[str, trimesh.Trimesh]:
    """Narrow-band skins of every part (:func:`skin_part`), keyed by part name."""
    return {p.name: skin_part(layer, p.index, resolution) for p in layer.parts}


class MarchedSkins:
    """A layer's narrow-band skins frame after frame (:func:`skin_arrays`), a part's mesh
    marched again only when something its field reads changed (a block at rest, a body
    waiting for a contact): the part's primitives, eps and kernels, the isovalue, the
    blending graph, and its groups' deformation rows with the obstacles they name, each
    bit for bit. A part deformed by a layer or foreign partner (whose sum can change with
    no row changing) is marched every frame. A part of point primitives with no
    deformation row whose primitives and eps moved by ulps (fusion's particles at rest,
    pushed by rounding-sized pair forces) keeps its band's values, vertices and faces while
    they are provably what a fresh march would give (:func:`_rest_kept`): only its world
    vertices and normals are made again.

    Args:
        resolution: cells across a part's largest support extent (:func:`skin_arrays`).

    Attributes:
        marched: how many part meshes were marched (not kept) since construction.
        rested: how many were made from a kept band (:func:`_rest_kept`).
    """

    def __init__(self, resolution: int = DEFAULT_RESOLUTION):
        self.resolution = _check_resolution(resolution)
        self.marched = 0
        self.rested = 0
        self._rows: tuple = (None, None, {})  # (graph, prim_skel, part -> its rows)
        self._last: dict[int, tuple] = {}  # part -> (what its field read, its arrays)
        self._rest: dict[int, tuple] = {}  # part -> (the key it was marched at, RestBand)

    def arrays(self, layer: Layer, part=0) -> SkinArrays:
        """The part's skin now: :func:`skin_arrays`' arrays (fresh copies when kept)."""
        p = layer.part(part)
        key = self._key(layer, p)
        last = self._last.get(p.index)
        if key is not None and last is not None and _same_key(key, last[0]):
            return SkinArrays(*(a.copy() for a in last[1]))
        out = None
        rest = self._rest.get(p.index)
        if key is not None and rest is not None and _rest_alike(key, rest[0]):
            out = _rest_kept(layer, p, rest[1], self.resolution)
            self.rested += out is not None
        if out is None:
            self._rest.pop(p.index, None)
            keep = key is not None and self._may_rest(layer, p, key)
            out, band = _band_skin(layer, p, self.resolution, BLOCK, keep=keep)
            self.marched += 1
            if band is not None:
                self._rest[p.index] = (key, band)
        if key is None:
            self._last.pop(p.index, None)
        else:
            self._last[p.index] = (key, SkinArrays(*(a.copy() for a in out)))
        return out

    def _may_rest(self, layer: Layer, p, key: tuple) -> bool:
        """A fresh band of the part is worth keeping (:func:`_rest_kept` could use it):
        point primitives only, no deformation row, the rounding alone under the bound's
        share of the margin."""
        prims = key[2]
        return len(key[5]) == 0 and bool(np.all(prims[:, 0] == 0.0)) and \
            _rest_round(len(prims)) < 0.5 * _REST_MARGIN_SHARE * _INTERVAL_MARGIN_REL * \
            float(layer.c)

    def _key(self, layer: Layer, p) -> tuple | None:
        """What the part's narrow band reads (copies), or None if it cannot be kept."""
        if self._rows[0] is not layer.graph or self._rows[1] is not layer.prim_skel:
            self._rows = (layer.graph, layer.prim_skel, {})
        rows = self._rows[2].get(p.index)
        if rows is None:
            rows = self._rows[2][p.index] = _part_prims(layer, p)
        D = layer.deform
        mine = np.isin(D.rows[:, DEF_GROUP].astype(np.int64), p.groups)
        drows = D.rows[mine]
        if np.any(drows[:, DEF_KIND] != PartnerKind.OBSTACLE):
            return None
        obs = tuple(np.array(a, copy=True) for a in D.obstacles) if len(drows) else ()
        return (layer.graph, float(layer.c), layer.prims[rows], layer.eps[p.skeletons],
                layer.kern[p.skeletons], drows, *obs)


def _rest_alike(key: tuple, rest_key: tuple) -> bool:
    """A part's :meth:`MarchedSkins._key` now and at its kept band's march agree in all but
    the primitives and eps (which :func:`_rest_kept` bounds): the same graph, isovalue and
    kernels, no deformation row then or now."""
    return key[0] is rest_key[0] and key[1] == rest_key[1] and len(key[5]) == 0 \
        and len(rest_key[5]) == 0 and np.array_equal(key[4], rest_key[4])


def _same_key(a: tuple, b: tuple) -> bool:
    """Two :meth:`MarchedSkins._key` tuples are the same: the graph the same object, the
    rest equal bit for bit (arrays of one shape)."""
    if len(a) != len(b) or a[0] is not b[0] or a[1] != b[1]:
        return False
    return all(x.shape == y.shape and np.array_equal(x, y) for x, y in zip(a[2:], b[2:],
                                                                           strict=True))


# ---------------------------------------------------------------------------------------
# Tracked skin
# ---------------------------------------------------------------------------------------
def walk_scratch(P: int, g: int, cells: int) -> tuple:
    """The Newton walks' scratch (:func:`_walk_field`): a cache of the candidate lists of
    the culling cells the walks visit, for a layer of P primitives, g groups and ``cells``
    culling cells.

    Returns:
        (cand (K, P) int64, groups (K, g) int64, hoods (K, g) int64 the lists of K cached
        cells, counts (K, 3) int64 their lengths, mask (g,) int64 scratch, row (cells + 1,)
        int64 the row of each cell (the cell -1, outside the grid, first), made (cells + 1,)
        int64 the generation it was made in, state (2,) int64 the generation and the rows
        used): K = min(cells + 1, WALK_CACHE_ROWS).
    """
    K = min(cells + 1, WALK_CACHE_ROWS)
    return (np.empty((K, P), dtype=np.int64), np.empty((K, g), dtype=np.int64),
            np.empty((K, g), dtype=np.int64), np.empty((K, 3), dtype=np.int64),
            np.empty(g, dtype=np.int64), np.zeros(cells + 1, dtype=np.int64),
            np.full(cells + 1, -1, dtype=np.int64), np.zeros(2, dtype=np.int64))


@nb.njit(cache=True, **INLINED, error_model="numpy")
def _walk_reset(walk):
    """Forget every cached cell list of ``walk`` (:func:`walk_scratch`): a new generation.
    Before the walks of another sheet or layer state (the lists depend on both)."""
    state = walk[7]
    state[0] += 1
    state[1] = 0


@nb.njit(cache=True, **INLINED, error_model="numpy")
def _cell_lists(x, y, z, c, F, walk):
    """The row of ``walk`` (:func:`walk_scratch`) holding cell c's candidate lists, made at
    (x, y, z) in c if this generation has not made them: every primitive of the cell (with
    a slot in F), their groups and the neighbourhoods those reach
    (:func:`flesh.field.cell_candidates` with an unbounded pad,
    :func:`flesh.field.hood_candidates`). A list holding every primitive of the cell is
    valid at every point of it (each one the per-point evaluator does not cull there is in
    it; the others add exact zeros). A full cache starts a new generation."""
    cand, groups, hoods, counts, mask, row, made, state = walk
    if made[c + 1] == state[0]:
        return row[c + 1]
    k = state[1]
    if k == cand.shape[0]:
        _walk_reset(walk)
        k = 0
    state[1] = k + 1
    ck, gk = cand[k], groups[k]
    nc, ng, _ = cell_candidates(x, y, z, F.layer, F.slot, math.inf, ck, gk)
    nh = hood_candidates(F.adj, gk, ng, hoods[k], mask) if F.adj.shape[0] > 1 else 0
    counts[k, 0], counts[k, 1], counts[k, 2] = nc, ng, nh
    row[c + 1], made[c + 1] = k, state[0]
    return k


@nb.njit(cache=True, **INLINED, error_model="numpy")
def _walk_field(x, y, z, F, walk, lists):
    """The field at (x, y, z) from the candidate lists of its culling cell
    (:func:`_cell_lists`, cached in ``walk``): (f, gx, gy, gz, lists), the values of
    :func:`flesh.field.part_field_at`.

    ``lists``: (row of ``walk``, cell) of the last evaluation, handed from walk to walk
    (:func:`_project_compiled`): a point in the same cell reads the same row."""
    k, cell = lists
    c = point_cell(x, y, z, F.layer)
    if c != cell:
        k, cell = _cell_lists(x, y, z, c, F, walk), c
    cand, groups, hoods, counts = walk[0], walk[1], walk[2], walk[3]
    fv, gx, gy, gz = part_field_cand(x, y, z, F, cand[k], counts[k, 0], groups[k],
                                     counts[k, 1], hoods[k], counts[k, 2])
    return fv, gx, gy, gz, (k, cell)


@nb.njit(cache=True, **INLINED, error_model="numpy")
def _walk_start():
    """The ``lists`` of :func:`_walk_field` before a walk: marked as of no cell (-2), so its
    first evaluation looks its cell's lists up."""
    return np.int64(-1), np.int64(-2)


@nb.njit(cache=True, **INLINED, error_model="numpy")
def _newton(x, y, z, maxstep, tol, n_newton, F, walk, lists):
    """Damped Newton steps toward f = c from (x, y, z) (a worsening step is halved).

    The field comes from its culling cell's candidate lists (:func:`_walk_field`, cached
    in ``walk``; ``lists`` as the last walk left them): the values of
    :func:`flesh.field.part_field_at` without the grid walk, the culling tests and the
    groups and neighbourhoods that cannot contribute, at every step.

    Returns:
        (x, y, z, f - c, gx, gy, gz, converged, evaluations, path, lists): ``path`` (m) the
        forward steps' total length, so every point evaluated lies within it of the start.
    """
    c = F.c
    nev = 0
    path = 0.0
    fv = gx = gy = gz = 0.0
    xp, yp, zp = x, y, z
    sx = sy = sz = 0.0
    prev = math.inf
    for it in range(n_newton + 1):
        fv, gx, gy, gz, lists = _walk_field(x, y, z, F, walk, lists)
        nev += 1
        fv -= c
        gg = gx * gx + gy * gy + gz * gz
        if gg < _GRAD_TINY:
            break
        if abs(fv) < tol * math.sqrt(gg):
            return x, y, z, fv, gx, gy, gz, True, nev, path, lists
        if it == n_newton:
            break
        if abs(fv) >= prev:  # the last step made it worse (a crease): backtrack
            sx, sy, sz = 0.5 * sx, 0.5 * sy, 0.5 * sz
            x, y, z = xp - sx, yp - sy, zp - sz
            continue
        prev = abs(fv)
        xp, yp, zp = x, y, z
        s = fv / gg
        sx, sy, sz = s * gx, s * gy, s * gz
        ln = math.sqrt(sx * sx + sy * sy + sz * sz)
        if ln > maxstep:
            k = maxstep / ln
            sx, sy, sz = sx * k, sy * k, sz * k
            ln = maxstep
        path += ln
        x, y, z = x - sx, y - sy, z - sz
    return x, y, z, fv, gx, gy, gz, False, nev, path, lists


@nb.njit(cache=True, **INLINED, error_model="numpy")
def _bracket_bisect(x, y, z, fv, dx, dy, dz, half, F, walk):
    """Search f = c along +-(dx, dy, dz) up to ``half`` (+ side first), then bisect; the
    field from candidate lists as in :func:`_newton`, read at one place in the loop (one
    inlined copy of the evaluator).

    Returns:
        (t, found, evaluations): the point is ``(x, y, z) + t d``.
    """
    c = F.c
    nev = 0
    t_in = t_out = 0.0
    lists = _walk_start()
    side = 0  # 0, 1: searching the + then the - side; 2: bisecting
    j = 1
    halvings = 0
    f_prev = fv
    t_prev = 0.0
    while True:
        if side < 2:
            t = (1.0 if side == 0 else -1.0) * half * j / _TRACK_BRACKET_SAMPLES
        else:
            t = 0.5 * (t_in + t_out)
        f, _, _, _, lists = _walk_field(x + t * dx, y + t * dy, z + t * dz, F, walk, lists)
        nev += 1
        if side == 2:
            if f >= c:
                t_in = t
            else:
                t_out = t
            halvings += 1
            if halvings == _TRACK_BISECTIONS:
                return 0.5 * (t_in + t_out), True, nev
            continue
        fj = f - c
        if (fj >= 0.0) != (f_prev >= 0.0):
            t_in, t_out = (t, t_prev) if fj >= 0.0 else (t_prev, t)
            side = 2
            continue
        f_prev = fj
        t_prev = t
        j += 1
        if j > _TRACK_BRACKET_SAMPLES:  # this side holds no crossing: the other one
            side += 1
            if side == 2:
                return 0.0, False, nev
            j = 1
            f_prev = fv
            t_prev = 0.0


@nb.njit(cache=True, **NOT_INLINED, error_model="numpy")
def _toward_skeleton(x, y, z, L, s):
    """The direction from (x, y, z) to the nearest primitive of skeleton s (minus the unit
    gradient of its distance, the first nearest on a tie) and how far along it the
    skeleton's kernel peaks (``r = sd + e - eps = 0``, m, >= 0): (dx, dy, dz, length).

    The second bracket of a vertex whose Newton walk and normal bracket both failed (one
    carried or relaxed out of every support, where f = 0 and grad f = 0): toward its own
    skeleton the part's field rises to at least that skeleton's peak F(0) > c, so the
    search crosses f = c. (0, 0, 0, 0) if s has no primitive in L."""
    best = math.inf
    dx = dy = dz = 0.0
    for p in range(L.prims.shape[0]):
        if L.prim_skel[p] != s:
            continue
        sd, gx, gy, gz = _prim_sdf_call(L.prims[p], x, y, z)
        if sd < best:
            best, dx, dy, dz = sd, -gx, -gy, -gz
    if best == math.inf:
        return 0.0, 0.0, 0.0, 0.0
    return dx, dy, dz, max(best + L.kern[s, 2] - L.eps[s], 0.0)


@nb.njit(cache=True, **NOT_INLINED, error_model="numpy")
def _skeleton_search(x, y, z, fv, s, F):
    """The bracket search and bisection of :func:`_bracket_bisect` along the direction to
    skeleton s (:func:`_toward_skeleton`), with the field of :func:`part_field_call`: for a
    vertex whose Newton walk and normal bracket both failed (:func:`_rescue_lost`).

    Returns:
        (x, y, z, evaluations): the point found (the start where it crossed nothing).
    """
    dx, dy, dz, half = _toward_skeleton(x, y, z, F.layer, s)
    if not half > 0.0:
        return x, y, z, 0
    c = F.c
    nev = 0
    t_in = t_out = 0.0
    found = False
    for sgn in (1.0, -1.0):
        f_prev, t_prev = fv, 0.0
        for j in range(1, _TRACK_BRACKET_SAMPLES + 1):
            t = sgn * half * j / _TRACK_BRACKET_SAMPLES
            fj = part_field_call(x + t * dx, y + t * dy, z + t * dz, F)[0] - c
            nev += 1
            if (fj >= 0.0) != (f_prev >= 0.0):
                t_in, t_out = (t, t_prev) if fj >= 0.0 else (t_prev, t)
                found = True
                break
            f_prev, t_prev = fj, t
        if found:
            break
    if not found:
        return x, y, z, nev
    for _ in range(_TRACK_BISECTIONS):
        t = 0.5 * (t_in + t_out)
        nev += 1
        if part_field_call(x + t * dx, y + t * dy, z + t * dz, F)[0] >= c:
            t_in = t
        else:
            t_out = t
    t = 0.5 * (t_in + t_out)
    return x + t * dx, y + t * dy, z + t * dz, nev


@nb.njit(cache=True, _nrt=False, error_model="numpy")
def _project_compiled(idx, start, tol, n_newton, F, walk, out_x, out_n, out_res, out_nev,
                      out_path):
    """Project carried vertices onto f = c (section 2.2), the deformed field included.

    Per vertex: damped Newton (:func:`_newton`) from where its carry put it; if that
    fails, a bracket search along the carried rest normal and bisection
    (:func:`_bracket_bisect`); where that finds no crossing too, the caller searches
    toward the vertex's own skeleton (:func:`_rescue_lost`). The walks read the candidate
    lists of the culling cell they are in, made once per call and cell
    (:func:`_cell_lists`; the field values are those of the per-point evaluator). No
    allocation in the loop (``_nrt=False``).

    Args:
        idx: (m,) int64 the vertices to project (one sheet's).
        start: (x0 (V, 3) carried positions, m; n0 (V, 3) carried unit normals; maxstep
            (V,) Newton step bound, m; bracket (V,) half-length of the fallback search, m;
            skel (V,) int64 each vertex's bound skeleton).
        tol: stop distance |f - c| / |grad f|, m. n_newton: Newton iterations.
        F: the sheet's :class:`~flesh.layout.PartField`.
        walk: the Newton walks' scratch (:func:`walk_scratch`), its cache forgotten here
            (the lists are the sheet's).
        out_x, out_n: (V, 3) projected positions (m), outward unit normals; rows ``idx``.
        out_res: (V,) final |f - c| / |grad f|, m (inf where grad f = 0 and f != c).
        out_nev: (V,) int64 field evaluations. out_path: (V,) the Newton walk's length
            (:func:`_newton`), m; inf where it failed and the bracket found the surface, -1
            where that failed too.
    """
    c = F.c
    x0, n0, vmaxstep, bracket, skel = start
    _walk_reset(walk)
    lists = _walk_start()  # handed from walk to walk
    for i in range(idx.shape[0]):
        v = idx[i]
        x, y, z, fv, gx, gy, gz, ok, nev, out_path[v], lists = _newton(
            x0[v, 0], x0[v, 1], x0[v, 2], vmaxstep[v], tol, n_newton, F, walk, lists)
        if not ok:
            lists = _walk_start()
            dx, dy, dz = n0[v, 0], n0[v, 1], n0[v, 2]
            t, found, n2 = _bracket_bisect(x, y, z, fv, dx, dy, dz, bracket[v], F, walk)
            out_path[v] = math.inf if found else -1.0
            x, y, z = x + t * dx, y + t * dy, z + t * dz
            fv, gx, gy, gz = part_field_call(x, y, z, F)
            fv -= c
            nev += n2 + 1
        out_nev[v] = nev
        _write_vertex(v, x, y, z, fv, gx, gy, gz, out_x, out_n, out_res)


@nb.njit(cache=True, **INLINED, error_model="numpy")
def _write_vertex(v, x, y, z, fv, gx, gy, gz, out_x, out_n, out_res):
    """A projected vertex's position, outward unit normal and residual ``|f - c| / |grad f|``
    (f - c = fv; inf where grad f = 0 and f != c) into row v."""
    gn = math.sqrt(gx * gx + gy * gy + gz * gz)
    out_x[v, 0], out_x[v, 1], out_x[v, 2] = x, y, z
    if gn > 0.0:
        out_n[v, 0], out_n[v, 1], out_n[v, 2] = -gx / gn, -gy / gn, -gz / gn
        out_res[v] = abs(fv) / gn
    else:
        out_n[v, 0] = out_n[v, 1] = out_n[v, 2] = 0.0
        out_res[v] = math.inf if fv != 0.0 else 0.0


@nb.njit(cache=True, _nrt=False, error_model="numpy")
def _rescue_lost(idx, skel, F, out_x, out_n, out_res, out_nev):
    """The vertices ``idx`` whose Newton walk and normal bracket both failed
    (:func:`_project_compiled`, ``out_path`` -1), searched toward their own skeleton
    (:func:`_skeleton_search`) from where they stopped; rows of the outputs updated. A
    kernel of its own: a second search inside the projection's loop made its Newton path
    about 3x slower (measured)."""
    c = F.c
    for i in range(idx.shape[0]):
        v = idx[i]
        x, y, z = out_x[v, 0], out_x[v, 1], out_x[v, 2]
        fv = part_field_call(x, y, z, F)[0] - c
        x, y, z, n2 = _skeleton_search(x, y, z, fv, skel[v], F)
        fv, gx, gy, gz = part_field_call(x, y, z, F)
        out_nev[v] += n2 + 2
        _write_vertex(v, x, y, z, fv - c, gx, gy, gz, out_x, out_n, out_res)


@nb.njit(cache=True, _nrt=False, error_model="numpy")
def _project_sheets(idx, at, sheets, start, tol, n_newton, F, walk, lost, out_x, out_n,
                    out_res, out_nev, out_path):
    """Every sheet's vertices projected in one call (:func:`_project_compiled` each, then
    :func:`_rescue_lost` for those its walk and bracket lost, their ``out_path`` set to inf):
    a call per sheet from Python cost ~14 us of dispatch and bookkeeping (9 sheets, up to
    four projections a frame on the character).

    Args:
        idx: (m,) int64 the vertices, sheet k's at ``idx[at[k]:at[k + 1]]``; at: (S + 1,).
        sheets: ((S, n) int64 skeleton slots, (S, n_groups) int64 group slots, (S, g, g)
            adjacencies): each sheet's ``slot``, ``gslot`` and ``adj`` of its
            :class:`~flesh.layout.PartField` (:func:`sheet_bundle`).
        start, tol, n_newton, walk, out_*: as :func:`_project_compiled`.
        F: the part's :class:`~flesh.layout.PartField` (its slots replaced per sheet).
        lost: (V,) int64 scratch.
    """
    slots, gslots, adjs = sheets
    for k in range(at.shape[0] - 1):
        if at[k + 1] == at[k]:
            continue
        Fs = PartField(F.layer, slots[k], gslots[k], F.deform, F.c, adjs[k], F.vals,
                       F.grads, F.touched)
        part = idx[at[k]:at[k + 1]]
        _project_compiled(part, start, tol, n_newton, Fs, walk, out_x, out_n, out_res,
                          out_nev, out_path)
        m = 0
        for i in range(part.shape[0]):  # out of every support: toward the skeleton
            if out_path[part[i]] == -1.0:
                lost[m] = part[i]
                m += 1
        if m:
            _rescue_lost(lost[:m], start[4], Fs, out_x, out_n, out_res, out_nev)
            for i in range(m):
                out_path[lost[i]] = math.inf


def carry_sets(frames: np.ndarray, weights: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The sets of frames the vertices' carries ride (the frames of non-zero weight):
    ((V,) int64 set of each vertex, (C, K) int64 the sets' frames, -1 padded), so that
    :func:`_rigid_carry` finds each set's body once, not each vertex's (a skin rides a few
    tens of sets).

    Args:
        frames: (V, K) int64 the frames of each vertex's blend; weights: (V, K) theirs."""
    key = np.where(np.asarray(weights) > 0.0, np.asarray(frames, dtype=np.int64), -1)
    if not len(key):
        return np.zeros(0, dtype=np.int64), np.full((1, key.shape[1]), -1, dtype=np.int64)
    sets, vset = np.unique(key, axis=0, return_inverse=True)
    return np.ascontiguousarray(vset.reshape(-1), dtype=np.int64), np.ascontiguousarray(sets)


def _alike(rows: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Rows equal bit for bit, grouped: ((B,) int64 first row of each group, (R,) int64 group
    of each row). A dictionary over the rows' bytes: a frame's motion is a dozen numbers and
    a scene has tens of frames, where ``np.unique(axis=0)`` sorts (about 0.13 ms a call)."""
    seen: dict[bytes, int] = {}
    group = np.empty(len(rows), dtype=np.int64)
    first = []
    for r, row in enumerate(np.ascontiguousarray(rows)):
        g = seen.setdefault(row.tobytes(), len(seen))
        if g == len(first):
            first.append(r)
        group[r] = g
    return np.array(first, dtype=np.int64), group


@nb.njit(cache=True, error_model="numpy", _nrt=True)
def _rigid_carry(prev, tol, vset, sets, body, prim_frame, prims_prev, prims_now, prim_skel, kern,
                 eps_prev, eps_now, rot, trans, boxes, out):
    """The vertices whose projection is their last one carried by their frame's motion.

    A vertex carried by one rigid motion (its frames, all moved alike: a body), whose last
    projection evaluated the field only within ``rad`` (its walk's length plus ``tol``) of
    where it started, lands where that
    projection did, moved with the body, if the field there moved rigidly with it: no
    primitive of another body reaches that ball (then, or now about the moved start; its
    support capsule as the culling grid bounds it), the body's own skeletons kept their eps,
    and no deformation box meets it. The carried start is then the old one moved, each field
    value the old one at the old point, and Newton repeats its walk (up to rounding).

    Args:
        prev: the last projection, (s_prev (V, 3) where it started, m; path (V,) its Newton
            walk's length, m (inf: unknown); x_prev, n_prev (V, 3) its positions (m) and unit
            normals; res (V,) its residuals, m).
        tol: the projection's tolerance, m: rounding's allowance about a walk.
        vset: (V,) int64 row of ``sets`` holding the frames each vertex's carry blends;
            sets: (C, K) int64 those frames, -1 padded (:func:`carry_sets`).
        body: (F,) int64 the body of each frame (frames that moved alike share one).
        prim_frame: (P,) int64 frame of each primitive; prims_prev, prims_now: (P,
            PRIM_WIDTH) world primitives then and now; prim_skel, kern: the layer's.
        eps_prev, eps_now: (n,) eps then and now, m.
        rot, trans: (B, 3, 3), (B, 3) each body's motion since then, ``x -> rot x + trans``.
        boxes: (K, 6) deformation boxes ``[lo, hi]`` then and now, m.
        out: (x (V, 3), n (V, 3), res (V,), nev (V,) int64, path (V,), body (V,) int64,
            start (V, 3)): rows of the carried vertices (``body`` >= 0) written with their
            carried position, normal, last residual, no evaluation, last walk and start
            (``s_prev`` moved, m: the start the frames' blend gives, up to rounding, every
            frame of the vertex having moved alike, so a carried vertex's blend need not be
            computed); ``body`` (the row of ``rot`` each vertex was carried with, -1 where
            it was not) written for every vertex.

    Returns:
        The number of vertices carried.
    """
    s_prev, path_prev, x_prev, n_prev, res_prev = prev
    out_x, out_n, out_res, out_nev, out_path, out_body, out_s = out
    rad = path_prev + tol  # every point the last walk evaluated (+ rounding)
    vbody = _carry_bodies(vset, sets, body, prim_frame, prim_skel, eps_prev, eps_now, rad,
                          rot.shape[0])
    if vbody.shape[0] == 0 or vbody.max() < 0:  # no vertex on one body that kept its eps
        out_body[:] = -1
        return 0
    none = np.zeros(prims_prev.shape[0])  # no margin: the supports as they are
    _, _, _, cap0 = _support_bounds(prims_prev, prim_skel, kern, eps_prev, none)
    _, _, _, cap1 = _support_bounds(prims_now, prim_skel, kern, eps_now, none)
    still = _identities(rot, trans)
    if rot.shape[0] > 1:
        vbox = _body_boxes(s_prev, rad, vbody, rot, trans, still)
        plist, pstart = _foreign_prims(vbox, cap0, cap1, body, prim_frame)
    else:  # one body: every primitive is on it, none is another body's
        plist, pstart = np.empty(0, dtype=np.int64), np.zeros(2, dtype=np.int64)
    rad0, rad1 = np.empty(cap0.shape[0]), np.empty(cap0.shape[0])  # capsule radii, m
    for p in range(cap0.shape[0]):
        rad0[p], rad1[p] = math.sqrt(cap0[p, CULL_R2]), math.sqrt(cap1[p, CULL_R2])
    count = 0
    for v in range(x_prev.shape[0]):
        out_body[v] = -1
        f = vbody[v]
        if f < 0:
            continue
        px, py, pz = s_prev[v, 0], s_prev[v, 1], s_prev[v, 2]
        qx, qy, qz = (px, py, pz) if still[f] else _moved(rot[f], trans[f], px, py, pz)
        if not (_clear_of(px, py, pz, qx, qy, qz, rad[v], cap0, cap1, rad0, rad1, plist,
                          pstart[f], pstart[f + 1])
                and _clear_of_boxes(px, py, pz, qx, qy, qz, rad[v], boxes, still[f])):
            continue
        out_body[v] = f
        out_res[v], out_nev[v], out_path[v] = res_prev[v], 0, path_prev[v]
        count += 1
        out_s[v, 0], out_s[v, 1], out_s[v, 2] = qx, qy, qz
        _carry_into(v, rot[f], trans[f], still[f], x_prev, n_prev, out_x, out_n)
    return count


@nb.njit(cache=True, **INLINED_NRT, error_model="numpy")
def _identities(rot, trans):
    """Which motions ``x -> rot x + trans`` (B, 3, 3), (B, 3) are exactly the identity
    (a still body: its carry is a copy), (B,) bool."""
    out = np.empty(rot.shape[0], dtype=np.bool_)
    for b in range(rot.shape[0]):
        same = trans[b, 0] == 0.0 and trans[b, 1] == 0.0 and trans[b, 2] == 0.0
        for i in range(3):
            for j in range(3):
                same = same and rot[b, i, j] == (1.0 if i == j else 0.0)
        out[b] = same
    return out


@nb.njit(cache=True, **INLINED, error_model="numpy")
def _carry_into(v, M, t, still, x_prev, n_prev, out_x, out_n):
    """Row v of ``out_x``, ``out_n``: the last position moved with ``x -> M x + t`` and
    the last normal rotated; copied where the motion is the identity (``still``: the same
    values up to the sign of a zero)."""
    if still:
        out_x[v, 0], out_x[v, 1], out_x[v, 2] = x_prev[v, 0], x_prev[v, 1], x_prev[v, 2]
        out_n[v, 0], out_n[v, 1], out_n[v, 2] = n_prev[v, 0], n_prev[v, 1], n_prev[v, 2]
        return
    out_x[v, 0], out_x[v, 1], out_x[v, 2] = _moved(M, t, x_prev[v, 0], x_prev[v, 1],
                                                   x_prev[v, 2])
    out_n[v, 0], out_n[v, 1], out_n[v, 2] = _rotated(M, n_prev[v, 0], n_prev[v, 1],
                                                     n_prev[v, 2])


@nb.njit(cache=True, **INLINED_NRT, error_model="numpy")
def _carry_bodies(vset, sets, body, prim_frame, prim_skel, eps_prev, eps_now, rad, nbody):
    """The body each vertex's carry rides on alone (:func:`_rigid_carry`), (V,) int64; -1
    where its frames are on several bodies, its walk is unknown (``rad`` inf) or its body's
    own skeletons changed eps."""
    fok = np.ones(nbody, dtype=np.bool_)  # bodies whose own skeletons kept their eps
    for p in range(prim_frame.shape[0]):
        if eps_prev[prim_skel[p]] != eps_now[prim_skel[p]]:
            fok[body[prim_frame[p]]] = False
    set_body = np.empty(sets.shape[0], dtype=np.int64)
    for c in range(sets.shape[0]):  # once per set of frames, not per vertex (a few tens)
        f = -1
        for k in range(sets.shape[1]):  # the one body all of its frames are on
            if sets[c, k] >= 0:
                b = body[sets[c, k]]
                f = b if f == -1 or f == b else -2
        set_body[c] = f if f >= 0 and fok[f] else -1
    vbody = np.empty(vset.shape[0], dtype=np.int64)
    for v in range(vset.shape[0]):
        vbody[v] = set_body[vset[v]] if rad[v] < math.inf else -1
    return vbody


@nb.njit(cache=True, **INLINED_NRT, error_model="numpy")
def _body_boxes(s_prev, rad, vbody, rot, trans, still):
    """Per body, the box ``[lo, hi]`` (B, 6) holding the balls of radius ``rad`` about its
    vertices' last starts and about those moved with it (empty: lo > hi; ``still``: (B,)
    bool the bodies that did not move, :func:`_identities`)."""
    box = np.empty((rot.shape[0], 6))
    for b in range(rot.shape[0]):
        for a in range(3):
            box[b, a], box[b, 3 + a] = math.inf, -math.inf
    for v in range(s_prev.shape[0]):
        f = vbody[v]
        if f < 0:
            continue
        r = rad[v]
        q = (s_prev[v, 0], s_prev[v, 1], s_prev[v, 2]) if still[f] else \
            _moved(rot[f], trans[f], s_prev[v, 0], s_prev[v, 1], s_prev[v, 2])
        for a in range(3):
            box[f, a] = min(box[f, a], s_prev[v, a] - r, q[a] - r)
            box[f, 3 + a] = max(box[f, 3 + a], s_prev[v, a] + r, q[a] + r)
    return box


@nb.njit(cache=True, **INLINED_NRT, error_model="numpy")
def _foreign_prims(vbox, cap0, cap1, body, prim_frame):
    """Per body b, the primitives of other bodies whose support capsule (then or now) meets
    b's box (:func:`_body_boxes`): ``plist[pstart[b]:pstart[b + 1]]``, increasing. The
    others reach no vertex ball of b: :func:`_clear_of` need not test them."""
    B, P = vbox.shape[0], prim_frame.shape[0]
    plist = np.empty(B * P, dtype=np.int64)
    pstart = np.zeros(B + 1, dtype=np.int64)
    n = 0
    for b in range(B):
        for p in range(P):
            if body[prim_frame[p]] != b and (_capsule_meets_box(cap0[p], vbox[b])
                                             or _capsule_meets_box(cap1[p], vbox[b])):
                plist[n] = p
                n += 1
        pstart[b + 1] = n
    return plist, pstart


@nb.njit(cache=True, **INLINED, error_model="numpy")
def _capsule_meets_box(cap, box):
    """False only if the capsule ``cap`` (CULL_* columns) lies wholly outside ``box``
    ``[lo, hi]``: its axis' bounding box grown by its radius (and a rounding slack) misses
    the box."""
    r = math.sqrt(cap[CULL_R2]) * (1.0 + 1e-9) + 1e-12
    for a in range(3):
        lo = min(cap[CULL_A + a], cap[CULL_A + a] + cap[CULL_AB + a]) - r
        hi = max(cap[CULL_A + a], cap[CULL_A + a] + cap[CULL_AB + a]) + r
        if hi < box[a] or lo > box[3 + a]:
            return False
    return True


@nb.njit(cache=True, **INLINED, error_model="numpy")
def _clear_of(px, py, pz, qx, qy, qz, r, cap0, cap1, rad0, rad1, plist, t0, t1):
    """True if no support capsule ``plist[t0:t1]`` reaches the ball of radius r about P
    (then, ``cap0``, radii ``rad0``) or about Q (now, ``cap1``, ``rad1``)."""
    for t in range(t0, t1):
        p = plist[t]
        lim0 = rad0[p] + r
        lim1 = rad1[p] + r
        if (_dist2_to_axis(px, py, pz, cap0[p]) < lim0 * lim0
                or _dist2_to_axis(qx, qy, qz, cap1[p]) < lim1 * lim1):
            return False
    return True


@nb.njit(cache=True, **INLINED, error_model="numpy")
def _clear_of_boxes(px, py, pz, qx, qy, qz, r, boxes, same):
    """True if no box of ``boxes`` (K, 6) comes within r of P or of Q (``same``: Q is P)."""
    for k in range(boxes.shape[0]):
        if _box_dist2(px, py, pz, boxes[k]) <= r * r or (
                not same and _box_dist2(qx, qy, qz, boxes[k]) <= r * r):
            return False
    return True


@nb.njit(cache=True, **INLINED, error_model="numpy")
def _rotated(M, px, py, pz):
    """``M p`` for a (3, 3) M."""
    return (M[0, 0] * px + M[0, 1] * py + M[0, 2] * pz,
            M[1, 0] * px + M[1, 1] * py + M[1, 2] * pz,
            M[2, 0] * px + M[2, 1] * py + M[2, 2] * pz)


@nb.njit(cache=True, **INLINED, error_model="numpy")
def _moved(M, t, px, py, pz):
    """``M p + t`` for a (3, 3) M and (3,) t."""
    x, y, z = _rotated(M, px, py, pz)
    return x + t[0], y + t[1], z + t[2]


@nb.njit(cache=True, **INLINED, error_model="numpy")
def _box_dist2(px, py, pz, box):
    """Squared distance from P to the box ``[lo, hi]`` (0 inside), m^2."""
    dx = max(box[0] - px, 0.0, px - box[3])
    dy = max(box[1] - py, 0.0, py - box[4])
    dz = max(box[2] - pz, 0.0, pz - box[5])
    return dx * dx + dy * dy + dz * dz


@nb.njit(cache=True, _nrt=False, error_model="numpy")
def _distance_into(points, F, out):
    """First-order distance ``|f - c| / |grad f|`` of points from a part's (deformed)
    isosurface, m; inf where grad f = 0."""
    for m in range(points.shape[0]):
        fv, gx, gy, gz = part_field_call(points[m, 0], points[m, 1], points[m, 2], F)
        gn = math.sqrt(gx * gx + gy * gy + gz * gz)
        d = abs(fv - F.c)
        out[m] = d / gn if gn > 0.0 else (0.0 if d == 0.0 else math.inf)


def sheet_bundle(layer: Layer, part: int, drop: np.ndarray | None = None,
                 cut: np.ndarray | None = None):
    """The :class:`~flesh.layout.PartField` of a part, or of one of its sheets: the part's
    field without the groups ``drop`` (g,) bool (:mod:`flesh.sheets`), their sums and their
    contact deformations left out, and without the neighbourhoods ``cut`` (g,) bool
    (:func:`flesh.sheets.cut_neighbourhoods`)."""
    F = layer.part_bundle(part)
    if cut is not None and np.any(cut):
        F = F._replace(adj=sheets_mod.sheet_adjacency(F.adj, cut))
    if drop is None or not np.any(drop):
        return F
    slot, gslot = F.slot.copy(), F.gslot.copy()
    gone = layer.parts[part].groups[np.asarray(drop, dtype=bool)]
    gslot[gone] = -1
    slot[np.isin(layer.skel_group, gone)] = -1
    return F._replace(slot=slot, gslot=gslot)


def surface_distance(layer: Layer, part: int, points: np.ndarray,
                     drop: np.ndarray | None = None,
                     cut: np.ndarray | None = None) -> np.ndarray:
    """``|f - c| / |grad f|`` of a part at world points (M, 3), m (deformations included).
    ``drop`` (g,) bool (and ``cut``): of a sheet's field instead (:func:`sheet_bundle`)."""
    out = np.empty(len(points))
    _distance_into(np.ascontiguousarray(points, dtype=float),
                   sheet_bundle(layer, part, drop, cut), out)
    return out


TRACK_BLEND_FRAMES = 4  # frames a vertex's carry blends at most (a junction of 3 groups + 1)


def _blend_weights(layer: Layer, part: int, v: np.ndarray, skeleton: np.ndarray,
                   sheet: np.ndarray, drops: np.ndarray):
    """Carry weights of rest vertices over frames: each skeleton that blends with the
    vertex's own (same group or a neighbour, and kept by its sheet) weighs its field
    contribution at the vertex; weights of one frame add up.

    Returns:
        ((V, K) int64 frames, (V, K) weights summing to 1), K = ``TRACK_BLEND_FRAMES``.
    """
    p = layer.parts[part]
    sk = p.skeletons
    vals, _ = layer.skeleton_fields(v, sk)
    local = np.full(layer.graph.n_groups, -1, dtype=np.int64)
    local[p.groups] = np.arange(len(p.groups))
    sg = local[layer.skel_group[sk]]  # (S,) part-local group of each skeleton
    vg = local[layer.skel_group[skeleton]]
    ok = (p.closed_adjacency[vg][:, sg] > 0) & ~drops[sheet][:, sg]
    w = np.where(ok, np.maximum(vals, 0.0), 0.0)
    own = np.searchsorted(sk, skeleton)  # sk is sorted
    rows = np.arange(len(v))
    w[rows, own] = np.maximum(w[rows, own], 1e-12)  # the bound skeleton always counts
    frames = np.array([layer.skeletons[i].frame for i in sk], dtype=np.int64)
    uf, col = np.unique(frames, return_inverse=True)
    W = np.zeros((len(v), len(uf)))
    for j in range(len(sk)):
        W[:, col[j]] += w[:, j]
    K = min(TRACK_BLEND_FRAMES, len(uf))
    top = np.argsort(-W, axis=1)[:, :K]
    wt = np.take_along_axis(W, top, axis=1)
    return np.ascontiguousarray(uf[top]), wt / wt.sum(axis=1, keepdims=True)


def _rest_sheets(layer: Layer, part: int, resolution: int, mesh: SkinArrays):
    """The rest mesh rebuilt as separate sheets (:mod:`flesh.sheets`) where the plain mesh
    joins groups that do not blend, else None."""
    if not len(mesh.faces) or len(layer.parts[part].groups) < 2:
        return None
    conflict = sheets_mod.conflicts(layer, part, mesh.vertices, mesh.faces)
    if not conflict.any():
        return None
    origin, h, nb_ = _grid(layer, part, resolution, BLOCK)
    return sheets_mod.separate(layer, part, origin, h, nb_ * BLOCK + 1, conflict)


def _rest_mesh(layer: Layer, part: int, resolution: int, refine: float):
    """A part's default rest mesh: marching cubes at ``resolution``, rebuilt as separate
    sheets where it joins groups that do not blend, chords split to ``refine`` thicknesses:
    a :class:`flesh.sheets.Sheets`, or ``(vertices, faces)`` when neither applies.
    Marching-cubes vertices lie on grid edges, off the surface; the sheets' are projected
    onto it, so a rigidly carried vertex costs one field evaluation, not 3."""
    mesh = skin_arrays(layer, part, resolution)
    sheets = _rest_sheets(layer, part, resolution, mesh)
    if refine and len(mesh.faces):  # chords too long for the curvature: split them
        if sheets is None:
            sheets = sheets_mod.single(layer, part, mesh.vertices, mesh.faces)
        sheets = sheets_mod.refine(layer, part, sheets, refine)
    return (mesh.vertices, mesh.faces) if sheets is None else sheets


class SkinArrays(NamedTuple):
    """A skin's arrays as one frame's outputs read them (the attributes a
    ``trimesh.Trimesh`` has), without building one: that costs ~2 ms a frame for the
    character's 12k vertices (trimesh hashes the arrays it is given) and leaves a reference
    cycle for the garbage collector. Tracked skins (:meth:`TrackedSkin.arrays`) and
    marching cubes (:func:`skin_arrays`) both hand frames on so; :meth:`TrackedSkin.mesh`
    and :func:`as_trimesh` give the ``Trimesh``."""

    vertices: np.ndarray  # (V, 3) world frame, m
    faces: np.ndarray  # (F, 3) int64, outward winding
    vertex_normals: np.ndarray  # (V, 3) unit outward normals


class TrackedSkin:
    """A fixed-topology skin that follows the layer (sections 2.2 and 4.1).

    At construction (rest pose) each vertex is bound to its *territory*, the skeleton whose
    contribution dominates there (section 4.1), by its position and outward normal in that
    skeleton's frame. :meth:`update` carries each vertex rigidly with its frame (the layer
    "immediately follows the motion of the base structure", section 2.2), then projects it
    onto the current isosurface ``f = c`` by Newton steps ``x <- x - (f - c) grad f / |grad
    f|^2`` (each at most ``TRACK_MAX_STEP_REL`` e long), falling back to a bracketed bisection
    along the carried normal when Newton fails. Where edges then stretch past
    ``relax_from`` times their rest length (the fillet a blend puts in a bent elbow), the
    vertices near them are relaxed toward their rest lengths within the surface and projected
    again (:mod:`flesh.relax`, as implicit skinning does). Faces and vertex order never change.

    A compiled kernel (:func:`_project_compiled`) serves every part (blended groups and
    sheets included) on the deformed field (section 3, :func:`flesh.field.part_field_at`);
    its NumPy oracle is ``tests/oracles.py``. Marching-cubes vertices (the default mesh) are
    projected onto the rest surface before binding, so a rigidly carried vertex costs one
    field evaluation (``evaluations``: per vertex in the last update), and none where its
    frames and the field about its last projection moved as one rigid body since the last
    update (:func:`_rigid_carry`, ``carry_rigid``): its last result is carried instead.

    Args:
        layer: the implicit layer, posed at rest.
        part: part index or name.
        vertices: (V, 3) world rest vertices (m); default the narrow-band skin at
            ``resolution``.
        faces: (T, 3) int64 triangles, with ``vertices``.
        resolution: marching-cubes resolution when no mesh is given.
        project_rest: project given vertices onto the rest surface before binding.
        sheets: a rest mesh of separate sheets (:class:`flesh.sheets.Sheets`, vertices on
            their own sheet's surface, each bound within its sheet's groups) used instead of
            ``vertices``/``faces`` (an artist mesh bound per sheet, :mod:`flesh.artist`).
        warm_start: after each update, rebind every vertex to its skeleton frame at its
            projected position, so the next frame starts from the last surface point (fewer
            Newton steps for small pose changes; the mesh then depends on the pose history).
            Default False: every frame starts from the rest binding (stateless).
        refine: split the default rest mesh's edges whose midpoints lie more than this many
            thicknesses off the surface (:func:`flesh.sheets.refine`); 0: keep marching
            cubes' edges.
        relax_from: after each projection, relax the vertices near edges longer than this
            many times their rest length toward their rest lengths, within the surface
            (:mod:`flesh.relax`); 0: no relaxation.

    Attributes:
        faces: (T, 3) int64, fixed.
        vertices: (V, 3) current world vertices, m.
        normals: (V, 3) current outward unit normals ``-grad f / |grad f|``.
        residual: max over vertices of ``|f - c| / |grad f|`` after the last update, m.
        residuals: (V,) the per-vertex values.
        skeleton: (V,) int64 bound skeleton of each vertex.
        carry_rigid: carry a vertex with its frames instead of projecting it where they and
            the field about its last projection moved as one rigid body
            (:func:`_rigid_carry`: the same result up to rounding); False projects every
            vertex every update.
        carried: (V,) bool the vertices the last update carried so.
    """

    def __init__(self, layer: Layer, part=0, vertices=None, faces=None,
                 resolution: int = DEFAULT_RESOLUTION, project_rest: bool = True,
                 warm_start: bool = False, refine: float = sheets_mod.REFINE,
                 sheets: sheets_mod.Sheets | None = None, relax_from: float = RELAX_FROM):
        self.part = layer.part(part).index
        self.relax_from = float(relax_from)
        self._neighbours = None  # (flesh.relax.neighbours) once the rest lengths are known
        self._weights = None  # their flesh.relax.weights
        self._upper = None  # and flesh.relax.upper
        self.warm_start = bool(warm_start)
        p = layer.parts[self.part]
        if sheets is not None:
            vertices, faces = sheets.vertices, sheets.faces
        elif vertices is None:  # built once per scene and code, then read from disk
            built = rest_cache.cached_rest_mesh(
                layer, self.part, resolution, refine,
                lambda: _rest_mesh(layer, self.part, resolution, refine))
            if isinstance(built, sheets_mod.Sheets):  # groups that do not blend touch
                sheets = built
                vertices, faces = sheets.vertices, sheets.faces
            else:
                vertices, faces = built
        elif faces is None:
            raise SpecError("TrackedSkin: faces (T, 3) must be given with vertices")
        v = np.array(vertices, dtype=float)
        f = np.array(faces, dtype=np.int64)
        if v.ndim != 2 or v.shape[1] != 3 or not np.all(np.isfinite(v)):
            raise SpecError(f"TrackedSkin: vertices must be finite (V, 3), got shape {v.shape}")
        if f.ndim != 2 or f.shape[1] != 3 or (f.size and (f.min() < 0 or f.max() >= len(v))):
            raise SpecError(f"TrackedSkin: faces must be (T, 3) indices in [0, {len(v)}), got "
                            f"shape {f.shape}")
        self.faces = f
        self.faces.setflags(write=False)
        if sheets is not None:  # bound within their own sheet's groups
            ske = sheets.skeleton
        else:
            ske = layer.territories(v, self.part) if len(v) else np.zeros(0, dtype=np.int64)
            ske = np.where(ske < 0, p.skeletons[0], ske)
        self.skeleton = np.ascontiguousarray(ske, dtype=np.int64)
        frames = np.array([s.frame for s in layer.skeletons], dtype=np.int64)
        self.vframe = np.ascontiguousarray(frames[ske])
        self.max_step = np.ascontiguousarray(TRACK_MAX_STEP_REL * layer.e[ske])
        self.bracket = np.ascontiguousarray(TRACK_BRACKET_REL * layer.e[ske])
        self.tol = TRACK_TOL_REL * float(layer.e[p.skeletons].min())
        # sheets (flesh.sheets): each vertex follows its own sheet's field, the part's field
        # without the groups its sheet is cut from; one sheet (nothing dropped) otherwise
        if sheets is not None:
            self.sheet, self.sheet_drop = sheets.sheet, sheets.drops
        else:
            self.sheet = np.zeros(len(v), dtype=np.int64)
            self.sheet_drop = np.zeros((1, len(p.groups)), dtype=bool)
        # the neighbourhoods each sheet's field is without (flesh.sheets.cut_neighbourhoods)
        self.sheet_cut = np.zeros_like(self.sheet_drop) if sheets is None or sheets.cuts is None \
            else sheets.cuts
        self._all = self._by_sheet(np.arange(len(v), dtype=np.int64))  # every vertex
        self._slots = None  # per sheet (skeleton slot, group slot) maps, on first use
        self._slots_graph = None  # the blending graph they were made for
        self._stack = None  # (the slots, them stacked) for _project_sheets
        self._scratch = None  # (sizes, the Newton walks' scratch, (V,) scratch), _kit
        self._every = None  # (V,) int64 0 .. V - 1, for the blend of every vertex
        self.evaluations = 0.0  # field evaluations per vertex in the last update
        self.blend = None  # (frames, weights, rest points, rest normals) of a blended carry
        self._carry_sets = None  # carry_sets of the binding, on first use
        self.carry_rigid = True  # carry, not project, what moved rigidly (_carry_rigid)
        self.carried = np.zeros(len(v), dtype=bool)
        self._carried_body = np.full(len(v), -1, dtype=np.int64)  # its body, -1: projected
        self._stretched = None  # relax.active's flags of the last update
        self._last = None  # the last main projection and the layer it was made on
        self._rest_frames = None  # (frame_pos, frame_mat) at the blended binding
        self.local = np.zeros((len(v), 3))
        self.normal_local = np.zeros((len(v), 3))
        self.open_edges = 0 if sheets is None else sheets.open_edges
        self.conflicts = None if sheets is None else sheets.conflicts
        if sheets is not None:  # already on their own sheet's surface (not the part's)
            self._bind(layer, v, sheets.normals)
        elif len(v):
            _, g = layer.field(v, self.part)
            n = -g / np.maximum(np.linalg.norm(g, axis=1, keepdims=True), 1e-300)
            self._bind(layer, v, n)
            if project_rest:
                v = self.update(layer)
                _, g = layer.field(v, self.part)
                n = -g / np.maximum(np.linalg.norm(g, axis=1, keepdims=True), 1e-300)
                self._bind(layer, v, n)
        frames_used = np.unique(self.vframe)
        if not self.warm_start and len(frames_used) > 1 and len(self.local):
            x0 = self.update(layer) if sheets is None else v
            n0 = self.normals if sheets is None else sheets.normals
            self._bind_blend(layer, x0, n0)
        self.update(layer)
        self._rest_edges = sheets_mod.edges(self.faces)
        x = self.vertices
        self._rest_length = np.linalg.norm(x[self._rest_edges[:, 0]]
                                           - x[self._rest_edges[:, 1]], axis=1)
        if self.relax_from > 0 and len(self._rest_edges):
            self._neighbours = relax.neighbours(self._rest_edges, self._rest_length, len(x))
            self._weights = relax.weights(self._neighbours[2])
            self._upper = relax.upper(*self._neighbours[:2])

    def rest_edges(self) -> tuple[np.ndarray, np.ndarray]:
        """The mesh's edges (E, 2) and their rest lengths (E,), m (for the skin quality)."""
        return self._rest_edges, self._rest_length

    def _bind_blend(self, layer: Layer, v, n) -> None:
        """Bind each vertex to up to ``TRACK_BLEND_FRAMES`` frames with weights from the
        rest field contributions of the skeletons that blend with its own (section 4.1's
        territories, softened across a junction), so a junction's vertices spread over it as
        it opens (an armpit as the arm lifts) instead of staying with one side. The frames'
        motions blend as dual quaternions (:mod:`flesh.carry`), not the carried points."""
        fr, w = _blend_weights(layer, self.part, v, self.skeleton, self.sheet, self.sheet_drop)
        self.blend = (fr, w, np.array(v, dtype=float), np.array(n, dtype=float))
        self._carry_sets = None
        self._last = None  # made from another binding
        self._rest_frames = (layer.frame_pos.copy(), layer.frame_mat.copy())

    def _by_sheet(self, idx: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Vertices ``idx`` (increasing) grouped by sheet for :func:`_project_sheets`: ((m,)
        int64 sheet k's at ``[at[k]:at[k + 1]]``, increasing within a sheet; (S + 1,) at)."""
        sheet = self.sheet[idx]
        at = np.zeros(len(self.sheet_drop) + 1, dtype=np.int64)
        np.cumsum(np.bincount(sheet, minlength=len(self.sheet_drop)), out=at[1:])
        return np.ascontiguousarray(idx[np.argsort(sheet, kind="stable")]), at

    def _kit(self, layer: Layer) -> tuple:
        """What :func:`_project_sheets` reads besides the vertices, for one update (the
        layer's state does not change within it): (the part's bundle, :meth:`_sheet_stack`,
        the Newton walks' scratch, (V,) int64 scratch), the scratch kept between updates."""
        F = layer.part_bundle(self.part)
        P, g, V = len(F.layer.prims), len(F.vals), len(self.local)
        C = int(np.prod(F.layer.dims))
        if self._scratch is None or self._scratch[0] != (P, g, V, C):
            self._scratch = ((P, g, V, C), walk_scratch(P, g, C), np.empty(V, dtype=np.int64))
        return F, self._sheet_stack(layer), self._scratch[1], self._scratch[2]

    def _project_world(self, layer: Layer, x0, n0, which=None, out=None, kit=None):
        """Project carried world points (V, 3) (carried normals n0 for the fallback bracket)
        onto their sheets' surfaces: (V, 3) points, (V, 3) normals, (V,) residuals, (V,)
        evaluations, (V,) Newton walk lengths (m, :func:`_newton`). ``which``: only these
        vertices (:meth:`_by_sheet`; default all), written into ``out`` (the five arrays);
        ``kit``: :meth:`_kit` of this layer state (default made here)."""
        V = len(x0)
        if out is None:
            out = (np.empty((V, 3)), np.empty((V, 3)), np.empty(V), np.zeros(V, dtype=np.int64),
                   np.empty(V))
        x, n, res, nev, path = out
        start = (np.ascontiguousarray(x0, dtype=float), np.ascontiguousarray(n0, dtype=float),
                 self.max_step, self.bracket, self.skeleton)
        F, stack, walk, lost = self._kit(layer) if kit is None else kit
        idx, at = self._all if which is None else which
        _project_sheets(idx, at, stack, start, self.tol, TRACK_NEWTON_ITERS, F, walk, lost, x, n,
                        res, nev, path)
        return x, n, res, nev, path

    def _relax(self, layer: Layer, x, n, res, nev, kit=None) -> None:
        """Relax, in place, the projected vertices near over-stretched edges toward their
        rest lengths within the surface (:mod:`flesh.relax`), each round projected back
        (``kit``: :meth:`_kit`)."""
        start, nbr, rest = self._neighbours
        if self._stretched is None or len(self._stretched) != len(x):
            self._stretched = np.zeros(len(x), dtype=np.bool_)
        idx = relax.active(x, start, self._upper, nbr, rest, self.relax_from, RELAX_RINGS,
                           self._carried_body, self._stretched)
        if not len(idx):
            return
        which = self._by_sheet(idx)
        spent = nev[idx]
        kit = self._kit(layer) if kit is None else kit
        path = np.empty(len(x))
        for _ in range(RELAX_ROUNDS):
            relax.sweep(x, n, idx, start, nbr, rest, self._weights, RELAX_SWEEPS, 1.0)
            # in place: the kernel reads a vertex's start before it writes the vertex
            self._project_world(layer, x, n, which, (x, n, res, nev, path), kit)
            spent += nev[idx]
        nev[idx] = spent

    def _sheet_slots(self, layer: Layer) -> list:
        """Each sheet's (skeleton slot, group slot, adjacency) (:func:`sheet_bundle`), which
        depend only on the part, the sheet and the blending graph: computed once per graph."""
        if self._slots is None or self._slots_graph is not layer.graph:
            self._slots_graph = layer.graph
            self._slots = []
            for drop, cut in zip(self.sheet_drop, self.sheet_cut, strict=True):
                F = sheet_bundle(layer, self.part, drop, cut)
                self._slots.append((F.slot, F.gslot, F.adj))
        return self._slots

    def _sheet_stack(self, layer: Layer) -> tuple:
        """:meth:`_sheet_slots` stacked for :func:`_project_sheets`: ((S, n) skeleton
        slots, (S, n_groups) group slots, (S, g, g) adjacencies), once per graph."""
        slots = self._sheet_slots(layer)
        if self._stack is None or self._stack[0] is not slots:
            self._stack = (slots, tuple(np.ascontiguousarray(np.stack(a))
                                        for a in zip(*slots, strict=True)))
        return self._stack[1]

    def _start(self, layer: Layer, which: np.ndarray | None = None, out=None):
        """Where the vertices ride before projection: (V, 3) positions, (V, 3) unit normals
        (rigid with their frame, or the frames' dual-quaternion blend, :mod:`flesh.carry`).
        ``which``: (m,) int64 only these vertices of a blend (default all), their rows
        written into ``out`` (the two arrays; a rigid binding writes every row: one cheap
        pass)."""
        V = len(self.local)
        x, n = (np.empty((V, 3)), np.empty((V, 3))) if out is None else out
        if self.blend is None:
            carry.rigid_into(np.ascontiguousarray(layer.frame_pos),
                             np.ascontiguousarray(layer.frame_mat), self.vframe, self.local,
                             self.normal_local, x, n)
            return x, n
        fr, w, x0, n0 = self.blend
        real, dual = carry.frame_motions(*self._rest_frames, layer.frame_pos, layer.frame_mat)
        if which is None:  # every vertex, in index order (sequential rows)
            if self._every is None or len(self._every) != V:
                self._every = np.arange(V, dtype=np.int64)
            which = self._every
        carry.blend_into(real, dual, fr, w, x0, n0, which, x, n)
        return x, n

    def _bind(self, layer: Layer, v, n) -> None:
        self._last = None  # made from another binding
        self.local, self.normal_local = np.empty((len(v), 3)), np.empty((len(v), 3))
        carry.local_into(np.ascontiguousarray(layer.frame_pos),
                         np.ascontiguousarray(layer.frame_mat), self.vframe,
                         np.ascontiguousarray(v, dtype=float),
                         np.ascontiguousarray(n, dtype=float), self.local, self.normal_local)

    @property
    def residual(self) -> float:
        """Max ``|f - c| / |grad f|`` over vertices after the last update, m."""
        return float(self.residuals.max()) if len(self.residuals) else 0.0

    def mesh(self) -> trimesh.Trimesh:
        """The current skin as a mesh (vertex order and faces fixed)."""
        return as_trimesh(self.arrays())

    def arrays(self) -> SkinArrays:
        """The current skin's arrays (views, not copies), as a frame's outputs read them."""
        return SkinArrays(self.vertices, self.faces, self.normals)

    def _carry_rigid(self, layer: Layer, out, start: np.ndarray) -> tuple | None:
        """Write, into ``out`` (:meth:`_project_world`'s five arrays), the vertices whose
        projection is their last one carried by their frame (:func:`_rigid_carry`: the
        field about it moved with the frame), and their starts into ``start`` (V, 3); return
        the others (:meth:`_by_sheet`; None: all, when there is no last projection on this
        layer, graph and deformations)."""
        last = self._last
        if (last is None or self.warm_start or last["layer"] is not layer
                or last["graph"] is not layer.graph or not self.carry_rigid
                or not np.any(layer.eps == last["eps"])):
            # (every skeleton's eps changed, a volume controller at work: no body kept its
            # field, so none is carried; the kernel's rule, decided without its passes)
            return self._carry_none()
        x, n, res, nev, path = out
        rot = np.einsum("fij,fkj->fik", layer.frame_mat, last["frame_mat"])
        trans = layer.frame_pos - np.einsum("fij,fj->fi", rot, last["frame_pos"])
        still = np.all(layer.frame_mat == last["frame_mat"], axis=(1, 2)) & np.all(
            layer.frame_pos == last["frame_pos"], axis=1)
        rot[still], trans[still] = np.eye(3), 0.0  # exactly: still frames are one body
        # frames that moved alike (bit for bit) are one rigid body here: a still scene, or a
        # character moved as a whole, is one
        first, body = _alike(np.hstack([rot.reshape(-1, 9), trans]))
        if self._carry_sets is None:
            self._carry_sets = carry_sets(self.vframe[:, None], np.ones((len(x), 1))) \
                if self.blend is None else carry_sets(*self.blend[:2])
        vset, sets = self._carry_sets
        boxes = np.ascontiguousarray(np.vstack([last["boxes"], layer.deformation_boxes()]))
        cbody = np.empty(len(x), dtype=np.int64)
        prev = (last["start"], last["path"], last["x"], last["n"], last["res"])
        if not _rigid_carry(prev, self.tol, vset, sets,
                            np.ascontiguousarray(body.reshape(-1), dtype=np.int64),
                            layer.prim_frame, last["prims"], layer.prims, layer.prim_skel,
                            layer.kern, last["eps"], layer.eps, np.ascontiguousarray(rot[first]),
                            np.ascontiguousarray(trans[first]), boxes,
                            (x, n, res, nev, path, cbody, start)):
            return self._carry_none()
        skip = cbody >= 0
        self.carried, self._carried_body = skip, cbody
        return self._by_sheet(np.flatnonzero(~skip))

    def _carry_none(self) -> None:
        """No vertex carried (:meth:`_carry_rigid`): every one is projected."""
        self.carried = np.zeros(len(self.local), dtype=bool)
        self._carried_body = np.full(len(self.local), -1, dtype=np.int64)

    def _remember(self, layer: Layer, x0, out) -> None:
        """Keep the main projection (from ``x0``, before relaxation) and the layer state it
        saw."""
        x, n, res, _, path = out
        # path: not written after the main projection (the relaxation projects with its own)
        self._last = dict(layer=layer, graph=layer.graph, start=x0, x=x.copy(), n=n.copy(),
                          res=res.copy(), path=path, prims=layer.prims.copy(),
                          eps=layer.eps.copy(), frame_pos=layer.frame_pos.copy(),
                          frame_mat=layer.frame_mat.copy(), boxes=layer.deformation_boxes())

    def update(self, layer: Layer) -> np.ndarray:
        """Carry the vertices with their frames and project them onto ``f = c``.

        Args:
            layer: the layer at the current pose (frames set, eps and deformations current).

        Returns:
            (V, 3) world vertices, m (also in ``self.vertices``; normals in ``self.normals``).
        """
        V = len(self.local)
        x, n, res = np.empty((V, 3)), np.empty((V, 3)), np.empty(V)
        if V:
            out = (x, n, res, np.zeros(V, dtype=np.int64), np.empty(V))
            # the carried vertices first: only the others need their frames' blend (a
            # carried one's start is its last one moved; its normal start is never read)
            x0, n0 = np.empty((V, 3)), np.zeros((V, 3))
            which = self._carry_rigid(layer, out, x0)
            if which is None:
                self._start(layer, None, (x0, n0))
            else:
                self._start(layer, which[0], (x0, n0))
            kit = self._kit(layer)
            x, n, res, nev, path = self._project_world(layer, x0, n0, which, out, kit)
            self._remember(layer, x0, out)
            if self._neighbours is not None:
                self._relax(layer, x, n, res, nev, kit)
            if self.warm_start:  # the next frame starts from this one's result
                self._bind(layer, x, n)
            self.evaluations = float(nev.mean())
        self.vertices, self.normals, self.residuals = x, n, res
        return x

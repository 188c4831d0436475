"""Skins of the implicit layer: narrow-band marching cubes and a tracked fixed-topology skin.

Owns the polygonization of the surface ``{P | f(P) = c}`` of each part (section 2.1: the
solid is ``f >= c``; section 2.2: the layer "coats the base structure with a smooth surface
that can be used for rendering"). Two ways:

* :func:`skin_part` / :func:`skin`: marching cubes (scikit-image, Lewiner) on a regular grid
  over the part's support, evaluated only in the *narrow band* of blocks that can straddle the
  isovalue (a Lipschitz test, :func:`skin_part`). Topology follows the field (blending,
  separation, section 6). :func:`full_grid_skin` is the plain full-grid reference.
* :class:`TrackedSkin`: a mesh of fixed topology bound at rest to the skeletons' territories
  (section 4.1), carried rigidly by each vertex's skeleton frame (section 2.2) and projected
  back onto the current isosurface by Newton steps along grad f. Vertex order and faces never
  change, so a renderer can upload the faces once.

Meshes are ``trimesh.Trimesh`` in world frame (m), outward winding (volume > 0), vertex
normals ``-grad f / |grad f|`` from the analytic gradient. An empty surface is an empty mesh.

Must not import mujoco or rerun.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np
import trimesh
from skimage.measure import marching_cubes

from flesh.errors import SpecError
from flesh.field import Layer, _prim_bounds, eval_point
from flesh.kernels import evaluate

# Default cells across a part's largest extent. Measured: an isolated point skeleton
# (R = 2e, support box 4e wide) gives a sphere volume error of -0.23% at 64 (-0.92% at 32,
# -0.41% at 48), under the 1% the tests hold; see tests/test_polygonize.py.
DEFAULT_RESOLUTION = 64
# Cells per edge of a classification block: small blocks give a thin band (fewer exact
# evaluations). 20-skeleton character at 128: 204k points evaluated with 4 (7.4k blocks),
# 297k with 8, 140k with 2 but 55k block centres.
BLOCK = 4
# Samples of F' over [0, R] for the bound on |F'|; the bound adds the largest change between
# consecutive samples, which covers the variation of the C1 piecewise polynomial in between.
_DERIV_SAMPLES = 4097
_LIPSCHITZ_SAFETY = 1.01  # relative margin on top of the sampled bound

# Tracked skin: Newton stops when the distance estimate |f - c| / |grad f| drops below
# TRACK_TOL_REL * e_min (100x below the 1e-6 e the tests ask for; 1-3 steps).
TRACK_TOL_REL = 1e-8
TRACK_NEWTON_ITERS = 30  # damped Newton iterations (a worsening step is halved) before bisection
TRACK_MAX_STEP_REL = 0.5  # a Newton step moves at most this many thicknesses e of the skeleton
TRACK_BRACKET_REL = 2.0  # the fallback searches +-this many thicknesses along the normal
_TRACK_BRACKET_SAMPLES = 16  # samples per side of the bracket search
_TRACK_BISECTIONS = 60  # halves the bracket to below 1e-18 of its length
_GRAD_TINY = 1e-24  # |grad f|^2 below this: no direction (deep inside a uniform core)


# ---------------------------------------------------------------------------------------
# Grid and Lipschitz bounds
# ---------------------------------------------------------------------------------------
def kernel_slope_bounds(layer: Layer) -> np.ndarray:
    """Upper bounds of ``|F_i'|`` on ``[0, R_i]`` for every skeleton (field units per m).

    Each skeleton's distance ``d_i`` is 1-Lipschitz (a signed distance, or a minimum of them,
    :mod:`flesh.skeletons`), and ``f_i = F_i(d_i - eps_i)`` (section 4.2) with ``F_i'(0) = 0``
    below 0, so ``|grad f_i| <= max |F_i'|``. A group's sum and the blended maximum of section
    5.1 are then Lipschitz with the sum of these over the skeletons that reach a region.

    Returns:
        (n,) float64 bounds.
    """
    out = np.empty(layer.n_skeletons)
    for i, row in enumerate(layer.kern):
        key = row.tobytes()
        if key not in _SLOPE_CACHE:
            _, d = evaluate(row, np.linspace(0.0, row[4], _DERIV_SAMPLES))
            _SLOPE_CACHE[key] = _LIPSCHITZ_SAFETY * (np.abs(d).max() + np.abs(np.diff(d)).max())
        out[i] = _SLOPE_CACHE[key]
    return out


_SLOPE_CACHE: dict[bytes, float] = {}  # packed kernel row -> bound (kernels are immutable)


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


def _grid(layer: Layer, part, resolution: int, block: int):
    """Regular grid over a part's support, padded by one cell, a whole number of blocks.

    Returns:
        (origin (3,) m, h cell edge m, nblocks (3,) int): grid points are ``origin + i h`` for
        ``0 <= i <= nblocks * block``.
    """
    lo, hi = layer.part_bounds(part)
    ext = hi - lo
    h = float(ext.max()) / resolution
    nblocks = np.ceil((ext + 2.0 * h) / (h * block)).astype(np.int64)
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


def _check_resolution(resolution) -> int:
    if not isinstance(resolution, (int, np.integer)) or resolution < 2:
        raise SpecError(f"skin: resolution must be an integer >= 2 (cells across the part's "
                        f"largest extent), got {resolution!r}")
    return int(resolution)


# ---------------------------------------------------------------------------------------
# Marching cubes
# ---------------------------------------------------------------------------------------
def _mesh_from_volume(layer: Layer, part, vol: np.ndarray, origin, h,
                      mask: np.ndarray | None) -> trimesh.Trimesh:
    """Marching cubes of ``vol = f - c`` (inside > 0), normals from the analytic gradient."""
    if not (vol.max() >= 0.0 and vol.min() <= 0.0) or vol.max() == vol.min():
        return trimesh.Trimesh()
    try:
        verts, faces, _, _ = marching_cubes(vol.astype(np.float32), 0.0, mask=mask,
                                            gradient_direction="ascent")
    except (RuntimeError, ValueError):  # no surface at the isovalue
        return trimesh.Trimesh()
    if len(faces) == 0:
        return trimesh.Trimesh()
    # weld: a grid point exactly at f = c is emitted once per edge that meets it; only such
    # vertices (integer index coordinates) can repeat, so only they go through np.unique
    v = verts.astype(np.float64)
    on_pt = np.nonzero(np.all(v == np.rint(v), axis=1))[0]
    if len(on_pt):
        u, first, inv = np.unique(v[on_pt], axis=0, return_index=True, return_inverse=True)
        remap = np.arange(len(v))
        remap[on_pt] = on_pt[first][inv.reshape(-1)]
        faces = remap[faces]
    keep = (faces[:, 0] != faces[:, 1]) & (faces[:, 1] != faces[:, 2]) \
        & (faces[:, 2] != faces[:, 0])
    faces = faces[keep]
    used = np.zeros(len(v), dtype=bool)
    used[faces.reshape(-1)] = True
    remap = np.cumsum(used) - 1
    v, faces = v[used], remap[faces]
    v = origin + v * h
    _, g = layer.field(v, part)
    n = -g / np.maximum(np.linalg.norm(g, axis=1, keepdims=True), 1e-300)
    # "ascent" with f - c larger inside gives outward winding (volume > 0; tested)
    return trimesh.Trimesh(v, faces.astype(np.int64), vertex_normals=n, process=False)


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
    return _mesh_from_volume(layer, p.index, vol, origin, h, None)


def skin_part(layer: Layer, part=0, resolution: int = DEFAULT_RESOLUTION,
              block: int = BLOCK, stats: dict | None = None) -> trimesh.Trimesh:
    """Narrow-band marching cubes of one part (sections 2.1, 2.2).

    The grid (``resolution`` cells across the largest extent of the part's support box) is cut
    into blocks of ``block^3`` cells. A block is *skipped* when it cannot straddle c:
    ``|f(centre) - c| > L * rho``, with ``rho`` the block's half-diagonal and ``L`` the sum of
    :func:`kernel_slope_bounds` over the skeletons whose support box meets the block (a bound
    of |grad f| there, section 5.1's max of sums included). A skipped block has every point on
    one side of c, so filling its grid points with ``f(centre) - c`` leaves marching cubes'
    output unchanged: only points of active blocks are evaluated, and the mesh is *identical*
    to :func:`full_grid_skin`'s. Marching cubes itself runs once with a cell mask of the active
    blocks: measured on a 128^3 sphere, 20 ms vs 29 ms unmasked, about as fast as per-chunk
    calls (19 ms for 16^3 chunks, 24 ms for 8^3 or 32^3) and with no welding across chunks.

    When contact deformations are active (``layer.deformations``, section 3) no slope bound is
    known for them, so every block is evaluated (still through ``layer.field``).

    Args:
        layer: the implicit layer.
        part: part index or name.
        resolution: cells across the part's largest support extent (default
            ``DEFAULT_RESOLUTION`` = 64: a point sphere's volume within 1%).
        block: cells per block edge.
        stats: if given, filled with ``active_blocks``, ``blocks``, ``evaluated_points``.

    Returns:
        World-frame mesh (m): welded vertices (one per crossed grid edge), outward winding
        (volume > 0), watertight for a surface inside the grid, analytic vertex normals; an
        empty ``Trimesh`` when the part has no surface.
    """
    resolution = _check_resolution(resolution)
    p = layer.part(part)
    origin, h, nb_ = _grid(layer, p.index, resolution, block)
    c = layer.c
    centres = _lattice(origin + 0.5 * block * h, h * block, nb_)
    fc, _ = layer.field(centres, p.index)
    if layer.deformations:
        active = np.ones(len(centres), dtype=bool)
    else:
        slope = kernel_slope_bounds(layer)
        slo, shi = skeleton_support_bounds(layer)
        sk = p.skeletons
        blo = centres - 0.5 * block * h
        bhi = centres + 0.5 * block * h
        meets = np.all((blo[:, None, :] <= shi[sk][None]) & (bhi[:, None, :] >= slo[sk][None]),
                       axis=2)  # (blocks, s)
        L = meets.astype(float) @ slope[sk]
        rho = 0.5 * math.sqrt(3.0) * block * h
        active = np.abs(fc - c) <= L * rho
    n = nb_ * block + 1
    if stats is not None:
        stats.update(blocks=int(len(centres)), active_blocks=int(active.sum()))
    if not active.any():
        if stats is not None:
            stats["evaluated_points"] = 0
        return trimesh.Trimesh()
    act3 = active.reshape(nb_)
    vol = np.empty(n)
    vol[:-1, :-1, :-1].reshape(nb_[0], block, nb_[1], block, nb_[2], block)[:] = \
        (fc - c).reshape(nb_)[:, None, :, None, :, None]
    vol[-1, :, :] = -c  # padding planes lie outside every support
    vol[:, -1, :] = -c
    vol[:, :, -1] = -c
    cells = np.zeros(n - 1, dtype=bool)
    cells.reshape(nb_[0], block, nb_[1], block, nb_[2], block)[:] = \
        act3[:, None, :, None, :, None]
    pts = np.zeros(n, dtype=bool)  # grid points that are corners of active cells
    for di in (0, 1):
        for dj in (0, 1):
            for dk in (0, 1):
                pts[di:n[0] - 1 + di, dj:n[1] - 1 + dj, dk:n[2] - 1 + dk] |= cells
    idx = np.argwhere(pts)
    f, _ = layer.field(_points(origin, h, idx), p.index)
    vol[idx[:, 0], idx[:, 1], idx[:, 2]] = f - c
    if stats is not None:
        stats["evaluated_points"] = int(len(idx))
    mask = np.zeros(n, dtype=bool)  # skimage 0.26 reads a cell's flag at its max corner
    mask[1:, 1:, 1:] = cells
    return _mesh_from_volume(layer, p.index, vol, origin, h, mask)


def skin(layer: Layer, resolution: int = DEFAULT_RESOLUTION) -> dict[str, trimesh.Trimesh]:
    """Narrow-band skins of every part (:func:`skin_part`), keyed by part name."""
    return {p.name: skin_part(layer, p.index, resolution) for p in layer.parts}


# ---------------------------------------------------------------------------------------
# Tracked skin
# ---------------------------------------------------------------------------------------
@nb.njit(cache=True, _nrt=False, error_model="numpy")
def _project_compiled(local, vframe, vmaxstep, normal_local, frame_pos, frame_mat, c, tol,
                      n_newton, bracket, args, vals, grads, out_x, out_n, out_res):
    """Ride rigidly, then project onto f = c (one group, no deformation; section 2.2).

    No allocation and no array views in the loop (``_nrt=False``: reference counting of views
    costs more than the field itself).

    Args:
        local: (V, 3) positions in their frames, m.
        vframe: (V,) int64 frame of each vertex.
        vmaxstep: (V,) Newton step limit, m.
        normal_local: (V, 3) outward normals in their frames.
        frame_pos, frame_mat: (F, 3), (F, 3, 3) world frames.
        c: isovalue; tol: stop distance |f - c|/|grad f| in m; n_newton: Newton iterations;
        bracket: (V,) half-length of the fallback search along the normal, m.
        args: :meth:`Layer.compiled_args` (one output slot), passed on to ``eval_point``.
        vals, grads: (1,), (1, 3) scratch.
        out_x, out_n: (V, 3) projected positions (m), outward unit normals.
        out_res: (V,) final |f - c| / |grad f|, m.
    """
    # eval_point is inline="always", which numba cannot call with *args
    a0, a1, a2, a3, a4, a5, a6, a7, a8, a9 = args
    for v in range(local.shape[0]):
        fr = vframe[v]
        lx, ly, lz = local[v, 0], local[v, 1], local[v, 2]
        x = frame_mat[fr, 0, 0] * lx + frame_mat[fr, 0, 1] * ly + frame_mat[fr, 0, 2] * lz \
            + frame_pos[fr, 0]
        y = frame_mat[fr, 1, 0] * lx + frame_mat[fr, 1, 1] * ly + frame_mat[fr, 1, 2] * lz \
            + frame_pos[fr, 1]
        z = frame_mat[fr, 2, 0] * lx + frame_mat[fr, 2, 1] * ly + frame_mat[fr, 2, 2] * lz \
            + frame_pos[fr, 2]
        ok = False
        fv = gx = gy = gz = 0.0
        xp = x
        yp = y
        zp = z
        sx = sy = sz = 0.0
        prev = math.inf
        for it in range(n_newton + 1):
            vals[0] = 0.0
            grads[0, 0] = 0.0
            grads[0, 1] = 0.0
            grads[0, 2] = 0.0
            eval_point(x, y, z, a0, a1, a2, a3, a4, a5, a6, a7, a8, a9, vals, grads)
            fv, gx, gy, gz = vals[0] - c, grads[0, 0], grads[0, 1], grads[0, 2]
            gg = gx * gx + gy * gy + gz * gz
            if gg < _GRAD_TINY:
                break
            if abs(fv) < tol * math.sqrt(gg):
                ok = True
                break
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
            if ln > vmaxstep[v]:
                k = vmaxstep[v] / ln
                sx, sy, sz = sx * k, sy * k, sz * k
            x -= sx
            y -= sy
            z -= sz
        if not ok:  # bracket along the rigidly carried rest normal, then bisect
            nx, ny, nz = normal_local[v, 0], normal_local[v, 1], normal_local[v, 2]
            dx = frame_mat[fr, 0, 0] * nx + frame_mat[fr, 0, 1] * ny + frame_mat[fr, 0, 2] * nz
            dy = frame_mat[fr, 1, 0] * nx + frame_mat[fr, 1, 1] * ny + frame_mat[fr, 1, 2] * nz
            dz = frame_mat[fr, 2, 0] * nx + frame_mat[fr, 2, 1] * ny + frame_mat[fr, 2, 2] * nz
            L = bracket[v]
            found = False
            t_in = t_out = 0.0
            for side in range(2):
                sgn = 1.0 if side == 0 else -1.0
                f_prev = fv
                t_prev = 0.0
                for j in range(1, _TRACK_BRACKET_SAMPLES + 1):
                    t = sgn * L * j / _TRACK_BRACKET_SAMPLES
                    vals[0] = 0.0
                    grads[0, 0] = 0.0
                    grads[0, 1] = 0.0
                    grads[0, 2] = 0.0
                    eval_point(x + t * dx, y + t * dy, z + t * dz, a0, a1, a2, a3, a4, a5,
                               a6, a7, a8, a9, vals, grads)
                    fj = vals[0] - c
                    if (fj >= 0.0) != (f_prev >= 0.0):
                        if fj >= 0.0:
                            t_in, t_out = t, t_prev
                        else:
                            t_in, t_out = t_prev, t
                        found = True
                        break
                    f_prev = fj
                    t_prev = t
                if found:
                    break
            if found:
                for _ in range(_TRACK_BISECTIONS):
                    tm = 0.5 * (t_in + t_out)
                    vals[0] = 0.0
                    grads[0, 0] = 0.0
                    grads[0, 1] = 0.0
                    grads[0, 2] = 0.0
                    eval_point(x + tm * dx, y + tm * dy, z + tm * dz, a0, a1, a2, a3, a4,
                               a5, a6, a7, a8, a9, vals, grads)
                    if vals[0] >= c:
                        t_in = tm
                    else:
                        t_out = tm
                tm = 0.5 * (t_in + t_out)
                x += tm * dx
                y += tm * dy
                z += tm * dz
            vals[0] = 0.0
            grads[0, 0] = 0.0
            grads[0, 1] = 0.0
            grads[0, 2] = 0.0
            eval_point(x, y, z, a0, a1, a2, a3, a4, a5, a6, a7, a8, a9, vals, grads)
            fv, gx, gy, gz = vals[0] - c, grads[0, 0], grads[0, 1], grads[0, 2]
        gn = math.sqrt(gx * gx + gy * gy + gz * gz)
        out_x[v, 0] = x
        out_x[v, 1] = y
        out_x[v, 2] = z
        if gn > 0.0:
            out_n[v, 0] = -gx / gn
            out_n[v, 1] = -gy / gn
            out_n[v, 2] = -gz / gn
            out_res[v] = abs(fv) / gn
        else:
            out_n[v, 0] = 0.0
            out_n[v, 1] = 0.0
            out_n[v, 2] = 0.0
            out_res[v] = math.inf if fv != 0.0 else 0.0


class TrackedSkin:
    """A fixed-topology skin that follows the layer (sections 2.2 and 4.1).

    At construction (rest pose) each vertex is bound to its *territory*, the skeleton whose
    contribution dominates there (section 4.1), by its position and outward normal in that
    skeleton's frame. :meth:`update` carries each vertex rigidly with its frame (the layer
    "immediately follows the motion of the base structure", section 2.2), then projects it
    onto the current isosurface ``f = c`` by Newton steps ``x <- x - (f - c) grad f / |grad
    f|^2`` (each at most ``TRACK_MAX_STEP_REL`` e long), falling back to a bracketed bisection
    along the carried normal when Newton fails. Faces and vertex order never change.

    A compiled kernel serves a part of one group with no contact deformation; otherwise the
    same algorithm runs vectorised through ``layer.field`` (deformed fields included).

    Args:
        layer: the implicit layer, posed at rest.
        part: part index or name.
        vertices: (V, 3) world rest vertices (m); default the narrow-band skin at
            ``resolution``.
        faces: (T, 3) int64 triangles, with ``vertices``.
        resolution: marching-cubes resolution when no mesh is given.
        project_rest: project given vertices onto the rest surface before binding.
        warm_start: after each update, rebind every vertex to its skeleton frame at its
            projected position, so the next frame starts from the last surface point (fewer
            Newton steps for small pose changes; the mesh then depends on the pose history).
            Default False: every frame starts from the rest binding (stateless).

    Attributes:
        faces: (T, 3) int64, fixed.
        vertices: (V, 3) current world vertices, m.
        normals: (V, 3) current outward unit normals ``-grad f / |grad f|``.
        residual: max over vertices of ``|f - c| / |grad f|`` after the last update, m.
        residuals: (V,) the per-vertex values.
        skeleton: (V,) int64 bound skeleton of each vertex.
    """

    def __init__(self, layer: Layer, part=0, vertices=None, faces=None,
                 resolution: int = DEFAULT_RESOLUTION, project_rest: bool = True,
                 warm_start: bool = False):
        self.part = layer.part(part).index
        self.warm_start = bool(warm_start)
        p = layer.parts[self.part]
        if vertices is None:
            mesh = skin_part(layer, self.part, resolution)
            vertices, faces = mesh.vertices, mesh.faces
            project_rest = False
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
        ske = layer.territories(v, self.part) if len(v) else np.zeros(0, dtype=np.int64)
        ske = np.where(ske < 0, p.skeletons[0], ske)
        self.skeleton = ske
        frames = np.array([s.frame for s in layer.skeletons], dtype=np.int64)
        self.vframe = np.ascontiguousarray(frames[ske])
        self.max_step = np.ascontiguousarray(TRACK_MAX_STEP_REL * layer.e[ske])
        self.bracket = np.ascontiguousarray(TRACK_BRACKET_REL * layer.e[ske])
        self.tol = TRACK_TOL_REL * float(layer.e[p.skeletons].min())
        self._slot = np.full(layer.n_skeletons, -1, dtype=np.int64)
        self._slot[p.skeletons] = 0
        self.local = np.zeros((len(v), 3))
        self.normal_local = np.zeros((len(v), 3))
        if len(v):
            _, g = layer.field(v, self.part)
            n = -g / np.maximum(np.linalg.norm(g, axis=1, keepdims=True), 1e-300)
            self._bind(layer, v, n)
            if project_rest:
                v = self.update(layer)
                _, g = layer.field(v, self.part)
                n = -g / np.maximum(np.linalg.norm(g, axis=1, keepdims=True), 1e-300)
                self._bind(layer, v, n)
        self.update(layer)

    def _bind(self, layer: Layer, v, n) -> None:
        M = layer.frame_mat[self.vframe]
        t = layer.frame_pos[self.vframe]
        self.local = np.ascontiguousarray(np.einsum("vji,vj->vi", M, v - t))
        self.normal_local = np.ascontiguousarray(np.einsum("vji,vj->vi", M, n))

    @property
    def residual(self) -> float:
        """Max ``|f - c| / |grad f|`` over vertices after the last update, m."""
        return float(self.residuals.max()) if len(self.residuals) else 0.0

    def mesh(self) -> trimesh.Trimesh:
        """The current skin as a mesh (vertex order and faces fixed)."""
        return trimesh.Trimesh(self.vertices, self.faces, vertex_normals=self.normals,
                               process=False)

    def update(self, layer: Layer) -> np.ndarray:
        """Carry the vertices with their frames and project them onto ``f = c``.

        Args:
            layer: the layer at the current pose (frames set, eps and deformations current).

        Returns:
            (V, 3) world vertices, m (also in ``self.vertices``; normals in ``self.normals``).
        """
        V = len(self.local)
        x = np.empty((V, 3))
        n = np.empty((V, 3))
        res = np.empty(V)
        p = layer.parts[self.part]
        if V and not layer.deformations and len(p.groups) == 1:
            _project_compiled(self.local, self.vframe, self.max_step, self.normal_local,
                              layer.frame_pos, layer.frame_mat, layer.c, self.tol,
                              TRACK_NEWTON_ITERS, self.bracket,
                              layer.compiled_args(self._slot), np.zeros(1), np.zeros((1, 3)),
                              x, n, res)
        elif V:
            x, n, res = self._project_python(layer)
        self.vertices, self.normals, self.residuals = x, n, res
        if self.warm_start and V:
            self._bind(layer, x, n)
        return x

    def _project_python(self, layer: Layer):
        """The general path (blended parts, contact deformations) through ``layer.field``."""
        c = layer.c
        M = layer.frame_mat[self.vframe]
        x = np.einsum("vij,vj->vi", M, self.local) + layer.frame_pos[self.vframe]
        todo = np.arange(len(x))
        xp = x.copy()
        step = np.zeros_like(x)
        prev = np.full(len(x), np.inf)
        for _ in range(TRACK_NEWTON_ITERS):
            f, g = layer.field(x[todo], self.part)
            gg = np.einsum("ij,ij->i", g, g)
            done = (gg >= _GRAD_TINY) & (np.abs(f - c) < self.tol * np.sqrt(gg))
            keep = ~(done | (gg < _GRAD_TINY))
            todo, f, g, gg = todo[keep], f[keep], g[keep], gg[keep]
            if not len(todo):
                break
            worse = np.abs(f - c) >= prev[todo]  # a crease: halve the last step (damping)
            w, ok = todo[worse], todo[~worse]
            step[w] *= 0.5
            prev[ok] = np.abs(f[~worse] - c)
            xp[ok] = x[ok]
            st = ((f[~worse] - c) / gg[~worse])[:, None] * g[~worse]
            ln = np.linalg.norm(st, axis=1)
            step[ok] = st * np.minimum(1.0, self.max_step[ok] / np.maximum(ln, 1e-300))[:, None]
            x[todo] = xp[todo] - step[todo]
        f, g = layer.field(x, self.part)
        gn = np.linalg.norm(g, axis=1)
        fail = ~((gn * gn >= _GRAD_TINY) & (np.abs(f - c) < self.tol * gn))
        if fail.any():
            i = np.nonzero(fail)[0]
            d = np.einsum("vij,vj->vi", M[i], self.normal_local[i])
            x[i] = self._bisect(layer, x[i], d, f[i] - c, self.bracket[i])
            f[i], g[i] = layer.field(x[i], self.part)
            gn = np.linalg.norm(g, axis=1)
        n = -g / np.maximum(gn, 1e-300)[:, None]
        with np.errstate(divide="ignore", invalid="ignore"):
            res = np.where(gn > 0, np.abs(f - c) / np.maximum(gn, 1e-300),
                           np.where(f == c, 0.0, np.inf))
        return x, n, res

    def _bisect(self, layer: Layer, x0, d, f0, L):
        """Vectorised bracket search along d (+ side first) and bisection; (m, 3) points."""
        c = layer.c
        m = len(x0)
        t_in = np.zeros(m)
        t_out = np.zeros(m)
        found = np.zeros(m, dtype=bool)
        for sgn in (1.0, -1.0):
            f_prev = f0.copy()
            t_prev = np.zeros(m)
            for j in range(1, _TRACK_BRACKET_SAMPLES + 1):
                t = sgn * L * j / _TRACK_BRACKET_SAMPLES
                fj = layer.field(x0 + t[:, None] * d, self.part)[0] - c
                hit = ~found & ((fj >= 0) != (f_prev >= 0))
                t_in = np.where(hit, np.where(fj >= 0, t, t_prev), t_in)
                t_out = np.where(hit, np.where(fj >= 0, t_prev, t), t_out)
                found |= hit
                f_prev, t_prev = fj, t
        for _ in range(_TRACK_BISECTIONS):
            tm = 0.5 * (t_in + t_out)
            inside = layer.field(x0 + tm[:, None] * d, self.part)[0] >= c
            t_in = np.where(inside, tm, t_in)
            t_out = np.where(inside, t_out, tm)
        tm = np.where(found, 0.5 * (t_in + t_out), 0.0)
        return x0 + tm[:, None] * d

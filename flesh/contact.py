"""Contact between implicit layers and with rigid obstacles (section 3.1).

This module owns collision detection, the contact surface, the reaction forces and the
installation of the deformations of :mod:`flesh.deform` into the layers.

For each contact pair (two layer groups that do not blend, in one layer or in two; or a
layer group and an :class:`~flesh.obstacles.Obstacle`):

1. Broad phase: the AABBs of the supports (``Layer.group_bounds``, ``Obstacle.aabb``), as
   plain floats cached per layer update; disjoint boxes cost a few float comparisons.
2. Narrow phase (section 3.1's inside/outside test on discretization points): a coarse grid
   (``ContactParams.coarse`` points per axis) over the overlap box finds the candidate region
   (points whose first-order cell bound may reach ``f1 >= c`` and ``f2 >= c``; rigid:
   ``sdf <= 0``); a fine grid of about ``ContactParams.resolution^3`` points over the
   candidate box decides: no fine point with ``f1 >= c`` and ``f2 >= c`` means no contact.
3. Contact surface: ``{f1 = f2}`` within ``f1 >= c`` (rigid: ``{sdf = 0}``), extracted with
   ``skimage.measure.marching_cubes`` of ``f1 - f2`` (rigid: ``sdf``) masked to
   ``f1 >= c - margin``; triangle centroids are snapped onto the surface with one Newton step.
4. Reaction (section 3.1, ``R1 = (f2 - c) N1 = -R2``): sample k carries area ``A_k`` (m^2), depth
   ``f_k - c`` (field units; deformable: ``(f1 + f2)/2 - c``, equal to ``f1 - c = f2 - c`` on the
   surface; rigid: ``f1 - c``) and unit normal ``n_k`` pushing side 1 away from side 2
   (deformable: ``grad(f1 - f2)/|grad(f1 - f2)|``; rigid: the obstacle's outward normal).
   Pressure ``p_k = max(0, P (f_k - c) + D v_k)`` Pa with ``P`` the pressure modulus (Pa per field
   unit, pair value = mean of the two materials; rigid: the deformable's), ``D`` the damping
   (Pa s/m, same rule) and ``v_k = (v2 - v1).n_k`` the approach speed of the two sides'
   rigid-body velocities at the sample (positive when closing: n points from 2 into 1, so 1
   approaching 2 has ``v1.n < 0``). Force on 1: ``A_k p_k n_k``; on 2 exactly the negative at the
   same points (Newton's third law holds to rounding, torques too).
5. Each side's sample forces are split among its skeletons in proportion to their individual
   contributions ``f_i(x_k)`` (``Layer.skeleton_fields``), so they reach ``skeleton.body``.
6. A :class:`~flesh.deform.Deformation` is installed on each deformable side whose material
   has ``deform`` set; the solver removes the records it installed at the previous step.

Max penetration (m): deformable ``max_k (f1 - c)/|grad f1| + (f2 - c)/|grad f2|`` (first-order
thickness of the lens through the sample); rigid ``max_k (f1 - c)/|grad f1|``.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from skimage.measure import marching_cubes

from flesh.deform import Deformation, DeformParams
from flesh.errors import SpecError
from flesh.obstacles import Obstacle

log = logging.getLogger(__name__)

_SQRT3 = math.sqrt(3.0)
_TINY = 1e-300
_RIGID_PAD = 0.05  # obstacle boxes are padded by this fraction of the group box for sampling
_REFINE = 2  # zooms of the fine grid onto a contact thinner than a few cells
_MIN_INSIDE = 8  # grid points inside both objects below which the grid zooms in
_PEN_SAMPLES = 4  # deepest samples whose penetration is root-found along the normal
_PEN_GRID = 24  # samples per ray and refinement: span / 24^3 ~ 1e-5 of the box diagonal
_GROW_RIGID = 2.0  # rigid deformation box: obstacle AABB grown by GROW c / kappa (deform.py)


@dataclass(frozen=True)
class Material:
    """Contact material of one layer.

    Attributes:
        pressure: pressure modulus P, Pa per field unit (section 3.1's reaction scaled to a
            pressure; with stiffness k, ``P k`` is the contact stiffness in Pa/m).
        damping: D, Pa s/m (normal damping; p = P (f - c) + D v_approach, clamped >= 0).
        deform: dilation shape (:class:`~flesh.deform.DeformParams`); None: no visual
            deformation is installed (forces only).
    """

    pressure: float = 1e4
    damping: float = 0.0
    deform: DeformParams | None = None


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
        forces1, forces2: per-skeleton forces of each side.
        n_points: discretization points evaluated (coarse + fine).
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


def _grid(lo, hi, dims):
    axes = [np.linspace(lo[a], hi[a], dims[a]) for a in range(3)]
    X, Y, Z = np.meshgrid(*axes, indexing="ij")
    return np.stack([X.ravel(), Y.ravel(), Z.ravel()], axis=1)


def _norm(v):
    return np.sqrt(np.einsum("ij,ij->i", v, v))


def _check_velocity(v, n_skel, li):
    if v is None:
        return None
    a = np.asarray(v, dtype=float)
    if a.ndim != 2 or a.shape[0] != n_skel or a.shape[1] not in (3, 9):
        raise SpecError(f"contact: velocities[{li}] must have shape ({n_skel}, 3) or "
                        f"({n_skel}, 9) [v, w, origin], one row per skeleton, got {a.shape}")
    if not np.all(np.isfinite(a)):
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

    Raises:
        SpecError: layers with different isovalues, a material list of the wrong length,
            non-positive pressure or negative damping, bad deformation parameters.
    """

    def __init__(self, layers: Sequence, obstacles: Sequence[Obstacle] = (),
                 params: ContactParams | None = None,
                 materials: Sequence[Material] | None = None):
        self.layers = list(layers)
        cs = {float(L.c) for L in self.layers}
        if len(cs) > 1:
            raise SpecError(f"contact: every layer must share one isovalue c, got {sorted(cs)}")
        self.c = cs.pop() if cs else 0.5
        self.params = params or ContactParams()
        if self.params.resolution < 4 or self.params.coarse < 2:
            raise SpecError(f"contact: resolution must be >= 4 and coarse >= 2, got "
                            f"{self.params.resolution}, {self.params.coarse}")
        mats = list(materials) if materials is not None else [Material()] * len(self.layers)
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
        self.materials = mats
        self.obstacles = list(obstacles)
        self._installed: list[tuple[int, Deformation]] = []
        self._bounds: list = [None] * len(self.layers)
        self._graphs: list = [None] * len(self.layers)
        self._pairs: list = []
        self._bodies: dict[int, np.ndarray] = {}

    # -- bookkeeping ---------------------------------------------------------------------
    def _refresh(self) -> None:
        changed = False
        for li, L in enumerate(self.layers):
            key = (L.grid, L.graph)
            if self._bounds[li] is None or self._bounds[li][0][0] is not key[0] \
                    or self._bounds[li][0][1] is not key[1]:
                bb = []
                for g in range(L.graph.n_groups):
                    lo, hi = L.group_bounds(g)
                    bb.append(tuple(float(v) for v in (*lo, *hi)))
                self._bounds[li] = (key, bb)
            if self._graphs[li] is not L.graph:
                self._graphs[li] = L.graph
                changed = True
        if changed or not self._pairs:
            pairs = []
            for li, L in enumerate(self.layers):
                pairs += [(li, a, li, b) for a, b in L.graph.contact_pairs()]
            for la in range(len(self.layers)):
                for lb in range(la + 1, len(self.layers)):
                    for a in range(self.layers[la].graph.n_groups):
                        for b in range(self.layers[lb].graph.n_groups):
                            pairs.append((la, a, lb, b))
            self._pairs = pairs

    def clear(self) -> None:
        """Remove the deformations this solver installed."""
        for li, d in self._installed:
            defs = self.layers[li].deformations
            for i, x in enumerate(defs):
                if x is d:
                    del defs[i]
                    break
        self._installed = []

    # -- step ----------------------------------------------------------------------------
    def step(self, velocities: Sequence | None = None,
             obstacles: Sequence[Obstacle] | None = None) -> list[ContactPatch]:
        """Detect every contact, compute forces, install deformations.

        Args:
            velocities: per layer None (at rest) or, one row per skeleton, (n, 3) linear
                velocities (m/s) or (n, 9) rows ``[v, w, o]``: the rigid-body velocity field
                ``v + w x (x - o)`` of the body skeleton i rides (m/s, rad/s, m; world). A
                contact sample moves with the skeletons of its side, weighted by their field
                contributions there (as the forces are distributed).
            obstacles: replace the obstacles (new poses) for this and later steps.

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
        self.clear()
        self._refresh()
        patches = []
        for la, a, lb, b in self._pairs:
            A = self._bounds[la][1][a]
            B = self._bounds[lb][1][b]
            if (A[0] > B[3] or B[0] > A[3] or A[1] > B[4] or B[1] > A[4] or A[2] > B[5]
                    or B[2] > A[5]):
                continue
            p = self._narrow(la, a, lb, b, None, A, B, vels)
            if p is not None:
                patches.append(p)
        if self.obstacles:
            boxes = [o.aabb() for o in self.obstacles]
            for la, L in enumerate(self.layers):
                for a in range(L.graph.n_groups):
                    A = self._bounds[la][1][a]
                    for oi, (lo, hi) in enumerate(boxes):
                        if (A[0] > hi[0] or lo[0] > A[3] or A[1] > hi[1] or lo[1] > A[4]
                                or A[2] > hi[2] or lo[2] > A[5]):
                            continue
                        # pad: the sdf must change sign inside the sampled box
                        pad = _RIGID_PAD * max(A[3] - A[0], A[4] - A[1], A[5] - A[2])
                        B = (*(lo - pad), *(hi + pad))
                        p = self._narrow(la, a, -1, oi, self.obstacles[oi], A, B, vels)
                        if p is not None:
                            patches.append(p)
        # rigid records go first: their x = f1 + f2 - c reads the group's value as it stands
        for li, d in self._installed:
            defs = self.layers[li].deformations
            if d.rigid:
                defs.insert(0, d)
            else:
                defs.append(d)
        return patches

    # -- narrow phase --------------------------------------------------------------------
    def _fields(self, la, a, lb, b, obst, pts):
        """(f1, g1, f2, g2) at pts; rigid: f2, g2 = sdf, grad sdf."""
        L1 = self.layers[la]
        if obst is not None:
            v, g, _ = L1.group_sums(pts, [a], deformed=False)
            d, gd = obst.sdf(pts)
            return v[:, 0], g[:, 0], d, gd
        if la == lb:
            v, g, _ = L1.group_sums(pts, [a, b], deformed=False)
            return v[:, 0], g[:, 0], v[:, 1], g[:, 1]
        v1, g1, _ = L1.group_sums(pts, [a], deformed=False)
        v2, g2, _ = self.layers[lb].group_sums(pts, [b], deformed=False)
        return v1[:, 0], g1[:, 0], v2[:, 0], g2[:, 0]

    def _narrow(self, la, a, lb, b, obst, A, B, vels):
        c = self.c
        rigid = obst is not None
        lo = np.maximum(A[:3], B[:3])
        hi = np.minimum(A[3:], B[3:])
        # 1. coarse candidates
        nc = self.params.coarse
        pts = _grid(lo, hi, (nc, nc, nc))
        hc = (hi - lo) / (nc - 1)
        r = float(np.linalg.norm(hc))
        f1, g1, f2, g2 = self._fields(la, a, lb, b, obst, pts)
        cand = f1 + _norm(g1) * r >= c
        if rigid:
            cand &= f2 - r <= 0.0
        else:
            cand &= f2 + _norm(g2) * r >= c
        if not cand.any():
            return None
        q = pts[cand]
        tlo = np.maximum(q.min(axis=0) - hc, lo)
        thi = np.minimum(q.max(axis=0) + hc, hi)
        # 2. fine grid, about resolution^3 points, near-cubic cells
        ext = np.maximum(thi - tlo, 1e-12)
        res = self.params.resolution
        h = (float(np.prod(ext)) / (res - 1) ** 3) ** (1.0 / 3.0)
        h = max(h, float(ext.max()) / (4 * res))  # a flat box: keep the count bounded
        dims = tuple(int(max(3, math.ceil(e / h) + 1)) for e in ext)
        n_points = len(pts)
        for refine in range(_REFINE + 1):
            fpts = _grid(tlo, thi, dims)
            f1, g1, f2, g2 = self._fields(la, a, lb, b, obst, fpts)
            n_points += len(fpts)
            spacing = tuple(float(e / (n - 1)) for e, n in zip(ext, dims, strict=True))
            # a lens thinner than a cell holds no grid point: test within half a cell
            # diagonal to first order (false positives die below: depth > 0 on the surface)
            rh = 0.5 * float(np.linalg.norm(spacing))
            near = (f1 + _norm(g1) * rh >= c) & ((f2 - rh <= 0.0) if rigid
                                                 else (f2 + _norm(g2) * rh >= c))
            if not near.any():
                return None
            both = (f1 >= c) & ((f2 <= 0.0) if rigid else (f2 >= c))
            if both.sum() >= _MIN_INSIDE or refine == _REFINE:
                break
            # too few grid points inside both: zoom the grid onto the near-contact region
            q = fpts[near]
            sp = np.asarray(spacing)
            tlo = np.maximum(q.min(axis=0) - sp, lo)
            thi = np.minimum(q.max(axis=0) + sp, hi)
            ext = np.maximum(thi - tlo, 1e-12)
            h = (float(np.prod(ext)) / (res - 1) ** 3) ** (1.0 / 3.0)
            h = max(h, float(ext.max()) / (4 * res))
            dims = tuple(int(max(3, math.ceil(e / h) + 1)) for e in ext)
        # 3. contact surface
        vol = (f2 if rigid else f1 - f2).reshape(dims)
        margin = _norm(g1) * float(np.linalg.norm(spacing))
        mask = (f1 + margin >= c).reshape(dims)
        try:
            verts, faces, _, _ = marching_cubes(vol, 0.0, spacing=spacing, mask=mask,
                                                allow_degenerate=True)
        except (ValueError, RuntimeError):
            return None
        if len(faces) == 0:
            return None
        v = verts.astype(np.float64) + tlo
        tri = v[faces]
        x = tri.mean(axis=1)
        areas = 0.5 * _norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]))
        # one Newton step onto the surface
        f1, g1, f2, g2 = self._fields(la, a, lb, b, obst, x)
        s, gs = (f2, g2) if rigid else (f1 - f2, g1 - g2)
        x = x - (s / np.maximum(np.einsum("ij,ij->i", gs, gs), _TINY))[:, None] * gs
        f1, g1, f2, g2 = self._fields(la, a, lb, b, obst, x)
        depth = f1 - c if rigid else 0.5 * (f1 + f2) - c
        keep = (depth > 0.0) & (areas > 0.0)
        if not keep.any():
            return None
        x, areas, depth = x[keep], areas[keep], depth[keep]
        f1, g1, f2, g2 = f1[keep], g1[keep], f2[keep], g2[keep]
        gs = g2 if rigid else g1 - g2
        n = gs / np.maximum(_norm(gs), _TINY)[:, None]
        # 4. pressure with damping
        m1 = self.materials[la]
        if rigid:
            P, D = m1.pressure, m1.damping
        else:
            m2 = self.materials[lb]
            P, D = 0.5 * (m1.pressure + m2.pressure), 0.5 * (m1.damping + m2.damping)
        sk1, W1 = self._weights(la, a, x)
        v1 = _vel(vels[la], sk1, W1, x)
        if rigid:
            v2 = obst.velocity_at(x)
        else:
            sk2, W2 = self._weights(lb, b, x)
            v2 = _vel(vels[lb], sk2, W2, x)
        vapp = np.einsum("ij,ij->i", v2 - v1, n)
        pressure = np.maximum(P * depth + D * vapp, 0.0)
        fk = (areas * pressure)[:, None] * n
        total = fk.sum(axis=0)
        max_pen = self._penetration(la, a, lb, b, obst, x, n, depth, A, B)
        # 5. distribute to skeletons
        F1 = self._distribute(la, sk1, W1, x, fk)
        if rigid:
            F2 = ContactForce(-1, np.full(len(x), -1, dtype=np.int64),
                              np.full(len(x), obst.body, dtype=np.int64), x, -fk)
        else:
            F2 = self._distribute(lb, sk2, W2, x, -fk)
        # 6. deformations
        wts = areas * pressure
        xc = (wts @ x) / wts.sum() if wts.sum() > 0 else x.mean(axis=0)
        wn = wts / wts.sum() if wts.sum() > 0 else np.full(len(x), 1.0 / len(x))
        D2 = wn @ (v2 - v1)  # relative velocity of side 2, averaged over the patch
        self._install(la, a, lb, b, obst, A, B, D2)
        side2 = ("obstacle", b) if rigid else ("layer", lb, b)
        return ContactPatch(("layer", la, a), side2, x, areas, n, depth, pressure, total,
                            max_pen, F1, F2, n_points)

    def _penetration(self, la, a, lb, b, obst, x, n, depth, A, B) -> float:
        """Largest interpenetration of the undeformed objects, m, measured along the contact
        normal through the deepest samples: rigid, the distance from the obstacle's surface
        to side 1's surface (f1 = c) inside the obstacle; deformable, the thickness of the
        lens between f1 = c and f2 = c. (f - c)/|grad f| overestimates it badly where blended
        fields flatten inside a part, which is why it is root-found instead.)"""
        top = np.argsort(depth)[-_PEN_SAMPLES:]
        x0, n0 = x[top], n[top]
        span = float(np.linalg.norm(np.minimum(A[3:], B[3:]) - np.maximum(A[:3], B[:3])))

        def exit_distance(which, sign):
            # inside object `which` at t = 0; distance along sign*n0 to where it drops below c,
            # bracketed on a grid of _PEN_GRID distances, refined twice on sub-grids (span /
            # _PEN_GRID^3 resolution in three field calls)
            lo, width = np.zeros(len(x0)), span
            for _ in range(3):
                t = lo[:, None] + width * np.linspace(0.0, 1.0, _PEN_GRID)[None, :]
                p = (x0[:, None, :] + sign * t[..., None] * n0[:, None, :]).reshape(-1, 3)
                f1, _, f2, _ = self._fields(la, a, lb, b, obst, p)
                ins = ((f1 if which == 1 else f2) >= self.c).reshape(len(x0), _PEN_GRID)
                last = np.where(ins.all(axis=1), _PEN_GRID - 1,
                                np.argmin(ins, axis=1) - 1).clip(0)  # last inside sample
                lo = t[np.arange(len(x0)), last]
                width = width / (_PEN_GRID - 1)
            return lo + 0.5 * width

        pen = exit_distance(1, -1.0)
        if obst is None:
            pen = pen + exit_distance(2, 1.0)
        return float(pen.max())

    def _weights(self, li, g, x):
        """Skeletons of group g and their normalised field contributions at x, (K, s)."""
        L = self.layers[li]
        sk = np.asarray(L.graph.groups[g], dtype=np.int64)
        if len(sk) == 1:
            return sk, np.ones((len(x), 1))
        w, _ = L.skeleton_fields(x, sk)
        tot = w.sum(axis=1, keepdims=True)
        return sk, np.where(tot > 0, w / np.maximum(tot, _TINY), 1.0 / len(sk))

    def _distribute(self, li, sk, w, x, fk) -> ContactForce:
        """Split sample forces among skeletons by their contributions (weights w)."""
        L = self.layers[li]
        ki, si = np.nonzero(w > 0)
        bodies = self._bodies.get(li)
        if bodies is None or len(bodies) != L.n_skeletons:
            bodies = self._bodies[li] = np.array([s.body for s in L.skeletons], dtype=np.int64)
        return ContactForce(li, sk[si], bodies[sk[si]], x[ki], w[ki, si, None] * fk[ki])

    def _install(self, la, a, lb, b, obst, A, B, D2) -> None:
        c = self.c
        m1 = self.materials[la]
        if obst is not None:
            if m1.deform is None:
                return
            L1 = self.layers[la]
            kappa = float(np.mean(L1.k[L1.graph.groups[a]]))
            grow = _GROW_RIGID * c / kappa
            lo = np.maximum(A[:3], np.asarray(B[:3]) - grow)
            hi = np.minimum(A[3:], np.asarray(B[3:]) + grow)

            def partner(p, o=obst, k=kappa):
                d, g = o.sdf(p)
                return c - k * d, -k * g

            self._installed.append((la, Deformation(a, partner, c, m1.deform, D2, True, lo, hi,
                                                    tag=self)))
            return
        lo = np.maximum(A[:3], B[:3])
        hi = np.minimum(A[3:], B[3:])
        for li, g, lj, h, D, mat in ((la, a, lb, b, D2, m1), (lb, b, la, a, -D2,
                                                              self.materials[lb])):
            if mat.deform is None:
                continue

            def partner(p, L=self.layers[lj], gg=h):
                v, gr, _ = L.group_sums(p, [gg], deformed=False)
                return v[:, 0], gr[:, 0]

            self._installed.append((li, Deformation(g, partner, c, mat.deform, D, False, lo, hi,
                                                    tag=self)))


def _vel(v, sk, w, x):
    """(K, 3) velocity of contact samples x moving with skeletons sk, weights w (K, s), from a
    per-skeleton (n, 9) table of rigid-body velocity fields (or zeros)."""
    if v is None:
        return np.zeros_like(x)
    rows = v[sk]  # (s, 9)
    out = np.zeros_like(x)
    for j in range(len(sk)):
        r = rows[j]
        out += w[:, j:j + 1] * (r[:3] + np.cross(r[3:6], x - r[6:9]))
    return out

"""Local volumes by ray sampling (section 4.1) and their PD controllers (section 4.2).

Owns two things:

* :class:`LocalVolumes`: each skeleton ``s_i`` emits rays in directions fixed in its local
  frame; a ray stops at the isosurface ``f = c`` or at the border of the skeleton's territory
  ``T_i = {f >= c and f_i >= f_j for all j}``, whichever comes first, and the local volume
  ``V_i`` is a weighted sum of powers of the ray lengths.
* :class:`VolumeController`: one PD controller per skeleton acting on the field translation
  ``eps_i`` of ``f_i = F_i(d - eps_i)`` (:meth:`flesh.field.Layer.set_eps`).

Quadrature (derivation)
-----------------------
Every weight is the exact volume element of a coordinate system centred on the skeleton, so a
region that is star-shaped along the rays is integrated exactly in the limit of many rays, and
an *isolated* skeleton (constant ray length) is integrated exactly for any ray count.

* Point: spherical coordinates around the centre, ``dV = r^2 dr dOmega``; a ray representing the
  solid angle ``Omega_k`` and reaching ``d_k`` sweeps the cone ``Omega_k d_k^3 / 3``. With ``n``
  equal-area (Fibonacci) directions ``Omega_k = 4 pi / n``, hence the paper's
  ``V_i = b_i sum d^3`` with ``b_i = (4 pi / 3) / n``; an isolated point gives
  ``(4 pi / 3) e^3`` exactly.
* Segment (and each piece of a curve): space is split into the *slab* between the planes
  through the ends perpendicular to the axis, and the two half-spaces behind the ends. In the
  slab, cylindrical coordinates around the axis, ``dV = rho drho dphi dx``: a ray leaving the
  axis perpendicularly at a station that stands for the length ``dx`` and the angle ``dphi``
  sweeps the wedge ``dx dphi d^2 / 2``. Behind each end, spherical coordinates around the end
  point over a hemisphere of directions: ``(2 pi / n_cap) d^3 / 3`` per ray. An isolated
  uniform segment gives ``pi e^2 L + (4 pi / 3) e^3`` (the capsule) exactly; a tapered one
  gives the exact round-cone volume in the limit (the slab part of the round cone is
  star-shaped from the axis, each cap region from its end point).
* Curve: stations are spread uniformly in arc length over all pieces (each ray perpendicular
  to the piece it leaves from), hemispherical caps at the two free ends. At an interior vertex
  turning by theta the slabs of the two pieces overlap on the inner side and leave a wedge
  uncovered on the outer side. For a gentle joint (theta <= THETA_SHARP, e.g. a subdivided
  Catmull-Rom curve) the two cancel by Pappus' theorem up to
  ``theta * integral cos(phi) d(phi)^3 / 3 dphi``, zero for a round cross-section, so nothing
  is added. At a sharp joint the inner overlap is not small (a ray of one piece runs along the
  other's tube), so rays are clipped to their piece's Voronoi region (no other piece of the
  skeleton closer: exact partition, each region star-shaped from its feature) and the outer
  wedge is the lune ``{u . t1 >= 0, u . t2 <= 0}`` of solid angle ``2 theta`` sampled from the
  vertex with cone weights. Non-adjacent pieces always clip (a curve curling back).
* Triangle (thickness e): the Voronoi regions of the triangle split space into the prism over
  its interior, three edge wedges and three vertex lunes. Prism: rays along +n and -n from the
  centroids of ``k^2`` equal sub-triangles, ``(A / k^2) d`` each (``dV = dA dz``). Edge:
  cylindrical coordinates around the edge over the outward half-space, ``dx dphi d^2 / 2``.
  Vertex: the directions with ``u . e1 <= 0`` and ``u . e2 <= 0`` (edges leaving the vertex)
  form a lune of dihedral angle ``pi - alpha`` (solid angle ``2 (pi - alpha)``, the three
  summing to ``4 pi``), sampled on an equal-area (azimuth, z) grid, ``dOmega d^3 / 3`` each. An
  isolated triangle gives the Steiner volume ``2 A e + (pi / 2) P e^2 + (4 pi / 3) e^3``.

Rays are generated in the frame's local coordinates and rotated by the frame matrix every
call, so they are fixed in the skeleton's local frame (section 4.1). ``n_rays`` is a budget
per skeleton, spread over the regions above in proportion to their share of the isolated
skeleton's surface area; the realised count can differ by a few rays.

Root finding: each ray is marched in ``N_MARCH`` equal steps up to a bound ``t_max`` beyond
which the skeleton's own field is exactly 0 (so the ray must have left its territory), then
the first inside-to-outside bracket is refined to the tolerance of ``N_BISECT`` bisections
(step / 2^N_BISECT) by the Illinois method on the continuous inside function
``min(f - c, f_i - max_j f_j)``, which needs 3-6 evaluations instead of 16. A feature thinner
than a step that a ray crosses and re-enters is stepped over (the ray's first *sampled* exit
is kept). Later calls start each ray from its previous length (warm start,
:func:`march_all`): 2 evaluations per ray at rest, ~3-5 per moving ray instead of ~12 (a
bisection where the inside function has a tie plateau); the call after a new blending graph
(fusion, separation) marches cold; ``warm=False`` restores the cold march every call. A
skeleton whose rays would read nothing that changed since (its frame, primitives, kernel and
eps, and every primitive and deformation box within reach of its last lengths, bit for bit)
keeps them instead (:func:`_kept_skeletons`; a cold march
would find the same lengths bit for bit); ``keep=False`` marches every ray every call.

Contact deformations (section 3): the blended field a ray searches is the deformed one (the
layer's :class:`~flesh.layout.DeformTable`, evaluated in the same compiled pass,
:func:`flesh.field.apply_deformations`); territories use the undeformed individual
contributions f_i.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numba as nb
import numpy as np

from flesh.errors import SpecError
from flesh.field import (
    Layer,
    _dist2_to_axis,
    _kernel_sel,
    _point_sdf_sel,
    _prim_sdf_call,
    _segment_sdf_sel,
    _support_bounds,
    apply_deformations,
    point_cell,
)
from flesh.layout import (
    CULL_A,
    CULL_R2,
    CULL_WIDTH,
    DEF_GROUP,
    DEF_HI,
    DEF_KIND,
    DEF_LO,
    INLINED,
    NOT_INLINED,
    MarchWork,
    PartnerKind,
    RayArrays,
    RayParts,
)
from flesh.skeletons import prim_sdf

N_MARCH = 12  # equal steps up to t_max: resolves blended necks down to ~t_max/12 (~e/6)




# The point-candidate table (MarchWork.pts): its rows, each a column of the candidates
_PT_X, _PT_Y, _PT_Z, _PT_RAD, _PT_EPS, _PT_KERN = range(6)
_PT_COLS = (2, 4, 5, 6, 7, 8, 9, 10)  # the kernel row's e, R, coefficients 5-9, 1 / (R - e)
PTS_WIDTH = _PT_KERN + len(_PT_COLS)

_SHARE_MAX = 1.0  # a ray's candidates reach the next ray's start if it is within this
# multiple of the ray's length (the list grows by up to ~(1 + t / R)^3; measured best of
# 0.35-2 on the soft scenes, see docs/speed-history.md)
_SHARE_PT_N = 3  # a point table's list reaches the next rays' ends, up to this many ...
_SHARE_PT_MAX = 2.0  # ... each within this multiple of the ray's length (a point candidate
# costs ~3 ns an evaluation, a gather ~1.5 us: measured best of 1-2 and 3-12 on the substance)
_SHARE_PT_CROWD = 32  # ... when it holds this many candidates (fewer: a gather costs little)

_STALL = 3  # Illinois steps without halving the bracket before one bisection (safeguard)
_STILL = 0.49  # a ray at rest is re-bracketed by +-_STILL tol: one bracket under tol wide
N_BISECT = 16  # step / 2^16: ray length error ~1e-6 e, far below the quadrature error
MIN_RAYS = 8  # fewer rays cannot cover a sphere
_MIN_PHI = 6  # perpendicular rays per station: a hexagon at least
_MIN_CAP = 4  # rays per hemispherical cap
_GOLDEN = (3.0 - math.sqrt(5.0)) * math.pi  # golden angle, rad
THETA_SHARP = 0.35  # rad (20 deg): a curve joint turning more gets Voronoi clipping + a lune;
# gentler joints rely on Pappus' cancellation (see the module docstring)
_MARCH_OVERSHOOT = 3  # a curve piece's ray may stay inside its skeleton beyond t_max
_TIE = 1e-12  # field units: two coincident skeletons' tie goes to the lower index
EPS_FRACTION = 0.9  # |eps_i| <= 0.9 min(e_i, R_i - e_i): iso radius e + eps stays >= 0.1 e
# and the translation stays below the kernel's falloff width, so the support never vanishes

# --------------------------------------------------------------------------------------
# Ray sets in a skeleton's local frame
# --------------------------------------------------------------------------------------


class RaySet:
    """Rays of all skeletons of a layer, in frame-local coordinates (section 4.1).

    Attributes:
        orig: (N, 3) ray origins in the skeleton's frame, m.
        dirs: (N, 3) unit directions in the skeleton's frame.
        weight: (N,) volume weight: the ray contributes ``weight * t**power`` m^3.
        power: (N,) int64 exponent (1: prism column, 2: cylindrical wedge, 3: cone).
        tbase: (N,) m and tscale: (N,) the bound ``t_max = tbase + tscale (R - e + eps)``
            beyond which the skeleton's own field is 0.
        own0, own1: (N,) int64 first and last rows of ``layer.prims`` owning the ray (a curve's
            piece, widened across gentle joints); -1: no clipping. A point of an owned ray counts
            only while no other piece of its skeleton is closer (Voronoi regions of the pieces).
        pstart: (n_skeletons + 1,) int64 offsets of each skeleton's rows in ``layer.prims``.
        skel: (N,) int64 skeleton of each ray (rays of one skeleton are contiguous).
        frame: (N,) int64 frame of each ray.
        start: (n_skeletons + 1,) int64 offsets of each skeleton's rays.
        visit: (N,) int64 the order :func:`march_all` marches the rays in: each skeleton's
            rays (contiguous) as a greedy chain of near neighbours (their end points at the
            thickness e), so that one ray's candidates can serve the next.
    """

    def __init__(self, layer: Layer, n_rays: int):
        parts = []
        counts = np.bincount(layer.prim_skel, minlength=layer.n_skeletons)
        self.pstart = np.concatenate([[0], np.cumsum(counts)]).astype(np.int64)
        if not np.all(np.diff(layer.prim_skel) >= 0):
            raise SpecError("LocalVolumes: layer primitives must be grouped by skeleton")
        for i, sk in enumerate(layer.skeletons):
            rows = layer.prims_local[self.pstart[i]:self.pstart[i + 1]]
            r = skeleton_rays(sk.kind, rows, sk.kernel.e, n_rays)
            for k in ("own0", "own1"):
                r[k] = np.where(r[k] >= 0, r[k] + self.pstart[i], -1)
            parts.append(r)
        cat = lambda k: np.ascontiguousarray(np.concatenate([p[k] for p in parts]))
        self.orig, self.dirs, self.weight = cat("orig"), cat("dirs"), cat("weight")
        self.power = cat("power").astype(np.int64)
        self.own0, self.own1 = cat("own0").astype(np.int64), cat("own1").astype(np.int64)
        self.tbase, self.tscale = cat("tbase"), cat("tscale")
        counts = np.array([len(p["weight"]) for p in parts], dtype=np.int64)
        self.start = np.concatenate([[0], np.cumsum(counts)]).astype(np.int64)
        self.skel = np.repeat(np.arange(layer.n_skeletons, dtype=np.int64), counts)
        self.frame = np.array([s.frame for s in layer.skeletons], dtype=np.int64)[self.skel]
        # the order rays are marched in: each skeleton's as a chain of near neighbours, so a
        # ray's candidates often serve the next (march_all); volumes are summed in ray order
        self.visit = np.empty(self.n, dtype=np.int64)
        seen: dict = {}
        for i, sk in enumerate(layer.skeletons):
            a, b = self.start[i], self.start[i + 1]
            o, d = self.orig[a:b] - self.orig[a], self.dirs[a:b]
            key = (o.tobytes(), d.tobytes(), float(sk.kernel.e))
            if key not in seen:
                seen[key] = _chain(o + float(sk.kernel.e) * d)
            self.visit[a:b] = a + seen[key]

    @property
    def n(self) -> int:
        return len(self.weight)


def _chain(pts: np.ndarray) -> np.ndarray:
    """(n,) int64 a greedy nearest-neighbour chain through the points (n, 3), from the first."""
    n = len(pts)
    d2 = ((pts[:, None, :] - pts[None, :, :]) ** 2).sum(axis=2)
    out = np.zeros(n, dtype=np.int64)
    free = np.ones(n, dtype=bool)
    free[0] = False
    for k in range(1, n):
        row = np.where(free, d2[out[k - 1]], np.inf)
        out[k] = int(np.argmin(row))
        free[out[k]] = False
    return out


def fibonacci_directions(n: int, hemisphere: bool = False) -> np.ndarray:
    """(n, 3) equal-area directions on the unit sphere (or the z >= 0 hemisphere)."""
    k = np.arange(n) + 0.5
    z = 1.0 - k / n if hemisphere else 1.0 - 2.0 * k / n
    rho = np.sqrt(np.maximum(0.0, 1.0 - z * z))
    phi = _GOLDEN * np.arange(n)
    return np.stack([rho * np.cos(phi), rho * np.sin(phi), z], axis=1)


def _perp_basis(u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    a = np.array([1.0, 0.0, 0.0]) if abs(u[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    v = np.cross(u, a)
    v /= np.linalg.norm(v)
    return v, np.cross(u, v)


def _rot_z_to(w: np.ndarray) -> np.ndarray:
    """A rotation matrix taking +z to the unit vector w (columns: v, b, w)."""
    v, b = _perp_basis(w)
    return np.stack([v, b, w], axis=1)


def _rays(orig, dirs, weight, power, tbase, tscale, own=(-1, -1)) -> dict:
    m = len(weight)
    return {
        "own0": np.full(m, own[0], dtype=np.int64),
        "own1": np.full(m, own[1], dtype=np.int64),
        "orig": np.broadcast_to(np.asarray(orig, float), (m, 3)).copy(),
        "dirs": np.asarray(dirs, float).reshape(m, 3),
        "weight": np.asarray(weight, float).reshape(m),
        "power": np.full(m, power, dtype=np.int64),
        "tbase": np.full(m, float(tbase)) if np.ndim(tbase) == 0 else np.asarray(tbase, float),
        "tscale": np.full(m, float(tscale)) if np.ndim(tscale) == 0 else np.asarray(tscale, float),
    }


def _merge(items: list[dict]) -> dict:
    return {k: np.concatenate([it[k] for it in items]) for k in items[0]}


def skeleton_rays(kind: str, rows: np.ndarray, e: float, n_rays: int) -> dict:
    """Rays of one skeleton in its frame (see the module docstring for the weights).

    Args:
        kind: skeleton kind.
        rows: (p, PRIM_WIDTH) the skeleton's local primitives (:func:`flesh.skeletons.primitives`).
        e: kernel thickness, m.
        n_rays: ray budget.

    Returns:
        dict of arrays ``orig, dirs, weight, power, tbase, tscale`` (see :class:`RaySet`).
    """
    if kind == "point":
        d = fibonacci_directions(n_rays)
        return _rays(rows[0, 1:4], d, np.full(n_rays, 4.0 * math.pi / (3.0 * n_rays)), 3, e, 1.0)
    if kind == "triangle":
        return _triangle_rays(rows[0, 1:10].reshape(3, 3), e, n_rays)
    return _polyline_rays(rows, n_rays)


def _polyline_rays(rows: np.ndarray, n_rays: int) -> dict:
    A, B = rows[:, 1:4], rows[:, 4:7]
    ra, rb = rows[:, 10], rows[:, 11]
    vec = B - A
    L = np.linalg.norm(vec, axis=1)
    u = vec / L[:, None]
    s_ = (ra - rb) / L
    c2 = 1.0 - s_ * s_  # cos^2 of the half-angle; t_max bound (rmax + R - e + eps) / c^2
    rmax = np.maximum(ra, rb)
    tb, ts = rmax / c2, 1.0 / c2
    npc = len(L)
    Ltot = float(L.sum())
    rm = 0.5 * (ra + rb)
    lateral = float(np.sum(2.0 * math.pi * rm * L))
    capa, capb = 2.0 * math.pi * ra[0] ** 2, 2.0 * math.pi * rb[-1] ** 2
    # interior vertices: turning angle theta, lune of solid angle 2 theta
    theta = np.arccos(np.clip(np.einsum("ij,ij->i", u[:-1], u[1:]), -1.0, 1.0))
    sharp = theta > THETA_SHARP
    lunes = np.where(sharp, 2.0 * theta * rb[:-1] ** 2, 0.0)
    lo = np.array([p - 1 if p > 0 and not sharp[p - 1] else p for p in range(npc)])
    hi = np.array([p + 1 if p < npc - 1 and not sharp[p] else p for p in range(npc)])
    own = (lambda a, b: (int(lo[a]), int(hi[b]))) if npc > 1 else (lambda a, b: (-1, -1))
    S = lateral + capa + capb + float(lunes.sum())
    n_ca = max(_MIN_CAP, int(round(n_rays * capa / S)))
    n_cb = max(_MIN_CAP, int(round(n_rays * capb / S)))
    n_lune = [max(1, int(round(n_rays * a / S))) if sh else 0
              for sh, a in zip(sharp, lunes, strict=True)]
    n_lat = max(_MIN_PHI, n_rays - n_ca - n_cb - sum(n_lune))
    r_mean = lateral / (2.0 * math.pi * Ltot)
    # square-ish cells: arc spacing 2 pi r / n_phi ~ station spacing Ltot / n_st
    n_phi = max(_MIN_PHI, int(round(math.sqrt(n_lat * 2.0 * math.pi * r_mean / Ltot))))
    n_st = max(1, int(round(n_lat / n_phi)))
    out = []
    edges = np.concatenate([[0.0], np.cumsum(L)])
    s_st = (np.arange(n_st) + 0.5) * Ltot / n_st
    piece = np.clip(np.searchsorted(edges, s_st, side="right") - 1, 0, npc - 1)
    w_slab = (Ltot / n_st) * (2.0 * math.pi / n_phi) / 2.0
    bases = [_perp_basis(ui) for ui in u]
    for j in range(n_st):
        p = piece[j]
        o = A[p] + (s_st[j] - edges[p]) * u[p]
        v, b = bases[p]
        phi = 2.0 * math.pi * (np.arange(n_phi) + (j * 0.618033988749895) % 1.0) / n_phi
        d = np.cos(phi)[:, None] * v + np.sin(phi)[:, None] * b
        out.append(_rays(o, d, np.full(n_phi, w_slab), 2, tb[p], ts[p], own(p, p)))
    hem_a = fibonacci_directions(n_ca, hemisphere=True) @ _rot_z_to(-u[0]).T
    hem_b = fibonacci_directions(n_cb, hemisphere=True) @ _rot_z_to(u[-1]).T
    out.append(_rays(A[0], hem_a, np.full(n_ca, 2.0 * math.pi / (3.0 * n_ca)), 3, tb[0], ts[0],
                     own(0, 0)))
    out.append(_rays(B[-1], hem_b, np.full(n_cb, 2.0 * math.pi / (3.0 * n_cb)), 3, tb[-1],
                     ts[-1], own(npc - 1, npc - 1)))
    for p in range(npc - 1):  # lune {u.t1 >= 0, u.t2 <= 0} left by the two slabs at vertex p+1
        if n_lune[p] == 0:
            continue
        t1, t2, th = u[p], u[p + 1], float(theta[p])
        ax = np.cross(t1, t2)
        ax /= np.linalg.norm(ax)
        w0 = np.cross(ax, t1)  # _|_ t1 and ax, with w0 . t2 < 0
        if np.dot(w0, t2) > 0:
            w0 = -w0
        n_psi = max(1, int(round(math.sqrt(n_lune[p] * th / 2.0))))
        n_z = max(1, int(round(n_lune[p] / n_psi)))
        psi = th * (np.arange(n_psi) + 0.5) / n_psi
        z = -1.0 + 2.0 * (np.arange(n_z) + 0.5) / n_z
        PS, Z = np.meshgrid(psi, z, indexing="ij")
        rho = np.sqrt(1.0 - Z * Z)
        d = (rho * np.cos(PS))[..., None] * w0 + (rho * np.sin(PS))[..., None] * t1 \
            + Z[..., None] * ax
        w = 2.0 * th / (n_psi * n_z) / 3.0
        out.append(_rays(B[p], d.reshape(-1, 3), np.full(n_psi * n_z, w), 3,
                         max(tb[p], tb[p + 1]), max(ts[p], ts[p + 1]), own(p, p + 1)))
    return _merge(out)


def _triangle_rays(P: np.ndarray, e: float, n_rays: int) -> dict:
    n = np.cross(P[1] - P[0], P[2] - P[0])
    area = 0.5 * np.linalg.norm(n)
    n = n / (2.0 * area)
    L = np.array([np.linalg.norm(P[(i + 1) % 3] - P[i]) for i in range(3)])
    S = 2.0 * area + math.pi * e * L.sum() + 4.0 * math.pi * e * e  # isolated surface area
    out = []
    # prism: k^2 equal sub-triangles, rays along +n and -n from their centroids
    k = max(1, int(round(math.sqrt(n_rays * 2.0 * area / S / 2.0))))
    cents = []
    for i in range(k):
        for j in range(k - i):
            a, b = (i + 1 / 3) / k, (j + 1 / 3) / k  # upward sub-triangle
            cents.append((a, b))
            if i + j < k - 1:
                cents.append(((i + 2 / 3) / k, (j + 2 / 3) / k))  # downward one
    cents = np.array(cents)
    st = P[0] + cents[:, :1] * (P[1] - P[0]) + cents[:, 1:] * (P[2] - P[0])
    wp = area / len(st)
    for sign in (1.0, -1.0):
        out.append(_rays(st, np.tile(sign * n, (len(st), 1)), np.full(len(st), wp), 1, e, 1.0))
    # edges: half-cylinders around each edge, over its outward side
    for i in range(3):
        a, b = P[i], P[(i + 1) % 3]
        t = (b - a) / L[i]
        m = np.cross(t, n)  # in-plane, perpendicular to the edge
        if np.dot(m, P[(i + 2) % 3] - a) > 0:
            m = -m
        n_edge = max(4, n_rays * math.pi * e * L[i] / S)
        n_s = max(1, int(round(math.sqrt(n_edge * L[i] / (math.pi * e)))))
        n_phi = max(2, int(round(n_edge / n_s)))
        phi = -0.5 * math.pi + math.pi * (np.arange(n_phi) + 0.5) / n_phi
        d = np.cos(phi)[:, None] * m + np.sin(phi)[:, None] * n
        w = (L[i] / n_s) * (math.pi / n_phi) / 2.0
        for j in range(n_s):
            o = a + (j + 0.5) / n_s * (b - a)
            out.append(_rays(o, d, np.full(n_phi, w), 2, e, 1.0))
    # vertices: lunes u.e1 <= 0, u.e2 <= 0, equal-area (azimuth about n, z = u.n) grid
    for i in range(3):
        v = P[i]
        e1 = (P[(i + 1) % 3] - v) / L[i]
        e2 = (P[(i + 2) % 3] - v) / L[(i + 2) % 3]
        alpha = math.acos(float(np.clip(np.dot(e1, e2), -1.0, 1.0)))
        width = math.pi - alpha  # dihedral angle of the lune
        # the lune's azimuths run from the outward normal of edge e1 to that of edge e2
        m1 = np.cross(e1, n)
        if np.dot(m1, e2) > 0:
            m1 = -m1
        b1 = -e1  # rotating m1 toward -e1 sweeps the lune, reaching m2 _|_ e2 at pi - alpha
        n_v = max(_MIN_CAP, n_rays * 2.0 * width * e * e / S)
        n_psi = max(1, int(round(math.sqrt(n_v * width / 2.0))))
        n_z = max(2, int(round(n_v / n_psi)))
        psi = width * (np.arange(n_psi) + 0.5) / n_psi
        z = -1.0 + 2.0 * (np.arange(n_z) + 0.5) / n_z
        PS, Z = np.meshgrid(psi, z, indexing="ij")
        rho = np.sqrt(1.0 - Z * Z)
        d = (rho * np.cos(PS))[..., None] * m1 + (rho * np.sin(PS))[..., None] * b1 \
            + Z[..., None] * n
        w = width * 2.0 / (n_psi * n_z) / 3.0
        out.append(_rays(v, d.reshape(-1, 3), np.full(n_psi * n_z, w), 3, e, 1.0))
    return _merge(out)


# --------------------------------------------------------------------------------------
# Compiled ray marching
# --------------------------------------------------------------------------------------


@nb.njit(cache=True, **INLINED, error_model="numpy")
def _owned(px, py, pz, own0, own1, p_lo, p_hi, prims):
    """Voronoi clipping: ``min_{q not in own0..own1} sdf_q - min_{own} sdf`` (m), >= 0 where
    no piece of the skeleton outside rows own0..own1 is closer to P; +inf if unclipped."""
    if own0 < 0:
        return np.inf
    so = np.inf
    for q in range(own0, own1 + 1):
        so = min(so, prim_sdf(prims[q], px, py, pz)[0])
    other = np.inf
    for q in range(p_lo, p_hi):
        if q < own0 or q > own1:
            other = min(other, prim_sdf(prims[q], px, py, pz)[0])
    return other - so


@nb.njit(cache=True, **NOT_INLINED, error_model="numpy")
def _ray_candidates(px, py, pz, sl, pad, s0, part_skel_group, L, skel_slot, W):
    """Gather the candidates of a ray's evaluations near P into ``W.cand`` / ``W.cstate`` /
    ``W.cpt`` (:class:`~flesh.layout.MarchWork`): the primitives of P's culling cell with a
    slot whose bounding capsule grown by ``pad`` (m) holds P, in the cell's (increasing)
    order, and whether a listed skeleton below / above slot ``sl`` is in the cell at all;
    point candidates also into ``W.pts`` (:func:`_point_table`).

    One walk over the cell (the pass :func:`_inside` would make at every evaluation) serves
    every evaluation of the ray within ``pad`` of P in the same cell (:func:`_candidates_hold`):
    the distance to a capsule's axis changes by at most the distance moved, so every
    primitive not culled there is listed (as :func:`flesh.field.cell_candidates`; the test
    grows every capsule by the pad on the grid's largest radius ``W.cpt[4]``, a superset).
    Each entry's capsule is read from ``W.caps``, one row per primitive: the grid's per-entry
    copies (``L.sph``, 64 bytes an entry; a crowd's grid lists each point in dozens of cells)
    are megabytes that every gather would read from beyond the L2 cache.

    Behind a call, not inlined: once per ray the call costs nothing measurable, and an
    inlined copy made the march's first compilation seconds longer (docs/speed-history.md).
    """
    c = point_cell(px, py, pz, L)
    n = 0
    lo = 0
    hi = 0
    if c >= 0:
        t0, t1 = L.cell_start[c], L.cell_start[c + 1]
        # (r + pad)^2 <= r^2 + pad (2 r_max + pad): a superset without a root per entry
        grow = pad * (2.0 * W.cpt[4] + pad) * (1.0 + 1e-9)
        if W.cstate[9] != 0:  # a crowd of points (_point_part): their capsules are balls
            n, lo, hi = _scan_cell(px, py, pz, t0, t1, sl, grow, L, skel_slot, W, True)
        else:
            n, lo, hi = _scan_cell(px, py, pz, t0, t1, sl, grow, L, skel_slot, W, False)
        if lo == 0 or hi == 0:  # rare in a crowd: a side only culled skeletons may hold
            for t in range(t0, t1):
                j = skel_slot[L.prim_skel[L.cell_items[t]]]
                lo |= (j >= 0) & (j < sl)
                hi |= j > sl
    W.cstate[0], W.cstate[1], W.cstate[2], W.cstate[3] = n, c, lo, hi
    W.cpt[0], W.cpt[1], W.cpt[2], W.cpt[3] = px, py, pz, pad
    if W.cstate[9] != 0:
        W.cstate[4] = _crowd_table(n, sl, L, skel_slot, W)
    else:
        W.cstate[4] = _point_table(n, sl, s0, part_skel_group, L, skel_slot, W)


@nb.njit(cache=True, **INLINED, error_model="numpy")
def _scan_cell(px, py, pz, t0, t1, sl, grow, L, skel_slot, W, balls):
    """:func:`_ray_candidates`' walk over the cell entries ``t0:t1``, without branches: an
    entry is written, then counted if it has a slot and its capsule (one row of the
    primitive's own, grown by ``grow``) holds P. With ``balls`` (every primitive of the part
    a point, ``W.cstate[9]``) a capsule is a ball: the clamp of :func:`_dist2_to_axis` gives
    0 for it, so the squared distance without it is the same bits (an entry of another part
    has no slot and is not counted whatever its shape). Returns (n, lo, hi)."""
    n = 0
    lo = 0
    hi = 0
    caps = W.caps
    for t in range(t0, t1):
        p = L.cell_items[t]
        j = skel_slot[L.prim_skel[p]]
        if balls:
            dx, dy, dz = px - caps[p, CULL_A], py - caps[p, CULL_A + 1], pz - caps[p, CULL_A + 2]
            d2 = dx * dx + dy * dy + dz * dz
        else:
            d2 = _dist2_to_axis(px, py, pz, caps[p])
        keep = (d2 < caps[p, CULL_R2] + grow) & (j >= 0)
        lo |= keep & (j < sl)
        hi |= keep & (j > sl)
        W.cand[n] = p
        n += keep
    return n, lo, hi


@nb.njit(cache=True, **INLINED, error_model="numpy")
def _crowd_table(n, sl, L, skel_slot, W):
    """:func:`_point_table` for a part whose skeletons are each one point primitive of one
    kind-0 kernel, in increasing order, and one group (``W.cstate[9]``, :func:`_point_part`):
    the candidates need no checks, their slots increase with their index (the first not
    below ``sl`` found by bisection) and the table holds the centres, radii and eps only.
    Returns 1."""
    T = W.pts
    cand, prims, prim_skel, eps = W.cand, L.prims, L.prim_skel, L.eps
    a, b = 0, n  # the first candidate whose slot is not below sl: in [a, b]
    while a < b:
        m = (a + b) >> 1
        if skel_slot[prim_skel[cand[m]]] < sl:
            a = m + 1
        else:
            b = m
    W.cstate[5] = a
    W.cstate[6] = 1 if a < n and skel_slot[prim_skel[cand[a]]] == sl else 0
    X, Y, Z, RAD, EPS = T[_PT_X], T[_PT_Y], T[_PT_Z], T[_PT_RAD], T[_PT_EPS]
    for t in range(n):
        p = cand[t]
        X[t], Y[t], Z[t], RAD[t] = prims[p, 1], prims[p, 2], prims[p, 3], prims[p, 10]
        EPS[t] = eps[prim_skel[p]]
    return 1


@nb.njit(cache=True, **INLINED, error_model="numpy")
def _point_table(n, sl, s0, part_skel_group, L, skel_slot, W):
    """Copy the candidates ``W.cand[:n]`` into ``W.pts`` column by column when every one is
    a point primitive of a piecewise-polynomial kernel (kind 0) and their slots increase
    (one primitive per skeleton), so that :func:`_point_sums` reads contiguous vectors and
    finds the skeletons below and above slot ``sl`` as two runs (``W.cstate[5]`` splits
    them); the kernel columns only if the part's skeletons have more than one kernel
    (``W.cstate[7]``, :func:`_one_kernel`). Returns 1 if so, else 0 (:func:`_general_sums`
    then reads the packed rows)."""
    T = W.pts
    one = W.cstate[7]
    last = -1
    split = n
    W.cstate[6] = 0
    for t in range(n):
        p = W.cand[t]
        s = L.prim_skel[p]
        j = skel_slot[s]
        if L.prims[p, 0] != 0.0 or L.kern[s, 0] != 0.0 or j <= last:
            return 0
        if j >= sl and split == n:
            split = t
            W.cstate[6] = 1 if j == sl else 0
        last = j
        W.pgroup[t] = part_skel_group[s0 + j]
        T[_PT_X, t], T[_PT_Y, t], T[_PT_Z, t] = L.prims[p, 1], L.prims[p, 2], L.prims[p, 3]
        T[_PT_RAD, t] = L.prims[p, 10]
        T[_PT_EPS, t] = L.eps[s]
        if one == 0:  # else every candidate has the part's one kernel (_one_kernel)
            for a in range(_PT_KERN, PTS_WIDTH):
                T[a, t] = L.kern[s, _PT_COLS[a - _PT_KERN]]
    W.cstate[5] = split
    return 1


@nb.njit(cache=True, **INLINED, error_model="numpy")
def _point_value(dx, dy, dz, rad, eps, e, rr, k5, k6, k7, k8, k9, inv):
    """A point candidate's field value at offset (dx, dy, dz) from its centre: ``prim_sdf``
    of a point and :func:`flesh.field._kernel_sel` of kind 0 in the same operations (the
    same values), without branches (selects), so that the loops below vectorise."""
    r = math.sqrt(dx * dx + dy * dy + dz * dz) - rad + e - eps
    r = r if r > 0.0 else 0.0
    s = (rr - r) * inv
    s2 = s * s
    v = k7 + k8 * r * r + k9 * r * r * r if r < e else k5 * s2 * s + k6 * s2 * s2
    return 0.0 if r >= rr else v


@nb.njit(cache=True, **INLINED, error_model="numpy")
def _point_values(px, py, pz, T, n, out):
    """Each point candidate's field value at P into ``out[:n]`` (:func:`_point_value`), in
    one loop over contiguous columns (LLVM vectorises it)."""
    X, Y, Z, RAD, EPS = T[_PT_X], T[_PT_Y], T[_PT_Z], T[_PT_RAD], T[_PT_EPS]
    E, RR, K5, K6, K7, K8, K9, INV = (T[_PT_KERN], T[_PT_KERN + 1], T[_PT_KERN + 2],
                                      T[_PT_KERN + 3], T[_PT_KERN + 4], T[_PT_KERN + 5],
                                      T[_PT_KERN + 6], T[_PT_KERN + 7])
    for t in range(n):
        out[t] = _point_value(px - X[t], py - Y[t], pz - Z[t], RAD[t], EPS[t], E[t], RR[t],
                              K5[t], K6[t], K7[t], K8[t], K9[t], INV[t])


@nb.njit(cache=True, **INLINED, error_model="numpy")
def _point_values_one(px, py, pz, T, n, out, k):
    """:func:`_point_values` when every candidate has the kernel row ``k`` (the table then
    holds no kernel columns): the same values, five columns read instead of thirteen."""
    X, Y, Z, RAD, EPS = T[_PT_X], T[_PT_Y], T[_PT_Z], T[_PT_RAD], T[_PT_EPS]
    e, rr, k5, k6, k7, k8, k9, inv = k[2], k[4], k[5], k[6], k[7], k[8], k[9], k[10]
    for t in range(n):
        out[t] = _point_value(px - X[t], py - Y[t], pz - Z[t], RAD[t], EPS[t], e, rr, k5, k6,
                              k7, k8, k9, inv)


@nb.njit(cache=True, **INLINED, error_model="numpy")
def _run_max(v, t0, t1, m):
    """max(m, v[t0:t1]) in four interleaved chains (a maximum is exact in any order)."""
    m0 = m1 = m2 = m3 = m
    t = t0
    while t + 4 <= t1:
        m0 = max(m0, v[t])
        m1 = max(m1, v[t + 1])
        m2 = max(m2, v[t + 2])
        m3 = max(m3, v[t + 3])
        t += 4
    while t < t1:
        m0 = max(m0, v[t])
        t += 1
    return max(max(m0, m1), max(m2, m3))


@nb.njit(cache=True, **INLINED, error_model="numpy")
def _candidates_hold(px, py, pz, L, W):
    """True if the gathered candidates serve P: same cell, within their pad of where they
    were gathered (outside the grid every point has none). Another cell's point is not
    served even within the pad: the grid lists a primitive only in the cells its support's
    box meets, so P's cell may lack one whose support holds a point just outside it."""
    c = W.cstate[1]
    if c == -2 or point_cell(px, py, pz, L) != c:
        return False
    dx, dy, dz = px - W.cpt[0], py - W.cpt[1], pz - W.cpt[2]
    return c < 0 or dx * dx + dy * dy + dz * dz <= W.cpt[3] * W.cpt[3]


@nb.njit(cache=True, **INLINED, error_model="numpy")
def _general_sums(px, py, pz, sl, s0, part_skel_group, L, skel_slot, cand, n, gsum, lo_max,
                  hi_max):
    """:func:`_inside`'s pass over any candidates (packed rows): the group sums into
    ``gsum``; returns (f_s, lo_max, hi_max) grown by this pass."""
    fs = 0.0
    prims, prim_skel, kern, eps = L.prims, L.prim_skel, L.kern, L.eps
    cur = -1
    cur_sd = 0.0
    for t in range(n + 1):
        s = -1
        p = 0
        if t < n:
            p = cand[t]
            s = prim_skel[p]
        if s != cur and cur >= 0:  # the previous skeleton ends: min over its primitives
            row = kern[cur]
            v = _kernel_sel(row, cur_sd + row[2] - eps[cur])[0]
            jc = skel_slot[cur]
            gsum[part_skel_group[s0 + jc]] += v
            if jc == sl:
                fs = v
            elif jc < sl:
                lo_max = max(lo_max, v)
            else:
                hi_max = max(hi_max, v)
        if s < 0:
            break
        prim = prims[p]
        if prim[0] == 0.0:
            r = _point_sdf_sel(prim, px, py, pz)[0]
        elif prim[0] == 1.0:
            r = _segment_sdf_sel(prim, px, py, pz)[0]
        else:
            r = _prim_sdf_call(prim, px, py, pz)[0]
        take = s != cur or r < cur_sd
        cur = s
        cur_sd = r if take else cur_sd
    return fs, lo_max, hi_max


@nb.njit(cache=True, **INLINED, error_model="numpy")
def _point_sums(px, py, pz, sl, ng, n, W, gsum, lo_max, hi_max, kern):
    """:func:`_general_sums` over a table of point candidates (:func:`_point_table`): the
    values first (:func:`_point_values`), the group sums in the same order, and the
    territory's maxima over the runs below and above slot ``sl``."""
    val = W.pval
    if W.cstate[7] != 0:  # one kernel in the part: the row of its first skeleton
        _point_values_one(px, py, pz, W.pts, n, val, kern[W.cstate[8]])
    else:
        _point_values(px, py, pz, W.pts, n, val)
    if ng == 1:  # one group: the sum in a register, in the list's order
        acc = 0.0
        for t in range(n):
            acc += val[t]
        gsum[0] = acc
    else:
        for t in range(n):
            gsum[W.pgroup[t]] += val[t]
    k, own = W.cstate[5], W.cstate[6]  # val[:k] are below sl, val[k] is sl's own if listed
    fs = val[k] if own else 0.0
    return fs, _run_max(val, 0, k, lo_max), _run_max(val, k + own, n, hi_max)


@nb.njit(cache=True, **INLINED, error_model="numpy")
def _inside(px, py, pz, sl, s0, ng, adj, part_skel_group, gslot, deformed, c, L, skel_slot, D,
            W):
    """The inside function ``min(f - c, f_s - max_j f_j)`` of a ray of skeleton slot ``sl``
    (section 4.1): the part's deformed blended field against c, and the territory of the
    undeformed individual contributions.

    One pass over the ray's candidates (``W.cand``, :func:`_ray_candidates`, valid at P),
    values only (no gradient is needed here): each skeleton's contribution (the minimum over
    its primitives, contiguous in the list) goes into its group's sum, and into the largest
    contribution of the others, kept apart for those below and above ``sl`` (the tie rule
    subtracts ``_TIE`` from the first): ``fs - v - tie`` is monotone in v, so the territory
    is the same minimum over every listed skeleton as a pass over stored values gives. A
    listed skeleton of P's cell whose support misses P counts with 0 (``W.cstate[2:4]``); a
    candidate whose support misses P adds an exact 0, so the sums are those of a walk over
    the cell that skips culled primitives. Point candidates are read from their table
    (:func:`_point_sums`), others from the packed rows (:func:`_general_sums`).
    """
    gsum, ggrad = W.gsum, W.ggrad
    for a in range(ng):
        gsum[a] = 0.0
    # the largest contribution of a listed skeleton below sl, above sl
    lo_max = 0.0 if W.cstate[2] != 0 else -np.inf
    hi_max = 0.0 if W.cstate[3] != 0 else -np.inf
    n = W.cstate[0]
    if W.cstate[4] != 0:
        fs, lo_max, hi_max = _point_sums(px, py, pz, sl, ng, n, W, gsum, lo_max, hi_max,
                                         L.kern)
    else:
        fs, lo_max, hi_max = _general_sums(px, py, pz, sl, s0, part_skel_group, L, skel_slot,
                                           W.cand, n, gsum, lo_max, hi_max)
    g = min(fs - lo_max - _TIE, fs - hi_max - 0.0)  # 0-valued j never decide
    if deformed:  # section 3: the deformed group sums (their gradients are not needed)
        for a in range(ng):
            ggrad[a, 0] = 0.0
            ggrad[a, 1] = 0.0
            ggrad[a, 2] = 0.0
        apply_deformations(px, py, pz, c, L, gslot, D, gsum, ggrad)
    best = gsum[0] if ng == 1 else _hood_max(gsum, adj, ng, W.gnz)
    return min(g, best - c)


@nb.njit(cache=True, **INLINED, error_model="numpy")
def _hood_max(gsum, adj, ng, nz):
    """Section 5.1's blend: the largest closed-neighbourhood sum ``max_a sum_b adj[b, a]
    gsum[b]`` (``adj`` flat (ng * ng,)), each sum over the non-zero ``gsum[b]`` only, in
    increasing b (listed into ``nz``): the terms left out are exact zeros, so the sums and
    their maximum are the dense loop's bit for bit, at ng |nz| products instead of ng^2 (a
    ray's point sees one or two of the humanoid's 16 groups)."""
    m = 0
    for b in range(ng):
        if gsum[b] != 0.0:
            nz[m] = b
            m += 1
    best = -np.inf
    for a in range(ng):
        acc = 0.0
        for t in range(m):
            b = nz[t]
            acc += adj[b * ng + a] * gsum[b]
        if acc > best:
            best = acc
    return best


# The search along one ray (section 4.1) is a small state machine with a single evaluation
# site, so the inside function is compiled into the march once: a row of ``_Q_*`` columns
# (one per ray, in the caller's work buffer) carries the search between evaluations, and
# each phase's transition is a function of its own.
_Q_PHASE = 0  # one of the _PH_* codes below
_Q_TN = 1  # where the next evaluation is, m along the ray
_Q_LO, _Q_GLO = 2, 3  # the bracket's inside end (m) and g there
_Q_HI, _Q_GHI = 4, 5  # its outside end and g there
_Q_STEP = 6  # the warm search's current step, m
_Q_SIDE = 7  # Illinois: the end moved last (+1 lo, -1 hi, 0 none)
_Q_WIDTH = 8  # the bracket width at the last halving, m
_Q_STALL = 9  # refinements since the bracket last halved
_Q_IT = 10  # refinements
_Q_K = 11  # cold march: steps taken
_Q_T = 12  # the result, m (valid once the phase is _PH_DONE)
SEARCH_WIDTH = 13
_PH_ORIGIN, _PH_COLD, _PH_WARM_LO, _PH_WARM_HI, _PH_REFINE, _PH_BACK, _PH_DONE = range(7)


@nb.njit(cache=True, **NOT_INLINED, error_model="numpy")
def _search_start(q, warm, tp, delta, tlim):
    """Reset the search row ``q``: from the warm bracket's lower end ``tp - delta`` when the
    previous length ``tp`` (m) is usable, else from the origin (a cold march)."""
    for a in range(SEARCH_WIDTH):
        q[a] = 0.0
    if warm and tp > 0.0 and tp <= tlim and tp - delta > 0.0:
        q[_Q_PHASE] = _PH_WARM_LO
        q[_Q_TN] = tp - delta


@nb.njit(cache=True, **NOT_INLINED, error_model="numpy")
def _search_done(q, t):
    q[_Q_PHASE] = _PH_DONE
    q[_Q_T] = t


@nb.njit(cache=True, **NOT_INLINED, error_model="numpy")
def _bracketed(q, tn, g):
    """The first outside point ``tn`` after an inside one: refinement starts."""
    q[_Q_HI], q[_Q_GHI], q[_Q_PHASE] = tn, g, _PH_REFINE
    q[_Q_WIDTH] = q[_Q_HI] - q[_Q_LO]


@nb.njit(cache=True, **NOT_INLINED, error_model="numpy")
def _back_step(q, h):
    """Step the warm search backward from its outside end, doubling up to h; back at the
    origin it becomes a cold march."""
    q[_Q_STEP] = min(2.0 * q[_Q_STEP], h)
    q[_Q_TN] = q[_Q_HI] - q[_Q_STEP]
    if q[_Q_TN] <= 0.0:
        q[_Q_PHASE] = _PH_ORIGIN
        q[_Q_TN] = 0.0


@nb.njit(cache=True, **NOT_INLINED, error_model="numpy")
def _after_search(q, g, tp, delta, h, tlim, kmax):
    """Advance a bracketing phase (origin, cold march, warm ends, backward search) with
    ``g`` at ``q[_Q_TN]``. Returns True when a bracket was just found (refinement next)."""
    ph = q[_Q_PHASE]
    tn = q[_Q_TN]
    if ph == _PH_ORIGIN:
        if g < 0.0:
            _search_done(q, 0.0)  # the origin is outside its territory
        else:
            q[_Q_LO], q[_Q_GLO], q[_Q_K], q[_Q_PHASE] = 0.0, g, 1.0, _PH_COLD
            q[_Q_TN] = h
        return False
    if ph == _PH_COLD:
        if g < 0.0:
            _bracketed(q, tn, g)
            return True
        q[_Q_LO], q[_Q_GLO] = tn, g
        q[_Q_K] += 1.0
        if q[_Q_K] > kmax:
            _search_done(q, q[_Q_LO])  # still inside at t_lim
        else:
            q[_Q_TN] = q[_Q_K] * h
        return False
    if ph == _PH_WARM_LO:
        q[_Q_STEP] = 2.0 * delta
        if g < 0.0:  # moved inward by more than delta: search backward
            q[_Q_HI], q[_Q_GHI], q[_Q_PHASE] = tn, g, _PH_BACK
            _back_step(q, h)
        else:
            q[_Q_LO], q[_Q_GLO], q[_Q_PHASE] = tn, g, _PH_WARM_HI
            q[_Q_TN] = min(tp + delta, tlim)
        return False
    if ph == _PH_BACK:
        if g < 0.0:
            q[_Q_HI], q[_Q_GHI] = tn, g
            _back_step(q, h)
            return False
        q[_Q_LO], q[_Q_GLO], q[_Q_PHASE] = tn, g, _PH_REFINE
        q[_Q_WIDTH] = q[_Q_HI] - q[_Q_LO]
        return True
    # _PH_WARM_HI: the upper end, then a forward search in doubling steps
    if g < 0.0:
        _bracketed(q, tn, g)
        return True
    q[_Q_LO], q[_Q_GLO] = tn, g
    if tn >= tlim:
        _search_done(q, tlim)
    else:
        q[_Q_STEP] = min(2.0 * q[_Q_STEP], h)
        q[_Q_TN] = min(tn + q[_Q_STEP], tlim)
    return False


@nb.njit(cache=True, **NOT_INLINED, error_model="numpy")
def _illinois(q, g):
    """Refinement: move the end on ``g``'s side to ``q[_Q_TN]``, halving the stale end's g
    when the same end moves twice (Illinois); count stalls (no halving of the bracket)."""
    tn = q[_Q_TN]
    if g >= 0.0:
        q[_Q_LO], q[_Q_GLO] = tn, g
        if q[_Q_SIDE] == 1.0:
            q[_Q_GHI] *= 0.5
        q[_Q_SIDE] = 1.0
    else:
        q[_Q_HI], q[_Q_GHI] = tn, g
        if q[_Q_SIDE] == -1.0:
            q[_Q_GLO] *= 0.5
        q[_Q_SIDE] = -1.0
    q[_Q_IT] += 1.0
    if q[_Q_HI] - q[_Q_LO] <= 0.5 * q[_Q_WIDTH]:
        q[_Q_WIDTH] = q[_Q_HI] - q[_Q_LO]
        q[_Q_STALL] = 0.0
    else:
        q[_Q_STALL] += 1.0


@nb.njit(cache=True, **NOT_INLINED, error_model="numpy")
def _next_estimate(q, tol, n_bisect):
    """Close the bracket (length: its midpoint) once within ``tol`` or after 2 n_bisect
    refinements; else the next point: the Illinois estimate nudged by 0.4 tol toward the
    stale end (so that, once accurate, the next evaluation closes the bracket), or a
    bisection when g is flat (a tie of coincident skeletons) or the bracket stalls."""
    lo, hi = q[_Q_LO], q[_Q_HI]
    if hi - lo <= tol or q[_Q_IT] >= 2 * n_bisect:
        _search_done(q, 0.5 * (lo + hi))
        return
    glo, ghi = q[_Q_GLO], q[_Q_GHI]
    den = glo - ghi
    # an end on a tie plateau (g exactly 0 or -_TIE over an interval: coincident or saturated
    # contributions) leaves the Illinois estimate at that end: bisect
    if den > 0.0 and q[_Q_STALL] < _STALL and glo > 2.0 * _TIE and ghi < -2.0 * _TIE:
        tn = lo + (hi - lo) * q[_Q_GLO] / den
        tn += 0.4 * tol * q[_Q_SIDE]
    else:
        tn = 0.5 * (lo + hi)
        q[_Q_STALL] = 0.0
    q[_Q_TN] = min(max(tn, lo + 0.25 * tol), hi - 0.25 * tol)


@nb.njit(cache=True, **INLINED, error_model="numpy")
def _ray_world(r, R, frame_pos, frame_mat):
    """Ray ``r``'s world origin and direction: its frame's pose applied to the local ray."""
    f = R.frame[r]
    M = frame_mat[f]
    lx, ly, lz = R.orig[r, 0], R.orig[r, 1], R.orig[r, 2]
    ox = M[0, 0] * lx + M[0, 1] * ly + M[0, 2] * lz + frame_pos[f, 0]
    oy = M[1, 0] * lx + M[1, 1] * ly + M[1, 2] * lz + frame_pos[f, 1]
    oz = M[2, 0] * lx + M[2, 1] * ly + M[2, 2] * lz + frame_pos[f, 2]
    lx, ly, lz = R.dirs[r, 0], R.dirs[r, 1], R.dirs[r, 2]
    ux = M[0, 0] * lx + M[0, 1] * ly + M[0, 2] * lz
    uy = M[1, 0] * lx + M[1, 1] * ly + M[1, 2] * lz
    uz = M[2, 0] * lx + M[2, 1] * ly + M[2, 2] * lz
    return ox, oy, oz, ux, uy, uz


@nb.njit(cache=True, **INLINED, error_model="numpy")
def _warm_bracket(tp, dt, tol, h):
    """The warm search's centre and half-width (m) from the previous length ``tp`` and its
    last signed change ``dt``: a ray that moved by less than half the tolerance (its length
    is the last bracket's midpoint, within tol / 2 of the crossing) is re-bracketed by
    ``[tp - _STILL tol, tp + _STILL tol]``, which closes at once if the crossing stayed there
    (2 evaluations, and the same length: a ray at rest stays at rest instead of jittering by
    its tolerance from call to call); a moving one is bracketed around the extrapolated
    ``tp + dt`` by half its last change (the change's own change is far smaller)."""
    d = abs(dt)
    if d <= 0.5 * tol:
        return tp, _STILL * tol
    return tp + dt, min(0.5 * d + 0.5 * tol, 0.5 * h)


@nb.njit(cache=True, **INLINED, error_model="numpy")
def _march_ray(r, p, s0, ng, adj, P, R, frame_pos, frame_mat, c, n_march, n_bisect, warm,
               t_io, dt_io, W, L, D, share):
    """The length of ray ``r`` of part ``p`` (:func:`march_all`), m; candidates gathered
    here serve at least ``share`` (m) around their point (the next ray's start)."""
    s = R.skel[r]
    sl = W.skel_slot[s]
    ox, oy, oz, ux, uy, uz = _ray_world(r, R, frame_pos, frame_mat)
    o0, o1, p_lo, p_hi = R.own0[r], R.own1[r], R.pstart[s], R.pstart[s + 1]
    kern = L.kern
    ks = kern[s, 3]  # stiffness: converts the clipping distance (m) to field units
    tmax = R.tbase[r] + R.tscale[r] * (kern[s, 4] - kern[s, 2] + L.eps[s])
    h = tmax / n_march
    if not h > 0.0:
        return 0.0
    kmax = _MARCH_OVERSHOOT * n_march
    tol = h * 0.5 ** n_bisect
    tlim = kmax * h
    tp, delta = _warm_bracket(t_io[r], dt_io[r], tol, h)
    q = W.search
    _search_start(q, warm, tp, delta, tlim)
    # the candidates serve the evaluations within pad of where they were gathered: a warm
    # bracket is 2 delta wide, a cold march steps h
    pad = min(h, 4.0 * delta) if q[_Q_PHASE] == _PH_WARM_LO else h
    pad = max(pad, share)
    while True:
        tn = q[_Q_TN]
        px, py, pz = ox + tn * ux, oy + tn * uy, oz + tn * uz
        if not _candidates_hold(px, py, pz, L, W):
            _ray_candidates(px, py, pz, sl, pad, s0, P.skel_group, L, W.skel_slot, W)
        g = _inside(px, py, pz, sl, s0, ng, adj, P.skel_group, P.gslot[p], P.has_def[p], c,
                    L, W.skel_slot, D, W)
        W.stats[0] += 1
        if o0 >= 0:
            g = min(g, ks * _owned(px, py, pz, o0, o1, p_lo, p_hi, L.prims))
        if q[_Q_PHASE] == _PH_ORIGIN:
            W.stats[1] += 1
        if q[_Q_PHASE] == _PH_REFINE:
            _illinois(q, g)
        elif not _after_search(q, g, tp, delta, h, tlim, kmax):
            if q[_Q_PHASE] == _PH_DONE:
                return q[_Q_T]
            continue
        _next_estimate(q, tol, n_bisect)
        if q[_Q_PHASE] == _PH_DONE:
            return q[_Q_T]


@nb.njit(cache=True, _nrt=False, error_model="numpy")
def march_all(P, R, frame_pos, frame_mat, c, n_march, n_bisect, warm, t_io, dt_io, vol_out,
              W, L, D):
    """March the rays of every part in one call; write lengths, accumulate local volumes.

    No NRT (no allocation, no reference counting of the bundles' arrays): every buffer is
    preallocated by the caller, and ``W.skel_slot`` (all -1 on entry and on exit) is set to
    the part's slots while its rays are marched, so one call covers every part. Rays are
    marched in the parts' order (``P.rays``: each skeleton's as ``RaySet.visit`` chains
    them; a ray's candidates are gathered wide enough, :func:`_share`, for the next rays
    of its skeleton to start from them) and their volumes summed in ray order afterwards.
    The rays of a skeleton with ``P.keep`` set are not marched: their last lengths stand
    (:meth:`LocalVolumes.compute` sets it where nothing a march would read changed).

    Per ray (section 4.1), the inside function ``g = min(f - c, f_s - max_j f_j, k_s own)``
    (blended field of the part, territory, Voronoi clipping :func:`_owned`) is searched for its
    first exit on ``(0, t_lim]``, ``t_lim = _MARCH_OVERSHOOT t_max``, and the exit bracket is
    refined to ``tol = h / 2^n_bisect`` (``h = t_max / n_march``); the length is the bracket's
    midpoint.

    * Cold (``warm`` false, or no previous length): the origin, then equal steps h.
    * Warm: the previous length ``t_p`` and its last signed change ``d`` give the bracket
      (:func:`_warm_bracket`) ``[t_p - 0.49 tol, t_p + 0.49 tol]`` when ``|d| <= tol / 2`` (at
      rest: it closes at once and the length stays), else ``[t_p + d - delta, t_p + d +
      delta]``, ``delta = min(|d| / 2 + tol / 2, h / 2)``; an end on the wrong side is pushed
      outward in doubling steps (at most h) until the bracket holds; a backward search
      reaching the origin falls back to the cold march. This follows the
      crossing found last time: a new exit that opens before it (a thin neck appearing along
      the ray) is not seen until the bracket fails, where the cold march would see it once it
      is wider than a step. A static ray costs 2 evaluations, a moving one 3-5, a cold one
      ~15.
    * Refinement: Illinois (regula falsi halving the stale end, :func:`_illinois`), with one
      bisection after ``_STALL`` steps that did not halve the bracket (or when g is flat),
      :func:`_next_estimate`; bisection while an end lies on a tie plateau (g exactly 0 or
      ``-_TIE``: coincident or saturated contributions, where Illinois cannot move).

    Args:
        P: the parts' ray and skeleton lists (:class:`~flesh.layout.RayParts`).
        R: the rays (:class:`~flesh.layout.RayArrays`, frame-local).
        frame_pos, frame_mat: (F, 3) and (F, 3, 3) world poses of the frames.
        c: isovalue. n_march, n_bisect: step and tolerance counts. warm: use t_io, dt_io.
        t_io: (N,) ray lengths (m), read as the warm start and written.
        dt_io: (N,) last signed change of each length (m; 0 after a cold march), read and
            written.
        vol_out: (n_skeletons,) volumes accumulated, m^3.
        W: work buffers and counters (:class:`~flesh.layout.MarchWork`).
        L: the layer's :class:`~flesh.layout.LayerArrays`.
        D: the layer's :class:`~flesh.layout.DeformTable`.
    """
    for p in range(P.rays_ptr.shape[0] - 1):
        s0, s1 = P.skel_ptr[p], P.skel_ptr[p + 1]
        for j in range(s1 - s0):
            W.skel_slot[P.skels[s0 + j]] = j
        W.cstate[7] = _one_kernel(P.skels, s0, s1, L.kern)
        W.cstate[8] = P.skels[s0] if s1 > s0 else 0
        a0 = P.adj_ptr[p]
        ng = int(round(math.sqrt(P.adj_ptr[p + 1] - a0)))
        W.cstate[9] = W.cstate[7] != 0 and ng == 1 and _point_part(P.skels, s0, s1, L, R)
        adj = P.adj_flat[a0:a0 + ng * ng]
        k1 = P.rays_ptr[p + 1]
        for k in range(P.rays_ptr[p], k1):
            r = P.rays[k]
            if P.keep[R.skel[r]]:  # its field did not change: the last length stands
                dt_io[r] = 0.0
                continue
            if k == P.rays_ptr[p] or R.skel[P.rays[k - 1]] != R.skel[r]:
                W.cstate[1] = -2  # a new skeleton: its slot decides the candidates' flags
            crowd = W.cstate[4] != 0 and W.cstate[0] >= _SHARE_PT_CROWD
            share = _share(k, k1, P.rays, crowd, R, frame_pos, frame_mat, t_io, dt_io)
            t = _march_ray(r, p, s0, ng, adj, P, R, frame_pos, frame_mat, c, n_march,
                           n_bisect, warm, t_io, dt_io, W, L, D, share)
            # a length without history (0) or a cold march tells nothing about the motion
            dt_io[r] = t - t_io[r] if warm and t_io[r] > 0.0 else 0.0
            t_io[r] = t
        for j in range(s1 - s0):
            W.skel_slot[P.skels[s0 + j]] = -1
    for r in range(R.skel.shape[0]):  # in ray order, whatever order they were marched in
        t = t_io[r]
        pw = R.power[r]
        vol_out[R.skel[r]] += R.weight[r] * (t if pw == 1 else (t * t if pw == 2 else t * t * t))


@nb.njit(cache=True, **INLINED, error_model="numpy")
def _point_part(skels, s0, s1, L, R):
    """True if the skeletons ``skels[s0:s1]`` (a part's) increase and are each one point
    primitive of a kind-0 kernel (:func:`_crowd_table`)."""
    last = -1
    for j in range(s0, s1):
        s = skels[j]
        p = R.pstart[s]
        if s <= last or R.pstart[s + 1] != p + 1 or L.prims[p, 0] != 0.0 \
                or L.kern[s, 0] != 0.0:
            return False
        last = s
    return True


@nb.njit(cache=True, **INLINED, error_model="numpy")
def _one_kernel(skels, s0, s1, kern):
    """1 if the skeletons ``skels[s0:s1]`` (a part's) all have the same kernel row, bit for
    bit (eps aside, which is per skeleton), else 0: their point tables then hold no kernel
    columns (:func:`_point_table`)."""
    if s1 <= s0:
        return 0
    a = skels[s0]
    for j in range(s0 + 1, s1):
        b = skels[j]
        for c in range(kern.shape[1]):
            if not kern[b, c] == kern[a, c]:  # a NaN differs
                return 0
    return 1


@nb.njit(cache=True, **INLINED, error_model="numpy")
def _share(k, k1, rays, points, R, frame_pos, frame_mat, t_io, dt_io):
    """How far the candidates gathered for ray ``rays[k]`` should reach (m) so that the next
    rays of its skeleton (marched next, up to ``rays[k1 - 1]``) can start from them: the
    next one's distance (:func:`_share_pad`), or with ``points`` (the last gather was a
    point table of ``_SHARE_PT_CROWD`` candidates or more: a crowd, where a gather walks a
    long cell and a candidate costs little at each evaluation) the largest over the next
    ``_SHARE_PT_N`` in a row within ``_SHARE_PT_MAX`` ray lengths. Any reach gives the same
    values (sums over the candidates in increasing order; the extra ones add exact zeros);
    it only trades gathers against longer lists."""
    r = rays[k]
    n_next, lim = (_SHARE_PT_N, _SHARE_PT_MAX) if points else (1, _SHARE_MAX)
    share = 0.0
    for m in range(k + 1, min(k1, k + 1 + n_next)):
        if R.skel[rays[m]] != R.skel[r]:
            break
        d = _share_pad(r, rays[m], R, frame_pos, frame_mat, t_io, dt_io, lim)
        if d == 0.0:
            break
        share = max(share, d)
    return share


@nb.njit(cache=True, **INLINED, error_model="numpy")
def _share_pad(r, rn, R, frame_pos, frame_mat, t_io, dt_io, lim):
    """How far ray ``r``'s candidates should reach so that a later ray ``rn`` (of the same
    skeleton) can start from them: the distance between their last lengths' end points and
    their brackets (m); 0 when they are more than ``lim`` ray lengths apart (a list that wide
    would cost more at every evaluation than a second gather)."""
    ox, oy, oz, ux, uy, uz = _ray_world(r, R, frame_pos, frame_mat)
    nx, ny, nz, vx, vy, vz = _ray_world(rn, R, frame_pos, frame_mat)
    a, b = t_io[r], t_io[rn]
    dx, dy, dz = nx + b * vx - ox - a * ux, ny + b * vy - oy - a * uy, nz + b * vz - oz - a * uz
    d = math.sqrt(dx * dx + dy * dy + dz * dz) + 4.0 * (abs(dt_io[r]) + abs(dt_io[rn]))
    return d if d < lim * a else 0.0


# Above this many changed primitives every skeleton is marched again: the test below costs
# (skeletons x changed primitives) box checks, and a scene where that many moved is moving.
_KEEP_MAX_CHANGED = 64


@nb.njit(cache=True, error_model="numpy", _nrt=True)
def _kept_skeletons(prims0, eps0, kern0, prims, eps, kern, prim_skel, moved, boxes, R, t_io,
                    n_march, keep):
    """Which skeletons' rays can keep their last lengths: nothing a march of them reads
    changed since those lengths were found.

    A ray of skeleton s evaluates the part's field at ``o + t u`` for ``t <= t_last + h``
    (a cold march stops at the first outside step after the length, a warm one brackets
    it), with o on s's primitives; the field there reads only the primitives whose support
    reaches it and the deformation rows whose box holds it. So s keeps its rays if its own
    frame, primitives, kernel and eps are bit for bit the same (``moved[s]`` false, rows
    equal), and no changed primitive's support box (before or after) and no box of
    ``boxes`` (K, 6) ``[lo, hi]`` (changed deformation rows, before and after) meets the box
    of s's primitives' points grown by ``max_r (t_last_r + h_r)``.

    Args:
        prims0, eps0, kern0: the layer's primitives, eps and kernels at the last march.
        prims, eps, kern, prim_skel: the same now (packed layer rows).
        moved: (n,) bool the skeleton's frame moved; boxes: (K, 6) changed deformations.
        R: :class:`~flesh.layout.RayArrays`; t_io: (N,) last lengths, m; n_march: steps.
        keep: (n,) bool out.

    Returns:
        The number of kept skeletons.
    """
    n = keep.shape[0]
    P = prims.shape[0]
    same_kernel = np.empty(n, dtype=np.bool_)
    for s in range(n):
        same = eps0[s] == eps[s]
        for a in range(kern.shape[1]):
            same = same and kern0[s, a] == kern[s, a]
        same_kernel[s] = same
        keep[s] = same and not moved[s]
    changed = np.zeros(P, dtype=np.bool_)
    nchg = 0
    for p in range(P):
        s = prim_skel[p]
        same = same_kernel[s]  # a kernel or eps change moves the primitive's support
        for a in range(prims.shape[1]):
            same = same and prims0[p, a] == prims[p, a]
        if not same:
            changed[p] = True
            nchg += 1
            keep[s] = False
    if nchg > _KEEP_MAX_CHANGED:
        keep[:] = False
    if not keep.any():
        return 0
    none = np.zeros(prims.shape[0])  # no margin: the supports as they are
    lo0, hi0, _, _ = _support_bounds(prims0, prim_skel, kern0, eps0, none)
    lo1, hi1, _, _ = _support_bounds(prims, prim_skel, kern, eps, none)
    reach = np.zeros(n)
    for r in range(R.skel.shape[0]):
        s = R.skel[r]
        tmax = R.tbase[r] + R.tscale[r] * (kern[s, 4] - kern[s, 2] + eps[s])
        reach[s] = max(reach[s], t_io[r] + tmax / n_march)
    kept = 0
    blo = np.empty(3)
    bhi = np.empty(3)
    for s in range(n):
        if not keep[s]:
            continue
        for a in range(3):
            blo[a] = np.inf
            bhi[a] = -np.inf
        for p in range(R.pstart[s], R.pstart[s + 1]):
            npts = 1 if prims[p, 0] == 0.0 else (2 if prims[p, 0] == 1.0 else 3)
            for j in range(npts):
                for a in range(3):
                    blo[a] = min(blo[a], prims[p, 1 + 3 * j + a])
                    bhi[a] = max(bhi[a], prims[p, 1 + 3 * j + a])
        grow = reach[s] * (1.0 + 1e-9) + 1e-12
        for a in range(3):
            blo[a] -= grow
            bhi[a] += grow
        ok = True
        for p in range(P):
            if changed[p] and (_boxes_meet(blo, bhi, lo0[p], hi0[p])
                               or _boxes_meet(blo, bhi, lo1[p], hi1[p])):
                ok = False
                break
        for b in range(boxes.shape[0]):
            if ok and _boxes_meet(blo, bhi, boxes[b, 0:3], boxes[b, 3:6]):
                ok = False
        keep[s] = ok
        kept += ok
    return kept


@nb.njit(cache=True, **INLINED, error_model="numpy")
def _boxes_meet(alo, ahi, blo, bhi):
    return (alo[0] <= bhi[0] and blo[0] <= ahi[0] and alo[1] <= bhi[1] and blo[1] <= ahi[1]
            and alo[2] <= bhi[2] and blo[2] <= ahi[2])


# --------------------------------------------------------------------------------------
# Public API
# --------------------------------------------------------------------------------------


class LocalVolumes:
    """Local volumes V_i of every skeleton by ray sampling (section 4.1).

    Args:
        layer: the implicit layer (its skeletons define the rays; frames may move later).
        n_rays: ray budget per skeleton (>= MIN_RAYS); see the module docstring.
        n_march: marching steps up to the support bound.
        n_bisect: the exit bracket is refined to step / 2^n_bisect.
        warm: start each ray from its previous length (:func:`march_all`); False marches
            every ray from its origin every call.
        keep: a skeleton whose rays read nothing that changed since the last call keeps
            their lengths (:func:`_kept_skeletons`; a block at rest); False marches every
            ray every call.

    Raises:
        SpecError: n_rays, n_march or n_bisect not a positive integer in range.
    """

    def __init__(self, layer: Layer, n_rays: int = 100, n_march: int = N_MARCH,
                 n_bisect: int = N_BISECT, warm: bool = True, keep: bool = True):
        for label, val, lo in (("n_rays", n_rays, MIN_RAYS), ("n_march", n_march, 1),
                               ("n_bisect", n_bisect, 0)):
            if not isinstance(val, (int, np.integer)) or isinstance(val, bool) or val < lo:
                raise SpecError(f"LocalVolumes: {label} must be an integer >= {lo}, got {val!r}")
        self.n_skeletons = layer.n_skeletons
        self.n_rays = int(n_rays)
        self.n_march = int(n_march)
        self.n_bisect = int(n_bisect)
        self.warm = bool(warm)
        self.keep = bool(keep)
        self.rays = RaySet(layer, self.n_rays)
        self.t = np.zeros(self.rays.n)  # last ray lengths, m (the warm start)
        self.dt = np.zeros(self.rays.n)  # their last signed change, m (the warm bracket)
        self.stats = np.zeros(2, dtype=np.int64)  # [field evaluations, cold marches], cumulative
        self.kept = 0  # skeletons whose rays kept their lengths at the last call
        self._skel_frame = np.array([s.frame for s in layer.skeletons], dtype=np.int64)
        self._last: tuple | None = None  # what the last march read (_keep_mask)
        self._slot = np.full(layer.n_skeletons, -1, dtype=np.int64)
        self._graph = None
        self._part_data: list = []
        self._parts_csr: tuple = ()
        R = self.rays
        self._ray_arrays = RayArrays(R.orig, R.dirs, R.weight, R.power, R.tbase, R.tscale,
                                     R.own0, R.own1, R.pstart, R.skel, R.frame)

    def _parts(self, layer: Layer) -> list:
        if layer.graph is not self._graph:
            data = []
            for p in layer.parts:
                gslot = np.full(layer.n_skeletons, -1, dtype=np.int64)
                for i, g in enumerate(p.groups):
                    gslot[layer.graph.groups[g]] = i
                sk_group = np.ascontiguousarray(gslot[p.skeletons])
                idx = np.concatenate([self.rays.visit[self.rays.start[s]:self.rays.start[s + 1]]
                                      for s in p.skeletons]).astype(np.int64)
                data.append((p, sk_group, np.ascontiguousarray(p.closed_adjacency), idx))
            ptr = lambda sizes: np.concatenate([[0], np.cumsum(sizes)]).astype(np.int64)
            cat = lambda xs, dt: np.ascontiguousarray(np.concatenate(xs).astype(dt))
            self._parts_csr = (
                ptr([len(d[3]) for d in data]), cat([d[3] for d in data], np.int64),
                ptr([len(d[0].skeletons) for d in data]),
                cat([d[0].skeletons for d in data], np.int64), cat([d[1] for d in data], np.int64),
                ptr([d[2].size for d in data]), cat([d[2].ravel() for d in data], np.float64),
            )
            ng = max(len(d[0].groups) for d in data)
            npr = max(len(layer.prims), 1)
            self._work = MarchWork(np.zeros(ng), np.zeros((ng, 3)), self._slot, self.stats,
                                   np.zeros(SEARCH_WIDTH),
                                   np.zeros(npr, dtype=np.int64), np.zeros(10, dtype=np.int64),
                                   np.zeros(5), np.zeros((PTS_WIDTH, npr)),
                                   np.zeros(npr, dtype=np.int64), np.zeros(npr),
                                   np.zeros(ng, dtype=np.int64), np.zeros((npr, CULL_WIDTH)))
            self._caps_of = None
            self._part_gslot = np.full((len(data), layer.graph.n_groups), -1, dtype=np.int64)
            for i, d in enumerate(data):
                self._part_gslot[i, d[0].groups] = np.arange(len(d[0].groups))
            self._graph, self._part_data = layer.graph, data
        return self._part_data

    def _prim_caps(self, layer: Layer) -> None:
        """Each primitive's culling capsule (the rows its culling-grid entries copy) into
        ``MarchWork.caps``, and the grid's largest capsule radius into ``cpt[4]``; remade
        when the layer rebuilds its grid."""
        sph = layer.arrays.sph
        if sph is not self._caps_of:
            caps = np.zeros((max(len(layer.prims), 1), CULL_WIDTH))
            caps[layer.arrays.cell_items] = sph  # every copy of a primitive's row is alike
            self._work = self._work._replace(caps=caps)
            self._caps_r = math.sqrt(sph[:, CULL_R2].max()) if len(sph) else 0.0
            self._caps_of = sph
        self._work.cpt[4] = self._caps_r

    def _check(self, layer: Layer) -> None:
        if layer.n_skeletons != self.n_skeletons:
            raise SpecError(f"LocalVolumes: built for {self.n_skeletons} skeletons, layer has "
                            f"{layer.n_skeletons}")

    def _world_rays(self, layer: Layer):
        R = self.rays
        M = layer.frame_mat[R.frame]
        o = np.einsum("nij,nj->ni", M, R.orig) + layer.frame_pos[R.frame]
        u = np.einsum("nij,nj->ni", M, R.dirs)
        tmax = R.tbase + R.tscale * (layer.R - layer.e + layer.eps)[R.skel]
        return o, u, tmax

    def compute(self, layer: Layer) -> np.ndarray:
        """Local volumes at the layer's current pose, eps and contact deformations.

        Returns:
            (n_skeletons,) volumes, m^3.
        """
        self._check(layer)
        # a new blending graph (section 6's fusion or separation) can open a crossing nearer
        # than a ray's last length, which a warm bracket would not see: march every ray cold
        regraphed = self._graph is not None and layer.graph is not self._graph
        self._parts(layer)
        vol = np.zeros(layer.n_skeletons)
        rows = layer.deform.rows
        has_def = np.zeros(len(layer.parts), dtype=np.bool_)
        has_def[layer.group_part[rows[:, DEF_GROUP].astype(np.int64)]] = True
        fp = np.ascontiguousarray(layer.frame_pos, dtype=float)
        fm = np.ascontiguousarray(layer.frame_mat, dtype=float)
        self._slot.fill(-1)
        self._prim_caps(layer)
        keep = self._keep_mask(layer, fp, fm)
        parts = RayParts(*self._parts_csr, self._part_gslot, has_def, keep)
        march_all(parts, self._ray_arrays, fp, fm, float(layer.c), self.n_march, self.n_bisect,
                  self.warm and not regraphed, self.t, self.dt, vol, self._work, layer.arrays,
                  layer.deform)
        self._last = None  # what this march read, for the next call's keep mask
        if self.keep:
            D = layer.deform
            self._last = (self._graph, fp.copy(), fm.copy(), layer.prims.copy(),
                          layer.eps.copy(), layer.kern.copy(), D.rows.copy(),
                          tuple(np.array(a, copy=True) for a in D.obstacles))
        return vol

    def _keep_mask(self, layer: Layer, fp: np.ndarray, fm: np.ndarray) -> np.ndarray:
        """(n_skeletons,) bool: the skeletons whose rays keep their last lengths
        (:func:`_kept_skeletons`) against what the last march read (``self._last``).

        Deformation rows count as changed (their boxes before and after go to the test)
        unless the table and the obstacles it names are bit for bit the same and every row
        is an obstacle's: a layer or foreign partner's sum can change with no row changing.
        """
        keep = np.zeros(layer.n_skeletons, dtype=np.bool_)
        self.kept = 0
        last = self._last
        if not self.keep or last is None or last[0] is not layer.graph \
                or last[3].shape != layer.prims.shape or last[1].shape != fp.shape:
            return keep
        _, fp0, fm0, prims0, eps0, kern0, rows0, obs0 = last
        moved_frame = np.any(fp0 != fp, axis=1) | np.any(fm0 != fm, axis=(1, 2))
        moved = moved_frame[self._skel_frame] | (eps0 != layer.eps) \
            | np.any(kern0 != layer.kern, axis=1)
        if 2 * np.count_nonzero(moved) > len(moved):
            # a moving scene: the few skeletons left would rarely be kept (their neighbours
            # moved), and the test costs ~0.1 ms (the character's volumes: ~2 ms)
            return keep
        D = layer.deform
        same_rows = rows0.shape == D.rows.shape and np.array_equal(rows0, D.rows) \
            and len(obs0) == len(D.obstacles) \
            and all(np.array_equal(a, b) for a, b in zip(obs0, D.obstacles, strict=True)) \
            and np.all(D.rows[:, DEF_KIND] == PartnerKind.OBSTACLE)
        boxes = np.zeros((0, 6)) if same_rows else np.ascontiguousarray(np.concatenate(
            [rows0[:, DEF_LO:DEF_HI + 3], D.rows[:, DEF_LO:DEF_HI + 3]]))
        self.kept = int(_kept_skeletons(prims0, eps0, kern0, layer.prims, layer.eps,
                                        layer.kern, layer.prim_skel, moved, boxes,
                                        self._ray_arrays, self.t, self.n_march, keep))
        return keep

    def part_volumes(self, layer: Layer, volumes: np.ndarray | None = None) -> np.ndarray:
        """Total volume of each part (sum of its skeletons' local volumes).

        Args:
            layer: the layer.
            volumes: (n_skeletons,) local volumes (m^3); computed now if omitted.

        Returns:
            (n_parts,) volumes, m^3.
        """
        v = self.compute(layer) if volumes is None else np.asarray(volumes, dtype=float)
        if v.shape != (layer.n_skeletons,):
            raise SpecError(f"part_volumes: volumes must have shape ({layer.n_skeletons},), got "
                            f"{v.shape}")
        return np.array([v[p.skeletons].sum() for p in layer.parts])

    def hit_points(self, layer: Layer) -> np.ndarray:
        """(N, 3) world end points of the last computed rays (for display), m."""
        R = self.rays
        M = layer.frame_mat[R.frame]
        o = np.einsum("nij,nj->ni", M, R.orig) + layer.frame_pos[R.frame]
        return o + self.t[:, None] * np.einsum("nij,nj->ni", M, R.dirs)


def eps_limits(layer: Layer) -> np.ndarray:
    """(n,) bound on |eps_i| (m): EPS_FRACTION * min(e_i, R_i - e_i)."""
    return EPS_FRACTION * np.minimum(layer.e, layer.R - layer.e)


def _gain(name: str, val, n: int) -> np.ndarray:
    try:
        a = np.broadcast_to(np.asarray(val, dtype=float), (n,)).copy()
    except (TypeError, ValueError) as exc:
        raise SpecError(f"VolumeController: {name} must be a number or an array of shape "
                        f"({n},), got {val!r}") from exc
    if not np.all(np.isfinite(a)) or np.any(a < 0):
        raise SpecError(
            f"VolumeController: {name} must be finite and >= 0 (the controller applies "
            f"d eps/dt = -({name[0]}...), positive gains shrink a too-large volume), got {val!r}")
    return a


class VolumeController:
    """One PD controller per skeleton on the field translation eps_i (section 4.2).

    Sign convention: gains are positive and the output is negated,

        d eps_i / dt = -(alpha * Delta_i + beta * dDelta_i/dt),
        Delta_i = (V_i,t - V_i,0) / V_i,0,   dDelta_i/dt = (V_i,t - V_i,t-dt) / (V_i,0 dt),

    so a too-large volume (Delta > 0) decreases eps and moves the isosurface inward (the
    paper's formula with alpha, beta < 0). The derivative acts on the measured volume, as in
    the paper, not on the error: a step of an animated target gives no derivative kick.
    eps is integrated explicitly and clamped to ``|eps_i| <= eps_limit_i`` (default
    :func:`eps_limits`), which also stops wind-up.

    Tuning: for an isolated sphere dDelta/deps = 3/e, so the loop converges at the rate
    ``3 alpha / (e + 3 beta)`` (1/s); explicit steps need ``3 alpha dt / e < 1`` and
    ``3 beta / e < 1``. alpha is in m/s, beta in m.

    Args:
        layer: the layer whose eps are driven.
        alpha: proportional gain(s), scalar or (n,), m/s, >= 0.
        beta: derivative gain(s), scalar or (n,), m, >= 0.
        targets: None (the first measured volumes), (n,) target volumes in m^3, or a callable
            ``targets(t) -> (n,)`` of the controller's time t in s (animated muscles). A target
            of 0 leaves that skeleton uncontrolled, as does a first measured volume of 0.
        eps_limit: (n,) bound on |eps| in m (default :func:`eps_limits`).

    Raises:
        SpecError: non-finite or negative gains, targets of the wrong shape or negative.
    """

    def __init__(self, layer: Layer, alpha, beta, targets=None, eps_limit=None):
        n = layer.n_skeletons
        self.n_skeletons = n
        self.alpha = _gain("alpha", alpha, n)
        self.beta = _gain("beta", beta, n)
        lim = eps_limits(layer) if eps_limit is None else np.asarray(eps_limit, dtype=float)
        if lim.shape != (n,) or not np.all(np.isfinite(lim)) or np.any(lim < 0):
            raise SpecError(f"VolumeController: eps_limit must be ({n},) finite >= 0, got "
                            f"{np.shape(eps_limit)}")
        self.eps_limit = lim
        self.time = 0.0
        self.prev: np.ndarray | None = None
        self._targets: np.ndarray | Callable | None = None
        if targets is not None:
            self.set_targets(targets)

    def set_targets(self, values) -> None:
        """Set the targets V_i,0: (n,) volumes in m^3 or a callable of time (s)."""
        if callable(values):
            self._targets = values
            return
        self._targets = self._check_targets(values)

    def _check_targets(self, values) -> np.ndarray:
        v = np.asarray(values, dtype=float)
        if v.shape != (self.n_skeletons,):
            raise SpecError(f"VolumeController: targets must have shape ({self.n_skeletons},), "
                            f"got {v.shape}")
        if not np.all(np.isfinite(v)) or np.any(v < 0):
            raise SpecError("VolumeController: targets must be finite volumes >= 0 (m^3), got "
                            f"min {np.nanmin(v) if v.size else v}")
        return v.copy()

    def targets(self, t: float | None = None) -> np.ndarray | None:
        """(n,) targets at time t (default: the controller's time); None before the first step."""
        if callable(self._targets):
            return self._check_targets(self._targets(self.time if t is None else t))
        return None if self._targets is None else self._targets.copy()

    def reset(self) -> None:
        """Forget the previous volume and the time (targets are kept)."""
        self.time = 0.0
        self.prev = None

    def step(self, layer: Layer, volumes, dt: float) -> np.ndarray:
        """Advance eps by one step and install it with ``layer.set_eps``.

        Args:
            layer: the layer (its eps is read and written).
            volumes: (n,) current local volumes V_i,t, m^3.
            dt: time step, s, > 0.

        Returns:
            (n,) new eps, m.

        Raises:
            SpecError: dt not finite > 0, volumes of the wrong shape or not finite.
        """
        if not (isinstance(dt, (int, float, np.floating)) and math.isfinite(dt) and dt > 0):
            raise SpecError(f"VolumeController.step: dt must be a finite number > 0 s, got {dt!r}")
        V = np.asarray(volumes, dtype=float)
        if V.shape != (self.n_skeletons,) or not np.all(np.isfinite(V)):
            raise SpecError(f"VolumeController.step: volumes must be ({self.n_skeletons},) "
                            f"finite, got shape {V.shape}")
        if self._targets is None:
            self._targets = V.copy()
        V0 = self.targets()
        prev = V if self.prev is None else self.prev
        on = V0 > 0
        safe = np.where(on, V0, 1.0)
        delta = (V - V0) / safe
        ddelta = (V - prev) / (safe * dt)
        rate = np.where(on, -(self.alpha * delta + self.beta * ddelta), 0.0)
        eps = np.clip(layer.eps + rate * dt, -self.eps_limit, self.eps_limit)
        layer.set_eps(eps)
        self.prev = V.copy()
        self.time += dt
        return eps

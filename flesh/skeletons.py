"""Skeleton primitives and their distance functions (section 2.1).

A skeleton is a geometric primitive defined in a local frame (a MuJoCo body or site) so it
rides on the base structure (section 2.2). Four kinds:

* ``point``: one centre; its isosurface, isolated, is a sphere of radius ``e``.
* ``segment``: two ends with radii varying linearly (a tapered limb). Its distance is the
  exact signed distance to the *round cone* (convex hull of the two end spheres) plus ``e``,
  so an isolated segment's isosurface is that round cone and ``|grad d| = 1`` outside it, which
  keeps the stiffness ``k`` uniform on the surface (section 4.2). A uniform segment gives the
  exact capsule.
* ``curve``: a polyline through control points (optionally a Catmull-Rom curve subdivided
  into a fine polyline), each vertex with a radius, like a lip's skeleton curve (section 5.2).
  Its distance is the minimum over its round-cone pieces.
* ``triangle``: a surface skeleton; distance to the triangle.

Every skeleton is packed into *primitives* (rows of ``PRIM_WIDTH`` float64) for the compiled
field kernel. The skeleton's distance is ``d(P) = sdf(P) + e`` where ``sdf`` is the signed
distance to the primitive's rounded shape; ``f_i = F_i(d - eps_i)`` (:mod:`flesh.kernels`).

Known limitation: inside a *tapered* round cone the signed distance has a crease on the
medial surface (inside the solid, ``f > c``); the isosurface of an isolated skeleton and the
field outside it are C1.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numba as nb
import numpy as np

from flesh.errors import SpecError
from flesh.kernels import Kernel
from flesh.layout import INLINED, NOT_INLINED

KIND_POINT = 0
KIND_SEGMENT = 1
KIND_TRIANGLE = 2
KINDS = ("point", "segment", "curve", "triangle")

# Primitive row: [type, A(3), B(3), C(3), rA, rB, u(3), L, sin, cos]; the segment constants
# (unit axis u, length L, sine and cosine of the round cone's half-angle) are precomputed
# once per pose so the distance kernel does no square roots or divisions for them.
PRIM_WIDTH = 18

_SUBDIVISIONS = 8  # polyline pieces per Catmull-Rom span of a smooth curve


@dataclass(frozen=True)
class Skeleton:
    """One skeleton of the implicit layer, in its local frame.

    Attributes:
        name: unique name (used by the blending graph and in messages).
        kind: one of ``"point"``, ``"segment"``, ``"curve"``, ``"triangle"``.
        points_local: (n, 3) float64 control points in the local frame (m). point: n = 1;
            segment: n = 2; curve: n >= 2; triangle: n = 3.
        radii: (n,) float64 isosurface distance at each control point (m). For a point and a
            triangle all equal ``kernel.e``.
        kernel: the field function (thickness, stiffness, radius of influence).
        frame: index of the frame (body or site) the skeleton rides on.
        smooth: for a curve, interpolate the control points with a Catmull-Rom spline.
        body: MuJoCo body id that carries the skeleton (reaction forces go there), -1 if none.
    """

    name: str
    kind: str
    points_local: np.ndarray
    radii: np.ndarray
    kernel: Kernel
    frame: int = 0
    smooth: bool = False
    body: int = -1
    meta: dict = field(default_factory=dict, compare=False)


def make_skeleton(
    name: str,
    kind: str,
    points_local,
    kernel: Kernel,
    *,
    radii=None,
    frame: int = 0,
    smooth: bool = False,
    body: int = -1,
) -> Skeleton:
    """Check and build a skeleton.

    Args:
        name: unique name.
        kind: ``"point"``, ``"segment"``, ``"curve"`` or ``"triangle"``.
        points_local: (n, 3) control points in the local frame, m.
        kernel: its field function; ``kernel.e`` is the thickness where ``radii`` is omitted.
        radii: (n,) radii in m for segments and curves (tapered). Default ``kernel.e``.
        frame: frame index the skeleton rides on.
        smooth: curve only: Catmull-Rom through the control points.
        body: MuJoCo body id carrying the skeleton (-1: none).

    Raises:
        SpecError: unknown kind, wrong number of points, non-finite coordinates, non-positive
            radii, a segment piece shorter than its radius difference (one end sphere would
            swallow the other), a degenerate triangle.
    """
    if kind not in KINDS:
        raise SpecError(f"skeleton {name!r}: kind must be one of {KINDS}, got {kind!r}")
    pts = np.array(points_local, dtype=float)
    expected = {"point": "(1, 3)", "segment": "(2, 3)", "curve": "(n>=2, 3)", "triangle": "(3, 3)"}
    n_ok = {"point": 1, "segment": 2, "triangle": 3}
    if kind == "point" and pts.shape == (3,):
        pts = pts.reshape(1, 3)
    if pts.ndim != 2 or pts.shape[1] != 3 or (kind in n_ok and pts.shape[0] != n_ok[kind]) or (
        kind == "curve" and pts.shape[0] < 2
    ):
        raise SpecError(
            f"skeleton {name!r}: points_local must have shape {expected[kind]}, got {pts.shape}"
        )
    if not np.all(np.isfinite(pts)):
        raise SpecError(f"skeleton {name!r}: points_local must be finite, got {pts.tolist()}")
    if radii is None or kind in ("point", "triangle"):
        if radii is not None and not np.allclose(radii, kernel.e):
            raise SpecError(
                f"skeleton {name!r}: a {kind}'s radius is its kernel thickness e={kernel.e:g}, "
                f"got radii={np.asarray(radii).tolist()}"
            )
        r = np.full(pts.shape[0], kernel.e)
    else:
        r = np.array(radii, dtype=float).reshape(-1)
        if r.shape != (pts.shape[0],):
            raise SpecError(
                f"skeleton {name!r}: radii must have shape ({pts.shape[0]},), got {r.shape}"
            )
        if not np.all(np.isfinite(r)) or np.any(r <= 0):
            raise SpecError(f"skeleton {name!r}: radii must be finite and > 0, got {r.tolist()}")
    if kind in ("segment", "curve"):
        L = np.linalg.norm(np.diff(pts, axis=0), axis=1)
        dr = np.abs(np.diff(r))
        bad = np.nonzero(L <= dr)[0]
        if bad.size:
            i = int(bad[0])
            raise SpecError(
                f"skeleton {name!r}: piece {i} has length {L[i]:.6g} m <= its radius difference "
                f"{dr[i]:.6g} m (one end sphere contains the other)"
            )
    if kind == "triangle":
        area2 = np.linalg.norm(np.cross(pts[1] - pts[0], pts[2] - pts[0]))
        if area2 <= 1e-12 * max(1.0, float(np.abs(pts).max()) ** 2):
            raise SpecError(f"skeleton {name!r}: triangle is degenerate (area {area2 / 2:.3g})")
    return Skeleton(name, kind, pts, r, kernel, int(frame), bool(smooth), int(body))


def catmull_rom_polyline(points: np.ndarray, radii: np.ndarray, n_sub: int = _SUBDIVISIONS):
    """Subdivide a uniform Catmull-Rom spline through ``points`` into a polyline.

    Args:
        points: (n, 3) control points.
        radii: (n,) radii, interpolated with the same spline (clamped to stay positive).
        n_sub: pieces per span.

    Returns:
        ((m, 3) vertices, (m,) radii) with m = (n - 1) n_sub + 1; passes through every
        control point.
    """
    p = np.vstack([2 * points[0] - points[1], points, 2 * points[-1] - points[-2]])
    r = np.concatenate([[2 * radii[0] - radii[1]], radii, [2 * radii[-1] - radii[-2]]])
    t = np.linspace(0.0, 1.0, n_sub + 1)[:-1]
    t2, t3 = t * t, t * t * t
    h = np.stack([-0.5 * t3 + t2 - 0.5 * t, 1.5 * t3 - 2.5 * t2 + 1, -1.5 * t3 + 2 * t2 + 0.5 * t,
                  0.5 * t3 - 0.5 * t2], axis=1)
    verts, rad = [], []
    for i in range(len(points) - 1):
        verts.append(h @ p[i:i + 4])
        rad.append(h @ r[i:i + 4])
    verts.append(points[-1:])
    rad.append(radii[-1:])
    rr = np.concatenate(rad)
    return np.vstack(verts), np.maximum(rr, 0.05 * radii.min())


def primitives(skel: Skeleton) -> np.ndarray:
    """Pack a skeleton into primitive rows (local frame).

    Returns:
        (p, PRIM_WIDTH) float64 rows ``[type, A, B, C, rA, rB, u, L, sin, cos]``.
    """
    pts, r = skel.points_local, skel.radii
    if skel.kind == "point":
        row = np.zeros((1, PRIM_WIDTH))
        row[0, 0] = KIND_POINT
        row[0, 1:4] = pts[0]
        row[0, 10:12] = r[0]
        return row
    if skel.kind == "triangle":
        row = np.zeros((1, PRIM_WIDTH))
        row[0, 0] = KIND_TRIANGLE
        row[0, 1:10] = pts.reshape(-1)
        row[0, 10:12] = r[0]
        return row
    if skel.kind == "curve" and skel.smooth and len(pts) > 2:
        pts, r = catmull_rom_polyline(pts, r)
    rows = np.zeros((len(pts) - 1, PRIM_WIDTH))
    rows[:, 0] = KIND_SEGMENT
    rows[:, 1:4] = pts[:-1]
    rows[:, 4:7] = pts[1:]
    rows[:, 10] = r[:-1]
    rows[:, 11] = r[1:]
    axis = pts[1:] - pts[:-1]
    L = np.linalg.norm(axis, axis=1)
    rows[:, 12:15] = axis / L[:, None]
    rows[:, 15] = L
    rows[:, 16] = (r[:-1] - r[1:]) / L
    rows[:, 17] = np.sqrt(1.0 - rows[:, 16] ** 2)
    return rows


@nb.njit(cache=True, **NOT_INLINED, error_model="numpy")
def closest_point_on_triangle(px, py, pz, ax, ay, az, bx, by, bz, cx, cy, cz):
    """Closest point of triangle ABC to P (Ericson, Real-Time Collision Detection 5.1.5)."""
    abx, aby, abz = bx - ax, by - ay, bz - az
    acx, acy, acz = cx - ax, cy - ay, cz - az
    apx, apy, apz = px - ax, py - ay, pz - az
    d1 = abx * apx + aby * apy + abz * apz
    d2 = acx * apx + acy * apy + acz * apz
    if d1 <= 0.0 and d2 <= 0.0:
        return ax, ay, az
    bpx, bpy, bpz = px - bx, py - by, pz - bz
    d3 = abx * bpx + aby * bpy + abz * bpz
    d4 = acx * bpx + acy * bpy + acz * bpz
    if d3 >= 0.0 and d4 <= d3:
        return bx, by, bz
    vc = d1 * d4 - d3 * d2
    if vc <= 0.0 and d1 >= 0.0 and d3 <= 0.0:
        v = d1 / (d1 - d3)
        return ax + v * abx, ay + v * aby, az + v * abz
    cpx, cpy, cpz = px - cx, py - cy, pz - cz
    d5 = abx * cpx + aby * cpy + abz * cpz
    d6 = acx * cpx + acy * cpy + acz * cpz
    if d6 >= 0.0 and d5 <= d6:
        return cx, cy, cz
    vb = d5 * d2 - d1 * d6
    if vb <= 0.0 and d2 >= 0.0 and d6 <= 0.0:
        w = d2 / (d2 - d6)
        return ax + w * acx, ay + w * acy, az + w * acz
    va = d3 * d6 - d5 * d4
    if va <= 0.0 and (d4 - d3) >= 0.0 and (d5 - d6) >= 0.0:
        w = (d4 - d3) / ((d4 - d3) + (d5 - d6))
        return bx + w * (cx - bx), by + w * (cy - by), bz + w * (cz - bz)
    den = 1.0 / (va + vb + vc)
    v = vb * den
    w = vc * den
    return ax + abx * v + acx * w, ay + aby * v + acy * w, az + abz * v + acz * w


@nb.njit(cache=True, **INLINED, error_model="numpy")
def prim_sdf(prim, px, py, pz):
    """Signed distance from P to a primitive's rounded shape, its gradient and a foot point.

    Args:
        prim: (PRIM_WIDTH,) world-frame primitive row.
        px, py, pz: query point, m.

    Returns:
        (sdf, gx, gy, gz, qx, qy, qz): the signed distance (m), its unit gradient and the
        point of the skeleton the distance is measured from (for lever arms).
    """
    t = int(prim[0])
    ax, ay, az = prim[1], prim[2], prim[3]
    if t == 0:
        dx, dy, dz = px - ax, py - ay, pz - az
        d = math.sqrt(dx * dx + dy * dy + dz * dz)
        if d > 0.0:
            inv = 1.0 / d
            return d - prim[10], dx * inv, dy * inv, dz * inv, ax, ay, az
        return -prim[10], 0.0, 0.0, 0.0, ax, ay, az
    if t == 1:
        bx, by, bz = prim[4], prim[5], prim[6]
        ra, rb = prim[10], prim[11]
        ux, uy, uz = prim[12], prim[13], prim[14]
        L = prim[15]
        wx, wy, wz = px - ax, py - ay, pz - az
        x = wx * ux + wy * uy + wz * uz
        vx, vy, vz = wx - x * ux, wy - x * uy, wz - x * uz
        y = math.sqrt(vx * vx + vy * vy + vz * vz)
        s_ = prim[16]  # sin of the cone's half-angle
        c_ = prim[17]
        tang = x * c_ - y * s_  # coordinate along the cone's side line
        if tang <= 0.0:  # the sphere at A
            d = math.sqrt(wx * wx + wy * wy + wz * wz)
            if d > 0.0:
                inv = 1.0 / d
                return d - ra, wx * inv, wy * inv, wz * inv, ax, ay, az
            return -ra, 0.0, 0.0, 0.0, ax, ay, az
        if tang >= L * c_:  # the sphere at B
            qx, qy, qz = px - bx, py - by, pz - bz
            d = math.sqrt(qx * qx + qy * qy + qz * qz)
            if d > 0.0:
                inv = 1.0 / d
                return d - rb, qx * inv, qy * inv, qz * inv, bx, by, bz
            return -rb, 0.0, 0.0, 0.0, bx, by, bz
        if y > 0.0:
            inv = 1.0 / y
            vx, vy, vz = vx * inv, vy * inv, vz * inv
        else:  # on the axis: any radial direction (measure zero)
            vx, vy, vz = _any_perpendicular(ux, uy, uz)
        sd = x * s_ + y * c_ - ra
        gx, gy, gz = s_ * ux + c_ * vx, s_ * uy + c_ * vy, s_ * uz + c_ * vz
        xa = x - y * s_ / c_  # axis point reached along -normal
        return sd, gx, gy, gz, ax + xa * ux, ay + xa * uy, az + xa * uz
    # triangle
    qx, qy, qz = closest_point_on_triangle(px, py, pz, ax, ay, az, prim[4], prim[5], prim[6],
                                           prim[7], prim[8], prim[9])
    dx, dy, dz = px - qx, py - qy, pz - qz
    d = math.sqrt(dx * dx + dy * dy + dz * dz)
    if d > 0.0:
        inv = 1.0 / d
        return d - prim[10], dx * inv, dy * inv, dz * inv, qx, qy, qz
    return -prim[10], 0.0, 0.0, 0.0, qx, qy, qz


@nb.njit(cache=True, **NOT_INLINED, error_model="numpy")
def _any_perpendicular(ux, uy, uz):
    if abs(ux) < 0.9:
        px, py, pz = 0.0, -uz, uy  # cross(u, x)
    else:
        px, py, pz = uz, 0.0, -ux  # cross(u, y)
    n = math.sqrt(px * px + py * py + pz * pz)
    return px / n, py / n, pz / n


@nb.njit(cache=True, _nrt=True, error_model="python")
def prim_sdf_batch(prim, points):
    """(M,) signed distances, (M, 3) gradients and (M, 3) foot points for one primitive."""
    m = points.shape[0]
    sd = np.empty(m)
    g = np.empty((m, 3))
    q = np.empty((m, 3))
    for i in range(m):
        r = prim_sdf(prim, points[i, 0], points[i, 1], points[i, 2])
        sd[i] = r[0]
        g[i, 0], g[i, 1], g[i, 2] = r[1], r[2], r[3]
        q[i, 0], q[i, 1], q[i, 2] = r[4], r[5], r[6]
    return sd, g, q


def skeleton_distance(skel_prims_world: np.ndarray, e: float, points: np.ndarray):
    """Distance ``d = min_prims sdf + e`` of one skeleton, its gradient and foot points.

    Args:
        skel_prims_world: (p, PRIM_WIDTH) the skeleton's primitives in world frame.
        e: kernel thickness, m.
        points: (M, 3) query points, m.

    Returns:
        ((M,) d in m, (M, 3) unit gradient, (M, 3) closest skeleton point).
    """
    best = None
    for prim in skel_prims_world:
        sd, g, q = prim_sdf_batch(prim, points)
        if best is None:
            best = [sd, g, q]
        else:
            take = sd < best[0]
            best[0] = np.where(take, sd, best[0])
            best[1] = np.where(take[:, None], g, best[1])
            best[2] = np.where(take[:, None], q, best[2])
    return best[0] + e, best[1], best[2]


def transform_prims(prims_local: np.ndarray, prim_frame: np.ndarray, frame_pos: np.ndarray,
                    frame_mat: np.ndarray) -> np.ndarray:
    """Move primitives from their local frames to world frame.

    Args:
        prims_local: (P, PRIM_WIDTH) local rows.
        prim_frame: (P,) int64 frame index of each row.
        frame_pos: (F, 3) world positions of the frames, m.
        frame_mat: (F, 3, 3) world rotation matrices (local -> world).

    Returns:
        (P, PRIM_WIDTH) world rows (radii, lengths, angles and types unchanged).
    """
    out = np.empty_like(prims_local)
    _transform_into(prims_local, prim_frame, frame_pos, frame_mat, out)
    return out


_POINT_COLUMNS = (1, 4, 7)  # A, B, C of a primitive row: points, turned and moved
_AXIS_COLUMN = 12  # u: a direction, turned only


@nb.njit(cache=True, _nrt=True, error_model="python")
def _transform_into(prims_local, prim_frame, frame_pos, frame_mat, out):
    """:func:`transform_prims` into ``out``: one pass instead of four einsums."""
    for p in range(prims_local.shape[0]):
        f = prim_frame[p]
        out[p, :] = prims_local[p, :]
        for j in _POINT_COLUMNS:
            _turn(frame_mat, f, prims_local, p, j, out)
            for i in range(3):
                out[p, j + i] += frame_pos[f, i]
        _turn(frame_mat, f, prims_local, p, _AXIS_COLUMN, out)


@nb.njit(**INLINED, error_model="numpy")
def _turn(frame_mat, f, rows, p, j, out):
    """``out[p, j:j+3] = frame_mat[f] @ rows[p, j:j+3]``, summed as NumPy's einsum sums
    three terms (first and third, then the second), so the rows are the same bit for bit."""
    x, y, z = rows[p, j], rows[p, j + 1], rows[p, j + 2]
    for i in range(3):
        out[p, j + i] = (frame_mat[f, i, 0] * x + frame_mat[f, i, 2] * z) + frame_mat[f, i, 1] * y

"""Rigid obstacles as plain data mirroring MuJoCo geoms, with batched signed distances.

This module owns the geometry of rigid partners in contact (section 3.1 with a rigid object
2): an :class:`Obstacle` is filled from a MuJoCo geom by the coupling (this module never
imports mujoco) and answers ``sdf(points) -> (d, grad d)`` in world frame, negative inside.
In :mod:`flesh.deform` an obstacle acts through the field ``f2 = c - kappa sdf``.

Types and the distance used (MuJoCo's ``size`` convention, half-sizes, m):

* ``plane``: the half-space below the local xy plane, normal local +z; infinite (MuJoCo
  collides with the infinite plane whatever ``size``); exact.
* ``sphere``: ``size[0]`` radius; exact.
* ``capsule``: ``size[0]`` radius, ``size[1]`` half-length of the segment along local z; exact.
* ``ellipsoid``: radii ``size``; the first-order distance ``k0 (k0 - 1) / k1`` with
  ``k0 = |p/r|``, ``k1 = |p/r^2|`` (Quilez): the zero set is exact and the gradient there is
  the exact unit normal; elsewhere it approximates the distance (exact on a sphere, within
  a few % near the surface of a moderate ellipsoid).
* ``box``: half-sizes ``size``; exact.
* ``cylinder``: ``size[0]`` radius, ``size[1]`` half-height along local z; exact.
* ``mesh``: ``vertices`` (V, 3) local frame (MuJoCo's mesh frame = geom frame) through its
  convex hull (``scipy.spatial.ConvexHull``): exact signed distance of the convex polytope
  (inside: max over facet planes; outside: distance to the closest point of the hull's
  triangles). ``faces`` are accepted for reference but only the hull is used.

The gradient is the unit gradient of the distance (the outward normal on the surface).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numba as nb
import numpy as np

from flesh.errors import SpecError

TYPES = ("plane", "sphere", "capsule", "ellipsoid", "box", "cylinder", "mesh")
_TINY = 1e-12  # m: below this a distance has no direction


@dataclass
class Obstacle:
    """A rigid obstacle (a MuJoCo geom) in world frame.

    Attributes:
        type: one of :data:`TYPES`.
        size: (3,) MuJoCo geom size (half-sizes), m.
        pos: (3,) world position, m.
        mat: (3, 3) rotation local -> world (MuJoCo ``geom_xmat`` reshaped).
        vel: (3,) linear velocity of the point ``pos``, m/s, world.
        angvel: (3,) angular velocity, rad/s, world; ``v(x) = vel + angvel x (x - pos)``.
        vertices: (V, 3) mesh vertices in the local frame, m (mesh only).
        faces: (F, 3) int mesh faces (informative; the convex hull is used).
        name: for messages.
        body: MuJoCo body id that carries the geom (its reaction force goes there), -1 none.
    """

    type: str
    size: np.ndarray = field(default_factory=lambda: np.zeros(3))
    pos: np.ndarray = field(default_factory=lambda: np.zeros(3))
    mat: np.ndarray = field(default_factory=lambda: np.eye(3))
    vel: np.ndarray = field(default_factory=lambda: np.zeros(3))
    angvel: np.ndarray = field(default_factory=lambda: np.zeros(3))
    vertices: np.ndarray | None = None
    faces: np.ndarray | None = None
    name: str = "obstacle"
    body: int = -1

    def __post_init__(self):
        if self.type not in TYPES:
            raise SpecError(f"obstacle {self.name!r}: type must be one of {TYPES}, got "
                            f"{self.type!r}")
        self.size = _vec(self.size, 3, self.name, "size")
        self.pos = _vec(self.pos, 3, self.name, "pos")
        self.vel = _vec(self.vel, 3, self.name, "vel")
        self.angvel = _vec(self.angvel, 3, self.name, "angvel")
        mat = np.asarray(self.mat, dtype=float).reshape(-1)
        if mat.shape != (9,) or not np.all(np.isfinite(mat)):
            raise SpecError(f"obstacle {self.name!r}: mat must be a finite (3, 3) rotation, "
                            f"got shape {np.asarray(self.mat).shape}")
        self.mat = np.ascontiguousarray(mat.reshape(3, 3))
        if not np.allclose(self.mat @ self.mat.T, np.eye(3), atol=1e-6):
            raise SpecError(f"obstacle {self.name!r}: mat must be a rotation (orthonormal), "
                            f"got {self.mat.tolist()}")
        need = {"sphere": 1, "capsule": 2, "cylinder": 2, "ellipsoid": 3, "box": 3}
        if self.type in need:
            s = self.size[: need[self.type]]
            if np.any(s <= 0):
                raise SpecError(f"obstacle {self.name!r}: a {self.type} needs size[:"
                                f"{need[self.type]}] > 0, got {self.size.tolist()}")
        self._hull = None
        if self.type == "mesh":
            self._build_hull()

    def _build_hull(self) -> None:
        from scipy.spatial import ConvexHull

        if self.vertices is None:
            raise SpecError(f"obstacle {self.name!r}: a mesh needs vertices (V, 3), got None")
        v = np.asarray(self.vertices, dtype=float)
        if v.ndim != 2 or v.shape[1] != 3 or len(v) < 4 or not np.all(np.isfinite(v)):
            raise SpecError(f"obstacle {self.name!r}: mesh vertices must be finite (V>=4, 3), "
                            f"got shape {v.shape}")
        try:
            hull = ConvexHull(v)
        except Exception as exc:  # qhull: flat or degenerate
            raise SpecError(f"obstacle {self.name!r}: mesh has no 3-D convex hull ({exc})") from exc
        self.vertices = v
        eq = hull.equations  # n . p + d <= 0 inside, n unit outward
        tri = v[hull.simplices]  # (T, 3, 3)
        self._hull = (np.ascontiguousarray(eq[:, :3]), np.ascontiguousarray(eq[:, 3]),
                      np.ascontiguousarray(tri))

    # -- geometry ------------------------------------------------------------------------
    def velocity_at(self, points: np.ndarray) -> np.ndarray:
        """(M, 3) rigid-body velocity of the obstacle at world points (M, 3), m/s."""
        return self.vel + np.cross(self.angvel, points - self.pos)

    def aabb(self) -> tuple[np.ndarray, np.ndarray]:
        """Conservative world AABB (lo, hi) of the solid, m (planes: infinite but along an
        axis-aligned normal, where the half-space is bounded above)."""
        A = np.abs(self.mat)
        t = self.type
        if t == "plane":
            lo = np.full(3, -np.inf)
            hi = np.full(3, np.inf)
            n = self.mat[:, 2]
            ax = int(np.argmax(np.abs(n)))
            if abs(abs(n[ax]) - 1.0) < 1e-12:
                if n[ax] > 0:
                    hi[ax] = self.pos[ax]
                else:
                    lo[ax] = self.pos[ax]
            return lo, hi
        if t == "sphere":
            ext = np.full(3, self.size[0])
        elif t == "capsule":
            ext = A[:, 2] * self.size[1] + self.size[0]
        elif t in ("cylinder",):
            ext = A @ np.array([self.size[0], self.size[0], self.size[1]])
        elif t in ("box", "ellipsoid"):
            ext = A @ self.size
        else:  # mesh
            w = self.vertices @ self.mat.T
            return w.min(axis=0) + self.pos, w.max(axis=0) + self.pos
        return self.pos - ext, self.pos + ext

    def sdf(self, points) -> tuple[np.ndarray, np.ndarray]:
        """Signed distance (negative inside) and its unit gradient at world points.

        Args:
            points: (M, 3) world, m.

        Returns:
            ((M,) distance in m, (M, 3) gradient, world, unit length).
        """
        P = np.asarray(points, dtype=float)
        if P.ndim != 2 or P.shape[1] != 3:
            raise SpecError(f"obstacle {self.name!r}: points must have shape (M, 3), got {P.shape}")
        q = (P - self.pos) @ self.mat  # local coordinates
        t = self.type
        if t == "plane":
            d, g = q[:, 2].copy(), np.tile([0.0, 0.0, 1.0], (len(q), 1))
        elif t == "sphere":
            d, g = _sphere(q, self.size[0])
        elif t == "capsule":
            z = np.clip(q[:, 2], -self.size[1], self.size[1])
            d, g = _sphere(q - np.stack([np.zeros_like(z), np.zeros_like(z), z], 1), self.size[0])
        elif t == "ellipsoid":
            d, g = _ellipsoid(q, self.size)
        elif t == "box":
            d, g = _box(q, self.size)
        elif t == "cylinder":
            d, g = _cylinder(q, self.size[0], self.size[1])
        else:
            n, off, tri = self._hull
            d = np.empty(len(q))
            g = np.empty((len(q), 3))
            _hull_sdf(np.ascontiguousarray(q), n, off, tri, d, g)
        return d, g @ self.mat.T


def _vec(v, n, name, label):
    a = np.asarray(v, dtype=float).reshape(-1)
    if a.shape != (n,) or not np.all(np.isfinite(a)):
        raise SpecError(f"obstacle {name!r}: {label} must be a finite ({n},) vector, got "
                        f"{np.asarray(v).tolist()}")
    return a.copy()


def _sphere(q, r):
    n = np.sqrt(np.einsum("ij,ij->i", q, q))
    safe = np.maximum(n, _TINY)
    g = np.where(n[:, None] > _TINY, q / safe[:, None], np.array([0.0, 0.0, 1.0]))
    return n - r, g


def _ellipsoid(q, r):
    a = q / r
    b = q / (r * r)
    k0 = np.sqrt(np.einsum("ij,ij->i", a, a))
    k1 = np.sqrt(np.einsum("ij,ij->i", b, b))
    k0s = np.maximum(k0, _TINY)
    k1s = np.maximum(k1, _TINY)
    d = k0 * (k0 - 1.0) / k1s
    dk0 = b / k0s[:, None]  # grad k0 = (q/r^2)/k0
    dk1 = (q / r ** 4) / k1s[:, None]
    g = ((2.0 * k0 - 1.0) * k1)[:, None] * dk0 - (k0 * (k0 - 1.0))[:, None] * dk1
    g = g / (k1s * k1s)[:, None]
    gn = np.sqrt(np.einsum("ij,ij->i", g, g))
    g = np.where(gn[:, None] > _TINY, g / np.maximum(gn, _TINY)[:, None], np.array([0.0, 0, 1]))
    d = np.where(k0 > _TINY, d, -float(np.min(r)))
    return d, g


def _box(q, b):
    s = np.where(q >= 0, 1.0, -1.0)
    w = np.abs(q) - b
    out = np.maximum(w, 0.0)
    no = np.sqrt(np.einsum("ij,ij->i", out, out))
    inside = no <= 0.0
    ax = np.argmax(w, axis=1)
    d = np.where(inside, w[np.arange(len(q)), ax], no)
    g_out = s * out / np.maximum(no, _TINY)[:, None]
    g_in = np.zeros_like(q)
    g_in[np.arange(len(q)), ax] = s[np.arange(len(q)), ax]
    return d, np.where(inside[:, None], g_in, g_out)


def _cylinder(q, r, hh):
    rho = np.sqrt(q[:, 0] ** 2 + q[:, 1] ** 2)
    ur = np.where(rho[:, None] > _TINY, q[:, :2] / np.maximum(rho, _TINY)[:, None],
                  np.array([1.0, 0.0]))
    sz = np.where(q[:, 2] >= 0, 1.0, -1.0)
    w = np.stack([rho - r, np.abs(q[:, 2]) - hh], axis=1)
    out = np.maximum(w, 0.0)
    no = np.sqrt(np.einsum("ij,ij->i", out, out))
    inside = no <= 0.0
    radial = w[:, 0] >= w[:, 1]
    d = np.where(inside, np.max(w, axis=1), no)
    a = np.where(inside, np.where(radial, 1.0, 0.0), out[:, 0] / np.maximum(no, _TINY))
    bz = np.where(inside, np.where(radial, 0.0, 1.0), out[:, 1] / np.maximum(no, _TINY))
    g = np.concatenate([a[:, None] * ur, (bz * sz)[:, None]], axis=1)
    return d, g


@nb.njit(cache=True)
def _hull_sdf(q, n, off, tri, d, g):
    """Exact signed distance to a convex polytope given by facet planes and triangles."""
    M = q.shape[0]
    F = n.shape[0]
    for i in range(M):
        px, py, pz = q[i, 0], q[i, 1], q[i, 2]
        best = -1e300
        bf = 0
        for f in range(F):
            s = n[f, 0] * px + n[f, 1] * py + n[f, 2] * pz + off[f]
            if s > best:
                best = s
                bf = f
        if best <= 0.0:
            d[i] = best
            g[i, 0], g[i, 1], g[i, 2] = n[bf, 0], n[bf, 1], n[bf, 2]
            continue
        bd = 1e300
        bx = by = bz = 0.0
        for f in range(F):
            if n[f, 0] * px + n[f, 1] * py + n[f, 2] * pz + off[f] <= 0.0:
                continue  # the closest point lies on a facet the point is outside of
            qx, qy, qz = _closest_on_triangle(px, py, pz, tri[f])
            dd = (px - qx) ** 2 + (py - qy) ** 2 + (pz - qz) ** 2
            if dd < bd:
                bd = dd
                bx, by, bz = qx, qy, qz
        dist = math.sqrt(bd)
        d[i] = dist
        if dist > _TINY:
            g[i, 0], g[i, 1], g[i, 2] = (px - bx) / dist, (py - by) / dist, (pz - bz) / dist
        else:
            g[i, 0], g[i, 1], g[i, 2] = n[bf, 0], n[bf, 1], n[bf, 2]


@nb.njit(cache=True, inline="always")
def _closest_on_triangle(px, py, pz, t):
    """Closest point of triangle t (3, 3) to P (Ericson, Real-Time Collision Detection 5.1.5)."""
    ax, ay, az = t[0, 0], t[0, 1], t[0, 2]
    bx, by, bz = t[1, 0], t[1, 1], t[1, 2]
    cx, cy, cz = t[2, 0], t[2, 1], t[2, 2]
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

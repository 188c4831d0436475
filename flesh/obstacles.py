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
* ``hfield``: MuJoCo's height field: ``heights`` (nrow, ncol) local elevations in m (MuJoCo's
  normalised data times ``size[2]``) on the grid ``x in [-size[0], size[0]]`` (columns),
  ``y in [-size[1], size[1]]`` (rows), down to ``z = -size[2]`` here (the base depth,
  MuJoCo's ``size[3]``). Distance: the vertical gap to the bilinear surface divided by
  ``sqrt(1 + |grad H|^2)`` (first order: exact on planar cells), its unit normal as the
  gradient; below the base and beyond the sides, the distance to those faces when larger.

The gradient is the unit gradient of the distance (the outward normal on the surface).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numba as nb
import numpy as np

from flesh.errors import SpecError
from flesh.layout import (
    INLINED,
    NOT_INLINED,
    OBS_HULL0,
    OBS_HULL1,
    OBS_MAT,
    OBS_POS,
    OBS_SIZE,
    OBS_TYPE,
    OBS_WIDTH,
    ObstacleTable,
    empty_obstacles,
)
from flesh.skeletons import closest_point_on_triangle

TYPES = ("plane", "sphere", "capsule", "ellipsoid", "box", "cylinder", "mesh", "hfield")
_TINY = 1e-12  # m: below this a distance has no direction
TYPE_CODE = {t: i for i, t in enumerate(TYPES)}  # the type argument of the compiled sdf
_EYE = np.eye(3)
_ORTHO_TOL = 1e-6 + 1e-5 * _EYE  # np.allclose(mat mat^T, I, atol=1e-6): atol + rtol |I|
_NO_HULL = (np.zeros((0, 3)), np.zeros(0), np.zeros((0, 3, 3)))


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
        friction: Coulomb mu (MuJoCo's geom ``friction[0]``).
        priority: MuJoCo's geom ``priority`` (the higher one's friction wins in a pair).
        heights: (nrow, ncol) hfield elevations in the local frame, m (hfield only).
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
    friction: float = 1.0
    priority: int = 0
    heights: np.ndarray | None = None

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
        if not np.all(np.abs(self.mat @ self.mat.T - _EYE) <= _ORTHO_TOL):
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
        if self.type == "hfield":
            h = np.asarray(self.heights if self.heights is not None else np.zeros((0, 0)),
                           dtype=float)
            if h.ndim != 2 or min(h.shape) < 2 or not np.all(np.isfinite(h)) \
                    or np.any(self.size[:2] <= 0):
                raise SpecError(f"obstacle {self.name!r}: an hfield needs finite heights "
                                f"(nrow >= 2, ncol >= 2) and size[:2] > 0, got heights "
                                f"{h.shape}, size {self.size.tolist()}")
            self.heights = np.ascontiguousarray(h)
            # the compiled sdf reads [nrow, ncol, heights...] from the hull-offset slot; the
            # other two are padded to its length so a packed table keeps one facet range
            grid = np.concatenate([[h.shape[0], h.shape[1]], h.ravel()])
            self._hull = (np.zeros((len(grid), 3)), grid, np.zeros((len(grid), 3, 3)))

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
        """(M, 3) rigid-body velocity of the obstacle at world points (M, 3) (one point (3,):
        (3,)), m/s: ``vel + angvel x (x - pos)``, bit for bit ``vel + np.cross(angvel, x -
        pos)`` (:func:`_rigid_velocity_into`)."""
        x = np.asarray(points, dtype=float)
        pts = np.ascontiguousarray(x).reshape(-1, 3)
        out = np.empty_like(pts)
        _rigid_velocity_into(np.asarray(self.vel, dtype=float),
                             np.asarray(self.angvel, dtype=float),
                             np.asarray(self.pos, dtype=float), pts, out)
        return out.reshape(x.shape)

    def aabb(self) -> tuple[np.ndarray, np.ndarray]:
        """Conservative world AABB (lo, hi) of the solid, m (planes: infinite but along an
        axis-aligned normal, where the half-space is bounded above). Kept while the type,
        pose, size and shape arrays are the same (a static obstacle's box, asked for at
        every physics step, is made once); fresh copies are returned."""
        key = (self.type, np.asarray(self.pos, float).tobytes(),
               np.asarray(self.mat, float).tobytes(), np.asarray(self.size, float).tobytes(),
               id(self.vertices), id(self.heights))
        hit = self.__dict__.get("_aabb")
        if hit is None or hit[0] != key:
            hit = self._aabb = (key, self._world_aabb())
        return hit[1][0].copy(), hit[1][1].copy()

    def _world_aabb(self) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`aabb`, computed."""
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
        elif t == "hfield":
            sx, sy, base = self.size
            c = np.array([[x, y, z] for x in (-sx, sx) for y in (-sy, sy)
                          for z in (-base, float(self.heights.max()))])
            w = c @ self.mat.T
            return w.min(axis=0) + self.pos, w.max(axis=0) + self.pos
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
        P = np.ascontiguousarray(P)
        d = np.empty(len(P))
        g = np.empty((len(P), 3))
        sdf_into(P, *self.compiled_args(), d, g)
        return d, g

    def compiled_args(self) -> tuple:
        """Arguments of :func:`sdf_point` after the point, for other compiled kernels:
        ``(type code, size, pos, mat, hull normals, hull offsets, hull triangles)``."""
        n, off, tri = self._hull if self._hull is not None else _NO_HULL
        return (TYPE_CODE[self.type], self.size, self.pos, self.mat.reshape(9), n, off, tri)


def _vec(v, n, name, label):
    a = np.asarray(v, dtype=float).reshape(-1)
    if a.shape != (n,) or not np.all(np.isfinite(a)):
        raise SpecError(f"obstacle {name!r}: {label} must be a finite ({n},) vector, got "
                        f"{np.asarray(v).tolist()}")
    return a.copy()


# -- compiled distances (one function per type, local frame) ---------------------------
# Each returns (d, gx, gy, gz) at the local point q; the same formulas as the closed forms
# in the module docstring, point by point.

@nb.njit(cache=True, **NOT_INLINED, error_model="numpy")
def _sphere(qx, qy, qz, r):
    n = math.sqrt(qx * qx + qy * qy + qz * qz)
    if n > _TINY:
        return n - r, qx / n, qy / n, qz / n
    return n - r, 0.0, 0.0, 1.0


@nb.njit(cache=True, **NOT_INLINED, error_model="numpy")
def _ellipsoid(qx, qy, qz, r):
    ax, ay, az = qx / r[0], qy / r[1], qz / r[2]
    bx, by, bz = qx / (r[0] * r[0]), qy / (r[1] * r[1]), qz / (r[2] * r[2])
    k0 = math.sqrt(ax * ax + ay * ay + az * az)
    k1 = math.sqrt(bx * bx + by * by + bz * bz)
    k0s = max(k0, _TINY)
    k1s = max(k1, _TINY)
    d = k0 * (k0 - 1.0) / k1s
    a = (2.0 * k0 - 1.0) * k1 / k0s  # grad k0 = (q/r^2)/k0
    b = k0 * (k0 - 1.0) / k1s  # grad k1 = (q/r^4)/k1
    k2 = k1s * k1s
    gx = (a * bx - b * (qx / r[0] ** 4)) / k2
    gy = (a * by - b * (qy / r[1] ** 4)) / k2
    gz = (a * bz - b * (qz / r[2] ** 4)) / k2
    gn = math.sqrt(gx * gx + gy * gy + gz * gz)
    if gn > _TINY:
        gx, gy, gz = gx / gn, gy / gn, gz / gn
    else:
        gx, gy, gz = 0.0, 0.0, 1.0
    if not k0 > _TINY:
        d = -min(r[0], min(r[1], r[2]))
    return d, gx, gy, gz


@nb.njit(cache=True, **NOT_INLINED, error_model="numpy")
def _box(qx, qy, qz, b):
    sx = 1.0 if qx >= 0 else -1.0
    sy = 1.0 if qy >= 0 else -1.0
    sz = 1.0 if qz >= 0 else -1.0
    wx, wy, wz = abs(qx) - b[0], abs(qy) - b[1], abs(qz) - b[2]
    ox, oy, oz = max(wx, 0.0), max(wy, 0.0), max(wz, 0.0)
    no = math.sqrt(ox * ox + oy * oy + oz * oz)
    if no <= 0.0:  # inside: the nearest face (first of the largest w)
        if wx >= wy and wx >= wz:
            return wx, sx, 0.0, 0.0
        if wy >= wz:
            return wy, 0.0, sy, 0.0
        return wz, 0.0, 0.0, sz
    return no, sx * ox / no, sy * oy / no, sz * oz / no


@nb.njit(cache=True, **NOT_INLINED, error_model="numpy")
def _cylinder(qx, qy, qz, r, hh):
    rho = math.sqrt(qx * qx + qy * qy)
    if rho > _TINY:
        ux, uy = qx / rho, qy / rho
    else:
        ux, uy = 1.0, 0.0
    sz = 1.0 if qz >= 0 else -1.0
    w0, w1 = rho - r, abs(qz) - hh
    o0, o1 = max(w0, 0.0), max(w1, 0.0)
    no = math.sqrt(o0 * o0 + o1 * o1)
    if no <= 0.0:
        if w0 >= w1:
            return w0, ux, uy, 0.0
        return w1, 0.0, 0.0, sz
    a = o0 / no
    return no, a * ux, a * uy, o1 / no * sz


@nb.njit(cache=True, **NOT_INLINED, error_model="numpy")
def _hull(px, py, pz, n, off, tri, h0, h1):
    """Exact signed distance to a convex polytope given by facets ``h0 .. h1 - 1``."""
    best = -1e300
    bf = h0
    for f in range(h0, h1):
        s = n[f, 0] * px + n[f, 1] * py + n[f, 2] * pz + off[f]
        if s > best:
            best = s
            bf = f
    if best <= 0.0:
        return best, n[bf, 0], n[bf, 1], n[bf, 2]
    bd = 1e300
    bx = by = bz = 0.0
    for f in range(h0, h1):
        if n[f, 0] * px + n[f, 1] * py + n[f, 2] * pz + off[f] <= 0.0:
            continue  # the closest point lies on a facet the point is outside of
        qx, qy, qz = _closest_on_triangle(px, py, pz, tri[f])
        dd = (px - qx) ** 2 + (py - qy) ** 2 + (pz - qz) ** 2
        if dd < bd:
            bd = dd
            bx, by, bz = qx, qy, qz
    dist = math.sqrt(bd)
    if dist > _TINY:
        return dist, (px - bx) / dist, (py - by) / dist, (pz - bz) / dist
    return dist, n[bf, 0], n[bf, 1], n[bf, 2]


@nb.njit(cache=True, **NOT_INLINED, error_model="numpy")
def _hfield(qx, qy, qz, size, grid, h0):
    """Signed distance to a height field (module docstring) at the local point q.

    ``grid[h0], grid[h0 + 1]`` hold nrow and ncol, then the (nrow, ncol) local elevations (m)
    row-major (:meth:`Obstacle.compiled_args` packs them in the hull-offset slot).
    """
    nr, nc = int(grid[h0]), int(grid[h0 + 1])
    H0 = h0 + 2
    sx, sy, base = size[0], size[1], size[2]
    u = min(max((qx / sx + 1.0) * 0.5 * (nc - 1), 0.0), nc - 1.0)
    v = min(max((qy / sy + 1.0) * 0.5 * (nr - 1), 0.0), nr - 1.0)
    c0 = min(int(u), nc - 2)
    r0 = min(int(v), nr - 2)
    fu, fv = u - c0, v - r0
    k = H0 + r0 * nc + c0
    h00, h01, h10, h11 = grid[k], grid[k + 1], grid[k + nc], grid[k + nc + 1]
    h = (1.0 - fv) * ((1.0 - fu) * h00 + fu * h01) + fv * ((1.0 - fu) * h10 + fu * h11)
    hx = ((1.0 - fv) * (h01 - h00) + fv * (h11 - h10)) * 0.5 * (nc - 1) / sx
    hy = ((1.0 - fu) * (h10 - h00) + fu * (h11 - h01)) * 0.5 * (nr - 1) / sy
    nrm = math.sqrt(1.0 + hx * hx + hy * hy)
    d, gx, gy, gz = (qz - h) / nrm, -hx / nrm, -hy / nrm, 1.0 / nrm
    if -(qz + base) > d:
        d, gx, gy, gz = -(qz + base), 0.0, 0.0, -1.0
    if abs(qx) - sx > d:
        d, gx, gy, gz = abs(qx) - sx, (1.0 if qx >= 0 else -1.0), 0.0, 0.0
    if abs(qy) - sy > d:
        d, gx, gy, gz = abs(qy) - sy, 0.0, (1.0 if qy >= 0 else -1.0), 0.0
    return d, gx, gy, gz


@nb.njit(cache=True, **INLINED, error_model="numpy")
def plane_sdf(px, py, pz, pos, mat):
    """:func:`sdf_point` of a plane (type 0: local z = 0, outward +z), inlined into the loops
    that read it at every point of a lattice (there a call of :func:`sdf_point`, its
    arguments passed field by field, costs ten times the arithmetic)."""
    d = (px - pos[0]) * mat[2] + (py - pos[1]) * mat[5] + (pz - pos[2]) * mat[8]
    return (d, mat[0] * 0.0 + mat[1] * 0.0 + mat[2] * 1.0,  # _sdf's g @ mat.T of (0, 0, 1)
            mat[3] * 0.0 + mat[4] * 0.0 + mat[5] * 1.0,
            mat[6] * 0.0 + mat[7] * 0.0 + mat[8] * 1.0)


@nb.njit(cache=True, **NOT_INLINED, error_model="numpy")
def _sdf(px, py, pz, t, size, pos, mat, hn, hoff, htri, h0, h1):
    """Signed distance and unit world gradient of one obstacle at the world point p.

    ``mat`` is the (9,) row-major rotation local -> world; entries ``h0 .. h1 - 1`` of
    ``hn, hoff, htri`` (local frame) hold a mesh's hull facets or an hfield's grid
    (:func:`_hfield`).
    """
    if t == 0:
        return plane_sdf(px, py, pz, pos, mat)
    dx, dy, dz = px - pos[0], py - pos[1], pz - pos[2]
    qx = dx * mat[0] + dy * mat[3] + dz * mat[6]  # (p - pos) @ mat
    qy = dx * mat[1] + dy * mat[4] + dz * mat[7]
    qz = dx * mat[2] + dy * mat[5] + dz * mat[8]
    if t == 1:
        d, gx, gy, gz = _sphere(qx, qy, qz, size[0])
    elif t == 2:  # capsule: sphere around the closest point of the segment
        z = min(max(qz, -size[1]), size[1])
        d, gx, gy, gz = _sphere(qx, qy, qz - z, size[0])
    elif t == 3:
        d, gx, gy, gz = _ellipsoid(qx, qy, qz, size)
    elif t == 4:
        d, gx, gy, gz = _box(qx, qy, qz, size)
    elif t == 5:
        d, gx, gy, gz = _cylinder(qx, qy, qz, size[0], size[1])
    elif t == 6:
        d, gx, gy, gz = _hull(qx, qy, qz, hn, hoff, htri, h0, h1)
    else:
        d, gx, gy, gz = _hfield(qx, qy, qz, size, hoff, h0)
    return (d, mat[0] * gx + mat[1] * gy + mat[2] * gz,  # g @ mat.T
            mat[3] * gx + mat[4] * gy + mat[5] * gz,
            mat[6] * gx + mat[7] * gy + mat[8] * gz)


@nb.njit(cache=True, **NOT_INLINED, error_model="numpy")
def sdf_point(px, py, pz, t, size, pos, mat, hn, hoff, htri):
    """Signed distance and unit world gradient of one obstacle at the world point p.

    Args:
        px, py, pz: world point, m.
        t, size, pos, mat, hn, hoff, htri: :meth:`Obstacle.compiled_args`.

    Returns:
        (d, gx, gy, gz): m and the world gradient.
    """
    return _sdf(px, py, pz, t, size, pos, mat, hn, hoff, htri, np.int64(0), hn.shape[0])


@nb.njit(cache=True, **NOT_INLINED, error_model="numpy")
def table_sdf(px, py, pz, obst, k):
    """:func:`sdf_point` of row k of an :class:`~flesh.layout.ObstacleTable`."""
    row = obst.rows[k]
    return _sdf(px, py, pz, int(row[OBS_TYPE]), row[OBS_SIZE:OBS_SIZE + 3],
                row[OBS_POS:OBS_POS + 3], row[OBS_MAT:OBS_MAT + 9], obst.hull_n,
                obst.hull_off, obst.hull_tri, int(row[OBS_HULL0]), int(row[OBS_HULL1]))


@nb.njit(cache=True, **INLINED, error_model="numpy")
def table_sdf_inline(px, py, pz, obst, k):
    """:func:`table_sdf` with a sphere's arithmetic inlined (the operations of :func:`_sdf`
    and :func:`_sphere` in their order: the same values bit for bit), other types behind
    the call. For a point evaluator's hot loop: the call, its arrays passed field by field,
    cost ~120 ns a point against a few ns of arithmetic (a ball pressed into a tracked skin,
    measured)."""
    row = obst.rows[k]
    if int(row[OBS_TYPE]) != 1:
        return table_sdf(px, py, pz, obst, k)
    dx, dy, dz = px - row[OBS_POS], py - row[OBS_POS + 1], pz - row[OBS_POS + 2]
    m0, m1, m2 = row[OBS_MAT], row[OBS_MAT + 1], row[OBS_MAT + 2]
    m3, m4, m5 = row[OBS_MAT + 3], row[OBS_MAT + 4], row[OBS_MAT + 5]
    m6, m7, m8 = row[OBS_MAT + 6], row[OBS_MAT + 7], row[OBS_MAT + 8]
    qx = dx * m0 + dy * m3 + dz * m6  # (p - pos) @ mat
    qy = dx * m1 + dy * m4 + dz * m7
    qz = dx * m2 + dy * m5 + dz * m8
    n = math.sqrt(qx * qx + qy * qy + qz * qz)
    d = n - row[OBS_SIZE]
    gx, gy, gz = (qx / n, qy / n, qz / n) if n > _TINY else (0.0, 0.0, 1.0)
    return d, m0 * gx + m1 * gy + m2 * gz, m3 * gx + m4 * gy + m5 * gz, m6 * gx + m7 * gy + m8 * gz


@nb.njit(cache=True, _nrt=False, error_model="numpy")
def _rigid_velocity_into(vel, w, pos, points, out):
    """out (M, 3) = vel + w x (points - pos): the rigid-body velocity field at points (M, 3),
    each component's products and difference in :func:`flesh.vec.cross`'s (and
    ``np.cross``'s) order, so the values are NumPy's bit for bit (no contraction into fused
    multiply-adds: Numba compiles without fast-math). One call per contact patch against an
    obstacle, where the NumPy expression cost ~17 us of array handling."""
    for k in range(points.shape[0]):
        rx, ry, rz = points[k, 0] - pos[0], points[k, 1] - pos[1], points[k, 2] - pos[2]
        out[k, 0] = vel[0] + (w[1] * rz - w[2] * ry)
        out[k, 1] = vel[1] + (w[2] * rx - w[0] * rz)
        out[k, 2] = vel[2] + (w[0] * ry - w[1] * rx)


def pack_obstacles(obstacles) -> ObstacleTable:
    """Pack obstacles into one :class:`~flesh.layout.ObstacleTable` (rows in order)."""
    if not len(obstacles):
        return empty_obstacles()
    rows = np.zeros((len(obstacles), OBS_WIDTH))
    hulls = []
    h = 0
    for k, o in enumerate(obstacles):
        rows[k, OBS_TYPE] = TYPE_CODE[o.type]
        rows[k, OBS_SIZE:OBS_SIZE + 3] = o.size
        rows[k, OBS_POS:OBS_POS + 3] = o.pos
        rows[k, OBS_MAT:OBS_MAT + 9] = o.mat.reshape(9)
        hull = o._hull if o._hull is not None else _NO_HULL
        rows[k, OBS_HULL0] = h
        h += len(hull[0])
        rows[k, OBS_HULL1] = h
        hulls.append(hull)
    cat = lambda i, shape: np.ascontiguousarray(
        np.concatenate([x[i] for x in hulls]).reshape(shape))
    return ObstacleTable(rows, cat(0, (-1, 3)), cat(1, (-1,)), cat(2, (-1, 3, 3)))


@nb.njit(cache=True, _nrt=False, error_model="numpy")
def sdf_into(P, t, size, pos, mat, hn, hoff, htri, d, g):
    """Batched :func:`sdf_point`: P (M, 3) world -> d (M,), g (M, 3) (preallocated)."""
    for i in range(P.shape[0]):
        d[i], g[i, 0], g[i, 1], g[i, 2] = sdf_point(P[i, 0], P[i, 1], P[i, 2], t, size, pos,
                                                    mat, hn, hoff, htri)


@nb.njit(cache=True, **NOT_INLINED, error_model="numpy")
def _closest_on_triangle(px, py, pz, t):
    """Closest point of triangle t (3, 3) to P."""
    return closest_point_on_triangle(px, py, pz, t[0, 0], t[0, 1], t[0, 2], t[1, 0], t[1, 1],
                                     t[1, 2], t[2, 0], t[2, 1], t[2, 2])

"""Oracles for flesh.obstacles (signed distances of MuJoCo-like geoms) and rigid contact:
a deformable part pressed on each geom type never sinks into it (section 3.1, rigid f2)."""

from __future__ import annotations

import numba as nb
import numpy as np
import pytest
import trimesh
from scipy.spatial import cKDTree
from skimage.measure import marching_cubes

from flesh.contact import ContactSolver, Material
from flesh.deform import DeformParams
from flesh.errors import SpecError
from flesh.field import Layer
from flesh.kernels import make_kernel
from flesh.obstacles import TYPES, Obstacle, pack_obstacles, table_sdf, table_sdf_inline
from flesh.skeletons import make_skeleton

C = 0.5
E = 0.05
KERNEL = make_kernel("poly", c=C, e=E)
DEF = DeformParams.from_fractions(C)
SINK_TOL = 0.01 * E  # brief: no skin vertex deeper than 1 % of the thickness


def rot(axis, ang):
    axis = np.asarray(axis, float) / np.linalg.norm(axis)
    K = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    return np.eye(3) + np.sin(ang) * K + (1 - np.cos(ang)) * K @ K


ICO = trimesh.creation.icosphere(subdivisions=2, radius=0.1)
TILT = rot([0, 0, 1], 0.3)


def obstacles():
    """Each type with its top surface through the origin (normal +z there)."""
    x2z = rot([0, 1, 0], np.pi / 2)  # local z -> world x: a horizontal capsule/cylinder
    return {
        "plane": Obstacle("plane", [0, 0, 0], [0, 0, 0], rot([1, 1, 0], 0.0)),
        "sphere": Obstacle("sphere", [0.1, 0, 0], [0, 0, -0.1]),
        "capsule": Obstacle("capsule", [0.05, 0.1, 0], [0, 0, -0.05], x2z),
        "ellipsoid": Obstacle("ellipsoid", [0.15, 0.12, 0.05], [0, 0, -0.05], TILT),
        "box": Obstacle("box", [0.1, 0.08, 0.05], [0, 0, -0.05], TILT),
        "cylinder": Obstacle("cylinder", [0.1, 0.05, 0], [0, 0, -0.05]),
        "mesh": Obstacle("mesh", pos=[0, 0, -ICO.vertices[:, 2].max()], vertices=ICO.vertices,
                         faces=ICO.faces),
        # a planar ramp (every bilinear cell planar: the distance is exact), 0 at x = 0
        "hfield": Obstacle("hfield", [0.3, 0.3, 0.1], [0, 0, 0],
                           heights=np.tile(0.01 * (np.arange(5) - 2.0), (5, 1))),
    }


def reference_sdf(o: Obstacle, P):
    """Brute force: distance to a dense surface sample, sign from trimesh containment."""
    t = o.type
    if t == "sphere":
        m = trimesh.creation.icosphere(5, radius=o.size[0])
    elif t == "capsule":
        m = trimesh.creation.capsule(height=2 * o.size[1], radius=o.size[0], count=[96, 96])
    elif t == "box":
        m = trimesh.creation.box(extents=2 * o.size)
    elif t == "cylinder":
        m = trimesh.creation.cylinder(radius=o.size[0], height=2 * o.size[1], sections=256)
    elif t == "mesh":
        m = trimesh.convex.convex_hull(o.vertices)
    else:
        raise AssertionError(t)
    q = (P - o.pos) @ o.mat
    surf = np.vstack([m.vertices, m.sample(300000, seed=0)])
    d, _ = cKDTree(surf).query(q)
    r = o.size[0]
    if t == "sphere":
        inside = np.linalg.norm(q, axis=1) < r
    elif t == "capsule":
        z = np.clip(q[:, 2], -o.size[1], o.size[1])
        inside = np.linalg.norm(q - np.column_stack([0 * z, 0 * z, z]), axis=1) < r
    elif t == "box":
        inside = np.all(np.abs(q) < o.size, axis=1)
    elif t == "cylinder":
        inside = (np.hypot(q[:, 0], q[:, 1]) < r) & (np.abs(q[:, 2]) < o.size[1])
    else:
        n = m.face_normals
        inside = np.all(q @ n.T - np.einsum("ij,ij->i", n, m.triangles[:, 0]) <= 0, axis=1)
    return np.where(inside, -d, d)


@pytest.mark.parametrize("kind", ["sphere", "capsule", "box", "cylinder", "mesh"])
def test_exact_sdf_against_brute_force(kind):
    o = obstacles()[kind]
    rng = np.random.default_rng(1)
    lo, hi = o.aabb()
    P = rng.uniform(lo - 0.03, hi + 0.03, size=(300, 3))
    d, _ = o.sdf(P)
    ref = reference_sdf(o, P)
    err = np.abs(d - ref)
    print(f"{kind}: max |sdf - brute force| {err.max():.2e} m")
    assert err.max() < 2.5e-3  # the surface sample's spacing (sign and value)
    assert np.all(np.sign(d[np.abs(ref) > 3e-3]) == np.sign(ref[np.abs(ref) > 3e-3]))


@pytest.mark.parametrize("kind", TYPES)
def test_gradient_matches_finite_differences_and_aabb_is_conservative(kind):
    o = obstacles()[kind]
    rng = np.random.default_rng(2)
    lo, hi = o.aabb()
    blo = np.where(np.isfinite(lo), lo, -0.3) - 0.05
    bhi = np.where(np.isfinite(hi), hi, 0.3) + 0.05
    P = rng.uniform(blo, bhi, size=(2000, 3))
    d, g = o.sdf(P)
    assert np.allclose(np.linalg.norm(g, axis=1), 1.0, atol=1e-9)
    ins = d <= 0
    assert np.all((P[ins] >= lo - 1e-12) & (P[ins] <= hi + 1e-12))
    h = 1e-6
    fd = np.stack([(o.sdf(P + h * ax)[0] - o.sdf(P - h * ax)[0]) / (2 * h)
                   for ax in np.eye(3)], axis=1)
    smooth = np.linalg.norm(fd, axis=1) > 0.999  # away from creases (medial axis)
    ok = np.linalg.norm(fd - g, axis=1) < 1e-4
    if kind == "ellipsoid":  # approximate distance: its gradient, not unit length off the skin
        fd = fd / np.linalg.norm(fd, axis=1, keepdims=True)
        ok = np.linalg.norm(fd - g, axis=1) < 1e-4
        smooth = np.ones(len(P), bool)
    assert ok[smooth].mean() > 0.995


def test_ellipsoid_zero_set_is_exact():
    o = obstacles()["ellipsoid"]
    rng = np.random.default_rng(4)
    u = rng.normal(size=(500, 3))
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    P = (u * o.size) @ o.mat.T + o.pos
    d, g = o.sdf(P)
    assert np.abs(d).max() < 1e-12
    n_exact = (u / o.size) @ o.mat.T
    n_exact /= np.linalg.norm(n_exact, axis=1, keepdims=True)
    assert np.abs(g - n_exact).max() < 1e-9


def test_unknown_type_lists_valid_types():
    with pytest.raises(SpecError, match="plane.*mesh"):
        Obstacle("sdf")  # MuJoCo sdf plugins stay MuJoCo's
    with pytest.raises(SpecError, match="size"):
        Obstacle("sphere", [0, 0, 0])


@pytest.mark.parametrize("kind", TYPES)
def test_pressed_part_never_sinks_into_the_obstacle(kind):
    o = obstacles()[kind]
    depth = 0.012
    sk = [make_skeleton("s0", "point", [0.0, 0.0, E - depth], KERNEL, body=1),
          make_skeleton("s1", "point", [0.02, 0.0, E - depth + 0.004], KERNEL, body=1)]
    L = Layer(sk)
    S = ContactSolver([L], [o], materials=[Material(1e4, 0.0, DEF)])
    patches = S.step()
    assert len(patches) == 1
    p = patches[0]
    assert p.force[2] > 0 and np.allclose(p.forces2.force.sum(0), -p.force, atol=1e-12)
    assert p.max_penetration > 0.5 * depth
    h = 0.002
    axes = [np.arange(-0.12, 0.14 + h / 2, h), np.arange(-0.11, 0.11 + h / 2, h),
            np.arange(-0.03, 0.14 + h / 2, h)]
    P = np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, 3)
    v, _ = L.field(P)
    verts, _, _, _ = marching_cubes(v.reshape([len(a) for a in axes]), C, spacing=(h,) * 3)
    verts = verts.astype(float) + [a[0] for a in axes]
    d, _ = o.sdf(verts)
    print(f"{kind}: deepest skin vertex {-d.min():.2e} m, force {p.force.round(4)} N, "
          f"penetration {p.max_penetration:.4f} m, {len(p.points)} samples")
    assert -d.min() <= SINK_TOL
    # the skin rests on the obstacle over the patch (it follows the surface)
    assert np.sum(np.abs(d) < 1e-4) > 10


@nb.njit(cache=False, _nrt=False, error_model="numpy")
def _both_sdfs(P, obst, out):
    for m in range(P.shape[0]):
        for k in range(obst.rows.shape[0]):
            out[m, k, 0], out[m, k, 1], out[m, k, 2], out[m, k, 3] = table_sdf_inline(
                P[m, 0], P[m, 1], P[m, 2], obst, k)
            out[m, k, 4], out[m, k, 5], out[m, k, 6], out[m, k, 7] = table_sdf(
                P[m, 0], P[m, 1], P[m, 2], obst, k)


def test_inlined_table_sdf_is_the_call_bit_for_bit():
    """flesh.obstacles.table_sdf_inline (a sphere's arithmetic inlined into the tracked skin's
    deformed field) gives table_sdf's values bit for bit, for every type, at random points,
    at a rotated sphere's centre and on its surface."""
    obs = list(obstacles().values()) + [Obstacle("sphere", [0.07, 0, 0], [0.01, 0.02, 0.03],
                                                 TILT)]
    T = pack_obstacles(obs)
    rng = np.random.default_rng(3)
    P = rng.uniform(-0.3, 0.3, size=(3000, 3))
    P[0], P[1] = obs[-1].pos, obs[-1].pos + obs[-1].mat @ [0.07, 0.0, 0.0]
    out = np.full((len(P), len(obs), 8), np.nan)
    _both_sdfs(P, T, out)
    assert out[:, :, :4].tobytes() == out[:, :, 4:].tobytes()
    assert np.all(np.isfinite(out))


def test_velocity_at_is_the_rigid_field_bit_for_bit():
    """``Obstacle.velocity_at`` (compiled) is ``vel + np.cross(angvel, x - pos)`` exactly, and
    a rigid-body field: the relative velocity of two points is normal to their offset
    (``angvel x r`` is orthogonal to r)."""
    rng = np.random.default_rng(3)
    o = Obstacle("sphere", [0.1, 0, 0], pos=rng.normal(size=3), mat=TILT,
                 vel=rng.normal(size=3), angvel=rng.normal(size=3) * 5, name="b")
    x = rng.normal(size=(257, 3))
    v = o.velocity_at(x)
    np.testing.assert_array_equal(v, o.vel + np.cross(o.angvel, x - o.pos))
    dv, dx = v[1:] - v[:-1], x[1:] - x[:-1]
    assert np.max(np.abs(np.sum(dv * dx, axis=1))) < 1e-12 * np.max(np.abs(v)) * 10
    assert o.velocity_at(x[:0]).shape == (0, 3)
    np.testing.assert_array_equal(o.velocity_at(x[3]), v[3])


def test_aabb_follows_the_pose_and_its_copies_are_the_callers():
    """The box is kept while the pose is the same, made again when the pose, the size or
    the mesh changes, and the arrays returned are the caller's: mutating them leaves the
    next answer alone."""
    o = Obstacle("box", [0.1, 0.2, 0.3], pos=[0.0, 0.0, 0.0], mat=TILT, name="b")
    lo, hi = o.aabb()
    want = o._world_aabb()
    np.testing.assert_array_equal(lo, want[0])
    lo[:] = 99.0
    np.testing.assert_array_equal(o.aabb()[0], want[0])
    o.pos = np.array([1.0, -2.0, 0.5])
    lo2, hi2 = o.aabb()
    np.testing.assert_allclose(lo2, want[0] + o.pos, rtol=0, atol=1e-15)
    np.testing.assert_allclose(hi2, want[1] + o.pos, rtol=0, atol=1e-15)
    o.size = np.array([0.2, 0.2, 0.3])
    assert o.aabb()[1][0] > hi2[0]  # a larger box along x

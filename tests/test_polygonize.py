"""Skins: analytic shapes, narrow band == full grid, tracked skin on the isosurface."""

from __future__ import annotations

import math

import numpy as np
import pytest
from oracles import project_tracked

from flesh.blending import build_graph
from flesh.field import Layer
from flesh.kernels import make_kernel
from flesh.polygonize import (
    DEFAULT_RESOLUTION,
    TrackedSkin,
    full_grid_skin,
    kernel_slope_cap,
    skin,
    skin_part,
)
from flesh.skeletons import make_skeleton

VOLUME_TOL = 0.01  # the default resolution's promise
RADIUS_TOL = 2e-3  # marching cubes puts vertices on grid edges by linear interpolation
TRACK_TOL = 1e-6  # tracked vertices on the isosurface, in thicknesses e


def _point_layer(centre, e=0.1):
    return Layer([make_skeleton("p", "point", centre, make_kernel(e=e))])


@pytest.mark.parametrize("seed", [0, 1])
def test_point_sphere(seed):
    rng = np.random.default_rng(seed)
    e = 0.05 + 0.1 * rng.random()
    centre = rng.normal(size=3)
    m = skin_part(_point_layer(centre, e), 0, DEFAULT_RESOLUTION)
    assert m.is_watertight
    assert m.volume > 0
    assert abs(m.volume / (4 / 3 * math.pi * e**3) - 1) < VOLUME_TOL
    r = np.linalg.norm(m.vertices - centre, axis=1)
    assert np.abs(r - e).max() < RADIUS_TOL * e
    radial = (m.vertices - centre) / r[:, None]
    assert np.einsum("ij,ij->i", m.vertex_normals, radial).min() > 1 - 1e-9


def test_capsule_volume():
    e, L = 0.08, 0.5
    k = make_kernel(e=e)
    layer = Layer([make_skeleton("s", "segment", [[0, 0, 0], [L, 0.1, -0.2]], k)])
    Lr = math.dist([0, 0, 0], [L, 0.1, -0.2])
    m = skin_part(layer)
    assert m.is_watertight and m.volume > 0
    assert abs(m.volume / (math.pi * e**2 * Lr + 4 / 3 * math.pi * e**3) - 1) < VOLUME_TOL


def _blobby(seed, n=6):
    rng = np.random.default_rng(seed)
    sk = []
    for i in range(n):
        e = 0.05 + 0.05 * rng.random()
        k = make_kernel(e=e, R=2.5 * e)
        if i % 2:
            p = rng.normal(scale=0.08, size=(2, 3))
            sk.append(make_skeleton(f"s{i}", "segment", p, k, radii=[e, 0.8 * e]))
        else:
            sk.append(make_skeleton(f"s{i}", "point", rng.normal(scale=0.08, size=3), k))
    return Layer(sk)


@pytest.mark.parametrize("seed", [0, 3])
def test_narrow_band_equals_full_grid(seed):
    layer = _blobby(seed)
    stats = {}
    nb = skin_part(layer, 0, 48, stats=stats)
    full = full_grid_skin(layer, 0, 48)
    assert stats["active_blocks"] < stats["blocks"]  # the band did skip blocks
    assert len(nb.vertices) == len(full.vertices) > 0
    assert np.array_equal(nb.faces, full.faces)
    assert abs(nb.volume - full.volume) < 1e-9
    assert nb.is_watertight and nb.volume > 0


@pytest.mark.parametrize("levels", [(16, 4), (32, 4), (8,)])
def test_narrow_band_with_other_octree_levels_equals_full_grid(levels, monkeypatch):
    # the classification's depth-first stack holds every level's children: with edges that
    # shrink 4x or 8x a level (64 or 512 children) it must not overrun (it was sized for 8)
    import flesh.polygonize as poly

    layer = _blobby(0)
    full = full_grid_skin(layer, 0, 64)
    monkeypatch.setattr(poly, "CLASSIFY_LEVELS", levels)
    stats = {}
    nb = skin_part(layer, 0, 64, stats=stats)
    assert stats["active_blocks"] < stats["blocks"]
    assert np.array_equal(nb.vertices, full.vertices)
    assert np.array_equal(nb.faces, full.faces)


def test_lipschitz_bound_holds():
    layer = _blobby(1)
    G = sum(kernel_slope_cap(row) for row in layer.kern)
    pts = np.random.default_rng(2).normal(scale=0.15, size=(4000, 3))
    _, g = layer.field(pts)
    assert np.linalg.norm(g, axis=1).max() <= G


def test_empty_part_gives_empty_mesh():
    # two parts: one is a sphere; the other's thickness is pushed below zero by eps
    k = make_kernel(e=0.1)
    sk = [make_skeleton("a", "point", [0, 0, 0], k), make_skeleton("b", "point", [1, 0, 0], k)]
    layer = Layer(sk, build_graph(["a", "b"], groups={"a": ["a"], "b": ["b"]}))
    layer.set_eps([0.0, -0.15])
    meshes = skin(layer, 32)
    assert set(meshes) == {"a", "b"}
    assert len(meshes["b"].faces) == 0 and len(meshes["b"].vertices) == 0
    assert meshes["a"].is_watertight
    assert len(full_grid_skin(layer, "b", 32).faces) == 0


def _rot_z(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]])


def _limb(e=0.06, L=0.35):
    k = make_kernel(e=e)
    sk = [make_skeleton("upper", "segment", [[0, 0, 0], [L, 0, 0]], k, radii=[e, 0.85 * e],
                        frame=0),
          make_skeleton("lower", "segment", [[0, 0, 0], [L, 0, 0]], k,
                        radii=[0.85 * e, 0.7 * e], frame=1)]
    return Layer(sk), e, L


def _limb_pose(layer, L, t, bend):
    R0 = _rot_z(0.3 * t) @ np.array([[1, 0, 0], [0, 0, -1], [0, 1, 0.0]])  # tilted, moving
    p0 = np.array([0.2 * t, -0.1 * t, 0.05 * t * t])
    R1 = R0 @ _rot_z(bend)
    p1 = p0 + R0 @ np.array([L, 0, 0])
    layer.set_frames(np.stack([p0, p1]), np.stack([R0, R1]))


@pytest.mark.parametrize("deformed_path", [False, True])
def test_tracked_skin_on_bending_limb(deformed_path):
    layer, e, L = _limb()
    _limb_pose(layer, L, 0.0, 0.0)
    ts = TrackedSkin(layer, 0, resolution=48)
    faces0 = ts.faces.copy()
    V = len(ts.vertices)
    assert V > 500
    for i, bend in enumerate(np.linspace(0.0, 1.2, 7)):
        _limb_pose(layer, L, 0.1 * i, bend)
        if deformed_path:  # the NumPy oracle of the projection
            x, n, res = project_tracked(ts, layer)
            ts.vertices, ts.normals, ts.residuals = x, n, res
        else:
            ts.update(layer)
        f, g = layer.field(ts.vertices, 0)
        dist = np.abs(f - layer.c) / np.linalg.norm(g, axis=1)
        assert dist.max() < TRACK_TOL * e
        assert ts.residual < TRACK_TOL * e
        assert np.allclose(ts.normals, -g / np.linalg.norm(g, axis=1)[:, None])
        assert np.array_equal(ts.faces, faces0) and len(ts.vertices) == V
    assert ts.mesh().volume > 0


def test_tracked_skin_user_mesh_projects():
    layer = _point_layer([0.1, 0.2, 0.3], 0.1)
    rng = np.random.default_rng(5)
    m = skin_part(layer, 0, 24)
    v = m.vertices + rng.normal(scale=0.005, size=m.vertices.shape)
    ts = TrackedSkin(layer, 0, vertices=v, faces=m.faces)
    r = np.linalg.norm(ts.vertices - [0.1, 0.2, 0.3], axis=1)
    assert np.abs(r - 0.1).max() < 1e-9


def _blended_limb():
    """Three groups, a chain a - b - c (a and c do not blend): blended max of section 5.1."""
    e = 0.06
    k = make_kernel(e=e)
    sk = [make_skeleton("a", "segment", [[0, 0, 0], [0.3, 0, 0]], k, frame=0),
          make_skeleton("b", "point", [0.35, 0.0, 0.0], k, frame=1),
          make_skeleton("c", "segment", [[0.4, 0, 0], [0.7, 0, 0]], k, frame=1)]
    g = build_graph(["a", "b", "c"], groups={"a": ["a"], "b": ["b"], "c": ["c"]},
                    blend=[("a", "b"), ("b", "c")])
    return Layer(sk, g), e


def test_narrow_band_equals_full_grid_blended():
    layer, _ = _blended_limb()
    assert len(layer.parts) == 1 and len(layer.parts[0].groups) == 3
    stats = {}
    nb = skin_part(layer, 0, 48, stats=stats)
    full = full_grid_skin(layer, 0, 48)
    assert stats["active_blocks"] < stats["blocks"]
    assert np.array_equal(nb.faces, full.faces) and np.array_equal(nb.vertices, full.vertices)


@pytest.mark.parametrize("seed", [0, 1])
def test_skin_grid_box_is_the_part_bounds_of_its_groups(seed):
    """The marching-cubes grid's support box, taken over a part's primitives in one pass,
    is :meth:`Layer.part_bounds`' (a box per group, then their union) bit for bit, on a
    part of three groups after a move and a change of eps, and on each part of a layer
    of two parts."""
    from flesh.polygonize import BLOCK, _grid

    rng = np.random.default_rng(seed)
    layer, e = _blended_limb()
    layer.set_frames(rng.normal(scale=0.05, size=(2, 3)), np.tile(np.eye(3), (2, 1, 1)))
    layer.set_eps(rng.uniform(-0.3 * e, 0.3 * e, size=layer.n_skeletons))
    two = Layer([make_skeleton(n, "point", rng.normal(scale=0.3, size=3), make_kernel(e=0.05))
                 for n in ("a", "b", "c")],
                build_graph(["a", "b", "c"], groups={"x": ["a", "c"], "y": ["b"]}))
    for L in (layer, two):
        for p in L.parts:
            lo, hi = L.part_bounds(p.index)
            ext = hi - lo
            h = float(ext.max()) / 48
            nblocks = np.ceil(np.minimum((ext + 2.0 * h) / (h * BLOCK), 48 + 2)).astype(np.int64)
            origin, h_grid, nb_ = _grid(L, p.index, 48, BLOCK)
            assert h_grid == h and np.array_equal(nb_, nblocks)
            assert np.array_equal(origin, 0.5 * (lo + hi) - 0.5 * nblocks * BLOCK * h)


def _rigid_partner_deformation(layer, group, centre, radius):
    """A rigid ball pressed into the group: f2 = c - kappa sdf (section 3.1)."""
    from flesh.deform import DeformParams, deformation_row, make_table
    from flesh.layout import PartnerKind
    from flesh.obstacles import Obstacle, pack_obstacles

    centre = np.asarray(centre, float)
    pad = radius + 0.05
    row = deformation_row(group, PartnerKind.OBSTACLE, 0, DeformParams.from_fractions(layer.c),
                          np.zeros(3), centre - pad, centre + pad, layer.k[0])
    ball = Obstacle("sphere", [radius, 0, 0], pos=centre)
    return make_table([row], layer.n_skeletons, obstacles=pack_obstacles([ball]))


def test_narrow_band_with_deformation_equals_full_grid():
    layer, e = _blended_limb()
    layer.set_deformations(_rigid_partner_deformation(layer, 0, [0.15, 0.0, 0.08], 0.04))
    stats = {}
    nb = skin_part(layer, 0, 48, stats=stats)
    full = full_grid_skin(layer, 0, 48)
    assert stats["active_blocks"] < stats["blocks"]
    assert np.array_equal(nb.faces, full.faces) and np.array_equal(nb.vertices, full.vertices)


@pytest.mark.parametrize("deformed", [False, True])
def test_tracked_compiled_matches_general_path(deformed):
    """Multi-group parts and deformations: the compiled kernel (and its hybrid with the
    general path) gives the general path's result within rounding."""
    layer, e = _blended_limb()
    layer.set_frames(np.zeros((2, 3)), np.tile(np.eye(3), (2, 1, 1)))
    ts = TrackedSkin(layer, 0, resolution=40)
    assert ts.blend is not None  # the compiled blended carry is checked against the oracle's
    R = _rot_z(0.4)
    layer.set_frames(np.array([[0, 0, 0], [0.01, 0.02, 0.0]]), np.stack([np.eye(3), R]))
    if deformed:
        layer.set_deformations(_rigid_partner_deformation(layer, 0, [0.15, 0.0, 0.08], 0.04))
    ts.update(layer)
    x, n, res = project_tracked(ts, layer)
    assert np.abs(ts.vertices - x).max() < 1e-9 * e
    assert np.abs(ts.normals - n).max() < 1e-7
    assert ts.residual < TRACK_TOL * e
    f, g = layer.field(ts.vertices, 0)
    assert (np.abs(f - layer.c) / np.linalg.norm(g, axis=1)).max() < TRACK_TOL * e
    assert ts.evaluations >= 1.0 and ts.evaluations < 10.0  # at least one per vertex


def test_compiled_normals_match_field():
    """The compiled normals of the mesh build equal ``Layer.field``'s gradient normalised."""
    from flesh.polygonize import _normals

    layer = _blobby(3)
    m = skin_part(layer, 0, 32)
    pts = m.vertices + np.random.default_rng(0).normal(scale=0.01, size=m.vertices.shape)
    _, g = layer.field(pts, 0)
    ref = -g / np.maximum(np.linalg.norm(g, axis=1, keepdims=True), 1e-300)
    assert np.abs(_normals(layer, pts, 0) - ref).max() <= 1e-15
    assert np.abs(m.vertex_normals - _normals(layer, m.vertices, 0)).max() == 0.0


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_band_classification_of_a_point_is_its_boxes_distance_range(seed):
    # one point skeleton: the field is c exactly at |x - A| = rc (found by bisection of the
    # field itself), and a sub-block can straddle c iff [min, max] of |x - A| over its box
    # holds rc. The classification must mark those active and decide every other box: a
    # looser bound (the ball around the box) leaves more active, an unsound one fewer.
    from flesh.polygonize import BLOCK, _classify, _grid

    rng = np.random.default_rng(seed)
    e = 0.05 + 0.1 * rng.random()
    centre = rng.normal(size=3)
    layer = _point_layer(centre, e)
    lo_r, hi_r = 0.0, 3 * e
    for _ in range(80):
        mid = 0.5 * (lo_r + hi_r)
        f, _ = layer.field(centre + [mid, 0.0, 0.0])
        lo_r, hi_r = (mid, hi_r) if f[0] > layer.c else (lo_r, mid)
    rc = 0.5 * (lo_r + hi_r)
    p = layer.part(0)
    res = 40
    origin, h, nb_ = _grid(layer, 0, res, BLOCK)
    side, sub = _classify(layer, p, origin, h, nb_, BLOCK)
    idx = np.stack(np.meshgrid(*[np.arange(n) for n in side.shape], indexing="ij"), -1)
    box_lo = origin + idx * sub * h
    box_hi = box_lo + sub * h
    near = np.linalg.norm(np.maximum(np.maximum(box_lo - centre, centre - box_hi), 0.0), axis=-1)
    far = np.linalg.norm(np.maximum(np.abs(box_lo - centre), np.abs(box_hi - centre)), axis=-1)
    straddle = (near <= rc) & (far >= rc)
    clear = np.minimum(np.abs(near - rc), np.abs(far - rc)) > 1e-9  # off the boundary
    assert (side == 0)[clear].tolist() == straddle[clear].tolist()
    assert np.all((side == 1)[clear] == (far < rc)[clear])
    assert 0 < straddle.sum() < side.size


def test_band_buffers_reused_across_skins_give_the_same_meshes():
    # the narrow band's volume, mask and point buffers are reused from call to call (and
    # between parts of different grids): a skin between two others changes neither
    a, b = _blobby(0), _point_layer([0.3, -0.2, 0.1], 0.07)
    first = skin_part(a, 0, 48)
    other = skin_part(b, 0, 40)
    again = skin_part(a, 0, 48)
    assert np.array_equal(first.vertices, again.vertices)
    assert np.array_equal(first.faces, again.faces)
    full_b = full_grid_skin(b, 0, 40)
    assert np.array_equal(other.vertices, full_b.vertices)
    assert np.array_equal(other.faces, full_b.faces)


def test_marching_cubes_visits_exactly_the_cells_that_change_sign():
    # oracle: the full grid's values; a cell is crossed when its 8 corners are not all > c
    # and not all <= c (marching cubes' index 0 and 255 emit nothing)
    from flesh.polygonize import BLOCK, _grid, _lattice

    layer, _ = _blended_limb()
    stats = {}
    skin_part(layer, 0, 48, stats=stats)
    origin, h, nb_ = _grid(layer, 0, 48, BLOCK)
    n = nb_ * BLOCK + 1
    f, _ = layer.field(_lattice(origin, h, n), 0)
    inside = (f - layer.c).astype(np.float32).reshape(n) > 0
    count = sum(inside[a:n[0] - 1 + a, b:n[1] - 1 + b, d:n[2] - 1 + d].astype(int)
                for a in (0, 1) for b in (0, 1) for d in (0, 1))
    crossed = int(((count > 0) & (count < 8)).sum())
    assert crossed > 0 and stats["crossed_cells"] == crossed


@pytest.mark.parametrize("seed", [0, 1])
def test_band_classification_of_a_capsule_is_sound_and_tighter_than_its_balls(seed):
    # one straight capsule: sd(x) = |x - axis| - r, surface at sd = 0. Oracle: the full
    # grid's values (every corner of a box decided outside is < c, inside > c); and the
    # band must leave fewer boxes undecided than the ball around each box would (those
    # whose centre distance is within rho of the surface), with every box that holds a
    # crossed cell among them
    from flesh.polygonize import BLOCK, _classify, _grid, _lattice

    rng = np.random.default_rng(seed)
    e = 0.06
    a = rng.normal(size=3)
    b = a + 0.5 * rng.normal(size=3)
    layer = Layer([make_skeleton("s", "segment", [a, b], make_kernel(e=e))])
    res = 40
    origin, h, nb_ = _grid(layer, 0, res, BLOCK)
    side, sub = _classify(layer, layer.part(0), origin, h, nb_, BLOCK)
    n = nb_ * BLOCK + 1
    f, _ = layer.field(_lattice(origin, h, n), 0)
    vals = (f - layer.c).reshape(n)
    box = np.lib.stride_tricks.sliding_window_view(vals, (sub + 1,) * 3)[::sub, ::sub, ::sub]
    box = box.reshape(*side.shape, -1)
    assert np.all(box[side == -1] < 0) and np.all(box[side == 1] > 0)
    crossed = (box.max(axis=-1) > 0) & (box.min(axis=-1) <= 0)
    assert np.all(side[crossed] == 0)
    idx = np.stack(np.meshgrid(*[np.arange(k) for k in side.shape], indexing="ij"), -1)
    centre = origin + (idx + 0.5) * sub * h
    u = (b - a) / np.linalg.norm(b - a)
    t = np.clip(((centre - a) @ u), 0.0, np.linalg.norm(b - a))
    sd = np.linalg.norm(centre - (a + t[..., None] * u), axis=-1) - e
    rho = 0.5 * math.sqrt(3) * sub * h
    ball = np.abs(sd) <= rho
    assert crossed.sum() <= (side == 0).sum() < ball.sum()


def test_tracked_projection_recovers_vertices_carried_out_of_every_support():
    """A vertex carried (or relaxed) beyond every support sits where f = 0 and grad f = 0:
    Newton has no direction and, with a tangent normal, the bracket along it crosses no
    surface. The projection then searches toward the vertex's own skeleton and lands on the
    analytic sphere (radius e about the point skeleton), along the line to its centre; the
    NumPy oracle does the same."""
    from oracles import _project

    centre = np.array([0.1, 0.2, 0.3])
    e = 0.1
    layer = _point_layer(centre, e)
    ts = TrackedSkin(layer, 0, resolution=24, relax_from=0.0)
    rng = np.random.default_rng(11)
    u = rng.normal(size=(20, 3))
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    t = np.cross(u, rng.normal(size=(20, 3)))
    t /= np.linalg.norm(t, axis=1, keepdims=True)  # tangent: the line stays 3 e away
    x0, n0 = ts.vertices.copy(), ts.normals.copy()
    x0[:20], n0[:20] = centre + 3.0 * e * u, t
    f, g = layer.field(x0[:20], 0)
    assert np.all(f == 0.0) and np.all(g == 0.0)  # outside every support
    x, n, res, nev, _ = ts._project_world(layer, x0, n0)
    assert res.max() < TRACK_TOL * e
    assert np.abs(np.linalg.norm(x[:20] - centre, axis=1) - e).max() < 1e-9
    assert np.abs((x[:20] - centre) / e - u).max() < 1e-8
    assert np.abs(n[:20] - u).max() < 1e-8
    xo, no, reso = _project(lambda p: layer.field(p, 0), layer.c, x0, n0, ts.tol, ts.max_step,
                            ts.bracket, layer, ts.skeleton)
    assert np.abs(xo - x).max() < 1e-9 * e and reso.max() < TRACK_TOL * e


def test_tracked_skin_carries_rigid_regions_as_the_full_projection():
    """Where a vertex's frames and the field about its last projection moved as one rigid
    body, the update carries the last result instead of projecting again: every vertex
    stays where a full projection (carry_rigid False, and the NumPy oracle) puts it; a still
    pose carries them all, and none is carried where the field changed about it: near the
    other limb's primitives (the elbow) when only the forearm moves, on a skeleton whose eps
    changed (every vertex when every eps changed), inside a deformation box."""
    layer, e, L = _limb()
    _limb_pose(layer, L, 0.0, 0.3)
    ts = TrackedSkin(layer, 0, resolution=48)
    full = TrackedSkin(layer, 0, resolution=48)
    full.carry_rigid = False
    upper = layer.prim_frame[layer.prim_skel == 0][0]
    fr, w = ts.blend[:2]
    on_upper = np.all((fr == upper) | (w == 0.0), axis=1)  # carried by the upper frame alone
    assert 0 < on_upper.sum() < len(on_upper)

    def check(min_carried):
        ts.update(layer)
        full.update(layer)
        assert np.abs(ts.vertices - full.vertices).max() < 1e-9 * e
        assert np.abs(ts.normals - full.normals).max() < 1e-7
        x, _, _ = project_tracked(ts, layer)
        assert np.abs(ts.vertices - x).max() < 1e-9 * e
        f, g = layer.field(ts.vertices, 0)
        assert (np.abs(f - layer.c) / np.linalg.norm(g, axis=1)).max() < TRACK_TOL * e
        assert ts.residual < TRACK_TOL * e
        assert ts.carried.sum() >= min_carried * len(ts.vertices)
        return ts.carried.copy()

    check(0.0)
    check(0.99)  # the same pose: one rigid body, every vertex carried
    _limb_pose(layer, L, 0.0, 0.7)  # the forearm bends, the upper arm holds
    bent = check(0.2)
    elbow = np.linalg.norm(ts.vertices - layer.frame_pos[1 - upper], axis=1) < 1.5 * e
    assert elbow.any() and not bent[elbow].any()
    assert bent[on_upper].mean() > 0.5
    _limb_pose(layer, L, 0.4, 0.7)  # both frames move, the bend held
    assert check(0.2)[on_upper].mean() > 0.5
    eps = np.zeros(layer.n_skeletons)
    eps[0] = 0.002
    layer.set_eps(eps)  # the upper skeleton's field changes: none of its vertices carried
    assert not check(0.0)[on_upper].any()
    check(0.2)
    layer.set_eps(eps + 0.001)  # every skeleton's eps changes (a volume controller): none
    assert not check(0.0).any()
    check(0.2)  # held: carried again
    layer.set_deformations(_rigid_partner_deformation(layer, 0, layer.frame_pos[upper]
                                                      + 0.5 * L * layer.frame_mat[upper][:, 0],
                                                      0.03))
    box = layer.deformation_boxes()[0]
    inside = np.all((ts.vertices >= box[:3]) & (ts.vertices <= box[3:]), axis=1)
    hit = check(0.0)
    assert inside.any() and not hit[inside].any()


def test_tracked_skin_projects_where_another_body_comes_near():
    """A blob of one frame approaches a still one (they blend): the still blob's vertices
    ride one frame and their frame holds, but near the approaching blob the field changed,
    so they are projected (the bulge), the far ones carried; all as the full projection."""
    e = 0.05
    k = make_kernel(e=e)
    sk = [make_skeleton("a", "point", [0.0, 0.0, 0.0], k, frame=0),
          make_skeleton("b", "point", [0.0, 0.0, 0.0], k, frame=1)]
    layer = Layer(sk)
    far = np.array([[0.0, 0.0, 0.0], [0.6, 0.0, 0.0]])
    layer.set_frames(far, np.tile(np.eye(3), (2, 1, 1)))
    ts = TrackedSkin(layer, 0, resolution=48)
    full = TrackedSkin(layer, 0, resolution=48)
    full.carry_rigid = False
    fr, w = ts.blend[:2]
    on_a = np.all((fr == 0) | (w == 0.0), axis=1)
    assert on_a.sum() > 100
    for d in (0.6, 0.2, 0.15, 0.13):
        layer.set_frames(np.array([[0.0, 0.0, 0.0], [d, 0.0, 0.0]]), np.tile(np.eye(3), (2, 1, 1)))
        ts.update(layer)
        full.update(layer)
        assert np.abs(ts.vertices - full.vertices).max() < 1e-9 * e
        assert ts.residual < TRACK_TOL * e
    near = on_a & (layer.skeleton_fields(ts.vertices, [1])[0][:, 0] > 0.0)  # b reaches them
    assert near.any() and not ts.carried[near].any()
    assert ts.carried[on_a & (ts.vertices[:, 0] < -0.5 * e)].all()
    moved = np.linalg.norm(ts.vertices[near], axis=1) - e
    assert moved.max() > 1e-3 * e  # the bulge is there: carrying them would be wrong


def test_tracked_skin_projects_blended_carries_whose_frames_moved_apart():
    """A vertex whose carry blends two frames that moved differently is projected, even
    where the field about it moved with one of them alone."""
    layer, e, L = _limb()
    _limb_pose(layer, L, 0.0, 0.3)
    ts = TrackedSkin(layer, 0, resolution=48)
    full = TrackedSkin(layer, 0, resolution=48)
    full.carry_rigid = False
    fr, w, x0, n0 = ts.blend
    far = np.linalg.norm(x0 - layer.frame_pos[0], axis=1) < 0.3 * L  # the upper limb's root
    for t in (ts, full):  # half carried by the forearm: the start moves when it bends
        f2, w2 = t.blend[0].copy(), t.blend[1].copy()
        f2[far], w2[far] = [0, 1], [0.5, 0.5]
        t.blend = (f2[:, :2].copy(), w2[:, :2].copy() / w2[:, :2].sum(1, keepdims=True), x0,
                   n0)
    ts.update(layer)
    full.update(layer)
    _limb_pose(layer, L, 0.0, 0.8)
    ts.update(layer)
    full.update(layer)
    assert far.any() and not ts.carried[far].any()
    assert np.abs(ts.vertices - full.vertices).max() < 1e-9 * e


@pytest.mark.parametrize("seed, motion", [(0, "moved"), (1, "moved"), (2, "moved"),
                                          (3, "one still"), (4, "one body, still")])
def test_rigid_carry_selects_as_the_brute_force_rule(seed, motion):
    """The rigid carry's choice of vertices (its pruned lists of other bodies' primitives)
    is the rule tested against every primitive (the NumPy oracle), on random layers,
    bodies, motions, walks, eps changes and deformation boxes; the carried rows are the
    last results moved with their body. A still body (the identity motion: its rows
    copied) and a layer that is one body (no primitive of another: no lists) included."""
    from oracles import rigid_carry_skip, support_capsules

    from flesh.polygonize import _rigid_carry, carry_sets

    rng = np.random.default_rng(seed)
    k = make_kernel(e=0.05)
    body = np.array([0, 0, 1, 2], dtype=np.int64)  # frames 0 and 1 moved alike
    centre = np.array([[-0.4, 0.0, 0.0], [0.0, 0.0, 0.0], [0.4, 0.0, 0.0]])  # of each body
    sk = [make_skeleton(f"s{i}", "segment" if i % 2 else "point",
                        centre[body[i % 4]] + rng.uniform(-0.2, 0.2, size=(2, 3) if i % 2 else 3),
                        k, radii=[0.02, 0.03] if i % 2 else None, frame=i % 4)
          for i in range(12)]
    layer = Layer(sk, n_frames=4)
    prims_prev = layer.prims.copy()
    layer.set_frames(rng.normal(scale=0.05, size=(4, 3)), np.tile(np.eye(3), (4, 1, 1)))
    B = 3
    rot = np.stack([np.linalg.qr(rng.normal(size=(3, 3)))[0] for _ in range(B)])
    trans = rng.normal(scale=0.05, size=(B, 3))
    if motion == "one still":
        rot[1], trans[1] = np.eye(3), 0.0
    elif motion == "one body, still":
        body[:], B = 0, 1
        rot, trans = np.eye(3)[None].copy(), np.zeros((1, 3))
        prims_prev = layer.prims.copy()  # nothing moved
    V = 3000
    vfr = rng.integers(0, 4, size=(V, 2))
    s_prev = centre[body[vfr[:, 0]]] + rng.uniform(-0.25, 0.25, size=(V, 3))
    rad = rng.uniform(0.0, 0.04, size=V)
    rad[rng.random(V) < 0.05] = np.inf
    vw = np.where(rng.random((V, 2)) < 0.7, 0.5, 0.0)
    vw[:, 0] = np.where(rng.random(V) < 0.9, 1.0, 0.0)
    eps_prev, eps_now = np.zeros(12), np.zeros(12)
    eps_now[5] = 0.001  # skeleton 5 rides frame 1: body 0's vertices are never carried
    boxes = np.array([[-0.1, 0.1, 0.1, 0.05, 0.2, 0.3]])
    x_prev, n_prev = rng.normal(size=(V, 3)), rng.normal(size=(V, 3))
    out_x, out_n = np.full((V, 3), np.nan), np.full((V, 3), np.nan)
    out_body = np.zeros(V, dtype=np.int64)
    out_s = np.full((V, 3), np.nan)
    res_prev = rng.random(V)
    out_res, out_nev, out_path = np.full(V, np.nan), np.full(V, -1), np.full(V, np.nan)
    for eps1 in (eps_prev, eps_now) if B > 1 else (eps_prev,):
        # the walk's length is rad itself here (no tolerance added)
        count = _rigid_carry((s_prev, rad, x_prev, n_prev, res_prev), 0.0,
                             *carry_sets(vfr, vw), body, layer.prim_frame,
                             prims_prev, layer.prims, layer.prim_skel, layer.kern, eps_prev,
                             eps1, rot, trans, boxes,
                             (out_x, out_n, out_res, out_nev, out_path, out_body, out_s))
        skip = out_body >= 0
        cap0 = support_capsules(prims_prev, layer.prim_skel, layer.kern, eps_prev)
        cap1 = support_capsules(layer.prims, layer.prim_skel, layer.kern, eps1)
        ref = rigid_carry_skip(s_prev, rad, vfr, vw, body, layer.prim_frame, layer.prim_skel,
                               eps_prev, eps1, cap0, cap1, rot, trans, boxes)
        assert 50 < ref.sum() < V - 50  # both kinds present
        np.testing.assert_array_equal(skip, ref)
        assert count == ref.sum()
        f = np.where(vw > 0.0, body[vfr], -1).max(axis=1)[skip]  # the one body of each
        np.testing.assert_array_equal(out_body[skip], f)
        moved = np.einsum("vij,vj->vi", rot[f], x_prev[skip]) + trans[f]
        np.testing.assert_allclose(out_x[skip], moved, rtol=0, atol=1e-15)
        np.testing.assert_allclose(out_n[skip], np.einsum("vij,vj->vi", rot[f], n_prev[skip]),
                                   rtol=0, atol=1e-15)
        np.testing.assert_allclose(out_s[skip], np.einsum("vij,vj->vi", rot[f], s_prev[skip])
                                   + trans[f], rtol=0, atol=1e-15)
        np.testing.assert_array_equal(out_res[skip], res_prev[skip])
        np.testing.assert_array_equal(out_path[skip], rad[skip])
        assert np.all(out_nev[skip] == 0)
    # every body with a skeleton whose eps changed (skeleton i rides frame i % 4): no vertex
    # can be carried, and the kernel says so before it bounds any support
    eps_all = eps_prev.copy()
    eps_all[[0, 2, 3]] = 0.001
    out_body[:] = 7
    prev_rows = [a.copy() for a in (out_x, out_n, out_res, out_nev, out_path, out_s)]
    assert _rigid_carry((s_prev, rad, x_prev, n_prev, res_prev), 0.0, *carry_sets(vfr, vw), body,
                        layer.prim_frame, prims_prev, layer.prims, layer.prim_skel, layer.kern,
                        eps_prev, eps_all, rot, trans, boxes,
                        (out_x, out_n, out_res, out_nev, out_path, out_body, out_s)) == 0
    assert np.all(out_body == -1)
    for a, b in zip((out_x, out_n, out_res, out_nev, out_path, out_s), prev_rows, strict=True):
        np.testing.assert_array_equal(a, b)  # no row written
    cap1 = support_capsules(layer.prims, layer.prim_skel, layer.kern, eps_all)
    assert not rigid_carry_skip(s_prev, rad, vfr, vw, body, layer.prim_frame, layer.prim_skel,
                                eps_prev, eps_all, cap0, cap1, rot, trans, boxes).any()


@pytest.mark.parametrize("deformed", [False, True])
def test_tracked_projection_hands_candidate_lists_on_as_fresh_ones(deformed):
    """A Newton walk reads its culling cell's candidate lists, cached for the call: made
    for one vertex, read by the next ones in that cell (blended groups, a deformation box):
    the projection of every vertex in one call, in their order and in a spatial order, is
    bit for bit that of each vertex alone (lists made for it only)."""
    from flesh.polygonize import TRACK_NEWTON_ITERS, _project_compiled, walk_scratch

    names = [f"s{i}" for i in range(8)]  # a chain of small blobs: lists hold few of them
    sk = [make_skeleton(nm, "segment" if i % 2 else "point",
                        [[0.06 * i, 0, 0], [0.06 * i + 0.04, 0.0, 0.01]] if i % 2
                        else [0.06 * i, 0.0, 0.0], make_kernel(e=0.03 if i % 3 else 0.02),
                        frame=int(i >= 4)) for i, nm in enumerate(names)]
    g = build_graph(names, groups={nm: [nm] for nm in names},
                    blend=[(names[i], names[i + 1]) for i in range(7)])
    layer = Layer(sk, g)
    layer.set_frames(np.zeros((2, 3)), np.tile(np.eye(3), (2, 1, 1)))
    ts = TrackedSkin(layer, 0, resolution=40, relax_from=0.0)
    layer.set_frames(np.array([[0, 0, 0], [0.01, 0.02, 0.0]]), np.stack([np.eye(3), _rot_z(0.4)]))
    if deformed:
        layer.set_deformations(_rigid_partner_deformation(layer, 0, [0.12, 0.0, 0.03], 0.02))
    x0, n0 = ts._start(layer)
    V = len(x0)
    start = (x0, n0, ts.max_step, ts.bracket, ts.skeleton)
    F = layer.part_bundle(0)
    G = len(F.vals)
    walk = walk_scratch(len(layer.prims), G, int(np.prod(F.layer.dims)))

    def project(order, alone):
        out = (np.full((V, 3), np.nan), np.full((V, 3), np.nan), np.full(V, np.nan),
               np.zeros(V, dtype=np.int64), np.full(V, np.nan))
        for idx in ([np.array([v]) for v in order] if alone else [order]):
            _project_compiled(idx, start, ts.tol, TRACK_NEWTON_ITERS, F, walk, *out)
        return out

    ref = project(np.arange(V), alone=True)
    spatial = np.lexsort(np.floor(x0 / (0.25 * ts.max_step.min())).T[::-1])
    for order in (np.arange(V), spatial):
        got = project(order, alone=False)
        for a, b in zip(got, ref, strict=True):
            assert np.array_equal(a.view(np.int64), b.view(np.int64))
    walked = np.isfinite(ref[4]) & (ref[4] >= 0.0)  # Newton converged (not lost: -1)
    assert walked.mean() > 0.9 and ref[2][walked].max() < TRACK_TOL * 0.02


def test_alike_groups_rows_as_numpy_unique_does():
    """The rigid carry's grouping of frames that moved alike (:func:`flesh.polygonize._alike`)
    is ``np.unique(axis=0)``'s partition: two rows share a group exactly when they are equal,
    and each group's first row is its first occurrence."""
    from flesh.polygonize import _alike

    rng = np.random.default_rng(3)
    for n in (1, 7, 40):
        rows = rng.integers(0, 3, size=(n, 12)).astype(float)
        first, group = _alike(rows)
        _, inverse = np.unique(rows, axis=0, return_inverse=True)
        inverse = inverse.reshape(-1)
        same = group[:, None] == group[None, :]
        np.testing.assert_array_equal(same, inverse[:, None] == inverse[None, :])
        np.testing.assert_array_equal(rows[first][group], rows)
        np.testing.assert_array_equal(first, [np.flatnonzero(group == g)[0]
                                              for g in range(len(first))])


def test_relax_upper_starts_each_row_past_its_vertex():
    """``relax.upper``: the first entry of each vertex's row of neighbours greater than the
    vertex (rows increasing), so that ``relax.active`` measures each edge once."""
    import trimesh

    from flesh import relax
    from flesh.sheets import edges

    mesh = trimesh.creation.icosphere(subdivisions=2)
    V = len(mesh.vertices)
    E = edges(mesh.faces)
    start, nbr, _ = relax.neighbours(E, np.ones(len(E)), V)
    up = relax.upper(start, nbr)
    for v in range(V):
        row = nbr[start[v]:start[v + 1]]
        assert np.all(np.diff(row) > 0)
        assert up[v] == start[v] + np.count_nonzero(row < v)
    assert np.sum(start[1:] - up) == len(E)  # each edge once, from its lower end


@pytest.mark.parametrize("bodies", [0, 1, 3])
def test_relax_active_set_reads_the_flags_of_rigidly_carried_vertices(bodies):
    """``relax.active`` measures a vertex's edges unless it and all its neighbours were
    carried with one rigid body (then their lengths are the last update's, and its flag from
    then is read): on an icosphere whose vertices are carried by random bodies, the active
    set equals a brute-force one (edges past the threshold, grown by rings) computed on
    positions where every kept vertex's stretch is the flagged one, and the flags of the
    measured vertices are rewritten; with none carried, with one body among the carried
    vertices (found from the projected ones) and with several (each vertex's neighbours
    checked)."""
    import trimesh

    from flesh import relax
    from flesh.sheets import edges

    rng = np.random.default_rng(4)
    mesh = trimesh.creation.icosphere(subdivisions=3)
    V = len(mesh.vertices)
    E = edges(mesh.faces)
    rest = np.linalg.norm(mesh.vertices[E[:, 0]] - mesh.vertices[E[:, 1]], axis=1)
    start, nbr, rl = relax.neighbours(E, rest, V)
    x = mesh.vertices * (1.0 + 0.4 * rng.random((V, 1)))  # some edges stretched past 1.3x
    body = np.where(rng.random(V) < 0.7, rng.integers(0, max(bodies, 1), V), -1)
    body[:V // 2] = 0  # a large region on one body
    if not bodies:
        body[:] = -1  # none carried: every vertex measured
    flags = rng.random(V) < 0.05  # last update's, for the kept vertices
    kept = np.array([body[v] >= 0 and np.all(body[nbr[start[v]:start[v + 1]]] == body[v])
                     for v in range(V)])
    assert 20 < kept.sum() < V - 20 if bodies else not kept.any()
    length = np.linalg.norm(x[E[:, 0]] - x[E[:, 1]], axis=1)
    long_edge = length > 1.3 * rest
    measured = np.zeros(V, dtype=bool)
    np.logical_or.at(measured, E[:, 0], long_edge)
    np.logical_or.at(measured, E[:, 1], long_edge)
    hit = np.where(kept, flags, measured)
    for rings in (0, 2):
        mark = hit.copy()
        for _ in range(rings):
            grow = mark.copy()
            np.logical_or.at(grow, E[:, 0], mark[E[:, 1]])
            np.logical_or.at(grow, E[:, 1], mark[E[:, 0]])
            mark = grow
        stretched = flags.copy()
        out = relax.active(x, start, relax.upper(start, nbr), nbr, rl, 1.3, rings,
                           body.astype(np.int64), stretched)
        np.testing.assert_array_equal(out, np.flatnonzero(mark))
        np.testing.assert_array_equal(stretched, hit)


def test_marched_skins_keep_a_part_at_rest_and_equal_a_fresh_march():
    """:class:`flesh.polygonize.MarchedSkins` marches a part again only when its field
    may have changed: two separate blobs (two parts) through a rest, one blob moved, a
    ball pressed into the other and moved, an eps change; at every step each part's
    arrays equal a fresh :func:`skin_arrays` bit for bit, and only the changed parts
    were marched."""
    from flesh.polygonize import MarchedSkins, skin_arrays

    k = make_kernel(e=0.08)
    skels = [make_skeleton("a", "point", [0.0, 0, 0], k, frame=0),
             make_skeleton("b", "segment", [[0.0, 0, 0], [0.1, 0, 0]], k, frame=1)]
    layer = Layer(skels, build_graph(["a", "b"], groups={"a": ["a"], "b": ["b"]}, blend=[]))
    assert len(layer.parts) == 2
    pos, mat = np.array([[0.0, 0, 0], [0.5, 0, 0]]), np.tile(np.eye(3), (2, 1, 1))
    layer.set_frames(pos, mat)
    mc = MarchedSkins(32)

    def moved_b():
        pos[1] += [0.0, 0.01, 0.0]
        layer.set_frames(pos, mat)

    steps = [("first", lambda: None, 2), ("rest", lambda: None, 0), ("b moved", moved_b, 1),
             ("ball on a", lambda: layer.set_deformations(
                 _rigid_partner_deformation(layer, 0, [0.0, 0.0, 0.09], 0.03)), 1),
             ("rest in contact", lambda: None, 0),
             ("ball moved", lambda: layer.set_deformations(
                 _rigid_partner_deformation(layer, 0, [0.0, 0.0, 0.085], 0.03)), 1),
             ("eps of b", lambda: layer.set_eps(layer.eps + [0.0, 0.004]), 1)]
    for name, change, marched in steps:
        change()
        before = mc.marched
        got = [mc.arrays(layer, p.index) for p in layer.parts]
        assert mc.marched - before == marched, name
        for p, g in zip(layer.parts, got, strict=True):
            ref = skin_arrays(layer, p.index, 32)
            assert len(ref.faces) > 0
            for x, y in zip(g, ref, strict=True):
                assert np.array_equal(x, y), (name, p.name)


def _particle_block(n=(3, 3, 2), spacing=0.03, e=0.03):
    """Point skeletons on a lattice in one group (fusion's blocks, smaller), one frame each:
    (layer, frame positions (F, 3), frame matrices)."""
    k = make_kernel(e=e, R=2.5 * e)
    idx = np.stack(np.meshgrid(*[np.arange(a) for a in n], indexing="ij"), -1).reshape(-1, 3)
    pos = 0.3 + idx * spacing
    names = [f"p{i}" for i in range(len(pos))]
    skels = [make_skeleton(nm, "point", [0.0, 0, 0], k, frame=i) for i, nm in enumerate(names)]
    layer = Layer(skels, build_graph(names, groups={"g": names}, blend=[]))
    mat = np.tile(np.eye(3), (len(pos), 1, 1))
    layer.set_frames(pos, mat)
    return layer, pos, mat


@pytest.mark.parametrize("seed", [0, 1])
def test_marched_skins_keep_a_band_through_ulp_motion(seed):
    """A part of point skeletons whose frames move by an ulp or two (fusion's particles at
    rest under rounding-sized pair forces) keeps its band (``MarchedSkins.rested``) and its
    arrays still equal a fresh :func:`skin_arrays` bit for bit; a move the bound cannot
    cover (1e-9 m) marches it again; eps changes by an ulp are kept too."""
    from flesh.polygonize import MarchedSkins, skin_arrays

    rng = np.random.default_rng(seed)
    layer, pos, mat = _particle_block()
    mc = MarchedSkins(48)
    start = pos.copy()
    plan = ["first"] + ["ulps"] * 6 + ["eps ulp", "ulps", "far", "ulps", "ulps"]
    for name in plan:
        if name == "ulps":
            step = rng.integers(-2, 3, size=pos.shape)
            pos = start.copy()
            for _ in range(2):
                pos = np.where(step > 0, np.nextafter(pos, np.inf),
                               np.where(step < 0, np.nextafter(pos, -np.inf), pos))
                step = np.sign(step) * (np.abs(step) - 1)
            layer.set_frames(pos, mat)
        elif name == "eps ulp":
            layer.set_eps(np.nextafter(layer.eps, 1.0))
        elif name == "far":
            start = start + rng.normal(scale=1e-9, size=start.shape)
            layer.set_frames(start, mat)
        before = (mc.marched, mc.rested)
        got = mc.arrays(layer, 0)
        ref = skin_arrays(layer, 0, 48)
        assert len(ref.faces) > 0
        for x, y in zip(got, ref, strict=True):
            assert np.array_equal(x, y), name
        if name in ("first", "far"):
            assert (mc.marched - before[0], mc.rested - before[1]) == (1, 0), name
        elif name != "ulps" or not np.array_equal(pos, start):
            assert (mc.marched - before[0], mc.rested - before[1]) == (0, 1), name


def test_rest_round_bounds_the_batched_field():
    """The rounding term of the kept band's bound (``_rest_round``, 8x its estimate) covers
    the batched field's error at a point: against the same sums in 80-bit long double, at
    band points of a particle block, the error stays under an eighth of it."""
    from flesh.polygonize import _band_field, _rest_round

    layer, pos, _ = _particle_block((4, 4, 4))
    rng = np.random.default_rng(0)
    pts = pos.mean(axis=0) + rng.uniform(-0.09, 0.09, size=(4000, 3))
    f, _ = _band_field(layer, 0, np.ascontiguousarray(pts), "test")
    row = layer.kern[0]
    e, R = np.longdouble(row[2]), np.longdouble(row[4])
    d = np.sqrt(((pts[:, None, :].astype(np.longdouble)
                  - layer.prims[None, :, 1:4].astype(np.longdouble)) ** 2).sum(axis=2))
    r = np.maximum(d - layer.prims[None, :, 10].astype(np.longdouble) + e
                   - layer.eps[None, :].astype(np.longdouble), 0)
    s = (R - r) / (R - e)
    outer = np.where(r < R, row[5] * s**3 + row[6] * s**4, 0)
    inner = row[7] + row[8] * r**2 + row[9] * r**3
    exact = np.where(r < e, inner, outer).sum(axis=1)
    assert np.count_nonzero(exact > 0.1) > 1000
    err = np.abs(f.astype(np.longdouble) - exact).max()
    assert err <= _rest_round(len(layer.prims)) / 8, float(err)


@pytest.mark.parametrize("seed", [0, 1])
def test_unsure_f32_lists_every_value_whose_float32_can_change(seed):
    """``_unsure_f32``: a value it does not list rounds to the same float32 (same sign of
    zero) for every f' within r / 2 of it (both ends and samples between, as f' - c)."""
    from flesh.polygonize import _unsure_f32

    rng = np.random.default_rng(seed)
    c = 0.5
    f = c + np.concatenate([rng.normal(scale=1e-3, size=3000), rng.normal(scale=1e-9, size=500),
                            np.zeros(3), np.nextafter(np.full(3, c), 0) - c])
    r = 2e-12
    which = np.empty(len(f), dtype=np.int64)
    n = _unsure_f32(f, c, r, which)
    listed = np.zeros(len(f), dtype=bool)
    listed[which[:n]] = True
    assert 0 < n < len(f)
    for t in np.linspace(-0.5, 0.5, 21):
        a = np.float32((f + t * r) - c)
        b = np.float32(f - c)
        same = (a.view(np.int32) == b.view(np.int32))
        assert np.all(same[~listed]), t


def _deformation_rows(layer, kinds):
    """Deformation rows pressing into group 0 of ``layer``: a ball (anisotropic dilation),
    a box (isotropic, negative-free h), an ellipsoid (a distance without a Lipschitz bound),
    and group 1 as a layer partner, as ``kinds`` names them."""
    from flesh.deform import DeformParams, deformation_row, make_table
    from flesh.layout import PartnerKind
    from flesh.obstacles import Obstacle, pack_obstacles

    obst, rows = [], []
    k = layer.k[0]
    shapes = {"ball": ("sphere", [0.04, 0, 0], [0.15, 0.0, 0.08], True),
              "box": ("box", [0.03, 0.05, 0.02], [0.05, 0.0, -0.09], False),
              "ellipsoid": ("ellipsoid", [0.03, 0.04, 0.05], [0.25, 0.04, 0.0], True)}
    for kind in kinds:
        if kind == "partner":
            params = DeformParams.from_fractions(layer.c, anisotropic=False)
            rows.append(deformation_row(0, PartnerKind.LAYER, 0, params, np.zeros(3),
                                        [-1.0, -1.0, -1.0], [1.0, 1.0, 1.0]))
            continue
        typ, size, pos, aniso = shapes[kind]
        params = DeformParams.from_fractions(layer.c, anisotropic=aniso)
        pos = np.asarray(pos, float)
        rows.append(deformation_row(0, PartnerKind.OBSTACLE, len(obst), params,
                                    np.array([0.3, -0.2, 0.1]), pos - 0.1, pos + 0.1, k))
        obst.append(Obstacle(typ, size, pos=pos))
    pslot = np.full(layer.n_skeletons, -1, dtype=np.int64)
    pslot[layer.skel_group == 1] = 0
    return make_table(rows, layer.n_skeletons, pslot=pslot,
                      obstacles=pack_obstacles(obst) if obst else None)


@pytest.mark.parametrize("kinds", [("ball",), ("box", "ball"), ("ellipsoid",), ("partner",),
                                   ("box", "partner")])
def test_narrow_band_bounds_deformations_and_equals_full_grid(kinds, monkeypatch):
    """The band's interval bound widened by each deformation row (``_deformed_bounds``:
    the dilation's peak, an obstacle's compression by its distance, a partner's
    unbounded) gives the full grid's mesh bit for bit, and decides boxes inside the rows'
    boxes (fewer active sub-blocks than evaluating every box a row's box meets)."""
    from flesh import polygonize as pg

    layer, e = _blended_limb()
    if "partner" in kinds:
        k = make_kernel(e=0.06)
        names = ["a", "b", "s"]
        skels = [make_skeleton("a", "segment", [[0.0, 0, 0], [0.3, 0, 0]], k),
                 make_skeleton("b", "point", [0.15, 0.0, 0.1], k),
                 make_skeleton("s", "point", [0.6, 0.0, 0.0], k)]
        layer = Layer(skels, build_graph(names, groups={"a": ["a"], "b": ["b"], "s": ["s"]},
                                         blend=[]))
        assert list(layer.part(0).groups) == [0]
    layer.set_deformations(_deformation_rows(layer, kinds))
    stats = {}
    nb = skin_part(layer, 0, 48, stats=stats)
    full = full_grid_skin(layer, 0, 48)
    assert len(full.faces) > 0
    assert np.array_equal(nb.faces, full.faces) and np.array_equal(nb.vertices, full.vertices)
    assert np.array_equal(nb.vertex_normals, full.vertex_normals)
    undecided = pg._band_boxes

    def every_box(layer, p):
        out = undecided(layer, p)
        out[:, pg.BOX_UP], out[:, pg.BOX_KAPPA] = 1e300, -1.0
        return out

    monkeypatch.setattr(pg, "_band_boxes", every_box)
    wide = {}
    again = skin_part(layer, 0, 48, stats=wide)
    assert np.array_equal(again.vertices, nb.vertices)
    assert stats["active_blocks"] < wide["active_blocks"]


@pytest.mark.parametrize("family", ["poly", "wyvill"])
def test_kernel_slope_cap_bounds_the_derivative(family):
    """``kernel_slope_cap`` (the kept band's slope bound, from the coefficients) is above
    ``|F'|`` on a fine sampling of ``[0, R]`` for kernels of several shapes."""
    from flesh.kernels import evaluate
    from flesh.polygonize import kernel_slope_cap

    for e, R in ((0.03, 0.075), (0.1, 0.2), (0.05, 0.3)):
        row = make_kernel(family, e=e, R=R).packed()
        _, d = evaluate(row, np.linspace(0.0, R, 20001))
        assert np.abs(d).max() <= kernel_slope_cap(row)
        assert kernel_slope_cap(row) < 20 * np.abs(d).max()


def test_kept_band_is_dropped_when_a_value_evaluated_again_differs():
    """``_rest_kept`` evaluates again the band values near a float32 rounding boundary (a
    kept value exactly at c is one) and gives up (None: a fresh march) when one of them
    rounds otherwise now; with the true values kept it returns the fresh march's arrays."""
    from flesh.polygonize import _band_skin, _rest_kept

    layer, pos, mat = _particle_block()
    p = layer.part(0)
    fresh, band = _band_skin(layer, p, 48, 4, keep=True)
    layer.set_frames(np.nextafter(pos, np.inf), mat)
    now = _band_skin(layer, p, 48, 4)[0]
    kept = _rest_kept(layer, p, band, 48)
    assert kept is not None
    for x, y in zip(kept, now, strict=True):
        assert np.array_equal(x, y)
    m = int(np.argmin(np.abs(band.f - layer.c)))
    f = band.f.copy()
    f[m] = layer.c
    assert _rest_kept(layer, p, band._replace(f=f), 48) is None

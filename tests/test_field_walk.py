"""The tracked skin's Newton walks read the field from candidate lists (flesh.field
cell_candidates / part_field_cand, flesh.polygonize._walk_field): the oracle is the plain
per-point evaluator (part_field_call), which walks the culling grid at every point.

A culling cell's lists (every primitive of the cell) are made when a walk first evaluates a
point of it, cached, and read at every other point of it; the claim is equality, not
closeness: the same primitives in the same order, every other one adding an exact zero.
Layers of three groups (two blends, one pair that does not), points, round-cone segments
and a triangle, with an obstacle deformation over part of the points.
"""

from __future__ import annotations

import numba as nb
import numpy as np
import pytest

from flesh.blending import build_graph
from flesh.deform import DeformParams, deformation_row, make_table
from flesh.field import Layer, part_field_call
from flesh.kernels import make_kernel
from flesh.layout import PartnerKind
from flesh.obstacles import Obstacle, pack_obstacles
from flesh.polygonize import _walk_field, _walk_start, walk_scratch
from flesh.skeletons import make_skeleton

C = 0.5
KERNEL = make_kernel("poly", c=C, e=0.05)
WYVILL = make_kernel("wyvill", c=C, e=0.05)
PAD = 0.01  # m: how far most Q lie from P
REUSED_MIN = 0.5  # most Q must be evaluated from P's cell's lists, or the test tests little
# The test kernels take the package's hot callers' flags: Numba compiles (and caches) an
# inlined helper with the flags of the kernel that compiles it first, and with NRT on that
# copy counts references on every array it is passed (the tracked skin's projection, linked
# with it, ran 4x slower in every later process).
_CALLER = dict(_nrt=False, error_model="numpy")


def _layer() -> Layer:
    sk = [make_skeleton("a0", "point", [0.0, 0.0, 0.0], KERNEL),
          make_skeleton("a1", "segment", [[0.02, 0, 0], [0.09, 0.01, 0]], KERNEL,
                        radii=[0.03, 0.015]),
          make_skeleton("b0", "segment", [[0.1, 0.0, 0.0], [0.16, 0.03, 0.01]], WYVILL),
          make_skeleton("b1", "triangle", [[0.12, 0.05, 0], [0.18, 0.05, 0], [0.15, 0.09, 0.01]],
                        KERNEL),
          make_skeleton("c0", "point", [0.2, 0.0, 0.0], KERNEL),
          make_skeleton("c1", "segment", [[0.2, 0, 0], [0.26, -0.02, 0]], KERNEL)]
    graph = build_graph([s.name for s in sk],
                        groups={"a": ["a0", "a1"], "b": ["b0", "b1"], "c": ["c0", "c1"]},
                        blend=[("a", "b"), ("b", "c")])
    return Layer(sk, graph)


@nb.njit(cache=False, **_CALLER)
def _walk_values(P, Q, F, walk, out):
    """Per row: the field at Q from the lists of P's cell, read at P first (Q's own cell's
    if Q left it: cached, or made then), and 1 where Q read P's, into out (M, 5)."""
    for m in range(P.shape[0]):
        lists = _walk_start()  # looked up (or made) at the first evaluation:
        lists = _walk_field(P[m, 0], P[m, 1], P[m, 2], F, walk, lists)[4]  # at P
        k = lists[0]
        f, gx, gy, gz, lists = _walk_field(Q[m, 0], Q[m, 1], Q[m, 2], F, walk, lists)
        out[m, 0], out[m, 1], out[m, 2], out[m, 3] = f, gx, gy, gz
        out[m, 4] = 1.0 if lists[0] == k else 0.0


def _walk(F, rows=None):
    """The walks' scratch of F's layer; ``rows``: its cache cut to that many rows (a full
    cache starts a new generation, and the lists are made again)."""
    walk = walk_scratch(len(F.layer.prims), len(F.vals), int(np.prod(F.layer.dims)))
    return walk if rows is None else tuple(a[:rows] for a in walk[:4]) + walk[4:]


@nb.njit(cache=False, **_CALLER)
def _direct_values(Q, F, out):
    for m in range(Q.shape[0]):
        out[m, 0], out[m, 1], out[m, 2], out[m, 3] = part_field_call(Q[m, 0], Q[m, 1],
                                                                     Q[m, 2], F)


@pytest.mark.parametrize("rows", [None, 2], ids=["cache", "two rows"])
@pytest.mark.parametrize("deformed", [False, True], ids=["plain", "obstacle"])
@pytest.mark.parametrize("seed", [0, 1])
def test_walk_field_equals_the_per_point_field(seed, deformed, rows):
    layer = _layer()
    rng = np.random.default_rng(seed)
    lo, hi = layer.part_bounds(0)
    P = rng.uniform(lo, hi, size=(3000, 3))
    step = rng.normal(size=P.shape)
    far = rng.uniform(size=(len(P), 1)) < 0.3  # beyond pad (up to a few cells): remade
    reach = np.where(far, rng.uniform(PAD, 8 * PAD, size=(len(P), 1)),
                     rng.uniform(0.0, PAD, size=(len(P), 1)))
    step *= reach / np.linalg.norm(step, axis=1, keepdims=True)
    Q = P + step
    if deformed:
        centre = np.array([0.1, 0.0, 0.04])
        row = deformation_row(layer.graph.group_names.index("b"), PartnerKind.OBSTACLE, 0,
                              DeformParams.from_fractions(C), np.zeros(3), centre - 0.06,
                              centre + 0.06, float(np.mean(layer.k)))
        layer.set_deformations(make_table([row], layer.n_skeletons, obstacles=pack_obstacles(
            [Obstacle("sphere", [0.03, 0, 0], pos=centre)])))
    F = layer.part_bundle(0)
    assert F.adj.shape == (3, 3) and F.deform.rows.shape[0] == (1 if deformed else 0)
    walk = _walk(F, rows)
    got = np.full((len(P), 5), np.nan)  # poisoned: a value not written fails
    want = np.full((len(P), 4), np.nan)
    _walk_values(P, Q, F, walk, got)
    _direct_values(Q, F, want)
    assert np.array_equal(got[:, :4], want)  # -0.0 == 0.0: equal up to the sign of zero
    assert got[:, 4].mean() > REUSED_MIN
    assert np.count_nonzero(want[:, 0]) > len(P) // 4  # most points see the field


def _one_group_layer() -> Layer:
    sk = [make_skeleton("a0", "point", [0.0, 0.0, 0.0], KERNEL),
          make_skeleton("a1", "segment", [[0.02, 0, 0], [0.09, 0.01, 0]], KERNEL,
                        radii=[0.03, 0.015])]
    return Layer(sk, build_graph([s.name for s in sk], groups={"a": ["a0", "a1"]}))


@pytest.mark.parametrize("case", ["one group", "sheet drop", "sheet drop and cut"])
def test_walk_field_equals_the_per_point_field_on_sheets_with_eps(case):
    """The same equality for a one-group part (its sums kept in registers), for the sheets
    of a part (groups dropped, neighbourhoods cut: flesh.polygonize.sheet_bundle) and with
    eps of both signs (supports grown and shrunk within the culling grid's margin), with
    half the points P and their moves on the culling grid's cell planes."""
    from flesh.polygonize import sheet_bundle

    rng = np.random.default_rng(4)
    layer = _one_group_layer() if case == "one group" else _layer()
    layer.set_eps(rng.uniform(-0.004, 0.004, layer.n_skeletons))
    if case == "one group":
        F = layer.part_bundle(0)
    elif case == "sheet drop":
        F = sheet_bundle(layer, 0, np.array([False, False, True]))
    else:
        F = sheet_bundle(layer, 0, np.array([True, False, False]), np.array([False, True, False]))
    lo, hi = layer.part_bounds(0)
    P = rng.uniform(lo, hi, size=(3000, 3))
    geo = layer.arrays.geo
    h = 1.0 / geo[3]
    P[::2] = geo[:3] + np.round((P[::2] - geo[:3]) / h) * h  # on cell corners
    step = rng.normal(size=P.shape)
    step *= rng.uniform(0.0, PAD, size=(len(P), 1)) / np.linalg.norm(step, axis=1,
                                                                      keepdims=True)
    step[::4, 1:] = 0.0  # along a cell plane of a corner (or through one)
    Q = P + step
    walk = _walk(F)
    got = np.full((len(P), 5), np.nan)
    want = np.full((len(P), 4), np.nan)
    _walk_values(P, Q, F, walk, got)
    _direct_values(Q, F, want)
    assert np.array_equal(got[:, :4], want)
    assert got[:, 4].mean() > REUSED_MIN
    assert np.count_nonzero(want[:, 0]) > len(P) // 4


def test_walk_field_of_one_group_deformed_equals_the_per_point_field():
    """A one-group part deformed (its sums and deformations kept in registers,
    flesh.field._deform_one; a sphere's distance inlined, flesh.obstacles.table_sdf_inline):
    the per-point field's values bit for bit, inside and outside the boxes of a sphere, a box
    (behind the call) and a layer partner (another part's group), anisotropic rows included."""
    sk = [make_skeleton("a0", "point", [0.0, 0.0, 0.0], KERNEL),
          make_skeleton("a1", "segment", [[0.02, 0, 0], [0.09, 0.01, 0]], KERNEL,
                        radii=[0.03, 0.015]),
          make_skeleton("b0", "point", [0.06, 0.06, 0.0], KERNEL)]
    layer = Layer(sk, build_graph([s.name for s in sk], groups={"a": ["a0", "a1"], "b": ["b0"]}))
    ga = layer.graph.group_names.index("a")
    part = next(i for i, p in enumerate(layer.parts) if list(p.groups) == [ga])
    params = DeformParams.from_fractions(C)
    kap = float(np.mean(layer.k))
    ball, cube = np.array([0.0, -0.05, 0.0]), np.array([0.09, 0.0, 0.04])
    pslot = np.full(layer.n_skeletons, -1, np.int64)
    pslot[2] = 0  # b's skeleton: partner slot 0
    rows = [deformation_row(ga, PartnerKind.OBSTACLE, 0, params, np.zeros(3), ball - 0.06,
                            ball + 0.06, kap),
            deformation_row(ga, PartnerKind.OBSTACLE, 1, params, np.array([0.0, 0.3, 0.0]),
                            cube - 0.05, cube + 0.05, kap),
            deformation_row(ga, PartnerKind.LAYER, 0, params, np.array([0.1, -0.2, 0.0]),
                            np.array([0.0, 0.0, -0.05]), np.array([0.1, 0.1, 0.05]))]
    layer.set_deformations(make_table(rows, layer.n_skeletons, pslot=pslot,
                                      obstacles=pack_obstacles(
                                          [Obstacle("sphere", [0.03, 0, 0], pos=ball),
                                           Obstacle("box", [0.02, 0.02, 0.02], pos=cube)])))
    F = layer.part_bundle(part)
    assert len(F.vals) == 1 and F.deform.rows.shape[0] == 3
    rng = np.random.default_rng(7)
    lo, hi = layer.part_bounds(part)
    P = rng.uniform(lo, hi, size=(4000, 3))
    P[:3] = ball  # at the sphere's centre: its distance has no direction
    Q = P + rng.normal(scale=0.3 * PAD, size=P.shape)
    Q[:3] = ball
    walk = _walk(F)
    got = np.full((len(P), 5), np.nan)
    want = np.full((len(P), 4), np.nan)
    _walk_values(P, Q, F, walk, got)
    _direct_values(Q, F, want)
    assert np.array_equal(got[:, :4], want)
    undeformed = np.full((len(P), 4), np.nan)
    _direct_values(Q, layer.part_bundle(part, deformed=False), undeformed)
    changed = np.any(undeformed != want, axis=1)
    assert changed.sum() > 200  # the deformations act at these points
    for box in (ball, cube):  # and each obstacle's box holds some of them
        assert np.all(np.abs(Q - box) < 0.05, axis=1).sum() > 20

"""The broad phase's exact prunes (flesh.contact): a pair dropped before its narrow phase
must be one the narrow phase finds nothing for.

Over random configurations (every primitive kind, near and far, touching and not) a step
with the prunes is compared with the same step with them switched off (the prune
functions replaced by ``False``: the unpruned path): the same patches bit for bit, and
the prunes must fire on a good share of the pairs whose boxes overlap.

- layer against layer (``_supports_apart``): the supports, each skeleton's primitive cores
  grown by its reach, are disjoint;
- layer against obstacle (``ContactSolver._skin_clear``): an upper bound of the group's field on the
  obstacle's surface stays below c (exact-distance types only: never for the ellipsoid or
  the height field).
"""

from __future__ import annotations

import numba as nb
import numpy as np
import pytest

import flesh.contact as contact
from flesh.blending import build_graph
from flesh.contact import ContactParams, ContactSolver, Material, _segment_distance
from flesh.deform import DeformParams
from flesh.field import Layer
from flesh.kernels import make_kernel
from flesh.obstacles import Obstacle
from flesh.skeletons import make_skeleton

C = 0.5
KERNELS = (make_kernel("poly", c=C, e=0.02, R=0.045), make_kernel("wyvill", c=C, e=0.018,
                                                                   R=0.04))


def _skeleton(rng, name, centre):
    k = KERNELS[rng.integers(2)]
    kind = ("point", "segment", "curve", "triangle")[rng.integers(4)]
    pts = centre + rng.normal(0.0, 0.02, (3, 3))
    if kind == "point":
        return make_skeleton(name, "point", [pts[0]], k)
    if kind == "segment":
        return make_skeleton(name, "segment", pts[:2], k, radii=rng.uniform(0.0, 0.008, 2))
    return make_skeleton(name, kind, pts, k)


def _layer(rng, offset):
    """Group A near the origin, group B at ``offset`` (they never blend)."""
    sk = [_skeleton(rng, f"a{i}", np.zeros(3)) for i in range(rng.integers(1, 4))]
    sk += [_skeleton(rng, f"b{i}", offset) for i in range(rng.integers(1, 4))]
    names = [s.name for s in sk]
    groups = {"A": [n for n in names if n[0] == "a"], "B": [n for n in names if n[0] == "b"]}
    return Layer(sk, build_graph(names, groups=groups))


def _solver(layers, obstacles=()):
    return ContactSolver(layers, obstacles, params=ContactParams(resolution=8, coarse=6),
                         materials=[Material(1e4, 5.0, DeformParams.from_fractions(C))]
                         * len(layers))


def _unpruned(monkeypatch, solver, obstacles=None):
    with monkeypatch.context() as m:
        m.setattr(contact, "_supports_apart", lambda *a: False)
        m.setattr(ContactSolver, "_skin_clear", lambda *a: False)
        patches = solver.step(None, obstacles)
        assert solver.pruned == 0
    return patches


def _same(p, q):
    assert len(p) == len(q)
    for a, b in zip(p, q, strict=True):
        assert a.side1 == b.side1 and a.side2 == b.side2
        assert np.array_equal(a.points, b.points) and np.array_equal(a.force, b.force)
        assert np.array_equal(a.forces1.force, b.forces1.force)


@nb.njit(_nrt=False, error_model="numpy")  # the package's flags: an inlined helper is
def _distance(a, b, c, d):  # cached as its first caller compiles it (tests/test_field_walk.py)
    return _segment_distance(a[0], a[1], a[2], b[0], b[1], b[2], c[0], c[1], c[2], d[0],
                             d[1], d[2])


def test_segment_distance_is_the_least_over_both_segments():
    """Against a dense sampling of both segments (points and parallel pairs included): never
    above the sampled least distance, and within its sampling error."""
    rng = np.random.default_rng(0)
    t = np.linspace(0.0, 1.0, 401)
    for trial in range(300):
        a, b, c, d = rng.normal(0.0, 1.0, (4, 3))
        if trial % 5 == 0:
            b = a.copy()  # a point
        if trial % 7 == 0:
            d = c + (b - a) * rng.uniform(-2, 2)  # parallel
        got = _distance(a, b, c, d)
        P = a + t[:, None] * (b - a)
        Q = c + t[:, None] * (d - c)
        ref = np.sqrt(((P[:, None, :] - Q[None, :, :]) ** 2).sum(-1)).min()
        step = (np.linalg.norm(b - a) + np.linalg.norm(d - c)) / 400
        assert got <= ref + 1e-12 and got >= ref - step


def test_layer_pairs_pruned_are_pairs_the_narrow_phase_misses(monkeypatch):
    rng = np.random.default_rng(0)
    pruned = touching = 0
    for _ in range(80):
        offset = rng.normal(0.0, 1.0, 3)
        offset *= rng.uniform(0.02, 0.16) / np.linalg.norm(offset)
        L = _layer(rng, offset)
        S = _solver([L])
        got = S.step()
        n = S.pruned
        _same(got, _unpruned(monkeypatch, S))
        if n:
            _check_disjoint(L, rng)
        pruned += n
        touching += len(got) > 0
    assert pruned >= 6 and touching >= 10  # both outcomes, often


def _check_disjoint(L, rng):
    """The prune's own claim: no point where both groups' fields (or gradients) are
    nonzero, at random points of the boxes' overlap and near each side's skeletons."""
    (a0, a1), (b0, b1) = L.group_bounds(0), L.group_bounds(1)
    lo, hi = np.maximum(a0, b0), np.minimum(a1, b1)
    pts = [rng.uniform(lo, hi, (4000, 3))] if np.all(lo < hi) else []
    for s in L.skeletons:  # one frame, at the origin: local = world
        pts.append(s.points_local[rng.integers(len(s.points_local), size=500)]
                   + rng.normal(0.0, 0.03, (500, 3)))
    pts = np.concatenate(pts)
    v, g, _ = L.group_sums(pts, [0, 1], deformed=False)
    live = (v != 0.0) | np.any(g != 0.0, axis=2)
    assert not np.any(live[:, 0] & live[:, 1])


def test_two_layer_pairs_pruned_are_pairs_the_narrow_phase_misses(monkeypatch):
    rng = np.random.default_rng(7)
    pruned = touching = 0
    for _ in range(25):
        offset = rng.normal(0.0, 1.0, 3)
        offset *= rng.uniform(0.02, 0.16) / np.linalg.norm(offset)
        L1, L2 = _layer(rng, np.zeros(3)), _layer(rng, offset)
        S = _solver([L1, L2])
        got = S.step()
        n = S.pruned
        _same(got, _unpruned(monkeypatch, S))
        pruned += n
        touching += len(got) > 0
    assert pruned >= 4 and touching >= 4


def _obstacle(rng, kind, centre):
    q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    mat = q * np.sign(np.linalg.det(q))
    if kind == "plane":
        return Obstacle("plane", np.zeros(3), centre, mat)
    if kind == "mesh":
        v = rng.normal(0.0, 0.03, (12, 3))
        return Obstacle("mesh", pos=centre, mat=mat, vertices=v)
    if kind == "hfield":
        return Obstacle("hfield", [0.1, 0.1, 0.05], centre, mat,
                        heights=rng.uniform(0.0, 0.02, (4, 4)))
    return Obstacle(kind, rng.uniform(0.01, 0.04, 3), centre, mat)


@pytest.mark.parametrize("kind", ["plane", "sphere", "capsule", "box", "cylinder", "mesh",
                                  "ellipsoid", "hfield"])
def test_obstacle_pairs_pruned_are_pairs_the_narrow_phase_misses(monkeypatch, kind):
    rng = np.random.default_rng(11)
    pruned = touching = 0
    for _ in range(30):
        L = _layer(rng, rng.normal(0.0, 0.05, 3))
        d = rng.normal(0.0, 1.0, 3)
        ob = [_obstacle(rng, kind, d * rng.uniform(0.0, 0.12) / np.linalg.norm(d))]
        S = _solver([L], ob)
        got = S.step(None, ob)
        n_rigid = S.pruned - _layer_pruned(S, monkeypatch)  # the obstacle pairs only
        _same(got, _unpruned(monkeypatch, S, ob))
        pruned += n_rigid
        touching += any(p.side2[0] == "obstacle" for p in got)
    if kind in ("ellipsoid", "hfield"):  # no exact-distance bound: never pruned
        assert pruned == 0 and touching >= 4
    else:
        assert pruned >= 5 and touching >= 4


def _layer_pruned(S, monkeypatch):
    """The layer pairs the last step pruned (the same step with the obstacle prune off)."""
    with monkeypatch.context() as m:
        m.setattr(ContactSolver, "_skin_clear", lambda *a: False)
        S.step(None, S.obstacles)
        return S.pruned


def _layer_of_groups(rng, offsets):
    """One group per offset (none blends with another), 1-3 random skeletons each."""
    sk, groups = [], {}
    for g, off in enumerate(offsets):
        names = [f"g{g}s{i}" for i in range(rng.integers(1, 4))]
        sk += [_skeleton(rng, n, off) for n in names]
        groups[f"G{g}"] = names
    return Layer(sk, build_graph([s.name for s in sk], groups=groups))


def test_pairs_tested_together_give_each_pairs_own_narrow_phase(monkeypatch):
    """Several layer pairs in one step have their coarse candidates tested in one compiled
    call (ContactSolver._with_candidates): the same patches, bit for bit, as each pair's
    grids call finding its candidates itself; and among the pairs tested, some have none
    (their narrow phase ends there) and some touch."""
    rng = np.random.default_rng(3)
    tested = dropped = touching = 0
    calls = []
    orig = contact._coarse_alive

    def counted(*args):
        orig(*args)
        calls.append(args[10].copy())  # the alive flags

    for trial in range(30):
        offsets = rng.normal(0.0, 1.0, (4, 3))
        offsets *= rng.uniform(0.01, 0.07, (4, 1)) / np.linalg.norm(offsets, axis=1,
                                                                     keepdims=True)
        layers = [_layer_of_groups(rng, offsets)] if trial % 3 else \
            [_layer_of_groups(rng, offsets[:2]), _layer_of_groups(rng, offsets[2:])]
        S = _solver(layers)
        with monkeypatch.context() as m:
            m.setattr(contact, "_coarse_alive", counted)
            calls.clear()
            got = S.step()
        with monkeypatch.context() as m:  # every pair's own candidates pass
            m.setattr(ContactSolver, "_with_candidates",
                      lambda self, near: [(q, None) for q in near])
            _same(got, S.step())
        for alive in calls:
            tested += len(alive)
            dropped += int((~alive).sum())
        touching += len(got)
    print(f"\ntested {tested}, without candidates {dropped}, patches {touching}")
    assert tested >= 40 and dropped >= 10 and touching >= 10

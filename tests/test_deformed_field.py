"""The compiled deformed field (section 3) against its NumPy oracle, and one production path.

Deformations are installed as they are in a run, by the contact solver (layer-layer in one
layer, across two layers, and against obstacles of several types), isotropic and
anisotropic; value and gradient are compared at random points inside and outside the rows'
boxes to ``ORACLE_TOL``.
"""

from __future__ import annotations

import numpy as np
import pytest
from oracles import deformed_group_sums, part_field

from flesh.blending import build_graph
from flesh.contact import ContactSolver, Material
from flesh.deform import DeformParams
from flesh.field import Layer
from flesh.kernels import make_kernel
from flesh.layout import DEF_HI, DEF_KIND, DEF_LO, PartnerKind
from flesh.obstacles import Obstacle
from flesh.skeletons import make_skeleton

ORACLE_TOL = 1e-12  # the same arithmetic in another order: rounding only (relative to |f|, |g|)
C = 0.5
KERNEL = make_kernel("poly", c=C, e=0.05)
ISO = DeformParams.from_fractions(C, c1=0.5, m=0.5, h=0.5, anisotropic=False)
ANISO = DeformParams.from_fractions(C, c1=0.25, m=0.5, h=0.5, anisotropic=True)


def _pair_in_one_layer():
    """Two 3-skeleton chains in one layer, groups that do not blend, pressed together."""
    sk = [make_skeleton(f"a{i}", "point", [0.03 * i, 0, 0], KERNEL) for i in range(3)]
    sk += [make_skeleton(f"b{i}", "segment", [[0.03 * i, 0.085, -0.02], [0.03 * i, 0.085, 0.02]],
                         KERNEL) for i in range(3)]
    graph = build_graph([s.name for s in sk], groups={"a": ["a0", "a1", "a2"],
                                                     "b": ["b0", "b1", "b2"]})
    return Layer(sk, graph)


def _points(layer, rng, n=4000):
    lo, hi = layer.part_bounds(0)
    for p in layer.parts[1:]:
        plo, phi_ = layer.part_bounds(p.index)
        lo, hi = np.minimum(lo, plo), np.maximum(hi, phi_)
    pts = rng.uniform(lo, hi, size=(n, 3))
    rows = layer.deform.rows
    inside = np.zeros(n, dtype=bool)
    for r in rows:
        inside |= np.all((pts >= r[DEF_LO:DEF_LO + 3]) & (pts <= r[DEF_HI:DEF_HI + 3]), axis=1)
    return pts, inside


def _check(layer, pts):
    groups = list(range(layer.graph.n_groups))
    v, g, dom = layer.group_sums(pts, groups)
    vo, go, domo = deformed_group_sums(layer, pts, groups)
    scale = max(np.abs(vo).max(), 1e-300)
    gscale = max(np.abs(go).max(), 1e-300)
    assert np.abs(v - vo).max() <= ORACLE_TOL * scale
    assert np.abs(g - go).max() <= ORACLE_TOL * gscale
    assert np.array_equal(dom, domo)
    for p in layer.parts:
        f, gf = layer.field(pts, p.index)
        fo, gfo = part_field(layer, pts, p.index)
        assert np.abs(f - fo).max() <= ORACLE_TOL * scale
        assert np.abs(gf - gfo).max() <= ORACLE_TOL * gscale
    return np.abs(v - layer.group_sums(pts, groups, deformed=False)[0]).max()


@pytest.mark.parametrize("params", [ISO, ANISO], ids=["iso", "aniso"])
@pytest.mark.parametrize("seed", [0, 1])
def test_layer_layer_deformation_equals_oracle(params, seed):
    layer = _pair_in_one_layer()
    S = ContactSolver([layer], materials=[Material(1e4, 0.0, params)])
    vel = np.zeros((layer.n_skeletons, 3))
    vel[3:] = [0.0, -0.4, 0.1]  # b approaches a: anisotropic rows get a relative velocity
    assert len(S.step([vel])) == 1
    kinds = layer.deform.rows[:, DEF_KIND]
    assert np.all(kinds == PartnerKind.LAYER) and len(kinds) == 2
    pts, inside = _points(layer, np.random.default_rng(seed))
    assert 100 < inside.sum() < len(pts) - 100  # inside and outside the boxes
    assert _check(layer, pts) > 1e-3  # the deformation is active at these points


def test_non_neighbours_of_one_part_do_not_blend_in_compiled_paths():
    """A part whose groups A - B - C - D blend along a chain while A and D overlap, far from
    B and C (section 5.1): the compiled field is the oracle's max over closed neighbourhoods,
    max(f_A, f_D) where A and D overlap, not their sum."""
    names = ["a", "b", "c", "d"]
    sk = [make_skeleton("a", "point", [0, 0, 0], KERNEL),
          make_skeleton("b", "point", [0.3, 0, 0], KERNEL),
          make_skeleton("c", "point", [0.38, 0, 0], KERNEL),
          make_skeleton("d", "point", [0.03, 0, 0], KERNEL)]
    graph = build_graph(names, groups={n.upper(): [n] for n in names},
                        blend=[("A", "B"), ("B", "C"), ("C", "D")], exclude=[("A", "D")])
    layer = Layer(sk, graph)
    assert len(layer.parts) == 1
    pts = np.random.default_rng(7).uniform([-0.1, -0.1, -0.1], [0.5, 0.1, 0.1], (4000, 3))
    f, _ = layer.field(pts, 0)
    fo, _ = part_field(layer, pts, 0)
    v, _, _ = layer.group_sums(pts, [0, 1, 2, 3])
    assert np.abs(f - fo).max() <= ORACLE_TOL * np.abs(fo).max()
    assert np.abs(f - v.sum(axis=1)).max() > 0.1  # where A and D overlap, not a plain sum
    _check(layer, pts)


@pytest.mark.parametrize("params", [ISO, ANISO], ids=["iso", "aniso"])
def test_deformation_across_layers_equals_oracle(params):
    L1 = Layer([make_skeleton("a", "point", [0, 0, 0], KERNEL)])
    L2 = Layer([make_skeleton("b", "segment", [[0.085, -0.02, 0], [0.085, 0.02, 0]], KERNEL)])
    S = ContactSolver([L1, L2], materials=[Material(1e4, 0.0, params)] * 2)
    assert len(S.step([None, np.array([[-0.5, 0.2, 0.0]])])) == 1
    for L in (L1, L2):
        assert np.all(L.deform.rows[:, DEF_KIND] == PartnerKind.FOREIGN)
        pts = np.random.default_rng(3).uniform([-0.1, -0.1, -0.1], [0.2, 0.1, 0.1], (4000, 3))
        assert _check(L, pts) > 1e-3


@pytest.mark.parametrize("params", [ISO, ANISO], ids=["iso", "aniso"])
def test_obstacle_deformations_equal_oracle(params):
    sk = [make_skeleton(f"s{i}", "point", [0.04 * i, 0, 0], KERNEL) for i in range(4)]
    layer = Layer(sk)
    cube = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)]) * 0.02
    obstacles = [
        Obstacle("plane", pos=[0, 0, -0.04], vel=[0, 0, 0.3]),
        Obstacle("sphere", [0.03, 0, 0], pos=[0.0, 0.07, 0.0], vel=[0, -0.2, 0]),
        Obstacle("box", [0.02, 0.02, 0.02], pos=[0.12, 0.0, 0.06]),
        Obstacle("mesh", pos=[0.08, -0.065, 0.0], vertices=cube),
    ]
    S = ContactSolver([layer], obstacles, materials=[Material(1e4, 0.0, params)])
    vel = np.zeros((layer.n_skeletons, 3))
    assert len(S.step([vel])) == 4
    assert np.all(layer.deform.rows[:, DEF_KIND] == PartnerKind.OBSTACLE)
    pts, inside = _points(layer, np.random.default_rng(5))
    assert 100 < inside.sum() < len(pts) - 100
    assert _check(layer, pts) > 1e-3

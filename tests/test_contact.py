"""Oracles for flesh.contact: the deformed skins meet on the contact surface, Newton's third
law, convergence under grid refinement, damping, force distribution (section 3.1)."""

from __future__ import annotations

import numpy as np
import pytest
from skimage.measure import marching_cubes

from flesh.blending import build_graph
from flesh.contact import ContactParams, ContactSolver, Material
from flesh.deform import DeformParams
from flesh.errors import SpecError
from flesh.field import Layer
from flesh.kernels import make_kernel
from flesh.skeletons import make_skeleton

C = 0.5
E = 0.05
KERNEL = make_kernel("poly", c=C, e=E)
DEF = DeformParams.from_fractions(C)
GAP_TOL = 0.01 * E  # brief: skins within 1 % of the thickness over the patch
THIRD_LAW_TOL = 1e-9
CONVERGENCE_TOL = 0.02  # total force change when the grid density doubles


def spheres(d=0.09, pressure=(1e4, 1e4), damping=(0.0, 0.0), offset=(0.0, 0.0, 0.0),
            params=None):
    o = np.asarray(offset)
    L1 = Layer([make_skeleton("a", "point", o, KERNEL, body=1)])
    L2 = Layer([make_skeleton("b", "point", o + [d, 0.01, -0.005], KERNEL, body=2)])
    mats = [Material(p, dmp, DEF) for p, dmp in zip(pressure, damping, strict=True)]
    return L1, L2, ContactSolver([L1, L2], params=params, materials=mats)


def chain_pair(n=5, seed=0):
    """One layer, two groups of n points each that do not blend (a contact pair)."""
    rng = np.random.default_rng(seed)
    k = make_kernel("poly", c=C, e=0.03)
    a = [make_skeleton(f"a{i}", "point", [0.012 * i, 0, 0], k, body=1 + i % 2) for i in range(n)]
    b = [make_skeleton(f"b{i}", "point", [0.012 * i + 0.003, 0.05, 0.002 * rng.normal()], k,
                       body=3 + i % 2) for i in range(n)]
    names = [s.name for s in a + b]
    g = build_graph(names, groups={"A": names[:n], "B": names[n:]})
    return Layer(a + b, g)


def _skin(L, lo, hi, h):
    axes = [np.arange(lo[i], hi[i] + h / 2, h) for i in range(3)]
    P = np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, 3)
    v, _ = L.field(P)
    verts, faces, _, _ = marching_cubes(v.reshape([len(a) for a in axes]), C, spacing=(h,) * 3)
    return verts.astype(float) + lo, faces


def test_deformed_skins_meet_on_the_contact_surface():
    L1, L2, S = spheres()
    (patch,) = S.step()
    assert patch.max_penetration > 0.005
    x = patch.points
    for L in (L1, L2):
        v, g = L.field(x)
        gap = np.abs(v - C) / np.linalg.norm(g, axis=1)
        print(f"field gap max {gap.max():.3e} m")
        assert gap.max() <= GAP_TOL
    # meshes: skin 1's vertices in the compressed face lie on skin 2 and vice versa
    lo, hi = np.array([-0.11, -0.11, -0.11]), np.array([0.2, 0.12, 0.11])
    for A, B in ((L1, L2), (L2, L1)):
        verts, _ = _skin(A, lo, hi, 0.0025)
        f2, _ = B.field(verts, deformed=False)
        face = verts[f2 >= C + 1e-3]  # the compressed face: inside the partner's original
        assert len(face) > 20
        v, g = B.field(face)
        dist = np.abs(v - C) / np.linalg.norm(g, axis=1)
        print(f"mesh gap max {dist.max():.3e} m over {len(face)} vertices")
        assert dist.max() <= GAP_TOL


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_newton_third_law_forces_and_torques(seed):
    rng = np.random.default_rng(seed)
    for solver_kind in ("two_layers", "one_layer"):
        if solver_kind == "two_layers":
            L1, L2, S = spheres(damping=(50.0, 20.0))
            patches = S.step([np.array([[0.1, 0, 0]]), np.array([[-0.2, 0.05, 0]])])
        else:
            L = chain_pair(seed=seed)
            S = ContactSolver([L], materials=[Material(1e4, 10.0, DEF)])
            patches = S.step([rng.normal(size=(L.n_skeletons, 9)) * 0.1])  # per skeleton
        assert len(patches) == 1
        p = patches[0]
        F1, F2 = p.forces1, p.forces2
        tot = F1.force.sum(0) + F2.force.sum(0)
        scale = np.abs(F1.force).sum()
        assert np.linalg.norm(tot) <= THIRD_LAW_TOL * scale
        assert np.allclose(F1.force.sum(0), p.force, rtol=1e-12, atol=1e-14 * scale)
        for _ in range(3):
            o = rng.normal(size=3) * 0.1
            t = np.cross(F1.point - o, F1.force).sum(0) + np.cross(F2.point - o, F2.force).sum(0)
            assert np.linalg.norm(t) <= THIRD_LAW_TOL * scale * 0.2
        # forces push the sides apart
        c1 = L1.prims[0, 1:4] if solver_kind == "two_layers" else None
        if c1 is not None:
            assert p.force @ (L2.prims[0, 1:4] - c1) < 0


def test_force_converges_when_grid_density_doubles():
    forces = []
    for res in (16, 20, 32, 40, 64):
        _, _, S = spheres(params=ContactParams(resolution=res))
        (p,) = S.step()
        forces.append(np.linalg.norm(p.force))
    forces = np.array(forces)
    print("force vs resolution", forces)
    for a, b in ((0, 2), (1, 3), (2, 4)):  # density doubled per axis
        assert abs(forces[b] - forces[a]) <= CONVERGENCE_TOL * forces[b]


def test_force_matches_the_analytic_lens_integral():
    """Two equal point-skeleton spheres: on the bisector plane f1 = f2 = F(rho), so the force
    is P * integral of (F(sqrt(a^2 + s^2)) - c) 2 pi s ds (first-order oracle, 2 %)."""
    d = 0.09
    L1 = Layer([make_skeleton("a", "point", [0, 0, 0], KERNEL)])
    L2 = Layer([make_skeleton("b", "point", [d, 0, 0], KERNEL)])
    S = ContactSolver([L1, L2], materials=[Material(1e4), Material(1e4)])
    (p,) = S.step()
    s = np.linspace(0, E, 20001)
    dep = np.maximum(KERNEL.value(np.sqrt((d / 2) ** 2 + s ** 2)) - C, 0)
    exact = 1e4 * np.trapezoid(dep * 2 * np.pi * s, s)
    print(f"force {np.linalg.norm(p.force):.6e} N, analytic {exact:.6e} N")
    assert abs(np.linalg.norm(p.force) - exact) <= 0.02 * exact
    assert np.allclose(p.force / np.linalg.norm(p.force), [-1, 0, 0], atol=1e-6)


def test_damping_resists_approach_and_never_pulls():
    _, _, S = spheres(damping=(200.0, 200.0))
    f0 = np.linalg.norm(S.step()[0].force)
    # 1 approaches 2 (+x) -> larger; separating -> smaller; fast separation -> clamped at 0
    fa = np.linalg.norm(S.step([np.array([[0.5, 0, 0]]), None])[0].force)
    fs = np.linalg.norm(S.step([np.array([[-0.5, 0, 0]]), None])[0].force)
    p = S.step([np.array([[-100.0, 0, 0]]), None])[0]
    assert fa > f0 > fs
    assert np.all(p.pressure >= 0) and np.linalg.norm(p.force) < 1e-12


def test_forces_are_distributed_to_skeletons_and_bodies():
    L = chain_pair()
    S = ContactSolver([L], materials=[Material(1e4, 0.0, DEF)])
    (p,) = S.step()
    F1 = p.forces1
    assert set(F1.skeleton.tolist()) <= set(L.graph.groups[0].tolist())
    assert len(set(F1.skeleton.tolist())) > 1
    assert set(F1.body.tolist()) <= {1, 2} and set(p.forces2.body.tolist()) <= {3, 4}
    assert np.allclose(F1.force.sum(0), p.force, rtol=1e-12)
    # deformations installed on both groups, and removed when contact ends
    assert len(L.deform.rows) == 2
    L.set_frames(np.array([[0.0, 0.0, 5.0]]), np.eye(3)[None])  # one frame: all move together
    S.step()
    assert len(L.deform.rows) == 2  # still touching (both groups moved)


def test_no_contact_when_apart_and_records_cleared():
    L1, L2, S = spheres(d=0.09)
    assert len(S.step()) == 1 and len(L1.deform.rows) == 1 and len(L2.deform.rows) == 1
    L2.set_frames(np.array([[1.0, 0, 0]]), np.eye(3)[None])
    assert S.step() == []
    assert len(L1.deform.rows) == 0 and len(L2.deform.rows) == 0
    # supports overlap but skins do not touch (gap 0.01 m): no contact
    L2.set_frames(np.array([[0.02, 0, 0]]), np.eye(3)[None])
    assert S.step() == []


@pytest.mark.parametrize("bad", [np.nan, np.inf])
def test_non_finite_velocities_are_refused(bad):
    _, _, S = spheres()
    with pytest.raises(SpecError, match="finite"):
        S.step([np.array([[bad, 0, 0]]), None])
    with pytest.raises(SpecError, match="shape"):
        S.step([np.zeros((2, 3)), None])


def test_bad_materials_are_refused():
    L1 = Layer([make_skeleton("a", "point", [0, 0, 0], KERNEL)])
    with pytest.raises(SpecError, match="pressure"):
        ContactSolver([L1], materials=[Material(-1.0)])
    with pytest.raises(SpecError, match="h must"):
        ContactSolver([L1], materials=[Material(1e4, 0.0, DeformParams(0.1, 0.4, -0.1))])


COMPRESSION_TOL = 1e-4  # m: the root-found lens against the analytic one (grid of rays)


@pytest.mark.parametrize("rigid", [False, True])
def test_skin_penetration_vs_compression_depth(rigid):
    """Two spheres of thickness E, centres 0.09 m apart (or one sphere 0.04 m above a plane):
    the compression depth is the undeformed lens, 2 E - 0.09 = 1 cm (E - 0.04 = 1 cm), while
    the deformed skins meet on the contact surface, so their overlap stays within GAP_TOL."""
    from flesh.obstacles import Obstacle

    if rigid:
        L = Layer([make_skeleton("a", "point", [0.0, 0.0, 0.04], KERNEL, body=1)])
        floor = Obstacle("plane", [0, 0, 0], [0, 0, 0], name="floor")
        cs = ContactSolver([L], [floor], materials=[Material(1e4, 0.0, DEF)])
    else:
        L1 = Layer([make_skeleton("a", "point", [0.0, 0.0, 0.0], KERNEL, body=1)])
        L2 = Layer([make_skeleton("b", "point", [0.09, 0.0, 0.0], KERNEL, body=2)])
        cs = ContactSolver([L1, L2], materials=[Material(1e4, 0.0, DEF)] * 2)
    (p,) = cs.step()
    skin = cs.skin_overlap([p])
    print(f"compression depth {p.max_penetration * 1e3:.4f} mm, deformed skins' overlap "
          f"{skin * 1e3:.4f} mm")
    assert abs(p.max_penetration - 0.01) <= COMPRESSION_TOL
    assert 0.0 <= skin <= GAP_TOL


def test_exclusions_set_between_steps_take_effect():
    """The layer pairs are kept from step to step while the graphs stay: an exclusion set on
    the solver between steps still drops its pair (and lifting it brings the pair back),
    as MuJoCo's <exclude> would from then on."""
    S = ContactSolver([chain_pair()], materials=[Material(1e4, 0.0, DEF)])
    assert len(S.step()) == 1
    S.exclude = frozenset({frozenset(("A", "B"))})
    assert S.step() == []
    S.exclude = frozenset()
    assert len(S.step()) == 1

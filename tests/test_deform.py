"""Oracles for flesh.deform: b's boundary conditions, C1 across both borders, the bulge
height and extent (section 3.2), the anisotropic bump of figure 3 (section 3.3)."""

from __future__ import annotations

import numpy as np
import pytest
from oracles import anisotropic_shape, dilation, phi

from flesh.blending import build_graph
from flesh.contact import ContactSolver, Material
from flesh.deform import DeformParams, deformation_row, make_table, phi_at
from flesh.errors import SpecError
from flesh.field import Layer
from flesh.kernels import make_kernel
from flesh.layout import PartnerKind
from flesh.skeletons import make_skeleton

C = 0.5
E = 0.05
KERNEL = make_kernel("poly", c=C, e=E)  # R = 2e, k = 2c/(R - e) = 20 per m
ISO = DeformParams.from_fractions(C, c1=0.5, m=0.5, h=0.5, anisotropic=False)
ANISO = DeformParams.from_fractions(C, c1=0.25, m=0.5, h=0.5, anisotropic=True)
BC_TOL = 1e-12  # boundary conditions are algebraic identities
C1_TOL = 1e-3  # gradient jump across a border, relative to |grad f| (brief)


def inverse_kernel(v: float) -> float:
    """r with F(r) = v for the test kernel (bisection; F decreasing)."""
    lo, hi = 0.0, KERNEL.R
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        if KERNEL.value(np.array([mid]))[0] > v:
            lo = mid
        else:
            hi = mid
    return 0.5 * (lo + hi)


def two_spheres(d=0.09, params=ISO, vel2=None):
    L1 = Layer([make_skeleton("a", "point", [0, 0, 0], KERNEL)])
    L2 = Layer([make_skeleton("b", "point", [d, 0, 0], KERNEL)])
    mat = Material(1e4, 0.0, params)
    S = ContactSolver([L1, L2], materials=[mat, mat])
    vels = None if vel2 is None else [None, np.array([vel2], dtype=float)]
    patches = S.step(vels)
    assert len(patches) == 1
    return L1, L2, S, patches[0]


def f1d(L, P):
    v, g = L.field(np.atleast_2d(P))
    return v, g


def fd_grad(L, P, s=1e-7):
    """Central finite-difference gradient of the deformed field at P (3,)."""
    g = np.zeros(3)
    for a in range(3):
        d = np.zeros(3)
        d[a] = s
        g[a] = (L.field((P + d)[None])[0][0] - L.field((P - d)[None])[0][0]) / (2 * s)
    return g


# -- b ---------------------------------------------------------------------------------
@pytest.mark.parametrize("c1,m,h", [(0.25, 0.375, 0.0625), (0.0, 0.2, 0.15), (0.1, 0.45, 0.03)])
def test_b_boundary_conditions_and_peak(c1, m, h):
    eps = 1e-7
    b, db = dilation(np.array([c1, c1 + 1e-300, m, C]), C, c1, m, h)
    assert abs(b[0]) < BC_TOL and abs(db[0]) < BC_TOL
    assert abs(b[3]) < BC_TOL and abs(db[3] + 1.0) < BC_TOL
    assert abs(b[2] - h) < BC_TOL and abs(db[2]) < BC_TOL
    # left and right limits at m agree (C1 at the junction)
    bl, dl = dilation(np.array([m - eps, m + eps]), C, c1, m, h)
    assert abs(bl[0] - bl[1]) < 1e-9 and abs(dl[0] - dl[1]) < 1e-5
    x = np.linspace(c1, C, 20001)
    bx, dbx = dilation(x, C, c1, m, h)
    assert int(np.argmax(bx)) == int(np.argmin(np.abs(x - m)))  # the peak is at m
    assert bx.max() <= h + BC_TOL and bx.min() >= -BC_TOL
    # derivative matches finite differences
    fd = np.gradient(bx, x)
    assert np.max(np.abs(fd[1:-1] - dbx[1:-1])) < 1e-3
    # phi: C1 at both borders
    p, dp = phi(np.array([C - eps, C + eps, c1 - eps, c1 + eps]), C, c1, m, h)
    assert abs(dp[0] - dp[1]) < 1e-5 and abs(p[0] - p[1]) < 1e-6
    assert abs(dp[2] - dp[3]) < 1e-5 and abs(p[2] - p[3]) < 1e-9


@pytest.mark.parametrize(
    "kw,match",
    [
        (dict(c1=0.1, m=0.4, h=-0.05), "h must be > 0"),
        (dict(c1=0.1, m=0.05, h=0.05), "m must lie"),
        (dict(c1=0.1, m=0.6, h=0.05), "m must lie"),
        (dict(c1=0.1, m=0.4, h=0.01), r"\(c - m\)/3"),  # b would rise after m
        (dict(c1=0.1, m=0.4, h=0.09), "crosses"),  # b''(c) > 0: skins cross
        (dict(c1=0.25, m=0.4, h=0.05), "c0 = 2 c1"),  # anisotropic: c1(P) would pass m
        (dict(c1=float("nan"), m=0.4, h=0.05), "finite"),
    ],
)
def test_bad_parameters(kw, match):
    with pytest.raises(SpecError, match=match):
        DeformParams(**kw).check(C)


def test_non_finite_velocity_is_refused():
    L = Layer([make_skeleton("a", "point", [0, 0, 0], KERNEL)])
    row = deformation_row(0, PartnerKind.OBSTACLE, 0, ANISO, [np.nan, 0, 0], [-1] * 3, [1] * 3)
    with pytest.raises(SpecError, match="not finite"):
        L.set_deformations(make_table([row], 1))


@pytest.mark.parametrize("c1,m,h", [(0.25, 0.375, 0.0625), (0.0, 0.2, 0.15), (0.1, 0.45, 0.03)])
def test_compiled_phi_equals_the_oracle(c1, m, h):
    """The production phi (compiled, one argument at a time) is the oracle's to 1e-12."""
    x = np.concatenate([np.linspace(-0.2, 1.2, 5001), [c1, m, C], np.nextafter([c1, m, C], 0)])
    ref, dref = phi(x, C, c1, m, h)
    got = np.array([phi_at(float(v), C, c1, m, h) for v in x])
    assert np.abs(got[:, 0] - ref).max() <= 1e-12 and np.abs(got[:, 1] - dref).max() <= 1e-12


# -- C1 across the borders ---------------------------------------------------------------
def _straddle_jump(L1, centre2, u, r):
    """Gradient jump of f1' across the sphere |P - centre2| = r along its normal u.

    Each side's gradient is the one-sided limit at the border, Richardson-extrapolated from
    central finite differences at distances delta and 2 delta on that side (the field's
    curvature in front of a fast partner is large, so the raw values differ by O(delta))."""
    P0 = centre2 + r * u
    delta = 1e-5
    sides = []
    for sgn in (-1.0, 1.0):
        g1 = fd_grad(L1, P0 + sgn * delta * u, s=1e-7)
        g2 = fd_grad(L1, P0 + sgn * 2 * delta * u, s=1e-7)
        sides.append(2.0 * g1 - g2)
    gm, gp = sides
    return np.linalg.norm(gp - gm) / KERNEL.k  # relative to |grad f| on the skin


@pytest.mark.parametrize("params,vel", [(ISO, None), (ANISO, [-1.0, 0.3, 0.0])])
@pytest.mark.parametrize("theta_deg", [40.0, 60.0, 80.0])
def test_c1_across_interpenetration_and_propagation_borders(params, vel, theta_deg):
    d = 0.09
    L1, L2, S, patch = two_spheres(d, params, vel)
    centre2 = np.array([d, 0, 0])
    th = np.radians(theta_deg)
    u = np.array([-np.cos(th), np.sin(th), 0.0])  # from centre 2 toward object 1's side
    D2 = np.array(vel if vel is not None else [0, 0, 0], dtype=float)
    c1, _, _ = anisotropic_shape(C, params.c1, params.m, params.h, params.anisotropic, D2,
                                 u[None])  # c1 is constant along the ray
    jumps = {}
    for label, level in (("x=c", C), ("x=c1", float(c1[0]))):
        r = inverse_kernel(level)
        P0 = centre2 + r * u
        assert L1.field(P0[None])[0][0] > 0  # inside object 1's support: a real test
        jumps[label] = _straddle_jump(L1, centre2, u, r)
    print(f"theta={theta_deg} aniso={params.anisotropic} jumps={jumps}")
    assert max(jumps.values()) < C1_TOL


def test_returned_gradient_matches_finite_differences_isotropic():
    L1, L2, S, patch = two_spheres(0.09, ISO)
    rng = np.random.default_rng(3)
    P = rng.uniform([0.0, -0.05, -0.05], [0.09, 0.05, 0.05], size=(40, 3))
    _, g = L1.field(P)
    for i in range(len(P)):
        fd = fd_grad(L1, P[i], s=1e-6)
        assert np.linalg.norm(fd - g[i]) <= 1e-5 * max(1.0, np.linalg.norm(g[i]))


# -- bulge -------------------------------------------------------------------------------
def _ray_radius(L, u, r_in=0.02, r_out=0.099):
    """Outermost radius along direction u where the deformed field crosses c."""
    rs = np.linspace(r_in, r_out, 400)
    v, _ = L.field(rs[:, None] * u[None])
    inside = np.nonzero(v >= C)[0]
    lo, hi = rs[inside[-1]], rs[inside[-1] + 1]
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        if L.field((mid * u)[None])[0][0] >= C:
            lo = mid
        else:
            hi = mid
    return 0.5 * (lo + hi)


def test_bulge_height_and_propagation_extent():
    """Largest outward displacement = F^-1(c - h) - e (exact for a point skeleton: the skin
    satisfies f1 = c - b(f2) <= c - h... with equality where f2 = m); first order h/|grad f1|.
    The propagation region ends where f2 = c1: beyond it the skin is undisplaced."""
    d = 0.09
    L1, L2, S, patch = two_spheres(d, ISO)
    thetas = np.radians(np.linspace(0.0, 120.0, 1201))
    us = np.stack([np.cos(thetas), np.sin(thetas), np.zeros_like(thetas)], axis=1)
    r = np.array([_ray_radius(L1, u) for u in us])
    disp = r - E
    exact = inverse_kernel(C - ISO.h) - E
    first = ISO.h / KERNEL.k
    print(f"bulge max {disp.max():.6e} m, exact {exact:.6e}, first order h/k {first:.6e}")
    assert abs(disp.max() - exact) <= 1e-4 * exact  # angular sampling of the peak
    assert abs(disp.max() - first) <= 0.1 * first  # first order: the kernel's curvature
    # the peak lies where f2 = m
    i = int(np.argmax(disp))
    f2_peak = L2.field((r[i] * us[i])[None], deformed=False)[0][0]
    assert abs(f2_peak - ISO.m) < 2e-3
    # propagation ends where f2 = c1 (on the skin)
    f2_skin = L2.field(r[:, None] * us, deformed=False)[0]
    beyond = f2_skin < ISO.c1 - 1e-9
    assert beyond.any() and np.all(np.abs(disp[beyond]) < 1e-9)
    within = (f2_skin > ISO.c1 + 1e-3) & (f2_skin < C - 1e-3)
    assert within.any() and np.all(disp[within] > 0)


# -- anisotropy (figure 3) ------------------------------------------------------------------
def _block_and_sphere(vel):
    kb = make_kernel("poly", c=C, e=0.03)
    xs = np.arange(-7, 8) * 0.02
    sk = [make_skeleton(f"p{i}_{j}", "point", [x, y, 0.0], kb)
          for i, x in enumerate(xs) for j, y in enumerate(xs)]
    block = Layer(sk, build_graph([s.name for s in sk]))
    z0 = _surface_z(block, np.zeros((1, 3)), deformed=False)[0]
    sphere = Layer([make_skeleton("s", "point", [0.0, 0.0, z0 + E - 0.012], KERNEL)])
    mat = Material(1e4, 0.0, ANISO)
    S = ContactSolver([block, sphere], materials=[mat, mat])
    patches = S.step([None, np.array([vel], dtype=float)])
    assert len(patches) == 1
    return block, sphere, patches[0]


def _surface_z(L, xy, deformed=True, z_lo=0.0, z_hi=0.12):
    """Top surface height over each (x, y) (M, 3 with z ignored), by a scan then bisection."""
    zs = np.linspace(z_lo, z_hi, 241)
    out = np.empty(len(xy))
    for i, p in enumerate(xy):
        pts = np.column_stack([np.full_like(zs, p[0]), np.full_like(zs, p[1]), zs])
        v, _ = L.field(pts, deformed=deformed)
        ins = np.nonzero(v >= C)[0]
        if len(ins) == 0:
            out[i] = np.nan
            continue
        lo, hi = zs[ins[-1]], zs[min(ins[-1] + 1, len(zs) - 1)]
        for _ in range(50):
            mid = 0.5 * (lo + hi)
            if L.field(np.array([[p[0], p[1], mid]]), deformed=deformed)[0][0] >= C:
                lo = mid
            else:
                hi = mid
        out[i] = 0.5 * (lo + hi)
    return out


def _bump_profile(block, side):
    xs = np.linspace(0.0, 0.1, 201) * side
    xy = np.column_stack([xs, np.zeros_like(xs), np.zeros_like(xs)])
    dz = _surface_z(block, xy) - _surface_z(block, xy, deformed=False)
    pos = dz > 1e-7
    first = int(np.argmax(pos))  # the contact border (dz turns positive)
    last = len(xs) - 1 - int(np.argmax(pos[::-1]))
    return dz.max(), abs(xs[last] - xs[first]), dz


def test_anisotropic_bump_figure_3b():
    """A sphere arriving from the right (moving -x and down) raises a higher, shorter bump in
    front (x < 0) and a lower, longer one behind (x > 0)."""
    block, sphere, patch = _block_and_sphere([-1.0, 0.0, -1.0])
    hf, wf, _ = _bump_profile(block, -1.0)
    hb, wb, _ = _bump_profile(block, +1.0)
    print(f"front: height {hf:.3e} m extent {wf:.3e} m; behind: height {hb:.3e} m extent "
          f"{wb:.3e} m")
    assert hf > 1.2 * hb
    assert wf < 0.8 * wb


def test_vertical_approach_gives_symmetric_bump():
    block, sphere, patch = _block_and_sphere([0.0, 0.0, -1.0])
    hl, wl, dl = _bump_profile(block, -1.0)
    hr, wr, dr = _bump_profile(block, +1.0)
    print(f"left: height {hl:.3e} extent {wl:.3e}; right: height {hr:.3e} extent {wr:.3e}")
    assert abs(hl - hr) <= 1e-6 * max(hl, hr) + 1e-12
    assert np.max(np.abs(dl - dr)) < 1e-9


def test_make_table_puts_obstacle_rows_first_in_a_stable_order():
    """Obstacle rows come first (they read the owner's value as it stands), every other row
    after them, each kind in the order given: NumPy's stable argsort as the oracle, over
    tables of 0-8 rows of random kinds (a table already in order is kept as given)."""
    from flesh.layout import DEF_KIND, DEF_PARTNER, DEF_WIDTH
    rng = np.random.default_rng(7)
    pslot = np.full(6, -1, np.int64)
    for k in range(9):
        for _ in range(40):
            R = rng.normal(size=(k, DEF_WIDTH))
            R[:, DEF_KIND] = rng.integers(0, len(PartnerKind), k)
            R[:, DEF_PARTNER] = 0
            want = R[np.argsort(R[:, DEF_KIND] != int(PartnerKind.OBSTACLE), kind="stable")]
            t = make_table(list(R), 6, pslot)
            np.testing.assert_array_equal(t.rows, want)
            assert t.rows.shape == (k, DEF_WIDTH) and t.rows.flags.c_contiguous
    slots = np.array([-1, 0, 2, -1, 1, -1])
    assert make_table((), 6, slots).n_partner == 3
    assert make_table((), 6, pslot).n_partner == 0
    assert make_table((), 6, pslot, None, np.array([4, -1])).n_partner == 0  # no foreign layer

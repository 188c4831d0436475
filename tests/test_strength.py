"""Oracle tests for code whose effect no other test measured (planted one-line bugs there
survived the suite): wrenches about an offset centre of mass, non-neighbour groups of one
part overlapping in the compiled paths, the tapered segment's cone/end-sphere junction,
curves with sharp joints, and the volume controller's gains."""

from __future__ import annotations

from types import SimpleNamespace

import mujoco
import numpy as np
import pytest

from flesh.blending import build_graph
from flesh.field import Layer
from flesh.kernels import make_kernel
from flesh.polygonize import TrackedSkin, skin_part
from flesh.sheets import restricted_field
from flesh.skeletons import make_skeleton, prim_sdf_batch, primitives, skeleton_distance
from flesh.volume import VolumeController

OFFSET_BALL = """
<mujoco>
  <option timestep="0.002" gravity="0 0 0"/>
  <worldbody>
    <body name="b" pos="0.1 -0.2 0.5" euler="20 30 40">
      <freejoint/>
      <inertial pos="0.07 -0.03 0.05" mass="1.3" diaginertia="0.02 0.03 0.04"/>
      <geom type="sphere" size="0.1" contype="0" conaffinity="0"/>
    </body>
  </worldbody>
</mujoco>"""


def test_contact_wrenches_act_about_the_centre_of_mass_not_the_body_origin():
    """Oracle: MuJoCo's own ``mj_applyFT`` at each point. The body's centre of mass is
    offset from its frame origin, so a wrench taken about ``xpos`` gives another motion."""
    from flesh import coupling
    from flesh.sim import Simulation

    m = mujoco.MjModel.from_xml_string(OFFSET_BALL)
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    assert np.linalg.norm(d.xipos[1] - d.xpos[1]) > 0.05
    rng = np.random.default_rng(3)
    pts = d.xpos[1] + rng.normal(scale=0.1, size=(6, 3))
    frc = rng.normal(scale=5.0, size=(6, 3))
    side = SimpleNamespace(body=np.ones(6, dtype=np.int64), point=pts, force=frc)
    none = SimpleNamespace(body=np.zeros(0, dtype=np.int64), point=np.zeros((0, 3)),
                           force=np.zeros((0, 3)))
    fake = SimpleNamespace(model=m, data=d)
    wrench = Simulation._wrenches(fake, [SimpleNamespace(forces1=side, forces2=none)])
    coupling.write_xfrc(d, np.array([1]), wrench)
    mujoco.mj_forward(m, d)
    qacc = d.qacc.copy()
    d.xfrc_applied[:] = 0.0
    for p, f in zip(pts, frc, strict=True):
        mujoco.mj_applyFT(m, d, f, np.zeros(3), p, 1, d.qfrc_applied)
    mujoco.mj_forward(m, d)
    assert np.allclose(qacc, d.qacc, rtol=1e-10, atol=1e-10), (qacc, d.qacc)


def _crossing_part():
    """One part of four groups, a chain a - b - c - d, where a and d cross: no closed
    neighbourhood holds both (section 5.1), so where they overlap the field is the larger of
    the two, never their sum (b and c sit far away, their fields zero at the crossing)."""
    k = make_kernel(e=0.05)
    sk = [make_skeleton("a", "segment", [[-0.2, 0, 0], [0.2, 0, 0]], k),
          make_skeleton("b", "point", [0.6, 0.6, 0.0], k),
          make_skeleton("c", "point", [0.6, 0.75, 0.0], k),
          make_skeleton("d", "segment", [[0, -0.2, 0.01], [0, 0.2, 0.01]], k)]
    g = build_graph(["a", "b", "c", "d"], groups={n: [n] for n in "abcd"},
                    blend=[("a", "b"), ("b", "c"), ("c", "d")])
    layer = Layer(sk, g)
    assert len(layer.parts) == 1 and len(layer.parts[0].groups) == 4
    return layer


def test_non_neighbour_groups_do_not_blend_in_the_tracked_skin():
    layer = _crossing_part()
    ts = TrackedSkin(layer, 0, resolution=40)
    ts.update(layer)
    v = ts.vertices
    off = np.empty(len(v))  # distance to each vertex's sheet's isosurface (flesh.sheets), m
    for k, drop in enumerate(ts.sheet_drop):
        idx = np.nonzero(ts.sheet == k)[0]
        f, g = restricted_field(layer, 0, v[idx], drop, ts.sheet_cut[k])
        off[idx] = np.abs(f - layer.c) / np.linalg.norm(g, axis=1)
    crossing = np.linalg.norm(v[:, :2], axis=1) < 0.08  # where a and d overlap
    assert crossing.sum() > 20
    assert off.max() < 1e-6, off.max()
    # the sum a + d (the bug) is a fatter surface there: the oracle tells them apart
    s, _, _ = layer.group_sums(v[crossing], [0, 3])
    assert np.sum(s.min(axis=1) > 0.05) > 20


def test_non_neighbour_groups_do_not_blend_in_marching_cubes():
    layer = _crossing_part()
    mesh = skin_part(layer, 0, 64)
    f, g = layer.field(mesh.vertices, 0)
    off = np.abs(f - layer.c) / np.linalg.norm(g, axis=1)
    h = (layer.part_bounds(0)[1] - layer.part_bounds(0)[0]).max() / 64
    # marching cubes' linear interpolation, worst at the crease where a and d meet (0.18 h)
    assert off.max() < 0.25 * h, (off.max(), h)


def _round_cone_sdf(a, b, ra, rb, pts, n=20001):
    """Brute force: the union of the spheres swept from (a, ra) to (b, rb), m."""
    t = np.linspace(0.0, 1.0, n)
    c = a + t[:, None] * (b - a)
    r = ra + t * (rb - ra)
    d = np.linalg.norm(pts[:, None, :] - c[None], axis=2) - r[None]
    return d.min(axis=1)


@pytest.mark.parametrize("ra,rb", [(0.1, 0.03), (0.03, 0.1), (0.08, 0.079)])
def test_tapered_segment_distance_at_the_cone_sphere_junctions(ra, rb):
    """Points around both circles where the cone meets an end sphere, inside and outside."""
    k = make_kernel(e=max(ra, rb))
    a, b = np.zeros(3), np.array([0.25, 0.0, 0.0])
    s = make_skeleton("t", "segment", [a, b], k, radii=[ra, rb])
    (prim,) = primitives(s)
    sin = (ra - rb) / 0.25
    cos = np.sqrt(1 - sin**2)
    rng = np.random.default_rng(0)
    pts = []
    for centre, r in ((a, ra), (b, rb)):  # the junction circle of each end
        phi = rng.uniform(0, 2 * np.pi, 200)
        n = np.stack([np.full_like(phi, sin), cos * np.cos(phi), cos * np.sin(phi)], axis=1)
        for scale in (0.98, 1.0, 1.05, 1.3):
            base = centre + r * n
            pts.append(centre + (base - centre) * scale + rng.normal(scale=0.003,
                                                                     size=base.shape))
    pts = np.concatenate(pts)
    sd, _, _ = prim_sdf_batch(prim, pts)
    ref = _round_cone_sdf(a, b, ra, rb, pts)
    outside = ref > 1e-4
    assert outside.sum() > 300
    assert np.abs(sd[outside] - ref[outside]).max() < 1e-6


def test_curve_with_sharp_joints_is_the_union_of_its_segments():
    """A polyline with 90 and 150 degree turns (not smoothed): the distance is the minimum
    over its tapered segments, measured by brute force, also inside the corners."""
    k = make_kernel(e=0.05)
    P = np.array([[0, 0, 0], [0.2, 0, 0], [0.2, 0.2, 0], [0.0, 0.25, 0.05]], float)
    r = np.array([0.05, 0.03, 0.04, 0.02])
    s = make_skeleton("c", "curve", P, k, radii=r, smooth=False)
    prims = primitives(s)
    assert len(prims) == 3
    rng = np.random.default_rng(1)
    pts = np.concatenate([q + rng.normal(scale=0.06, size=(300, 3)) for q in P[1:3]])
    d, _, _ = skeleton_distance(prims, 0.05, pts)
    ref = np.min([_round_cone_sdf(P[i], P[i + 1], r[i], r[i + 1], pts) for i in range(3)],
                 axis=0)
    outside = ref > 1e-4
    assert outside.sum() > 200
    assert np.abs(d[outside] - 0.05 - ref[outside]).max() < 1e-6


def test_volume_controller_gains_are_section_4_2():
    """d eps/dt = -(alpha Delta + beta dDelta/dt), Delta = (V - V0) / V0, integrated
    explicitly: each gain's effect measured against the formula, signs included."""
    k = make_kernel(e=0.1)
    layer = Layer([make_skeleton("p", "point", [0, 0, 0], k),
                   make_skeleton("q", "point", [1, 0, 0], k)])
    V0 = np.array([2.0, 3.0])
    alpha, beta, dt = 0.7, 0.05, 0.01
    ctrl = VolumeController(layer, alpha, beta, targets=V0, eps_limit=np.array([1.0, 1.0]))
    V1 = np.array([2.2, 2.7])  # +10 %, -10 %
    eps1 = ctrl.step(layer, V1, dt)
    # first step: no previous volume, so no derivative term
    assert np.allclose(eps1, -alpha * (V1 - V0) / V0 * dt, rtol=1e-12)
    V2 = np.array([2.1, 2.85])
    eps2 = ctrl.step(layer, V2, dt)
    want = eps1 - dt * (alpha * (V2 - V0) / V0 + beta * (V2 - V1) / (V0 * dt))
    assert np.allclose(eps2, want, rtol=1e-12)
    assert np.allclose(layer.eps, want)
    # a larger volume shrinks (eps < 0), a smaller grows
    assert eps1[0] < 0 < eps1[1]


def test_narrow_band_bounds_respect_the_blending_graph():
    """Two coincident balls in groups a and b that share no blending neighbourhood (a - c - d
    - b, with c and d far away) are one ball, the max of the two (section 5.1), not their
    sum. The narrow band's interval bounds must bound that max: a lower bound summing both
    groups calls boxes on the surface "inside", and the mesh loses them (a planted bug that
    the rest of the suite let through: 2292 faces instead of 2400 at 64 cells). The
    narrow-band mesh must be the full grid's, vertex for vertex."""
    from flesh.polygonize import full_grid_skin

    k = make_kernel(e=0.05)
    sk = [make_skeleton("a", "point", [0.0, 0.0, 0.0], k),
          make_skeleton("b", "point", [0.0, 0.0, 0.0], k),
          make_skeleton("c", "point", [0.5, 0.0, 0.0], k),
          make_skeleton("d", "point", [0.5, 0.5, 0.0], k)]
    g = build_graph(list("abcd"), groups={n: [n] for n in "abcd"},
                    blend=[("a", "c"), ("c", "d"), ("d", "b")])
    layer = Layer(sk, g)
    assert len(layer.parts) == 1
    band, full = skin_part(layer, 0, 64), full_grid_skin(layer, 0, 64)
    assert len(full.faces) > 1000
    np.testing.assert_array_equal(band.faces, full.faces)
    np.testing.assert_array_equal(band.vertices, full.vertices)

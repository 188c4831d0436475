"""Local volumes (section 4.1) and volume control (section 4.2) vs analytic and mesh oracles."""

import math

import numpy as np
import pytest
import trimesh
from oracles import march_volumes
from skimage.measure import marching_cubes

from flesh.errors import SpecError
from flesh.field import Layer
from flesh.kernels import make_kernel
from flesh.skeletons import make_skeleton
from flesh.volume import LocalVolumes, VolumeController, eps_limits

ANALYTIC_TOL = 0.01  # brief: ray volumes of isolated skeletons within 1% (we get ~1e-5)
MESH_TOL = 0.03  # brief: blended shapes within 3% of the polygonized volume
DRIFT_ON = 0.02  # total volume held within +-2% with the controllers on
DRIFT_OFF = 0.10  # and varying by more than 10% with them off
E = 0.1


def mesh_volume(layer, n=160, pad=0.02):
    """Volume of f >= c by marching cubes on a full grid over the support, m^3."""
    lo, hi = layer.part_bounds(0)
    lo, hi = lo - pad, hi + pad
    h = float((hi - lo).max()) / (n - 1)
    ax = [lo[a] + h * np.arange(int(np.ceil((hi[a] - lo[a]) / h)) + 1) for a in range(3)]
    X = np.stack(np.meshgrid(*ax, indexing="ij"), -1).reshape(-1, 3)
    f, _ = layer.field(X)
    f = f.reshape([len(a) for a in ax])
    v, faces, _, _ = marching_cubes(f, layer.c, spacing=(h, h, h), gradient_direction="ascent")
    return float(trimesh.Trimesh(v, faces, process=False).volume)


def two_points(d, family="poly", R=0.25):
    k = make_kernel(family, c=0.5, e=E, R=R)
    skels = [make_skeleton("a", "point", [0, 0, 0], k, frame=0),
             make_skeleton("b", "point", [0, 0, 0], k, frame=1)]
    layer = Layer(skels)
    place(layer, d)
    return layer


def place(layer, d):
    layer.set_frames(np.array([[-d / 2, 0, 0], [d / 2, 0, 0]]), np.tile(np.eye(3), (2, 1, 1)))


def rotation(rng):
    q = rng.normal(size=4)
    q /= np.linalg.norm(q)
    w, x, y, z = q
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                     [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                     [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])


@pytest.mark.parametrize("n_rays", [None, 20, 400])
@pytest.mark.parametrize("family", ["poly", "wyvill"])
def test_isolated_point_is_a_ball(n_rays, family):
    layer = Layer([make_skeleton("p", "point", [0.1, -0.2, 0.3], make_kernel(family, e=E))])
    lv = LocalVolumes(layer) if n_rays is None else LocalVolumes(layer, n_rays=n_rays)
    v = lv.compute(layer)
    exact = 4 / 3 * math.pi * E**3
    assert v.shape == (1,)
    assert abs(v[0] / exact - 1) < ANALYTIC_TOL


@pytest.mark.parametrize("n_rays", [None, 30, 400])
@pytest.mark.parametrize("seed", [0, 1])
def test_isolated_uniform_segment_is_a_capsule(n_rays, seed):
    rng = np.random.default_rng(seed)
    k = make_kernel("poly", e=E, R=0.3)
    layer = Layer([make_skeleton("s", "segment", [[0, 0, 0], [0.4, 0.1, -0.05]], k)])
    layer.set_frames(rng.normal(size=(1, 3)), rotation(rng)[None])  # rays ride on the frame
    lv = LocalVolumes(layer) if n_rays is None else LocalVolumes(layer, n_rays=n_rays)
    L = math.sqrt(0.4**2 + 0.1**2 + 0.05**2)
    exact = math.pi * E**2 * L + 4 / 3 * math.pi * E**3
    assert abs(lv.compute(layer)[0] / exact - 1) < ANALYTIC_TOL


def test_isolated_triangle_is_the_steiner_volume():
    P = np.array([[0, 0, 0], [0.3, 0, 0], [0.1, 0.25, 0.05]])
    layer = Layer([make_skeleton("t", "triangle", P, make_kernel("poly", e=E, R=0.3))])
    A = 0.5 * np.linalg.norm(np.cross(P[1] - P[0], P[2] - P[0]))
    per = sum(np.linalg.norm(P[(i + 1) % 3] - P[i]) for i in range(3))
    exact = 2 * A * E + math.pi / 2 * per * E**2 + 4 / 3 * math.pi * E**3
    assert abs(LocalVolumes(layer).compute(layer)[0] / exact - 1) < ANALYTIC_TOL


@pytest.mark.parametrize("kind", ["tapered", "curve", "smooth-curve"])
def test_tapered_and_curved_skeletons_match_the_mesh(kind):
    k = make_kernel("poly", c=0.5, e=E, R=0.3)
    skel = {
        "tapered": make_skeleton("t", "segment", [[0, 0, 0], [0.4, 0.1, 0]], k, radii=[0.1, 0.05]),
        "curve": make_skeleton("c", "curve", [[0, 0, 0], [0.2, 0.1, 0], [0.4, 0.0, 0.05]], k,
                               radii=[0.1, 0.08, 0.06]),
        "smooth-curve": make_skeleton("sc", "curve", [[0, 0, 0], [0.2, 0.1, 0], [0.4, 0.0, 0.1],
                                                      [0.6, 0.05, 0.1]], k, smooth=True),
    }[kind]
    layer = Layer([skel])
    v = LocalVolumes(layer).compute(layer)[0]
    mv = mesh_volume(layer, n=160)
    print(f"{kind}: rays {v:.6g} mesh {mv:.6g} rel {v / mv - 1:+.4f}")
    assert abs(v / mv - 1) < MESH_TOL


@pytest.mark.parametrize("family", ["poly", "wyvill"])
def test_two_blending_points_sum_to_the_mesh_volume(family):
    worst = 0.0
    for d in [0.0, 0.05, 0.1, 0.15, 0.2, 0.25, 0.3, 0.4, 0.6]:
        layer = two_points(d, family)
        lv = LocalVolumes(layer)
        v = lv.compute(layer)
        mv = mesh_volume(layer)
        rel = v.sum() / mv - 1
        worst = max(worst, abs(rel))
        print(f"{family} d={d:.2f}: rays {v.sum():.6g} mesh {mv:.6g} rel {rel:+.4f}")
        assert abs(rel) < MESH_TOL
        if d > 0:  # symmetric territories
            assert abs(v[0] - v[1]) < 0.02 * v.sum()
    print(f"{family}: worst {worst:.4f}")


def test_part_volumes_and_non_blending_parts():
    from flesh.blending import build_graph

    k = make_kernel("poly", e=E, R=0.25)
    skels = [make_skeleton(n, "point", [x, 0, 0], k) for n, x in
             (("a", 0.0), ("b", 0.12), ("c", 0.2))]
    # c does not blend with a, b: its own part; an overlapping non-blending part does not
    # steal territory from the other part's rays
    g = build_graph(["a", "b", "c"], groups={"ab": ["a", "b"], "c": ["c"]})
    layer = Layer(skels, g)
    lv = LocalVolumes(layer)
    v = lv.compute(layer)
    pv = lv.part_volumes(layer, v)
    assert pv.shape == (2,)
    assert np.isclose(pv.sum(), v.sum())
    assert abs(v[2] / (4 / 3 * math.pi * E**3) - 1) < ANALYTIC_TOL


def test_rays_are_fixed_in_the_local_frame(rng):
    k = make_kernel("poly", e=E, R=0.3)
    layer = Layer([make_skeleton("s", "segment", [[0, 0, 0], [0.3, 0, 0]], k, frame=0),
                   make_skeleton("p", "point", [0.2, 0.12, 0], k, frame=0)])
    lv = LocalVolumes(layer)
    v0 = lv.compute(layer)
    layer.set_frames(rng.normal(size=(1, 3)), rotation(rng)[None])
    assert np.allclose(lv.compute(layer), v0, rtol=1e-6)


def run_separation(control, seconds=2.0, dt=1 / 60, d0=0.1, d1=0.5):
    layer = two_points(d0)
    lv = LocalVolumes(layer)
    ctrl = VolumeController(layer, alpha=1.5, beta=0.01) if control else None
    totals = []
    n = int(round(seconds / dt))
    for i in range(n + 1):
        place(layer, d0 + (d1 - d0) * i / n)
        v = lv.compute(layer)
        totals.append(v.sum())
        if ctrl is not None:
            ctrl.step(layer, v, dt)
    totals = np.array(totals)
    return totals / totals[0] - 1, layer


def test_volume_control_keeps_separating_blobs_constant():
    off, _ = run_separation(False)
    on, layer = run_separation(True)
    print(f"separation over 2 s: drift off {off.min():+.4f}..{off.max():+.4f}, "
          f"on {on.min():+.4f}..{on.max():+.4f}, final eps {layer.eps}")
    assert np.abs(off).max() > DRIFT_OFF
    assert np.abs(on).max() < DRIFT_ON
    assert np.all(np.abs(layer.eps) <= eps_limits(layer) + 1e-15)


def test_animated_target_is_followed():
    layer = Layer([make_skeleton("m", "point", [0, 0, 0], make_kernel("poly", e=E))])
    lv = LocalVolumes(layer)
    V0 = lv.compute(layer)
    ramp = lambda t: V0 * (1.0 + 0.3 * min(t, 1.0))  # +30% over 1 s, then held
    ctrl = VolumeController(layer, alpha=0.5, beta=0.005, targets=ramp)
    dt = 1 / 60
    errs = []
    for i in range(int(2.0 / dt)):
        t = i * dt
        v = lv.compute(layer)
        errs.append((t, v[0] / ctrl.targets()[0] - 1))
        ctrl.step(layer, v, dt)
    errs = np.array(errs)
    late_ramp = np.abs(errs[(errs[:, 0] > 0.5) & (errs[:, 0] <= 1.0), 1]).max()
    held = np.abs(errs[errs[:, 0] > 1.5, 1]).max()
    print(f"ramp +30%/s: tracking error during ramp {late_ramp:.4f}, after settling {held:.4f}")
    assert late_ramp < 0.03
    assert held < 0.01
    ctrl.set_targets(V0)  # fixed targets can replace the callable
    assert np.allclose(ctrl.targets(), V0)


@pytest.mark.parametrize("alpha,beta", [(-1.0, 0.0), (np.nan, 0.0), (1.0, np.inf),
                                        ([1.0, 2.0, 3.0], 0.0), ("a", 0.0)])
def test_bad_gains_raise(alpha, beta):
    layer = two_points(0.2)
    with pytest.raises(SpecError):
        VolumeController(layer, alpha, beta)


def test_bad_step_inputs_raise():
    layer = two_points(0.2)
    ctrl = VolumeController(layer, 0.5, 0.0)
    v = LocalVolumes(layer).compute(layer)
    for dt in (0.0, -1.0, math.nan):
        with pytest.raises(SpecError):
            ctrl.step(layer, v, dt)
    with pytest.raises(SpecError):
        ctrl.step(layer, v[:1], 0.01)
    with pytest.raises(SpecError):
        ctrl.set_targets([1.0, 2.0, 3.0])
    with pytest.raises(SpecError):
        LocalVolumes(layer, n_rays=2)


def _ball_deformation(layer, group, centre, radius):
    """A rigid ball pressed into the group (section 3.1): an obstacle deformation row."""
    from flesh.deform import DeformParams, deformation_row, make_table
    from flesh.layout import PartnerKind
    from flesh.obstacles import Obstacle, pack_obstacles

    centre = np.asarray(centre, float)
    pad = radius + 0.1
    row = deformation_row(group, PartnerKind.OBSTACLE, 0, DeformParams.from_fractions(layer.c),
                          np.zeros(3), centre - pad, centre + pad, layer.k[0])
    return make_table([row], layer.n_skeletons,
                      obstacles=pack_obstacles([Obstacle("sphere", [radius, 0, 0], pos=centre)]))


def test_deformed_volumes_equal_the_numpy_oracle():
    """With a contact deformation, the compiled march sees the deformed field (section 3):
    a ball pressed into one blob changes its volume, and every volume equals the NumPy oracle
    (bisection on the oracle's deformed field) to the bisection tolerance."""
    layer = two_points(0.2)
    lv = LocalVolumes(layer, warm=False)
    v0 = lv.compute(layer)
    layer.set_deformations(_ball_deformation(layer, 0, [-0.1, 0.0, 0.09], 0.03))
    v = lv.compute(layer)
    ref = march_volumes(lv, layer)
    assert np.abs(v - v0).max() > 1e-3 * v0.max()  # the deformation is seen
    assert np.allclose(v, ref, rtol=1e-5)


@pytest.mark.parametrize("seed", [0, 1])
def test_warm_start_matches_the_cold_march(seed):
    """Rays started from their previous length give the cold march's volumes (to the
    bisection tolerance) on a moving, blending chain, with far fewer field evaluations."""
    rng = np.random.default_rng(seed)
    k = make_kernel("poly", c=0.5, e=E, R=0.25)
    skels = [make_skeleton(f"s{i}", "segment" if i % 2 else "point",
                           [[0.12 * i, 0, 0], [0.12 * i, 0, 0.1]] if i % 2 else [0.12 * i, 0, 0],
                           k, frame=i) for i in range(6)]
    layer = Layer(skels)
    warm, cold = LocalVolumes(layer, n_rays=60), LocalVolumes(layer, n_rays=60, warm=False)
    base = layer.frame_pos.copy()
    for i in range(40):
        step = 0.004 if i < 30 else 0.03  # then jumps larger than a bracket
        base = base + rng.normal(scale=step, size=base.shape)
        layer.set_frames(base, np.tile(np.eye(3), (6, 1, 1)))
        vw, vc = warm.compute(layer), cold.compute(layer)
        assert np.allclose(vw, vc, rtol=1e-5, atol=0.0), i
    assert warm.stats[0] < 0.75 * cold.stats[0]  # random walk: ~0.6; smooth motion: ~0.25


def test_a_deformation_changes_only_the_volumes_its_box_reaches():
    """A ball pressed into blob b (x = +0.3): blob a's rays never reach the row's box and
    keep their volume bit for bit; b's changes and equals the NumPy oracle."""
    layer = two_points(0.6)  # apart: each blob isolated
    lv = LocalVolumes(layer, warm=False)
    v0 = lv.compute(layer)
    layer.set_deformations(_ball_deformation(layer, 0, [0.3, 0.0, 0.09], 0.03))
    v = lv.compute(layer)
    assert v[0] == v0[0]
    assert abs(v[1] - v0[1]) > 1e-3 * v0[1]
    assert np.allclose(v, march_volumes(lv, layer), rtol=1e-5)


def test_a_crowd_of_points_matches_the_numpy_oracle(rng):
    """A soft substance's crowd (section 6): two blending 3x3x3 blocks of points closer than
    their thickness, so a point's rays end on territory borders deep inside, its culling
    cells list dozens of primitives and rays cross cells. The compiled march (each ray's
    candidates gathered once, :func:`flesh.volume._ray_candidates`) gives the NumPy oracle's
    volumes at rest and, warm, after moves."""
    from flesh.blending import build_graph

    k = make_kernel("poly", e=E, R=0.25)
    ijk = np.array([(i, j, m) for i in range(3) for j in range(3) for m in range(3)], float)
    pts = np.concatenate([ijk * 0.08, ijk * 0.08 + [0.26, 0.0, 0.0]])
    names = [f"p{i}" for i in range(len(pts))]
    skels = [make_skeleton(n, "point", [0, 0, 0], k, frame=i) for i, n in enumerate(names)]
    g = build_graph(names, groups={"a": names[:27], "b": names[27:]}, blend=[("a", "b")])
    layer = Layer(skels, g)
    lv = LocalVolumes(layer, n_rays=24)
    for step in range(4):
        layer.set_frames(pts + rng.normal(scale=0.004, size=pts.shape) * (step > 0),
                         np.tile(np.eye(3), (len(pts), 1, 1)))
        v = lv.compute(layer)
        assert np.allclose(v, march_volumes(lv, layer), rtol=1e-5, atol=0.0), step
    assert np.diff(layer.arrays.cell_start).max() > 20  # crowded cells


def _block_of_points(dims, spacing, n_rays, n_kernels=1):
    """A block of point skeletons (one frame each, supports of 0.25 m; e = E, and with two
    kernels every other one 0.9 E) on a lattice of ``dims`` points ``spacing`` m apart:
    (points, layer, its LocalVolumes)."""
    ks = [make_kernel("poly", e=E * (1.0 - 0.1 * a), R=0.25) for a in range(n_kernels)]
    ijk = np.array(list(np.ndindex(*dims)), float)
    pts = ijk * spacing
    skels = [make_skeleton(f"p{i}", "point", [0, 0, 0], ks[i % n_kernels], frame=i)
             for i in range(len(pts))]
    layer = Layer(skels)
    return pts, layer, LocalVolumes(layer, n_rays=n_rays)


@pytest.mark.parametrize("n_kernels", [1, 2])
def test_a_dense_crowd_shares_lists_and_matches_the_numpy_oracle(rng, n_kernels):
    """A crowd dense enough that every point's list holds more than ``_SHARE_PT_CROWD``
    point candidates (a 4x4x4 block, 0.05 m apart, supports of 0.25 m): a list gathered for
    one ray reaches the ends of the next rays of its skeleton (:func:`flesh.volume._share`),
    which changes only how often the march gathers; with one kernel the point table holds
    no kernel columns (:func:`flesh.volume._point_values_one`, and the part's one group
    skips the per-candidate checks, :func:`flesh.volume._crowd_table`), with two it does.
    Moved and marched warm, the volumes equal the NumPy oracle's after every move."""
    from flesh.volume import _SHARE_PT_CROWD

    pts, layer, lv = _block_of_points((4, 4, 4), 0.05, 40, n_kernels)
    for step in range(4):
        layer.set_frames(pts + rng.normal(scale=0.003, size=pts.shape) * (step > 0),
                         np.tile(np.eye(3), (len(pts), 1, 1)))
        v = lv.compute(layer)
        assert np.allclose(v, march_volumes(lv, layer), rtol=1e-5, atol=0.0), step
    assert lv._work.cstate[4] == 1 and lv._work.cstate[0] >= _SHARE_PT_CROWD  # a crowd's list
    assert lv._work.cstate[7] == (n_kernels == 1)  # one kernel: no kernel columns
    assert lv._work.cstate[9] == (n_kernels == 1)  # and one group: _crowd_table


def test_a_chain_of_many_groups_matches_the_numpy_oracle(rng):
    """Seven groups of one segment each, blended only with their neighbours in the chain
    (a limb-like graph: a ray's point sees one to three of the seven group sums, the others
    exactly 0; :func:`flesh.volume._hood_max` sums the non-zero ones), bent at random and
    moved: the compiled march gives the NumPy oracle's volumes, warm and cold."""
    from flesh.blending import build_graph

    k = make_kernel("poly", e=E, R=0.25)
    names = [f"s{i}" for i in range(7)]
    skels = [make_skeleton(n, "segment", [[0, 0, 0], [0.15, 0, 0]], k, frame=i)
             for i, n in enumerate(names)]
    g = build_graph(names, groups={n: [n] for n in names},
                    blend=[(names[i], names[i + 1]) for i in range(6)])
    layer = Layer(skels, g)
    assert len(layer.parts) == 1 and len(layer.parts[0].groups) == 7
    warm, cold = LocalVolumes(layer, n_rays=30), LocalVolumes(layer, n_rays=30, warm=False)
    pos = np.array([[0.16 * i, 0.0, 0.0] for i in range(7)])
    for step in range(3):
        ang = rng.uniform(-0.4, 0.4, size=7) * (step > 0)
        mats = np.array([[[math.cos(a), -math.sin(a), 0], [math.sin(a), math.cos(a), 0],
                          [0, 0, 1]] for a in ang])
        layer.set_frames(pos + rng.normal(scale=0.01, size=pos.shape) * (step > 0), mats)
        ref = march_volumes(cold, layer)
        assert np.allclose(cold.compute(layer), ref, rtol=1e-5, atol=0.0), step
        assert np.allclose(warm.compute(layer), ref, rtol=1e-5, atol=0.0), step


def test_a_crowd_carried_across_grid_rebuilds_matches_the_numpy_oracle(rng):
    """The march reads each primitive's culling capsule from its own table
    (``MarchWork.caps``, remade when the layer rebuilds its culling grid): a crowd of points
    whose members move by more than the grid's margin, so that the grid is rebuilt between
    calls, gives the NumPy oracle's volumes after every move."""
    pts, layer, lv = _block_of_points((3, 3, 2), 0.09, 16)
    grids = []  # the grids' capsule arrays, one per rebuild
    for step in range(4):
        pts = pts + rng.normal(scale=0.03, size=pts.shape) * (step > 0)
        layer.set_frames(pts, np.tile(np.eye(3), (len(pts), 1, 1)))
        if not any(g is layer.arrays.sph for g in grids):
            grids.append(layer.arrays.sph)
        v = lv.compute(layer)
        assert np.allclose(v, march_volumes(lv, layer), rtol=1e-5, atol=0.0), step
    assert len(grids) >= 3  # rebuilt: the capsules were remade


def _kept_chain():
    """Six blending skeletons in a row (points and segments, three groups), 0.12 m apart."""
    from flesh.blending import build_graph

    k = make_kernel("poly", c=0.5, e=E, R=0.25)
    names = [f"s{i}" for i in range(6)]
    skels = [make_skeleton(n, "segment" if i % 2 else "point",
                           [[0.0, 0, 0], [0.0, 0, 0.1]] if i % 2 else [0.0, 0, 0], k, frame=i)
             for i, n in enumerate(names)]
    g = build_graph(names, groups={"a": names[:2], "b": names[2:4], "c": names[4:]},
                    blend=[("a", "b"), ("b", "c")])
    layer = Layer(skels, g)
    layer.set_frames(np.array([[0.12 * i, 0.0, 0.0] for i in range(6)]),
                     np.tile(np.eye(3), (6, 1, 1)))
    return layer


@pytest.mark.parametrize("warm", [False, True])
def test_kept_rays_equal_a_march_of_every_ray(warm):
    """A skeleton whose rays read nothing that changed keeps their lengths
    (``LocalVolumes(keep=True)``, :func:`flesh.volume._kept_skeletons`): against a
    ``keep=False`` march of every ray, the same volumes bit for bit (cold: the same
    evaluations give the same lengths) or within the bisection tolerance (warm), through
    a sequence that moves one end, rests, presses a ball in and moves it, changes one eps
    and spins a point about its own centre (its primitive unchanged, its rays turned)."""
    layer = _kept_chain()
    kept, every = LocalVolumes(layer, n_rays=40, warm=warm), \
        LocalVolumes(layer, n_rays=40, warm=warm, keep=False)
    pos, mat = layer.frame_pos.copy(), layer.frame_mat.copy()
    spin = np.array([[0.8, -0.6, 0.0], [0.6, 0.8, 0.0], [0.0, 0.0, 1.0]])

    def moved_end():
        pos[5] += [0.01, 0.004, 0.0]
        layer.set_frames(pos, mat)

    def spun():
        mat[0] = spin
        layer.set_frames(pos, mat)

    steps = [("first", lambda: None, 0), ("rest", lambda: None, 6), ("end moved", moved_end, 1),
             ("ball", lambda: layer.set_deformations(
                 _ball_deformation(layer, 0, [-0.05, 0.0, 0.0], 0.03)), 1),
             ("ball moved", lambda: layer.set_deformations(
                 _ball_deformation(layer, 0, [-0.05, 0.0, 0.01], 0.03)), 1),
             ("eps", lambda: layer.set_eps(layer.eps + np.array([0, 0, 0, 0, 0, 0.002])), 1),
             ("spin", spun, 1)]
    n_kept = []
    for name, change, least in steps:
        change()
        v, ref = kept.compute(layer), every.compute(layer)
        n_kept.append(kept.kept)
        assert kept.kept >= least, name
        if warm:
            assert np.allclose(v, ref, rtol=1e-5, atol=0.0), name
        else:
            assert np.array_equal(v, ref) and np.array_equal(kept.t, every.t), name
    assert n_kept[1] == 6 and max(n_kept[2:]) < 6  # at rest all kept; after a change, not all
    assert kept.stats[0] < every.stats[0]


def test_rays_at_rest_keep_their_lengths_in_two_evaluations():
    """A warm march of a scene that did not move (every ray marched, ``keep=False``) brackets
    each ray by under a tolerance around its last length: the lengths stay bit for bit the
    same from call to call (no jitter by the tolerance) at 2 evaluations a ray, and equal
    the cold march to the bisection tolerance."""
    layer = two_points(0.15)
    warm = LocalVolumes(layer, n_rays=60, keep=False)
    cold = LocalVolumes(layer, n_rays=60, warm=False)
    warm.compute(layer)
    warm.compute(layer)
    t = warm.t.copy()
    n0 = warm.stats[0]
    for _ in range(3):
        v = warm.compute(layer)
        assert np.array_equal(warm.t, t)
    assert warm.stats[0] - n0 == 3 * 2 * warm.rays.n
    assert np.allclose(v, cold.compute(layer), rtol=1e-5, atol=0.0)


def test_a_tie_plateau_is_refined_to_the_tolerance():
    """Two coincident points (their contributions tie everywhere: the territory's term is
    exactly 0 over the whole blob, an inside end Illinois cannot move from) and a third
    blending with them, eps growing: the warm march bisects on the plateau and closes every
    bracket, giving the cold march's volumes to the bisection tolerance in ~6 evaluations a
    ray (the Illinois steps stalled to the refinement cap: ~12 a ray, 2.4e-4 off)."""
    k = make_kernel("poly", c=0.5, e=E, R=0.25)
    layer = Layer([make_skeleton(n, "point", [0, 0, 0], k, frame=i) for i, n in enumerate("abc")])
    layer.set_frames(np.array([[0, 0, 0], [0, 0, 0], [0.15, 0, 0]]), np.tile(np.eye(3), (3, 1, 1)))
    warm = LocalVolumes(layer, n_rays=50, keep=False)
    cold = LocalVolumes(layer, n_rays=50, warm=False)
    warm.compute(layer)
    n0 = warm.stats[0]
    for i in range(5):
        layer.set_eps(np.array([1e-4, 1e-4, 0.0]) * (i + 1))
        assert np.allclose(warm.compute(layer), cold.compute(layer), rtol=1e-5, atol=0.0), i
    assert warm.stats[0] - n0 < 8 * 5 * warm.rays.n


@pytest.mark.parametrize("blended_first", [True, False])
def test_a_new_blending_graph_is_marched_cold(blended_first):
    """Section 6's separation and fusion change the blending graph: a separation opens a
    crossing nearer than a ray's last length (the peanut's waist becomes two balls' gap),
    which a warm bracket need not see. The call after a new graph marches every ray from
    its origin: the cold march's lengths bit for bit, then warm again."""
    from flesh.blending import build_graph

    layer = two_points(0.22)
    one = build_graph(["a", "b"])  # one group: the two balls blend into a peanut
    two = build_graph(["a", "b"], groups={"a": ["a"], "b": ["b"]})  # two balls
    layer.set_graph(one if blended_first else two)
    warm = LocalVolumes(layer, n_rays=60)
    for _ in range(3):
        warm.compute(layer)
    layer.set_graph(two if blended_first else one)
    cold = LocalVolumes(layer, n_rays=60, warm=False)
    v = warm.compute(layer)
    assert np.array_equal(v, cold.compute(layer)) and np.array_equal(warm.t, cold.t)
    assert np.abs(v - march_volumes(cold, layer)).max() <= 1e-5 * v.max()
    n0 = warm.stats[0]
    assert np.allclose(warm.compute(layer), v, rtol=1e-5, atol=0.0)
    assert warm.stats[0] - n0 <= 2 * warm.rays.n  # warm again: a bracket a ray

"""Soft substance (section 6): particle forces, separation, collision then fusion, volume."""

import numpy as np
import pytest
from oracles import substance_forces
from scipy.spatial import cKDTree

from flesh.blending import build_graph
from flesh.contact import ContactSolver, Material
from flesh.errors import SceneError
from flesh.field import Layer
from flesh.kernels import make_kernel
from flesh.layout import DEF_GROUP
from flesh.skeletons import make_skeleton
from flesh.spec import parse_spec
from flesh.substance import (
    Substance,
    SubstanceParams,
    connect_distance,
    neighbour_pairs,
    pair_forces,
)
from flesh.volume import LocalVolumes, VolumeController

S = 0.03  # particle spacing, m
E = 0.03  # thickness, m
VOLUME_TOL = 0.05  # the brief's bound on total volume drift with controllers on


def _grid(counts, centre):
    n = np.asarray(counts)
    ijk = np.stack(np.meshgrid(*(np.arange(k) for k in counts), indexing="ij"), -1)
    return (ijk.reshape(-1, 3) - (n - 1) / 2) * S + np.asarray(centre, float)


def _layer(pos, groups):
    kern = make_kernel("poly", c=0.5, e=E, R=2.5 * E)
    sk = [make_skeleton(f"p{i}", "point", [[0, 0, 0]], kern, frame=i, body=i + 1)
          for i in range(len(pos))]
    graph = build_graph([s.name for s in sk], {g: [f"p{i}" for i in ids]
                                               for g, ids in groups.items()})
    L = Layer(sk, graph, n_frames=len(pos))
    _move(L, pos)
    return L


def _move(L, pos):
    L.set_frames(np.asarray(pos, float), np.tile(np.eye(3), (len(pos), 1, 1)))


def _params(threshold=0.0):
    return SubstanceParams(groups=(), stiffness=100.0, rest=S, cutoff=1.35 * S, friction=0.2,
                           fusion_threshold=threshold)


# -- spec ----------------------------------------------------------------------------------
def test_spec_substance_section():
    s = parse_spec({"substance": {"groups": ["a"], "fusion_threshold": 2.0}})
    assert s.substance.groups == ("a",) and s.substance.fusion_threshold == 2.0
    assert parse_spec({}).substance is None
    with pytest.raises(SceneError, match=r"\[substance\]: unknown key"):
        parse_spec({"substance": {"treshold": 1.0}})
    with pytest.raises(SceneError, match="cutoff"):
        parse_spec({"substance": {"rest": 0.03, "cutoff": 0.02}})


# -- pair forces ---------------------------------------------------------------------------
@pytest.mark.parametrize("seed", [0, 1])
def test_pair_forces_sum_to_zero_and_change_sign(seed):
    rng = np.random.default_rng(seed)
    pos = rng.uniform(-0.05, 0.05, (40, 3))
    vel = rng.normal(size=(40, 3))
    i, j = np.triu_indices(40, 1)
    f = pair_forces(pos, vel, np.stack([i, j], 1), 100.0, S, 1.35 * S, 0.2)
    assert np.allclose(f.sum(axis=0), 0.0, atol=1e-12)
    two = np.array([[0.0, 0, 0], [1.0, 0, 0]])
    pr = np.array([[0, 1]])
    for r, sign in ((0.8 * S, -1), (1.2 * S, 1), (1.4 * S, 0)):
        f = pair_forces(two * r, np.zeros((2, 3)), pr, 100.0, S, 1.35 * S, 0.0)
        assert np.sign(f[0, 0]) == sign  # repulsion pushes particle 0 to -x


def _crowd(seed):
    """A jittered 6^3 lattice at the rest spacing in two parts, and a few particles far
    away (the pair search's cells then grow beyond the cutoff)."""
    rng = np.random.default_rng(seed)
    pos = _grid((6, 6, 6), (0, 0, 0)) + rng.normal(scale=0.2 * S, size=(216, 3))
    pos = np.concatenate([pos, rng.uniform(-3.0, 3.0, (5, 3))])
    part = (pos[:, 0] > 0.02).astype(np.int64)
    return pos, rng.normal(size=pos.shape), part


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_neighbour_pairs_are_the_kd_tree_pairs(seed):
    pos, _, part = _crowd(seed)
    rc = 1.35 * S
    got = neighbour_pairs(pos, part, rc)
    ref = cKDTree(pos).query_pairs(rc, output_type="ndarray")
    ref = ref[(part[ref[:, 0]] == part[ref[:, 1]])
              & (np.linalg.norm(pos[ref[:, 0]] - pos[ref[:, 1]], axis=1) < rc)]
    assert np.all(got[:, 0] < got[:, 1])
    assert len(got) > 500 and set(map(tuple, got)) == set(map(tuple, np.sort(ref, axis=1)))


@pytest.mark.parametrize("seed", [0, 1])
def test_substance_forces_equal_the_numpy_oracle(seed):
    """The compiled pair search and force loop against cKDTree + NumPy (section 6): the same
    forces up to the rounding of their sums' order."""
    pos, vel, part = _crowd(seed)
    k, r0, rc, mu = 100.0, S, 1.35 * S, 0.2
    f = pair_forces(pos, vel, neighbour_pairs(pos, part, rc), k, r0, rc, mu)
    ref = substance_forces(pos, vel, part, k, r0, rc, mu)
    assert np.abs(f).max() > 0.1
    assert np.allclose(f, ref, rtol=0.0, atol=1e-12 * np.abs(ref).max())


def test_connect_distance_is_where_two_particles_blend():
    L = _layer(np.array([[0.0, 0, 0], [1.0, 0, 0]]), {"g": [0, 1]})
    d = connect_distance(L.skeletons[0].kernel)
    for dist, inside in ((0.99 * d, True), (1.01 * d, False)):
        _move(L, [[0, 0, 0], [dist, 0, 0]])
        v, _ = L.field([[dist / 2, 0, 0]])
        assert (v[0] >= L.c) == inside



def test_two_particles_are_one_piece_exactly_while_their_midpoint_is_inside():
    """Two particles of one group: the surface {f >= c} is connected exactly while the
    field at their midpoint (its minimum on the segment joining them) reaches c, i.e. up to
    the connect distance d. Just past it (1.03 d: the midpoint's field is below c but well
    above c / 2) the substance must see two pieces, and split them."""
    L = _layer(np.array([[0.0, 0, 0], [1.0, 0, 0]]), {"g": [0, 1]})
    d = connect_distance(L.skeletons[0].kernel)
    for dist, pieces in ((0.97 * d, 1), (1.03 * d, 2)):
        _move(L, [[0, 0, 0], [dist, 0, 0]])
        v, _ = L.field([[dist / 2, 0, 0]])
        assert (v[0] >= L.c) == (pieces == 1) and v[0] > 0.75 * L.c
        sub = Substance(L, _params())
        assert len(sub.components(L, 0)) == pieces
        assert sub.separate(L) == pieces - 1 and sub.n_components(L) == pieces


@pytest.mark.parametrize(("seed", "gap", "pieces"), [(0, 2.0, 1), (0, 3.2, 1), (1, 3.2, 2),
                                                    (2, 3.3, 2)])
def test_pieces_from_the_pairs_own_fields_match_the_full_field_at_every_midpoint(
        seed, gap, pieces, monkeypatch):
    """A pair's own two contributions at its midpoint bound the group's sum there from below
    (kernels are >= 0), so a pair they put inside is linked without the full field. Oracle:
    the bound never exceeds the full sum, and the pieces (jittered lattices torn in two,
    random eps of both signs) equal those found with the full field at every midpoint; the
    full field is asked for fewer points than there are pairs."""
    import flesh.substance as substance_mod

    rng = np.random.default_rng(seed)
    pos = _grid((5, 3, 3), (0, 0, 0)) + rng.normal(0.0, 0.12 * S, (45, 3))
    pos[pos[:, 0] > 0.01, 0] += gap * S
    L = _layer(pos, {"dough": range(len(pos))})
    L.set_eps(rng.uniform(-0.3, 0.3, len(pos)) * E)
    sub = Substance(L, _params())
    pairs = np.triu_indices(len(pos), 1)
    pairs = np.ascontiguousarray(np.stack(pairs, 1), dtype=np.int64)
    ids = np.arange(len(pos), dtype=np.int64)
    own = np.empty(len(pairs))
    substance_mod._own_midpoint_fields(pairs, np.searchsorted(L.prim_skel, ids), ids, pos,
                                       L.prims, L.kern, L.eps, own)
    full, _, _ = L.group_sums(0.5 * (pos[pairs[:, 0]] + pos[pairs[:, 1]]), [0], deformed=False)
    assert np.all(own <= full[:, 0] + 1e-12) and np.any(own > 0.0)
    asked = []
    group_sums = Layer.group_sums

    def counting(self, points, *a, **k):
        asked.append(len(points))
        return group_sums(self, points, *a, **k)

    monkeypatch.setattr(Layer, "group_sums", counting)
    fast = sub.components(L, 0)
    n_pairs = len(sub_pairs := pairs[np.linalg.norm(pos[pairs[:, 0]] - pos[pairs[:, 1]], axis=1)
                                     < sub.d_conn])
    assert sum(asked) < n_pairs and len(sub_pairs)

    def nothing_own(pairs, rows, skels, pos, prims, kern, eps, out):
        out[:] = 0.0  # every pair through the full field: the algorithm without the bound

    monkeypatch.setattr(substance_mod, "_own_midpoint_fields", nothing_own)
    slow = sub.components(L, 0)
    assert len(fast) == pieces
    assert [c.tolist() for c in fast] == [c.tolist() for c in slow]


# -- separation and fusion -----------------------------------------------------------------
def _stretched_piece():
    pos = _grid((6, 2, 2), (0, 0, 0))
    L = _layer(pos, {"dough": range(len(pos))})
    return L, pos


def test_stretched_piece_splits_and_blending_lists_shrink():
    L, pos = _stretched_piece()
    sub = Substance(L, _params())
    assert sub.separate(L) == 0 and sub.n_components(L) == 1
    before = L.graph.blending_list(0)
    assert len(before) == len(pos)
    right = pos[:, 0] > 0
    far = pos.copy()
    far[right, 0] += 0.10  # pulled 10 cm apart: the neck breaks
    _move(L, far)
    assert sub.separate(L) == 1
    assert sub.n_components(L) == 2 and len(L.parts) == 2
    assert [e.kind for e in sub.events] == ["split"]
    assert len(L.graph.blending_list(0)) == int((~right).sum())
    assert set(L.graph.blending_list(int(np.nonzero(right)[0][0]))) == set(
        np.nonzero(right)[0].tolist())
    # particles of separate chunks do not attract each other any more: pushed back within
    # the cutoff, the forces are those of each chunk alone
    back = pos.copy()
    back[right, 0] += 0.01
    f = sub.forces(back, np.zeros_like(back), L)
    for side in (right, ~right):
        alone = pair_forces(back[side], np.zeros((side.sum(), 3)),
                            np.stack(np.triu_indices(int(side.sum()), 1), 1), sub.k, sub.r0,
                            sub.rc, sub.mu)
        assert np.allclose(f[side], alone, atol=1e-12)


@pytest.mark.parametrize("gap", [0.0, -0.004])
def test_chunks_pushed_back_collide_then_fuse_over_threshold(gap):
    L, pos = _stretched_piece()
    right = pos[:, 0] > 0
    far = pos.copy()
    far[right, 0] += 0.10
    _move(L, far)
    sub = Substance(L, _params(threshold=1e9))
    sub.separate(L)
    assert L.graph.n_groups == 2
    assert sub.fuse(L, []) == 0  # a step 10 cm apart: the tear is open, no contact
    # push the chunks back so that their surfaces overlap (surface of a row end ~ e beyond)
    back = pos.copy()
    back[right, 0] += 0.03 + gap
    _move(L, back)
    solver = ContactSolver([L], (), materials=[Material(2000.0)])
    patches = solver.step()
    pair = [p for p in patches if p.side2[0] == "layer"]
    assert len(pair) == 1 and not L.graph.adjacency[pair[0].side1[2], pair[0].side2[2]]
    force = float(np.linalg.norm(pair[0].force))
    assert force > 0
    # under the threshold: they keep colliding (two groups, two parts, no blending)
    assert sub.fuse(L, patches) == 0 and L.graph.n_groups == 2
    # over it: blending lists merge
    sub.threshold = 0.5 * force
    assert sub.fuse(L, patches) == 1
    assert L.graph.n_groups == 1 and len(L.parts) == 1
    assert len(L.graph.blending_list(0)) == len(pos)
    assert sub.events[-1].kind == "fuse" and sub.events[-1].force == pytest.approx(force)


def _volume_run(controlled: bool):
    """Stretch a piece until it splits, bring the chunks back and fuse them (threshold 0),
    stepping the volume controllers at 60 Hz; returns the total volumes and the events."""
    L, pos = _stretched_piece()
    sub = Substance(L, _params(threshold=0.0))
    vols = LocalVolumes(L, n_rays=60)
    V0 = vols.compute(L)
    ctrl = VolumeController(L, 0.2, 0.0, targets=V0.copy()) if controlled else None
    solver = ContactSolver([L], (), materials=[Material(2000.0)])
    right = pos[:, 0] > 0
    # out: 0 -> 10 cm in 0.5 s, hold 0.25 s, back to 1.8 cm (overlapping) in 0.5 s, hold 0.5 s
    sep = np.concatenate([np.linspace(0, 0.10, 30), np.full(15, 0.10),
                          np.linspace(0.10, 0.018, 30), np.full(30, 0.018)])
    totals = []
    for s in sep:
        p = pos.copy()
        p[right, 0] += s
        _move(L, p)
        sub.separate(L)
        sub.fuse(L, solver.step())
        solver.clear()
        V = vols.compute(L)
        totals.append(V.sum() / V0.sum())
        if ctrl is not None:
            ctrl.step(L, V, 1 / 60)
    return np.array(totals), [e.kind for e in sub.events]


def test_volume_through_split_and_fusion():
    on, ev_on = _volume_run(True)
    off, ev_off = _volume_run(False)
    assert ev_on == ["split", "fuse"] and ev_off == ["split", "fuse"]
    drift_on = float(np.max(np.abs(on - 1)))
    drift_off = float(np.max(np.abs(off - 1)))
    print(f"total volume drift: controllers on {drift_on:.3f}, off {drift_off:.3f}")
    assert drift_on < VOLUME_TOL
    assert drift_on < drift_off


# -- bundled scenes ------------------------------------------------------------------------
@pytest.mark.parametrize("name", ["fusion", "pliers"])
def test_substance_scene_runs_headless(name):
    from flesh.scene import load_scene
    from flesh.sim import Simulation

    sc = load_scene(name)
    assert sc.substance is not None
    sim = Simulation(sc)
    assert sim.substance is not None and len(sim.substance.bodies) >= 50
    for _ in range(2):
        r = sim.render_frame()
    assert np.all(np.isfinite(sim.data.qpos)) and r.part_volume.sum() > 0


LIFT_MIN = 0.05  # m: the held piece's lowest skin point above the floor (brief)
HOLD = (1.6, 2.5)  # s: the pliers hold the piece up (models/pliers.xml keys "lifted", "hold")


def _part_of(L, skeleton):
    return next(p for p in L.parts if skeleton in set(p.skeletons.tolist()))


def _skin_owners(sim, middle):
    """Skin vertices (V, 3) of the part holding skeleton middle (coarse marching cubes) and
    the nearest particle (skeleton index) of each."""
    from scipy.spatial import cKDTree

    from flesh.polygonize import skin_part

    L = sim.layer
    part = _part_of(L, middle)
    v = np.asarray(skin_part(L, part.index, 24).vertices, dtype=float)
    sk = part.skeletons
    pos = sim.data.xipos[[L.skeletons[i].body for i in sk]]
    return v, sk[cKDTree(pos).query(v)[1]]


def test_pliers_grab_a_piece_lift_it_split_then_fuse_at_contact():
    """Figure 9: the jaws squeeze the right blob and lift it by friction alone (teeth along
    its sides, none under it): its lowest skin point rises LIFT_MIN above the floor while
    held (the skin owned by the particles it carries away); pulled away in the air, the
    neck tears (the right blob's part no longer holds the left blob: parts split, blending
    lists shrink); brought back, it fuses at first contact (threshold 0) into one part with
    the left blob; the volume controllers keep the total volume within VOLUME_TOL of its
    start."""
    from flesh.scene import load_scene
    from flesh.sim import Simulation

    sc = load_scene("pliers")
    assert sc.substance.fusion_threshold == 0.0 and sc.volume.enabled
    sim = Simulation(sc, resolution=16)  # coarse skins: the test checks physics, not meshes
    sub, L = sim.substance, sim.layer
    n = len(sub.bodies)
    right = L.names.index("flesh_r1_1_0")  # a particle in the middle of the grabbed blob
    left = L.names.index("flesh_l1_1_0")  # one in the middle of the blob left on the floor
    floor = float(sim.data.geom_xpos[0, 2])
    V0 = float(sim.rest_part_volume.sum())
    t_split = t_fuse = None
    drift = 0.0
    held, piece = [], None
    for k in range(round(sc.duration * sim.fps)):
        n_ev = len(sub.events)
        r = sim.render_frame()
        drift = max(drift, abs(float(r.part_volume.sum()) / V0 - 1.0))
        together = _part_of(L, right).index == _part_of(L, left).index
        kinds = [ev.kind for ev in sub.events[n_ev:]]
        if "split" in kinds and t_split is None and not together:
            t_split = r.time
            assert max(len(L.graph.blending_list(int(s))) for s in sub.skeletons) < n
        if "fuse" in kinds and t_split is not None and t_fuse is None and together:
            t_fuse = r.time
            assert sub.events[-1].force > 0.0  # merged at first touch, under a contact force
        if HOLD[0] <= r.time <= HOLD[1] and k % 6 == 0:
            held.append(_skin_owners(sim, right))
        if t_split is not None and piece is None:
            piece = _part_of(L, right).skeletons.copy()  # what the pliers carried away
    assert np.all(np.isfinite(sim.data.qpos)) and sim.summary.stopped is None
    assert t_split is not None  # torn in the air
    # the piece's lowest skin point while held: vertices owned by its particles
    lift = [float(v[np.isin(near, piece), 2].min()) - floor for v, near in held]
    print(f"pliers: neck torn at {t_split} s, fused at {t_fuse} s, total volume drift "
          f"{drift:.3f}, events {[e.kind for e in sub.events]}; piece of {len(piece)} particles,"
          f" its lowest point above the floor while held {np.round(lift, 4).tolist()} m")
    assert len(lift) >= 5 and min(lift) >= LIFT_MIN
    assert t_fuse is not None and t_fuse > HOLD[1]
    assert _part_of(L, right).index == _part_of(L, left).index
    assert drift < VOLUME_TOL


def test_a_fusion_inside_the_step_drops_the_deformations_of_the_old_groups():
    """Regression: a fusion renumbers groups; contact deformations installed before it named
    the old numbers and made the next volume computation fail (volume control at the
    physics rate runs right after the fusion)."""
    from flesh.scene import load_scene
    from flesh.sim import Simulation

    sim = Simulation(load_scene("fusion"), resolution=16)
    last = sim.layer.graph.n_groups - 1
    while not np.any(sim.layer.deform.rows[:, DEF_GROUP] == last):  # a plate presses "right"
        sim.step()
        assert sim.data.time < 2.0
    sim._regraph(lambda: sim.layer.set_graph(sim.layer.graph.merge(0, last)))
    assert np.all(sim.layer.deform.rows[:, DEF_GROUP] < sim.layer.graph.n_groups)
    vol = sim.volumes.compute(sim.layer)  # raised IndexError before the fix
    assert vol.shape == (sim.layer.n_skeletons,) and vol.sum() > 0
    sim.step()  # the next contact step installs deformations for the new groups


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_components_match_scipy(seed):
    """``_components`` (the split test's union-find) labels random graphs as
    ``scipy.sparse.csgraph.connected_components`` does: the same count, the same labels
    (components numbered by their smallest node)."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    from flesh.substance import _components

    rng = np.random.default_rng(seed)
    for n, m in ((1, 0), (5, 0), (40, 25), (200, 150), (200, 400)):
        pairs = rng.integers(0, n, size=(m, 2)).astype(np.int64)
        lab = np.empty(n, dtype=np.int64)
        nc = _components(n, pairs, lab)
        A = coo_matrix((np.ones(m), (pairs[:, 0], pairs[:, 1])), shape=(n, n))
        nc_ref, lab_ref = connected_components(A, directed=False)
        assert nc == nc_ref
        assert np.array_equal(lab, lab_ref)

"""The coupled loop (section 2.3) on the bundled soft ball: rest, reaction, shape, energy."""

import numpy as np
import pytest

from flesh.record import Recorder, read_rrd
from flesh.scene import load_scene
from flesh.sim import Simulation

REST_FRAMES = 90  # 1.5 s at 60 fps: the ball lands at ~0.33 s and settles within ~0.3 s


@pytest.fixture(scope="module")
def dropped_ball(tmp_path_factory):
    """Run the ball scene once with a tracked skin and a recording; keep what tests need."""
    path = tmp_path_factory.mktemp("ball") / "ball.rrd"
    rec = Recorder(path)
    sim = Simulation(load_scene("ball"), recorder=rec, skin="tracked")
    reports, fz, first_contact = [], [], None
    for f in range(REST_FRAMES):
        r = sim.render_frame()
        reports.append(r)
        fz.append(sum(float(p.force[2]) for p in sim.patches))
        if first_contact is None and sim.patches:
            first_contact = f
    rec.close()
    return sim, reports, np.array(fz), first_contact, path


def test_ball_comes_to_rest_with_reaction_equal_to_weight(dropped_ball):
    sim, reports, fz, first, _ = dropped_ball
    assert first is not None, "the ball never touched the floor"
    mass = float(sim.model.body_mass.sum())
    g = abs(float(sim.model.opt.gravity[2]))
    assert reports[-1].kinetic < 1e-6 * mass * g * 0.1  # at rest
    assert fz[-1] == pytest.approx(mass * g, rel=0.02)
    print(f"rest reaction {fz[-1]:.4f} N vs m g {mass * g:.4f} N")


def test_mechanical_energy_never_rises_after_first_contact(dropped_ball):
    _, reports, _, first, _ = dropped_ball
    E = np.array([r.energy for r in reports[first:]])
    rise = np.max(np.diff(E) / np.abs(E[:-1]))
    print(f"largest frame-to-frame rise of mechanical energy after contact: {100 * rise:.3f} %")
    assert rise <= 0.01


def test_skin_is_flat_in_the_contact_with_a_bulge_around_it(dropped_ball):
    sim, *_ = dropped_ball
    skin = next(iter(sim.skins.values()))
    v = skin.vertices
    e = float(sim.layer.e[0])
    centre = sim.layer.prims[0, 1:4]
    # flat: inside the contact patch (the obstacle's surface samples), the skin lies on the
    # floor plane z = 0, neither above nor below it
    patch = sim.patches[0].points
    rho = np.linalg.norm(patch[:, :2] - centre[:2], axis=1).max()
    disc = (np.linalg.norm(v[:, :2] - centre[:2], axis=1) < 0.9 * rho) & (v[:, 2] < centre[2])
    assert disc.sum() > 10
    assert np.all(np.abs(v[disc, 2]) <= 0.01 * e)
    low = v[disc]
    # a bulge: around the contact, the skin lies outside the undeformed sphere of radius e
    r = np.linalg.norm(v - centre, axis=1)
    near = (v[:, 2] > 0.0) & (v[:, 2] < centre[2])
    bulge = (r[near] - e).max()
    print(f"flat disc of {len(low)} vertices; bulge {bulge * 1e3:.3f} mm")
    assert bulge > 1e-4 * e


def test_recording_holds_every_entity_for_every_frame(dropped_ball):
    sim, reports, *_, path = dropped_ball
    frames = set(range(len(reports)))
    got = read_rrd(path)
    # the floor is a static shape in the world body's frame (MjcfTree's path), logged once
    assert got["ball/visual_geometries/world/floor"] == set()
    need = ["world/skin/ball", "world/skeletons/points",
            "world/contacts/points", "world/contacts/forces", "plots/volume/total",
            "plots/volume/ball", "plots/force/max", "plots/energy/kinetic"]
    for entity in need:
        assert entity in got, f"{entity} missing from the recording"
        assert got[entity] >= frames, f"{entity}: frames missing {sorted(frames - got[entity])[:5]}"


def test_skin_quality_is_reported_recorded_and_warned_once(dropped_ball, caplog):
    """A one-part ball skin: no triangle across groups, its quality in every frame report,
    under plots/skin/ at every frame, and a bound passed is warned about once per kind."""
    import logging

    from flesh.skin_quality import MAX_STRETCH, SkinQuality

    sim, reports, _, _, path = dropped_ball
    assert all(r.skin.bridges == 0 and r.skin.max_stretch >= 1.0 for r in reports)
    assert all(np.isfinite(r.skin.max_midpoint) for r in reports)
    ent = read_rrd(path)
    for k in ("stretch", "midpoint", "centroid", "bridges"):
        assert ent[f"plots/skin/{k}"] == set(range(REST_FRAMES))
    assert sim.summary.skin_quality["max_stretch"] == max(r.skin.max_stretch for r in reports)
    sim._skin_warned.clear()
    with caplog.at_level(logging.WARNING, logger="flesh.sim"):
        bad = SkinQuality(MAX_STRETCH + 1.0, 0.0, 0.0, 2)
        sim._check_skin(bad)
        sim._check_skin(bad)
    msgs = [r.getMessage() for r in caplog.records]
    assert sum("stretched" in m for m in msgs) == 1 and sum("do not blend" in m for m in msgs) == 1
    assert sim.summary.skin_quality["bridges"] == 2


def test_tracked_skin_on_a_substance_falls_back_to_marching_cubes(caplog):
    """A soft substance separates and fuses (section 6): a fixed topology cannot follow it,
    so a request for a tracked skin is refused with a warning, not stretched over gaps."""
    import logging

    with caplog.at_level(logging.WARNING, logger="flesh.sim"):
        sim = Simulation(load_scene("pliers"), skin="tracked", resolution=16)
    assert sim.skin_kind == "marching_cubes" and not sim.skins
    assert any("marching cubes" in r.getMessage() for r in caplog.records)


def _count_trimeshes(monkeypatch) -> list:
    """A list that grows by one per ``trimesh.Trimesh`` built from now on."""
    import trimesh

    built = []
    init = trimesh.Trimesh.__init__

    def counting_init(self, *args, **kwargs):
        built.append(1)
        init(self, *args, **kwargs)

    monkeypatch.setattr(trimesh.Trimesh, "__init__", counting_init)
    return built


def _recorded_frames(tmp_path, monkeypatch, **kw):
    """Three recorded frames of the ball, none of which built a ``Trimesh``: (the
    simulation, the last frame's skins, ``meshes()`` at that pose, one ``Trimesh`` a part)."""
    rec = Recorder(tmp_path / "ball.rrd")
    sim = Simulation(load_scene("ball"), recorder=rec, **kw)
    built = _count_trimeshes(monkeypatch)
    for _ in range(3):
        sim.render_frame()
    assert built == []
    rec.close()
    frame = sim.last_meshes
    meshes = sim.meshes()  # the same pose: the skin is computed again on the same layer
    assert len(built) == len(frame) >= 1
    return sim, frame, meshes


def test_a_tracked_frame_builds_no_trimesh_and_meshes_gives_the_same_skin(tmp_path, monkeypatch):
    """A frame of a tracked skin, recorded, hands its arrays on without building a
    ``trimesh.Trimesh`` (~2 ms a frame for the character's skin); ``meshes()``, the public
    view, gives a ``Trimesh`` of the same vertices, faces and normals."""
    import trimesh

    sim, frame, meshes = _recorded_frames(tmp_path, monkeypatch, skin="tracked")
    for name, arrays in frame.items():
        assert isinstance(meshes[name], trimesh.Trimesh)
        np.testing.assert_allclose(meshes[name].vertices, arrays.vertices, atol=1e-12)
        np.testing.assert_array_equal(meshes[name].faces, arrays.faces)
        np.testing.assert_allclose(meshes[name].vertex_normals, arrays.vertex_normals,
                                   atol=1e-12)


def test_a_marching_cubes_frame_builds_no_trimesh_and_meshes_gives_the_same_skin(tmp_path,
                                                                                monkeypatch):
    """Marching-cubes frames, recorded, hand their arrays on too (no ``trimesh.Trimesh`` per
    part per frame, so the run needs no cycle collection); ``meshes()`` gives a ``Trimesh``
    equal to the frame's arrays and to :func:`flesh.polygonize.skin_part` at that pose."""
    import trimesh

    from flesh.polygonize import SkinArrays, skin_part

    sim, frame, meshes = _recorded_frames(tmp_path, monkeypatch, skin="marching_cubes",
                                          resolution=24)
    for p in sim.layer.parts:
        arrays, mesh = frame[p.name], meshes[p.name]
        assert isinstance(arrays, SkinArrays) and isinstance(mesh, trimesh.Trimesh)
        ref = skin_part(sim.layer, p.index, 24)
        assert len(ref.faces) > 0
        for m in (arrays, mesh):
            np.testing.assert_array_equal(m.vertices, ref.vertices)
            np.testing.assert_array_equal(m.faces, ref.faces)
            np.testing.assert_array_equal(m.vertex_normals, ref.vertex_normals)

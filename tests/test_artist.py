"""Artist meshes worn over the layer: the bundled character mesh and a block mesh pressed by
the ball. Oracles: the deformed field itself (every vertex on ``f = c``), the file's UVs (unchanged
through the recording and the USD stage), a mesh scaled off the layer (reported)."""

from __future__ import annotations

import logging

import mujoco
import numpy as np
import pytest
import trimesh

from flesh import sheets, skin_quality
from flesh.artist import ArtistSkin, load_artist_mesh
from flesh.polygonize import skin_part, surface_distance
from flesh.record import Recorder
from flesh.scene import bundled_scenes, load_scene
from flesh.sim import Simulation

pytest.importorskip("pxr")
from pxr import Usd, UsdGeom  # noqa: E402
from rerun.chunk import RrdReader  # noqa: E402

ON_SURFACE_REL = 1e-6  # distance |f - c| / |grad f| in thicknesses e: the projection's target
UV_TOL = 1e-7  # float32 storage of UVs in [0, 1.5]
FRAMES = 2
BODY = bundled_scenes()["character"].parent / "character_body.obj"


def _distances(layer, part, v):
    f, g = layer.field(v, part)
    return np.abs(f - layer.c) / np.linalg.norm(g, axis=1)


def _sheet_distances(layer, sk):
    """|f - c| / |grad f| of each vertex from its own sheet's deformed isosurface, m."""
    out = np.empty(len(sk.vertices))
    for k, drop in enumerate(sk.sheet_drop):
        sel = sk.sheet == k
        out[sel] = surface_distance(layer, sk.part, sk.vertices[sel], drop, sk.sheet_cut[k])
    return out


def _texcoords(path, entity):
    for chunk in RrdReader(path).stream():
        if chunk.entity_path == entity and chunk.is_static:
            b = chunk.to_record_batch()
            if "Mesh3D:vertex_texcoords" in b.schema.names:
                rows = [r for r in b.column("Mesh3D:vertex_texcoords").to_pylist() if r]
                fmt = [r for r in b.column("Mesh3D:albedo_texture_format").to_pylist() if r]
                return np.array(rows[0]), fmt
    return None, []


@pytest.fixture(scope="module")
def character(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("artist")
    mesh = load_artist_mesh(BODY)
    with Recorder(tmp / "c.rrd") as rec:
        sim = Simulation(load_scene("character"), mesh=BODY, recorder=rec, export_dir=tmp,
                         export_format="usd")
        dist = []
        for _ in range(FRAMES):
            sim.render_frame()
            sk = sim.skins["torso"]
            dist.append((sk.vertices.copy(), _sheet_distances(sim.layer, sk)))
        sim.close()
    return sim, mesh, dist, tmp


def test_bundled_mesh_has_uvs_a_texture_and_wears_the_character(character):
    sim, mesh, dist, _ = character
    sk = sim.skins["torso"]
    assert isinstance(sk, ArtistSkin) and sk.encloses
    assert mesh.uv is not None and mesh.texture is not None and len(mesh.uv) == len(mesh.vertices)
    assert np.array_equal(sk.faces, mesh.faces)  # the artist's topology, as loaded
    assert len(sk.sheet_drop) > 1  # bound per sheet: its hands and thighs are separate
    e = float(sim.layer.e.min())
    for v, d in dist:
        assert len(v) == len(mesh.vertices)
        assert d.max() <= ON_SURFACE_REL * e


def test_recording_and_usd_carry_the_uvs_unchanged(character):
    sim, mesh, dist, tmp = character
    st, fmt = _texcoords(tmp / "c.rrd", "/world/skin/torso")
    assert st is not None and fmt  # texcoords and the texture's format, logged once
    assert np.abs(st[:, 0] - mesh.uv[:, 0]).max() <= UV_TOL
    assert np.abs(st[:, 1] - (1.0 - mesh.uv[:, 1])).max() <= UV_TOL  # Rerun: origin top left
    stage = Usd.Stage.Open(str(tmp / "character.usdc"))
    prim = stage.GetPrimAtPath(stage.GetDefaultPrim().GetPath().AppendPath("skins/torso"))
    uv = np.asarray(UsdGeom.PrimvarsAPI(prim).GetPrimvar("st").Get())
    assert np.abs(uv - mesh.uv).max() <= UV_TOL
    # the texture, beside the stage, through a UsdPreviewSurface bound to the skin
    from pxr import UsdShade

    mat, _ = UsdShade.MaterialBindingAPI(prim).ComputeBoundMaterial()
    tex = UsdShade.Shader(stage.GetPrimAtPath(mat.GetPath().AppendChild("texture")))
    png = tmp / tex.GetInput("file").Get().path
    from PIL import Image

    assert np.array_equal(np.asarray(Image.open(png).convert("RGBA")), mesh.texture)
    pts = UsdGeom.Mesh(prim).GetPointsAttr()
    for k, (v, _) in enumerate(dist):
        assert np.abs(np.asarray(pts.Get(k)) - v).max() <= 1e-6


def test_a_mesh_that_does_not_enclose_the_layer_is_reported_in_one_line(character, tmp_path,
                                                                      caplog):
    sim, mesh, *_ = character
    c = mesh.vertices.mean(axis=0)
    big = trimesh.Trimesh(c + 1.5 * (mesh.vertices - c), mesh.faces, process=False)
    big.export(tmp_path / "big.ply")
    with caplog.at_level(logging.WARNING, logger="flesh.artist"):
        sk = ArtistSkin(sim.layer, 0, load_artist_mesh(tmp_path / "big.ply"))
    assert not sk.encloses
    (rec,) = [r for r in caplog.records if r.name == "flesh.artist"]
    assert "does not wear" in rec.getMessage() and "\n" not in rec.getMessage()


BALL_START = -0.15  # m below the ball's rest height: pressing into the block from frame 0


def test_block_mesh_follows_the_contact_surface_and_bulge(tmp_path):
    """An artist mesh of the block (made from its rest surface, planar UVs) stays on the
    deformed isosurface while the ball dents it."""
    scene = load_scene("block")
    sim0 = Simulation(scene, skin="marching_cubes", resolution=24)
    m = skin_part(sim0.layer, 0, 24)
    trimesh.smoothing.filter_taubin(m, iterations=5)
    uv = (m.vertices[:, :2] - m.vertices[:, :2].min(0)) / np.ptp(m.vertices[:, :2], axis=0)
    trimesh.Trimesh(m.vertices, m.faces, process=False,
                    visual=trimesh.visual.TextureVisuals(uv=uv)).export(tmp_path / "b.obj")
    sim = Simulation(scene, mesh=tmp_path / "b.obj")
    sim.data.qpos[0] = BALL_START
    mujoco.mj_forward(sim.model, sim.data)
    rest = sim.skins["block"].vertices.copy()
    for _ in range(FRAMES):
        sim.render_frame()
    sk = sim.skins["block"]
    assert sim.patches  # in contact
    moved = np.linalg.norm(sk.vertices - rest, axis=1)
    assert moved.max() > 0.2 * float(sim.layer.e.min())  # dented, not rigid
    assert _distances(sim.layer, 0, sk.vertices).max() <= ON_SURFACE_REL * float(
        sim.layer.e.min())
    assert np.allclose(sk.artist.uv, uv, atol=UV_TOL)


SHORT_FPS = 30.0  # a short default run of the bundled mesh: 1 s at 30 frames/s
SHORT_FRAMES = 30


class _Records(logging.Handler):
    def __init__(self):
        super().__init__(logging.WARNING)
        self.messages: list[str] = []

    def emit(self, record):
        self.messages.append(record.getMessage())


@pytest.fixture(scope="module")
def short_run():
    """The character wearing the bundled mesh for 1 s: per frame the skin quality (every
    frame, not only when the engine measures it) and the largest sheet distance; the
    engine's warnings."""
    handler = _Records()
    engine_log = logging.getLogger("flesh.engine")
    engine_log.addHandler(handler)
    try:
        sim = Simulation(load_scene("character"), mesh=BODY, fps=SHORT_FPS)
        sk = sim.skins["torso"]
        E, rest = sk.rest_edges()
        frames = []
        for _ in range(SHORT_FRAMES):
            sim.render_frame()
            q = skin_quality.measure(sim.layer, sk.part, sk.vertices, sk.faces, sk.skeleton,
                                     E, rest, sk.sheet, sk.sheet_drop, sk.sheet_cut)
            frames.append((q, float(_sheet_distances(sim.layer, sk).max())))
    finally:
        engine_log.removeHandler(handler)
    return sim, frames, handler.messages


def test_bundled_mesh_joins_no_groups_that_do_not_blend(short_run):
    """Bound per sheet, no triangle of the bundled mesh rides two groups that do not blend
    (at rest and at every frame); bound by plain territories (the part's whole field, as
    before the sheets) the same triangles would join the hands to the thighs."""
    sim, frames, _ = short_run
    sk, layer = sim.skins["torso"], sim.layer
    assert all(q.bridges == 0 for q, _ in frames)
    plain = layer.territories(load_artist_mesh(BODY).vertices, sk.part)
    joined = sheets.bridge_faces(sk.faces, layer.skel_group[plain], layer.graph.adjacency)
    assert joined.sum() > 0  # the oracle can fail: the mesh does need its sheets
    e = float(layer.e.min())
    assert max(d for _, d in frames) <= ON_SURFACE_REL * e


def test_bundled_mesh_warns_no_stretch_or_bridge_over_a_short_run(short_run):
    _, frames, warnings = short_run
    assert max(q.max_stretch for q, _ in frames) <= skin_quality.MAX_STRETCH
    assert not [w for w in warnings if "stretched" in w or "do not blend" in w], warnings


@pytest.mark.xfail(strict=True, reason="edge midpoints 6.4 % of the thickness off at rest "
                   "(11 % before the shoulders' sheet was cut, flesh.sheets.cut_neighbourhoods), "
                   "across the seams where two sheets meet: the mesh was made on the uncut "
                   "sheets (flesh's own tracked skin: 1.8 %)")
def test_bundled_mesh_midpoints_within_the_bound(short_run):
    _, frames, warnings = short_run
    assert max(q.max_midpoint for q, _ in frames) <= skin_quality.MAX_MIDPOINT_DEVIATION
    assert not warnings

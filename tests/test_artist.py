"""Artist meshes worn over the layer: the bundled character mesh and a block mesh pressed by
the ball. Oracles: the deformed field itself (every vertex on ``f = c``), the file's UVs (unchanged
through the recording and the USD stage), a mesh scaled off the layer (reported)."""

from __future__ import annotations

import logging

import mujoco
import numpy as np
import pytest
import trimesh

from flesh.artist import ArtistSkin, load_artist_mesh
from flesh.polygonize import skin_part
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
            dist.append((sk.vertices.copy(), _distances(sim.layer, sk.part, sk.vertices)))
        sim.close()
    return sim, mesh, dist, tmp


def test_bundled_mesh_has_uvs_a_texture_and_wears_the_character(character):
    sim, mesh, dist, _ = character
    sk = sim.skins["torso"]
    assert isinstance(sk, ArtistSkin) and sk.encloses
    assert mesh.uv is not None and mesh.texture is not None and len(mesh.uv) == len(mesh.vertices)
    assert np.array_equal(sk.faces, mesh.faces)  # the artist's topology, as loaded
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

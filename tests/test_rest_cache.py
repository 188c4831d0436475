"""The rest-mesh cache (flesh.rest_cache): a tracked skin built from it is the one a fresh
build gives, bit for bit; anything the build reads changes the key; a damaged entry or a
cache that cannot be written never fails a run. Oracle: the uncached build itself."""

from __future__ import annotations

import logging
from pathlib import Path

import numpy as np
import pytest
from test_skin_quality import _hand_on_hip

from flesh import rest_cache
from flesh.polygonize import TrackedSkin

RES = 48


def _skin(monkeypatch, where):
    monkeypatch.setenv(rest_cache.CACHE_ENV, str(where))
    return TrackedSkin(_hand_on_hip(), 0, resolution=RES)


def _same(a: TrackedSkin, b: TrackedSkin):
    for k in ("vertices", "normals", "faces", "skeleton", "sheet", "sheet_drop", "sheet_cut",
              "local", "normal_local"):
        assert np.array_equal(getattr(a, k), getattr(b, k)), k
    assert a.open_edges == b.open_edges
    assert np.array_equal(a.rest_edges()[1], b.rest_edges()[1])


def test_a_cached_rest_mesh_is_the_fresh_build(monkeypatch, tmp_path):
    fresh = _skin(monkeypatch, "")  # the cache disabled
    assert len(np.unique(fresh.sheet)) > 1  # the hand on the hip: separate sheets
    first = _skin(monkeypatch, tmp_path)
    files = list(tmp_path.glob("*.npz"))
    assert len(files) == 1
    calls = []
    monkeypatch.setattr("flesh.polygonize._rest_mesh",
                        lambda *a: calls.append(a) or pytest.fail("rebuilt on a hit"))
    second = _skin(monkeypatch, tmp_path)
    assert not calls
    _same(fresh, first)
    _same(fresh, second)


def test_what_the_build_reads_is_in_the_key():
    layer = _hand_on_hip()
    k0 = rest_cache.rest_key(layer, 0, RES, 0.015)
    assert rest_cache.rest_key(_hand_on_hip(), 0, RES, 0.015) == k0  # the same scene again
    assert rest_cache.rest_key(layer, 0, RES + 1, 0.015) != k0
    assert rest_cache.rest_key(layer, 0, RES, 0.01) != k0
    eps = np.zeros(layer.n_skeletons)
    eps[1] = 1e-4
    layer.set_eps(eps)  # a skeleton grown by 0.1 mm
    assert rest_cache.rest_key(layer, 0, RES, 0.015) != k0
    layer.set_eps(np.zeros(layer.n_skeletons))
    assert rest_cache.rest_key(layer, 0, RES, 0.015) == k0
    pos, mat = layer.frame_pos.copy(), layer.frame_mat.copy()
    pos[1, 2] += 1e-3  # the arm 1 mm higher
    layer.set_frames(pos, mat)
    assert rest_cache.rest_key(layer, 0, RES, 0.015) != k0


def test_a_damaged_entry_is_rebuilt_and_replaced(monkeypatch, tmp_path, caplog):
    fresh = _skin(monkeypatch, "")
    _skin(monkeypatch, tmp_path)
    (path,) = tmp_path.glob("*.npz")
    path.write_bytes(path.read_bytes()[: path.stat().st_size // 3])  # truncated
    with caplog.at_level(logging.WARNING, logger="flesh.rest_cache"):
        again = _skin(monkeypatch, tmp_path)
    assert "unreadable" in caplog.text
    _same(fresh, again)
    _same(fresh, _skin(monkeypatch, tmp_path))  # the replaced entry loads


def test_an_unwritable_cache_leaves_the_run_uncached(monkeypatch, tmp_path):
    blocked = tmp_path / "file"
    blocked.write_text("not a directory")
    fresh = _skin(monkeypatch, "")
    _same(fresh, _skin(monkeypatch, blocked / "sub"))  # mkdir fails under a file
    assert blocked.read_text() == "not a directory"


def test_plain_meshes_round_trip_and_old_entries_go(monkeypatch, tmp_path):
    monkeypatch.setenv(rest_cache.CACHE_ENV, str(tmp_path))
    monkeypatch.setattr(rest_cache, "KEEP", 2)
    layer = _hand_on_hip()
    rng = np.random.default_rng(0)
    meshes = []
    for res in (10, 11, 12):  # three keys
        mesh = (rng.normal(size=(5, 3)), rng.integers(0, 5, size=(4, 3)))
        got = rest_cache.cached_rest_mesh(layer, 0, res, 0.0, lambda m=mesh: m)
        meshes.append(mesh)
        assert got is mesh
    assert len(list(tmp_path.glob("*.npz"))) == 2
    v, f = rest_cache.cached_rest_mesh(layer, 0, 12, 0.0, lambda: pytest.fail("a miss"))
    assert np.array_equal(v, meshes[2][0]) and np.array_equal(f, meshes[2][1])


def test_the_cache_lives_beside_the_package_or_in_the_users_cache(monkeypatch, tmp_path):
    monkeypatch.delenv(rest_cache.CACHE_ENV, raising=False)
    assert rest_cache.cache_dir() == rest_cache._PACKAGE / "__pycache__" / "rest_meshes"
    monkeypatch.setattr(rest_cache.os, "access", lambda *a: False)  # a read-only install
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    assert rest_cache.cache_dir() == tmp_path / "flesh" / "rest_meshes"
    monkeypatch.setenv(rest_cache.CACHE_ENV, "~/meshes")
    assert rest_cache.cache_dir() == Path.home() / "meshes"
    monkeypatch.setenv(rest_cache.CACHE_ENV, "")
    assert rest_cache.cache_dir() is None


def test_a_deformed_layer_is_built_without_the_cache(monkeypatch, tmp_path):
    """Contact deformations name obstacles and other layers the key does not hold: with one
    installed the mesh is built afresh (the deformed build, not a cached undeformed one) and
    nothing is stored."""
    from test_polygonize import _rigid_partner_deformation

    monkeypatch.setenv(rest_cache.CACHE_ENV, str(tmp_path))
    layer = _hand_on_hip()
    layer.set_deformations(_rigid_partner_deformation(layer, 0, [0.0, 0.0, 0.3], 0.08))
    built = []
    mesh = (np.zeros((3, 3)), np.zeros((1, 3), dtype=np.int64))
    assert rest_cache.cached_rest_mesh(layer, 0, RES, 0.015,
                                       lambda: built.append(1) or mesh) is mesh
    assert built and not list(tmp_path.glob("*.npz"))

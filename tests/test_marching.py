"""The compiled Lewiner marching cubes against scikit-image's, vertex and face for face."""

from __future__ import annotations

import numpy as np
import pytest
from skimage.measure import marching_cubes

from flesh import marching


def _skimage(vol, mask):
    try:
        v, f, _, _ = marching_cubes(vol, 0.0, mask=mask, gradient_direction="ascent")
    except (RuntimeError, ValueError):  # no surface
        return np.zeros((0, 3), np.float32), np.zeros((0, 3), np.int32)
    return v, f


def _compiled(vol, mask):
    # the cells skimage visits: mask at their max corner, in C order (np.argwhere's)
    m = np.ones(vol.shape, dtype=bool) if mask is None else mask
    cells = np.argwhere(m[1:, 1:, 1:]).astype(np.int64)
    W = marching.work(vol.shape[2], vol.shape[1], len(cells))
    W.verts.fill(np.nan)  # poisoned: a vertex the kernel forgot to write fails
    W.faces.fill(-7)
    nv, nf = marching.lewiner(vol, cells, marching.tables(), W)
    return W.verts[:nv], W.faces[:3 * nf].reshape(nf, 3)


def _volume(rng, kind, shape):
    if kind == "uniform":  # every case, the ambiguous ones often
        vol = rng.uniform(-1.0, 1.0, shape)
    elif kind == "levels":  # exact zeros and ties: the face tests' tolerance band
        vol = rng.choice([-1.0, -0.5, 0.0, 0.5, 1.0], shape)
    elif kind == "signs":  # |A C - B D| = 0 or 2 on every face
        vol = rng.choice([-1.0, 1.0], shape)
    else:  # 60 decades: the interpolation's weights and the tests' products
        vol = rng.normal(size=shape) * 10.0 ** rng.integers(-30, 30, shape)
    return vol.astype(np.float32)


@pytest.mark.parametrize("kind", ["uniform", "levels", "signs", "scales"])
@pytest.mark.parametrize("masked", [False, True])
def test_lewiner_is_scikit_images_bit_for_bit(kind, masked):
    rng = np.random.default_rng(7)
    for shape in [(2, 2, 2), (3, 5, 4), (9, 7, 11), (16, 16, 16)]:
        vol = _volume(rng, kind, shape)
        mask = rng.random(shape) < 0.7 if masked else None
        v0, f0 = _skimage(vol, mask)
        v1, f1 = _compiled(vol, mask)
        assert v1.shape == v0.shape and f1.shape == f0.shape, (kind, shape)
        assert np.array_equal(v1.view(np.uint32), v0.view(np.uint32)), (kind, shape)
        assert np.array_equal(f1, f0), (kind, shape)


def test_lewiner_on_a_sphere_visits_only_the_listed_cells():
    n = 24
    g = np.mgrid[0:n, 0:n, 0:n].astype(np.float64)
    vol = (0.35 * n - np.sqrt(((g - 0.5 * (n - 1)) ** 2).sum(axis=0))).astype(np.float32)
    full_v, full_f = _skimage(vol, None)
    # the cells whose corners change sign, marked at their max corner, the others NaN:
    # the narrow band's list reads nothing else
    inside = vol > 0
    mixed = np.zeros((n - 1,) * 3, dtype=bool)
    for a in (0, 1):
        for b in (0, 1):
            for c in (0, 1):
                s = inside[a:n - 1 + a, b:n - 1 + b, c:n - 1 + c]
                mixed |= s != inside[:-1, :-1, :-1]
    mask = np.zeros(vol.shape, dtype=bool)
    mask[1:, 1:, 1:] = mixed
    corners = np.zeros(vol.shape, dtype=bool)
    for a in (0, 1):
        for b in (0, 1):
            for c in (0, 1):
                corners[a:n - 1 + a, b:n - 1 + b, c:n - 1 + c] |= mixed
    v, f = _compiled(np.where(corners, vol, np.float32(np.nan)), mask)
    assert len(f) > 0
    assert np.array_equal(v, full_v) and np.array_equal(f, full_f)

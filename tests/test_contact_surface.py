"""The contact surface's triangles (section 3.1, step 3): the narrow phase marches its masked
cells with flesh's compiled Lewiner (:func:`flesh.marching.lewiner`; its step-by-step form
is tests/oracles.py's :func:`march_surface`) and applies the public wrapper's flips and
spacing itself (:func:`flesh.contact._tri_kernel`); the centroids and areas must be those
of ``skimage.measure.marching_cubes`` bit for bit (tests/oracles.py), on masked grids like
the narrow phase's (f1 - f2 read only near the surface, float32), and "no surface" must
agree."""

from __future__ import annotations

import numpy as np
import pytest
from oracles import march_surface, surface_triangles

from flesh.contact import _tri_kernel


def _grid(rng, shape):
    """A smooth float32 field with a few blobs crossing 0, and a mask of the cells near
    the blobs' surfaces (as the narrow phase masks f1 >= c - margin)."""
    ijk = np.stack(np.meshgrid(*[np.linspace(0.0, 1.0, n) for n in shape], indexing="ij"), -1)
    f = np.full(shape, -0.6)
    for _ in range(rng.integers(1, 4)):
        c, r = rng.uniform(0.2, 0.8, 3), rng.uniform(0.15, 0.4)
        f += np.exp(-np.sum((ijk - c) ** 2, axis=-1) / r ** 2)
    mask = np.abs(f) < rng.uniform(0.1, 0.5)
    return f.astype(np.float32), mask


@pytest.mark.parametrize("seed", range(6))
def test_direct_lewiner_triangles_equal_scikit_images_marching_cubes(seed):
    rng = np.random.default_rng(seed)
    shape = tuple(int(n) for n in rng.integers(3, 14, 3))
    vol, mask = _grid(rng, shape)
    spacing = tuple(float(s) for s in rng.uniform(1e-3, 2e-2, 3))
    tlo = rng.normal(size=3)
    want = surface_triangles(vol, mask, spacing, tlo)
    verts, faces = march_surface(vol, mask)
    K = len(faces) // 3
    if want is None or K == 0:
        assert want is None and K == 0
        return
    x, areas = np.full((K, 3), np.inf), np.full(K, np.inf)  # poisoned: every row is written
    _tri_kernel(verts, faces, spacing, tlo, x, areas)
    assert np.array_equal(x, want[0]) and np.array_equal(areas, want[1])

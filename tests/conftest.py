"""Shared fixtures: seeded generators and small layers built from public constructors."""

import os

os.environ.setdefault("NUMBA_NUM_THREADS", "1")
os.environ.setdefault("MUJOCO_GL", "egl")

import numpy as np  # noqa: E402
import pytest  # noqa: E402


@pytest.fixture
def rng(request):
    seed = getattr(request, "param", 0)
    return np.random.default_rng(seed)

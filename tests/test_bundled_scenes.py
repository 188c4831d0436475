"""Every bundled scene loads, runs a few frames headless and is listed by `flesh scenes`."""

import subprocess
import sys

import numpy as np
import pytest

from flesh.scene import bundled_scenes, load_scene
from flesh.sim import Simulation

SCENES = sorted(bundled_scenes())


def test_there_are_scenes_for_every_application():
    for name in ("character", "lips", "fusion", "pliers", "block", "block_right", "ball", "grip"):
        assert name in SCENES


@pytest.mark.parametrize("name", SCENES)
def test_bundled_scene_runs_a_few_frames(name, monkeypatch):
    """... and no production path falls back to NumPy for the field while frames run: the
    package's NumPy evaluations of kernels and skeleton distances (``kernels.evaluate``,
    which ``Kernel.value`` and ``derivative`` use, and ``skeletons.skeleton_distance``) are
    never called; every field value comes from the compiled kernels (``Layer.field`` is the
    batched compiled one, :mod:`flesh.field_batch`)."""
    import flesh.kernels
    import flesh.polygonize
    import flesh.skeletons

    sim = Simulation(load_scene(name), resolution=16)
    calls = []
    # the skins import no NumPy kernel evaluation at all (their slope caps come from the
    # coefficients), so only the defining modules need watching
    assert not hasattr(flesh.polygonize, "evaluate")
    for mod, fn in ((flesh.kernels, "evaluate"), (flesh.skeletons, "skeleton_distance")):
        orig = getattr(mod, fn)
        monkeypatch.setattr(mod, fn, lambda *a, _o=orig, _m=fn, **k:
                            calls.append(_m) or _o(*a, **k))
    for _ in range(3):
        report = sim.render_frame()
    assert calls == []
    assert sim.summary.stopped is None and sim.summary.warnings == 0
    assert np.all(np.isfinite(report.part_volume)) and np.all(report.part_volume > 0)
    assert sim.data.time > 0


def test_flesh_scenes_lists_them_all():
    out = subprocess.run([sys.executable, "-m", "flesh.cli", "scenes"], capture_output=True,
                         text=True, check=True).stdout
    listed = {line.split()[0] for line in out.splitlines() if line.strip()}
    assert listed == set(SCENES)

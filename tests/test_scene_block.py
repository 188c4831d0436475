"""Figure 3: a rigid sphere falling into a deformable block. The bulge around the dent is
symmetric for the vertical drop and higher and shorter in front of the sphere when it comes
from the right (section 3.3, [contact] anisotropy = true)."""

import numpy as np
import pytest

from flesh.scene import load_scene  # noqa: E402
from flesh.sim import Simulation  # noqa: E402

STEPS_AFTER_TOUCH = 2  # measure while the sphere is still moving in (anisotropy needs speed)
SYMMETRY_TOL = 0.1  # relative difference of the two bump heights for the vertical drop


def surface_z(layer, xs, deformed, zlo=0.0, zhi=0.3, n_bisect=30):
    """Height of the block's top surface above each x (y = 0), m."""
    zs = np.linspace(zhi, zlo, 61)
    P = np.stack(np.broadcast_arrays(xs[:, None], 0.0, zs[None, :]), -1).reshape(-1, 3)
    f, _ = layer.field(P, deformed=deformed)
    k = np.argmax(f.reshape(len(xs), -1) >= layer.c, axis=1)
    hi, lo = zs[np.maximum(k - 1, 0)], zs[k]
    for _ in range(n_bisect):
        mid = 0.5 * (lo + hi)
        fm, _ = layer.field(np.stack([xs, np.zeros_like(xs), mid], 1), deformed=deformed)
        ins = fm >= layer.c
        lo, hi = np.where(ins, mid, lo), np.where(ins, hi, mid)
    return 0.5 * (lo + hi)


def bump(name):
    """(front, behind) (height m, extent m) of the bulge along x; front = -x side."""
    sim = Simulation(load_scene(name))
    touched = None
    for s in range(400):
        patches = sim.step()
        if patches and touched is None:
            touched = s
        if touched is not None and s >= touched + STEPS_AFTER_TOUCH:
            break
    assert touched is not None, f"{name}: the sphere never touched the block"
    p = patches[0]
    xc = float(np.average(p.points[:, 0], weights=p.areas))
    half = float(np.max(np.abs(p.points[:, 0] - xc)))
    xs = np.linspace(-0.2, 0.2, 801)
    b = surface_z(sim.layer, xs, True) - surface_z(sim.layer, xs, False)
    out = []
    for sel in (xs < xc - half, xs > xc + half):
        bb, xx = b[sel], xs[sel]
        out.append((float(bb.max()), float(np.ptp(xx[bb > 0.1 * bb.max()]))))
    return out


def test_vertical_drop_bump_is_symmetric():
    (hf, ef), (hb, eb) = bump("block")
    print(f"block: left {hf * 1e3:.2f} mm over {ef * 1e3:.1f} mm, right {hb * 1e3:.2f} mm "
          f"over {eb * 1e3:.1f} mm")
    assert hf > 0 and hb > 0
    assert abs(hf - hb) < SYMMETRY_TOL * max(hf, hb)
    assert abs(ef - eb) <= 0.002


def test_from_the_right_bump_is_higher_and_shorter_in_front():
    (hf, ef), (hb, eb) = bump("block_right")
    print(f"block_right: front {hf * 1e3:.2f} mm over {ef * 1e3:.1f} mm, behind "
          f"{hb * 1e3:.2f} mm over {eb * 1e3:.1f} mm")
    assert hf > 1.1 * hb
    assert ef < eb


@pytest.mark.parametrize("name", ["block", "block_right"])
def test_block_scene_runs_headless(name):
    sim = Simulation(load_scene(name))
    for _ in range(2):
        sim.render_frame()
    assert np.all(np.isfinite(sim.data.qpos))

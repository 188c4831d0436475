"""Skin benchmarks: narrow-band vs full-grid marching cubes, and the tracked skin per frame.

``bench_skins()`` returns rows ``{"name", "flesh_ms", "baseline_ms", "speedup", "target",
"ok", ...}`` for ``scripts/bench.py``. Single-threaded (``NUMBA_NUM_THREADS=1``), medians.
Run alone: ``python scripts/bench_skin.py``.
"""

from __future__ import annotations

import os

os.environ.setdefault("NUMBA_NUM_THREADS", "1")

import time  # noqa: E402

import numpy as np  # noqa: E402

from flesh.field import Layer  # noqa: E402
from flesh.kernels import make_kernel  # noqa: E402
from flesh.polygonize import TrackedSkin, full_grid_skin, skin_part  # noqa: E402
from flesh.skeletons import make_skeleton  # noqa: E402

# frame: (name, parent, joint offset in the parent frame (m), rotation axis in the parent)
FRAMES = (
    ("torso", -1, (0.0, 0.0, 1.0), (0, 0, 1)),
    ("head", 0, (0.0, 0.0, 0.5), (0, 1, 0)),
    ("l_upperarm", 0, (0.0, 0.2, 0.42), (1, 0, 0)),
    ("l_forearm", 2, (0.0, 0.0, -0.3), (0, 1, 0)),
    ("r_upperarm", 0, (0.0, -0.2, 0.42), (1, 0, 0)),
    ("r_forearm", 4, (0.0, 0.0, -0.3), (0, 1, 0)),
    ("l_thigh", 0, (0.0, 0.1, -0.05), (0, 1, 0)),
    ("l_shin", 6, (0.0, 0.0, -0.42), (0, 1, 0)),
    ("r_thigh", 0, (0.0, -0.1, -0.05), (0, 1, 0)),
    ("r_shin", 8, (0.0, 0.0, -0.42), (0, 1, 0)),
)


def make_character() -> Layer:
    """A 20-skeleton character, one blending group (the compiled paths apply), ~1.8 m tall.

    Torso of points and segments, tapered segment limbs with hand and foot blobs, a head.
    """
    def kern(e):
        return make_kernel(e=e, R=1.8 * e)

    sk = []

    def add(name, kind, pts, frame, radii=None, e=None):
        e = e if e is not None else (max(radii) if radii is not None else 0.1)
        sk.append(make_skeleton(name, kind, pts, kern(e), radii=radii, frame=frame))

    add("pelvis", "point", [0, 0, 0.02], 0, e=0.13)
    add("belly", "point", [0.02, 0, 0.17], 0, e=0.12)
    add("chest", "point", [0.01, 0, 0.32], 0, e=0.14)
    add("hips", "segment", [[0, 0.08, 0], [0, -0.08, 0]], 0, radii=[0.1, 0.1])
    add("shoulders", "segment", [[0, 0.14, 0.4], [0, -0.14, 0.4]], 0, radii=[0.07, 0.07])
    add("spine", "segment", [[-0.03, 0, 0.05], [-0.03, 0, 0.38]], 0, radii=[0.09, 0.1])
    add("neck", "segment", [[0, 0, 0.4], [0, 0, 0.5]], 0, radii=[0.05, 0.045])
    add("head", "point", [0, 0, 0.12], 1, e=0.11)
    for side, up, fo, th, sh in (("l", 2, 3, 6, 7), ("r", 4, 5, 8, 9)):
        add(f"{side}_upperarm", "segment", [[0, 0, 0], [0, 0, -0.3]], up, radii=[0.055, 0.045])
        add(f"{side}_forearm", "segment", [[0, 0, 0], [0, 0, -0.27]], fo, radii=[0.043, 0.033])
        add(f"{side}_hand", "point", [0, 0, -0.33], fo, e=0.045)
        add(f"{side}_thigh", "segment", [[0, 0, 0], [0, 0, -0.42]], th, radii=[0.085, 0.06])
        add(f"{side}_shin", "segment", [[0, 0, 0], [0, 0, -0.4]], sh, radii=[0.055, 0.04])
        add(f"{side}_foot", "segment", [[0, 0, -0.42], [0.12, 0, -0.45]], sh, radii=[0.04, 0.035])
    assert len(sk) == 20, len(sk)
    return Layer(sk, n_frames=len(FRAMES))


def _rot(axis, angle):
    a = np.asarray(axis, float) / np.linalg.norm(axis)
    K = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
    return np.eye(3) + np.sin(angle) * K + (1 - np.cos(angle)) * K @ K


def pose(t: float, amplitude: float = 0.3):
    """Forward kinematics of FRAMES at time t (s): (F, 3) positions, (F, 3, 3) rotations."""
    F = len(FRAMES)
    pos = np.zeros((F, 3))
    mat = np.zeros((F, 3, 3))
    for i, (_, parent, off, axis) in enumerate(FRAMES):
        ang = amplitude * np.sin(2.0 * t + 0.7 * i) if i else 0.1 * np.sin(t)
        R = _rot(axis, ang)
        if parent < 0:
            pos[i] = np.asarray(off) + [0.05 * np.sin(t), 0.0, 0.0]
            mat[i] = R
        else:
            pos[i] = pos[parent] + mat[parent] @ np.asarray(off)
            mat[i] = mat[parent] @ R
    return pos, mat


def _median_ms(fn, reps):
    fn()
    ts = []
    for _ in range(reps):
        t0 = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t0)
    return 1e3 * float(np.median(ts))


def bench_skins(resolution: int = 128, track_vertices: int = 20000,
                frames: int = 60, reps: int = 15) -> list[dict]:
    """Run the two skin benchmarks.

    Args:
        resolution: marching-cubes cells across the character's largest extent.
        track_vertices: approximate vertex count of the tracked skin.
        frames: frames of the tracked-skin run (a small pose change each; run twice).
        reps: repeats of each marching-cubes run.

    Returns:
        Rows with times in ms (medians); ``speedup = baseline_ms / flesh_ms``.
    """
    import numba

    numba.set_num_threads(1)
    layer = make_character()
    layer.set_frames(*pose(0.0))
    rows = []

    stats: dict = {}
    nb_mesh = skin_part(layer, 0, resolution, stats=stats)
    full = full_grid_skin(layer, 0, resolution)
    # interleaved, many repeats: the machine is shared, so both see the same load
    t_nb_s, t_full_s = [], []
    for _ in range(reps):
        t0 = time.perf_counter()
        skin_part(layer, 0, resolution)
        t1 = time.perf_counter()
        full_grid_skin(layer, 0, resolution)
        t_nb_s.append(t1 - t0)
        t_full_s.append(time.perf_counter() - t1)
    t_nb = 1e3 * float(np.median(t_nb_s))
    t_full = 1e3 * float(np.median(t_full_s))
    rows.append({
        "name": f"skin: narrow-band MC, 20-skeleton character, {resolution}^3 effective",
        "flesh_ms": t_nb, "baseline_ms": t_full, "speedup": t_full / t_nb,
        "target": "speedup >= 3 (vs full-grid skimage MC, field sampling included)",
        "ok": t_full / t_nb >= 3.0,
        "vertices": len(nb_mesh.vertices),
        "same_mesh": bool(np.array_equal(nb_mesh.vertices, full.vertices)
                          and np.array_equal(nb_mesh.faces, full.faces)),  # bit for bit
        "active_blocks": f"{stats['active_blocks']}/{stats['blocks']}",
        "watertight": bool(nb_mesh.is_watertight),
    })

    # tracked skin: pick the MC resolution that gives about track_vertices vertices
    res = max(16, int(round(resolution * np.sqrt(track_vertices / len(nb_mesh.vertices)))))
    t_mc = _median_ms(lambda: skin_part(layer, 0, res), 3)
    dt = 1.0 / 60.0
    poses = [pose(dt * (i + 1)) for i in range(2 * frames)]  # continuous motion
    for warm in (False, True):
        layer.set_frames(*pose(0.0))
        ts = TrackedSkin(layer, 0, resolution=res, warm_start=warm)
        t_up, t_frames, res_max, evals, carried = [], [], 0.0, [], []
        for i in range(2 * frames):
            t0 = time.perf_counter()
            layer.set_frames(*poses[i])
            t1 = time.perf_counter()
            ts.update(layer)
            t2 = time.perf_counter()
            t_frames.append(t1 - t0)
            t_up.append(t2 - t1)
            res_max = max(res_max, ts.residual)
            evals.append(ts.evaluations)
            carried.append(float(np.mean(ts.carried)))
        t_track = 1e3 * float(np.median(t_up[1:]))
        rows.append({
            "name": f"skin: tracked skin update ({'warm start' if warm else 'from rest'}), "
                    f"{len(ts.vertices)} vertices, 20 skeletons",
            "flesh_ms": t_track, "baseline_ms": t_mc, "speedup": t_mc / t_track,
            "target": "<= 2 ms per frame (median, one core); baseline: narrow-band MC "
                      "per frame",
            "ok": t_track <= 2.0,
            "set_frames_ms": 1e3 * float(np.median(t_frames[1:])),
            "max_residual_m": res_max,
            "evaluations_per_vertex": float(np.mean(evals)),
            "carried_fraction": float(np.mean(carried)),  # moved rigidly: not projected
            "mc_resolution": res,
        })
    rows.append(_tracked_in_contact(layer, res, pose(0.0), nb_mesh, frames))
    return rows


def _tracked_in_contact(layer, res, rest, mesh, frames):
    """The tracked skin's update while a rigid ball (an obstacle deformation, section 3) is
    pressed into the character: the deformed field is evaluated in the same kernel."""
    from flesh.deform import DeformParams, deformation_row, make_table
    from flesh.layout import PartnerKind
    from flesh.obstacles import Obstacle, pack_obstacles

    layer.set_frames(*rest)
    ts = TrackedSkin(layer, 0, resolution=res)
    i = int(np.argmax(mesh.vertices[:, 0]))  # a point of the skin, pressed along its normal
    r = 0.05
    centre = mesh.vertices[i] + 0.6 * r * mesh.vertex_normals[i]
    pad = r + 2.0 * float(np.max(layer.e))
    row = deformation_row(0, PartnerKind.OBSTACLE, 0, DeformParams.from_fractions(layer.c),
                          np.zeros(3), centre - pad, centre + pad, float(np.mean(layer.k)))
    layer.set_deformations(make_table([row], layer.n_skeletons, obstacles=pack_obstacles(
        [Obstacle("sphere", [r, 0, 0], pos=centre)])))
    ts.carry_rigid = False  # every vertex projected: what a moving character pays
    t_projected = _median_ms(lambda: ts.update(layer), frames)
    ts.carry_rigid = True  # the still character's regions outside the ball are carried
    t = _median_ms(lambda: ts.update(layer), 2 * frames)
    layer.clear_deformations()
    return {"name": f"skin: tracked skin update in contact, {len(ts.vertices)} vertices, "
                    "20 skeletons, a ball pressed in",
            "flesh_ms": t, "baseline_ms": None, "target": "<= 2 ms per frame", "ok": t <= 2.0,
            "max_residual_m": ts.residual, "evaluations_per_vertex": ts.evaluations,
            "carried_fraction": float(np.mean(ts.carried)), "projected_ms": t_projected}


if __name__ == "__main__":
    for row in bench_skins():
        print(row)

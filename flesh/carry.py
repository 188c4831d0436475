"""How a tracked skin's vertex rides several frames: dual-quaternion blending.

A vertex at a junction (an elbow, a shoulder) is carried by the frames of the skeletons that
blend there, weighted by their rest field contributions (section 4.1's territories softened).
Blending the carried *positions* (linear blend skinning) pulls such vertices towards the
joint as it bends (the outside of a bent elbow collapses, its inner crease folds), and the
projection onto the isosurface then spreads them unevenly. Blending the frames' rigid motions
as unit dual quaternions (Kavan et al., "Skinning with dual quaternions", I3D 2007) keeps
every carried vertex at its rest distance from a rotating joint: on the character's elbow
bent 1.85 rad, the worst edge stretch went from 4.6x to 3.2x.

Must not import mujoco, rerun, skimage or trimesh.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from flesh.layout import INLINED


def _qmul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton products of (..., 4) quaternions (w, x, y, z)."""
    aw, ax, ay, az = np.moveaxis(a, -1, 0)
    bw, bx, by, bz = np.moveaxis(b, -1, 0)
    return np.stack([aw * bw - ax * bx - ay * by - az * bz, aw * bx + ax * bw + ay * bz - az * by,
                     aw * by - ax * bz + ay * bw + az * bx, aw * bz + ax * by - ay * bx + az * bw],
                    axis=-1)


def _mat_to_quat(R: np.ndarray) -> np.ndarray:
    """Unit quaternions (F, 4) (w, x, y, z) of rotation matrices (F, 3, 3), w >= 0.

    Shepperd's method: from the largest of ``1 + tr``, ``1 + 2 R_ii - tr`` (4w^2, 4x^2,
    4y^2, 4z^2, the largest at least 1), so the square root is never of a small number. NumPy, not
    ``scipy.spatial.transform``: importing that costs a run's start about a second (it loads
    all of ``scipy.spatial``); tests/test_carry.py checks it against SciPy.
    """
    R = np.asarray(R, dtype=float).reshape(-1, 3, 3)
    tr = R[:, 0, 0] + R[:, 1, 1] + R[:, 2, 2]
    cand = np.stack([tr, R[:, 0, 0], R[:, 1, 1], R[:, 2, 2]], axis=1)
    k = np.argmax(cand, axis=1)
    q = np.empty((len(R), 4))
    w = k == 0
    s = 2.0 * np.sqrt(np.maximum(1.0 + tr[w], 0.0))  # 4w
    q[w] = np.stack([0.25 * s, (R[w, 2, 1] - R[w, 1, 2]) / s, (R[w, 0, 2] - R[w, 2, 0]) / s,
                     (R[w, 1, 0] - R[w, 0, 1]) / s], axis=1)
    for i in (1, 2, 3):
        m = k == i
        a, b, c = i - 1, i % 3, (i + 1) % 3  # the axis and the two after it
        s = 2.0 * np.sqrt(np.maximum(1.0 + 2.0 * R[m, a, a] - tr[m], 0.0))  # 4 q_a
        qi = np.empty((int(m.sum()), 4))
        qi[:, 0] = (R[m, c, b] - R[m, b, c]) / s
        qi[:, 1 + a] = 0.25 * s
        qi[:, 1 + b] = (R[m, b, a] + R[m, a, b]) / s
        qi[:, 1 + c] = (R[m, c, a] + R[m, a, c]) / s
        q[m] = qi
    q *= np.where(q[:, :1] < 0.0, -1.0, 1.0)
    return q / np.linalg.norm(q, axis=1, keepdims=True)


def frame_motions(pos0, mat0, pos, mat) -> tuple[np.ndarray, np.ndarray]:
    """The rigid motion of each frame from its rest pose, as a unit dual quaternion.

    Args:
        pos0, mat0: (F, 3) rest positions, m, and (F, 3, 3) rest rotations of the frames.
        pos, mat: the same now.

    Returns:
        ((F, 4) real parts, (F, 4) dual parts), (w, x, y, z), of ``x -> R x + t`` with
        ``R = mat mat0^T`` and ``t = pos - R pos0``.
    """
    R = np.einsum("fij,fkj->fik", mat, mat0)
    t = pos - np.einsum("fij,fj->fi", R, pos0)
    q = _mat_to_quat(R)
    d = 0.5 * _qmul(np.concatenate([np.zeros((len(t), 1)), t], axis=1), q)
    return q, d


@nb.njit(cache=True, **INLINED, error_model="numpy")
def _dq_rigid(rw, rx, ry, rz, dw, dx, dy, dz):
    """The rigid motion (r00, r01, r02, r10, r11, r12, r20, r21, r22, tx, ty, tz) that a
    summed dual quaternion encodes, once normalised by its real part's norm."""
    ln = math.sqrt(rw * rw + rx * rx + ry * ry + rz * rz)
    rw, rx, ry, rz = rw / ln, rx / ln, ry / ln, rz / ln
    dw, dx, dy, dz = dw / ln, dx / ln, dy / ln, dz / ln
    # t = 2 (qd conj(qr)), vector part
    tx = 2.0 * (-dw * rx + dx * rw - dy * rz + dz * ry)
    ty = 2.0 * (-dw * ry + dx * rz + dy * rw - dz * rx)
    tz = 2.0 * (-dw * rz - dx * ry + dy * rx + dz * rw)
    xx, yy, zz, ww = rx * rx, ry * ry, rz * rz, rw * rw
    r00, r11, r22 = xx - yy - zz + ww, -xx + yy - zz + ww, -xx - yy + zz + ww
    r01, r10 = 2.0 * (rx * ry - rz * rw), 2.0 * (rx * ry + rz * rw)
    r02, r20 = 2.0 * (rx * rz + ry * rw), 2.0 * (rx * rz - ry * rw)
    r12, r21 = 2.0 * (ry * rz - rx * rw), 2.0 * (ry * rz + rx * rw)
    return r00, r01, r02, r10, r11, r12, r20, r21, r22, tx, ty, tz


@nb.njit(cache=True, error_model="numpy")
def blend_into(real, dual, frames, weights, x0, n0, idx, out_x, out_n):
    """Carry rest points and normals by their frames' motions blended as dual quaternions.

    Per point: the frames' unit dual quaternions, sign-aligned with the first frame's
    (one hemisphere), summed with the weights and normalised by the real part's norm; the
    point moves by the rigid motion that sum encodes (``x = R x0 + t``, ``n = R n0``,
    normalised). A point on one frame alone (weight 1, the others 0: most of a skin) takes
    that frame's motion, made once per frame by the same arithmetic.

    Args:
        real, dual: (F, 4) the frames' motions (:func:`frame_motions`), (w, x, y, z).
        frames: (V, K) int64 frames of each point; weights: (V, K), rows summing to 1.
        x0: (V, 3) rest world points, m; n0: (V, 3) their rest unit normals.
        idx: (m,) int64 points to carry.
        out_x, out_n: (m, 3) carried points (m) and unit normals.
    """
    rigid = np.empty((real.shape[0], 12))  # each frame's own motion
    for f in range(real.shape[0]):
        m = _dq_rigid(0.0 + real[f, 0], 0.0 + real[f, 1], 0.0 + real[f, 2], 0.0 + real[f, 3],
                      0.0 + dual[f, 0], 0.0 + dual[f, 1], 0.0 + dual[f, 2], 0.0 + dual[f, 3])
        for a in range(12):
            rigid[f, a] = m[a]
    K = frames.shape[1]
    for i in range(idx.shape[0]):
        v = idx[i]
        f0 = frames[v, 0]
        alone = weights[v, 0] == 1.0
        for k in range(1, K):
            alone = alone and weights[v, k] == 0.0
        if alone:
            M = rigid[f0]
            r00, r01, r02, r10, r11, r12 = M[0], M[1], M[2], M[3], M[4], M[5]
            r20, r21, r22, tx, ty, tz = M[6], M[7], M[8], M[9], M[10], M[11]
        else:
            rw = rx = ry = rz = dw = dx = dy = dz = 0.0
            for k in range(K):
                w = weights[v, k]
                if w == 0.0:  # adds exact zeros (most points ride one or two frames)
                    continue
                f = frames[v, k]
                if (real[f, 0] * real[f0, 0] + real[f, 1] * real[f0, 1]
                        + real[f, 2] * real[f0, 2] + real[f, 3] * real[f0, 3]) < 0.0:
                    w = -w
                rw += w * real[f, 0]
                rx += w * real[f, 1]
                ry += w * real[f, 2]
                rz += w * real[f, 3]
                dw += w * dual[f, 0]
                dx += w * dual[f, 1]
                dy += w * dual[f, 2]
                dz += w * dual[f, 3]
            r00, r01, r02, r10, r11, r12, r20, r21, r22, tx, ty, tz = _dq_rigid(
                rw, rx, ry, rz, dw, dx, dy, dz)
        px, py, pz = x0[v, 0], x0[v, 1], x0[v, 2]
        out_x[i, 0] = r00 * px + r01 * py + r02 * pz + tx
        out_x[i, 1] = r10 * px + r11 * py + r12 * pz + ty
        out_x[i, 2] = r20 * px + r21 * py + r22 * pz + tz
        px, py, pz = n0[v, 0], n0[v, 1], n0[v, 2]
        nx = r00 * px + r01 * py + r02 * pz
        ny = r10 * px + r11 * py + r12 * pz
        nz = r20 * px + r21 * py + r22 * pz
        nn = max(math.sqrt(nx * nx + ny * ny + nz * nz), 1e-300)
        out_n[i, 0], out_n[i, 1], out_n[i, 2] = nx / nn, ny / nn, nz / nn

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


def frame_motions(pos0, mat0, pos, mat) -> tuple[np.ndarray, np.ndarray]:
    """The rigid motion of each frame from its rest pose, as a unit dual quaternion.

    Args:
        pos0, mat0: (F, 3) rest positions, m, and (F, 3, 3) rest rotations of the frames.
        pos, mat: the same now.

    Returns:
        ((F, 4) real parts, (F, 4) dual parts), (w, x, y, z), of ``x -> R x + t`` with
        ``R = mat mat0^T`` and ``t = pos - R pos0``; the real part from R by
        :func:`_mat_to_quat`.
    """
    real, dual = np.empty((len(pos), 4)), np.empty((len(pos), 4))
    _frame_motions_into(np.ascontiguousarray(pos0, dtype=float),
                        np.ascontiguousarray(mat0, dtype=float).reshape(-1, 3, 3),
                        np.ascontiguousarray(pos, dtype=float),
                        np.ascontiguousarray(mat, dtype=float).reshape(-1, 3, 3), real, dual)
    return real, dual


def _mat_to_quat(R: np.ndarray) -> np.ndarray:
    """Unit quaternions (F, 4) (w, x, y, z) of rotation matrices (F, 3, 3), w >= 0
    (:func:`_quat_of`; tests/test_carry.py checks them against SciPy)."""
    R = np.ascontiguousarray(R, dtype=float).reshape(-1, 3, 3)
    q = np.empty((len(R), 4))
    _quats_into(R, q)
    return q


@nb.njit(cache=True, _nrt=False, error_model="numpy")
def _quats_into(R, q):
    for f in range(R.shape[0]):
        q[f, 0], q[f, 1], q[f, 2], q[f, 3] = _quat_of(R[f, 0, 0], R[f, 0, 1], R[f, 0, 2],
                                                      R[f, 1, 0], R[f, 1, 1], R[f, 1, 2],
                                                      R[f, 2, 0], R[f, 2, 1], R[f, 2, 2])


@nb.njit(cache=True, _nrt=False, error_model="numpy")
def _frame_motions_into(pos0, mat0, pos, mat, real, dual):
    """:func:`frame_motions` into ``real``, ``dual`` (F, 4) in one compiled pass (in NumPy,
    tests/oracles.py, it cost ~0.3 ms a frame in small array calls)."""
    for f in range(pos.shape[0]):
        r00, r01, r02 = _row_times(mat[f, 0], mat0[f])
        r10, r11, r12 = _row_times(mat[f, 1], mat0[f])
        r20, r21, r22 = _row_times(mat[f, 2], mat0[f])
        px, py, pz = pos0[f, 0], pos0[f, 1], pos0[f, 2]
        tx = pos[f, 0] - (r00 * px + r01 * py + r02 * pz)
        ty = pos[f, 1] - (r10 * px + r11 * py + r12 * pz)
        tz = pos[f, 2] - (r20 * px + r21 * py + r22 * pz)
        qw, qx, qy, qz = _quat_of(r00, r01, r02, r10, r11, r12, r20, r21, r22)
        real[f, 0], real[f, 1], real[f, 2], real[f, 3] = qw, qx, qy, qz
        # 0.5 (0, t) q: the Hamilton product with a zero real part
        dual[f, 0] = 0.5 * (0.0 * qw - tx * qx - ty * qy - tz * qz)
        dual[f, 1] = 0.5 * (0.0 * qx + tx * qw + ty * qz - tz * qy)
        dual[f, 2] = 0.5 * (0.0 * qy - tx * qz + ty * qw + tz * qx)
        dual[f, 3] = 0.5 * (0.0 * qz + tx * qy - ty * qx + tz * qw)


@nb.njit(cache=True, **INLINED, error_model="numpy")
def _row_times(m, M0):
    """Row ``m`` (3,) of a rotation times ``M0^T`` (3, 3): a row of ``mat mat0^T``."""
    return (m[0] * M0[0, 0] + m[1] * M0[0, 1] + m[2] * M0[0, 2],
            m[0] * M0[1, 0] + m[1] * M0[1, 1] + m[2] * M0[1, 2],
            m[0] * M0[2, 0] + m[1] * M0[2, 1] + m[2] * M0[2, 2])


@nb.njit(cache=True, **INLINED, error_model="numpy")
def _quat_of(r00, r01, r02, r10, r11, r12, r20, r21, r22):
    """The unit quaternion (w, x, y, z), w >= 0, of the rotation matrix ``[[r00, r01, r02],
    ...]``.

    Shepperd's method: from the largest of ``1 + tr``, ``1 + 2 R_ii - tr`` (4w^2, 4x^2,
    4y^2, 4z^2, the largest at least 1; the first on a tie), so the square root is never of
    a small number. Not ``scipy.spatial.transform``: importing that costs a run's start
    about a second (it loads all of ``scipy.spatial``).
    """
    tr = r00 + r11 + r22
    if tr >= r00 and tr >= r11 and tr >= r22:
        s = 2.0 * math.sqrt(max(1.0 + tr, 0.0))  # 4w
        q0, q1, q2, q3 = 0.25 * s, (r21 - r12) / s, (r02 - r20) / s, (r10 - r01) / s
    elif r00 >= r11 and r00 >= r22:
        s = 2.0 * math.sqrt(max(1.0 + 2.0 * r00 - tr, 0.0))  # 4x
        q0, q1, q2, q3 = (r21 - r12) / s, 0.25 * s, (r10 + r01) / s, (r20 + r02) / s
    elif r11 >= r22:
        s = 2.0 * math.sqrt(max(1.0 + 2.0 * r11 - tr, 0.0))  # 4y
        q0, q1, q2, q3 = (r02 - r20) / s, (r01 + r10) / s, 0.25 * s, (r21 + r12) / s
    else:
        s = 2.0 * math.sqrt(max(1.0 + 2.0 * r22 - tr, 0.0))  # 4z
        q0, q1, q2, q3 = (r10 - r01) / s, (r02 + r20) / s, (r12 + r21) / s, 0.25 * s
    sg = -1.0 if q0 < 0.0 else 1.0
    q0, q1, q2, q3 = q0 * sg, q1 * sg, q2 * sg, q3 * sg
    ln = math.sqrt(q0 * q0 + q1 * q1 + q2 * q2 + q3 * q3)
    return q0 / ln, q1 / ln, q2 / ln, q3 / ln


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


@nb.njit(cache=True, error_model="numpy", _nrt=True)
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
        out_x, out_n: (V, 3) carried points (m) and unit normals, rows ``idx`` written.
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
        out_x[v, 0] = r00 * px + r01 * py + r02 * pz + tx
        out_x[v, 1] = r10 * px + r11 * py + r12 * pz + ty
        out_x[v, 2] = r20 * px + r21 * py + r22 * pz + tz
        px, py, pz = n0[v, 0], n0[v, 1], n0[v, 2]
        nx = r00 * px + r01 * py + r02 * pz
        ny = r10 * px + r11 * py + r12 * pz
        nz = r20 * px + r21 * py + r22 * pz
        nn = max(math.sqrt(nx * nx + ny * ny + nz * nz), 1e-300)
        out_n[v, 0], out_n[v, 1], out_n[v, 2] = nx / nn, ny / nn, nz / nn


@nb.njit(cache=True, _nrt=False, error_model="numpy")
def rigid_into(frame_pos, frame_mat, vframe, local, normal_local, out_x, out_n):
    """Vertices riding one frame each: ``x = R local + t``, ``n = R normal_local`` with
    ``(R, t)`` the frame ``vframe[v]``'s rotation (F, 3, 3) and position (F, 3); (V, 3) into
    ``out_x``, ``out_n``. The products are summed as NumPy's ``einsum("vij,vj->vi")`` sums
    them (first and third, then the second), so the result is einsum's bit for bit."""
    for v in range(len(vframe)):
        f = vframe[v]
        for i in range(3):
            m0, m1, m2 = frame_mat[f, i, 0], frame_mat[f, i, 1], frame_mat[f, i, 2]
            out_x[v, i] = ((m0 * local[v, 0] + m2 * local[v, 2]) + m1 * local[v, 1]
                           + frame_pos[f, i])
            out_n[v, i] = (m0 * normal_local[v, 0] + m2 * normal_local[v, 2]
                           + m1 * normal_local[v, 1])


@nb.njit(cache=True, _nrt=False, error_model="numpy")
def local_into(frame_pos, frame_mat, vframe, x, n, out_local, out_normal):
    """The inverse of :func:`rigid_into`: ``local = R^T (x - t)``, ``normal = R^T n``, summed
    as NumPy's ``einsum("vji,vj->vi")`` sums them (in index order), bit for bit."""
    for v in range(len(vframe)):
        f = vframe[v]
        d0, d1, d2 = x[v, 0] - frame_pos[f, 0], x[v, 1] - frame_pos[f, 1], x[v, 2] - frame_pos[f, 2]
        for i in range(3):
            m0, m1, m2 = frame_mat[f, 0, i], frame_mat[f, 1, i], frame_mat[f, 2, i]
            out_local[v, i] = (m0 * d0 + m1 * d1) + m2 * d2
            out_normal[v, i] = (m0 * n[v, 0] + m1 * n[v, 1]) + m2 * n[v, 2]

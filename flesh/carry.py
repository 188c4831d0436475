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

import numpy as np
from scipy.spatial.transform import Rotation


def _qmul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton products of (..., 4) quaternions (w, x, y, z)."""
    aw, ax, ay, az = np.moveaxis(a, -1, 0)
    bw, bx, by, bz = np.moveaxis(b, -1, 0)
    return np.stack([aw * bw - ax * bx - ay * by - az * bz, aw * bx + ax * bw + ay * bz - az * by,
                     aw * by - ax * bz + ay * bw + az * bx, aw * bz + ax * by - ay * bx + az * bw],
                    axis=-1)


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
    q = Rotation.from_matrix(R).as_quat()[:, [3, 0, 1, 2]]  # scipy: (x, y, z, w)
    d = 0.5 * _qmul(np.concatenate([np.zeros((len(t), 1)), t], axis=1), q)
    return q, d


def blend(real: np.ndarray, dual: np.ndarray, frames: np.ndarray, weights: np.ndarray,
          x0: np.ndarray, n0: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Carry rest points and normals by their frames' blended motions.

    Args:
        real, dual: (F, 4) the frames' motions (:func:`frame_motions`).
        frames: (M, K) int64 frames of each point; weights: (M, K), rows summing to 1.
        x0: (M, 3) rest world points, m; n0: (M, 3) their rest unit normals.

    Returns:
        ((M, 3) carried points, m; (M, 3) carried unit normals).
    """
    qk, dk = real[frames], dual[frames]  # (M, K, 4)
    sign = np.where(np.einsum("mkj,mj->mk", qk, qk[:, 0]) < 0, -1.0, 1.0)  # one hemisphere
    w = weights * sign
    qr = np.einsum("mk,mkj->mj", w, qk)
    qd = np.einsum("mk,mkj->mj", w, dk)
    norm = np.linalg.norm(qr, axis=1, keepdims=True)
    qr, qd = qr / norm, qd / norm
    t = 2.0 * _qmul(qd, qr * np.array([1.0, -1.0, -1.0, -1.0]))[:, 1:]
    R = Rotation.from_quat(qr[:, [1, 2, 3, 0]]).as_matrix()
    return np.einsum("mij,mj->mi", R, x0) + t, np.einsum("mij,mj->mi", R, n0)

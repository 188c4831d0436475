"""Cross products and unit-quaternion rotations of 3-vectors, for the per-step paths.

``np.cross`` of two (3, 3) arrays takes 21.9 us here, most of it axis handling; this
``cross`` 9.1 us. flesh calls them on a few rows at every physics step (obstacle
velocities, anchor targets). These compute the same
products in the same order (``a1 b2 - a2 b1``, ...), so the results are bit for bit
``np.cross``'s. Quaternions are MuJoCo's ``wxyz``.

Must not import mujoco or rerun.
"""

from __future__ import annotations

import numpy as np


def cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``np.cross(a, b)`` of (..., 3) arrays (broadcast), the same values."""
    a = np.asarray(a, dtype=float)
    b = np.asarray(b, dtype=float)
    a0, a1, a2 = a[..., 0], a[..., 1], a[..., 2]
    b0, b1, b2 = b[..., 0], b[..., 1], b[..., 2]
    return np.stack([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0], axis=-1)


def rotate(q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Rotate vectors by unit quaternions (wxyz): (N, 4) with (N, 3), or (4,) with (3,)
    (``v + 2 w (u x v) + 2 u x (u x v)``, ``u`` the vector part)."""
    q = np.asarray(q, dtype=float)
    w, u = q[..., :1], q[..., 1:]
    t = 2.0 * cross(u, v)
    return v + w * t + cross(u, t)

"""Tangential Coulomb friction on a contact patch (the base structure's friction of
section 6, and the character-scene contact the paper's conclusion asks for).

This module owns the friction law; :mod:`flesh.contact` calls it on each patch after the
normal pressure (section 3.1's reaction) and distributes the result exactly as the normal
force. Pure NumPy; MuJoCo enters only through the ``mobility`` callable the coupling builds.

The law (derivation and stability limit: ``docs/friction.md``). Per patch, with samples k
(area ``A_k``, pressure ``p_k``, normal ``n_k``), total normal force ``N = sum A_k p_k`` and
weights ``c_k = A_k p_k / N``:

* ``u_k``: tangential velocity of side 1 relative to side 2 at sample k, m/s;
  ``u = sum c_k u_k`` the patch's mean slip velocity.
* ``M``: the patch's tangential effective mass, kg (3 x 3, in the tangent plane of the
  mean normal): the inverse of ``P^T A P`` where ``A = J M_q^-1 J^T`` is the inverse inertia
  MuJoCo's mass matrix gives the relative motion of the two sides at the patch.
* ``s``: the anchor, m: side 1's tangential displacement relative to side 2 since the patch
  last stuck (kept per pair between steps, clipped to the friction cone).
* traction ``tau_k = -(p_k / N) [beta M u_k / h + gamma M s / h^2]`` (Pa), projected onto the
  sample's tangent plane and clipped to the Coulomb bound ``|tau_k| <= mu p_k``.

So ``sum A_k tau_k = -(beta M u / h + gamma M s / h^2)``: a velocity-level term that removes
the fraction ``beta`` of the slip velocity in one step and an anchored spring of frequency
``omega = sqrt(gamma) / h`` that holds static friction without creep (a purely viscous law
creeps at the rate the load needs). Sliding clips every sample to ``mu p_k`` against its own
slip: kinetic friction ``mu N``.

Rolling and torsion: a sample's velocity includes the rotation of both sides, so a ball
rolls (a flat patch of a rolling ball has no tangential slip) and spin about the normal is
resisted by the samples' opposite slips (torsional friction of the patch's extent). Rolling
resistance comes only from the asymmetry of the normal pressure (damping): no MuJoCo-style
rolling or torsional coefficients (``friction[1:]``) are modelled.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

__all__ = ["FRICTION_DAMPING", "FRICTION_STIFFNESS", "combine_mu", "patch_friction",
           "stable_gains"]

FRICTION_DAMPING = 0.5  # beta: half the slip velocity removed per step (deadbeat is 1)
FRICTION_STIFFNESS = 0.09  # gamma = (omega h)^2: the anchor at omega h = 0.3 (docs/friction.md)
_TINY = 1e-300
_MOBILITY_FLOOR = 1e-12  # 1/kg: below this relative to the trace, a direction cannot move


def stable_gains(beta: float, gamma: float, mass_ratio: float = 1.0) -> bool:
    """Whether the explicit update of one stuck patch is stable (``docs/friction.md``).

    Semi-implicit Euler of ``m x'' = -(beta M / h) x' - (gamma M / h^2) x`` with the true mass
    m = M / mass_ratio is stable iff ``b < 2`` and ``g < 4 - 2 b`` where ``b = beta r``,
    ``g = gamma r`` and ``r = mass_ratio``.
    """
    b, g = beta * mass_ratio, gamma * mass_ratio
    return 0.0 <= b < 2.0 and 0.0 <= g < 4.0 - 2.0 * b


def combine_mu(mu1: float, prio1: int, mu2: float, prio2: int) -> float:
    """MuJoCo's combination of two geoms' sliding friction: the higher ``priority`` wins,
    equal priorities take the maximum."""
    if prio1 > prio2:
        return float(mu1)
    if prio2 > prio1:
        return float(mu2)
    return float(max(mu1, mu2))


def _tangent_basis(n: np.ndarray) -> np.ndarray:
    """(3, 2) orthonormal basis of the plane normal to the unit vector n."""
    a = np.array([1.0, 0.0, 0.0]) if abs(n[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    t1 = np.cross(n, a)
    t1 /= np.linalg.norm(t1)
    return np.stack([t1, np.cross(n, t1)], axis=1)


def side_bodies(bodies: np.ndarray, w: np.ndarray, c: np.ndarray, x: np.ndarray, sign: float):
    """One side of a patch as (body ids, signed weights, points) for ``mobility``.

    The patch's mean velocity ``sum_k c_k v(x_k)`` with ``v(x_k) = sum_j w[k, j] v_j(x_k)``:
    a rigid-body velocity is affine in the point, so each body j contributes with weight
    ``W_j = sum_k c_k w[k, j]`` at the point ``sum_k c_k w[k, j] x_k / W_j``.

    Args:
        bodies: (s,) int64 body of each column of w (-1 or 0: the world, left out).
        w: (K, s) per-sample weights of the side's skeletons.
        c: (K,) sample weights summing to 1.
        x: (K, 3) sample points, m.
        sign: +1 for side 1, -1 for side 2 (the relative velocity is side 1 minus side 2).
    """
    cw = c[:, None] * w  # (K, s)
    W = cw.sum(axis=0)
    ok = (W > 0) & (bodies > 0)
    if not ok.any():
        return np.zeros(0, dtype=np.int64), np.zeros(0), np.zeros((0, 3))
    pts = (cw[:, ok].T @ x) / W[ok, None]
    ub, inv = np.unique(bodies[ok], return_inverse=True)
    Wb = np.zeros(len(ub))
    np.add.at(Wb, inv, W[ok])
    Pb = np.zeros((len(ub), 3))
    np.add.at(Pb, inv, W[ok, None] * pts)
    return ub.astype(np.int64), sign * Wb, Pb / Wb[:, None]


def patch_friction(mu: float, beta: float, gamma: float, h: float, x: np.ndarray,
                   n: np.ndarray, areas: np.ndarray, pressure: np.ndarray, vrel: np.ndarray,
                   bodies: tuple, mobility: Callable, anchor: np.ndarray | None):
    """Friction tractions of one patch (module docstring).

    Args:
        mu: Coulomb coefficient (>= 0).
        beta, gamma: velocity and anchor gains (dimensionless; :func:`stable_gains`).
        h: timestep, s.
        x: (K, 3) samples, m. n: (K, 3) unit normals pushing side 1 away from side 2.
        areas: (K,) m^2. pressure: (K,) Pa.
        vrel: (K, 3) velocity of side 1 minus side 2 at the samples, m/s.
        bodies: (body ids (B,), signed weights (B,), points (B, 3)) of both sides
            (:func:`side_bodies`), for ``mobility``.
        mobility: callable(body, weight, point) -> (3, 3) inverse inertia of the combination
            ``sum_b weight_b v_b(point_b)`` under a unit world force, 1/kg.
        anchor: (3,) the anchor s of the previous step (None: a new contact), m.

    Returns:
        (tau (K, 3) tractions on side 1 in Pa, new anchor (3,) m, mean slip speed m/s), or
        None when nothing can slide (no normal force, mu = 0, or both sides immobile).
    """
    load = areas * pressure
    N = float(load.sum())
    if not (mu > 0.0 and N > 0.0):
        return None
    c = load / N
    u = vrel - n * np.einsum("ij,ij->i", vrel, n)[:, None]  # tangential slip per sample
    nbar = c @ n
    nn = float(np.linalg.norm(nbar))
    if nn <= _TINY:
        return None
    nbar = nbar / nn
    B = _tangent_basis(nbar)
    Ainv = np.asarray(mobility(*bodies), dtype=float)
    Att = B.T @ Ainv @ B
    tr = float(np.trace(Att))
    if not tr > 0.0:
        return None  # neither side can move tangentially: no friction to apply
    Mtt = np.linalg.inv(Att + _MOBILITY_FLOOR * tr * np.eye(2))
    Mt = B @ Mtt @ B.T
    s = np.zeros(3) if anchor is None else anchor - nbar * float(anchor @ nbar)
    Fs = (gamma / (h * h)) * (Mt @ s)
    fs = float(np.linalg.norm(Fs))
    if fs > mu * N:  # slipping: the anchor follows, on the edge of the friction cone
        s *= mu * N / fs
        Fs *= mu * N / fs
    tau = -(pressure / N)[:, None] * ((beta / h) * (u @ Mt.T) + Fs)
    tau -= n * np.einsum("ij,ij->i", tau, n)[:, None]
    mag = np.sqrt(np.einsum("ij,ij->i", tau, tau))
    lim = mu * pressure
    over = mag > lim
    if over.any():
        tau[over] *= (lim[over] / np.maximum(mag[over], _TINY))[:, None]
    ubar = c @ u
    s_new = s + h * ubar
    s_new -= nbar * float(s_new @ nbar)
    return tau, s_new, float(math.sqrt(float(ubar @ ubar)))

"""Tangential Coulomb friction on a contact patch (the base structure's friction of
section 6, and the character-scene contact the paper's conclusion asks for).

This module owns the friction law; :mod:`flesh.contact` calls it on each patch after the
normal pressure (section 3.1's reaction) and distributes the result exactly as the normal
force. The law is compiled (:func:`patch_tractions`; its NumPy form is the oracle in
``tests/oracles.py``); MuJoCo enters only through the inverse inertia the coupling's
``mobility`` callable gives for the patch's bodies (:func:`side_bodies`).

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

import numba as nb
import numpy as np

__all__ = ["FRICTION_DAMPING", "FRICTION_STIFFNESS", "combine_mu", "pairwise_sum",
           "patch_tractions", "side_bodies", "stable_gains"]

FRICTION_DAMPING = 0.5  # beta: half the slip velocity removed per step (deadbeat is 1)
FRICTION_STIFFNESS = 0.09  # gamma = (omega h)^2: the anchor at omega h = 0.3 (docs/friction.md)
_TINY = 1e-300
_MOBILITY_FLOOR = 1e-12  # of the full mobility's trace: a tangential direction moving less
# cannot move (rounding noise of a body constrained along the normal, e.g. a vertical slide)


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


@nb.njit(nb.float64(nb.float64[::1], nb.int64, nb.int64), cache=True, _nrt=False,
         error_model="numpy")
def pairwise_sum(a, i0, n):
    """NumPy's pairwise sum of a[i0:i0 + n] (its float64 add reduction, bit for bit, as
    ``W.sum(axis=1)`` sums a row: eight accumulators over up to 128 values, halves above)."""
    if n < 8:
        res = 0.0
        for i in range(n):
            res += a[i0 + i]
        return res
    if n > 128:
        n2 = n // 2
        n2 -= n2 % 8
        return pairwise_sum(a, i0, n2) + pairwise_sum(a, i0 + n2, n - n2)
    r0, r1, r2, r3 = a[i0], a[i0 + 1], a[i0 + 2], a[i0 + 3]
    r4, r5, r6, r7 = a[i0 + 4], a[i0 + 5], a[i0 + 6], a[i0 + 7]
    i = 8
    while i < n - (n % 8):
        r0, r1, r2, r3 = r0 + a[i0 + i], r1 + a[i0 + i + 1], r2 + a[i0 + i + 2], \
            r3 + a[i0 + i + 3]
        r4, r5, r6, r7 = r4 + a[i0 + i + 4], r5 + a[i0 + i + 5], r6 + a[i0 + i + 6], \
            r7 + a[i0 + i + 7]
        i += 8
    res = ((r0 + r1) + (r2 + r3)) + ((r4 + r5) + (r6 + r7))
    while i < n:
        res += a[i0 + i]
        i += 1
    return res


def side_bodies(bodies: np.ndarray, w: np.ndarray, c: np.ndarray, x: np.ndarray, sign: float):
    """One side of a patch as (body ids, signed weights, points) for ``mobility``.

    The patch's mean velocity ``sum_k c_k v(x_k)`` with ``v(x_k) = sum_j w[k, j] v_j(x_k)``:
    a rigid-body velocity is affine in the point, so each body j contributes with weight
    ``W_j = sum_k c_k w[k, j]`` at the point ``sum_k c_k w[k, j] x_k / W_j``; columns of one
    body are summed in column order, bodies in increasing id.

    Args:
        bodies: (s,) int64 body of each column of w (-1 or 0: the world, left out).
        w: (K, s) per-sample weights of the side's skeletons.
        c: (K,) sample weights summing to 1.
        x: (K, 3) sample points, m.
        sign: +1 for side 1, -1 for side 2 (the relative velocity is side 1 minus side 2).

    The sums are NumPy's (``(c[:, None] * w).sum(axis=0)``, its matmul for the points:
    tests/oracles.py's ``side_bodies``), bit for bit.
    """
    K, s = w.shape
    cw = np.empty((K, s))
    W = np.empty(s)
    ok = np.empty(s, dtype=np.bool_)
    if not _side_weights(w, c, bodies, cw, W, ok):
        return np.zeros(0, dtype=np.int64), np.zeros(0), np.zeros((0, 3))
    Wk = W[ok]
    pts = (cw[:, ok].T @ x) / Wk[:, None]  # NumPy's matmul (BLAS): kept as it rounds
    n = len(Wk)
    ub, Wb, Pb = np.empty(n, dtype=np.int64), np.empty(n), np.empty((n, 3))
    m = _body_sums(bodies[ok], Wk, pts, sign, ub, Wb, Pb)
    return ub[:m], Wb[:m], Pb[:m]


@nb.njit(cache=True, _nrt=False, error_model="numpy")
def _side_weights(w, c, bodies, cw, W, ok):
    """cw = c[:, None] * w, W = cw.sum(axis=0) in NumPy's order (row by row from the first
    row; a single column is contiguous: its pairwise sum), ok = (W > 0) & (bodies > 0).
    Returns how many are ok."""
    K, s = w.shape
    for k in range(K):
        for j in range(s):
            cw[k, j] = c[k] * w[k, j]
    if K == 0:
        for j in range(s):
            W[j] = 0.0
    elif s == 1:
        W[0] = pairwise_sum(cw.reshape(K), 0, K)
    else:
        for j in range(s):
            W[j] = cw[0, j]
        for k in range(1, K):
            for j in range(s):
                W[j] += cw[k, j]
    n = 0
    for j in range(s):
        ok[j] = W[j] > 0 and bodies[j] > 0
        n += ok[j]
    return n


@nb.njit(cache=True, _nrt=False, error_model="numpy")
def _body_sums(bk, Wk, pts, sign, ub, Wb, Pb):
    """Per body, in increasing id, the columns' weights Wk summed in column order (from 0.0)
    and their weighted points ``Wk pts`` likewise, divided by the body's weight: into ub,
    Wb (signed), Pb. Returns the number of bodies."""
    nu = 0
    for j in range(bk.shape[0]):  # the distinct bodies, sorted (insertion: a few columns)
        b = bk[j]
        q = 0
        while q < nu and ub[q] < b:
            q += 1
        if q < nu and ub[q] == b:
            continue
        for r in range(nu, q, -1):
            ub[r] = ub[r - 1]
        ub[q] = b
        nu += 1
    for u in range(nu):
        t0 = t1 = t2 = t3 = 0.0
        for j in range(bk.shape[0]):
            if bk[j] == ub[u]:
                t0 += Wk[j]
                t1 += Wk[j] * pts[j, 0]
                t2 += Wk[j] * pts[j, 1]
                t3 += Wk[j] * pts[j, 2]
        Wb[u] = sign * t0
        Pb[u, 0], Pb[u, 1], Pb[u, 2] = t1 / t0, t2 / t0, t3 / t0
    return nu


@nb.njit(cache=True, _nrt=False, error_model="numpy")
def _tangent_basis(nx, ny, nz):
    """Two unit vectors (t1, t2) spanning the plane normal to the unit vector n."""
    ax, ay, az = (1.0, 0.0, 0.0) if abs(nx) < 0.9 else (0.0, 1.0, 0.0)
    t1x, t1y, t1z = ny * az - nz * ay, nz * ax - nx * az, nx * ay - ny * ax
    inv = 1.0 / math.sqrt(t1x * t1x + t1y * t1y + t1z * t1z)
    t1x, t1y, t1z = t1x * inv, t1y * inv, t1z * inv
    return (t1x, t1y, t1z), (ny * t1z - nz * t1y, nz * t1x - nx * t1z, nx * t1y - ny * t1x)


@nb.njit(cache=True, _nrt=False, error_model="numpy")
def _tangent_mass(nbar, Ainv, Mt):
    """``Mt`` (3, 3) <- the patch's tangential effective mass ``B (B^T A B)^-1 B^T``, kg, in
    the plane normal to ``nbar`` (B: its basis), regularised by the mobility floor; False
    when neither side can move tangentially (the trace of ``B^T A B`` within the floor:
    then a tangential force would only load the joints)."""
    t1, t2 = _tangent_basis(nbar[0], nbar[1], nbar[2])
    B = ((t1[0], t2[0]), (t1[1], t2[1]), (t1[2], t2[2]))
    a11 = a12 = a21 = a22 = 0.0
    for i in range(3):
        for j in range(3):
            a11 += B[i][0] * Ainv[i, j] * B[j][0]
            a12 += B[i][0] * Ainv[i, j] * B[j][1]
            a21 += B[i][1] * Ainv[i, j] * B[j][0]
            a22 += B[i][1] * Ainv[i, j] * B[j][1]
    floor = _MOBILITY_FLOOR * (Ainv[0, 0] + Ainv[1, 1] + Ainv[2, 2])
    if not a11 + a22 > floor:
        return False
    a11 += floor
    a22 += floor
    det = a11 * a22 - a12 * a21
    m11, m12, m21, m22 = a22 / det, -a12 / det, -a21 / det, a11 / det  # 2 x 2 inverse
    for i in range(3):
        for j in range(3):
            Mt[i, j] = (B[i][0] * (m11 * B[j][0] + m12 * B[j][1])
                        + B[i][1] * (m21 * B[j][0] + m22 * B[j][1]))
    return True


@nb.njit(cache=True, _nrt=False, error_model="numpy")
def _immovable(mu, n, areas, pressure, vrel, N, tau, anchor_out):
    """Tractions of a patch whose sides can move only along its mean normal (a body on a
    slide along it, indenting): the tangential effective mass is infinite, so the law's
    traction saturates at every sample that slips: kinetic Coulomb friction ``-mu p_k u_k /
    |u_k|`` against the sample's own slip (radial on a curved patch), no anchor. The limit
    of the law as the tangential mobility goes to 0. Returns the mean slip speed, m/s."""
    ux = uy = uz = 0.0
    for k in range(n.shape[0]):
        un = vrel[k, 0] * n[k, 0] + vrel[k, 1] * n[k, 1] + vrel[k, 2] * n[k, 2]
        u0, u1, u2 = vrel[k, 0] - n[k, 0] * un, vrel[k, 1] - n[k, 1] * un, \
            vrel[k, 2] - n[k, 2] * un
        c = areas[k] * pressure[k] / N
        ux, uy, uz = ux + c * u0, uy + c * u1, uz + c * u2
        mag = math.sqrt(u0 * u0 + u1 * u1 + u2 * u2)
        w = mu * pressure[k] / mag if mag > _TINY else 0.0
        tau[k, 0], tau[k, 1], tau[k, 2] = -w * u0, -w * u1, -w * u2
    anchor_out[0] = anchor_out[1] = anchor_out[2] = 0.0
    return math.sqrt(ux * ux + uy * uy + uz * uz)


@nb.njit(cache=True, error_model="numpy", _nrt=True)
def patch_tractions(mu, beta, gamma, h, n, areas, pressure, vrel, Ainv, anchor, has_anchor,
                    Mt, tau, anchor_out):
    """Friction tractions of one patch (the module docstring's law).

    Args:
        mu: Coulomb coefficient (> 0). beta, gamma: velocity and anchor gains
            (dimensionless; :func:`stable_gains`). h: timestep, s.
        n: (K, 3) unit normals pushing side 1 away from side 2. areas: (K,) m^2.
        pressure: (K,) Pa. vrel: (K, 3) velocity of side 1 minus side 2 at the samples, m/s.
        Ainv: (3, 3) the two sides' relative inverse inertia at the patch, 1/kg (the
            coupling's ``mobility`` of :func:`side_bodies`).
        anchor: (3,) the anchor s of the previous step, m, read when ``has_anchor``.
        Mt: (3, 3) scratch.
        tau: (K, 3) output: tractions on side 1, Pa.
        anchor_out: (3,) output: the new anchor, m.

    Returns:
        The patch's mean slip speed, m/s, or -1.0 when nothing can slide (no normal force,
        no mean normal, or neither side can move at all): then ``tau`` and ``anchor_out`` are
        unset. Sides that move only along the mean normal get kinetic friction per sample
        (:func:`_immovable`).
    """
    K = n.shape[0]
    N = 0.0
    for k in range(K):
        N += areas[k] * pressure[k]
    if not (mu > 0.0 and N > 0.0):
        return -1.0
    nbar = np.zeros(3)
    for k in range(K):
        ck = areas[k] * pressure[k] / N
        for a in range(3):
            nbar[a] += ck * n[k, a]
    nn = math.sqrt(nbar[0] * nbar[0] + nbar[1] * nbar[1] + nbar[2] * nbar[2])
    if nn <= _TINY:
        return -1.0
    for a in range(3):
        nbar[a] /= nn
    if not Ainv[0, 0] + Ainv[1, 1] + Ainv[2, 2] > 0.0:
        return -1.0  # neither side can move at all: a force would change nothing
    if not _tangent_mass(nbar, Ainv, Mt):
        return _immovable(mu, n, areas, pressure, vrel, N, tau, anchor_out)
    s = np.zeros(3)  # the anchor in the tangent plane of the mean normal
    if has_anchor:
        sn = anchor[0] * nbar[0] + anchor[1] * nbar[1] + anchor[2] * nbar[2]
        for a in range(3):
            s[a] = anchor[a] - nbar[a] * sn
    Fs = np.zeros(3)
    for a in range(3):
        Fs[a] = (gamma / (h * h)) * (Mt[a, 0] * s[0] + Mt[a, 1] * s[1] + Mt[a, 2] * s[2])
    fs = math.sqrt(Fs[0] * Fs[0] + Fs[1] * Fs[1] + Fs[2] * Fs[2])
    if fs > mu * N:  # slipping: the anchor follows, on the edge of the friction cone
        for a in range(3):
            s[a] *= mu * N / fs
            Fs[a] *= mu * N / fs
    ubar = np.zeros(3)
    u = np.zeros(3)
    for k in range(K):
        un = vrel[k, 0] * n[k, 0] + vrel[k, 1] * n[k, 1] + vrel[k, 2] * n[k, 2]
        for a in range(3):
            u[a] = vrel[k, a] - n[k, a] * un  # tangential slip of the sample
            ubar[a] += (areas[k] * pressure[k] / N) * u[a]
        w = pressure[k] / N
        for a in range(3):
            tau[k, a] = -w * ((beta / h) * (Mt[a, 0] * u[0] + Mt[a, 1] * u[1]
                                            + Mt[a, 2] * u[2]) + Fs[a])
        tn = tau[k, 0] * n[k, 0] + tau[k, 1] * n[k, 1] + tau[k, 2] * n[k, 2]
        for a in range(3):
            tau[k, a] -= n[k, a] * tn
        mag = math.sqrt(tau[k, 0] ** 2 + tau[k, 1] ** 2 + tau[k, 2] ** 2)
        lim = mu * pressure[k]
        if mag > lim:  # the Coulomb bound, per sample
            for a in range(3):
                tau[k, a] *= lim / max(mag, _TINY)
    for a in range(3):
        anchor_out[a] = s[a] + h * ubar[a]
    sn = anchor_out[0] * nbar[0] + anchor_out[1] * nbar[1] + anchor_out[2] * nbar[2]
    for a in range(3):
        anchor_out[a] -= nbar[a] * sn
    return math.sqrt(ubar[0] * ubar[0] + ubar[1] * ubar[1] + ubar[2] * ubar[2])

"""Contact deformations of the implicit layer: compression, dilation, anisotropy (section 3).

This module owns the *geometric* deformation the paper adds to an object's field when it
collides (sections 3.1-3.3). Object 1's field becomes ``f1' = f1 + phi1(x)``:

* deformable partner (sec. 3.1-3.2): ``x = f2(P)``, the partner's *undeformed* field;
* rigid partner (an obstacle, :mod:`flesh.obstacles`): the obstacle gets the field
  ``f2 = c - kappa sdf(P)`` (``kappa`` = object 1's stiffness ``k``, so both fields have the
  same slope on the contact surface) and ``x = f1 + f2 - c = f1 - kappa sdf``. Inside
  (``x >= c``) ``f1' = 2c - f2 = c + kappa sdf``: the deformed skin *is* the obstacle surface
  and never enters it. ``grad f1' = grad f1 + phi'(x) grad x`` with
  ``grad x = grad f1 + grad f2``.

``phi(x) = c - x`` for ``x >= c`` (interpenetration region: compression), ``b(x)`` for
``c1 <= x < c`` (propagation region: dilation) and ``0`` below ``c1``. ``b`` is the union of
two cubic Hermite pieces (figure 2): on ``[c1, m]`` from ``(c1, 0)`` with slope 0 to
``(m, h)`` with slope 0, on ``[m, c]`` from ``(m, h)`` with slope 0 to ``(c, 0)`` with slope
-1, so ``b(c) = 0, b'(c) = -1, b(c1) = 0, b'(c1) = 0`` and ``phi`` is C1 in x. The second
piece decreases on ``[m, c]`` (peak at m) iff ``h >= (c - m)/3``. Note also that
``b''(c) = (6h - 4(c - m))/(c - m)^2``: for ``h > 2(c - m)/3`` the dilated skin bends past the
contact surface just outside the interpenetration region (the two deformed skins cross there
by up to ``4(c - m)/27 / |grad x|`` as h -> c - m), so h is limited to ``2(c - m)/3``.

Bulge (first order): on object 1's skin the deformed surface satisfies ``f1 = c - b(x)``, so
the largest outward displacement is where ``b`` peaks: ``delta = h / |grad f1|`` to first
order; exactly ``F^-1(c - h) - e`` for an isolated point skeleton. The propagation region
ends on the isosurface ``x = c1``.

Anisotropy (sec. 3.3): ``c1(P) = c0/2 (1 + w D2.g / (|D2||g|))`` with ``c0 = 2 c1_iso``,
``D2`` the velocity of object 2 relative to object 1 and ``g = -grad f2(P)`` the direction
from object 2 toward P. The paper writes ``g = grad f1(P)``, but on a flat block ``grad f1``
is the same everywhere, so it cannot tell front from back; with ``-grad f2`` the points in
front of the arriving object get ``c1 -> c0`` (a short region) and those behind ``c1 -> 0``
(a long one), which is figure 3b. ``w = min(1, |D2| / SPEED_EPS)`` fades the effect in for
slow motion (``|D2| -> 0`` gives ``c1 = c0/2``, no jump). The peak position ``m`` stays fixed
(so ``c0 < m`` is required) and the height follows the region so the bump keeps about the
same cross-section, higher and shorter in front, lower and longer behind:
``h(P) = clip(h (c - c1_iso)/(c - c1(P)), (c - m)/3, 2(c - m)/3)``. (Tying ``m`` to the region,
``m(P) = c1 + mu (c - c1)``, was tried first: in front ``c - m`` shrinks while ``h`` grows, so
``h/(c - m)`` reached 4.5 and the dilated skin crossed the partner's by 10-20 % of the
thickness; with ``c - m`` fixed, the clip keeps ``b''(c) <= 0``: no crossing.) The gradient
returned in the anisotropic propagation region omits ``db/dc1 grad c1 + db/dh grad h``; both
terms vanish on the two borders (``b(c) = 0`` and ``b(c1) = b'(c1) = 0`` whatever c1 and h), so
the field is C1 across them; inside the region the returned gradient is approximate.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from flesh.errors import SpecError

SPEED_EPS = 1e-3  # m/s: relative speeds below this fade the anisotropy out linearly
_GRAD_EPS = 1e-12  # |grad f2| below this has no direction: the isotropic c1 is used


@dataclass(frozen=True)
class DeformParams:
    """Shape of the dilation of one object (section 3.2), absolute field values.

    Attributes:
        c1: isotropic extent: the propagation region ends on ``x = c1`` (field units,
            ``0 <= c1 < c``; with ``anisotropic`` also ``2 c1 < m``).
        m: where the bump peaks, ``c1 < m < c``.
        h: bump height in field units, ``(c - m)/3 <= h <= 2(c - m)/3`` (peak at m; no
            crossing of the deformed skins at the contact border, module docstring).
        anisotropic: vary c1 with the relative velocity (section 3.3).
    """

    c1: float
    m: float
    h: float
    anisotropic: bool = True

    @classmethod
    def from_fractions(cls, c: float, c1: float = 0.25, m: float = 0.5, h: float = 0.5,
                       anisotropic: bool = True) -> DeformParams:
        """Build from fractions: ``c1 = c1 * c``, ``m = c1 + m (c - c1)``,
        ``h = (1/3 + h/3)(c - m)`` (so ``h`` in [0, 1] spans the non-crossing range)."""
        a = c1 * c
        mm = a + m * (c - a)
        return cls(a, mm, (1.0 + h) / 3.0 * (c - mm), anisotropic)

    def check(self, c: float, name: str = "deformation") -> None:
        """Raise :class:`SpecError` unless the parameters fit the isovalue ``c``."""
        for label, v in (("c1", self.c1), ("m", self.m), ("h", self.h)):
            if not isinstance(v, (int, float, np.floating)) or not math.isfinite(v):
                raise SpecError(f"{name}: {label} must be a finite number, got {v!r}")
        if not 0.0 <= self.c1 < c:
            raise SpecError(f"{name}: c1 must lie in [0, c) = [0, {c:g}), got {self.c1!r}")
        if not self.c1 < self.m < c:
            raise SpecError(f"{name}: m must lie in (c1, c) = ({self.c1:g}, {c:g}), got {self.m!r}")
        if self.anisotropic and not 2.0 * self.c1 < self.m:
            raise SpecError(
                f"{name}: anisotropic: c0 = 2 c1 must stay below m = {self.m:g} (c1(P) ranges "
                f"over [0, 2 c1]), so c1 must lie in [0, {self.m / 2:g}), got {self.c1!r}")
        if not self.h > 0.0:
            raise SpecError(f"{name}: h must be > 0, got {self.h!r}")
        hmin, hmax = (c - self.m) / 3.0, 2.0 * (c - self.m) / 3.0
        if not hmin <= self.h <= hmax * (1 + 1e-12):
            raise SpecError(
                f"{name}: h must lie in [(c - m)/3, 2(c - m)/3] = [{hmin:.6g}, {hmax:.6g}] (below, "
                f"b rises after m and the peak is not at m; above, the dilated skin crosses the "
                f"partner's at the contact border), got {self.h!r}")


def dilation(x, c, c1, m, h):
    """The dilation b(x) of section 3.2 and its derivative (figure 2), broadcasting.

    Args:
        x: (...) argument (field units), expected in [c1, c].
        c, c1, m, h: isovalue, region start, peak position, peak height (scalars or arrays
            broadcasting with x).

    Returns:
        (b, db/dx) arrays.
    """
    x = np.asarray(x, dtype=float)
    lo = x < m
    w1 = m - c1
    t1 = (x - c1) / w1
    b1 = h * t1 * t1 * (3.0 - 2.0 * t1)
    d1 = h * 6.0 * t1 * (1.0 - t1) / w1
    L = c - m
    t = (x - m) / L
    b2 = h * (2.0 * t ** 3 - 3.0 * t * t + 1.0) - L * (t ** 3 - t * t)
    d2 = (h * (6.0 * t * t - 6.0 * t) - L * (3.0 * t * t - 2.0 * t)) / L
    return np.where(lo, b1, b2), np.where(lo, d1, d2)


def phi(x, c, c1, m, h):
    """The whole deformation term phi(x) and phi'(x) (section 3.1-3.2), broadcasting."""
    x = np.asarray(x, dtype=float)
    b, db = dilation(np.clip(x, c1, c), c, c1, m, h)
    val = np.where(x >= c, c - x, np.where(x >= c1, b, 0.0))
    der = np.where(x >= c, -1.0, np.where(x >= c1, db, 0.0))
    return val, der


def anisotropic_shape(c, params: DeformParams, D2, g):
    """Per-point (c1, m, h) of section 3.3.

    Args:
        c: isovalue.
        params: the isotropic shape.
        D2: (3,) velocity of the partner relative to this object, m/s (world).
        g: (M, 3) direction field ``-grad f2`` (any positive scale).

    Returns:
        ((M,) c1, (M,) m, (M,) h).
    """
    M = g.shape[0]
    c1i, mi, hi = params.c1, params.m, params.h
    speed = float(np.linalg.norm(D2))
    if not params.anisotropic or speed <= 0.0:
        return np.full(M, c1i), np.full(M, mi), np.full(M, hi)
    w = min(1.0, speed / SPEED_EPS)
    gn = np.sqrt(np.einsum("ij,ij->i", g, g))
    cos = np.where(gn > _GRAD_EPS, (g @ D2) / (speed * np.maximum(gn, _GRAD_EPS)), 0.0)
    c1 = c1i * (1.0 + w * cos)  # c0/2 (1 + cos) with c0 = 2 c1_iso
    L = c - mi
    h = np.clip(hi * (c - c1i) / (c - c1), L / 3.0, 2.0 * L / 3.0)
    return c1, np.full(M, mi), h


Partner = Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]]


@dataclass
class Deformation:
    """One contact deformation of a layer group, applied by ``Layer.group_sums`` (section 3).

    Attributes:
        group: the deformed group of the layer.
        partner: ``partner(points (M, 3)) -> (f2 (M,), grad f2 (M, 3))``: the partner's
            *undeformed* field (another group's own sum, or ``c - kappa sdf`` of an obstacle).
        c: isovalue.
        params: dilation shape.
        D2: (3,) velocity of the partner relative to this object, m/s, world.
        rigid: the partner is an obstacle (``x = f1 + f2 - c``) rather than a deformable
            (``x = f2``).
        lo, hi: (3,) world AABB, m, outside which the term is zero (or irrelevant, module
            :mod:`flesh.contact`); points outside are culled before calling ``partner``.
        tag: who installed the record (the contact solver removes its own).
    """

    group: int
    partner: Partner
    c: float
    params: DeformParams
    D2: np.ndarray = field(default_factory=lambda: np.zeros(3))
    rigid: bool = False
    lo: np.ndarray = field(default_factory=lambda: np.full(3, -np.inf))
    hi: np.ndarray = field(default_factory=lambda: np.full(3, np.inf))
    tag: object = None

    def __post_init__(self):
        self.params.check(self.c, f"deformation of group {self.group}")
        D2 = np.asarray(self.D2, dtype=float).reshape(-1)
        if D2.shape != (3,) or not np.all(np.isfinite(D2)):
            raise SpecError(
                f"deformation of group {self.group}: D2 must be a finite (3,) velocity in m/s, "
                f"got {np.asarray(self.D2).tolist()}")
        self.D2 = D2
        self.lo = np.asarray(self.lo, dtype=float)
        self.hi = np.asarray(self.hi, dtype=float)

    def term(self, points: np.ndarray, vals: np.ndarray, grads: np.ndarray):
        """phi and grad phi at points (no culling).

        Args:
            points: (M, 3) world, m.
            vals: (M,) undeformed f1 (used by the rigid case only).
            grads: (M, 3) grad f1, 1/m.

        Returns:
            ((M,) phi, (M, 3) grad phi).
        """
        f2, g2 = self.partner(points)
        if self.rigid:
            x = vals + f2 - self.c
            gx = grads + g2
        else:
            x = f2
            gx = g2
        c1, m, h = anisotropic_shape(self.c, self.params, self.D2, -g2)
        p, dp = phi(x, self.c, c1, m, h)
        return p, dp[:, None] * gx

    def apply(self, points: np.ndarray, vals: np.ndarray, grads: np.ndarray) -> None:
        """Add the deformation to ``vals`` (M,) and ``grads`` (M, 3) in place (views)."""
        lo, hi = self.lo, self.hi
        inside = np.all((points >= lo) & (points <= hi), axis=1)
        idx = np.nonzero(inside)[0]
        if idx.size == 0:
            return
        p, gp = self.term(points[idx], vals[idx], grads[idx])
        vals[idx] += p
        grads[idx] += gp

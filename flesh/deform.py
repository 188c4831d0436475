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
from dataclasses import dataclass

import numba as nb
import numpy as np

from flesh.errors import SpecError
from flesh.kernels import KERNEL_WIDTH
from flesh.layout import (
    CULL_WIDTH,
    DEF_ANISO,
    DEF_C1,
    DEF_D2,
    DEF_GROUP,
    DEF_H,
    DEF_HI,
    DEF_KAPPA,
    DEF_KIND,
    DEF_LO,
    DEF_M,
    DEF_PARTNER,
    DEF_WIDTH,
    NOT_INLINED,
    DeformTable,
    LayerArrays,
    ObstacleTable,
    PartnerKind,
    empty_obstacles,
)
from flesh.skeletons import PRIM_WIDTH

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


@nb.njit(cache=True, forceinline=False, _nrt=False, error_model="numpy")
def phi_at(x, c, c1, m, h):
    """The deformation term phi(x) and phi'(x) of sections 3.1-3.2 at one argument.

    ``c - x`` in the interpenetration region (``x >= c``), the dilation ``b(x)`` of figure 2
    on ``[c1, c)`` (two cubic Hermite pieces meeting at the peak ``(m, h)``), 0 below c1.
    """
    if x >= c:
        return c - x, -1.0
    if x < c1:
        return 0.0, 0.0
    if x < m:
        w1 = m - c1
        t1 = (x - c1) / w1
        return h * t1 * t1 * (3.0 - 2.0 * t1), h * 6.0 * t1 * (1.0 - t1) / w1
    L = c - m
    t = (x - m) / L
    t2 = t * t
    return (h * (2.0 * t2 * t - 3.0 * t2 + 1.0) - L * (t2 * t - t2),
            (h * (6.0 * t2 - 6.0 * t) - L * (3.0 * t2 - 2.0 * t)) / L)


@nb.njit(cache=True, **NOT_INLINED, error_model="numpy")
def anisotropic_shape_at(c, c1, m, h, anisotropic, d2x, d2y, d2z, gx, gy, gz):
    """(c1, m, h) at one point (section 3.3; module docstring).

    Args:
        c: isovalue; c1, m, h: the isotropic shape (field units).
        anisotropic: vary c1 with the relative velocity.
        d2x, d2y, d2z: velocity of the partner relative to this object, m/s, world.
        gx, gy, gz: the direction ``-grad f2`` (any positive scale).
    """
    speed = math.sqrt(d2x * d2x + d2y * d2y + d2z * d2z)
    if not anisotropic or speed <= 0.0:
        return c1, m, h
    w = min(1.0, speed / SPEED_EPS)
    gn = math.sqrt(gx * gx + gy * gy + gz * gz)
    cos = (gx * d2x + gy * d2y + gz * d2z) / (speed * gn) if gn > _GRAD_EPS else 0.0
    c1p = c1 * (1.0 + w * cos)  # c0/2 (1 + cos) with c0 = 2 c1_iso
    L = c - m
    hp = min(max(h * (c - c1) / (c - c1p), L / 3.0), 2.0 * L / 3.0)
    return c1p, m, hp


def deformation_row(group: int, kind: PartnerKind, partner: int, params: DeformParams,
                    D2, lo, hi, kappa: float = 0.0) -> np.ndarray:
    """One packed row of a :class:`~flesh.layout.DeformTable` (columns in flesh.layout).

    Args:
        group: the deformed group.
        kind: who deforms it.
        partner: the partner slot (LAYER, FOREIGN) or the obstacle's row (OBSTACLE).
        params: the dilation shape (checked by the caller against c).
        D2: (3,) velocity of the partner relative to the group, m/s, world.
        lo, hi: (3,) world box outside which the row changes nothing, m.
        kappa: OBSTACLE rows: stiffness of ``f2 = c - kappa sdf``.
    """
    row = np.zeros(DEF_WIDTH)
    row[DEF_GROUP] = group
    row[DEF_KIND] = int(kind)
    row[DEF_PARTNER] = partner
    row[DEF_C1], row[DEF_M], row[DEF_H] = params.c1, params.m, params.h
    row[DEF_ANISO] = 1.0 if params.anisotropic else 0.0
    row[DEF_D2:DEF_D2 + 3] = D2
    row[DEF_LO:DEF_LO + 3] = lo
    row[DEF_HI:DEF_HI + 3] = hi
    row[DEF_KAPPA] = kappa
    return row


def make_table(rows, n_skeletons: int, pslot=None, foreign: LayerArrays | None = None,
               fslot=None, obstacles: ObstacleTable | None = None) -> DeformTable:
    """Assemble a :class:`~flesh.layout.DeformTable` (obstacle rows are moved first).

    Args:
        rows: sequence of (DEF_WIDTH,) rows (:func:`deformation_row`), or a (K, DEF_WIDTH)
            array.
        n_skeletons: skeletons of the layer.
        pslot: (n_skeletons,) int64 partner slot of each skeleton of the layer (-1 none).
        foreign: merged other layers for FOREIGN rows (:func:`flesh.field.merge_layers`).
        fslot: int64 partner slot of each skeleton of ``foreign``.
        obstacles: the obstacles OBSTACLE rows name.
    """
    R = np.asarray(rows, dtype=float).reshape(-1, DEF_WIDTH)
    # stable: obstacle rows first (they read the owner's value as it stands); a table
    # already in that order (one row, or a contact step's usual few) is kept as it is
    later = [k != int(PartnerKind.OBSTACLE) for k in R[:, DEF_KIND].tolist()]
    if any(a and not b for a, b in zip(later[:-1], later[1:], strict=True)):
        R = R[np.argsort(np.asarray(later), kind="stable")]
    pslot = np.full(n_skeletons, -1, np.int64) if pslot is None else np.asarray(pslot,
                                                                                np.int64)
    if foreign is None:
        foreign, fslot = _EMPTY_LAYER, np.zeros(0, np.int64)
    fslot = np.asarray(fslot, np.int64)
    n_partner = 1 + max(int(pslot.max()) if len(pslot) else -1,
                        int(fslot.max()) if len(fslot) else -1)
    P = max(n_partner, 1)
    return DeformTable(np.ascontiguousarray(R), n_partner, np.ascontiguousarray(pslot), foreign,
                       np.ascontiguousarray(fslot),
                       obstacles if obstacles is not None else _NO_OBSTACLES,
                       np.zeros(P), np.zeros((P, 3)))


def empty_table(n_skeletons: int) -> DeformTable:
    """A table with no deformation."""
    return make_table((), n_skeletons)


_NO_OBSTACLES = empty_obstacles()  # shared: no kernel writes an obstacle table
_EMPTY_LAYER = LayerArrays(np.zeros(4), np.ones(3, np.int64), np.zeros(2, np.int64),
                           np.zeros(0, np.int64), np.zeros((0, CULL_WIDTH)),
                           np.zeros((0, PRIM_WIDTH)), np.zeros(0, np.int64),
                           np.zeros((1, KERNEL_WIDTH)), np.zeros(1))

"""Field functions F(r): decreasing, compact support [0, R), at least C1 (section 2.1).

A skeleton's field is ``f_i(P) = F_i(d_i(P) - eps_i)`` (section 4.2), where ``d_i`` is the
skeleton's distance function (see :mod:`flesh.skeletons`) and ``eps_i`` the translation the
volume controller animates. For ``r < 0`` (a point closer to the skeleton than ``eps``) the
field keeps its value at 0; every family here has ``F'(0) = 0`` so this stays C1.

Two families, each described by the thickness ``e`` (``F(e) = c``: an isolated point skeleton's
isosurface lies at distance ``e``), the radius of influence ``R`` and the layer's isovalue ``c``:

* ``"poly"``: C2 piecewise polynomial with a direct stiffness control ``k = -F'(e)``, in the
  spirit of Gascuel 1993 (the paper's reference [12]). Outer piece on ``[e, R]``:
  ``F = (4c - kD) s^3 + (kD - 3c) s^4`` with ``s = (R - r)/D``, ``D = R - e``, so that
  ``F(R) = F'(R) = F''(R) = 0``, ``F(e) = c``, ``F'(e) = -k``. Inner piece on ``[0, e]``: the
  cubic ``g0 + g2 r^2 + g3 r^3`` matching value, slope and curvature at ``e`` with ``F'(0) = 0``.
  F decreases on ``[0, R]`` exactly when ``6ce / (D(3e + D)) <= k <= 4c / D``.
* ``"wyvill"``: the Wyvill soft-object kernel ``a (1 - 22/9 q^2 + 17/9 q^4 - 4/9 q^6)``,
  ``q = r/R``, with ``a`` chosen so that ``F(e) = c``. Its stiffness follows from (c, e, R).

Kernels are packed into float64 rows (``KERNEL_WIDTH`` wide) so the Numba kernels in
:mod:`flesh.field` can evaluate them without Python objects.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from flesh.errors import SpecError

FAMILY_POLY = 0
FAMILY_WYVILL = 1
FAMILIES = {"poly": FAMILY_POLY, "wyvill": FAMILY_WYVILL}

# Packed row: [family, c, e, k, R, p0, p1, p2, p3, p4, inv]
#   poly:   p0 = 4c - kD, p1 = kD - 3c, p2 = g0, p3 = g2, p4 = g3, inv = 1 / D (D = R - e)
#   wyvill: p0 = a, inv = 1 / R
# (inv: the compiled evaluator multiplies instead of dividing, twice per evaluation)
KERNEL_WIDTH = 11


@dataclass(frozen=True)
class Kernel:
    """A field function F with its controls.

    Attributes:
        family: ``"poly"`` or ``"wyvill"``.
        c: isovalue of the layer (dimensionless field units).
        e: thickness in m: ``F(e) = c``.
        R: radius of influence in m: ``F(r) = 0`` for ``r >= R``.
        k: stiffness ``-F'(e)`` in field units per m (for ``"wyvill"`` derived from c, e, R).
    """

    family: str
    c: float
    e: float
    R: float
    k: float

    def packed(self) -> np.ndarray:
        """The kernel as one float64 row of width ``KERNEL_WIDTH`` for the compiled kernels."""
        row = np.zeros(KERNEL_WIDTH)
        row[:5] = (FAMILIES[self.family], self.c, self.e, self.k, self.R)
        if self.family == "poly":
            D = self.R - self.e
            row[5:10] = _poly_coefficients(self.c, self.e, self.k, D)
            row[10] = 1.0 / D
        else:
            row[5] = self.c / _wyvill_shape(self.e / self.R)
            row[10] = 1.0 / self.R
        return row

    def value(self, r: np.ndarray) -> np.ndarray:
        """F(r) for an array of distances r (m); r < 0 is treated as 0."""
        v, _ = evaluate(self.packed(), np.asarray(r, dtype=float))
        return v

    def derivative(self, r: np.ndarray) -> np.ndarray:
        """F'(r) in field units per m."""
        _, d = evaluate(self.packed(), np.asarray(r, dtype=float))
        return d

    def stiffness_range(self) -> tuple[float, float]:
        """Feasible (k_min, k_max) of the poly family for this (c, e, R)."""
        return poly_stiffness_range(self.c, self.e, self.R)


def poly_stiffness_range(c: float, e: float, R: float) -> tuple[float, float]:
    """Stiffness values for which the poly kernel decreases on [0, R] (module docstring)."""
    D = R - e
    return 6.0 * c * e / (D * (3.0 * e + D)), 4.0 * c / D


def _poly_coefficients(c: float, e: float, k: float, D: float) -> tuple[float, ...]:
    a_out = 4.0 * c - k * D
    b_out = k * D - 3.0 * c
    q = (6.0 * k * D - 12.0 * c) / D**2  # F''(e) from the outer piece
    g3 = (q * e + k) / (3.0 * e**2)
    g2 = (q - 6.0 * g3 * e) / 2.0
    g0 = c - g2 * e**2 - g3 * e**3
    return a_out, b_out, g0, g2, g3


def _wyvill_shape(q: float) -> float:
    q2 = q * q
    return 1.0 - 22.0 / 9.0 * q2 + 17.0 / 9.0 * q2 * q2 - 4.0 / 9.0 * q2 * q2 * q2


def make_kernel(
    family: str = "poly",
    *,
    c: float = 0.5,
    e: float,
    R: float | None = None,
    k: float | None = None,
    name: str = "kernel",
) -> Kernel:
    """Build and check a kernel.

    Args:
        family: ``"poly"`` (C2, stiffness control) or ``"wyvill"`` (soft objects).
        c: isovalue, > 0.
        e: thickness in m, > 0.
        R: radius of influence in m, > e. Default ``2 e``.
        k: stiffness ``-F'(e)``; poly only; default ``2 c / (R - e)`` (always feasible).
        name: the owner's name, used in error messages.

    Raises:
        SpecError: unknown family, non-finite or non-positive values, ``R <= e``, ``k`` outside
            the family's feasible range, or ``k`` given for the Wyvill family.
    """
    if family not in FAMILIES:
        raise SpecError(f"{name}: kernel family must be one of {sorted(FAMILIES)}, got {family!r}")
    R = 2.0 * e if R is None and _finite_positive(e) else R
    for label, val in (("c", c), ("e", e), ("R", R)):
        if not _finite_positive(val):
            raise SpecError(f"{name}: kernel {label} must be a finite number > 0, got {val!r}")
    c, e, R = float(c), float(e), float(R)
    if R <= e:
        raise SpecError(f"{name}: radius of influence R must be > thickness e={e:g}, got R={R:g}")
    if family == "wyvill":
        if k is not None:
            raise SpecError(f"{name}: the wyvill family derives k from (c, e, R); got k={k!r}")
        a = c / _wyvill_shape(e / R)
        q = e / R
        dshape = (-44.0 / 9.0 * q + 68.0 / 9.0 * q**3 - 24.0 / 9.0 * q**5) / R
        return Kernel("wyvill", c, e, R, float(-a * dshape))
    kmin, kmax = poly_stiffness_range(c, e, R)
    if k is None:
        k = 2.0 * c / (R - e)
    if not (isinstance(k, (int, float)) and math.isfinite(k)) or not (kmin <= k <= kmax):
        raise SpecError(
            f"{name}: stiffness k must lie in [{kmin:.6g}, {kmax:.6g}] for c={c:g}, e={e:g}, "
            f"R={R:g} (else F is not decreasing), got k={k!r}"
        )
    return Kernel("poly", c, e, R, float(k))


def _finite_positive(v: object) -> bool:
    return isinstance(v, (int, float, np.floating)) and math.isfinite(v) and v > 0


def evaluate(row: np.ndarray, r: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Vectorised F(r), F'(r) of one packed kernel (the reference for the compiled code).

    Args:
        row: (KERNEL_WIDTH,) packed kernel.
        r: (...) distances in m (already translated by eps).

    Returns:
        (value, derivative) arrays shaped like ``r``.
    """
    r = np.maximum(np.asarray(r, dtype=float), 0.0)
    R = row[4]
    val = np.zeros_like(r)
    der = np.zeros_like(r)
    inside = r < R
    if int(row[0]) == FAMILY_POLY:
        e = row[2]
        D = R - e
        outer = inside & (r >= e)
        s = (R - r[outer]) / D
        val[outer] = row[5] * s**3 + row[6] * s**4
        der[outer] = -(3.0 * row[5] * s**2 + 4.0 * row[6] * s**3) / D
        inner = r < e
        ri = r[inner]
        val[inner] = row[7] + row[8] * ri**2 + row[9] * ri**3
        der[inner] = 2.0 * row[8] * ri + 3.0 * row[9] * ri**2
    else:
        q = r[inside] / R
        q2 = q * q
        val[inside] = row[5] * (1.0 - 22.0 / 9.0 * q2 + 17.0 / 9.0 * q2**2 - 4.0 / 9.0 * q2**3)
        der[inside] = (
            row[5] * (-44.0 / 9.0 * q + 68.0 / 9.0 * q**3 - 24.0 / 9.0 * q**5) / R
        )
    return val, der

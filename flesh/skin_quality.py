"""Triangle quality of a skin: is the mesh, not only its vertices, on the isosurface?

A tracked skin (:class:`flesh.polygonize.TrackedSkin`) puts every vertex on ``f = c``, which
says nothing about the triangles between them: a triangle whose corners ride skeletons that
do not blend (a hand and a hip, section 5.1) stretches into a web when they part, with every
vertex still on the surface. This module measures what a viewer shows:

* **edge stretch**: each edge's length over its rest length (fixed topology only);
* **midpoint and centroid deviation**: the first-order distance ``|f - c| / |grad f|`` of
  every edge midpoint and triangle centroid from the isosurface, in units of the thickness e
  of the skeletons the corners are bound to (section 2.1: e is the skeleton's thickness);
* **bridges**: triangles joining vertices bound to groups that do not blend.

Must not import mujoco or rerun.
"""

from __future__ import annotations

import math
import weakref
from dataclasses import dataclass

import numba as nb
import numpy as np

from flesh.field import Layer, _part_fields_into, bundle_field
from flesh.field_batch import make_work
from flesh.layout import DEF_GROUP, DEF_HI, DEF_LO
from flesh.polygonize import sheet_bundle
from flesh.sheets import edges

# Bounds of a skin that holds up in a viewer (issue 13), checked by the tests and warned
# about once per run by flesh.sim: an edge at most 2.5x its rest length, edge midpoints within
# 2 % of the thickness of the isosurface, and no triangle across groups that do not blend.
MAX_STRETCH = 2.5
MAX_MIDPOINT_DEVIATION = 0.02


@dataclass(frozen=True)
class SkinQuality:
    """Quality of one skin at one frame (all 0 for an empty mesh).

    Attributes:
        max_stretch: largest edge length over its rest length (0 without a rest mesh).
        max_midpoint: largest ``|f - c| / |grad f| / e`` at edge midpoints (thicknesses).
        max_centroid: the same at triangle centroids.
        bridges: triangles whose corners are bound to groups that do not blend.
    """

    max_stretch: float = 0.0
    max_midpoint: float = 0.0
    max_centroid: float = 0.0
    bridges: int = 0

    def worst(self, other: SkinQuality) -> SkinQuality:
        """The elementwise worse of two records (several parts, several frames)."""
        return SkinQuality(max(self.max_stretch, other.max_stretch),
                           max(self.max_midpoint, other.max_midpoint),
                           max(self.max_centroid, other.max_centroid),
                           self.bridges + other.bridges)

    def degraded(self) -> dict[str, str]:
        """The bounds (module constants) this record exceeds: field name -> readable phrase."""
        out = {}
        if self.max_stretch > MAX_STRETCH:
            out["max_stretch"] = (f"an edge stretched {self.max_stretch:.2f}x its rest length "
                                  f"(bound {MAX_STRETCH}x)")
        if self.max_midpoint > MAX_MIDPOINT_DEVIATION:
            out["max_midpoint"] = (f"an edge midpoint {_percent(self.max_midpoint)} % of the "
                                   f"thickness off the surface (bound "
                                   f"{100 * MAX_MIDPOINT_DEVIATION:.0f} %)")
        if self.bridges:
            out["bridges"] = f"{self.bridges} triangles join groups that do not blend"
        return out


def _percent(x: float) -> str:
    """``100 x`` with one decimal, or two where one would round it down onto the 2 % bound
    (a warning must not read "2.0 % (bound 2 %)")."""
    one = f"{100 * x:.1f}"
    return f"{100 * x:.2f}" if float(one) <= 100 * MAX_MIDPOINT_DEVIATION < 100 * x else one


def deviation(layer: Layer, part: int, points: np.ndarray, thickness: np.ndarray,
              sheet: np.ndarray | None = None,
              sheet_drops: np.ndarray | None = None,
              sheet_cuts: np.ndarray | None = None) -> np.ndarray:
    """First-order distance of points from the part's isosurface, in thicknesses.

    Args:
        layer: the layer at the current pose (deformations included).
        part: part index.
        points: (M, 3) world points, m.
        thickness: (M,) e of each point's skeleton, m.
        sheet: (M,) int64 the sheet each point belongs to, with ``sheet_drops`` (S, g) bool
            (:mod:`flesh.sheets`): distances from that sheet's isosurface. None: the part's.
        sheet_cuts: (S, g) bool the neighbourhoods each sheet's field is without (a tracked
            skin's ``sheet_cut``); None: none.

    Returns:
        (M,) ``|f - c| / |grad f| / thickness`` (inf where grad f vanishes off the surface).
    """
    pts = np.ascontiguousarray(points, dtype=float).reshape(-1, 3)
    th = np.broadcast_to(np.asarray(thickness, dtype=float), (len(pts),))
    if sheet is None:
        return _relative_distances(sheet_bundle(layer, part), pts, th)
    out = np.empty(len(pts))
    for k in np.unique(sheet):
        at = np.flatnonzero(sheet == k)
        out[at] = _relative_distances(
            sheet_bundle(layer, part, sheet_drops[k],
                         None if sheet_cuts is None else sheet_cuts[k]),
            np.ascontiguousarray(pts[at]), th[at])
    return out


def measure(layer: Layer, part: int, vertices: np.ndarray, faces: np.ndarray,
            vertex_skeleton: np.ndarray, rest_edges: np.ndarray | None = None,
            rest_length: np.ndarray | None = None, vertex_sheet: np.ndarray | None = None,
            sheet_drops: np.ndarray | None = None,
            sheet_cuts: np.ndarray | None = None) -> SkinQuality:
    """The quality of a part's skin (see the module docstring).

    Args:
        layer: the layer at the current pose.
        part: part index.
        vertices: (V, 3) world vertices, m.
        faces: (T, 3) int64.
        vertex_skeleton: (V,) int64 skeleton each vertex is bound to (its territory).
        rest_edges: (E, 2) the mesh's edges (:func:`flesh.sheets.edges`) when the topology
            is fixed.
        rest_length: (E,) their rest lengths, m; with ``rest_edges``.
        vertex_sheet: (V,) int64 sheet of each vertex, with ``sheet_drops`` (S, g) bool, for
            a skin made of separate sheets (:mod:`flesh.sheets`); an edge or triangle is
            measured against the sheet of its first vertex.
        sheet_cuts: (S, g) bool the neighbourhoods each sheet's field is without (a tracked
            skin's ``sheet_cut``); None: none.

    Returns:
        The record.
    """
    if not len(faces):
        return SkinQuality()
    v = np.ascontiguousarray(vertices, dtype=float)
    # writable: a read-only array (trimesh's faces) would compile the checks a second time
    f = np.require(faces, dtype=np.int64, requirements=("C", "W"))
    e_v = np.ascontiguousarray(layer.e[vertex_skeleton], dtype=float)
    E = np.ascontiguousarray(edges(f) if rest_edges is None else rest_edges, dtype=np.int64)
    stretch = 0.0
    if rest_length is not None and len(E):
        stretch = _max_stretch(v, E, np.ascontiguousarray(rest_length, dtype=float))
    # each edge and triangle against the sheet of its first vertex (one sheet: the part's)
    sheet = np.zeros(len(v), np.int64) if vertex_sheet is None else \
        np.ascontiguousarray(vertex_sheet, dtype=np.int64)
    n_sheets = int(sheet.max(initial=0)) + 1
    pts, th, at = _rows_by_sheet(v, E, f, sheet, e_v, n_sheets)
    fv, g = np.empty(len(pts)), np.empty((len(pts), 3))
    F = layer.part_bundle(part)
    rows = F.deform.rows
    W = _work(F, len(pts))
    for k in range(n_sheets):  # the sheet's midpoints and centroids in one batched call
        lo, hi = at[2 * k], at[2 * k + 2]
        if hi > lo:
            Fk = F if vertex_sheet is None else _sheet_field(
                layer, part, F, sheet_drops[k], None if sheet_cuts is None else sheet_cuts[k])
            boxes = rows[Fk.gslot[rows[:, DEF_GROUP].astype(np.int64)] >= 0, DEF_LO:DEF_HI + 3]
            _part_fields_into(pts[lo:hi], Fk, np.ascontiguousarray(boxes), W, fv[lo:hi],
                              g[lo:hi])
    worst = _worst_by_row_set(fv, g, th, at, F.c)
    mid = cen = 0.0
    for k in range(n_sheets):  # NaN (or inf) wins, as in an array's max
        if at[2 * k] == at[2 * k + 2]:
            continue
        m, c = worst[2 * k], worst[2 * k + 1]
        mid = m if not m <= mid else mid
        cen = c if not c <= cen else cen
    groups = layer.skel_group[vertex_skeleton]
    blend = np.asarray(layer.graph.adjacency, dtype=np.bool_) | np.eye(
        len(layer.graph.adjacency), dtype=np.bool_)
    return SkinQuality(stretch, float(mid), float(cen),
                       _count_bridges(f, np.ascontiguousarray(groups, dtype=np.int64), blend))


@nb.njit(cache=True, _nrt=True, error_model="python")
def _max_stretch(v, E, rest):
    """The largest edge length over its rest length (NaN wins, as in an array's max)."""
    out = 0.0
    for r in range(E.shape[0]):
        a, b = E[r, 0], E[r, 1]
        dx, dy, dz = v[a, 0] - v[b, 0], v[a, 1] - v[b, 1], v[a, 2] - v[b, 2]
        q = math.sqrt(dx * dx + dy * dy + dz * dz) / max(rest[r], 1e-300)
        if not q <= out:
            out = q
            if math.isnan(q):
                return q
    return out


_WORK: dict = {}  # the batched field's scratch of the last shapes measured (_work)
_SHEETS: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()
"""layer -> (its blending graph, {(part, drop, cut): a sheet's (slot, gslot, adj)})"""


def _work(F, rows: int):
    """The batched field's scratch (:func:`flesh.field_batch.make_work`) for ``rows``
    points of the bundle ``F``, kept between calls of the same shapes (the kernels set
    every entry they read: :func:`flesh.field.bundle_field` makes a fresh one each call)."""
    key = (int(np.prod(F.layer.dims)), len(F.layer.prims), len(F.adj), rows)
    if key not in _WORK:
        _WORK.clear()
        _WORK[key] = make_work(*key)
    return _WORK[key]


def _sheet_field(layer: Layer, part: int, F, drop: np.ndarray, cut: np.ndarray | None):
    """:func:`flesh.polygonize.sheet_bundle` of one sheet, its slots and adjacency (which
    depend only on the layer's blending graph, the part and the sheet) made once per graph
    and put into the current part bundle ``F``."""
    graph, made = _SHEETS.get(layer, (None, None))
    if graph is not layer.graph:
        made = {}
        _SHEETS[layer] = (layer.graph, made)
    key = (part, np.asarray(drop, dtype=bool).tobytes(),
           None if cut is None else np.asarray(cut, dtype=bool).tobytes())
    hit = made.get(key)
    if hit is None:
        S = sheet_bundle(layer, part, drop, cut)
        hit = made[key] = (S.slot, S.gslot, S.adj)
    return F._replace(slot=hit[0], gslot=hit[1], adj=hit[2])


@nb.njit(cache=True, _nrt=True, error_model="python")
def _rows_by_sheet(v, E, T, sheet, e_v, n_sheets):
    """The edge midpoints (``0.5 (a + b)``) and triangle centroids (``(a + b + c) / 3``, as
    NumPy sums them) and the least thickness of their vertices, grouped by the sheet of the
    row's first vertex, each sheet's midpoints then its centroids, rows in their order within
    a group (a counting sort): ((R, 3) points, (R,) thicknesses, (2 n_sheets + 1,) starts:
    sheet k's midpoints at ``[at[2k], at[2k + 1])``, its centroids up to ``at[2k + 2]``)."""
    at = np.zeros(2 * n_sheets + 1, np.int64)
    for r in range(E.shape[0]):
        at[2 * sheet[E[r, 0]] + 1] += 1
    for r in range(T.shape[0]):
        at[2 * sheet[T[r, 0]] + 2] += 1
    for s in range(2 * n_sheets):
        at[s + 1] += at[s]
    fill = at[:2 * n_sheets].copy()
    R = E.shape[0] + T.shape[0]
    pts = np.empty((R, 3))
    th = np.empty(R)
    for r in range(E.shape[0]):
        a, b = E[r, 0], E[r, 1]
        j = fill[2 * sheet[a]]
        fill[2 * sheet[a]] += 1
        th[j] = min(e_v[a], e_v[b])
        for d in range(3):
            pts[j, d] = 0.5 * (v[a, d] + v[b, d])
    for r in range(T.shape[0]):
        a, b, c = T[r, 0], T[r, 1], T[r, 2]
        j = fill[2 * sheet[a] + 1]
        fill[2 * sheet[a] + 1] += 1
        th[j] = min(min(e_v[a], e_v[b]), e_v[c])
        for d in range(3):
            pts[j, d] = (v[a, d] + v[b, d] + v[c, d]) / 3.0
    return pts, th, at


@nb.njit(cache=True, error_model="numpy", _nrt=True)
def _worst_by_row_set(fv, g, th, at, c):
    """Per row set ``[at[s], at[s + 1])`` the largest ``|f - c| / |grad f| / thickness``
    (:func:`_relative_distances` then :func:`_worst`: inf where grad f vanishes off the
    surface, 0 for an empty set, NaN if any is NaN), (S,)."""
    out = np.zeros(at.shape[0] - 1)
    for s in range(at.shape[0] - 1):
        worst = 0.0
        for i in range(at[s], at[s + 1]):
            d = abs(fv[i] - c)
            gn = math.sqrt(g[i, 0] * g[i, 0] + g[i, 1] * g[i, 1] + g[i, 2] * g[i, 2])
            if gn > 0.0:
                r = d / gn
            else:
                r = 0.0 if d == 0.0 else math.inf
            r = r / th[i]
            if math.isnan(r):
                worst = r
                break
            if i == at[s] or r > worst:
                worst = r
        out[s] = worst
    return out


@nb.njit(cache=True, _nrt=True, error_model="python")
def _count_bridges(T, groups, blend):
    """How many triangles join vertices whose groups do not blend
    (:func:`flesh.sheets.bridge_faces`' count; ``blend`` (G, G) bool, its diagonal set)."""
    n = 0
    for r in range(T.shape[0]):
        a, b, c = groups[T[r, 0]], groups[T[r, 1]], groups[T[r, 2]]
        if not (blend[a, b] and blend[b, c] and blend[c, a]):
            n += 1
    return n


def _relative_distances(F, pts: np.ndarray, thickness: np.ndarray) -> np.ndarray:
    """``|f - c| / |grad f| / thickness`` at points (M, 3) of the field bundle ``F`` (inf
    where grad f vanishes off the surface), through the batched field: the one evaluation
    :func:`deviation` and :func:`measure` share."""
    fv, g = bundle_field(F, np.ascontiguousarray(pts, dtype=float))
    gn = np.sqrt(g[:, 0] * g[:, 0] + g[:, 1] * g[:, 1] + g[:, 2] * g[:, 2])
    d = np.abs(fv - F.c)
    with np.errstate(divide="ignore", invalid="ignore"):
        r = np.where(gn > 0.0, d / gn, np.where(d == 0.0, 0.0, np.inf))
    return r / thickness


def _worst(r: np.ndarray) -> float:
    """The largest of ``r`` (0 for none), NaN if any is NaN (a NaN state must show)."""
    return float(np.max(r)) if len(r) else 0.0

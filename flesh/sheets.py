"""The rest mesh of a tracked skin where groups that do not blend touch: one sheet each.

A part's surface is one isosurface of ``f = max_a sum_{b in N[a]} s_b`` (section 5.1). Where
two groups that do not blend touch at rest (a hand on a hip, two thighs, and a forearm beside
the pelvis, whose fields sum in the upper arm's neighbourhood), marching cubes of the part
joins them, and a tracked skin (fixed topology) keeps those triangles: they stretch into
webs when the groups part. Here the rest mesh is rebuilt so that each group keeps its own
closed sheet against the groups it *conflicts* with (the non-blending groups the plain mesh
joined it to): a grid cell owned by group a is polygonized from the field with a's conflict
partners removed (:func:`variant_field`), so a's sheet continues through the partner's
solid instead of merging with it. The two sheets overlap at rest; once the contact
deformation acts (section 3) they meet on the contact surface, and they separate cleanly.

Cells of one variant share grid values with their neighbours of the same variant, so the
sheets are watertight within a variant; at a seam between variants (a hand and a forearm
with different partners) vertices are welded by the grid edge they lie on, which holds as
long as the variants agree in sign at the seam's grid points (a partner's field that
changes the surface by less than a cell there). :func:`separate` reports the open edges.

Must not import mujoco or rerun.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import numba as nb
import numpy as np
from skimage.measure import marching_cubes

from flesh.field import Layer, blended_max

log = logging.getLogger(__name__)

_NEWTON_ITERS = 8  # rest projection onto a variant: marching-cubes vertices are < 1 cell off
_MAX_STEP_REL = 0.5  # a Newton step moves at most this many thicknesses


@dataclass(frozen=True)
class Sheets:
    """A rest mesh of separate sheets, bound for :class:`flesh.polygonize.TrackedSkin`.

    Attributes:
        vertices: (V, 3) world rest vertices on their variant's isosurface, m.
        normals: (V, 3) outward unit normals of their variant's field.
        faces: (T, 3) int64, outward winding.
        skeleton: (V,) int64 skeleton each vertex is bound to (its territory among the
            skeletons its variant keeps).
        sheet: (V,) int64 the sheet (row of ``drops``) each vertex follows.
        drops: (S, g) bool: the groups each sheet's field is without (:func:`variant_field`).
        conflicts: (g, g) bool over the part's groups: the pairs given separate sheets.
        open_edges: edges used by one triangle (0 for a closed mesh).
        cuts: (S, g) bool: the neighbourhoods (section 5.1) each sheet's field is without
            (:func:`cut_neighbourhoods`); None: none.
    """

    vertices: np.ndarray
    normals: np.ndarray
    faces: np.ndarray
    skeleton: np.ndarray
    sheet: np.ndarray
    drops: np.ndarray
    conflicts: np.ndarray
    open_edges: int
    cuts: np.ndarray | None = None

    def cut(self, k: int) -> np.ndarray | None:
        """Sheet k's cut neighbourhoods, (g,) bool, or None."""
        return None if self.cuts is None else self.cuts[k]


def edges(faces: np.ndarray) -> np.ndarray:
    """Unique undirected edges of a triangle mesh, (E, 2) int64 with ``a < b``, sorted."""
    f = np.asarray(faces, dtype=np.int64).reshape(-1, 3)
    e = np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]])
    if not len(e):
        return e
    e.sort(axis=1)
    n = int(e.max()) + 1
    key = np.unique(e[:, 0] * n + e[:, 1])  # one int64 per edge: 20x faster than axis=0
    return np.stack([key // n, key % n], axis=1)


def bridge_faces(faces: np.ndarray, vertex_group: np.ndarray,
                 adjacency: np.ndarray) -> np.ndarray:
    """Which triangles join vertices bound to groups that do not blend.

    Args:
        faces: (T, 3) int64.
        vertex_group: (V,) int64 group of each vertex's skeleton.
        adjacency: (G, G) bool, the blending graph's (groups blend with themselves here).

    Returns:
        (T,) bool.
    """
    f = np.asarray(faces, dtype=np.int64).reshape(-1, 3)
    g = vertex_group[f]
    blend = np.asarray(adjacency, dtype=bool) | np.eye(len(adjacency), dtype=bool)
    return ~(blend[g[:, 0], g[:, 1]] & blend[g[:, 1], g[:, 2]] & blend[g[:, 2], g[:, 0]])


def conflicts(layer: Layer, part: int, vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Non-blending group pairs of a part that a mesh joins by a triangle.

    Args:
        layer: the layer; part: part index.
        vertices: (V, 3) world vertices, m; faces: (T, 3) int64.

    Returns:
        (g, g) bool over the part's groups (``part.groups`` order), symmetric.
    """
    p = layer.parts[part]
    g = len(p.groups)
    out = np.zeros((g, g), dtype=bool)
    if not len(faces):
        return out
    local = np.full(layer.graph.n_groups, -1, dtype=np.int64)
    local[p.groups] = np.arange(g)
    sk = layer.territories(vertices, part)
    sk = np.where(sk < 0, p.skeletons[0], sk)
    vg = local[layer.skel_group[sk]]
    blend = p.closed_adjacency > 0
    bad = bridge_faces(faces, vg, blend)
    for tri in vg[faces[bad]]:
        for i in range(3):
            a, b = tri[i], tri[(i + 1) % 3]
            if not blend[a, b]:
                out[a, b] = out[b, a] = True
    return out


def exclusions(conflict: np.ndarray, closed_adjacency: np.ndarray) -> np.ndarray:
    """Which groups each group's sheet is polygonized without.

    A group drops its own conflict partners and those of its blending neighbours (so the
    sheets of a hand and its forearm, which both lie against the hip, are cut from one
    field at the wrist), never a group it blends with.

    Returns:
        (g, g) bool: row a is the set of groups removed from a's variant field.
    """
    blend = closed_adjacency > 0
    nb = blend & ~np.eye(len(blend), dtype=bool)
    ex = conflict | ((nb.astype(np.int64) @ conflict.astype(np.int64)) > 0)
    return ex & ~blend


def cut_neighbourhoods(conflict: np.ndarray, closed_adjacency: np.ndarray,
                       drop: np.ndarray) -> np.ndarray:
    """The neighbourhoods a sheet's field is without: those that would sum both groups of a
    conflict pair the sheet keeps.

    The shoulders blend with the torso and with an upper arm, which touch without blending;
    the shoulders' sheet keeps all three, and its own neighbourhood (section 5.1) sums them
    all, while the torso's sheet is cut from the arm and the arm's from the torso: the
    sheets would step apart where they meet by the missing group's whole field. Without
    that neighbourhood the shoulders' field is the larger of the two blends (``S + max(T,
    A)``), which is the torso's sheet's where the torso dominates and the arm's where the arm
    does.

    Args:
        conflict: (g, g) bool pairs given separate sheets (:func:`conflicts`).
        closed_adjacency: (g, g) the part's. drop: (g,) bool the sheet's dropped groups.

    Returns:
        (g,) bool: neighbourhood a is removed.
    """
    member = (closed_adjacency > 0) & ~np.asarray(drop, dtype=bool)[:, None]  # (b, a)
    m = member.astype(np.int64)
    # pairs (i, j) of kept members of N[a] in conflict: sum_ij m[i,a] C[i,j] m[j,a] > 0
    return np.einsum("ia,ij,ja->a", m, conflict.astype(np.int64), m) > 0


def sheet_adjacency(closed_adjacency: np.ndarray, cut: np.ndarray | None) -> np.ndarray:
    """The closed adjacency a sheet's field blends with: the cut neighbourhoods' columns
    zeroed (:func:`cut_neighbourhoods`), (g, g) float64."""
    adj = np.array(closed_adjacency, dtype=np.float64)
    if cut is not None:
        adj[:, np.asarray(cut, dtype=bool)] = 0.0
    return np.ascontiguousarray(adj)


def variant_field(sums: np.ndarray, closed_adjacency: np.ndarray,
                  drop: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Section 5.1's blended max with some groups' own sums removed.

    Args:
        sums: (M, g) each group's own field sum at M points.
        closed_adjacency: (g, g) the part's.
        drop: (g,) bool, groups whose sums are removed.

    Returns:
        ((M,) values, (M,) int64 predominant neighbourhood index: the first on a tie).
    """
    s = np.ascontiguousarray(sums, dtype=np.float64).reshape(len(sums), -1)
    val = np.empty(len(s))
    arg = np.empty(len(s), dtype=np.int64)
    _variant_into(s, np.ascontiguousarray(closed_adjacency, dtype=np.float64),
                  np.ascontiguousarray(drop, dtype=np.bool_), val, arg)
    return val, arg


@nb.njit(cache=True, _nrt=True, error_model="python")
def _variant_into(sums, adj, drop, val, arg):
    # per point, only the kept groups with a non-zero sum enter (most points see one or two)
    g = sums.shape[1]
    nz = np.empty(g, dtype=np.int64)
    for m in range(sums.shape[0]):
        k = np.int64(0)  # not Literal[int](0): one specialisation of blended_max
        for b in range(g):
            if sums[m, b] != 0.0 and not drop[b]:
                nz[k] = b
                k += 1
        val[m], arg[m] = blended_max(sums[m], adj, nz, k)


def restricted_field(layer: Layer, part: int, points: np.ndarray, drop: np.ndarray,
                     cut: np.ndarray | None = None):
    """f and grad f (deformations included) of a sheet's field, the part's without the
    groups ``drop`` (g,) bool and the neighbourhoods ``cut`` (g,) bool
    (:func:`cut_neighbourhoods`), at world points (M, 3): (M,), (M, 3)."""
    p = layer.parts[part]
    vals, grads, _ = layer.group_sums(points, p.groups)
    adj = sheet_adjacency(p.closed_adjacency, cut)
    f, a = variant_field(vals, adj, drop)
    w = adj[:, a].T * ~drop[None, :]
    return f, np.einsum("mg,mgk->mk", w, grads)


def _edge_keys(verts: np.ndarray, shape: tuple[int, int, int]) -> np.ndarray:
    """One key per grid edge (or grid point) a marching-cubes vertex lies on, (V,) int64.

    Marching-cubes vertices (index space) have integer coordinates but along one axis.
    """
    fl = np.floor(verts).astype(np.int64)
    frac = verts - fl
    axis = np.where(frac[:, 0] > 0, 0, np.where(frac[:, 1] > 0, 1, np.where(frac[:, 2] > 0,
                                                                           2, 3)))
    return ((fl[:, 0] * shape[1] + fl[:, 1]) * shape[2] + fl[:, 2]) * 4 + axis


SNAP = 0.12  # a marching-cubes vertex closer than this (of its grid edge) to a grid point
# moves onto it: marching cubes otherwise leaves slivers whose edges are a tiny fraction of
# a cell, and an edge's stretch against rest means nothing on them


def snap(vol: np.ndarray, t: float = SNAP) -> np.ndarray:
    """Set to 0 the grid values whose marching-cubes vertices would lie within ``t`` of an
    edge's length from them, so those vertices meet at the grid point (and weld there).

    Args:
        vol: (n0, n1, n2) values minus the isovalue.

    Returns:
        A copy with those values 0.
    """
    out = vol.copy()
    near = np.zeros(vol.shape, dtype=bool)
    for ax in range(3):
        a = np.moveaxis(vol, ax, 0)
        v0, v1 = a[:-1], a[1:]
        cross = (v0 > 0) != (v1 > 0)
        with np.errstate(divide="ignore", invalid="ignore"):
            frac = v0 / (v0 - v1)  # where on the edge the vertex lies, from v0
        nm = np.moveaxis(near, ax, 0)
        nm[:-1] |= cross & (frac < t)
        nm[1:] |= cross & (frac > 1 - t)
    out[near] = 0.0
    return out


def _corner_sums(sums: np.ndarray) -> np.ndarray:
    """Each grid cell's group sums added over its 8 corners.

    Args:
        sums: (n0, n1, n2, g) group sums at the grid points.

    Returns:
        (n0-1, n1-1, n2-1, g).
    """
    c = np.zeros(tuple(n - 1 for n in sums.shape[:3]) + sums.shape[3:])
    for di in (0, 1):
        for dj in (0, 1):
            for dk in (0, 1):
                c += sums[di:di + c.shape[0], dj:dj + c.shape[1], dk:dk + c.shape[2]]
    return c


def _cell_owner(corner: np.ndarray, drop: np.ndarray) -> np.ndarray:
    """Owning group of each grid cell in a variant: the largest corner-summed group sum.

    Args:
        corner: (n0-1, n1-1, n2-1, g) corner-summed group sums (:func:`_corner_sums`).
        drop: (g,) bool groups removed in this variant.

    Returns:
        (n0-1, n1-1, n2-1) int64 local group index.
    """
    keep = np.nonzero(~drop)[0]
    if len(keep) == corner.shape[3]:
        return np.argmax(corner, axis=3)
    # argmax over the kept groups (the first on a tie, as over all with -inf elsewhere)
    return keep[np.argmax(corner[..., keep], axis=3)]


def separate(layer: Layer, part: int, origin: np.ndarray, h: float, n: np.ndarray,
             conflict: np.ndarray) -> Sheets:
    """Rebuild a part's rest mesh with one sheet per group against its conflict partners.

    Args:
        layer: the layer at rest.
        part: part index.
        origin, h, n: the grid (origin (3,) m, cell edge m, (3,) points per axis).
        conflict: (g, g) bool pairs to separate (:func:`conflicts`).

    Returns:
        The bound sheets (:class:`Sheets`).
    """
    p = layer.parts[part]
    A = p.closed_adjacency
    g = len(p.groups)
    shape = tuple(int(x) for x in n)
    ax = [origin[a] + np.arange(shape[a]) * h for a in range(3)]
    pts = np.stack(np.meshgrid(*ax, indexing="ij"), axis=-1).reshape(-1, 3)
    sums, _, _ = layer.group_sums(pts, p.groups)
    sums4 = sums.reshape(*shape, g)
    ex = exclusions(conflict, A)
    variants, var_of_group = np.unique(ex, axis=0, return_inverse=True)
    var_of_group = var_of_group.reshape(-1)
    cuts = np.array([cut_neighbourhoods(conflict, A, d) for d in variants])
    fields = [variant_field(sums, sheet_adjacency(A, c), d)[0].reshape(shape)
              for d, c in zip(variants, cuts, strict=True)]
    faces_all, keys_all, verts_all = [], [], []
    variant_of: list[np.ndarray] = []
    cut_of: list[np.ndarray] = []
    nraw = 0
    corner = _corner_sums(sums4)
    for v_id, drop in enumerate(variants):
        owner = _cell_owner(corner, drop)
        cells = var_of_group[owner] == v_id  # cells one of this sheet's groups owns
        if not cells.any():
            continue
        vol = snap((fields[v_id] - layer.c).astype(np.float32))
        if not (vol.max() > 0 > vol.min()):
            continue
        verts, faces, _, _ = marching_cubes(vol, 0.0, gradient_direction="ascent")
        cell = np.clip(np.floor(verts[faces].mean(axis=1)).astype(np.int64), 0,
                       np.array(owner.shape) - 1)
        faces = faces[cells[cell[:, 0], cell[:, 1], cell[:, 2]]]
        if not len(faces):
            continue
        # one vertex per (grid edge, variant): the first weld
        k = _edge_keys(verts, shape) * (len(variants) + 1) + len(variant_of)
        faces_all.append(faces.astype(np.int64) + nraw)
        keys_all.append(k)
        verts_all.append(verts.astype(np.float64))
        variant_of.append(drop)
        cut_of.append(cuts[v_id])
        nraw += len(verts)
    faces = np.concatenate(faces_all)
    keys = np.concatenate(keys_all)
    verts = np.concatenate(verts_all)
    used = np.unique(faces)
    uk, first, inv = np.unique(keys[used], return_index=True, return_inverse=True)
    remap = np.full(len(keys), -1, dtype=np.int64)
    remap[used] = inv.reshape(-1)
    faces = remap[faces]
    v = origin + verts[used[first]] * h
    var = uk % (len(variants) + 1)
    edge = uk // (len(variants) + 1)
    normals = np.zeros_like(v)
    skeleton = np.empty(len(v), dtype=np.int64)
    for v_id, drop in enumerate(variant_of):
        sel = np.nonzero(var == v_id)[0]
        if not len(sel):
            continue
        v[sel], normals[sel] = _project(layer, part, v[sel], drop, cut_of[v_id])
        keep_sk = np.concatenate([layer.graph.groups[p.groups[i]] for i in range(g)
                                  if not drop[i]])
        vals, _ = layer.skeleton_fields(v[sel], keep_sk)
        skeleton[sel] = keep_sk[np.argmax(vals, axis=1)]
    _unbridge(layer, part, v, faces, skeleton, var, variant_of)
    # the second weld: one grid edge's vertices of different variants become one where
    # their groups blend (a seam between sheets), and stay apart where they do not (two
    # sheets crossing one grid edge where they overlap)
    local = np.full(layer.graph.n_groups, -1, dtype=np.int64)
    local[p.groups] = np.arange(g)
    vg = local[layer.skel_group[skeleton]]
    blend = A > 0
    target = np.arange(len(v))
    start = np.concatenate([[0], np.nonzero(np.diff(edge))[0] + 1, [len(edge)]])
    for s0, s1 in zip(start[:-1], start[1:], strict=True):
        if s1 - s0 > 1:  # uk is sorted, so one edge's vertices are consecutive
            ids = np.arange(s0, s1)
            if np.all(blend[np.ix_(vg[ids], vg[ids])]):
                target[ids] = s0
    faces = target[faces]
    faces = faces[(faces[:, 0] != faces[:, 1]) & (faces[:, 1] != faces[:, 2])
                  & (faces[:, 2] != faces[:, 0])]
    keep_v = np.unique(faces)
    remap = np.full(len(v), -1, dtype=np.int64)
    remap[keep_v] = np.arange(len(keep_v))
    faces = remap[faces]
    v, normals, skeleton, var = v[keep_v], normals[keep_v], skeleton[keep_v], var[keep_v]
    open_edges = count_open_edges(faces)
    log.info("tracked skin of part %r: separate sheets for %d group pairs (%d variants), "
             "%d vertices, %d open edges", p.name, int(conflict.sum() // 2), len(variant_of),
             len(v), open_edges)
    return Sheets(v, normals, faces, skeleton, var.astype(np.int64), np.array(variant_of),
                  conflict, open_edges, np.array(cut_of))


def _unbridge(layer: Layer, part: int, v, faces, skeleton, var, variant_of) -> None:
    """Rebind, in place, the corners of triangles that join groups that do not blend.

    A sheet of a group that blends with two groups that do not blend with each other (the
    shoulders, with the chest and an upper arm) may bind a triangle's corners to both. Each
    corner of such a triangle is rebound to the skeleton, among the groups its sheet keeps
    that blend with every group of the triangle, whose field is largest there.
    """
    p = layer.parts[part]
    local = np.full(layer.graph.n_groups, -1, dtype=np.int64)
    local[p.groups] = np.arange(len(p.groups))
    blend = p.closed_adjacency > 0
    for _ in range(3):  # a rebinding can make a neighbouring triangle a bridge
        vg = local[layer.skel_group[skeleton]]
        bad = np.nonzero(bridge_faces(faces, vg, blend))[0]
        if not len(bad):
            return
        for tri in faces[bad]:
            common = np.all(blend[vg[tri]], axis=0)
            for corner in tri:
                ok = common & ~variant_of[var[corner]]
                if not ok.any():
                    continue
                keep_sk = np.concatenate([layer.graph.groups[p.groups[i]]
                                          for i in np.nonzero(ok)[0]])
                vals, _ = layer.skeleton_fields(v[corner][None], keep_sk)
                skeleton[corner] = keep_sk[np.argmax(vals[0])]
    log.info("part %r: %d triangles still join groups that do not blend", p.name,
             int(bridge_faces(faces, local[layer.skel_group[skeleton]], blend).sum()))


def _project(layer: Layer, part: int, x: np.ndarray, drop: np.ndarray,
             cut: np.ndarray | None = None):
    """Damped Newton onto a variant's isosurface (without the groups ``drop`` and the
    neighbourhoods ``cut``): (M, 3) points, (M, 3) normals."""
    c = layer.c
    e = float(layer.e[layer.parts[part].skeletons].min())
    x = x.copy()
    for _ in range(_NEWTON_ITERS):
        f, gr = restricted_field(layer, part, x, drop, cut)
        gg = np.maximum(np.einsum("ij,ij->i", gr, gr), 1e-300)
        step = ((f - c) / gg)[:, None] * gr
        ln = np.linalg.norm(step, axis=1)
        step *= np.minimum(1.0, _MAX_STEP_REL * e / np.maximum(ln, 1e-300))[:, None]
        x -= step
    _, gr = restricted_field(layer, part, x, drop, cut)
    return x, -gr / np.maximum(np.linalg.norm(gr, axis=1, keepdims=True), 1e-300)


REFINE = 0.015  # split an edge whose midpoint lies farther than this many thicknesses from its
# sheet's surface: half of flesh.skin_quality's 2 % bound, a margin for the motion (a split
# quarters an edge's chord error, L^2 / 8 r on a radius r)
REFINE_ROUNDS = 3  # rounds of splitting (each quarters the worst chord error)


def single(layer: Layer, part: int, vertices: np.ndarray, faces: np.ndarray) -> Sheets:
    """A part's plain rest mesh as one sheet: vertices projected onto the part's surface and
    bound to their territories (section 4.1), for :func:`refine`."""
    p = layer.parts[part]
    drop = np.zeros(len(p.groups), dtype=bool)
    v, normals = _project(layer, part, np.asarray(vertices, dtype=float), drop)
    sk = layer.territories(v, part) if len(v) else np.zeros(0, dtype=np.int64)
    sk = np.where(sk < 0, p.skeletons[0], sk)
    f = np.asarray(faces, dtype=np.int64)
    return Sheets(v, normals, f, sk, np.zeros(len(v), dtype=np.int64), drop[None],
                  np.zeros((len(drop), len(drop)), dtype=bool), count_open_edges(f))


def count_open_edges(faces: np.ndarray) -> int:
    """Edges of (T, 3) faces that only one triangle has."""
    f = np.asarray(faces, dtype=np.int64).reshape(-1, 3)
    if not len(f):
        return 0
    e = np.sort(np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]]), axis=1)
    n = int(e.max()) + 1
    _, counts = np.unique(e[:, 0] * n + e[:, 1], return_counts=True)  # as edges(): 50x faster
    return int(np.sum(counts == 1))


def midpoint_deviation(layer: Layer, part: int, s: Sheets, E: np.ndarray) -> np.ndarray:
    """First-order distance ``|f - c| / |grad f|`` of edge midpoints from the sheet of each
    edge's first vertex (as :func:`flesh.skin_quality.measure` takes it), in thicknesses of
    the thinner end's skeleton: (E,)."""
    x = 0.5 * (s.vertices[E[:, 0]] + s.vertices[E[:, 1]])
    sheet = s.sheet[E[:, 0]]
    out = np.empty(len(E))
    for k in np.unique(sheet):
        sel = sheet == k
        f, g = restricted_field(layer, part, x[sel], s.drops[k], s.cut(k))
        out[sel] = np.abs(f - layer.c) / np.maximum(np.linalg.norm(g, axis=1), 1e-300)
    return out / np.minimum(layer.e[s.skeleton[E[:, 0]]], layer.e[s.skeleton[E[:, 1]]])


def refine(layer: Layer, part: int, s: Sheets, tol: float = REFINE,
           rounds: int = REFINE_ROUNDS) -> Sheets:
    """Split the rest mesh's edges whose midpoints lie off the surface (chords across a thin
    foot or hand, where marching cubes' cells are too coarse for the curvature).

    Each marked edge gets a vertex at its midpoint projected onto the sheet of its first
    vertex, bound to whichever of the edge's two skeletons contributes more there (so a
    split never joins groups that do not blend); edges across a seam between sheets are
    left (their fields differ there, a split does not help). Each triangle is cut along its
    split edges (1, 2 or 4 triangles, winding kept), so the mesh stays conforming and closed
    where it was. Rounds repeat until no midpoint deviates more than ``tol`` thicknesses.

    Args:
        layer: the layer at rest. part: part index. s: the bound rest mesh.
        tol: midpoint deviation that marks an edge, thicknesses.
        rounds: at most this many rounds.

    Returns:
        The refined :class:`Sheets` (old vertices first, in their order).
    """
    v, nrm, f = s.vertices.copy(), s.normals.copy(), s.faces.copy()
    sk, sh = s.skeleton.copy(), s.sheet.copy()
    for _ in range(rounds):
        cur = Sheets(v, nrm, f, sk, sh, s.drops, s.conflicts, 0, s.cuts)
        E = edges(f)
        # not across a seam between sheets: there the two fields differ (a dropped group's
        # contribution), which no split within either sheet removes
        split = (midpoint_deviation(layer, part, cur, E) > tol) & (sh[E[:, 0]] == sh[E[:, 1]])
        if not split.any():
            break
        E = E[split]
        V = len(v)
        x = 0.5 * (v[E[:, 0]] + v[E[:, 1]])
        new_sh = sh[E[:, 0]]
        new_n = np.empty_like(x)
        for k in np.unique(new_sh):
            sel = new_sh == k
            x[sel], new_n[sel] = _project(layer, part, x[sel], s.drops[k], s.cut(k))
        pair = np.stack([sk[E[:, 0]], sk[E[:, 1]]], axis=1)
        cols = np.unique(pair)
        vals, _ = layer.skeleton_fields(x, cols)
        fa = vals[np.arange(len(x)), np.searchsorted(cols, pair[:, 0])]
        fb = vals[np.arange(len(x)), np.searchsorted(cols, pair[:, 1])]
        v = np.concatenate([v, x])
        nrm = np.concatenate([nrm, new_n])
        sk = np.concatenate([sk, np.where(fa >= fb, pair[:, 0], pair[:, 1])])
        sh = np.concatenate([sh, new_sh])
        f = _subdivide(f, E[:, 0] * (V + len(E)) + E[:, 1], V, V + len(E))
    out = Sheets(v, nrm, f, sk, sh, s.drops, s.conflicts, count_open_edges(f), s.cuts)
    log.info("part %r: rest mesh refined from %d to %d vertices (midpoints within %.3g of "
             "the thickness)", layer.parts[part].name, len(s.vertices), len(v), tol)
    return out


def _subdivide(faces: np.ndarray, keys: np.ndarray, first: int, stride: int) -> np.ndarray:
    """Cut triangles along their split edges: (T, 3) faces; ``keys`` (K,) sorted
    ``a * stride + b`` (a < b) of the split edges, whose new vertices are ``first + i``."""
    f = faces
    ab = np.stack([f, np.roll(f, -1, axis=1)], axis=2)  # (T, 3, 2): edges 01, 12, 20
    k = ab.min(axis=2) * stride + ab.max(axis=2)
    pos = np.clip(np.searchsorted(keys, k), 0, len(keys) - 1)
    m = np.where(keys[pos] == k, first + pos, -1)  # (T, 3) midpoint of edge i (i, i+1)
    count = (m >= 0).sum(axis=1)
    out = [f[count == 0]]
    # one split: rotate so it is edge 0 (a b), then (a m c), (m b c)
    sel = np.nonzero(count == 1)[0]
    if len(sel):
        r = np.argmax(m[sel] >= 0, axis=1)
        a, b, c = (_rot(f[sel], r, j) for j in (0, 1, 2))
        mm = m[sel, r]
        out += [np.stack([a, mm, c], 1), np.stack([mm, b, c], 1)]
    # two splits: rotate so the unsplit edge is edge 2 (c a): (m0 b m1), (a m0 m1), (a m1 c)
    sel = np.nonzero(count == 2)[0]
    if len(sel):
        r = (np.argmin(m[sel] >= 0, axis=1) + 1) % 3  # the edge after the unsplit one
        a, b, c = (_rot(f[sel], r, j) for j in (0, 1, 2))
        m0, m1 = _rot(m[sel], r, 0), _rot(m[sel], r, 1)
        out += [np.stack([m0, b, m1], 1), np.stack([a, m0, m1], 1), np.stack([a, m1, c], 1)]
    sel = np.nonzero(count == 3)[0]
    if len(sel):
        a, b, c = f[sel, 0], f[sel, 1], f[sel, 2]
        m0, m1, m2 = m[sel, 0], m[sel, 1], m[sel, 2]
        out += [np.stack(t, 1) for t in ((a, m0, m2), (m0, b, m1), (m2, m1, c), (m0, m1, m2))]
    return np.concatenate(out).astype(np.int64)


def _rot(a: np.ndarray, r: np.ndarray, j: int) -> np.ndarray:
    """Column ``(r + j) % 3`` of each row of a (n, 3) array."""
    return a[np.arange(len(a)), (r + j) % 3]

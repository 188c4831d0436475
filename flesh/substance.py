"""Soft substances (section 6): a particle system coated by point skeletons, with separation
and fusion through a time-varying blending graph.

This module owns three things:

* the **particle interactions** of the base structure, computed by flesh and applied through
  ``xfrc_applied`` (:meth:`Substance.forces`): a smooth spring-like pair force with a compact
  cutoff (attraction/repulsion) plus pairwise relative-velocity damping (friction). For two
  particles at distance r, along the unit vector u from j to i::

      F_i = k (r0 - r) w(r) u  -  mu w(r) (v_i - v_j),      w(r) = (1 - (r / rc)^2)^2, r < rc

  so the force repels below the rest distance r0, attracts between r0 and the cutoff rc and
  vanishes with zero slope at rc (no jolt when a bond breaks: a stretched piece tears off
  once its particles are farther than rc). Forces are equal and opposite (momentum is
  conserved). Only particles of one *part* (groups that blend) interact: chunks that have
  separated do not attract each other, they collide through the layer (section 3); after a
  fusion they bond again. Neighbours come from a compiled cell list rebuilt at every call
  (:func:`neighbour_pairs`, cells at least the cutoff wide), the forces from one compiled
  loop over the pairs (:func:`pair_forces`).
* **separation** (:meth:`Substance.separate`, at the render rate): the components of each
  particle group's surface. Two particles of a group are *connected* when the group's own
  field at the midpoint of the segment joining them is ``>= c`` (the surface encloses the
  midpoint). For two particles alone the field along the segment is smallest at the
  midpoint, so the test is exact for a pair and a close first-order test in a crowd
  (neighbours only add field: a pair whose own two contributions already reach c there is
  connected without evaluating the others). Candidate pairs are those closer than ``d_conn`` =
  ``2 F^-1(c / 2)``, the farthest distance at which two isolated particles still blend into
  one surface (beyond it the midpoint value is below c unless other particles lie between
  them, and then those particles form a chain of closer connected pairs). Inside a crowd
  the summed field reaches farther, so when these pairs leave several components the pairs
  up to ``2 R`` (beyond which the midpoint gets no field) that join two of them are tested
  too: a split is declared only when no particle pair of one piece and the other encloses
  its midpoint (consistent with contact: overlapping pieces are still one). A union-find
  over the connected pairs (:func:`_components`, compiled) gives the components; when a
  group has several, :meth:`flesh.blending.BlendingGraph.split` gives one group per
  component (largest first, keeping the name), so the blending lists shrink and chunks that
  come back together collide instead of blending.
* **fusion** (:meth:`Substance.fuse`, at every physics step; pieces that just tore apart
  must first lose contact once, so that a piece on the verge of tearing does not flicker
  between split and fused): when the compression force
  (the magnitude of the total contact force of a patch, N) across the contact surface
  between two particle groups exceeds the substance's fusion threshold, the two groups merge
  (:meth:`flesh.blending.BlendingGraph.merge`): their blending lists are merged and at the
  next step their fields blend. A threshold of 0 merges at first touch (Figure 9).

Particle-world contact: each particle body carries a small collision sphere that MuJoCo keeps
against the floor (``[contact].obstacles`` lists only the moving props, e.g. the pliers, so
the floor stays MuJoCo's and collides with the coated particle spheres through the spare
contype bit of :mod:`flesh.scene`); particle-particle contacts are off in MuJoCo (coated
geoms have ``contype = 0``) and are the pair forces above; props (pliers, plates) are flesh
obstacles whose contact forces reach the particles through the layer.

Volume preservation: the local volume controllers of section 4.2 (``[volume] enabled``) act
on each particle's skeleton; they are what keeps a fusion from inflating the substance.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass

import numba as nb
import numpy as np
from scipy.spatial import cKDTree

from flesh.errors import SpecError
from flesh.field import kernel_eval
from flesh.skeletons import prim_sdf
from flesh.spec import SubstanceSpec

log = logging.getLogger(__name__)

_PAIR_CELLS = 32  # cells per axis at most of the pair search (its cells are >= the cutoff)

_FUSION_EPS = 0.0  # a threshold of 0 fuses on any contact (force > 0)
# rc / r0 by default: below sqrt(2), so a cubic lattice at spacing r0 is at rest (diagonal
# neighbours would otherwise pull it together and the substance would shrink)
DEFAULT_CUTOFF = 1.35


# The parameters are parsed and checked by flesh.spec ([substance]); one record serves both.
SubstanceParams = SubstanceSpec


@dataclass(frozen=True)
class Event:
    """A change of the blending graph: ``kind`` is ``"split"`` or ``"fuse"``; ``groups`` the
    group names involved (after a split: the new groups; for a fusion: the two merged);
    ``force`` the compression force of a fusion, N."""

    kind: str
    groups: tuple[str, ...]
    force: float = 0.0


@nb.njit(cache=True, error_model="numpy", _nrt=True)
def pair_forces(pos, vel, pairs, k, r0, rc, mu):
    """Pair forces (module docstring) on every particle.

    Each pair's force is added to its first particle and, in a second pass, subtracted from
    its second, both in pair order (the sums of ``np.bincount`` over the pair list).

    Args:
        pos: (N, 3) world positions, m.
        vel: (N, 3) world linear velocities, m/s.
        pairs: (P, 2) int64 interacting pairs (i < j); pairs at rc or beyond add nothing.
        k: N/m; r0, rc: m; mu: N s/m.

    Returns:
        (N, 3) world forces, N.
    """
    n = pos.shape[0]
    f = np.zeros((pairs.shape[0], 3))
    keep = np.zeros(pairs.shape[0], dtype=np.bool_)
    for m in range(pairs.shape[0]):
        i, j = pairs[m, 0], pairs[m, 1]
        dx, dy, dz = pos[i, 0] - pos[j, 0], pos[i, 1] - pos[j, 1], pos[i, 2] - pos[j, 2]
        r = math.sqrt(dx * dx + dy * dy + dz * dz)
        if not (r < rc and r > 1e-12):
            continue
        keep[m] = True
        q = r / rc
        w = (1.0 - q * q) ** 2
        a = k * (r0 - r) * w / r
        b = mu * w
        f[m, 0] = a * dx - b * (vel[i, 0] - vel[j, 0])
        f[m, 1] = a * dy - b * (vel[i, 1] - vel[j, 1])
        f[m, 2] = a * dz - b * (vel[i, 2] - vel[j, 2])
    plus = np.zeros((n, 3))
    minus = np.zeros((n, 3))
    for m in range(pairs.shape[0]):
        if keep[m]:
            for c in range(3):
                plus[pairs[m, 0], c] += f[m, c]
    for m in range(pairs.shape[0]):
        if keep[m]:
            for c in range(3):
                minus[pairs[m, 1], c] += f[m, c]
    return plus - minus


@nb.njit(cache=True, error_model="numpy", _nrt=True)
def neighbour_pairs(pos, part, rc):
    """The pairs (i < j) of particles of one part closer than rc, by a cell list.

    Args:
        pos: (N, 3) positions, m; part: (N,) int64 each particle's part (pairs across parts
            do not interact); rc: cutoff, m.

    Returns:
        (P, 2) int64 pairs, sorted by i then j.
    """
    n = pos.shape[0]
    if n < 2:
        return np.zeros((0, 2), dtype=np.int64)
    lo = np.empty(3)
    dims = np.empty(3, dtype=np.int64)
    h = rc
    for a in range(3):
        lo[a] = pos[:, a].min()
        h = max(h, (pos[:, a].max() - lo[a]) / (_PAIR_CELLS - 1))  # cells >= rc: 27 suffice
    for a in range(3):  # a NaN extent gives the most cells, each position clamped into one
        ext = (pos[:, a].max() - lo[a]) / h
        dims[a] = int(ext) + 1 if ext < _PAIR_CELLS else _PAIR_CELLS
    cell = np.empty(n, dtype=np.int64)
    for i in range(n):  # clamped: the cast of a NaN is undefined
        ci = min(max(int((pos[i, 0] - lo[0]) / h), 0), dims[0] - 1)
        cj = min(max(int((pos[i, 1] - lo[1]) / h), 0), dims[1] - 1)
        ck = min(max(int((pos[i, 2] - lo[2]) / h), 0), dims[2] - 1)
        cell[i] = (ci * dims[1] + cj) * dims[2] + ck
    ncell = dims[0] * dims[1] * dims[2]
    start = np.zeros(ncell + 1, dtype=np.int64)
    for i in range(n):
        start[cell[i] + 1] += 1
    for c in range(ncell):
        start[c + 1] += start[c]
    fill = start[:-1].copy()
    items = np.empty(n, dtype=np.int64)
    for i in range(n):  # increasing i within each cell
        items[fill[cell[i]]] = i
        fill[cell[i]] += 1
    rc2 = rc * rc
    out = np.empty((16 * n, 2), dtype=np.int64)
    m = 0
    nbr = np.empty(n, dtype=np.int64)
    for i in range(n):
        ci = cell[i] // (dims[1] * dims[2])
        cj = (cell[i] // dims[2]) % dims[1]
        ck = cell[i] % dims[2]
        cnt = 0
        for a in range(max(ci - 1, 0), min(ci + 2, dims[0])):
            for b in range(max(cj - 1, 0), min(cj + 2, dims[1])):
                for d in range(max(ck - 1, 0), min(ck + 2, dims[2])):
                    c = (a * dims[1] + b) * dims[2] + d
                    for t in range(start[c], start[c + 1]):
                        j = items[t]
                        if j <= i or part[j] != part[i]:
                            continue
                        dx = pos[i, 0] - pos[j, 0]
                        dy = pos[i, 1] - pos[j, 1]
                        dz = pos[i, 2] - pos[j, 2]
                        if dx * dx + dy * dy + dz * dz < rc2:
                            nbr[cnt] = j
                            cnt += 1
        nbr[:cnt].sort()
        if m + cnt > out.shape[0]:
            grown = np.empty((2 * out.shape[0] + cnt, 2), dtype=np.int64)
            grown[:m] = out[:m]
            out = grown
        for q in range(cnt):
            out[m, 0] = i
            out[m, 1] = nbr[q]
            m += 1
    return out[:m].copy()


# A pair's own two contributions at its midpoint must pass c by this relative margin to
# decide the link without the full field: it covers the rounding of the full sum, which adds
# the same two terms (and others >= 0) in another order.
_OWN_MARGIN_REL = 1e-9


@nb.njit(cache=True, _nrt=False, error_model="numpy")
def _components(n, pairs, lab):
    """Connected components of n nodes linked by ``pairs`` (P, 2) int64 (a union-find with
    path halving): ``lab`` (n,) out, each node's component, numbered 0, 1, ... in the order
    of their smallest nodes (as ``scipy.sparse.csgraph.connected_components``); returns
    the number of components."""
    for i in range(n):
        lab[i] = i
    for k in range(pairs.shape[0]):
        a, b = pairs[k, 0], pairs[k, 1]
        while lab[a] != a:
            lab[a] = lab[lab[a]]
            a = lab[a]
        while lab[b] != b:
            lab[b] = lab[lab[b]]
            b = lab[b]
        if a < b:
            lab[b] = a
        elif b < a:
            lab[a] = b
    nc = 0
    # a root is its component's smallest node and every parent is below its child, so a
    # node's parent is numbered before it (numbers stored as -1 - label until the end)
    for i in range(n):
        p = lab[i]
        if p == i:
            lab[i] = -1 - nc
            nc += 1
        else:
            lab[i] = lab[p]
    for i in range(n):
        lab[i] = -1 - lab[i]
    return nc


@nb.njit(cache=True, _nrt=False, error_model="numpy")
def _own_midpoint_fields(pairs, rows, skels, pos, prims, kern, eps, out):
    """The field of each pair's own two particles at its midpoint (a lower bound of the
    group's sum there: every kernel is >= 0), into ``out`` (P,).

    Args:
        pairs: (P, 2) int64 particle pairs (indices into ``rows``, ``skels``, ``pos``).
        rows: (N,) int64 each particle's point primitive in ``prims``; skels: (N,) its
            skeleton. pos: (N, 3) centres, m.
        prims, kern, eps: the packed layer (world frame).
    """
    for k in range(pairs.shape[0]):
        i, j = pairs[k, 0], pairs[k, 1]
        mx = 0.5 * (pos[i, 0] + pos[j, 0])
        my = 0.5 * (pos[i, 1] + pos[j, 1])
        mz = 0.5 * (pos[i, 2] + pos[j, 2])
        v = 0.0
        for a in (i, j):
            s = skels[a]
            row = kern[s]
            v += kernel_eval(row, prim_sdf(prims[rows[a]], mx, my, mz)[0] + row[2] - eps[s])[0]
        out[k] = v


def connect_distance(kernel) -> float:
    """``2 F^-1(c / 2)``: the largest distance at which two isolated particles blend (m)."""
    lo, hi = 0.0, float(kernel.R)
    half = 0.5 * kernel.c
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        if float(kernel.value(np.array([mid]))[0]) >= half:
            lo = mid
        else:
            hi = mid
    return 2.0 * lo


class Substance:
    """A soft substance on a layer (section 6).

    Args:
        layer: the implicit layer; the groups named in ``params.groups`` must hold point
            skeletons, each on its own body.
        params: :class:`SubstanceParams` (or any object with the same attributes).

    Attributes:
        bodies: (N,) int64 MuJoCo body ids of the particles.
        skeletons: (N,) int64 layer skeleton index of each particle.
        events: the :class:`Event` list, in order.

    Raises:
        SpecError: an unknown group, a group that is not made of point skeletons on distinct
            bodies, non-positive stiffness, a cutoff not above the rest distance.
    """

    def __init__(self, layer, params):
        g = layer.graph
        names = list(g.group_names)
        groups = tuple(params.groups) or tuple(names)
        sk = []
        for name in groups:
            if name not in names:
                raise SpecError(f"[substance].groups: unknown group {name!r}; groups are "
                                f"{names}")
            sk.extend(int(s) for s in g.groups[names.index(name)])
        sk = np.array(sorted(sk), dtype=np.int64)
        for s in sk:
            if layer.skeletons[s].kind != "point":
                raise SpecError(f"[substance]: skeleton {layer.names[s]!r} is a "
                                f"{layer.skeletons[s].kind}; particles must be point skeletons")
        self.skeletons = sk
        self.bodies = np.array([layer.skeletons[s].body for s in sk], dtype=np.int64)
        if len(set(self.bodies.tolist())) != len(sk) or np.any(self.bodies <= 0):
            raise SpecError("[substance]: every particle skeleton must ride its own body")
        self.is_particle = np.zeros(layer.n_skeletons, dtype=bool)
        self.is_particle[sk] = True
        self.local = -np.ones(layer.n_skeletons, dtype=np.int64)
        self.local[sk] = np.arange(len(sk))
        pos = self._positions(layer)
        r0 = float(params.rest)
        if r0 <= 0:
            if len(sk) < 2:
                raise SpecError("[substance].rest: 0 needs at least two particles")
            dist, _ = cKDTree(pos).query(pos, k=2)
            r0 = float(np.median(dist[:, 1]))
        rc = float(params.cutoff) if params.cutoff > 0 else DEFAULT_CUTOFF * r0
        if not (params.stiffness > 0 and math.isfinite(params.stiffness)):
            raise SpecError(f"[substance].stiffness: expected a number > 0 N/m, got "
                            f"{params.stiffness!r}")
        if rc <= r0:
            raise SpecError(f"[substance].cutoff: expected > rest = {r0:g} m, got {rc:g}")
        self.k = float(params.stiffness)
        self.r0 = r0
        self.rc = rc
        self.mu = float(params.friction)
        self.threshold = float(params.fusion_threshold)
        self.c = float(layer.c)
        self.d_conn = max(connect_distance(layer.skeletons[s].kernel) for s in sk)
        self.d_far = 2.0 * max(float(layer.skeletons[s].kernel.R) for s in sk)
        self.events: list[Event] = []
        self.n_splits = 0
        self.n_fusions = 0
        # pieces that just tore apart, as (skeleton, skeleton) representatives: they may not
        # fuse again before their contact has opened once (else a piece on the verge of
        # tearing flickers split/fuse every frame with a threshold of 0)
        self._torn: set[tuple[int, int]] = set()

    # -- state -----------------------------------------------------------------------------
    def _positions(self, layer) -> np.ndarray:
        """(N, 3) world centres of the particle skeletons (their point primitives), m."""
        rows = np.searchsorted(layer.prim_skel, self.skeletons)
        return np.ascontiguousarray(layer.prims[rows, 1:4])

    def _particle_groups(self, layer) -> list[int]:
        return [g for g, ids in enumerate(layer.graph.groups)
                if len(ids) and np.all(self.is_particle[ids])]

    def n_components(self, layer) -> int:
        """Number of particle groups (separate blending lists) in the layer's graph."""
        return len(self._particle_groups(layer))

    # -- base structure ----------------------------------------------------------------------
    def forces(self, pos, vel, layer=None) -> np.ndarray:
        """Attraction/repulsion and friction forces on the particles (module docstring).

        Args:
            pos: (N, 3) world positions of ``bodies`` (MuJoCo ``xipos``), m.
            vel: (N, 3) world linear velocities, m/s.
            layer: restrict interactions to particles of one part (default: the layer the
                substance was last given to :meth:`fuse` / :meth:`separate`).

        Returns:
            (N, 3) world forces, N.
        """
        pos = np.ascontiguousarray(pos, dtype=float)
        vel = np.ascontiguousarray(vel, dtype=float)
        layer = layer if layer is not None else getattr(self, "_layer", None)
        part = np.zeros(len(pos), dtype=np.int64) if layer is None else np.ascontiguousarray(
            layer.group_part[layer.skel_group[self.skeletons]], dtype=np.int64)
        pairs = neighbour_pairs(pos, part, self.rc)
        return pair_forces(pos, vel, pairs, self.k, self.r0, self.rc, self.mu)

    # -- time-varying blending graph ---------------------------------------------------------
    def components(self, layer, group: int) -> list[np.ndarray]:
        """Components of one particle group's surface, largest first (skeleton indices)."""
        ids = np.asarray(layer.graph.groups[group], dtype=np.int64)
        if len(ids) < 2:
            return [ids]
        pos = self._positions(layer)[self.local[ids]]
        tree = cKDTree(pos)
        n = len(ids)

        rows = np.searchsorted(layer.prim_skel, ids)

        def linked(pairs):
            if len(pairs) == 0:
                return pairs
            # the pair's own contributions decide most links (other particles only add
            # field); the group's whole sum is evaluated only where they fall short of c
            own = np.empty(len(pairs))
            _own_midpoint_fields(np.ascontiguousarray(pairs, dtype=np.int64), rows, ids, pos,
                                 layer.prims, layer.kern, layer.eps, own)
            sure = own >= self.c * (1.0 + _OWN_MARGIN_REL)
            test = np.nonzero(~sure)[0]
            if len(test):
                mid = 0.5 * (pos[pairs[test, 0]] + pos[pairs[test, 1]])
                vals, _, _ = layer.group_sums(mid, [group], deformed=False)
                sure[test] = vals[:, 0] >= self.c
            return pairs[sure]

        def label(pairs):
            lab = np.empty(n, dtype=np.int64)
            nc = _components(n, np.ascontiguousarray(pairs, dtype=np.int64).reshape(-1, 2), lab)
            return nc, lab

        edges = linked(tree.query_pairs(self.d_conn, output_type="ndarray"))
        nc, lab = label(edges)
        if nc > 1:
            # in a crowd the surface reaches farther than for an isolated pair: test the
            # longer pairs (up to 2 R, beyond which the midpoint gets no field) that join
            # different components found so far
            far = tree.query_pairs(self.d_far, output_type="ndarray")
            if len(far):
                far = linked(far[lab[far[:, 0]] != lab[far[:, 1]]])
                if len(far):
                    nc, lab = label(np.concatenate([edges.reshape(-1, 2), far]))
        comps = [ids[lab == c] for c in range(nc)]
        comps.sort(key=lambda c: (-len(c), int(c[0])))
        return comps

    def separate(self, layer) -> int:
        """Split every particle group whose surface broke into disconnected components.

        Returns:
            The number of new groups created (0: nothing broke).
        """
        self._layer = layer
        added = 0
        graph = layer.graph
        for g in self._particle_groups(layer):
            comps = self.components(layer, g)
            if len(comps) > 1:
                base = graph.group_names[g]
                g_new = graph.split(g, comps)
                new = (g_new.group_names[g],) + g_new.group_names[graph.n_groups:]
                reps = [int(c[0]) for c in comps]
                self._torn.update((min(x, y), max(x, y)) for x in reps for y in reps if x != y)
                graph = g_new
                layer.set_graph(graph)
                added += len(comps) - 1
                self.n_splits += 1
                self.events.append(Event("split", new))
                log.info("substance: %s split into %d components", base, len(comps))
        return added

    def _torn_pair(self, layer, a: int, b: int):
        sg = layer.skel_group
        for pair in self._torn:
            ga, gb = int(sg[pair[0]]), int(sg[pair[1]])
            if (ga, gb) in ((a, b), (b, a)):
                return pair
        return None

    def fuse(self, layer, patches) -> int:
        """Merge particle groups whose contact force exceeds the fusion threshold.

        Args:
            layer: the layer (layer index 0 of the patches).
            patches: this step's :class:`flesh.contact.ContactPatch` list.

        Returns:
            The number of fusions performed.
        """
        self._layer = layer
        todo = []
        touching = set()
        for p in patches:
            if p.side1[0] != "layer" or p.side2[0] != "layer":
                continue
            a, b = int(p.side1[2]), int(p.side2[2])
            ga, gb = layer.graph.groups[a], layer.graph.groups[b]
            if not (np.all(self.is_particle[ga]) and np.all(self.is_particle[gb])):
                continue
            force = float(np.linalg.norm(p.force))
            torn = self._torn_pair(layer, a, b)
            if torn is not None:
                touching.add(torn)
                continue
            if force > self.threshold + _FUSION_EPS:
                # remember the groups by a member skeleton: indices change as groups merge
                todo.append((int(ga[0]), int(gb[0]), force))
        self._torn &= touching  # pieces whose contact opened may fuse from now on
        n = 0
        for sa, sb, force in todo:
            a, b = int(layer.skel_group[sa]), int(layer.skel_group[sb])
            if a == b:
                continue
            names = (layer.graph.group_names[a], layer.graph.group_names[b])
            layer.set_graph(layer.graph.merge(a, b))
            self.n_fusions += 1
            n += 1
            self.events.append(Event("fuse", names, force))
            log.info("substance: %s and %s fused under %.3g N", *names, force)
        return n

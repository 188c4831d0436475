"""The blending graph (section 5.1) and its time-varying blending lists (section 6).

Skeletons are gathered into *groups*: the skeletons of one group always sum their fields.
The blending graph joins groups that blend; a group's blended field is the sum of its own
field and its neighbours' (its closed neighbourhood), and the value of the layer at P is the
*predominant* group's blended value (section 5.1: "select the predominant contribution from
those of groups of skeletons that blend together ... without summing the other field
contributions"), i.e. ``f(P) = max_a sum_{b in N[a]} s_b(P)``. That is continuous; as the paper
says, C1 is not guaranteed where the predominant group changes.

A *part* is a connected component of the graph: one surface, one skin mesh, one total volume.
Two groups that do not blend (not neighbours) collide (section 3) unless the pair is excluded,
whether they lie in one part (a hand and a belly joined through the arm) or in two.

For soft substances (section 6), the graph changes: :meth:`BlendingGraph.split` reduces the
blending lists when a group's surface breaks into disconnected components, and
:meth:`BlendingGraph.merge` fuses two groups under compression.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from flesh.errors import SpecError


@dataclass(frozen=True)
class BlendingGraph:
    """Groups of skeletons, which groups blend, which pairs never collide.

    Attributes:
        group_names: (G,) names.
        groups: G int64 arrays of skeleton indices (disjoint, covering every skeleton).
        adjacency: (G, G) bool, symmetric, False on the diagonal: groups that blend.
        exclude: (G, G) bool, symmetric: non-blending pairs that must not collide either.
        n_skeletons: number of skeletons in the layer.
    """

    group_names: tuple[str, ...]
    groups: tuple[np.ndarray, ...]
    adjacency: np.ndarray
    exclude: np.ndarray
    n_skeletons: int

    @property
    def n_groups(self) -> int:
        return len(self.groups)

    @property
    def skeleton_group(self) -> np.ndarray:
        """(n_skeletons,) int64 group index of each skeleton."""
        out = np.full(self.n_skeletons, -1, dtype=np.int64)
        for g, ids in enumerate(self.groups):
            out[ids] = g
        return out

    def parts(self) -> list[list[int]]:
        """Connected components of the graph: lists of group indices, in index order."""
        seen = np.zeros(self.n_groups, dtype=bool)
        out = []
        for start in range(self.n_groups):
            if seen[start]:
                continue
            stack, comp = [start], []
            seen[start] = True
            while stack:
                g = stack.pop()
                comp.append(g)
                for h in np.nonzero(self.adjacency[g])[0]:
                    if not seen[h]:
                        seen[h] = True
                        stack.append(int(h))
            out.append(sorted(comp))
        return out

    def contact_pairs(self) -> list[tuple[int, int]]:
        """Group pairs (a < b) that collide: not the same, not blending, not excluded."""
        G = self.n_groups
        a, b = np.nonzero(np.triu(~self.adjacency & ~self.exclude, k=1))
        return [(int(i), int(j)) for i, j in zip(a, b, strict=True) if i < G and j < G]

    def blending_list(self, skeleton: int) -> np.ndarray:
        """Skeletons whose fields blend with ``skeleton``'s (section 6's blending list)."""
        g = self.skeleton_group[skeleton]
        nb = np.concatenate([[g], np.nonzero(self.adjacency[g])[0]])
        return np.sort(np.concatenate([self.groups[int(h)] for h in nb]))

    # -- time-varying graph (section 6) -------------------------------------------------
    def split(self, group: int, components: Sequence[np.ndarray]) -> BlendingGraph:
        """Replace ``group`` by one group per component (a piece that broke away).

        The new groups keep the old group's neighbours; they do not blend with each other,
        so chunks that come back together collide instead of blending.

        Args:
            group: index of the group that broke.
            components: skeleton index arrays partitioning the group.
        """
        comps = [np.asarray(c, dtype=np.int64) for c in components]
        if len(comps) < 2:
            return self
        names = list(self.group_names)
        groups = list(self.groups)
        base = names[group]
        names[group] = f"{base}.0"
        groups[group] = comps[0]
        G0 = self.n_groups
        n_new = len(comps) - 1
        adj = np.zeros((G0 + n_new, G0 + n_new), dtype=bool)
        adj[:G0, :G0] = self.adjacency
        exc = np.zeros_like(adj)
        exc[:G0, :G0] = self.exclude
        for i, comp in enumerate(comps[1:]):
            names.append(f"{base}.{i + 1}")
            groups.append(comp)
            adj[G0 + i, :G0] = self.adjacency[group]
            adj[:G0, G0 + i] = self.adjacency[group]
            exc[G0 + i, :G0] = self.exclude[group]
            exc[:G0, G0 + i] = self.exclude[group]
        return BlendingGraph(tuple(names), tuple(groups), adj, exc, self.n_skeletons)

    def merge(self, a: int, b: int) -> BlendingGraph:
        """Fuse groups ``a`` and ``b`` into one (their blending lists merge, section 6)."""
        if a == b:
            return self
        a, b = min(a, b), max(a, b)
        keep = [g for g in range(self.n_groups) if g != b]
        groups = list(self.groups)
        groups[a] = np.sort(np.concatenate([groups[a], groups[b]]))
        adj = self.adjacency.copy()
        adj[a] |= adj[b]
        adj[:, a] |= adj[:, b]
        adj[a, a] = False
        exc = self.exclude.copy()
        exc[a] &= exc[b]
        exc[:, a] &= exc[:, b]
        idx = np.array(keep)
        return BlendingGraph(
            tuple(self.group_names[g] for g in keep),
            tuple(groups[g] for g in keep),
            adj[np.ix_(idx, idx)],
            exc[np.ix_(idx, idx)],
            self.n_skeletons,
        )


def build_graph(
    skeleton_names: Sequence[str],
    groups: Mapping[str, Iterable[str]] | None = None,
    blend: Iterable[tuple[str, str]] = (),
    exclude: Iterable[tuple[str, str]] = (),
) -> BlendingGraph:
    """Build a blending graph from names.

    Args:
        skeleton_names: names of the layer's skeletons, in index order.
        groups: group name -> skeleton names. Skeletons not listed get a group of their own
            named like the skeleton. ``None``: one group holding every skeleton (everything
            blends, one part).
        blend: pairs of group names that blend.
        exclude: pairs of group names that neither blend nor collide.

    Raises:
        SpecError: an unknown skeleton or group name, a skeleton in two groups, a pair naming
            the same group twice.
    """
    index = {n: i for i, n in enumerate(skeleton_names)}
    if len(index) != len(skeleton_names):
        dup = sorted({n for n in skeleton_names if list(skeleton_names).count(n) > 1})
        raise SpecError(f"blending graph: skeleton names must be unique, repeated: {dup}")
    if groups is None:
        groups = {"all": list(skeleton_names)}
    names, members = [], []
    owner: dict[int, str] = {}
    for gname, skels in groups.items():
        ids = []
        for s in skels:
            if s not in index:
                raise SpecError(
                    f"blending graph: group {gname!r} names unknown skeleton {s!r}; "
                    f"expected one of {sorted(index)[:12]}{'...' if len(index) > 12 else ''}"
                )
            i = index[s]
            if i in owner:
                raise SpecError(
                    f"blending graph: skeleton {s!r} is in groups {owner[i]!r} and {gname!r}; "
                    "expected exactly one"
                )
            owner[i] = gname
            ids.append(i)
        names.append(str(gname))
        members.append(np.array(sorted(ids), dtype=np.int64))
    for i, s in enumerate(skeleton_names):
        if i not in owner:
            if s in names:
                raise SpecError(f"blending graph: group name {s!r} clashes with a skeleton")
            names.append(s)
            members.append(np.array([i], dtype=np.int64))
    gindex = {n: g for g, n in enumerate(names)}
    G = len(names)

    def pairs(label, items):
        m = np.zeros((G, G), dtype=bool)
        for pair in items:
            if len(pair) != 2:
                raise SpecError(f"blending graph: {label} entries must be pairs, got {pair!r}")
            a, b = pair
            for x in (a, b):
                if x not in gindex:
                    raise SpecError(
                        f"blending graph: {label} pair {pair!r} names unknown group {x!r}; "
                        f"expected one of {sorted(gindex)}"
                    )
            if a == b:
                raise SpecError(f"blending graph: {label} pair {pair!r} names one group twice")
            m[gindex[a], gindex[b]] = m[gindex[b], gindex[a]] = True
        return m

    adj = pairs("blend", blend)
    exc = pairs("exclude", exclude)
    return BlendingGraph(tuple(names), tuple(members), adj, exc & ~adj, len(skeleton_names))

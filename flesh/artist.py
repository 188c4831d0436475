"""Artist meshes worn over the layer: a user's fixed-topology mesh with its UVs and material,
bound to the layer as the tracked skin binds its own mesh.

Owns loading the mesh (OBJ/GLB/PLY through trimesh, in the model's rest pose, world frame,
metres), the check that it encloses the layer at rest, and the binding. The binding *is*
:class:`flesh.polygonize.TrackedSkin` given the artist's vertices and faces: each vertex is
bound to its territory's skeleton (section 4.1), carried with it and projected onto the
deformed isosurface ``f = c`` every frame by the same compiled projection (contact surfaces
and bulges included, section 3); vertex order and faces never change, so the UVs hold.

Where groups that do not blend touch at rest (a hand against a thigh), a mesh that keeps
them apart has one surface for each, overlapping there: such a mesh is bound per sheet, as
the tracked skin's own rest mesh is (:mod:`flesh.sheets`). Each vertex follows the sheet
whose isosurface it lies on (the part's field without the groups that sheet is cut from) and
is bound within that sheet's groups, so no triangle rides two groups that do not blend.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import trimesh

from flesh import sheets
from flesh.errors import SceneError
from flesh.polygonize import DEFAULT_RESOLUTION, TrackedSkin, skin_part, surface_distance

__all__ = ["ENCLOSE_TOL_REL", "ArtistMesh", "ArtistSkin", "load_artist_mesh"]

log = logging.getLogger(__name__)

ENCLOSE_TOL_REL = 0.5
"""A rest vertex farther than this many thicknesses ``e`` (of its part's thinnest skeleton)
from the rest isosurface means the mesh does not wear the layer: it is reported (the vertex
is still projected, but its UVs land far from where the artist drew them)."""

SHEET_TIE_REL = 1e-3
"""Sheets whose isosurfaces pass within this many thicknesses of a vertex (of the nearest)
are its candidates (away from the contacts several sheets coincide)."""

_SHEET_ROUNDS = 4  # conflict pairs found by a binding are added and the sheets rebuilt


@dataclass(frozen=True)
class ArtistMesh:
    """A loaded artist mesh.

    Attributes:
        path: the file.
        vertices: (V, 3) float64 rest positions, world frame, m.
        faces: (F, 3) int64 triangles.
        uv: (V, 2) float64 texture coordinates, or None when the file has none.
        texture: (H, W, 3|4) uint8 base-colour image, or None.
        rgba: (4,) float in [0, 1], the material's base colour, or None.
    """

    path: Path
    vertices: np.ndarray
    faces: np.ndarray
    uv: np.ndarray | None = None
    texture: np.ndarray | None = None
    rgba: np.ndarray | None = None


def load_artist_mesh(path: str | Path) -> ArtistMesh:
    """Load an artist mesh (one triangle mesh; a scene's meshes are concatenated).

    Raises:
        SceneError: For a missing or unreadable file, or one with no triangles.
    """
    path = Path(path)
    if not path.is_file():
        raise SceneError(f"[render] mesh: {path}: no such file")
    try:
        # process=False: the artist's vertex order is the UVs' order
        mesh = trimesh.load(path, force="mesh", process=False)
    except Exception as e:  # noqa: BLE001 - trimesh raises many kinds for a bad file
        raise SceneError(f"[render] mesh: {path}: trimesh cannot read it: {e}") from e
    if not isinstance(mesh, trimesh.Trimesh) or len(mesh.faces) == 0:
        raise SceneError(f"[render] mesh: {path}: expected a triangle mesh, got no triangles")
    uv = texture = rgba = None
    visual = mesh.visual
    if isinstance(visual, trimesh.visual.TextureVisuals):
        if visual.uv is not None and len(visual.uv) == len(mesh.vertices):
            uv = np.asarray(visual.uv, dtype=np.float64)
        mat = visual.material
        image = getattr(mat, "image", None) or getattr(mat, "baseColorTexture", None)
        if image is not None:
            texture = np.asarray(image.convert("RGBA"), dtype=np.uint8)
        color = getattr(mat, "main_color", None)
        if color is not None:
            rgba = np.asarray(color, dtype=np.float64) / 255.0
    return ArtistMesh(path, np.asarray(mesh.vertices, dtype=np.float64),
                      np.asarray(mesh.faces, dtype=np.int64), uv, texture, rgba)


class ArtistSkin(TrackedSkin):
    """An artist mesh bound to one part of the layer (see the module docstring).

    Args:
        layer: the implicit layer, posed at rest.
        part: part index or name.
        mesh: the artist mesh, in the model's rest pose.
        resolution: marching cubes of the part's rest surface, which tells the groups that
            touch at rest without blending (:func:`bind_sheets`).

    Attributes:
        artist: the :class:`ArtistMesh` (its UVs index :attr:`vertices` as loaded).
        rest_distance: (V,) distance of each loaded vertex from the rest isosurface (of its
            sheet, when bound per sheet), m (first order, ``|f - c| / |grad f|``).
        encloses: True when every rest distance is within :data:`ENCLOSE_TOL_REL` thicknesses.
    """

    def __init__(self, layer, part, mesh: ArtistMesh, resolution: int = DEFAULT_RESOLUTION):
        self.artist = mesh
        p = layer.part(part)
        bound = bind_sheets(layer, p.index, mesh.vertices, mesh.faces, resolution)
        if bound is None:
            self.rest_distance = surface_distance(layer, p.index, mesh.vertices)
        else:  # from the vertex's own sheet
            self.rest_distance = np.empty(len(mesh.vertices))
            for k, drop in enumerate(bound.drops):
                sel = bound.sheet == k
                self.rest_distance[sel] = surface_distance(layer, p.index,
                                                           mesh.vertices[sel], drop,
                                                           bound.cut(k))
        tol = ENCLOSE_TOL_REL * float(layer.e[p.skeletons].min())
        far = int(np.sum(self.rest_distance > tol))
        self.encloses = far == 0
        if far:
            log.warning("%s: %d of %d vertices lie farther than %.3g m (%.2g thickness) from "
                        "the layer's rest surface (up to %.3g m): the mesh does not wear part "
                        "%r at rest", mesh.path, far, len(mesh.vertices), tol, ENCLOSE_TOL_REL,
                        float(self.rest_distance.max()), p.name)
        super().__init__(layer, p.index, vertices=mesh.vertices, faces=mesh.faces,
                         project_rest=True, sheets=bound)
        self._material = None  # the texture as trimesh wants it, made once
        if mesh.texture is not None:
            from PIL import Image

            self._material = trimesh.visual.material.PBRMaterial(
                baseColorTexture=Image.fromarray(mesh.texture))

    def mesh(self) -> trimesh.Trimesh:
        """The projected artist mesh now (the file's vertex order and faces), with its UVs and
        texture as ``visual`` (a :class:`trimesh.visual.TextureVisuals`) when it has UVs."""
        skin = super().mesh()
        if self.artist.uv is not None:
            skin.visual = trimesh.visual.TextureVisuals(uv=self.artist.uv,
                                                        material=self._material)
        return skin


def bind_sheets(layer, part: int, vertices: np.ndarray, faces: np.ndarray,
                resolution: int = DEFAULT_RESOLUTION):
    """Bind a mesh per sheet where its triangles would join groups that do not blend.

    The pairs to separate are those the part's own rest surface (marching cubes at
    ``resolution``) joins by territory (:func:`flesh.sheets.conflicts`: the tracked skin's
    own sheets), else those the mesh joins; each group's sheet drops the groups
    :func:`flesh.sheets.exclusions` says. A vertex takes, among the sheets whose isosurfaces
    pass nearest to it (within :data:`SHEET_TIE_REL` thicknesses: a hand's vertex inside the
    thigh it rests on lies on the hand's sheet, not the thigh's), the one most of its
    neighbours lie on too, and that sheet's group whose field is largest there; it is
    projected onto the sheet at rest and bound to the group's skeleton with the largest field
    there, then :func:`flesh.sheets._unbridge`
    rebinds the corners of triangles that still join groups that do not blend. Pairs a
    binding still joins are separated too, for up to ``_SHEET_ROUNDS`` rounds.

    Args:
        layer: the layer at rest; part: part index.
        vertices: (V, 3) world rest vertices, m; faces: (T, 3) int64.

    Returns:
        The :class:`flesh.sheets.Sheets` (vertices projected onto their sheets), or None when
        no triangle joins groups that do not blend (one sheet: the part's field).
    """
    p = layer.parts[part]
    if len(p.groups) < 2:
        return None
    A = p.closed_adjacency
    blend = A > 0
    local = np.full(layer.graph.n_groups, -1, dtype=np.int64)
    local[p.groups] = np.arange(len(p.groups))
    v0 = np.asarray(vertices, dtype=float)
    f = np.asarray(faces, dtype=np.int64)
    plain = skin_part(layer, part, resolution)
    conflict = sheets.conflicts(layer, part, np.asarray(plain.vertices),
                                np.asarray(plain.faces, dtype=np.int64))
    if not conflict.any():
        conflict = sheets.conflicts(layer, part, v0, f)
    if not conflict.any():
        return None
    e_tie = SHEET_TIE_REL * float(layer.e[p.skeletons].min())
    E = sheets.edges(f)
    sums, _, _ = layer.group_sums(v0, p.groups)
    for _ in range(_SHEET_ROUNDS):
        drops, var_of_group = np.unique(sheets.exclusions(conflict, A), axis=0,
                                        return_inverse=True)
        var_of_group = var_of_group.reshape(-1)
        cuts = np.array([sheets.cut_neighbourhoods(conflict, A, d) for d in drops])
        dist = np.stack([surface_distance(layer, part, v0, d, c) for d, c in
                         zip(drops, cuts, strict=True)], axis=1)
        near = dist <= dist.min(axis=1, keepdims=True) + e_tie  # (V, S) candidates
        # the candidate sheet most of the vertex's neighbours also lie on, so that an edge
        # leaves a sheet only where the sheets part (the field's largest group breaks ties)
        votes = near.astype(np.int64)
        np.add.at(votes, E[:, 0], near[E[:, 1]])
        np.add.at(votes, E[:, 1], near[E[:, 0]])
        votes = np.where(near, votes, -1)
        on = near[:, var_of_group] & (votes[:, var_of_group]
                                      == votes.max(axis=1, keepdims=True))  # (V, g)
        group = np.argmax(np.where(on, sums, -np.inf), axis=1)
        sheet = var_of_group[group].astype(np.int64)
        x, n = v0.copy(), np.zeros_like(v0)
        skeleton = np.empty(len(v0), dtype=np.int64)
        for k, drop in enumerate(drops):
            sel = np.nonzero(sheet == k)[0]
            if len(sel):
                x[sel], n[sel] = sheets._project(layer, part, v0[sel], drop, cuts[k])
        for i in range(len(p.groups)):
            sel = np.nonzero(group == i)[0]
            if len(sel):
                sk = np.asarray(layer.graph.groups[p.groups[i]], dtype=np.int64)
                vals, _ = layer.skeleton_fields(x[sel], sk)
                skeleton[sel] = sk[np.argmax(vals, axis=1)]
        sheets._unbridge(layer, part, x, f, skeleton, sheet, list(drops))
        vg = local[layer.skel_group[skeleton]]
        bad = sheets.bridge_faces(f, vg, blend)
        grown = conflict.copy()
        for tri in vg[f[bad]]:
            for i in range(3):
                a, b = tri[i], tri[(i + 1) % 3]
                if not blend[a, b]:
                    grown[a, b] = grown[b, a] = True
        if not bad.any() or np.array_equal(grown, conflict):
            break
        conflict = grown
    log.info("artist mesh on part %r: %d sheets for %d group pairs, %d triangles still join "
             "groups that do not blend", p.name, len(drops), int(conflict.sum() // 2),
             int(bad.sum()))
    return sheets.Sheets(x, n, f, skeleton, sheet, drops, conflict,
                         sheets.count_open_edges(f), cuts)

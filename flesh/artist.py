"""Artist meshes worn over the layer: a user's fixed-topology mesh with its UVs and material,
bound to the layer as the tracked skin binds its own mesh.

Owns loading the mesh (OBJ/GLB/PLY through trimesh, in the model's rest pose, world frame,
metres), the check that it encloses the layer at rest, and the binding. The binding *is*
:class:`flesh.polygonize.TrackedSkin` given the artist's vertices and faces: each vertex is
bound to its territory's skeleton (section 4.1), carried with it and projected onto the
deformed isosurface ``f = c`` every frame by the same compiled projection (contact surfaces
and bulges included, section 3); vertex order and faces never change, so the UVs hold.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import trimesh

from flesh.errors import SceneError
from flesh.polygonize import TrackedSkin

__all__ = ["ENCLOSE_TOL_REL", "ArtistMesh", "ArtistSkin", "load_artist_mesh"]

log = logging.getLogger(__name__)

ENCLOSE_TOL_REL = 0.5
"""A rest vertex farther than this many thicknesses ``e`` (of its part's thinnest skeleton)
from the rest isosurface means the mesh does not wear the layer: it is reported (the vertex
is still projected, but its UVs land far from where the artist drew them)."""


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

    Attributes:
        artist: the :class:`ArtistMesh` (its UVs index :attr:`vertices` as loaded).
        rest_distance: (V,) distance of each loaded vertex from the rest isosurface, m
            (first order, ``|f - c| / |grad f|``).
        encloses: True when every rest distance is within :data:`ENCLOSE_TOL_REL` thicknesses.
    """

    def __init__(self, layer, part, mesh: ArtistMesh):
        self.artist = mesh
        p = layer.part(part)
        f, g = layer.field(mesh.vertices, p.index)
        self.rest_distance = np.abs(f - layer.c) / np.maximum(np.linalg.norm(g, axis=1), 1e-300)
        tol = ENCLOSE_TOL_REL * float(layer.e[p.skeletons].min())
        far = int(np.sum(self.rest_distance > tol))
        self.encloses = far == 0
        if far:
            log.warning("%s: %d of %d vertices lie farther than %.3g m (%.2g thickness) from "
                        "the layer's rest surface (up to %.3g m): the mesh does not wear part "
                        "%r at rest", mesh.path, far, len(mesh.vertices), tol, ENCLOSE_TOL_REL,
                        float(self.rest_distance.max()), p.name)
        super().__init__(layer, p.index, vertices=mesh.vertices, faces=mesh.faces,
                         project_rest=True)

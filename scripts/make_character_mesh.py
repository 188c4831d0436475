"""Make the bundled artist mesh of the character: models/character_body.obj (+ .mtl, .png).

A smooth body with UVs, made the way an artist's mesh would reach flesh, that keeps apart
the groups the character does not blend (a hand and the thigh it hangs against are two
surfaces there, not one): the tracked skin's rest sheets (:mod:`flesh.sheets`, marching
cubes per sheet at ``RESOLUTION``), relaxed by Laplacian steps (each followed by every
vertex's projection back onto its own sheet's rest isosurface, so the slivers of marching
cubes even out along the surface), then unwrapped cylindrically about the body's vertical
axis (u = angle, v = height; the seam's vertices are split so that no triangle wraps around)
and textured with a grid so the UVs show in a viewer. The script binds the file it wrote as
``flesh run --mesh`` does and prints its skin quality at rest. Rerun after changing the
character's rest pose:

    python scripts/make_character_mesh.py
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import trimesh
from PIL import Image, ImageDraw

from flesh import sheets
from flesh.artist import ArtistSkin, load_artist_mesh
from flesh.polygonize import TrackedSkin
from flesh.scene import load_scene
from flesh.sim import Simulation
from flesh.skin_quality import measure

RESOLUTION = 128  # marching-cubes cells along the longest axis of the rest sheets (flesh's
# own tracked skin's): split 1-to-4 from 96, the chords came within 2.9 % of the thickness
# away from the seams, but the edges across the seams between sheets, 4x shorter, stretched
# past 2.5x by 0.68 s of the default run instead of 1.68 s
RELAX_ITERS = 4  # Laplacian steps, each followed by the projection onto the vertex's sheet
RELAX_LAMBDA = 0.5
TEXTURE = 512  # texture size, px
OUT = Path(__file__).resolve().parents[1] / "models" / "character_body.obj"


def project(layer, v: np.ndarray, sheet: np.ndarray, drops: np.ndarray,
            cuts: np.ndarray) -> np.ndarray:
    """Each vertex onto its own sheet's rest isosurface."""
    out = v.copy()
    for k, drop in enumerate(drops):
        sel = sheet == k
        if sel.any():
            out[sel] = sheets._project(layer, 0, v[sel], drop, cuts[k])[0]
    return out


def cylindrical_uv(v: np.ndarray, f: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """UVs u = angle about the vertical axis through the centroid / 2 pi, v = height; the
    triangles that cross the seam (u jumps by more than 1/2) get copies of their low-u
    vertices at u + 1. Returns (vertices, faces, uv)."""
    c = v.mean(axis=0)
    u = (np.arctan2(v[:, 1] - c[1], v[:, 0] - c[0]) / (2 * np.pi)) % 1.0
    h = (v[:, 2] - v[:, 2].min()) / np.ptp(v[:, 2])
    uv = np.column_stack([u, h])
    verts, uvs, faces = list(v), list(uv), f.copy()
    copies: dict[int, int] = {}
    for t, tri in enumerate(f):
        us = u[tri]
        if us.max() - us.min() <= 0.5:
            continue
        for k, i in enumerate(tri):
            if us[k] < 0.5:
                if i not in copies:
                    copies[i] = len(verts)
                    verts.append(v[i])
                    uvs.append([u[i] + 1.0, h[i]])
                faces[t, k] = copies[i]
    return np.asarray(verts), faces, np.asarray(uvs)


def grid_texture() -> Image.Image:
    img = Image.new("RGB", (TEXTURE, TEXTURE), (236, 188, 160))
    d = ImageDraw.Draw(img)
    for k in range(0, TEXTURE, TEXTURE // 16):
        d.line([(k, 0), (k, TEXTURE)], fill=(150, 90, 70), width=2)
        d.line([(0, k), (TEXTURE, k)], fill=(150, 90, 70), width=2)
    return img


def main() -> None:
    layer = Simulation(load_scene("character"), skin="marching_cubes", resolution=32).layer
    rest = TrackedSkin(layer, 0, resolution=RESOLUTION)
    v, f, sheet = rest.vertices, rest.faces, rest.sheet
    for _ in range(RELAX_ITERS):
        m = trimesh.Trimesh(v, f, process=False)
        trimesh.smoothing.filter_laplacian(m, lamb=RELAX_LAMBDA, iterations=1,
                                           volume_constraint=False)
        v = project(layer, np.asarray(m.vertices), sheet, rest.sheet_drop, rest.sheet_cut)
    v, f, uv = cylindrical_uv(v, f)
    material = trimesh.visual.material.SimpleMaterial(image=grid_texture(),
                                                      diffuse=(236, 188, 160, 255),
                                                      name=OUT.stem)
    out = trimesh.Trimesh(v, f, process=False,
                          visual=trimesh.visual.TextureVisuals(uv=uv, material=material))
    out.export(OUT, mtl_name=f"{OUT.stem}.mtl")
    skin = ArtistSkin(layer, 0, load_artist_mesh(OUT))
    E, length = skin.rest_edges()
    q = measure(layer, 0, skin.vertices, skin.faces, skin.skeleton, E, length, skin.sheet,
                skin.sheet_drop)
    print(f"wrote {OUT} ({len(v)} vertices, {len(f)} triangles, {len(skin.sheet_drop)} "
          f"sheets); at rest: {q}")


if __name__ == "__main__":
    main()

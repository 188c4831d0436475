"""Make the bundled artist mesh of the character: models/character_body.obj (+ .mtl, .png).

A smooth body with UVs, made the way an artist's mesh would reach flesh: from the rest
isosurface of the character (marching cubes at a coarse resolution, Taubin-smoothed so the
vertices leave the grid), unwrapped cylindrically about the body's vertical axis (u = angle,
v = height; the seam's vertices are split so that no triangle wraps around), and textured
with a grid so the UVs show in a viewer. Rerun after changing the character's rest pose:

    python scripts/make_character_mesh.py
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import trimesh
from PIL import Image, ImageDraw

from flesh.polygonize import skin_part
from flesh.scene import load_scene
from flesh.sim import Simulation

RESOLUTION = 80  # cells along the longest axis: a few thousand vertices, coarser than
# flesh's own skin (128)
SMOOTH_ITERS = 8  # Taubin iterations (keeps the volume, leaves the grid's terraces)
TEXTURE = 512  # texture size, px
OUT = Path(__file__).resolve().parents[1] / "models" / "character_body.obj"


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
    sim = Simulation(load_scene("character"), skin="marching_cubes", resolution=RESOLUTION)
    mesh = skin_part(sim.layer, 0, RESOLUTION)
    trimesh.smoothing.filter_taubin(mesh, iterations=SMOOTH_ITERS)
    v, f, uv = cylindrical_uv(np.asarray(mesh.vertices), np.asarray(mesh.faces))
    material = trimesh.visual.material.SimpleMaterial(image=grid_texture(),
                                                      diffuse=(236, 188, 160, 255),
                                                      name=OUT.stem)
    out = trimesh.Trimesh(v, f, process=False,
                          visual=trimesh.visual.TextureVisuals(uv=uv, material=material))
    out.export(OUT, mtl_name=f"{OUT.stem}.mtl")
    print(f"wrote {OUT} ({len(v)} vertices, {len(f)} triangles)")


if __name__ == "__main__":
    main()

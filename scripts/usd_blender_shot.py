"""Render one frame of a flesh USD stage in Blender, headless: the picture of README's Exports.

Imports ``RUN.usdc`` (written by ``flesh run --export DIR --format usd`` or ``flesh export``)
with Blender's own USD importer (``bpy.ops.wm.usd_import``: skins as meshes whose points
follow the stage's time samples, bodies as empties, rigid geoms as meshes, materials from
their ``UsdPreviewSurface``), sets the frame, a camera looking at the skins from the front
right (or ``--camera EX EY EZ LX LY LZ``, metres, Z up as in flesh and Blender), a sun and a
fill light, and renders one PNG with Cycles on the CPU (``--engine workbench`` for the fast
solid view).

Blender's Python module is not a dependency of flesh (a 520 MB wheel, CPython 3.11 only,
Blender 4.2's): install it into its own environment and run this script there::

    python3.11 -m venv bpy-env && bpy-env/bin/pip install bpy==4.2.0
    flesh run --mesh character_body.obj --duration 2.5 --export out --format usd
    bpy-env/bin/python scripts/usd_blender_shot.py out/character.usdc shot.png --frame 150
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

ENGINES = {"cycles": "CYCLES", "workbench": "BLENDER_WORKBENCH", "eevee": "BLENDER_EEVEE_NEXT"}
VIEW_DIR = (0.75, -0.55, 0.3)  # default camera direction from the skins' centre (front right)
LENS_MM = 50.0
MARGIN = 1.25  # the skins' bounding sphere times this fills the frame's height


def _bounds(bpy, names):
    """World bounding box (lo, hi) of the evaluated mesh objects' vertices at this frame."""
    import numpy as np

    dg = bpy.context.evaluated_depsgraph_get()
    pts = []
    for ob in bpy.context.scene.objects:
        if ob.type != "MESH" or (names and not any(n in ob.name for n in names)):
            continue
        ev = ob.evaluated_get(dg)
        mesh = ev.to_mesh()
        co = np.empty(3 * len(mesh.vertices))
        mesh.vertices.foreach_get("co", co)
        m = np.array(ev.matrix_world)
        co = co.reshape(-1, 3) @ m[:3, :3].T + m[:3, 3]
        pts.append(co)
        ev.to_mesh_clear()
    if not pts:
        raise SystemExit("usd_blender_shot: the stage holds no mesh to frame")
    pts = np.concatenate(pts)
    return pts.min(axis=0), pts.max(axis=0)


def _look_at(bpy, ob, eye, target) -> None:
    from mathutils import Vector

    ob.location = Vector(eye)
    ob.rotation_euler = (Vector(target) - Vector(eye)).to_track_quat("-Z", "Y").to_euler()


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("usd", type=Path)
    ap.add_argument("png", type=Path)
    ap.add_argument("--frame", type=int, default=0, help="time code (flesh: frame k)")
    ap.add_argument("--camera", type=float, nargs=6, metavar="X",
                    help="eye and look-at point, m (default: the skins from the front right)")
    ap.add_argument("--engine", choices=sorted(ENGINES), default="cycles")
    ap.add_argument("--samples", type=int, default=48, help="Cycles samples per pixel")
    ap.add_argument("--size", type=int, nargs=2, default=(1200, 800), metavar=("W", "H"))
    args = ap.parse_args(argv)
    try:
        import bpy
    except ImportError:
        print("usd_blender_shot: needs Blender's Python module: pip install bpy==4.2.0 "
              "(CPython 3.11, in its own environment)", file=sys.stderr)
        return 2
    if not args.usd.is_file():
        print(f"usd_blender_shot: {args.usd}: no such file", file=sys.stderr)
        return 2
    bpy.ops.wm.read_factory_settings(use_empty=True)
    bpy.ops.wm.usd_import(filepath=str(args.usd.resolve()))
    scene = bpy.context.scene
    scene.frame_set(args.frame)
    if args.camera:
        eye, target = args.camera[:3], args.camera[3:]
    else:
        import numpy as np

        lo, hi = _bounds(bpy, ["skins", "torso", "skin"]) if any(
            "skin" in o.name or "torso" in o.name for o in scene.objects) else _bounds(bpy, [])
        target = 0.5 * (lo + hi)
        radius = 0.5 * float(np.linalg.norm(hi - lo))
        d = np.asarray(VIEW_DIR) / np.linalg.norm(VIEW_DIR)
        half = np.arctan(0.5 * 24.0 / LENS_MM)  # the sensor's 24 mm height
        eye = target + d * MARGIN * radius / np.sin(half)
    cam = bpy.data.objects.new("camera", bpy.data.cameras.new("camera"))
    cam.data.lens = LENS_MM
    cam.data.sensor_fit = "VERTICAL"
    scene.collection.objects.link(cam)
    _look_at(bpy, cam, eye, target)
    scene.camera = cam
    sun = bpy.data.objects.new("sun", bpy.data.lights.new("sun", "SUN"))
    sun.data.energy = 3.0
    sun.rotation_euler = (0.7, 0.2, 0.9)
    scene.collection.objects.link(sun)
    fill = bpy.data.objects.new("fill", bpy.data.lights.new("fill", "SUN"))
    fill.data.energy = 1.0
    fill.rotation_euler = (1.1, 0.0, -2.3)
    scene.collection.objects.link(fill)
    world = bpy.data.worlds.new("world")
    world.color = (0.05, 0.05, 0.06)
    scene.world = world
    scene.render.engine = ENGINES[args.engine]
    if args.engine == "cycles":
        scene.cycles.device = "CPU"
        scene.cycles.samples = args.samples
        world.use_nodes = True
        world.node_tree.nodes["Background"].inputs["Strength"].default_value = 0.6
        world.node_tree.nodes["Background"].inputs["Color"].default_value = (0.3, 0.32, 0.36,
                                                                              1.0)
    scene.render.resolution_x, scene.render.resolution_y = args.size
    scene.render.resolution_percentage = 100
    scene.render.image_settings.file_format = "PNG"
    scene.render.filepath = str(args.png.resolve())
    bpy.ops.render.render(write_still=True)
    print(f"{args.png}: frame {args.frame} of {args.usd} ({args.engine}), "
          f"{len(scene.objects)} objects")
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""Render a PNG of a representative frame of each bundled scene (headless).

    python scripts/render_scenes.py [--scenes ball block ...] [--out docs/images]
                                    [--resolution 64] [--list]

Each scene is simulated with :class:`flesh.sim.Simulation` (marching-cubes skins, but the
skins are only polygonized for the frame that is drawn) until a moment that shows what the
scene is about (a contact bulge, lips closing on a cigarette, chunks fusing or pulled apart),
then flesh's own skin meshes are drawn with matplotlib (Agg): one ``Poly3DCollection`` per
view holding the skins and the uncoated MuJoCo geoms (obstacles and props) so that faces are
depth-sorted together, Lambert-shaded from the face normals, the floor as a grey patch under
everything and the contact points of the last physics step as small red dots. Writes
``<out>/<scene>.png`` (800 x 600).

matplotlib is not a dependency of flesh: ``pip install matplotlib`` first.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

os.environ.setdefault("MPLBACKEND", "Agg")

import numpy as np  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

SKIN_COLOURS = [(0.93, 0.70, 0.58), (0.62, 0.74, 0.92), (0.70, 0.88, 0.62),
                (0.95, 0.82, 0.50), (0.82, 0.66, 0.90), (0.60, 0.86, 0.86)]
FLOOR_COLOUR = (0.80, 0.80, 0.80)
CONTACT_COLOUR = (0.85, 0.05, 0.05)


@dataclass
class View:
    """One camera: elevation/azimuth in degrees, and what to frame.

    ``focus`` is ``"all"`` (skins and non-plane geoms), ``"skin"`` (skins only),
    ``"contact"`` (the contact points) or an explicit (x, y, z) centre; ``half`` is the
    half-size of the framed cube in metres (None: fit the focus bounds with ``margin``).
    """

    elev: float = 20.0
    azim: float = -60.0
    focus: object = "all"
    half: float | None = None
    margin: float = 1.08
    offset: tuple = (0.0, 0.0, 0.0)
    zoom: float = 1.3
    label: str = ""
    section: tuple | None = None  # a plane normal: draw a 2D cross-section through the focus
    up: tuple = (0.0, 0.0, 1.0)  # the section's vertical direction


@dataclass
class Shot:
    """Which moment of a scene to draw and how."""

    caption: str
    until: object  # float: simulated time; callable(sim, state) -> bool: stop after this frame
    max_time: float
    views: list = field(default_factory=lambda: [View()])
    resolution: int | None = None


# -- stop conditions --------------------------------------------------------------------
def after_first_contact(frames: int):
    """Stop ``frames`` rendered frames after the first frame with a contact patch."""

    def stop(sim, state):
        if sim.patches and "contact_frame" not in state:
            state["contact_frame"] = sim.frame
        return "contact_frame" in state and sim.frame - state["contact_frame"] >= frames

    return stop


def after_fusion(frames: int):
    """Stop ``frames`` rendered frames after the parts first became fewer."""

    def stop(sim, state):
        n = len(sim.layer.parts)
        state.setdefault("parts0", n)
        if n < state["parts0"] and "fused_frame" not in state:
            state["fused_frame"] = sim.frame
        return "fused_frame" in state and sim.frame - state["fused_frame"] >= frames

    return stop


def after_split(seconds: float):
    """Stop ``seconds`` of simulated time after the parts first became more."""

    def stop(sim, state):
        n = len(sim.layer.parts)
        state.setdefault("parts0", n)
        if n > state["parts0"] and "split_time" not in state:
            state["split_time"] = float(sim.data.time)
        return "split_time" in state and sim.data.time - state["split_time"] >= seconds

    return stop


SHOTS = {
    "character": Shot(
        "The right hand pressed into the belly: in the cut (hand above, belly below) the two "
        "meet on a flat contact surface and the belly bulges on either side.",
        2.5, 2.5,
        [View(12, -35, "all", margin=1.02, zoom=1.25, label="whole body"),
         View(focus="contact", half=0.06, section=(0, 0, -1), up=(0.832, -0.555, 0),
              label="horizontal cut through the press")],
        resolution=128),
    "lips": Shot(
        "The lips close on the cigarette: both lips are flattened against it on an exact "
        "contact surface, with a small bulge on either side (the cut on the right).",
        3.1, 3.1,
        [View(14, 115, "skin", margin=1.1, zoom=1.2, label="lips and cigarette (teeth behind)"),
         View(focus="skin", half=0.02, section=(1, 0, 0),
              label="vertical cut at the middle of the mouth")]),
    "ball": Shot(
        "A soft ball at rest on the floor: a flat contact patch under its weight.",
        1.5, 1.5,
        [View(8, -60, "skin", margin=1.25)]),
    "fusion": Shot(
        "Two blocks of soft substance pressed by two plates have just fused into one part.",
        after_fusion(0), 2.5,
        [View(25, -70, "all", margin=1.05)]),
    "pliers": Shot(
        "The jaws' teeth squeeze the right piece and hold it up by friction: the neck has "
        "torn, the two chunks are separate parts that will collide, not blend, until they "
        "fuse at contact.",
        2.5, 2.5,
        [View(20, -60, "skin", margin=1.15, zoom=1.1, label="the piece held up, the left blob"),
         View(focus="contact", half=0.1, section=(1, 0, 0),
              label="vertical cut across the held piece and the teeth")]),
    "grip": Shot(
        "Two finger pads hold the capsule 8 cm above the floor by friction alone: in the cut "
        "each pad is flattened against the capsule on the contact surface and bulges above "
        "and below it.",
        2.0, 2.0,
        [View(20, -55, "all", margin=1.05, zoom=1.2, label="hand, pads and capsule"),
         View(focus="contact", half=0.035, section=(1, 0, 0),
              label="vertical cut across the capsule")]),
    "block": Shot(
        "A rigid sphere dropped on a soft block, two frames after the first contact: a "
        "dent and a symmetric bulge around it.",
        after_first_contact(2), 1.0,
        [View(35, -60, "all", margin=1.05, zoom=1.15, label="overview"),
         View(focus="contact", half=0.1, section=(0, 1, 0),
              label="vertical cut through the sphere: dent and bulge")]),
    "block_right": Shot(
        "The sphere arriving from the right with anisotropy: the bulge is higher in front "
        "of the sphere than behind.",
        after_first_contact(2), 1.0,
        [View(35, -60, "all", margin=1.05, zoom=1.15, label="overview"),
         View(focus="contact", half=0.1, section=(0, 1, 0),
              label="vertical cut through the sphere: dent and bulge")]),
}


# -- simulation ---------------------------------------------------------------------------
def simulate(name: str, shot: Shot, resolution: int):
    """Run the scene to the shot's moment; return the simulation (skins not yet computed)."""
    from flesh.scene import load_scene
    from flesh.sim import Simulation

    scene = load_scene(name)
    sim = Simulation(scene, skin="marching_cubes", resolution=resolution)
    real_skins = sim._skins
    sim._skins = lambda: {}  # only the drawn frame needs a skin
    state: dict = {}
    while True:
        sim.render_frame()
        t = float(sim.data.time)
        if callable(shot.until):
            if shot.until(sim, state):
                break
        elif t >= shot.until - 0.5 / sim.fps:
            break
        if t >= shot.max_time:
            print(f"  {name}: the moment was not reached by t = {t:.2f} s; drawing this frame",
                  file=sys.stderr)
            break
    sim._skins = real_skins
    return sim


# -- geometry -----------------------------------------------------------------------------
def geom_meshes(sim):
    """Uncoated, visible MuJoCo geoms: ([(name, trimesh, rgb)], [(height, rgb)] planes)."""
    import mujoco
    import trimesh

    from flesh.coupling import GEOM_TYPE_NAMES

    m, d = sim.model, sim.data
    coated = set(np.asarray(sim.scene.coated_geoms).tolist())
    meshes, planes = [], []
    for g in range(m.ngeom):
        t = GEOM_TYPE_NAMES.get(int(m.geom_type[g]))
        if g in coated or t in (None, "hfield", "sdf"):
            continue
        rgba = m.geom_rgba[g]
        size = m.geom_size[g]
        pos, mat = d.geom_xpos[g].copy(), d.geom_xmat[g].reshape(3, 3).copy()
        if t == "plane":
            planes.append((pos, mat))
            continue
        if rgba[3] < 0.3:
            continue
        if t == "sphere":
            mesh = trimesh.creation.icosphere(subdivisions=3, radius=size[0])
        elif t == "ellipsoid":
            mesh = trimesh.creation.icosphere(subdivisions=3, radius=1.0)
            mesh.vertices *= size[:3]
        elif t == "capsule":
            mesh = trimesh.creation.capsule(height=2 * size[1], radius=size[0], count=[24, 12])
        elif t == "cylinder":
            mesh = trimesh.creation.cylinder(radius=size[0], height=2 * size[1], sections=32)
        elif t == "box":
            mesh = trimesh.creation.box(extents=2 * size[:3])
        elif t == "mesh":
            mid = int(m.geom_dataid[g])
            v0, nv = int(m.mesh_vertadr[mid]), int(m.mesh_vertnum[mid])
            f0, nf = int(m.mesh_faceadr[mid]), int(m.mesh_facenum[mid])
            mesh = trimesh.Trimesh(m.mesh_vert[v0:v0 + nv].astype(float),
                                   m.mesh_face[f0:f0 + nf].astype(np.int64), process=False)
        else:
            continue
        mesh = trimesh.Trimesh(mesh.vertices @ mat.T + pos, mesh.faces, process=False)
        ext = float(np.max(mesh.extents))
        if len(mesh.faces) < 20000 and ext > 0:
            v, f = trimesh.remesh.subdivide_to_size(mesh.vertices, mesh.faces, ext / 12,
                                                    max_iter=6)
            mesh = trimesh.Trimesh(v, f, process=False)
        name = mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_GEOM, g) or f"geom{g}"
        meshes.append((name, mesh, tuple(float(c) for c in rgba[:3])))
    return meshes, planes


def view_box(view: View, skins, geoms, contacts, planes):
    """Lower and upper corners of the framed box (equal aspect is kept by the axes)."""
    pts = []
    if isinstance(view.focus, str):
        if view.focus in ("all", "skin"):
            pts += [ms.bounds for ms in skins if len(ms.faces)]
        if view.focus == "all":
            pts += [ms.bounds for _, ms, _ in geoms]
        if view.focus == "contact" and len(contacts):
            c = 0.5 * (contacts.min(0) + contacts.max(0))
            pts.append(np.array([c, c]))
        if not pts:
            pts = [ms.bounds for ms in skins if len(ms.faces)] or [np.zeros((2, 3))]
        b = np.concatenate(pts)
        lo, hi = b.min(0), b.max(0)
    else:
        lo = hi = np.asarray(view.focus, dtype=float)
    centre = 0.5 * (lo + hi) + np.asarray(view.offset)
    if view.half is not None:
        half = np.full(3, float(view.half))
    else:
        half = 0.5 * (hi - lo) * view.margin
        half = np.maximum(half, 0.15 * half.max())
    lo, hi = centre - half, centre + half
    for pos, mat in planes:  # keep a floor just below the framed content in view
        z = pos[2]
        if abs(mat[2, 2]) > 0.9 and lo[2] - 0.25 * (hi[2] - lo[2]) <= z <= lo[2]:
            lo[2] = z
    return lo, hi


def visible(points, eye, tris, eps):
    """Points not hidden from an orthographic eye by any triangle (Moller-Trumbore)."""
    if not len(points) or not len(tris):
        return np.ones(len(points), bool)
    o = points + eps * eye
    v0, e1, e2 = tris[:, 0], tris[:, 1] - tris[:, 0], tris[:, 2] - tris[:, 0]
    pv = np.cross(eye, e2)
    det = np.einsum("ij,ij->i", e1, pv)
    ok = np.abs(det) > 1e-18
    v0, e1, e2, pv, inv = v0[ok], e1[ok], e2[ok], pv[ok], 1.0 / det[ok]
    out = np.ones(len(points), bool)
    for i, p in enumerate(o):
        tv = p - v0
        u = np.einsum("ij,ij->i", tv, pv) * inv
        m = (u >= 0) & (u <= 1)
        if not m.any():
            continue
        qv = np.cross(tv[m], e1[m])
        v = (qv @ eye) * inv[m]
        t = np.einsum("ij,ij->i", qv, e2[m]) * inv[m]
        out[i] = not np.any((v >= 0) & (u[m] + v <= 1) & (t > 0))
    return out


def shade(normals, rgb, light, ambient=0.35):
    """Two-sided Lambert plus a little specular: (n, 4) RGBA face colours."""
    lam = np.abs(normals @ light)
    spec = lam ** 24 * 0.18
    c = np.clip(np.asarray(rgb)[None, :] * (ambient + (1 - ambient) * lam[:, None])
                + spec[:, None], 0, 1)
    return np.concatenate([c, np.ones((len(c), 1))], axis=1)


def draw_view(ax, view: View, skins: dict, geoms, planes, contacts):
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection

    lo, hi = view_box(view, list(skins.values()), geoms, contacts, planes)
    e, a = np.radians(view.elev), np.radians(view.azim)
    eye = np.array([np.cos(e) * np.cos(a), np.cos(e) * np.sin(a), np.sin(e)])
    right = np.array([-np.sin(a), np.cos(a), 0.0])
    light = eye + 0.8 * np.array([0, 0, 1.0]) - 0.5 * right
    light /= np.linalg.norm(light)

    ax.computed_zorder = False
    ax.set_proj_type("ortho")
    # the floor: a grey patch under everything, clipped to the framed box
    for pos, mat in planes:
        n = mat[:, 2]
        if abs(n[2]) < 0.9:
            continue
        z = pos[2]
        if z < lo[2] - 1e-9 or z > hi[2]:
            continue
        sq = np.array([[lo[0], lo[1], z], [hi[0], lo[1], z], [hi[0], hi[1], z],
                       [lo[0], hi[1], z]])
        ax.add_collection3d(Poly3DCollection([sq], facecolors=[FLOOR_COLOUR],
                                             edgecolors=[(0.6, 0.6, 0.6)], linewidths=0.6,
                                             zorder=0))
    tris, cols = [], []
    for i, mesh in enumerate(skins.values()):
        if not len(mesh.faces):
            continue
        tris.append(mesh.vertices[mesh.faces])
        cols.append(shade(mesh.face_normals, SKIN_COLOURS[i % len(SKIN_COLOURS)], light))
    for _, mesh, rgb in geoms:
        tris.append(mesh.vertices[mesh.faces])
        cols.append(shade(mesh.face_normals, rgb, light, ambient=0.6))
    if tris:
        tris, cols = np.concatenate(tris), np.concatenate(cols)
        # edges in the face colour hide the anti-aliasing seams between triangles
        pc = Poly3DCollection(tris, facecolors=cols, edgecolors=cols, linewidths=0.25,
                              zorder=1)
        ax.add_collection3d(pc)
    if len(contacts):
        keep = np.all((contacts >= lo) & (contacts <= hi), axis=1)
        c = contacts[keep]
        if len(tris):
            c = c[visible(c, eye, tris, 2e-3 * float(np.max(hi - lo)))]
        ax.scatter(c[:, 0], c[:, 1], c[:, 2], s=3, c=[CONTACT_COLOUR], depthshade=False,
                   zorder=2, linewidths=0)
    ax.set_xlim(lo[0], hi[0])
    ax.set_ylim(lo[1], hi[1])
    ax.set_zlim(lo[2], hi[2])
    ax.set_box_aspect(hi - lo, zoom=view.zoom)
    ax.view_init(elev=view.elev, azim=view.azim)
    ax.set_axis_off()
    if view.label:
        ax.set_title(view.label, fontsize=9, pad=0)


def _loops(mesh, origin, normal):
    """Closed polylines of a mesh cut by a plane, in 3D."""
    if not len(mesh.faces):
        return []
    try:
        sec = mesh.section(plane_origin=origin, plane_normal=normal)
    except Exception:  # noqa: BLE001 - a degenerate cut draws nothing
        return []
    return [] if sec is None else list(sec.discrete)


def draw_section(ax, view: View, skins: dict, geoms, planes, contacts, sections_layer):
    """A 2D cut through the focus: skins and obstacles filled, contact points in the slab."""
    lo, hi = view_box(view, list(skins.values()), geoms, contacts, [])
    centre = 0.5 * (lo + hi)
    half = 0.5 * float(np.max(hi - lo))
    n = np.asarray(view.section, float)
    n /= np.linalg.norm(n)
    up = np.asarray(view.up, float)
    right = np.cross(n, up)
    right /= np.linalg.norm(right)
    up = np.cross(right, n)

    def uv(p):
        q = np.asarray(p) - centre
        return q @ right, q @ up

    for pos, mat in planes:
        if abs(mat[:, 2] @ up) > 0.9:
            v = (pos - centre) @ up
            ax.fill_between([-2 * half, 2 * half], [v, v], [v - half, v - half],
                            color=FLOOR_COLOUR, zorder=0, lw=0)
    for _, mesh, rgb in geoms:
        for loop in _loops(mesh, centre, n):
            x, y = uv(loop)
            ax.fill(x, y, color=rgb, alpha=1.0, zorder=1, lw=0)
            ax.plot(x, y, color=tuple(0.6 * c for c in rgb), lw=1.0, zorder=3)
    # the skins from the field itself (contact deformations included) on a fine grid
    layer = sections_layer[0]
    g = np.linspace(-half, half, 400)
    gu, gv = np.meshgrid(g, g)
    pts = centre + gu.reshape(-1, 1) * right + gv.reshape(-1, 1) * up
    c = float(layer.c)
    for i, part in enumerate(layer.parts):
        rgb = SKIN_COLOURS[i % len(SKIN_COLOURS)]
        vals, _, _ = layer.group_sums(pts, part.groups)
        blended = vals @ part.closed_adjacency
        f = blended.max(axis=1).reshape(gu.shape)
        if f.max() < c:
            continue
        ax.contourf(gu, gv, f, levels=[c, max(float(f.max()), c) + 1.0], colors=[rgb],
                    zorder=2)
        # each blended neighbourhood's own surface: where two meet, the contact surface
        for j in range(blended.shape[1]):
            fj = blended[:, j].reshape(gu.shape)
            if fj.max() > c and fj.min() < c:
                ax.contour(gu, gv, fj, levels=[c], colors=[tuple(0.55 * x for x in rgb)],
                           linewidths=1.0, zorder=3)
    if len(contacts):
        d = (contacts - centre) @ n
        c = contacts[np.abs(d) < 0.04 * half]
        x, y = uv(c)
        ax.scatter(x, y, s=6, c=[CONTACT_COLOUR], zorder=4, linewidths=0)
    ax.set_xlim(-half, half)
    ax.set_ylim(-0.55 * half, 0.95 * half)
    ax.set_aspect("equal")
    ax.set_xticks([])
    ax.set_yticks([])
    for sp in ax.spines.values():
        sp.set_color("0.7")
    if view.label:
        ax.set_title(view.label, fontsize=9)


def render(name: str, shot: Shot, out: Path, resolution: int, sim=None) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    t0 = time.perf_counter()
    if sim is None:
        sim = simulate(name, shot, resolution)
    t_sim = time.perf_counter() - t0
    skins = sim.meshes()  # trimesh meshes (bounds, sections)
    geoms, planes = geom_meshes(sim)
    contacts = (np.concatenate([p.points for p in sim.patches]) if sim.patches
                else np.zeros((0, 3)))
    fig = plt.figure(figsize=(8, 6), dpi=100, facecolor="white")
    n = len(shot.views)
    for i, view in enumerate(shot.views):
        if view.section is not None:
            ax = fig.add_subplot(1, n, i + 1)
            ax.set_facecolor("white")
            draw_section(ax, view, skins, geoms, planes, contacts, [sim.layer])
        else:
            ax = fig.add_subplot(1, n, i + 1, projection="3d")
            ax.set_facecolor("white")
            draw_view(ax, view, skins, geoms, planes, contacts)
    fig.suptitle(f"{name}  (t = {sim.data.time:.2f} s)", fontsize=14, y=0.97)
    import textwrap

    fig.text(0.5, 0.035, textwrap.fill(shot.caption, 100), ha="center", va="bottom",
             fontsize=9, color="0.25")
    fig.subplots_adjust(left=0.0, right=1.0, bottom=0.08, top=0.92, wspace=0.0)
    out.mkdir(parents=True, exist_ok=True)
    path = out / f"{name}.png"
    fig.savefig(path, dpi=100, facecolor="white")
    plt.close(fig)
    nf = sum(len(m.faces) for m in skins.values())
    print(f"{path}: t = {sim.data.time:.3f} s, {len(sim.layer.parts)} part(s), {nf} skin "
          f"triangles, {len(contacts)} contact points; simulated in {t_sim:.1f} s, total "
          f"{time.perf_counter() - t0:.1f} s", flush=True)
    return path


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--scenes", nargs="+", metavar="SCENE",
                    help=f"scenes to render (default all: {' '.join(SHOTS)})")
    ap.add_argument("--out", default=str(ROOT / "docs" / "images"),
                    help="output folder (default docs/images)")
    ap.add_argument("--resolution", type=int, default=64,
                    help="marching-cubes cells across a part (default 64)")
    ap.add_argument("--list", action="store_true", help="list the renderable scenes and exit")
    args = ap.parse_args(argv)
    if args.list:
        for k, s in SHOTS.items():
            print(f"{k:12s} {s.caption}")
        return 0
    names = args.scenes or list(SHOTS)
    unknown = [s for s in names if s not in SHOTS]
    if unknown:
        import difflib

        for s in unknown:
            close = difflib.get_close_matches(s, list(SHOTS), n=1)
            hint = f" (did you mean {close[0]!r}?)" if close else ""
            extra = " (a MuJoCo flexcomp baseline with no flesh skin)" if s == "block_flex" else ""
            print(f"render_scenes: unknown scene {s!r}{extra}{hint}; choose from: "
                  f"{', '.join(SHOTS)}", file=sys.stderr)
        return 2
    if args.resolution < 8:
        print("render_scenes: --resolution must be at least 8", file=sys.stderr)
        return 2
    try:
        import matplotlib  # noqa: F401
    except ImportError:
        print("render_scenes: needs matplotlib (pip install matplotlib)", file=sys.stderr)
        return 2
    t0 = time.perf_counter()
    for name in names:
        shot = SHOTS[name]
        render(name, shot, Path(args.out), shot.resolution or args.resolution)
    print(f"{len(names)} picture(s) in {time.perf_counter() - t0:.0f} s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

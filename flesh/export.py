"""Mesh exports of a run: one file per part per frame (PLY/OBJ), one glTF scene per frame
(GLB), or one animated USD stage per run.

Owns the conversion of flesh's world (z-up, metres) to each format's conventions:

- PLY/OBJ: the skins only, in flesh's world frame (the formats declare no up axis).
- GLB: glTF is +Y up by specification: every vertex goes through ``(x, y, z) -> (x, z, -y)``;
  the scene holds the skins and the drawn rigid geoms (floor, props, bones not coated), each
  with a PBR material of its MJCF ``rgba`` (skins: ``[render].color``).
- USD (``usd-core``, the optional extra ``usd``): one ``<model>.usdc`` per run with
  ``upAxis = Z``, ``metersPerUnit = 1``, ``timeCodesPerSecond`` = the render rate, time
  code k = rendered frame k. Skins are ``UsdGeomMesh`` prims under ``/<model>/skins`` with
  time-sampled ``points`` and ``normals`` (a fixed-topology skin authors its faces once; a
  marching-cubes skin authors them per sample). Bodies are ``Xform`` prims nested along the
  body tree (:mod:`flesh.bodytree`) with their pose in their parent, time-sampled when they
  move; rigid geoms are gprims under their bodies with their MJCF pose and
  ``primvars:displayColor``/``displayOpacity`` from the MJCF ``rgba``.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from flesh.bodytree import BodyTree, Geom, relative_poses
from flesh.errors import SceneError, SpecError

__all__ = ["EXPORT_FORMATS", "SkinFrame", "export_recording", "geom_mesh", "open_exporter",
           "Z_UP_TO_Y_UP"]

log = logging.getLogger(__name__)

if TYPE_CHECKING:
    import trimesh  # imported where a mesh is made: it loads SciPy (1-2 s of every run's start)

EXPORT_FORMATS = ("ply", "glb", "obj", "usd")

Z_UP_TO_Y_UP = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]])
"""Rotation taking flesh's z-up world to glTF's y-up one: ``(x, y, z) -> (x, z, -y)``."""

PLANE_HALF_SIZE = 5.0
"""Half-size (m) exported for a MuJoCo plane of size 0 (infinite), as the recording draws it."""

SPHERE_SUBDIVISIONS = 3
"""Icosphere subdivisions of exported spheres and ellipsoids (GLB)."""

DEFAULT_SKIN_RGBA = (0.93, 0.73, 0.62, 1.0)
"""Skin colour when ``[render].color`` gives none (the recorder's default)."""


@dataclass(frozen=True)
class SkinFrame:
    """One part's skin at one rendered frame.

    Attributes:
        vertices: (V, 3) world positions, m.
        faces: (F, 3) int64, counter-clockwise seen from outside.
        normals: (V, 3) outward unit normals, or None.
        fixed: True when the topology never changes over the run (tracked or artist skin).
        uv: (V, 2) texture coordinates of an artist mesh, or None.
        texture: (H, W, 3|4) uint8 base-colour image of an artist mesh, or None.
    """

    vertices: np.ndarray
    faces: np.ndarray
    normals: np.ndarray | None = None
    fixed: bool = False
    uv: np.ndarray | None = None
    texture: np.ndarray | None = None


def geom_mesh(g: Geom) -> trimesh.Trimesh:
    """A geom's shape as a triangle mesh in the geom's own frame (m)."""
    import trimesh

    s = g.size
    if g.type == "sphere":
        return trimesh.creation.icosphere(SPHERE_SUBDIVISIONS, radius=s[0])
    if g.type == "ellipsoid":
        ball = trimesh.creation.icosphere(SPHERE_SUBDIVISIONS, radius=1.0)
        ball.vertices *= s  # (the AST check of MuJoCo writes reserves the name m)
        return ball
    if g.type == "capsule":
        return trimesh.creation.capsule(height=2.0 * s[1], radius=s[0])
    if g.type == "cylinder":
        return trimesh.creation.cylinder(radius=s[0], height=2.0 * s[1])
    if g.type == "box":
        return trimesh.creation.box(extents=2.0 * s)
    if g.type == "plane":
        hx = s[0] if s[0] > 0 else PLANE_HALF_SIZE
        hy = s[1] if s[1] > 0 else PLANE_HALF_SIZE
        v = np.array([[-hx, -hy, 0.0], [hx, -hy, 0.0], [hx, hy, 0.0], [-hx, hy, 0.0]])
        return trimesh.Trimesh(v, [[0, 1, 2], [0, 2, 3]], process=False)
    return trimesh.Trimesh(g.vertices, g.faces, process=False)


def _quat_mat(q: np.ndarray) -> np.ndarray:
    """3x3 rotation of a wxyz unit quaternion."""
    w, x, y, z = q
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                     [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                     [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])


def _material(rgba, texture=None) -> trimesh.visual.material.PBRMaterial:
    import trimesh

    c = np.round(np.clip(np.asarray(rgba, float), 0, 1) * 255).astype(np.uint8)
    if len(c) == 3:
        c = np.append(c, np.uint8(255))
    image = None
    if texture is not None:
        from PIL import Image

        image = Image.fromarray(np.asarray(texture, np.uint8))
        c = np.array([255, 255, 255, c[3]], np.uint8)  # the texture carries the colour
    return trimesh.visual.material.PBRMaterial(baseColorFactor=c, metallicFactor=0.0,
                                               roughnessFactor=0.8, baseColorTexture=image,
                                               alphaMode="BLEND" if c[3] < 255 else "OPAQUE")


class _MeshFiles:
    """PLY/OBJ: each frame's skins, one file per part (flesh's world frame)."""

    def __init__(self, folder: Path, fmt: str):
        self.folder, self.fmt = folder, fmt

    def frame(self, k: int, skins: dict, xpos, xquat) -> None:
        import trimesh

        for name, s in skins.items():
            if len(s.faces):
                mesh = trimesh.Trimesh(s.vertices, s.faces, vertex_normals=s.normals,
                                       process=False)
                mesh.export(self.folder / f"{name}_{k:05d}.{self.fmt}")

    def close(self) -> None:
        pass


class _GlbScenes:
    """GLB: one glTF scene per frame (+Y up): skins and rigid geoms with MJCF colours."""

    def __init__(self, folder: Path, tree: BodyTree, skin_rgba):
        self.folder, self.tree = folder, tree
        self.skin_rgba = DEFAULT_SKIN_RGBA if skin_rgba is None else skin_rgba
        self.shapes = [(g, geom_mesh(g)) for g in tree.geoms]

    def frame(self, k: int, skins: dict, xpos, xquat) -> None:
        import trimesh

        scene = trimesh.Scene()
        for name, s in skins.items():
            if not len(s.faces):
                continue
            visual = None
            if s.uv is not None:
                visual = trimesh.visual.TextureVisuals(
                    uv=s.uv, material=_material(self.skin_rgba, s.texture))
            mesh = trimesh.Trimesh(s.vertices @ Z_UP_TO_Y_UP.T, s.faces, process=False,
                                   visual=visual)
            if visual is None:
                mesh.visual = trimesh.visual.TextureVisuals(material=_material(self.skin_rgba))
            scene.add_geometry(mesh, geom_name=f"skin_{name}", node_name=f"skin_{name}")
        for g, shape in self.shapes:
            R = _quat_mat(xquat[g.body]) @ _quat_mat(g.quat)
            t = xpos[g.body] + _quat_mat(xquat[g.body]) @ g.pos
            v = (shape.vertices @ R.T + t) @ Z_UP_TO_Y_UP.T
            mesh = trimesh.Trimesh(v, shape.faces, process=False)
            mesh.visual = trimesh.visual.TextureVisuals(material=_material(g.rgba))
            scene.add_geometry(mesh, geom_name=g.name, node_name=g.name)
        scene.export(self.folder / f"{self.tree.model}_{k:05d}.glb")

    def close(self) -> None:
        pass


def _usd():
    try:
        from pxr import Gf, Sdf, Tf, Usd, UsdGeom, Vt
    except ImportError as e:
        raise SpecError("--format usd needs usd-core (pip install 'flesh[usd]' or "
                        "pip install usd-core)") from e
    return Gf, Sdf, Tf, Usd, UsdGeom, Vt


class _UsdStage:
    """USD: one stage per run (see the module docstring)."""

    def __init__(self, folder: Path, tree: BodyTree, fps: float, skin_rgba):
        Gf, Sdf, Tf, Usd, UsdGeom, Vt = self._pxr = _usd()
        self.path = folder / f"{tree.model}.usdc"
        self.tree = tree
        self.stage = Usd.Stage.CreateNew(str(self.path))
        UsdGeom.SetStageUpAxis(self.stage, UsdGeom.Tokens.z)
        UsdGeom.SetStageMetersPerUnit(self.stage, 1.0)
        self.stage.SetTimeCodesPerSecond(fps)
        self.stage.SetFramesPerSecond(fps)
        self.stage.SetStartTimeCode(0)
        root = UsdGeom.Xform.Define(self.stage, "/" + Tf.MakeValidIdentifier(tree.model))
        self.stage.SetDefaultPrim(root.GetPrim())
        self.root = root.GetPath()
        self.skin_rgba = DEFAULT_SKIN_RGBA if skin_rgba is None else skin_rgba
        UsdGeom.Scope.Define(self.stage, self.root.AppendChild("skins"))
        # bodies nested along the tree, each with translate + orient (doubles: exact poses)
        self.body_path = [self.root.AppendChild("world")]
        UsdGeom.Xform.Define(self.stage, self.body_path[0])
        self.ops = [None]
        used: set = set()
        for b in range(1, len(tree.frames)):
            name = Tf.MakeValidIdentifier(tree.frames[b])
            parent = self.body_path[tree.parent[b]]
            while parent.AppendChild(name) in used:
                name += "_"
            p = parent.AppendChild(name)
            used.add(p)
            x = UsdGeom.Xform.Define(self.stage, p)
            self.ops.append((x.AddTranslateOp(UsdGeom.XformOp.PrecisionDouble),
                             x.AddOrientOp(UsdGeom.XformOp.PrecisionDouble)))
            self.body_path.append(p)
        self.moving = set(tree.moving_bodies.tolist())
        for g in tree.geoms:
            self._define_geom(g)
        self.skins: dict[str, object] = {}
        self.last = -1

    def _define_geom(self, g: Geom) -> None:
        Gf, Sdf, Tf, Usd, UsdGeom, Vt = self._pxr
        p = self.body_path[g.body].AppendChild(Tf.MakeValidIdentifier(g.name))
        s = g.size
        scale = None
        if g.type == "sphere":
            prim = UsdGeom.Sphere.Define(self.stage, p)
            prim.CreateRadiusAttr(float(s[0]))
        elif g.type == "ellipsoid":
            prim = UsdGeom.Sphere.Define(self.stage, p)
            prim.CreateRadiusAttr(1.0)
            scale = s
        elif g.type in ("capsule", "cylinder"):
            cls = UsdGeom.Capsule if g.type == "capsule" else UsdGeom.Cylinder
            prim = cls.Define(self.stage, p)
            prim.CreateRadiusAttr(float(s[0]))
            prim.CreateHeightAttr(float(2.0 * s[1]))  # USD's capsule height excludes the caps
            prim.CreateAxisAttr(UsdGeom.Tokens.z)
        elif g.type == "box":
            prim = UsdGeom.Cube.Define(self.stage, p)
            prim.CreateSizeAttr(2.0)
            scale = s
        else:  # plane, mesh
            m = geom_mesh(g)
            prim = UsdGeom.Mesh.Define(self.stage, p)
            prim.CreatePointsAttr(Vt.Vec3fArray.FromNumpy(m.vertices.astype(np.float32)))
            prim.CreateFaceVertexCountsAttr(Vt.IntArray.FromNumpy(
                np.full(len(m.faces), 3, np.int32)))
            prim.CreateFaceVertexIndicesAttr(Vt.IntArray.FromNumpy(
                m.faces.astype(np.int32).ravel()))
            prim.CreateSubdivisionSchemeAttr(UsdGeom.Tokens.none)
        prim.AddTranslateOp(UsdGeom.XformOp.PrecisionDouble).Set(Gf.Vec3d(*map(float, g.pos)))
        prim.AddOrientOp(UsdGeom.XformOp.PrecisionDouble).Set(Gf.Quatd(*map(float, g.quat)))
        if scale is not None:
            prim.AddScaleOp(UsdGeom.XformOp.PrecisionDouble).Set(Gf.Vec3d(*map(float, scale)))
        prim.CreateDisplayColorAttr([Gf.Vec3f(*map(float, g.rgba[:3]))])
        prim.CreateDisplayOpacityAttr([float(g.rgba[3])])

    def _skin(self, name: str, s: SkinFrame):
        Gf, Sdf, Tf, Usd, UsdGeom, Vt = self._pxr
        mesh = self.skins.get(name)
        if mesh is None:
            mesh = UsdGeom.Mesh.Define(self.stage, self.root.AppendChild("skins").AppendChild(
                Tf.MakeValidIdentifier(name)))
            mesh.CreateSubdivisionSchemeAttr(UsdGeom.Tokens.none)
            mesh.CreateDisplayColorAttr([Gf.Vec3f(*map(float, self.skin_rgba[:3]))])
            mesh.SetNormalsInterpolation(UsdGeom.Tokens.vertex)
            if s.fixed:  # topology (and UVs) authored once
                mesh.CreateFaceVertexCountsAttr(Vt.IntArray.FromNumpy(
                    np.full(len(s.faces), 3, np.int32)))
                mesh.CreateFaceVertexIndicesAttr(Vt.IntArray.FromNumpy(
                    s.faces.astype(np.int32).ravel()))
                if s.uv is not None:
                    st = UsdGeom.PrimvarsAPI(mesh).CreatePrimvar(
                        "st", Sdf.ValueTypeNames.TexCoord2fArray, UsdGeom.Tokens.vertex)
                    st.Set(Vt.Vec2fArray.FromNumpy(s.uv.astype(np.float32)))
                    if s.texture is not None:
                        self._bind_texture(mesh, name, s.texture)
            self.skins[name] = mesh
        return mesh

    def _bind_texture(self, mesh, name: str, texture: np.ndarray) -> None:
        """A UsdPreviewSurface reading ``texture`` (written as a PNG beside the stage) through
        ``primvars:st``, bound to ``mesh``."""
        from PIL import Image
        from pxr import UsdShade

        Gf, Sdf, Tf, Usd, UsdGeom, Vt = self._pxr
        png = self.path.with_name(f"{self.path.stem}_{Tf.MakeValidIdentifier(name)}.png")
        Image.fromarray(np.asarray(texture, np.uint8)).save(png)
        mp = self.root.AppendChild("materials").AppendChild(Tf.MakeValidIdentifier(name))
        mat = UsdShade.Material.Define(self.stage, mp)
        surf = UsdShade.Shader.Define(self.stage, mp.AppendChild("surface"))
        surf.CreateIdAttr("UsdPreviewSurface")
        surf.CreateInput("roughness", Sdf.ValueTypeNames.Float).Set(0.8)
        reader = UsdShade.Shader.Define(self.stage, mp.AppendChild("st"))
        reader.CreateIdAttr("UsdPrimvarReader_float2")
        reader.CreateInput("varname", Sdf.ValueTypeNames.Token).Set("st")
        tex = UsdShade.Shader.Define(self.stage, mp.AppendChild("texture"))
        tex.CreateIdAttr("UsdUVTexture")
        tex.CreateInput("file", Sdf.ValueTypeNames.Asset).Set(png.name)
        tex.CreateInput("st", Sdf.ValueTypeNames.Float2).ConnectToSource(
            reader.ConnectableAPI(), "result")
        surf.CreateInput("diffuseColor", Sdf.ValueTypeNames.Color3f).ConnectToSource(
            tex.ConnectableAPI(), "rgb")
        mat.CreateSurfaceOutput().ConnectToSource(surf.ConnectableAPI(), "surface")
        UsdShade.MaterialBindingAPI.Apply(mesh.GetPrim()).Bind(mat)

    def frame(self, k: int, skins: dict, xpos, xquat) -> None:
        Gf, Sdf, Tf, Usd, UsdGeom, Vt = self._pxr
        first = self.last < 0
        self.last = k
        bodies = np.arange(len(self.tree.frames))
        pos, quat = relative_poses(xpos, xquat, self.tree.parent, bodies)
        for b in range(1, len(bodies)):
            t_op, q_op = self.ops[b]
            t, q = Gf.Vec3d(*map(float, pos[b])), Gf.Quatd(*map(float, quat[b]))
            if b in self.moving:
                t_op.Set(t, k)
                q_op.Set(q, k)
            elif first:
                t_op.Set(t)
                q_op.Set(q)
        for name, s in skins.items():
            mesh = self._skin(name, s)
            v = s.vertices.astype(np.float32)
            mesh.GetPointsAttr().Set(Vt.Vec3fArray.FromNumpy(v), k)
            if s.normals is not None:
                mesh.GetNormalsAttr().Set(Vt.Vec3fArray.FromNumpy(
                    np.asarray(s.normals, np.float32)), k)
            lo, hi = (v.min(axis=0), v.max(axis=0)) if len(v) else (np.zeros(3), np.zeros(3))
            mesh.GetExtentAttr().Set(Vt.Vec3fArray([Gf.Vec3f(*map(float, lo)),
                                                    Gf.Vec3f(*map(float, hi))]), k)
            if not s.fixed:
                mesh.GetFaceVertexCountsAttr().Set(Vt.IntArray.FromNumpy(
                    np.full(len(s.faces), 3, np.int32)), k)
                mesh.GetFaceVertexIndicesAttr().Set(Vt.IntArray.FromNumpy(
                    np.asarray(s.faces, np.int32).ravel()), k)

    def close(self) -> None:
        if self.stage is None:
            return
        self.stage.SetEndTimeCode(max(self.last, 0))
        self.stage.GetRootLayer().Save()
        log.info("wrote %s (%d frames)", self.path, self.last + 1)
        self.stage = None


def open_exporter(folder: str | Path, fmt: str, tree: BodyTree, fps: float,
                  skin_rgba=None):
    """An exporter of a run's frames: ``frame(k, skins, xpos, xquat)`` per rendered frame
    (``skins``: part name -> :class:`SkinFrame`; ``xpos`` (nbody, 3) m and ``xquat``
    (nbody, 4) wxyz: MuJoCo's body poses), ``close()`` at the end (writes the USD stage).

    Raises:
        SpecError: For an unknown format, or USD without ``usd-core``.
    """
    if fmt not in EXPORT_FORMATS:
        raise SpecError(f"export format must be one of {EXPORT_FORMATS}, got {fmt!r}")
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    if fmt == "usd":
        return _UsdStage(folder, tree, fps, skin_rgba)
    if fmt == "glb":
        return _GlbScenes(folder, tree, skin_rgba)
    return _MeshFiles(folder, fmt)


def export_recording(rrd: str | Path, folder: str | Path, fmt: str = "usd") -> Path:
    """Convert a flesh recording to ``fmt`` after the fact (``flesh export RUN.rrd``).

    The skins and body poses come from the recording; the rigid geoms from the MJCF it names
    (recorded by :meth:`flesh.record.Recorder.log_source`), loaded again.

    Returns:
        The folder written to.

    Raises:
        SceneError: The recording holds no source, or its MJCF is gone (one line, why).
    """
    from flesh.bodytree import body_tree, model_name, world_poses
    from flesh.record import STATIC, read_rrd_skins, read_rrd_source, read_rrd_transforms
    from flesh.scene import load_scene

    rrd = Path(rrd)
    src = read_rrd_source(rrd)
    if src is None:
        raise SceneError(f"{rrd}: the recording does not name the MJCF it was made from (not "
                         "made by this flesh run); rerun it with --export DIR --format "
                         f"{fmt}")
    xml, fps = src
    if not Path(xml).is_file():
        raise SceneError(f"{rrd}: its MJCF {xml} is gone; the rigid model cannot be rebuilt")
    scene = load_scene(xml)
    tree = body_tree(scene.model, model_name(scene.model, scene.name),
                     skip_geoms=scene.coated_geoms)
    tf = read_rrd_transforms(rrd)
    skins = read_rrd_skins(rrd)
    n = len(tree.frames)
    carrier = {k.body: k.child for k in tree.links if k.body >= 0}  # link carrying the pose
    frames = sorted({k for p in skins.values() for k in p if k != STATIC}
                    | {k for _, poses in tf.values() for k in poses if k != STATIC})
    pos, quat = np.zeros((n, 3)), np.tile([1.0, 0.0, 0.0, 0.0], (n, 1))
    for b, child in carrier.items():
        if STATIC in tf.get(child, ("", {}))[1]:
            pose = tf[child][1][STATIC]
            pos[b], quat[b] = pose[:3], pose[3:]
    state: dict[str, dict[str, np.ndarray]] = {}
    fixed = {p: sum("triangle_indices" in v for k, v in s.items() if k != STATIC) <= 1
             for p, s in skins.items()}
    uv = {}
    for p, s in skins.items():
        st = s.get(STATIC, {}).get("vertex_texcoords")
        if st is not None:  # Rerun's texture origin is the top left; USD's the bottom left
            uv[p] = np.column_stack([st[:, 0], 1.0 - st[:, 1]])
    out = open_exporter(folder, fmt, tree, fps, scene.render.color)
    for k in frames:
        for b, child in carrier.items():
            pose = tf.get(child, ("", {}))[1].get(k)
            if pose is not None:
                pos[b], quat[b] = pose[:3], pose[3:]
        xpos, xquat = world_poses(tree, pos, quat)
        now = {}
        for p, s in skins.items():
            cur = state.setdefault(p, {})
            cur.update(s.get(k, {}))
            if "vertex_positions" in cur and "triangle_indices" in cur:
                now[p] = SkinFrame(cur["vertex_positions"],
                                   cur["triangle_indices"].astype(np.int64),
                                   cur.get("vertex_normals"), fixed[p], uv.get(p))
        out.frame(k, now, xpos, xquat)
    out.close()
    return Path(folder)

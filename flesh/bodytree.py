"""The rigid MuJoCo side of a scene as flesh's outputs show it: the body tree and its geoms.

Owns the names and the frame graph that the recording (:mod:`flesh.record`) and the exports
(:mod:`flesh.export`) share. Names follow ``rerun.mjcf.MjcfTree`` of rerun-sdk 0.46 (the
layout Rerun's own MJCF loader logs), so a flesh recording and one of Rerun's loader overlay:

- the model is named by its MJCF ``model`` attribute, else the file's stem;
- a body is a transform frame named after it (``body_<id>`` if unnamed, ``world`` for the
  world body); a body with joints ``j1 .. jn`` (n >= 2) chains through the intermediate
  frames ``<body>::<j1> .. <body>::<j(n-1)>`` (unnamed joints are ``joint_<id>``);
- a geom's entity is ``<model>/visual_geometries/<body>/<geom>``, or
  ``<model>/collision_geometries/<type>/<body>/<geom>`` for group 3 (MuJoCo's collision-only
  convention); an unnamed geom is ``geom_<k>``, k its index among its body's geoms. The geom
  entity lives in its body's frame with the geom's pose in that frame as an instance pose.

flesh moves the frames itself from MuJoCo's ``xpos``/``xquat`` (mocap bodies and kinematic
clips included): each body's pose in its parent's frame rides on the first link of its
chain, the other links are identities, so the composed chain is exactly MuJoCo's pose.
Reads ``MjModel`` only; world poses come from :func:`flesh.coupling.body_poses`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import mujoco
import numba as nb
import numpy as np

from flesh.coupling import GEOM_TYPE_NAMES
from flesh.vec import rotate

__all__ = ["BodyTree", "Geom", "Link", "body_tree", "model_name", "relative_poses"]

COLLISION_GROUP = 3
"""Geom group MuJoCo models use for collision-only geoms (hidden in MuJoCo's viewer);
``MjcfTree`` files them under ``collision_geometries``."""

DRAWN_TYPES = ("plane", "sphere", "capsule", "ellipsoid", "box", "cylinder", "mesh")
"""Geom types the outputs draw (height fields and SDFs are left out)."""

MUJOCO_DEFAULT_MODEL_NAME = "MuJoCo Model"
"""The name MuJoCo gives a model whose MJCF has no ``model`` attribute."""


@dataclass(frozen=True)
class Link:
    """One edge of the frame graph: ``child`` placed in ``parent``.

    Attributes:
        parent: parent frame name.
        child: child frame name.
        body: body id whose pose relative to its parent this link carries, or -1 for an
            identity link (an intermediate joint frame).
        moving: True when the carried pose changes (the body has joints or is a mocap body).
    """

    parent: str
    child: str
    body: int
    moving: bool


@dataclass(frozen=True)
class Geom:
    """A drawn MuJoCo geom in its body's frame.

    Attributes:
        id: geom id.
        name: geom name (``geom_<k>`` if unnamed).
        path: entity path parts (see the module docstring).
        body: body id; ``frame`` its frame name.
        type: one of :data:`DRAWN_TYPES`.
        size: (3,) ``geom_size``, m.
        rgba: (4,) float in [0, 1], the colour MuJoCo draws (material's if any).
        pos: (3,) geom position in the body frame, m; quat: (4,) wxyz.
        vertices: (V, 3) mesh vertices in the geom frame, m (meshes only, else None).
        faces: (F, 3) int mesh faces (meshes only).
    """

    id: int
    name: str
    path: tuple[str, ...]
    body: int
    frame: str
    type: str
    size: np.ndarray
    rgba: np.ndarray
    pos: np.ndarray
    quat: np.ndarray
    vertices: np.ndarray | None = None
    faces: np.ndarray | None = None


@dataclass(frozen=True)
class BodyTree:
    """The body tree of a model, named as ``MjcfTree`` names it.

    Attributes:
        model: model name, the root of the entity paths.
        frames: (nbody,) frame name of each body.
        parent: (nbody,) int64 parent body id (0 for the world's children and the world).
        links: the frame graph, parents before children.
        geoms: the drawn geoms (coated geoms and invisible ones left out by the caller).
    """

    model: str
    frames: tuple[str, ...]
    parent: np.ndarray
    links: tuple[Link, ...]
    geoms: tuple[Geom, ...]

    @property
    def moving_bodies(self) -> np.ndarray:
        """(M,) int64 ids of the bodies whose pose in their parent changes."""
        return np.array([k.body for k in self.links if k.moving], dtype=np.int64)


def model_name(model: mujoco.MjModel, fallback: str) -> str:
    """The model's name as ``MjcfTree`` gives it: the MJCF ``model`` attribute, else
    ``fallback`` (the MJCF file's stem)."""
    name = model.names[: model.names.index(b"\0")].decode() if model.names else ""
    return name if name and name != MUJOCO_DEFAULT_MODEL_NAME else fallback


def _name(model, obj, i: int, default: str) -> str:
    return mujoco.mj_id2name(model, obj, i) or default


def geom_color(model: mujoco.MjModel, g: int) -> np.ndarray:
    """The RGBA MuJoCo draws geom g with: its material's when it has one, else its own."""
    mat = int(model.geom_matid[g])
    return (model.mat_rgba[mat] if mat >= 0 else model.geom_rgba[g]).astype(float)


def body_tree(model: mujoco.MjModel, name: str, skip_geoms=()) -> BodyTree:
    """The body tree and drawn geoms of ``model``.

    Args:
        model: the compiled model.
        name: the model name (:func:`model_name`).
        skip_geoms: geom ids not to draw (e.g. those the flesh coats: its skin shows them).
            Geoms with alpha 0 and height fields/SDFs are never drawn.
    """
    B = mujoco.mjtObj
    frames = tuple("world" if b == 0 else _name(model, B.mjOBJ_BODY, b, f"body_{b}")
                   for b in range(model.nbody))
    parent = model.body_parentid.astype(np.int64).copy()
    links = []
    for b in range(1, model.nbody):
        j0, nj = int(model.body_jntadr[b]), int(model.body_jntnum[b])
        moving = nj > 0 or int(model.body_mocapid[b]) >= 0
        chain = [frames[parent[b]]]
        chain += [f"{frames[b]}::{_name(model, B.mjOBJ_JOINT, j, f'joint_{j}')}"
                  for j in range(j0, j0 + nj - 1)]
        chain.append(frames[b])
        for k in range(len(chain) - 1):
            links.append(Link(chain[k], chain[k + 1], b if k == 0 else -1, moving and k == 0))
    skip = {int(g) for g in skip_geoms}
    geoms = []
    for b in range(model.nbody):
        g0, ng = int(model.body_geomadr[b]), int(model.body_geomnum[b])
        for k, g in enumerate(range(g0, g0 + ng) if g0 >= 0 else ()):
            gtype = GEOM_TYPE_NAMES.get(int(model.geom_type[g]))
            rgba = geom_color(model, g)
            if g in skip or gtype not in DRAWN_TYPES or rgba[3] == 0:
                continue
            gname = _name(model, B.mjOBJ_GEOM, g, f"geom_{k}")
            if int(model.geom_group[g]) == COLLISION_GROUP:
                path = (name, "collision_geometries", gtype, frames[b], gname)
            else:
                path = (name, "visual_geometries", frames[b], gname)
            verts = faces = None
            if gtype == "mesh":
                mid = int(model.geom_dataid[g])
                v0, nv = int(model.mesh_vertadr[mid]), int(model.mesh_vertnum[mid])
                f0, nf = int(model.mesh_faceadr[mid]), int(model.mesh_facenum[mid])
                verts = model.mesh_vert[v0:v0 + nv].astype(np.float64)
                faces = model.mesh_face[f0:f0 + nf].astype(np.int64)
            geoms.append(Geom(g, gname, path, b, frames[b], gtype,
                              model.geom_size[g].astype(float), rgba,
                              model.geom_pos[g].astype(float), model.geom_quat[g].astype(float),
                              verts, faces))
    return BodyTree(name, frames, parent, tuple(links), tuple(geoms))


def _quat_mul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product of (N, 4) wxyz quaternions."""
    w1, x1, y1, z1 = a.T
    w2, x2, y2, z2 = b.T
    return np.stack([w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2,
                     w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
                     w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2,
                     w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2], axis=1)


def relative_poses(xpos: np.ndarray, xquat: np.ndarray, parent: np.ndarray, bodies: np.ndarray
                   ) -> tuple[np.ndarray, np.ndarray]:
    """Poses of ``bodies`` in their parents' frames from world poses.

    Args:
        xpos: (nbody, 3) world positions, m; xquat: (nbody, 4) world orientations, wxyz.
        parent: (nbody,) parent body ids.
        bodies: (M,) body ids.

    Returns:
        ((M, 3) positions in the parent frame, m; (M, 4) wxyz orientations in the parent).
    """
    b = np.ascontiguousarray(bodies, dtype=np.int64)
    pos, quat = np.empty((len(b), 3)), np.empty((len(b), 4))
    _relative_into(np.ascontiguousarray(xpos, dtype=float),
                   np.ascontiguousarray(xquat, dtype=float),
                   np.ascontiguousarray(parent, dtype=np.int64), b, pos, quat)
    return pos, quat


@nb.njit(cache=True, _nrt=False, error_model="numpy")
def _relative_into(xpos, xquat, parent, bodies, pos, quat):
    """:func:`relative_poses` into ``pos`` (M, 3), ``quat`` (M, 4): the parent's inverse
    rotation applied as :func:`flesh.vec.rotate` applies it (``v + w t + u x t``, ``t = 2 u
    x v``), the Hamilton product of :func:`_quat_mul` and NumPy's row norm (the squares
    summed in order), operation for operation: the NumPy expressions' values bit for bit
    (a call of ~20 small array operations cost ~0.15 ms a frame)."""
    for i in range(bodies.shape[0]):
        b = bodies[i]
        p = parent[b]
        w1, x1, y1, z1 = xquat[p, 0], -xquat[p, 1], -xquat[p, 2], -xquat[p, 3]
        vx, vy, vz = xpos[b, 0] - xpos[p, 0], xpos[b, 1] - xpos[p, 1], xpos[b, 2] - xpos[p, 2]
        tx = 2.0 * (y1 * vz - z1 * vy)
        ty = 2.0 * (z1 * vx - x1 * vz)
        tz = 2.0 * (x1 * vy - y1 * vx)
        pos[i, 0] = vx + w1 * tx + (y1 * tz - z1 * ty)
        pos[i, 1] = vy + w1 * ty + (z1 * tx - x1 * tz)
        pos[i, 2] = vz + w1 * tz + (x1 * ty - y1 * tx)
        w2, x2, y2, z2 = xquat[b, 0], xquat[b, 1], xquat[b, 2], xquat[b, 3]
        qw = w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2
        qx = w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2
        qy = w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2
        qz = w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2
        n = math.sqrt(qw * qw + qx * qx + qy * qy + qz * qz)
        quat[i, 0], quat[i, 1], quat[i, 2], quat[i, 3] = qw / n, qx / n, qy / n, qz / n


def world_poses(tree: BodyTree, pos_rel: np.ndarray, quat_rel: np.ndarray) -> tuple[
        np.ndarray, np.ndarray]:
    """Compose poses in parent frames (nbody, ...) back to world poses, parents first.

    The inverse of :func:`relative_poses` over the whole tree (the world body at identity);
    used by readers of a recording.
    """
    n = len(tree.frames)
    xpos, xquat = np.zeros((n, 3)), np.tile([1.0, 0.0, 0.0, 0.0], (n, 1))
    for b in range(1, n):
        p = tree.parent[b]
        xquat[b] = _quat_mul(xquat[p:p + 1], quat_rel[b:b + 1])[0]
        xpos[b] = xpos[p] + rotate(xquat[p:p + 1], pos_rel[b:b + 1])[0]
    return xpos, xquat

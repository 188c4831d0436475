"""The only code that reads or writes MuJoCo's ``MjData`` (and the few ``MjModel`` fields
flesh changes at run time).

For now it holds the primitives the step loop is built from:

- :func:`point_forces_to_wrenches`: forces at world points -> per-body wrenches about the
  centres of mass (pure NumPy).
- :func:`write_xfrc`: write those wrenches into ``data.xfrc_applied`` for the bodies flesh
  owns (clearing them first: ``xfrc_applied`` persists across steps).
- :func:`resolve_anchors` / :func:`write_anchors`: make the springs of flesh points hung on
  mocap control points (see :mod:`flesh.fleshpoints`) follow the control points.

All values are world frame, SI (N, N m, m, m/s).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numba as nb
import numpy as np

from flesh.errors import SceneError, SpecError
from flesh.fleshpoints import FleshPoint
from flesh.layout import INLINED
from flesh.vec import rotate

__all__ = [
    "AnchorIndex",
    "XfrcMixer",
    "apply_controls",
    "apply_mocap",
    "apply_qpos",
    "forward",
    "kinematics",
    "new_data",
    "set_collision_filters",
    "step1",
    "step2",
    "write_anchor_damping",
    "write_anchor_springs",
    "write_xfrc_sum",
    "contact_mobility",
    "point_forces_to_wrenches",
    "add_side_wrenches",
    "resolve_anchors",
    "write_anchors",
    "write_xfrc",
]


def point_forces_to_wrenches(
    xipos: np.ndarray, body_id: np.ndarray, point: np.ndarray, force: np.ndarray
) -> np.ndarray:
    """Sums point forces into wrenches about each body's centre of mass.

    A force F at world point p on body b contributes ``[F, cross(p - xipos[b], F)]`` to row
    b, the layout of ``xfrc_applied`` (the same as ``mj_applyFT`` at p). Several forces on one
    body accumulate.

    Args:
        xipos: (nbody, 3) world centres of mass (``data.xipos``), m.
        body_id: (K,) int body index of each force.
        point: (K, 3) world application points, m.
        force: (K, 3) world forces, N.

    Returns:
        (nbody, 6) wrenches ``[force (N), torque (N m)]``, world frame, about ``xipos``.

    Raises:
        SpecError: Mismatched shapes or a body index outside [0, nbody).
    """
    xipos = np.asarray(xipos, dtype=np.float64)
    body_id = np.asarray(body_id)
    point = np.asarray(point, dtype=np.float64)
    force = np.asarray(force, dtype=np.float64)
    nbody = xipos.shape[0] if xipos.ndim == 2 else -1
    if xipos.ndim != 2 or xipos.shape[1] != 3:
        raise SpecError(f"xipos must have shape (nbody, 3), got {xipos.shape}")
    k = body_id.shape[0] if body_id.ndim == 1 else -1
    if body_id.ndim != 1 or (k > 0 and not np.issubdtype(body_id.dtype, np.integer)):
        raise SpecError(f"body_id must be a (K,) integer array, got {body_id.dtype} "
                        f"{body_id.shape}")
    if point.shape != (k, 3) or force.shape != (k, 3):
        raise SpecError(f"point and force must have shape ({k}, 3), got {point.shape} and "
                        f"{force.shape}")
    body_id = body_id.astype(np.int64)
    if k and (body_id.min() < 0 or body_id.max() >= nbody):
        raise SpecError(f"body_id must lie in [0, {nbody}), got range "
                        f"[{body_id.min()}, {body_id.max()}]")
    wrench = np.zeros((nbody, 6))
    _add_wrenches(np.ascontiguousarray(xipos), body_id, point, force, wrench)
    return wrench


@nb.njit(cache=True, _nrt=False, error_model="numpy")
def _add_wrenches(xipos, body, point, force, out):
    """out[b] += [F, (p - xipos[b]) x F] for each point force, in order (as ``np.add.at``
    of ``np.cross``'s products: the same sums bit for bit)."""
    for k in range(body.shape[0]):
        _add_point_force(xipos, body[k], point, force, k, out)


@nb.njit(cache=True, **INLINED, error_model="numpy")
def _add_point_force(xipos, b, point, force, k, out):
    """out[b] += [F_k, (p_k - xipos[b]) x F_k]."""
    rx = point[k, 0] - xipos[b, 0]
    ry = point[k, 1] - xipos[b, 1]
    rz = point[k, 2] - xipos[b, 2]
    fx, fy, fz = force[k, 0], force[k, 1], force[k, 2]
    out[b, 0] += fx
    out[b, 1] += fy
    out[b, 2] += fz
    out[b, 3] += ry * fz - rz * fy
    out[b, 4] += rz * fx - rx * fz
    out[b, 5] += rx * fy - ry * fx


def add_side_wrenches(xipos: np.ndarray, body: np.ndarray, point: np.ndarray,
                      force: np.ndarray, wrench: np.ndarray, scratch: np.ndarray) -> None:
    """``wrench += point_forces_to_wrenches(...)`` of one contact side's point forces on
    bodies other than the world (``body > 0``), without its checks (flesh's own patches:
    body ids from the model, (K, 3) float64 rows), the same sums bit for bit.

    Args:
        xipos: (nbody, 3) world centres of mass, m (C-contiguous).
        body: (K,) int64 body of each force; point, force: (K, 3) world m and N.
        wrench: (nbody, 6) accumulated wrenches, updated in place.
        scratch: (nbody, 6) work array.
    """
    _add_side(xipos, body, point, force, wrench, scratch)


@nb.njit(cache=True, _nrt=False, error_model="numpy")
def _add_side(xipos, body, point, force, wrench, scratch):
    # one side's wrenches summed apart, then added: the order of the checked path
    any_ = False
    for k in range(body.shape[0]):
        if body[k] > 0:
            any_ = True
            break
    if not any_:
        return
    for b in range(scratch.shape[0]):
        for a in range(6):
            scratch[b, a] = 0.0
    for k in range(body.shape[0]):
        if body[k] > 0:
            _add_point_force(xipos, body[k], point, force, k, scratch)
    for b in range(scratch.shape[0]):
        for a in range(6):
            wrench[b, a] += scratch[b, a]


def write_xfrc(data, owned_body_ids: np.ndarray, wrenches: np.ndarray) -> None:
    """Clears the ``xfrc_applied`` rows flesh owns, then writes the new wrenches there.

    Rows of bodies flesh does not own are left untouched (a user's perturbation survives).

    Args:
        data: ``mujoco.MjData``.
        owned_body_ids: (B,) int indices of the bodies whose rows flesh owns.
        wrenches: (nbody, 6) world wrenches about the centres of mass, as returned by
            :func:`point_forces_to_wrenches`.

    Raises:
        SpecError: Wrong shape, or a non-zero wrench on a body flesh does not own.
    """
    xfrc = data.xfrc_applied
    wrenches = np.asarray(wrenches, dtype=np.float64)
    if wrenches.shape != xfrc.shape:
        raise SpecError(f"wrenches must have shape {xfrc.shape}, got {wrenches.shape}")
    owned = np.asarray(owned_body_ids, dtype=np.int64)
    if owned.size and (owned.min() < 0 or owned.max() >= xfrc.shape[0]):
        raise SpecError(f"owned body ids must lie in [0, {xfrc.shape[0]}), got "
                        f"{owned.tolist()}")
    stray = _write_owned(np.ascontiguousarray(wrenches), owned, xfrc)
    if stray >= 0:
        raise SpecError(f"wrench on body {stray}, which flesh does not own "
                        f"(owned: {owned.tolist()}): {wrenches[stray]}")


@nb.njit(cache=True, _nrt=True, error_model="python")
def _write_owned(wrenches, owned, xfrc):
    """Copy the owned rows of ``wrenches`` into ``xfrc``, unless another row is non-zero:
    then write nothing and return that row (else -1)."""
    mine = np.zeros(xfrc.shape[0], dtype=np.bool_)
    for b in owned:
        mine[b] = True
    for b in range(xfrc.shape[0]):
        if not mine[b]:
            for k in range(6):
                if wrenches[b, k] != 0.0:
                    return b
    for b in owned:
        for k in range(6):
            xfrc[b, k] = wrenches[b, k]
    return -1


class XfrcMixer:
    """The user's part and flesh's part of ``xfrc_applied``, kept apart (attached engines).

    MuJoCo has one ``xfrc_applied``; flesh writes the sum there. An entry the user changed
    since flesh's last write is the user's new value (assign a perturbation as without
    flesh, ``xfrc_applied[b, :3] = F``; ``+=`` would add to flesh's last part too); an entry
    left alone keeps the user's previous part.

    Attributes:
        user: (nbody, 6) the user's part, world wrenches about the centres of mass.
        flesh: (nbody, 6) flesh's part of the last step.
        written: (nbody, 6) what flesh last wrote (user + flesh).
    """

    def __init__(self, data):
        self.user = np.array(data.xfrc_applied, dtype=np.float64)
        self.flesh = np.zeros_like(self.user)
        self.written = self.user.copy()


def write_xfrc_sum(data, mixer: XfrcMixer, flesh: np.ndarray | None) -> None:
    """``xfrc_applied = user + flesh``, the user's part taken from what is there now (see
    :class:`XfrcMixer`); None removes flesh's part (detach)."""
    xfrc = data.xfrc_applied
    changed = xfrc != mixer.written
    mixer.user[changed] = xfrc[changed]
    if flesh is None:
        xfrc[:] = mixer.user
        return
    flesh = np.asarray(flesh, dtype=np.float64)
    if flesh.shape != xfrc.shape:
        raise SpecError(f"wrenches must have shape {xfrc.shape}, got {flesh.shape}")
    mixer.flesh = flesh.copy()
    xfrc[:] = mixer.user + mixer.flesh
    mixer.written = np.array(xfrc)


@dataclass(frozen=True)
class AnchorIndex:
    """Resolved indices of flesh points hung on mocap control points.

    Attributes:
        mocap_id: (N,) int64 mocap index of each point's control point.
        qpos_adr: (N, 3) int64 qpos addresses of the x, y, z world slide joints.
        dof_adr: (N, 3) int64 dof addresses of the same joints.
        pos_local: (N, 3) anchor offset in the control point's frame, m.
        damping: (N,) slide joint damping, N s/m.
    """

    mocap_id: np.ndarray
    qpos_adr: np.ndarray
    dof_adr: np.ndarray
    pos_local: np.ndarray
    damping: np.ndarray


def resolve_anchors(model, points: Sequence[FleshPoint]) -> AnchorIndex:
    """Resolves the mocap-anchored flesh points (others are skipped) against a model.

    Args:
        model: ``mujoco.MjModel`` compiled from the XML :func:`flesh.fleshpoints.add_flesh_points`
            returned.
        points: Flesh point records from that call.

    Raises:
        SceneError: A named body or joint is missing, or the parent is not a mocap body.
    """
    import mujoco

    mids, qadr, dadr, loc, damp = [], [], [], [], []
    for p in points:
        if not p.mocap:
            continue
        bid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, p.parent)
        if bid < 0 or model.body_mocapid[bid] < 0:
            raise SceneError(f"flesh point {p.name!r}: parent {p.parent!r} must be a mocap "
                             f"body of the model, got body id {bid}")
        mids.append(int(model.body_mocapid[bid]))
        qa, da = [], []
        for jn in p.joint_names:
            jid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, jn)
            if jid < 0:
                raise SceneError(f"flesh point {p.name!r}: joint {jn!r} not in the model")
            qa.append(int(model.jnt_qposadr[jid]))
            da.append(int(model.jnt_dofadr[jid]))
        qadr.append(qa)
        dadr.append(da)
        loc.append(p.pos_local)
        damp.append(p.damping)
    return AnchorIndex(
        mocap_id=np.array(mids, dtype=np.int64),
        qpos_adr=np.array(qadr, dtype=np.int64).reshape(-1, 3),
        dof_adr=np.array(dadr, dtype=np.int64).reshape(-1, 3),
        pos_local=np.array(loc, dtype=np.float64).reshape(-1, 3),
        damping=np.array(damp, dtype=np.float64),
    )


def write_anchors(model, data, index: AnchorIndex, anchor_vel: np.ndarray | None = None) -> None:
    """Moves the spring rest positions of mocap-anchored flesh points onto their anchors.

    Sets ``model.qpos_spring`` of each point's world slide joints to the anchor's world
    position ``mocap_pos + R(mocap_quat) pos_local`` (the joints measure world coordinates,
    see :mod:`flesh.fleshpoints`). Call before every ``mj_step`` (or ``mj_step1``).

    MuJoCo's joint damping acts on the absolute velocity; a mocap body has none. To damp the
    velocity relative to a moving anchor, pass the anchor's velocity (e.g. the track
    derivative): ``damping * anchor_vel`` is written into ``data.qfrc_applied`` on those
    dofs (which flesh then owns); with None those entries are zeroed.

    Args:
        model: ``mujoco.MjModel`` (``qpos_spring`` is modified).
        data: ``mujoco.MjData`` (reads ``mocap_pos``, ``mocap_quat``; writes
            ``qfrc_applied``).
        index: From :func:`resolve_anchors`.
        anchor_vel: (N, 3) world anchor velocities, m/s, or None.
    """
    write_anchor_springs(model, data, index)
    write_anchor_damping(data, index, anchor_vel)


def write_anchor_springs(model, data, index: AnchorIndex) -> None:
    """The springs half of :func:`write_anchors`: ``model.qpos_spring`` on the anchors."""
    if index.mocap_id.size == 0:
        return
    pos = data.mocap_pos[index.mocap_id]
    if np.any(index.pos_local != 0.0):
        quat = data.mocap_quat[index.mocap_id]
        quat = quat / np.linalg.norm(quat, axis=1, keepdims=True)
        pos = pos + rotate(quat, index.pos_local)
    model.qpos_spring[index.qpos_adr] = pos


def write_anchor_damping(data, index: AnchorIndex, anchor_vel: np.ndarray | None) -> None:
    """The damping half of :func:`write_anchors`: ``data.qfrc_applied`` on the anchors'
    dofs, ``damping * anchor_vel`` (zero with None)."""
    if index.mocap_id.size == 0:
        return
    if anchor_vel is None:
        data.qfrc_applied[index.dof_adr] = 0.0
    else:
        v = np.asarray(anchor_vel, dtype=np.float64)
        if v.shape != index.pos_local.shape:
            raise SpecError(f"anchor_vel must have shape {index.pos_local.shape}, got {v.shape}")
        data.qfrc_applied[index.dof_adr] = index.damping[:, None] * v


# ============================================================================ the step loop
# Everything below is called by flesh.sim once per physics step (section 2.3); it is kept
# here so that this module stays the only one touching MjData.

GEOM_TYPE_NAMES = {0: "plane", 1: "hfield", 2: "sphere", 3: "capsule", 4: "ellipsoid",
                   5: "cylinder", 6: "box", 7: "mesh", 8: "sdf"}


def read_frames(data, frame_body: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """World poses of the bodies the layer's frames ride on (after ``mj_step1``).

    Returns:
        ((F, 3) positions in m, (F, 3, 3) rotations local -> world).
    """
    return data.xpos[frame_body], data.xmat[frame_body].reshape(-1, 3, 3)


def body_velocities(model, data, body_ids: np.ndarray) -> np.ndarray:
    """Rigid-body velocity fields of bodies as rows ``[v, w, o]`` (m/s, rad/s, m; world).

    The velocity at x is ``v + w x (x - o)``. Read from ``cvel`` (valid after
    ``mj_step1``): MuJoCo's spatial velocity [rot, lin] with world orientation about the
    subtree centre of mass of the body's root, so ``o`` is that point. -1 entries (no body)
    give zeros. Vectorised: one call for all bodies.
    """
    b = np.asarray(body_ids, dtype=np.int64)
    if b.size and b.max() >= model.nbody:  # the compiled reads are not bounds-checked
        raise SpecError(f"body ids must lie below nbody = {model.nbody} (-1: none), got "
                        f"{int(b.max())}")
    out = np.zeros((len(b), 9))
    _velocities_into(data.cvel, data.subtree_com, model.body_rootid, b, out)
    return out


@nb.njit(cache=True, _nrt=True, error_model="python")
def _velocities_into(cvel, subtree_com, rootid, b, out):
    """:func:`body_velocities`' rows into ``out`` (zeros where ``b < 0``)."""
    for k in range(len(b)):
        if b[k] >= 0:
            for i in range(3):
                out[k, i] = cvel[b[k], 3 + i]
                out[k, 3 + i] = cvel[b[k], i]
                out[k, 6 + i] = subtree_com[rootid[b[k]], i]


def contact_mobility(model, data):
    """The inverse inertia of contact points, from MuJoCo's mass matrix (after ``mj_step1``).

    Returns a callable ``mobility(body (B,), weight (B,), point (B, 3)) -> (3, 3)``: with
    ``J = sum_b weight_b J_b(point_b)`` (``mj_jac``'s translational Jacobians, 3 x nv), the
    matrix ``J M^-1 J^T`` (1/kg, world): the velocity change of ``sum_b weight_b v_b(point_b)``
    per unit impulse along it. Exact for articulated bodies; mocap and world-welded bodies
    have no dofs and contribute nothing. Used by :mod:`flesh.friction`.
    """
    import mujoco

    nv = model.nv
    jacp = np.zeros((3, nv))

    def mobility(body, weight, point):
        J = np.zeros((3, nv))
        for b, w, p in zip(body, weight, point, strict=True):
            mujoco.mj_jac(model, data, jacp, None, np.asarray(p, dtype=np.float64), int(b))
            J += w * jacp
        if nv == 0 or not J.any():
            return np.zeros((3, 3))
        X = np.empty_like(J)
        mujoco.mj_solveM(model, data, X, J)
        A = J @ X.T
        return 0.5 * (A + A.T)

    return mobility


@dataclass(frozen=True)
class ObstacleGeoms:
    """Static description of the geoms flesh treats as rigid obstacles.

    Attributes:
        geom_id: (n,) int64 geom ids.
        type: n type names (see :data:`flesh.obstacles.TYPES`).
        body: (n,) int64 body carrying each geom.
        mesh: n (vertices (V, 3), faces (F, 3)) in the geom frame, or None; an hfield:
            (heights (nrow, ncol) m, [size x, size y, base depth] m).
        names: n geom names (``geom<i>`` when unnamed).
        friction: (n,) MuJoCo ``geom_friction[:, 0]`` (sliding mu).
        priority: (n,) int64 MuJoCo ``geom_priority``.
    """

    geom_id: np.ndarray
    type: tuple[str, ...]
    body: np.ndarray
    mesh: tuple
    names: tuple[str, ...]
    friction: np.ndarray | None = None
    priority: np.ndarray | None = None


def describe_obstacles(model, geom_ids: np.ndarray) -> ObstacleGeoms:
    """Resolve obstacle geoms once (types, bodies, mesh vertices in the geom frame).

    Raises:
        SceneError: a geom type flesh cannot treat as an obstacle (hfield, sdf).
    """
    import mujoco

    types, meshes, names = [], [], []
    for g in np.asarray(geom_ids, dtype=np.int64):
        t = GEOM_TYPE_NAMES.get(int(model.geom_type[g]), "unknown")
        name = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_GEOM, int(g)) or f"geom{g}"
        if t in ("sdf", "unknown"):
            raise SceneError(f"geom {name!r}: type {t!r} cannot be a flesh obstacle; expected "
                             "plane, hfield, sphere, capsule, ellipsoid, box, cylinder or "
                             "mesh")
        mesh = None
        if t == "hfield":  # (heights (nrow, ncol) m, [size x, size y, base depth])
            h = int(model.geom_dataid[g])
            nr, nc = int(model.hfield_nrow[h]), int(model.hfield_ncol[h])
            a = int(model.hfield_adr[h])
            sz = model.hfield_size[h]
            mesh = (model.hfield_data[a:a + nr * nc].reshape(nr, nc) * sz[2],
                    np.array([sz[0], sz[1], sz[3]]))
        if t == "mesh":
            mid = int(model.geom_dataid[g])
            v0, nv = int(model.mesh_vertadr[mid]), int(model.mesh_vertnum[mid])
            f0, nf = int(model.mesh_faceadr[mid]), int(model.mesh_facenum[mid])
            mesh = (model.mesh_vert[v0:v0 + nv].astype(float).copy(),
                    model.mesh_face[f0:f0 + nf].astype(np.int64).copy())
        types.append(t)
        meshes.append(mesh)
        names.append(name)
    ids = np.asarray(geom_ids, dtype=np.int64)
    return ObstacleGeoms(ids, tuple(types), model.geom_bodyid[ids].astype(np.int64),
                         tuple(meshes), tuple(names), model.geom_friction[ids, 0].copy(),
                         model.geom_priority[ids].astype(np.int64))


def read_obstacles(model, data, desc: ObstacleGeoms, cache: list | None = None) -> list:
    """Current poses and velocities of the obstacle geoms as :class:`flesh.obstacles.Obstacle`.

    With ``cache`` (a list kept by the caller), the records are built once (a mesh's convex
    hull, in its local frame, is computed then) and later calls only update their poses and
    velocities in place.
    """
    from flesh.obstacles import Obstacle

    if not len(desc.geom_id):  # a scene without obstacles: nothing to read every step
        if cache is not None:
            cache.clear()
        return [] if cache is None else cache
    fresh = cache is None or len(cache) != len(desc.geom_id)
    out = [] if fresh else cache
    n = len(desc.geom_id)
    # new arrays every step (a record's arrays are never written after it was handed out)
    xpos, xmat, lin_all, ang = np.empty((n, 3)), np.empty((n, 3, 3)), np.empty((n, 3)), \
        np.empty((n, 3))
    _obstacle_motion_into(data.geom_xpos, data.geom_xmat, data.cvel, data.subtree_com,
                          model.body_rootid, desc.geom_id, desc.body, xpos, xmat, lin_all, ang)
    for i, g in enumerate(desc.geom_id):
        pos, mat, lin, w = xpos[i], xmat[i], lin_all[i], ang[i]
        if fresh:
            mesh = desc.mesh[i]
            hf = desc.type[i] == "hfield"
            verts = None if mesh is None or hf else mesh[0]
            faces = None if mesh is None or hf else mesh[1]
            out.append(Obstacle(desc.type[i], mesh[1] if hf else model.geom_size[g].copy(),
                                pos, mat, lin, w, verts, faces, desc.names[i],
                                int(desc.body[i]),
                                1.0 if desc.friction is None else float(desc.friction[i]),
                                0 if desc.priority is None else int(desc.priority[i]),
                                mesh[0] if hf else None))
        else:
            ob = out[i]
            ob.pos, ob.mat, ob.vel, ob.angvel = pos, mat, lin, w
    if fresh and cache is not None:
        cache[:] = out
    return out


@dataclass(frozen=True)
class Channels:
    """Track channels resolved against a model (names resolved once, at load).

    Channel names: ``ctrl/<actuator>``, ``qpos/<joint>`` (1-dof joints: posed kinematically),
    ``mocap/<body>`` (a 3-vector track) or ``mocap/<body>/x|y|z``; any other name is a free
    channel (e.g. a volume target) and is not written to MuJoCo.
    """

    ctrl: tuple  # (track, actuator ids): scalar tracks with the same keys are joined
    qpos: tuple  # (track, qpos adr, dof adr)
    mocap: tuple  # (track, (K,) int64 flat indices into mocap_pos (nmocap * 3)): tracks
    # with the same keys are joined, as ctrl's are


def resolve_channels(model, tracks, source: str = "tracks") -> Channels:
    """Map track channel names onto actuators, joints and mocap bodies.

    Raises:
        SceneError: an unknown actuator, joint or body name, a joint with more than one
            dof, a body that is not mocap, a component other than x, y, z, a value shape
            that does not fit.
    """
    import difflib

    import mujoco

    def lookup(obj, name, what, channel):
        i = mujoco.mj_name2id(model, obj, name)
        if i < 0:
            n = {mujoco.mjtObj.mjOBJ_ACTUATOR: model.nu, mujoco.mjtObj.mjOBJ_JOINT: model.njnt,
                 mujoco.mjtObj.mjOBJ_BODY: model.nbody}[obj]
            names = [mujoco.mj_id2name(model, obj, j) or "" for j in range(n)]
            close = difflib.get_close_matches(name, names, 3)
            raise SceneError(f"{source}: channel {channel!r}: unknown {what} {name!r}"
                             + (f"; did you mean {close}?" if close else ""))
        return i

    ctrl, qpos, mocap = [], [], []
    heads = ("ctrl", "qpos", "mocap")
    for channel, tr in tracks.items():
        head, slash, rest = channel.partition("/")
        shape = tuple(getattr(tr, "value_shape", ()))
        if head in heads and not rest:
            raise SceneError(f"{source}: channel {channel!r}: expected a name after "
                             f"'{head}/', got none")
        close = difflib.get_close_matches(head.lower(), heads, 1, 0.6)
        if head not in heads and slash and close:
            # a free channel (volume targets) must not be a typo of a MuJoCo channel head
            raise SceneError(f"{source}: channel {channel!r}: unknown channel head {head!r}; "
                             f"did you mean '{close[0]}/'? (heads: ctrl/, qpos/, mocap/; "
                             f"a free channel needs a name unlike these)")
        if head == "ctrl" and rest:
            ctrl.append((tr, lookup(mujoco.mjtObj.mjOBJ_ACTUATOR, rest, "actuator", channel)))
        elif head == "qpos" and rest:
            j = lookup(mujoco.mjtObj.mjOBJ_JOINT, rest, "joint", channel)
            if int(model.jnt_type[j]) not in (2, 3):
                raise SceneError(f"{source}: channel {channel!r}: joint {rest!r} must be a "
                                 "hinge or slide joint (one dof)")
            qpos.append((tr, int(model.jnt_qposadr[j]), int(model.jnt_dofadr[j])))
        elif head == "mocap" and rest:
            body, _, comp = rest.partition("/")
            b = lookup(mujoco.mjtObj.mjOBJ_BODY, body, "body", channel)
            mid = int(model.body_mocapid[b])
            if mid < 0:
                raise SceneError(f"{source}: channel {channel!r}: body {body!r} is not a mocap "
                                 "body")
            if comp and comp not in ("x", "y", "z"):
                raise SceneError(f"{source}: channel {channel!r}: component must be x, y or z, "
                                 f"got {comp!r}")
            if not comp and shape not in ((3,),):
                raise SceneError(f"{source}: channel {channel!r}: a whole mocap position "
                                 f"needs 3-vector values, got value shape {shape}")
            flat = 3 * mid + ("xyz".index(comp) if comp else np.arange(3))
            mocap.append((tr, np.atleast_1d(np.asarray(flat, dtype=np.int64))))
    return Channels(_merge_scalar_tracks(ctrl), tuple(qpos), _merge_mocap_tracks(mocap))


def _merge_mocap_tracks(entries):
    """Join the mocap tracks that share key times, interpolation and ends into one track per
    set (the lips' 15 control points, keyed by the MJCF's keys, cost ~0.35 ms a step one by
    one), values flattened: returns (track, (K,) flat indices into mocap_pos) pairs; the
    values are the same to the last bit. Where two channels write one coordinate the later
    wins, as written one by one: those are left as they are, in their order."""
    from flesh.tracks import Track

    flat = [i for _, idx in entries for i in idx]
    if len(set(flat)) < len(flat) or any(getattr(t, "normalize", False) for t, _ in entries):
        return tuple(entries)
    sets: dict = {}
    for tr, idx in entries:
        key = (np.asarray(tr.times).tobytes(), tr.interp, tr.ends)
        sets.setdefault(key, []).append((tr, idx))
    out = []
    for group in sets.values():
        if len(group) == 1:
            out.extend(group)
            continue
        values = np.concatenate([t.values.reshape(len(t.times), -1) for t, _ in group],
                                axis=1)  # the keys (a loop samples t1 as t0)
        first = group[0][0]
        joined = Track("+".join(t.name for t, _ in group), first.times, values,
                       interp=first.interp, ends=first.ends)
        out.append((joined, np.concatenate([idx for _, idx in group])))
    return tuple(out)


def _merge_scalar_tracks(entries):
    """Join scalar tracks that share key times, interpolation and ends into one vector track
    per set, so a step samples them in one call (13 actuator channels cost ~0.5 ms one by
    one). Returns (track, index array) pairs; the values are the same to the last bit."""
    from flesh.tracks import Track

    sets: dict = {}
    for tr, idx in entries:
        if tuple(getattr(tr, "value_shape", ())) != ():
            sets[id(tr)] = ([tr], [idx], True)
            continue
        key = (np.asarray(tr.times).tobytes(), tr.interp, tr.ends)
        sets.setdefault(key, ([], [], False))
        sets[key][0].append(tr)
        sets[key][1].append(idx)
    out = []
    for trs, ids, alone in sets.values():
        if alone or len(trs) == 1:
            out.extend((t, np.array([i], dtype=np.int64)) for t, i in zip(trs, ids, strict=True))
            continue
        # the key values themselves: a loop samples its last key time as its first key
        values = np.stack([t.values for t in trs], axis=1)
        joined = Track("+".join(t.name for t in trs), trs[0].times, values, interp=trs[0].interp,
                       ends=trs[0].ends)
        out.append((joined, np.array(ids, dtype=np.int64)))
    return tuple(out)


def apply_channels(data, ch: Channels, t: float, mocap_rest: np.ndarray,
                   viseme_offset=None, control_mocap_id=None) -> None:
    """Write the tracks at time t: controls, kinematic joint values, mocap positions.

    Mocap positions start from ``mocap_rest`` (nmocap, 3); component tracks replace a
    coordinate; a viseme offset (P, 3) is added to the control points ``control_mocap_id``.
    """
    apply_controls(data, ch, t)
    apply_qpos(data, ch, t)
    apply_mocap(data, ch, t, mocap_rest, viseme_offset, control_mocap_id)


def apply_controls(data, ch: Channels, t: float) -> None:
    """The ``ctrl/`` channels at time t into ``data.ctrl``."""
    for tr, a in ch.ctrl:
        data.ctrl[a] = np.reshape(tr.sample(t), -1)


def apply_qpos(data, ch: Channels, t: float) -> None:
    """The ``qpos/`` channels at time t: joint values and their derivative as velocity."""
    for tr, qa, da in ch.qpos:
        data.qpos[qa] = tr.sample(t)
        data.qvel[da] = tr.derivative(t)


def apply_mocap(data, ch: Channels, t: float, mocap_rest: np.ndarray, viseme_offset=None,
                control_mocap_id=None) -> None:
    """The ``mocap/`` channels (and a viseme offset) at time t into ``data.mocap_pos``."""
    if ch.mocap or viseme_offset is not None:
        pos = mocap_rest.copy()
        flat = pos.reshape(-1)  # a view
        for tr, idx in ch.mocap:
            flat[idx] = np.reshape(tr.sample(t), -1)
        if viseme_offset is not None:
            pos[control_mocap_id] += viseme_offset
        data.mocap_pos[:] = pos


def pose_kinematic(model, data, qpos_adr: np.ndarray, q: np.ndarray, q_next: np.ndarray,
                   dt: float) -> None:
    """Pose the base kinematically (section 2.3's last paragraph): set the clip's qpos and
    the matching qvel (``mj_differentiatePos`` between this step's and the next's pose), so
    the base follows the clip whatever the reaction forces, while the other joints (flesh
    points) stay dynamic.
    """
    import mujoco

    qa = data.qpos.copy()
    qa[qpos_adr] = q
    qb = qa.copy()
    qb[qpos_adr] = q_next
    v = np.zeros(model.nv)
    mujoco.mj_differentiatePos(model, v, dt, qa, qb)
    dofs = _dofs_of_qpos(model, qpos_adr)
    data.qpos[qpos_adr] = q
    data.qvel[dofs] = v[dofs]


def _dofs_of_qpos(model, qpos_adr: np.ndarray) -> np.ndarray:
    adr = set(int(a) for a in qpos_adr)
    dofs = []
    for j in range(model.njnt):
        q0, d0 = int(model.jnt_qposadr[j]), int(model.jnt_dofadr[j])
        nd = {0: 6, 1: 3, 2: 1, 3: 1}[int(model.jnt_type[j])]
        if q0 in adr:
            dofs.extend(range(d0, d0 + nd))
    return np.array(dofs, dtype=np.int64)


def mechanical_energy(model, data) -> tuple[float, float]:
    """(kinetic, potential) energy in J (gravity and MuJoCo springs), computed now."""
    import mujoco

    mujoco.mj_energyPos(model, data)
    mujoco.mj_energyVel(model, data)
    return float(data.energy[1]), float(data.energy[0])


def warning_counts(data) -> np.ndarray:
    """(mjNWARNING,) counts of MuJoCo's warnings so far (compare across steps)."""
    return np.array(data.warning.number, dtype=np.int64)  # one read (a loop costs ~65 us)


def body_poses(data) -> tuple[np.ndarray, np.ndarray]:
    """World poses of all bodies, for outputs: ((nbody, 3) ``xpos``, m; (nbody, 4) ``xquat``,
    wxyz), copies."""
    return data.xpos.copy(), data.xquat.copy()


def body_wrenches(data, body_ids: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The wrenches in ``xfrc_applied`` of ``body_ids`` and where they act, for outputs.

    Returns:
        ((B, 3) world centres of mass ``xipos``, m; (B, 6) ``[force N, torque N m]``, world).
    """
    return data.xipos[body_ids].copy(), data.xfrc_applied[body_ids].copy()


def set_collision_filters(model, coated: np.ndarray, kept: np.ndarray, bit: int) -> None:
    """Turn MuJoCo's own contacts of the coated geoms off (flesh computes them): coated geoms
    get ``contype = 0``, ``conaffinity = bit``; the geoms MuJoCo keeps (and every flex) get
    ``bit`` added to their ``contype``, so they still collide with coated geoms (bit 0: no
    spare bit, they do not).

    Args:
        coated, kept: (ngeom,) bool masks.
        bit: a contype bit no geom or flex uses, or 0.
    """
    model.geom_contype[coated] = 0
    model.geom_conaffinity[coated] = bit
    if bit:
        model.geom_contype[kept] |= bit
        if model.nflex > 0:
            model.flex_contype[:] |= bit


def set_pair_margins(model, pairs: np.ndarray, margin: float) -> None:
    """Set the margin of explicit ``<pair>`` elements (indices ``pairs`` (k,) int64), m: a
    very negative one switches MuJoCo's copy of a pair off (the compiled model has no
    per-pair switch)."""
    model.pair_margin[np.asarray(pairs, dtype=np.int64)] = margin


def new_data(model):
    """A fresh ``mujoco.MjData`` of the model."""
    import mujoco

    return mujoco.MjData(model)


def forward(model, data) -> None:
    """``mj_forward``: every derived quantity of the current state."""
    import mujoco

    mujoco.mj_forward(model, data)


def step1(model, data) -> None:
    """``mj_step1``: positions and velocities (the poses flesh reads); the control
    callback runs at its end."""
    import mujoco

    mujoco.mj_step1(model, data)


def step2(model, data) -> None:
    """``mj_step2``: actuation, accelerations, integration (``xfrc_applied`` acts here)."""
    import mujoco

    mujoco.mj_step2(model, data)


def kinematics(model, data) -> None:
    """``mj_kinematics``: body poses of the current qpos."""
    import mujoco

    mujoco.mj_kinematics(model, data)


def body_xipos(data) -> np.ndarray:
    """(nbody, 3) world centres of mass, m (the point ``xfrc_applied`` acts at)."""
    return data.xipos


def first_invalid(model, data, fields=("ctrl", "mocap_pos", "mocap_quat", "qpos", "qvel",
                                       "qacc", "xfrc_applied"), bound=math.inf) -> str | None:
    """The first NaN, inf or value beyond ``+-bound`` among MuJoCo's inputs and state, named,
    or None when all are valid.

    Args:
        fields: ``MjData`` arrays to check, in this order.
        bound: largest magnitude accepted.

    Returns:
        e.g. ``"mocap_pos[0] of body 'target' = inf"``.
    """
    for name in fields:
        a = np.asarray(getattr(data, name))
        if _within(a.reshape(-1), bound):  # one compiled pass per field when all's well
            continue
        bad = ~np.isfinite(a) | (np.abs(a) > bound)
        if bad.any():
            idx = np.argwhere(bad)[0]
            return (f"{name}[{int(idx[0])}] of {_owner(model, name, int(idx[0]))} = "
                    f"{a[tuple(idx)]}")
    return None


@nb.njit(cache=True, _nrt=False, error_model="numpy")
def _obstacle_motion_into(geom_xpos, geom_xmat, cvel, subtree_com, rootid, geom, body, pos,
                          mat, lin, ang):
    """:func:`read_obstacles`' poses and velocities in one pass (after ``mj_step1``): (n, 3)
    ``pos`` (m), (n, 3, 3) ``mat``, (n, 3) ``lin`` (m/s, at the geom's centre) and ``ang``
    (rad/s) of the geoms ``geom`` on the bodies ``body`` (>= 0), as
    :func:`body_velocities` and :func:`flesh.vec.cross` compute them, in their order."""
    for i in range(geom.shape[0]):
        g, b = geom[i], body[i]
        r = rootid[b]
        for k in range(3):
            pos[i, k] = geom_xpos[g, k]
            ang[i, k] = cvel[b, k]
        for a in range(3):
            for c in range(3):
                mat[i, a, c] = geom_xmat[g, 3 * a + c]
        dx = pos[i, 0] - subtree_com[r, 0]
        dy = pos[i, 1] - subtree_com[r, 1]
        dz = pos[i, 2] - subtree_com[r, 2]
        wx, wy, wz = ang[i, 0], ang[i, 1], ang[i, 2]
        lin[i, 0] = cvel[b, 3] + (wy * dz - wz * dy)
        lin[i, 1] = cvel[b, 4] + (wz * dx - wx * dz)
        lin[i, 2] = cvel[b, 5] + (wx * dy - wy * dx)


def pose_valid(pos: np.ndarray, mat: np.ndarray, vel: np.ndarray, angvel: np.ndarray,
               bound: float) -> bool:
    """True when a rigid pose and velocity are finite with ``|pos| <= bound`` (m): (3,)
    ``pos``, (3, 3) ``mat``, (3,) ``vel`` and ``angvel`` (an obstacle's, every step)."""
    return _pose_valid(pos, mat, vel, angvel, bound)


@nb.njit(cache=True, _nrt=False, error_model="numpy")
def _pose_valid(pos, mat, vel, angvel, bound):
    for k in range(3):
        if not (abs(pos[k]) <= bound and abs(vel[k]) < math.inf
                and abs(angvel[k]) < math.inf):
            return False
        for c in range(3):
            if not abs(mat[k, c]) < math.inf:
                return False
    return True


def each_within(a: np.ndarray, bound: np.ndarray) -> bool:
    """True if ``|a[i]| <= bound[i]`` for every i of two (n,) float64 arrays (a NaN fails)."""
    return _each_within(a, bound)


@nb.njit(cache=True, _nrt=False, error_model="numpy")
def _each_within(a, bound):
    for i in range(a.shape[0]):
        if not abs(a[i]) <= bound[i]:
            return False
    return True


@nb.njit(cache=True, _nrt=True, error_model="python")
def _within(a, bound):
    """Every entry finite and within ``+-bound`` (a NaN fails both comparisons)."""
    for x in a:
        if not (abs(x) <= bound and abs(x) < math.inf):
            return False
    return True


def _owner(model, field: str, i: int) -> str:
    """What entry ``i`` of an ``MjData`` array belongs to, named (for :func:`first_invalid`)."""
    import mujoco

    def name(kind, k):
        return repr(mujoco.mj_id2name(model, kind, int(k)))

    body = mujoco.mjtObj.mjOBJ_BODY
    joint = mujoco.mjtObj.mjOBJ_JOINT
    if field == "ctrl":
        return f"actuator {name(mujoco.mjtObj.mjOBJ_ACTUATOR, i)}"
    if field in ("mocap_pos", "mocap_quat"):
        return f"body {name(body, np.nonzero(model.body_mocapid == i)[0][0])}"
    if field == "qpos":
        return f"joint {name(joint, np.nonzero(model.jnt_qposadr <= i)[0][-1])}"
    if field in ("qvel", "qacc"):
        return f"joint {name(joint, model.dof_jntid[i])}"
    return f"body {name(body, i)}"


@dataclass(frozen=True)
class TouchSensors:
    """MuJoCo ``touch`` sensors of a model (:func:`touch_sensors`).

    Attributes:
        adr: (S,) int64 address in ``sensordata``.
        site: (S,) int64 the sensor's site. body: (S,) int64 the site's body.
        cutoff: (S,) the sensor's cutoff, N (0: none).
    """

    adr: np.ndarray
    site: np.ndarray
    body: np.ndarray
    cutoff: np.ndarray


def touch_sensors(model) -> TouchSensors | None:
    """The model's touch sensors, or None when it has none."""
    import mujoco

    ids = np.nonzero(model.sensor_type == mujoco.mjtSensor.mjSENS_TOUCH)[0]
    if ids.size == 0:
        return None
    site = model.sensor_objid[ids].astype(np.int64)
    return TouchSensors(model.sensor_adr[ids].astype(np.int64), site,
                        model.site_bodyid[site].astype(np.int64),
                        model.sensor_cutoff[ids].astype(float))


def add_touch(model, data, sensors: TouchSensors, patches) -> None:
    """Add flesh's contact forces to MuJoCo's touch sensors (call after ``mj_step2``, which
    computed them from MuJoCo's own contacts; poses are still the step's).

    MuJoCo's rule (``engine_sensor.c``, ``mjSENS_TOUCH``), with one flesh contact per patch
    side and body: the normal force a patch puts on the site's body (its rows' forces on that
    body along the patch's load-weighted normal, when positive) counts if the ray from their
    force-weighted point, along the normal towards the other side, hits the site's zone
    (``mju_rayGeom``); the sum is clipped to the cutoff.

    Args:
        sensors: :func:`touch_sensors`.
        patches: :class:`flesh.contact.ContactPatch` list of the step.
    """
    import mujoco

    if not patches:
        return
    add = np.zeros(len(sensors.adr))
    want = set(sensors.body.tolist())
    for p in patches:
        load = p.areas * p.pressure
        n = load @ p.normals
        nn = float(np.linalg.norm(n))
        if not nn > 0.0:
            continue
        n = n / nn  # pushes side 1 away from side 2
        for side, sign in ((p.forces1, 1.0), (p.forces2, -1.0)):
            for b in want.intersection(side.body.tolist()):
                rows = side.body == b
                fn_rows = sign * (side.force[rows] @ n)  # normal force on body b, N
                fn = float(fn_rows.sum())
                if not fn > 0.0:
                    continue
                w = np.maximum(fn_rows, 0.0)
                pnt = (w @ side.point[rows]) / w.sum() if w.sum() > 0 else \
                    side.point[rows].mean(axis=0)
                ray = -sign * n  # from the site's body towards the other side
                for i in np.nonzero(sensors.body == b)[0]:
                    s = int(sensors.site[i])
                    hit = mujoco.mju_rayGeom(data.site_xpos[s], data.site_xmat[s],
                                             model.site_size[s], pnt, ray,
                                             int(model.site_type[s]))
                    if hit >= 0:
                        add[i] += fn
    if not add.any():
        return
    val = data.sensordata[sensors.adr] + add
    cut = sensors.cutoff > 0
    val[cut] = np.minimum(val[cut], sensors.cutoff[cut])
    data.sensordata[sensors.adr] = val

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

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from flesh.errors import SceneError, SpecError
from flesh.fleshpoints import FleshPoint

__all__ = [
    "AnchorIndex",
    "point_forces_to_wrenches",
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
    torque = np.cross(point - xipos[body_id], force)
    np.add.at(wrench, body_id, np.concatenate([force, torque], axis=1))
    return wrench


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
    mask = np.zeros(xfrc.shape[0], dtype=bool)
    mask[owned] = True
    stray = np.flatnonzero(~mask & np.any(wrenches != 0.0, axis=1))
    if stray.size:
        raise SpecError(f"wrench on body {stray[0]}, which flesh does not own "
                        f"(owned: {owned.tolist()}): {wrenches[stray[0]]}")
    xfrc[owned] = 0.0
    xfrc[owned] = wrenches[owned]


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


def _quat_rotate(q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Rotates (N, 3) vectors v by (N, 4) unit quaternions q (wxyz)."""
    w, u = q[:, :1], q[:, 1:]
    t = 2.0 * np.cross(u, v)
    return v + w * t + np.cross(u, t)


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
    if index.mocap_id.size == 0:
        return
    pos = data.mocap_pos[index.mocap_id]
    if np.any(index.pos_local != 0.0):
        quat = data.mocap_quat[index.mocap_id]
        quat = quat / np.linalg.norm(quat, axis=1, keepdims=True)
        pos = pos + _quat_rotate(quat, index.pos_local)
    model.qpos_spring[index.qpos_adr] = pos
    if anchor_vel is None:
        data.qfrc_applied[index.dof_adr] = 0.0
    else:
        v = np.asarray(anchor_vel, dtype=np.float64)
        if v.shape != index.pos_local.shape:
            raise SpecError(f"anchor_vel must have shape {index.pos_local.shape}, got {v.shape}")
        data.qfrc_applied[index.dof_adr] = index.damping[:, None] * v

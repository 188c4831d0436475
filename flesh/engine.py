"""The engine: section 2.3's step of the layered model on a MuJoCo model and data.

    tracks -> [mj_step1] -> read poses -> layer frames -> obstacles -> contact (detection,
    deformation, reaction forces) -> [volume control] -> xfrc_applied -> [mj_step2]

Two ways to drive it, one computation:

- :meth:`Engine.step` owns the step (``mj_step1``, flesh, ``mj_step2``): what ``flesh run``
  does (:class:`flesh.sim.Simulation`, the application, builds on this class).
- :func:`attach` leaves the loop to the user: ``mujoco.mj_step(model, data, nstep=k)`` as
  usual, flesh's part runs in MuJoCo's control callback (``mjcb_control``, called inside
  ``mj_forward`` after the velocities, before the actuation), so ``xfrc_applied`` written
  there acts in the same step. The callback is process-global: one dispatcher serves every
  attached (model, data) pair; :meth:`Engine.detach` removes one.

Section 2.3's loop applies the reaction forces at the *next* step; here they are computed
from the poses of this step, so MuJoCo integrates them in the same step (no one-step lag).
At a frame (:meth:`Engine.report`): local volumes (+ volume control when it runs at that
rate) and skins (tracked or marching cubes, :meth:`Engine.skins`; an artist mesh worn as a
tracked skin, :mod:`flesh.artist`).
"""

from __future__ import annotations

import _thread
import ctypes
import logging
import math
from dataclasses import dataclass, field
from pathlib import Path

import mujoco
import numpy as np

from flesh import coupling
from flesh.contact import Contact, ContactParams, ContactSolver, Material
from flesh.deform import DeformParams
from flesh.errors import FleshError, SceneError, SimulationError, SpecError
from flesh.polygonize import MarchedSkins, TrackedSkin, as_trimesh
from flesh.scene import Scene
from flesh.skin_quality import SkinQuality, measure
from flesh.spec import MAX_RESOLUTION, MIN_RESOLUTION
from flesh.tracks import keys_to_tracks
from flesh.volume import LocalVolumes, VolumeController

__all__ = ["Engine", "FrameReport", "attach", "attached", "deform_params"]

log = logging.getLogger(__name__)

MAX_COORD = 1e10  # m: MuJoCo's mjMAXVAL, beyond which it resets a diverged state
WATCHDOG_EXTENTS = 10.0  # energy watchdog: the whole mass lifted by, or moving at (per
# second), this many model extents is far beyond what any bundled input injects
SKIN_QUALITY_EVERY = 10  # frames between measures of the tracked skin's quality: one costs
# about what the skin's update does (a field evaluation per edge and per triangle); the
# reports in between carry the last measure
SKIN_KINDS = ("tracked", "marching_cubes")


@dataclass
class FrameReport:
    """What one rendered frame measured (also what goes to ``plots/``).

    Attributes:
        frame: rendered frame index.
        time: simulated time, s.
        part_volume: (n_parts,) m^3.
        max_penetration: m, the largest overlap of the deformed skins at this frame (what a
            user sees; :meth:`flesh.contact.ContactSolver.skin_overlap`).
        max_force: N, largest total contact force of one patch over the steps.
        kinetic, potential, contact_potential: J.
        n_contacts: contact patches at the last step.
        max_friction: N, largest total friction force of one patch over the steps.
        max_slip: m/s, largest mean slip speed of one patch over the steps.
        skin: triangle quality of the tracked skins (worst over parts; all 0 for marching
            cubes, whose topology follows the field), :mod:`flesh.skin_quality`.
        max_compression: m, the largest overlap of the undeformed surfaces over this frame's
            physics steps (the compression depth the contact force follows).
    """

    frame: int
    time: float
    part_volume: np.ndarray
    max_penetration: float
    max_force: float
    kinetic: float
    potential: float
    contact_potential: float
    n_contacts: int
    max_friction: float = 0.0
    max_slip: float = 0.0
    skin: SkinQuality = field(default_factory=SkinQuality)
    max_compression: float = 0.0

    @property
    def energy(self) -> float:
        """Mechanical energy: kinetic + gravity/springs + elastic contact potential, J."""
        return self.kinetic + self.potential + self.contact_potential


def deform_params(scene: Scene, c: float) -> DeformParams | None:
    """The scene's ``[contact]`` bulge as :class:`~flesh.deform.DeformParams` (section 3.2).

    ``bulge_height = 0`` means the middle of the admissible range of h for the chosen m.
    """
    cs = scene.contact
    c1 = cs.c1_value(c)
    m = cs.m_value(c)
    h = cs.bulge_height if cs.bulge_height > 0 else 0.5 * (c - m)
    p = DeformParams(c1, m, h, cs.anisotropy)
    p.check(c, f"{scene.name}: [contact]")
    return p


def render_options(scene: Scene, skin: str | None, resolution: int | None) -> tuple[str, int]:
    """(skin kind, marching-cubes resolution): the arguments or the scene's ``[render]``.

    Raises:
        SpecError: an unknown skin kind, a resolution outside the supported range.
    """
    kind = skin or scene.render.skin
    if kind not in SKIN_KINDS:
        raise SpecError(f"skin must be 'tracked' or 'marching_cubes', got {kind!r}")
    if kind == "tracked" and getattr(scene, "substance", None) is not None:
        # a soft substance separates and fuses (section 6): a fixed topology would
        # stretch across every gap, so its skin follows the field instead
        log.warning("%s: a soft substance changes topology; a tracked skin cannot follow "
                    "it, using marching cubes", scene.name)
        kind = "marching_cubes"
    res = resolution if resolution is not None else scene.render.resolution
    if (not isinstance(res, int | np.integer) or not MIN_RESOLUTION <= res <= MAX_RESOLUTION):
        raise SpecError(f"skin resolution must be an integer in [{MIN_RESOLUTION}, "
                        f"{MAX_RESOLUTION}], got {res!r}")
    return kind, int(res)


class Engine:
    """The layer of a scene on a MuJoCo model and data (section 2): contacts, reaction
    forces, volumes, skins.

    Args:
        scene: a loaded scene (:func:`flesh.scene.load_scene`); ``scene.model`` is the model.
        data: the ``mujoco.MjData`` to run on (None: a new one).
        skin: ``"tracked"`` or ``"marching_cubes"`` (default the scene's).
        resolution: marching-cubes resolution (default the scene's).
        mesh: an artist mesh for the layer's only part (default the scene's
            ``[render].mesh``, :mod:`flesh.artist`); implies a tracked skin.

    Attributes read by users: ``patches`` (this step's contact patches), ``skins()``,
    ``report()`` / ``last_report``, ``volumes``/``rest_volume``, ``layer``, ``step_count``.
    """

    def __init__(self, scene: Scene, data=None, *, skin: str | None = None,
                 resolution: int | None = None, mesh: str | Path | None = None):
        self.artist_meshes = (("", Path(mesh)),) if mesh is not None else scene.render.mesh
        self.skin_kind, self.resolution = render_options(
            scene, skin or ("tracked" if self.artist_meshes else None), resolution)
        self._marched = MarchedSkins(self.resolution)  # marching-cubes skins, kept at rest
        # part name -> ArtistMesh, loaded before the skins are built (_new_skin)
        self._artist_by_part = self._artist_parts(scene, self.skin_kind)
        self.scene = scene
        self.model = scene.model
        self.data = coupling.new_data(self.model) if data is None else data
        self.layer = scene.layer

        # tracks: MJCF keys, track files, visemes, a motion clip (names resolved once, here)
        tracks = dict(scene.tracks)
        if (self.model.nkey >= 2 and not tracks and scene.motion is None
                and np.all(np.diff(self.model.key_time) > 0)):
            # keys at increasing times are an animation; equal times (e.g. the snapshots of
            # <size nkey="5"/>) are poses to reset to, not a track
            tracks.update(self._key_channels())
        self.channels = coupling.resolve_channels(self.model, tracks, scene.name)
        self.free_tracks = tracks
        self.anchors = coupling.resolve_anchors(self.model, scene.flesh_points)
        # the viseme shapes checked and stacked once, blended at every step (_apply_positions)
        self._viseme_basis = None if scene.visemes is None or not scene.viseme_shapes else \
            scene.visemes.shape_basis(scene.viseme_shapes)

        # contact: the layer's groups against each other and against obstacle geoms
        self.obstacle_desc = coupling.describe_obstacles(self.model, scene.obstacle_geoms)
        self._obstacles: list = []  # built once, poses updated in place every step
        c = self.layer.c
        cs = scene.contact
        self.material = Material(cs.pressure, cs.damping, deform_params(scene, c),
                                 cs.friction, cs.friction_damping, cs.friction_stiffness)
        self.contact = ContactSolver([self.layer], (), ContactParams(cs.resolution, cs.coarse),
                                     materials=[self.material],
                                     friction=[scene.skeleton_friction],
                                     pair_friction=scene.pair_friction,
                                     exclude=scene.contact_exclude)
        self.mobility = coupling.contact_mobility(self.model, self.data)
        self.skeleton_body = np.array([s.body for s in self.layer.skeletons], dtype=np.int64)
        bodies = {s.body for s in self.layer.skeletons if s.body > 0}
        bodies |= {int(b) for b in self.obstacle_desc.body if b > 0}
        self.owned_bodies = np.array(sorted(bodies), dtype=np.int64)

        # volumes (section 4)
        self.volumes = LocalVolumes(self.layer, n_rays=scene.volume.rays)
        self.controller = None
        self.volume_rate = scene.volume.rate
        self._target_tracks = [(i, self.free_tracks.get(ch)) for i, ch in scene.volume_targets]
        for (i, tr), (_, ch) in zip(self._target_tracks, scene.volume_targets, strict=True):
            if tr is None:
                raise SpecError(f"{scene.name}: volume target of skeleton "
                                f"{self.layer.names[i]!r} names unknown track {ch!r}; tracks: "
                                f"{sorted(self.free_tracks)}")

        coupling.forward(self.model, self.data)
        self.mocap_rest = self.data.mocap_pos.copy()
        self._mocap_prev = None
        self._anchor_vel = None  # (N, 3) anchor velocities of this step's inputs, m/s
        self._pose_layer()
        # skins before volumes: on a first run a helper process compiles the volumes' and
        # the step's kernels meanwhile (flesh.prewarm); neither reads what the other makes
        self.skins = {}  # part name -> TrackedSkin (tracked skins only; meshes(): any kind)
        if self.skin_kind == "tracked":
            for p in self.layer.parts:
                self.skins[p.name] = self._new_skin(p)
        self.rest_volume = self.volumes.compute(self.layer)
        self.rest_part_volume = self.volumes.part_volumes(self.layer, self.rest_volume)
        if scene.volume.enabled:
            self.controller = VolumeController(self.layer, scene.volume.alpha, scene.volume.beta,
                                               targets=self.rest_volume.copy())
        # a soft substance (section 6): particle forces and a time-varying blending graph
        self.substance = None
        if getattr(scene, "substance", None) is not None:
            from flesh.substance import Substance

            self.substance = Substance(self.layer, scene.substance)
        self._warn0 = coupling.warning_counts(self.data)
        self.warnings = 0  # MuJoCo warnings seen (each one stops the run)
        kin, pot = coupling.mechanical_energy(self.model, self.data)
        self._energy0 = kin + pot
        lift = WATCHDOG_EXTENTS * float(self.model.stat.extent)
        self._energy_limit = float(np.sum(self.model.body_mass)) * (
            float(np.linalg.norm(self.model.opt.gravity)) * lift + 0.5 * lift**2)
        self.step_count = 0
        self._step_time = 0.0
        self._failed = (0, 0.0)  # (step, time) of the failure that stopped the run
        self.frame = 0
        self.patches: list = []
        self.reset_frame_stats()
        self._last_skin: SkinQuality | None = None  # the last skin-quality measure
        self._touch = coupling.touch_sensors(self.model)  # MuJoCo <touch> on coated sites
        self.skin_quality: dict = {}  # the worst skin quality so far (max over reports)
        self._skin_warned: set[str] = set()
        self.last_report: FrameReport | None = None
        # attached mode (see attach): the user's xfrc_applied kept apart from flesh's
        self._mixer: coupling.XfrcMixer | None = None
        self._cb_time: float | None = None  # time of the last step computed in the callback
        self.error: FleshError | None = None  # what stopped an attached engine (see check)

    def _artist_parts(self, scene: Scene, skin: str) -> dict:
        """Part name -> loaded artist mesh, from ``mesh`` / ``[render].mesh``.

        Raises:
            SpecError: a mesh with a skin that is not tracked, or naming no or an unknown part.
            SceneError: a mesh file that is missing or unreadable.
        """
        if not self.artist_meshes:
            return {}
        from flesh.artist import load_artist_mesh

        if skin != "tracked":
            raise SpecError(f"{scene.name}: an artist mesh ([render].mesh) is a fixed "
                            f"topology, worn as a tracked skin; got skin {skin!r}")
        names = [p.name for p in scene.layer.parts]
        out = {}
        for part, path in self.artist_meshes:
            if part == "" and len(names) != 1:
                raise SpecError(f"{scene.name}: [render].mesh = {str(path)!r} names no "
                                f"part, but the layer has {len(names)} parts {names}; give a "
                                "table part = file")
            part = part or names[0]
            if part not in names:
                raise SpecError(f"{scene.name}: [render].mesh names part {part!r}; "
                                f"parts: {names}")
            out[part] = load_artist_mesh(path)
        return out

    def _new_skin(self, part):
        """The tracked skin of a part: the artist's mesh bound to the layer when one is given
        (:class:`flesh.artist.ArtistSkin`), else the engine's own."""
        mesh = self._artist_by_part.get(part.name)
        if mesh is None:
            return TrackedSkin(self.layer, part.index, resolution=self.resolution)
        from flesh.artist import ArtistSkin

        return ArtistSkin(self.layer, part.index, mesh, self.resolution)

    def _artist(self, part: str, what: str):
        """The artist mesh's ``uv``/``texture``/``rgba`` of a part, or None."""
        mesh = self._artist_by_part.get(part)
        return getattr(mesh, what) if mesh is not None else None


    def reset_frame_stats(self) -> None:
        """Start a new frame: the per-frame maxima of :class:`FrameReport` restart at 0."""
        self._frame_pen = 0.0
        self._frame_force = 0.0
        self._frame_friction = 0.0
        self._frame_slip = 0.0

    # -- inputs --------------------------------------------------------------------------
    def _key_channels(self) -> dict:
        """MJCF ``<key time=...>`` as tracks: one ``ctrl/<actuator>`` channel per actuator and
        one ``mocap/<body>`` per mocap body, smooth. The keys' qpos is not used (to pose the
        base kinematically, give a motion clip with ``kinematic = true``)."""
        m = self.model
        nk = m.nkey
        kt = keys_to_tracks(
            m.key_time.copy(),
            qpos=None,
            ctrl=m.key_ctrl.copy() if m.nu else None,
            mocap_pos=m.key_mpos.reshape(nk, -1, 3).copy() if m.nmocap else None,
            interp="smooth")
        out = {}
        if "ctrl" in kt:
            for a in range(m.nu):
                name = mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_ACTUATOR, a)
                out[f"ctrl/{name}"] = _component(kt["ctrl"], a)
        if "mocap_pos" in kt:
            for mid in range(m.nmocap):
                b = int(np.nonzero(m.body_mocapid == mid)[0][0])
                name = mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_BODY, b)
                out[f"mocap/{name}"] = _component(kt["mocap_pos"], mid)
        return out

    def _apply_inputs(self, t: float) -> None:
        """The tracks at time t, before ``mj_step1``: controls, posed joints, mocap targets,
        the kinematic clip, the anchored flesh points' springs and damping."""
        coupling.apply_controls(self.data, self.channels, t)
        coupling.apply_qpos(self.data, self.channels, t)
        self._apply_positions(t)
        if self.scene.kinematic and self.scene.motion is not None:
            self._pose_clip(t)
        self._anchor_damping()

    def _pose_clip(self, t: float) -> None:
        dt = float(self.model.opt.timestep)
        motion = self.scene.motion
        coupling.pose_kinematic(self.model, self.data, self.scene.base_qpos_adr,
                                motion.sample(t), motion.sample(t + dt), dt)

    def _pose_layer(self) -> None:
        pos, mat = coupling.read_frames(self.data, self.scene.frame_body)
        bad = ~(np.abs(pos) <= MAX_COORD).all(axis=1)  # NaN too
        if np.any(bad):
            b = int(self.scene.frame_body[int(np.argmax(bad))])
            name = mujoco.mj_id2name(self.model, mujoco.mjtObj.mjOBJ_BODY, b)
            raise self._failure(f"frame of body {name!r} at {pos[bad][0].tolist()} m, expected "
                                f"finite coordinates within +-{MAX_COORD:g} m")
        self.layer.set_frames(pos, mat)

    # -- the step (section 2.3) ----------------------------------------------------------
    def step(self) -> list:
        """One physics step: inputs, mj_step1, layer, contacts, forces, mj_step2.

        Returns:
            The contact patches of this step.

        Raises:
            SimulationError: MuJoCo raised a warning or the state is not finite.
        """
        if self._mixer is not None:
            raise SimulationError(f"{self.scene.name}: this engine is attached (flesh.attach): "
                                  "step it with mujoco.mj_step(model, data), not engine.step()")
        d = self.data
        self._step_time = float(d.time)  # MuJoCo resets d.time when it diverges
        try:
            return self._step()
        except SimulationError:
            raise
        except FleshError as exc:  # a state that became invalid mid-run
            raise self._failure(str(exc)) from exc

    def _failure(self, what: str, frame: int | None = None) -> SimulationError:
        """The error of the running step (``frame`` None) or of rendering ``frame``; the
        step and time are kept for the summary."""
        if frame is None:
            self._failed = (self.step_count + 1, self._step_time)
            where = f"at step {self._failed[0]}"
        else:
            self._failed = (self.step_count, float(self.data.time))
            where = f"at frame {frame}, step {self._failed[0]}"
        return SimulationError(f"{self.scene.name}: {where} (t = {self._failed[1]:.4f} s): "
                               f"{what}")

    def _check_finite(self, fields, stage: str, bound: float = math.inf) -> None:
        bad = coupling.first_invalid(self.model, self.data, fields, bound)
        if bad is not None:
            limit = "" if bound == math.inf else f", expected finite within +-{bound:g}"
            raise self._failure(f"invalid {bad} {stage}{limit}")

    def _check_eps(self, frame: int | None = None) -> None:
        """eps enters every compiled kernel; a translation beyond the support is garbage."""
        if coupling.each_within(self.layer.eps, self.layer.R):  # one compiled pass
            return
        bad = ~(np.abs(self.layer.eps) <= self.layer.R)  # NaN too
        if np.any(bad):
            i = int(np.argmax(bad))
            raise self._failure(f"eps of skeleton {self.layer.names[i]!r} = "
                                f"{self.layer.eps[i]}, expected a finite value within "
                                f"+-{self.layer.R[i]:g} m (its support radius R)", frame)

    def _step(self) -> list:
        m, d = self.model, self.data
        self._check_eps()
        self._apply_inputs(d.time)
        self._check_finite(("ctrl", "mocap_pos", "mocap_quat", "qpos", "qvel"),
                           "after the tracks", MAX_COORD)
        coupling.step1(m, d)
        patches = self._forces(lambda w: coupling.write_xfrc(d, self.owned_bodies, w))
        self._check_eps()
        coupling.step2(m, d)
        self._check_warnings()
        if self._touch is not None:  # MuJoCo's touch sensors read flesh's contacts too
            coupling.add_touch(m, d, self._touch, patches)
        self._check_finite(("qpos", "qvel", "qacc"), "after mj_step2")
        self.step_count += 1
        if self.scene.kinematic and self.scene.motion is not None:
            # the clip, not the reaction forces, says where the base is (section 2.3's last
            # paragraph): undo what integration did to the posed joints
            self._pose_clip(float(d.time))
            coupling.kinematics(m, d)
        self._keep_patches(patches)
        return patches

    def _forces(self, write) -> list:
        """Section 2.3 between MuJoCo's position/velocity stage and its acceleration stage:
        the layer posed, contacts, reaction (and substance) forces handed to ``write``
        ((nbody, 6) wrenches), volume control at physics rate. Returns the patches."""
        m, d = self.model, self.data
        self._check_warnings()
        self._check_finite(("qpos", "qvel"), "after mj_step1")
        self._pose_layer()
        obstacles = coupling.read_obstacles(m, d, self.obstacle_desc, self._obstacles)
        for ob in obstacles:  # they enter the compiled contact kernels
            if not coupling.pose_valid(ob.pos, ob.mat, ob.vel, ob.angvel, MAX_COORD):
                raise self._failure(f"obstacle {ob.name!r} at {ob.pos.tolist()} m has an "
                                    f"invalid pose or velocity (expected finite, within "
                                    f"+-{MAX_COORD:g} m)")
        vel = coupling.body_velocities(m, d, self.skeleton_body)  # each skeleton's body
        patches = self.contact.step([vel], obstacles, dt=float(m.opt.timestep),
                                    mobility=self.mobility)
        wrench = self._wrenches(patches)
        if self.substance is not None:
            # attraction/repulsion and friction between particles (section 6), then fusion of
            # components whose contact compression exceeds the threshold
            ids = self.substance.bodies
            pv = coupling.body_velocities(m, d, ids)
            frc = self.substance.forces(coupling.body_xipos(d)[ids], pv[:, 0:3])
            wrench[ids, 0:3] += frc
            self._regraph(lambda: self.substance.fuse(self.layer, patches))
        write(wrench)
        self._check_finite(("xfrc_applied",), "(the contact and substance forces)")
        if self.controller is not None and self.volume_rate == "physics":
            self._control_volumes(float(m.opt.timestep))
        return patches

    def _keep_patches(self, patches) -> None:
        self.patches = patches
        for p in patches:
            self._frame_pen = max(self._frame_pen, float(p.max_penetration))
            self._frame_force = max(self._frame_force, float(np.linalg.norm(p.force)))
            self._frame_friction = max(self._frame_friction,
                                       float(np.linalg.norm(p.friction_force)))
            self._frame_slip = max(self._frame_slip, float(p.slip))

    def contacts(self) -> list[Contact]:
        """This step's flesh contacts in MuJoCo's vocabulary (what ``data.contact`` holds for
        MuJoCo's own), one per patch; see :class:`flesh.contact.Contact`."""
        return [self._as_contact(p) for p in self.patches]

    def _as_contact(self, p) -> Contact:
        load = p.areas * p.pressure
        w = load / load.sum() if load.sum() > 0 else np.full(len(load), 1.0 / len(load))
        normal = -(w @ p.normals)  # MuJoCo: from side 1 (geom1) towards side 2 (geom2)
        normal /= max(float(np.linalg.norm(normal)), 1e-300)
        t1 = np.cross(normal, [1.0, 0, 0] if abs(normal[0]) < 0.9 else [0, 1.0, 0])
        t1 /= np.linalg.norm(t1)
        frame = np.stack([normal, t1, np.cross(normal, t1)])
        on2 = -np.asarray(p.force)  # the force side 1 exerts on side 2, world
        b1, g1 = self._side_ids(p.forces1)
        if p.side2[0] == "obstacle":
            g2 = int(self.obstacle_desc.geom_id[p.side2[1]])
            b2 = int(self.model.geom_bodyid[g2])
        else:
            b2, g2 = self._side_ids(p.forces2)
        return Contact(w @ p.points, frame, float(p.max_penetration), frame @ on2,
                       float(p.mu), g1, g2, b1, b2, p.side1, p.side2)

    def _side_ids(self, side) -> tuple[int, int]:
        """(body, geom) carrying most of a side's force; geom -1 when the body has no geom."""
        mag = np.linalg.norm(side.force, axis=1)
        bodies, inv = np.unique(side.body, return_inverse=True)
        tot = np.zeros(len(bodies))
        np.add.at(tot, inv, mag)
        b = int(bodies[int(np.argmax(tot))])
        geoms = np.nonzero(self.model.geom_bodyid == b)[0]
        return b, int(geoms[0]) if geoms.size else -1

    def _regraph(self, change) -> None:
        """Run a change of the blending graph (fusion, separation; section 6). The contact
        deformations name groups by index, which a new graph renumbers: they are removed
        (the next contact step installs them for the new groups)."""
        graph = self.layer.graph
        change()
        if self.layer.graph is not graph:
            self.contact.clear()

    def _wrenches(self, patches) -> np.ndarray:
        d = self.data
        wrench = np.zeros((self.model.nbody, 6))
        if not patches:
            return wrench
        xipos = coupling.body_xipos(d)
        scratch = np.empty_like(wrench)
        for p in patches:
            for side in (p.forces1, p.forces2):
                coupling.add_side_wrenches(xipos, side.body, side.point, side.force, wrench,
                                           scratch)
        return wrench

    def _check_warnings(self) -> None:
        """Raise on a new MuJoCo warning (MuJoCo resets the state when it diverges: the
        message gives the time at the start of the failed step)."""
        w = coupling.warning_counts(self.data)
        new = np.nonzero(w > self._warn0)[0]
        if new.size:
            names = [mujoco.mjtWarning(int(i)).name for i in new]
            self.warnings += int((w - self._warn0)[new].sum())
            self._warn0 = w
            raise self._failure(f"MuJoCo warning {', '.join(names)}; the simulation diverged "
                                "(try a smaller timestep or softer contact)")

    # -- volumes (section 4.2) -----------------------------------------------------------
    def _targets(self, t: float) -> np.ndarray:
        target = self.rest_volume.copy()
        for i, tr in self._target_tracks:
            target[i] = self.rest_volume[i] * float(tr.sample(t))
        return target

    def _control_volumes(self, dt: float) -> np.ndarray:
        vol = self.volumes.compute(self.layer)
        if self._target_tracks:
            self.controller.set_targets(self._targets(float(self.data.time)))
        self.controller.step(self.layer, vol, dt)
        return vol

    # -- a frame: volumes, energy, skins -------------------------------------------------
    def report(self, dt_frame: float | None = None) -> FrameReport:
        """Measure a frame after the physics steps since the last one (section 4's local
        volumes, the energy watchdog, the skins' quality) and start the next frame's maxima.

        Args:
            dt_frame: simulated time since the last report, s (the step of a volume control
                at render rate; None: the steps counted since the last report).

        Returns:
            The report (also ``last_report``); the frame's skins are in ``last_meshes``.

        Raises:
            SimulationError: the energy watchdog fired, or a state turned invalid.
        """
        self.check()
        if dt_frame is None:
            dt_frame = (self.step_count - getattr(self, "_report_step", 0)) * float(
                self.model.opt.timestep)
        try:
            report, meshes = self._measure(dt_frame)
        except SimulationError:
            raise
        except FleshError as exc:
            raise self._failure(str(exc), self.frame) from exc
        self._report_step = self.step_count
        self.last_report, self.last_meshes = report, meshes
        self.frame += 1
        self.reset_frame_stats()
        return report

    def _measure(self, dt_frame: float) -> tuple[FrameReport, dict]:
        if self.substance is not None:  # split groups whose surface broke apart
            self._regraph(lambda: self.substance.separate(self.layer))
        if self.controller is not None and self.volume_rate == "render":
            vol = self._control_volumes(dt_frame)
            self._check_eps(self.frame)
        else:
            vol = self.volumes.compute(self.layer)
        part_vol = self.volumes.part_volumes(self.layer, vol)
        kin, pot = coupling.mechanical_energy(self.model, self.data)
        report = FrameReport(self.frame, float(self.data.time), part_vol,
                             self.contact.skin_overlap(self.patches), self._frame_force, kin,
                             pot, self._contact_potential(), len(self.patches),
                             self._frame_friction, self._frame_slip,
                             max_compression=self._frame_pen)
        if report.energy - self._energy0 > self._energy_limit:
            raise self._failure(
                f"mechanical energy rose by {report.energy - self._energy0:.3g} J, beyond the "
                f"{self._energy_limit:.3g} J of the whole mass lifted, or moving per second, "
                f"by {WATCHDOG_EXTENTS:g} model extents; the simulation is unstable (try a "
                "smaller timestep or softer contact)", self.frame)
        meshes = self._skins()
        if self.skin_kind == "tracked" and meshes:
            if self._last_skin is None or self.frame % SKIN_QUALITY_EVERY == 0:
                self._last_skin = self._skin_quality()
                self._check_skin(self._last_skin)
            report.skin = self._last_skin
        return report, meshes

    def meshes(self) -> dict:
        """The skins now: part name -> ``trimesh.Trimesh`` (world frame, m), the layer posed
        at the start of the last step (as MuJoCo's ``xpos`` after ``mj_step``).

        Raises:
            FleshError: an attached step failed (:meth:`check`).
        """
        self.check()
        skins = self._skins()
        if self.skin_kind == "tracked":  # with an artist mesh's UVs and texture
            return {name: self.skins[name].mesh() for name in skins}
        return {name: as_trimesh(arrays) for name, arrays in skins.items()}

    def _contact_potential(self) -> float:
        """Elastic energy stored in the contacts, J: sum_k A_k P (f_k - c)^2 / (2 k), the
        integral of the pressure P k s over the compression s up to depth (f - c)/k."""
        k = float(np.median(self.layer.k))
        return float(sum(np.sum(p.areas * self.material.pressure * p.depth**2) / (2 * k)
                         for p in self.patches))

    def _skins(self) -> dict:
        """This frame's skins: part name -> :class:`~flesh.polygonize.SkinArrays` (tracked
        or marching cubes: ``vertices``, ``faces``, ``vertex_normals``, no ``Trimesh``, so
        nothing a frame leaves needs the cycle collector)."""
        if self.skin_kind == "tracked":
            out = {}
            for name, sk in self.skins.items():
                sk.update(self.layer)
                out[name] = sk.arrays()
            return out
        if self._marched.resolution != self.resolution:
            self._marched = MarchedSkins(self.resolution)
        return {p.name: self._marched.arrays(self.layer, p.index) for p in self.layer.parts}

    def _skin_quality(self) -> SkinQuality:
        """The worst triangle quality of the tracked skins as last updated."""
        quality = SkinQuality()
        for sk in self.skins.values():
            E, rest = sk.rest_edges()
            quality = quality.worst(measure(self.layer, sk.part, sk.vertices, sk.faces,
                                            sk.skeleton, E, rest, sk.sheet, sk.sheet_drop,
                                            sk.sheet_cut))
        return quality

    def _check_skin(self, q: SkinQuality) -> None:
        """Keep the run's worst skin quality; warn once per bound it exceeds."""
        s = self.skin_quality
        for k in ("max_stretch", "max_midpoint", "max_centroid", "bridges"):
            s[k] = max(s.get(k, 0), getattr(q, k))
        for kind, msg in q.degraded().items():
            if kind not in self._skin_warned:
                self._skin_warned.add(kind)
                log.warning("%s: tracked skin at frame %d (t = %.3f s): %s", self.scene.name,
                            self.frame, float(self.data.time), msg)

    # -- attached to the user's loop (mjcb_control) --------------------------------------
    def _attach_check(self) -> None:
        """Refuse what the control callback cannot serve (one line each)."""
        name = self.scene.name
        if int(self.model.opt.integrator) == int(mujoco.mjtIntegrator.mjINT_RK4):
            raise SceneError(f"{name}: integrator RK4 is not supported by flesh.attach (its "
                             "four stages would each advance flesh's contact state); use "
                             "Euler, implicit or implicitfast")
        if self.channels.qpos or (self.scene.kinematic and self.scene.motion is not None):
            raise SceneError(f"{name}: tracks that pose qpos (qpos/ channels, a kinematic "
                             "clip) cannot run inside mj_step; write data.qpos yourself "
                             "between steps, or drive the engine with engine.step()")

    def _control(self, m, d) -> None:
        """The control callback of an attached engine: flesh's step inside ``mj_forward``.

        Track inputs: controls and the anchors' damping at this step's time, mocap targets
        (and the anchors' springs) for the next step, as :meth:`step` writes them before
        ``mj_step1``. A second call at the same time (an extra ``mj_forward``) only writes
        the wrench again.
        """
        t = float(d.time)
        if self._cb_time is not None and t == self._cb_time:
            coupling.write_xfrc_sum(d, self._mixer, self._mixer.flesh)
            return
        if int(m.opt.integrator) == int(mujoco.mjtIntegrator.mjINT_RK4):
            raise SceneError(f"{self.scene.name}: integrator RK4 set after flesh.attach; "
                             "flesh supports Euler, implicit and implicitfast")
        self._step_time = t
        try:
            coupling.apply_controls(d, self.channels, t)
            self._anchor_damping()
            patches = self._forces(lambda w: coupling.write_xfrc_sum(d, self._mixer, w))
            self._check_eps()
            self.step_count += 1
            self._keep_patches(patches)
            self._apply_positions(t + float(m.opt.timestep))
        except SimulationError:
            raise
        except FleshError as exc:
            raise self._failure(str(exc)) from exc
        self._cb_time = t

    def _anchor_damping(self) -> None:
        if self.anchors.mocap_id.size:
            coupling.write_anchor_damping(self.data, self.anchors, self._anchor_vel)

    def _apply_positions(self, t: float) -> None:
        """Mocap targets (tracks, visemes) at time t and the anchors' springs on them."""
        scene = self.scene
        offset = None if self._viseme_basis is None else \
            scene.visemes.blend(t, self._viseme_basis)
        coupling.apply_mocap(self.data, self.channels, t, self.mocap_rest, offset,
                             scene.control_mocap_id)
        if self.anchors.mocap_id.size:
            pos = self.data.mocap_pos[self.anchors.mocap_id].copy()
            self._anchor_vel = None if self._mocap_prev is None else (
                (pos - self._mocap_prev) / float(self.model.opt.timestep))
            self._mocap_prev = pos
            coupling.write_anchor_springs(self.model, self.data, self.anchors)

    def _fail(self, exc: Exception) -> None:
        """An attached step failed inside mj_step: keep the error, log it, leave the user's
        own xfrc_applied alone from now on (flesh's part removed)."""
        if not isinstance(exc, FleshError):
            exc = SimulationError(f"{self.scene.name}: at step {self.step_count + 1}: "
                                  f"{type(exc).__name__}: {exc}")
        self.error = exc
        log.error("%s (flesh's forces are off from here; engine.check() raises it)", exc)
        try:
            coupling.write_xfrc_sum(self.data, self._mixer, np.zeros(self.data.xfrc_applied.shape))
        except Exception:  # noqa: BLE001 - a state too broken to write: nothing more to do
            pass

    def check(self) -> None:
        """Raise the error that stopped an attached engine inside ``mj_step`` (MuJoCo's
        callback cannot raise into the caller), if any.

        Raises:
            FleshError: the :class:`SimulationError` / :class:`SceneError` of that step.
        """
        if self.error is not None:
            raise self.error

    def detach(self) -> None:
        """Stop computing flesh in this model's steps; the user's own ``xfrc_applied`` is
        put back (flesh's part removed)."""
        _detach(self)
        if self._mixer is not None:
            coupling.write_xfrc_sum(self.data, self._mixer, None)
            self._mixer = None

    @property
    def user_xfrc(self) -> np.ndarray | None:
        """(nbody, 6) the user's part of ``xfrc_applied`` as flesh last saw it (attached
        engines), world N and N m about the centres of mass."""
        return None if self._mixer is None else self._mixer.user.copy()

    @property
    def flesh_xfrc(self) -> np.ndarray | None:
        """(nbody, 6) flesh's part of ``xfrc_applied`` in the last step (attached engines)."""
        return None if self._mixer is None else self._mixer.flesh.copy()


# ============================================================================ the dispatcher
# MuJoCo has one control callback per process: one function serves every attached pair,
# keyed by the addresses of the model and the data. It is a C function pointer (ctypes), not
# a Python callable: MuJoCo's Python bindings call a Python callback with wrappers of the
# model and data, which fails for the temporary data of every model compilation (MuJoCo
# issue #1376): with a Python callback set, no model could be loaded. The price: an error
# cannot propagate out of mj_step; the engine keeps it (Engine.error, Engine.check).
_CALLBACK = ctypes.CFUNCTYPE(None, ctypes.c_void_p, ctypes.c_void_p)
_ENGINES: dict[tuple[int, int], Engine] = {}
_previous_callback = None  # the control callback set before the first attach


def _dispatch_raw(m_ptr: int, d_ptr: int) -> None:
    eng = _ENGINES.get((m_ptr, d_ptr))
    try:
        prev = _previous_callback
        if isinstance(prev, ctypes._CFuncPtr):
            prev(m_ptr, d_ptr)
        elif prev is not None and eng is not None:  # a Python callback needs the wrappers
            prev(eng.model, eng.data)
        if eng is not None and eng.error is None:
            eng._control(eng.model, eng.data)
    except KeyboardInterrupt:  # ctypes would drop it: deliver it once mj_step returns
        _thread.interrupt_main()
    except Exception as exc:  # noqa: BLE001 - kept on the engine, see Engine.check
        if eng is not None:
            eng._fail(exc)
        else:
            log.error("control callback set before flesh.attach raised: %s", exc)


_DISPATCH = _CALLBACK(_dispatch_raw)


def _install(engine: Engine) -> None:
    global _previous_callback
    current = mujoco.get_mjcb_control()
    if current is not _DISPATCH:
        _previous_callback = current
        mujoco.set_mjcb_control(_DISPATCH)
    _ENGINES[(engine.model._address, engine.data._address)] = engine


def _detach(engine: Engine) -> None:
    global _previous_callback
    key = (engine.model._address, engine.data._address)
    if _ENGINES.get(key) is engine:
        del _ENGINES[key]
    if not _ENGINES and mujoco.get_mjcb_control() is _DISPATCH:
        mujoco.set_mjcb_control(_previous_callback)
        _previous_callback = None


def attached() -> list[Engine]:
    """The engines attached now (in attach order)."""
    return list(_ENGINES.values())


def attach(model, data, spec=None, *, skin: str | None = None,
           resolution: int | None = None, mesh: str | Path | None = None) -> Engine:
    """Put flesh into the user's own loop: after this, ``mujoco.mj_step(model, data,
    nstep=k)`` computes flesh's contacts and reaction forces in every step (section 2.3).

    flesh's wrench is *added* to the user's ``xfrc_applied`` (kept apart and summed every
    step: assign your own perturbation as without flesh). Supports the Euler, implicit and
    implicitfast integrators; RK4 is refused (its four stages would each advance flesh's
    contact state).

    An error inside ``mj_step`` (a diverged state, RK4 set later) cannot propagate through
    MuJoCo's callback: it is logged, flesh's forces stop, and :meth:`Engine.check` (also
    :meth:`Engine.report` and :meth:`Engine.meshes`) raises it. A Python control callback
    set before the first attach keeps running, for the attached models.

    Args:
        model: the user's ``mujoco.MjModel``; flesh turns off MuJoCo's own contacts of the
            coated geoms in it (as ``flesh run`` does), nothing else.
        data: the user's ``mujoco.MjData`` of that model.
        spec: the layer description: a TOML path, a parsed :class:`flesh.spec.Spec`, or None
            (auto-coat; a scene's own TOML is not looked for, there being no path).
        skin, resolution, mesh: as :class:`Engine` (an artist mesh, given here or by the
            description's ``[render].mesh``, is what :meth:`Engine.meshes` returns: the
            artist's vertices projected onto the deformed layer, its UVs and texture).

    Returns:
        The engine: ``patches``, ``meshes()``, ``report()``, ``detach()``.

    Raises:
        SceneError: an unsupported integrator or input, a description that does not fit.
    """
    from flesh.scene import load_scene
    from flesh.spec import Spec, load_spec

    if isinstance(spec, str | bytes) or hasattr(spec, "__fspath__"):
        spec = load_spec(spec)
    elif spec is not None and not isinstance(spec, Spec):
        raise SpecError(f"spec must be a TOML path, a flesh.spec.Spec or None, got "
                        f"{type(spec).__name__}")
    if (model._address, data._address) in _ENGINES:
        raise SceneError("this model and data already have an engine attached; detach it "
                         "first")
    scene = load_scene(model, spec=spec)
    eng = Engine(scene, data, skin=skin, resolution=resolution, mesh=mesh)
    eng._attach_check()
    eng._mixer = coupling.XfrcMixer(data)
    eng._apply_positions(float(data.time))
    _install(eng)
    return eng


def _component(track, index):
    """A sub-channel of a vector track (one actuator, one mocap body)."""
    from flesh.tracks import Track

    vals = np.asarray(track.sample(track.times))[:, index]
    return Track(f"{track.name}[{index}]", track.times, vals, interp=track.interp,
                 ends=track.ends)

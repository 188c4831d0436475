"""The orchestrator: one physics step of the layered model (section 2.3), read top to bottom.

    tracks -> mj_step1 -> read poses -> layer frames -> obstacles -> contact (detection,
    deformation, reaction forces) -> [volume control] -> xfrc_applied -> mj_step2

and, at the render rate, local volumes (+ volume control when it runs at that rate), skins
(tracked or marching cubes) and the Rerun recording. Section 2.3's loop applies the reaction
forces at the *next* step; here they are computed between ``mj_step1`` and ``mj_step2`` from
the poses of this step, so MuJoCo integrates them in the same step (no one-step lag).
"""

from __future__ import annotations

import logging
import math
import time
from dataclasses import dataclass, field
from pathlib import Path

import mujoco
import numpy as np

from flesh import coupling
from flesh.bodytree import geom_color  # noqa: F401 - re-exported (tests, callers)
from flesh.contact import Contact, ContactParams, ContactSolver, Material
from flesh.deform import DeformParams
from flesh.errors import FleshError, SimulationError, SpecError
from flesh.export import EXPORT_FORMATS
from flesh.polygonize import TrackedSkin, skin_part
from flesh.scene import Scene
from flesh.skin_quality import SkinQuality, measure
from flesh.spec import MAX_RESOLUTION, MIN_FPS, MIN_RESOLUTION
from flesh.summary import RunSummary
from flesh.tracks import keys_to_tracks
from flesh.volume import LocalVolumes, VolumeController

log = logging.getLogger(__name__)

MAX_COORD = 1e10  # m: MuJoCo's mjMAXVAL, beyond which it resets a diverged state
WATCHDOG_EXTENTS = 10.0  # energy watchdog: the whole mass lifted by, or moving at (per
# second), this many model extents is far beyond what any bundled input injects
SKIN_QUALITY_EVERY = 10  # frames between measures of the tracked skin's quality: one costs
# about what the skin's update does (a field evaluation per edge and per triangle); the
# reports in between carry the last measure
CAMERA_DISTANCE = 2.2  # default eye distance in bounding radii (the box fills a 60 deg view)


@dataclass
class FrameReport:
    """What one rendered frame measured (also what goes to ``plots/``).

    Attributes:
        frame: rendered frame index.
        time: simulated time, s.
        part_volume: (n_parts,) m^3.
        max_penetration: m, over this frame's physics steps.
        max_force: N, largest total contact force of one patch over the steps.
        kinetic, potential, contact_potential: J.
        n_contacts: contact patches at the last step.
        max_friction: N, largest total friction force of one patch over the steps.
        max_slip: m/s, largest mean slip speed of one patch over the steps.
        skin: triangle quality of the tracked skins (worst over parts; all 0 for marching
            cubes, whose topology follows the field), :mod:`flesh.skin_quality`.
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


class Simulation:
    """A scene running: MuJoCo for the base structure, flesh for the layer (section 2).

    Args:
        scene: a loaded scene.
        fps: render rate (default the scene's ``[render].fps``).
        recorder: a :class:`flesh.record.Recorder` or None (no recording).
        export_dir: write each rendered frame's skins there (``export_format``).
        export_format: ``"ply"``, ``"glb"`` or ``"obj"``.
        skin: ``"tracked"`` or ``"marching_cubes"`` (default the scene's).
        resolution: marching-cubes resolution (default the scene's).
        mesh: an artist mesh for the layer's only part (default the scene's
            ``[render].mesh``); implies a tracked skin.
    """

    def __init__(self, scene: Scene, *, fps: float | None = None, recorder=None,
                 export_dir: str | Path | None = None, export_format: str = "ply",
                 skin: str | None = None, resolution: int | None = None,
                 mesh: str | Path | None = None):
        self.scene = scene
        self.model = scene.model
        self.data = mujoco.MjData(self.model)
        self.layer = scene.layer
        self.recorder = recorder
        self.fps = float(fps if fps is not None else scene.render.fps)
        dt = float(self.model.opt.timestep)
        if not (math.isfinite(self.fps) and MIN_FPS <= self.fps <= 1.0 / dt):
            where = "fps" if fps is not None else f"{scene.toml_path}: [render].fps"
            raise SpecError(f"{where}: expected a number in [{MIN_FPS:g}, {1.0 / dt:g}] (at "
                            f"most the physics rate 1/timestep), got {self.fps:g}")
        # nominal; frame k renders at the step nearest (k + 1) / fps (see render_frame)
        self.steps_per_frame = max(1, round(1.0 / (self.fps * dt)))
        self.artist_meshes = (("", Path(mesh)),) if mesh is not None else scene.render.mesh
        self.skin_kind = skin or ("tracked" if self.artist_meshes else scene.render.skin)
        if self.skin_kind not in ("tracked", "marching_cubes"):
            raise SpecError(f"skin must be 'tracked' or 'marching_cubes', got {self.skin_kind!r}")
        if self.skin_kind == "tracked" and getattr(scene, "substance", None) is not None:
            # a soft substance separates and fuses (section 6): a fixed topology would
            # stretch across every gap, so its skin follows the field instead
            log.warning("%s: a soft substance changes topology; a tracked skin cannot follow "
                        "it, using marching cubes", scene.name)
            self.skin_kind = "marching_cubes"
        self.resolution = resolution if resolution is not None else scene.render.resolution
        if (not isinstance(self.resolution, int | np.integer)
                or not MIN_RESOLUTION <= self.resolution <= MAX_RESOLUTION):
            raise SpecError(f"skin resolution must be an integer in [{MIN_RESOLUTION}, "
                            f"{MAX_RESOLUTION}], got {self.resolution!r}")
        self.resolution = int(self.resolution)
        if export_format not in EXPORT_FORMATS:
            raise SpecError(f"export format must be one of {EXPORT_FORMATS}, got {export_format!r}")
        self.export_dir = Path(export_dir) if export_dir is not None else None
        self.export_format = export_format
        from flesh import bodytree

        # the rigid side as outputs show it (names of rerun.mjcf.MjcfTree); coated geoms: the
        # skin shows them
        self.body_tree = bodytree.body_tree(self.model, bodytree.model_name(
            self.model, scene.name), skip_geoms=scene.coated_geoms)
        self.exporter = None
        if self.export_dir is not None:
            from flesh.export import open_exporter

            self.exporter = open_exporter(self.export_dir, export_format, self.body_tree,
                                          self.fps, scene.render.color)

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

        mujoco.mj_forward(self.model, self.data)
        self.mocap_rest = self.data.mocap_pos.copy()
        self._mocap_prev = None
        self._pose_layer()
        self.rest_volume = self.volumes.compute(self.layer)
        self.rest_part_volume = self.volumes.part_volumes(self.layer, self.rest_volume)
        if scene.volume.enabled:
            self.controller = VolumeController(self.layer, scene.volume.alpha, scene.volume.beta,
                                               targets=self.rest_volume.copy())
        self.skins = {}
        if self.skin_kind == "tracked":
            artist = self._artist_parts()
            for p in self.layer.parts:
                if p.name in artist:
                    from flesh.artist import ArtistSkin

                    self.skins[p.name] = ArtistSkin(self.layer, p.index, artist[p.name])
                else:
                    self.skins[p.name] = TrackedSkin(self.layer, p.index,
                                                     resolution=self.resolution)
        # a soft substance (section 6): particle forces and a time-varying blending graph
        self.substance = None
        if getattr(scene, "substance", None) is not None:
            from flesh.substance import Substance

            self.substance = Substance(self.layer, scene.substance)
        self._warn0 = coupling.warning_counts(self.data)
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
        self._frame_pen = 0.0
        self._frame_force = 0.0
        self._frame_friction = 0.0
        self._frame_slip = 0.0
        self._last_skin: SkinQuality | None = None  # the last skin-quality measure
        self.summary = RunSummary(scene.name, scene_file=str(scene.xml_path))
        self._topology_logged = set()
        self._skin_warned: set[str] = set()
        if self.recorder is not None:
            self._record_static()

    def _artist_parts(self) -> dict:
        """Part name -> loaded artist mesh, from ``mesh`` / ``[render].mesh``."""
        if not self.artist_meshes:
            return {}
        from flesh.artist import load_artist_mesh

        if self.skin_kind != "tracked":
            raise SpecError(f"{self.scene.name}: an artist mesh ([render].mesh) is a fixed "
                            f"topology, worn as a tracked skin; got skin {self.skin_kind!r}")
        names = [p.name for p in self.layer.parts]
        out = {}
        for part, path in self.artist_meshes:
            if part == "" and len(names) != 1:
                raise SpecError(f"{self.scene.name}: [render].mesh = {str(path)!r} names no "
                                f"part, but the layer has {len(names)} parts {names}; give a "
                                "table part = file")
            part = part or names[0]
            if part not in names:
                raise SpecError(f"{self.scene.name}: [render].mesh names part {part!r}; "
                                f"parts: {names}")
            out[part] = load_artist_mesh(path)
        return out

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
        scene = self.scene
        offset = None
        if scene.visemes is not None and scene.viseme_shapes:
            offset = scene.visemes.offsets(t, scene.viseme_shapes)
        coupling.apply_channels(self.data, self.channels, t, self.mocap_rest, offset,
                                scene.control_mocap_id)
        if scene.kinematic and scene.motion is not None:
            self._pose_clip(t)
        if self.anchors.mocap_id.size:
            pos = self.data.mocap_pos[self.anchors.mocap_id].copy()
            vel = None if self._mocap_prev is None else (
                (pos - self._mocap_prev) / float(self.model.opt.timestep))
            self._mocap_prev = pos
            coupling.write_anchors(self.model, self.data, self.anchors, vel)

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
        mujoco.mj_step1(m, d)
        self._check_warnings()
        self._check_finite(("qpos", "qvel"), "after mj_step1")
        self._pose_layer()
        obstacles = coupling.read_obstacles(m, d, self.obstacle_desc, self._obstacles)
        for ob in obstacles:  # they enter the compiled contact kernels
            if not (np.all(np.abs(ob.pos) <= MAX_COORD) and np.all(np.isfinite(ob.mat))
                    and np.all(np.isfinite(ob.vel)) and np.all(np.isfinite(ob.angvel))):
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
            frc = self.substance.forces(d.xipos[ids], pv[:, 0:3])
            wrench[ids, 0:3] += frc
            self._regraph(lambda: self.substance.fuse(self.layer, patches))
        coupling.write_xfrc(d, self.owned_bodies, wrench)
        self._check_finite(("xfrc_applied",), "(the contact and substance forces)")
        if self.controller is not None and self.volume_rate == "physics":
            self._control_volumes(float(m.opt.timestep))
        self._check_eps()
        mujoco.mj_step2(m, d)
        self._check_warnings()
        self._check_finite(("qpos", "qvel", "qacc"), "after mj_step2")
        self.step_count += 1
        if self.scene.kinematic and self.scene.motion is not None:
            # the clip, not the reaction forces, says where the base is (section 2.3's last
            # paragraph): undo what integration did to the posed joints
            self._pose_clip(float(d.time))
            mujoco.mj_kinematics(m, d)
        self.patches = patches
        for p in patches:
            self._frame_pen = max(self._frame_pen, float(p.max_penetration))
            self._frame_force = max(self._frame_force, float(np.linalg.norm(p.force)))
            self._frame_friction = max(self._frame_friction,
                                       float(np.linalg.norm(p.friction_force)))
            self._frame_slip = max(self._frame_slip, float(p.slip))
        return patches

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
        xipos = coupling.body_xipos(d)
        for p in patches:
            for side in (p.forces1, p.forces2):
                keep = side.body > 0
                if np.any(keep):
                    wrench += coupling.point_forces_to_wrenches(
                        xipos, side.body[keep], side.point[keep], side.force[keep])
        return wrench

    def _check_warnings(self) -> None:
        """Raise on a new MuJoCo warning (MuJoCo resets the state when it diverges: the
        message gives the time at the start of the failed step)."""
        w = coupling.warning_counts(self.data)
        new = np.nonzero(w > self._warn0)[0]
        if new.size:
            names = [mujoco.mjtWarning(int(i)).name for i in new]
            self.summary.warnings += int((w - self._warn0)[new].sum())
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

    # -- a rendered frame ----------------------------------------------------------------
    def render_frame(self) -> FrameReport:
        """Run the physics steps up to frame k's time, then volumes, skins and recording.

        Frame k renders at the physics step nearest ``(k + 1) / fps``: the number of steps
        between frames varies by one when ``1 / (fps timestep)`` is not whole, and frame times
        never drift from the render rate (lip-sync against audio).

        Raises:
            SimulationError: a step diverged, or a state turned invalid (step and time named).
        """
        self._frame_pen = 0.0
        self._frame_force = 0.0
        dt = float(self.model.opt.timestep)
        self._frame_friction = 0.0
        self._frame_slip = 0.0
        n = self.frame_step(self.frame + 1) - self.frame_step(self.frame)
        for _ in range(n):
            self.step()
        try:
            return self._render(n * dt)
        except SimulationError:
            raise
        except FleshError as exc:
            raise self._failure(str(exc), self.frame) from exc

    def frame_step(self, k: int) -> int:
        """Physics steps before frame k - 1 renders: the step nearest ``k / fps``."""
        return round(k / (self.fps * float(self.model.opt.timestep)))

    def _render(self, dt_frame: float) -> FrameReport:
        if self.substance is not None:  # split groups whose surface broke apart
            self._regraph(lambda: self.substance.separate(self.layer))
        if self.controller is not None and self.volume_rate == "render":
            vol = self._control_volumes(dt_frame)
            self._check_eps(self.frame)
        else:
            vol = self.volumes.compute(self.layer)
        part_vol = self.volumes.part_volumes(self.layer, vol)
        kin, pot = coupling.mechanical_energy(self.model, self.data)
        report = FrameReport(self.frame, float(self.data.time), part_vol, self._frame_pen,
                             self._frame_force, kin, pot, self._contact_potential(),
                             len(self.patches), self._frame_friction, self._frame_slip)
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
        if self.recorder is not None:
            self._record(report, meshes)
        if self.exporter is not None:
            self.exporter.frame(self.frame, self.skin_frames(meshes),
                                *coupling.body_poses(self.data))
        self._summarise(report)
        self.frame += 1
        return report

    def skin_frames(self, meshes: dict) -> dict:
        """The skins of this frame for the exporters: part -> :class:`flesh.export.SkinFrame`."""
        from flesh.export import SkinFrame

        fixed = self.skin_kind == "tracked"
        return {name: SkinFrame(m.vertices, m.faces,
                                self.skins[name].normals if fixed else
                                (m.vertex_normals if len(m.faces) else None), fixed,
                                self._artist(name, "uv"), self._artist(name, "texture"))
                for name, m in meshes.items()}

    def _artist(self, part: str, what: str):
        """The artist mesh's ``uv``/``texture``/``rgba`` of a part, or None."""
        mesh = getattr(self.skins.get(part), "artist", None)
        return getattr(mesh, what) if mesh is not None else None

    def close(self) -> None:
        """Finish the outputs that are written at the end of a run (the USD stage)."""
        if self.exporter is not None:
            self.exporter.close()

    def _contact_potential(self) -> float:
        """Elastic energy stored in the contacts, J: sum_k A_k P (f_k - c)^2 / (2 k), the
        integral of the pressure P k s over the compression s up to depth (f - c)/k."""
        k = float(np.median(self.layer.k))
        return float(sum(np.sum(p.areas * self.material.pressure * p.depth**2) / (2 * k)
                         for p in self.patches))

    def _skins(self) -> dict:
        if self.skin_kind == "tracked":
            out = {}
            for name, sk in self.skins.items():
                sk.update(self.layer)
                out[name] = sk.mesh()
            return out
        return {p.name: skin_part(self.layer, p.index, self.resolution) for p in self.layer.parts}

    def _skin_quality(self) -> SkinQuality:
        """The worst triangle quality of the tracked skins as last updated."""
        quality = SkinQuality()
        for sk in self.skins.values():
            E, rest = sk.rest_edges()
            quality = quality.worst(measure(self.layer, sk.part, sk.vertices, sk.faces,
                                            sk.skeleton, E, rest, sk.sheet, sk.sheet_drop))
        return quality

    def _check_skin(self, q: SkinQuality) -> None:
        """Keep the run's worst skin quality; warn once per bound it exceeds."""
        s = self.summary.skin_quality
        for k in ("max_stretch", "max_midpoint", "max_centroid", "bridges"):
            s[k] = max(s.get(k, 0), getattr(q, k))
        for kind, msg in q.degraded().items():
            if kind not in self._skin_warned:
                self._skin_warned.add(kind)
                log.warning("%s: tracked skin at frame %d (t = %.3f s): %s", self.scene.name,
                            self.frame, float(self.data.time), msg)

    def _summarise(self, r: FrameReport) -> None:
        s = self.summary
        s.frames = self.frame + 1
        s.steps = self.step_count
        s.sim_time = float(self.data.time)
        s.max_penetration = max(s.max_penetration, r.max_penetration)
        s.max_force = max(s.max_force, r.max_force)
        s.max_friction = max(s.max_friction, r.max_friction)
        s.max_slip = max(s.max_slip, r.max_slip)
        drift = {"total": abs(r.part_volume.sum() / self.rest_part_volume.sum() - 1.0)}
        if len(r.part_volume) == len(self.rest_part_volume):  # parts persist (no split/fusion)
            for p, v, v0 in zip(self.layer.parts, r.part_volume, self.rest_part_volume,
                                strict=True):
                drift[p.name] = abs(v - v0) / v0 if v0 > 0 else 0.0
        for k, v in drift.items():
            s.volume_drift[k] = max(s.volume_drift.get(k, 0.0), float(v))

    # -- recording -----------------------------------------------------------------------
    def _record_static(self) -> None:
        from flesh import bodytree

        xpos, xquat = coupling.body_poses(self.data)
        self.recorder.log_source(self.scene.xml_path, self.fps)
        self.recorder.log_body_tree(self.body_tree, *bodytree.relative_poses(
            xpos, xquat, self.body_tree.parent, np.arange(self.model.nbody)))
        cam = self.scene.render.camera
        self.recorder.set_camera(*(cam if cam is not None else self.default_camera()))

    def default_camera(self) -> tuple[np.ndarray, np.ndarray]:
        """A camera that frames the flesh at rest: (eye, look-at), world m.

        The look-at point is the centre of the parts' support boxes; the eye looks from the
        front right (+x, -y) and above, at 2.2 bounding radii (the whole box in a 60 degree
        view).
        """
        los, his = zip(*(self.layer.part_bounds(p.index) for p in self.layer.parts),
                       strict=True)
        lo, hi = np.min(los, axis=0), np.max(his, axis=0)
        centre = 0.5 * (lo + hi)
        radius = max(0.5 * float(np.linalg.norm(hi - lo)), 1e-3)
        view = np.array([1.0, -0.8, 0.6])
        return centre + CAMERA_DISTANCE * radius * view / np.linalg.norm(view), centre

    def _record(self, r: FrameReport, meshes: dict) -> None:
        rec = self.recorder
        rec.set_time(r.frame, r.time)
        from flesh.bodytree import relative_poses

        xpos, xquat = coupling.body_poses(self.data)
        rec.log_body_poses(self.body_tree, *relative_poses(
            xpos, xquat, self.body_tree.parent, np.arange(self.model.nbody)))
        if len(self.owned_bodies):
            com, wrench = coupling.body_wrenches(self.data, self.owned_bodies)
            rec.log_wrenches(com, wrench, self._force_scale(), self._force_scale()
                             / max(float(np.median(self.layer.e)), 1e-9))
        for name, mesh in meshes.items():
            if self.skin_kind == "tracked":
                if name not in self._topology_logged:
                    rec.log_skin_topology(name, mesh.faces, self.scene.render.color,
                                          uv=self._artist(name, "uv"),
                                          texture=self._artist(name, "texture"))
                    self._topology_logged.add(name)
                rec.log_skin_positions(name, mesh.vertices, self.skins[name].normals)
            else:
                rec.log_skin(name, mesh.vertices, mesh.faces,
                             mesh.vertex_normals if len(mesh.faces) else None,
                             self.scene.render.color)
        L = self.layer
        pts = L.prims[L.prims[:, 0] == 0, 1:4]
        rad = L.prims[L.prims[:, 0] == 0, 10]
        seg = L.prims[L.prims[:, 0] == 1]
        rec.log_skeletons(pts, rad, seg[:, 1:7].reshape(-1, 2, 3))
        if self.patches:
            cp = np.concatenate([p.points for p in self.patches])
            cf = np.concatenate([p.normals * (p.areas * p.pressure)[:, None]
                                 for p in self.patches])
        else:
            cp = cf = np.zeros((0, 3))
        rec.log_contacts(cp, cf, scale=self._force_scale())
        scalars = {f"volume/{p.name}": float(v) for p, v in zip(L.parts, r.part_volume,
                                                                  strict=True)}
        scalars["volume/total"] = float(r.part_volume.sum())
        scalars["force/max"] = r.max_force
        scalars["force/friction_max"] = r.max_friction
        scalars["slip/max"] = r.max_slip
        scalars["penetration/max"] = r.max_penetration
        scalars["energy/kinetic"] = r.kinetic
        scalars["energy/mechanical"] = r.energy
        if self.skin_kind == "tracked":
            scalars["skin/stretch"] = r.skin.max_stretch
            scalars["skin/midpoint"] = r.skin.max_midpoint
            scalars["skin/centroid"] = r.skin.max_centroid
            scalars["skin/bridges"] = float(r.skin.bridges)
        rec.log_scalars(scalars)

    def _force_scale(self) -> float:
        """Arrow length per newton: a body weight shows as about one thickness."""
        weight = float(np.sum(self.model.body_mass) * abs(self.model.opt.gravity[2])) or 1.0
        return float(np.median(self.layer.e)) / max(weight / 10.0, 1e-9)

    # -- a run ---------------------------------------------------------------------------
    def run(self, frames: int, progress=None, stop=None) -> RunSummary:
        """Render ``frames`` frames; stop cleanly on divergence (the summary says where).

        Args:
            frames: number of rendered frames.
            progress: callable(frame_index) after each frame, or None.
            stop: callable() -> reason or None, asked after each frame (e.g. a signal came):
                a reason stops the run after that frame, ``summary.stopped = reason``.

        Returns:
            The summary; ``summary.stopped`` holds the divergence message if any.
        """
        t0 = time.perf_counter()
        try:
            for _ in range(frames):
                self.render_frame()
                if progress is not None:
                    progress(self.frame)
                reason = stop() if stop is not None else None
                if reason:
                    self.summary.stopped = reason
                    break
        except SimulationError as exc:
            self._summarise_failure(str(exc))
        finally:
            self.summary.wall_time = time.perf_counter() - t0
            self.close()
        return self.summary

    def _summarise_failure(self, message: str) -> None:
        """The summary of a stopped run covers the failing frame's steps too."""
        s = self.summary
        s.stopped = message
        s.stopped_step, s.stopped_time = self._failed
        s.steps = s.stopped_step
        s.sim_time = s.stopped_time
        s.max_penetration = max(s.max_penetration, self._frame_pen)
        s.max_force = max(s.max_force, self._frame_force)
        s.max_friction = max(s.max_friction, self._frame_friction)
        s.max_slip = max(s.max_slip, self._frame_slip)


def _component(track, index):
    """A sub-channel of a vector track (one actuator, one mocap body)."""
    from flesh.tracks import Track

    vals = np.asarray(track.sample(track.times))[:, index]
    return Track(f"{track.name}[{index}]", track.times, vals, interp=track.interp,
                 ends=track.ends)

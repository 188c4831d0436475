"""The ``flesh run`` application on top of the engine (:mod:`flesh.engine`, section 2.3's
step): frames at the render rate, the Rerun recording (the rigid model in
``rerun.mjcf.MjcfTree``'s layout, :mod:`flesh.bodytree`), exports (:mod:`flesh.export`),
artist meshes' UVs and textures in those outputs, the run summary and progress.
"""

from __future__ import annotations

import logging
import math
import time
from pathlib import Path

import numpy as np

from flesh import bodytree, coupling
from flesh.bodytree import geom_color
from flesh.engine import MAX_COORD, Engine, FrameReport, deform_params
from flesh.errors import SimulationError, SpecError
from flesh.export import EXPORT_FORMATS
from flesh.scene import Scene
from flesh.spec import MIN_FPS
from flesh.summary import RunSummary

__all__ = ["EXPORT_FORMATS", "FrameReport", "Simulation", "deform_params", "geom_color",
           "MAX_COORD"]

log = logging.getLogger(__name__)

CAMERA_DISTANCE = 2.2  # default eye distance in bounding radii (the box fills a 60 deg view)


class Simulation(Engine):
    """A scene running as ``flesh run`` runs it: the engine stepped by itself (its own
    ``MjData``, ``mj_step1``/``mj_step2``), frames at the render rate, recording, export and
    the summary (section 2).

    Args:
        scene: a loaded scene.
        fps: render rate (default the scene's ``[render].fps``).
        recorder: a :class:`flesh.record.Recorder` or None (no recording).
        export_dir: write each rendered frame's skins there (``export_format``).
        export_format: ``"ply"``, ``"glb"``, ``"obj"`` or ``"usd"`` (one stage per run,
            written by :meth:`close`).
        skin: ``"tracked"`` or ``"marching_cubes"`` (default the scene's).
        resolution: marching-cubes resolution (default the scene's).
        mesh: an artist mesh for the layer's only part (default the scene's
            ``[render].mesh``); implies a tracked skin.
    """

    def __init__(self, scene: Scene, *, fps: float | None = None, recorder=None,
                 export_dir: str | Path | None = None, export_format: str = "ply",
                 skin: str | None = None, resolution: int | None = None,
                 mesh: str | Path | None = None):
        self.recorder = recorder
        self.fps = float(fps if fps is not None else scene.render.fps)
        dt = float(scene.model.opt.timestep)
        if not (math.isfinite(self.fps) and MIN_FPS <= self.fps <= 1.0 / dt):
            where = "fps" if fps is not None else f"{scene.toml_path}: [render].fps"
            raise SpecError(f"{where}: expected a number in [{MIN_FPS:g}, {1.0 / dt:g}] (at "
                            f"most the physics rate 1/timestep), got {self.fps:g}")
        # nominal; frame k renders at the step nearest (k + 1) / fps (see render_frame)
        self.steps_per_frame = max(1, round(1.0 / (self.fps * dt)))
        if export_format not in EXPORT_FORMATS:
            raise SpecError(f"export format must be one of {EXPORT_FORMATS}, got {export_format!r}")
        self.export_dir = Path(export_dir) if export_dir is not None else None
        self.export_format = export_format
        # the rigid side as outputs show it (names of rerun.mjcf.MjcfTree); coated geoms: the
        # skin shows them
        self.body_tree = bodytree.body_tree(scene.model, bodytree.model_name(
            scene.model, scene.name), skip_geoms=scene.coated_geoms)
        self.exporter = None
        if self.export_dir is not None:
            from flesh.export import open_exporter

            self.exporter = open_exporter(self.export_dir, export_format, self.body_tree,
                                          self.fps, scene.render.color)
        super().__init__(scene, skin=skin, resolution=resolution, mesh=mesh)
        self.summary = RunSummary(scene.name, scene_file=str(scene.xml_path))
        self.summary.skin_quality = self.skin_quality  # the engine keeps the worst so far
        self._topology_logged = set()
        if self.recorder is not None:
            self._record_static()

    # -- a rendered frame ----------------------------------------------------------------
    def render_frame(self) -> FrameReport:
        """Run the physics steps up to frame k's time, then volumes, skins and recording.

        Frame k renders at the physics step nearest ``(k + 1) / fps``: the number of steps
        between frames varies by one when ``1 / (fps timestep)`` is not whole, and frame times
        never drift from the render rate (lip-sync against audio).

        Raises:
            SimulationError: a step diverged, or a state turned invalid (step and time named).
        """
        self.reset_frame_stats()
        dt = float(self.model.opt.timestep)
        n = self.frame_step(self.frame + 1) - self.frame_step(self.frame)
        for _ in range(n):
            self.step()
        report = self.report(n * dt)
        meshes = self.last_meshes
        if self.recorder is not None:
            self._record(report, meshes)
        if self.exporter is not None:
            self.exporter.frame(report.frame, self.skin_frames(meshes),
                                *coupling.body_poses(self.data))
        self._summarise(report)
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

    def close(self) -> None:
        """Finish the outputs that are written at the end of a run (the USD stage)."""
        if self.exporter is not None:
            self.exporter.close()

    def frame_step(self, k: int) -> int:
        """Physics steps before frame k - 1 renders: the step nearest ``k / fps``."""
        return round(k / (self.fps * float(self.model.opt.timestep)))

    def _summarise(self, r: FrameReport) -> None:
        s = self.summary
        s.frames = r.frame + 1
        s.warnings = self.warnings
        s.steps = self.step_count
        s.sim_time = float(self.data.time)
        s.max_penetration = max(s.max_penetration, r.max_penetration)
        s.max_compression = max(s.max_compression, r.max_compression)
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
        xpos, xquat = coupling.body_poses(self.data)
        rec.log_body_poses(self.body_tree, *bodytree.relative_poses(
            xpos, xquat, self.body_tree.parent, np.arange(self.model.nbody)))
        e = float(np.median(self.layer.e))  # once a frame: np.median costs ~20 us a call
        scale = self._force_scale(e)
        if len(self.owned_bodies):
            com, wrench = coupling.body_wrenches(self.data, self.owned_bodies)
            rec.log_wrenches(com, wrench, scale, scale / max(e, 1e-9))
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
        rec.log_contacts(cp, cf, scale=scale)
        scalars = {f"volume/{p.name}": float(v) for p, v in zip(L.parts, r.part_volume,
                                                                  strict=True)}
        scalars["volume/total"] = float(r.part_volume.sum())
        scalars["force/max"] = r.max_force
        scalars["force/friction_max"] = r.max_friction
        scalars["slip/max"] = r.max_slip
        scalars["penetration/max"] = r.max_penetration
        scalars["compression/max"] = r.max_compression
        scalars["energy/kinetic"] = r.kinetic
        scalars["energy/mechanical"] = r.energy
        if self.skin_kind == "tracked":
            scalars["skin/stretch"] = r.skin.max_stretch
            scalars["skin/midpoint"] = r.skin.max_midpoint
            scalars["skin/centroid"] = r.skin.max_centroid
            scalars["skin/bridges"] = float(r.skin.bridges)
        rec.log_scalars(scalars)

    def _force_scale(self, e: float) -> float:
        """Arrow length per newton: a body weight shows as about one thickness ``e`` (m)."""
        weight = float(np.sum(self.model.body_mass) * abs(self.model.opt.gravity[2])) or 1.0
        return e / max(weight / 10.0, 1e-9)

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
        s.warnings = self.warnings
        s.stopped_step, s.stopped_time = self._failed
        s.steps = s.stopped_step
        s.sim_time = s.stopped_time
        s.max_compression = max(s.max_compression, self._frame_pen)
        s.max_force = max(s.max_force, self._frame_force)
        s.max_friction = max(s.max_friction, self._frame_friction)
        s.max_slip = max(s.max_slip, self._frame_slip)


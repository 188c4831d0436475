"""The end-of-run summary of ``flesh run``: a plain record, importable without the engine
(the command writes one when a signal stops it while the engine is still loading)."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

__all__ = ["RunSummary"]


@dataclass
class RunSummary:
    """The end-of-run table (also written as JSON by ``flesh run --summary``)."""

    scene: str
    scene_file: str | None = None
    frames: int = 0
    steps: int = 0
    sim_time: float = 0.0
    wall_time: float = 0.0
    volume_drift: dict = field(default_factory=dict)
    max_penetration: float = 0.0  # m: deformed skins' overlap, at rendered frames
    max_compression: float = 0.0  # m: undeformed surfaces' overlap (compression depth)
    max_force: float = 0.0
    max_friction: float = 0.0
    max_slip: float = 0.0
    warnings: int = 0
    stopped: str | None = None
    stopped_step: int | None = None
    stopped_time: float | None = None
    recording: str | None = None
    skin_quality: dict = field(default_factory=dict)

    @property
    def real_time_factor(self) -> float:
        return self.sim_time / self.wall_time if self.wall_time > 0 else math.inf

    def as_dict(self) -> dict:
        d = {k: getattr(self, k) for k in self.__dataclass_fields__}
        d["real_time_factor"] = self.real_time_factor
        d["frames_per_second"] = self.frames / self.wall_time if self.wall_time > 0 else None
        return d

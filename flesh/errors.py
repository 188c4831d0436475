"""Errors raised by flesh's public entry points.

Every message names the item, the expected value and the value received; for a file, the
file and the key or line. Inner kernels never raise: inputs are checked at the entry points.
"""

from __future__ import annotations


class FleshError(Exception):
    """Base class of every error flesh raises on purpose."""


class SpecError(FleshError, ValueError):
    """A parameter, array or description is invalid (wrong shape, range, type or name)."""


class SceneError(FleshError, ValueError):
    """A scene (MJCF + layer description, track file) cannot be loaded."""


class SimulationError(FleshError, RuntimeError):
    """The simulation diverged or MuJoCo raised a warning that makes results meaningless."""


class PlanError(SpecError):
    """A batch plan (``flesh batch PLAN.toml``) is invalid: a key, a sweep, a glob."""

"""An empty, complete Rerun recording written without importing the ``rerun`` package.

``flesh run`` stopped by a signal while it is still loading (importing ``rerun`` alone takes
1-2 s on a loaded 2-core machine) must still leave a recording that ``rerun rrd verify``
accepts, within a second. The SDK's compiled core, ``rerun_bindings`` (shipped in the
rerun-sdk wheel, the module ``rerun.RecordingStream`` wraps), loads in about 0.1 s and
writes such a file: the recording's properties and the footer, no frames. Everything else
of Rerun stays in :mod:`flesh.record`.
"""

from __future__ import annotations

import os
from pathlib import Path

__all__ = ["RERUN_OFF", "rerun_disabled", "write_empty_recording"]

RERUN_OFF = ("0", "false", "off", "no")
"""Values of the ``RERUN`` environment variable that disable Rerun (the SDK's own parsing)."""


def rerun_disabled() -> bool:
    """True when the environment disables Rerun (``RERUN=off``): nothing is written."""
    return os.environ.get("RERUN", "").strip().lower() in RERUN_OFF


def write_empty_recording(path: str | Path, application_id: str = "flesh") -> None:
    """Write an ``.rrd`` with no data but a footer (``rerun rrd verify`` passes).

    Args:
        path: destination file; its folder must exist.
        application_id: Rerun application id (as :class:`flesh.record.Recorder` uses).
    """
    import rerun_bindings as bindings

    rec = bindings.new_recording(application_id, make_default=False, make_thread_default=False)
    try:
        bindings.save(str(path), recording=rec)
        bindings.flush(recording=rec)
    finally:
        bindings.disconnect(recording=rec)

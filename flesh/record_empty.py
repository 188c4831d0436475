"""An empty, complete Rerun recording written without importing the ``rerun`` package.

``flesh run`` stopped by a signal while it is still loading (importing ``rerun`` alone takes
1-2 s on a loaded 2-core machine) must still leave a recording that ``rerun rrd verify``
accepts, within a second. The SDK's compiled core, ``rerun_bindings`` (shipped in the
rerun-sdk wheel, the module ``rerun.RecordingStream`` wraps), loads in about 0.1 s and
writes such a file: the recording's properties and the footer, no frames. Everything else
of Rerun stays in :mod:`flesh.record`.

Also owns the settings of the memory allocator of Rerun's compiled core
(:func:`set_allocator_env`), which must be in the environment before that core loads.
"""

from __future__ import annotations

import logging
import os
import sys
from pathlib import Path

__all__ = ["ALLOCATOR_ENV", "RERUN_OFF", "rerun_disabled", "set_allocator_env",
           "write_empty_recording"]

_log = logging.getLogger(__name__)

ALLOCATOR_ENV = {"MIMALLOC_PURGE_DELAY": "0"}
"""Environment of mimalloc, the allocator of Rerun's compiled core (and of pyarrow), set before
they load unless the user set it. mimalloc hands freed pages back to the OS only once they
have been free for its purge delay *and* the thread that owns them allocates again (the
delay is not a timer). Rerun's batcher and file-writer threads free each chunk's buffers and
then wait for the next one, so with the default delay a recording's freed buffers stayed
resident: a plain Rerun stream of a 12k-vertex mesh and 20 small entities at 30 frames/s grew
by 5.8 kB per frame, flat (-0.1 kB) with 0 (purge a page as soon as it is free; about 1.7 ms
more system time per such frame). mimalloc's documented option; 0 is its "purge
immediately"."""

RERUN_OFF = ("0", "false", "off", "no")
"""Values of the ``RERUN`` environment variable that disable Rerun (the SDK's own parsing)."""


def rerun_disabled() -> bool:
    """True when the environment disables Rerun (``RERUN=off``): nothing is written."""
    return os.environ.get("RERUN", "").strip().lower() in RERUN_OFF


def set_allocator_env() -> None:
    """Put :data:`ALLOCATOR_ENV` in the environment (values already set are kept). Call it
    before ``rerun`` or ``rerun_bindings`` is imported; afterwards it has no effect."""
    if "rerun_bindings" in sys.modules:
        missing = [k for k in ALLOCATOR_ENV if k not in os.environ]
        if missing:
            _log.debug("Rerun was imported before flesh set %s: a long recording's memory "
                       "may grow", ", ".join(missing))
        return
    for key, value in ALLOCATOR_ENV.items():
        os.environ.setdefault(key, value)


def write_empty_recording(path: str | Path, application_id: str = "flesh") -> None:
    """Write an ``.rrd`` with no data but a footer (``rerun rrd verify`` passes).

    Args:
        path: destination file; its folder must exist.
        application_id: Rerun application id (as :class:`flesh.record.Recorder` uses).
    """
    set_allocator_env()
    import rerun_bindings as bindings

    rec = bindings.new_recording(application_id, make_default=False, make_thread_default=False)
    try:
        bindings.save(str(path), recording=rec)
        bindings.flush(recording=rec)
    finally:
        bindings.disconnect(recording=rec)

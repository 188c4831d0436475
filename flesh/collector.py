"""Python's cycle collector held off while ``flesh run`` loads (its own process only).

Loading a scene allocates about 270k long-lived objects (Rerun's, Numba's and MuJoCo's
modules, flesh's dispatchers and the simulation), and the cycle collector walks the growing
heap again and again while they pile up: 0.2 s of CPU of a 2 s warm start, measured in
alternating runs of ``flesh run character --frames 1`` (2.05 -> 1.86 s CPU, 2.03 -> 1.78 s
wall, medians of six each). :class:`LoadingPause` turns the collector off while loading and
then moves what survived into the permanent generation (:func:`gc.freeze`), so the run's
later full collections do not walk it either.

What that costs, and why it is bounded: the cyclic garbage made while loading is frozen with
the rest instead of freed (measured on a warm character start: 8,022 objects, import-time
tuples, closures and attrs class builders, no arrays); a full collection to free it would
cost 0.14-0.16 s, the whole gain. Compilation is different: it makes cyclic garbage in bulk
for as long as it lasts (a first run compiles for a minute). So the first Numba compilation
turns the collector back on at once, and the pause then ends with a full collection before
freezing.

Only for a process that flesh owns (``flesh run`` as the command): an application that
embeds flesh keeps its collector as it set it.
"""

from __future__ import annotations

import gc


def _resume_on_compile():
    """A Numba event listener that turns the collector back on when Numba starts compiling
    (a cache miss); its ``compiled`` says whether it did. Numba is imported here, with the
    collector already off (its import is part of the load)."""
    from numba.core import event

    class ResumeOnCompile(event.Listener):
        compiled = False

        def on_start(self, ev) -> None:
            self.compiled = True
            gc.enable()

        def on_end(self, ev) -> None:
            pass

    return event, ResumeOnCompile()


class LoadingPause:
    """The collector off from construction until :meth:`end` (idempotent).

    Attributes:
        compiled: True once Numba compiled anything during the pause (then the collector was
            turned back on at that moment, and :meth:`end` collects before freezing).
    """

    def __init__(self):
        self._was_enabled = gc.isenabled()
        self._open = True
        gc.disable()
        self._event, self._listener = _resume_on_compile()
        self._event.register("numba:compile", self._listener)

    @property
    def compiled(self) -> bool:
        return self._listener.compiled

    def end(self) -> None:
        """Freeze what loading left alive and restore the collector's state."""
        if not self._open:
            return
        self._open = False
        self._event.unregister("numba:compile", self._listener)
        if self._listener.compiled:
            gc.collect()  # compilation's garbage is freed, not frozen
        gc.freeze()
        (gc.enable if self._was_enabled else gc.disable)()

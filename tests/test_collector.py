"""flesh.collector: the cycle collector held off while ``flesh run`` loads.

Oracles: the interpreter's own collector state (``gc.isenabled``, ``gc.get_freeze_count``)
and whether a reference cycle dropped during the pause is freed (a weak reference to it)."""

import gc
import weakref

import numba
import pytest

from flesh.collector import LoadingPause


class _Node:
    pass


def _dropped_cycle() -> weakref.ref:
    """A two-object reference cycle, dropped at once: only the cycle collector frees it."""
    a, b = _Node(), _Node()
    a.other, b.other = b, a
    return weakref.ref(a)


@pytest.fixture
def collector_restored():
    enabled = gc.isenabled()
    yield
    gc.unfreeze()  # the frozen objects go back to the oldest generation
    (gc.enable if enabled else gc.disable)()
    gc.collect()


def test_a_pause_without_compilation_freezes_what_loading_left(collector_restored):
    gc.enable()
    gc.collect()
    frozen = gc.get_freeze_count()
    pause = LoadingPause()
    assert not gc.isenabled()
    dead = _dropped_cycle()
    gc.collect(0)  # an explicit collection still works; the automatic ones are off
    assert dead() is None
    kept = _dropped_cycle()
    pause.end()
    assert not pause.compiled and gc.isenabled()
    assert gc.get_freeze_count() > frozen
    assert kept() is not None  # loading's garbage is frozen, not collected (the docstring's cost)
    pause.end()  # idempotent
    assert gc.isenabled()


def test_compilation_turns_the_collector_back_on_and_its_garbage_is_freed(collector_restored):
    gc.enable()
    pause = LoadingPause()
    cycle = _dropped_cycle()
    assert not gc.isenabled()

    @numba.njit  # a new function: Numba compiles it (a cache miss), firing numba:compile
    def twice(x):
        return 2.0 * x

    assert twice(1.5) == 3.0
    assert pause.compiled and gc.isenabled()
    pause.end()
    assert cycle() is None  # collected before freezing
    assert gc.isenabled()


def test_a_pause_restores_a_collector_that_was_off(collector_restored):
    gc.disable()
    pause = LoadingPause()

    @numba.njit
    def thrice(x):
        return 3.0 * x

    thrice(1.0)
    pause.end()
    assert not gc.isenabled()


def test_flesh_run_in_process_leaves_the_collector_alone(tmp_path):
    """An embedding caller (``main(argv)``) keeps its collector: no pause, no freeze, also
    when the run stops on bad input."""
    from flesh.cli import main

    frozen, enabled = gc.get_freeze_count(), gc.isenabled()
    assert main(["run", "ball", "--frames", "0", "--out", str(tmp_path / "x.rrd")]) == 2
    assert gc.get_freeze_count() == frozen and gc.isenabled() == enabled

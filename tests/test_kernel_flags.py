"""Every compiled function of flesh sets its own Numba flags (reference counting, error model).

A flag a function leaves unset is inherited from the first caller that compiles it, and that
one build (per signature) is cached and shared by every caller: a helper first compiled by a
reference-counting kernel is counted for all of them, whichever compiled first on a fresh
cache (the eighth session's 4x slower field helpers; see ``flesh/layout.py``). Oracle:
Numba's own record of how each build was made (its target context)."""

import importlib
import pkgutil

import numba as nb
import numpy as np
from numba.core.dispatcher import Dispatcher

import flesh
from flesh.field import _cell_index


def _dispatchers():
    for m in pkgutil.iter_modules(flesh.__path__):
        if m.name == "__main__":
            continue
        mod = importlib.import_module(f"flesh.{m.name}")
        for name, obj in vars(mod).items():
            if isinstance(obj, Dispatcher) and obj.__module__ == mod.__name__:
                yield f"{mod.__name__}.{name}", obj


def test_every_compiled_function_sets_its_reference_counting_and_error_model():
    found = dict(_dispatchers())
    assert len(found) > 200  # the package's kernels and helpers were all seen
    unset = {name: [f for f in ("_nrt", "error_model") if f not in d.targetoptions]
             for name, d in found.items()}
    assert {k: v for k, v in unset.items() if v} == {}


def _nrt_of_build(dispatcher, sig):
    return dispatcher.overloads[sig].target_context.enable_nrt


def test_a_helper_compiled_first_by_a_counting_kernel_is_still_built_without_counting():
    @nb.njit  # reference counting on (Numba's default), as a test's or a user's kernel
    def counting_caller(x, n):
        return _cell_index(x, n)

    assert counting_caller(np.float32(2.5), np.int16(4)) == 2  # a signature new to the helper
    assert _nrt_of_build(_cell_index, (nb.float32, nb.int16)) is False

    # the contrast: a helper that leaves the flag unset takes its first caller's
    @nb.njit(forceinline=True, no_cpython_wrapper=True, no_cfunc_wrapper=True,
             error_model="numpy")
    def unset_helper(x):
        return x + 1.0

    @nb.njit
    def caller_of_unset(x):
        return unset_helper(x)

    assert caller_of_unset(1.0) == 2.0
    assert _nrt_of_build(unset_helper, (nb.float64,)) is True

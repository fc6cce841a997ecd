"""The Riccati solver's per-stage loops on several threads.

Most of a Riccati Newton step is work that each stage does on its own blocks: the blocks'
derivatives, the row splits, the reduced stages, the right-hand sides and the recovered steps
(the kernels of :mod:`roloma.solve.riccati_split_kernels` and
:mod:`roloma.solve.riccati_kernels`). Each such
loop is written once, over ``prange`` (numba's parallel range), and compiled twice by
:func:`stage_kernel`: serially, and with its stages split over numba's threads. Every stage is
computed by the same operations either way, so the results are the same bit for bit whatever
the number of threads; only the cost-to-go recursion and its sweeps stay sequential.

:func:`stage_threads` sets the number of threads for the calls inside it (in this thread only).
numba's OpenMP layer cannot be used in a process forked from one that used it (GNU OpenMP
terminates the child), so a forked child of such a process runs the serial loops.
"""

from __future__ import annotations

import os
import threading
import types
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from typing import Any

from numba import njit

from ..cores import available_cores

#: Threads the Riccati solver uses by default: up to this many, by the cores available.
#: Measured on 2 cores (bench instance 0, Problem 3 at 50 Hz, the loops of the row splits and
#: the solve): ~148 -> ~120 ms per Newton step, the same iterates; more threads are not
#: measured here (docs/perf-notes.md, session 2026-12-18).
DEFAULT_MAX_THREADS = 2

_local = threading.local()
_state = {"parallel_used": False, "forked": False}


def _after_fork_in_child() -> None:
    _state["forked"] = _state["parallel_used"]


os.register_at_fork(after_in_child=_after_fork_in_child)


def default_threads() -> int:
    """The threads the Riccati solver uses when none are asked for."""
    return max(1, min(available_cores(), DEFAULT_MAX_THREADS))


def current_threads() -> int:
    """The threads the per-stage loops use in this thread now (1 outside :func:`stage_threads`)."""
    return getattr(_local, "threads", 1)


@contextmanager
def stage_threads(n: int | None) -> Iterator[int]:
    """Run the per-stage loops called inside on ``n`` threads (None: :func:`default_threads`;
    at most numba's thread count; 1 in a forked child of a process that ran them on more).
    Yields the count used."""
    import numba

    n = default_threads() if n is None else int(n)
    n = max(1, min(n, numba.config.NUMBA_NUM_THREADS))
    if _state["forked"]:
        n = 1
    before, before_numba = current_threads(), numba.get_num_threads()
    numba.set_num_threads(n)
    _local.threads = n
    try:
        yield n
    finally:
        numba.set_num_threads(before_numba)
        _local.threads = before


class StageKernel:
    """A per-stage loop compiled twice (serial and parallel), called in the form that
    :func:`current_threads` asks for; ``compile`` and ``signatures`` cover both."""

    def __init__(self, fn: Callable) -> None:
        self.__doc__, self.__name__, self.__wrapped__ = fn.__doc__, fn.__name__, fn
        self.serial = njit(cache=True)(fn)
        twin = types.FunctionType(fn.__code__, fn.__globals__, fn.__name__, fn.__defaults__, fn.__closure__)
        twin.__qualname__ = f"{fn.__qualname__}_parallel"  # its own file in numba's cache
        twin.__doc__ = fn.__doc__
        self.parallel = njit(cache=True, parallel=True)(twin)

    def __call__(self, *args: Any) -> Any:
        if current_threads() > 1:
            _state["parallel_used"] = True
            return self.parallel(*args)
        return self.serial(*args)

    def compile(self, sig: tuple) -> None:
        self.serial.compile(sig)
        self.parallel.compile(sig)

    @property
    def signatures(self) -> list:
        return [*self.serial.signatures, *self.parallel.signatures]


def stage_kernel(fn: Callable) -> StageKernel:
    """Decorator: ``fn``, a loop over stages written with ``prange``, as a :class:`StageKernel`."""
    return StageKernel(fn)

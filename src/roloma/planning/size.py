"""The size guard: a plan's variables, memory and time estimated from its knots before anything
is built, and refused above :attr:`~roloma.planning.PlanOptions.max_knots`.

The transcription's sizes grow linearly with the number of knots M (one block of variables
and constraints per knot). The per-knot figures below were measured on the default robot
(ANYmal B + Kinova, 18 joints, 4 feet) and the wheel task at 25 Hz (101 knots) and 50 Hz (201
knots), IPOPT's defaults: Problem 1 has 77.7 variables per knot (7848 at 25 Hz), Problem 3
114.3 (11548); the process's peak memory was 246 MB (Problem 1, 25 Hz), 310 MB (Problem 1,
50 Hz) and 351 MB (Problem 3 after its Problem 1, 25 Hz); the wall time 6.5 s, 15.1 s and 45 s.
Other robots scale these by their size; the estimate is for a refusal message, not a promise.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass

from ..errors import RolomaError
from ..task import Task

#: Variables per knot of Problem 1 and of Problem 3 (measured, see the module docstring).
VARIABLES_PER_KNOT = {1: 77.7, 3: 114.3}
#: Peak memory per knot [MB] (the slope between 25 and 50 Hz for Problem 1; Problem 3 over its
#: own baseline memory), and the memory of the process before the first knot [MB].
MEMORY_PER_KNOT_MB = {1: 0.64, 3: 1.68}
BASE_MEMORY_MB = 181.0
#: Wall time per knot [s] of a plan (Problem 3 includes its Problem 1), measured on one core;
#: the solver's time grows faster than linearly, so this is a lower estimate.
SECONDS_PER_KNOT = {1: 0.086, 3: 0.45}

#: Default of :attr:`~roloma.planning.PlanOptions.max_knots`: 40 s at 50 Hz, about 2.2 GB for
#: Problem 3 by the estimate above.
DEFAULT_MAX_KNOTS = 2000

#: Below this rate [Hz] a plan is only a sketch: the dynamics and the certificate hold at the
#: knots, and knots this far apart say little about the motion between them (a warning).
COARSE_RATE_HZ = 5.0


class PlanTooLarge(RolomaError):
    """A task has more knots than the plan options allow; the message gives the estimate and
    the option (and command-line flag) that raises the limit."""


class CoarseTaskWarning(UserWarning):
    """A task's knots are so far apart that a plan of it says little between them."""


@dataclass(frozen=True)
class SizeEstimate:
    """Estimated size of planning a task (see the module docstring for the measurements)."""

    knots: int
    problem: int
    variables: int
    memory_MB: float
    time_s: float

    def summary(self) -> str:
        return (f"{self.knots} knots: about {self.variables:,} variables, {self.memory_MB / 1024:.1f} GB of memory "
                f"and at least {self.time_s / 60:.0f} min for Problem {self.problem}")


def estimate_size(task: Task, problem: int = 1) -> SizeEstimate:
    """The estimated variables, peak memory [MB] and wall time [s] of planning ``task`` with
    Problem ``problem`` (1 or 3), from its knots alone (nothing is built)."""
    m = task.n_knots
    return SizeEstimate(knots=m, problem=problem, variables=int(round(m * VARIABLES_PER_KNOT[problem])),
                        memory_MB=BASE_MEMORY_MB + m * MEMORY_PER_KNOT_MB[problem],
                        time_s=m * SECONDS_PER_KNOT[problem])


def check_size(task: Task, problem: int, max_knots: int) -> SizeEstimate:
    """Raise :class:`PlanTooLarge` if ``task`` has more than ``max_knots`` knots; warn
    (:class:`CoarseTaskWarning`) if its rate is below :data:`COARSE_RATE_HZ`. Returns the
    estimate."""
    est = estimate_size(task, problem)
    if est.knots > max_knots:
        raise PlanTooLarge(
            f"task {task.name!r} has {task.duration_s:g} s at {task.rate_hz:g} Hz = {est.summary()} "
            f"(estimated from the wheel at 25 Hz); the limit is {max_knots} knots: lower the rate, or raise "
            f"the limit with --max-knots N (PlanOptions.max_knots)")
    if task.rate_hz < COARSE_RATE_HZ:
        warnings.warn(f"task {task.name!r} at {task.rate_hz:g} Hz has only {est.knots} knots over "
                      f"{task.duration_s:g} s; the dynamics and the certificate hold at the knots only "
                      f"(use >= {COARSE_RATE_HZ:g} Hz)", CoarseTaskWarning, stacklevel=3)
    return est

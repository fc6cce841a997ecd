"""Second attempts for a warm-started Problem 3 whose solve failed (``SolverOptions.fallback``).

The solvers fail on different cells of the convergence matrix (``roloma bench
--convergence``): IPOPT with its defaults runs out of iterations on the smoothed 10 Hz wheel
and hind_foot_lift, IPOPT with the warm-start barrier cap on pick_up without the acceleration
cost, the Riccati interior point on the 10 Hz bucket; no cell failed for all three. So when
the first solve of a warm-started problem (:func:`~roloma.solve.ipopt.warm_started`) stops
without converging (iteration limit, restoration failure, infeasibility) or is refused by
its solver (the Riccati interior point's on free feet), the same problem is
solved again from the same start with the next configuration of :func:`attempt_plan`, within
what is left of the wall-time limit. The first attempt gets :data:`FIRST_SHARE` of the iteration
and wall-time limits and is stopped earlier once it shows a stall
(``SolverOptions.stop_on_stall``, :class:`~roloma.solve.stall.StallWatch`); so does the
Riccati solver's second attempt with a bound on the filter's violation
(:data:`BOUNDED_THETA_MAX_FACT`, after a Riccati first attempt), the others get the
full iteration limit; a later attempt's time-limit stop is not retried (the user's budget is
spent). A cold start (Problem 1) is retried only after the Riccati interior point, by IPOPT
(:func:`cold_attempt_plan`): the Riccati solver's first attempt gets :data:`FIRST_SHARE` of the
limits (no stall watch; Problem 1 takes 11-81 iterations on the convergence matrix), and
IPOPT, the reference, what is left. After IPOPT nothing is retried: Problem 1 fails when the
task is infeasible, which another solver does not change.

The returned :class:`~roloma.solve.Solution` is the first converged attempt's (its
``iterations`` and ``solve_time_s`` the sums over all attempts), or the first attempt's failure
if none converged; ``stats["attempts"]`` lists every attempt (solver, status, iterations,
seconds).
"""

from __future__ import annotations

import math
import sys
import time
from collections.abc import Callable
from dataclasses import replace
from typing import Any

from ..nlp.problem import Problem
from .ipopt import warm_started
from .options import SolverOptions
from .result import Solution, SolveStatus
from .stall import STALLED

#: Statuses after which another configuration is tried (``NOT_RUN``: the solver refused the
#: problem, as the Riccati interior point refuses rows that couple non-neighbouring stages).
RETRY = (SolveStatus.MAX_ITERATIONS, SolveStatus.FAILED, SolveStatus.INFEASIBLE, SolveStatus.NOT_RUN)
#: A second attempt needs at least this much of the wall-time limit left [s].
MIN_ATTEMPT_S = 5.0
#: The first attempt's share of the iteration and wall-time limits when a fallback can follow
#: [-]. A stalled first attempt would otherwise spend the whole budget: the 10 Hz wheel with
#: smoothness 0.01 under IPOPT's defaults took 292 iterations to the 600 s limit on the loaded
#: 2-core machine, leaving nothing for the barrier cap that converges it in 35 iterations. On
#: the convergence matrix IPOPT's defaults converged within 250 iterations wherever the cap did
#: not converge faster (10 Hz: at most 221 iterations, except reach with smoothness 0.01: 401,
#: which the cap solves in 51).
FIRST_SHARE = 0.5


#: The Riccati solver's second attempt after its first failed: the filter's bound on a trial
#: point's violation, as a multiple of ``max(1, theta_0)`` (IPOPT's 1e4 on the first attempt;
#: :attr:`SolverOptions.theta_max_fact`). A first attempt fails where the filter accepted
#: steps that raised the violation 20-fold while the objective fell and the iterate never came
#: back (pick_up at 25 Hz from the Riccati solver's Problem 1: 0.48 -> 10.4 -> 32.3, then
#: restoration); the bound 10 converged that cell in 70 iterations, but as the first attempt it
#: cost 29 % more iterations over the matrix from IPOPT's Problem 1 (docs/perf-notes.md,
#: session 2026-12-18 c), so it is the second [-].
BOUNDED_THETA_MAX_FACT = 10.0


def label(options: SolverOptions) -> str:
    """A configuration's name in ``stats["attempts"]``: ``ipopt``, ``ipopt+cap``, ``riccati``,
    ``riccati+bound`` (a bound on the filter's violation: :attr:`SolverOptions.theta_max_fact`)."""
    if options.solver == "ipopt" and options.warm_start_barrier:
        return "ipopt+cap"
    if options.solver == "riccati" and options.theta_max_fact is not None:
        return "riccati+bound"
    return options.solver


def attempt_plan(options: SolverOptions) -> list[SolverOptions]:
    """The configurations tried after ``options`` failed: after a Riccati first attempt, the
    Riccati solver again with the filter's violation bound :data:`BOUNDED_THETA_MAX_FACT`
    (watched for a stall and on the first attempt's share of the iterations, as more attempts
    follow); then of IPOPT with the warm-start barrier cap, the Riccati interior point and
    IPOPT with its defaults, in that order, those that did not run first. IPOPT's defaults come
    last after another first attempt: on the convergence matrix the cap converged the cells
    where the Riccati solver stalled on linearly dependent rows (the bucket, where IPOPT's
    defaults stall too), and IPOPT's defaults the one where the Riccati solver and the cap both
    stalled (pick_up at 10 Hz without the acceleration cost, session 2026-12-17)."""
    configurations = [replace(options, solver="ipopt", warm_start_barrier=True), replace(options, solver="riccati"),
                      replace(options, solver="ipopt", warm_start_barrier=False)]
    if label(options) == "riccati":
        configurations.insert(0, replace(options, theta_max_fact=BOUNDED_THETA_MAX_FACT, stop_on_stall=True,
                                         max_iter=_first_share(options.max_iter)))
    return [c for c in configurations if label(c) != label(options)]


def cold_attempt_plan(options: SolverOptions) -> list[SolverOptions]:
    """The configurations tried after a cold start's ``options`` failed: IPOPT with its defaults
    after the Riccati interior point, else none."""
    return [replace(options, solver="ipopt", warm_start_barrier=False)] if label(options) == "riccati" else []


def _first_share(max_iter: int) -> int:
    return max(1, math.ceil(FIRST_SHARE * max_iter))


def _summary(options: SolverOptions, sol: Solution) -> dict[str, Any]:
    return {"solver": label(options), "status": sol.status.value, "solver_status": sol.solver_status,
            "iterations": sol.iterations, "solve_time_s": sol.solve_time_s}


def solve_with_fallback(problem: Problem, options: SolverOptions,
                        solve_once: Callable[[Problem, SolverOptions], Solution]) -> Solution:
    """``solve_once(problem, options)`` (with :data:`FIRST_SHARE` of its limits, and the stall
    watch on a warm start, when a fallback can follow), then the :func:`attempt_plan`
    configurations (a warm start) or :func:`cold_attempt_plan`'s (a cold start) while the last
    attempt failed with a :data:`RETRY` status (or the first one on its
    share of the time) and at least :data:`MIN_ATTEMPT_S` of ``options.max_wall_time_s`` is
    left."""
    t0 = time.perf_counter()
    warm = warm_started(problem)
    plan_after = attempt_plan(options) if warm else cold_attempt_plan(options)
    if not options.fallback or not plan_after:
        return solve_once(problem, options)
    first = solve_once(problem, replace(options, max_iter=_first_share(options.max_iter),
                                        max_wall_time_s=FIRST_SHARE * options.max_wall_time_s,
                                        stop_on_stall=warm or options.stop_on_stall))
    if first.success:
        return first
    attempts = [_summary(options, first)]
    last, last_options = first, options
    for alt in plan_after:
        left = options.max_wall_time_s - (time.perf_counter() - t0)
        # the first attempt's time limit was its share only
        retry = RETRY + ((SolveStatus.TIME_LIMIT,) if last is first else ())
        if last.status not in retry or left < MIN_ATTEMPT_S:
            break
        if last.status is SolveStatus.NOT_RUN and alt.solver == last_options.solver:
            continue  # refused by this solver: refused again under other settings
        if options.progress:
            why = last.reason.split(": ", 1)[-1] if last.solver_status == STALLED else last.solver_status
            print(f"{problem.name}: {label(last_options)} did not converge ({why}); "
                  f"trying {label(alt)}", file=sys.stderr, flush=True)
        last, last_options = solve_once(problem, replace(alt, max_wall_time_s=left)), alt
        attempts.append(_summary(alt, last))
        if last.success:
            return replace(last, **_totals(attempts), stats={**last.stats, "attempts": attempts})
    tried = "; ".join(f"{a['solver']}: {a['solver_status']}" for a in attempts[1:])
    # a failure is the first attempt's (its reason names the first rule that stopped it), with
    # the iterations and time of every attempt, as a success reports them
    return replace(first, reason=f"{first.reason or first.solver_status}; also tried {tried}" if tried else first.reason,
                   **_totals(attempts), stats={**first.stats, "attempts": attempts})


def _totals(attempts: list[dict]) -> dict[str, int | float]:
    """The iterations and solve seconds summed over ``attempts`` (:func:`_summary`'s)."""
    return {"iterations": sum(a["iterations"] for a in attempts),
            "solve_time_s": sum(a["solve_time_s"] for a in attempts)}

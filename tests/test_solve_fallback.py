"""Second attempts for a warm-started Problem 3 that did not converge, and for a Problem 1 the
Riccati interior point did not converge (roloma.solve.fallback):
the order and the stopping rules on stub solves, and one real plan whose IPOPT attempts are cut
short, so the Riccati interior point's plan is the one returned, certified and rechecked."""

from __future__ import annotations

from dataclasses import replace
from types import SimpleNamespace

import numpy as np
import pytest

from roloma.solve import Solution, SolveStatus, SolverOptions
from roloma.solve.fallback import BOUNDED_THETA_MAX_FACT, label, solve_with_fallback


def _solution(status: SolveStatus, iterations: int = 10, seconds: float = 1.0) -> Solution:
    return Solution(status=status, solver_status=status.value, iterations=iterations, solve_time_s=seconds,
                    build_time_s=0.0, x=np.zeros(2), objective=0.0, violations={"dynamics": 1e-3})


class _Script:
    """A stub solver: the statuses to return in turn, and the options it was called with."""

    def __init__(self, *statuses: SolveStatus) -> None:
        self.statuses, self.calls = list(statuses), []

    def __call__(self, problem, options: SolverOptions) -> Solution:  # noqa: ANN001
        self.calls.append(options)
        return _solution(self.statuses[len(self.calls) - 1], iterations=10 * len(self.calls))


WARM = SimpleNamespace(name="problem3", suf_frame="hand")
COLD = SimpleNamespace(name="problem1", suf_frame=None)


def test_ipopt_then_the_cap_then_riccati_until_one_converges() -> None:
    run = _Script(SolveStatus.MAX_ITERATIONS, SolveStatus.FAILED, SolveStatus.SOLVED)
    sol = solve_with_fallback(WARM, SolverOptions(solver="ipopt", max_wall_time_s=100.0), run)
    assert sol.success
    assert [(o.solver, o.warm_start_barrier) for o in run.calls] == [("ipopt", False), ("ipopt", True),
                                                                        ("riccati", False)]
    assert [a["solver"] for a in sol.stats["attempts"]] == ["ipopt", "ipopt+cap", "riccati"]
    assert sol.iterations == 10 + 20 + 30 and sol.solve_time_s == pytest.approx(3.0)
    assert all(o.max_wall_time_s <= 100.0 for o in run.calls[1:])  # the time left, not a new budget
    # the first attempt has a share of the limits, so a stall leaves time for the others
    assert run.calls[0].max_iter == 250 and run.calls[0].max_wall_time_s == pytest.approx(50.0)
    assert run.calls[1].max_iter == 500
    # only the first attempt is watched for a stall (the others run to their limits)
    assert [o.stop_on_stall for o in run.calls] == [True, False, False]


def test_the_first_attempts_time_limit_is_retried_a_later_ones_is_not() -> None:
    run = _Script(SolveStatus.TIME_LIMIT, SolveStatus.TIME_LIMIT, SolveStatus.SOLVED)
    sol = solve_with_fallback(WARM, SolverOptions(solver="ipopt"), run)
    assert len(run.calls) == 2 and sol.status is SolveStatus.TIME_LIMIT


def test_when_nothing_converges_the_first_failure_is_returned_with_the_others_named() -> None:
    """The first attempt's status and reason (the first rule that stopped it), the others named,
    and the iterations and seconds summed over all of them."""
    run = _Script(SolveStatus.MAX_ITERATIONS, SolveStatus.MAX_ITERATIONS, SolveStatus.FAILED)
    sol = solve_with_fallback(WARM, SolverOptions(solver="ipopt"), run)
    assert sol.status is SolveStatus.MAX_ITERATIONS and not sol.success
    assert "ipopt+cap" in sol.reason and "riccati" in sol.reason
    assert len(sol.stats["attempts"]) == 3 and sol.violations == {"dynamics": 1e-3}
    # the iterations and time of every attempt, as a success reports them (the matrix's failed
    # cell showed its first attempt's 150 of 1,293 iterations)
    assert sol.iterations == 10 + 20 + 30 and sol.solve_time_s == pytest.approx(3.0)


def test_a_problem_the_first_solver_refuses_goes_to_the_next() -> None:
    """The Riccati solver refuses a problem that is not stage-wise: with the fallback on, IPOPT
    with the cap solves the problem instead of the refusal being the answer."""
    run = _Script(SolveStatus.NOT_RUN, SolveStatus.SOLVED)
    sol = solve_with_fallback(WARM, SolverOptions(solver="riccati"), run)
    assert sol.success and [(o.solver, o.warm_start_barrier) for o in run.calls] == [("riccati", False),
                                                                                       ("ipopt", True)]
    assert [a["status"] for a in sol.stats["attempts"]] == ["not_run", "solved"]


@pytest.mark.parametrize("problem, options, first", [
    (WARM, SolverOptions(fallback=False), SolveStatus.MAX_ITERATIONS),  # switched off
    (COLD, SolverOptions(solver="ipopt"), SolveStatus.MAX_ITERATIONS),  # Problem 1 after IPOPT: infeasible stays
    (WARM, SolverOptions(), SolveStatus.SOLVED),
])
def test_no_second_attempt(problem, options, first) -> None:  # noqa: ANN001
    run = _Script(first, SolveStatus.SOLVED)
    sol = solve_with_fallback(problem, options, run)
    assert len(run.calls) == 1 and sol.status is first
    shared = problem is WARM and options.fallback  # a fallback could follow: the first attempt's share
    assert run.calls[0].max_iter == (options.max_iter // 2 if shared else options.max_iter)


@pytest.mark.parametrize("first", [SolveStatus.MAX_ITERATIONS, SolveStatus.FAILED, SolveStatus.NOT_RUN])
def test_a_cold_start_the_riccati_solver_did_not_converge_goes_to_ipopt(first) -> None:  # noqa: ANN001
    """Problem 1 after the Riccati interior point: IPOPT with its defaults, on the iterations and
    the time the first attempt left (the first had half of them, and no stall watch)."""
    run = _Script(first, SolveStatus.SOLVED)
    sol = solve_with_fallback(COLD, SolverOptions(solver="riccati", max_wall_time_s=100.0), run)
    assert sol.success and [(o.solver, o.warm_start_barrier) for o in run.calls] == [("riccati", False),
                                                                                       ("ipopt", False)]
    assert [a["solver"] for a in sol.stats["attempts"]] == ["riccati", "ipopt"]
    assert run.calls[0].max_iter == 250 and run.calls[0].max_wall_time_s == pytest.approx(50.0)
    assert run.calls[1].max_iter == 500 and run.calls[1].max_wall_time_s <= 100.0
    assert [o.stop_on_stall for o in run.calls] == [False, False]


def test_a_cold_start_that_fails_under_ipopt_too_reports_the_first_failure() -> None:
    run = _Script(SolveStatus.INFEASIBLE, SolveStatus.INFEASIBLE)
    sol = solve_with_fallback(COLD, SolverOptions(solver="riccati"), run)
    assert not sol.success and sol.status is SolveStatus.INFEASIBLE and len(run.calls) == 2
    assert "also tried ipopt" in sol.reason


def test_a_failed_riccati_attempt_is_retried_with_the_violation_bound_then_ipopt_with_the_cap() -> None:
    """A Riccati first attempt that fails is tried again with the filter's violation bound
    (watched for a stall, on the first attempt's share of the iterations), then IPOPT with the
    cap runs with the user's settings (no bound: it is the Riccati solver's only)."""
    run = _Script(SolveStatus.FAILED, SolveStatus.FAILED, SolveStatus.SOLVED)
    sol = solve_with_fallback(WARM, SolverOptions(solver="riccati", max_wall_time_s=100.0), run)
    assert sol.success and [label(o) for o in run.calls] == ["riccati", "riccati+bound", "ipopt+cap"]
    assert [a["solver"] for a in sol.stats["attempts"]] == ["riccati", "riccati+bound", "ipopt+cap"]
    first, bound, cap = run.calls
    assert first.theta_max_fact is None and bound.theta_max_fact == BOUNDED_THETA_MAX_FACT
    assert cap.theta_max_fact is None and not cap.stop_on_stall and cap.max_iter == 500
    assert bound.stop_on_stall and bound.max_iter == 250 and bound.max_wall_time_s <= 100.0


def test_the_bounded_riccati_attempt_converges_and_ends_the_plan() -> None:
    run = _Script(SolveStatus.MAX_ITERATIONS, SolveStatus.SOLVED)
    sol = solve_with_fallback(WARM, SolverOptions(solver="riccati"), run)
    assert sol.success and [label(o) for o in run.calls] == ["riccati", "riccati+bound"]
    assert sol.iterations == 10 + 20


@pytest.mark.parametrize("first, then", [
    (SolverOptions(solver="riccati"), ["riccati+bound", "ipopt+cap", "ipopt"]),
    (SolverOptions(solver="fatrop"), ["ipopt+cap", "riccati", "ipopt"]),
    (SolverOptions(solver="ipopt", warm_start_barrier=True), ["riccati", "ipopt"]),
    (SolverOptions(solver="ipopt"), ["ipopt+cap", "riccati"]),
])
def test_every_configuration_is_tried_once_until_one_converges(first, then) -> None:  # noqa: ANN001
    """After a Riccati (or fatrop) first attempt and the cap both stall, IPOPT's defaults still
    run (pick_up at 10 Hz converged only with them); no configuration runs twice, and the
    violation bound is the Riccati solver's retry of its own first attempt only."""
    run = _Script(*([SolveStatus.FAILED] * (1 + len(then))))
    sol = solve_with_fallback(WARM, replace(first, max_wall_time_s=100.0), run)
    assert [label(o) for o in run.calls[1:]] == then
    assert not sol.success and len(sol.stats["attempts"]) == 1 + len(then)


def test_a_real_plan_from_the_fallback_is_certified(robot, sym, monkeypatch) -> None:
    """Problem 3 (1 s of the wheel, 10 Hz, smoothness 0.01) with IPOPT first and both IPOPT
    attempts cut to 3 iterations: the Riccati interior point's plan is returned, certified, its
    rho equal to the per-knot SOCPs (the finishing step's check), its objective within 1 % of
    IPOPT's own."""
    import roloma.solve as solve_module
    from roloma.planning import PlanOptions, plan
    from roloma.task import preset_task

    task = preset_task("wheel", duration_s=1.0, sweep_deg=30.0, rate_hz=10.0)
    base = plan(task, robot, PlanOptions(), sym=sym)
    ipopt_first = PlanOptions(problem=3, smoothness=0.01, solver=SolverOptions(solver="ipopt"))
    ref = plan(task, robot, ipopt_first, sym=sym, baseline=base)
    real = solve_module._solve_once

    def short_ipopt(problem, options, compile_fn):  # noqa: ANN001, ANN202
        return real(problem, replace(options, max_iter=3) if options.solver == "ipopt" else options, compile_fn)

    monkeypatch.setattr(solve_module, "_solve_once", short_ipopt)
    ours = plan(task, robot, ipopt_first, sym=sym, baseline=base)
    assert ref.success and ours.success and ours.certificate.passed
    assert [a["solver"] for a in ours.solution.stats["attempts"]] == ["ipopt", "ipopt+cap", "riccati"]
    assert ours.solution.stats["solver"] == "riccati"
    record = ours.as_summary()["solver"]  # plan --json and the trajectory file say so too
    assert record["name"] == "riccati" and [a["solver"] for a in record["attempts"]] == ["ipopt", "ipopt+cap",
                                                                                         "riccati"]
    assert ours.trajectory.solver["name"] == "riccati"
    assert ours.solution.objective == pytest.approx(ref.solution.objective, rel=1e-2)

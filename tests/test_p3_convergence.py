"""Problem 3 converges from its warm start on a formerly failing cell of the convergence
matrix: the 10 Hz wheel with the acceleration cost 0.01 ran out of iterations (500) with
IPOPT's adaptive mu rising to O(1-10), far above the objective's pull (0.02 per knot); with
the barrier capped for warm-started problems (``SolverOptions.warm_start_barrier``,
:data:`roloma.solve.ipopt.WARM_START_IPOPT`) it converges in ~35 iterations. Checked outside the optimizer: the certificate (Pinocchio) and the
SUF recomputed by the exact per-knot SOCPs."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from roloma.planning import PlanOptions, plan
from roloma.solve import SolverOptions
from roloma.solve.fallback import FIRST_SHARE
from roloma.solve.ipopt import WARM_START_IPOPT, ipopt_options
from roloma.suf import analyze_trajectory
from roloma.task import preset_task

#: The formerly failing cell: rate [Hz] and acceleration-cost weight.
RATE_HZ, SMOOTHNESS = 10.0, 0.01
#: Iteration limit of the test: the cell took 35 iterations after the fix, 500+ before.
MAX_ITER = 150


@pytest.fixture(scope="module")
def plans(robot, sym):  # noqa: ANN001, ANN201
    task = preset_task("wheel", rate_hz=RATE_HZ)
    solver = SolverOptions(max_iter=MAX_ITER, warm_start_barrier=True)
    options = PlanOptions(problem=3, smoothness=SMOOTHNESS, solver=solver)
    baseline = plan(replace(task, objective="baseline"), robot, options.baseline(), sym=sym)
    robust = plan(task, robot, options, sym=sym, baseline=baseline)
    return baseline, robust


def test_warm_start_settings_apply_to_problem3_only(plans) -> None:
    baseline, robust = plans
    on = SolverOptions(warm_start_barrier=True)
    p3 = ipopt_options(robust.problem, on)
    for key, value in WARM_START_IPOPT.items():
        assert p3[key] == value
    p1 = ipopt_options(baseline.problem, on)
    assert "mu_max" not in p1 and "mu_init" not in p1
    assert "mu_max" not in ipopt_options(robust.problem, SolverOptions())  # off by default
    # an option the caller sets wins
    assert ipopt_options(robust.problem, replace(on, mu_init=1e-2))["mu_init"] == 1e-2
    assert ipopt_options(robust.problem, replace(on, extra={"mu_max": 1.0}))["mu_max"] == 1.0
    assert "mu_max" not in ipopt_options(robust.problem, replace(on, mu_strategy="monotone"))


def test_formerly_failing_cell_converges_and_is_certified(plans, robot) -> None:
    baseline, robust = plans
    assert baseline.success, baseline.failure_reason()
    assert robust.success, robust.failure_reason()
    assert robust.solution.iterations < MAX_ITER
    cert = robust.certificate
    assert cert.passed, cert.format()
    for group in ("dynamics/base", "dynamics/joints", "contact", "friction", "limits/torque"):
        assert cert.violations[group] <= 1e-6
    # the SUF recomputed by the exact SOCPs: the robust plan raises it above the baseline's
    rho_b = analyze_trajectory(robot, baseline.trajectory).frames[robot.hand].rho
    rho_p = analyze_trajectory(robot, robust.trajectory).frames[robot.hand].rho
    assert rho_p.min() > rho_b.min() + 5.0, (rho_b.min(), rho_p.min())
    assert rho_p.mean() > 1.15 * rho_b.mean(), (rho_b.mean(), rho_p.mean())
    # and the optimizer's own rho agrees with it (smoothed cones: conservative)
    rho_opt = robust.trajectory.extras[f"suf/{robot.hand}/rho_optimizer"]
    assert np.allclose(rho_opt, rho_p, rtol=1e-3, atol=0.05)
    assert np.all(rho_opt <= rho_p + 1e-6)


def test_with_ipopt_first_the_stalled_first_attempt_is_cut_short(plans, robot, sym, capsys) -> None:
    """The same cell with IPOPT's defaults first (the fallback on): the first attempt stalls
    (its multipliers blow up) and the stall watch stops it there, before its 250-iteration
    share; the cap then converges to the cap-only plan's optimum, certified. Where IPOPT's
    multipliers blow up depends on the start's rounding: by iteration ~10 from the guess of
    session 2026-12-18 e, at 143 once the IK stopped on small steps (the start 1e-13 apart)."""
    baseline, capped = plans
    task = preset_task("wheel", rate_hz=RATE_HZ)
    options = PlanOptions(problem=3, smoothness=SMOOTHNESS, solver=SolverOptions(solver="ipopt", progress=True))
    result = plan(task, robot, options, sym=sym, baseline=baseline)
    assert result.success, result.failure_reason()
    # the progress line says which rule stopped it
    assert "ipopt did not converge (stalled: the largest row multiplier is" in capsys.readouterr().err
    first, second = result.solution.stats["attempts"]
    assert (first["solver"], first["solver_status"]) == ("ipopt", "Stalled")
    assert first["iterations"] < math.ceil(FIRST_SHARE * options.solver.max_iter), first
    assert second["solver"] == "ipopt+cap" and second["status"] == "solved"
    assert result.certificate.passed, result.certificate.format()
    assert result.solution.objective == pytest.approx(capped.solution.objective, rel=1e-6)


def test_with_auto_the_riccati_solver_converges_at_the_first_attempt(plans, robot, sym) -> None:
    """The same cell with ``--solver auto`` (the Riccati interior point for Problem 3): it
    converges at the first attempt (49 iterations on the matrix, against IPOPT's stall and the
    cap's 35), certified, its rho the per-knot SOCPs' (recomputed here), its objective within
    1 % of the cap-only plan's."""
    baseline, capped = plans
    task = preset_task("wheel", rate_hz=RATE_HZ)
    options = PlanOptions(problem=3, smoothness=SMOOTHNESS, solver=SolverOptions(solver="auto"))
    result = plan(task, robot, options, sym=sym, baseline=baseline)
    assert result.success, result.failure_reason()
    assert result.solution.stats["solver"] == "riccati" and "attempts" not in result.solution.stats
    assert result.solution.iterations < MAX_ITER
    assert result.certificate.passed, result.certificate.format()
    assert result.solution.objective == pytest.approx(capped.solution.objective, rel=1e-2)
    rho_p = analyze_trajectory(robot, result.trajectory).frames[robot.hand].rho
    rho_opt = result.trajectory.extras[f"suf/{robot.hand}/rho_optimizer"]
    assert np.allclose(rho_opt, rho_p, rtol=1e-3, atol=0.05)
    assert np.all(rho_opt <= rho_p + 1e-6)


def test_the_matrix_plans_problem1_with_the_baseline_solver(monkeypatch, plan_stand_in) -> None:
    """``roloma bench --convergence --baseline-solver NAME``: every cell's Problem 1 with that
    solver and Problem 3 with ``--solver`` (a stand-in planner records the options; no solve);
    without the option Problem 1 is IPOPT's; the table and the JSON say which."""
    import roloma.planning
    import roloma.robot
    import roloma.symbolic
    from roloma.__main__ import build_parser
    from roloma.benchmarks.convergence import BASELINE_SOLVER, format_convergence
    from roloma.commands.bench import _run_convergence

    seen: list[tuple[int, str]] = []

    def stand_in(task, robot, options, sym=None, baseline=None):  # noqa: ANN001, ANN202
        seen.append((options.problem, options.solver.solver))
        return plan_stand_in(options.solver.solver, suf={"min_N": 1.0, "mean_N": 2.0})

    monkeypatch.setattr(roloma.planning, "plan", stand_in)
    monkeypatch.setattr(roloma.robot, "load_robot", lambda name: None)
    monkeypatch.setattr(roloma.symbolic, "SymbolicDynamics", lambda robot: None)
    words = ["bench", "--convergence", "--tasks", "wheel", "--matrix-rates", "10", "--smoothness", "0", "--no-extra"]
    assert BASELINE_SOLVER == "ipopt"
    for extra, p1 in (([], "ipopt"), (["--baseline-solver", "riccati"], "riccati"),
                      (["--baseline-solver", "riccati", "--solver", "ipopt"], "riccati")):
        seen.clear()
        args = build_parser().parse_args(words + extra)
        res = _run_convergence(args)
        assert seen == [(1, p1), (3, args.solver)]
        assert res["solver"]["baseline"] == p1
        assert f"from Problem 1 with {p1}" in format_convergence(res)

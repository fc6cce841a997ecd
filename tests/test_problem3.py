"""NLP Problem 3: structure in the form of Table II, and a robust plan that beats the baseline
while staying feasible for Problem 1's constraints (both checked outside the optimizer)."""

from __future__ import annotations

import numpy as np
import pytest

from roloma.planner import plan
from roloma.presets import preset_task
from roloma.suf import analyze_trajectory
from roloma.symbolic import SymbolicDynamics



@pytest.fixture(scope="module")
def plans(robot):
    sym = SymbolicDynamics(robot)
    task = preset_task("wheel", duration_s=1.0, sweep_deg=90.0, rate_hz=10)
    baseline = plan(task, robot, problem=1, sym=sym)
    robust = plan(task, robot, problem=3, sym=sym, baseline=baseline)
    return baseline, robust


def test_problem3_sizes_per_interval(plans, robot) -> None:
    baseline, robust = plans
    s1, s3 = baseline.solution.sizes, robust.solution.sizes
    N = robust.problem.layout.n_stages
    nf = len(robot.feet)
    assert s3.variables - s1.variables == N * (1 + 9 * nf)  # rho and the 12 x 3 gains: 37 per interval
    assert s3.nonlinear_equalities - s1.nonlinear_equalities == 18 * N  # base rows of the gains
    assert s3.nonlinear_inequalities - s1.nonlinear_inequalities == (5 * nf + 2 * robot.n_joints) * N  # 56 cones
    assert s3.linear_inequalities == s1.linear_inequalities


def test_robust_plan_beats_the_baseline_and_stays_feasible(plans, robot) -> None:
    baseline, robust = plans
    assert baseline.success, baseline.failure_reason()
    assert robust.success, robust.failure_reason()
    # Problem 1's certificate (Pinocchio re-check of every system constraint) on the robust plan
    cert = robust.certificate
    assert cert.passed, cert.format()
    for group in ("dynamics/base", "dynamics/joints", "contact", "friction", "hand/position", "limits/torque"):
        assert cert.violations[group] <= 1e-6
    # the SUF of both, recomputed independently by the exact per-knot SOCPs
    rho_b = analyze_trajectory(robot, baseline.trajectory).frames[robot.hand].rho
    rho_p = analyze_trajectory(robot, robust.trajectory).frames[robot.hand].rho
    assert np.all(rho_p >= rho_b - 1e-6), (rho_b, rho_p)
    assert rho_p.mean() > 1.05 * rho_b.mean()
    # the optimizer's own rho agrees with the SOCP's (it cannot be trusted on its own)
    rho_opt = robust.trajectory.extras[f"suf/{robot.hand}/rho_optimizer"]
    assert np.allclose(rho_opt, rho_p, rtol=1e-3, atol=0.05)
    assert np.all(rho_opt <= rho_p + 1e-6)  # smoothed cones are conservative


def test_floor_objective_lifts_every_knot_above_the_baseline(robot) -> None:
    """With the paper's sum objective a lifted foot's knots can be traded for the others;
    the ``min`` objective maximizes the smallest SUF, so no knot falls below the baseline."""
    sym = SymbolicDynamics(robot)
    task = preset_task("hind_foot_lift", duration_s=1.2, lift_start_s=0.4, lift_end_s=0.8, rate_hz=10)
    baseline = plan(task, robot, problem=1, sym=sym)
    robust = plan(task, robot, problem=3, sym=sym, baseline=baseline, suf_objective="min")
    assert robust.success, robust.failure_reason()
    rho_b = analyze_trajectory(robot, baseline.trajectory).frames[robot.hand].rho
    rho_p = analyze_trajectory(robot, robust.trajectory).frames[robot.hand].rho
    assert rho_p.min() > rho_b.min() + 1.0
    assert np.all(rho_p >= rho_b - 1e-6)

"""NLP Problem 3: structure in the form of Table II, and a robust plan that beats the baseline
while staying feasible for Problem 1's constraints (both checked outside the optimizer)."""

from __future__ import annotations

import numpy as np
import pytest

from roloma.planning import PlanOptions, plan
from roloma.task import preset_task
from roloma.suf import analyze_trajectory
from roloma.symbolic import SymbolicDynamics



@pytest.fixture(scope="module")
def plans(robot):
    sym = SymbolicDynamics(robot)
    task = preset_task("wheel", duration_s=1.0, sweep_deg=90.0, rate_hz=10)
    baseline = plan(task, robot, PlanOptions(problem=1), sym=sym)
    robust = plan(task, robot, PlanOptions(problem=3), sym=sym, baseline=baseline)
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
    the ``min`` objective maximizes the smallest SUF: the dip while the foot is in the air is
    lifted above the baseline there, and no knot falls below the baseline's minimum by far.
    (Not every knot is above the baseline: at touchdown the baseline peaks, 51.5 N at 10 Hz,
    and the floor objective with its acceleration cost does not chase that peak: 48.8 N.)"""
    sym = SymbolicDynamics(robot)
    task = preset_task("hind_foot_lift", duration_s=1.2, lift_start_s=0.4, lift_end_s=0.8, rate_hz=10)
    baseline = plan(task, robot, PlanOptions(problem=1), sym=sym)
    robust = plan(task, robot, PlanOptions(problem=3, suf_objective="min"), sym=sym, baseline=baseline)
    assert robust.success, robust.failure_reason()
    rho_b = analyze_trajectory(robot, baseline.trajectory).frames[robot.hand].rho
    rho_p = analyze_trajectory(robot, robust.trajectory).frames[robot.hand].rho
    assert rho_p.min() > rho_b.min() + 10.0
    swing = ~baseline.trajectory.contact_schedule[:-1].all(axis=1)
    assert swing.any()
    assert np.all(rho_p[swing] > rho_b[swing] + 5.0), (rho_b, rho_p)
    assert rho_p.mean() > rho_b.mean()


def test_smoothness_cost_value_and_gradient(robot, sym) -> None:
    """The acceleration cost of Problem 3 against its formula in NumPy and central differences."""
    from roloma.nlp import blocks
    from roloma.nlp.problem1 import build_problem1

    task = preset_task("wheel", duration_s=0.5, sweep_deg=20.0, rate_hz=10, objective="feasibility")
    p = build_problem1(task, robot, sym=sym)
    weight = 0.3
    blocks.add_smoothness_cost(p, p.scenario, weight)
    asm = p.assembled()
    rng = np.random.default_rng(3)
    x = p.x0 + 1e-2 * rng.normal(size=p.x0.size)
    v = np.array([x[p.layout.indices("v", k)] for k in range(p.layout.n_stages + 1)])
    scale = np.full(robot.nv, blocks.ACCELERATION_SCALE[2])
    scale[:3], scale[3:6] = blocks.ACCELERATION_SCALE[0], blocks.ACCELERATION_SCALE[1]
    expected = weight * np.sum((np.diff(v, axis=0) / task.dt_s / scale) ** 2)
    f, grad = asm.grad_f(x, [])
    assert float(f) == pytest.approx(expected, rel=1e-12)
    grad = np.array(grad).ravel()
    eps = 1e-6
    for j in rng.choice(p.layout.indices("v", 2), size=4, replace=False):
        e = np.zeros_like(x)
        e[j] = eps
        fp, _ = asm.grad_f(x + e, [])
        fm, _ = asm.grad_f(x - e, [])
        assert grad[j] == pytest.approx((float(fp) - float(fm)) / (2 * eps), rel=1e-6, abs=1e-6)


def test_sizes_without_an_assembly_count_the_assembled_patterns(plans) -> None:
    """The Jacobian and Hessian counts of Table II from the blocks' own patterns (what the
    Riccati solver reports, which never assembles the global functions) against CasADi's
    sparsity of the assembled functions, Problems 1 and 3."""
    from roloma.nlp.assembly import pattern_nonzeros

    for result in plans:
        p = result.problem
        asm = p.assembled()
        assert pattern_nonzeros(p.layout.size, p.blocks, p.costs) == (asm.jac_sparsity.nnz(), asm.hess_sparsity.nnz())

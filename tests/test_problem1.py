"""NLP Problem 1: structure, derivatives, solutions certified by Pinocchio, failures reported."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from roloma.certificate import certify
from roloma.nlp.problem1 import build_problem1
from roloma.planning import PlanOptions, plan
from roloma.planning.result import certify_solution
from roloma.solve import SolverOptions
from roloma.task import preset_task

RATE_HZ = 10.0  # keeps the suite fast; 50 Hz and 100 Hz run in the benchmark




@pytest.fixture(scope="module")
def small_problem(robot, sym):
    task = preset_task("hind_foot_lift", duration_s=1.0, lift_start_s=0.3, lift_end_s=0.7, rate_hz=10)
    return build_problem1(task, robot, sym=sym)


def test_sizes_follow_the_layout(small_problem, robot) -> None:
    p = small_problem
    N = p.layout.n_stages
    nf = len(robot.feet)
    assert p.layout.size == N * (robot.nq + robot.nv + robot.n_joints + 3 * nf) + robot.nq + robot.nv
    sizes = p.sizes()
    # integration + full inverse dynamics per interval, stance feet per knot, hand per knot
    stance_knots = int(p.scenario.schedule.sum())
    expected_eq = N * (robot.nq + robot.nv) + 3 * stance_knots + 3 * (N + 1)
    assert sizes.nonlinear_equalities == expected_eq
    stance_intervals = int(p.scenario.interval_stance.sum())
    assert sizes.linear_inequalities == 5 * stance_intervals
    names = {name for b in p.blocks for name, _ in b.named_rows()}
    assert {"integration", "dynamics/base", "dynamics/joints", "contact/LF_FOOT", "friction/RH_FOOT", "hand/position"} <= names


def _lagrangian_parts(p, x, lam_g, lam_f=1.0):
    asm = p.assembled()
    g, J = asm.jac_g(x, [])
    f, grad = asm.grad_f(x, [])
    H = asm.hess_lag(x, [], lam_f, lam_g)
    return np.array(g).ravel(), np.array(J.full()), np.array(grad).ravel(), np.array(H.full())


def test_assembled_derivatives_match_finite_differences(small_problem) -> None:
    """The custom jac_g / grad_f / hess_lag assembled from per-knot blocks against central
    differences of the assembled g and of the Lagrangian gradient."""
    p = small_problem
    rng = np.random.default_rng(1)
    x = p.x0 + 1e-2 * rng.normal(size=p.x0.size)
    ng = int(p.assembled().g.shape[0])
    lam_g = rng.normal(size=ng)
    g_fun = ca.Function("g", [p.x], [p.assembled().g])
    g0, J, grad, H = _lagrangian_parts(p, x, lam_g)
    assert np.allclose(np.array(g_fun(x)).ravel(), g0)
    eps = 1e-6
    cols = rng.choice(p.x0.size, size=16, replace=False)
    for j in cols:
        e = np.zeros_like(x)
        e[j] = eps
        dg = (np.array(g_fun(x + e)).ravel() - np.array(g_fun(x - e)).ravel()) / (2 * eps)
        assert np.allclose(J[:, j], dg, rtol=1e-5, atol=1e-5 * (1 + np.abs(dg).max()))
        _, Jp, gp, _ = _lagrangian_parts(p, x + e, lam_g)
        _, Jm, gm, _ = _lagrangian_parts(p, x - e, lam_g)
        dL = ((Jp.T @ lam_g + gp) - (Jm.T @ lam_g + gm)) / (2 * eps)
        Hfull = np.triu(H) + np.triu(H, 1).T
        assert np.allclose(Hfull[:, j], dL, rtol=1e-4, atol=1e-4 * (1 + np.abs(dL).max()))


def test_compiled_blocks_equal_the_virtual_machine(small_problem) -> None:
    from roloma.codegen import compile_function

    p = small_problem
    vm = p.assembled()
    x = p.x0 + 1e-3
    g_vm, J_vm = vm.jac_g(x, [])
    comp = p.assembled(lambda f: compile_function(f, flags=("-O1",)))
    g_c, J_c = comp.jac_g(x, [])
    assert np.abs(np.array(g_vm) - np.array(g_c)).max() < 1e-10
    assert np.abs((J_vm - J_c).full()).max() < 1e-9


@pytest.mark.parametrize("name", ["wheel", "lever", "hind_foot_lift", "pick_up"])
def test_presets_solve_and_pass_the_certificate(name, robot, sym) -> None:
    result = plan(preset_task(name, rate_hz=RATE_HZ), robot, options=PlanOptions(), sym=sym)
    assert result.solution.success, result.failure_reason()
    cert = result.certificate
    assert cert.passed, cert.format()
    assert cert.violations["dynamics/base"] <= 1e-6 and cert.violations["dynamics/joints"] <= 1e-6
    assert result.trajectory.success
    traj = result.trajectory
    # the trajectory starts and ends at rest, with the stance feet where the task put them
    assert np.abs(traj.v[0]).max() == 0 and np.abs(traj.v[-1]).max() == 0
    if name == "hind_foot_lift":
        sc = result.problem.scenario
        c = max(sc.clearances, key=lambda c: c.height_m)
        foot_z = robot.foot_positions(traj.q[c.knot])[c.foot, 2]
        assert foot_z >= c.height_m - 1e-6  # the foot really lifts (Pinocchio FK)
        swing = [cl.knot for cl in sc.clearances]
        heights = np.array([robot.foot_positions(traj.q[k])[c.foot, 2] for k in swing])
        assert np.all(heights >= -1e-6) and np.all(heights <= c.max_height_m + 1e-6)  # above ground, below ceiling
        assert np.all(traj.contact_forces[~sc.interval_stance] == 0)


def test_certificate_catches_a_broken_trajectory(robot, sym) -> None:
    result = plan(preset_task("hind_foot_lift", duration_s=1.0, lift_start_s=0.3, lift_end_s=0.7, rate_hz=10), robot, sym=sym)
    assert result.success
    sc = result.problem.scenario
    vals, _ = certify_solution(result.problem, result.solution.x)
    lam = vals["lam"].reshape(-1, len(robot.feet), 3)
    tau = vals["tau"].copy()
    tau[3, 5] += 0.1  # [N m]
    cert = certify(robot, vals["q"], vals["v"], tau, lam, sc.task.dt_s, sc.schedule, sc.foot_targets,
                   sc.normals, sc.task.friction_coefficient, sc.task.hand_force, sc.hand_targets, sc.clearances)
    assert not cert.passed
    assert cert.violations["dynamics/joints"] == pytest.approx(0.1, rel=1e-4)
    lam_bad = lam.copy()
    lam_bad[2, 0, 0] += 500.0  # far outside the friction pyramid
    cert = certify(robot, vals["q"], vals["v"], vals["tau"], lam_bad, sc.task.dt_s, sc.schedule, sc.foot_targets,
                   sc.normals, sc.task.friction_coefficient, sc.task.hand_force, sc.hand_targets, sc.clearances)
    assert cert.violations["friction"] > 100 and cert.violations["dynamics/base"] > 100


def test_unreachable_hand_target_is_a_reported_failure(robot, sym) -> None:
    task = preset_task("wheel", center=(2.5, 0.0, 0.7), rate_hz=5, duration_s=1.0)
    result = plan(task, robot, options=PlanOptions(solver=SolverOptions(max_iter=60)), sym=sym)
    assert not result.success
    assert not result.trajectory.success
    reason = result.failure_reason()
    assert "Unreachable_Hand_Target" in reason
    assert "hand/position" in reason  # the group, by name
    assert result.solution.violations["hand/position"] > 1.0  # [m]: the wheel is 2.5 m away


@pytest.mark.slow
def test_wheel_at_100_hz(robot, sym) -> None:
    result = plan(preset_task("wheel", rate_hz=100), robot, sym=sym)
    assert result.success, result.failure_reason()

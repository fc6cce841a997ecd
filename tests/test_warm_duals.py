"""Problem 3's multiplier warm start (``SolverOptions.warm_start_duals``): the SUF cone rows'
multipliers from the per-knot SOCPs' duals (roloma.planning.warm_duals), the others by least
squares (roloma.solve.multipliers). Checked against independent sources: CasADi's sign
convention on a two-variable NLP solved by IPOPT, the SOCP's duals against finite differences
of its optimum in a cone's margin, and the Lagrangian stationarity of Problem 3 at the warm
start computed here with numpy from the problem's gradient and Jacobian."""

from __future__ import annotations

from dataclasses import replace

import casadi as ca
import numpy as np
import pytest

from roloma.nlp.scaling import Scaling
from roloma.planning import PlanOptions, plan
from roloma.planning.warm_duals import knot_sufs
from roloma.solve import SolverOptions
from roloma.solve.ipopt import WARM_START_DUALS_IPOPT, ipopt_options
from roloma.solve.multipliers import complete_multipliers, problem_multipliers
from roloma.suf.kinematics import JacobianEvaluator, JacobianPattern, KnotData, trajectory_friction
from roloma.suf.socp import SufSolver
from roloma.task import preset_task

#: Damping of the least squares for the exact stationarity check [-].
UNDAMPED = 1e-12
#: Relative step of the finite differences of the SOCP optimum in a cone's margin [-], of the
#: robot's weight for a friction cone and of :data:`TORQUE_STEP_SCALE_NM` for a torque cone.
FD_STEP = 1e-4
TORQUE_STEP_SCALE_NM = 10.0


def test_casadi_sign_convention() -> None:
    """``grad f + J^T lam_g + lam_x = 0``, a lower bound's multiplier negative, an upper one's
    positive: what the mapping assumes. min x0^2 + x1^2, x0 + x1 >= 1, x1 <= 0.2: x = (0.8, 0.2),
    lam_g = -1.6, lam_x1 = +1.2 by hand."""
    x = ca.SX.sym("x", 2)
    solver = ca.nlpsol("s", "ipopt", {"x": x, "f": ca.sumsqr(x), "g": x[0] + x[1]},
                       {"ipopt.print_level": 0, "print_time": False, "ipopt.sb": "yes"})
    res = solver(x0=[0, 0], lbg=1, ubg=ca.inf, lbx=[-10, -10], ubx=[10, 0.2])
    assert float(res["lam_g"]) == pytest.approx(-1.6, abs=1e-6)
    assert np.array(res["lam_x"]).ravel() == pytest.approx([0.0, 1.2], abs=1e-6)
    # the least squares of the module find the same multipliers from the optimum
    xs = np.array(res["x"]).ravel()
    m = complete_multipliers(2 * xs, np.ones((1, 2)), np.array([xs.sum()]), np.array([1.0]), np.array([np.inf]),
                             xs, np.array([-10.0, -10.0]), np.array([10.0, 0.2]), np.array([np.nan]),
                             damping=UNDAMPED)
    assert m.lam_g == pytest.approx([-1.6], abs=1e-6) and m.lam_x == pytest.approx([0.0, 1.2], abs=1e-6)


@pytest.fixture(scope="module")
def plans(robot, sym):  # noqa: ANN001, ANN201
    """1 s of the wheel at 10 Hz with the acceleration cost: the baseline, Problem 3 with
    IPOPT's defaults and with the multiplier warm start (each solver alone)."""
    task = preset_task("wheel", duration_s=1.0, sweep_deg=30.0, rate_hz=10.0)
    options = PlanOptions(problem=3, smoothness=0.01, solver=SolverOptions(fallback=False))
    base = plan(replace(task, objective="baseline"), robot, options.baseline(), sym=sym)
    ref = plan(task, robot, options, sym=sym, baseline=base)
    duals = plan(task, robot, replace(options, solver=replace(options.solver, warm_start_duals=True)), sym=sym,
                 baseline=base)
    return base, ref, duals


def _derivatives(problem):  # noqa: ANN001, ANN202
    """Gradient, Jacobian (dense) and rows of ``problem`` at its start, CasADi's VM."""
    asm = problem.assembled()
    _, grad = asm.grad_f(problem.x0, [])
    g, jac = asm.jac_g(problem.x0, [])
    return np.array(grad).ravel(), np.array(ca.densify(jac)), np.array(g).ravel()


def _stage(problem, name):  # noqa: ANN001, ANN202
    L = problem.layout
    idx = np.concatenate([L.indices(name, k) for k in range(L.n_stages)])
    return idx[problem.lbx[idx] < problem.ubx[idx]]  # free variables only (IPOPT removes fixed ones)


def test_off_by_default_changes_nothing(plans) -> None:
    base, ref, _ = plans
    assert ref.problem.lam_g0 is None
    opts = ipopt_options(ref.problem, SolverOptions())
    assert not any(key in opts for key in WARM_START_DUALS_IPOPT)
    assert not any(key in ipopt_options(base.problem, SolverOptions(warm_start_duals=True))
                   for key in WARM_START_DUALS_IPOPT)  # Problem 1 has no guesses


def test_cone_rows_are_the_socp_duals_scaled(plans, robot) -> None:
    """Each cone row's multiplier is ``-z s / rho_scale`` (``s``: m g or tau_max_j), and ``z``
    is ``d rho / d margin``: finite differences of the SOCP's optimum in the margin of the
    knot's limiting cone."""
    base, _, duals = plans
    problem, traj = duals.problem, base.trajectory
    scaling = Scaling.of(robot)
    lam = problem.lam_g0
    sufs = knot_sufs(robot, traj, robot.hand)
    block = next(b for b in problem.blocks if b.name.startswith("suf"))
    rows = dict(block.named_rows())
    offset = sum(b.size for b in problem.blocks[: problem.blocks.index(block)])
    evaluator = JacobianEvaluator(robot, traj.foot_frames, (robot.hand,))
    solver = SufSolver(JacobianPattern.of(robot, traj.foot_frames, (robot.hand,)))
    checked = 0
    for i, k in enumerate(block.knots[:4]):
        res = sufs[int(k)]
        for name, z in zip(res.cone_names, res.cone_duals):
            kind, owner, side = name.split("/")
            if kind == "friction":
                r = rows[f"suf/friction/{owner}"].start + ("+t", "-t", "+b", "-b", "-n").index(side)
                scale = scaling.weight_N
            else:
                j = robot.joint_names.index(owner)
                r = rows["suf/torque"].start + 2 * j + ("upper", "lower").index(side)
                scale = scaling.tau_max[j]
            assert lam[offset + i * block.n_rows + r] == pytest.approx(-z * scale / scaling.rho_scale_N, rel=1e-12)
            checked += 1
        # z = d rho / d margin, by finite differences of the SOCP in the limiting cone's margin
        js_t, je_t = evaluator(traj.q[k])
        stance = np.asarray(traj.contact_schedule[k], bool)
        knot = KnotData(js_t, je_t[robot.hand], traj.tau[k], traj.contact_forces[k], stance,
                        trajectory_friction(traj), robot.tau_max, stance.copy(), robot.hand)
        h = FD_STEP * (scaling.weight_N if res.limiting.startswith("friction") else TORQUE_STEP_SCALE_NM)
        # forward differences: a smaller margin may make the knot infeasible
        up = solver.problem(robot.hand, stance, stance).solve(knot, relax={res.limiting: h}).rho
        assert (up - res.rho) / h == pytest.approx(res.limiting_dual, rel=2e-2, abs=1e-4)
    assert checked > 0


def test_mapped_multipliers_make_the_lagrangian_nearly_stationary(plans) -> None:
    """At the warm start: ``grad f + J^T lam_g + lam_x`` (numpy, from the problem's gradient and
    Jacobian) is smaller with the mapped multipliers than with zero multipliers or with IPOPT's
    default start (unit bound multipliers, rows by least squares); in the SUF's own variables
    (``rho``, ``Kb``) it vanishes to the solver's accuracy with an undamped least squares,
    which it does only if the cone rows' signs and scales are right (the least squares fit only
    the SUF's base rows there)."""
    _, _, duals = plans
    problem = duals.problem
    grad, jac, g = _derivatives(problem)
    asm = problem.assembled()
    mapped = problem_multipliers(problem, asm.grad_f, asm.jac_g)  # the solver's start (damped)
    exact = problem_multipliers(problem, asm.grad_f, asm.jac_g, damping=UNDAMPED)
    free = problem.lbx < problem.ubx

    def residual(lam_g, lam_x):  # noqa: ANN001, ANN202
        return (grad + jac.T @ lam_g + lam_x)[free]

    r_mapped = residual(mapped.lam_g, mapped.lam_x)
    r_zero = residual(np.zeros(jac.shape[0]), np.zeros(jac.shape[1]))
    unit_x = np.isfinite(problem.ubx).astype(float) - np.isfinite(problem.lbx).astype(float)  # z_U - z_L, z = 1
    rest = complete_multipliers(grad + unit_x, jac, g, problem.lbg(), problem.ubg(), problem.x0, problem.lbx,
                                problem.ubx, np.full(jac.shape[0], np.nan))
    r_unit = residual(rest.lam_g, unit_x)
    assert np.linalg.norm(r_mapped) < 0.5 * np.linalg.norm(r_zero)
    assert np.linalg.norm(r_mapped) < 0.5 * np.linalg.norm(r_unit)
    full = np.zeros(jac.shape[1])
    full[free] = residual(exact.lam_g, exact.lam_x)
    for name in ("rho", "Kb"):
        idx = _stage(problem, name)
        assert np.abs(full[idx]).max() < 1e-5, (name, np.abs(full[idx]).max())
    rho = _stage(problem, "rho")
    assert np.abs(grad[rho]).max() == pytest.approx(1 / Scaling.of(duals.problem.scenario.robot).rho_scale_N)


def test_the_warm_started_solve_converges_to_the_same_plan(plans) -> None:
    _, ref, duals = plans
    assert ref.success and duals.success, (ref.failure_reason(), duals.failure_reason())
    assert duals.certificate.passed
    assert duals.solution.objective == pytest.approx(ref.solution.objective, rel=1e-2)
    rho_ref, rho = ref.as_summary()["suf"], duals.as_summary()["suf"]
    assert rho["min_N"] == pytest.approx(rho_ref["min_N"], rel=1e-2)
    assert rho["mean_N"] == pytest.approx(rho_ref["mean_N"], rel=1e-2)

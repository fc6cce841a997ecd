"""The stage-wise form of Problem 1 and its solution with fatrop, checked against IPOPT on the
original transcription and against the Pinocchio certificate."""

from __future__ import annotations

import numpy as np
import pytest

from roloma.errors import RolomaError
from roloma.solve import SolverOptions, solve
from roloma.nlp.problem1 import build_problem1
from roloma.nlp.stagewise import build_stagewise
from roloma.planning import PlanOptions, plan
from roloma.planning.result import certify_solution
from roloma.task import preset_task

RATE_HZ = 10.0  # 40 intervals over the wheel's 4 s: fatrop ~30 iterations, a few seconds


@pytest.fixture(scope="module")
def wheel(robot, sym):  # noqa: ANN001, ANN201
    task = preset_task("wheel", rate_hz=RATE_HZ)
    problem = build_problem1(task, robot, sym=sym)
    return task, problem, solve(problem, SolverOptions())


def test_stagewise_form_holds_at_ipopt_solution(wheel, stage_violation) -> None:
    """An independent check that the stage-wise form is the same transcription: IPOPT's solution
    of the original problem satisfies every stage-wise row and has the same objective."""
    _, problem, ref = wheel
    assert ref.success
    sw = build_stagewise(problem)
    nx, nu, ng = sw.sizes()
    assert nx[0] == problem.layout.component_size("q") + problem.layout.component_size("v")
    assert nu[-1] == 0 and len(ng) == sw.n_stages + 1
    assert np.allclose(sw.to_x(sw.to_y(ref.x)), ref.x, rtol=0, atol=1e-12)
    viol, f = stage_violation(sw, ref.x)
    assert viol < 1e-6
    assert f == pytest.approx(ref.objective, rel=1e-10)
    # the terminal contact and hand rows repeat knot N-1's (v_N = 0 gives q_N = q_{N-1})
    assert {k for _, k in sw.dropped} == {sw.n_stages}


def test_stagewise_form_with_eliminated_torques(wheel, stage_violation) -> None:
    """With ``tau = ID_joints(q, v, a, lambda)`` substituted, the form still holds at IPOPT's
    solution, the torques are recovered from it, and the stage has 18 controls fewer."""
    _, problem, ref = wheel
    sw = build_stagewise(problem, eliminate_torques=True)
    full = build_stagewise(problem)
    assert sw.sizes()[1][0] == full.sizes()[1][0] - problem.layout.component_size("tau")
    assert np.allclose(sw.to_x(sw.to_y(ref.x)), ref.x, rtol=0, atol=1e-6)  # tau from ID [N m]
    viol, f = stage_violation(sw, ref.x)
    assert viol < 1e-6
    assert f == pytest.approx(ref.objective, rel=1e-8)


def test_stagewise_form_with_swing_and_fixed_start(robot, sym, stage_violation) -> None:
    """Swing feet (forces fixed to zero, clearance rows) and a fixed initial configuration: the
    rows of knot 0 over fixed variables are dropped, and the form holds at IPOPT's solution."""
    from dataclasses import replace

    task = preset_task("hind_foot_lift", duration_s=1.0, lift_start_s=0.3, lift_end_s=0.7, rate_hz=10)
    problem = build_problem1(replace(task, fix_initial_configuration=True), robot, sym=sym)
    sw = build_stagewise(problem)
    assert 0 in {k for _, k in sw.dropped}
    ref = solve(problem, SolverOptions())
    assert ref.success
    viol, f = stage_violation(sw, ref.x)
    assert viol < 1e-6
    assert f == pytest.approx(ref.objective, rel=1e-10)


def test_fatrop_reaches_ipopt_optimum_and_certificate(wheel, robot, sym) -> None:
    task, problem, ref = wheel
    sol = solve(problem, SolverOptions(solver="fatrop", eliminate_torques=False))
    assert sol.success, sol.failure_reason()
    assert sol.stats["solver"] == "fatrop"
    assert sol.objective == pytest.approx(ref.objective, rel=1e-3)
    _, cert = certify_solution(problem, sol.x)
    assert cert.passed, cert.format()
    a, b = problem.layout.unpack(sol.x), problem.layout.unpack(ref.x)
    # the hand's roll about the wheel axis (the last joint) is free up to a nearly flat cost
    # (the task's "axis" orientation): its offset differs by a few 1e-2 rad, the rest agrees
    assert np.max(np.abs(a["q"][:, :-1] - b["q"][:, :-1])) < 1e-4  # [m, rad]
    assert np.max(np.abs(a["q"][:, -1] - b["q"][:, -1])) < 0.2  # [rad]
    assert np.max(np.abs(a["lam"] - b["lam"])) < 1e-2  # [N]
    # the default (torques eliminated) through the planner's entry point: certified, and the
    # same objective to 1e-3 (at 10 Hz it ends in a neighbouring local optimum, 0.1 % lower)
    result = plan(task, robot, PlanOptions(solver=SolverOptions(solver="fatrop")), sym=sym)
    assert result.success and result.certificate.passed
    assert result.trajectory.solver["objective"] == pytest.approx(ref.objective, rel=1e-3)
    assert "fatrop" in result.summary()


def test_unknown_solver_is_rejected(wheel) -> None:
    _, problem, _ = wheel
    with pytest.raises(RolomaError, match="known solvers"):
        solve(problem, SolverOptions(solver="knitro"))


def test_problem3_stagewise_costs_and_rows(robot, sym, stage_violation) -> None:
    """Problem 3 (SUF rows, rho and gains as controls, the acceleration cost across two knots):
    at any point the stage-wise objective equals the original one, and the path rows are
    the original rows (checked by their largest violation); torques stay (the SUF rows use
    them)."""
    from roloma.solve.fatrop import _torques_pay
    from roloma.nlp.guess import initial_guess
    from roloma.nlp.problem3 import WarmStart, build_problem3
    from roloma.nlp.scenario import resolve

    task = preset_task("wheel", duration_s=0.5, sweep_deg=20.0, rate_hz=10)
    guess = initial_guess(resolve(task, robot))
    N = guess.tau.shape[0]
    warm = WarmStart(guess, np.full(N, 50.0), np.zeros((N, 3 * len(robot.feet), 3)))
    problem = build_problem3(task, robot, warm, sym=sym, smoothness=1e-2)
    assert not _torques_pay(problem)
    sw = build_stagewise(problem)
    x = problem.x0 + 1e-3 * np.random.default_rng(1).normal(size=problem.x0.size)
    f_orig = float(problem.assembled().grad_f(x, [])[0])
    viol, f = stage_violation(sw, x)
    assert f == pytest.approx(f_orig, rel=1e-10)
    orig = max(v for name, v in problem.violations(x).items() if name != "bounds")
    assert viol == pytest.approx(max(orig, float(np.max(np.maximum(problem.lbx - x, x - problem.ubx)))), rel=1e-9)


def test_stagewise_form_drops_the_terminal_rows_of_a_path_to_the_horizon(robot, sym) -> None:
    """The bucket's pull ends at the horizon (at 10 Hz its knot N-1 target was 1 ulp from knot
    N's): every row of knot N over ``q_N`` only repeats knot N-1's, the hand's included, and is
    dropped, so the stage rows keep full rank (a repeated row makes the batched Riccati
    recursion decline and the rows' multipliers non-unique)."""
    problem = build_problem1(preset_task("bucket", rate_hz=10), robot, sym=sym)
    sw = build_stagewise(problem)
    at_end = {name for name, k in sw.dropped if k == sw.n_stages}
    assert at_end == {"hand/position", *(f"contact/{foot}" for foot in robot.feet)}


@pytest.mark.parametrize("offset_m, dropped", [(1e-15, True), (1e-6, False)])
def test_a_terminal_row_repeats_knot_n_minus_1_to_rounding_only(robot, sym, offset_m: float, dropped: bool) -> None:
    """The terminal hand row with its target moved by ``offset_m``: 1e-15 m (an ulp of targets
    computed two ways) still repeats knot N-1's and is dropped; 1e-6 m is another target, and
    the row stays (then ``q_N = q_{N-1}`` cannot meet both, which the solver must report)."""
    problem = build_problem1(preset_task("bucket", rate_hz=10), robot, sym=sym)
    hand = next(b for b in problem.blocks if b.name == "hand/position")
    hand.params[0, list(hand.knots).index(problem.layout.n_stages)] += offset_m
    sw = build_stagewise(problem)
    assert (("hand/position", sw.n_stages) in sw.dropped) == dropped

"""Task data and weights are not part of the compiled code: another friction coefficient or cost
weight between two plans runs no compiler, and the results are those of the functions with the
numbers written into the C source (the recorded objectives below, IPOPT's: the plans here are
IPOPT's, whose compiled functions the recorded numbers came from)."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from roloma import codegen
from roloma.nlp import blocks
from roloma.nlp.guess import initial_guess
from roloma.nlp.problem1 import build_problem1
from roloma.nlp.problem3 import WarmStart, build_problem3
from roloma.nlp.scaling import Scaling
from roloma.planning import PlanOptions, plan
from roloma.solve import SolverOptions, solve
from roloma.suf.friction import friction_rows, pyramid_mask
from roloma.task import preset_task

#: Objectives of NLP Problem 1 for ``preset_task("wheel", rate_hz=10)`` with mu = 0.7 (the
#: preset's) and mu = 0.2, measured before mu and the weights left the generated C source (the
#: friction pyramid as numbers in the code, the cost weights compiled in).
WHEEL_10HZ_OBJECTIVE = 13.051366861124848
WHEEL_10HZ_MU_02_OBJECTIVE = 13.053893002579848
#: Small enough for the pyramid to bind (with mu = 0.7 the largest ratio is 0.17).
OTHER_MU = 0.2
RTOL = 1e-8
#: The solver the recorded objectives are IPOPT's for.
IPOPT = SolverOptions(solver="ipopt")


def _tangential_ratio(result) -> float:  # noqa: ANN001 - PlanResult
    """Largest ``max(|f_x|, |f_y|) / f_z`` of the stance forces (flat ground: the pyramid's
    half-width ``mu / sqrt(2)`` bounds it)."""
    traj = result.trajectory
    lam = traj.contact_forces[traj.contact_schedule[:-1]]
    return float(np.max(np.abs(lam[:, :2]).max(axis=1) / lam[:, 2]))


def test_another_mu_or_weight_compiles_nothing(robot, sym, monkeypatch, tmp_path) -> None:
    monkeypatch.setenv(codegen.CACHE_ENV, str(tmp_path))  # an empty cache: the first plan compiles
    task = preset_task("wheel", rate_hz=10)
    start = codegen.compile_count
    first = plan(task, robot, PlanOptions(solver=IPOPT), sym=sym)
    compiled = codegen.compile_count
    assert compiled > start
    assert first.success, first.failure_reason()
    assert first.solution.objective == pytest.approx(WHEEL_10HZ_OBJECTIVE, rel=RTOL)

    # another friction coefficient: the same compiled functions with another parameter
    second = plan(replace(task, friction_coefficient=OTHER_MU), robot, PlanOptions(solver=IPOPT), sym=sym)
    assert codegen.compile_count == compiled
    assert second.success, second.failure_reason()
    assert second.solution.objective == pytest.approx(WHEEL_10HZ_MU_02_OBJECTIVE, rel=RTOL)
    # the new mu reached the compiled friction rows: with mu = 0.2 the pyramid is active (the
    # objective rose) and the forces sit on its boundary
    half_width = OTHER_MU / np.sqrt(2.0)
    assert _tangential_ratio(first) > half_width + 1e-3
    assert _tangential_ratio(second) == pytest.approx(half_width, abs=1e-6)
    assert second.certificate.passed, second.certificate.format()  # Pinocchio, with mu = 0.2

    # cost weights (the smoothness weight a user sets, the baseline cost's weight): no compiler
    values = {}
    for weight in (1e-2, 3e-2):
        p = build_problem1(replace(task, objective="feasibility"), robot, sym=sym)
        blocks.add_baseline_cost(p, p.scenario, weight=2.0)
        blocks.add_smoothness_cost(p, p.scenario, weight)
        sol = solve(p, IPOPT)
        assert codegen.compile_count == compiled
        assert sol.success
        values[weight] = (sol.objective, _recomputed_cost(p, sol.x, robot, 2.0, weight, task.dt_s))
    for objective, recomputed in values.values():
        assert objective == pytest.approx(recomputed, rel=1e-12)  # the weights the functions used
    assert values[3e-2][0] > values[1e-2][0]


def _recomputed_cost(p, x, robot, baseline_weight, smoothness, dt_s) -> float:  # noqa: ANN001
    """The baseline and smoothness costs in NumPy, from the formulas of their docstrings."""
    vals = p.layout.unpack(x)
    sc = Scaling.of(robot)
    tau, lam, v = vals["tau"], vals["lam"], vals["v"]
    speed = (v[:-1, robot.layout.joints] / robot.v_max) ** 2
    base = np.sum((tau / robot.tau_max) ** 2) + np.sum(lam**2) / sc.weight_N**2 + sc.speed_weight * np.sum(speed)
    scale = np.full(robot.nv, sc.acceleration_scale[2])
    scale[robot.layout.base_linear], scale[robot.layout.base_angular] = sc.acceleration_scale[:2]
    smooth = np.sum((np.diff(v, axis=0) / dt_s / scale) ** 2)
    return baseline_weight * base + smoothness * smooth


def test_problem3_friction_enters_as_a_parameter(robot, sym) -> None:
    """The SUF block of Problem 3 for two friction coefficients: one function (same generated C
    source), parameters equal to the pyramid rows' nonzeros (:func:`friction_rows`)."""
    task = preset_task("wheel", duration_s=0.3, sweep_deg=10.0, rate_hz=10)
    built = {}
    for mu in (0.7, OTHER_MU):
        t = replace(task, friction_coefficient=mu)
        p1 = build_problem1(t, robot, sym=sym)
        guess = initial_guess(p1.scenario)
        N = p1.layout.n_stages
        warm = WarmStart(guess, np.zeros(N), np.zeros((N, 3 * len(robot.feet), 3)))
        p3 = build_problem3(t, robot, warm, sym=sym)
        built[mu] = {b.name: b for b in p3.blocks}
    for name in ("suf", *(f"friction/{foot}" for foot in robot.feet)):
        a, b = built[0.7][name], built[OTHER_MU][name]
        assert codegen.generate_c(a.fun) == codegen.generate_c(b.fun)
        assert not np.allclose(a.params, b.params)
    normal = np.array([0.0, 0.0, 1.0])
    for mu, blocks_by_name in built.items():
        rows = friction_rows(normal, mu)
        nonzeros = rows.T[pyramid_mask(normal).T]  # column-major, like CasADi's nonzeros
        assert np.array_equal(blocks_by_name["friction/LF_FOOT"].params[:, 0], nonzeros)
        assert np.array_equal(blocks_by_name["suf"].params[:, 0], np.tile(nonzeros, len(robot.feet)))


def test_rho_scale_is_relative_to_the_robot_and_50_newtons_for_the_default(robots) -> None:
    default = Scaling.of(robots["anymal_kinova"])
    assert default.rho_scale_N == 50.0  # exactly: the default robot's plans keep their numbers
    for robot in robots.values():
        sc = Scaling.of(robot)
        weight = robot.mass_kg * float(np.linalg.norm(robot.model.gravity.linear))
        assert sc.weight_N == weight
        assert sc.rho_scale_N / sc.weight_N == pytest.approx(default.rho_scale_N / default.weight_N, rel=1e-15)

"""Global components in the stage-wise form: optimized foot locations (``feet_xy``) and the
feet's axes of a tilt bound (``foot_axes``) are carried as a state ``g_k`` of every stage,
with gap rows ``g_{k+1} = g_k``.

Independent sources: IPOPT's solution of the original transcription (every stage-wise row and
the objective hold there), the Pinocchio certificate of the Riccati solver's plans, and
IPOPT's objective on the same problem."""

from __future__ import annotations

import numpy as np
import pytest

from roloma.nlp.blocks import FOOT_AXES, FOOT_XY
from roloma.nlp.problem1 import build_problem1
from roloma.nlp.stagewise import GLOBAL_STATE, build_stagewise
from roloma.planning import PlanOptions, plan
from roloma.solve import SolverOptions, solve
from roloma.task import preset_task

RATE_HZ = 5.0
FOOT_BOX_M = 0.15
TILT_DEG = 15.0


@pytest.fixture(scope="module")
def problems(robot, sym):  # noqa: ANN001, ANN201
    """Problem 1 of the reach with free feet, and of the wheel with the tilt bound, each with
    IPOPT's solution."""
    reach = build_problem1(preset_task("reach", rate_hz=RATE_HZ, foot_box_m=FOOT_BOX_M), robot, sym=sym)
    wheel = build_problem1(preset_task("wheel", rate_hz=RATE_HZ), robot, sym=sym, foot_tilt_deg=TILT_DEG)
    out = {}
    for name, problem, component in (("reach", reach, FOOT_XY), ("wheel", wheel, FOOT_AXES)):
        ref = solve(problem, SolverOptions())
        assert ref.success, name
        out[name] = (problem, ref, component)
    return out


@pytest.mark.parametrize("name", ["reach", "wheel"])
def test_the_form_carries_the_globals_and_holds_at_ipopts_solution(problems, name, stage_violation) -> None:
    """The state grows by the globals' size, ``to_y`` copies them to every stage and ``to_x``
    inverts it; every stage-wise row (the globals' gap rows too) and the objective hold at
    IPOPT's solution of the original problem."""
    problem, ref, component = problems[name]
    sw = build_stagewise(problem)
    L = problem.layout
    n_globals = L.globals_size
    assert n_globals == L.global_indices(component).size > 0
    nx, _, _ = sw.sizes()
    assert nx[0] == L.component_size("q") + L.component_size("v") + n_globals
    y = sw.to_y(ref.x)
    copies = np.array([y[sw.layout.indices(GLOBAL_STATE, k)] for k in range(sw.n_stages + 1)])
    assert np.array_equal(copies, np.tile(ref.x[L.global_indices(component)], (sw.n_stages + 1, 1)))
    assert np.array_equal(sw.to_x(y), ref.x)
    gap = next(b for b in sw.blocks if b.name == sw.gap_block)
    assert ("gap/globals", slice(nx[0] - n_globals, nx[0])) in gap.named_rows()
    viol, f = stage_violation(sw, ref.x)
    assert viol < 1e-6
    assert f == pytest.approx(ref.objective, rel=1e-10)
    moved = ref.x.copy()
    moved[L.global_indices(component)[0]] += 1e-3  # a global off its value: its rows see it
    assert stage_violation(sw, moved)[0] > 1e-5


def test_the_riccati_solver_plans_free_feet(robot, sym, problems) -> None:
    """``--solver riccati`` plans the reach with free feet (it refused them before): certified
    by Pinocchio, every chosen foot location inside its box, the objective within 1 % of
    IPOPT's (another local optimum: 4.4358 against 4.4206 on the CI's machine)."""
    _, ref, _ = problems["reach"]
    task = preset_task("reach", rate_hz=RATE_HZ, foot_box_m=FOOT_BOX_M)
    result = plan(task, robot, PlanOptions(solver=SolverOptions(solver="riccati")), sym=sym)
    assert result.success, result.failure_reason()
    assert result.trajectory.solver["name"] == "riccati"
    problem = result.problem
    xy = result.solution.x[problem.layout.global_indices(FOOT_XY)]
    ig = problem.layout.global_indices(FOOT_XY)
    assert np.all(xy >= problem.lbx[ig] - 1e-8) and np.all(xy <= problem.ubx[ig] + 1e-8)
    assert result.certificate.violations["feet/box"] <= result.certificate.tolerance_of("feet/box")
    assert result.solution.objective == pytest.approx(ref.objective, rel=1e-2)


def test_the_riccati_solver_plans_the_tilt_bound_to_ipopts_optimum(robot, sym, problems) -> None:
    """The wheel with the tilt bound: the Riccati solver reaches IPOPT's optimum (to 1e-6) and its
    plan keeps the bound (the certificate's ``feet/tilt``)."""
    _, ref, _ = problems["wheel"]
    task = preset_task("wheel", rate_hz=RATE_HZ)
    result = plan(task, robot, PlanOptions(foot_tilt_deg=TILT_DEG, solver=SolverOptions(solver="riccati")), sym=sym)
    assert result.success, result.failure_reason()
    assert result.trajectory.solver["name"] == "riccati"
    assert result.solution.objective == pytest.approx(ref.objective, rel=1e-6)
    assert result.certificate.violations["feet/tilt"] <= result.certificate.tolerance

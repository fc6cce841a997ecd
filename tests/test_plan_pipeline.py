"""The one planning pipeline: options validated before any solve, the finishing step shared by
every path, and the regressions of the copies it replaced (free-feet Problem 3 without its SUF,
build time counting the baseline solve, a failed warm start returned as the baseline)."""

from __future__ import annotations

import time

import numpy as np
import pytest

import roloma.planning.pipeline as pipeline
from roloma.errors import RolomaError
from roloma.library.spec import spec_from_dict
from roloma.planning import PlanOptions, PlanOptionsError, plan
from roloma.solve import SolverOptions, SolveStatus
from roloma.suf import analyze_trajectory
from roloma.task import preset_task

#: A small task: the wheel at 5 Hz (21 knots).
RATE_HZ = 5


@pytest.fixture(scope="module")
def wheel():
    return preset_task("wheel", rate_hz=RATE_HZ)


@pytest.fixture(scope="module")
def baseline(robot, sym, wheel):
    result = plan(wheel, robot, PlanOptions(), sym=sym)
    assert result.success, result.failure_reason()
    return result


@pytest.mark.parametrize(("values", "option"), [
    ({"problem": 2}, "problem"),
    ({"suf_objective": "max"}, "suf_objective"),
    ({"smoothness": -1.0}, "smoothness"),
    ({"cone_form": "round"}, "cone_form"),
    ({"problem": 3, "fix_legs": True}, "fix_legs"),
])
def test_bad_options_fail_when_constructed(values, option) -> None:
    with pytest.raises(PlanOptionsError, match=f"plan option '{option}'"):
        PlanOptions(**values)


def test_options_from_plain_values_name_the_unknown_one() -> None:
    opts = PlanOptions.from_dict({"problem": 3, "smoothness": 0.01, "solver": {"max_iter": 7}})
    assert opts.problem == 3 and opts.smoothness == 0.01 and opts.solver.max_iter == 7
    assert PlanOptions.from_dict(opts.as_dict()) == opts
    with pytest.raises(PlanOptionsError, match="smothness.*valid options are: .*smoothness"):
        PlanOptions.from_dict({"smothness": 0.01})
    with pytest.raises(PlanOptionsError, match="solver.maxiter.*max_iter"):
        PlanOptions.from_dict({"solver": {"maxiter": 7}})


def test_free_feet_with_floor_objective_fails_before_any_solve(robot, sym, monkeypatch) -> None:
    monkeypatch.setattr(pipeline, "solve", lambda *a, **k: pytest.fail("solved"))
    task = preset_task("reach", rate_hz=RATE_HZ, foot_box_m=0.1)
    with pytest.raises(RolomaError, match="foot_box_m"):
        plan(task, robot, PlanOptions(problem=3, suf_objective="min"), sym=sym)


def test_failed_warm_start_is_a_failed_problem3_result_and_leaves_the_baseline(robot, sym, wheel) -> None:
    failed = plan(wheel, robot, PlanOptions(solver=SolverOptions(max_iter=1)), sym=sym)
    assert not failed.success and failed.solution.status is SolveStatus.MAX_ITERATIONS
    before = (failed.solution.solver_status, failed.solution.reason, failed.problem.name, failed.trajectory.problem)
    for _ in range(2):  # a second call does not nest the status text
        result = plan(wheel, robot, PlanOptions(problem=3), sym=sym, baseline=failed)
        assert not result.success and result.solution.status is SolveStatus.NOT_RUN
        assert result.problem.name == "problem3" and result.trajectory.problem == 3
        assert result.baseline is failed and result.solution.solver_status == "Warm_Start_Failed"
        assert result.failure_reason().count("warm start") == 1
    after = (failed.solution.solver_status, failed.solution.reason, failed.problem.name, failed.trajectory.problem)
    assert after == before


def test_problem3_build_time_excludes_the_baseline_solve(robot, sym, wheel, monkeypatch) -> None:
    delay_s = 4.0
    real = pipeline.solve

    def slow_baseline(problem, options):  # noqa: ANN001, ANN202
        if problem.name == "problem1":
            time.sleep(delay_s)
            return real(problem, SolverOptions())
        return real(problem, SolverOptions(max_iter=1))

    monkeypatch.setattr(pipeline, "solve", slow_baseline)
    result = plan(wheel, robot, PlanOptions(problem=3), sym=sym)
    assert result.baseline is not None and result.baseline.success
    assert 0.0 < result.solution.build_time_s < delay_s
    assert result.problem.build_time_s < delay_s


def test_free_feet_problem3_stores_its_suf(robot, sym) -> None:
    task = preset_task("reach", rate_hz=RATE_HZ, foot_box_m=0.1)
    base = plan(task, robot, PlanOptions(), sym=sym)
    assert base.success, base.failure_reason()
    result = plan(task, robot, PlanOptions(problem=3, solver=SolverOptions(max_iter=3)), sym=sym, baseline=base)
    traj, hand = result.trajectory, robot.hand
    assert f"suf/{hand}/rho" in traj.extras and f"suf/{hand}/rho_optimizer" in traj.extras
    assert "suf/rho vs SOCP" in result.certificate.violations and "feet/box" in result.certificate.violations
    again = analyze_trajectory(robot, traj, frames=[hand]).frames[hand].rho  # independent recomputation
    assert np.allclose(traj.extras[f"suf/{hand}/rho"], again, rtol=1e-9, atol=1e-9, equal_nan=True)
    rho_nlp = result.problem.layout.unpack(result.solution.x)["rho"].ravel()
    assert np.array_equal(traj.extras[f"suf/{hand}/rho_optimizer"], rho_nlp)


def test_batch_spec_carries_every_plan_option() -> None:
    data = {"preset": "wheel", "problem": 3, "rate_hz": 10.0, "grid": {"base_x_m": [0.0, 0.05]}}
    plain = spec_from_dict(data)
    smooth = spec_from_dict({**data, "plan": {"smoothness": 0.01, "solver": {"max_wall_time_s": 300.0}}})
    opts = smooth.plan_options()
    assert opts.problem == 3 and opts.smoothness == 0.01 and opts.solver.max_wall_time_s == 300.0
    assert opts.solver.max_iter == smooth.max_iter
    assert spec_from_dict({**data, "plan": {}}).sha256 == plain.sha256  # older libraries keep their ids
    assert smooth.sha256 != plain.sha256
    assert smooth.instances()[0].instance_id != plain.instances()[0].instance_id
    with pytest.raises(RolomaError, match="plan.*smothness"):
        spec_from_dict({**data, "plan": {"smothness": 0.01}})

"""``PlanOptions.friction_margin``: the plan sees the pyramid of ``mu (1 - m)``, the task and the
simulator keep ``mu``. The planned foot forces are checked against the shrunk pyramid with plain
NumPy (tangential components against ``mu (1 - m) / sqrt(2)`` times the normal one, flat ground),
the file round trip keeps the margin and passes the re-check, and margin 0 is today's plan."""

from __future__ import annotations

import argparse

import numpy as np
import pytest

from roloma.commands._problem3_options import add_problem3_arguments, plan_options
from roloma.planning import PlanOptions, PlanOptionsError, plan
from roloma.planning.recheck import checked_trajectory
from roloma.task import preset_task, task_from_text
from roloma.trajectory import load_trajectory, save_trajectory

#: A small task: the wheel at 5 Hz (21 knots); its Problem 3 plan loads the feet to the pyramid.
RATE_HZ = 5
MARGIN = 0.2
#: Largest use of the shrunk pyramid the planned forces may show (solver tolerance) [-].
USE_TOL = 1e-6


def pyramid_use(traj, mu: float) -> float:
    """Largest ``max(|f_x|, |f_y|) / (mu / sqrt(2) f_z)`` over stance feet and intervals (flat
    ground, normal z): <= 1 inside the inner pyramid of ``mu``."""
    assert np.allclose(traj.contact_normals, [0.0, 0.0, 1.0])
    lam = traj.contact_forces
    stance = traj.contact_schedule[:-1]
    assert (lam[..., 2][stance] > 0).all()
    tangential = np.max(np.abs(lam[..., :2]), axis=-1)
    return float((tangential / (mu / np.sqrt(2.0) * lam[..., 2]))[stance].max())


@pytest.fixture(scope="module")
def wheel():
    return preset_task("wheel", rate_hz=RATE_HZ)


@pytest.fixture(scope="module")
def robust(robot, sym, wheel):
    """Problem 3 with the margin and with none."""
    out = {m: plan(wheel, robot, PlanOptions(problem=3, friction_margin=m), sym=sym) for m in (0.0, MARGIN)}
    for m, result in out.items():
        assert result.success, (m, result.failure_reason())
    return out


@pytest.mark.parametrize("margin", [-0.1, 1.0, 1.5, float("nan"), True, "0.2"])
def test_bad_margin_is_refused(margin) -> None:
    with pytest.raises(PlanOptionsError, match="plan option 'friction_margin'"):
        PlanOptions(friction_margin=margin)


def test_margin_zero_is_the_default_plan(robot, sym, wheel) -> None:
    default = plan(wheel, robot, PlanOptions(), sym=sym)
    zero = plan(wheel, robot, PlanOptions(friction_margin=0.0), sym=sym)
    assert default.success and zero.success
    assert zero.solution.objective == default.solution.objective  # bit-identical
    assert np.array_equal(zero.solution.x, default.solution.x)
    assert zero.trajectory.friction_margin == 0.0 and zero.trajectory.task_text == default.trajectory.task_text


def test_planned_forces_lie_in_the_shrunk_pyramid(robust, wheel) -> None:
    mu = wheel.friction_coefficient
    # without a margin the robust plan loads a foot to the edge of the task's pyramid ...
    assert pyramid_use(robust[0.0].trajectory, mu) > 1.0 - MARGIN + 0.1
    # ... with it, every stance force lies in the pyramid of mu (1 - m), the SUF included
    traj = robust[MARGIN].trajectory
    assert pyramid_use(traj, mu * (1.0 - MARGIN)) <= 1.0 + USE_TOL
    assert traj.friction_coefficient == pytest.approx(mu * (1.0 - MARGIN), rel=1e-15)
    assert traj.ground_friction_coefficient == pytest.approx(mu, rel=1e-15)
    # the certificate (Pinocchio) and the SOCPs re-computed the SUF at the planned mu
    cert = robust[MARGIN].certificate
    assert cert.passed and "suf/rho vs SOCP" in cert.violations
    # the baseline Problem 3 started from has the margin too
    assert robust[MARGIN].baseline.trajectory.friction_margin == MARGIN


def test_file_keeps_the_margin_and_the_true_task(robust, wheel, tmp_path) -> None:
    path = tmp_path / "wheel_margin.h5"
    save_trajectory(robust[MARGIN].trajectory, path)
    back = load_trajectory(path)
    assert back.friction_margin == MARGIN
    assert task_from_text(back.task_text).friction_coefficient == wheel.friction_coefficient
    checked = checked_trajectory(path)  # the re-check compares mu (1 - m) with the file's mu
    assert checked.recheck.passed, checked.recheck.failures()
    assert checked.recheck.certificate.violations["task/friction"] == 0.0


def test_baseline_with_another_margin_is_refused(robot, sym, wheel, robust) -> None:
    with pytest.raises(PlanOptionsError, match="friction_margin"):
        plan(wheel, robot, PlanOptions(problem=3), sym=sym, baseline=robust[MARGIN].baseline)


def test_cli_option() -> None:
    parser = argparse.ArgumentParser()
    add_problem3_arguments(parser)
    assert plan_options(parser.parse_args([]), 3, False).friction_margin == 0.0
    assert plan_options(parser.parse_args(["--friction-margin", "0.2"]), 3, False).friction_margin == MARGIN
    with pytest.raises(PlanOptionsError, match="friction_margin"):
        plan_options(parser.parse_args(["--friction-margin", "1"]), 3, False)


def test_sweep_names_and_checks_the_margin_of_its_plans(robust, tmp_path) -> None:
    """A sweep keeps the margin in its plan files' names and refuses a kept plan whose file says
    another margin (here: margin-0 names holding the margin-0.2 plans)."""
    pytest.importorskip("mujoco")
    from roloma.sim.errors import SimError
    from roloma.sim.sweep import SweepSettings, plan_tag, run_sweep

    assert plan_tag("wheel", 10.0) == "wheel_10hz" and plan_tag("wheel", 10.0, MARGIN) == "wheel_10hz_fm0.2"
    with pytest.raises(SimError, match="friction_margins"):
        SweepSettings(friction_margins=(1.0,))
    folder = tmp_path / "plans"
    folder.mkdir()
    result = robust[MARGIN]
    for name, traj in (("baseline", result.baseline.trajectory), ("robust", result.trajectory)):
        save_trajectory(traj, folder / f"{plan_tag('wheel', RATE_HZ)}_{name}.h5")
    settings = SweepSettings(tasks=("wheel",), controllers=("rule",), rate_hz=RATE_HZ, friction_margins=(0.0,))
    with pytest.raises(SimError, match="planned with friction margin 0.2, not 0"):
        run_sweep(settings, tmp_path)

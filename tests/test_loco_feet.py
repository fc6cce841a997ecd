"""Foot location optimization: the global ``feet_xy`` component leaves existing layouts alone,
the solver moves the feet inside their box, and the plan is certified at the chosen locations
(feet on z = 0 by Pinocchio FK); slow: the paper's three versions, proposed SUF highest."""

from __future__ import annotations

import numpy as np
import pytest

from roloma.errors import RolomaError
from roloma.planning import PlanOptions, foot_experiment, plan
from roloma.planning.feet import leg_joints
from roloma.nlp.blocks import FOOT_XY
from roloma.nlp.problem1 import build_problem1, trajectory_layout
from roloma.task import preset_task

BOX_M = 0.15


def test_global_components_extend_the_layout(robot) -> None:
    from dataclasses import replace

    base = trajectory_layout(robot, 5)
    assert base.globals == () and base.size == 5 * base.stage_size + base.terminal_size
    lay = replace(base, globals=((FOOT_XY, 8),))
    assert lay.size == base.size + 8
    assert np.array_equal(lay.global_indices(FOOT_XY), np.arange(base.size, base.size + 8))
    x = np.arange(lay.size, dtype=float)
    vals = lay.unpack(x)
    assert np.array_equal(vals[FOOT_XY], x[base.size:]) and np.array_equal(lay.pack(vals), x)
    assert np.array_equal(base.unpack(x[: base.size])["q"], vals["q"])  # stage parts unchanged


def test_free_feet_move_within_their_box_and_certify(robot, sym) -> None:
    task = preset_task("reach", rate_hz=10, foot_box_m=BOX_M)
    p = build_problem1(task, robot, sym=sym)
    assert p.layout.global_indices(FOOT_XY).size == 2 * len(robot.feet)  # one stance phase per foot
    result = plan(task, robot, PlanOptions(), sym=sym)
    assert result.success, result.failure_reason()
    assert result.certificate.violations["contact"] <= 1e-6 and result.certificate.violations["feet/box"] <= 1e-6  # IPOPT relaxes bounds by ~1e-8
    xy = result.trajectory.extras[FOOT_XY]
    given = robot.foot_positions(robot.q_nominal)[:, :2]
    assert np.abs(xy - given).max() <= BOX_M + 1e-6
    assert np.abs(xy - given).max() > 0.01  # the baseline does move them
    for q in result.trajectory.q:  # Pinocchio FK: every foot at its chosen spot on the floor
        feet = robot.foot_positions(q)
        assert np.allclose(feet[:, :2], xy, atol=1e-6) and np.abs(feet[:, 2]).max() < 1e-6


def test_free_feet_reject_the_floor_objective(robot, sym) -> None:
    task = preset_task("reach", rate_hz=10, foot_box_m=BOX_M)
    with pytest.raises(RolomaError, match="foot_box_m"):
        plan(task, robot, PlanOptions(problem=3, suf_objective="min"), sym=sym)


def test_nominal_version_moves_only_the_arm(robot, sym) -> None:
    task = preset_task("reach", rate_hz=10, objective="feasibility")
    result = plan(task, robot, PlanOptions(fix_legs=True), sym=sym)
    assert result.success, result.failure_reason()
    legs = leg_joints(robot)
    assert legs.size == 12
    qj = result.trajectory.q[:, robot.layout.joints]
    assert np.abs(qj[:, legs] - robot.q_nominal[robot.layout.joints][legs]).max() == 0


@pytest.mark.slow
def test_foot_experiment_proposed_is_most_robust(robot, sym) -> None:
    ex = foot_experiment(preset_task("reach", rate_hz=10), robot, box_m=BOX_M, options=PlanOptions(), sym=sym)
    assert ex.nominal.success and ex.baseline.success and ex.proposed.success
    assert ex.rho["proposed"].mean() > 1.15 * max(ex.rho["nominal"].mean(), ex.rho["baseline"].mean())

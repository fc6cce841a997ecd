"""The wheel plans in closed loop: the baseline (Problem 1) and robust (Problem 3, with the
acceleration cost for tracking) plans of the 4 s wheel turn at 25 Hz, both with the stance
feet's tilt bounded (:data:`~roloma.margins.TRACKING_FOOT_TILT_DEG`) as ``roloma demo`` plans
them, are tracked by the paper's controller, and with the SUF's decision-rule response a push
at 0.9 rho never fails.

Independent sources: the plans' own knots (tracking errors, measured in MuJoCo) and the
per-knot SOCP (rho).
"""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("mujoco")

from roloma.margins import TRACKING_FOOT_TILT_DEG  # noqa: E402
from roloma.nlp.problem3 import TRACKING_SMOOTHNESS  # noqa: E402
from roloma.planning import PlanOptions, plan  # noqa: E402
from roloma.task import preset_task  # noqa: E402
from roloma.sim.experiment import predicted_suf, push_directions, static_capacities  # noqa: E402
from roloma.sim.playback import play_trajectory  # noqa: E402
from roloma.sim.push import KnotPush, PushSettings, run_pushes  # noqa: E402

#: Stated playback bound for the wheel plans [m] (measured: 3.9 mm baseline, 5.0 mm robust).
HAND_TRACKING_M = 0.015


@pytest.fixture(scope="module")
def wheel_plans(robot, sym):
    task = preset_task("wheel", rate_hz=25)
    baseline = plan(task, robot, PlanOptions(problem=1, foot_tilt_deg=TRACKING_FOOT_TILT_DEG), sym=sym)
    robust = plan(task, robot, PlanOptions(problem=3, smoothness=TRACKING_SMOOTHNESS, foot_tilt_deg=TRACKING_FOOT_TILT_DEG),
                  sym=sym, baseline=baseline)
    assert baseline.success, baseline.failure_reason()
    assert robust.success, robust.failure_reason()
    return {"baseline": baseline.trajectory, "robust": robust.trajectory}


@pytest.mark.parametrize("name", ["baseline", "robust"])
def test_wheel_playback_tracks_without_slip(robot, wheel_plans, name):
    traj = wheel_plans[name]
    report = play_trajectory(robot, traj)
    assert not report.failed, report.summary()
    assert report.hand_error_m.max() < HAND_TRACKING_M, report.summary()
    assert report.max_slip_m.max() < 0.01 and report.max_lift_m.max() < 0.01
    assert report.base_orientation_error_deg.max() < 3.0


@pytest.mark.parametrize("name", ["baseline", "robust"])
def test_wheel_decision_rule_rejects_pushes_below_the_suf(robot, wheel_plans, name):
    """At the knot of the smallest SUF, 0.9 rho along the three weakest static directions and
    the three horizontal pulls: no failure."""
    traj = wheel_plans[name]
    rho, _ = predicted_suf(robot, traj)
    knot = int(np.argmin(rho))
    dirs = push_directions(robot, traj, knot, 26)
    lp = static_capacities(robot, traj, knot, dirs)
    chosen = [dirs[i] for i in np.argsort(lp)[:3]] + dirs[-3:]
    settings = PushSettings(ramp_N_s=100.0, max_force_N=0.9 * rho[knot], settle_s=0.3, response="decision_rule")
    for o in run_pushes(KnotPush(robot, traj, knot, settings), chosen, processes=2, progress=False):
        assert not o.failed, (name, o.name, o.mode, o.foot, o.capacity_N, rho[knot])

"""The initial guess looks each knot's hand target up in a table (O(M) over the path) instead of
searching the target list in every IK iteration (O(M^2)), and is unchanged by it: every IK
step gets the target the search finds. (Measured when the change was made: the 25 Hz guesses
of wheel, pick_up and hind_foot_lift were bit-for-bit identical before and after.)"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

import roloma.nlp.guess as guess
from roloma.nlp.scenario import resolve
from roloma.planning.pipeline import UNREACHABLE_M
from roloma.task import preset_task


@pytest.mark.parametrize("preset", ["wheel", "reach"])
def test_each_ik_step_gets_the_target_a_search_finds(robots, monkeypatch: pytest.MonkeyPatch, preset: str) -> None:
    """``reach`` has two segments (a knot at their boundary has one target, the later's)."""
    sc = resolve(preset_task(preset, rate_hz=25), robots["anymal_kinova"])
    calls: list[int] = []
    original = guess._ik_step_rows

    def checked(sc_, data, k, target, others=(), swing=None):  # noqa: ANN001, ANN202
        assert target is next((t for t in sc.hand_targets if t.knot == k), None)
        assert others == ()  # one hand: no other end effector's targets
        calls.append(k)
        return original(sc_, data, k, target, others, swing)

    monkeypatch.setattr(guess, "_ik_step_rows", checked)
    q = guess.kinematic_path(sc)
    assert sorted(set(calls)) == list(range(sc.n_knots)) and np.all(np.isfinite(q))
    # the path reaches the targets it was given, within the pipeline's reachability bound
    # (recomputed with Pinocchio's forward kinematics)
    robot = robots["anymal_kinova"]
    hand = robot.frame_id(robot.hand)
    data = robot.model.createData()
    worst = 0.0
    for t in sc.hand_targets:
        pin.framesForwardKinematics(robot.model, data, robot.layout.q_to_pinocchio(q[t.knot]))
        worst = max(worst, float(np.linalg.norm(data.oMf[hand].translation - t.position)))
    assert worst < UNREACHABLE_M


def test_swing_feet_follow_an_arc_from_lift_off_to_touch_down(robots) -> None:
    """The bucket's crawl (four steps at 25 Hz): every swing knot of a landing swing has a
    target on the line from the lift-off to the touch-down target plus a parabola along the
    normal, at the task's swing height on the middle knot (the clearance rows' knot); the
    kinematic path puts the swing feet there (Pinocchio's forward kinematics), and the guess's
    friction violation is a fraction of the foot-jumping guess's (2,092 N)."""
    from roloma.nlp.problem1 import build_problem1
    from roloma.planning import PlanOptions
    from roloma.symbolic import SymbolicDynamics

    robot = robots["anymal_kinova"]
    task = PlanOptions().planning_task(preset_task("bucket", rate_hz=25))
    sc = resolve(task, robot)
    path = guess.swing_path(sc)
    assert np.all(np.isnan(path[sc.schedule]))  # nothing at stance knots
    middles = {(c.foot, c.knot) for c in sc.clearances if c.height_m > 0}
    assert len(middles) == 4
    for foot, k in middles:
        lift = max(j for j in range(k) if sc.schedule[j, foot])
        land = min(j for j in range(k, sc.n_knots) if sc.schedule[j, foot])
        n = sc.normals[foot]
        for j in range(lift + 1, land):
            phi = (j - lift) / (land - lift)
            line = (1 - phi) * sc.foot_targets[lift, foot] + phi * sc.foot_targets[land, foot]
            offset = path[j, foot] - line
            assert np.allclose(offset, (offset @ n) * n, atol=1e-12)  # along the normal only
            assert offset @ n > 0
        assert (path[k, foot] - sc.foot_targets[lift, foot]) @ n == pytest.approx(task.swing_height_m, abs=1e-9)
    q = guess.kinematic_path(sc)
    data = robot.model.createData()
    worst = 0.0
    for k, i in zip(*np.nonzero(~np.isnan(path[:, :, 0]))):
        pin.framesForwardKinematics(robot.model, data, robot.layout.q_to_pinocchio(q[k]))
        worst = max(worst, float(np.linalg.norm(data.oMf[robot.frame_id(robot.feet[i])].translation - path[k, i])))
    assert worst < 1e-3, worst
    problem = build_problem1(task, robot, sym=SymbolicDynamics(robot))
    friction = max(v for name, v in problem.violations(problem.x0).items() if name.startswith("friction/"))
    assert friction < 300.0, friction

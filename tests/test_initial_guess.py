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

    def checked(sc_, data, k, target, others=()):  # noqa: ANN001, ANN202
        assert target is next((t for t in sc.hand_targets if t.knot == k), None)
        assert others == ()  # one hand: no other end effector's targets
        calls.append(k)
        return original(sc_, data, k, target, others)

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

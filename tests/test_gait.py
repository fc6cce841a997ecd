"""Contact schedule generators: the crawl keeps three feet down, steps in its fixed order and
moves the stance by the requested rigid motion; inserted steps split one stance interval."""

from __future__ import annotations

import math

import numpy as np
import pytest

from roloma.errors import TaskError
from roloma.task import CRAWL_ORDER, crawl_gait, insert_step
from roloma.task import Task

FEET = {  # ANYmal's nominal stance [m]
    "LF_FOOT": np.array([0.37, 0.2, 0.0]),
    "LH_FOOT": np.array([-0.37, 0.2, 0.0]),
    "RF_FOOT": np.array([0.37, -0.2, 0.0]),
    "RH_FOOT": np.array([-0.37, -0.2, 0.0]),
}


def _task(gait, rate_hz: float = 100.0) -> Task:
    return Task(name="gait", duration_s=gait.duration_s, rate_hz=rate_hz, stance=gait.stance,
                foot_positions=gait.foot_positions).validate(tuple(FEET))


@pytest.mark.parametrize("displacement, heading_deg", [((-0.24, 0.0), 0.0), ((0.5, 0.1), 0.0), ((0.2, -0.1), 30.0)])
def test_crawl_keeps_three_feet_down_and_moves_the_stance(displacement, heading_deg) -> None:
    gait = crawl_gait(FEET, displacement, heading_deg, step_length_m=0.25)
    schedule = _task(gait).stance_schedule(tuple(FEET))
    assert schedule.sum(axis=1).min() >= 3
    assert (schedule.sum(axis=1) == 3).any()  # it does step
    # the feet end where the rigid motion (heading about the centroid, then displacement) puts them
    center = np.mean([p[:2] for p in FEET.values()], axis=0)
    c, s = math.cos(math.radians(heading_deg)), math.sin(math.radians(heading_deg))
    R = np.array([[c, -s], [s, c]])
    final = gait.final_positions(FEET)
    for foot, p in FEET.items():
        expected = center + np.asarray(displacement) + R @ (p[:2] - center)
        assert np.allclose(final[foot][:2], expected, atol=1e-12)
        assert final[foot][2] == p[2]
        assert np.allclose(gait.foot_positions[foot][-1], final[foot])
    # no step longer than the limit
    assert max(np.linalg.norm(st.end - st.start) for st in gait.steps) <= 0.25 + 1e-12


def test_crawl_steps_in_fixed_order_one_at_a_time() -> None:
    gait = crawl_gait(FEET, (0.6, 0.0), step_length_m=0.2, swing_s=0.5, shift_s=0.3, start_s=0.4, end_s=0.6)
    n_cycles = 3
    assert [st.foot for st in gait.steps] == list(CRAWL_ORDER) * n_cycles
    lifts = np.array([st.lift_s for st in gait.steps])
    touch = np.array([st.touchdown_s for st in gait.steps])
    assert np.allclose(touch - lifts, 0.5)
    assert np.allclose(lifts[1:] - touch[:-1], 0.3)  # the shift pause between steps
    assert lifts[0] == pytest.approx(0.4) and gait.duration_s == pytest.approx(touch[-1] + 0.6)
    # each foot's stance intervals are the complement of its swings
    for foot in FEET:
        ivs = gait.stance[foot]
        assert ivs[0][0] == 0.0 and ivs[-1][1] == pytest.approx(gait.duration_s)
        swings = [(a[1], b[0]) for a, b in zip(ivs, ivs[1:])]
        assert swings == [(st.lift_s, st.touchdown_s) for st in gait.steps if st.foot == foot]
        assert len(gait.foot_positions[foot]) == len(ivs) - 1


def test_crawl_rejects_bad_input() -> None:
    with pytest.raises(TaskError, match="gait.order"):
        crawl_gait(FEET, (0.1, 0.0), order=("LF_FOOT", "LH_FOOT", "RF_FOOT"))
    with pytest.raises(TaskError, match="gait.swing_s"):
        crawl_gait(FEET, (0.1, 0.0), swing_s=0.0)


def test_insert_step_splits_one_stance_interval() -> None:
    stance = {"RH_FOOT": [(0.0, 1.0), (1.5, 4.0)]}
    positions = {"RH_FOOT": [np.array([-0.3, -0.2, 0.0])]}
    new_stance, new_pos = insert_step(stance, positions, "RH_FOOT", 2.0, 2.5, (-0.2, -0.2, 0.0), 4.0)
    assert new_stance["RH_FOOT"] == [(0.0, 1.0), (1.5, 2.0), (2.5, 4.0)]
    assert np.allclose(new_pos["RH_FOOT"][1], [-0.2, -0.2, 0.0]) and np.allclose(new_pos["RH_FOOT"][0], [-0.3, -0.2, 0.0])
    new_stance, new_pos = insert_step({}, {}, "LF_FOOT", 1.0, 1.4, (0.5, 0.2, 0.0), 3.0)
    assert new_stance["LF_FOOT"] == [(0.0, 1.0), (1.4, 3.0)] and len(new_pos["LF_FOOT"]) == 1
    Task(name="t", duration_s=3.0, rate_hz=10, stance=new_stance, foot_positions=new_pos).validate(tuple(FEET))
    with pytest.raises(TaskError, match="stance.RH_FOOT"):
        insert_step(stance, positions, "RH_FOOT", 0.8, 1.2, (0, 0, 0), 4.0)  # across a swing

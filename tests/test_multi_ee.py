"""Several end effectors: targets for a second frame (task text, resolution, certificate) and
Problem 3's SUF objective over several frames (weighted sum, minimum), on TALOS's two grippers.

References: the second gripper's placement from Pinocchio's forward kinematics, the objective
of Problem 3 at its start point recomputed by hand from the warm start's rho, and the
certificate's hand error against a target moved by a known distance.
"""

from __future__ import annotations

from dataclasses import replace

import casadi as ca
import numpy as np
import pinocchio as pin
import pytest

from roloma.certificate import certify
from roloma.errors import FrameNotFound
from roloma.nlp.guess import initial_guess
from roloma.nlp.problem3 import WarmStart, build_problem3
from roloma.nlp.scaling import Scaling
from roloma.nlp.scenario import resolve
from roloma.planning import PlanOptions
from roloma.planning.options import PlanOptionsError
from roloma.planning.pipeline import suf_frames
from roloma.robot import Robot, load_robot
from roloma.symbolic import SymbolicDynamics
from roloma.task import HandSegment, Task, preset_task, task_from_text, task_to_text

LEFT, RIGHT = "gripper_left_base_link", "gripper_right_base_link"


@pytest.fixture(scope="module")
def talos() -> Robot:
    return load_robot("talos")


@pytest.fixture(scope="module")
def sym(talos: Robot) -> SymbolicDynamics:
    return SymbolicDynamics(talos)


def _two_hand_task(**kw: object) -> Task:
    return preset_task("two_hand_wheel", duration_s=0.6, rate_hz=5.0, **kw)


def test_second_frame_segments_round_trip_and_give_their_own_targets() -> None:
    task = preset_task("two_hand_wheel")
    assert task.effector_frames == (RIGHT,)
    again = task_from_text(task_to_text(task))
    assert task_to_text(again) == task_to_text(task)
    assert [s.frame for s in again.hand_segments] == [None, RIGHT]
    targets = task.hand_targets()
    left = [t for t in targets if t.frame is None]
    right = [t for t in targets if t.frame == RIGHT]
    assert len(left) == len(right) == task.n_knots
    # independent geometry: both grips on the rim, opposite across the centre, at every knot
    centre = np.array([0.25, 0.0, 0.85])
    for a, b in zip(left, right):
        assert a.knot == b.knot
        np.testing.assert_allclose(a.position + b.position, 2 * centre, atol=1e-12)
        np.testing.assert_allclose(np.linalg.norm(a.position - centre), 0.42, atol=1e-12)
    # the left grip turns about +x by the sweep, 30 deg, arriving one interval early
    end = left[-1].position - centre
    np.testing.assert_allclose(np.degrees(np.arctan2(end[2], end[1])), 30.0, atol=1e-9)
    # a one-handed task writes no frame key
    assert "frame" not in task_to_text(preset_task("wheel"))


def test_a_second_frame_hold_without_position_stays_where_that_frame_starts(talos: Robot) -> None:
    task = Task(name="hold", robot="talos", duration_s=0.4, rate_hz=10.0,
                hand_segments=(HandSegment(kind="hold", t_start=0.0, t_end=0.4, frame=RIGHT),
                               HandSegment(kind="hold", t_start=0.0, t_end=0.4, frame=LEFT)))
    sc = resolve(task, talos)
    assert sc.effector_frames == (RIGHT,)  # the hand's own name is the hand (frame None)
    model, data = talos.model, talos.model.createData()
    pin.framesForwardKinematics(model, data, talos.layout.q_to_pinocchio(sc.q_init))
    for t in sc.hand_targets:
        frame = RIGHT if t.frame == RIGHT else LEFT
        np.testing.assert_allclose(t.position, data.oMf[model.getFrameId(frame)].translation, atol=1e-15)
    with pytest.raises(FrameNotFound, match="gripper_right_base_link"):
        resolve(replace(task, hand_segments=(replace(task.hand_segments[0], frame="gripper_rigth"),)), talos)


def test_the_certificate_checks_the_second_hand(talos: Robot) -> None:
    sc = resolve(_two_hand_task(), talos)
    guess = initial_guess(sc)
    shift = np.array([0.0, 0.0, 0.03])  # [m]
    moved = tuple(replace(t, position=t.position + shift) if t.frame == RIGHT and t.knot == 2 else t
                  for t in sc.hand_targets)
    args = (talos, guess.q, guess.v, guess.tau, guess.lam, sc.task.dt_s, sc.schedule, sc.foot_targets,
            sc.normals, sc.task.friction_coefficient, sc.task.hand_force)
    base = certify(*args, sc.hand_targets, sc.clearances).violations["hand/position"]
    model, data = talos.model, talos.model.createData()
    pin.framesForwardKinematics(model, data, talos.layout.q_to_pinocchio(guess.q[2]))
    target = next(t for t in moved if t.frame == RIGHT and t.knot == 2).position
    expected = np.linalg.norm(data.oMf[model.getFrameId(RIGHT)].translation - target)
    assert base < 0.005 < expected  # the guess's inverse kinematics reaches the targets to millimetres
    assert certify(*args, moved, sc.clearances).violations["hand/position"] == pytest.approx(expected, abs=1e-12)


def test_suf_frames_options_are_validated(talos: Robot) -> None:
    assert PlanOptions(suf_frames={LEFT: 1, RIGHT: 2.5}).suf_frames == ((LEFT, 1.0), (RIGHT, 2.5))
    assert PlanOptions.from_dict({"suf_frames": {LEFT: 1.0}}).suf_frames == ((LEFT, 1.0),)
    for bad in ({LEFT: 0.0}, {LEFT: float("nan")}, [(LEFT, 1.0), (LEFT, 2.0)], "gripper", [(LEFT,)], {LEFT: True}):
        with pytest.raises(PlanOptionsError, match="suf_frames"):
            PlanOptions(suf_frames=bad)
    with pytest.raises(PlanOptionsError, match="not both"):
        PlanOptions(suf_frame=LEFT, suf_frames={RIGHT: 1.0})
    # default: the hand and every other end effector with targets; one-handed tasks: the hand
    task = _two_hand_task()
    assert suf_frames(task, talos, PlanOptions(problem=3)) == ((LEFT, 1.0), (RIGHT, 1.0))
    assert suf_frames(task, talos, PlanOptions(problem=3, suf_frame=RIGHT)) == ((RIGHT, 1.0),)
    stand = Task(name="stand", robot="talos", duration_s=0.4, rate_hz=10.0)
    assert suf_frames(stand, talos, PlanOptions(problem=3)) == ((LEFT, 1.0),)


@pytest.mark.parametrize("objective", ["sum", "min"])
def test_problem3_objective_over_two_frames(talos: Robot, sym: SymbolicDynamics, objective: str) -> None:
    """At the start point (gains zero, no regularization) the objective is the weighted sum of
    the frames' rho, or the floor under the weighted rho plus a share of that sum."""
    task = _two_hand_task()
    sc = resolve(task, talos)
    N = sc.n_intervals
    rho_left, rho_right = np.linspace(10.0, 20.0, N), np.linspace(30.0, 25.0, N)  # [N]
    zeros = np.zeros((N, 3 * len(talos.feet), 3))
    warm = WarmStart(initial_guess(sc), rho_left, zeros, others=((rho_right, zeros),))
    weights = ((LEFT, 2.0), (RIGHT, 0.5))
    p = build_problem3(task, talos, warm, sym=sym, frames=weights, regularization=0.0, smoothness=0.0,
                       objective=objective)
    assert p.suf_frames == weights
    names = {b.name for b in p.blocks}
    assert {"suf", f"suf/{RIGHT}"} <= names
    scaling = Scaling.of(talos)
    f = float(ca.Function("f", [p.x], [p.assembled().f])(p.x0))
    weighted = 2.0 * rho_left + 0.5 * rho_right
    if objective == "sum":
        expected = -weighted.sum() / scaling.rho_scale_N
    else:
        floor = min(2.0 * rho_left.min(), 0.5 * rho_right.min())
        expected = -(scaling.floor_sum_share * weighted.sum() + N * floor) / scaling.rho_scale_N
        viol = p.violations(p.x0)
        assert viol["suf/floor"] == 0.0 and viol["suf/floor/1"] == 0.0
    assert f == pytest.approx(expected, rel=1e-12)
    # the second frame's rows are the first frame's rows written for the right gripper
    one = build_problem3(task, talos, WarmStart(warm.guess, rho_right, zeros), sym=sym, frame=RIGHT,
                         regularization=0.0, smoothness=0.0)
    x_one = one.x0.copy()
    viol_two, viol_one = p.violations(p.x0), one.violations(x_one)
    for name, value in viol_one.items():
        if name.startswith("suf/") and name != "suf/floor":
            assert viol_two[f"suf/{RIGHT}" + name[3:]] == pytest.approx(value, rel=1e-9, abs=1e-12)

"""Loco-manipulation presets: the bucket pull while crawling and the gate on a ramp solve with
Problem 1 and pass the certificate; swing feet clear the ground, stance feet stay on the ramp
plane and their forces in its friction pyramid (all re-checked with Pinocchio here)."""

from __future__ import annotations

import numpy as np
import pytest

from roloma.nlp.scenario import resolve
from roloma.planning import PlanOptions, plan
from roloma.task import preset_task
from roloma.suf import analyze_trajectory
from roloma.suf.friction import friction_rows

RATE_HZ = 10.0  # keeps each solve to seconds; 50 Hz figures: the README's benchmark table




@pytest.fixture(scope="module")
def bucket_plan(robot, sym):
    return plan(preset_task("bucket", rate_hz=RATE_HZ), robot, options=PlanOptions(), sym=sym)


@pytest.fixture(scope="module")
def gate_plan(robot, sym):
    return plan(preset_task("gate_ramp", rate_hz=RATE_HZ), robot, options=PlanOptions(), sym=sym)


def test_bucket_solves_and_walks_backward(bucket_plan, robot) -> None:
    result = bucket_plan
    assert result.success, result.failure_reason()
    assert result.certificate.passed, result.certificate.format()
    traj, sc = result.trajectory, result.problem.scenario
    assert sc.schedule.sum(axis=1).min() == 3  # it steps, one foot at a time
    # every foot ends where the gait put it, the base moved backward, the handle 0.5 m
    task = sc.task
    feet_start, feet_end = robot.foot_positions(sc.q_init), robot.foot_positions(traj.q[-1])
    for i, foot in enumerate(robot.feet):  # the preset steps by offsets from the initial stance
        assert np.allclose(feet_end[i], feet_start[i] + task.foot_offsets[foot][-1], atol=1e-6)
    lay = robot.layout
    assert traj.q[-1][lay.base_position][0] - traj.q[0][lay.base_position][0] < -0.15
    hand = [robot.frame_placement(q, robot.hand).translation for q in traj.q]
    assert hand[0][0] - hand[-1][0] == pytest.approx(task.params["pull_m"], abs=1e-6)


def test_bucket_swing_feet_stay_above_the_ground(bucket_plan, robot) -> None:
    traj, sc = bucket_plan.trajectory, bucket_plan.problem.scenario
    heights = np.array([robot.foot_positions(q)[:, 2] for q in traj.q])  # Pinocchio FK [m]
    swing = ~sc.schedule
    assert np.all(heights[swing] >= -1e-6)
    assert np.all(np.abs(heights[sc.schedule]) <= 1e-6)  # stance feet on the floor
    for c in sc.clearances:
        if c.height_m > 0:  # mid-swing knots: lifted by the swing height
            assert heights[c.knot, c.foot] >= c.height_m - 1e-6
    assert np.all(traj.contact_forces[~sc.interval_stance] == 0)


def test_gate_on_ramp_feet_on_the_plane_forces_in_its_pyramid(gate_plan, robot) -> None:
    result = gate_plan
    assert result.success, result.failure_reason()
    traj, sc = result.trajectory, result.problem.scenario
    n = sc.task.ground_normal
    assert np.degrees(np.arccos(n[2])) == pytest.approx(12.0)
    # the initial configuration already stands on the plane (n . p = 0), and so does every
    # stance foot of the solution (Pinocchio FK)
    assert np.abs(robot.foot_positions(sc.q_init) @ n).max() < 1e-9
    for k, q in enumerate(traj.q):
        on = robot.foot_positions(q) @ n
        assert np.abs(on[sc.schedule[k]]).max() < 1e-6
    A = friction_rows(n, sc.task.friction_coefficient)  # recomputed, about the plane's normal
    margins = np.einsum("rc,kfc->kfr", A, traj.contact_forces)
    assert margins.max() <= 1e-6
    # friction carries the weight's component along the ramp: over the motion (at rest at both
    # ends) the feet's mean total force along the slope is m g sin(pitch)
    slope = np.array([n[2], 0.0, -n[0]])  # unit tangent rising along +x
    along = (traj.contact_forces.sum(axis=1) @ slope).mean()
    mg = robot.mass_kg * 9.81
    assert along == pytest.approx(mg * np.sin(np.radians(12.0)), rel=0.05)


def test_flat_ground_initial_configuration_is_unchanged(robot) -> None:
    sc = resolve(preset_task("wheel", rate_hz=5), robot)
    assert np.array_equal(sc.q_init, robot.q_nominal)


@pytest.mark.slow
def test_problem3_beats_the_baseline_while_stepping(bucket_plan, robot, sym) -> None:
    task = preset_task("bucket", rate_hz=RATE_HZ)
    robust = plan(task, robot, PlanOptions(problem=3), sym=sym, baseline=bucket_plan)
    assert robust.success, robust.failure_reason()
    rho_b = analyze_trajectory(robot, bucket_plan.trajectory).frames[robot.hand].rho
    rho_p = analyze_trajectory(robot, robust.trajectory).frames[robot.hand].rho
    assert rho_p.mean() > 1.05 * rho_b.mean()
    four = robust.problem.scenario.interval_stance.all(axis=1)
    assert rho_p[~four].mean() < rho_p[four].mean()  # the SUF dips while a foot is up (Fig. 9)

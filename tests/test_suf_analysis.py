"""Trajectory-level SUF analysis: frames, leg faults, failures, processes, timing."""

from __future__ import annotations

import numpy as np
import pytest

from roloma.errors import FrameNotFound
from roloma.suf import SufError, TrajectoryRobotMismatch, analyze_trajectory, suf_at_knot
from roloma.suf.testing import random_knots_trajectory, random_static_knot, static_trajectory



@pytest.fixture(scope="module")
def traj(robot):
    rng = np.random.default_rng(21)
    traj = random_knots_trajectory(robot, [random_static_knot(robot, rng) for _ in range(8)])
    schedule = traj.contact_schedule.copy()
    schedule[3, 3] = False  # RH foot in swing at knot 3 (interval 3 uses knot 3's flags)
    traj.contact_schedule = schedule
    return traj


def test_frames_match_single_knot_solves(robot, traj):
    frames = [robot.hand, "base", "LF_KFE"]
    result = analyze_trajectory(robot, traj, frames=frames)
    assert list(result.frames) == frames
    for frame in frames:
        fs = result.frames[frame]
        assert fs.rho.shape == (8,) and fs.Kb_lambda.shape == (8, 12, 3)
        for k in (0, 3):
            ref = suf_at_knot(robot, traj.q[k], traj.tau[k], traj.contact_forces[k],
                              stance=traj.contact_schedule[k], frame=frame)
            assert fs.rho[k] == pytest.approx(ref.rho, rel=1e-9)
            assert fs.limiting[k] == ref.limiting
    assert np.all(result.frames[robot.hand].Kb_lambda[3, 9:12] == 0.0)


def test_leg_faults(robot, traj):
    result = analyze_trajectory(robot, traj, leg_faults=True)
    rho = result.frames[robot.hand].rho
    assert set(result.leg_faults) == set(robot.feet)
    for foot, fault in result.leg_faults.items():
        assert np.all(fault <= rho + 1e-7)
    # A foot in swing has no gains to lose: its fault changes nothing at that knot.
    assert result.leg_faults["RH_FOOT"][3] == rho[3]
    ranking = result.leg_importance()
    assert [d for _, d in ranking] == sorted((d for _, d in ranking), reverse=True)
    assert "leg that matters most" in result.format_table()


def test_failed_knots_are_reported_not_hidden(robot, traj):
    bad = random_knots_trajectory(robot, [(traj.q[k], traj.tau[k], traj.contact_forces[k]) for k in range(4)])
    tau = bad.tau.copy()
    tau[2, 5] = -(robot.tau_max[5] + 1.0)
    bad.tau = tau
    fs = analyze_trajectory(robot, bad).frames[robot.hand]
    assert list(fs.failed) == [2] and fs.status[2] == "InfeasibleKnot"
    assert np.all(np.isfinite(fs.rho[[0, 1, 3]]))
    assert "knot 2: InfeasibleKnot" in analyze_trajectory(robot, bad).format_table()


def test_two_processes_give_the_same_numbers(robot, traj):
    serial = analyze_trajectory(robot, traj, leg_faults=True)
    forked = analyze_trajectory(robot, traj, leg_faults=True, processes=2)
    assert forked.processes == 2
    np.testing.assert_array_equal(serial.frames[robot.hand].rho, forked.frames[robot.hand].rho)
    for foot in robot.feet:
        np.testing.assert_array_equal(serial.leg_faults[foot], forked.leg_faults[foot])


def test_two_threads_give_the_same_numbers(robot, traj):
    serial = analyze_trajectory(robot, traj, leg_faults=True, threads=1)
    threaded = analyze_trajectory(robot, traj, leg_faults=True, threads=2)
    assert (serial.threads, threaded.threads) == (1, 2)
    fs, ft = serial.frames[robot.hand], threaded.frames[robot.hand]
    np.testing.assert_array_equal(fs.rho, ft.rho)
    np.testing.assert_array_equal(fs.Kb_tau, ft.Kb_tau)
    assert list(fs.limiting) == list(ft.limiting)
    for foot in robot.feet:
        np.testing.assert_array_equal(serial.leg_faults[foot], threaded.leg_faults[foot])
    with pytest.raises(SufError, match="threads"):
        analyze_trajectory(robot, traj, threads=0)


def test_default_threads():
    from roloma.suf.analysis import MIN_KNOTS_PER_THREAD, default_threads

    assert default_threads(MIN_KNOTS_PER_THREAD - 1) == 1
    assert default_threads(400) <= 2


def test_names_are_checked(robot, traj):
    with pytest.raises(FrameNotFound):
        analyze_trajectory(robot, traj, frames=["no_such_frame"])
    swapped = random_knots_trajectory(robot, [(traj.q[0], traj.tau[0], traj.contact_forces[0])])
    names = list(swapped.joint_names)
    names[0], names[1] = names[1], names[0]
    swapped.joint_names = tuple(names)
    with pytest.raises(TrajectoryRobotMismatch, match="another order"):
        analyze_trajectory(robot, swapped)


def test_400_knot_timing(robot):
    """4 s at 100 Hz: 400 SOCPs. Prints the timing (measured figures: docs/perf-notes.md)."""
    traj = static_trajectory(robot, n_knots=401)
    result = analyze_trajectory(robot, traj)
    t = result.timings_s
    print(f"\n400 knots: total {t['total']:.3f} s, SOCP {t['socp']:.3f} s "
          f"({1e3 * t['socp'] / 400:.3f} ms/knot), Jacobians {t['jacobians']:.3f} s")
    assert np.allclose(result.frames[robot.hand].rho, result.frames[robot.hand].rho[0])
    assert t["total"] < 10.0  # regression guard only; the target is well under 0.25 s

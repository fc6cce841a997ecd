"""``roloma analyze`` without ``--frame``: every SUF frame the file records (the hand, the
task's other end effectors, the frames Problem 3 maximized), each against SOCPs solved here one
frame at a time, or against the optimizer's SUF Problem 3 stored."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from roloma.__main__ import main
from roloma.commands.analyze import default_frames
from roloma.robot import load_robot
from roloma.suf import analyze_trajectory
from roloma.trajectory import load_trajectory, save_trajectory

LEFT, RIGHT = "gripper_left_base_link", "gripper_right_base_link"  # TALOS's grippers
HAND, WRIST = "j2s6s200_end_effector", "j2s6s200_link_6"  # ANYmal + Kinova
#: Same SOCPs solved twice: equal to solver noise [N].
SAME_SOCP_TOL_N = 1e-9
#: The optimizer's SUF against the SOCPs on its result [relative] (a converged plan).
OPTIMIZER_RTOL = 1e-4


def test_two_handed_plan_is_analysed_at_both_grippers(tmp_path: Path) -> None:
    """TALOS turning the wheel with both hands (Problem 1, 10 knots, about 5 s)."""
    task = tmp_path / "two_hands.toml"
    task.write_text('preset = "two_hand_wheel"\nrate_hz = 10\n[params]\nduration_s = 1.0\nsweep_deg = 20.0\n')
    out = tmp_path / "p1.h5"
    assert main(["plan", str(task), "--quiet", "--out", str(out)]) == 0
    assert default_frames(load_trajectory(out)) == [LEFT, RIGHT]
    assert main(["analyze", str(out), "--quiet"]) == 0
    traj = load_trajectory(out)
    robot = load_robot(traj.robot)
    for frame in (LEFT, RIGHT):
        alone = analyze_trajectory(robot, traj, frames=[frame]).frames[frame].rho
        assert np.all(alone > 0)
        np.testing.assert_allclose(traj.extras[f"suf/{frame}/rho"], alone, rtol=0, atol=SAME_SOCP_TOL_N)


def test_problem3_frames_are_analysed_against_the_optimizers_suf(tmp_path: Path) -> None:
    """Problem 3 at the wrist only (a quarter wheel turn at 5 Hz): analyze re-computes the
    wrist's SUF from ``rho_optimizer`` alone (the analysed SUF removed) and adds the hand's."""
    task = tmp_path / "wheel.toml"
    task.write_text('preset = "wheel"\nrate_hz = 5\n[params]\nduration_s = 1.0\nsweep_deg = 90.0\n')
    planned = tmp_path / "p3.h5"
    assert main(["plan", str(task), "--problem", "3", "--suf-frame", WRIST, "--quiet", "--out", str(planned)]) == 0
    traj = load_trajectory(planned)
    assert {k for k in traj.extras if k.startswith("suf/")} >= {f"suf/{WRIST}/rho", f"suf/{WRIST}/rho_optimizer"}
    traj.extras = {k: v for k, v in traj.extras.items() if not (k.startswith("suf/") and k.endswith("/rho"))}
    stripped = save_trajectory(traj, tmp_path / "stripped.h5")
    assert default_frames(load_trajectory(stripped)) == [HAND, WRIST]
    assert main(["analyze", str(stripped), "--quiet"]) == 0
    analysed = load_trajectory(stripped)
    rho_opt = analysed.extras[f"suf/{WRIST}/rho_optimizer"]
    rho = analysed.extras[f"suf/{WRIST}/rho"]
    assert np.max(np.abs(rho - rho_opt) / rho_opt) < OPTIMIZER_RTOL
    hand = analyze_trajectory(load_robot(analysed.robot), analysed, frames=[HAND]).frames[HAND].rho
    np.testing.assert_allclose(analysed.extras[f"suf/{HAND}/rho"], hand, rtol=0, atol=SAME_SOCP_TOL_N)

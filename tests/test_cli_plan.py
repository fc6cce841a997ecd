"""``roloma plan`` / ``roloma compare``: files written only for certified successes."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from roloma.__main__ import main
from roloma.trajectory import load_trajectory


def test_plan_writes_a_certified_trajectory(tmp_path: Path, capsys) -> None:
    out = tmp_path / "wheel.h5"
    assert main(["plan", "wheel", "--rate", "5", "--quiet", "--out", str(out)]) == 0
    traj = load_trajectory(out)
    assert traj.success and traj.problem == 1 and traj.certificate["passed"]
    assert traj.n_knots == 21
    assert max(traj.certificate["violations"][g] for g in ("dynamics/base", "dynamics/joints")) <= 1e-6
    assert "certificate (PASS" in capsys.readouterr().out


def test_plan_with_free_feet_certifies_the_chosen_locations(tmp_path: Path, capsys) -> None:
    out = tmp_path / "reach.h5"
    assert main(["plan", "reach", "--rate", "5", "--optimize-feet", "0.1", "--quiet", "--out", str(out)]) == 0
    traj = load_trajectory(out)
    assert traj.success and traj.certificate["violations"]["feet/box"] <= 1e-6
    xy = np.asarray(traj.extras["feet_xy"]).reshape(-1, 2)
    from roloma.robot import load_robot

    robot = load_robot()
    for q in traj.q:  # Pinocchio FK (roloma configurations): feet at the chosen spots
        assert np.allclose(robot.foot_positions(q)[:, :2], xy, atol=1e-6)
    code = main(["plan", "reach", "--rate", "5", "--optimize-feet", "--problem", "3", "--suf-objective", "min",
                 "--quiet", "--out", str(tmp_path / "min.h5")])
    assert code != 0 and "foot_box_m" in capsys.readouterr().err
    assert not (tmp_path / "min.h5").exists()


def test_failed_plan_is_reported_and_not_written(tmp_path: Path, capsys) -> None:
    task = tmp_path / "far.toml"
    task.write_text('preset = "wheel"\nrate_hz = 5\n[params]\ncenter = [3.0, 0.0, 0.7]\nduration_s = 1.0\n')
    out = tmp_path / "far.h5"
    assert main(["plan", str(task), "--quiet", "--out", str(out), "--keep-failed"]) == 1
    text = capsys.readouterr().out
    assert "FAILED" in text and "hand/position" in text
    assert not out.exists()
    failed = load_trajectory(out.with_suffix(".failed.h5"))
    assert failed.success is False


def test_compare_writes_both_plans_and_the_plot(tmp_path: Path, capsys) -> None:
    short = tmp_path / "wheel.toml"  # a quarter turn in 1 s keeps the test fast
    short.write_text('preset = "wheel"\nrate_hz = 5\n[params]\nduration_s = 1.0\nsweep_deg = 90.0\n')
    assert main(["compare", str(short), "--out", str(tmp_path), "--no-exact"]) == 0
    text = capsys.readouterr().out
    assert "baseline" in text and "proposed" in text and "mean SUF increase" in text
    base = load_trajectory(tmp_path / "wheel_baseline.h5")
    prop = load_trajectory(tmp_path / "wheel_proposed.h5")
    hand = base.hand_frame
    assert np.all(prop.extras[f"suf/{hand}/rho"] >= base.extras[f"suf/{hand}/rho"] - 1e-6)
    assert (tmp_path / "wheel_suf.png").stat().st_size > 1000

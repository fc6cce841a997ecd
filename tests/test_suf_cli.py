"""``roloma analyze``: outputs in the file, and clear errors for bad files."""

from __future__ import annotations

import h5py
import numpy as np
import pytest

from roloma.__main__ import main
from roloma.suf.testing import static_trajectory
from roloma.trajectory import load_trajectory, save_trajectory



@pytest.fixture
def traj_file(robot, tmp_path):
    traj = static_trajectory(robot, n_knots=5)
    schedule = traj.contact_schedule.copy()
    schedule[1, 0] = False  # LF in swing at knot 1
    traj.contact_schedule = schedule
    return save_trajectory(traj, tmp_path / "traj.h5")


def test_analyze_writes_results(robot, traj_file, tmp_path, capsys):
    out = tmp_path / "copy.h5"
    # LF carries force while in swing at knot 1 (a hand-made file): refused unless trusted
    assert main(["analyze", str(traj_file)]) == 2
    assert "swing force" in capsys.readouterr().err
    code = main(["analyze", str(traj_file), "--frame", robot.hand, "--frame", "base", "--leg-faults",
                 "--exact", "--out", str(out), "--trust-file"])
    assert code == 0
    table = capsys.readouterr().out
    assert "min [N]" in table and "friction/" in table and "ms per SOCP" in table
    with h5py.File(traj_file, "r") as f:
        assert "suf" not in f  # --out leaves the input alone
    traj = load_trajectory(out)
    hand = f"suf/{robot.hand}"
    assert traj.extras[f"{hand}/rho"].shape == (4,)
    assert traj.extras[f"{hand}/rho"][0] == pytest.approx(43.8, abs=0.05)
    assert traj.extras[f"{hand}/exact"][0] == pytest.approx(58.2, abs=0.05)
    assert np.all(traj.extras[f"{hand}/exact"] >= traj.extras[f"{hand}/rho"] - 1e-6)
    k_lambda = traj.extras[f"{hand}/K_lambda"]
    assert k_lambda.shape == (4, 12, 3) and np.all(k_lambda[1, 0:3] == 0.0)
    status = list(traj.extras[f"{hand}/status"])
    limiting = list(traj.extras["suf/base/limiting"])
    assert status == ["Solved"] * 4 and all(name.startswith(("friction/", "torque/")) for name in limiting)
    for foot in robot.feet:
        assert traj.extras[f"suf/leg_fault/{foot}/rho"].shape == (4,)
    # Analysing the written file again (in place) keeps and rewrites the string datasets.
    assert main(["analyze", str(out), "--trust-file"]) == 0
    again = load_trajectory(out)
    assert f"suf/base/limiting" in again.extras and f"{hand}/exact" in again.extras


def _tamper(path, edit):
    with h5py.File(path, "r+") as f:
        edit(f)


@pytest.mark.parametrize(
    "edit, message",
    [
        (lambda f: f.__delitem__("tau"), "dataset 'tau' is missing"),
        (lambda f: (f.__delitem__("tau"), f.create_dataset("tau", data=np.zeros((4, 5)))), "'tau' has shape (4, 5)"),
        (lambda f: f["q_mrp"].__setitem__((2, 7), np.nan), "'q' contains NaN"),
        (lambda f: f.attrs.__setitem__("robot", "robot_that_does_not_exist"), "unknown robot"),
        (lambda f: f.attrs.__setitem__("robot", ""), "attribute 'robot' is empty"),
        (lambda f: (f.__delitem__("foot_frames"),
                    f.create_dataset("foot_frames", data=["LF_FOOT", "LH_FOOT", "RF_FOOT", "TOE"],
                                     dtype=h5py.string_dtype())), "unknown frame 'TOE'"),
        (lambda f: (f.__delitem__("joint_names"),
                    f.create_dataset("joint_names", data=[f"j{i}" for i in range(18)], dtype=h5py.string_dtype())),
         "joint_names do not match"),
    ],
    ids=["missing", "shape", "nan", "robot", "no-robot", "foot", "joints"],
)
def test_bad_files_give_clear_errors(traj_file, edit, message, capsys):
    _tamper(traj_file, edit)
    assert main(["analyze", str(traj_file)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("roloma analyze: error:") and message in err


def test_unknown_frame_lists_valid_ones(traj_file, capsys):
    assert main(["analyze", str(traj_file), "--frame", "elbow", "--trust-file"]) == 2
    err = capsys.readouterr().err
    assert "unknown frame 'elbow'" in err and "LF_FOOT" in err

"""Trajectory files: round trip, analysis groups kept or dropped, strings, atomic writes."""

from __future__ import annotations

from pathlib import Path

import h5py
import numpy as np
import pytest

from roloma.errors import TrajectoryFileError
from roloma.suf.testing import static_trajectory
from roloma.trajectory import load_trajectory, save_trajectory


@pytest.fixture()
def traj(robots):
    return static_trajectory(robots["anymal_kinova"], n_knots=4)


def test_round_trip_keeps_every_field(traj, tmp_path: Path) -> None:
    traj.extras = {"suf/hand/rho": np.array([1.0, 2.0, 3.0]),
                   "suf/hand/limiting": np.array(["friction/LF_FOOT/+t", "torque/LF_KFE/upper", ""], dtype=object)}
    path = save_trajectory(traj, tmp_path / "t.h5")
    back = load_trajectory(path)
    for name in ("t", "q", "v", "tau", "contact_forces", "contact_schedule", "contact_normals", "hand_force"):
        assert np.array_equal(getattr(back, name), getattr(traj, name)), name
    assert back.foot_frames == traj.foot_frames and back.joint_names == traj.joint_names
    assert list(back.extras["suf/hand/limiting"]) == ["friction/LF_FOOT/+t", "torque/LF_KFE/upper", ""]
    # the Pinocchio-convention q has a unit quaternion that maps back to the MRP
    with h5py.File(path) as f:
        q_pin = f["q"][()]
    assert np.allclose(np.linalg.norm(q_pin[:, 3:7], axis=1), 1.0)
    # a read-back file (strings as str objects) can be written again
    save_trajectory(back, tmp_path / "again.h5")
    assert list(load_trajectory(tmp_path / "again.h5").extras["suf/hand/limiting"])[1] == "torque/LF_KFE/upper"
    assert not list(tmp_path.glob(".*.tmp"))  # no temporary files left behind


def test_analysis_groups_survive_only_unchanged_data(traj, tmp_path: Path) -> None:
    path = tmp_path / "t.h5"
    traj.extras = {"suf/hand/rho": np.array([1.0, 2.0, 3.0])}
    save_trajectory(traj, path)
    traj.extras = {}
    save_trajectory(traj, path)  # same data: the analysis stays
    assert "suf/hand/rho" in load_trajectory(path).extras
    traj.tau = traj.tau + 1.0
    save_trajectory(traj, path)  # new data: the old analysis is stale and dropped
    assert "suf/hand/rho" not in load_trajectory(path).extras


def test_bad_files_name_the_problem(traj, tmp_path: Path) -> None:
    path = save_trajectory(traj, tmp_path / "t.h5")
    with h5py.File(path, "r+") as f:
        del f["contact_forces"]
    with pytest.raises(TrajectoryFileError, match="'contact_forces' is missing"):
        load_trajectory(path)
    (tmp_path / "junk.h5").write_text("not hdf5")
    with pytest.raises(TrajectoryFileError, match="not a readable HDF5"):
        load_trajectory(tmp_path / "junk.h5")
    traj.q[1, 0] = np.nan
    with pytest.raises(TrajectoryFileError, match="'q' contains NaN"):
        save_trajectory(traj, tmp_path / "nan.h5")
    assert not (tmp_path / "nan.h5").exists()  # nothing half-written


def test_the_robot_named_in_a_file(traj, robots, tmp_path: Path) -> None:
    from dataclasses import replace

    from roloma.trajectory import load_trajectory_robot

    back = load_trajectory(save_trajectory(traj, tmp_path / "t.h5"))
    cache: dict = {}
    robot = load_trajectory_robot(back, tmp_path / "t.h5", cache=cache)
    assert robot.name == back.robot == "anymal_kinova"
    assert robot.joint_names == robots["anymal_kinova"].joint_names == back.joint_names
    assert load_trajectory_robot(back, cache=cache) is robot  # loaded once per name
    with pytest.raises(TrajectoryFileError, match=r"t\.h5: attribute 'robot' is empty"):
        load_trajectory_robot(replace(back, robot=""), tmp_path / "t.h5")

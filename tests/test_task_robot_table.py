"""A ``[robot]`` table in a task file: the task file alone names its robot (Unitree Go1 from
example-robot-data, which roloma does not ship), read, written back and planned from the CLI.

References: the model built from the table against a Pinocchio model loaded here from the same
URDF (mass, joints, the SRDF's standing pose); the planned trajectory's dynamics re-evaluated
with Pinocchio (RNEA minus the contact forces through Pinocchio's Jacobians).
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from roloma.errors import TaskError
from roloma.robot import load_robot
from roloma.robots import example_robot_data_dir, is_robot_text
from roloma.task import load_task, task_from_text, task_to_text
from roloma.trajectory import load_trajectory, load_trajectory_robot

#: The standing task with its robot inline; the SRDF is given relative to the task file.
TASK_WITH_ROBOT = """\
name = "go1_stand_inline"
duration_s = 0.6
rate_hz = 10.0

[robot]
name = "go1"
urdf = "package://go1_description/urdf/go1.urdf"
srdf = "go1.srdf"
nominal_state = "standing"
feet = ["FL_foot", "RL_foot", "FR_foot", "RR_foot"]
end_effectors = []

[robot.nominal]
FL_calf_joint = -1.6
"""

#: Dynamics residual allowed in the re-evaluation [N, N m] (the certificate's tolerance).
DYNAMICS_TOL = 1e-6
GRAVITY = 9.81


@pytest.fixture()
def task_dir(tmp_path: Path) -> Path:
    shutil.copy(example_robot_data_dir() / "go1_description" / "srdf" / "go1.srdf", tmp_path / "go1.srdf")
    (tmp_path / "stand.toml").write_text(TASK_WITH_ROBOT)
    return tmp_path


def test_the_robot_table_is_the_robot(task_dir: Path, tmp_path: Path) -> None:
    task = load_task(task_dir / "stand.toml")
    assert is_robot_text(task.robot) and "go1" in repr(task) and "\n" not in repr(task)
    robot = load_robot(task.robot)
    urdf = example_robot_data_dir() / "go1_description" / "urdf" / "go1.urdf"
    model = pin.buildModelFromUrdf(str(urdf), pin.JointModelFreeFlyer())
    assert robot.name == "go1" and robot.feet == ("FL_foot", "RL_foot", "FR_foot", "RR_foot")
    assert robot.n_joints == model.nv - 6 and robot.hand == "base"
    assert robot.mass_kg == pytest.approx(sum(inertia.mass for inertia in model.inertias), rel=1e-12)
    pin.loadReferenceConfigurations(model, str(task_dir / "go1.srdf"), False)
    q_ref = np.array(model.referenceConfigurations["standing"])
    q_ref[model.joints[model.getJointId("FL_calf_joint")].idx_q] = -1.6  # the table's [robot.nominal]
    np.testing.assert_allclose(robot.q_nominal[robot.layout.joints], q_ref[7:], atol=1e-15)
    # the text written back has the table, not a robot name, and reads back to the same task
    text = task_to_text(task)
    assert "\n[robot]\n" in text and "\n[robot.nominal]\n" in text and "\nrobot = " not in text
    again = task_from_text(text, base_dir=tmp_path / "elsewhere")  # paths are absolute now
    assert again.robot == task.robot and task_to_text(again) == text


def test_a_bad_robot_table_names_its_field(task_dir: Path) -> None:
    (task_dir / "bad.toml").write_text(TASK_WITH_ROBOT.replace('srdf = "go1.srdf"', 'srdf = "missing.srdf"'))
    with pytest.raises(TaskError) as info:
        load_task(task_dir / "bad.toml")
    assert info.value.field == "robot.srdf" and "missing.srdf" in str(info.value)
    (task_dir / "bad.toml").write_text(TASK_WITH_ROBOT.replace("end_effectors = []", "hands = []"))
    with pytest.raises(TaskError) as info:
        load_task(task_dir / "bad.toml")
    assert info.value.field == "robot.hands" and "end_effectors" in str(info.value)


def test_the_cli_plans_a_task_file_with_its_robot_table(task_dir: Path) -> None:
    env = {**os.environ, "OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1"}
    run = subprocess.run([sys.executable, "-m", "roloma", "plan", "stand.toml", "--no-compile", "--quiet",
                          "--out", "go1.h5"], cwd=task_dir, env=env, capture_output=True, text=True, timeout=300)
    assert run.returncode == 0, run.stdout + run.stderr
    assert "certificate (PASS" in run.stdout
    traj = load_trajectory(task_dir / "go1.h5")
    assert traj.success and is_robot_text(traj.robot) and "[robot]" in traj.task_text
    robot = load_trajectory_robot(traj)  # the file alone gives the robot back
    assert robot.name == "go1"
    model, data = robot.model, robot.model.createData()
    h = float(traj.t[1] - traj.t[0])
    for k in range(traj.t.shape[0] - 1):
        q_pin = robot.layout.q_to_pinocchio(traj.q[k])
        tau = pin.rnea(model, data, q_pin, traj.v[k], (traj.v[k + 1] - traj.v[k]) / h).copy()
        pin.computeJointJacobians(model, data, q_pin)
        pin.framesForwardKinematics(model, data, q_pin)
        for i, foot in enumerate(traj.foot_frames):
            tau -= pin.getFrameJacobian(model, data, model.getFrameId(foot), pin.LOCAL_WORLD_ALIGNED)[:3].T \
                @ traj.contact_forces[k, i]
        assert np.abs(tau[:6]).max() < DYNAMICS_TOL
        np.testing.assert_allclose(tau[6:], traj.tau[k], atol=DYNAMICS_TOL)
    np.testing.assert_allclose(traj.contact_forces[:, :, 2].sum(axis=1), robot.mass_kg * GRAVITY, rtol=1e-3)
    # the analysis finds the robot in the file too
    run = subprocess.run([sys.executable, "-m", "roloma", "analyze", "go1.h5"], cwd=task_dir, env=env,
                         capture_output=True, text=True, timeout=300)
    assert run.returncode == 0, run.stdout + run.stderr
    assert "warning" not in run.stderr

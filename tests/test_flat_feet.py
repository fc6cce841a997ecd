"""Flat feet as four corner contacts sharing one stance schedule, on the TALOS humanoid.

References: the sole's corners computed here from the sole frame's placement (Pinocchio), the
symbolic dynamics against Pinocchio to 1e-9 with the corner frames among the force frames, and
the planned standing trajectory's dynamics and friction re-evaluated with Pinocchio and NumPy.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from roloma.checks import check_symbolic_dynamics
from roloma.errors import RobotFileError, TaskError
from roloma.nlp.scenario import resolve
from roloma.planning import PlanOptions, plan
from roloma.robot import Robot, load_robot
from roloma.robots import read_robot_file
from roloma.solve import SolverOptions
from roloma.task import Task, load_task

ROOT = Path(__file__).resolve().parents[1]
SOLE_LENGTH_M, SOLE_WIDTH_M = 0.20, 0.10
DYNAMICS_TOL = 1e-6
GRAVITY = 9.81


@pytest.fixture(scope="module")
def talos() -> Robot:
    return load_robot("talos")


def test_corners_are_at_the_sole_corners(talos: Robot) -> None:
    assert talos.n_joints == 28 and len(talos.feet) == 8
    assert [f.name for f in talos.flat_feet] == ["left_foot", "right_foot"]
    assert "gripper_left_joint" not in talos.joint_names and "head_1_joint" not in talos.joint_names
    rng = np.random.default_rng(1)
    model, data = talos.model, talos.model.createData()
    for _ in range(5):
        q = talos.q_nominal.copy()
        q[talos.layout.joints] += rng.uniform(-0.3, 0.3, talos.n_joints)
        pin.framesForwardKinematics(model, data, talos.layout.q_to_pinocchio(q))
        for foot, sole in (("left_foot", "left_sole_link"), ("right_foot", "right_sole_link")):
            M = data.oMf[model.getFrameId(sole)]
            for tag, sx, sy in (("toe_left", 1, 1), ("heel_left", -1, 1), ("toe_right", 1, -1), ("heel_right", -1, -1)):
                expected = M.translation + M.rotation @ np.array([sx * SOLE_LENGTH_M / 2, sy * SOLE_WIDTH_M / 2, 0.0])
                np.testing.assert_allclose(talos.frame_placement(q, f"{foot}_{tag}").translation, expected, atol=1e-14)
    # the nominal pose stands on z = 0 with both soles flat
    np.testing.assert_allclose(talos.foot_positions(talos.q_nominal)[:, 2], 0.0, atol=1e-12)


def test_symbolic_dynamics_with_corner_forces_match_pinocchio(talos: Robot) -> None:
    report = check_symbolic_dynamics(talos, samples=10)
    assert report.passed, report.format()
    assert max(report.errors().values()) < 1e-9


def test_a_flat_foot_in_the_task_is_its_four_corners(talos: Robot) -> None:
    task = Task(name="lift", robot="talos", duration_s=1.0, rate_hz=10.0,
                stance={"right_foot": [(0.0, 0.3), (0.7, 1.0)]},
                foot_offsets={"right_foot": [np.array([0.05, 0.0, 0.0])]})
    sc = resolve(task, talos)
    right = [talos.foot_index(c) for c in talos.flat_feet[1].corner_frames]
    left = [talos.foot_index(c) for c in talos.flat_feet[0].corner_frames]
    assert sc.schedule[:, left].all()
    lifted = (sc.task.times > 0.3 + 1e-9) & (sc.task.times < 0.7 - 1e-9)
    for i in right:
        np.testing.assert_array_equal(sc.schedule[:, i], ~lifted)
    start = talos.foot_positions(sc.q_init)
    np.testing.assert_allclose(sc.foot_targets[-1, right], start[right] + [0.05, 0.0, 0.0], atol=1e-15)
    with pytest.raises(TaskError, match="flat feet"):
        resolve(Task(name="box", robot="talos", rate_hz=10.0, foot_box_m=0.1), talos)


def test_bad_flat_foot_tables_name_the_field(tmp_path: Path) -> None:
    base = ('urdf = "package://talos_data/robots/talos_reduced.urdf"\n'
            '[flat_feet.left_foot]\nframe = "left_sole_link"\nlength_m = 0.2\n')
    path = tmp_path / "r.toml"
    path.write_text(base)
    with pytest.raises(RobotFileError) as info:
        read_robot_file(path)
    assert info.value.field == "flat_feet.left_foot.width_m"
    path.write_text(base + "width_m = -0.1\n")
    with pytest.raises(RobotFileError) as info:
        read_robot_file(path)
    assert info.value.field == "flat_feet.left_foot.width_m"


def test_talos_stands_on_flat_feet_certified(talos: Robot) -> None:
    task = load_task(ROOT / "examples" / "talos_stand.toml")
    assert task.rate_hz == 25.0
    result = plan(task, talos, PlanOptions(solver=SolverOptions(compiled=False, progress=False)))
    assert result.success, result.failure_reason()
    traj = result.trajectory
    model, data = talos.model, talos.model.createData()
    h = float(traj.t[1] - traj.t[0])
    mu_inner = traj.friction_coefficient / np.sqrt(2.0)
    for k in range(traj.t.shape[0] - 1):
        q_pin = talos.layout.q_to_pinocchio(traj.q[k])
        tau = pin.rnea(model, data, q_pin, traj.v[k], (traj.v[k + 1] - traj.v[k]) / h).copy()
        pin.computeJointJacobians(model, data, q_pin)
        pin.framesForwardKinematics(model, data, q_pin)
        for i, c in enumerate(traj.foot_frames):
            tau -= pin.getFrameJacobian(model, data, model.getFrameId(c), pin.LOCAL_WORLD_ALIGNED)[:3].T @ traj.contact_forces[k, i]
        assert np.abs(tau[:6]).max() < DYNAMICS_TOL
        np.testing.assert_allclose(tau[6:], traj.tau[k], atol=DYNAMICS_TOL)
        f = traj.contact_forces[k]
        assert np.all(np.abs(f[:, :2]) <= mu_inner * f[:, 2:3] + 1e-6)  # each corner's own pyramid
    # the eight corners carry the weight together
    np.testing.assert_allclose(traj.contact_forces[:, :, 2].sum(axis=1), talos.mass_kg * GRAVITY, rtol=1e-3)


def test_talos_lifts_one_flat_foot_certified(talos: Robot) -> None:
    """In swing the right sole's four corners carry nothing and rise together (the swing
    height at mid-swing) while the left sole's four press; the ground carries the weight on average."""
    task = load_task(ROOT / "examples" / "talos_one_foot.toml")
    result = plan(task, talos, PlanOptions(solver=SolverOptions(compiled=False, progress=False)))
    assert result.success, result.failure_reason()
    traj = result.trajectory
    right = [talos.foot_index(c) for c in talos.flat_feet[1].corner_frames]
    left = [talos.foot_index(c) for c in talos.flat_feet[0].corner_frames]
    t = traj.t[:-1]
    swing = (t > 0.7 + 1e-9) & (t < 1.3 - 1e-9)
    assert swing.sum() >= 10 and not traj.contact_schedule[:-1][swing][:, right].any()
    np.testing.assert_array_equal(traj.contact_forces[swing][:, right], 0.0)
    assert np.all(traj.contact_forces[swing][:, left, 2] > 0)  # all four left corners press
    # at rest at both ends, the ground carries the weight on average (the left sole alone in swing)
    np.testing.assert_allclose(traj.contact_forces[:, :, 2].sum(axis=1).mean(), talos.mass_kg * GRAVITY, rtol=1e-4)
    middle = int(np.flatnonzero(swing)[swing.sum() // 2])
    heights = [talos.frame_placement(traj.q[middle], talos.feet[i]).translation[2] for i in right]
    assert min(heights) >= task.swing_height_m - 1e-6

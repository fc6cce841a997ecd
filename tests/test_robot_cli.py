"""Robots without an arm and robots from a file, end to end.

* A robot file for a URDF the package does not ship (Unitree Go1 from example-robot-data,
  written here) plans a standing task from the CLI, with no Python: ``roloma plan TASK.toml
  --robot ROBOT.toml``; ``roloma analyze`` finds the robot again from the file's record.
* The registry's Go2 (no arm) stands with Problem 1 at 25 Hz, certified, and its SUF at the
  base link is bounded by independent LPs.

References: the planned trajectory's dynamics re-evaluated with Pinocchio here (RNEA minus the
contact forces through Pinocchio's Jacobians: base rows zero, joint rows the plan's torques),
and the SUF against directional capacities of the rejectable polytope (HiGHS LPs).
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from roloma.planning import PlanOptions, plan
from roloma.robot import Robot, load_robot
from roloma.solve import SolverOptions
from roloma.suf import RejectablePolytope, analyze_trajectory, exact_suf, knot_data
from roloma.task import load_task
from roloma.trajectory import Trajectory, load_trajectory

ROOT = Path(__file__).resolve().parents[1]

GO1_FILE = """\
# Unitree Go1 from example-robot-data: not in roloma's registry
name = "go1"
urdf = "package://go1_description/urdf/go1.urdf"
srdf = "package://go1_description/srdf/go1.srdf"
nominal_state = "standing"
feet = ["FL_foot", "RL_foot", "FR_foot", "RR_foot"]
end_effectors = []
"""

#: A short standing task at a low rate, to keep the test fast (the robot named relative to it).
STAND_TASK = """\
name = "go1_stand"
robot = "go1.toml"
duration_s = 0.6
rate_hz = 10.0
"""

#: Dynamics residual allowed in the re-evaluation [N, N m] (the certificate's tolerance).
DYNAMICS_TOL = 1e-6
GRAVITY = 9.81


def _cli(*args: str, cwd: Path) -> subprocess.CompletedProcess:
    env = {**os.environ, "OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1"}
    return subprocess.run([sys.executable, "-m", "roloma", *args], cwd=cwd, env=env, capture_output=True,
                          text=True, timeout=300)


def _dynamics_residual(robot: Robot, traj: Trajectory) -> tuple[float, float]:
    """Largest |base wrench| [N, N m] and |joint torque - plan| [N m] of the discrete dynamics
    ``rnea(q_k, v_k, (v_k+1 - v_k) / h) - J^T lam_k`` evaluated with Pinocchio."""
    model, data = robot.model, robot.model.createData()
    base, joints = 0.0, 0.0
    h = float(traj.t[1] - traj.t[0])
    for k in range(traj.t.shape[0] - 1):
        q_pin = robot.layout.q_to_pinocchio(traj.q[k])
        tau = pin.rnea(model, data, q_pin, traj.v[k], (traj.v[k + 1] - traj.v[k]) / h).copy()
        pin.computeJointJacobians(model, data, q_pin)
        pin.framesForwardKinematics(model, data, q_pin)
        for i, foot in enumerate(traj.foot_frames):
            J = pin.getFrameJacobian(model, data, model.getFrameId(foot), pin.LOCAL_WORLD_ALIGNED)[:3]
            tau -= J.T @ traj.contact_forces[k, i]
        base = max(base, float(np.abs(tau[:6]).max()))
        joints = max(joints, float(np.abs(tau[6:] - traj.tau[k]).max()))
    return base, joints


def test_a_robot_file_plans_a_standing_task_from_the_cli(tmp_path: Path) -> None:
    (tmp_path / "go1.toml").write_text(GO1_FILE)
    (tmp_path / "stand.toml").write_text(STAND_TASK)
    run = _cli("plan", "stand.toml", "--robot", "go1.toml", "--no-compile", "--quiet", "--out", "go1.h5",
               cwd=tmp_path)
    assert run.returncode == 0, run.stdout + run.stderr
    assert "certificate (PASS" in run.stdout
    traj = load_trajectory(tmp_path / "go1.h5")
    robot_file = str((tmp_path / "go1.toml").resolve())
    assert traj.success and traj.robot == robot_file and traj.hand_frame == "base"
    assert f'robot = "{robot_file}"' in traj.task_text
    robot = load_robot(robot_file)
    base, joints = _dynamics_residual(robot, traj)
    assert base < DYNAMICS_TOL and joints < DYNAMICS_TOL
    # standing still: the feet carry the weight
    total_z = traj.contact_forces[:, :, 2].sum(axis=1)
    np.testing.assert_allclose(total_z, robot.mass_kg * GRAVITY, rtol=1e-3)
    # the analysis finds the robot from the file's record, without --robot
    run = _cli("analyze", "go1.h5", cwd=tmp_path)
    assert run.returncode == 0, run.stdout + run.stderr
    assert "warning" not in run.stderr
    rho = load_trajectory(tmp_path / "go1.h5").extras["suf/base/rho"]
    assert rho.shape == (traj.t.shape[0] - 1,) and np.all(rho > 0)


def test_an_unknown_robot_on_the_cli_lists_the_known_ones(tmp_path: Path) -> None:
    run = _cli("plan", str(ROOT / "examples" / "go2_stand.toml"), "--robot", "go3", cwd=tmp_path)
    assert run.returncode != 0
    assert "go3" in run.stderr and "anymal_kinova" in run.stderr and "go2" in run.stderr


@pytest.fixture(scope="module")
def go2_plan() -> tuple[Robot, Trajectory]:
    task = load_task(ROOT / "examples" / "go2_stand.toml")
    assert task.robot == "go2" and task.rate_hz == 25.0
    robot = load_robot(task.robot)
    result = plan(task, robot, PlanOptions(solver=SolverOptions(compiled=False, progress=False)))
    assert result.success, result.failure_reason()
    return robot, result.trajectory


def test_go2_stands_certified_at_25_hz(go2_plan: tuple[Robot, Trajectory]) -> None:
    robot, traj = go2_plan
    assert robot.end_effectors == () and robot.hand == "base" and traj.hand_frame == "base"
    assert traj.t.shape[0] == 26 and traj.robot == "go2"
    base, joints = _dynamics_residual(robot, traj)
    assert base < DYNAMICS_TOL and joints < DYNAMICS_TOL
    assert np.all(np.abs(traj.tau) <= robot.tau_max + 1e-9)


def test_go2_suf_at_the_base_is_bounded_by_lps(go2_plan: tuple[Robot, Trajectory]) -> None:
    """rho at the base (SOCP) <= the exact worst case <= every directional capacity (LPs)."""
    robot, traj = go2_plan
    rho = analyze_trajectory(robot, traj).frames["base"].rho
    assert np.all(np.isfinite(rho)) and np.all(rho > 0)
    rng = np.random.default_rng(3)
    for k in (0, 12, 24):
        knot = knot_data(robot, traj.q[k], traj.tau[k], traj.contact_forces[k], traj.contact_schedule[k],
                         frame="base", mu=traj.friction_coefficient)
        poly = RejectablePolytope.from_knot(knot, robot.feet, robot.joint_names)
        ex = exact_suf(poly, tol_N=1e-3)
        caps = [poly.capacity(d)[0] for d in np.vstack([rng.normal(size=(6, 3)), ex.direction])]
        assert rho[k] <= ex.lower + 1e-3 + 1e-6 * rho[k]
        assert ex.lower <= min(caps) + 1e-3


def test_robot_command_lists_the_registry_and_checks_a_robot_file(tmp_path: Path) -> None:
    """``roloma robot --list`` gives every registry robot with its mass (Pinocchio's); ``roloma
    robot FILE`` checks a file robot's dynamics against Pinocchio."""
    run = _cli("robot", "--list", cwd=tmp_path)
    assert run.returncode == 0, run.stderr
    for name in ("anymal_kinova", "b1_z1", "go2", "talos"):
        mass = pin.computeTotalMass(load_robot(name).model)
        assert f"| `{name}` | {mass:.1f} |" in run.stdout
    (tmp_path / "go1.toml").write_text(GO1_FILE)
    run = _cli("robot", "go1.toml", "--samples", "3", cwd=tmp_path)
    assert run.returncode == 0 and "PASS" in run.stdout and "(no arm: the base link)" in run.stdout


def test_go2_problem3_raises_the_base_suf(go2_plan: tuple[Robot, Trajectory]) -> None:
    """Problem 3 at the base link (the hand of a robot without an arm), warm-started from the
    standing plan: certified, and its SUF (re-computed by the per-knot SOCPs) above the
    baseline's at every knot."""
    robot, baseline = go2_plan
    task = load_task(ROOT / "examples" / "go2_stand.toml")
    result = plan(task, robot, PlanOptions(problem=3, solver=SolverOptions(compiled=False, progress=False)))
    assert result.success, result.failure_reason()
    rho_base = analyze_trajectory(robot, baseline).frames["base"].rho
    rho = analyze_trajectory(robot, result.trajectory).frames["base"].rho
    np.testing.assert_allclose(result.trajectory.extras["suf/base/rho"], rho, rtol=1e-9)
    assert np.all(rho > rho_base + 1.0)

"""Robot files: a robot from any URDF without code, the registry's entries defined the same way.

References are independent of the robot-file code: the registry robots as the code built them
before robot files (``Robot.from_urdf`` with the arguments written out here), and a Pinocchio
model of the full URDF for locked joints (a locked joint is a rigid part of its parent body, so
the reduced model's kinematics, mass matrix and RNEA are those of the full model at the locked
value with zero joint rate).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from roloma.checks import check_symbolic_dynamics
from roloma.errors import FrameNotFound, JointNotFound, RobotFileError, RobotNotFound
from roloma.robot import Robot, load_robot
from roloma.robots import ROBOTS, example_robot_data_dir, read_robot_file

#: The registry as the code wrote it before robot files: (urdf, srdf, feet, hand, state).
OLD_REGISTRY = {
    "anymal_kinova": ("anymal_b_simple_description/robots/anymal-kinova.urdf",
                      "anymal_b_simple_description/srdf/anymal-kinova.srdf",
                      ("LF_FOOT", "LH_FOOT", "RF_FOOT", "RH_FOOT"), "j2s6s200_end_effector",
                      "standing_with_arm_up"),
    "b1_z1": ("b1_description/urdf/b1-z1.urdf", "b1_description/srdf/b1-z1.srdf",
              ("FL_foot", "RL_foot", "FR_foot", "RR_foot"), "gripperStator", "standing_with_arm_up"),
}

B1_Z1_FILE = """
name = "b1_z1_locked"
urdf = "package://b1_description/urdf/b1-z1.urdf"
srdf = "package://b1_description/srdf/b1-z1.srdf"
nominal_state = "standing_with_arm_up"
feet = ["FL_foot", "RL_foot", "FR_foot", "RR_foot"]
end_effectors = ["gripperMover"]
[nominal]
joint1 = 0.3
[locked_joints]
jointGripper = -0.7
"""

LOCKED_VALUE = -0.7
NOMINAL_JOINT1 = 0.3
N_STATES = 10


@pytest.mark.parametrize("name", sorted(OLD_REGISTRY))
def test_registry_files_build_the_robots_as_before(robots: dict[str, Robot], name: str) -> None:
    """The shipped robot files give the same model, nominal pose and limits, bit for bit."""
    urdf, srdf, feet, hand, state = OLD_REGISTRY[name]
    root = example_robot_data_dir()
    old = Robot.from_urdf(root / urdf, feet=feet, hand=hand, srdf_path=root / srdf, nominal_state=state, name=name)
    new = robots[name]
    assert (new.name, new.source, new.feet, new.hand) == (name, name, feet, hand)
    assert new.urdf_path == (root / urdf).resolve()
    assert new.joint_names == old.joint_names and new.frame_names == old.frame_names
    for attr in ("q_nominal", "q_lower", "q_upper", "v_max", "tau_max"):
        np.testing.assert_array_equal(getattr(new, attr), getattr(old, attr))
    assert [i.mass for i in new.model.inertias] == [i.mass for i in old.model.inertias]


def test_locked_joint_and_nominal_override_match_the_full_model(tmp_path: Path) -> None:
    path = tmp_path / "b1_z1_locked.toml"
    path.write_text(B1_Z1_FILE)
    robot = load_robot(path)
    full = load_robot("b1_z1")
    assert robot.source == str(path.resolve()) and robot.name == "b1_z1_locked"
    assert robot.n_joints == full.n_joints - 1 and "jointGripper" not in robot.joint_names
    assert robot.hand == "gripperMover" and robot.locked_joints == (("jointGripper", LOCKED_VALUE),)
    assert robot.mass_kg == pytest.approx(full.mass_kg, rel=1e-12)
    qj = robot.q_nominal[robot.layout.joints]
    assert qj[robot.joint_index("joint1")] == NOMINAL_JOINT1
    keep = [full.joint_index(j) for j in robot.joint_names]
    others = [i for i, j in enumerate(robot.joint_names) if j != "joint1"]
    np.testing.assert_array_equal(qj[others], full.q_nominal[full.layout.joints][keep][others])
    assert np.mean(robot.foot_positions(robot.q_nominal)[:, 2]) == pytest.approx(0.0, abs=1e-12)
    # kinematics and dynamics against the full model at the locked value, zero gripper rate
    rng = np.random.default_rng(7)
    gripper = full.joint_index("jointGripper")
    vkeep = np.r_[np.arange(6), 6 + np.array(keep)]
    data, fdata = robot.model.createData(), full.model.createData()
    for _ in range(N_STATES):
        q = robot.q_nominal.copy()
        q[robot.layout.joints] += rng.uniform(-0.5, 0.5, robot.n_joints)
        q_full = np.zeros(full.nq)
        q_full[:6] = q[:6]
        q_full[6 + np.array(keep)] = q[robot.layout.joints]
        q_full[6 + gripper] = LOCKED_VALUE
        v, a = rng.normal(size=robot.nv), rng.normal(size=robot.nv)
        v_full, a_full = np.zeros(full.nv), np.zeros(full.nv)
        v_full[vkeep], a_full[vkeep] = v, a
        qp, qfp = robot.layout.q_to_pinocchio(q), full.layout.q_to_pinocchio(q_full)
        for frame in ("gripperMover", "gripperStator", "FL_foot"):
            p, pf = robot.frame_placement(q, frame), full.frame_placement(q_full, frame)
            np.testing.assert_allclose(p.homogeneous, pf.homogeneous, atol=1e-12)
        M = pin.crba(robot.model, data, qp)
        Mf = pin.crba(full.model, fdata, qfp)
        np.testing.assert_allclose(np.triu(M), np.triu(Mf[np.ix_(vkeep, vkeep)]), atol=1e-10)
        tau = pin.rnea(robot.model, data, qp, v, a)
        tau_f = pin.rnea(full.model, fdata, qfp, v_full, a_full)
        np.testing.assert_allclose(tau, tau_f[vkeep], atol=1e-9)
    # and roloma's symbolic dynamics agree with Pinocchio on the reduced model
    report = check_symbolic_dynamics(robot, samples=5)
    assert report.passed, report.format()


def _write(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "robot.toml"
    path.write_text(text)
    return path


@pytest.mark.parametrize("edit, error, names", [
    (('"FL_foot", "RL_foot"', '"FL_fot", "RL_foot"'), FrameNotFound, ("FL_foot", "base")),
    (('"gripperMover"', '"grip"'), FrameNotFound, ("gripperMover",)),
    (("jointGripper = -0.7", "gripper = 0.0"), JointNotFound, ("jointGripper", "joint1")),
    (("joint1 = 0.3", "joint_one = 0.3"), JointNotFound, ("joint1",)),
])
def test_unknown_frames_and_joints_list_the_valid_names(tmp_path: Path, edit: tuple[str, str],
                                                        error: type, names: tuple[str, ...]) -> None:
    path = _write(tmp_path, B1_Z1_FILE.replace(*edit))
    with pytest.raises(error) as info:
        load_robot(path)
    for name in names:
        assert name in str(info.value)


@pytest.mark.parametrize("edit, field", [
    (("feet = ", "legs = "), "legs"),
    (('urdf = "package://b1_description/urdf/b1-z1.urdf"', 'urdf = "missing.urdf"'), "urdf"),
    (('"package://b1_description/srdf', '"package://no_description/srdf'), "srdf"),
    (('nominal_state = "standing_with_arm_up"', ""), "nominal_state"),
    (("jointGripper = -0.7", 'jointGripper = "closed"'), "locked_joints.jointGripper"),
    (('"FL_foot", "RL_foot", "FR_foot", "RR_foot"', '"FL_foot", "FL_foot"'), "feet"),
])
def test_bad_robot_files_name_the_field(tmp_path: Path, edit: tuple[str, str], field: str) -> None:
    path = _write(tmp_path, B1_Z1_FILE.replace(*edit))
    with pytest.raises(RobotFileError) as info:
        read_robot_file(path)
    assert info.value.field == field and str(path) in str(info.value)


def test_unknown_robot_name_lists_the_registry() -> None:
    with pytest.raises(RobotNotFound) as info:
        load_robot("go3")
    for name in ROBOTS:
        assert name in str(info.value)
    assert ".toml" in str(info.value)


def test_srdf_state_of_a_file_robot_is_the_nominal_pose(tmp_path: Path) -> None:
    """A robot without an arm: the hand is the base link; joint values from the SRDF."""
    path = _write(tmp_path, (
        'urdf = "package://go1_description/urdf/go1.urdf"\n'
        'srdf = "package://go1_description/srdf/go1.srdf"\n'
        'nominal_state = "standing"\nfeet = ["FL_foot", "RL_foot", "FR_foot", "RR_foot"]\n'))
    robot = load_robot(path)
    assert robot.name == "robot" and robot.hand == "base" and robot.end_effectors == ()
    model = pin.buildModelFromUrdf(str(example_robot_data_dir() / "go1_description/urdf/go1.urdf"),
                                   pin.JointModelFreeFlyer())
    pin.loadReferenceConfigurations(model, str(example_robot_data_dir() / "go1_description/srdf/go1.srdf"), False)
    np.testing.assert_array_equal(robot.q_nominal[robot.layout.joints], model.referenceConfigurations["standing"][7:])
    # the base link is the free-flyer's body: it moves with the root joint exactly
    np.testing.assert_allclose(robot.frame_placement(robot.q_nominal, "base").translation,
                               robot.q_nominal[robot.layout.base_position], atol=1e-15)


def test_the_readme_robot_file_loads_as_documented(tmp_path: Path) -> None:
    """The README's Go1 robot file (its first TOML block under 'Your robot') is a valid robot."""
    readme = (Path(__file__).resolve().parents[1] / "README.md").read_text(encoding="utf-8")
    section = readme.split("## Your robot", 1)[1]
    block = section.split("```toml\n", 1)[1].split("```", 1)[0]
    path = tmp_path / "go1.toml"
    path.write_text(block)
    robot = load_robot(path)
    assert robot.name == "go1" and robot.hand == "base" and len(robot.feet) == 4
    assert robot.q_nominal[robot.layout.joints][robot.joint_index("FL_calf_joint")] == -1.85

"""The robot model: name checks with helpful errors, URDF loading, nominal pose, mass, summary.

References are independent of roloma: the URDF/SRDF XML read with ElementTree, and Pinocchio.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from roloma.checks import check_symbolic_dynamics
from roloma.errors import FrameNotFound, JointNotFound, RobotNotFound, RolomaError, UnsupportedJoint
from roloma.robot import Robot, load_robot
from roloma.robots import describe, example_robot_data_dir
from roloma.symbolic import SymbolicDynamics

_INERTIA = '<inertia ixx="{i}" iyy="{i}" izz="{i}" ixy="0" ixz="0" iyz="0"/>'


def _link(name: str, mass: float | None, com_z: float = 0.0) -> str:
    if mass is None:
        return f'  <link name="{name}"/>\n'
    return (
        f'  <link name="{name}"><inertial><origin xyz="0 0 {com_z}"/><mass value="{mass}"/>'
        f"{_INERTIA.format(i=0.01 * mass + 1e-4)}</inertial></link>\n"
    )


def _joint(name: str, kind: str, parent: str, child: str, xyz: str, axis: str = "0 0 1",
           limit: tuple[float, float, float, float] | None = (-1.5, 1.5, 20.0, 5.0)) -> str:
    text = f'  <joint name="{name}" type="{kind}"><parent link="{parent}"/><child link="{child}"/>'
    text += f'<origin xyz="{xyz}" rpy="0.1 0 0.2"/>'
    if kind != "fixed":
        text += f'<axis xyz="{axis}"/>'
    if limit is not None and kind in ("revolute", "prismatic"):
        lo, hi, effort, vel = limit
        text += f'<limit lower="{lo}" upper="{hi}" effort="{effort}" velocity="{vel}"/>'
    return text + "</joint>\n"


def tiny_urdf(extra_joint: str = "") -> str:
    """A floating box with two 1-DoF legs (feet at their ends) and a 2-DoF arm with a hand.

    Joint types: revolute about y, revolute about an unaligned axis, prismatic, revolute about x.
    """
    body = (
        _link("torso", 5.0)
        + _link("left_leg", 0.5, -0.15)
        + _link("left_foot", 0.05)
        + _link("right_leg", 0.5, -0.15)
        + _link("right_foot", 0.05)
        + _link("arm_base", 0.2)
        + _link("arm", 0.3, 0.1)
        + _link("hand", None)
        + _joint("left_hip", "revolute", "torso", "left_leg", "0.2 0.1 -0.05", "0 1 0", (-1.0, 1.2, 30.0, 8.0))
        + _joint("left_ankle", "fixed", "left_leg", "left_foot", "0 0 -0.3")
        + _joint("right_hip", "revolute", "torso", "right_leg", "-0.2 -0.1 -0.05", "0 0.6 0.8")
        + _joint("right_ankle", "fixed", "right_leg", "right_foot", "0 0 -0.3")
        + _joint("arm_lift", "prismatic", "torso", "arm_base", "0 0 0.1", "0 0 1", (0.0, 0.2, 100.0, 0.5))
        + _joint("arm_pitch", "revolute", "arm_base", "arm", "0 0 0.05", "1 0 0")
        + _joint("wrist", "fixed", "arm", "hand", "0 0 0.25")
        + extra_joint
    )
    return f'<?xml version="1.0"?>\n<robot name="tiny">\n{body}</robot>\n'


TINY_FEET = ("left_foot", "right_foot")
TINY_SRDF = """<?xml version="1.0"?>
<robot name="tiny">
  <group name="all"/>
  <group_state name="crouch" group="all">
    <joint name="left_hip" value="0.4"/>
    <joint name="right_hip" value="-0.3"/>
    <joint name="arm_lift" value="0.05"/>
    <joint name="arm_pitch" value="0.7"/>
  </group_state>
</robot>
"""


@pytest.fixture(scope="module")
def tiny_path(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("tiny") / "tiny.urdf"
    path.write_text(tiny_urdf())
    return path


@pytest.fixture(scope="module")
def tiny(tiny_path: Path) -> Robot:
    return Robot.from_urdf(tiny_path, feet=TINY_FEET, hand="hand")


def _urdf_masses(path: Path) -> float:
    root = ET.parse(path).getroot()
    return sum(float(m.get("value")) for m in root.iter("mass"))


def _mean_foot_height(robot: Robot, q: np.ndarray) -> float:
    model, data = robot.model, robot.model.createData()
    pin.framesForwardKinematics(model, data, robot.layout.q_to_pinocchio(q))
    return float(np.mean([data.oMf[model.getFrameId(f)].translation[2] for f in robot.feet]))


# ---------------------------------------------------------------------- names and errors
def test_frame_ids_are_the_first_frame_of_each_name_as_a_search_finds(robots: dict[str, Robot]) -> None:
    """The cached name -> index map agrees with a search of Pinocchio's frames for every name
    (URDF fixed joints and their child links share names: the first is taken), also after a
    frame is added to the model."""
    robot = robots["anymal_kinova"]
    model = robot.model
    names = [f.name for f in model.frames]
    for name in set(names):
        assert robot.frame_id(name) == names.index(name)
    fields = robot.__dataclass_fields__
    copy = Robot(**{f: getattr(robot, f) for f in fields if fields[f].init})
    assert copy.frame_id("LF_FOOT") == names.index("LF_FOOT")
    copy.model = pin.Model(model)  # another model (a copy: the session's robot keeps its frames)
    copy.model.frames[names.index("LF_FOOT")].name = "renamed"
    assert copy.frame_id("renamed") == names.index("LF_FOOT")  # the map follows the model
    with pytest.raises(FrameNotFound):
        copy.frame_id("LF_FOOT")
    copy.model.frames[names.index("LF_FOOT")].name = "LF_FOOT"
    copy.model = pin.Model(copy.model)
    assert copy.frame_id("LF_FOOT") == names.index("LF_FOOT")
    parent = model.frames[names.index("LF_FOOT")].parentJoint
    for name in ("probe", "LF_FOOT"):  # a new name, and a second frame of an existing name
        copy.model.addFrame(pin.Frame(name, parent, 0, pin.SE3.Identity(), pin.FrameType.OP_FRAME))
    assert len(copy.model.frames) == len(names) + 2
    assert copy.frame_id("probe") == len(names)
    assert copy.frame_id("LF_FOOT") == names.index("LF_FOOT")
    with pytest.raises(FrameNotFound):
        copy.frame_id("")


def test_unknown_frame_lists_valid_frames(robots: dict[str, Robot]) -> None:
    robot = robots["anymal_kinova"]
    with pytest.raises(FrameNotFound) as info:
        robot.frame_id("LF_FOOTT")
    message = str(info.value)
    assert "'LF_FOOTT'" in message
    for name in ("LF_FOOT", "RH_FOOT", "j2s6s200_end_effector", "base"):
        assert name in message
    assert isinstance(info.value, RolomaError)
    assert "LF_FOOT" in info.value.valid
    with pytest.raises(FrameNotFound, match="LF_FOOT"):
        robot.frame_placement(robot.q_nominal, "nope")
    with pytest.raises(FrameNotFound, match="LF_FOOT"):
        SymbolicDynamics(robot).frame_placement("nope")
    with pytest.raises(FrameNotFound, match=r"unknown foot 'base'; valid foots are: LF_FOOT, LH_FOOT"):
        robot.foot_index("base")


def test_unknown_joint_lists_valid_joints(robots: dict[str, Robot]) -> None:
    robot = robots["b1_z1"]
    assert robot.joint_index("FL_calf_joint") == 2
    with pytest.raises(JointNotFound) as info:
        robot.joint_index("FL_knee")
    assert isinstance(info.value, RolomaError)
    assert "'FL_knee'" in str(info.value)
    for name in robot.joint_names:
        assert name in str(info.value)


def test_unknown_robot_lists_known_robots() -> None:
    with pytest.raises(RobotNotFound, match=r"unknown robot 'anymal'; known robots are: anymal_kinova, b1_z1"):
        load_robot("anymal")


@pytest.mark.parametrize(
    ("joint_type", "pinocchio_type"),
    [("planar", "JointModelPlanar"), ("continuous", "JointModelRUBZ"), ("floating", "JointModelFreeFlyer")],
)
def test_unsupported_joint_type(tmp_path: Path, joint_type: str, pinocchio_type: str) -> None:
    extra = _link("payload", 0.1) + _joint("payload_joint", joint_type, "torso", "payload", "0 0 0.3", limit=None)
    path = tmp_path / "bad.urdf"
    path.write_text(tiny_urdf(extra))
    # the type Pinocchio itself builds for this URDF joint (the reason roloma refuses it)
    model = pin.buildModelFromUrdf(str(path), pin.JointModelFreeFlyer())
    assert model.joints[model.getJointId("payload_joint")].shortname() == pinocchio_type
    with pytest.raises(UnsupportedJoint, match=rf"'payload_joint' is of type {pinocchio_type}") as info:
        Robot.from_urdf(path, feet=TINY_FEET, hand="hand")
    assert isinstance(info.value, RolomaError)


def test_from_urdf_bad_inputs(tmp_path: Path, tiny_path: Path) -> None:
    with pytest.raises(RolomaError, match="URDF file not found"):
        Robot.from_urdf(tmp_path / "missing.urdf", feet=TINY_FEET, hand="hand")
    with pytest.raises(FrameNotFound, match="left_foot"):
        Robot.from_urdf(tiny_path, feet=("left_foot", "middle_foot"), hand="hand")
    with pytest.raises(RolomaError, match="distinct"):
        Robot.from_urdf(tiny_path, feet=("left_foot", "left_foot"), hand="hand")
    srdf = tmp_path / "tiny.srdf"
    srdf.write_text(TINY_SRDF)
    with pytest.raises(RolomaError, match="needs the name"):
        Robot.from_urdf(tiny_path, feet=TINY_FEET, hand="hand", srdf_path=srdf)


def test_unknown_srdf_state_lists_known_states(tmp_path: Path, tiny_path: Path) -> None:
    srdf = tmp_path / "tiny.srdf"
    srdf.write_text(TINY_SRDF)
    with pytest.raises(RolomaError, match="no group_state 'stand'; it has: crouch"):
        Robot.from_urdf(tiny_path, feet=TINY_FEET, hand="hand", srdf_path=srdf, nominal_state="stand")


# ---------------------------------------------------------------------- a hand-written URDF
def test_tiny_robot_structure(tiny: Robot, tiny_path: Path) -> None:
    assert tiny.name == "tiny"
    # Pinocchio's (depth-first) order, which is also the order of q_joints and tau
    assert sorted(tiny.joint_names) == ["arm_lift", "arm_pitch", "left_hip", "right_hip"]
    assert tiny.joint_names == tuple(tiny.model.names[2:])
    for i, name in enumerate(tiny.joint_names):
        assert tiny.model.joints[tiny.model.getJointId(name)].idx_v == tiny.layout.joints.start + i
    assert tiny.n_joints == 4 and tiny.nv == 10 and tiny.nq == 10
    assert tiny.feet == TINY_FEET and tiny.hand == "hand"
    kinds = {n: tiny.model.joints[tiny.model.getJointId(n)].shortname() for n in tiny.joint_names}
    assert kinds == {
        "left_hip": "JointModelRY",
        "right_hip": "JointModelRevoluteUnaligned",
        "arm_lift": "JointModelPZ",
        "arm_pitch": "JointModelRX",
    }
    # limits in joint order, as written in the URDF
    root = ET.parse(tiny_path).getroot()
    limits = {j.get("name"): j.find("limit") for j in root.iter("joint") if j.find("limit") is not None}
    for i, name in enumerate(tiny.joint_names):
        lim = limits[name]
        assert tiny.q_lower[i] == float(lim.get("lower"))
        assert tiny.q_upper[i] == float(lim.get("upper"))
        assert tiny.tau_max[i] == float(lim.get("effort"))
        assert tiny.v_max[i] == float(lim.get("velocity"))


def test_tiny_robot_mass_equals_urdf(tiny: Robot, tiny_path: Path) -> None:
    assert tiny.mass_kg == pytest.approx(_urdf_masses(tiny_path), abs=1e-12)
    assert tiny.mass_kg == pytest.approx(5.0 + 2 * (0.5 + 0.05) + 0.2 + 0.3, abs=1e-12)


def test_tiny_robot_dynamics_check_passes(tiny: Robot) -> None:
    report = check_symbolic_dynamics(tiny, samples=10, seed=3)
    assert report.passed, report.format()
    assert max(report.errors().values()) < 1e-10
    assert "PASS" in report.format()


def test_tiny_robot_nominal_pose(tiny: Robot, tmp_path: Path) -> None:
    lay = tiny.layout
    assert _mean_foot_height(tiny, tiny.q_nominal) == pytest.approx(0.0, abs=1e-12)
    np.testing.assert_array_equal(tiny.q_nominal[lay.joints], np.zeros(4))  # Pinocchio's neutral
    np.testing.assert_array_equal(tiny.q_nominal[lay.base_mrp], np.zeros(3))
    # with an SRDF group state: its joint values, feet still at mean height zero
    srdf = tmp_path / "tiny.srdf"
    srdf.write_text(TINY_SRDF)
    robot = Robot.from_urdf(tiny.urdf_path, feet=TINY_FEET, hand="hand", srdf_path=srdf, nominal_state="crouch")
    values = {j.get("name"): float(j.get("value")) for j in ET.fromstring(TINY_SRDF).iter("joint")}
    for name, value in values.items():
        assert robot.q_nominal[lay.joints][robot.joint_index(name)] == pytest.approx(value, abs=1e-15)
    assert _mean_foot_height(robot, robot.q_nominal) == pytest.approx(0.0, abs=1e-12)


def test_tiny_robot_summary(tiny: Robot) -> None:
    text = tiny.summary()
    assert f"mass = {_urdf_masses(tiny.urdf_path):.3f} kg" in text
    for name in (*tiny.joint_names, *tiny.feet, tiny.hand):
        assert name in text


# ---------------------------------------------------------------------- the registry robots
@pytest.mark.parametrize("name", ["anymal_kinova", "b1_z1"])
def test_registry_robot_mass_and_summary(robots: dict[str, Robot], name: str) -> None:
    robot = robots[name]
    urdf_mass = _urdf_masses(robot.urdf_path)
    assert robot.mass_kg == pytest.approx(urdf_mass, rel=1e-12)
    # Pinocchio's own total mass agrees too
    assert robot.mass_kg == pytest.approx(pin.computeTotalMass(robot.model), rel=1e-12)
    text = robot.summary()
    assert f"mass = {urdf_mass:.3f} kg" in text
    for joint in robot.joint_names:
        assert joint in text


@pytest.mark.parametrize("name", ["anymal_kinova", "b1_z1"])
def test_registry_robot_nominal_pose(robots: dict[str, Robot], name: str) -> None:
    robot = robots[name]
    assert _mean_foot_height(robot, robot.q_nominal) == pytest.approx(0.0, abs=1e-12)
    # joint values are the SRDF group state's
    srdf_path = example_robot_data_dir() / describe(name).srdf
    state = next(
        s for s in ET.parse(srdf_path).getroot().iter("group_state") if s.get("name") == "standing_with_arm_up"
    )
    for joint in state.iter("joint"):
        if joint.get("name") == "root_joint":
            continue
        index = robot.joint_index(joint.get("name"))
        assert robot.q_nominal[robot.layout.joints][index] == pytest.approx(float(joint.get("value")), abs=1e-12)


"""The report's small multiples: torques per limb and the support at each stance change.

Checked against Pinocchio: the limbs against the model's kinematic chains (``model.supports``),
the support polygons against the contact frames' placements at the stance-change knots, the
centre of mass against ``pin.centerOfMass``, and flat feet against their sole frames.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

pytest.importorskip("matplotlib")

from matplotlib.figure import Figure  # noqa: E402

from roloma.robot import load_robot  # noqa: E402
from roloma.suf.testing import static_trajectory  # noqa: E402
from roloma.viz.limbs import robot_limbs  # noqa: E402
from roloma.viz.panels import support_panels, torque_panels  # noqa: E402
from roloma.viz.support import support_knots, support_phases  # noqa: E402

SWING = slice(3, 6)  # knots where the swinging contacts are in the air


@pytest.fixture(scope="module")
def talos():
    return load_robot("talos")


def _chain_joints(robot, frame: str) -> set[str]:
    """Actuated joints that support ``frame`` (Pinocchio's ``model.supports``)."""
    model = robot.model
    parent = model.frames[robot.frame_id(frame)].parentJoint
    return {model.names[j] for j in model.supports[parent] if j > 1}


def _swing_trajectory(robot, contacts: list[str]):
    """Standing, the base moving 2 cm forward, ``contacts`` in the air at knots 3..5."""
    traj = static_trajectory(robot, n_knots=9, dt_s=0.05)
    for name in contacts:
        i = traj.foot_frames.index(name)
        traj.contact_schedule[SWING, i] = False
        traj.contact_forces[SWING, i] = 0.0
    traj.q[:, 0] += np.linspace(0.0, 0.02, traj.n_knots)
    traj.tau[:] += np.linspace(-3.0, 3.0, traj.n_knots - 1)[:, None]  # torques that change over time
    return traj


# ---------------------------------------------------------------------------- limbs
def test_anymal_limbs_are_the_legs_by_contact_and_the_arm(robot):
    limbs = robot_limbs(robot)
    assert [limb.name for limb in limbs] == [*robot.feet, "arm (j2s6s200_end_effector)"]
    for limb in limbs:
        assert set(limb.joints) == _chain_joints(robot, limb.frame)
    for foot, limb in zip(robot.feet, limbs):
        assert limb.joints == tuple(f"{foot[:2]}_{j}" for j in ("HAA", "HFE", "KFE"))
    assert limbs[-1].joints == tuple(f"j2s6s200_joint_{i}" for i in range(1, 7))
    joints = [j for limb in limbs for j in limb.joints]
    assert sorted(joints) == sorted(robot.joint_names)  # every joint once


def test_talos_limbs_flat_feet_two_arms_and_the_shared_torso(talos):
    limbs = {limb.name: limb for limb in robot_limbs(talos)}
    assert list(limbs) == ["left_foot", "right_foot", "arm (gripper_left_base_link)",
                           "arm (gripper_right_base_link)", "torso"]
    assert set(limbs["left_foot"].joints) == _chain_joints(talos, "left_sole_link")
    assert limbs["left_foot"].joints == tuple(f"leg_left_{i}_joint" for i in range(1, 7))
    left_arm, right_arm = _chain_joints(talos, "gripper_left_base_link"), _chain_joints(talos, "gripper_right_base_link")
    assert set(limbs["torso"].joints) == left_arm & right_arm == {"torso_1_joint", "torso_2_joint"}
    assert set(limbs["arm (gripper_left_base_link)"].joints) == left_arm - right_arm
    assert sorted(j for limb in limbs.values() for j in limb.joints) == sorted(talos.joint_names)


# ---------------------------------------------------------------------------- torques
def test_torque_panels_hold_exactly_each_limbs_joints_with_their_limits(robot):
    traj = _swing_trajectory(robot, [robot.feet[-1]])
    fig = Figure()
    axes = torque_panels(fig, robot, traj)
    limbs = robot_limbs(robot)
    assert len(axes) == len(limbs) == 5
    for ax, limb in zip(axes, limbs):
        assert ax.get_title() == limb.name
        solid = [line for line in ax.lines if line.get_linestyle() == "-"]
        assert [line.get_label() for line in solid] == list(limb.joints)
        limits = sorted(float(line.get_ydata()[0]) for line in ax.lines if line.get_linestyle() == "--")
        expected = sorted(s * float(robot.tau_max[robot.joint_index(j)]) for j in limb.joints for s in (1, -1))
        np.testing.assert_allclose(limits, expected)
        for line, joint in zip(solid, limb.joints):
            np.testing.assert_array_equal(line.get_ydata(), traj.tau[:, robot.joint_index(joint)])
            np.testing.assert_array_equal(line.get_xdata(), traj.t[:-1])
        assert ax.get_xlabel() == "time [s]" and "[N m]" in ax.get_ylabel()


# ---------------------------------------------------------------------------- support
def test_support_polygon_at_each_stance_change_is_the_stance_feet_from_pinocchio(robot):
    traj = _swing_trajectory(robot, [robot.feet[-1]])
    assert support_knots(traj) == [0, 3, 6]
    phases = support_phases(robot, traj)
    data = robot.model.createData()
    for phase, n_stance, end in zip(phases, (4, 3, 4), (2, 5, 8)):
        k = phase.knot
        assert (phase.end_knot, len(phase.stance), phase.t_s) == (end, n_stance, pytest.approx(traj.t[k]))
        feet = {f: robot.frame_placement(traj.q[k], f).translation[:2] for f in phase.stance}
        # every stance foot is a vertex (4 feet: a quadrilateral, 3 feet: a triangle) and only those
        assert len(phase.polygon) == n_stance
        for vertex in phase.polygon:
            assert min(np.linalg.norm(vertex - p) for p in feet.values()) < 1e-12
        for p in feet.values():
            assert min(np.linalg.norm(vertex - p) for vertex in phase.polygon) < 1e-12
        com = pin.centerOfMass(robot.model, data, robot.layout.q_to_pinocchio(traj.q[k]))
        np.testing.assert_allclose(phase.com, com[:2], atol=1e-12)
        assert phase.com_path.shape == (end - k + 1, 2)
    assert robot.feet[-1] not in phases[1].stance
    # the panels draw these numbers: one panel per change, its polygon and CoM marker
    axes = support_panels(Figure(), robot, traj)
    assert len(axes) == 3
    for ax, phase in zip(axes, phases):
        (poly,) = [p for p in ax.patches if p.get_gid() == "support"]
        np.testing.assert_allclose(poly.get_xy()[:-1], phase.polygon, atol=1e-12)  # closed: first repeated
        (com,) = [line for line in ax.lines if line.get_gid() == "com"]
        np.testing.assert_allclose([com.get_xdata()[0], com.get_ydata()[0]], phase.com, atol=1e-12)
        assert ax.get_title().startswith(f"t = {phase.t_s:.2f} s (knot {phase.knot})")
        assert ax.get_xlabel() == "x [m]" and ax.get_ylabel() == "y [m]"


def test_flat_feet_are_drawn_as_their_soles_from_the_corner_contacts(talos):
    right = next(f for f in talos.flat_feet if f.name == "right_foot")
    traj = _swing_trajectory(talos, list(right.corner_frames))
    phases = support_phases(talos, traj)
    assert [p.knot for p in phases] == [0, 3, 6]
    assert set(phases[0].soles) == {"left_foot", "right_foot"} and set(phases[1].soles) == {"left_foot"}
    for phase in phases:
        for foot in talos.flat_feet:
            if foot.name not in phase.soles:
                continue
            # the outline goes round the sole: toe left, heel left, heel right, toe right,
            # i.e. the sole frame's origin +- length/2 along x and +- width/2 along y
            sole = talos.frame_placement(traj.q[phase.knot], foot.frame)
            signs = [(1, 1), (-1, 1), (-1, -1), (1, -1)]
            expected = [(sole.act(np.array([sx * foot.length_m / 2, sy * foot.width_m / 2, 0.0])))[:2]
                        for sx, sy in signs]
            np.testing.assert_allclose(phase.soles[foot.name], expected, atol=1e-12)
    # one foot in stance: the support polygon is that sole
    np.testing.assert_allclose(sorted(map(tuple, phases[1].polygon)), sorted(map(tuple, phases[1].soles["left_foot"])),
                               atol=1e-12)
    axes = support_panels(Figure(), talos, traj)
    gids = [sorted(p.get_gid() for p in ax.patches) for ax in axes]
    assert gids == [["sole:left_foot", "sole:right_foot", "support"], ["sole:left_foot", "support"],
                    ["sole:left_foot", "sole:right_foot", "support"]]

"""Flat feet in MuJoCo: one box per sole (:mod:`roloma.sim.foot_geoms`).

Independent sources: Pinocchio's frame placements of the sole and of its four corner contact
frames (the box's bottom face must hold the corners), the robot file's sole size, the robot's
weight from Pinocchio's masses (the sum of the simulated contact forces at rest), and the plan
(a hand-made slow arm motion) for the playback.
"""

from __future__ import annotations

import itertools
import xml.etree.ElementTree as ET
from importlib.resources import files

import numpy as np
import pinocchio as pin
import pytest

mujoco = pytest.importorskip("mujoco")

from roloma.robot import Robot, load_robot  # noqa: E402
from roloma.sim.controller import PdGains, TrackingController  # noqa: E402
from roloma.sim.mjcf import MjcfOptions, build_mjcf  # noqa: E402
from roloma.sim.model import SimModel  # noqa: E402
from roloma.sim.playback import PlaybackSettings, play_trajectory  # noqa: E402
from roloma.sim.reference import JointReference  # noqa: E402
from roloma.sim.testing import slow_joint_trajectory, static_knot_trajectory  # noqa: E402

#: A sole size other than the shipped TALOS's 0.20 x 0.10 m [m], and a box thickness [m].
LENGTH_M, WIDTH_M, THICKNESS_M = 0.18, 0.08, 0.03
#: Same placement through MuJoCo's and Pinocchio's kinematics [m, -].
PLACEMENT_TOL = 1e-9
#: Stated playback bounds for the slow arm motion [m]: hand tracking, foot slip and lift.
HAND_TRACKING_M, FOOT_MOTION_M = 0.005, 0.001
#: How long the robot stands before its contact forces are read [s].
REST_S = 0.5


@pytest.fixture(scope="module")
def talos(tmp_path_factory: pytest.TempPathFactory) -> Robot:
    """TALOS from a copy of its robot file with soles of LENGTH_M x WIDTH_M."""
    text = (files("roloma") / "robot_files" / "talos.toml").read_text()
    text = text.replace("length_m = 0.20", f"length_m = {LENGTH_M}").replace("width_m = 0.10", f"width_m = {WIDTH_M}")
    path = tmp_path_factory.mktemp("robot") / "talos_small_soles.toml"
    path.write_text(text)
    robot = load_robot(str(path))
    assert {(f.length_m, f.width_m) for f in robot.flat_feet} == {(LENGTH_M, WIDTH_M)}
    return robot


def _box_geoms(xml: str) -> dict[str, ET.Element]:
    return {g.get("name"): g for g in ET.fromstring(xml).iter("geom") if g.get("type") == "box"}


def test_mjcf_has_a_box_per_sole_at_the_sole(talos: Robot) -> None:
    """The MJCF text has one box per flat foot of half sizes (L/2, W/2, t/2); compiled and posed
    at a bent-knee configuration, its centre and axes are Pinocchio's sole frame's (centre
    t/2 above the sole) and its bottom face's corners are the corner contact frames."""
    mjcf = build_mjcf(talos, options=MjcfOptions(sole_thickness_m=THICKNESS_M))
    boxes = _box_geoms(mjcf.xml)
    assert set(boxes) == {f.name for f in talos.flat_feet}
    for box in boxes.values():
        np.testing.assert_allclose([float(x) for x in box.get("size").split()],
                                   [LENGTH_M / 2, WIDTH_M / 2, THICKNESS_M / 2], rtol=0, atol=1e-15)
    assert not [g for g in ET.fromstring(mjcf.xml).iter("geom") if g.get("name") in talos.feet]  # no corner spheres

    sim = SimModel(talos, options=MjcfOptions(sole_thickness_m=THICKNESS_M))
    q = talos.q_nominal.copy()  # a pose the soles are not flat in: the box follows the sole
    q[talos.layout.joints.start + talos.joint_index("leg_left_4_joint")] += 0.3
    q[talos.layout.base_mrp] = [0.02, -0.03, 0.05]
    sim.set_state(q)
    data = talos.model.createData()
    pin.framesForwardKinematics(talos.model, data, talos.layout.q_to_pinocchio(q))
    for foot in talos.flat_feet:
        gid = mujoco.mj_name2id(sim.model, mujoco.mjtObj.mjOBJ_GEOM, foot.name)
        assert sim.model.geom_type[gid] == mujoco.mjtGeom.mjGEOM_BOX
        sole = data.oMf[talos.frame_id(foot.frame)]
        rot = sim.data.geom_xmat[gid].reshape(3, 3)
        np.testing.assert_allclose(rot, sole.rotation, atol=PLACEMENT_TOL)
        np.testing.assert_allclose(sim.data.geom_xpos[gid], sole.act(np.array([0, 0, THICKNESS_M / 2])),
                                   atol=PLACEMENT_TOL)
        half = sim.model.geom_size[gid]
        bottom = {tuple(np.round(sim.data.geom_xpos[gid] + rot @ (half * [sx, sy, -1.0]), 12))
                  for sx, sy in itertools.product((1.0, -1.0), repeat=2)}
        corners = [data.oMf[talos.frame_id(c)].translation for c in foot.corner_frames]
        for corner in corners:
            assert min(np.linalg.norm(np.array(b) - corner) for b in bottom) < PLACEMENT_TOL
        # every corner contact maps to its sole's box
        assert all(sim.foot_geoms[talos.feet.index(c)] == gid for c in foot.corner_frames)


def test_corner_spheres_remain_an_option(talos: Robot) -> None:
    mjcf = build_mjcf(talos, options=MjcfOptions(flat_foot_geom="corners"))
    spheres = {g.get("name") for g in ET.fromstring(mjcf.xml).iter("geom") if g.get("type") == "sphere"}
    assert not _box_geoms(mjcf.xml) and spheres == set(talos.feet)
    assert mjcf.foot_geoms == talos.feet


def test_standing_on_boxes_contacts_at_the_corners_and_carries_the_weight(talos: Robot) -> None:
    """At rest on flat ground (the nominal pose's static torques plus joint PD, REST_S): the
    boxes' contacts are at the corner frames, every corner is in contact, and the contact forces add
    up to the robot's weight (Pinocchio's total mass x g)."""
    traj = static_knot_trajectory(talos)  # static torques of the nominal pose
    sim = SimModel(talos, q_contact=traj.q[0])
    sim.set_state(traj.q[0])
    controller = TrackingController(sim, PdGains.for_robot(talos))
    lay = talos.layout
    controller.apply(JointReference(traj.q[0, lay.joints], np.zeros(talos.n_joints), traj.tau[0]))
    for _ in range(int(REST_S / sim.timestep_s)):
        mujoco.mj_step(sim.model, sim.data)
    assert sim.feet_in_contact().all()
    corners = sim.foot_positions()
    for c in range(sim.data.ncon):
        assert np.min(np.linalg.norm(corners[:, :2] - sim.data.contact[c].pos[:2], axis=1)) < 1e-3
    weight_N = pin.computeTotalMass(talos.model) * np.linalg.norm(talos.model.gravity.linear)
    forces = sim.foot_contact_forces()
    np.testing.assert_allclose(forces.sum(axis=0), [0.0, 0.0, weight_N], rtol=0, atol=0.01 * weight_N)
    assert np.all(forces[:, 2] > 0)


def test_playback_on_box_feet_tracks_without_slip(talos: Robot) -> None:
    """A slow arm motion (0.3 rad of the left arm's first joint in 2 s, static forces at every
    knot) played on box feet: the hand within HAND_TRACKING_M, no corner slips or lifts by
    FOOT_MOTION_M."""
    traj = slow_joint_trajectory(talos, amplitude_rad=0.3, duration_s=2.0, rate_hz=25.0)
    report = play_trajectory(talos, traj, PlaybackSettings(settle_s=0.3, tail_s=0.2))
    assert report.hand_error_m.max() < HAND_TRACKING_M
    assert max(report.max_slip_m) < FOOT_MOTION_M and max(report.max_lift_m) < FOOT_MOTION_M

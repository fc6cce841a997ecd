"""The MuJoCo model written from Pinocchio agrees with Pinocchio.

Independent source: Pinocchio's model, kinematics (``oMi``, ``oMf``), ``rnea`` and ``crba``;
the MuJoCo side is compiled from the generated MJCF and evaluated by MuJoCo.
"""

from __future__ import annotations

import sys

import numpy as np
import pinocchio as pin
import pytest

mujoco = pytest.importorskip("mujoco")

from roloma.errors import MissingExtra, RolomaError  # noqa: E402
from roloma.sim.errors import SimError, import_mujoco  # noqa: E402
from roloma.sim.mjcf import Ground, MjcfOptions  # noqa: E402
from roloma.sim.model import SimModel, quat_wxyz_to_matrix  # noqa: E402
from roloma.suf.testing import random_configuration  # noqa: E402

ROBOTS = ("anymal_kinova", "b1_z1", "go2", "talos")


@pytest.fixture(scope="module")
def robots(robots):
    """The session's robots plus one without an arm (Go2: hand = base) and one with flat feet."""
    from roloma.robot import load_robot

    return {**robots, **{name: load_robot(name) for name in ROBOTS if name not in robots}}


@pytest.fixture(scope="module")
def sims(robots):
    return {name: SimModel(robots[name]) for name in ROBOTS}


def _full_mass_matrix(m, d):
    out = np.zeros((m.nv, m.nv))
    try:
        mujoco.mj_fullM(m, d, out)  # MuJoCo >= 3.4: (model, data, dst)
    except TypeError:
        mujoco.mj_fullM(m, out, d.qM)  # older: (model, dst, qM)
    return out


def _random_state(robot, rng):
    q = random_configuration(robot, rng, joint_rad=0.4, mrp=0.2)
    v = rng.normal(size=robot.nv)
    return q, v


@pytest.mark.parametrize("name", ROBOTS)
def test_inertias_match_pinocchio(robots, sims, name):
    robot, sim = robots[name], sims[name]
    model, m = robot.model, sim.model
    assert mujoco.mj_getTotalmass(m) == pytest.approx(robot.mass_kg, rel=1e-12)
    for j in range(1, model.njoints):
        body = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "base" if j == 1 else model.names[j])
        inertia = model.inertias[j]
        assert m.body_mass[body] == pytest.approx(inertia.mass, rel=1e-12)
        np.testing.assert_allclose(m.body_ipos[body], inertia.lever, atol=1e-12)
        # MuJoCo stores principal moments and the principal frame; rebuild the full tensor
        rot = quat_wxyz_to_matrix(m.body_iquat[body])
        full = rot @ np.diag(m.body_inertia[body]) @ rot.T
        np.testing.assert_allclose(full, inertia.inertia, atol=1e-9 * max(1.0, np.abs(inertia.inertia).max()))


@pytest.mark.parametrize("name", ROBOTS)
def test_kinematics_and_axes_match_pinocchio(robots, sims, name):
    robot, sim = robots[name], sims[name]
    model, data = robot.model, robot.model.createData()
    rng = np.random.default_rng(3)
    for _ in range(5):
        q, _ = _random_state(robot, rng)
        sim.set_state(q)
        pin.framesForwardKinematics(model, data, robot.layout.q_to_pinocchio(q))
        for i, jname in enumerate(robot.joint_names):
            j = model.getJointId(jname)
            jid = mujoco.mj_name2id(sim.model, mujoco.mjtObj.mjOBJ_JOINT, jname)
            np.testing.assert_allclose(sim.data.xanchor[jid], data.oMi[j].translation, atol=1e-12)
            axis_local = np.asarray(model.joints[j].extract().axis) if "Unaligned" in model.joints[j].shortname() \
                else np.eye(3)["XYZ".index(model.joints[j].shortname()[-1])]
            np.testing.assert_allclose(sim.data.xaxis[jid], data.oMi[j].rotation @ axis_local, atol=1e-12)
            assert sim.joint_positions[i] == q[robot.layout.joints][i]
        np.testing.assert_allclose(sim.data.xmat[sim.base_body].reshape(3, 3), data.oMi[1].rotation, atol=1e-12)
        feet = np.array([data.oMf[robot.frame_id(f)].translation for f in robot.feet])
        np.testing.assert_allclose(sim.foot_positions(), feet, atol=1e-12)
        hand = data.oMf[robot.frame_id(robot.hand)]
        np.testing.assert_allclose(sim.hand_position(), hand.translation, atol=1e-12)
        np.testing.assert_allclose(sim.data.site_xmat[sim.hand_site].reshape(3, 3), hand.rotation, atol=1e-12)


@pytest.mark.parametrize("name", ROBOTS)
def test_gravity_torques_match_rnea(robots, sims, name):
    """Static pose: MuJoCo's bias force at zero velocity is Pinocchio's ``rnea(q, 0, 0)``
    (base force rows: world frame in MuJoCo, base frame in Pinocchio)."""
    robot, sim = robots[name], sims[name]
    rng = np.random.default_rng(4)
    zeros = np.zeros(robot.nv)
    for _ in range(5):
        q, _ = _random_state(robot, rng)
        sim.set_state(q)  # zero velocity
        g_pin = pin.rnea(robot.model, robot.model.createData(), robot.layout.q_to_pinocchio(q), zeros, zeros)
        out = np.zeros(sim.model.nv)
        mujoco.mj_rne(sim.model, sim.data, 0, out)
        scale = np.abs(g_pin).max()
        np.testing.assert_allclose(sim.generalized_force_to_pinocchio(sim.data.qfrc_bias), g_pin, atol=1e-11 * scale)
        np.testing.assert_allclose(sim.generalized_force_to_pinocchio(out), g_pin, atol=1e-11 * scale)


@pytest.mark.parametrize("name", ROBOTS)
def test_velocity_convention_and_mass_matrix(robots, sims, name):
    """``qvel`` (world linear, body angular) maps to Pinocchio's ``v``: the hand's world
    velocity agrees with Pinocchio's frame velocity, the state round-trips, and
    ``M_mj = T^T M_pin T`` with ``v = T qvel``."""
    robot, sim = robots[name], sims[name]
    model, data = robot.model, robot.model.createData()
    rng = np.random.default_rng(5)
    lay = robot.layout
    for _ in range(3):
        q, v = _random_state(robot, rng)
        sim.set_state(q, v)
        q_back, v_back = sim.state()
        np.testing.assert_allclose(q_back, q, atol=1e-12)
        np.testing.assert_allclose(v_back, v, atol=1e-12)
        q_pin = robot.layout.q_to_pinocchio(q)
        pin.forwardKinematics(model, data, q_pin, v)
        pin.updateFramePlacements(model, data)
        lin_pin = pin.getFrameVelocity(model, data, robot.frame_id(robot.hand), pin.LOCAL_WORLD_ALIGNED).linear
        vel = np.zeros(6)
        mujoco.mj_objectVelocity(sim.model, sim.data, mujoco.mjtObj.mjOBJ_SITE, sim.hand_site, vel, 0)
        np.testing.assert_allclose(vel[3:], lin_pin, atol=1e-10)
        m_pin = pin.crba(model, data, q_pin)
        m_pin = np.triu(m_pin) + np.triu(m_pin, 1).T
        m_mj = _full_mass_matrix(sim.model, sim.data)
        rot = quat_wxyz_to_matrix(sim.data.qpos[sim.base.quaternion])
        t = np.zeros((robot.nv, sim.model.nv))  # v_pin = T qvel
        t[lay.base_linear, sim.base.linear] = rot.T
        t[lay.base_angular, sim.base.angular] = np.eye(3)
        t[lay.joints, sim.joint_dof] = np.eye(robot.n_joints)
        np.testing.assert_allclose(m_mj, t.T @ m_pin @ t, atol=1e-10)


def test_feet_limits_contacts_and_options(robots):
    """Foot sphere bottoms at the foot points (``"bottom"``) or centres on them with the plane
    lowered (``"center"``); friction = mu; torque limits on joints and actuators; timestep."""
    robot = robots["anymal_kinova"]
    q = robot.q_nominal
    for placement in ("bottom", "center"):
        opts = MjcfOptions(foot_placement=placement, foot_radius_m=0.02, timestep_s=5e-4)
        sim = SimModel(robot, Ground(friction_coefficient=0.6), opts, q_contact=q)
        sim.set_state(q)
        centres = sim.data.geom_xpos[sim.foot_geoms]
        feet = sim.foot_positions()
        expected = feet + (0.02 if placement == "bottom" else 0.0) * np.array([0.0, 0.0, 1.0])
        np.testing.assert_allclose(centres, expected, atol=1e-12)
        plane_z = sim.data.geom_xpos[sim.ground_geom][2]
        assert plane_z == pytest.approx(0.0 if placement == "bottom" else -0.02, abs=1e-12)
        np.testing.assert_allclose(feet[:, 2], 0.0, atol=1e-9)
        np.testing.assert_allclose(sim.model.geom_friction[sim.foot_geoms, 0], 0.6)
        assert sim.model.geom_friction[sim.ground_geom, 0] == 0.6
        assert sim.model.opt.timestep == 5e-4
        np.testing.assert_allclose(sim.model.actuator_forcerange[sim.actuators, 1], robot.tau_max)
        jids = [mujoco.mj_name2id(sim.model, mujoco.mjtObj.mjOBJ_JOINT, n) for n in robot.joint_names]
        np.testing.assert_allclose(sim.model.jnt_actfrcrange[jids, 1], robot.tau_max)
        # only the feet collide, and only with the ground
        colliding = np.flatnonzero((sim.model.geom_contype != 0) | (sim.model.geom_conaffinity != 0))
        assert set(colliding) == {*map(int, sim.foot_geoms), sim.ground_geom}


def test_tilted_ground_plane(robots):
    robot = robots["anymal_kinova"]
    n = np.array([0.0, np.sin(0.2), np.cos(0.2)])
    sim = SimModel(robot, Ground(normal=tuple(n), point=(0.0, 0.0, 0.1)))
    mujoco.mj_forward(sim.model, sim.data)
    np.testing.assert_allclose(sim.data.geom_xmat[sim.ground_geom].reshape(3, 3)[:, 2], n, atol=1e-12)
    np.testing.assert_allclose(sim.data.geom_xpos[sim.ground_geom], [0.0, 0.0, 0.1], atol=1e-12)
    assert sim.ground.height(np.array([0.0, 0.0, 0.1]) + 0.3 * n) == pytest.approx(0.3)


def test_invalid_options_and_missing_mujoco(monkeypatch):
    with pytest.raises(SimError, match="timestep_s"):
        MjcfOptions(timestep_s=2e-3)
    with pytest.raises(SimError, match="foot_placement"):
        MjcfOptions(foot_placement="side")
    with pytest.raises(SimError, match="friction_coefficient"):
        Ground(friction_coefficient=0.0)
    assert issubclass(SimError, RolomaError)
    monkeypatch.setitem(sys.modules, "mujoco", None)  # import mujoco -> ImportError
    with pytest.raises(MissingExtra, match=r"roloma\[sim\]"):
        import_mujoco()

"""CasADi kinematics and dynamics vs Pinocchio, on many random states, for the registry robots.

Every comparison is a helper ``_*_error(case, model)`` that evaluates the CasADi functions
(built once per robot from ``robot.model``) and Pinocchio on ``model``. The main tests pass
the robot's own model and expect agreement to 1e-9; the sensitivity tests pass a deep copy
with one inertia or one joint axis changed and expect the same helper to report a large
error, which shows the comparisons would catch a wrong sign or frame.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass

import casadi as ca
import numpy as np
import pinocchio as pin
import pytest

from roloma.robot import Robot, load_robot
from roloma.symbolic import SymbolicDynamics

N_STATES = 30
TOL = 1e-9

#: Frames checked besides the feet and the hand: a knee, an elbow, the base and one more.
EXTRA_FRAMES = {
    "anymal_kinova": ("LF_KFE", "j2s6s200_link_3", "base", "imu_link"),
    "b1_z1": ("FL_calf_joint", "link03", "trunk", "gripperMover"),
    "go2": ("FL_calf_joint", "RR_thigh", "FL_calf_rotor", "RL_foot_joint"),  # hand: the base
    "talos": ("leg_left_4_link", "arm_right_7_link", "left_sole_link", "gripper_left_fingertip_1_link"),
}


@dataclass
class State:
    q: np.ndarray  # roloma configuration (MRP base)
    v: np.ndarray  # [m/s, rad/s]
    a: np.ndarray  # [m/s^2, rad/s^2]
    F: np.ndarray  # (3, n_force_frames) world forces [N] at feet and hand


@dataclass
class Case:
    """One robot with its CasADi functions and random states (built once per module)."""

    robot: Robot
    sym: SymbolicDynamics
    frames: tuple[str, ...]
    force_frames: tuple[str, ...]
    fk: dict[str, ca.Function]
    jac_stacked: ca.Function
    id_forces: ca.Function
    id_free: ca.Function
    id_forces_jac: ca.Function  # (q, v, a, F) -> d tau / d(q, v, a, vec F)
    id_free_jac: ca.Function  # (q, v, a) -> d tau / d(q, v, a)
    states: list[State]


def _random_state(robot: Robot, rng: np.random.Generator, n_forces: int) -> State:
    lay = robot.layout
    q = robot.q_nominal.copy()
    q[lay.base_position] += rng.uniform(-0.5, 0.5, 3)
    direction = rng.normal(size=3)
    q[lay.base_mrp] = direction / np.linalg.norm(direction) * rng.uniform(0.0, 0.6)
    q[lay.joints] += rng.uniform(-1.0, 1.0, robot.n_joints)
    return State(
        q=q,
        v=rng.normal(size=robot.nv),
        a=rng.normal(size=robot.nv),
        F=rng.normal(scale=50.0, size=(3, n_forces)),
    )


def _full_jacobian(fun: ca.Function) -> ca.Function:
    """``(inputs) -> d out / d [vec(input_1); vec(input_2); ...]`` (dense)."""
    ins = fun.sx_in()
    out = fun(*ins)
    x = ca.vertcat(*[ca.vec(i) for i in ins])
    return ca.Function(f"{fun.name()}_jac", ins, [ca.densify(ca.jacobian(out, x))])


@pytest.fixture(scope="module", params=["anymal_kinova", "b1_z1", "go2", "talos"])
def case(request: pytest.FixtureRequest, robots: dict[str, Robot]) -> Case:
    robot = robots[request.param] if request.param in robots else load_robot(request.param)
    sym = SymbolicDynamics(robot)
    force_frames = (*robot.feet, robot.hand)
    frames = (*force_frames, *EXTRA_FRAMES[robot.name])
    id_forces = sym.inverse_dynamics(force_frames)
    id_free = sym.inverse_dynamics()
    rng = np.random.default_rng(20240 + len(robot.name))
    return Case(
        robot=robot,
        sym=sym,
        frames=frames,
        force_frames=force_frames,
        fk={f: sym.frame_placement(f) for f in frames},
        jac_stacked=sym.stacked_jacobians(frames),
        id_forces=id_forces,
        id_free=id_free,
        id_forces_jac=_full_jacobian(id_forces),
        id_free_jac=_full_jacobian(id_free),
        states=[_random_state(robot, rng, len(force_frames)) for _ in range(N_STATES)],
    )


# ---------------------------------------------------------------------- Pinocchio references
def _frame_ids(model: pin.Model, frames: tuple[str, ...]) -> list[int]:
    # the first frame of each name, as Robot.frame_id (fixed joint and child link may share it)
    names = [f.name for f in model.frames]
    return [names.index(f) for f in frames]


def _pin_jacobians(model: pin.Model, data: pin.Data, q_pin: np.ndarray, ids: list[int]) -> np.ndarray:
    """Stacked world-aligned linear frame Jacobians (3 n x nv)."""
    pin.computeJointJacobians(model, data, q_pin)
    pin.updateFramePlacements(model, data)
    return np.vstack([pin.getFrameJacobian(model, data, i, pin.LOCAL_WORLD_ALIGNED)[:3] for i in ids])


def _pin_id_with_forces(model: pin.Model, robot: Robot, q: np.ndarray, v: np.ndarray, a: np.ndarray,
                        F: np.ndarray, frames: tuple[str, ...]) -> np.ndarray:
    """``rnea(q, v, a) - J^T F`` from Pinocchio, with roloma's ``q`` (MRP) as input [N m]."""
    data = model.createData()
    q_pin = robot.layout.q_to_pinocchio(q)
    J = _pin_jacobians(model, data, q_pin, _frame_ids(model, frames))
    return pin.rnea(model, data, q_pin, v, a) - J.T @ F.ravel(order="F")


# ---------------------------------------------------------------------- comparisons
def _fk_error(case: Case, model: pin.Model) -> float:
    data = model.createData()
    ids = _frame_ids(model, case.frames)
    err = 0.0
    for s in case.states:
        pin.framesForwardKinematics(model, data, case.robot.layout.q_to_pinocchio(s.q))
        for frame, i in zip(case.frames, ids):
            p, R = case.fk[frame](s.q)
            err = max(err, np.abs(np.array(p).ravel() - data.oMf[i].translation).max())
            err = max(err, np.abs(np.array(R) - data.oMf[i].rotation).max())
    return err


def _jacobian_error(case: Case, model: pin.Model) -> float:
    data = model.createData()
    ids = _frame_ids(model, case.frames)
    err = 0.0
    for s in case.states:
        J_ref = _pin_jacobians(model, data, case.robot.layout.q_to_pinocchio(s.q), ids)
        err = max(err, np.abs(np.array(case.jac_stacked(s.q)) - J_ref).max())
    return err


def _mass_matrix_error(case: Case, model: pin.Model) -> float:
    data = model.createData()
    err = 0.0
    for s in case.states:
        M = pin.crba(model, data, case.robot.layout.q_to_pinocchio(s.q))
        M = np.triu(M) + np.triu(M, 1).T  # crba fills the upper triangle
        err = max(err, np.abs(np.array(case.sym.mass_matrix(s.q)) - M).max())
    return err


def _rnea_error(case: Case, model: pin.Model) -> float:
    data = model.createData()
    err = 0.0
    for s in case.states:
        tau = pin.rnea(model, data, case.robot.layout.q_to_pinocchio(s.q), s.v, s.a)
        err = max(err, np.abs(np.array(case.id_free(s.q, s.v, s.a)).ravel() - tau).max())
    return err


def _id_forces_error(case: Case, model: pin.Model) -> float:
    err = 0.0
    for s in case.states:
        ref = _pin_id_with_forces(model, case.robot, s.q, s.v, s.a, s.F, case.force_frames)
        err = max(err, np.abs(np.array(case.id_forces(s.q, s.v, s.a, s.F)).ravel() - ref).max())
    return err


# ---------------------------------------------------------------------- agreement
def test_frame_placements(case: Case) -> None:
    assert _fk_error(case, case.robot.model) < TOL


def test_point_jacobians(case: Case) -> None:
    assert _jacobian_error(case, case.robot.model) < TOL
    # the single-frame function equals the matching rows of the stacked one
    s = case.states[0]
    stacked = np.array(case.jac_stacked(s.q))
    for k, frame in enumerate(case.frames[:3]):
        np.testing.assert_allclose(np.array(case.sym.point_jacobian(frame)(s.q)), stacked[3 * k : 3 * k + 3], atol=0)


def test_point_jacobian_gives_frame_velocity(case: Case) -> None:
    """J v equals Pinocchio's world-aligned frame velocity (independent of getFrameJacobian)."""
    model, data = case.robot.model, case.robot.model.createData()
    ids = _frame_ids(model, case.frames)
    for s in case.states[:10]:
        pin.forwardKinematics(model, data, case.robot.layout.q_to_pinocchio(s.q), s.v)
        pin.updateFramePlacements(model, data)
        J = np.array(case.jac_stacked(s.q))
        for k, i in enumerate(ids):
            vel = pin.getFrameVelocity(model, data, i, pin.LOCAL_WORLD_ALIGNED).linear
            np.testing.assert_allclose(J[3 * k : 3 * k + 3] @ s.v, vel, atol=TOL)


def test_mass_matrix(case: Case) -> None:
    assert _mass_matrix_error(case, case.robot.model) < TOL


def test_rnea_with_gravity(case: Case) -> None:
    assert _rnea_error(case, case.robot.model) < TOL


def test_inverse_dynamics_with_contact_forces(case: Case) -> None:
    assert _id_forces_error(case, case.robot.model) < TOL


def test_inverse_dynamics_with_forces_vs_rnea_fext(case: Case) -> None:
    """The same with Pinocchio's own external-force RNEA (forces in the joint frames)."""
    model, data = case.robot.model, case.robot.model.createData()
    ids = _frame_ids(model, case.force_frames)
    for s in case.states:
        q_pin = case.robot.layout.q_to_pinocchio(s.q)
        pin.forwardKinematics(model, data, q_pin)
        fext = [pin.Force.Zero() for _ in range(model.njoints)]
        for k, i in enumerate(ids):
            frame = model.frames[i]
            joint = frame.parentJoint
            f_local = data.oMi[joint].rotation.T @ s.F[:, k]
            fext[joint] += pin.Force(f_local, np.cross(frame.placement.translation, f_local))
        tau = pin.rnea(model, data, q_pin, s.v, s.a, fext)
        np.testing.assert_allclose(np.array(case.id_forces(s.q, s.v, s.a, s.F)).ravel(), tau, atol=TOL)


# ---------------------------------------------------------------------- derivatives
def test_id_jacobian_matches_finite_differences(case: Case) -> None:
    """d tau / d(q, v, a, F) of the CasADi ID vs central differences of Pinocchio's ID."""
    robot, h = case.robot, 1e-6
    lay = robot.layout
    nF = case.states[0].F.size
    for s in case.states[:3]:
        x0 = np.concatenate([s.q, s.v, s.a, s.F.ravel(order="F")])
        parts = np.cumsum([lay.nq, lay.nv, lay.nv])

        def tau_ref(x: np.ndarray) -> np.ndarray:
            q, v, a, F = np.split(x, parts)
            return _pin_id_with_forces(robot.model, robot, q, v, a, F.reshape(3, -1, order="F"), case.force_frames)

        fd = np.empty((lay.nv, x0.size))
        for k in range(x0.size):
            dx = np.zeros_like(x0)
            dx[k] = h
            fd[:, k] = (tau_ref(x0 + dx) - tau_ref(x0 - dx)) / (2.0 * h)
        jac = np.array(case.id_forces_jac(s.q, s.v, s.a, s.F))
        assert jac.shape == (lay.nv, lay.nq + 2 * lay.nv + nF)
        scale = max(1.0, np.abs(jac).max())
        assert np.abs(jac - fd).max() / scale < 1e-6


def test_id_derivatives_match_pinocchio(case: Case) -> None:
    """d tau / dv and d tau / da against pin.computeRNEADerivatives; d tau / dq through the
    MRP chain rule: Pinocchio differentiates along q (+) dq (local tangent), and
    dq_mrp = G(q) dq, so d tau / dq_mrp = (d tau / dq_tangent) G(q)^-1."""
    robot = case.robot
    lay = robot.layout
    model, data = robot.model, robot.model.createData()
    dq, dv, da = (slice(0, lay.nq), slice(lay.nq, lay.nq + lay.nv), slice(lay.nq + lay.nv, lay.nq + 2 * lay.nv))
    for s in case.states[:5]:
        q_pin = lay.q_to_pinocchio(s.q)
        ref_dq, ref_dv, ref_da = pin.computeRNEADerivatives(model, data, q_pin, s.v, s.a)
        ref_da = np.triu(ref_da) + np.triu(ref_da, 1).T
        jac_free = np.array(case.id_free_jac(s.q, s.v, s.a))
        jac_forces = np.array(case.id_forces_jac(s.q, s.v, s.a, s.F))
        for jac in (jac_free, jac_forces):  # world-fixed forces change neither d/dv nor d/da
            np.testing.assert_allclose(jac[:, dv], ref_dv, atol=1e-9)
            np.testing.assert_allclose(jac[:, da], ref_da, atol=1e-9)
        ref_dq_mrp = ref_dq @ np.linalg.inv(lay.velocity_map(s.q))
        np.testing.assert_allclose(jac_free[:, dq], ref_dq_mrp, atol=1e-8)


# ---------------------------------------------------------------------- sensitivity of the tests
def _perturbed_inertia(model: pin.Model, joint_name: str) -> pin.Model:
    broken = copy.deepcopy(model)
    j = broken.getJointId(joint_name)
    broken.inertias[j].mass = broken.inertias[j].mass * 1.1
    return broken


def _flipped_axis(model: pin.Model, joint_name: str) -> pin.Model:
    broken = copy.deepcopy(model)
    j = broken.getJointId(joint_name)
    old = broken.joints[j]
    axis = {"X": [1.0, 0, 0], "Y": [0, 1.0, 0], "Z": [0, 0, 1.0]}[old.shortname()[-1]]
    flipped = pin.JointModelRevoluteUnaligned(-np.array(axis))
    flipped.setIndexes(j, old.idx_q, old.idx_v)
    broken.joints[j] = flipped
    return broken


#: A knee joint of each robot (revolute about a coordinate axis) to break in the copies.
KNEE = {"anymal_kinova": "LF_KFE", "b1_z1": "FL_calf_joint", "go2": "FL_calf_joint", "talos": "leg_left_4_joint"}


@pytest.fixture(scope="module")
def knee(case: Case) -> str:
    return KNEE[case.robot.name]


def test_comparisons_detect_a_perturbed_inertia(case: Case, knee: str) -> None:
    broken = _perturbed_inertia(case.robot.model, knee)
    assert case.robot.model.inertias[broken.getJointId(knee)].mass != broken.inertias[broken.getJointId(knee)].mass
    assert _mass_matrix_error(case, broken) > 1e-3
    assert _rnea_error(case, broken) > 1e-3
    assert _id_forces_error(case, broken) > 1e-3
    assert _fk_error(case, broken) < TOL  # kinematics do not depend on inertia


def test_comparisons_detect_a_flipped_joint_axis(case: Case, knee: str) -> None:
    broken = _flipped_axis(case.robot.model, knee)
    assert _fk_error(case, broken) > 1e-3
    assert _jacobian_error(case, broken) > 1e-3
    assert _rnea_error(case, broken) > 1e-3
    assert _id_forces_error(case, broken) > 1e-3

"""MRP formulas and the configuration layout, checked against Pinocchio and finite differences."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pinocchio as pin
import pytest

from roloma.layout import ConfigLayout
from roloma.mrp import (
    matrix_to_mrp,
    mrp_rate_matrix,
    mrp_to_matrix,
    mrp_to_quaternion,
    quaternion_to_mrp,
    rotation_about,
    skew,
)
from roloma.robot import Robot

N_SAMPLES = 50


def _random_mrps(rng: np.random.Generator, n: int, max_norm: float = 0.95) -> np.ndarray:
    """``n`` MRPs with ``|psi| < max_norm`` (rotation angle below ~4 atan(max_norm))."""
    direction = rng.normal(size=(n, 3))
    direction /= np.linalg.norm(direction, axis=1, keepdims=True)
    return direction * rng.uniform(0.0, max_norm, size=(n, 1))


def _pin_rotation(quat_xyzw: np.ndarray) -> np.ndarray:
    x, y, z, w = quat_xyzw
    return pin.Quaternion(w, x, y, z).toRotationMatrix()


# ---------------------------------------------------------------------- MRP <-> quaternion <-> matrix
def test_mrp_definition_matches_axis_angle() -> None:
    """psi = e tan(theta/4) gives the rotation of theta about e (Pinocchio's exp3)."""
    rng = np.random.default_rng(1)
    for _ in range(N_SAMPLES):
        axis = rng.normal(size=3)
        axis /= np.linalg.norm(axis)
        theta = rng.uniform(-np.pi, np.pi)
        psi = axis * np.tan(theta / 4.0)
        np.testing.assert_allclose(mrp_to_matrix(psi), pin.exp3(axis * theta), atol=1e-13)
        np.testing.assert_allclose(rotation_about(axis, theta), pin.exp3(axis * theta), atol=1e-13)


def test_mrp_quaternion_matrix_round_trips() -> None:
    rng = np.random.default_rng(2)
    for psi in _random_mrps(rng, N_SAMPLES):
        quat = mrp_to_quaternion(psi)
        assert abs(np.linalg.norm(quat) - 1.0) < 1e-14
        np.testing.assert_allclose(_pin_rotation(quat), mrp_to_matrix(psi), atol=1e-13)
        np.testing.assert_allclose(quaternion_to_mrp(quat), psi, atol=1e-13)
        # -q is the same rotation; the MRP keeps |psi| <= 1
        np.testing.assert_allclose(quaternion_to_mrp(-quat), psi, atol=1e-13)
        np.testing.assert_allclose(matrix_to_mrp(mrp_to_matrix(psi)), psi, atol=1e-12)


def test_quaternion_to_mrp_from_pinocchio_quaternions() -> None:
    """Random Pinocchio quaternions (any sign) -> MRP -> matrix equals Pinocchio's matrix."""
    rng = np.random.default_rng(3)
    for _ in range(N_SAMPLES):
        quat = pin.Quaternion(rng.normal(size=4)).normalized()
        coeffs = np.array(quat.coeffs()) * rng.choice([-1.0, 1.0])
        psi = quaternion_to_mrp(coeffs)
        assert np.linalg.norm(psi) <= 1.0 + 1e-12
        np.testing.assert_allclose(mrp_to_matrix(psi), quat.toRotationMatrix(), atol=1e-13)


def test_mrp_shadow_is_the_same_rotation() -> None:
    """psi and its shadow -psi/|psi|^2 give one rotation; conversions return the short one."""
    rng = np.random.default_rng(4)
    for psi in _random_mrps(rng, 10, max_norm=0.9):
        shadow = -psi / float(psi @ psi)
        np.testing.assert_allclose(mrp_to_matrix(shadow), mrp_to_matrix(psi), atol=1e-12)
        np.testing.assert_allclose(quaternion_to_mrp(mrp_to_quaternion(shadow)), psi, atol=1e-12)


def test_rotation_is_orthonormal_with_unit_determinant() -> None:
    rng = np.random.default_rng(5)
    for psi in _random_mrps(rng, N_SAMPLES, max_norm=3.0):
        R = mrp_to_matrix(psi)
        np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-13)
        assert abs(np.linalg.det(R) - 1.0) < 1e-13


def test_quaternion_to_mrp_rejects_zero_quaternion() -> None:
    with pytest.raises(ValueError, match="zero norm"):
        quaternion_to_mrp(np.zeros(4))


def test_symbolic_formulas_equal_numeric_ones() -> None:
    psi_sym = ca.SX.sym("psi", 3)
    funcs = ca.Function("mrp", [psi_sym], [mrp_to_matrix(psi_sym), mrp_rate_matrix(psi_sym), skew(psi_sym)])
    rng = np.random.default_rng(6)
    for psi in _random_mrps(rng, 10):
        R, E, S = (np.array(x) for x in funcs(psi))
        np.testing.assert_allclose(R, mrp_to_matrix(psi), atol=1e-15)
        np.testing.assert_allclose(E, mrp_rate_matrix(psi), atol=1e-15)
        np.testing.assert_allclose(S, pin.skew(psi), atol=0)


# ---------------------------------------------------------------------- MRP kinematics
def test_mrp_rate_matrix_matches_finite_differences() -> None:
    """psi(t) from R(t) = R0 exp([w]x t) (body-frame rate w): psi_dot(0) = E(psi0) w."""
    rng = np.random.default_rng(7)
    h = 1e-5
    for psi0 in _random_mrps(rng, N_SAMPLES, max_norm=0.8):
        omega_body = rng.normal(size=3)
        R0 = mrp_to_matrix(psi0)
        psi_plus = matrix_to_mrp(R0 @ pin.exp3(omega_body * h))
        psi_minus = matrix_to_mrp(R0 @ pin.exp3(-omega_body * h))
        fd = (psi_plus - psi_minus) / (2.0 * h)
        np.testing.assert_allclose(mrp_rate_matrix(psi0) @ omega_body, fd, atol=1e-9)


# ---------------------------------------------------------------------- layout
def _random_q(layout: ConfigLayout, rng: np.random.Generator) -> np.ndarray:
    q = np.empty(layout.nq)
    q[layout.base_position] = rng.uniform(-1.0, 1.0, 3)
    q[layout.base_mrp] = _random_mrps(rng, 1, max_norm=0.8)[0]
    q[layout.joints] = rng.uniform(-np.pi, np.pi, layout.n_joints)
    return q


def test_layout_sizes_and_slices(robots: dict[str, Robot]) -> None:
    robot = robots["anymal_kinova"]
    lay = robot.layout
    assert lay.nq == robot.model.nq - 1 == 24
    assert lay.nv == robot.model.nv == 24
    assert lay.joints == slice(6, 24)
    assert robot.model.joints[robot.model.getJointId(robot.joint_names[0])].idx_v == lay.joints.start


@pytest.mark.parametrize("name", ["anymal_kinova", "b1_z1"])
def test_q_pinocchio_round_trip(robots: dict[str, Robot], name: str) -> None:
    robot = robots[name]
    lay = robot.layout
    rng = np.random.default_rng(8)
    for _ in range(20):
        q = _random_q(lay, rng)
        q_pin = lay.q_to_pinocchio(q)
        assert q_pin.shape == (robot.model.nq,)
        np.testing.assert_allclose(lay.q_from_pinocchio(q_pin), q, atol=1e-14)
        # the base orientation Pinocchio sees is R(psi)
        data = robot.model.createData()
        pin.forwardKinematics(robot.model, data, q_pin)
        np.testing.assert_allclose(data.oMi[1].rotation, mrp_to_matrix(q[lay.base_mrp]), atol=1e-13)
        np.testing.assert_allclose(data.oMi[1].translation, q[lay.base_position], atol=0)
        # Pinocchio -> roloma -> Pinocchio, also from a quaternion with w < 0
        q_pin_neg = q_pin.copy()
        q_pin_neg[3:7] *= -1.0
        np.testing.assert_allclose(lay.q_to_pinocchio(lay.q_from_pinocchio(q_pin_neg)), q_pin, atol=1e-14)


@pytest.mark.parametrize("name", ["anymal_kinova", "b1_z1"])
def test_velocity_map_matches_pinocchio_integrate(robots: dict[str, Robot], name: str) -> None:
    """G(q) v equals the central difference of q(t) = q_from_pin(pin.integrate(q_pin, v t))."""
    robot = robots[name]
    model, lay = robot.model, robot.layout
    rng = np.random.default_rng(9)
    h = 1e-6
    for _ in range(20):
        q = _random_q(lay, rng)
        v = rng.normal(size=lay.nv)
        q_pin = lay.q_to_pinocchio(q)
        q_plus = lay.q_from_pinocchio(pin.integrate(model, q_pin, v * h))
        q_minus = lay.q_from_pinocchio(pin.integrate(model, q_pin, -v * h))
        fd = (q_plus - q_minus) / (2.0 * h)
        np.testing.assert_allclose(lay.velocity_map(q) @ v, fd, atol=1e-8)


def test_velocity_map_symbolic_and_integrate(robots: dict[str, Robot]) -> None:
    lay = robots["anymal_kinova"].layout
    q_sym = ca.SX.sym("q", lay.nq)
    v_sym = ca.SX.sym("v", lay.nv)
    fun = ca.Function("G", [q_sym, v_sym], [lay.velocity_map(q_sym), lay.integrate(q_sym, v_sym, 0.01)])
    rng = np.random.default_rng(10)
    for _ in range(5):
        q = _random_q(lay, rng)
        v = rng.normal(size=lay.nv)
        G_sym, q_next = (np.array(x) for x in fun(q, v))
        G = lay.velocity_map(q)
        np.testing.assert_allclose(G_sym, G, atol=1e-15)
        np.testing.assert_allclose(q_next.ravel(), q + 0.01 * G @ v, atol=1e-15)
        np.testing.assert_allclose(lay.integrate(q, v, 0.01), q + 0.01 * G @ v, atol=1e-15)


def test_variable_layout_start_positions_match_indices() -> None:
    """The vectorized start positions are the first entries of the per-knot indices, terminal
    knot included, and knots outside the horizon are refused."""
    from roloma.nlp.variables import VariableLayout

    layout = VariableLayout(stage=(("q", 25), ("v", 24), ("a", 24)), terminal=(("q", 25), ("v", 24)), n_stages=7,
                            globals=(("rho", 1),))
    ks = np.array([0, 3, 7, 6, 7, 1])
    for name in ("q", "v"):
        np.testing.assert_array_equal(layout.start_positions(name, ks), [layout.indices(name, int(k))[0] for k in ks])
    np.testing.assert_array_equal(layout.start_positions("a", ks[ks < 7]), [layout.indices("a", int(k))[0] for k in ks[ks < 7]])
    with pytest.raises(IndexError, match="outside"):
        layout.start_positions("q", np.array([8]))


def test_variable_layout_locate_inverts_the_positions() -> None:
    """Every position of the decision vector is located at the component, element and knot whose
    indices (or global indices) hold it, each position exactly once; positions outside the
    vector are refused."""
    from roloma.nlp.variables import VariableLayout

    layout = VariableLayout(stage=(("q", 25), ("v", 24), ("a", 24)), terminal=(("q", 25), ("v", 24)), n_stages=7,
                            globals=(("foot_xy", 8), ("rho", 1)))
    seen = np.zeros(layout.size, dtype=int)
    for k in range(layout.n_stages + 1):
        for name, _ in layout.stage if k < layout.n_stages else layout.terminal:
            for element, index in enumerate(layout.indices(name, k)):
                assert layout.locate(int(index)) == (name, element, k)
                seen[index] += 1
    for name, _ in layout.globals:
        for element, index in enumerate(layout.global_indices(name)):
            assert layout.locate(int(index)) == (name, element, None)
            seen[index] += 1
    assert np.all(seen == 1)
    for outside in (-1, layout.size):
        with pytest.raises(IndexError, match="outside"):
            layout.locate(outside)

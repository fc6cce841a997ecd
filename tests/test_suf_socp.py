"""The per-knot SUF SOCP: sanity value, closed form, structure, limiting cone, leg faults, frames."""

from __future__ import annotations

import numpy as np
import pytest

from roloma.errors import FrameNotFound
from roloma.robot import load_robot
from roloma.suf import (
    RejectablePolytope, SufSocp, exact_suf, friction_rows, knot_data, suf_at_knot,
)
from roloma.suf.kinematics import JacobianEvaluator, JacobianPattern, KnotData
from roloma.suf.testing import random_static_knot, static_forces
from roloma.symbolic import SymbolicDynamics



@pytest.fixture(scope="module")
def nominal(robot):
    tau, lam = static_forces(robot, robot.q_nominal)
    return robot.q_nominal, tau, lam


def test_nominal_pose_value(robot, nominal):
    """docs/method.md §6: rho = 43.8 N at the nominal pose with minimum-norm static forces."""
    res = suf_at_knot(robot, *nominal)
    assert res.status == "Solved"
    assert res.rho == pytest.approx(43.8, abs=0.05)
    knot = knot_data(robot, *nominal, np.ones(4, bool))
    # Base rows hold exactly; Kb_tau is the joint-row identity.
    assert np.abs(knot.Js_T[:6] @ res.Kb_lambda + res.rho * knot.Je_T[:6]).max() < 1e-9
    assert np.allclose(res.Kb_tau, -(knot.Js_T[6:] @ res.Kb_lambda + res.rho * knot.Je_T[6:]))


def test_problem_sizes_match_paper(robot):
    pattern = JacobianPattern.of(robot, robot.feet, [robot.hand])
    problem = SufSocp(pattern, robot.hand, (True,) * 4, (True,) * 4)
    assert problem.sizes["variables"] == 37  # Table II: 14,800 / 400 knots
    assert problem.sizes["equalities"] == 18  # Table II: 7,200 / 400
    # 16 friction + 12 leg-torque cones, 6 arm joints as linear rows (see socp.py docstring).
    assert problem.sizes["soc"] == 28 and problem.sizes["linear"] == 1 + 6


def test_jacobians_match_symbolic(robot):
    """Pinocchio numerics against the independent CasADi kinematics, and the structure masks."""
    rng = np.random.default_rng(3)
    sym = SymbolicDynamics(robot)
    frames = [robot.hand, "base", "LF_KFE"]
    ev = JacobianEvaluator(robot, robot.feet, frames)
    pattern = JacobianPattern.of(robot, robot.feet, frames)
    for _ in range(3):
        q = robot.q_nominal + np.r_[np.zeros(3), rng.uniform(-0.2, 0.2, 3), rng.uniform(-0.5, 0.5, 18)]
        js_t, je_t = ev(q)
        ref = np.array(sym.stacked_jacobians(robot.feet)(q))
        assert np.abs(js_t.T - ref).max() < 1e-10
        for frame in frames:
            assert np.abs(je_t[frame].T - np.array(sym.point_jacobian(frame)(q))).max() < 1e-10
            assert not np.any(je_t[frame][~pattern.frame_support[frame]])
        for i in range(4):
            assert not np.any(js_t[:, 3 * i : 3 * i + 3][~pattern.foot_support[i]])


def _symmetric_point_knot(a=0.35, b=0.2, w=100.0, mu=0.7, point_height=0.0):
    """Four feet at (+-a, +-b, 0), each leg 3 joints with J_leg = I, unlimited torques; the
    force acts at (0, 0, point_height) on the base."""
    feet = ("F0", "F1", "F2", "F3")
    pos = np.array([[a, b, 0], [a, -b, 0], [-a, b, 0], [-a, -b, 0]], float)
    nv = 6 + 12
    js_t = np.zeros((nv, 12))
    for i, p in enumerate(pos):
        skew = np.array([[0, -p[2], p[1]], [p[2], 0, -p[0]], [-p[1], p[0], 0]])
        js_t[0:3, 3 * i : 3 * i + 3] = np.eye(3)
        js_t[3:6, 3 * i : 3 * i + 3] = skew  # J^T lambda = [lambda; p x lambda]
        js_t[6 + 3 * i : 9 + 3 * i, 3 * i : 3 * i + 3] = np.eye(3)
    pe = np.array([0.0, 0.0, point_height])
    je_t = np.zeros((nv, 3))
    je_t[0:3] = np.eye(3)
    je_t[3:6] = np.array([[0, -pe[2], pe[1]], [pe[2], 0, -pe[0]], [-pe[1], pe[0], 0]])
    knot = KnotData(js_t, je_t, np.zeros(12), np.tile([0.0, 0.0, w], (4, 1)), np.ones(4, bool),
                    np.array([friction_rows([0, 0, 1], mu)] * 4), np.full(12, 1e7), frame="point")
    support = np.zeros((4, nv), bool)
    support[:, :6] = True
    for i in range(4):
        support[i, 6 + 3 * i : 9 + 3 * i] = True
    base_only = np.zeros(nv, bool)
    base_only[:6] = True
    pattern = JacobianPattern(feet, support, {"point": base_only}, tuple(f"j{i}" for i in range(12)))
    return knot, pattern


def test_closed_form_friction_only():
    """Friction alone binds: the SUF is the distance from the total force (0, 0, W) to the
    pyramid's faces, mu' W / sqrt(1 + mu'^2), mu' = mu / sqrt(2).

    Derivation: the pyramids of the four feet are identical, so their Minkowski sum is the
    same pyramid scaled to the total force; any rejected f needs (0, 0, W) - f in it, so no
    rule can beat the distance d from (0, 0, W) to the pyramid's boundary (a side face, at
    mu' W / sqrt(1 + mu'^2), closer than the apex). The symmetric rule K_i = -I/4 meets the
    moment rows (sum_i p_i = 0, force applied at the feet's centroid) and attains d:
    for a side row |a| = sqrt(1 + mu'^2), so rho/4 |a| <= mu' w with W = 4 w.
    """
    mu, w = 0.7, 100.0
    knot, pattern = _symmetric_point_knot(w=w, mu=mu)
    m = mu / np.sqrt(2)
    expected = m * 4 * w / np.sqrt(1 + m**2)
    res = SufSocp(pattern, "point", (True,) * 4, (True,) * 4).solve(knot)
    assert res.status == "Solved"
    assert res.rho == pytest.approx(expected, abs=1e-6)
    assert res.limiting.startswith("friction/")
    # The exact worst case (LP polytope) is the same number here.
    poly = RejectablePolytope.from_knot(knot, pattern.feet, pattern.joint_names)
    ex = exact_suf(poly, tol_N=1e-8)
    assert ex.lower == pytest.approx(expected, abs=1e-6) and ex.upper == pytest.approx(expected, abs=1e-6)


def test_limiting_cone_is_active_and_binding(robot):
    rng = np.random.default_rng(11)
    pattern = JacobianPattern.of(robot, robot.feet, [robot.hand])
    problem = SufSocp(pattern, robot.hand, (True,) * 4, (True,) * 4)
    kinds = set()
    for _ in range(6):
        knot = knot_data(robot, *random_static_knot(robot, rng), np.ones(4, bool))
        res = problem.solve(knot)
        i = res.cone_names.index(res.limiting)
        scale = max(1.0, res.rho)
        assert abs(res.cone_slacks[i]) < 1e-5 * scale  # the limiting cone is active
        assert res.limiting_dual > 1e-4
        delta = 1e-3  # [N or N m] of extra margin on that cone alone
        relaxed = problem.solve(knot, relax={res.limiting: delta})
        assert relaxed.rho > res.rho + 0.5 * res.limiting_dual * delta
        kinds.add(res.limiting.split("/")[0])
    assert kinds  # names are "friction/<foot>/<row>" or "torque/<joint>/<side>"


def test_torque_limit_can_be_limiting(robot, nominal):
    q, tau, lam = nominal
    tau_max = robot.tau_max.copy()
    j = robot.joint_index("LF_KFE")
    robot_tight = load_robot("anymal_kinova")
    robot_tight.tau_max = tau_max
    robot_tight.tau_max[j] = abs(tau[j]) + 0.5  # 0.5 N m of margin left on the knee
    res = suf_at_knot(robot_tight, q, tau, lam)
    assert res.limiting == f"torque/LF_KFE/{'upper' if tau[j] >= 0 else 'lower'}"
    assert res.rho < suf_at_knot(robot, q, tau, lam).rho


def test_leg_fault_lowers_rho_and_zeroes_rows(robot, nominal):
    full = suf_at_knot(robot, *nominal)
    for f, foot in enumerate(robot.feet):
        free = np.ones(4, bool)
        free[f] = False
        res = suf_at_knot(robot, *nominal, free_gain=free)
        assert res.status == "Solved"
        assert res.rho <= full.rho + 1e-7
        assert np.all(res.Kb_lambda[3 * f : 3 * f + 3] == 0.0)
        # Independent check: the LP polytope without that foot's extra force.
        knot = knot_data(robot, *nominal, np.ones(4, bool))
        knot = KnotData(**{**knot.__dict__, "free_gain": free})
        ex = exact_suf(RejectablePolytope.from_knot(knot, robot.feet, robot.joint_names))
        assert res.rho <= ex.upper + 1e-3


def test_swing_foot_rows_are_zero(robot, nominal):
    q, tau, lam = nominal
    stance = np.array([True, False, True, True])
    res = suf_at_knot(robot, q, tau, lam, stance=stance)
    assert res.success and np.all(res.Kb_lambda[3:6] == 0.0)
    assert not any("LH_FOOT" in n for n in res.cone_names)


def test_infeasible_knot_is_reported(robot, nominal):
    q, tau, lam = nominal
    tau = tau.copy()
    tau[robot.joint_index("RH_HFE")] = robot.tau_max[robot.joint_index("RH_HFE")] + 3.0
    res = suf_at_knot(robot, q, tau, lam)
    assert res.status == "InfeasibleKnot" and np.isnan(res.rho)
    assert "torque/RH_HFE/upper violated by 3 N m" in res.reason


def test_any_frame_and_unknown_frame(robot, nominal):
    values = {f: suf_at_knot(robot, *nominal, frame=f).rho for f in (robot.hand, "base", "LF_KFE", "j2s6s200_joint_3")}
    assert all(np.isfinite(v) and v > 0 for v in values.values())
    assert values["base"] > values[robot.hand]  # the arm's torques limit the hand, not the base
    with pytest.raises(FrameNotFound) as info:
        suf_at_knot(robot, *nominal, frame="elbow_of_nobody")
    assert "LF_FOOT" in str(info.value) and "valid frames" in str(info.value)


def test_decision_rule_rejects_every_force_of_norm_rho(robot):
    """Direct check of the certificate: with K = Kb / rho, lambda + K f and tau + K_tau f stay
    within the pyramids and torque limits for forces |f| = rho in many directions."""
    rng = np.random.default_rng(5)
    for _ in range(5):
        q, tau, lam = random_static_knot(robot, rng)
        knot = knot_data(robot, q, tau, lam, np.ones(4, bool))
        res = suf_at_knot(robot, q, tau, lam)
        K, K_tau = res.Kb_lambda / res.rho, res.Kb_tau / res.rho
        f = rng.normal(size=(500, 3))
        f *= res.rho / np.linalg.norm(f, axis=1, keepdims=True)
        forces = lam.reshape(-1)[None, :] + f @ K.T  # (500, 12)
        torques = tau[None, :] + f @ K_tau.T
        tol = 1e-6 * res.rho
        for i in range(4):
            assert np.all(forces[:, 3 * i : 3 * i + 3] @ knot.friction[i].T <= tol)
        assert np.all(np.abs(torques) <= robot.tau_max + tol)
        # Motion unchanged: base rows of J_s^T dlam + J_e^T f vanish.
        base = (forces - lam.reshape(-1)) @ knot.Js_T[:6].T + f @ knot.Je_T[:6].T
        assert np.abs(base).max() < 1e-8 * max(1.0, res.rho)

"""NLP Problem 2 as one IPOPT NLP (the paper's form) against the per-knot SOCPs, and the
reusable CasADi block with symbolic inputs (the form NLP Problem 3 will use)."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from roloma.nlp.problem2 import build_suf_nlp, suf_single_nlp
from roloma.suf import FRICTION_ROW_NAMES, analyze_trajectory, knot_data, suf_at_knot, suf_constraints
from roloma.suf.testing import random_knots_trajectory, random_static_knot



@pytest.fixture(scope="module")
def short_traj(robot):
    rng = np.random.default_rng(7)
    traj = random_knots_trajectory(robot, [random_static_knot(robot, rng) for _ in range(5)])
    schedule = traj.contact_schedule.copy()
    schedule[2, 1] = False  # knot 2: LH foot in swing (its gains must be zero)
    traj.contact_schedule = schedule
    return traj


def test_single_nlp_matches_socp(robot, short_traj):
    socp = analyze_trajectory(robot, short_traj).frames[robot.hand]
    nlp = suf_single_nlp(robot, short_traj)
    assert nlp.success, nlp.status
    assert np.all(np.isfinite(nlp.rho))
    np.testing.assert_allclose(nlp.rho, socp.rho, rtol=1e-4)
    assert np.all(nlp.Kb_lambda[2, 3:6] == 0.0)
    assert nlp.solve_time_s > 0 and nlp.iterations > 0


def test_nlp_sizes_per_knot_match_table_ii(robot, short_traj):
    problem = build_suf_nlp(robot, short_traj)
    sizes = problem.sizes()
    # Four knots with 4 stance feet (37 / 18 / 56 each), one with 3 (28 / 18 / 51).
    assert sizes == {"variables": 4 * 37 + 28, "equalities": 5 * 18, "inequalities": 4 * 56 + 51}
    names = {name for _, name, _ in problem.rows}
    assert {"suf/base", "suf/torque", "suf/friction/LF_FOOT"} <= names
    assert not any(name.endswith("/margin") for name in names)  # constants in Problem 2: dropped


def test_block_with_symbolic_inputs(robot):
    """The same block with SX Jacobians, torques and forces (NLP Problem 3's situation)
    evaluates to the numeric block, and the SOCP optimum satisfies it with some rows active."""
    rng = np.random.default_rng(8)
    q, tau, lam = random_static_knot(robot, rng)
    stance = np.ones(4, bool)
    knot = knot_data(robot, q, tau, lam, stance)
    res = suf_at_knot(robot, q, tau, lam)
    nv, nj = robot.nv, robot.n_joints
    Js = ca.SX.sym("Js_T", nv, 12)
    Je = ca.SX.sym("Je_T", nv, 3)
    tau_s, lam_s = ca.SX.sym("tau", nj), ca.SX.sym("lam", 12)
    Kb, rho = ca.SX.sym("Kb", 12, 3), ca.SX.sym("rho")
    normals = np.tile([0.0, 0.0, 1.0], (4, 1))
    block = suf_constraints(Js, Je, tau_s, lam_s, Kb, rho, stance, normals, 0.7, robot.tau_max, robot.feet)
    fun = ca.Function("suf", [Js, Je, tau_s, lam_s, Kb, rho], [ca.vertcat(*[c.expr for c in block])])
    value = np.array(fun(knot.Js_T, knot.Je_T, tau, lam.reshape(-1), res.Kb_lambda, res.rho)).ravel()
    numeric = suf_constraints(knot.Js_T, knot.Je_T, tau, lam.reshape(-1), ca.DM(res.Kb_lambda), res.rho,
                              stance, normals, 0.7, robot.tau_max, robot.feet)
    ref = np.concatenate([np.array(ca.DM(c.expr)).ravel() for c in numeric])
    np.testing.assert_allclose(value, ref, rtol=1e-12, atol=1e-9)
    lb = np.concatenate([c.lb for c in block])
    ub = np.concatenate([c.ub for c in block])
    scale = np.maximum(1.0, np.abs(ref))
    assert np.all(ref >= lb - 1e-6 * scale) and np.all(ref <= ub + 1e-6 * scale)
    # The SOCP's limiting cone is active in the squared form too: t^2 - |u|^2 ~ 0.
    kind, name, row = res.limiting.split("/")
    if kind == "friction":
        group, index = f"suf/friction/{name}", FRICTION_ROW_NAMES.index(row)
    else:
        group, index = "suf/torque", 2 * robot.joint_index(name) + (row == "lower")
    at = 0
    for con in block:
        if con.name == group:
            margin_sq = ref[at + index]
        at += con.size
    assert abs(margin_sq) < 1e-5 * max(1.0, res.rho) ** 2
    assert [c.name for c in block][:2] == ["suf/rho", "suf/base"]


def test_infeasible_knot_is_dropped(robot, short_traj):
    traj = random_knots_trajectory(robot, [(short_traj.q[k], short_traj.tau[k], short_traj.contact_forces[k])
                                           for k in range(3)])
    tau = traj.tau.copy()
    tau[1, 0] = robot.tau_max[0] + 10.0
    traj.tau = tau
    res = suf_single_nlp(robot, traj)
    assert np.isnan(res.rho[1]) and "torque/LF_HAA/upper violated by 10 N m" in res.dropped[1]
    assert res.success and np.all(np.isfinite(res.rho[[0, 2]]))

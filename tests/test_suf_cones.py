"""The one list of SUF cones and its two renderings: the CasADi block (NLP Problems 2 and 3)
writes every cone of the list, the conic program every cone but the implied ``-n`` rows, with
the two torque cones of a joint merged; both use the list's names."""

from __future__ import annotations

import casadi as ca
import numpy as np

from roloma.suf import suf_at_knot, suf_cones, suf_constraints
from roloma.suf.cones import FRICTION, TORQUE, IMPLIED_ROWS
from roloma.suf.friction import FRICTION_ROW_NAMES, friction_rows
from roloma.suf.kinematics import knot_data
from roloma.suf.polytope import RejectablePolytope
from roloma.suf.testing import random_static_knot


def test_the_list_counts_the_cones_of_table_ii(robot) -> None:
    cones = suf_cones(robot.feet, robot.joint_names, [True] * 4)
    names = [c.name for c in cones]
    assert len(set(names)) == len(names)
    assert sum(c.kind == FRICTION for c in cones) == 5 * 4 == 20
    assert sum(c.kind == TORQUE for c in cones) == 2 * robot.n_joints == 36
    assert {c.row for c in cones if c.implied} == set(IMPLIED_ROWS) == {"-n"}
    one_leg_up = suf_cones(robot.feet, robot.joint_names, [True, False, True, True])
    assert not any(c.owner == robot.feet[1] for c in one_leg_up)


def test_the_block_renders_every_cone_in_list_order(robot) -> None:
    """Numeric knot: each cone group's margins are the list's rows, against the formulas
    ``-a^T lambda`` (friction rows of :func:`friction_rows`) and ``tau_max -+ tau``."""
    rng = np.random.default_rng(4)
    nf, nj = len(robot.feet), robot.n_joints
    lam = rng.normal(size=3 * nf)
    tau = rng.normal(size=nj)
    stance = [True, False, True, True]
    normals = np.tile([0.0, 0.0, 1.0], (nf, 1))
    groups = suf_constraints(rng.normal(size=(6 + nj, 3 * nf)), rng.normal(size=(6 + nj, 3)), tau, lam,
                             np.zeros((3 * nf, 3)), 1.0, stance, normals, 0.6, robot.tau_max, robot.feet,
                             robot.joint_names)
    by_name = {g.name: g for g in groups}
    listed = suf_cones(robot.feet, robot.joint_names, stance)
    rendered = [c for g in groups if not g.name.endswith("/margin") for c in g.cones]
    assert rendered == list(listed)
    for g in groups:
        if not g.cones or g.name.endswith("/margin"):
            continue
        margin = np.array(ca.evalf(by_name[g.name + "/margin"].expr)).ravel()
        expected = [
            -friction_rows(normals[c.index], 0.6)[c.row_index] @ lam[3 * c.index: 3 * c.index + 3]
            if c.kind == FRICTION else robot.tau_max[c.index] + (1 if c.row_index else -1) * tau[c.index]
            for c in g.cones
        ]
        assert np.allclose(margin, expected, rtol=0, atol=1e-12)


def test_the_socp_and_the_lp_name_their_cones_from_the_list(robot) -> None:
    q, tau, lam = random_static_knot(robot, np.random.default_rng(5))
    ks = suf_at_knot(robot, q, tau, lam)
    listed = suf_cones(robot.feet, robot.joint_names, [True] * 4)
    friction = [c.name for c in listed if c.kind == FRICTION and not c.implied]
    assert [n for n in ks.cone_names if n.startswith("friction/")] == friction  # 16: no "-n"
    torque = {c.name for c in listed if c.kind == TORQUE}
    merged = [n for n in ks.cone_names if n.startswith("torque/")]
    assert len(merged) == robot.n_joints and set(merged) <= torque  # one cone per joint, named by side
    for name in merged:
        j = robot.joint_names.index(name.split("/")[1])
        assert name.endswith("/upper") == (tau[j] >= 0)
    assert ks.limiting in ks.cone_names
    poly = RejectablePolytope.from_knot(knot_data(robot, q, tau, lam, np.ones(4, bool)), robot.feet, robot.joint_names)
    assert list(poly.row_names) == [c.name for c in listed]  # the LP keeps every row
    assert FRICTION_ROW_NAMES[-1] in IMPLIED_ROWS


def test_pyramid_parameter_holds_the_rows_for_any_normal() -> None:
    """The symbolic pyramid on :func:`pyramid_mask`'s pattern, filled with its parameter
    values, is :func:`friction_rows` exactly: no nonzero falls outside the pattern, and the
    pattern does not depend on mu."""
    from roloma.suf.block import pyramid_parameter
    from roloma.suf.friction import pyramid_mask

    rng = np.random.default_rng(6)
    normals = [np.array([0.0, 0.0, 1.0]), np.array([0.0, 0.6, 0.8]), np.array([1.0, 0.0, 0.0])]
    normals += [n / np.linalg.norm(n) for n in rng.normal(size=(5, 3))]
    for n in normals:
        patterns = set()
        for mu in (0.2, 0.7, 1.3):
            rows, par, values = pyramid_parameter(n, mu)
            filled = np.array(ca.evalf(ca.substitute(ca.densify(rows), par, ca.DM(values))))
            assert np.array_equal(filled, friction_rows(n, mu))
            patterns.add(tuple(map(tuple, rows.sparsity().get_triplet())))
        assert len(patterns) == 1
        assert int(rows.nnz()) == int(pyramid_mask(n).sum())

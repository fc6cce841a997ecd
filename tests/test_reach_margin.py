"""``PlanOptions.reach_margin``: every foot stays between ``MIN_REACH_FRACTION L`` and
``(1 - m) L`` from its hip at every knot.

The leg length ``L`` (:meth:`roloma.robot.Robot.leg_reach`, an L-BFGS-B search) is checked
against a dense grid over the knee's range; the rows ``feet/reach/<foot>`` against Pinocchio's
hip-foot distances at random configurations; planned trajectories against the same Pinocchio
distances (not the certificate's numbers); margin 0 is today's plan."""

from __future__ import annotations

import argparse

import numpy as np
import pinocchio as pin
import pytest

from roloma.commands._problem3_options import add_problem3_arguments, plan_options
from roloma.nlp.problem1 import build_problem1
from roloma.nlp.scenario import MIN_REACH_FRACTION
from roloma.planning import PlanOptions, PlanOptionsError, plan
from roloma.task import preset_task

#: A small task: the wheel at 5 Hz (21 knots); its Problem 1 plan stands on straight legs.
RATE_HZ = 5
MARGIN = 0.1
#: Knee angles of the grid the leg length is checked against.
GRID = 4001
#: The grid's step leaves the maximum this far below the true one [m].
GRID_TOL_M = 1e-5
#: Planned distances may pass their limit by the solver's tolerance [m].
PLAN_TOL_M = 1e-6


def hip_foot_distances(robot, q: np.ndarray) -> np.ndarray:
    """(M, n_feet) distances [m] from each foot to its hip joint's origin (Pinocchio's oMi)."""
    model, data = robot.model, robot.model.createData()
    hips = [model.getJointId(robot.leg_reach(f).hip_joint) for f in robot.feet]
    out = []
    for qk in np.atleast_2d(q):
        pin.framesForwardKinematics(model, data, robot.layout.q_to_pinocchio(qk))
        out.append([np.linalg.norm(data.oMf[robot.frame_id(f)].translation - data.oMi[h].translation)
                    for f, h in zip(robot.feet, hips)])
    return np.array(out)


@pytest.fixture(scope="module")
def wheel():
    return preset_task("wheel", rate_hz=RATE_HZ)


@pytest.fixture(scope="module")
def plans(robot, sym, wheel):
    """Problem 1 without the margin, with margin 0 and with :data:`MARGIN`; Problem 3 with it."""
    out = {m: plan(wheel, robot, PlanOptions(reach_margin=m) if m is not None else PlanOptions(), sym=sym)
           for m in (None, 0.0, MARGIN)}
    out["p3"] = plan(wheel, robot, PlanOptions(problem=3, reach_margin=MARGIN), sym=sym, baseline=out[MARGIN])
    for m, result in out.items():
        assert result.success, (m, result.failure_reason())
    return out


def test_leg_length_is_the_full_extension(robot):
    """ANYmal's leg: 0.5932 m from HFE to the foot with the knee straight (less than thigh
    0.2727 + shank 0.337 m: their lateral offsets lie along the knee axis)."""
    model, data = robot.model, robot.model.createData()
    for foot in robot.feet:
        leg = robot.leg_reach(foot)
        fid = robot.frame_id(foot)
        knee, hip = model.frames[fid].parentJoint, model.getJointId(leg.hip_joint)
        assert model.parents[knee] == hip and leg.hip_joint.endswith("_HFE")
        iq = model.joints[knee].idx_q
        best = 0.0
        for angle in np.linspace(model.lowerPositionLimit[iq], model.upperPositionLimit[iq], GRID):
            q = pin.neutral(model)
            q[iq] = angle
            pin.framesForwardKinematics(model, data, q)
            best = max(best, float(np.linalg.norm(data.oMf[fid].translation - data.oMi[hip].translation)))
        links = np.linalg.norm(model.jointPlacements[knee].translation) + np.linalg.norm(model.frames[fid].placement.translation)
        assert best - 1e-12 <= leg.length_m <= best + GRID_TOL_M
        assert leg.length_m < links
    assert robot.leg_reach("LH_FOOT").length_m == pytest.approx(0.5932, abs=1e-4)


def test_leg_reach_is_kept_per_joint_limits():
    """The search runs once per leg and joint limits: a second call returns the kept result; a
    narrower knee range (bent at least 1 rad) is searched again and matches the grid's maximum."""
    from roloma import load_robot

    robot = load_robot()
    model, data = robot.model, robot.model.createData()
    first = robot.leg_reach("LF_FOOT")
    assert robot.leg_reach("LF_FOOT") is first
    fid = robot.frame_id("LF_FOOT")
    knee, hip = model.frames[fid].parentJoint, model.getJointId(first.hip_joint)
    iq = model.joints[knee].idx_q
    model.lowerPositionLimit[iq], model.upperPositionLimit[iq] = -1.8, -1.0
    bent = robot.leg_reach("LF_FOOT")
    best = 0.0
    for angle in np.linspace(-1.8, -1.0, GRID):
        q = pin.neutral(model)
        q[iq] = angle
        pin.framesForwardKinematics(model, data, q)
        best = max(best, float(np.linalg.norm(data.oMf[fid].translation - data.oMi[hip].translation)))
    assert bent.length_m < first.length_m - 0.05
    assert best - 1e-12 <= bent.length_m <= best + GRID_TOL_M


def test_rows_are_pinocchio_squared_distances(robot, sym, wheel):
    """``feet/reach/<foot>`` at random configurations is ``|foot - hip|^2 / L^2`` from Pinocchio,
    its bounds ``MIN_REACH_FRACTION^2`` and ``(1 - m)^2``, at every knot."""
    prob = build_problem1(wheel, robot, sym=sym, reach_margin=MARGIN)
    blocks = {b.name: b for b in prob.blocks if b.name.startswith("feet/reach/")}
    assert sorted(blocks) == sorted(f"feet/reach/{f}" for f in robot.feet)
    rng = np.random.default_rng(19)
    lay = robot.layout
    for _ in range(5):
        q = np.zeros(robot.nq)
        q[lay.base_position] = rng.normal(0.0, 0.5, 3)
        q[lay.base_mrp] = rng.uniform(-0.4, 0.4, 3)
        q[lay.joints] = rng.uniform(np.maximum(robot.q_lower, -np.pi), np.minimum(robot.q_upper, np.pi))
        d = hip_foot_distances(robot, q)[0]
        for i, foot in enumerate(robot.feet):
            b = blocks[f"feet/reach/{foot}"]
            L = robot.leg_reach(foot).length_m
            value = float(b.fun(q, b.params[:, 0]))
            assert value == pytest.approx(d[i] ** 2 / L**2, rel=1e-12)
            assert np.all(b.ub == pytest.approx((1 - MARGIN) ** 2))
            assert np.all(b.lb == pytest.approx(MIN_REACH_FRACTION**2))
    assert blocks[f"feet/reach/{robot.feet[0]}"].index.shape[1] == prob.scenario.n_knots


def test_plan_keeps_the_margin(robot, plans):
    """Without the margin the wheel stands on straight legs; with it, Problems 1 and 3 keep every
    foot within its band at every knot (Pinocchio), and the certificate says so."""
    L = np.array([robot.leg_reach(f).length_m for f in robot.feet])
    free = hip_foot_distances(robot, plans[None].trajectory.q)
    assert free.max() > 0.99 * L.max()  # the margin binds
    for key in (MARGIN, "p3"):
        result = plans[key]
        d = hip_foot_distances(robot, result.trajectory.q)
        assert np.all(d <= (1 - MARGIN) * L + PLAN_TOL_M), key
        assert np.all(d >= MIN_REACH_FRACTION * L - PLAN_TOL_M), key
        assert d.max() > (1 - MARGIN) * L.max() - 1e-3  # at the limit somewhere
        assert "feet/reach" in result.certificate.violations
        assert result.certificate.violations["feet/reach"] <= result.certificate.tolerance
    assert plans["p3"].baseline is plans[MARGIN]


def test_margin_zero_is_todays_plan(robot, sym, wheel, plans):
    """Margin 0 builds no reach rows and gives the same objective, bit for bit."""
    assert plans[0.0].solution.objective == plans[None].solution.objective
    assert np.array_equal(plans[0.0].trajectory.q, plans[None].trajectory.q)
    assert "feet/reach" not in plans[0.0].certificate.violations
    prob = build_problem1(wheel, robot, sym=sym)
    assert not any(b.name.startswith("feet/reach") for b in prob.blocks)
    assert prob.scenario.reach == ()


@pytest.mark.parametrize("margin", [-0.1, 0.5, 1.0, True, "0.1", float("nan")])
def test_bad_margin_is_refused(margin):
    with pytest.raises(PlanOptionsError, match="plan option 'reach_margin'"):
        PlanOptions(reach_margin=margin)


def test_cli_option(robot, sym, wheel, plans):
    parser = argparse.ArgumentParser()
    add_problem3_arguments(parser)
    assert plan_options(parser.parse_args([]), 1, False).reach_margin == 0.0
    assert plan_options(parser.parse_args(["--reach-margin", "0.1"]), 3, False).reach_margin == MARGIN
    with pytest.raises(PlanOptionsError, match="reach_margin"):
        plan(wheel, robot, PlanOptions(problem=3), sym=sym, baseline=plans[MARGIN])


def test_sweep_plans_with_the_reach_margin():
    """``SweepSettings.reach_margin`` is validated like the plan option and names the plan files."""
    from roloma.sim.sweep import SweepSettings, plan_tag

    assert SweepSettings().reach_margin == 0.0 and plan_tag("wheel", 10.0) == "wheel_10hz"
    assert plan_tag("bucket", 25.0, 0.2, MARGIN) == "bucket_25hz_fm0.2_rm0.1"
    with pytest.raises(PlanOptionsError, match="reach_margin"):
        SweepSettings(reach_margin=0.5)


def test_the_file_records_the_margin_and_its_recheck_checks_the_reach(robot, plans, tmp_path):
    """A plan's reach margin is stored in its file and the loaded file's re-check (what analyze
    and simulate run) checks the feet's hip distances again; a larger margin than planned fails
    it, and a plan without a margin has no such group."""
    from roloma.planning.recheck import recheck_trajectory
    from roloma.trajectory import load_trajectory, save_trajectory

    assert plans[MARGIN].trajectory.reach_margin == MARGIN
    assert plans[MARGIN].as_summary()["reach_margin"] == MARGIN  # plan --json says so too
    back = load_trajectory(save_trajectory(plans[MARGIN].trajectory, tmp_path / "margin.h5"))
    assert back.reach_margin == MARGIN
    cert = recheck_trajectory(back, robot).certificate
    assert "feet/reach" in cert.violations and cert.passed, cert.worst(3)
    back.reach_margin = 0.45  # the plan's feet are beyond 0.55 L somewhere
    tight = recheck_trajectory(back, robot).certificate
    assert tight.violations["feet/reach"] > tight.tolerance_of("feet/reach")
    plain = load_trajectory(save_trajectory(plans[None].trajectory, tmp_path / "plain.h5"))
    assert plain.reach_margin == 0.0
    assert "feet/reach" not in recheck_trajectory(plain, robot).certificate.violations


@pytest.mark.parametrize("margin", [0.5, 0.9, -0.1])
def test_a_file_with_a_margin_the_planner_refuses_is_refused(plans, tmp_path, margin):
    """The file reader applies the planner's range (one rule, :mod:`roloma.margins`): a reach
    margin that ``PlanOptions`` refuses is a malformed file naming the attribute."""
    import h5py

    from roloma.errors import TrajectoryFileError
    from roloma.trajectory import load_trajectory, save_trajectory

    path = save_trajectory(plans[MARGIN].trajectory, tmp_path / "margin.h5")
    with h5py.File(path, "r+") as f:
        f.attrs["reach_margin"] = margin
    with pytest.raises(TrajectoryFileError, match=r"'reach_margin' must be a number with 0 <= margin < 0\.5"):
        load_trajectory(path)

"""Stepping playback under the whole-body QP: swing paths, stance switching, force ramps.

Independent sources: finite differences for the swing paths' derivatives, Pinocchio's foot
kinematics for the footholds, a re-computation of the lift-off ramps from the plan's forces,
Pinocchio's RNEA for the QP with a force cap, MuJoCo's own foot positions for the playback of
hind_foot_lift (planned at 25 Hz, Problem 1: the plan whose LF foot slipped at 1.52 s when its
RH foot dropped 101 N within one knot).
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

pytest.importorskip("mujoco")
pytest.importorskip("proxsuite")

from roloma.sim.model import SimModel  # noqa: E402
from roloma.sim.playback import PlaybackSettings, play_trajectory  # noqa: E402
from roloma.sim.push import PlannedHandForce, ground_of  # noqa: E402
from roloma.sim.swing import SwingPaths  # noqa: E402
from roloma.sim.testing import standing_knot_with_suf  # noqa: E402
from roloma.sim.wbc import WbcSettings, WholeBodyQp  # noqa: E402
from roloma.sim.wbc_control import WbcOptions  # noqa: E402
from roloma.sim.wbc_reference import (  # noqa: E402
    LOAD_MARGIN, WbcKnotHold, WbcPlanReference, interval_stance,
)

LIFT_RATE_HZ = 25.0


@pytest.fixture(scope="module")
def lift(robot):
    """hind_foot_lift at 25 Hz (Problem 1, certified)."""
    from roloma.planning import plan
    from roloma.task import preset_task

    result = plan(preset_task("hind_foot_lift").with_rate(LIFT_RATE_HZ), robot)
    assert result.success
    return result.trajectory


@pytest.mark.parametrize("kind", ["smooth", "plan"])
def test_swing_paths_start_and_end_at_the_footholds_with_exact_derivatives(robot, lift, kind):
    """Each swing path starts at the lift-off foothold and ends at the touch-down foothold
    (Pinocchio's foot points at those knots) at rest; its velocity and acceleration are the
    central differences of its position and velocity; the smooth path's apex is ``h`` above
    the footholds' line at mid-swing."""
    paths = SwingPaths(robot, lift, kind=kind)
    foot = robot.feet.index("RH_FOOT")
    (t0, t1, p0, p1), = paths.phases[foot]
    t = lift.t - lift.t[0]
    sched = lift.contact_schedule[:, foot]
    k0 = int(np.flatnonzero(sched[:-1] & ~sched[1:])[0])
    k1 = k0 + 1 + int(np.flatnonzero(sched[k0 + 1:])[0])
    assert (t0, t1) == pytest.approx((t[k0], t[k1]))
    assert np.allclose(p0, robot.foot_positions(lift.q[k0])[foot]) and np.allclose(p1, robot.foot_positions(lift.q[k1])[foot])
    start, end = paths.point(foot, t0, t1, p0, p1, t0), paths.point(foot, t0, t1, p0, p1, t1)
    assert np.allclose(start[0], p0, atol=1e-12) and np.allclose(end[0], p1, atol=1e-12)
    assert np.allclose(start[1], 0.0, atol=1e-9) and np.allclose(end[1], 0.0, atol=1e-9)
    eps = 1e-6
    for j in range(1, int(round((t1 - t0) * LIFT_RATE_HZ)), 4):  # inside the knot intervals (the
        ts = t0 + (j + 0.37) / LIFT_RATE_HZ                        # spline's acceleration jumps at knots)
        x, xp, xm = (paths.targets(ts + d)[foot] for d in (0.0, eps, -eps))
        assert np.allclose(x[1], (xp[0] - xm[0]) / (2 * eps), atol=1e-5 * max(1.0, np.abs(x[1]).max()))
        assert np.allclose(x[2], (xp[1] - xm[1]) / (2 * eps), atol=1e-4 * max(1.0, np.abs(x[2]).max()))
    if kind == "smooth":
        mid = paths.targets(0.5 * (t0 + t1))[foot][0]
        assert (mid - 0.5 * (p0 + p1)) @ lift.contact_normals[foot] == pytest.approx(paths.height_m, abs=1e-12)
    else:  # through the plan's foot points at its knots
        for k in range(k0 + 1, k1):
            assert np.allclose(paths.targets(t[k])[foot][0], robot.foot_positions(lift.q[k])[foot], atol=1e-9)
    assert paths.targets(t0 - 0.01) is None  # after t1: the touch-down search (test_sim_touchdown)
    assert SwingPaths(robot, lift, kind=kind, search_speed_m_s=0.0).targets(t1 + 0.01) is None


def test_interval_stance_and_unloading_ramp(robot, lift):
    """A foot is in stance over an interval only if it is at both knots; before a lift-off its
    normal force is capped by 1.5 times its largest planned normal force over the ramp, times
    the time left over the ramp (recomputed here from the plan's forces)."""
    sched = lift.contact_schedule
    stance = interval_stance(sched)
    assert np.array_equal(stance[:-1], sched[:-1] & sched[1:]) and np.array_equal(stance[-1], sched[-1])
    ramp = 0.1
    ref = WbcPlanReference(lift, robot.layout, ramp_s=ramp, caps=True)
    foot = robot.feet.index("RH_FOOT")
    t = lift.t - lift.t[0]
    k_lift = int(np.flatnonzero(sched[:-1, foot] & ~sched[1:, foot])[0])
    window = (t >= t[k_lift] - ramp - 1e-9) & (t <= t[k_lift] + 1e-9)
    f0 = LOAD_MARGIN * (lift.contact_forces[window[:-1], foot] @ lift.contact_normals[foot]).max()
    for frac in (0.25, 0.5, 0.75):
        caps = ref.force_caps(t[k_lift] - frac * ramp)
        assert caps[foot] == pytest.approx(frac * f0, rel=1e-9)
        assert np.all(np.isinf(np.delete(caps, foot)))
    assert ref.force_caps(t[k_lift] - 2 * ramp) is None
    assert not ref.joints(t[k_lift] + 1e-3).stance[foot] and ref.joints(t[k_lift] - 1e-3).stance[foot]


def test_qp_with_a_normal_force_cap_and_minimum(robot):
    """With one foot's normal force capped at 10 N and the others at least 40 N, the QP's
    solution meets both bounds (to the QP tolerance) and Pinocchio's RNEA:
    ``RNEA(q, v, a) = S^T tau + sum_i J_c,i^T lambda_i``."""
    traj, _ = standing_knot_with_suf(robot)
    ref = WbcKnotHold(traj, robot.layout, 0).joints(0.0)
    cap = np.full(len(robot.feet), np.inf)
    cap[0] = 10.0
    ref.normal_force_cap_N, ref.min_normal_force_N = cap, 40.0
    settings = WbcSettings()
    qp = WholeBodyQp(robot, traj.contact_normals, traj.friction_coefficient, settings)
    q, v = traj.q[0], np.zeros(robot.nv)
    x = qp.solve(q, v, ref, robot.foot_positions(q))
    nv, nj = robot.nv, robot.n_joints
    a, tau, lam = x[:nv], x[nv:nv + nj], x[nv + nj:].reshape(-1, 3)
    normal = np.einsum("ij,ij->i", lam, traj.contact_normals)
    assert normal[0] <= 10.0 + 1e-5 and normal[0] > 5.0  # the planned ~100 N is cut to the cap
    assert np.all(normal[1:] >= min(40.0, 10.0) - 1e-5)
    model, data = robot.model, robot.model.createData()
    q_pin = robot.layout.q_to_pinocchio(q)
    pin.computeJointJacobians(model, data, q_pin)
    pin.updateFramePlacements(model, data)
    rhs = np.zeros(nv)
    rhs[robot.layout.joints] = tau
    for i, foot in enumerate(robot.feet):
        j = pin.getFrameJacobian(model, data, robot.frame_id(foot), pin.LOCAL_WORLD_ALIGNED)
        d = -settings.contact_offset_m * traj.contact_normals[i]
        rhs += j[:3].T @ lam[i] + j[3:].T @ np.cross(d, lam[i])
    assert np.allclose(pin.rnea(model, data, q_pin, v, a), rhs, atol=1e-4)


def test_planned_hand_force_is_applied_at_the_hand_point(robot):
    """The plan's hand force (e.g. the bucket's rope) goes into ``xfrc_applied`` of the hand
    body as the force and its moment about the body's CoM (recomputed with np.cross)."""
    traj, _ = standing_knot_with_suf(robot)
    traj.hand_force = np.tile([10.8, -2.0, 3.0], (traj.n_knots - 1, 1))
    sim = SimModel(robot, ground_of(traj, robot, 0), q_contact=traj.q[0])
    sim.set_state(traj.q[0])
    env = PlannedHandForce(sim, traj)
    assert env.active
    env(0.0)
    f = sim.data.xfrc_applied[sim.hand_body]
    arm = sim.data.site_xpos[sim.hand_site] - sim.data.xipos[sim.hand_body]
    assert np.allclose(f[:3], traj.hand_force[0]) and np.allclose(f[3:], np.cross(arm, traj.hand_force[0]))


def test_hind_foot_lift_is_tracked_and_the_foot_lands_on_its_foothold(robot, lift):
    """Under the WBC (observer, nominal model) hind_foot_lift is tracked: hand within 2 cm,
    no stance foot slips or lifts 1 cm (the feet in stance; the swing foot from its
    touch-down on); the RH foot ends within 1 cm of its planned foothold (Pinocchio at the
    last knot), the others within 1 cm of theirs."""
    report = play_trajectory(robot, lift, PlaybackSettings(wbc=WbcOptions()))
    assert not report.failed, report.summary()
    assert report.hand_error_m.max() < 0.02
    assert report.max_slip_m.max() < 0.01 and report.max_lift_m.max() < 0.01
    planned = robot.foot_positions(lift.q[-1])
    ground = np.asarray(lift.contact_normals[0])
    # MuJoCo's feet sink about a millimetre into the soft ground: compare along the ground and up
    offset = report.final_foot_positions_m - planned
    tangential = offset - np.outer(offset @ ground, ground)
    assert np.linalg.norm(tangential, axis=1).max() < 0.01
    assert np.abs(offset @ ground).max() < 0.01


@pytest.mark.slow
def test_bucket_with_the_reach_margin_is_tracked(robot):
    """The bucket at 25 Hz (Problem 1, reach margin 0.1: four steps backward pulling a rope)
    under the WBC (observer, nominal model; the touch-down search lands each foot, the QP's
    pyramids at 0.8 of the plan's friction): the hand stays within 2 cm and no stance foot
    slips or lifts 1 cm (MuJoCo's foot positions)."""
    from roloma.planning import PlanOptions, plan
    from roloma.task import preset_task

    result = plan(preset_task("bucket").with_rate(LIFT_RATE_HZ), robot, PlanOptions(reach_margin=0.1))
    assert result.success
    report = play_trajectory(robot, result.trajectory, PlaybackSettings(wbc=WbcOptions()))
    assert not report.failed, report.summary()
    assert report.hand_error_m.max() < 0.02
    assert report.max_slip_m.max() < 0.01 and report.max_lift_m.max() < 0.01

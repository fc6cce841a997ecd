"""The whole-body QP controller, the momentum observer, and the WBC's push rejection.

Independent sources: Pinocchio's RNEA and frame kinematics for the QP's solution (dynamics,
contact accelerations), the planner's friction pyramid rows, a second QP solver (Clarabel);
the force actually applied in MuJoCo for the observer; the SUF's SOCP (``rho``) and its
directional LPs for the push tests. Hand-made static knots (:mod:`roloma.sim.testing`), so
no NLP runs here except the wheel plan's Problem 1.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pinocchio as pin
import pytest

pytest.importorskip("mujoco")
pytest.importorskip("proxsuite")

from roloma.sim.controller import run_loop  # noqa: E402
from roloma.sim.experiment import push_directions, static_capacities  # noqa: E402
from roloma.sim.model import SimModel  # noqa: E402
from roloma.sim.observer import MomentumObserver, ObserverSettings  # noqa: E402
from roloma.sim.playback import PlaybackSettings, play_trajectory  # noqa: E402
from roloma.sim.push import KnotPush, PushSettings, ground_of, run_pushes  # noqa: E402
from roloma.sim.testing import standing_knot_with_suf  # noqa: E402
from roloma.sim.wbc import WbcSettings, WholeBodyQp  # noqa: E402
from roloma.sim.wbc_control import WbcController, WbcKnotHold, WbcOptions  # noqa: E402
from roloma.suf.friction import friction_rows  # noqa: E402


@pytest.fixture(scope="module")
def standing(robot):
    return standing_knot_with_suf(robot)


def _split(robot, x):
    nv, nj = robot.nv, robot.n_joints
    return x[:nv], x[nv:nv + nj], x[nv + nj:].reshape(len(robot.feet), 3)


@pytest.mark.parametrize("solver", ["proxsuite", "clarabel"])
def test_qp_solution_satisfies_dynamics_contacts_and_cones(robot, standing, solver):
    """At a perturbed state with a 30 N hand force: the solution's ``(a, tau, lambda)`` satisfy
    RNEA(q, v, a) = S^T tau + sum J_c^T lambda + J_e^T f (Pinocchio, with the forces at the
    sphere bottoms), the stance feet's point accelerations equal the Baumgarte target, the
    friction pyramid rows and the torque limits hold; both solvers agree."""
    traj, _ = standing
    rng = np.random.default_rng(0)
    q = traj.q[0].copy()
    q[robot.layout.joints] += rng.normal(0, 0.02, robot.n_joints)
    v = rng.normal(0, 0.05, robot.nv)
    ref = WbcKnotHold(traj, robot.layout, 0).joints(0.0)
    ref.hand_force_N = np.array([10.0, -20.0, 20.0])
    anchors = robot.foot_positions(traj.q[0])
    settings = WbcSettings(solver=solver)
    qp = WholeBodyQp(robot, traj.contact_normals, traj.friction_coefficient, settings)
    a, tau, lam = _split(robot, qp.solve(q, v, ref, anchors))

    model, data = robot.model, robot.model.createData()
    q_pin = robot.layout.q_to_pinocchio(q)
    pin.forwardKinematics(model, data, q_pin, v, a)
    pin.computeJointJacobians(model, data, q_pin)
    pin.updateFramePlacements(model, data)
    rhs = np.zeros(robot.nv)
    rhs[robot.layout.joints] = tau
    jac = lambda name: pin.getFrameJacobian(model, data, robot.frame_id(name), pin.LOCAL_WORLD_ALIGNED)  # noqa: E731
    for i, foot in enumerate(robot.feet):
        j = jac(foot)
        d = -settings.contact_offset_m * traj.contact_normals[i]
        # force at p + d: linear part f, moment d x f about the foot frame point
        rhs += j[:3].T @ lam[i] + j[3:].T @ np.cross(d, lam[i])
        acc = pin.getFrameClassicalAcceleration(model, data, robot.frame_id(foot), pin.LOCAL_WORLD_ALIGNED).linear
        target = (-settings.gains.contact_kd * (j[:3] @ v)
                  - settings.gains.contact_kp * (data.oMf[robot.frame_id(foot)].translation - anchors[i]))
        assert np.allclose(acc, target, atol=1e-4), (foot, acc, target)
        assert np.all(friction_rows(traj.contact_normals[i], traj.friction_coefficient) @ lam[i] <= 1e-5)
    rhs += jac(robot.hand)[:3].T @ ref.hand_force_N
    rnea = pin.rnea(model, data, q_pin, v, a)
    assert np.allclose(rnea, rhs, atol=1e-4 * (1 + np.abs(rnea).max()))
    assert np.all(np.abs(tau) <= robot.tau_max + 1e-6)
    # the foot forces carry the weight and the push's vertical part
    assert abs(lam[:, 2].sum() - (robot.mass_kg * 9.81 - 20.0)) < 0.05 * robot.mass_kg * 9.81
    other = WholeBodyQp(robot, traj.contact_normals, traj.friction_coefficient,
                        replace(settings, solver="clarabel" if solver == "proxsuite" else "proxsuite"))
    x2 = other.solve(q, v, ref, anchors)
    assert np.allclose(x2, qp.last_x, atol=1e-3 * (1 + np.abs(x2).max()))


def test_wbc_at_rest_reproduces_the_static_plan(robot, standing):
    """Holding the standing knot, the torques and foot forces of the QP after 0.3 s are the
    plan's static ones (minimum-norm forces of :func:`static_forces`, independent of the QP)
    and the measured MuJoCo foot forces agree."""
    traj, _ = standing
    sim = SimModel(robot, ground_of(traj, robot, 0), q_contact=traj.q[0])
    controller = WbcController(sim, traj.contact_normals, traj.friction_coefficient)
    sim.set_state(traj.q[0])
    run_loop(controller, WbcKnotHold(traj, robot.layout, 0), 0.3)
    _, tau, lam = _split(robot, controller.qp.last_x)
    assert np.allclose(tau, traj.tau[0], atol=0.5)
    assert np.allclose(lam, traj.contact_forces[0], atol=1.0)
    assert np.allclose(sim.foot_contact_forces(), traj.contact_forces[0], atol=2.0)
    assert np.median(controller.solve_times_s) < 0.01


@pytest.mark.parametrize("rows", ["arm", "all"])
def test_momentum_observer_estimates_a_constant_hand_force(robot, standing, rows):
    """A constant 30 N force applied in MuJoCo at the hand (the WBC not told): after 0.3 s
    (15 time constants at 50 rad/s) the observer's estimate is within 1.5 N of it; before the
    push the estimate is ~0. Independent: the force written into ``xfrc_applied``."""
    traj, _ = standing
    sim = SimModel(robot, ground_of(traj, robot, 0), q_contact=traj.q[0])
    observer = MomentumObserver(robot, traj.contact_normals, ObserverSettings(bandwidth_rad_s=50.0, rows=rows))
    controller = WbcController(sim, traj.contact_normals, traj.friction_coefficient, estimator=observer)
    hold = WbcKnotHold(traj, robot.layout, 0)
    sim.set_state(traj.q[0])
    run_loop(controller, hold, 0.3)
    assert np.linalg.norm(controller.last_estimate) < 1.0
    applied = np.array([0.0, 18.0, -24.0])

    def constant(t_s: float) -> None:  # noqa: ARG001 - a step, held
        sim.data.xfrc_applied[sim.hand_body, :3] = applied
        lever = sim.data.site_xpos[sim.hand_site] - sim.data.xipos[sim.hand_body]
        sim.data.xfrc_applied[sim.hand_body, 3:] = np.cross(lever, applied)

    run_loop(controller, hold, 0.3, t0_s=0.3, disturbance=constant)
    assert np.linalg.norm(controller.last_estimate - applied) < 1.5, controller.last_estimate
    # the observer's foot forces carry the weight and the downward push
    if rows == "all":
        assert abs(observer.contact_forces[:, 2].sum() - (robot.mass_kg * 9.81 - applied[2])) < 5.0


@pytest.mark.parametrize("estimator", ["perfect", "observer"])
def test_wbc_push_below_the_suf_never_fails(robot, standing, estimator):
    """With the hand force in the QP's dynamics, 0.95 rho from all 29 directions never fails;
    in the weakest static direction a push to 1.5x its LP capacity fails, at a force of at
    least 0.95 rho."""
    traj, rho = standing
    dirs = push_directions(robot, traj, 0, 26)
    settings = PushSettings(ramp_N_s=100.0, max_force_N=0.95 * rho, settle_s=0.3,
                            wbc=WbcOptions(estimator=estimator))
    setup = KnotPush(robot, traj, 0, settings)
    if estimator == "perfect":
        for o in run_pushes(setup, dirs, processes=2, progress=False):
            assert not o.failed, (o.name, o.mode, o.foot, o.capacity_N)
    lp = static_capacities(robot, traj, 0, dirs)
    weakest = dirs[int(np.nanargmin(lp))]
    strong = replace(settings, max_force_N=1.5 * float(np.nanmin(lp)))
    outcome = KnotPush(robot, traj, 0, strong).run(weakest)
    assert outcome.failed
    assert 0.95 * rho <= outcome.capacity_N < 1.5 * float(np.nanmin(lp))


def test_settings_are_checked():
    from roloma.sim.errors import SimError

    with pytest.raises(SimError, match="solver"):
        WbcSettings(solver="magic")
    with pytest.raises(SimError, match="estimator"):
        WbcOptions(estimator="magic")
    with pytest.raises(SimError, match="forces"):
        WbcOptions(forces="magic")
    with pytest.raises(SimError, match="bandwidth"):
        ObserverSettings(bandwidth_rad_s=0.0)


def test_wbc_plays_the_wheel_plan(robot, sym):
    """The 25 Hz wheel plan (Problem 1) under the WBC: the hand within 2 cm of its planned
    position at every knot, no stance foot slips or lifts over 1 cm (measured in MuJoCo
    against the plan's own knots)."""
    from roloma.planning import PlanOptions, plan
    from roloma.task import preset_task

    result = plan(preset_task("wheel", rate_hz=25), robot, PlanOptions(problem=1), sym=sym)
    assert result.success, result.failure_reason()
    report = play_trajectory(robot, result.trajectory, PlaybackSettings(wbc=WbcOptions()))
    assert not report.failed, report.summary()
    assert report.hand_error_m.max() < 0.02
    assert report.max_slip_m.max() < 0.01 and report.max_lift_m.max() < 0.01


def test_realism_perturbs_the_model_and_delays_the_signals(robot, standing):
    """Mismatch: every link mass within +-10 % of the Pinocchio model's (independent: the
    URDF inertias), friction scaled by 0.8; the channel returns readings and commands exactly
    the set number of ticks late."""
    from roloma.sim.realism import Realism

    traj, _ = standing
    sim = SimModel(robot, ground_of(traj, robot, 0), q_contact=traj.q[0])
    nominal = sim.model.body_mass.copy()
    mu = sim.model.geom_friction[:, 0].copy()
    Realism.preset("mismatch").apply_to_model(sim)
    ratio = sim.model.body_mass[1:] / nominal[1:]
    assert np.all(np.abs(ratio - 1.0) <= 0.1 + 1e-12) and np.ptp(ratio) > 0.05
    pin_mass = sum(inertia.mass for inertia in robot.model.inertias)
    assert abs(nominal.sum() - pin_mass) < 1e-6 * pin_mass
    assert np.allclose(sim.model.geom_friction[:, 0], 0.8 * mu)
    channel = Realism(sensing_delay_s=2e-3, actuation_delay_s=3e-3).channel(1000.0)
    lay = robot.layout
    seen = [channel.measure(np.full(lay.nq, k), np.full(lay.nv, k), np.full(robot.n_joints, k), lay.joints)[0][0]
            for k in range(6)]
    assert seen == [0, 0, 0, 1, 2, 3]
    sent = [channel.command(np.full(robot.n_joints, k))[0] for k in range(6)]
    assert sent == [0, 0, 0, 0, 1, 2]


def test_simulate_command_with_the_wbc(robot, standing, tmp_path):
    """``roloma simulate --controller wbc --realism sensors`` plays the standing knot (exit 0)
    and says so in its JSON."""
    import json

    from roloma.__main__ import main
    from roloma.trajectory import save_trajectory

    traj, _ = standing
    path = save_trajectory(traj, tmp_path / "standing.h5")
    out = tmp_path / "o"
    assert main(["simulate", str(path), "--controller", "wbc", "--realism", "sensors", "--out", str(out)]) == 0
    payload = json.loads((out / "standing_sim.json").read_text())
    assert payload["controller"] == "wbc" and payload["estimator"] == "observer" and payload["realism"] == "sensors"
    assert payload["playback"]["tracked"] and payload["playback"]["hand_error_m"]["max"] < 0.005

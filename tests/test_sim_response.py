"""The SUF's own response to a push (decision rule), push recordings, and playback verdicts.

Independent sources: the SUF's SOCP (``rho``) and its directional LPs against the simulated
robot; the recorded run against the unrecorded one. Hand-made static knots
(:mod:`roloma.sim.testing`), so no NLP runs here.
"""

from __future__ import annotations

import json
from dataclasses import replace

import numpy as np
import pinocchio as pin
import pytest

pytest.importorskip("mujoco")

from roloma.__main__ import main  # noqa: E402
from roloma.sim.errors import SimError  # noqa: E402
from roloma.sim.experiment import push_directions, static_capacities  # noqa: E402
from roloma.sim.playback import PlaybackSettings, play_trajectory  # noqa: E402
from roloma.sim.push import KnotPush, PushSettings, decision_rule_gains, run_pushes  # noqa: E402
from roloma.sim.recording import record_push, write_push_animation  # noqa: E402
from roloma.sim.testing import standing_knot_with_suf  # noqa: E402
from roloma.trajectory import save_trajectory  # noqa: E402


@pytest.fixture(scope="module")
def standing(robot):
    return standing_knot_with_suf(robot)


def test_decision_rule_gains_hold_the_motion(robot, standing):
    """K_tau f with the SOCP's K_lambda f balances the hand force f without acceleration:
    the generalized force S^T K_tau f + J_s^T K_lambda f + J_e^T f vanishes. K_lambda is not
    returned, so check what can be checked with Pinocchio alone: the joint torques change
    linearly with f and are consistent with some foot forces, i.e. J_e^T f + S^T K_tau f lies
    in the range of J_s^T (least-squares residual ~0)."""
    traj, rho = standing
    k_tau = decision_rule_gains(robot, traj, 0)
    assert k_tau.shape == (robot.n_joints, 3)
    lay = robot.layout
    model, data = robot.model, robot.model.createData()
    q = lay.q_to_pinocchio(traj.q[0])
    pin.computeJointJacobians(model, data, q)
    pin.updateFramePlacements(model, data)

    def jac(frame):  # world-aligned point Jacobian (3, nv)
        return pin.getFrameJacobian(model, data, model.getFrameId(frame), pin.LOCAL_WORLD_ALIGNED)[:3]

    js = np.vstack([jac(foot) for foot in robot.feet])  # (3 nf, nv)
    je = jac(robot.hand)
    for f in np.eye(3) * rho:
        gen = je.T @ f
        gen[lay.joints] += k_tau @ f
        lam, *_ = np.linalg.lstsq(js.T, -gen, rcond=None)
        assert np.linalg.norm(js.T @ lam + gen) < 1e-8 * (1 + np.linalg.norm(gen))


def test_decision_rule_push_below_the_suf_never_fails(robot, standing):
    """With the SUF's response, 0.95 rho from all 29 directions never fails; with joint PD
    alone the same push fails in some direction or not (no claim), but the weakest direction's
    capacity under the decision rule is at least 0.95 rho and at most ~sqrt 2 x its LP
    capacity (MuJoCo's elliptic cone vs the LP's inner pyramid)."""
    traj, rho = standing
    dirs = push_directions(robot, traj, 0, 26)
    settings = PushSettings(ramp_N_s=100.0, max_force_N=0.95 * rho, settle_s=0.3, response="decision_rule")
    outcomes = run_pushes(KnotPush(robot, traj, 0, settings), dirs, processes=2, progress=False)
    for o in outcomes:
        assert not o.failed, (o.name, o.mode, o.foot, o.capacity_N)
    lp = static_capacities(robot, traj, 0, dirs)
    weakest = dirs[int(np.nanargmin(lp))]
    strong = replace(settings, max_force_N=3.0 * float(np.nanmin(lp)))
    outcome = KnotPush(robot, traj, 0, strong).run(weakest)
    assert outcome.failed
    assert 0.95 * rho <= outcome.capacity_N < np.sqrt(2.0) * float(np.nanmin(lp))


def test_push_recording_matches_the_run_and_animates(robot, standing, tmp_path):
    traj, rho = standing
    settings = PushSettings(ramp_N_s=100.0, max_force_N=3.0 * rho, settle_s=0.2)
    setup = KnotPush(robot, traj, 0, settings)
    direction = push_directions(robot, traj, 0, 1)[-1]  # pull to the right
    plain = setup.run(direction)
    outcome, rec = record_push(setup, direction, rate_hz=50.0, after_failure_s=0.2)
    assert json.dumps(outcome.to_dict(), sort_keys=True) == json.dumps(plain.to_dict(), sort_keys=True)
    rec.validate()
    assert rec.success is False and rec.problem == 0
    assert np.allclose(np.diff(rec.t), 0.02, atol=1e-9)
    # the recorded push ramps at the set rate along the direction, past the failure force
    mags = np.linalg.norm(rec.hand_force, axis=1)
    assert np.allclose(np.diff(mags), 100.0 * 0.02, atol=1e-6)
    assert np.allclose(rec.hand_force[-1] / mags[-1], direction.vector, atol=1e-9)
    assert mags[-1] >= plain.force_at_failure_N + 100.0 * 0.15
    # measured foot forces carry the robot's weight before the push grows
    weight = robot.mass_kg * 9.81
    assert abs(rec.contact_forces[0, :, 2].sum() - weight) < 0.05 * weight
    _, html = write_push_animation(setup, direction, tmp_path / "push.html")
    assert "meshcat" in html.read_text()[:200_000].lower()


def test_playback_verdict_and_exit_status(robot, standing, tmp_path):
    """A plan whose feed-forward torques have the wrong sign (the PD alone must hold twice the
    gravity torques: the robot sags) is not tracked: the report
    says FAILED and ``roloma simulate`` exits with status 1; the real plan is tracked."""
    traj, _ = standing
    good = play_trajectory(robot, traj, PlaybackSettings(settle_s=0.2, tail_s=0.3))
    assert not good.failed, good.summary()
    limp = replace(traj, tau=-traj.tau, extras={})
    bad = play_trajectory(robot, limp, PlaybackSettings(settle_s=0.2, tail_s=0.3))
    assert bad.failed and "FAILED" in bad.summary()
    ok_path = save_trajectory(traj, tmp_path / "standing.h5")
    bad_path = save_trajectory(limp, tmp_path / "limp.h5")
    assert main(["simulate", str(ok_path), "--out", str(tmp_path / "o")]) == 0
    # the limp plan's torques fail the certificate: refused (2) unless trusted, then it fails playback (1)
    assert main(["simulate", str(ok_path), str(bad_path), "--out", str(tmp_path / "o")]) == 2
    assert main(["simulate", str(ok_path), str(bad_path), "--out", str(tmp_path / "o"), "--trust-file"]) == 1
    assert main(["simulate", str(ok_path), "--animate", "--out", str(tmp_path / "o")]) == 2  # needs --push
    assert main(["simulate", str(ok_path), str(ok_path), "--out", str(tmp_path / "o")]) == 2  # same output names
    with pytest.raises(SimError, match="tolerance"):
        PlaybackSettings(hand_tolerance_m=0.0)
    with pytest.raises(SimError, match="response"):
        PushSettings(response="magic")

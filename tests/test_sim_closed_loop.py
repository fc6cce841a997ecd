"""Closed-loop playback and push tests in MuJoCo.

Independent sources: the plan (tracking errors), the SUF's SOCP (``rho``) and its directional
LPs (static capacities), against the simulated robot under the tracking controller. The
knots are hand-made static ones (:mod:`roloma.sim.testing`) so that no NLP runs here.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

pytest.importorskip("mujoco")

from roloma.__main__ import main  # noqa: E402
from roloma.sim.controller import PdGains, TrackingController  # noqa: E402
from roloma.sim.errors import SimError  # noqa: E402
from roloma.sim.experiment import compare_push_tests, push_test, static_capacities  # noqa: E402
from roloma.sim.playback import PlaybackSettings, play_trajectory  # noqa: E402
from roloma.sim.push import (  # noqa: E402
    KnotPush, PushSettings, fibonacci_directions, horizontal_pulls, run_pushes,
)
from roloma.sim.testing import slow_joint_trajectory, standing_knot_with_suf  # noqa: E402
from roloma.trajectory import save_trajectory  # noqa: E402

#: Stated tracking bound for the slow arm motion [m] (measured: about 1 mm with "drive").
HAND_TRACKING_M = 0.005



@pytest.fixture(scope="module")
def standing(robot):
    """Standing still at the nominal pose with static minimum-norm forces, and its SUF."""
    traj, rho = standing_knot_with_suf(robot)
    assert rho == pytest.approx(43.8, abs=0.5)  # docs/method.md §6 sanity value
    return traj, rho


def test_fibonacci_directions_cover_the_sphere():
    d = np.array([x.vector for x in fibonacci_directions(26)])
    np.testing.assert_allclose(np.linalg.norm(d, axis=1), 1.0)
    assert np.linalg.norm(d.mean(axis=0)) < 0.05
    # every unit vector is within 45 degrees of some direction
    probe = np.random.default_rng(0).normal(size=(500, 3))
    probe /= np.linalg.norm(probe, axis=1, keepdims=True)
    assert np.degrees(np.arccos((probe @ d.T).max(axis=1).min())) < 45.0
    pulls = horizontal_pulls(np.eye(3))
    np.testing.assert_allclose([p.vector for p in pulls], [[0, 1, 0], [-1, 0, 0], [0, -1, 0]], atol=1e-12)


@pytest.mark.parametrize("feedback", ["drive", "hold"])
def test_playback_tracks_slow_motion_without_slip(robot, feedback):
    """The arm's base joint turns 0.3 rad in 1.5 s at 50 Hz: the hand stays within
    HAND_TRACKING_M ("drive") or 2 x that ("hold", softer gains) of the plan, no stance foot
    slips or lifts (1 cm), no joint saturates."""
    traj = slow_joint_trajectory(robot, amplitude_rad=0.3, duration_s=1.5, rate_hz=50.0)
    report = play_trajectory(robot, traj, PlaybackSettings(feedback=feedback, settle_s=0.3, tail_s=0.2))
    bound = HAND_TRACKING_M * (1 if feedback == "drive" else 2)
    hand_path = np.ptp([robot.frame_placement(q, robot.hand).translation for q in traj.q], axis=0)
    assert np.linalg.norm(hand_path) > 0.1  # the hand really moves (> 10 cm)
    assert report.hand_error_m.max() < bound, report.summary()
    assert report.base_position_error_m.max() < 0.005
    assert report.base_orientation_error_deg.max() < 0.5
    assert not report.slipped and not report.lifted and report.failure == "none", report.summary()
    assert report.max_slip_m.max() < 1e-3
    assert report.saturated_fraction == 0.0
    assert report.settle_base_drop_m < 2e-3  # the soft contacts sink by about a millimetre
    d = report.to_dict()
    assert d["hand_error_m"]["rms"] <= d["hand_error_m"]["max"]


def test_push_below_half_the_suf_never_fails(robot, standing):
    """0.5 rho from six directions (three Fibonacci, three horizontal pulls): no failure."""
    traj, rho = standing
    dirs = fibonacci_directions(3) + horizontal_pulls(np.eye(3))
    settings = PushSettings(ramp_N_s=50.0, max_force_N=0.5 * rho, settle_s=0.3)
    outcomes = run_pushes(KnotPush(robot, traj, 0, settings), dirs, processes=2, progress=False)
    assert len(outcomes) == len(dirs)
    for o in outcomes:
        assert not o.failed, (o.name, o.mode, o.foot, o.capacity_N)
        assert o.capacity_N == pytest.approx(0.5 * rho)
        assert o.worst["slip_m"] < 2e-3 and o.worst["lift_m"] < 2e-3 and o.worst["hand_m"] < 0.05


def test_push_beyond_the_static_capacity_fails(robot, standing):
    """In the direction of smallest static capacity (directional LP) among 26, a ramp up to
    3x that capacity fails, and below it (the robot cannot do better than the LP's optimal
    redistribution, up to the friction cone: elliptic mu in MuJoCo vs the LP's pyramid)."""
    traj, rho = standing
    dirs = fibonacci_directions(26)
    lp = static_capacities(robot, traj, 0, dirs)
    assert np.nanmin(lp) >= rho - 1e-6  # the LP brackets the SUF from above
    weakest = dirs[int(np.nanargmin(lp))]
    settings = PushSettings(ramp_N_s=50.0, max_force_N=3.0 * np.nanmin(lp), settle_s=0.3)
    outcome = KnotPush(robot, traj, 0, settings).run(weakest)
    assert outcome.failed, outcome
    assert outcome.mode in ("slip", "lift", "hand", "tilt", "fall")
    assert outcome.capacity_N < np.sqrt(2.0) * np.nanmin(lp)


def test_push_runs_are_repeatable_across_processes(robot, standing):
    traj, rho = standing
    dirs = horizontal_pulls(np.eye(3))[:2]
    settings = PushSettings(ramp_N_s=100.0, max_force_N=2.0 * rho, settle_s=0.2)
    setup = KnotPush(robot, traj, 0, settings)
    serial = run_pushes(setup, dirs, processes=1, progress=False)
    forked = run_pushes(setup, dirs, processes=2, progress=False)
    def text(outcomes):  # NaN-safe comparison
        return [json.dumps(o.to_dict(), sort_keys=True) for o in outcomes]

    assert text(serial) == text(forked)


def test_push_test_result_compare_and_cli(robot, standing, tmp_path):
    traj, rho = standing
    settings = PushSettings(ramp_N_s=100.0, max_force_N=150.0, settle_s=0.2)
    dirs = horizontal_pulls(np.eye(3))
    result = push_test(robot, traj, knot=0, settings=settings, processes=1, progress=False,
                       label="standing", directions=dirs)
    assert result.rho_source == "file" and result.rho_N == pytest.approx(rho)
    assert result.empirical_suf_N == pytest.approx(min(o.capacity_N for o in result.outcomes))
    assert result.ratio == pytest.approx(result.empirical_suf_N / rho)
    assert "standing" in compare_push_tests([result, result])
    json.dumps(result.to_dict())

    path = save_trajectory(traj, tmp_path / "standing.h5")
    code = main(["simulate", str(path), "--push", "--directions", "1", "--workers", "1", "--ramp", "150",
                 "--max-force", "120", "--out", str(tmp_path / "out"), "--quiet"])
    assert code == 0
    payload = json.loads((tmp_path / "out" / "standing_sim.json").read_text())
    assert payload["push"]["n_directions"] == 4
    assert payload["push"]["predicted_suf_N"] == pytest.approx(rho)
    assert payload["playback"]["slipped"] is False
    assert (tmp_path / "out" / "standing_push.png").stat().st_size > 0


def test_invalid_inputs(robot, standing):
    traj, _ = standing
    with pytest.raises(SimError, match="knot"):
        KnotPush(robot, traj, 5)
    with pytest.raises(SimError, match="ramp_N_s"):
        PushSettings(ramp_N_s=0.0)
    with pytest.raises(SimError, match="feedback"):
        PdGains.for_robot(robot, feedback="fast")
    sim = KnotPush(robot, traj, 0).sim
    with pytest.raises(SimError, match="whole number"):
        TrackingController(sim, PdGains.for_robot(robot), rate_hz=300.0)

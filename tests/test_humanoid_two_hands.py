"""A two-handed task on the TALOS humanoid, both soles flat: the large wheel turned with both
grippers (preset ``two_hand_wheel``), planned with Problem 1 and Problem 3 (the SUF at both
grippers, weighted sum).

References: both grippers' targets recomputed from the wheel's geometry (rotation about +x with
a minimum-jerk angle) against Pinocchio's forward kinematics of the plan; the SUF stored in the
trajectory against the per-knot SOCPs re-solved on it; the baseline's SUF against the exact LP
bracket; the robust plan against the baseline.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from roloma.nlp.scaling import Scaling
from roloma.planning import PlanOptions, PlanResult, plan
from roloma.robot import Robot, load_robot
from roloma.solve import SolverOptions
from roloma.suf import analyze_trajectory
from roloma.symbolic import SymbolicDynamics
from roloma.task import Task, preset_task

LEFT, RIGHT = "gripper_left_base_link", "gripper_right_base_link"
CENTRE, RADIUS_M, SWEEP_DEG = np.array([0.25, 0.0, 0.85]), 0.42, 20.0
TARGET_TOL_M = 1e-6
#: Problem 3's acceleration cost: it converges in about 400 iterations with it, 1200 without.
SMOOTHNESS = 0.01


@pytest.fixture(scope="module")
def talos() -> Robot:
    return load_robot("talos")


@pytest.fixture(scope="module")
def task() -> Task:
    return preset_task("two_hand_wheel", duration_s=1.0, sweep_deg=SWEEP_DEG, rate_hz=10.0)


@pytest.fixture(scope="module")
def plans(talos: Robot, task: Task) -> tuple[PlanResult, PlanResult]:
    sym = SymbolicDynamics(talos)
    solver = SolverOptions(compiled=False, progress=False)
    baseline = plan(task, talos, PlanOptions(solver=solver), sym=sym)
    robust = plan(task, talos, PlanOptions(problem=3, smoothness=SMOOTHNESS, solver=solver), sym=sym, baseline=baseline)
    return baseline, robust


def _grip(t_s: float, task: Task, side: float) -> np.ndarray:
    """Where a grip is at ``t_s`` [s]: on the rim, +y (left) or -y (right) at rest, turned about
    +x by the minimum-jerk angle; the turn ends one interval before the horizon."""
    s = min(t_s / (task.duration_s - task.dt_s), 1.0)
    angle = np.radians(SWEEP_DEG) * (10 * s**3 - 15 * s**4 + 6 * s**5)
    return CENTRE + RADIUS_M * side * np.array([0.0, np.cos(angle), np.sin(angle)])


def test_both_grippers_follow_the_wheel(talos: Robot, task: Task, plans: tuple[PlanResult, PlanResult]) -> None:
    model, data = talos.model, talos.model.createData()
    for result in plans:
        assert result.success, result.failure_reason()
        traj = result.trajectory
        for k, t in enumerate(traj.t):
            pin.framesForwardKinematics(model, data, talos.layout.q_to_pinocchio(traj.q[k]))
            for frame, side in ((LEFT, 1.0), (RIGHT, -1.0)):
                error = np.linalg.norm(data.oMf[model.getFrameId(frame)].translation - _grip(float(t), task, side))
                assert error < TARGET_TOL_M, (frame, k, error)
        # the eight sole corners carry the weight on average (at rest at both ends)
        np.testing.assert_allclose(traj.contact_forces[:, :, 2].sum(axis=1).mean(), talos.mass_kg * 9.81, rtol=2e-2)


def test_robust_plan_is_certified_and_raises_the_suf_at_both_grippers(
        talos: Robot, plans: tuple[PlanResult, PlanResult]) -> None:
    baseline, robust = plans
    assert robust.success, robust.failure_reason()
    assert robust.certificate.passed, robust.certificate.format()
    assert robust.problem.suf_frames == ((LEFT, 1.0), (RIGHT, 1.0))
    traj = robust.trajectory
    check = analyze_trajectory(talos, traj, frames=[LEFT, RIGHT])
    before = analyze_trajectory(talos, baseline.trajectory, frames=[LEFT, RIGHT])
    for frame in (LEFT, RIGHT):
        stored = traj.extras[f"suf/{frame}/rho"]
        np.testing.assert_allclose(check.frames[frame].rho, stored, rtol=1e-9, atol=1e-9)  # SOCP re-solved
        np.testing.assert_allclose(traj.extras[f"suf/{frame}/rho_optimizer"], stored, rtol=1e-3, atol=0.05)
        # smoothed cones: conservative, up to the rows' feasibility tolerance (IPOPT's
        # constr_viol_tol on friction-cone rows scaled by the weight m g: 8.9e-6 N for TALOS)
        slack_N = SolverOptions().constr_viol_tol * Scaling.of(talos).weight_N
        assert np.all(traj.extras[f"suf/{frame}/rho_optimizer"] <= stored + slack_N)
        assert stored.mean() > 1.2 * before.frames[frame].rho.mean(), frame


def test_the_baseline_suf_is_solved_at_every_knot_and_bounded_by_the_exact_lps(
        talos: Robot, plans: tuple[PlanResult, PlanResult]) -> None:
    """The per-knot SOCPs of the 8-corner, 28-joint TALOS solve at every knot (a knot Clarabel's
    fast settings miss is retried equilibrated), and each rho is a lower bound of the exact
    worst-case force bracketed by the directional LPs (HiGHS)."""
    baseline, _ = plans
    analysis = analyze_trajectory(talos, baseline.trajectory, frames=[LEFT, RIGHT], exact=True)
    for frame in (LEFT, RIGHT):
        fs = analysis.frames[frame]
        assert len(fs.failed) == 0, fs.status
        assert np.all(fs.rho <= fs.exact + 1e-6), (frame, fs.rho, fs.exact)
        assert np.all(fs.rho > 20.0), (frame, fs.rho)  # [N]; 26-32 N measured at 25 Hz


def test_json_summary_gives_the_suf_at_both_grippers(plans: tuple[PlanResult, PlanResult]) -> None:
    """``roloma plan --json``'s summary lists the SUF of every stored frame, each equal to the
    statistics of the file's own per-knot values."""
    from roloma.suf.results import suf_stats

    _, robust = plans
    summary = robust.as_summary()
    stored = {k.split("/")[1] for k in robust.trajectory.extras if k.startswith("suf/") and k.endswith("/rho")
              and k.count("/") == 2}
    assert len(stored) == 2 and set(summary["suf_frames"]) == stored
    for frame, stats in summary["suf_frames"].items():
        rho = np.asarray(robust.trajectory.extras[f"suf/{frame}/rho"])
        assert stats == suf_stats(rho)
        assert stats["min_N"] == pytest.approx(float(rho.min()))

"""The initial guess looks each knot's hand target up in a table (O(M) over the path) instead of
searching the target list in every IK iteration (O(M^2)), and is unchanged by it: every IK
step gets the target the search finds. (Measured when the change was made: the 25 Hz guesses
of wheel, pick_up and hind_foot_lift were bit-for-bit identical before and after.)"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

import roloma.nlp.guess as guess
from roloma.nlp.scenario import resolve
from roloma.planning.pipeline import UNREACHABLE_M
from roloma.task import preset_task


@pytest.mark.parametrize("preset", ["wheel", "reach"])
def test_each_ik_step_gets_the_target_a_search_finds(robots, monkeypatch: pytest.MonkeyPatch, preset: str) -> None:
    """``reach`` has two segments (a knot at their boundary has one target, the later's)."""
    sc = resolve(preset_task(preset, rate_hz=25), robots["anymal_kinova"])
    calls: list[int] = []
    original = guess._ik_step_rows

    def checked(sc_, data, k, target, others=(), swing=None):  # noqa: ANN001, ANN202
        assert target is next((t for t in sc.hand_targets if t.knot == k), None)
        assert others == ()  # one hand: no other end effector's targets
        calls.append(k)
        return original(sc_, data, k, target, others, swing)

    monkeypatch.setattr(guess, "_ik_step_rows", checked)
    q = guess.kinematic_path(sc)
    assert sorted(set(calls)) == list(range(sc.n_knots)) and np.all(np.isfinite(q))
    # the path reaches the targets it was given, within the pipeline's reachability bound
    # (recomputed with Pinocchio's forward kinematics)
    robot = robots["anymal_kinova"]
    hand = robot.frame_id(robot.hand)
    data = robot.model.createData()
    worst = 0.0
    for t in sc.hand_targets:
        pin.framesForwardKinematics(robot.model, data, robot.layout.q_to_pinocchio(q[t.knot]))
        worst = max(worst, float(np.linalg.norm(data.oMf[hand].translation - t.position)))
    assert worst < UNREACHABLE_M


@pytest.mark.parametrize("preset", ["wheel", "bucket"])
def test_ik_stop_on_a_small_step_gives_the_path_of_every_iteration(robots, monkeypatch: pytest.MonkeyPatch,
                                                                   preset: str) -> None:
    """A knot's IK stops once a step is below ``IK_STEP_TOL``: the path equals the one that runs
    every knot's 30 Gauss-Newton steps (the rule off) to 1e-12 rad / m, in a fourth of the steps
    or fewer (the bucket: swing feet on their arcs)."""
    sc = resolve(preset_task(preset, rate_hz=25), robots["anymal_kinova"])
    steps: list[int] = []
    original = guess._ik_step_rows

    def counted(*args, **kwargs):  # noqa: ANN002, ANN003, ANN202
        steps[-1] += 1
        return original(*args, **kwargs)

    monkeypatch.setattr(guess, "_ik_step_rows", counted)
    paths = []
    for tol in (guess.IK_STEP_TOL, 0.0):
        monkeypatch.setattr(guess, "IK_STEP_TOL", tol)
        steps.append(0)
        paths.append(guess.kinematic_path(sc))
    assert steps[1] == 30 * sc.n_knots  # without the rule every knot takes every step
    assert steps[0] <= steps[1] / 4, steps
    np.testing.assert_allclose(paths[0], paths[1], rtol=0, atol=1e-12)


def test_swing_feet_follow_an_arc_from_lift_off_to_touch_down(robots) -> None:
    """The bucket's crawl (four steps at 25 Hz): every swing knot of a landing swing has a
    target on the line from the lift-off to the touch-down target plus a parabola along the
    normal, at the task's swing height on the middle knot (the clearance rows' knot); the
    kinematic path puts the swing feet there (Pinocchio's forward kinematics), and the guess's
    friction violation is a fraction of the foot-jumping guess's (2,092 N)."""
    from roloma.nlp.problem1 import build_problem1
    from roloma.planning import PlanOptions
    from roloma.symbolic import SymbolicDynamics

    robot = robots["anymal_kinova"]
    task = PlanOptions().planning_task(preset_task("bucket", rate_hz=25))
    sc = resolve(task, robot)
    path = guess.swing_path(sc)
    assert np.all(np.isnan(path[sc.schedule]))  # nothing at stance knots
    middles = {(c.foot, c.knot) for c in sc.clearances if c.height_m > 0}
    assert len(middles) == 4
    for foot, k in middles:
        lift = max(j for j in range(k) if sc.schedule[j, foot])
        land = min(j for j in range(k, sc.n_knots) if sc.schedule[j, foot])
        n = sc.normals[foot]
        for j in range(lift + 1, land):
            phi = (j - lift) / (land - lift)
            line = (1 - phi) * sc.foot_targets[lift, foot] + phi * sc.foot_targets[land, foot]
            offset = path[j, foot] - line
            assert np.allclose(offset, (offset @ n) * n, atol=1e-12)  # along the normal only
            assert offset @ n > 0
        assert (path[k, foot] - sc.foot_targets[lift, foot]) @ n == pytest.approx(task.swing_height_m, abs=1e-9)
    q = guess.kinematic_path(sc)
    data = robot.model.createData()
    worst = 0.0
    for k, i in zip(*np.nonzero(~np.isnan(path[:, :, 0]))):
        pin.framesForwardKinematics(robot.model, data, robot.layout.q_to_pinocchio(q[k]))
        worst = max(worst, float(np.linalg.norm(data.oMf[robot.frame_id(robot.feet[i])].translation - path[k, i])))
    assert worst < 1e-3, worst
    problem = build_problem1(task, robot, sym=SymbolicDynamics(robot))
    friction = max(v for name, v in problem.violations(problem.x0).items() if name.startswith("friction/"))
    assert friction < 300.0, friction


def _base_rows(feet: np.ndarray) -> np.ndarray:
    """(6, 3 n) base-wrench rows of point-foot forces at ``feet`` [m] (force sum, moment sum)."""
    cols = []
    for p in feet:
        skew = np.array([[0, -p[2], p[1]], [p[2], 0, -p[0]], [-p[1], p[0], 0]])
        cols.append(np.vstack([np.eye(3), skew]))
    return np.hstack(cols)


def test_the_wrench_split_keeps_the_minimum_norm_forces_when_they_are_in_the_pyramids() -> None:
    feet = np.array([[0.3, 0.2, -0.5], [0.3, -0.2, -0.5], [-0.3, 0.2, -0.5], [-0.3, -0.2, -0.5]])
    A, wrench = _base_rows(feet), np.array([0.0, 0.0, 400.0, 0.0, 0.0, 0.0])
    lam = guess.contact_split(A, wrench, np.tile([0.0, 0.0, 1.0], (4, 1)), 0.6)
    assert np.array_equal(lam, np.linalg.lstsq(A, wrench, rcond=None)[0])


def test_the_wrench_split_moves_into_the_pyramids_with_the_least_norm() -> None:
    """A sideways push of 150 N on 400 N of weight with the feet 0.5 m below the base: the
    minimum-norm split spreads the sideways force evenly, also onto the feet the roll moment
    unloads (outside their pyramids); forces in the pyramids exist (sideways in proportion to
    the load), and the QP's meet the wrench, lie in the pyramids and have the least norm of
    all such forces (against SciPy's SLSQP on the same problem)."""
    from scipy.optimize import minimize

    from roloma.suf.friction import friction_rows

    feet = np.array([[0.3, 0.2, -0.5], [0.3, -0.2, -0.5], [-0.3, 0.2, -0.5], [-0.3, -0.2, -0.5]])
    normals, mu = np.tile([0.0, 0.0, 1.0], (4, 1)), 0.6
    A, wrench = _base_rows(feet), np.array([0.0, 150.0, 400.0, 0.0, 0.0, 0.0])
    F = np.zeros((20, 12))
    for i in range(4):
        F[5 * i:5 * i + 5, 3 * i:3 * i + 3] = friction_rows(normals[i], mu)
    plain = np.linalg.lstsq(A, wrench, rcond=None)[0]
    assert np.max(F @ plain) > 1.0  # the minimum-norm split leaves the pyramids
    lam = guess.contact_split(A, wrench, normals, mu)
    assert np.allclose(A @ lam, wrench, atol=1e-6)
    # in the pyramids up to the weighting's trade-off, ~|lam| / SPLIT_VIOLATION_WEIGHT [N]
    assert np.max(F @ lam) <= 200.0 / guess.SPLIT_VIOLATION_WEIGHT
    scale = 100.0  # SLSQP in hundreds of N
    ref = minimize(lambda x: x @ x, plain / scale, jac=lambda x: 2 * x, method="SLSQP",
                   constraints=[{"type": "eq", "fun": lambda x: A @ x - wrench / scale, "jac": lambda x: A},
                                {"type": "ineq", "fun": lambda x: -F @ x, "jac": lambda x: -F}],
                   options={"ftol": 1e-12, "maxiter": 500})
    assert ref.success, ref.message
    assert np.linalg.norm(lam) == pytest.approx(scale * np.linalg.norm(ref.x), rel=1e-3)


def test_ik_cross_product_is_numpys_to_the_last_bit() -> None:
    """The IK's 3-vector cross product (written out for speed) gives ``np.cross``'s numbers
    exactly, so the guess is the one ``np.cross`` gave."""
    rng = np.random.default_rng(0)
    for _ in range(200):
        a, b = rng.normal(size=(2, 3)) * 10.0 ** rng.integers(-3, 4, size=(2, 1))
        assert np.array_equal(guess._cross(a, b), np.cross(a, b))

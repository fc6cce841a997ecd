"""Initial guess for the transcription: kinematic path by inverse kinematics (stance feet on
their targets, swing feet on an arc from lift-off to touch-down, the hand on its path),
velocities by the discrete integration scheme, contact forces by a split of the base wrench
(minimum-norm, or nearest the friction pyramids where that leaves them), torques by inverse
dynamics (all numerics with Pinocchio)."""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np
import pinocchio as pin
from numpy.typing import NDArray

from ..suf.friction import friction_rows, tangent_basis
from ..task import HandTarget
from .scenario import Scenario


@dataclass(frozen=True)
class Guess:
    """A full trajectory guess: q, v (M, ...), tau, lam (N, ...) with lam (N, n_feet, 3)."""

    q: NDArray[np.float64]
    v: NDArray[np.float64]
    tau: NDArray[np.float64]
    lam: NDArray[np.float64]


def swing_path(sc: Scenario) -> NDArray[np.float64]:
    """(M, n_feet, 3) positions [m] of each swing foot on the way from its lift-off to its
    touch-down target: the straight line between them plus a parabola along the ground normal
    over the swing's knots, at the task's swing height on the middle swing knot: the swings,
    their middle knots and heights are those of the clearance rows (``sc.clearances``). NaN at
    stance knots and where a swing does not land before the end (it has no clearance rows).

    Without it the swing foot stays where it lifted off and jumps to its touch-down target in
    one interval: the bucket's guess at 25 Hz then had 2,092 N of friction-pyramid violation
    (finite-difference accelerations of the jump) and Problem 1 took 375 iterations against 129
    from this path (docs/perf-notes.md, session 2026-12-16 f)."""
    M, nf = sc.schedule.shape
    out = np.full((M, nf, 3), np.nan)
    # the swings that land are those with clearance rows, one row per swing knot
    knots_of: dict[int, dict[int, float]] = {}
    for c in sc.clearances:
        knots_of.setdefault(c.foot, {})[c.knot] = c.height_m
    for i, heights in knots_of.items():
        ks = np.array(sorted(heights))
        for run in np.split(ks, np.flatnonzero(np.diff(ks) > 1) + 1):  # one swing per run of knots
            lift, land = int(run[0]) - 1, int(run[-1]) + 1
            middle = max(run, key=lambda k: heights[int(k)])  # the knot lifted by the swing height
            height = heights[int(middle)]
            phi = ((run - lift) / (land - lift))[:, None]
            arc = (run - lift) * (land - run) / ((middle - lift) * (land - middle))  # 1 at the middle
            out[run, i] = ((1 - phi) * sc.foot_targets[lift, i] + phi * sc.foot_targets[land, i]
                           + height * arc[:, None] * sc.normals[i])
    return out


def _ik_step_rows(sc: Scenario, data: pin.Data, k: int, target: HandTarget | None,
                  others: tuple[HandTarget, ...] = (),
                  swing: NDArray[np.float64] | None = None) -> tuple[list, list]:
    """Rows and residuals of knot ``k``'s IK step: stance feet on their targets, swing feet on
    ``swing[k]`` (:func:`swing_path`; NaN or None: free), the hand on ``target`` (None: no hand
    target at this knot), other end effectors on ``others``."""
    robot = sc.robot
    model = robot.model
    rows, res = [], []
    for i, foot in enumerate(robot.feet):
        goal = sc.foot_targets[k, i] if sc.schedule[k, i] else (swing[k, i] if swing is not None else None)
        if goal is not None and not np.isnan(goal[0]):
            fid = robot.frame_id(foot)
            J = pin.getFrameJacobian(model, data, fid, pin.LOCAL_WORLD_ALIGNED)
            rows.append(J[:3])
            res.append(data.oMf[fid].translation - goal)
    for target in ((target,) if target is not None else ()) + others:
        hid = robot.frame_id(target.frame or robot.hand)
        J = pin.getFrameJacobian(model, data, hid, pin.LOCAL_WORLD_ALIGNED)
        rows.append(J[:3])
        res.append(data.oMf[hid].translation - target.position)
        R = data.oMf[hid].rotation
        if target.rotation is not None:
            Jl = pin.getFrameJacobian(model, data, hid, pin.LOCAL)
            rows.append(Jl[3:])
            res.append(pin.log3(target.rotation.T @ R))
        elif target.hand_axis is not None:
            w = R @ target.hand_axis
            for t in _tangents(np.asarray(target.direction, dtype=np.float64).tobytes()):
                rows.append(_cross(w, t)[None, :] @ J[3:])
                res.append(np.array([t @ w]))
    return rows, res


@functools.lru_cache(maxsize=256)
def _tangents(direction: bytes) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """:func:`~roloma.suf.friction.tangent_basis` of a direction given as its float64 bytes,
    computed once per direction (the IK asks for it at every step of every knot)."""
    return tangent_basis(np.frombuffer(direction, dtype=np.float64))


@functools.lru_cache(maxsize=256)
def _pyramid(normal: bytes, mu: float) -> NDArray[np.float64]:
    """:func:`~roloma.suf.friction.friction_rows` of a normal given as its float64 bytes, computed
    once per normal and coefficient (:func:`contact_split` asks at every knot); read-only."""
    rows = friction_rows(np.frombuffer(normal, dtype=np.float64), mu)
    rows.flags.writeable = False
    return rows


def _cross(a: NDArray[np.float64], b: NDArray[np.float64]) -> NDArray[np.float64]:
    """``a x b`` of two 3-vectors (``np.cross``'s numbers, without its axis handling, which
    was half of a 50 Hz guess's IK time)."""
    return np.array([a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]])


#: A knot's IK stops after a step whose largest entry is below this [rad, m]: its Gauss-Newton
#: steps shrink by about 1e-3 each once near the solution (the wheel at 50 Hz: 5e-3, 1e-5, 4e-8,
#: 2e-10, 8e-13, then rounding, 4e-16 to 1e-15), so the next step would change nothing but the
#: rounding. Without the rule every knot took all its iterations (a regularized IK's residual
#: does not vanish): the wheel's guess at 50 Hz took 0.77 s.
IK_STEP_TOL = 1e-12


def kinematic_path(sc: Scenario, iterations: int = 30, damping: float = 1e-6) -> NDArray[np.float64]:
    """IK at every knot (warm-started from the previous knot), regularized toward the
    previous configuration, up to ``iterations`` Gauss-Newton steps per knot (fewer once a step
    is below :data:`IK_STEP_TOL`); returns q (M, nq) in roloma's layout."""
    robot = sc.robot
    model, data = robot.model, robot.model.createData()
    lay = robot.layout
    q_pin = lay.q_to_pinocchio(sc.q_init)
    out = np.zeros((sc.n_knots, lay.nq))
    # knot -> hand target, built once: O(M) over the path (the first target of a knot, as a
    # search of the list would find)
    targets: dict[int, HandTarget] = {}
    others: dict[int, tuple[HandTarget, ...]] = {}  # the other end effectors' targets
    for t in sc.hand_targets:
        if t.frame is None:
            targets.setdefault(t.knot, t)
        else:
            others[t.knot] = others.get(t.knot, ()) + (t,)
    swing = swing_path(sc)
    for k in range(sc.n_knots):
        q_ref = q_pin.copy()
        for _ in range(iterations):
            pin.computeJointJacobians(model, data, q_pin)
            pin.framesForwardKinematics(model, data, q_pin)
            rows, res = _ik_step_rows(sc, data, k, targets.get(k), others.get(k, ()), swing)
            if not rows:
                break
            J = np.vstack(rows)
            e = np.concatenate(res)
            if np.linalg.norm(e) < 1e-10:
                break
            # regularization toward the reference (previous knot) in the tangent space
            reg = 1e-3
            dq_ref = pin.difference(model, q_pin, q_ref)
            A = J.T @ J + (reg + damping) * np.eye(model.nv)
            step = np.linalg.solve(A, -J.T @ e + reg * dq_ref)
            q_pin = pin.integrate(model, q_pin, step)
            q_pin[7:] = np.clip(q_pin[7:], robot.q_lower, robot.q_upper)
            if np.max(np.abs(step)) < IK_STEP_TOL:
                break
        out[k] = lay.q_from_pinocchio(q_pin)
    return out


#: :func:`contact_split`'s weight on the squared pyramid violations against the forces' squared
#: norm [-]; a split that can lie in the pyramids then leaves them by ~|lam| / weight (0.01 N
#: for 100 N forces).
SPLIT_VIOLATION_WEIGHT = 1e4


def contact_split(A: NDArray[np.float64], wrench: NDArray[np.float64], normals: NDArray[np.float64],
                  mu: float) -> NDArray[np.float64]:
    """Stance forces ``lam`` [N] (3 per foot) with ``A lam = wrench`` (the base rows of the
    dynamics): the minimum-norm solution if it lies in every foot's friction pyramid (the
    planner's rows, :func:`~roloma.suf.friction.friction_rows`), else the forces of least
    squared pyramid violation (weight :data:`SPLIT_VIOLATION_WEIGHT`, against the squared
    norm), by a QP (Clarabel); the minimum-norm solution if that QP fails.

    The minimum-norm split ignores friction: on the B1 + Z1 wheel at 25 Hz it pulled on the
    rear feet (72 N outside their pyramids) and Problem 1 took 312 iterations against 210 from
    this split, to a lower optimum (docs/perf-notes.md, session 2026-12-16 f)."""
    import clarabel
    from scipy import sparse

    plain = np.linalg.lstsq(A, wrench, rcond=None)[0]
    n_feet = len(normals)
    if n_feet == 0:
        return plain
    pyramids = [_pyramid(np.asarray(n, dtype=np.float64).tobytes(), float(mu)) for n in normals]
    if max(float(np.max(a @ f)) for a, f in zip(pyramids, plain.reshape(n_feet, 3))) <= 0.0:
        return plain
    rows = sparse.block_diag(pyramids, format="csc")  # rows @ lam <= 0
    n_lam, n_rows = 3 * n_feet, rows.shape[0]
    cost = sparse.block_diag([sparse.identity(n_lam), SPLIT_VIOLATION_WEIGHT * sparse.identity(n_rows)], format="csc")
    eye = sparse.identity(n_rows, format="csc")
    cons = sparse.vstack([sparse.hstack([sparse.csc_matrix(A), sparse.csc_matrix((A.shape[0], n_rows))]),
                          sparse.hstack([rows, -eye]),  # rows @ lam <= s
                          sparse.hstack([sparse.csc_matrix((n_rows, n_lam)), -eye])], format="csc")  # s >= 0
    settings = clarabel.DefaultSettings()
    settings.verbose = False
    out = clarabel.DefaultSolver(sparse.triu(cost, format="csc"), np.zeros(n_lam + n_rows), cons,
                                 np.concatenate([wrench, np.zeros(2 * n_rows)]),
                                 [clarabel.ZeroConeT(A.shape[0]), clarabel.NonnegativeConeT(2 * n_rows)],
                                 settings).solve()
    if out.status != clarabel.SolverStatus.Solved:
        return plain
    return np.asarray(out.x)[:n_lam]


def initial_guess(sc: Scenario) -> Guess:
    """A dynamically consistent guess (defects small where the path is smooth)."""
    robot = sc.robot
    lay = robot.layout
    model, data = robot.model, robot.model.createData()
    h = sc.task.dt_s
    q = kinematic_path(sc)
    M, N = sc.n_knots, sc.n_intervals
    v = np.zeros((M, lay.nv))
    for k in range(N - 1):
        G = lay.velocity_map(q[k])
        v[k + 1] = np.linalg.solve(G, (q[k + 1] - q[k]) / h)
    nf = len(robot.feet)
    lam = np.zeros((N, nf, 3))
    tau = np.zeros((N, robot.n_joints))
    hid = robot.frame_id(robot.hand)
    for k in range(N):
        q_pin = lay.q_to_pinocchio(q[k])
        a = (v[k + 1] - v[k]) / h
        tau_free = pin.rnea(model, data, q_pin, v[k], a)
        pin.computeJointJacobians(model, data, q_pin)
        pin.framesForwardKinematics(model, data, q_pin)
        J_hand = pin.getFrameJacobian(model, data, hid, pin.LOCAL_WORLD_ALIGNED)[:3]
        tau_free = tau_free - J_hand.T @ sc.task.hand_force
        stance = np.flatnonzero(sc.interval_stance[k])
        Js = np.vstack(
            [pin.getFrameJacobian(model, data, robot.frame_id(robot.feet[i]), pin.LOCAL_WORLD_ALIGNED)[:3] for i in stance]
        )
        # base rows: Js_base^T lam = tau_free_base
        sol = contact_split(Js[:, :6].T, tau_free[:6], sc.normals[stance], sc.task.friction_coefficient)
        lam[k, stance] = sol.reshape(-1, 3)
        tau[k] = (tau_free - Js.T @ sol)[lay.joints]
    return Guess(q=q, v=v, tau=tau, lam=lam)

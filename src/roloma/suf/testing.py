"""Hand-made knots and trajectories for tests and examples (no NLP Problem 1 needed).

A *static* knot has zero velocity and acceleration: the foot forces balance gravity on the
base rows, ``J_s,base^T lambda = g_base(q)``, and the joint torques are the rest,
``tau = g_joints(q) - J_s,joints^T lambda`` (``g`` from ``pin.rnea`` with ``v = a = 0``).
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
from numpy.typing import NDArray
from scipy.optimize import linprog

from ..robot import Robot
from ..trajectory import Trajectory, urdf_sha256
from .errors import SufError
from .friction import friction_rows
from .kinematics import BASE_ROWS, JacobianEvaluator


def gravity_torques(robot: Robot, q: NDArray[np.float64]) -> NDArray[np.float64]:
    """Generalized gravity forces ``g(q)`` (nv,) [N, N m] from ``pin.rnea`` at rest."""
    zeros = np.zeros(robot.nv)
    return pin.rnea(robot.model, robot.model.createData(), robot.layout.q_to_pinocchio(q), zeros, zeros)


def static_forces(
    robot: Robot,
    q: NDArray[np.float64],
    stance: NDArray[np.bool_] | None = None,
    mu: float = 0.7,
    rng: np.random.Generator | None = None,
    margin_fraction: float = 0.3,
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Static ``(tau (n_j,), lambda (n_feet, 3))`` at ``q`` with flat ground (normal z).

    Without ``rng`` the foot forces are the minimum-norm solution of the base rows (not
    necessarily inside the friction pyramids). With ``rng`` they are a random vertex of the
    static forces whose every pyramid row keeps ``margin_fraction`` of the largest possible
    common margin (so the knot is statically feasible). Raises :class:`SufError` if no
    static forces exist in the pyramids.
    """
    nf = len(robot.feet)
    stance = np.ones(nf, bool) if stance is None else np.asarray(stance, bool)
    js_t, _ = JacobianEvaluator(robot, robot.feet, [])(q)
    g = gravity_torques(robot, q)
    cols = np.concatenate([np.arange(3 * f, 3 * f + 3) for f in np.flatnonzero(stance)])
    a_eq = js_t[BASE_ROWS][:, cols]
    lam = np.zeros(3 * nf)
    if rng is None:
        lam[cols] = np.linalg.lstsq(a_eq, g[BASE_ROWS], rcond=None)[0]
    else:
        rows = friction_rows([0.0, 0.0, 1.0], mu)
        a_fr = np.kron(np.eye(len(cols) // 3), rows)  # (5 n_s, 3 n_s)
        # Largest common margin m: a^T lam + m <= 0 for all rows.
        n = len(cols)
        res = linprog(np.r_[np.zeros(n), -1.0], A_ub=np.hstack([a_fr, np.ones((len(a_fr), 1))]),
                      b_ub=np.zeros(len(a_fr)), A_eq=np.hstack([a_eq, np.zeros((6, 1))]), b_eq=g[BASE_ROWS],
                      bounds=[(None, None)] * n + [(None, 1e4)], method="highs")
        if res.status != 0 or -res.fun <= 0:
            raise SufError("no static foot forces inside the friction pyramids at this configuration")
        margin = margin_fraction * (-res.fun)
        res = linprog(rng.normal(size=n), A_ub=a_fr, b_ub=np.full(len(a_fr), -margin), A_eq=a_eq,
                      b_eq=g[BASE_ROWS], bounds=[(None, None)] * n, method="highs")
        if res.status != 0:
            raise SufError(f"static force LP failed: {res.message}")
        lam[cols] = res.x
    tau = g[robot.layout.joints] - js_t[robot.layout.joints] @ lam
    return tau, lam.reshape(nf, 3)


def random_configuration(robot: Robot, rng: np.random.Generator, joint_rad: float = 0.25,
                         mrp: float = 0.05) -> NDArray[np.float64]:
    """A configuration near ``robot.q_nominal`` (joints within limits)."""
    lay = robot.layout
    q = robot.q_nominal.copy()
    q[lay.base_position] += rng.uniform(-0.05, 0.05, 3)
    q[lay.base_mrp] += rng.uniform(-mrp, mrp, 3)
    q[lay.joints] = np.clip(q[lay.joints] + rng.uniform(-joint_rad, joint_rad, robot.n_joints),
                            robot.q_lower, robot.q_upper)
    return q


def random_static_knot(robot: Robot, rng: np.random.Generator, mu: float = 0.7, tries: int = 50,
                       **config_kw: float) -> tuple[NDArray, NDArray, NDArray]:
    """``(q, tau, lambda)`` of a random statically feasible knot, all feet in stance, torques
    strictly within the limits."""
    for _ in range(tries):
        q = random_configuration(robot, rng, **config_kw)
        try:
            tau, lam = static_forces(robot, q, mu=mu, rng=rng)
        except SufError:
            continue
        if np.all(np.abs(tau) < 0.95 * robot.tau_max):
            return q, tau, lam
    raise SufError(f"no statically feasible random knot in {tries} tries")


def static_trajectory(
    robot: Robot,
    n_knots: int = 5,
    dt_s: float = 0.01,
    q: NDArray[np.float64] | None = None,
    mu: float = 0.7,
    rng: np.random.Generator | None = None,
) -> Trajectory:
    """A trajectory standing still at ``q`` (default nominal), all feet in stance, static
    forces and torques (:func:`static_forces`) repeated over every interval."""
    q = robot.q_nominal.copy() if q is None else np.asarray(q, float)
    tau, lam = static_forces(robot, q, mu=mu, rng=rng)
    nf, n = len(robot.feet), n_knots - 1
    return Trajectory(
        t=np.arange(n_knots) * dt_s,
        q=np.tile(q, (n_knots, 1)),
        v=np.zeros((n_knots, robot.nv)),
        tau=np.tile(tau, (n, 1)),
        contact_forces=np.tile(lam, (n, 1, 1)),
        contact_schedule=np.ones((n_knots, nf), bool),
        contact_normals=np.tile([0.0, 0.0, 1.0], (nf, 1)),
        hand_force=np.zeros((n, 3)),
        foot_frames=robot.feet,
        hand_frame=robot.hand,
        joint_names=robot.joint_names,
        robot=robot.name,
        urdf_sha256=urdf_sha256(robot.urdf_path),
        friction_coefficient=mu,
    )


def random_knots_trajectory(robot: Robot, knots: list[tuple[NDArray, NDArray, NDArray]],
                            stance: NDArray[np.bool_] | None = None, mu: float = 0.7) -> Trajectory:
    """A trajectory whose intervals are the given ``(q, tau, lambda)`` knots (not a motion:
    for testing knot-wise analyses); the last knot repeats the last configuration."""
    traj = static_trajectory(robot, n_knots=len(knots) + 1, mu=mu)
    traj.q = np.array([k[0] for k in knots] + [knots[-1][0]])
    traj.tau = np.array([k[1] for k in knots])
    traj.contact_forces = np.array([np.asarray(k[2]).reshape(-1, 3) for k in knots])
    if stance is not None:
        traj.contact_schedule = np.asarray(stance, bool)
    return traj

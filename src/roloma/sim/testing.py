"""Hand-made trajectories for the simulation tests and examples (no NLP needed)."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from ..robot import Robot
from ..suf.testing import static_forces, static_trajectory
from ..trajectory import Trajectory
from .errors import SimError


def slow_joint_trajectory(
    robot: Robot,
    joint: str | None = None,
    amplitude_rad: float = 0.3,
    duration_s: float = 1.5,
    rate_hz: float = 50.0,
    mu: float = 0.7,
) -> Trajectory:
    """A quasi-static trajectory: standing at the nominal pose, one joint (default: the
    first joint that supports the hand, i.e. the arm's base yaw) moves by ``amplitude_rad``
    with a smooth ``(1 - cos) / 2`` profile over ``duration_s``; every knot has the static
    foot forces (minimum norm) and torques of :func:`roloma.suf.testing.static_forces`
    (accelerations are neglected: at most ``amplitude pi^2 / (2 T^2)``, 0.66 rad/s^2 with the
    defaults). Velocities are the secants ``(q_{k+1} - q_k) / h`` stored at ``k + 1`` (the
    planner's semi-implicit Euler), the last is zero.
    """
    if duration_s <= 0 or rate_hz <= 0:
        raise SimError(f"duration_s and rate_hz must be positive, got {duration_s}, {rate_hz}")
    model = robot.model
    if joint is None:
        hand_joint = model.frames[robot.frame_id(robot.hand)].parentJoint
        joint = model.names[min(j for j in model.supports[hand_joint] if j > 1)]
    index = robot.joint_index(joint)
    n = int(round(duration_s * rate_hz))
    t = np.arange(n + 1) / rate_hz
    lay = robot.layout
    q = np.tile(robot.q_nominal, (n + 1, 1))
    q[:, lay.joints.start + index] += amplitude_rad * 0.5 * (1.0 - np.cos(np.pi * t / t[-1]))
    if not np.all((q[:, lay.joints] >= robot.q_lower) & (q[:, lay.joints] <= robot.q_upper)):
        raise SimError(f"moving {joint} by {amplitude_rad} rad leaves its position limits")
    traj = static_trajectory(robot, n_knots=n + 1, dt_s=1.0 / rate_hz, mu=mu)
    traj.q = q
    traj.v = np.zeros((n + 1, robot.nv))
    traj.v[1:, lay.joints] = np.diff(q[:, lay.joints], axis=0) * rate_hz
    traj.v[-1] = 0.0
    forces = [static_forces(robot, qk, mu=mu) for qk in q[:-1]]
    traj.tau = np.array([f[0] for f in forces])
    traj.contact_forces = np.array([f[1] for f in forces])
    traj.validate()
    return traj


def one_foot_swing(robot: Robot, foot: str, swing_knots: tuple[int, ...], n_knots: int = 12,
                   dt_s: float = 0.04) -> Trajectory:
    """:func:`~roloma.suf.testing.static_trajectory` (``n_knots`` knots, ``dt_s`` [s] apart) with
    ``foot`` out of stance and unloaded at ``swing_knots``: a single-leg swing for the swing-path
    and touch-down tests (the other feet keep their static forces)."""
    traj = static_trajectory(robot, n_knots=n_knots, dt_s=dt_s)
    i = robot.feet.index(foot)
    traj.contact_schedule[list(swing_knots), i] = False
    traj.contact_forces[list(swing_knots), i] = 0.0
    return traj


def static_knot_trajectory(robot: Robot, q: NDArray[np.float64] | None = None, mu: float = 0.7) -> Trajectory:
    """Two knots standing still at ``q`` (default nominal) with static forces: a knot to push."""
    return static_trajectory(robot, n_knots=2, dt_s=0.04, q=q, mu=mu)


def standing_knot_with_suf(robot: Robot, mu: float = 0.7) -> tuple[Trajectory, float]:
    """:func:`static_knot_trajectory` at the nominal pose with its first knot's SUF at the hand
    (the SOCP's rho [N]) stored as ``suf/<hand>/rho``, as push tests read it; and that rho."""
    from ..suf import suf_at_knot

    traj = static_knot_trajectory(robot, mu=mu)
    knot = suf_at_knot(robot, traj.q[0], traj.tau[0], traj.contact_forces[0],
                       normals=traj.contact_normals, mu=traj.friction_coefficient)
    traj.extras[f"suf/{traj.hand_frame}/rho"] = np.array([knot.rho])
    return traj, float(knot.rho)

"""The SUF's linear decision rule at one knot of a trajectory, as a controller applies it.

For a hand force ``f`` (world frame), the rule changes the joint torques by ``K_tau f`` and the
foot forces by ``K_lambda f``, which together hold the motion (``K = Kb / rho`` of the knot's
SUF SOCP, :func:`roloma.suf.suf_at_knot`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from ..robot import Robot
from ..trajectory import Trajectory
from .errors import SimError


@dataclass(frozen=True)
class DecisionRule:
    """``k_tau`` (n_j, 3) [N m/N] and ``k_lambda`` (3 n_feet, 3) [N/N] of one knot, and its
    SUF ``rho`` [N]."""

    k_tau: NDArray[np.float64]
    k_lambda: NDArray[np.float64]
    rho: float


def knot_decision_rule(robot: Robot, traj: Trajectory, knot: int) -> DecisionRule:
    """The decision rule of ``knot`` at the trajectory's hand; :class:`SimError` if the knot
    has no positive SUF."""
    from ..suf import suf_at_knot

    res = suf_at_knot(robot, traj.q[knot], traj.tau[knot], traj.contact_forces[knot],
                      stance=traj.contact_schedule[knot], frame=traj.hand_frame, normals=traj.contact_normals,
                      mu=traj.friction_coefficient)
    rho = float(res.rho)
    if not (np.isfinite(rho) and rho > 0):
        raise SimError(f"knot {knot} has no positive SUF (rho = {rho}); no decision rule to follow")
    return DecisionRule(np.asarray(res.Kb_tau, dtype=float) / rho, np.asarray(res.Kb_lambda, dtype=float) / rho, rho)

"""References for the tracking controller, interpolated from a planned trajectory.

Between knots ``k`` and ``k + 1`` (``t_k <= t < t_{k+1}``, ``s = (t - t_k) / h``):

* joint positions: linear, ``q_j(t) = (1 - s) q_j,k + s q_j,k+1`` [rad];
* joint rates: the secant ``(q_j,k+1 - q_j,k) / h`` [rad/s], which is ``v_j,k+1`` of the plan's
  semi-implicit Euler integrator (``q_{k+1} = q_k + h G v_{k+1}``), so position and rate
  references agree;
* feed-forward torques: ``tau_k``, held over the interval, as the plan defines them [N m].

Before ``t_0`` the reference holds the first knot (position ``q_0``, rate 0, ``tau_0``); after
``t_M`` it holds the last knot (rate 0, ``tau_{N-1}``). :class:`KnotHold` holds any knot
(the static push tests).

The base is not actuated; its reference (position linear, orientation along the geodesic
between the knots' rotations) only measures tracking errors.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin
from numpy.typing import NDArray

from ..layout import ConfigLayout
from ..mrp import mrp_to_matrix
from ..trajectory import Trajectory
from .errors import SimError


@dataclass(frozen=True)
class JointReference:
    """References of the actuated joints at one instant, robot order.

    Attributes:
        q_rad: Positions [rad], (n_j,).
        v_rad_s: Rates [rad/s], (n_j,).
        tau_ff_Nm: Feed-forward torques [N m], (n_j,).
    """

    q_rad: NDArray[np.float64]
    v_rad_s: NDArray[np.float64]
    tau_ff_Nm: NDArray[np.float64]


def interval_stance(schedule: NDArray[np.bool_]) -> NDArray[np.bool_]:
    """(M, n_feet) stance flags per interval start: ``schedule[k] & schedule[k+1]`` for
    ``k < M - 1``, and the last knot's flags at the last knot: over a lift-off interval the foot
    rises, over a touch-down interval it comes down (see :mod:`roloma.sim.wbc_reference`)."""
    s = np.asarray(schedule, dtype=bool)
    out = s.copy()
    out[:-1] &= s[1:]
    return out


class PlanReference:
    """The joint and base references of a planned trajectory, at any time [s] since ``t_0``."""

    def __init__(self, traj: Trajectory, layout: ConfigLayout) -> None:
        traj.validate()
        if layout.nq != traj.q.shape[1]:
            raise SimError(f"trajectory q has {traj.q.shape[1]} columns, the robot's layout {layout.nq}")
        self.traj = traj
        self.layout = layout
        self.t = np.asarray(traj.t, dtype=float) - float(traj.t[0])
        self.q_joints = traj.q[:, layout.joints]
        self._rates = np.diff(self.q_joints, axis=0) / np.diff(self.t)[:, None]
        self._rot = np.array([mrp_to_matrix(q[layout.base_mrp]) for q in traj.q])
        self._stance = interval_stance(traj.contact_schedule)

    @property
    def duration_s(self) -> float:
        return float(self.t[-1])

    def _interval(self, t_s: float) -> tuple[int, float]:
        """``(k, s)``: interval index in ``0 .. N-1`` and fraction in ``[0, 1]``."""
        n = len(self.t) - 1
        k = int(np.clip(np.searchsorted(self.t, t_s, side="right") - 1, 0, n - 1))
        s = float(np.clip((t_s - self.t[k]) / (self.t[k + 1] - self.t[k]), 0.0, 1.0))
        return k, s

    def joints(self, t_s: float) -> JointReference:
        """Joint references at ``t_s`` [s] since the first knot."""
        if t_s < 0.0:
            return JointReference(self.q_joints[0].copy(), np.zeros_like(self.q_joints[0]), self.traj.tau[0].copy())
        if t_s >= self.t[-1]:
            return JointReference(self.q_joints[-1].copy(), np.zeros_like(self.q_joints[0]), self.traj.tau[-1].copy())
        k, s = self._interval(t_s)
        q = (1.0 - s) * self.q_joints[k] + s * self.q_joints[k + 1]
        return JointReference(q, self._rates[k].copy(), self.traj.tau[k].copy())

    def base(self, t_s: float) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Base position [m] (world) and rotation (base to world) at ``t_s``."""
        k, s = self._interval(min(max(t_s, 0.0), self.t[-1]))
        lay = self.layout
        p = (1.0 - s) * self.traj.q[k, lay.base_position] + s * self.traj.q[k + 1, lay.base_position]
        r0, r1 = self._rot[k], self._rot[k + 1]
        return p, r0 @ pin.exp3(s * pin.log3(r0.T @ r1))

    def stance(self, t_s: float) -> NDArray[np.bool_]:
        """Stance flags (n_feet,) of the current interval (:func:`interval_stance`: a foot
        lifting off or landing over the interval is not in stance)."""
        if t_s >= self.t[-1]:
            return self._stance[-1].copy()
        return self._stance[self._interval(max(t_s, 0.0))[0]].copy()


class KnotHold:
    """Hold knot ``k`` of a trajectory: position ``q_k``, rate 0, torque ``tau_k`` (the static
    push tests); ``k = N`` (the last knot) uses ``tau_{N-1}``."""

    def __init__(self, traj: Trajectory, layout: ConfigLayout, knot: int) -> None:
        m = traj.n_knots
        if not 0 <= knot < m:
            raise SimError(f"knot must be in 0 .. {m - 1}, got {knot}")
        self.knot = knot
        self.q = traj.q[knot].copy()
        self._ref = JointReference(traj.q[knot, layout.joints].copy(), np.zeros(layout.n_joints),
                                   traj.tau[min(knot, m - 2)].copy())
        self._stance = traj.contact_schedule[knot].copy()

    def joints(self, t_s: float) -> JointReference:  # noqa: ARG002 - constant
        return self._ref

    def stance(self, t_s: float) -> NDArray[np.bool_]:  # noqa: ARG002 - constant
        return self._stance.copy()

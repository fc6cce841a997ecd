"""Whole-body references of a plan for the QP controller (:mod:`.wbc`), stepping included.

:class:`WbcPlanReference` plays a trajectory; :class:`WbcKnotHold` holds one knot (a push
test). Stepping conventions (the planner's: a foot in stance at knot ``k`` is fixed at its
location and may carry ``lambda_k``):

* **stance of an interval**: foot ``i`` is in stance over ``[t_k, t_k+1)`` if it is in stance at
  both knots (:func:`interval_stance`): over a lift-off interval the foot rises towards its
  swing position at ``t_k+1``, over a touch-down interval it comes down to the ground, so the
  controller must move it (the plan's ``lambda_k`` of a lifting foot is redistributed);
* **unloading before a lift-off**: the foot's normal force is capped by
  ``F_0 clip((t_lift - t) / T, 0, 1)`` (``F_0`` 1.5 times its largest planned normal force
  over the ramp [N], ``T = ramp_s``; no cap before the ramp), so the
  other feet take its load over ``T`` instead of within one control tick (the planned forces
  jump by up to 100 N within one knot at lift-off). The touch-down ramp (the same over ``T``
  after the controller has seen the foot land) is the controller's (:mod:`.wbc_control`).
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
from numpy.typing import NDArray

from ..layout import ConfigLayout
from ..mrp import matrix_to_mrp, mrp_to_matrix
from ..robot import Robot
from ..trajectory import Trajectory
from .decision_rule import knot_decision_rule
from .errors import SimError
from .reference import interval_stance  # noqa: F401 - re-exported
from .swing import SwingPaths
from .wbc_settings import WholeBodyReference

#: Default duration of the unloading (before lift-off) and loading (after touch-down) ramps of
#: a foot's normal force [s].
FORCE_RAMP_S = 0.1
#: Standard gravity [m/s^2] (the weight that caps a foot's normal force at the start of its
#: loading ramp after a touch-down).
GRAVITY_M_S2 = 9.81
#: A foot's unloading ramp starts at this multiple of its largest planned normal force over
#: the ramp (the controller may load it more than planned).
LOAD_MARGIN = 1.5


def liftoffs(traj: Trajectory, t: NDArray[np.float64], ramp_s: float) -> list[list[tuple[float, float]]]:
    """Per foot, its lift-offs ``(t_lift [s], F_0 [N])``: ``t_k`` of every knot ``k`` in stance
    whose next knot is not, and :data:`LOAD_MARGIN` times the foot's largest planned normal
    force over the knots of the ramp before it (where its unloading ramp starts)."""
    s = np.asarray(traj.contact_schedule, dtype=bool)
    normal = np.einsum("kij,ij->ki", traj.contact_forces, traj.contact_normals)
    out: list[list[tuple[float, float]]] = []
    for i in range(s.shape[1]):
        lifts = np.flatnonzero(s[:-1, i] & ~s[1:, i])
        window = [(t >= t[k] - ramp_s - 1e-9) & (t <= t[k] + 1e-9) for k in lifts]
        out.append([(float(t[k]), LOAD_MARGIN * float(normal[w[:-1], i].max())) for k, w in zip(lifts, window)])
    return out


def ramp_fraction(time_left_s: NDArray[np.float64], ramp_s: float) -> NDArray[np.float64]:
    """``clip(time_left / ramp, 0, 1)``: 1 a ramp or more before the event, 0 at it
    (``ramp_s = 0``: a step at the event)."""
    time_left_s = np.asarray(time_left_s, dtype=float)
    if ramp_s <= 0:
        return (time_left_s > 0).astype(float)
    return np.clip(time_left_s / ramp_s, 0.0, 1.0)


def ramp_cap(full_N: float | NDArray[np.float64], time_s: NDArray[np.float64],
             ramp_s: float) -> NDArray[np.float64]:
    """Normal-force caps [N]: ``full_N`` times :func:`ramp_fraction` of ``time_s`` (the time
    left before a lift-off, or since a touch-down), ``inf`` where the ramp is complete."""
    fraction = ramp_fraction(time_s, ramp_s)
    return np.where(fraction >= 1.0, np.inf, full_N * fraction)


def robot_weight_N(robot: Robot) -> float:
    """The robot's weight [N] (its total mass times standard gravity)."""
    return float(sum(inertia.mass for inertia in robot.model.inertias) * GRAVITY_M_S2)


class WbcPlanReference:
    """Whole-body references of a planned trajectory at any time [s] since ``t_0``.

    Between knots ``k`` and ``k + 1`` (fraction ``s``): positions linear (base orientation
    along the geodesic), velocity ``v_k + s (v_{k+1} - v_k)``, acceleration
    ``(v_{k+1} - v_k) / h`` (the plan's, whose inverse dynamics gave ``tau_k`` and
    ``lambda_k``), torques, forces and the environment's hand force of knot ``k``; the stance
    of the interval and the normal-force caps of feet about to lift (see the module
    docstring). Before ``t_0`` and after the end: the first / last knot at rest.

    Args:
        traj: The trajectory.
        layout: The robot's configuration layout.
        ramp_s: Unloading ramp before a lift-off [s].
        caps: Cap the normal forces of the feet about to lift (else no caps).
        swing: Smooth swing paths between the footholds (:mod:`.swing`; None: the swing feet
            follow the plan's configurations).
        min_normal_force_N: Smallest normal force of a stance foot [N] (below its cap).
    """

    def __init__(self, traj: Trajectory, layout: ConfigLayout, ramp_s: float = FORCE_RAMP_S,
                 caps: bool = False, swing: SwingPaths | None = None, min_normal_force_N: float = 0.0) -> None:
        traj.validate()
        if ramp_s < 0:
            raise SimError(f"ramp_s must be >= 0, got {ramp_s}")
        self.traj, self.layout, self.ramp_s, self.caps = traj, layout, float(ramp_s), bool(caps)
        self.t = np.asarray(traj.t, dtype=float) - float(traj.t[0])
        self._rot = np.array([mrp_to_matrix(q[layout.base_mrp]) for q in traj.q])
        self._stance = interval_stance(traj.contact_schedule)
        self._lifts = liftoffs(traj, self.t, self.ramp_s)
        self.swing, self.min_normal_force_N = swing, float(min_normal_force_N)

    @property
    def duration_s(self) -> float:
        return float(self.t[-1])

    def stance(self, t_s: float) -> NDArray[np.bool_]:
        """Stance flags (n_feet,) of the interval at ``t_s`` (:func:`interval_stance`)."""
        if t_s >= self.t[-1]:
            return self._stance[-1].copy()
        return self._stance[self._interval(max(t_s, 0.0))[0]].copy()

    def _interval(self, t_s: float) -> tuple[int, float]:
        n = len(self.t) - 1
        k = int(np.clip(np.searchsorted(self.t, t_s, side="right") - 1, 0, n - 1))
        return k, float(np.clip((t_s - self.t[k]) / (self.t[k + 1] - self.t[k]), 0.0, 1.0))

    def force_caps(self, t_s: float) -> NDArray[np.float64] | None:
        """(n_feet,) normal-force caps [N] at ``t_s`` (None without caps)."""
        if not self.caps:
            return None
        caps = np.full(len(self._lifts), np.inf)
        for i, lifts in enumerate(self._lifts):
            ahead = [(t_lift, f0) for t_lift, f0 in lifts if t_lift >= t_s]
            if ahead:
                caps[i] = float(ramp_cap(ahead[0][1], ahead[0][0] - t_s, self.ramp_s))
        return None if np.all(np.isinf(caps)) else caps

    def _at_rest(self, k: int, t_s: float) -> WholeBodyReference:
        tr = self.traj
        n = tr.n_knots - 1
        return WholeBodyReference(tr.q[k].copy(), np.zeros(tr.v.shape[1]), np.zeros(tr.v.shape[1]),
                                  tr.tau[min(k, n - 1)].copy(), tr.contact_forces[min(k, n - 1)].copy(),
                                  self.stance(t_s), normal_force_cap_N=self.force_caps(t_s),
                                  planned_hand_force_N=tr.hand_force[min(k, n - 1)].copy(),
                                  min_normal_force_N=self.min_normal_force_N)

    def joints(self, t_s: float) -> WholeBodyReference:
        """The whole-body reference at ``t_s`` [s] (named as the joint references are)."""
        tr, lay = self.traj, self.layout
        if t_s < 0.0:
            return self._at_rest(0, t_s)
        if t_s >= self.t[-1]:
            return self._at_rest(tr.n_knots - 1, t_s)
        k, s = self._interval(t_s)
        h = self.t[k + 1] - self.t[k]
        q = (1.0 - s) * tr.q[k] + s * tr.q[k + 1]
        r0, r1 = self._rot[k], self._rot[k + 1]
        q[lay.base_mrp] = matrix_to_mrp(r0 @ pin.exp3(s * pin.log3(r0.T @ r1)))
        v = (1.0 - s) * tr.v[k] + s * tr.v[k + 1]
        a = (tr.v[k + 1] - tr.v[k]) / h
        return WholeBodyReference(q, v, a, tr.tau[k].copy(), tr.contact_forces[k].copy(), self._stance[k].copy(),
                                  normal_force_cap_N=self.force_caps(t_s),
                                  planned_hand_force_N=tr.hand_force[k].copy(),
                                  swing_targets=None if self.swing is None else self.swing.targets(t_s),
                                  min_normal_force_N=self.min_normal_force_N)


def decision_rule_force_gains(robot: Robot, traj: Trajectory, knot: int) -> NDArray[np.float64]:
    """``K_lambda = Kb_lambda / rho`` (3 n_feet, 3) [N/N] of ``knot``'s SUF SOCP at the hand:
    the foot-force change that, with ``K_tau f``, holds the motion under a hand force ``f``."""
    return knot_decision_rule(robot, traj, knot).k_lambda


class WbcKnotHold:
    """Hold knot ``k`` at rest: ``q_k``, zero rates and accelerations, ``tau_k``, ``lambda_k``,
    the knot's stance (no caps); with ``force_gain`` (``K_lambda``, see
    :class:`WholeBodyReference`) the force reference follows the estimated push."""

    def __init__(self, traj: Trajectory, layout: ConfigLayout, knot: int,
                 force_gain: NDArray[np.float64] | None = None) -> None:
        if not 0 <= knot < traj.n_knots:
            raise SimError(f"knot must be in 0 .. {traj.n_knots - 1}, got {knot}")
        self.knot = knot
        self._ref = WbcPlanReference(traj, layout)._at_rest(knot, 0.0)
        self._ref.stance = np.asarray(traj.contact_schedule[knot], dtype=bool).copy()
        self._ref.force_gain = None if force_gain is None else np.asarray(force_gain, dtype=float)

    def joints(self, t_s: float) -> WholeBodyReference:  # noqa: ARG002 - constant
        return self._ref

    def stance(self, t_s: float) -> NDArray[np.bool_]:  # noqa: ARG002 - constant
        return self._ref.stance.copy()

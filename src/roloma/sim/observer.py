"""External force estimation: a generalized-momentum disturbance observer.

With ``p = M(q) v`` the generalized momentum and the floating-base dynamics
``M v_dot + C v + g = S^T tau + tau_ext`` (Pinocchio convention: base twist in the base frame;
``M_dot = C + C^T``), the residual

    ``r(t) = K_O [ p(t) - p(0) - integral_0^t (S^T tau + C^T v - g + r) ds ]``

obeys ``r_dot = K_O (tau_ext - r)``: it is ``tau_ext`` low-pass filtered at the observer's
bandwidth ``K_O`` [rad/s] (De Luca et al.), computed from the joint positions, rates and
torques and the base state (an IMU and state estimator's job; here, the simulated one), no
accelerations needed. The external generalized force of a robot standing on its stance feet
and pushed at the hand is ``tau_ext = sum_i J_i^T lambda_i + J_e^T f`` (world-frame forces, the
foot forces at the contact points below the foot frames); least squares over its ``nv`` rows
(``3 n_stance + 3`` unknowns, fewer than ``nv``) gives the hand force ``f_hat`` [N]; or, by
default, the rows of the arm joints alone (no foot force enters them; see
:attr:`ObserverSettings.rows`).

The discrete update runs once per control tick (rectangle rule, the torques of the previous
tick). :class:`MomentumObserver` is an :class:`~roloma.sim.wbc_control.Estimator`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin
from numpy.typing import NDArray

from ..robot import Robot
from .errors import SimError
from .wbc import skew


@dataclass(frozen=True)
class ObserverSettings:
    """Settings of :class:`MomentumObserver`.

    Attributes:
        bandwidth_rad_s: Observer gain ``K_O`` [rad/s] (the estimate's first-order bandwidth).
        contact_offset_m: Distance of the foot contact point below the foot frame point along
            the ground normal [m] (the MuJoCo foot sphere's radius).
        rows: Which rows of the residual give the hand force: ``"arm"`` (default: the rows of
            the joints that carry the hand, where no foot force enters, so ``r_arm = J_e,arm^T
            f``) or ``"all"`` (least squares with the stance foot forces as further unknowns).
            The filter lags a changing foot force by ``1 / K_O``; with ``"all"`` that lag leaks
            into ``f_hat`` (2-5 N while the base accelerates), with ``"arm"`` it cannot.
    """

    bandwidth_rad_s: float = 50.0
    contact_offset_m: float = 0.02
    rows: str = "arm"

    def __post_init__(self) -> None:
        if not (np.isfinite(self.bandwidth_rad_s) and self.bandwidth_rad_s > 0):
            raise SimError(f"bandwidth_rad_s must be positive, got {self.bandwidth_rad_s}")
        if not (np.isfinite(self.contact_offset_m) and self.contact_offset_m >= 0):
            raise SimError(f"contact_offset_m must be >= 0, got {self.contact_offset_m}")
        if self.rows not in ("arm", "all"):
            raise SimError(f"rows must be 'arm' or 'all', got {self.rows!r}")


class MomentumObserver:
    """The hand force from the generalized-momentum residual (see the module docstring).

    Args:
        robot: The robot model (the planner's; with model mismatch it differs from the
            simulated one).
        normals: (n_feet, 3) unit ground normals (for the contact points).
        settings: Observer settings.
    """

    #: The estimate is the whole external hand force (a planned one, e.g. a rope, included).
    measures_total = True

    def __init__(self, robot: Robot, normals: NDArray[np.float64], settings: ObserverSettings | None = None) -> None:
        self.robot, self.settings = robot, settings or ObserverSettings()
        self.model, self.data = robot.model, robot.model.createData()
        self.normals = np.asarray(normals, dtype=float).reshape(len(robot.feet), 3)
        self.offsets = -self.settings.contact_offset_m * self.normals
        self.foot_ids = [robot.frame_id(f) for f in robot.feet]
        self.hand_id = robot.frame_id(robot.hand)
        nv = robot.layout.nv
        self._lower = np.tril_indices(nv, -1)
        hand_joint = self.model.frames[self.hand_id].parentJoint
        self.arm_rows = np.array([self.model.joints[j].idx_v for j in self.model.supports[hand_joint] if j > 1])
        self._p0 = np.zeros(nv)
        self._integral = np.zeros(nv)
        self.residual = np.zeros(nv)
        self.contact_forces = np.zeros((len(robot.feet), 3))
        self.hand_force = np.zeros(3)

    def _terms(self, q: NDArray[np.float64], v: NDArray[np.float64]) -> tuple[NDArray[np.float64], ...]:
        """``(M, C^T v - g)`` at ``(q, v)``; leaves the joint Jacobians in ``self.data``."""
        model, data = self.model, self.data
        q_pin = self.robot.layout.q_to_pinocchio(q)
        m = pin.crba(model, data, q_pin).copy()
        m[self._lower] = m.T[self._lower]  # crba fills the upper triangle
        c = pin.computeCoriolisMatrix(model, data, q_pin, v)
        g = pin.computeGeneralizedGravity(model, data, q_pin)
        pin.computeJointJacobians(model, data, q_pin)
        pin.updateFramePlacements(model, data)
        return m, c.T @ v - g

    def reset(self, q: NDArray[np.float64], v: NDArray[np.float64]) -> None:
        """Start at state ``(q, v)`` with a zero residual."""
        m, _ = self._terms(q, v)
        self._p0 = m @ v
        self._integral[:] = 0.0
        self.residual[:] = 0.0
        self.hand_force[:] = 0.0
        self.contact_forces[:] = 0.0

    def _jacobian(self, frame_id: int, offset: NDArray[np.float64] | None = None) -> NDArray[np.float64]:
        j = pin.getFrameJacobian(self.model, self.data, frame_id, pin.LOCAL_WORLD_ALIGNED)
        return j[:3] if offset is None else j[:3] - skew(offset) @ j[3:]

    def estimate(self, q: NDArray[np.float64], v: NDArray[np.float64], tau_prev: NDArray[np.float64],
                 stance: NDArray[np.bool_], dt_s: float) -> NDArray[np.float64]:
        """Advance the observer by ``dt_s`` [s] with the torques ``tau_prev`` [N m] applied over
        the last tick and return the hand force estimate (world frame) [N]."""
        m, beta = self._terms(q, v)
        lay = self.robot.layout
        drive = beta + self.residual
        drive[lay.joints] += np.asarray(tau_prev, dtype=float)
        self._integral += dt_s * drive
        self.residual = self.settings.bandwidth_rad_s * (m @ v - self._p0 - self._integral)
        stance = np.asarray(stance, dtype=bool)
        if self.settings.rows == "arm":
            j_arm = self._jacobian(self.hand_id)[:, self.arm_rows].T
            self.hand_force = np.linalg.lstsq(j_arm, self.residual[self.arm_rows], rcond=None)[0]
            return self.hand_force.copy()
        cols = [self._jacobian(self.foot_ids[i], self.offsets[i]).T for i in np.flatnonzero(stance)]
        cols.append(self._jacobian(self.hand_id).T)
        a = np.hstack(cols)
        sol = np.linalg.solve(a.T @ a, a.T @ self.residual)  # full column rank: normal equations
        self.contact_forces[:] = 0.0
        self.contact_forces[stance] = sol[:-3].reshape(-1, 3)
        self.hand_force = sol[-3:].copy()
        return self.hand_force.copy()

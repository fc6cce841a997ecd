"""Named layout of configurations and velocities, and conversions to Pinocchio's convention.

roloma's convention, used by every module:

* ``q = [base_position (3, world, m), base_mrp (3), joints (n_j)]`` -- size ``6 + n_j``;
* ``v = [base_linear (3, base frame, m/s), base_angular (3, base frame, rad/s), joints (n_j)]``
  -- size ``6 + n_j``; this is Pinocchio's free-flyer velocity, so ``v`` needs no conversion;
* ``q_dot = G(q) v`` with ``G = blkdiag(R(psi), E(psi), I)``, ``R`` the base rotation and ``E``
  the MRP rate matrix (:func:`roloma.mrp.mrp_rate_matrix`).

Pinocchio's configuration is ``[base_position, quaternion (x, y, z, w), joints]``.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np
from numpy.typing import NDArray

from .mrp import mrp_rate_matrix, mrp_to_matrix, mrp_to_quaternion, quaternion_to_mrp


@dataclass(frozen=True)
class ConfigLayout:
    """Offsets of the named parts of ``q`` and ``v`` for a robot with ``n_joints`` 1-DoF joints."""

    n_joints: int

    base_position = slice(0, 3)
    base_mrp = slice(3, 6)
    base_linear = slice(0, 3)
    base_angular = slice(3, 6)

    @property
    def joints(self) -> slice:
        """Joint coordinates in ``q`` and joint rates in ``v`` (same offsets)."""
        return slice(6, 6 + self.n_joints)

    @property
    def nq(self) -> int:
        return 6 + self.n_joints

    @property
    def nv(self) -> int:
        return 6 + self.n_joints

    # ------------------------------------------------------------------ conversions
    def q_to_pinocchio(self, q: NDArray[np.float64]) -> NDArray[np.float64]:
        """roloma ``q`` (MRP) -> Pinocchio ``q`` (quaternion x y z w)."""
        q = np.asarray(q, dtype=float).reshape(self.nq)
        return np.concatenate(
            [q[self.base_position], mrp_to_quaternion(q[self.base_mrp]), q[self.joints]]
        )

    def q_from_pinocchio(self, q_pin: NDArray[np.float64]) -> NDArray[np.float64]:
        """Pinocchio ``q`` -> roloma ``q``; the MRP is taken with ``|psi| <= 1``."""
        q_pin = np.asarray(q_pin, dtype=float).reshape(self.nq + 1)
        return np.concatenate([q_pin[0:3], quaternion_to_mrp(q_pin[3:7]), q_pin[7:]])

    def velocity_map(self, q):  # noqa: ANN001, ANN201 - numeric or CasADi
        """``G(q)`` such that ``q_dot = G(q) @ v`` (NumPy array, or CasADi matrix for symbols)."""
        psi = q[self.base_mrp]
        rot = mrp_to_matrix(psi)
        rate = mrp_rate_matrix(psi)
        if isinstance(q, (ca.SX, ca.MX)):
            zero = ca.SX.zeros if isinstance(q, ca.SX) else ca.MX.zeros
            eye = ca.SX.eye if isinstance(q, ca.SX) else ca.MX.eye
            return ca.diagcat(rot, rate, eye(self.n_joints)) + zero(self.nq, self.nv)
        g = np.zeros((self.nq, self.nv))
        g[self.base_position, self.base_linear] = rot
        g[self.base_mrp, self.base_angular] = rate
        g[self.joints, self.joints] = np.eye(self.n_joints)
        return g

    def integrate(self, q, v, dt_s):  # noqa: ANN001, ANN201
        """Explicit step ``q + dt G(q) v`` in MRP coordinates (the NLP's semi-implicit Euler
        uses ``v_{k+1}`` with ``G(q_k)``)."""
        if isinstance(q, (ca.SX, ca.MX)):
            return q + dt_s * ca.mtimes(self.velocity_map(q), v)
        return np.asarray(q, float) + dt_s * self.velocity_map(q) @ np.asarray(v, float)

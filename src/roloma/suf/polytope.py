"""The exact set of rejectable forces at a knot, as a lifted polytope, and its LPs.

At a knot with torques ``tau`` and foot forces ``lambda``, a force ``f`` [N] at the SUF frame
is *rejectable* if extra foot forces ``dlam`` (feet with free gains) and the torques they
imply, ``dtau = -(J_s,joints^T dlam + J_e,joints^T f)``, keep the motion and every limit:

* base rows: ``J_s,base^T dlam + J_e,base^T f = 0``;
* friction: ``a^T (lambda_i + dlam_i) <= 0`` for every pyramid row of every stance foot;
* torque: ``-tau_max <= tau + dtau <= tau_max``.

The rejectable set ``P`` is the projection on ``f`` of this polytope in ``y = (f, dlam)``.
Its support function ``h_P(c) = max c^T f`` and the directional capacity
``max s  s.t.  s d in P`` are LPs, solved here with HiGHS (:func:`scipy.optimize.linprog`),
independently of the Clarabel SOCP. ``f`` is boxed by ``force_bound_N`` so that the LPs are
bounded even at kinematic singularities.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .cones import friction_cone_name, torque_cone_name
from .kinematics import BASE_ROWS, KnotData

N_FORCE = 3
#: Box on the force components [N] (far above any robot's capacity).
FORCE_BOUND_N = 1e5


@dataclass(frozen=True)
class LiftedPolytope:
    """``P = {f : exists y, A_eq [f; y] = 0, A_ub [f; y] <= b_ub, |f_i| <= force_bound}``.

    Attributes:
        A_eq: (m_eq, 3 + n_y) equality rows (right-hand side 0).
        A_ub: (m_ub, 3 + n_y) inequality rows.
        b_ub: (m_ub,) right-hand sides.
        force_bound_N: Box on the components of ``f``.
    """

    A_eq: NDArray[np.float64]
    A_ub: NDArray[np.float64]
    b_ub: NDArray[np.float64]
    force_bound_N: float = FORCE_BOUND_N

    @property
    def n_y(self) -> int:
        return self.A_ub.shape[1] - N_FORCE

    def _bounds(self) -> list[tuple[float | None, float | None]]:
        return [(-self.force_bound_N, self.force_bound_N)] * N_FORCE + [(None, None)] * self.n_y

    def support(self, c: NDArray[np.float64]) -> tuple[float, NDArray[np.float64], str]:
        """``(h_P(c), argmax f, status)`` for a direction ``c``; ``h = NaN`` if the LP fails."""
        cost = np.zeros(N_FORCE + self.n_y)
        cost[:N_FORCE] = -np.asarray(c, dtype=float)
        res = _linprog(cost, A_ub=self.A_ub, b_ub=self.b_ub, A_eq=self.A_eq,
                      b_eq=np.zeros(self.A_eq.shape[0]), bounds=self._bounds(), method="highs")
        if res.status != 0:
            return float("nan"), np.full(N_FORCE, np.nan), _LP_STATUS.get(res.status, str(res.status))
        return float(-res.fun), np.asarray(res.x[:N_FORCE]), "optimal"

    def capacity(self, d: NDArray[np.float64]) -> tuple[float, str]:
        """``(max s >= 0 with s d in P, status)`` [N] for a unit direction ``d``."""
        d = np.asarray(d, dtype=float).reshape(N_FORCE)
        d = d / np.linalg.norm(d)
        a_ub = np.hstack([self.A_ub[:, :N_FORCE] @ d[:, None], self.A_ub[:, N_FORCE:]])
        a_eq = np.hstack([self.A_eq[:, :N_FORCE] @ d[:, None], self.A_eq[:, N_FORCE:]])
        cost = np.zeros(1 + self.n_y)
        cost[0] = -1.0
        bound = self.force_bound_N / max(np.abs(d).max(), 1e-12)
        res = _linprog(cost, A_ub=a_ub, b_ub=self.b_ub, A_eq=a_eq, b_eq=np.zeros(a_eq.shape[0]),
                      bounds=[(0.0, bound)] + [(None, None)] * self.n_y, method="highs")
        if res.status != 0:
            return float("nan"), _LP_STATUS.get(res.status, str(res.status))
        return float(-res.fun), "optimal"

    def contains(self, f: NDArray[np.float64]) -> bool:
        """Whether ``f`` is in ``P`` (a feasibility LP)."""
        f = np.asarray(f, dtype=float).reshape(N_FORCE)
        res = _linprog(np.zeros(self.n_y), A_ub=self.A_ub[:, N_FORCE:], b_ub=self.b_ub - self.A_ub[:, :N_FORCE] @ f,
                      A_eq=self.A_eq[:, N_FORCE:], b_eq=-self.A_eq[:, :N_FORCE] @ f,
                      bounds=[(None, None)] * self.n_y, method="highs")
        return res.status == 0


_LP_STATUS = {1: "iteration_limit", 2: "infeasible", 3: "unbounded", 4: "numerical_difficulties"}


@dataclass(frozen=True)
class RejectablePolytope(LiftedPolytope):
    """The rejectable forces of one knot (``y = dlam`` of the feet with free gains).

    Attributes:
        row_names: Name of each inequality row, the name of its cone in the list of
            :mod:`roloma.suf.cones` (``friction/<foot>/<row>``, ``torque/<joint>/upper|lower``).
    """

    row_names: tuple[str, ...] = ()

    @classmethod
    def from_knot(cls, knot: KnotData, feet: tuple[str, ...], joints: tuple[str, ...],
                  margin_tol: float = 1e-6) -> RejectablePolytope:
        """Build ``P`` for a knot; margins within ``margin_tol`` of active are clamped to 0
        (as in the SOCP, :class:`roloma.suf.socp.SocpSettings`)."""
        free = np.flatnonzero(knot.free_gain)
        cols = np.concatenate([np.arange(3 * f, 3 * f + 3) for f in free]) if len(free) else np.zeros(0, int)
        js_t, je_t = knot.Js_T[:, cols], knot.Je_T
        a_eq = np.hstack([je_t[BASE_ROWS], js_t[BASE_ROWS]])
        rows, rhs, names = [], [], []
        fr_margin = knot.friction_margin()
        for slot, f in enumerate(free):
            for r, a in enumerate(knot.friction[f]):
                row = np.zeros(N_FORCE + len(cols))
                row[N_FORCE + 3 * slot : N_FORCE + 3 * slot + 3] = a
                rows.append(row), rhs.append(fr_margin[f, r])
                names.append(friction_cone_name(feet[f], r))
        dtau = -np.hstack([je_t[6:], js_t[6:]])  # dtau = dtau_dy @ y
        for j in range(len(knot.tau)):
            rows.append(dtau[j]), rhs.append(knot.tau_max[j] - knot.tau[j]), names.append(torque_cone_name(joints[j], 0))
            rows.append(-dtau[j]), rhs.append(knot.tau_max[j] + knot.tau[j]), names.append(torque_cone_name(joints[j], 1))
        rhs = np.array(rhs)
        rhs = np.where((rhs < 0) & (rhs > -margin_tol), 0.0, rhs)
        return cls(A_eq=a_eq, A_ub=np.array(rows), b_ub=rhs, row_names=tuple(names))


def _linprog(*args: Any, **kwargs: Any) -> Any:
    """:func:`scipy.optimize.linprog`, imported on first use (0.06 s: every CLI command imports
    this module through ``roloma.suf``)."""
    from scipy.optimize import linprog

    return linprog(*args, **kwargs)

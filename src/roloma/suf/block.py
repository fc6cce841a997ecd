"""The SUF constraints as one reusable block of named CasADi constraints.

:func:`suf_constraints` writes the constraints of NLP Problem 2 for one knot as functions of
CasADi expressions, so that the same block serves

* NLP Problem 2 (:mod:`roloma.suf.nlp`): constant (numeric) Jacobians, torques and forces,
  decision variables ``rho`` and ``Kb_lambda`` only;
* NLP Problem 3: symbolic Jacobians ``J(q)`` and decision variables ``tau``, ``lambda``
  as well (pass SX/MX expressions for any argument).

**Smooth form of the norms.** A cone ``|| u ||_2 <= t`` is written in the *exact squared
form* ``t >= 0`` and ``t^2 - u^T u >= 0``: the same set, twice differentiable everywhere
(``sqrt(u^T u)`` is not differentiable at ``u = 0``, where every gain starts). The two parts
are separate named groups, ``.../margin`` for ``t >= 0``; when ``t`` does not depend on the
decision variables (NLP Problem 2) the margin groups are constants that a builder checks
numerically and drops.

Constraint groups (``lb <= expr <= ub``), for ``n_s`` stance feet and ``n_j`` joints:

=============================  =========  ======================================================
name                           rows       expression
=============================  =========  ======================================================
``suf/rho``                    1          ``rho >= 0`` [N]
``suf/base``                   18         ``vec(J_s,base^T Kb + rho J_e,base^T) = 0`` [N, N m]
``suf/friction/<foot>``        5 each     ``(-a^T lambda_i)^2 - ||a^T Kb_i||^2 >= 0`` [N^2]
``suf/friction/<foot>/margin`` 5 each     ``-a^T lambda_i >= 0`` [N]
``suf/torque``                 2 n_j      ``(tau_max -+ tau_j)^2 - ||e_j^T Kb_tau||^2 >= 0``
                                          (upper then lower, joint by joint) [N^2 m^2]
``suf/torque/margin``          2 n_j      ``tau_max -+ tau_j >= 0`` [N m]
=============================  =========  ======================================================

with ``Kb_tau = -(J_s,joints^T Kb + rho J_e,joints^T)`` and the pyramid rows ``a`` of
:func:`roloma.suf.friction.friction_rows` (all five, as in the paper: 20 friction and 36
torque cones for four feet and 18 joints). Rows of ``Kb`` that belong to swing feet are
ignored (treated as zero), so callers may pass zeros or unused symbols there.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import casadi as ca
import numpy as np
from numpy.typing import NDArray

from .errors import SufError
from .friction import FRICTION_ROW_NAMES, friction_rows
from .kinematics import BASE_ROWS


@dataclass(frozen=True)
class NamedConstraint:
    """``lb <= expr <= ub`` with a name, ``expr`` a CasADi column (SX, MX or DM)."""

    name: str
    expr: ca.SX | ca.MX | ca.DM
    lb: NDArray[np.float64]
    ub: NDArray[np.float64]

    @property
    def size(self) -> int:
        return int(self.expr.numel())

    def is_constant(self) -> bool:
        """True if ``expr`` is numeric (no symbols)."""
        return isinstance(self.expr, ca.DM) or bool(self.expr.is_constant())


def _col(x: object) -> ca.SX | ca.MX | ca.DM:
    if isinstance(x, (ca.SX, ca.MX, ca.DM)):
        return ca.vec(x)
    return ca.DM(np.asarray(x, dtype=float).reshape(-1, 1))


def _mat(x: object) -> ca.SX | ca.MX | ca.DM:
    if isinstance(x, (ca.SX, ca.MX, ca.DM)):
        return x
    return ca.sparsify(ca.DM(np.asarray(x, dtype=float)))


def suf_constraints(
    Js_T: object,
    Je_T: object,
    tau: object,
    lam: object,
    Kb: object,
    rho: object,
    stance: Sequence[bool],
    normals: NDArray[np.float64],
    mu: float,
    tau_max: NDArray[np.float64],
    feet: Sequence[str] | None = None,
) -> list[NamedConstraint]:
    """The SUF constraints of one knot (see the module docstring for the groups).

    Args:
        Js_T: (nv, 3 n_feet) transposed stacked foot Jacobians (world-aligned, Pinocchio ``v``).
        Je_T: (nv, 3) transposed Jacobian of the SUF frame.
        tau: (n_j,) joint torques [N m].
        lam: (3 n_feet,) foot forces [N], world frame, foot after foot.
        Kb: (3 n_feet, 3) scaled gains ``rho K_lambda``; swing rows ignored.
        rho: Scalar SUF [N].
        stance: (n_feet,) stance flags (numbers: they fix the structure).
        normals: (n_feet, 3) ground normals; mu: friction coefficient.
        tau_max: (n_j,) torque limits [N m] (lower limits ``-tau_max``).
        feet: Foot names for the group names (default ``foot0``, ``foot1``, ...).

    Each argument may be numeric or a CasADi expression.
    """
    stance = [bool(s) for s in stance]
    nf = len(stance)
    feet = list(feet) if feet is not None else [f"foot{i}" for i in range(nf)]
    tau_max = np.asarray(tau_max, dtype=float).reshape(-1)
    nj = tau_max.size
    normals = np.asarray(normals, dtype=float).reshape(nf, 3)
    Js_T, Je_T, Kb = _mat(Js_T), _mat(Je_T), _mat(Kb)
    tau, lam = _col(tau), _col(lam)
    if Js_T.shape != (6 + nj, 3 * nf) or Je_T.shape != (6 + nj, 3) or Kb.shape != (3 * nf, 3):
        raise SufError(
            f"suf_constraints: shapes Js_T {Js_T.shape}, Je_T {Je_T.shape}, Kb {Kb.shape} do not fit "
            f"{nf} feet and {nj} joints (expected {(6 + nj, 3 * nf)}, {(6 + nj, 3)}, {(3 * nf, 3)})"
        )
    if tau.numel() != nj or lam.numel() != 3 * nf:
        raise SufError(f"suf_constraints: tau has {tau.numel()} entries (expected {nj}), "
                       f"lam {lam.numel()} (expected {3 * nf})")
    # Swing rows of Kb are zero: keep only the stance blocks.
    zero3 = ca.DM.zeros(3, 3)
    kb_eff = ca.vertcat(*[Kb[3 * i : 3 * i + 3, :] if stance[i] else zero3 for i in range(nf)])
    gen = ca.mtimes(Js_T, kb_eff) + rho * Je_T  # (nv, 3): J_s^T Kb + rho J_e^T
    base = gen[BASE_ROWS.start : BASE_ROWS.stop, :]
    kb_tau = -gen[6:, :]
    out = [
        NamedConstraint("suf/rho", _col(rho), np.zeros(1), np.full(1, np.inf)),
        NamedConstraint("suf/base", ca.vec(base), np.zeros(18), np.zeros(18)),
    ]
    for i in range(nf):
        if not stance[i]:
            continue
        rows = ca.DM(friction_rows(normals[i], mu))  # (5, 3)
        t = -ca.mtimes(rows, lam[3 * i : 3 * i + 3])  # (5,) margins [N]
        u = ca.mtimes(rows, Kb[3 * i : 3 * i + 3, :])  # (5, 3)
        sq = t * t - ca.sum2(u * u)
        n_rows = len(FRICTION_ROW_NAMES)
        out.append(NamedConstraint(f"suf/friction/{feet[i]}", sq, np.zeros(n_rows), np.full(n_rows, np.inf)))
        out.append(NamedConstraint(f"suf/friction/{feet[i]}/margin", t, np.zeros(n_rows), np.full(n_rows, np.inf)))
    tmax = ca.DM(tau_max)
    t_upper, t_lower = tmax - tau, tmax + tau
    u2 = ca.sum2(kb_tau * kb_tau)  # (n_j,)
    # Interleave upper/lower per joint.
    sq = ca.vec(ca.horzcat(t_upper * t_upper - u2, t_lower * t_lower - u2).T)
    margin = ca.vec(ca.horzcat(t_upper, t_lower).T)
    out.append(NamedConstraint("suf/torque", sq, np.zeros(2 * nj), np.full(2 * nj, np.inf)))
    out.append(NamedConstraint("suf/torque/margin", margin, np.zeros(2 * nj), np.full(2 * nj, np.inf)))
    return out

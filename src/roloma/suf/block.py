"""The SUF constraints as one reusable block of named CasADi constraints.

:func:`suf_constraints` writes the constraints of NLP Problem 2 for one knot as functions of
CasADi expressions, so that the same block serves

* NLP Problem 2 (:mod:`roloma.nlp.problem2`): constant (numeric) Jacobians, torques and forces,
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
torque cones for four feet and 18 joints). The rows are rendered from the cone list of
:func:`roloma.suf.cones.suf_cones` (each group's ``cones`` names its rows). Rows of ``Kb``
that belong to swing feet are ignored (treated as zero), so callers may pass zeros or unused
symbols there.

The pyramid rows may be symbols (:func:`pyramid_parameter`), so that a compiled function
takes the ground normal and the friction coefficient as a parameter.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import casadi as ca
import numpy as np
from numpy.typing import NDArray

from .cones import FRICTION, SufCone, cone_groups, suf_cones
from .errors import SufError
from .friction import friction_rows, pyramid_mask
from .kinematics import BASE_ROWS


@dataclass(frozen=True)
class NamedConstraint:
    """``lb <= expr <= ub`` with a name, ``expr`` a CasADi column (SX, MX or DM); ``cones``
    names the rows of a cone group and its margin group (:mod:`roloma.suf.cones`), one cone
    per row."""

    name: str
    expr: ca.SX | ca.MX | ca.DM
    lb: NDArray[np.float64]
    ub: NDArray[np.float64]
    cones: tuple[SufCone, ...] = ()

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


def pyramid_parameter(normal: NDArray[np.float64], mu: float) -> tuple[ca.SX, ca.SX, NDArray[np.float64]]:
    """The friction pyramid of one foot as a parameter of a compiled function.

    Returns:
        ``(rows, par, values)``: the (5, 3) symbolic rows on the pattern of
        :func:`~roloma.suf.friction.pyramid_mask` (it depends on which components of the
        normal are zero, not on ``mu``; for the flat ground it is the pattern of the numbers,
        so derivatives keep their sparsity), the column of its nonzero symbols (the function's
        parameter) and their values from :func:`~roloma.suf.friction.friction_rows`
        (CasADi's column-major nonzero order).
    """
    rows_i, cols_i = np.nonzero(pyramid_mask(normal))
    sp = ca.Sparsity.triplet(5, 3, rows_i.tolist(), cols_i.tolist())
    par = ca.SX.sym("pyramid", sp.nnz())
    values = np.array(ca.project(ca.DM(friction_rows(normal, mu)), sp).nonzeros(), dtype=float)
    return ca.SX(sp, par), par, values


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
    joints: Sequence[str] | None = None,
    pyramids: Sequence[object] | None = None,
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
        joints: Joint names for the cone names (default ``joint0``, ...).
        pyramids: (n_feet,) (5, 3) pyramid rows per foot, numeric or CasADi (default
            :func:`~roloma.suf.friction.friction_rows` of ``normals`` and ``mu``; then
            ``normals`` and ``mu`` are not used; swing feet's entries are not read).

    Each argument may be numeric or a CasADi expression.
    """
    stance = [bool(s) for s in stance]
    nf = len(stance)
    feet = list(feet) if feet is not None else [f"foot{i}" for i in range(nf)]
    tau_max = np.asarray(tau_max, dtype=float).reshape(-1)
    nj = tau_max.size
    joints = list(joints) if joints is not None else [f"joint{j}" for j in range(nj)]
    if len(feet) != nf or len(joints) != nj:
        raise SufError(f"suf_constraints: {len(feet)} foot names for {nf} feet, {len(joints)} joint names "
                       f"for {nj} joints")
    if pyramids is None:
        normals = np.asarray(normals, dtype=float).reshape(nf, 3)
        pyramids = [ca.DM(friction_rows(normals[i], mu)) if stance[i] else None for i in range(nf)]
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
    tmax = ca.DM(tau_max)
    torque_t = (tmax - tau, tmax + tau)  # margins [N m] of the upper and lower limits
    u2 = ca.sum2(kb_tau * kb_tau)  # (n_j,)
    for group, cones in cone_groups(suf_cones(feet, joints, stance)):
        if cones[0].kind == FRICTION:
            i = cones[0].index
            rows = _mat(pyramids[i])[[c.row_index for c in cones], :]  # (n, 3)
            t = -ca.mtimes(rows, lam[3 * i : 3 * i + 3])  # (n,) margins [N]
            u = ca.mtimes(rows, Kb[3 * i : 3 * i + 3, :])  # (n, 3)
            sq = t * t - ca.sum2(u * u)
        else:
            t = ca.vertcat(*[torque_t[c.row_index][c.index] for c in cones])
            sq = ca.vertcat(*[m * m - u2[c.index] for c, m in zip(cones, ca.vertsplit(t))])
        n = len(cones)
        out.append(NamedConstraint(group, sq, np.zeros(n), np.full(n, np.inf), cones))
        out.append(NamedConstraint(f"{group}/margin", t, np.zeros(n), np.full(n, np.inf), cones))
    return out

"""A multiplier warm start: the rows' multipliers not given, by least squares on the Lagrangian.

Given some row multipliers (Problem 3's SUF cone rows from the per-knot SOCPs,
:func:`roloma.planning.warm_duals.cone_multipliers`; NaN where unknown), the others are chosen
to make the Lagrangian stationary at the start point ``x0``, in CasADi's convention
(``grad f + J^T lam_g + lam_x = 0``; a multiplier is <= 0 at an active lower bound, >= 0 at
an active upper bound)::

    min || grad f + J_K^T lam_K + J_U^T lam_U + lam_x ||^2 + d || (lam_U, lam_x) ||^2

with ``lam_U`` the unknown multipliers of the equality rows and of the inequality rows active at
``x0`` (slack below :data:`ACTIVE_TOL`), ``lam_x`` those of the fixed variables and of the
bounds active at ``x0``, each with its sign; every other multiplier is 0 (complementarity).
IPOPT then starts from them (``warm_start_init_point``, :func:`roloma.solve.ipopt.solve_ipopt`).
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np
import scipy.sparse as sps
from numpy.typing import NDArray
from scipy.sparse.linalg import splu

from ..errors import ProblemError
from ..nlp.problem import Problem

#: A row or bound whose slack at the start is below this [row units] is active: its multiplier
#: is a least-squares unknown (the rows are O(1) by their scales, the variables by theirs).
ACTIVE_TOL = 1e-6
#: Damping of the least squares (``+ d |y|^2``, the augmented system's ``-d I`` block): keeps it
#: regular where rows are dependent and the multipliers moderate. Measured on the 25 Hz wheel
#: with smoothness 0.01: 1e-10 gives row multipliers up to 750 (integration, contact and hand
#: rows) and IPOPT then failed (wall-time limit; the 10 Hz wheel without the acceleration cost
#: at 13 s per iteration); 1e-6 gives at most 69 and converged in 49 iterations; 1e-4 (at most
#: 3.9, but the SUF rows' stationarity lost: 0.017 in rho) failed.
LSQ_REGULARIZATION = 1e-6
#: Rounds of the sign rule: a multiplier of the wrong sign is set to 0 and the rest re-solved.
SIGN_ROUNDS = 5


@dataclass(frozen=True)
class Multipliers:
    """Start multipliers (CasADi's sign) and the stationarity they leave.

    Attributes:
        lam_g: (ng,) row multipliers.
        lam_x: (nx,) bound multipliers.
        residual: (nx,) ``grad f + J^T lam_g + lam_x`` at the start, fixed variables left out
            (their multipliers absorb it).
        unknowns: How many multipliers the least squares chose.
    """

    lam_g: NDArray[np.float64]
    lam_x: NDArray[np.float64]
    residual: NDArray[np.float64]
    unknowns: int


def stationarity(grad: NDArray[np.float64], jac: sps.spmatrix, lam_g: NDArray[np.float64],
                 lam_x: NDArray[np.float64]) -> NDArray[np.float64]:
    """``grad f + J^T lam_g + lam_x`` (CasADi's Lagrangian gradient in ``x``)."""
    return np.asarray(grad, dtype=float) + jac.T @ lam_g + lam_x


def _central(s_lo: NDArray[np.float64], s_up: NDArray[np.float64], mu: float) -> NDArray[np.float64]:
    """``-mu / s_lo`` or ``mu / s_up``, the nearer side's (CasADi's sign); 0 without bounds."""
    lower = s_lo <= s_up
    s = np.where(lower, s_lo, s_up)
    with np.errstate(divide="ignore"):
        value = np.where(np.isfinite(s), mu / np.maximum(s, ACTIVE_TOL), 0.0)
    return np.where(lower, -value, value)


def _least_squares(A: sps.csc_matrix, b: NDArray[np.float64], d: float) -> NDArray[np.float64]:
    """``argmin_y |A y - b|^2 + d |y|^2`` by the augmented system
    ``[[I, A], [A^T, -d I]] [r; y] = [b; 0]`` (sparse LU)."""
    n, m = A.shape
    if m == 0:
        return np.zeros(0)
    K = sps.bmat([[sps.identity(n), A], [A.T, -d * sps.identity(m)]], format="csc")
    return splu(K).solve(np.concatenate([b, np.zeros(m)]))[n:]


def complete_multipliers(grad: NDArray[np.float64], jac: sps.spmatrix, g: NDArray[np.float64],
                         lbg: NDArray[np.float64], ubg: NDArray[np.float64], x: NDArray[np.float64],
                         lbx: NDArray[np.float64], ubx: NDArray[np.float64], known: NDArray[np.float64],
                         active_tol: float = ACTIVE_TOL, barrier_mu: float = 0.0,
                         damping: float = LSQ_REGULARIZATION) -> Multipliers:
    """The multipliers at ``x`` (module docstring): ``known`` (ng,) gives some rows' (NaN:
    unknown), ``grad`` (nx,) is the objective's gradient, ``jac`` (ng, nx) the rows' Jacobian,
    ``g`` the rows' values at ``x``. ``barrier_mu`` > 0 gives the inactive inequalities and
    bounds the multiplier ``mu / slack`` of their nearer side (the central path of that
    barrier parameter) instead of 0; ``damping``: :data:`LSQ_REGULARIZATION`."""
    jac = sps.csc_matrix(jac)
    ng, nx = jac.shape
    lam_g = np.where(np.isnan(known), 0.0, known)
    lam_x = np.zeros(nx)
    eq = lbg == ubg
    lo_act, up_act = (g - lbg < active_tol) & ~eq, (ubg - g < active_tol) & ~eq
    free_rows = np.flatnonzero(np.isnan(known) & (eq | lo_act | up_act))
    fixed = lbx == ubx
    xlo, xup = (x - lbx < active_tol) & ~fixed, (ubx - x < active_tol) & ~fixed
    free_x = np.flatnonzero(fixed | xlo | xup)
    lo = np.concatenate([np.where(up_act[free_rows] & ~lo_act[free_rows], 0.0, -np.inf),
                         np.where(xup[free_x] & ~xlo[free_x], 0.0, -np.inf)])
    hi = np.concatenate([np.where(lo_act[free_rows] & ~up_act[free_rows], 0.0, np.inf),
                         np.where(xlo[free_x] & ~xup[free_x], 0.0, np.inf)])
    A = sps.hstack([jac[free_rows, :].T, sps.csc_matrix((np.ones(free_x.size), (free_x, np.arange(free_x.size))),
                                                          shape=(nx, free_x.size))]).tocsc()
    rhs = -stationarity(grad, jac, lam_g, lam_x)
    sol = np.zeros(A.shape[1])
    keep = np.ones(A.shape[1], bool)
    for _ in range(SIGN_ROUNDS):
        sol[:] = 0.0
        sol[keep] = _least_squares(A[:, np.flatnonzero(keep)], rhs, damping)
        wrong = keep & ((sol < lo) | (sol > hi))
        if not wrong.any():
            break
        keep &= ~wrong
    sol = np.clip(np.where(keep, sol, 0.0), lo, hi)
    lam_g[free_rows] = sol[:free_rows.size]
    lam_x[free_x] = sol[free_rows.size:]
    if barrier_mu > 0:
        rows = np.flatnonzero(np.isnan(known) & ~(eq | lo_act | up_act))
        lam_g[rows] = _central(g[rows] - lbg[rows], ubg[rows] - g[rows], barrier_mu)
        inner = ~(fixed | xlo | xup)
        lam_x[inner] = _central(x[inner] - lbx[inner], ubx[inner] - x[inner], barrier_mu)
    residual = stationarity(grad, jac, lam_g, lam_x)
    residual[fixed] = 0.0
    return Multipliers(lam_g=lam_g, lam_x=lam_x, residual=residual, unknowns=int(A.shape[1]))


def problem_multipliers(problem: Problem, grad_f: ca.Function, jac_g: ca.Function,
                        barrier_mu: float = 0.0, damping: float = LSQ_REGULARIZATION) -> Multipliers:
    """:func:`complete_multipliers` for ``problem`` at its start ``x0``, its rows' known
    multipliers ``problem.lam_g0`` (NaN: unknown), with its assembled ``grad_f`` and ``jac_g``."""
    if problem.lam_g0 is None:
        raise ProblemError(f"{problem.name} has no multiplier guesses (lam_g0)")
    _, grad = grad_f(problem.x0, [])
    g, jac = jac_g(problem.x0, [])
    return complete_multipliers(np.asarray(grad).ravel(), jac.sparse(), np.asarray(g).ravel(), problem.lbg(),
                                problem.ubg(), problem.x0, problem.lbx, problem.ubx, problem.lam_g0,
                                barrier_mu=barrier_mu, damping=damping)

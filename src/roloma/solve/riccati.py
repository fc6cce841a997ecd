"""A Riccati recursion for the equality-constrained linear-quadratic problem of one Newton step
of a stage-wise NLP (the KKT system of :mod:`roloma.solve.interior`), with stage equality rows.

The problem, for stages k = 0..N with ``z_k = (dx_k, du_k)`` (``du_N`` empty)::

    min  sum_k 1/2 z_k' H_k z_k + h_k' z_k
    s.t. dx_{k+1} = A_k dx_k + B_k du_k + b_k          (k < N; multipliers pi_{k+1})
         C_k z_k + e_k = 0                                (multipliers nu_k)

The backward pass substitutes the dynamics into the stage, splits the stacked equality rows
(the stage's own rows and the rows pushed from the next stage) with an SVD of their control
part into rows that fix a part of ``du_k`` (range space) and rows on ``dx_k`` alone, which are
pushed to the previous stage (as in fatrop, arXiv 2303.16746); the remaining controls
``w_k`` (null space) are eliminated by a Cholesky factorization of their reduced Hessian. Every
such Hessian is positive definite, and the first stage's reduced Hessian too, exactly when the
KKT matrix has the inertia of a minimum (n positive, m negative eigenvalues): a failed
Cholesky factorization is the inertia test (:class:`InertiaError`).

Interface: :func:`constraint_structure` ``(stages) -> Structure`` (the row splits and the
null-space bases: independent of the Hessians, so computed once per Newton step);
:func:`factorize` ``(stages, delta, structure) -> Factorization`` (the matrices only);
:meth:`Factorization.solve` ``(h, e, b) -> (dz, nu, pi)`` for any right-hand side (so one
factorization serves several right-hand sides, e.g. a predictor and a corrector).
Sign conventions: the Lagrangian is ``sum cost + nu_k' (C_k z_k + e_k) + pi_{k+1}' (A dx + B du
+ b - dx_{k+1})``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy.linalg import lapack, solve_triangular

Array = NDArray[np.float64]

#: Relative size of a singular value below which a direction counts as not controllable [-].
RANK_RTOL = 1e-10


class InertiaError(ArithmeticError):
    """A reduced Hessian is not positive definite (the KKT matrix has the wrong inertia)."""


@dataclass
class StageData:
    """One stage of the step's linear-quadratic problem (``A``, ``B`` empty at k = N)."""

    H: Array  # (nz, nz), nz = nx + nu
    C: Array  # (m, nz) equality rows
    A: Array  # (nx_next, nx)
    B: Array  # (nx_next, nu)
    nx: int


def _chol(M: Array) -> Array:
    L, info = lapack.dpotrf(M, lower=1, clean=1, overwrite_a=0)
    if info != 0:
        raise InertiaError(f"reduced Hessian not positive definite (pivot {info})")
    return L


def _cho_solve(L: Array, R: Array) -> Array:
    X, info = lapack.dpotrs(L, R, lower=1)
    if info != 0:  # pragma: no cover - only for malformed input
        raise ArithmeticError(f"dpotrs failed ({info})")
    return X


@dataclass
class _Split:
    """Rows ``c = X dx + D du + e = 0`` split by a pivoted QR of ``D'``: ``D' Pi = Q R``.

    With ``r = rank D`` the first ``r`` permuted rows (``c1``) fix ``du``'s range part
    ``du = -Q1 R11^-T c1``; the others give the rows ``c2 - M c1`` (``M = R12' R11^-T``) that
    hold for ``dx`` alone (pushed to the previous stage); ``Q2`` spans ``D``'s null space."""

    perm: NDArray[np.int64]
    r: int
    Q1: Array
    Q2: Array
    R11: Array
    M: Array

    def range_solve(self, c: Array) -> Array:
        """``-Q1 R11^-T c1`` for rows (or columns of a matrix) ``c``."""
        c1 = c[self.perm[:self.r]]
        return -(self.Q1 @ solve_triangular(self.R11, c1, trans="T", check_finite=False))

    def pending(self, c: Array) -> Array:
        """``c2 - M c1``."""
        return c[self.perm[self.r:]] - self.M @ c[self.perm[:self.r]]

    def multipliers(self, stat: Array, gamma: Array) -> Array:
        """The rows' multipliers ``mu`` with ``D' mu = -stat`` and the pending rows' ``gamma``."""
        alpha = -solve_triangular(self.R11, self.Q1.T @ stat, check_finite=False)
        mu = np.empty(self.perm.size)
        mu[self.perm[:self.r]] = alpha - self.M.T @ gamma
        mu[self.perm[self.r:]] = gamma
        return mu


def _split(D: Array) -> _Split:
    m, n = D.shape
    if m == 0:
        return _Split(np.zeros(0, dtype=np.int64), 0, np.zeros((n, 0)), np.eye(n), np.zeros((0, 0)),
                      np.zeros((0, 0)))
    qr, jpvt, tau, _, info = lapack.dgeqp3(np.asfortranarray(D.T))
    if info != 0:  # pragma: no cover
        raise ArithmeticError(f"dgeqp3 failed ({info})")
    kmin = min(m, n)
    diag = np.abs(np.diag(qr[:kmin, :kmin]))
    tol = RANK_RTOL * max(1.0, float(diag[0]) if kmin else 0.0)
    r = int(np.sum(diag > tol))
    R = np.triu(qr[:kmin])
    if n > m:  # D' is tall: complete Q with dorgqr on the padded reflectors
        work = np.zeros((n, n))
        work[:, :kmin] = qr[:, :kmin]
        Q, _, info = lapack.dorgqr(work, np.concatenate([tau, np.zeros(n - kmin)]))
    else:
        Q, _, info = lapack.dorgqr(qr[:, :n], tau[:n])
    perm = jpvt.astype(np.int64) - 1
    R11, R12 = R[:r, :r], R[:r, r:]
    M = solve_triangular(R11, R12, check_finite=False).T if r else np.zeros((m - r, 0))
    return _Split(perm, r, Q[:, :r], Q[:, r:], R11, M)


@dataclass
class _StageStructure:
    split: _Split
    K0: Array  # du = K0 dx + k0 + Z w
    Z: Array
    G: Array  # pending rows on dx_k: G dx_k + g_k = 0
    At: Array  # A + B K0
    Bt: Array  # B Z


@dataclass
class Structure:
    """The stages' row splits (:func:`constraint_structure`)."""

    stages: list[_StageStructure]
    G_N: Array
    split0: _Split


def constraint_structure(stages: list[StageData]) -> Structure:
    """Split every stage's stacked rows (its own, then those pushed from the next stage)."""
    N = len(stages) - 1
    G = stages[N].C
    out: list[_StageStructure] = [None] * N  # type: ignore[list-item]
    for k in range(N - 1, -1, -1):
        st = stages[k]
        nx = st.nx
        Cx = np.vstack([st.C[:, :nx], G @ st.A])
        Du = np.vstack([st.C[:, nx:], G @ st.B])
        sp = _split(Du)
        K0 = sp.range_solve(Cx)
        Z = sp.Q2
        G_k = sp.pending(Cx)
        out[k] = _StageStructure(sp, K0, Z, G_k, st.A + st.B @ K0, st.B @ Z)
        G = G_k
    return Structure(out, stages[N].C, _split(G))


@dataclass
class _StageFactor:
    Ht_xx: Array
    Ht_wx: Array
    L: Array | None
    Kw: Array
    P: Array  # cost-to-go Hessian at this stage (without the pending rows)


@dataclass
class Factorization:
    """The backward pass's matrices (:func:`factorize`); :meth:`solve` runs a right-hand side."""

    stages: list[StageData]
    structure: Structure
    factors: list[_StageFactor]
    H_N: Array
    P0: Array
    L0: Array | None
    delta: float

    def solve(self, h: list[Array], e: list[Array], b: list[Array]) -> tuple[list[Array], list[Array], list[Array]]:
        """The step ``dz_k``, the multipliers ``nu_k`` of the stage rows and ``pi_k`` of the
        dynamics row of ``dx_{k+1}``, for gradients ``h``, row residuals ``e`` and dynamics
        offsets ``b``."""
        N = len(self.factors)
        S, F, d = self.structure.stages, self.factors, self.delta
        p, g = h[N], e[N]
        saved = [None] * N
        for k in range(N - 1, -1, -1):
            st, ss, fk = self.stages[k], S[k], F[k]
            nx = st.nx
            P_next = F[k + 1].P if k + 1 < N else self.H_N
            G_next = S[k + 1].G if k + 1 < N else self.structure.G_N
            e_st = np.concatenate([e[k], G_next @ b[k] + g])
            k0 = ss.split.range_solve(e_st)
            Hux_k0 = st.H[nx:, nx:] @ k0 + d * k0
            hx = h[k][:nx] + st.H[:nx, nx:] @ k0
            hu = h[k][nx:] + Hux_k0
            bt = b[k] + st.B @ k0
            pb = P_next @ bt + p
            qx = hx + ss.K0.T @ hu + ss.At.T @ pb
            qw = ss.Z.T @ hu + ss.Bt.T @ pb
            kw = -_cho_solve(fk.L, qw) if fk.L is not None else np.zeros(0)
            p = qx + fk.Ht_wx.T @ kw if fk.L is not None else qx
            g = ss.split.pending(e_st)
            saved[k] = (k0, kw, p, pb)
        sp0 = self.structure.split0
        dx = sp0.range_solve(g)
        if self.L0 is not None:
            dx = dx - sp0.Q2 @ _cho_solve(self.L0, sp0.Q2.T @ (self.P0 @ dx + p))
        gamma = sp0.multipliers(self.P0 @ dx + p, np.zeros(sp0.perm.size - sp0.r))
        dz, nu = [], []
        for k in range(N):
            st, ss, fk = self.stages[k], S[k], F[k]
            nx = st.nx
            k0, kw, _, _ = saved[k]
            du = ss.K0 @ dx + k0
            if fk.L is not None:
                du = du + ss.Z @ (fk.Kw @ dx + kw)
            dx1 = st.A @ dx + st.B @ du + b[k]
            P_next = F[k + 1].P if k + 1 < N else self.H_N
            p_next = saved[k + 1][2] if k + 1 < N else h[N]
            stat = st.H[nx:, :nx] @ dx + st.H[nx:, nx:] @ du + d * du + h[k][nx:] + st.B.T @ (P_next @ dx1 + p_next)
            mu = ss.split.multipliers(stat, gamma)
            m_own = st.C.shape[0]
            nu.append(mu[:m_own])
            gamma = mu[m_own:]
            dz.append(np.concatenate([dx, du]))
            dx = dx1
        dz.append(dx)
        nu.append(gamma)  # the terminal rows are pushed whole
        pi: list[Array] = [None] * N  # type: ignore[list-item]
        pi[N - 1] = self.H_N @ dz[N] + h[N] + self.stages[N].C.T @ nu[N]
        for k in range(N - 1, 0, -1):  # stationarity in dx_k
            st, nx = self.stages[k], self.stages[k].nx
            pi[k - 1] = (st.H[:nx] @ dz[k] + d * dz[k][:nx] + h[k][:nx] + st.A.T @ pi[k]
                         + st.C[:, :nx].T @ nu[k])
        return dz, nu, pi


def factorize(stages: list[StageData], delta: float = 0.0, structure: Structure | None = None) -> Factorization:
    """The backward pass for the KKT matrix with ``delta`` added to every Hessian's diagonal.

    Raises:
        InertiaError: A reduced Hessian is not positive definite.
    """
    S = structure or constraint_structure(stages)
    N = len(stages) - 1
    H_N = stages[N].H + delta * np.eye(stages[N].H.shape[0]) if delta else stages[N].H
    P = H_N
    out: list[_StageFactor] = [None] * N  # type: ignore[list-item]
    for k in range(N - 1, -1, -1):
        st, ss = stages[k], S.stages[k]
        nx = st.nx
        H = st.H
        Hxx, Hux, Huu = H[:nx, :nx], H[nx:, :nx], H[nx:, nx:]
        HuuK0 = Huu @ ss.K0
        if delta:
            HuuK0 = HuuK0 + delta * ss.K0
        Ht_xx = Hxx + Hux.T @ ss.K0 + ss.K0.T @ Hux + ss.K0.T @ HuuK0
        if delta:
            Ht_xx = Ht_xx + delta * np.eye(nx)
        Ht_wx = ss.Z.T @ (Hux + HuuK0)
        PA = P @ ss.At
        Qxx = Ht_xx + ss.At.T @ PA
        L, Kw = None, np.zeros((0, nx))
        if ss.Z.shape[1]:
            PB = P @ ss.Bt
            Qwx = Ht_wx + ss.Bt.T @ PA
            Qww = ss.Z.T @ Huu @ ss.Z + ss.Bt.T @ PB
            if delta:
                Qww = Qww + delta * np.eye(Qww.shape[0])
            L = _chol(Qww)
            Kw = -_cho_solve(L, Qwx)
            Qxx = Qxx + Qwx.T @ Kw
            Ht_wx = Qwx
        P = 0.5 * (Qxx + Qxx.T)
        out[k] = _StageFactor(Ht_xx, Ht_wx, L, Kw, P)
    Q2 = S.split0.Q2
    L0 = _chol(Q2.T @ P @ Q2) if Q2.shape[1] else None
    return Factorization(stages, S, out, H_N, P, L0, delta)

"""The Riccati recursion of :mod:`roloma.solve.riccati`, batched over stages where the rows allow.

The common case of a whole-body transcription: every stage's own rows are either *control
rows* (they have a control part: inverse dynamics, fixed controls) or *state rows* (no control
part: contact positions, hand targets, fixed states), and the state rows of stage k+1, pushed
through the dynamics, together with the control rows of stage k have full row rank in
``du_k``. Then nothing is pushed further than one stage and every per-stage matrix except the
cost-to-go recursion itself is computed for all stages at once (stacked ``numpy`` calls over
groups of stages of equal shape); the sequential part is six small products and one Cholesky
factorization per stage. :meth:`FastRiccati.prepare` returns None when the rows do not have
this structure, and the caller uses the general recursion.

Same problem, conventions and results as :mod:`roloma.solve.riccati` (the tests compare both
with a dense KKT solve).
"""

from __future__ import annotations

from collections import defaultdict

import numpy as np
from numpy.typing import NDArray
from scipy.linalg import lapack

from .riccati import RANK_RTOL, InertiaError, StageData, _chol, _cho_solve, _split

Array = NDArray[np.float64]


def _bmap(fn, *lists: list[Array]) -> list:  # noqa: ANN001
    """``fn`` applied to stacks of equal-shape groups of the first list (the others follow its
    grouping; they must have equal shapes within each group too)."""
    n = len(lists[0])
    out: list = [None] * n
    groups: dict[tuple, list[int]] = defaultdict(list)
    for i in range(n):
        groups[tuple(L[i].shape for L in lists)].append(i)
    for ix in groups.values():
        res = fn(*[np.stack([L[i] for i in ix]) for L in lists])
        if isinstance(res, tuple):
            for j, i in enumerate(ix):
                out[i] = tuple(r[j] for r in res)
        else:
            for j, i in enumerate(ix):
                out[i] = res[j]
    return out


def _t(X: Array) -> Array:
    return np.swapaxes(X, -1, -2)


class FastRiccati:
    """Batched structure, factorization and solves for one Newton step (see the module doc)."""

    def __init__(self, stages: list[StageData]) -> None:
        self.stages = stages
        self.N = len(stages) - 1

    def prepare(self) -> "FastRiccati | None":
        """The rows' splits and null-space bases; None if the rows are not of the common kind."""
        st, N = self.stages, self.N
        nx = st[0].nx
        self.ctrl, self.state = [], []
        for k in range(N):
            C = st[k].C
            is_state = ~np.any(C[:, nx:] != 0.0, axis=1)
            self.ctrl.append(np.flatnonzero(~is_state))
            self.state.append(np.flatnonzero(is_state))
        self.state.append(np.arange(st[N].C.shape[0]))
        Cs = [st[k].C[self.state[k], :nx] for k in range(N + 1)]
        self.Cs = Cs
        Du = [np.vstack([st[k].C[self.ctrl[k], nx:], Cs[k + 1] @ st[k].B]) for k in range(N)]
        Cx = [np.vstack([st[k].C[self.ctrl[k], :nx], Cs[k + 1] @ st[k].A]) for k in range(N)]
        if any(D.shape[0] > D.shape[1] for D in Du):
            return None
        qr = _bmap(lambda D: np.linalg.qr(_t(D), mode="complete"), Du)
        self.Q1, self.Z, self.Lt = [], [], []
        for k in range(N):
            Q, R = qr[k]
            r = Du[k].shape[0]
            d = np.abs(np.diag(R[:r, :r])) if r else np.zeros(0)
            if r and d.min() <= RANK_RTOL * max(1.0, d.max()):
                return None
            self.Q1.append(Q[:, :r])
            self.Z.append(Q[:, r:])
            self.Lt.append(R[:r, :r])  # Du = Lt' Q1'
        # K0 = -Q1 Lt^-T Cx
        self.K0 = _bmap(lambda Q1, Lt, X: -Q1 @ np.linalg.solve(_t(Lt), X), self.Q1, self.Lt, Cx)
        self.At = [st[k].A + st[k].B @ self.K0[k] for k in range(N)]
        self.Bt = _bmap(lambda B, Z: B @ Z, [s.B for s in st[:N]], self.Z)
        self.split0 = _split(Cs[0])
        # delta-free reduced Hessians and their delta parts
        nx_ = nx
        H = [s.H for s in st[:N]]

        def reduce(Hs: Array, K0: Array, Z: Array) -> tuple[Array, ...]:
            Hxx, Hux, Huu = Hs[:, :nx_, :nx_], Hs[:, nx_:, :nx_], Hs[:, nx_:, nx_:]
            HuuK0 = Huu @ K0
            Ht_xx = Hxx + _t(Hux) @ K0 + _t(K0) @ Hux + _t(K0) @ HuuK0
            return Ht_xx, _t(Z) @ (Hux + HuuK0), _t(Z) @ Huu @ Z, np.eye(nx_) + _t(K0) @ K0, _t(Z) @ K0

        self.red = _bmap(reduce, H, self.K0, self.Z)
        return self

    def factorize(self, delta: float) -> "FastRiccati":
        """The cost-to-go recursion with ``delta`` added to every Hessian's diagonal.

        Raises:
            InertiaError: A reduced Hessian is not positive definite.
        """
        N, st = self.N, self.stages
        self.delta = delta
        H_N = st[N].H + delta * np.eye(st[N].H.shape[0]) if delta else st[N].H
        self.H_N = H_N
        P = H_N
        self.P = [None] * (N + 1)
        self.P[N] = H_N
        self.L = [None] * N
        self.Kw = [None] * N
        self.Qwx = [None] * N
        for k in range(N - 1, -1, -1):
            Ht_xx, Ht_wx, Ht_ww, TxTx, TwTx = self.red[k]
            At, Bt = self.At[k], self.Bt[k]
            PA = P @ At
            Qxx = Ht_xx + At.T @ PA
            if delta:
                Qxx = Qxx + delta * TxTx
            if Bt.shape[1]:
                Qwx = Ht_wx + Bt.T @ PA
                Qww = Ht_ww + Bt.T @ (P @ Bt)
                if delta:
                    Qwx = Qwx + delta * TwTx
                    Qww = Qww + delta * np.eye(Qww.shape[0])
                L = _chol(Qww)
                Kw = -_cho_solve(L, Qwx)
                Qxx = Qxx + Qwx.T @ Kw
                self.L[k], self.Kw[k], self.Qwx[k] = L, Kw, Qwx
            P = 0.5 * (Qxx + Qxx.T)
            self.P[k] = P
        Q2 = self.split0.Q2
        self.L0 = _chol(Q2.T @ P @ Q2) if Q2.shape[1] else None
        return self

    def solve(self, h: list[Array], e: list[Array], b: list[Array]) -> tuple[list[Array], list[Array], list[Array]]:
        """Step, row multipliers and dynamics multipliers, as :meth:`riccati.Factorization.solve`."""
        N, st, d = self.N, self.stages, self.delta
        nx = st[0].nx
        e_st = [np.concatenate([e[k][self.ctrl[k]], self.Cs[k + 1] @ b[k] + e[k + 1][self.state[k + 1]]])
                for k in range(N)]
        k0 = [-self.Q1[k] @ lapack.dtrtrs(self.Lt[k], e_st[k], lower=0, trans=1)[0] if e_st[k].size
              else np.zeros(self.Q1[k].shape[0]) for k in range(N)]
        bt, hx_t, hw_t = [], [], []
        for k in range(N):
            H = st[k].H
            hu = h[k][nx:] + H[nx:, nx:] @ k0[k] + d * k0[k]
            hx_t.append(h[k][:nx] + H[:nx, nx:] @ k0[k] + self.K0[k].T @ hu)
            hw_t.append(self.Z[k].T @ hu)
            bt.append(b[k] + st[k].B @ k0[k])
        p = h[N]
        ps = [None] * (N + 1)
        ps[N] = p
        kw = [None] * N
        for k in range(N - 1, -1, -1):
            pb = self.P[k + 1] @ bt[k] + p
            qx = hx_t[k] + self.At[k].T @ pb
            if self.L[k] is not None:
                qw = hw_t[k] + self.Bt[k].T @ pb
                kw[k] = -_cho_solve(self.L[k], qw)
                p = qx + self.Qwx[k].T @ kw[k]
            else:
                p = qx
            ps[k] = p
        sp0 = self.split0
        g0 = e[0][self.state[0]]
        dx = sp0.range_solve(g0)
        if self.L0 is not None:
            dx = dx - sp0.Q2 @ _cho_solve(self.L0, sp0.Q2.T @ (self.P[0] @ dx + ps[0]))
        gamma0 = sp0.multipliers(self.P[0] @ dx + ps[0], np.zeros(sp0.perm.size - sp0.r))
        dxs, dus = [dx], []
        for k in range(N):
            du = self.K0[k] @ dx + k0[k]
            if self.L[k] is not None:
                du = du + self.Z[k] @ (self.Kw[k] @ dx + kw[k])
            dus.append(du)
            dx = st[k].A @ dx + st[k].B @ du + b[k]
            dxs.append(dx)
        nu: list[Array] = [np.zeros(s.C.shape[0]) for s in st]
        nu[0][self.state[0]] = gamma0
        pi: list[Array] = [None] * N  # type: ignore[list-item]
        for k in range(N):
            H = st[k].H
            grad_next = self.P[k + 1] @ dxs[k + 1] + ps[k + 1]
            stat = H[nx:, :nx] @ dxs[k] + H[nx:, nx:] @ dus[k] + d * dus[k] + h[k][nx:] + st[k].B.T @ grad_next
            m_c = self.ctrl[k].size
            alpha = -lapack.dtrtrs(self.Lt[k], self.Q1[k].T @ stat, lower=0)[0] if self.Lt[k].size else np.zeros(0)
            nu[k][self.ctrl[k]] = alpha[:m_c]
            gam = alpha[m_c:]
            nu[k + 1][self.state[k + 1]] = gam
            pi[k] = grad_next + self.Cs[k + 1].T @ gam
        dz = [np.concatenate([dxs[k], dus[k]]) for k in range(N)] + [dxs[N]]
        return dz, nu, pi

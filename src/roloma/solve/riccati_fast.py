"""The Riccati recursion of :mod:`roloma.solve.riccati`, batched over stages where the rows allow.

The common case of a whole-body transcription: every stage's own rows are either *control
rows* (they have a control part: inverse dynamics, fixed controls, the SUF's equalities) or
*state rows* (no control part: contact positions, hand targets, fixed states), and the state
rows of stage k+1, pushed through the dynamics, together with the control rows of stage k have
full row rank in ``du_k``. Then nothing is pushed further than one stage and every per-stage
matrix except the cost-to-go recursion itself is computed for all stages at once: the stages
are grouped once per Newton step by the shape of their rows, each group's blocks are stacked
once, and the per-stage matrices are views into the group's stacked results. The sequential
part is six small products and one Cholesky factorization per stage.
:meth:`FastRiccati.prepare` returns None when the rows do not have this structure, and the
caller uses the general recursion.

**Structured elimination.** A control row with a *pivot*, a control that has a coefficient in
that row only (and none in the dynamics), fixes that control directly: the joint rows of the
inverse dynamics ``tau_j - ID_j(q, v, a, lambda) = 0`` fix the torques. With the stage's rows
``Du du + Cx dx + e = 0`` ordered as pivot rows ``R1`` and the rest ``R2``, and the controls as
pivots ``P`` and the rest ``W``::

    Du = [[D, C1W],    D diagonal (the pivots' coefficients)
          [0, C2W]]

so only ``C2W`` needs a QR factorization (``C2W' = Q R``); the right inverse ``X`` (``Du X = I``)
and the null-space basis ``Z`` (``Du Z = 0``) of ``Du`` follow from ``D`` by substitution:
``X = [[D^-1, -D^-1 C1W X2], [0, X2]]``, ``Z = [-D^-1 C1W Z2; Z2]`` with ``X2 = Q1 R^-T`` and
``Z2 = Q2``. ``Z`` is not orthonormal (``Z'Z = I + (D^-1 C1W Z2)'(D^-1 C1W Z2)``), which enters
the inertia correction's shift. Problem 3 of the wheel: the QR shrinks from 59 x 91 to 41 x 73
per stage.

Same problem, conventions and results as :mod:`roloma.solve.riccati` (the tests compare both
with a dense KKT solve).
"""

from __future__ import annotations

from collections import defaultdict
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from .riccati import RANK_RTOL, StageData, _chol, _cho_solve, _split

Array = NDArray[np.float64]
Index = NDArray[np.int64]

#: A pivot's coefficient must be at least this fraction of its row's largest control
#: coefficient (threshold pivoting: the substitution ``du_p = -(C1W du_w + ...) / d`` then
#: amplifies no row by more than 1 / PIVOT_RTOL) [-].
PIVOT_RTOL = 0.1


def _t(X: Array) -> Array:
    return np.swapaxes(X, -1, -2)


def _pivots(D: Array, B: Array) -> list[tuple[Index, Index]]:
    """For stacked stages' control rows ``D`` (g, m, nu) and dynamics ``B`` (g, nx, nu): per
    stage, the rows with a pivot column and those columns (a column with one nonzero in ``D``,
    none in ``B``, of at least :data:`PIVOT_RTOL` of its row's largest entry; one pivot per
    row, sorted by row)."""
    nz = D != 0.0
    single = (nz.sum(axis=1) == 1) & ~np.any(B != 0.0, axis=1)  # (g, nu)
    rows = np.argmax(nz, axis=1)  # (g, nu): the column's row where single
    rowmax = np.abs(D).max(axis=2) if D.shape[1] else np.zeros((D.shape[0], 0))
    val = np.abs(np.take_along_axis(D, rows[:, None, :], axis=1)[:, 0, :]) if D.shape[1] else rowmax
    out = []
    for j in range(D.shape[0]):
        cols = np.flatnonzero(single[j])
        r = rows[j, cols]
        keep = val[j, cols] >= PIVOT_RTOL * rowmax[j, r]
        r, first = np.unique(r[keep], return_index=True)
        out.append((r.astype(np.int64), cols[keep][first].astype(np.int64)))
    return out


class _Reduced(NamedTuple):
    """A stage's (or, stacked, a group's) matrices after the rows are eliminated, with ``du =
    K0 dx + Z dw + k0``: the reduced Hessian blocks, the parts of the shift ``delta |(dx, du)|^2``
    (``TxTx = I + K0'K0``, ``TwTx = Z'K0``, ``ZtZ = Z'Z``) and the closed-loop dynamics
    ``dx+ = At dx + Bt dw + ...``."""

    Ht_xx: Array
    Ht_wx: Array
    Ht_ww: Array
    TxTx: Array
    TwTx: Array
    ZtZ: Array
    At: Array
    Bt: Array


@dataclass
class _Group:
    """Stages whose rows have the same shape and pivots, with their stacked matrices."""

    ks: Index  # the stages
    H: Array  # (g, nz, nz) stage Hessians
    B: Array  # (g, nx, nu)
    X: Array  # (g, nu, r) right inverse of Du
    K0: Array  # (g, nu, nx) du = K0 dx + Z dw + k0
    Z: Array  # (g, nu, nw) null-space basis of Du


class FastRiccati:
    """Batched structure, factorization and solves for one Newton step (see the module doc)."""

    def __init__(self, stages: list[StageData], H: Array | None = None, A: Array | None = None,
                 B: Array | None = None) -> None:
        """``stages``; optionally the same stages' ``H`` (N+1, nz, nz), ``A`` (N, nx, nx) and ``B``
        (N, nx, nu) already stacked (views of a contiguous run of stages are then taken instead
        of copies)."""
        self.stages = stages
        self.N = len(stages) - 1
        self._stacked = {"H": H, "A": A, "B": B}

    def _stack(self, name: str, ks: Index) -> Array:
        """The stages ``ks``' matrices ``name`` stacked: a view if given stacked and ``ks`` is a
        contiguous run."""
        full = self._stacked[name]
        if full is None:
            return np.stack([getattr(self.stages[k], name) for k in ks])
        if ks[-1] - ks[0] == ks.size - 1:
            return full[ks[0]:ks[-1] + 1]
        return full[ks]

    def prepare(self) -> "FastRiccati | None":
        """The rows' splits and null-space bases; None if the rows are not of the common kind."""
        st, N = self.stages, self.N
        nx = st[0].nx
        self.ctrl, self.state = [], []
        for k in range(N):
            is_state = ~np.any(st[k].C[:, nx:] != 0.0, axis=1)
            self.ctrl.append(np.flatnonzero(~is_state))
            self.state.append(np.flatnonzero(is_state))
        self.state.append(np.arange(st[N].C.shape[0]))
        Cs = [st[k].C[self.state[k], :nx] for k in range(N + 1)]
        self.Cs = Cs
        Du = [np.vstack([st[k].C[self.ctrl[k], nx:], Cs[k + 1] @ st[k].B]) for k in range(N)]
        if any(D.shape[0] > D.shape[1] for D in Du):
            return None
        Cx = [np.vstack([st[k].C[self.ctrl[k], :nx], Cs[k + 1] @ st[k].A]) for k in range(N)]
        by_shape: dict[tuple, list[int]] = defaultdict(list)
        for k in range(N):
            by_shape[(Du[k].shape, self.ctrl[k].size)].append(k)
        by_key: dict[tuple, tuple[list[int], list[Array], tuple[Index, Index]]] = {}
        for (_, m_c), ks in by_shape.items():
            DuS = np.stack([Du[k] for k in ks])
            for k, D, piv in zip(ks, DuS, _pivots(DuS[:, :m_c], self._stack("B", np.array(ks)))):
                key = (D.shape, piv[0].tobytes(), piv[1].tobytes())
                by_key.setdefault(key, ([], [], piv))
                by_key[key][0].append(k)
                by_key[key][1].append(D)
        self.groups: list[_Group] = []
        self.where = np.zeros((N, 2), dtype=np.int64)  # stage -> (group, position)
        red: list[_Reduced] = []
        for ks, Ds, piv in by_key.values():
            ks_a = np.array(ks, dtype=np.int64)
            out = self._group(ks_a, np.stack(Ds), np.stack([Cx[k] for k in ks]), piv)
            if out is None:
                return None
            grp, red_g = out
            self.where[ks_a] = np.column_stack([np.full(ks_a.size, len(self.groups)), np.arange(ks_a.size)])
            self.groups.append(grp)
            red.append(red_g)
        self.red = [_Reduced(*(R[j] for R in red[g])) for g, j in self.where]
        self.X = [self.groups[g].X[j] for g, j in self.where]
        self.K0 = [self.groups[g].K0[j] for g, j in self.where]
        self.Z = [self.groups[g].Z[j] for g, j in self.where]
        self.split0 = _split(Cs[0])
        return self

    def _group(self, ks: Index, Du: Array, Cx: Array, pivots: tuple[Index, Index]
               ) -> tuple[_Group, _Reduced] | None:
        """Right inverse, null-space basis, closed-loop dynamics and reduced Hessians of one
        group of stages (``Du``, ``Cx`` stacked); None if a stage's ``Du`` is rank-deficient."""
        st = self.stages
        nx = st[0].nx
        g, r, nu = Du.shape
        R1, P = pivots
        R2 = np.setdiff1d(np.arange(r), R1)
        W = np.setdiff1d(np.arange(nu), P)
        d = Du[:, R1, P]  # (g, m1)
        M = Du[:, R1[:, None], W[None, :]] / d[:, :, None]  # D^-1 C1W, (g, m1, nw)
        C2W = Du[:, R2[:, None], W[None, :]]
        r2 = R2.size
        if r2:
            Q, R = np.linalg.qr(_t(C2W), mode="complete")
            Lt = R[:, :r2, :]
            diag = np.abs(np.diagonal(Lt, axis1=1, axis2=2))
            if np.any(diag.min(axis=1) <= RANK_RTOL * np.maximum(1.0, diag.max(axis=1))):
                return None
            X2 = _t(np.linalg.solve(Lt, _t(Q[:, :, :r2])))  # Q1 Lt^-T
            Z2 = Q[:, :, r2:]
        else:
            X2 = np.zeros((g, W.size, 0))
            Z2 = np.broadcast_to(np.eye(W.size), (g, W.size, W.size))
        X = np.zeros((g, nu, r))
        X[:, P, R1] = 1.0 / d
        X[:, P[:, None], R2[None, :]] = -M @ X2
        X[:, W[:, None], R2[None, :]] = X2
        MZ2 = M @ Z2
        Z = np.empty((g, nu, Z2.shape[2]))
        Z[:, P] = -MZ2
        Z[:, W] = Z2
        ZtZ = np.eye(Z.shape[2]) + _t(MZ2) @ MZ2
        K0 = -X @ Cx
        H, A, B = self._stack("H", ks), self._stack("A", ks), self._stack("B", ks)
        Hxx, Hux, Huu = H[:, :nx, :nx], H[:, nx:, :nx], H[:, nx:, nx:]
        HuuK0 = Huu @ K0
        Ht_xx = Hxx + _t(Hux) @ K0 + _t(K0) @ Hux + _t(K0) @ HuuK0
        ZtH = _t(Z) @ Huu
        red = _Reduced(Ht_xx=Ht_xx, Ht_wx=_t(Z) @ Hux + ZtH @ K0, Ht_ww=ZtH @ Z, TxTx=np.eye(nx) + _t(K0) @ K0,
                       TwTx=_t(Z) @ K0, ZtZ=ZtZ, At=A + B @ K0, Bt=B @ Z)
        return _Group(ks, H, B, X, K0, Z), red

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
            r = self.red[k]
            At, Bt = r.At, r.Bt
            PA = P @ At
            Qxx = r.Ht_xx + At.T @ PA
            if delta:
                Qxx = Qxx + delta * r.TxTx
            if Bt.shape[1]:
                Qwx = r.Ht_wx + Bt.T @ PA
                Qww = r.Ht_ww + Bt.T @ (P @ Bt)
                if delta:
                    Qwx = Qwx + delta * r.TwTx
                    Qww = Qww + delta * r.ZtZ
                L = _chol(Qww)
                Kw = -_cho_solve(L, Qwx)
                Qxx = Qxx + Qwx.T @ Kw
                self.L[k], self.Kw[k], self.Qwx[k] = L, Kw, Qwx
            P = 0.5 * (Qxx + Qxx.T)
            self.P[k] = P
        Q2 = self.split0.Q2
        self.L0 = _chol(Q2.T @ P @ Q2) if Q2.shape[1] else None
        return self

    def _affine_parts(self, h: list[Array], e_st: list[Array], b: list[Array]
                      ) -> tuple[list[Array], list[Array], list[Array], list[Array]]:
        """Per stage: the particular control ``k0 = -X e``, and the right-hand sides of the
        reduced stage (``hx_t``, ``hw_t``, ``bt``), batched over each group."""
        N, nx, d = self.N, self.stages[0].nx, self.delta
        k0: list[Array] = [None] * N  # type: ignore[list-item]
        hx_t: list[Array] = [None] * N  # type: ignore[list-item]
        hw_t: list[Array] = [None] * N  # type: ignore[list-item]
        bt: list[Array] = [None] * N  # type: ignore[list-item]
        for grp in self.groups:
            ks = grp.ks
            E = np.stack([e_st[k] for k in ks])
            Hg = np.stack([h[k] for k in ks])
            K = -np.einsum("gur,gr->gu", grp.X, E)
            hu = Hg[:, nx:] + np.einsum("guv,gv->gu", grp.H[:, nx:, nx:], K) + d * K
            hx = Hg[:, :nx] + np.einsum("gux,gu->gx", grp.H[:, nx:, :nx], K) + np.einsum("gux,gu->gx", grp.K0, hu)
            hw = np.einsum("guw,gu->gw", grp.Z, hu)
            bb = np.stack([b[k] for k in ks]) + np.einsum("gxu,gu->gx", grp.B, K)
            for j, k in enumerate(ks):
                k0[k], hx_t[k], hw_t[k], bt[k] = K[j], hx[j], hw[j], bb[j]
        return k0, hx_t, hw_t, bt

    def solve(self, h: list[Array], e: list[Array], b: list[Array]) -> tuple[list[Array], list[Array], list[Array]]:
        """Step, row multipliers and dynamics multipliers, as :meth:`riccati.Factorization.solve`."""
        N, st, d = self.N, self.stages, self.delta
        nx = st[0].nx
        e_st = [np.concatenate([e[k][self.ctrl[k]], self.Cs[k + 1] @ b[k] + e[k + 1][self.state[k + 1]]])
                for k in range(N)]
        k0, hx_t, hw_t, bt = self._affine_parts(h, e_st, b)
        p = h[N]
        ps = [None] * (N + 1)
        ps[N] = p
        kw = [None] * N
        for k in range(N - 1, -1, -1):
            pb = self.P[k + 1] @ bt[k] + p
            qx = hx_t[k] + self.red[k].At.T @ pb
            if self.L[k] is not None:
                qw = hw_t[k] + self.red[k].Bt.T @ pb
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
            alpha = -self.X[k].T @ stat  # Du' alpha = -stat
            nu[k][self.ctrl[k]] = alpha[:m_c]
            gam = alpha[m_c:]
            nu[k + 1][self.state[k + 1]] = gam
            pi[k] = grad_next + self.Cs[k + 1].T @ gam
        dz = [np.concatenate([dxs[k], dus[k]]) for k in range(N)] + [dxs[N]]
        return dz, nu, pi

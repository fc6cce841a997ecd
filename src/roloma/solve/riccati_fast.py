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
from scipy.linalg import lapack

from .riccati import RANK_RTOL, StageData, _chol, _cho_solve, _split

Array = NDArray[np.float64]
Index = NDArray[np.int64]

#: Stages per batch: each group of stages is processed in contiguous chunks of about this many,
#: whose batched products then stay in a core's cache. The reduced Hessians of the wheel's 199
#: stages at 50 Hz: Problem 1 37 ms in one batch, 31 ms in chunks of 25 (50: 33, 16: 32, 8: 37);
#: Problem 3 83 and 73 ms; ``J_I' Sigma_s J_I`` of Problem 3 21 and 17.5 ms; the same numbers
#: bit for bit (docs/perf-notes.md, session 2026-12-17) [stages].
CHUNK_STAGES = 25


def stage_chunks(n: int) -> list[slice]:
    """``range(n)`` as contiguous slices of nearly equal length, about :data:`CHUNK_STAGES`
    each (one slice if ``n`` is smaller)."""
    parts = max(1, round(n / CHUNK_STAGES))
    bounds = [round(i * n / parts) for i in range(parts + 1)]
    return [slice(a, b) for a, b in zip(bounds[:-1], bounds[1:])]


#: A pivot's coefficient must be at least this fraction of its row's largest control
#: coefficient (threshold pivoting: the substitution ``du_p = -(C1W du_w + ...) / d`` then
#: amplifies no row by more than 1 / PIVOT_RTOL) [-].
PIVOT_RTOL = 0.1


def _t(X: Array) -> Array:
    return np.swapaxes(X, -1, -2)


def _mv(A: Array, x: Array) -> Array:
    """``A_g x_g`` for stacked ``A`` (g, m, n) and ``x`` (g, n) (one BLAS product per stage)."""
    return (A @ x[:, :, None])[:, :, 0]


def _mtv(A: Array, x: Array) -> Array:
    """``A_g' x_g`` for stacked ``A`` (g, m, n) and ``x`` (g, m)."""
    return (x[:, None, :] @ A)[:, 0, :]


def _pivots(D: Array, B: Array) -> list[tuple[Index, Index]]:
    """For stacked stages' control rows ``D`` (g, m, nu) and dynamics ``B`` (g, nx, nu): per
    stage, the rows with a pivot column and those columns (a column with one nonzero in ``D``,
    none in ``B``, of at least :data:`PIVOT_RTOL` of its row's largest entry; one pivot per
    row, sorted by row)."""
    nz = D != 0.0
    g, m, nu = D.shape
    single = (nz.sum(axis=1) == 1) & ~np.any(B != 0.0, axis=1)  # (g, nu)
    if m == 0:
        return [(np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64))] * g
    rows = np.argmax(nz, axis=1)  # (g, nu): the column's row where single
    rowmax = np.abs(D).max(axis=2)  # (g, m)
    val = np.abs(np.take_along_axis(D, rows[:, None, :], axis=1)[:, 0, :])
    keep = single & (val >= PIVOT_RTOL * np.take_along_axis(rowmax, rows, axis=1))  # (g, nu)
    # per stage and row, the first column kept on that row
    on_row = keep[:, None, :] & (rows[:, None, :] == np.arange(m)[None, :, None])  # (g, m, nu)
    has, first = on_row.any(axis=2), np.argmax(on_row, axis=2)
    out = []
    for j in range(g):
        r = np.flatnonzero(has[j])
        out.append((r, first[j, r].astype(np.int64)))
    return out


def _right_inverse(Lt: Array, Q1: Array) -> Array:
    """``Q1 Lt^-T`` per stage for upper-triangular ``Lt`` (g, r, r) and ``Q1`` (g, n, r): one
    triangular solve per stage (half the time of a batched general solve)."""
    out = np.empty(Q1.shape)
    for j in range(Lt.shape[0]):
        x, info = lapack.dtrtrs(Lt[j], _t(Q1[j]), lower=0)
        if info != 0:  # pragma: no cover - the rank test excludes a zero diagonal
            raise ArithmeticError(f"dtrtrs failed ({info})")
        out[j] = x.T
    return out


class _Reduced(NamedTuple):
    """A stage's (or, stacked, a group's) matrices after the rows are eliminated, with ``du =
    K0 dx + Z dw + k0``: the reduced Hessian blocks with the shift ``delta0 |(dx, du)|^2`` of
    :meth:`FastRiccati.prepare` included, ``ZtZ = Z'Z`` and the closed-loop dynamics ``dx+ = At
    dx + Bt dw + ...``."""

    Ht_xx: Array
    Ht_wx: Array
    Ht_ww: Array
    ZtZ: Array
    At: Array
    Bt: Array


class _ShiftParts(NamedTuple):
    """The rest of the shift ``delta |(dx, du)|^2`` in the reduced coordinates: ``TxTx = I +
    K0'K0``, ``TwTx = Z'K0`` (``Z'Z`` is :attr:`_Reduced.ZtZ`)."""

    TxTx: Array
    TwTx: Array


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

    def prepare(self, delta0: float = 0.0) -> "FastRiccati | None":
        """The rows' splits, null-space bases and reduced Hessians, these with the shift
        ``delta0`` (the first one :meth:`factorize` is expected to try; any other costs two
        more products per stage); None if the rows are not of the common kind."""
        self.delta0 = delta0
        self._shift: list[_ShiftParts] | None = None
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
        chunks = []  # each group of stages in chunks of CHUNK_STAGES, which are groups of their own
        for ks, Ds, piv in by_key.values():
            ks_a, Du_g, Cx_g = np.array(ks, dtype=np.int64), np.stack(Ds), np.stack([Cx[k] for k in ks])
            chunks += [(ks_a[c], Du_g[c], Cx_g[c], piv) for c in stage_chunks(ks_a.size)]
        for ks_a, Du_c, Cx_c, piv in chunks:
            out = self._group(ks_a, Du_c, Cx_c, piv)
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
            X2 = _right_inverse(Lt, Q[:, :, :r2])  # Q1 Lt^-T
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
        # with F = Hux + (Huu + d0 I) K0: Ht_xx = Hxx + d0 I + Hux'K0 + K0'F, Ht_wx = Z'F
        d0 = self.delta0
        F = Huu @ K0
        if d0:
            F += d0 * K0
        F += Hux
        Ht_xx = Hxx + _t(Hux) @ K0 + _t(K0) @ F
        Ht_ww = (_t(Z) @ Huu) @ Z
        if d0:
            Ht_xx = Ht_xx + d0 * np.eye(nx)
            Ht_ww = Ht_ww + d0 * ZtZ
        red = _Reduced(Ht_xx=Ht_xx, Ht_wx=_t(Z) @ F, Ht_ww=Ht_ww, ZtZ=ZtZ, At=A + B @ K0, Bt=B @ Z)
        return _Group(ks, H, B, X, K0, Z), red

    def _shift_parts(self) -> list[_ShiftParts]:
        """Per stage, the shift's parts beyond ``Z'Z`` (computed on the first shift other than
        ``delta0``)."""
        if self._shift is None:
            parts = []
            for grp in self.groups:
                K0, Z = grp.K0, grp.Z
                parts.append(_ShiftParts(TxTx=np.eye(K0.shape[2]) + _t(K0) @ K0, TwTx=_t(Z) @ K0))
            self._shift = [_ShiftParts(*(P[j] for P in parts[g])) for g, j in self.where]
        return self._shift

    def factorize(self, delta: float) -> "FastRiccati":
        """The cost-to-go recursion with ``delta`` added to every Hessian's diagonal.

        Raises:
            InertiaError: A reduced Hessian is not positive definite.
        """
        N, st = self.N, self.stages
        self.delta = delta
        extra = delta - self.delta0  # the shift beyond the one in the reduced Hessians
        shift = self._shift_parts() if extra else None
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
            if extra:
                Qxx = Qxx + extra * shift[k].TxTx
            if Bt.shape[1]:
                Qwx = r.Ht_wx + Bt.T @ PA
                Qww = r.Ht_ww + Bt.T @ (P @ Bt)
                if extra:
                    Qwx = Qwx + extra * shift[k].TwTx
                    Qww = Qww + extra * r.ZtZ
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
            K = -_mv(grp.X, E)
            hu = Hg[:, nx:] + _mv(grp.H[:, nx:, nx:], K) + d * K
            hx = Hg[:, :nx] + _mtv(grp.H[:, nx:, :nx], K) + _mtv(grp.K0, hu)
            hw = _mtv(grp.Z, hu)
            bb = np.stack([b[k] for k in ks]) + _mv(grp.B, K)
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
        DX, DU = np.stack(dxs), np.stack(dus)
        # the cost-to-go's gradient at dx_{k+1}, then per group the stationarity in du_k and
        # the rows' multipliers alpha (Du' alpha = -stat)
        GN = _mv(np.stack(self.P[1:]), DX[1:]) + np.stack(ps[1:])
        for grp in self.groups:
            ks = grp.ks
            H, du = grp.H, DU[ks]
            stat = (_mv(H[:, nx:, :nx], DX[ks]) + _mv(H[:, nx:, nx:], du) + d * du
                    + np.stack([h[k][nx:] for k in ks]) + _mtv(grp.B, GN[ks]))
            alpha = -_mtv(grp.X, stat)
            for j, k in enumerate(ks):
                m_c = self.ctrl[k].size
                nu[k][self.ctrl[k]] = alpha[j, :m_c]
                gam = alpha[j, m_c:]
                nu[k + 1][self.state[k + 1]] = gam
                pi[k] = GN[k] + self.Cs[k + 1].T @ gam
        dz = [np.concatenate([dxs[k], dus[k]]) for k in range(N)] + [dxs[N]]
        return dz, nu, pi

"""The Riccati recursion of :mod:`roloma.solve.riccati`, batched over stages where the rows allow.

The common case of a whole-body transcription: every stage's own rows are either *control
rows* (they have a control part: inverse dynamics, fixed controls, the SUF's equalities) or
*state rows* (no control part: contact positions, hand targets, fixed states), and the state
rows of stage k+1, pushed through the dynamics, together with the control rows of stage k have
full row rank in ``du_k``. Then nothing is pushed further than one stage and every per-stage
matrix except the cost-to-go recursion itself is computed for all stages at once: the stages
are grouped once per Newton step by the shape of their rows, each group's blocks are stacked
once, and the reduced stages are written into arrays stacked over all stages. The sequential
part, the cost-to-go recursion and the two sweeps of every solve, is compiled
(:mod:`roloma.solve.riccati_kernels`), and so are the per-stage loops of each group (the
pivots, the QR factorizations of the pivot-free blocks, the splits' assembly, the reduced
stages, both halves of a solve), which run on several threads
(:mod:`roloma.solve.stage_threads`; the same numbers for any count).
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

from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

from .riccati import RANK_RTOL, InertiaError, StageData, _chol, _cho_solve, _split
from .riccati_groups import (Declined, _blocks, _contiguous_chunks, _diagnose, _Group, _pivots, _run,
                             _same_rows, compiled)

Array = NDArray[np.float64]
Index = NDArray[np.int64]


class FastRiccati:
    """Batched structure, factorization and solves for one Newton step (see the module doc)."""

    def __init__(self, stages: list[StageData], H: Array | None = None, A: Array | None = None,
                 B: Array | None = None, workspace: dict | None = None, C: Array | None = None,
                 n_rows: Index | None = None, H_pattern: Array | None = None) -> None:
        """``stages``; optionally the same stages' ``H`` (N+1, nz, nz), ``A`` (N, nx, nx), ``B``
        (N, nx, nu) and rows ``C`` (N+1, rows, nz; stage k's first ``n_rows[k]`` valid) already
        stacked (views of a contiguous run of stages are then taken instead of copies), and a
        ``workspace`` whose buffers the stacked reduced stages reuse from one
        Newton step to the next (a recursion prepared on a workspace must not be used once
        another one has been prepared on it). ``H_pattern`` (N+1, nz, nz): nonzero (or True)
        wherever a stage Hessian can be, in every Newton step on this workspace; the products
        with the Hessians' control rows then run over that pattern, found once per run of
        stages, instead of over the nonzeros found in every step (the same sums: the pattern's
        other entries are zeros, added or not)."""
        self.stages = stages
        self.H_pattern = H_pattern
        #: Why :meth:`prepare` returned None (:class:`Declined`; None while it did not, or when
        #: the rows' ranks are full and a stage's split failed all the same).
        self.declined: Declined | None = None
        self.workspace = {} if workspace is None else workspace
        self.N = len(stages) - 1
        self._stacked = {"H": H, "A": A, "B": B}
        if C is None:
            n_rows = np.array([st.C.shape[0] for st in stages], dtype=np.int64)
            C = np.zeros((len(stages), max(1, int(n_rows.max())), stages[0].H.shape[0]))
            for k, st in enumerate(stages):
                C[k, :n_rows[k], :st.C.shape[1]] = st.C
        self.C, self.n_rows = C, n_rows
        self._stacked["C"] = C

    def _stack(self, name: str, ks: Index) -> Array:
        """The stages ``ks``' matrices ``name`` stacked: a view if given stacked and ``ks`` is a
        contiguous run."""
        full = self._stacked[name]
        if full is None:
            return np.stack([getattr(self.stages[k], name) for k in ks])
        return full[_run(ks)]

    def prepare(self, delta0: float = 0.0) -> "FastRiccati | None":
        """The rows' splits, null-space bases and reduced Hessians, these with the shift
        ``delta0`` (the first one :meth:`factorize` is expected to try; any other costs two
        more products per stage); None if the rows are not of the common kind."""
        self.delta0 = delta0
        self._shift: tuple[Array, Array] | None = None
        self.declined = None
        st, N = self.stages, self.N
        nx = st[0].nx
        nu = st[0].H.shape[0] - nx
        C = self.C
        # each row's kind, per stage: 3 a control row, 1 a state row (every row of stage N), 0
        # padding; stages of one signature share their row splits
        code = np.empty(C.shape[:2], dtype=np.int8)
        compiled().row_kinds(C, self.n_rows, nx, code)
        cached = self.workspace.get("signatures")
        if cached is not None and np.array_equal(cached[0], code):
            sigs, sig = cached[1:]
        else:
            sigs, sig = _same_rows(code)
            self.workspace["signatures"] = (code, sigs, sig)
        ctrl_of = [np.flatnonzero(c == 3) for c in sigs]
        state_of = [np.flatnonzero(c == 1) for c in sigs]
        self.state0 = state_of[sig[0]]
        pairs = sig[:N] * len(sigs) + sig[1:]
        if N:
            A_all, B_all = (np.ascontiguousarray(self._stack(n, np.arange(N))) for n in ("A", "B"))
        else:
            A_all, B_all = np.zeros((0, nx, nx)), np.zeros((0, nx, nu))
        #: The controls the dynamics depend on at some stage (the accelerations): B's other
        #: columns are 0 at every stage.
        self.cB = np.flatnonzero((B_all != 0.0).any(axis=(0, 1)))
        runs = []  # (stages, Du, Cx, pivots, control rows, next state rows, their coefficients)
        for pair in np.unique(pairs):
            ks = np.flatnonzero(pairs == pair)
            ci, si = ctrl_of[sig[ks[0]]], state_of[sig[ks[0] + 1]]
            mc, ms = ci.size, si.size
            Du, Cx = np.empty((ks.size, mc + ms, nu)), np.empty((ks.size, mc + ms, nx))
            Cn = np.empty((ks.size, ms, nx))
            compiled().stage_rows(C, A_all, B_all, ks, ci, si, self.cB, Du, Cx, Cn)
            if mc + ms > nu:  # more rows than controls: dependent in the controls
                self.declined = _diagnose(ks, Du, ci, si)
                return None
            kinds, of_stage = _same_rows(_pivots(Du, mc, self._stack("B", ks)))
            for u, cols in enumerate(kinds):
                R1 = np.flatnonzero(cols >= 0)
                piv = (R1, cols[R1])
                pos_a = np.flatnonzero(of_stage == u)
                for c in _contiguous_chunks(ks[pos_a]):
                    p = _run(pos_a[c])  # a run of positions: views, not copies
                    runs.append((ks[p], Du[p], Cx[p], piv, ci, si, Cn[p]))
        self.groups: list[_Group] = []
        self.W = max((nu - run[1].shape[1] for run in runs), default=0)
        self._allocate()
        for run in runs:
            grp = self._group(*run)
            if grp is None:
                ks, Du, _, _, ci, si, _ = run
                self.declined = _diagnose(ks, Du, ci, si)
                return None
            self.groups.append(grp)
        self.split0 = _split(C[0, self.state0, :nx])
        return self

    def _allocate(self) -> None:
        """The stacked reduced stages in the kernels' layout (:mod:`roloma.solve.riccati_kernels`:
        the free controls padded to the widest stage's ``W``), taken from the workspace."""
        N, nx, W = self.N, self.stages[0].nx, self.W
        ws = self.workspace
        ws["generation"] = ws.get("generation", 0) + 1
        self.generation = ws["generation"]
        for name, shape in (("Ht_xx", (nx, nx)), ("At", (nx, nx)), ("Ht_wx", (W, nx)), ("Bt", (nx, W)),
                            ("Ht_ww", (W, W)), ("ZtZ", (W, W))):
            buf = ws.get(name)
            if buf is None or buf.shape != (N, *shape):
                buf = ws[name] = np.empty((N, *shape))
            setattr(self, name, buf)

    def _check_current(self) -> None:
        if self.workspace.get("generation") != self.generation:
            raise RuntimeError("this recursion's workspace was taken by a later one (prepare again)")

    def _group(self, ks: Index, Du: Array, Cx: Array, pivots: tuple[Index, Index], ctrl: Index,
               state_next: Index, Cn: Array) -> _Group | None:
        """Right inverse, null-space basis, closed-loop dynamics and reduced Hessians of one
        contiguous run of stages ``ks`` (``Du``, ``Cx`` stacked), the last two written into the
        stacked reduced stages; None if a stage's ``Du`` is rank-deficient."""
        st = self.stages
        nx = st[0].nx
        g, r, nu = Du.shape
        R1, P = pivots
        key = ("split", r, nu, R1.tobytes(), P.tobytes())
        if key not in self.workspace:
            self.workspace[key] = (np.setdiff1d(np.arange(r), R1), np.setdiff1d(np.arange(nu), P))
        R2, W = self.workspace[key]
        r2 = R2.size
        if r2:
            out = self._split_blocks(Du, R2, W)
            if out is None:
                return None
            X2, Z2 = out
        else:
            X2 = np.zeros((g, W.size, 0))
            Z2 = np.ascontiguousarray(np.broadcast_to(np.eye(W.size), (g, W.size, W.size)))
        nw = Z2.shape[2]
        X, Z, ZtZ_w = np.empty((g, nu, r)), np.empty((g, nu, nw)), np.empty((g, nw, nw))
        compiled().assemble_splits(np.ascontiguousarray(Du), R1, P, R2, W, X2, Z2, X, Z, ZtZ_w)
        sl = slice(ks[0], ks[-1] + 1)
        H, A, B = self._stack("H", ks), self._stack("A", ks), self._stack("B", ks)
        ZtZ, Ht_ww = self.ZtZ[sl], self.Ht_ww[sl]
        ZtZ[:] = 0.0
        ZtZ[:, :nw, :nw] = ZtZ_w
        Ht_ww[:] = 0.0
        Ht_ww[:, nw:, nw:] = np.eye(self.W - nw)  # the padding's identity block
        self.Ht_wx[sl, nw:] = 0.0
        self.Bt[sl, :, nw:] = 0.0
        cB = self.cB
        Bc = np.ascontiguousarray(B[:, :, cB])
        K0 = np.empty((g, nu, nx))
        pattern = self._control_pattern(H, ks)
        compiled().reduce_stages(H, np.ascontiguousarray(A), Bc, cB, X, np.ascontiguousarray(Cx), Z, ZtZ_w,
                                 float(self.delta0), *pattern, K0, self.Ht_xx[sl], self.Ht_wx[sl], Ht_ww,
                                 self.At[sl], self.Bt[sl])
        return _Group(ks, ctrl, state_next, Cn, H, cB, Bc, X, K0, Z)

    def _control_pattern(self, H: Array, ks: Index) -> tuple[Index, Index, Index, Index]:
        """Where the control rows of the stages ``ks``' Hessians ``H`` can be nonzero
        (:func:`~roloma.solve.riccati_split_kernels.control_pattern`): from :attr:`H_pattern`
        once per run of stages, else from ``H``."""
        nx = self.stages[0].nx
        if self.H_pattern is None:
            return compiled().control_pattern(H, nx)
        key = ("control_pattern", int(ks[0]), int(ks[-1]), H.shape)
        found = self.workspace.get(key)
        if found is None:
            found = self.workspace[key] = compiled().control_pattern(
                np.ascontiguousarray(self.H_pattern[ks[0]:ks[-1] + 1], dtype=float), nx)
        return found

    def _split_blocks(self, Du: Array, R2: Index, W: Index) -> tuple[Array, Array] | None:
        """The right inverse ``X2 = C2W^+`` (g, nw, r2) and an orthonormal null-space basis
        ``Z2`` (g, nw, nw - r2) of the stacked rows ``C2W = Du[:, R2, W]`` (g, r2, nw), from one
        complete QR factorization of ``C2W'`` per block of rows and columns that no nonzero couples
        (:func:`_blocks`); None if a stage's rows are rank-deficient.

        ``X2`` is the same as from one QR of the whole (the minimum-norm right inverse is
        unique) and ``Z2`` spans the same null space, orthonormal too, so the reduced Hessians
        differ by an orthogonal change of basis only. Problem 3 of the wheel: the SUF's rows
        on rho and the decision rule's gains form a block of their own, the 73 x 41 QR becomes
        36 x 23 and 37 x 18."""
        g, r2, nw = Du.shape[0], R2.size, W.size
        pattern = (Du != 0.0).any(axis=0)[R2[:, None], W[None, :]]
        key = ("blocks", pattern.shape, np.packbits(pattern).tobytes())
        blocks = self.workspace.get(key)
        if blocks is None:
            blocks = self.workspace[key] = _blocks(pattern)
        X2 = np.zeros((g, nw, r2))
        Z2 = np.zeros((g, nw, nw - r2))
        diag = np.empty((g, r2))  # |R|'s diagonals of every block, for the rank test
        Du = np.ascontiguousarray(Du)
        col, at = 0, 0  # the block's first null-space column, its first place in diag
        for rows, cols in blocks:
            if rows.size > cols.size:
                return None
            if rows.size == 0:  # columns no row touches: free
                Z2[:, cols, col + np.arange(cols.size)] = 1.0
            else:
                compiled().block_split(Du, R2[rows], W[cols], rows, cols, col, X2, Z2, diag, at)
            col += cols.size - rows.size
            at += rows.size
        if np.any(diag.min(axis=1) <= RANK_RTOL * np.maximum(1.0, diag.max(axis=1))):
            return None
        return X2, Z2

    def _shift_parts(self) -> tuple[Array, Array]:
        """The shift's parts beyond ``Z'Z``, stacked as the reduced stages (computed on the first
        shift other than ``delta0``): ``TxTx = I + K0'K0`` (N, nx, nx) and ``TwTx = Z'K0`` (N, W,
        nx)."""
        if self._shift is None:
            N, nx = self.N, self.stages[0].nx
            TxTx, TwTx = np.empty((N, nx, nx)), np.zeros((N, self.W, nx))
            for grp in self.groups:
                sl = slice(grp.ks[0], grp.ks[-1] + 1)
                compiled().shift_parts(grp.K0, grp.Z, TxTx[sl], TwTx[sl])
            self._shift = (TxTx, TwTx)
        return self._shift

    def factorize(self, delta: float) -> "FastRiccati":
        """The cost-to-go recursion with ``delta`` added to every Hessian's diagonal.

        Raises:
            InertiaError: A reduced Hessian is not positive definite.
        """
        if self.factorize_first([delta]) is None:
            raise InertiaError(f"reduced Hessian of stage {self.bad_stages[0]} not positive definite")
        return self

    def factorize_first(self, deltas: Sequence[float]) -> int | None:
        """The cost-to-go recursion for every shift of ``deltas`` at once, one recursion per
        stage thread (:func:`~roloma.solve.stage_threads.stage_threads`; more shifts than
        threads take their turns), keeping the first shift in their order whose reduced
        Hessians are all positive definite (and the first stage's reduced in its free states):
        its index, or None (then :attr:`bad_stages` has, per shift, the stage whose reduced
        Hessian is not). Each recursion is the same computation as one of :meth:`factorize`, so
        the kept one is the same bit for bit as a sequential trial of the shifts in order would
        keep."""
        self._check_current()
        N, st = self.N, self.stages
        m = len(deltas)
        extra = np.array([d - self.delta0 for d in deltas])  # the shifts beyond the one in the reduced stages
        TxTx, TwTx = self._shift_parts() if extra.any() else (self.At[:0], self.Ht_wx[:0])
        H_N = np.stack([st[N].H + d * np.eye(st[N].H.shape[0]) if d else st[N].H for d in deltas])
        P, L, Kw, Qwx = self._factor_buffers(m)
        bad = np.empty(m, dtype=np.int64)
        compiled().factorize_shifts(self.Ht_xx, self.Ht_wx, self.Ht_ww, self.ZtZ, self.At, self.Bt, H_N, extra,
                                    TxTx, TwTx, P, L, Kw, Qwx, bad)
        self.bad_stages = bad
        Q2 = self.split0.Q2
        for i in np.flatnonzero(bad < 0).tolist():
            try:  # the first stage's free states (those its state rows leave free)
                self.L0 = _chol(Q2.T @ P[i, 0] @ Q2) if Q2.shape[1] else None
            except InertiaError:
                bad[i] = 0
                continue
            self.delta, self.H_N = deltas[i], H_N[i]
            self.P, self.L, self.Kw, self.Qwx = P[i], L[i], Kw[i], Qwx[i]
            return i
        return None

    def _factor_buffers(self, m: int) -> tuple[Array, Array, Array, Array]:
        """The cost-to-go Hessians, the Cholesky factors and both gains of ``m`` recursions, from
        the workspace (the free controls' parts zero: a stage without free controls writes none)."""
        N, nx, W = self.N, self.stages[0].nx, self.W
        shapes = {"P": (m, N + 1, nx, nx), "L": (m, N, W, W), "Kw": (m, N, W, nx), "Qwx": (m, N, W, nx)}
        out = []
        for name, shape in shapes.items():
            buf = self.workspace.get(("factor", name))
            if buf is None or buf.shape[1:] != shape[1:] or buf.shape[0] < m:
                buf = self.workspace[("factor", name)] = np.zeros(shape)
            out.append(buf[:m])
        return tuple(out)

    def solve(self, h: list[Array], e: list[Array], b: list[Array]) -> tuple[list[Array], list[Array], list[Array]]:
        """Step, row multipliers and dynamics multipliers, as :meth:`riccati.Factorization.solve`
        (per-stage lists; :meth:`solve_stacked` on the same numbers stacked)."""
        N, nx = self.N, self.stages[0].nx
        hs = np.zeros((N + 1, self.stages[0].H.shape[0]))
        for k in range(N):
            hs[k] = h[k]
        hs[N, :nx] = h[N]
        es = np.zeros(self.C.shape[:2])
        for k in range(N + 1):
            es[k, :self.n_rows[k]] = e[k]
        bs = np.stack(b) if N else np.zeros((0, nx))
        DX, DU, nu_pad, pi = self.solve_stacked(hs, es, bs)
        nu = [nu_pad[k, :self.n_rows[k]] for k in range(N + 1)]
        dz = list(np.concatenate([DX[:N], DU], axis=1)) + [DX[N]]
        return dz, nu, list(pi)

    def solve_stacked(self, hs: Array, es: Array, bs: Array) -> tuple[Array, Array, Array, Array]:
        """:meth:`solve` on stacked arrays: the gradients ``hs`` (N+1, nz; stage N's first nx,
        the rest 0), the rows' residuals ``es`` (N+1, rows; stage k's first ``n_rows[k]``, the
        rest 0) and the dynamics' gaps ``bs`` (N, nx). Returns the states' steps ``DX`` (N+1,
        nx), the controls' ``DU`` (N, nu), the rows' multipliers padded as ``es`` and the
        dynamics' ``pi`` (N, nx)."""
        self._check_current()
        N, st, d = self.N, self.stages, self.delta
        nx, nu_c = st[0].nx, st[0].H.shape[0] - st[0].nx
        K = compiled()
        k0, hw_t = np.empty((N, nu_c)), np.zeros((N, self.W))
        hx_t, bt = np.empty((N, nx)), np.empty((N, nx))
        for grp in self.groups:
            K.affine_stages(int(grp.ks[0]), grp.X, grp.H, grp.K0, grp.Z, grp.Bc, grp.cB, grp.Cn, grp.ctrl,
                            grp.state_next, hs, es, bs, float(d), k0, hx_t, hw_t, bt)
        ps, kw = np.empty((N + 1, nx)), np.zeros((N, self.W))
        K.backward_sweep(self.P, self.At, self.Bt, self.L, self.Qwx, hx_t, hw_t, bt,
                         np.ascontiguousarray(hs[N, :nx]), ps, kw)
        sp0 = self.split0
        g0 = es[0][self.state0]
        dx = sp0.range_solve(g0)
        if self.L0 is not None:
            dx = dx - sp0.Q2 @ _cho_solve(self.L0, sp0.Q2.T @ (self.P[0] @ dx + ps[0]))
        gamma0 = sp0.multipliers(self.P[0] @ dx + ps[0], np.zeros(sp0.perm.size - sp0.r))
        DX, DW = np.empty((N + 1, nx)), np.empty((N, self.W))
        K.forward_sweep(np.ascontiguousarray(dx), self.At, self.Bt, bt, self.Kw, kw, DX, DW)
        DU = np.empty(k0.shape)
        nu_pad = np.zeros(self.C.shape[:2])
        nu_pad[0, self.state0] = gamma0
        pi = np.empty((N, nx))
        for grp in self.groups:
            K.recover_stages(int(grp.ks[0]), grp.X, grp.H, grp.K0, grp.Z, grp.Bc, grp.cB, grp.Cn, grp.ctrl,
                             grp.state_next, hs, float(d), k0, self.P, ps, DX, DW, DU, nu_pad, pi)
        return DX, DU, nu_pad, pi

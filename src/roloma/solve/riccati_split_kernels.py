"""The row splits and reduced stages of the batched Riccati recursion
(:meth:`roloma.solve.riccati_fast.FastRiccati.prepare`), compiled with numba: one loop per
group of stages that share their rows' shape.

In the order a Newton step runs them: the rows' kinds (:func:`row_kinds`: control, state or
padding), the stages' rows with the next stages' state rows pushed through the dynamics
(:func:`stage_rows`), the pivots (:func:`pivot_columns`), the right inverse and null-space basis
of each stage's rows (:func:`block_split` per block of the pivot-free part, from its QR
factorization, then :func:`assemble_splits`), the reduced stages
(:func:`reduce_stages`, over the nonzeros of the Hessians' control rows: :func:`control_pattern`)
and, when the inertia correction tries a shift other than the one in them, the shift's parts
(:func:`shift_parts`). Each is a loop over stages, compiled serially and for several threads
(:func:`~roloma.solve.stage_threads.stage_kernel`), except :func:`control_pattern` (a union over
the stages). Their layout and the recursion over them: :mod:`roloma.solve.riccati_kernels`,
which also compiles these for ``make install`` (its ``warm``).
"""

from __future__ import annotations

import numpy as np
from numba import njit, prange, types
from numba.np.linalg import _LAPACK

from .stage_threads import stage_kernel


@stage_kernel
def row_kinds(C: np.ndarray, n_rows: np.ndarray, nx: int, out: np.ndarray) -> None:  # pragma: no cover - compiled
    """Each padded row's kind into ``out`` (N+1, rows) (int8), for the stacked rows ``C`` (N+1,
    rows, nz) of which stage k's first ``n_rows[k]`` are valid: 3 a control row (a nonzero in
    the columns from ``nx`` on, at a stage before the last, ``N``), 1 a state row (every valid
    row of stage ``N``), 0 padding (:meth:`roloma.solve.riccati_fast.FastRiccati.prepare`)."""
    K, m, nz = C.shape
    N = K - 1
    for k in prange(K):
        for i in range(m):
            if i >= n_rows[k]:
                out[k, i] = 0
                continue
            kind = 1
            if k < N:
                row = C[k, i]
                for c in range(nx, nz):
                    if row[c] != 0.0:
                        kind = 3
                        break
            out[k, i] = kind


@stage_kernel
def stage_rows(C: np.ndarray, A: np.ndarray, B: np.ndarray, ks: np.ndarray, ctrl: np.ndarray,
               state_next: np.ndarray, cB: np.ndarray, Du: np.ndarray, Cx: np.ndarray,
               Cn: np.ndarray) -> None:  # pragma: no cover - compiled
    """The rows ``Du du + Cx dx`` of stages ``ks`` (g,) from the stacked padded rows ``C`` (N+1,
    rows, nz) and dynamics ``A`` (N, nx, nx), ``B`` (N, nx, nu): first the stage's control rows
    ``ctrl``, then the next stage's state rows ``state_next`` pushed through the dynamics
    (``Cn = C[k+1, state_next, :nx]``, written too: ``Du = Cn B``, ``Cx = Cn A``, ``B``'s nonzero
    columns ``cB`` only; its other columns of ``Du`` 0). Writes ``Du`` (g, mc + ms, nu), ``Cx``
    (g, mc + ms, nx) and ``Cn`` (g, ms, nx)."""
    g, nx = ks.size, A.shape[1]
    mc, ms = ctrl.size, state_next.size
    nu = Du.shape[2]
    for j in prange(g):
        k = ks[j]
        for a in range(mc):
            row = C[k, ctrl[a]]
            for c in range(nx):
                Cx[j, a, c] = row[c]
            for c in range(nu):
                Du[j, a, c] = row[nx + c]
        for a in range(ms):
            row = C[k + 1, state_next[a]]
            for c in range(nx):
                Cn[j, a, c] = row[c]
        if ms:
            Cx[j, mc:] = Cn[j] @ A[k]
            Du[j, mc:] = 0.0
            if cB.size:
                Bc = np.empty((nx, cB.size))
                for i in range(nx):
                    for p in range(cB.size):
                        Bc[i, p] = B[k, i, cB[p]]
                CB = Cn[j] @ Bc
                for a in range(ms):
                    for p in range(cB.size):
                        Du[j, mc + a, cB[p]] = CB[a, p]


@stage_kernel
def pivot_columns(D: np.ndarray, m: int, B: np.ndarray, rtol: float, out: np.ndarray) -> None:  # pragma: no cover - compiled
    """Per stage and control row of ``D[:, :m]`` (``D`` (g, rows, nu)), its pivot column or -1
    into ``out`` (g, m): the first column with one nonzero in ``D[:, :m]`` (in that row), none
    in the dynamics ``B`` (g, nx, nu), whose entry is at least ``rtol`` of its row's largest
    magnitude (:func:`roloma.solve.riccati_groups._pivots`)."""
    g, nu = D.shape[0], D.shape[2]
    nx = B.shape[1]
    for j in prange(g):  # every array read along its rows
        Dj, Bj = D[j], B[j]
        in_b = np.zeros(nu, dtype=np.bool_)
        count = np.empty(nu, dtype=np.int64)
        row = np.empty(nu, dtype=np.int64)
        rowmax = np.empty(m)
        for i in range(nx):
            for c in range(nu):
                in_b[c] |= Bj[i, c] != 0.0
        count[:] = 0
        for a in range(m):
            rowmax[a] = 0.0
            out[j, a] = -1
            for c in range(nu):
                v = abs(Dj[a, c])
                rowmax[a] = max(rowmax[a], v)
                if v != 0.0:
                    count[c] += 1
                    row[c] = a
        for c in range(nu):  # the first column of each row that qualifies
            a = row[c]
            if not in_b[c] and count[c] == 1 and out[j, a] < 0 and abs(Dj[a, c]) >= rtol * rowmax[a]:
                out[j, a] = c


#: LAPACK's QR factorization and its Q (``dgeqrf``, ``dorgqr``) as numba calls them for
#: ``np.linalg.qr`` (through SciPy's LAPACK), callable inside a compiled loop: the same calls as
#: NumPy's ``qr(mode="complete")``, the same numbers bit for bit (a test checks).
_GEQRF = _LAPACK().numba_ez_geqrf(types.float64)
_ORGQR = _LAPACK().numba_ez_xxgqr(types.float64)
_DOUBLE = ord("d")


@stage_kernel
def block_split(Du: np.ndarray, du_rows: np.ndarray, du_cols: np.ndarray, rows: np.ndarray, cols: np.ndarray,
                col0: int, X2: np.ndarray, Z2: np.ndarray, diag: np.ndarray,
                diag0: int) -> None:  # pragma: no cover - compiled
    """One block of stacked rows' right inverse and null-space basis: for each stage j, the
    complete QR factorization ``Q R`` of the block's transposed rows ``Du[j, du_rows, du_cols]'``
    (``n`` columns by ``m`` rows of the pivot-free part, ``n >= m``), then ``Q1 Lt^-T`` (``Q1`` =
    ``Q``'s first ``m`` columns, ``Lt`` = ``R``'s leading upper triangle) into ``X2[j, cols,
    rows]`` by back substitution, all of ``Q1``'s rows at once, ``Q``'s other columns into
    ``Z2[j, cols, col0:]``, and ``|Lt|``'s diagonal into ``diag[j, diag0:diag0 + m]`` (the
    caller's rank test; a stage with a zero there gets no ``X2``)
    (:meth:`roloma.solve.riccati_fast.FastRiccati._split_blocks`)."""
    g = Du.shape[0]
    n, m = du_cols.size, du_rows.size
    for j in prange(g):
        Q = np.asfortranarray(np.zeros((n, n)))  # LAPACK's layout: the factors, then Q
        for a in range(n):
            for b in range(m):
                Q[a, b] = Du[j, du_rows[b], du_cols[a]]
        tau = np.empty(m)
        _GEQRF(_DOUBLE, n, m, Q.ctypes, n, tau.ctypes)
        Lt = np.zeros((m, m))
        singular = False
        for c in range(m):
            for b in range(c, m):
                Lt[c, b] = Q[c, b]
            diag[j, diag0 + c] = abs(Lt[c, c])
            singular |= Lt[c, c] == 0.0
        _ORGQR(_DOUBLE, n, n, m, Q.ctypes, n, tau.ctypes)
        for a in range(n):
            for c in range(n - m):
                Z2[j, cols[a], col0 + c] = Q[a, m + c]
        if not singular:
            Yt = np.empty((m, n))  # (Q1 Lt^-T)' = Lt^-1 Q1', a row at a time from the last
            for c in range(m - 1, -1, -1):
                Yc = Yt[c]
                for a in range(n):
                    Yc[a] = Q[a, c]
                for b in range(c + 1, m):
                    f = Lt[c, b]
                    Yb = Yt[b]
                    for a in range(n):
                        Yc[a] -= f * Yb[a]
                f = Lt[c, c]
                for a in range(n):
                    Yc[a] /= f
            for a in range(n):
                for b in range(m):
                    X2[j, cols[a], rows[b]] = Yt[b, a]


@stage_kernel
def assemble_splits(Du: np.ndarray, R1: np.ndarray, P: np.ndarray, R2: np.ndarray, Wc: np.ndarray,
                    X2: np.ndarray, Z2: np.ndarray, X: np.ndarray, Z: np.ndarray,
                    ZtZ: np.ndarray) -> None:  # pragma: no cover - compiled
    """The right inverses ``X`` (g, nu, r) and null-space bases ``Z`` (g, nu, nw) of stacked
    rows ``Du`` (g, r, nu) with pivots (rows ``R1``, their controls ``P``; the other rows ``R2``
    and controls ``Wc``) from those of the pivot-free part ``C2W = Du[R2, Wc]`` (``X2`` (g, nW,
    r2), ``Z2`` (g, nW, nw)), as :class:`roloma.solve.riccati_fast.FastRiccati` describes: with
    ``d = Du[R1, P]`` and ``M = D^-1 C1W``, ``X = [[D^-1, -M X2], [0, X2]]``, ``Z = [-M Z2;
    Z2]`` in the controls' order; and ``ZtZ = Z'Z = I + (M Z2)'(M Z2)`` (g, nw, nw)."""
    g, r, nu = Du.shape
    m1, r2, nW = R1.size, R2.size, Wc.size
    nw = Z2.shape[2]
    for j in prange(g):
        D = Du[j]
        M = np.empty((m1, nW))
        for a in range(m1):
            f = 1.0 / D[R1[a], P[a]]
            for c in range(nW):
                M[a, c] = D[R1[a], Wc[c]] * f
        Xj, Zj = X[j], Z[j]
        Xj[:, :] = 0.0
        for w in range(nW):
            for c in range(r2):
                Xj[Wc[w], R2[c]] = X2[j, w, c]
            for c in range(nw):
                Zj[Wc[w], c] = Z2[j, w, c]
        T = np.zeros((nw, nw))
        if m1:
            MX2 = M @ X2[j] if r2 else np.zeros((m1, 0))
            MZ2 = M @ Z2[j] if nw else np.zeros((m1, 0))
            for a in range(m1):
                Xj[P[a], R1[a]] = 1.0 / D[R1[a], P[a]]
                for c in range(r2):
                    Xj[P[a], R2[c]] = -MX2[a, c]
                for c in range(nw):
                    Zj[P[a], c] = -MZ2[a, c]
            if nw:
                T = MZ2.T @ MZ2
        for a in range(nw):
            T[a, a] += 1.0
        ZtZ[j] = T


@njit(cache=True)
def control_pattern(H: np.ndarray, nx: int) -> tuple[np.ndarray, np.ndarray, np.ndarray,
                                                      np.ndarray]:  # pragma: no cover - compiled
    """Where the control rows of the stage Hessians ``H`` (g, nz, nz) can be nonzero, over all g
    stages, as two patterns in compressed rows: ``Huu``'s (``uu_ptr`` (nu+1,), ``uu_idx``: the
    columns among the controls, 0-based there) and ``Hux``'s (``ux_ptr``, ``ux_idx``: the
    states' columns), each row's columns ascending. Problem 3 of the wheel at 50 Hz: ``Huu``
    767 of 8,281 entries, ``Hux`` 614 of 4,368 (the union over a group of stages)."""
    g, nz = H.shape[0], H.shape[1]
    nu = nz - nx
    seen = np.zeros((nu, nz), dtype=np.bool_)
    for j in range(g):
        for i in range(nu):
            row = H[j, nx + i]
            srow = seen[i]
            for c in range(nz):
                srow[c] |= row[c] != 0.0
    uu_ptr, ux_ptr = np.zeros(nu + 1, dtype=np.int64), np.zeros(nu + 1, dtype=np.int64)
    for i in range(nu):
        n_x = 0
        for c in range(nx):
            n_x += seen[i, c]
        ux_ptr[i + 1] = ux_ptr[i] + n_x
        uu_ptr[i + 1] = uu_ptr[i] + seen[i, nx:].sum()
    uu_idx, ux_idx = np.empty(uu_ptr[nu], dtype=np.int64), np.empty(ux_ptr[nu], dtype=np.int64)
    for i in range(nu):
        a, b = uu_ptr[i], ux_ptr[i]
        for c in range(nz):
            if seen[i, c]:
                if c < nx:
                    ux_idx[b] = c
                    b += 1
                else:
                    uu_idx[a] = c - nx
                    a += 1
    return uu_ptr, uu_idx, ux_ptr, ux_idx


@njit(cache=True)
def _add_huu_times(Hj: np.ndarray, nx: int, uu_ptr: np.ndarray, uu_idx: np.ndarray, M: np.ndarray,
                   out: np.ndarray) -> None:  # pragma: no cover - compiled
    """``out += Huu M`` over ``Huu``'s nonzeros (``Huu = Hj[nx:, nx:]``, its pattern as
    :func:`control_pattern`'s ``uu_*``), row by row, each row's terms in the pattern's order."""
    for i in range(out.shape[0]):
        Oi = out[i]
        for p in range(uu_ptr[i], uu_ptr[i + 1]):
            v = Hj[nx + i, nx + uu_idx[p]]
            Mc = M[uu_idx[p]]
            for b in range(M.shape[1]):
                Oi[b] += v * Mc[b]


@stage_kernel
def reduce_stages(H: np.ndarray, A: np.ndarray, Bc: np.ndarray, cB: np.ndarray, X: np.ndarray,
                  Cx: np.ndarray, Z: np.ndarray, ZtZ: np.ndarray, d0: float, uu_ptr: np.ndarray,
                  uu_idx: np.ndarray, ux_ptr: np.ndarray, ux_idx: np.ndarray, K0: np.ndarray,
                  Ht_xx: np.ndarray, Ht_wx: np.ndarray, Ht_ww: np.ndarray, At: np.ndarray,
                  Bt: np.ndarray) -> None:  # pragma: no cover - compiled
    """The reduced stages of a run of consecutive stages, one stage at a time while its blocks
    are in cache: ``K0 = -X Cx``; with ``F = Hux + (Huu + d0 I) K0``: ``Ht_xx = Hxx + d0 I +
    Hux'K0 + K0'F``, ``Ht_wx = Z'F``, ``Ht_ww = Z'Huu Z + d0 Z'Z``; ``At = A + B K0``, ``Bt = B
    Z`` (``B``'s nonzero columns ``cB`` only, ``Bc``). ``H`` (g, nz, nz), ``A`` (g, nx, nx),
    ``X`` (g, nu, r), ``Cx`` (g, r, nx), ``Z`` (g, nu, nw), ``ZtZ`` (g, nw, nw); the products
    with ``Huu`` and ``Hux`` run over their nonzeros only (:func:`control_pattern`'s ``uu_*``,
    ``ux_*``: 9 % and 14 % of the entries on Problem 3 of the wheel); written: ``K0`` (g, nu,
    nx), ``Ht_xx``, ``At`` (g, nx, nx), the first ``nw`` rows of ``Ht_wx`` (g, W, nx), the
    leading ``nw x nw`` block of ``Ht_ww`` (g, W, W) and the first ``nw`` columns of ``Bt`` (g,
    nx, W)."""
    g = H.shape[0]
    nx = A.shape[1]
    nw = Z.shape[2]
    nu = X.shape[1]
    for j in prange(g):
        Hj = H[j]
        K = -(X[j] @ Cx[j])
        F = np.empty((nu, nx))  # Hux + (Huu + d0 I) K
        for i in range(nu):
            for b in range(nx):
                F[i, b] = Hj[nx + i, b] + d0 * K[i, b]
        _add_huu_times(Hj, nx, uu_ptr, uu_idx, K, F)
        T = K.T @ F
        for i in range(nu):  # + Hux'K: row a of T gains Hux[i, a] K[i]
            Ki = K[i]
            for p in range(ux_ptr[i], ux_ptr[i + 1]):
                a = ux_idx[p]
                v = Hj[nx + i, a]
                for b in range(nx):
                    T[a, b] += v * Ki[b]
        for a in range(nx):
            for b in range(nx):
                T[a, b] += Hj[a, b]
            T[a, a] += d0
        Ht_xx[j] = T
        K0[j] = K
        Zj = Z[j]
        if nw:
            HZ = np.zeros((nu, nw))
            _add_huu_times(Hj, nx, uu_ptr, uu_idx, Zj, HZ)
            Ww = Zj.T @ HZ
            if d0 != 0.0:
                Ww += d0 * ZtZ[j]
            Ht_ww[j, :nw, :nw] = Ww
            Ht_wx[j, :nw] = Zj.T @ F
        Bj = Bc[j]
        Kb = np.empty((cB.size, nx))
        Zb = np.empty((cB.size, nw))
        for i in range(cB.size):
            Kb[i] = K[cB[i]]
            Zb[i] = Zj[cB[i]]
        if cB.size:
            At[j] = A[j] + Bj @ Kb
            if nw:
                Bt[j, :, :nw] = Bj @ Zb
        else:
            At[j] = A[j]
            Bt[j, :, :nw] = 0.0


@stage_kernel
def shift_parts(K0: np.ndarray, Z: np.ndarray, TxTx: np.ndarray, TwTx: np.ndarray) -> None:  # pragma: no cover - compiled
    """The parts of a shift ``|(dx, du)|^2`` in the reduced stages of a run of stages, for ``du
    = K0 dx + Z dw`` (``K0`` (g, nu, nx), ``Z`` (g, nu, nw)): ``TxTx = I + K0'K0`` (g, nx, nx)
    and the first ``nw`` rows of ``TwTx = Z'K0`` (g, W, nx)."""
    g, nx = K0.shape[0], K0.shape[2]
    nw = Z.shape[2]
    for j in prange(g):
        K = K0[j]
        T = K.T @ K
        for a in range(nx):
            T[a, a] += 1.0
        TxTx[j] = T
        if nw:
            TwTx[j, :nw] = Z[j].T @ K

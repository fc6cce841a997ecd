"""The sequential parts of the batched Riccati recursion (:mod:`roloma.solve.riccati_fast`),
compiled with numba.

What is left sequential once the row splits and reduced Hessians are batched over stages is
the cost-to-go recursion and, for every right-hand side, one backward and one forward sweep:
six to ten products of blocks 48 wide per stage, and a Cholesky factorization of the free
controls' reduced Hessian (6-32 wide on the wheel). From Python each of those is a NumPy call
of about a microsecond whatever its size, ten thousand of them per Newton step; here they are
one compiled loop per sweep (the products of whole blocks still by BLAS, through numba).

The per-stage work around them is compiled too, one loop per group of stages that share their
rows' shape (:class:`~roloma.solve.riccati_fast.FastRiccati`'s groups): the rows' kinds, the
stages' rows with the next stages' state rows pushed through the dynamics, and the pivots
(:func:`row_kinds`, :func:`stage_rows`, :func:`pivot_columns`), the right inverse and null-space
basis of each stage's rows (:func:`block_split`, :func:`assemble_splits`, from the QR
factorizations NumPy batches), the reduced stages (:func:`reduce_stages`, over the nonzeros of
the Hessians' control rows: :func:`control_pattern`) and the parts of a shift
(:func:`shift_parts`), and per right-hand side the particular controls with the reduced
right-hand sides (:func:`affine_stages`) and, after the sweeps, the controls' steps with the
rows' multipliers (:func:`recover_stages`). The condensed inequality rows are added to the
Hessians by :func:`condensed_add`.

All stages share one layout: ``nx`` states, ``nu`` controls and ``W`` free controls (the
null-space dimension) *padded* to the largest over the stages. A stage with ``nw < W`` free
controls has zero columns in ``Bt`` and ``Z``, zero rows in ``Ht_wx``, and an identity block on
its padding in ``Ht_ww``: the padded free controls then have the step 0 and change no other
number of the recursion (a Cholesky factorization of ``[[Q, 0], [0, I]]`` is ``[[L, 0], [0,
I]]``).

The Cholesky factorization is the inertia test (:class:`~roloma.solve.riccati.InertiaError`):
a pivot that is not positive (or is NaN) fails it, as LAPACK's ``dpotrf`` does.
"""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True)
def _cholesky(M: np.ndarray) -> bool:  # pragma: no cover - compiled
    """``M``'s lower Cholesky factor in place (its upper triangle is left as it was); False if a
    pivot is not positive."""
    n = M.shape[0]
    for j in range(n):
        s = M[j, j]
        for p in range(j):
            s -= M[j, p] * M[j, p]
        if not s > 0.0:
            return False
        d = np.sqrt(s)
        M[j, j] = d
        for i in range(j + 1, n):
            t = M[i, j]
            for p in range(j):
                t -= M[i, p] * M[j, p]
            M[i, j] = t / d
    return True


@njit(cache=True)
def _cho_solve(L: np.ndarray, R: np.ndarray) -> np.ndarray:  # pragma: no cover - compiled
    """``(L L')^-1 R`` for the lower factor ``L`` (n, n) and ``R`` (n, m), row by row (the
    columns of ``R`` contiguous; a vector as ``R`` (n, 1))."""
    n, m = R.shape
    X = R.copy()
    for i in range(n):  # L Y = R
        for p in range(i):
            f = L[i, p]
            for c in range(m):
                X[i, c] -= f * X[p, c]
        f = 1.0 / L[i, i]
        for c in range(m):
            X[i, c] *= f
    for i in range(n - 1, -1, -1):  # L' X = Y
        for p in range(i + 1, n):
            f = L[p, i]
            for c in range(m):
                X[i, c] -= f * X[p, c]
        f = 1.0 / L[i, i]
        for c in range(m):
            X[i, c] *= f
    return X


@njit(cache=True)
def factorize_stages(Ht_xx: np.ndarray, Ht_wx: np.ndarray, Ht_ww: np.ndarray, ZtZ: np.ndarray,
                     At: np.ndarray, Bt: np.ndarray, H_N: np.ndarray, extra: float,
                     TxTx: np.ndarray, TwTx: np.ndarray, P: np.ndarray, L: np.ndarray,
                     Kw: np.ndarray, Qwx: np.ndarray) -> int:  # pragma: no cover - compiled
    """The cost-to-go recursion over the stacked reduced stages (``Ht_xx`` (N, nx, nx), ``Ht_wx``
    (N, W, nx), ``Ht_ww`` and ``ZtZ`` (N, W, W), ``At`` (N, nx, nx), ``Bt`` (N, nx, W)), with the
    shift ``extra |(dx, du)|^2`` beyond the one already in them (``TxTx``, ``TwTx``: its other
    parts; ignored if ``extra`` is 0). Writes the cost-to-go Hessians ``P`` (N+1, nx, nx), the
    lower Cholesky factors ``L`` (N, W, W), the gains ``Kw`` (N, W, nx) and ``Qwx`` (N, W, nx);
    returns -1, or the stage whose reduced Hessian is not positive definite."""
    N, nx = At.shape[0], At.shape[1]
    W = Bt.shape[2]
    P[N] = H_N
    for k in range(N - 1, -1, -1):  # the sums in place: fewer temporaries per stage
        Pn = P[k + 1]
        PA = Pn @ At[k]
        Qxx = At[k].T @ PA
        Qxx += Ht_xx[k]
        if extra != 0.0:
            T = TxTx[k]
            for a in range(nx):
                for b in range(nx):
                    Qxx[a, b] += extra * T[a, b]
        if W:
            Qw = Bt[k].T @ PA
            Qw += Ht_wx[k]
            Qww = Bt[k].T @ (Pn @ Bt[k])
            Qww += Ht_ww[k]
            if extra != 0.0:
                Tw, ZZ = TwTx[k], ZtZ[k]
                for a in range(W):
                    for b in range(nx):
                        Qw[a, b] += extra * Tw[a, b]
                    for b in range(W):
                        Qww[a, b] += extra * ZZ[a, b]
            if not _cholesky(Qww):
                return k
            K = _cho_solve(Qww, Qw)  # the gain is -K
            Qxx -= Qw.T @ K
            L[k] = Qww
            Qwx[k] = Qw
            Kk = Kw[k]
            for a in range(W):
                for b in range(nx):
                    Kk[a, b] = -K[a, b]
        Pk = P[k]
        for a in range(nx):
            for b in range(nx):
                Pk[a, b] = 0.5 * (Qxx[a, b] + Qxx[b, a])
    return -1


@njit(cache=True)
def backward_sweep(P: np.ndarray, At: np.ndarray, Bt: np.ndarray, L: np.ndarray, Qwx: np.ndarray,
                   hx_t: np.ndarray, hw_t: np.ndarray, bt: np.ndarray, p_N: np.ndarray,
                   ps: np.ndarray, kw: np.ndarray) -> None:  # pragma: no cover - compiled
    """For one right-hand side of the reduced stages (``hx_t`` (N, nx), ``hw_t`` (N, W), ``bt``
    (N, nx)) and the terminal gradient ``p_N``: the cost-to-go gradients ``ps`` (N+1, nx) and
    the free controls' feedforward ``kw`` (N, W), written in place."""
    N = At.shape[0]
    W = Bt.shape[2]
    p = p_N.copy()
    ps[N] = p
    for k in range(N - 1, -1, -1):
        pb = P[k + 1] @ bt[k] + p
        qx = hx_t[k] + At[k].T @ pb
        if W:
            qw = hw_t[k] + Bt[k].T @ pb
            kk = -_cho_solve(L[k], qw.reshape(-1, 1))[:, 0]
            kw[k] = kk
            qx = qx + Qwx[k].T @ kk
        p = qx
        ps[k] = p


@njit(cache=True)
def forward_sweep(dx0: np.ndarray, At: np.ndarray, Bt: np.ndarray, bt: np.ndarray, Kw: np.ndarray,
                  kw: np.ndarray, DX: np.ndarray, DW: np.ndarray) -> None:  # pragma: no cover - compiled
    """The rollout of the reduced stages from ``dx0``: ``dw_k = Kw dx_k + kw``, ``dx_{k+1} = At
    dx_k + Bt dw_k + bt``, into ``DX`` (N+1, nx) and ``DW`` (N, W)."""
    N = At.shape[0]
    W = Bt.shape[2]
    dx = dx0.copy()
    DX[0] = dx
    for k in range(N):
        dx1 = At[k] @ dx + bt[k]
        if W:
            dw = Kw[k] @ dx + kw[k]
            DW[k] = dw
            dx1 = dx1 + Bt[k] @ dw
        dx = dx1
        DX[k + 1] = dx


@njit(cache=True)
def condensed_add(H: np.ndarray, data: np.ndarray, start: np.ndarray, cols: np.ndarray,
                  n_cols: np.ndarray, w: np.ndarray) -> None:  # pragma: no cover - compiled
    """``H_k += J_k' diag(w_k) J_k`` in place for every stage k, over the structural nonzeros
    only: slot s of stage k is a row with ``n_cols[k, s]`` nonzeros, in the columns ``cols[k,
    s, :n_cols[k, s]]`` with the values ``data[start[k, s]:][:n_cols[k, s]]`` (``H`` (K, nz,
    nz), ``start`` and ``n_cols`` (K, S), ``cols`` (K, S, width), ``w`` (K, S)). Each pair of
    columns is computed once and added to both triangles, so the sum is exactly symmetric."""
    K, S = start.shape
    for k in range(K):
        Hk = H[k]
        for s in range(S):
            n = n_cols[k, s]
            if n == 0 or w[k, s] == 0.0:
                continue
            o = start[k, s]
            c = cols[k, s]
            for a in range(n):
                ia = c[a]
                va = w[k, s] * data[o + a]
                Hk[ia, ia] += va * data[o + a]
                for b in range(a + 1, n):
                    ib = c[b]
                    v = va * data[o + b]
                    Hk[ia, ib] += v
                    Hk[ib, ia] += v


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


@njit(cache=True)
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
    for j in range(g):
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


@njit(cache=True)
def shift_parts(K0: np.ndarray, Z: np.ndarray, TxTx: np.ndarray, TwTx: np.ndarray) -> None:  # pragma: no cover - compiled
    """The parts of a shift ``|(dx, du)|^2`` in the reduced stages of a run of stages, for ``du
    = K0 dx + Z dw`` (``K0`` (g, nu, nx), ``Z`` (g, nu, nw)): ``TxTx = I + K0'K0`` (g, nx, nx)
    and the first ``nw`` rows of ``TwTx = Z'K0`` (g, W, nx)."""
    g, nx = K0.shape[0], K0.shape[2]
    nw = Z.shape[2]
    for j in range(g):
        K = K0[j]
        T = K.T @ K
        for a in range(nx):
            T[a, a] += 1.0
        TxTx[j] = T
        if nw:
            TwTx[j, :nw] = Z[j].T @ K


@njit(cache=True)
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
    for j in range(g):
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
def block_split(Q: np.ndarray, R: np.ndarray, rows: np.ndarray, cols: np.ndarray, col0: int,
                X2: np.ndarray, Z2: np.ndarray) -> None:  # pragma: no cover - compiled
    """One block of stacked rows' right inverse and null-space basis from the complete QR
    factorizations ``Q`` (g, n, n), ``R`` (g, n, m) of the block's transposed rows (``m`` rows
    ``rows`` by ``n`` columns ``cols`` of the pivot-free part): ``Q1 Lt^-T`` (``Q1`` = ``Q``'s
    first ``m`` columns, ``Lt`` = ``R``'s leading upper triangle, which must have no zero on its
    diagonal) into ``X2[:, cols, rows]``, ``Q``'s other columns into ``Z2[:, cols, col0:]``, by
    back substitution, all of ``Q1``'s rows at once (:meth:`roloma.solve.riccati_fast.FastRiccati._split_blocks`)."""
    g, n = Q.shape[0], Q.shape[1]
    m = rows.size
    Yt = np.empty((m, n))  # (Q1 Lt^-T)' = Lt^-1 Q1', a row at a time from the last
    for j in range(g):
        Qj, Rj = Q[j], R[j]
        for c in range(m - 1, -1, -1):
            Yc = Yt[c]
            for a in range(n):
                Yc[a] = Qj[a, c]
            for b in range(c + 1, m):
                f = Rj[c, b]
                Yb = Yt[b]
                for a in range(n):
                    Yc[a] -= f * Yb[a]
            f = Rj[c, c]
            for a in range(n):
                Yc[a] /= f
        for a in range(n):
            for b in range(m):
                X2[j, cols[a], rows[b]] = Yt[b, a]
            for c in range(n - m):
                Z2[j, cols[a], col0 + c] = Qj[a, m + c]


@njit(cache=True)
def affine_stages(k_first: int, X: np.ndarray, H: np.ndarray, K0: np.ndarray, Z: np.ndarray,
                  Bc: np.ndarray, cB: np.ndarray, Cn: np.ndarray, ctrl: np.ndarray,
                  state_next: np.ndarray, h: np.ndarray, e: np.ndarray, b: np.ndarray, d: float,
                  k0: np.ndarray, hx_t: np.ndarray, hw_t: np.ndarray,
                  bt: np.ndarray) -> None:  # pragma: no cover - compiled
    """The right-hand side of the reduced stages for a run of consecutive stages ``k_first,
    ...`` (a group of :class:`roloma.solve.riccati_fast.FastRiccati`; its ``X``, ``H``, ``K0``,
    ``Z``, ``Bc``, ``cB``, ``Cn``, ``ctrl``, ``state_next``), from the stacked right-hand sides of
    all stages ``h`` (N+1, nz; stage N's first nx), ``e`` (N+1, rows; padded) and ``b`` (N,
    nx): the stage's rows ``E = (e_k[ctrl], Cn b_k + e_{k+1}[state_next])``, the particular
    control ``k0 = -X E``, and with ``hu = h_u + Huu k0 + d k0``: ``hx_t = h_x + Hux'k0 +
    K0'hu``, ``hw_t = Z'hu`` (its first ``nw`` entries), ``bt = b + B k0`` (``B``'s columns
    ``cB``), written at rows ``k_first + j`` of the stacked outputs."""
    g, nu, r = X.shape
    nx = K0.shape[2]
    nw = Z.shape[2]
    mc, ms = ctrl.size, state_next.size
    for j in range(g):
        k = k_first + j
        E = np.empty(r)
        for a in range(mc):
            E[a] = e[k, ctrl[a]]
        if ms:
            pb = Cn[j] @ b[k]
            for a in range(ms):
                E[mc + a] = pb[a] + e[k + 1, state_next[a]]
        K = -(X[j] @ E)
        Hu = H[j][nx:]  # (nu, nz): [Hux, Huu]
        t = Hu.T @ K  # (nz,): [Hux'K, Huu K] (Huu symmetric)
        hu = np.empty(nu)
        for i in range(nu):
            hu[i] = h[k, nx + i] + t[nx + i] + d * K[i]
        hx = K0[j].T @ hu
        for i in range(nx):
            hx_t[k, i] = h[k, i] + t[i] + hx[i]
        if nw:
            hw = Z[j].T @ hu
            for i in range(nw):
                hw_t[k, i] = hw[i]
        for i in range(nx):
            bt[k, i] = b[k, i]
        if cB.size:
            Kb = np.empty(cB.size)
            for i in range(cB.size):
                Kb[i] = K[cB[i]]
            bk = Bc[j] @ Kb
            for i in range(nx):
                bt[k, i] += bk[i]
        k0[k] = K


@njit(cache=True)
def recover_stages(k_first: int, X: np.ndarray, H: np.ndarray, K0: np.ndarray, Z: np.ndarray,
                   Bc: np.ndarray, cB: np.ndarray, Cn: np.ndarray, ctrl: np.ndarray,
                   state_next: np.ndarray, h: np.ndarray, d: float, k0: np.ndarray, P: np.ndarray,
                   ps: np.ndarray, DX: np.ndarray, DW: np.ndarray, DU: np.ndarray,
                   nu_pad: np.ndarray, pi: np.ndarray) -> None:  # pragma: no cover - compiled
    """The controls' step, the rows' and the dynamics' multipliers of a run of consecutive stages
    (the arguments as :func:`affine_stages`'s) from the sweeps' ``DX`` (N+1, nx), ``DW`` (N, W),
    the cost-to-go ``P`` (N+1, nx, nx) and its gradients ``ps`` (N+1, nx): ``du = K0 dx + k0 +
    Z dw``; with the cost-to-go's gradient ``G = P_{k+1} dx_{k+1} + p_{k+1}``, the stationarity
    in ``du`` ``s = Hux dx + Huu du + d du + h_u + B'G`` gives the rows' multipliers ``alpha =
    -X's`` (into ``nu_pad``: the control rows at stage k, the pushed state rows at k+1) and
    ``pi_k = G + Cn' alpha_state``."""
    g, nu, r = X.shape
    nx = K0.shape[2]
    nw = Z.shape[2]
    mc, ms = ctrl.size, state_next.size
    nz = nx + nu
    for j in range(g):
        k = k_first + j
        du = K0[j] @ DX[k]
        if nw:
            du += Z[j] @ np.ascontiguousarray(DW[k, :nw])
        for i in range(nu):
            du[i] += k0[k, i]
        DU[k] = du
        G = P[k + 1] @ DX[k + 1]
        for i in range(nx):
            G[i] += ps[k + 1, i]
        z = np.empty(nz)
        for i in range(nx):
            z[i] = DX[k, i]
        for i in range(nu):
            z[nx + i] = du[i]
        stat = H[j][nx:] @ z
        for i in range(nu):
            stat[i] += d * du[i] + h[k, nx + i]
        if cB.size:
            bg = Bc[j].T @ G
            for i in range(cB.size):
                stat[cB[i]] += bg[i]
        alpha = -(X[j].T @ stat)
        for a in range(mc):
            nu_pad[k, ctrl[a]] = alpha[a]
        if ms:
            gam = np.ascontiguousarray(alpha[mc:])
            for a in range(ms):
                nu_pad[k + 1, state_next[a]] = gam[a]
            G += Cn[j].T @ gam
        pi[k] = G


@njit(cache=True)
def stage_rows(C: np.ndarray, A: np.ndarray, B: np.ndarray, ks: np.ndarray, ctrl: np.ndarray,
               state_next: np.ndarray, nx: int, cB: np.ndarray, Du: np.ndarray, Cx: np.ndarray,
               Cn: np.ndarray) -> None:  # pragma: no cover - compiled
    """The rows ``Du du + Cx dx`` of stages ``ks`` (g,) from the stacked padded rows ``C`` (N+1,
    rows, nz) and dynamics ``A`` (N, nx, nx), ``B`` (N, nx, nu): first the stage's control rows
    ``ctrl``, then the next stage's state rows ``state_next`` pushed through the dynamics
    (``Cn = C[k+1, state_next, :nx]``, written too: ``Du = Cn B``, ``Cx = Cn A``, ``B``'s nonzero
    columns ``cB`` only; its other columns of ``Du`` 0). Writes ``Du`` (g, mc + ms, nu), ``Cx``
    (g, mc + ms, nx) and ``Cn`` (g, ms, nx)."""
    g = ks.size
    mc, ms = ctrl.size, state_next.size
    nu = Du.shape[2]
    for j in range(g):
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


@njit(cache=True)
def row_kinds(C: np.ndarray, n_rows: np.ndarray, nx: int, N: int, out: np.ndarray) -> None:  # pragma: no cover - compiled
    """Each padded row's kind into ``out`` (N+1, rows) (int8), for the stacked rows ``C`` (N+1,
    rows, nz) of which stage k's first ``n_rows[k]`` are valid: 3 a control row (a nonzero in
    the columns from ``nx`` on, at a stage before ``N``), 1 a state row (every valid row of
    stage ``N``), 0 padding (:meth:`roloma.solve.riccati_fast.FastRiccati.prepare`)."""
    K, m, nz = C.shape
    for k in range(K):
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


@njit(cache=True)
def pivot_columns(D: np.ndarray, B: np.ndarray, rtol: float, out: np.ndarray) -> None:  # pragma: no cover - compiled
    """Per stage and control row of ``D`` (g, m, nu), its pivot column or -1 into ``out`` (g,
    m): the first column with one nonzero in ``D`` (in that row), none in the dynamics ``B``
    (g, nx, nu), whose entry is at least ``rtol`` of its row's largest magnitude
    (:func:`roloma.solve.riccati_fast._pivots`)."""
    g, m, nu = D.shape
    nx = B.shape[1]
    in_b = np.empty(nu, dtype=np.bool_)
    count = np.empty(nu, dtype=np.int64)
    row = np.empty(nu, dtype=np.int64)
    rowmax = np.empty(m)
    for j in range(g):  # every array read along its rows
        Dj, Bj = D[j], B[j]
        in_b[:] = False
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


def _signatures() -> dict[str, tuple]:
    """The one argument signature each kernel is called with (C-contiguous float64 blocks,
    int64 indices, float64 scalars), as the Riccati solver passes them."""
    from numba import types

    f3, f2, f1 = (types.Array(types.float64, n, "C") for n in (3, 2, 1))
    i3, i2, i1 = (types.Array(types.int64, n, "C") for n in (3, 2, 1))
    f, i = types.float64, types.int64
    return {
        "factorize_stages": (f3, f3, f3, f3, f3, f3, f2, f, f3, f3, f3, f3, f3, f3),
        "backward_sweep": (f3, f3, f3, f3, f3, f2, f2, f2, f1, f2, f2),
        "forward_sweep": (f1, f3, f3, f2, f3, f2, f2, f2),
        "condensed_add": (f3, f1, i2, i3, i2, f2),
        "control_pattern": (f3, i),
        "reduce_stages": (f3, f3, f3, i1, f3, f3, f3, f3, f, i1, i1, i1, i1, f3, f3, f3, f3, f3, f3),
        "stage_rows": (f3, f3, f3, i1, i1, i1, i, i1, f3, f3, f3),
        "row_kinds": (f3, i1, i, i, types.Array(types.int8, 2, "C")),
        "pivot_columns": (f3, f3, f, i2),
        "block_split": (f3, f3, i1, i1, i, f3, f3),
        "shift_parts": (f3, f3, f3, f3),
        "assemble_splits": (f3, i1, i1, i1, i1, f3, f3, f3, f3, f3),
        "affine_stages": (i, f3, f3, f3, f3, f3, i1, f3, i1, i1, f2, f2, f2, f, f2, f2, f2, f2),
        "recover_stages": (i, f3, f3, f3, f3, f3, i1, f3, i1, i1, f2, f, f2, f3, f2, f2, f2, f2, f2, f2),
    }


def warm() -> list[str]:
    """Compile every kernel for its signature (:func:`_signatures`) into numba's cache beside
    this module, so that the first Riccati solve loads them instead of compiling (~25 s once).
    ``make install`` runs it (``python -m roloma.solve.riccati_kernels``); a kernel called with
    other types still compiles on first use. Returns the kernels' names."""
    names = []
    for name, sig in _signatures().items():
        globals()[name].compile(sig)
        names.append(name)
    return names


if __name__ == "__main__":
    import time

    t0 = time.perf_counter()
    done = warm()
    print(f"roloma: the Riccati solver's {len(done)} numba kernels compiled or loaded from their cache in "
          f"{time.perf_counter() - t0:.1f} s")

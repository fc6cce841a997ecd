"""The sequential parts of the batched Riccati recursion (:mod:`roloma.solve.riccati_fast`),
compiled with numba.

What is left sequential once the row splits and reduced Hessians are batched over stages is
the cost-to-go recursion and, for every right-hand side, one backward and one forward sweep:
six to ten products of blocks 48 wide per stage, and a Cholesky factorization of the free
controls' reduced Hessian (6-32 wide on the wheel). From Python each of those is a NumPy call
of about a microsecond whatever its size, ten thousand of them per Newton step; here they are
one compiled loop per sweep (the products of whole blocks still by BLAS, through numba).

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
    N = At.shape[0]
    W = Bt.shape[2]
    P[N] = H_N
    for k in range(N - 1, -1, -1):
        Pn = P[k + 1]
        PA = Pn @ At[k]
        Qxx = Ht_xx[k] + At[k].T @ PA
        if extra != 0.0:
            Qxx += extra * TxTx[k]
        if W:
            Qw = Ht_wx[k] + Bt[k].T @ PA
            Qww = Ht_ww[k] + Bt[k].T @ (Pn @ Bt[k])
            if extra != 0.0:
                Qw += extra * TwTx[k]
                Qww += extra * ZtZ[k]
            if not _cholesky(Qww):
                return k
            K = -_cho_solve(Qww, Qw)
            Qxx += Qw.T @ K
            L[k] = Qww
            Kw[k] = K
            Qwx[k] = Qw
        P[k] = 0.5 * (Qxx + Qxx.T)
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
def condensed_add(H: np.ndarray, Jp: np.ndarray, rows: np.ndarray, cols: np.ndarray,
                  n_cols: np.ndarray, w: np.ndarray) -> None:  # pragma: no cover - compiled
    """``H_k += J_k' diag(w_k) J_k`` in place for every stage k, over the structural nonzeros
    only: ``J_k``'s rows are ``Jp[k, rows[k, s]]`` for the slots s, each with its ``n_cols[k,
    s]`` nonzero columns ``cols[k, s, :n_cols[k, s]]`` (``H`` (K, nz, nz), ``Jp`` (K, m, nz),
    ``rows`` and ``n_cols`` (K, S), ``cols`` (K, S, width), ``w`` (K, S)). Each pair of columns
    is computed once and added to both triangles, so the sum is exactly symmetric."""
    K, S = rows.shape
    for k in range(K):
        Hk = H[k]
        for s in range(S):
            n = n_cols[k, s]
            if n == 0 or w[k, s] == 0.0:
                continue
            J = Jp[k, rows[k, s]]
            c = cols[k, s]
            for a in range(n):
                ia = c[a]
                va = w[k, s] * J[ia]
                Hk[ia, ia] += va * J[ia]
                for b in range(a + 1, n):
                    ib = c[b]
                    v = va * J[ib]
                    Hk[ia, ib] += v
                    Hk[ib, ia] += v


@njit(cache=True)
def reduce_stages(H: np.ndarray, A: np.ndarray, Bc: np.ndarray, cB: np.ndarray, X: np.ndarray,
                  Cx: np.ndarray, Z: np.ndarray, ZtZ: np.ndarray, d0: float, K0: np.ndarray,
                  Ht_xx: np.ndarray, Ht_wx: np.ndarray, Ht_ww: np.ndarray, At: np.ndarray,
                  Bt: np.ndarray) -> None:  # pragma: no cover - compiled
    """The reduced stages of a run of consecutive stages, one stage at a time while its blocks
    are in cache: ``K0 = -X Cx``; with ``F = Hux + (Huu + d0 I) K0``: ``Ht_xx = Hxx + d0 I +
    Hux'K0 + K0'F``, ``Ht_wx = Z'F``, ``Ht_ww = Z'Huu Z + d0 Z'Z``; ``At = A + B K0``, ``Bt = B
    Z`` (``B``'s nonzero columns ``cB`` only, ``Bc``). ``H`` (g, nz, nz), ``A`` (g, nx, nx),
    ``X`` (g, nu, r), ``Cx`` (g, r, nx), ``Z`` (g, nu, nw), ``ZtZ`` (g, nw, nw); written: ``K0``
    (g, nu, nx), ``Ht_xx``, ``At`` (g, nx, nx), the first ``nw`` rows of ``Ht_wx`` (g, W, nx),
    the leading ``nw x nw`` block of ``Ht_ww`` (g, W, W) and the first ``nw`` columns of ``Bt``
    (g, nx, W)."""
    g = H.shape[0]
    nx = A.shape[1]
    nw = Z.shape[2]
    for j in range(g):
        Hj = H[j]
        Hux = np.ascontiguousarray(Hj[nx:, :nx])
        Huu = np.ascontiguousarray(Hj[nx:, nx:])
        K = -(X[j] @ Cx[j])
        F = Huu @ K + Hux
        if d0 != 0.0:
            F += d0 * K
        T = Hux.T @ K + K.T @ F
        for a in range(nx):
            for b in range(nx):
                T[a, b] += Hj[a, b]
            T[a, a] += d0
        Ht_xx[j] = T
        K0[j] = K
        Zj = Z[j]
        if nw:
            Ww = Zj.T @ (Huu @ Zj)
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


def _signatures() -> dict[str, tuple]:
    """The one argument signature each kernel is called with (C-contiguous float64 blocks,
    int64 indices, float64 scalars), as the Riccati solver passes them."""
    from numba import types

    f3, f2, f1 = (types.Array(types.float64, n, "C") for n in (3, 2, 1))
    i3, i2, i1 = (types.Array(types.int64, n, "C") for n in (3, 2, 1))
    f = types.float64
    return {
        "factorize_stages": (f3, f3, f3, f3, f3, f3, f2, f, f3, f3, f3, f3, f3, f3),
        "backward_sweep": (f3, f3, f3, f3, f3, f2, f2, f2, f1, f2, f2),
        "forward_sweep": (f1, f3, f3, f2, f3, f2, f2, f2),
        "condensed_add": (f3, f3, i2, i3, i2, f2),
        "reduce_stages": (f3, f3, f3, i1, f3, f3, f3, f3, f, f3, f3, f3, f3, f3, f3),
    }


def warm() -> list[str]:
    """Compile every kernel for its signature (:func:`_signatures`) into numba's cache beside
    this module, so that the first Riccati solve loads them instead of compiling (~12 s once).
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

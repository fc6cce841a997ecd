"""The sequential parts of the batched Riccati recursion (:mod:`roloma.solve.riccati_fast`),
compiled with numba.

What is left sequential once the row splits and reduced Hessians are batched over stages is
the cost-to-go recursion and, for every right-hand side, one backward and one forward sweep:
six to ten products of blocks 48 wide per stage, and a Cholesky factorization of the free
controls' reduced Hessian (6-32 wide on the wheel). From Python each of those is a NumPy call
of about a microsecond whatever its size, ten thousand of them per Newton step; here they are
one compiled loop per sweep (the products of whole blocks still by BLAS, through numba). When
the inertia correction's next shifts are likely needed, :func:`factorize_shifts` runs the
recursion for two of them at once, one per thread (each the same sequential computation).

The per-stage work around them is compiled too, one loop per group of stages that share their
rows' shape (:class:`~roloma.solve.riccati_fast.FastRiccati`'s groups): the row splits and the
reduced stages in :mod:`roloma.solve.riccati_split_kernels` (re-exported here, so that
:func:`warm` compiles every kernel), and here, per right-hand side, the particular controls with
the reduced right-hand sides (:func:`affine_stages`) and, after the sweeps, the controls' steps
with the rows' multipliers (:func:`recover_stages`). The condensed inequality rows are added to
the Hessians by :func:`condensed_add`, the blocks' compiled derivatives are called on their
instances by :func:`call_instances`, and their values scattered into the stage blocks by
:func:`scatter_values` (the Hessian, stage by stage) and :func:`take_into`. The per-stage
loops run on several threads
(:mod:`roloma.solve.stage_threads`).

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

import ctypes
import inspect
import multiprocessing
from concurrent.futures import ProcessPoolExecutor

import numpy as np
from numba import njit, prange

from ..cores import available_cores
from .ip_kernels import barrier_qualities  # noqa: F401
from .stage_threads import StageKernel, stage_kernel
from .riccati_split_kernels import (assemble_splits, block_split, control_pattern, pivot_columns,  # noqa: F401
                                    reduce_stages, row_kinds, shift_parts, stage_rows)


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


@stage_kernel
def factorize_shifts(Ht_xx: np.ndarray, Ht_wx: np.ndarray, Ht_ww: np.ndarray, ZtZ: np.ndarray,
                     At: np.ndarray, Bt: np.ndarray, H_N: np.ndarray, extra: np.ndarray,
                     TxTx: np.ndarray, TwTx: np.ndarray, P: np.ndarray, L: np.ndarray,
                     Kw: np.ndarray, Qwx: np.ndarray, bad: np.ndarray) -> None:  # pragma: no cover - compiled
    """:func:`factorize_stages` for several shifts at once, one recursion per thread: shift i
    (``H_N[i]``, ``extra[i]``) writes ``P[i]``, ``L[i]``, ``Kw[i]``, ``Qwx[i]`` and its result
    into ``bad[i]`` (the other arguments as :func:`factorize_stages`'s, shared). Each
    recursion is the same sequential computation as a call of :func:`factorize_stages`."""
    for i in prange(extra.size):
        bad[i] = factorize_stages(Ht_xx, Ht_wx, Ht_ww, ZtZ, At, Bt, H_N[i], extra[i], TxTx, TwTx, P[i], L[i],
                                  Kw[i], Qwx[i])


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


@stage_kernel
def condensed_add(H: np.ndarray, data: np.ndarray, start: np.ndarray, cols: np.ndarray,
                  n_cols: np.ndarray, w: np.ndarray) -> None:  # pragma: no cover - compiled
    """``H_k += J_k' diag(w_k) J_k`` in place for every stage k, over the structural nonzeros
    only: slot s of stage k is a row with ``n_cols[k, s]`` nonzeros, in the columns ``cols[k,
    s, :n_cols[k, s]]`` with the values ``data[start[k, s]:][:n_cols[k, s]]`` (``H`` (K, nz,
    nz), ``start`` and ``n_cols`` (K, S), ``cols`` (K, S, width), ``w`` (K, S)). Each pair of
    columns is computed once and added to both triangles, so the sum is exactly symmetric."""
    K, S = start.shape
    for k in prange(K):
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


@stage_kernel
def scatter_values(flat: np.ndarray, dest: np.ndarray, first: np.ndarray, vals: np.ndarray,
                   order: np.ndarray, stage_ptr: np.ndarray) -> None:  # pragma: no cover - compiled
    """``flat[dest[i]] = vals[i]`` where ``first[i]`` (the first value of its position), else
    ``flat[dest[i]] += vals[i]``, one stage at a time: stage k's entries are ``i = order[p]``
    for ``p`` in ``stage_ptr[k]:stage_ptr[k + 1]``, in the order of ``i`` (the sums of duplicate
    positions without clearing them first, each in the same order whichever thread runs the
    stage; :class:`~roloma.solve.stage_blocks.BlockEvaluation`'s Hessian)."""
    for k in prange(stage_ptr.size - 1):
        for p in range(stage_ptr[k], stage_ptr[k + 1]):
            i = order[p]
            if first[i]:
                flat[dest[i]] = vals[i]
            else:
                flat[dest[i]] += vals[i]


#: Entries per chunk of :func:`take_into`'s loop: a thread's share is contiguous chunks of this
#: many (the Jacobian's path rows at 50 Hz: ~60 chunks) [-].
TAKE_CHUNK = 8192


@stage_kernel
def take_into(out: np.ndarray, dest: np.ndarray, vals: np.ndarray, src: np.ndarray,
              scale: np.ndarray) -> None:  # pragma: no cover - compiled
    """``out[dest[i]] = vals[src[i]] * scale[i]`` for every ``i`` (``scale`` of size 0: no
    factor), in chunks of :data:`TAKE_CHUNK` over the threads (the positions ``dest``
    distinct)."""
    n = src.size
    chunk = TAKE_CHUNK
    scaled = scale.size > 0
    for c in prange((n + chunk - 1) // chunk):
        for i in range(c * chunk, min(n, (c + 1) * chunk)):
            v = vals[src[i]]
            out[dest[i]] = v * scale[i] if scaled else v


@stage_kernel
def call_instances(fn, K: int, args: np.ndarray, arg_step: np.ndarray, res: np.ndarray, res_step: np.ndarray,
                   sizes: np.ndarray) -> None:  # pragma: no cover - compiled
    """A compiled CasADi function ``fn`` (its C entry point ``int fn(const double** arg, double**
    res, long long* iw, double* w, int mem)``) called on ``K`` instances, as its ``map(K)``
    does: instance j reads input i at address ``args[i] + j * arg_step[i]`` and writes output o
    at ``res[o] + j * res_step[o]`` (bytes); ``sizes`` = the function's work sizes (``sz_arg,
    sz_res, sz_iw, sz_w``, from its ``_work`` entry point)."""
    n_in, n_out = args.size, res.size
    for j in prange(K):
        arg = np.zeros(max(sizes[0], n_in), dtype=np.uint64)
        out = np.zeros(max(sizes[1], n_out), dtype=np.uint64)
        iw = np.empty(max(sizes[2], 1), dtype=np.int64)
        w = np.empty(max(sizes[3], 1))
        for i in range(n_in):
            arg[i] = args[i] + j * arg_step[i]
        for o in range(n_out):
            out[o] = res[o] + j * res_step[o]
        fn(arg.ctypes, out.ctypes, iw.ctypes, w.ctypes, 0)


@stage_kernel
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
    for j in prange(g):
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


@stage_kernel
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
    for j in prange(g):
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


#: The C prototype of a compiled CasADi function's entry point (``casadi_int`` is 64 bits).
CASADI_ENTRY = ctypes.CFUNCTYPE(ctypes.c_int, ctypes.c_void_p, ctypes.c_void_p, ctypes.c_void_p, ctypes.c_void_p,
                                ctypes.c_int)


def casadi_entry_type():  # noqa: ANN201 - a numba type
    """numba's type of a :data:`CASADI_ENTRY` function (one compiled :func:`call_instances` for all)."""
    from numba.core.typing.ctypes_utils import make_function_type

    return make_function_type(CASADI_ENTRY(lambda *a: 0))


def _signatures() -> dict[str, tuple]:
    """The one argument signature each kernel is called with (C-contiguous float64 blocks,
    int64 indices, float64 scalars), as the Riccati solver passes them."""
    from numba import types

    f4, f3, f2, f1 = (types.Array(types.float64, n, "C") for n in (4, 3, 2, 1))
    i3, i2, i1 = (types.Array(types.int64, n, "C") for n in (3, 2, 1))
    f, i = types.float64, types.int64
    u1 = types.Array(types.uint64, 1, "C")
    return {
        "call_instances": (casadi_entry_type(), i, u1, i1, u1, i1, i1),
        "factorize_shifts": (f3, f3, f3, f3, f3, f3, f3, f1, f3, f3, f4, f4, f4, f4, i1),
        "backward_sweep": (f3, f3, f3, f3, f3, f2, f2, f2, f1, f2, f2),
        "forward_sweep": (f1, f3, f3, f2, f3, f2, f2, f2),
        "condensed_add": (f3, f1, i2, i3, i2, f2),
        "scatter_values": (f1, i1, types.Array(types.boolean, 1, "C"), f1, i1, i1),
        "take_into": (f1, i1, f1, i1, f1),
        "control_pattern": (f3, i),
        "reduce_stages": (f3, f3, f3, i1, f3, f3, f3, f3, f, i1, i1, i1, i1, f3, f3, f3, f3, f3, f3),
        "stage_rows": (f3, f3, f3, i1, i1, i1, i1, f3, f3, f3),
        "row_kinds": (f3, i1, i, types.Array(types.int8, 2, "C")),
        "pivot_columns": (f3, i, f3, f, i2),
        "block_split": (f3, i1, i1, i1, i1, i, f3, f3, f2, i),
        "shift_parts": (f3, f3, f3, f3),
        "assemble_splits": (f3, i1, i1, i1, i1, f3, f3, f3, f3, f3),
        "affine_stages": (i, f3, f3, f3, f3, f3, i1, f3, i1, i1, f2, f2, f2, f, f2, f2, f2, f2),
        "recover_stages": (i, f3, f3, f3, f3, f3, i1, f3, i1, i1, f2, f, f2, f3, f2, f2, f2, f2, f2, f2),
        "barrier_qualities": (f1, f1, f1, f1, f1, f1, f1, f, f, f, f, f1),
    }


def warm(workers: int | None = None) -> list[str]:
    """Compile every kernel for its signature (:func:`_signatures`) into numba's cache beside
    its module, so that the first Riccati solve loads them instead of compiling (~75 s one
    after the other on this project's 2-core machine, two kernels 15-18 s of it). ``make
    install`` runs it (``python -m roloma.solve.riccati_kernels``), on ``workers`` processes at
    once (default: the cores this process may use, at most :data:`MAX_WARM_WORKERS`; each
    process takes the next kernel, the longest source first); a kernel called with other types
    still compiles on first use. Returns the kernels' names."""
    names = sorted(_signatures(), key=lambda n: -_size(globals()[n]))
    n = max(1, min(workers or available_cores(), MAX_WARM_WORKERS, len(names)))
    if n == 1:
        for name in names:
            compile_kernel(name)
        return names
    with ProcessPoolExecutor(n, mp_context=multiprocessing.get_context("spawn")) as pool:
        list(pool.map(compile_kernel, names))  # re-raises a worker's error
    return names


#: At most this many processes compile the kernels at once (:func:`warm`) [-].
MAX_WARM_WORKERS = 4


def compile_kernel(name: str) -> str:
    """Compile the kernel ``name`` for its signature into numba's cache (one job of :func:`warm`)."""
    globals()[name].compile(_signatures()[name])
    return name


def _size(kernel: object) -> int:
    """A kernel's source length times its compiled forms (a :class:`StageKernel` has two): the
    order :func:`warm` hands them out in."""
    if isinstance(kernel, StageKernel):
        return 2 * len(inspect.getsource(kernel.__wrapped__))
    return len(inspect.getsource(kernel.py_func))


if __name__ == "__main__":
    import time

    t0 = time.perf_counter()
    done = warm()
    print(f"roloma: the Riccati solver's {len(done)} numba kernels compiled or loaded from their cache in "
          f"{time.perf_counter() - t0:.1f} s")

"""Dense stage blocks of a stage-wise problem's derivatives, for the Riccati interior point.

:class:`StageEvaluator` evaluates the global functions of :func:`roloma.solve.stage_functions.stage_functions`
(compiled per-block derivatives, rows in stage order) through zero-copy buffers and scatters
their nonzeros into padded dense arrays, one block per stage:

* ``Jg[k]`` (nx x nz): the gap rows ``x_{k+1} - F(x_k, u_k)`` of stage k over ``z_k``;
  their ``x_{k+1}`` part is the identity (checked once). They are stored negated, as the
  linearized dynamics ``dx_{k+1} = A[k] dx_k + B[k] du_k`` (``A = -Jg[:, :, :nx]``, ``B =
  -Jg[:, :, nx:]``), which the Newton steps take as they are (a negated copy of the whole was
  ~4 ms per Newton step at 50 Hz, the nonzeros a fraction of that); :attr:`StageEvaluator.Jg`
  assembles the blocks on demand;
* ``Jp[k]`` (mp x nz): the path rows of stage k over ``z_k`` (padded to the largest stage),
  kept as one sparse block-diagonal matrix (:attr:`StageEvaluator.Jp_csr`, rows ``k mp + r``,
  columns ``k nz + c``; :attr:`StageEvaluator.Jp` densifies it on demand): the padded blocks
  are ~13 % nonzero (Problem 3 of the wheel at 50 Hz: 30 MB dense, 4 MB of nonzeros), and
  every product over the dense blocks was one pass through memory (``Jp @ z`` over all stages
  4.6 ms against 0.6 ms; docs/perf-notes.md, session 2026-12-17 f);
* ``H[k]`` (nz x nz): the Lagrangian's Hessian over ``z_k`` (block diagonal by construction).

Stage k's variables ``z_k = (x_k, u_k)`` are the slice ``cols[k]`` of the decision vector ``y``;
the terminal stage has ``x_N`` only (its padding columns are masked).

:meth:`StageEvaluator.scale` makes it present a scaled problem (an objective factor and one
factor per row, the gap rows' staying 1): :meth:`StageEvaluator.gradient_scaling` gives
IPOPT's gradient-based factors, with which the Riccati interior point solves
(``SolverOptions.nlp_scaling_method``, as IPOPT does).
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np
from numpy.typing import NDArray
from scipy import sparse

from ..nlp.stagewise import StagewiseProblem
from .stage_blocks import BlockEvaluation
from .stage_functions import StageFunctions

Array = NDArray[np.float64]


class _Buffered:
    """A CasADi function evaluated into preallocated numpy arrays (no copies)."""

    def __init__(self, fun: ca.Function, n_in: int) -> None:
        self.fun = fun
        self.args = [np.zeros(fun.nnz_in(i)) for i in range(n_in)]
        self.outs = [np.zeros(fun.nnz_out(i)) for i in range(fun.n_out())]
        self.buf, self.trigger = fun.buffer()
        self.empty = [np.zeros(fun.nnz_in(i)) for i in range(n_in, fun.n_in())]
        for i, a in enumerate(self.args + self.empty):
            self.buf.set_arg(i, memoryview(a))
        for i, o in enumerate(self.outs):
            self.buf.set_res(i, memoryview(o))

    def __call__(self, *args: Array) -> list[Array]:
        for dst, src in zip(self.args, args):
            dst[:] = src
        self.trigger()
        return self.outs


@dataclass
class StageIndex:
    """Where each stage's variables and rows are in the global vectors."""

    N: int
    nx: int
    nu: int
    cols: NDArray[np.int64]  # (N+1, nz) indices into y (terminal: first nx valid)
    rows_gap: NDArray[np.int64]  # (N, nx) indices into g
    rows_path: NDArray[np.int64]  # (N+1, mp) indices into g, -1 = padding
    n_path: NDArray[np.int64]  # (N+1,) path rows per stage

    @property
    def nz(self) -> int:
        return self.nx + self.nu

    def stage_size(self, k: int) -> int:
        return self.nz if k < self.N else self.nx


def _stage_index(sw: StagewiseProblem, sf: StageFunctions) -> StageIndex:
    L = sw.layout
    N = sw.n_stages
    nx = sf.nx[0]
    nu = sf.nu[0]
    comps = [n for n, _ in L.stage]
    cols = np.zeros((N + 1, nx + nu), dtype=np.int64)
    for k in range(N):
        cols[k] = np.concatenate([L.indices(n, k) for n in comps])
    cols[N, :nx] = np.concatenate([L.indices(n, N) for n, _ in L.terminal])
    cols[N, nx:] = cols[N, 0]  # padding, masked
    mp = max(sf.ng)
    rows_gap = np.zeros((N, nx), dtype=np.int64)
    rows_path = -np.ones((N + 1, mp), dtype=np.int64)
    r = 0
    for k in range(N + 1):
        if k < N:
            rows_gap[k] = r + np.arange(nx)
            r += nx
        rows_path[k, :sf.ng[k]] = r + np.arange(sf.ng[k])
        r += sf.ng[k]
    return StageIndex(N, nx, nu, cols, rows_gap, rows_path, np.array(sf.ng))


class StageEvaluator:
    """Objective, rows, gradient, stage Jacobians and Hessians of a stage-wise problem."""

    def __init__(self, sw: StagewiseProblem, sf: StageFunctions) -> None:
        F = sf.functions
        self.ix = ix = _stage_index(sw, sf)
        self.ny = sw.layout.size
        self.ng = int(sf.lbg.shape[0])
        self.lbg, self.ubg = sf.lbg, sf.ubg
        self._f = _Buffered(F["nlp_f"], 1)
        self._g = _Buffered(F["nlp_g"], 1)
        self._grad = _Buffered(F["nlp_grad_f"], 1)
        self._blocks = BlockEvaluation(sf.parts)
        #: ``g``'s rows among the blocks' values (:meth:`BlockEvaluation.row_values`: the same
        #: numbers as ``nlp_g``, a permutation of them, on the stage threads), or None (then
        #: ``nlp_g``: the blocks are not compiled).
        rows = self._blocks.value_rows
        self._g_order = None
        if rows is not None and np.array_equal(np.sort(rows), np.arange(self.ng)):
            self._g_order = np.argsort(rows).astype(np.int64)
        N, nx, nz = ix.N, ix.nx, ix.nz
        mp = ix.rows_path.shape[1]
        stage_of_col = np.full(self.ny, -1, dtype=np.int64)
        local_col = np.zeros(self.ny, dtype=np.int64)
        for k in range(N + 1):
            n = ix.stage_size(k)
            stage_of_col[ix.cols[k, :n]] = k
            local_col[ix.cols[k, :n]] = np.arange(n)
        kind = np.zeros(self.ng, dtype=np.int64)  # 0 gap, 1 path
        stage_of_row = np.zeros(self.ng, dtype=np.int64)
        local_row = np.zeros(self.ng, dtype=np.int64)
        for k in range(N + 1):
            if k < N:
                stage_of_row[ix.rows_gap[k]] = k
                local_row[ix.rows_gap[k]] = np.arange(nx)
            rp = ix.rows_path[k, :ix.n_path[k]]
            kind[rp], stage_of_row[rp], local_row[rp] = 1, k, np.arange(rp.size)
        jr, jc = self._blocks.jac_rows, self._blocks.jac_cols
        rs, cs = stage_of_row[jr], stage_of_col[jc]
        same = rs == cs
        nxt = (kind[jr] == 0) & (cs == rs + 1)
        if not np.all(same | nxt):
            raise ValueError("a row couples stages other than through the gap's next state")
        gap = same & (kind[jr] == 0)
        path = same & (kind[jr] == 1)
        self._j_gap = np.flatnonzero(gap)
        on_x = local_col[jc[gap]] < nx  # the gap entries of A (on x_k) and of B (on u_k)
        self._j_a, self._j_b = self._j_gap[on_x], self._j_gap[~on_x]
        row_a = rs[gap] * nx + local_row[jr[gap]]
        self._j_a_dest = row_a[on_x] * nx + local_col[jc[gap]][on_x]
        self._j_b_dest = row_a[~on_x] * (nz - nx) + local_col[jc[gap]][~on_x] - nx
        self._j_path = np.flatnonzero(path)
        self._j_path_rows = jr[path]
        self._j_path_dest = (rs[path] * mp + local_row[jr[path]]) * nz + local_col[jc[path]]  # in Jp
        self._j_next = np.flatnonzero(nxt)
        self._j_next_ok = local_row[jr[nxt]] == local_col[jc[nxt]]
        hr, hc = self._blocks.hess_rows, self._blocks.hess_cols
        if np.any(stage_of_col[hr] != stage_of_col[hc]):
            raise ValueError("the Hessian couples stages")
        # each block's entry (r, c) written at (c, r), the same number (every block's Hessian is
        # symmetric), so that a block's entries, column by column, are written along rows
        self._h_dest = (stage_of_col[hc] * nz + local_col[hc]) * nz + local_col[hr]
        #: The flat positions in :attr:`H` of the Lagrangian Hessian's nonzeros (sorted).
        self.hessian_positions, first = np.unique(self._h_dest, return_index=True)
        self._h_first = np.zeros(self._h_dest.size, dtype=bool)
        self._h_first[first] = True  # the block that writes a position first sets it, the others add
        # the entries stage by stage, each stage's in their order (the threads' share of the scatter)
        h_stage = self._h_dest // (nz * nz)
        self._h_order = np.argsort(h_stage, kind="stable").astype(np.int64)
        self._h_stage_ptr = np.searchsorted(h_stage[self._h_order], np.arange(N + 2)).astype(np.int64)
        # every stage's variables in y (the terminal stage's padding left out), in stage order
        self._cols_used = np.arange(N * nz + nx)
        self._cols_flat = ix.cols.reshape(-1)[self._cols_used]
        self._cols_distinct = np.unique(self._cols_flat).size == self._cols_flat.size
        #: The linearized dynamics from the last :meth:`jacobian`: ``A`` (N, nx, nx) and ``B``
        #: (N, nx, nu), the gap rows' blocks negated (:attr:`Jg`).
        self.A, self.B = np.zeros((N, nx, nx)), np.zeros((N, nx, nz - nx))
        self._jp_shape = (N + 1, mp, nz)
        self.H = np.zeros((N + 1, nz, nz))
        #: Where :attr:`Jp` can be nonzero (the structural nonzeros of the path rows).
        self.Jp_pattern = np.zeros(self._jp_shape, dtype=bool)
        self.Jp_pattern.reshape(-1)[self._j_path_dest] = True
        # the path rows' nonzeros as one block-diagonal CSR matrix, in its row-major order
        dest = self._j_path_dest
        big_row = dest // nz  # k mp + r
        big_col = (dest // (mp * nz)) * nz + dest % nz  # k nz + c
        order = np.lexsort((big_col, big_row))
        self._j_path_csr = self._j_path[order]
        self._j_path_csr_pos = np.arange(order.size, dtype=np.int64)
        self._no_scale = np.zeros(0)
        self._j_path_csr_rows = self._j_path_rows[order]
        indptr = np.searchsorted(big_row[order], np.arange((N + 1) * mp + 1)).astype(np.int64)
        #: :attr:`Jp`'s nonzeros as a block-diagonal CSR matrix ((N+1) mp, (N+1) nz).
        self.Jp_csr = sparse.csr_matrix((np.zeros(order.size), big_col[order], indptr),
                                        shape=((N + 1) * mp, (N + 1) * nz))
        self._Jp_csr_t = self.Jp_csr.T  # a CSC view sharing the data
        self._lbg0, self._ubg0 = self.lbg, self.ubg
        #: The factor of the objective and of every row in the problem solved (:meth:`scale`).
        self.obj_scale = 1.0
        self.row_scale: Array | None = None
        self._j_path_csr_scale: Array | None = None

    def scale(self, obj: float, rows: Array) -> None:
        """From now on, present the scaled problem ``min obj f(y) s.t. rows lbg <= rows g(y) <=
        rows ubg`` (IPOPT's ``nlp_scaling_method gradient-based``): values, derivatives and
        bounds. The gap rows keep the factor 1 (their ``x_{k+1}`` part stays the identity).

        Raises:
            ValueError: A gap row's factor is not 1, or a factor is not positive.
        """
        rows = np.asarray(rows, dtype=float)
        if rows.shape != (self.ng,) or np.any(rows <= 0.0) or not obj > 0.0:
            raise ValueError("scaling factors must be positive, one per row")
        if np.any(rows[self.ix.rows_gap] != 1.0):
            raise ValueError("the gap rows must keep the scaling factor 1")
        self.obj_scale, self.row_scale = float(obj), rows
        self.lbg, self.ubg = self._lbg0 * rows, self._ubg0 * rows
        self._j_path_csr_scale = rows[self._j_path_csr_rows]

    def unscaled_multipliers(self, lam: Array) -> Array:
        """The row multipliers of the unscaled problem from those ``lam`` of the one presented
        (:meth:`scale`)."""
        return (lam * self.row_scale if self.row_scale is not None else lam) / self.obj_scale

    def gradient_scaling(self, y: Array, max_gradient: float = 100.0, min_value: float = 1e-8) -> tuple[float, Array]:
        """IPOPT's gradient-based factors at ``y``: ``min(1, max_gradient / |grad|_inf)`` for the
        objective and for every row (at least ``min_value``; the gap rows keep 1), of the
        unscaled functions."""
        vals = self._blocks.jacobian_values(y)
        rowmax = np.zeros(self.ng)
        np.maximum.at(rowmax, self._blocks.jac_rows, np.abs(vals))
        rows = np.clip(max_gradient / np.maximum(rowmax, 1e-300), min_value, 1.0)
        rows[self.ix.rows_gap] = 1.0
        gmax = float(np.max(np.abs(self._grad(y)[0]), initial=0.0))
        obj = float(np.clip(max_gradient / gmax, min_value, 1.0)) if gmax > 0 else 1.0
        return obj, rows

    def f(self, y: Array) -> float:
        return self.obj_scale * float(self._f(y)[0][0])

    def _rows(self, y: Array) -> Array:
        """``g(y)`` of the unscaled problem (a new array)."""
        if self._g_order is None:
            return self._g(y)[0].copy()
        return self._blocks.row_values(y)[self._g_order]

    def g(self, y: Array) -> Array:
        g = self._rows(y)
        return g * self.row_scale if self.row_scale is not None else g

    def grad_f(self, y: Array) -> Array:
        grad = self._grad(y)[0]
        return grad * self.obj_scale if self.obj_scale != 1.0 else grad.copy()

    def jacobian(self, y: Array) -> Array:
        """Fill :attr:`A`, :attr:`B` and :attr:`Jp`; returns ``g(y)``."""
        # the blocks' inputs gathered once for both (the rows' values gather them, when compiled)
        g, vals = self._rows(y), self._blocks.jacobian_values(y, gathered=self._g_order is not None)
        if not np.allclose(vals[self._j_next], np.where(self._j_next_ok, 1.0, 0.0)):
            raise ValueError("a gap row's next-state part is not the identity")
        self.A.reshape(-1)[self._j_a_dest] = -vals[self._j_a]
        self.B.reshape(-1)[self._j_b_dest] = -vals[self._j_b]
        from .riccati_kernels import take_into  # numba loads with the first Riccati solve

        scale = self._j_path_csr_scale if self.row_scale is not None else self._no_scale
        take_into(self.Jp_csr.data, self._j_path_csr_pos, vals, self._j_path_csr, scale)
        return g if self.row_scale is None else g * self.row_scale

    @property
    def Jg(self) -> Array:
        """The gap rows' stage blocks (N, nx, nz) from the last :meth:`jacobian`, ``-[A B]`` (a
        new array per call; the solver itself uses :attr:`A` and :attr:`B`)."""
        return -np.concatenate((self.A, self.B), axis=2)

    @property
    def Jp(self) -> Array:
        """The path rows' stage blocks (N+1, mp, nz) from the last :meth:`jacobian`, densified
        from :attr:`Jp_csr` (a new array per call; the solver itself uses the sparse form)."""
        out = np.zeros(self._jp_shape)
        _, mp, nz = self._jp_shape
        coo = self.Jp_csr.tocoo()
        out[coo.row // mp, coo.row % mp, coo.col % nz] = coo.data
        return out

    def path_times(self, Z: Array) -> Array:
        """``Jp[k] @ Z[k]`` for every stage (``Z`` (N+1, nz)), from the last :meth:`jacobian`:
        (N+1, mp)."""
        return (self.Jp_csr @ Z.reshape(-1)).reshape(self._jp_shape[:2])

    def path_t_times(self, V: Array) -> Array:
        """``Jp[k]' @ V[k]`` for every stage (``V`` (N+1, mp)), from the last :meth:`jacobian`:
        (N+1, nz)."""
        return (self._Jp_csr_t @ V.reshape(-1)).reshape(self._jp_shape[0], self._jp_shape[2])

    def hessian(self, y: Array, lam_f: float, lam_g: Array, out: Array | None = None,
                clear: NDArray[np.int64] | None = None) -> None:
        """Fill :attr:`H` (or ``out``, of its shape) with the Hessian of ``lam_f f + lam_g' g`` at
        ``y`` (of the scaled functions): its nonzeros at :attr:`hessian_positions`, after setting
        the flat positions ``clear`` to 0 (where a caller added to ``out`` outside the Hessian's
        pattern since the last call); every other entry is left as it is.

        Raises:
            ValueError: ``out`` is not a C-contiguous array of :attr:`H`'s shape (its flat view
                would be a copy, and the Hessian lost).
        """
        if out is not None and (out.shape != self.H.shape or not out.flags.c_contiguous):
            raise ValueError(f"out must be C-contiguous of shape {self.H.shape}, not {out.shape}")
        lam_f = lam_f * self.obj_scale
        if self.row_scale is not None:
            lam_g = lam_g * self.row_scale
        vals = self._blocks.hessian_values(y, lam_f, lam_g)
        flat = (self.H if out is None else out).reshape(-1)
        if clear is not None:
            flat[clear] = 0.0
        from .riccati_kernels import scatter_values  # numba loads with the first Riccati solve

        scatter_values(flat, self._h_dest, self._h_first, vals, self._h_order, self._h_stage_ptr)

    def jt(self, lam_g: Array) -> Array:
        """``J(y)' lam_g`` from the last :meth:`jacobian` (gap rows' identity included)."""
        ix = self.ix
        out = np.zeros(self.ny)
        lg = lam_g[ix.rows_gap]  # (N, nx)
        lp = np.where(ix.rows_path >= 0, lam_g[np.maximum(ix.rows_path, 0)], 0.0)  # (N+1, mp)
        contrib = self.path_t_times(lp)
        nx = ix.nx  # Jg = -[A B]
        contrib[:ix.N, :nx] -= (lg[:, None, :] @ self.A)[:, 0, :]
        contrib[:ix.N, nx:] -= (lg[:, None, :] @ self.B)[:, 0, :]
        contrib[1:, :ix.nx] += lg  # the identity on x_{k+1}
        if self._cols_distinct:  # every variable in one stage: a scatter (np.add.at is ~10x slower)
            out[self._cols_flat] = contrib.reshape(-1)[self._cols_used]
        else:
            np.add.at(out, self._cols_flat, contrib.reshape(-1)[self._cols_used])
        return out

"""A stage-wise problem's row blocks and costs evaluated one mapped function at a time.

:class:`BlockEvaluation` calls the mapped, compiled functions of
:attr:`~roloma.solve.stage_functions.StageFunctions.parts` through buffers bound once (inputs
gathered from ``y`` and the row multipliers by one ``np.take`` per block, outputs written
in place), and returns their nonzeros in one raw vector per derivative, with every entry's row
and column in the problem: the Jacobian's each once, the Hessian's one entry per block that
has it (the Lagrangian's Hessian is their sum). :class:`~roloma.solve.stage_eval.StageEvaluator`
scatters those straight into its stage blocks. The global functions ``nlp_jac_g`` and
``nlp_hess_l`` compute the same numbers, then gather and scatter them through sparse products
of their own: on Problem 3 of the wheel at 50 Hz those cost about as much as the compiled
blocks (the Hessian 21 ms, its blocks 13 ms; docs/perf-notes.md, session 2026-12-17 i).
"""

from __future__ import annotations

from collections.abc import Callable

import casadi as ca
import numpy as np
from numpy.typing import NDArray

from .stage_functions import BlockPart

Array = NDArray[np.float64]
Index = NDArray[np.int64]


class _Call:
    """A CasADi function bound to arrays: its inputs and outputs are read and written in place."""

    def __init__(self, fun: ca.Function, args: list[Array], outs: list[Array]) -> None:
        self.buf, self.trigger = fun.buffer()
        self.keep = (args, outs)  # the buffers hold raw pointers: keep the arrays alive
        for i, a in enumerate(args):
            self.buf.set_arg(i, memoryview(a))
        for i, o in enumerate(outs):
            self.buf.set_res(i, memoryview(o))


class _Inputs:
    """One block's input buffers (its variables ``z``, its constants, its rows' multipliers
    ``mu``; a cost has none) and where they come from, shared by its Jacobian and Hessian."""

    def __init__(self, p: BlockPart) -> None:
        self.z_idx = _columns(p.index)
        self.z = np.zeros(self.z_idx.size)
        self.params = _columns(p.params).astype(float)
        self.mu_idx = None if p.is_cost else _columns(p.rows)
        self.mu = None if self.mu_idx is None else np.zeros(self.mu_idx.size)

    def gather(self, y: Array, lam_g: Array | None = None) -> None:
        np.take(y, self.z_idx, out=self.z)
        if lam_g is not None and self.mu_idx is not None:
            np.take(lam_g, self.mu_idx, out=self.mu)


def _columns(a: NDArray) -> NDArray:
    """``a`` (n, K) flattened instance by instance (CasADi's column-major order), contiguous."""
    return np.ascontiguousarray(np.asarray(a).flatten(order="F"))


def _entries(parts: list[BlockPart], of: Callable[[BlockPart], Index]) -> Index:
    """``of(p)`` (n, K) of every part, flattened instance by instance and concatenated."""
    return np.concatenate([_columns(of(p)) for p in parts] or [np.zeros(0, dtype=np.int64)])


class BlockEvaluation:
    """The Jacobian and Hessian nonzeros of a stage-wise problem's blocks, evaluated directly.

    Attributes:
        jac_rows, jac_cols: Row in ``g`` and column in ``y`` of every entry of
            :meth:`jacobian_values` (each nonzero of the rows' Jacobian once).
        hess_rows, hess_cols: Row and column in ``y`` of every entry of :meth:`hessian_values`
            (both triangles; a position several blocks share appears once per block).
    """

    def __init__(self, parts: list[BlockPart]) -> None:
        rows_parts = [p for p in parts if not p.is_cost]
        hess_parts = [p for p in parts if p.lag is not None]
        n_jac = [p.jac_rows.size * p.index.shape[1] for p in rows_parts]
        n_hess = [p.hess_rows.size * p.index.shape[1] for p in hess_parts]
        self._jac = np.zeros(sum(n_jac))
        self._hess = np.zeros(sum(n_hess))
        self.jac_rows = _entries(rows_parts, lambda p: p.rows[p.jac_rows, :])
        self.jac_cols = _entries(rows_parts, lambda p: p.index[p.jac_cols, :])
        self.hess_rows = _entries(hess_parts, lambda p: p.index[p.hess_rows, :])
        self.hess_cols = _entries(hess_parts, lambda p: p.index[p.hess_cols, :])
        inputs = {id(p): _Inputs(p) for p in parts}
        self._jac_calls: list[tuple[_Inputs, _Call]] = []
        self._hess_calls: list[tuple[_Inputs, _Call]] = []
        self._cost_slices: list[slice] = []
        at = 0
        for p, n in zip(rows_parts, n_jac):
            x = inputs[id(p)]
            self._jac_calls.append((x, _Call(p.jac, [x.z, x.params], [self._jac[at:at + n]])))
            at += n
        at = 0
        for p, n in zip(hess_parts, n_hess):
            x = inputs[id(p)]
            grad = np.zeros(p.index.size)  # the Lagrangian's gradient: not used here
            args = [x.z, x.params] + ([] if p.is_cost else [x.mu])
            self._hess_calls.append((x, _Call(p.lag, args, [grad, self._hess[at:at + n]])))
            if p.is_cost:
                self._cost_slices.append(slice(at, at + n))
            at += n

    def jacobian_values(self, y: Array) -> Array:
        """The rows' Jacobian at ``y``, entry ``i`` at (:attr:`jac_rows`\\ ``[i]``,
        :attr:`jac_cols`\\ ``[i]``) (a buffer overwritten by the next call)."""
        for x, call in self._jac_calls:
            x.gather(y)
            call.trigger()
        return self._jac

    def hessian_values(self, y: Array, lam_f: float, lam_g: Array) -> Array:
        """The blocks' Hessians of ``lam_f f + lam_g' g`` at ``y``, entry ``i`` at
        (:attr:`hess_rows`\\ ``[i]``, :attr:`hess_cols`\\ ``[i]``) (a buffer overwritten by the
        next call)."""
        for x, call in self._hess_calls:
            x.gather(y, lam_g)
            call.trigger()
        for sl in self._cost_slices:
            self._hess[sl] *= lam_f
        return self._hess

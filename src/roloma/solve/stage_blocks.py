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

Where the derivation cache knows a block's compiled library (a compiled solve), its C function
is called on the block's instances by a compiled loop (:class:`_NativeCall`,
:func:`~roloma.solve.riccati_kernels.call_instances`) instead of through CasADi's ``map``: the
same function per instance, so the same numbers, with the instances split over the per-stage
loops' threads (:mod:`roloma.solve.stage_threads`), and the Lagrangian's gradient, which the
Hessian's function also returns, not stored. The rows' values are then computed the same way,
by each row block's own compiled function (:meth:`BlockEvaluation.row_values`), instead of by
the global ``nlp_g`` (a CasADi map per block, on one thread: ~1.4 ms a call on Problem 3 of the
wheel at 50 Hz, once per Newton step and once per line-search trial).
"""

from __future__ import annotations

import ctypes
from collections.abc import Callable
from pathlib import Path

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


class _NativeCall:
    """A block's compiled function called on its ``K`` instances from a compiled loop
    (:func:`~roloma.solve.riccati_kernels.call_instances`) instead of through its CasADi
    ``map``: the same C function per instance, so the same numbers, with the instances split
    over the per-stage loops' threads (:mod:`roloma.solve.stage_threads`)."""

    _libraries: dict[str, ctypes.CDLL] = {}

    def __init__(self, symbol: str, library: Path, K: int, args: list[Array], outs: list[Array | None]) -> None:
        from . import riccati_kernels

        path = str(library)
        dll = self._libraries.get(path)
        if dll is None:
            dll = self._libraries[path] = ctypes.CDLL(path)
        self.kernels = riccati_kernels
        self.fn = riccati_kernels.CASADI_ENTRY((symbol, dll))
        work = getattr(dll, f"{symbol}_work")
        work.argtypes = [ctypes.POINTER(ctypes.c_longlong)] * 4
        sizes = [ctypes.c_longlong() for _ in range(4)]
        if work(*[ctypes.byref(v) for v in sizes]) != 0:
            raise RuntimeError(f"{symbol}: its work sizes could not be read from {path}")
        self.sizes = np.array([v.value for v in sizes], dtype=np.int64)
        self.keep = (args, outs)  # raw addresses below: keep the arrays alive
        self.K = K
        self.args, self.arg_step = _addresses(args, K)
        self.res, self.res_step = _addresses(outs, K)

    def trigger(self) -> None:
        self.kernels.call_instances(self.fn, self.K, self.args, self.arg_step, self.res, self.res_step, self.sizes)


def _addresses(arrays: list[Array | None], K: int) -> tuple[NDArray[np.uint64], Index]:
    """Each array's address and its bytes per instance (``K`` instances, contiguous float64);
    0 for None (an output CasADi's generated code then skips)."""
    for a in arrays:
        if a is not None and not (a.flags.c_contiguous and a.dtype == np.float64 and a.size % K == 0):
            raise ValueError("a block's buffers must be contiguous float64 arrays of K instances")
    return (np.array([0 if a is None else a.ctypes.data for a in arrays], dtype=np.uint64),
            np.array([0 if a is None else a.itemsize * (a.size // K) for a in arrays], dtype=np.int64))


def _call(p: BlockPart, role: str, args: list[Array], outs: list[Array | None]) -> "_Call | _NativeCall":
    """Part ``p``'s function ``role`` (``jac``, ``lag`` or, compiled only, ``fun``) bound to
    ``args`` and ``outs`` (None: an output not wanted): called from a compiled loop where its
    library is known, else through CasADi (which needs every output's buffer)."""
    if role in p.libraries:
        return _NativeCall(*p.libraries[role], p.index.shape[1], args, outs)
    return _Call(getattr(p, role), args, [np.zeros(getattr(p, role).nnz_out(i)) if o is None else o
                                          for i, o in enumerate(outs)])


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
        self._jac_calls: list[tuple[_Inputs, _Call | _NativeCall]] = []
        self._hess_calls: list[tuple[_Inputs, _Call | _NativeCall]] = []
        self._cost_slices: list[slice] = []
        #: The rows' values block by block (:meth:`row_values`), where every row block's own
        #: function is compiled (the derivation cache's ``fun``); else None.
        self.value_rows: Index | None = None
        if rows_parts and all("fun" in p.libraries for p in rows_parts):
            self.value_rows = _entries(rows_parts, lambda p: p.rows)
            self._val = np.zeros(self.value_rows.size)
            self._val_calls = []
            at = 0
            for p in rows_parts:
                x, n = inputs[id(p)], p.rows.size
                self._val_calls.append((x, _call(p, "fun", [x.z, x.params], [self._val[at:at + n]])))
                at += n
        at = 0
        for p, n in zip(rows_parts, n_jac):
            x = inputs[id(p)]
            self._jac_calls.append((x, _call(p, "jac", [x.z, x.params], [self._jac[at:at + n]])))
            at += n
        at = 0
        for p, n in zip(hess_parts, n_hess):
            x = inputs[id(p)]
            args = [x.z, x.params] + ([] if p.is_cost else [x.mu])  # the Lagrangian's gradient: not wanted
            self._hess_calls.append((x, _call(p, "lag", args, [None, self._hess[at:at + n]])))
            if p.is_cost:
                self._cost_slices.append(slice(at, at + n))
            at += n

    def row_values(self, y: Array) -> Array:
        """The rows at ``y``, entry ``i`` the row :attr:`value_rows`\\ ``[i]`` of ``g``, from
        every row block's compiled function on its instances (a buffer overwritten by the next
        call; only where :attr:`value_rows` is not None)."""
        for x, call in self._val_calls:
            x.gather(y)
            call.trigger()
        return self._val

    def jacobian_values(self, y: Array, gathered: bool = False) -> Array:
        """The rows' Jacobian at ``y``, entry ``i`` at (:attr:`jac_rows`\\ ``[i]``,
        :attr:`jac_cols`\\ ``[i]``) (a buffer overwritten by the next call); ``gathered``: the
        blocks' inputs are ``y``'s already (:meth:`row_values` at ``y`` was the last call)."""
        for x, call in self._jac_calls:
            if not gathered:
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

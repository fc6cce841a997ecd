"""The Newton system of the Riccati interior point (:mod:`roloma.solve.interior`), stage by stage.

With the slacks ``s`` of the inequality rows and all bound multipliers eliminated, one primal-
dual Newton step of the barrier problem is the linear-quadratic problem of
:mod:`roloma.solve.riccati` with, per stage k,

* Hessian ``W_k + Sigma_y,k + J_I,k' Sigma_s J_I,k`` (``W`` the Lagrangian's Hessian or, in the
  restoration phase, a proximity term; ``Sigma`` = bound multiplier / distance to the bound);
* gradient ``grad f + grad phi_y + J_I' (Sigma_s r_I + grad phi_s)`` (``phi`` the barrier terms,
  ``r_I = g_I(y) - s``);
* equality rows: the path equality rows ``J_E z + (g_E - lb) = 0`` and the fixed variables;
* dynamics: ``dx_{k+1} = -J_x dx - J_u du - gap``.

The step returns the new multipliers of the equality rows (``lam_E``, ``lam_gap = -pi``) directly;
the inequality rows' are ``Sigma_s ds + grad phi_s`` with ``ds = J_I dy + r_I``.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable, Iterator
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from .riccati import InertiaError, StageData, constraint_structure, factorize
from .riccati_fast import FastRiccati
from .riccati_groups import Declined, compiled
from .stage_eval import StageEvaluator
from .stage_threads import current_threads

Array = NDArray[np.float64]


class Bounds:
    """Finite, not fixed lower/upper bounds of a vector."""

    def __init__(self, lo: Array, up: Array) -> None:
        fixed = lo == up
        self.lo, self.up = lo, up
        self.hl = np.isfinite(lo) & ~fixed
        self.hu = np.isfinite(up) & ~fixed
        self.fixed = fixed
        self.il, self.iu = np.flatnonzero(self.hl), np.flatnonzero(self.hu)
        self._lo_il, self._up_iu = lo[self.il], up[self.iu]

    def push(self, v: Array, kappa: float) -> Array:
        """``v`` moved inside its bounds as IPOPT's ``bound_push`` / ``bound_frac``."""
        v = v.copy()
        lo, up = self.lo, self.up
        both = self.hl & self.hu
        span = np.where(both, np.where(both, up, 0.0) - np.where(both, lo, 0.0), np.inf)
        pl = np.minimum(kappa * np.maximum(1.0, np.abs(np.where(self.hl, lo, 0.0))), kappa * span)
        pu = np.minimum(kappa * np.maximum(1.0, np.abs(np.where(self.hu, up, 0.0))), kappa * span)
        v[self.il] = np.maximum(v[self.il], lo[self.il] + pl[self.il])
        v[self.iu] = np.minimum(v[self.iu], up[self.iu] - pu[self.iu])
        v[self.fixed] = lo[self.fixed]
        return v

    def slacks(self, v: Array) -> tuple[Array, Array]:
        return v[self.il] - self._lo_il, self._up_iu - v[self.iu]

    def sigma(self, zl: Array, zu: Array, v: Array, n: int) -> Array:
        a, b = self.slacks(v)
        out = np.zeros(n)
        out[self.il] += zl / a
        out[self.iu] += zu / b
        return out

    def barrier_gradient(self, mu: float, v: Array, n: int) -> Array:
        a, b = self.slacks(v)
        out = np.zeros(n)
        out[self.il] -= mu / a
        out[self.iu] += mu / b
        return out


def multiplier_steps(mu: float | Array, slacks: list[Array], zs: tuple[Array, ...] | list[Array],
                     dslack: list[Array]) -> list[Array]:
    """The bound multipliers' Newton steps ``mu / a - z - (z / a) da`` for the distances ``a`` to
    the bounds, their multipliers ``z`` and the distances' steps ``da`` (in the order of
    :meth:`Rows.bound_slacks`; ``mu`` a scalar, or a column for several trial barriers)."""
    return [mu / a - z - (z / a) * da for a, z, da in zip(slacks, zs, dslack)]


class _CondensePlan:
    """How ``J_I' Sigma_s J_I`` is added to the stage Hessians: over the structural nonzeros of
    the inequality rows only (the friction pyramids; Problem 3's cones: ~9 of 102-139 columns
    each), by a compiled loop (:func:`~roloma.solve.riccati_kernels.condensed_add`) that reads
    the rows' values from the evaluator's CSR data (:attr:`StageEvaluator.Jp_csr`). Built once
    from the rows' pattern: per stage and padded inequality row (``in_pad``: its local row), its
    nonzero columns in ascending order, as the CSR row holds them, and where that row starts.
    Problem 3 of the wheel at 50 Hz: 4.5 ms per Newton step, against 18 ms for batched dense
    blocks on the rows' supports (session 2026-12-16 h's form)."""

    def __init__(self, ev: StageEvaluator, in_pad: NDArray[np.int64], in_valid: NDArray[np.bool_]) -> None:
        pat = np.take_along_axis(ev.Jp_pattern, in_pad[:, :, None], axis=1) & in_valid[:, :, None]
        K, mp, _ = ev.Jp_pattern.shape
        self.n_cols = pat.sum(axis=2).astype(np.int64)  # (K, S)
        width = max(1, int(self.n_cols.max(initial=0)))
        # the nonzero columns first, in ascending order (a stable sort of "is zero")
        self.cols = np.ascontiguousarray(np.argsort(~pat, axis=2, kind="stable")[:, :, :width], dtype=np.int64)
        #: Where each slot's row starts in the CSR data (its entries: the columns above, in order).
        self.start = np.ascontiguousarray(ev.Jp_csr.indptr[np.arange(K)[:, None] * mp + in_pad], dtype=np.int64)

    def pattern(self, shape: tuple[int, int, int]) -> NDArray[np.bool_]:
        """Where :meth:`add` writes to in stage Hessians of ``shape`` (K, nz, nz)."""
        out = np.zeros(shape, dtype=bool)
        width = self.cols.shape[2]
        for k in range(shape[0]):
            used = np.arange(width)[None, :] < self.n_cols[k][:, None]  # (S, width)
            pair = used[:, :, None] & used[:, None, :]
            a = np.broadcast_to(self.cols[k][:, :, None], pair.shape)
            b = np.broadcast_to(self.cols[k][:, None, :], pair.shape)
            out[k, a[pair], b[pair]] = True
        return out

    def add(self, H: Array, data: Array, w: Array) -> Array:
        """``H += J_I' diag(w) J_I`` per stage, in place (``data``: the evaluator's
        ``Jp_csr.data``; ``w``: (N+1, slots), 0 in the padding)."""
        compiled().condensed_add(H, data, self.start, self.cols, self.n_cols, np.ascontiguousarray(w))
        return H


class Rows:
    """The evaluator's rows split into equalities and inequalities, per stage."""

    def __init__(self, ev: StageEvaluator, lby: Array, uby: Array) -> None:
        ix = ev.ix
        self.ev = ev
        self.yb = Bounds(lby, uby)
        self.eq = ev.lbg == ev.ubg
        self.ineq_rows = np.flatnonzero(~self.eq)
        self.sb = Bounds(ev.lbg[self.ineq_rows], ev.ubg[self.ineq_rows])
        slot_of_row = -np.ones(ev.ng, dtype=np.int64)
        slot_of_row[self.ineq_rows] = np.arange(self.ineq_rows.size)
        mp = ix.rows_path.shape[1]
        self.slot_pad = -np.ones((ix.N + 1, mp), dtype=np.int64)
        self.eq_local, self.fixed_local, self.eq_rows = [], [], []
        for k in range(ix.N + 1):
            rp = ix.rows_path[k, :ix.n_path[k]]
            el = np.flatnonzero(self.eq[rp])
            self.eq_local.append(el)
            self.eq_rows.append(rp[el])
            il = np.flatnonzero(~self.eq[rp])
            self.slot_pad[k, il] = slot_of_row[rp[il]]
            n = ix.stage_size(k)
            self.fixed_local.append(np.flatnonzero(self.yb.fixed[ix.cols[k, :n]]))
        self.in_mask = self.slot_pad >= 0
        # every stage's equality rows, then its fixed variables, as one gather: the rows' residuals
        # (all stages' rows, then all stages' fixed variables) permuted into stage order, split
        self.eq_all = np.concatenate(self.eq_rows)
        self.fixed_all = np.concatenate([ix.cols[k, fl] for k, fl in enumerate(self.fixed_local)])
        n_eq = np.array([r.size for r in self.eq_rows])
        n_fx = np.array([f.size for f in self.fixed_local])
        eq_start = np.concatenate([[0], np.cumsum(n_eq)])
        fx_start = n_eq.sum() + np.concatenate([[0], np.cumsum(n_fx)])
        self.e_order = np.concatenate([np.r_[eq_start[k]:eq_start[k + 1], fx_start[k]:fx_start[k + 1]]
                                       for k in range(ix.N + 1)]).astype(np.int64)
        self.e_splits = np.cumsum(n_eq + n_fx)[:-1]
        #: Each stage's equality rows: its path equality rows, then a unit row per fixed variable.
        self.n_rows = n_eq + n_fx
        k_eq = np.repeat(np.arange(ix.N + 1), n_eq)
        row_eq = np.concatenate([np.arange(m) for m in n_eq])  # each equality row's row in its stage
        #: The equality rows padded per stage: (stages, the most rows of a stage).
        self.pad_shape = (ix.N + 1, max(1, int(self.n_rows.max())))
        #: Where each residual, in the stage order of ``e_order``, goes in the rows padded per
        #: stage (flat), and where each equality row's multiplier is in them (flat).
        self.e_pad = np.ravel_multi_index((np.repeat(np.arange(ix.N + 1), self.n_rows),
                                           np.concatenate([np.arange(m) for m in self.n_rows])), self.pad_shape)
        self.eq_pad = np.ravel_multi_index((k_eq, row_eq), self.pad_shape)
        # each equality row's nonzeros: from the evaluator's CSR data into the rows' buffer
        J = ev.Jp_csr
        big_row = k_eq * mp + np.concatenate(self.eq_local)
        starts, counts = J.indptr[big_row], np.diff(J.indptr)[big_row]
        entry_row = np.repeat(np.arange(big_row.size), counts)
        src = np.arange(counts.sum()) + np.repeat(starts - (np.cumsum(counts) - counts), counts)
        self._c_src = src.astype(np.int64)
        self._c_shape = (*self.pad_shape, ix.nz)
        local_col = J.indices[src] - k_eq[entry_row] * ix.nz
        self._c_dest = np.ravel_multi_index((k_eq[entry_row], row_eq[entry_row], local_col),
                                            self._c_shape).astype(np.int64)
        k_fx = np.repeat(np.arange(ix.N + 1), n_fx)
        self._c_fixed = (k_fx, np.concatenate([n_eq[k] + np.arange(m) for k, m in enumerate(n_fx)]),
                         np.concatenate(self.fixed_local))
        #: The value each row's residual is measured from: lbg for equality rows, 0 for the
        #: inequality rows (theirs is measured from the slacks).
        self.targets = np.where(self.eq, ev.lbg, 0.0)
        # the inequality rows only, padded per stage (for the condensed Hessian)
        mi = max(1, int(self.in_mask.sum(axis=1).max()))
        self.in_pad = np.zeros((ix.N + 1, mi), dtype=np.int64)
        self.in_valid = np.zeros((ix.N + 1, mi), dtype=bool)
        for k in range(ix.N + 1):
            loc = np.flatnonzero(self.in_mask[k])
            self.in_pad[k, :loc.size] = loc
            self.in_valid[k, :loc.size] = True
        #: The slack of each padded inequality row (0 in the padding, masked by ``in_valid``).
        self.in_slots = np.maximum(self.slot_pad[np.arange(ix.N + 1)[:, None], self.in_pad], 0)
        self._condense = _CondensePlan(ev, self.in_pad, self.in_valid)
        #: The flat positions of the stage Hessians ``(N+1, nz, nz)`` that a Newton system adds to
        #: (the condensed inequality rows, the diagonal) outside the Lagrangian Hessian's pattern:
        #: a buffer the Hessian is evaluated into again must have them cleared first
        #: (:meth:`StageEvaluator.hessian`'s ``clear``).
        touched = self._condense.pattern(ev.H.shape)
        touched[:, np.arange(ix.nz), np.arange(ix.nz)] = True
        #: Where a Newton system's stage Hessians can be nonzero (the Lagrangian's Hessian, the
        #: condensed rows, the diagonal): (N+1, nz, nz).
        self.hessian_pattern = touched.copy()
        self.hessian_pattern.reshape(-1)[ev.hessian_positions] = True
        touched.reshape(-1)[ev.hessian_positions] = False
        self.hessian_extra = np.flatnonzero(touched)
        #: Whether the Newton steps try the batched recursion (:mod:`roloma.solve.riccati_fast`).
        self.fast_path = True
        #: Why the batched recursion declined (:class:`~roloma.solve.riccati_groups.Declined`), once
        #: it has.
        self.declined: Declined | None = None
        #: The batched recursion's buffers, reused from one Newton step to the next.
        self.workspace: dict = {}
        self._c_buf: Array | None = None
        self.generation = 0

    def equality_rows(self) -> tuple[Array, int]:
        """Every stage's equality rows from the evaluator's last Jacobian, padded: (N+1, rows,
        nz), stage k's first :attr:`n_rows` ``[k]`` rows valid, in one buffer that every call
        overwrites; and the call's number (:meth:`check_current`)."""
        ev = self.ev
        if self._c_buf is None:
            self._c_buf = np.zeros(self._c_shape)
            k, i, col = self._c_fixed
            self._c_buf[k, i, col] = 1.0  # the fixed variables' unit rows never change
        compiled().take_into(self._c_buf.reshape(-1), self._c_dest, ev.Jp_csr.data, self._c_src, np.zeros(0))
        self.generation += 1
        return self._c_buf, self.generation

    def stage_row(self, k: int, j: int) -> tuple[str, int]:
        """Stage ``k``'s equality row ``j`` (as the recursion's stage rows order them) as
        ``("g", the row of g)`` or, for a fixed variable's unit row, ``("y", its place in y)``."""
        n_eq = self.eq_rows[k].size
        if j < n_eq:
            return "g", int(self.eq_rows[k][j])
        return "y", int(self.ev.ix.cols[k, self.fixed_local[k][j - n_eq]])

    def declined_record(self) -> dict | None:
        """:attr:`~roloma.solve.interior.IPResult.declined`: :attr:`declined` with its dependent
        rows as :meth:`stage_row` gives them (None while the batched recursion has not declined
        or found no rank deficiency)."""
        d = self.declined
        if d is None:
            return None
        return {"stage": d.stage, "rank": d.rank, "rows": d.n_rows, "controls": d.n_controls,
                "dependent": [self.stage_row(k, j) for k, j in d.dependent]}

    def check_current(self, generation: int) -> None:
        """Raise if the Newton system of ``generation`` is not the last one built (its rows'
        buffer has been overwritten since)."""
        if generation != self.generation:
            raise RuntimeError("a Newton system was used after a later one was built")

    def add_condensed(self, H: Array, sig_s: Array) -> Array:
        """``H + J_I' Sigma_s J_I`` per stage, in place on ``H`` ``(N+1, nz, nz)``, from the
        evaluator's last Jacobian (see :class:`_CondensePlan`)."""
        w = np.where(self.in_valid, sig_s[self.in_slots], 0.0)
        return self._condense.add(H, self.ev.Jp_csr.data, w)

    def bound_slacks(self, y: Array, s: Array) -> list[Array]:
        """The distances to the bounds: ``y``'s lower and upper, then the slacks' lower and
        upper."""
        return [*self.yb.slacks(y), *self.sb.slacks(s)]

    def bound_directions(self, dy: Array, ds: Array) -> list[Array]:
        """How a step ``(dy, ds)`` changes those distances (same order as :meth:`bound_slacks`)."""
        return [dy[self.yb.il], -dy[self.yb.iu], ds[self.sb.il], -ds[self.sb.iu]]

    def theta(self, g: Array, s: Array) -> float:
        """Constraint violation ``||(g_E - lb_E, g_I - s)||_1``."""
        ev = self.ev
        return float(np.sum(np.abs(g[self.eq] - ev.lbg[self.eq])) + np.sum(np.abs(g[self.ineq_rows] - s)))

    def times_dy(self, dy: Array) -> Array:
        """``J_I dy`` from the evaluator's stage blocks."""
        ix = self.ev.ix
        Z = dy[ix.cols]
        Z[ix.N, ix.nx:] = 0.0
        rows = self.ev.path_times(Z)
        out = np.zeros(self.ineq_rows.size)
        out[self.slot_pad[self.in_mask]] = rows[self.in_mask]
        return out


@dataclass
class Rhs:
    """The parts of the Newton system's right-hand side."""

    grad: Array  # gradient of the barrier objective in y (without the inequality rows' part)
    r_I: Array  # g_I - s
    dphi_s: Array  # barrier gradient in s
    g: Array  # the rows at y (for the equality and gap residuals)
    y: Array


def inertia_shifts(delta_last: float, S, floor: float = 0.0) -> Iterator[float]:  # noqa: ANN001 - IPSettings
    """The shifts IPOPT's inertia correction tries, in order, until one factorizes: ``floor``,
    then its first trial shift (``delta_w_0`` the first time, else ``kappa_w_minus`` times the
    last shift ``delta_last``, but at least twice ``floor``), growing by ``kappa_w_plus_first``
    (the first time) or ``kappa_w_plus`` up to ``delta_w_max``."""
    delta, first = floor, True
    while math.isfinite(delta) and delta <= S.delta_w_max:
        yield delta
        if first:
            trial = S.delta_w_0 if delta_last == 0.0 else max(S.delta_w_min, S.kappa_w_minus * delta_last)
            delta, first = max(trial, 2.0 * delta), False
        else:
            delta *= S.kappa_w_plus_first if delta_last == 0.0 else S.kappa_w_plus


class NewtonSystem:
    """The condensed Newton system at one iterate: factorized once, solved for several
    right-hand sides (the step, second-order corrections, least-squares multipliers)."""

    def __init__(self, R: Rows, W: Array, sig_y: Array, sig_s: Array, timed: Callable) -> None:
        """``W``: the stages' Hessians ``(N+1, nz, nz)``, which become the condensed ones (in
        place: pass a copy); ``sig_y``, ``sig_s``: the bounds' ``z / slack`` of the variables
        and of the inequality rows' slacks."""
        ev, ix = R.ev, R.ev.ix
        self.R, self.sig_s, self.timed = R, sig_s, timed
        N, nx = ix.N, ix.nx
        Hc = R.add_condensed(W, sig_s)
        self.stages = []
        self.A, self.B = ev.A, ev.B  # the evaluator's last Jacobian, as the path rows' (not copied)
        self.stacked = (Hc[:N], self.A, self.B)  # the stages' H, A, B for the batched recursion
        nz = ix.nz
        Hc[:N, np.arange(nz), np.arange(nz)] += sig_y[ix.cols[:N]]
        Hc[N, np.arange(nx), np.arange(nx)] += sig_y[ix.cols[N, :nx]]
        C_all, self.generation = R.equality_rows()
        self.C_all = C_all
        for k in range(N + 1):
            n = ix.stage_size(k)
            C = C_all[k, :R.n_rows[k], :n]
            if k < N:
                A, B = self.A[k], self.B[k]
            else:
                A, B = np.zeros((0, nx)), np.zeros((0, 0))
            self.stages.append(StageData(Hc[k, :n, :n], C, A, B, nx))
        self.fac = None
        self.delta = 0.0

    def factorize(self, delta_last: float, S, floor: float = 0.0, ahead: int = 1) -> float | None:  # noqa: ANN001 - IPSettings
        """Factorize with IPOPT's inertia correction, starting from the shift ``floor``; the
        shift used, or None if it failed. ``ahead`` > 1: the batched recursion tries that many
        of the correction's shifts at once, on the stage threads (up to their count), and keeps
        the first in order that succeeds: the same shift and factorization as one at a time."""
        self.R.check_current(self.generation)
        fast = None
        if self.R.fast_path:
            batched = FastRiccati(self.stages, *self.stacked, workspace=self.R.workspace, C=self.C_all,
                                  n_rows=self.R.n_rows, H_pattern=self.R.hessian_pattern)
            fast = self.timed("structure", batched.prepare, floor)
            # the rows' kind does not change between iterates: once declined, the general
            # recursion is used from then on (which is always correct)
            self.R.fast_path = fast is not None
            if fast is None:
                self.R.declined = batched.declined
        shifts = inertia_shifts(delta_last, S, floor)
        if fast is not None:
            at_once = max(1, min(ahead, current_threads()))
            while batch := list(itertools.islice(shifts, at_once)):
                i = self.timed("factorize", fast.factorize_first, batch)
                if i is not None:
                    self.fac, self.delta = fast, batch[i]
                    return self.delta
            return None
        structure = self.timed("structure", constraint_structure, self.stages)
        for delta in shifts:
            try:
                self.fac = self.timed("factorize", factorize, self.stages, delta, structure)
            except InertiaError:
                continue
            self.delta = delta
            return delta
        return None

    def solve(self, rhs: Rhs, lam: Array) -> tuple[Array, Array, Array]:
        """``(dy, ds, lam_plus)`` for the right-hand side ``rhs``."""
        R = self.R
        R.check_current(self.generation)
        ev, ix = R.ev, R.ev.ix
        N = ix.N
        v = self.sig_s * rhs.r_I + rhs.dphi_s
        v_pad = np.where(R.in_mask, v[np.maximum(R.slot_pad, 0)], 0.0)
        hc = ev.path_t_times(v_pad)
        hc += rhs.grad[ix.cols]
        res = np.concatenate([rhs.g[R.eq_all] - ev.lbg[R.eq_all], rhs.y[R.fixed_all] - R.yb.lo[R.fixed_all]])
        dy = np.zeros(ev.ny)
        lam_plus = lam.copy()
        if isinstance(self.fac, FastRiccati):  # the stacked arrays as they are
            hc[N, ix.nx:] = 0.0
            es = np.zeros(R.pad_shape)
            es.ravel()[R.e_pad] = res[R.e_order]
            DX, DU, nu_pad, pi = self.timed("solve", self.fac.solve_stacked, hc, es, -rhs.g[ix.rows_gap])
            dy[ix.cols[:N]] = np.concatenate([DX[:N], DU], axis=1)
            dy[ix.cols[N, :ix.nx]] = DX[N]
            lam_plus[R.eq_all] = nu_pad.ravel()[R.eq_pad]
        else:
            h = [*hc[:N], hc[N, :ix.nx]]
            e = np.split(res[R.e_order], R.e_splits)
            dz, nu, pis = self.timed("solve", self.fac.solve, h, e, list(-rhs.g[ix.rows_gap]))
            dy[ix.cols[:N]] = np.stack(dz[:N])
            dy[ix.cols[N, :ix.nx]] = dz[N]
            lam_plus[R.eq_all] = np.concatenate([nu[k][:R.eq_rows[k].size] for k in range(N + 1)])
            pi = np.stack(pis)
        lam_plus[ix.rows_gap] = -pi
        ds = R.times_dy(dy) + rhs.r_I
        lam_plus[R.ineq_rows] = self.sig_s * ds + rhs.dphi_s
        return dy, ds, lam_plus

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

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from .riccati import InertiaError, StageData, constraint_structure, factorize
from .riccati_fast import FastRiccati, stage_chunks
from .stage_eval import StageEvaluator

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
        return v[self.il] - self.lo[self.il], self.up[self.iu] - v[self.iu]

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
    """How ``J_I' Sigma_s J_I`` is built from the inequality rows' structural nonzeros.

    The padded inequality rows (``in_pad``: per stage, the local row of each slot) are grouped
    by their column support (the union over stages of the structural nonzeros of ``Jp``);
    the rows of one support ``S`` contribute the dense block ``V' diag(w) V`` on ``S x S``
    (``V``: their values on ``S``), a batched product over stages of every support with the
    same shape, added into the stage Hessians through one sparse map of each shape's blocks
    onto the distinct entries they touch. Problem 3 of the wheel at 25 Hz: 76 rows of ~9
    nonzeros per stage over 139 columns, i.e. ~700 values gathered per stage instead of the
    dense product's 1.5 million multiplications."""

    def __init__(self, ev: StageEvaluator, in_pad: NDArray[np.int64], in_valid: NDArray[np.bool_]) -> None:
        from scipy import sparse

        nz = ev.ix.nz
        pat = np.take_along_axis(ev.Jp_pattern, in_pad[:, :, None], axis=1) & in_valid[:, :, None]
        support = pat.any(axis=0)  # (slots, nz)
        by_support: dict[bytes, list[int]] = {}
        for r in np.flatnonzero(support.any(axis=1)):
            by_support.setdefault(support[r].tobytes(), []).append(int(r))
        by_shape: dict[tuple[int, int], list[tuple[list[int], NDArray[np.int64]]]] = {}
        for rows in by_support.values():
            cols = np.flatnonzero(support[rows[0]])
            by_shape.setdefault((len(rows), cols.size), []).append((rows, cols))
        dest_all = []
        self.groups: list[tuple[NDArray[np.int64], NDArray[np.int64], NDArray[np.int64]]] = []
        for (n, s), members in by_shape.items():
            R = np.array([m[0] for m in members], dtype=np.int64)  # (P, n)
            S = np.array([m[1] for m in members], dtype=np.int64)  # (P, s)
            dest = (S[:, :, None] * nz + S[:, None, :]).reshape(-1)  # (P s s,) flat in nz x nz
            self.groups.append((R, S, dest))
            dest_all.append(dest)
        flat = np.concatenate(dest_all) if dest_all else np.zeros(0, dtype=np.int64)
        #: The distinct entries of the stage Hessian that some block touches.
        self.entries, where = np.unique(flat, return_inverse=True)
        #: Per group, the sparse sum of its blocks' values into :attr:`entries` (entries x P s s).
        self.maps = []
        off = 0
        for _, _, dest in self.groups:
            m = dest.size
            self.maps.append(sparse.csr_matrix((np.ones(m), (where[off:off + m], np.arange(m))),
                                               shape=(self.entries.size, m)))
            off += m
        # per group, where its rows' values on their supports are in the flat Jp: (N+1, P, n, s)
        K, mp = in_pad.shape[0], ev.Jp.shape[1]
        stage = np.arange(K)[:, None, None, None]
        self.gathers = [((stage * mp + in_pad[:, R][..., None]) * nz + S[None, :, None, :]) for R, S, _ in self.groups]

    def add(self, H: Array, Jp: Array, w: Array) -> Array:
        """``H += J_I' diag(w) J_I`` per stage (``w``: (N+1, slots), 0 in the padding), in
        chunks of stages (:func:`~roloma.solve.riccati_fast.stage_chunks`)."""
        if not self.groups:
            return H
        K = H.shape[0]
        flat, H_flat = Jp.reshape(-1), H.reshape(K, -1)
        for ks in stage_chunks(K):
            acc = np.zeros((self.entries.size, ks.stop - ks.start))
            for (R, _, _), M, gather in zip(self.groups, self.maps, self.gathers):
                V = flat[gather[ks]]  # (stages, P, n, s)
                blocks = np.einsum("kprs,kprt->pstk", V * w[ks, R][..., None], V)  # (P, s, s, stages)
                acc += M @ blocks.reshape(M.shape[1], -1)
            H_flat[ks, self.entries] += acc.T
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
        #: Whether the Newton steps try the batched recursion (:mod:`roloma.solve.riccati_fast`).
        self.fast_path = True
        self._eye = {}

    def add_condensed(self, H: Array, sig_s: Array) -> Array:
        """``H + J_I' Sigma_s J_I`` per stage, in place on ``H`` ``(N+1, nz, nz)``, from the
        evaluator's last Jacobian (see :class:`_CondensePlan`)."""
        w = np.where(self.in_valid, sig_s[self.in_slots], 0.0)
        return self._condense.add(H, self.ev.Jp, w)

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

    def eye_rows(self, n: int, rows: NDArray[np.int64]) -> Array:
        key = (n, rows.tobytes())
        if key not in self._eye:
            self._eye[key] = np.eye(n)[rows]
        return self._eye[key]

    def times_dy(self, dy: Array) -> Array:
        """``J_I dy`` from the evaluator's stage blocks."""
        ix = self.ev.ix
        Z = dy[ix.cols]
        Z[ix.N, ix.nx:] = 0.0
        rows = np.einsum("kri,ki->kr", self.ev.Jp, Z)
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
        self.A, self.B = -ev.Jg[:, :, :nx], -ev.Jg[:, :, nx:]
        self.stacked = (Hc[:N], self.A, self.B)  # the stages' H, A, B for the batched recursion
        for k in range(N + 1):
            n = ix.stage_size(k)
            cols = ix.cols[k, :n]
            H = Hc[k, :n, :n]
            H[np.arange(n), np.arange(n)] += sig_y[cols]
            el, fl = R.eq_local[k], R.fixed_local[k]
            C = np.vstack([ev.Jp[k, el, :n], R.eye_rows(n, fl)]) if fl.size else ev.Jp[k, el, :n]
            if k < N:
                A, B = self.A[k], self.B[k]
            else:
                A, B = np.zeros((0, nx)), np.zeros((0, 0))
            self.stages.append(StageData(H, C, A, B, nx))
        self.fac = None
        self.delta = 0.0

    def factorize(self, delta_last: float, S, floor: float = 0.0) -> float | None:  # noqa: ANN001 - IPSettings
        """Factorize with IPOPT's inertia correction, starting from the shift ``floor``; the
        shift used, or None if it failed."""
        fast = None
        if self.R.fast_path:
            fast = self.timed("structure", FastRiccati(self.stages, *self.stacked).prepare, floor)
            # the rows' kind does not change between iterates: once declined, the general
            # recursion is used from then on (which is always correct)
            self.R.fast_path = fast is not None
        structure = None if fast is not None else self.timed("structure", constraint_structure, self.stages)
        delta, first = floor, True
        while math.isfinite(delta) and delta <= S.delta_w_max:
            try:
                if fast is not None:
                    self.fac = self.timed("factorize", fast.factorize, delta)
                else:
                    self.fac = self.timed("factorize", factorize, self.stages, delta, structure)
                self.delta = delta
                return delta
            except InertiaError:
                if first:  # IPOPT's first trial shift, but always above the one that failed
                    trial = S.delta_w_0 if delta_last == 0.0 else max(S.delta_w_min, S.kappa_w_minus * delta_last)
                    delta, first = max(trial, 2.0 * delta), False
                else:
                    delta *= S.kappa_w_plus_first if delta_last == 0.0 else S.kappa_w_plus
        return None

    def solve(self, rhs: Rhs, lam: Array) -> tuple[Array, Array, Array]:
        """``(dy, ds, lam_plus)`` for the right-hand side ``rhs``."""
        R = self.R
        ev, ix = R.ev, R.ev.ix
        N = ix.N
        v = self.sig_s * rhs.r_I + rhs.dphi_s
        v_pad = np.where(R.in_mask, v[np.maximum(R.slot_pad, 0)], 0.0)
        hc = np.einsum("kri,kr->ki", ev.Jp, v_pad)
        h, e, b = [], [], []
        for k in range(N + 1):
            n = ix.stage_size(k)
            cols = ix.cols[k, :n]
            h.append(rhs.grad[cols] + hc[k, :n])
            er = R.eq_rows[k]
            fl = R.fixed_local[k]
            res = rhs.g[er] - ev.lbg[er]
            e.append(np.concatenate([res, rhs.y[cols[fl]] - R.yb.lo[cols[fl]]]) if fl.size else res)
            if k < N:
                b.append(-rhs.g[ix.rows_gap[k]])
        dz, nu, pi = self.timed("solve", self.fac.solve, h, e, b)
        dy = np.zeros(ev.ny)
        lam_plus = lam.copy()
        for k in range(N + 1):
            n = ix.stage_size(k)
            dy[ix.cols[k, :n]] = dz[k]
            lam_plus[R.eq_rows[k]] = nu[k][:R.eq_rows[k].size]
            if k < N:
                lam_plus[ix.rows_gap[k]] = -pi[k]
        ds = R.times_dy(dy) + rhs.r_I
        lam_plus[R.ineq_rows] = self.sig_s * ds + rhs.dphi_s
        return dy, ds, lam_plus

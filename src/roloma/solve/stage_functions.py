"""The global functions of a stage-wise problem (:mod:`roloma.nlp.stagewise`), for the
stage-wise solvers (fatrop, :mod:`roloma.solve.fatrop`; the Riccati interior point,
:mod:`roloma.solve.stage_eval`).

:func:`stage_functions` builds the five global functions ``nlp_f``, ``nlp_g``, ``nlp_grad_f``,
``nlp_jac_g``, ``nlp_hess_l`` from ``map``\\ ped per-block compiled functions. Row order: stage by
stage, ``[gap_k, path_k]`` for k < N and ``path_N`` last; the decision vector
``[x_0, u_0, ..., x_N]`` is the stage layout's. The Lagrangian Hessian is full (both triangles)
and block-diagonal per stage by construction. The per-block derivations go through the
derivation cache (:mod:`roloma.derive_cache`) when compiled.

The same mapped per-block functions are also returned as they are (:class:`BlockPart`), for
callers that gather their inputs and scatter their outputs themselves: the Riccati interior
point (:class:`roloma.solve.stage_eval.StageEvaluator`) writes their nonzeros straight into its
stage blocks. The global functions' own gathers and sparse scatters cost about as much as the
mapped functions they call (Problem 3 of the wheel at 50 Hz: the Hessian 21 ms, of which the
mapped functions 13 ms; docs/perf-notes.md, session 2026-12-17 i).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import casadi as ca
import numpy as np
from numpy.typing import NDArray

from .. import derive_cache
from ..nlp.assembly import Block, CostBlock, scatter_pattern
from ..nlp.stagewise import StagewiseProblem

SX, MX = ca.SX, ca.MX


@dataclass
class BlockPart:
    """One row block or cost of a stage-wise problem as its compiled functions mapped over its
    ``K`` instances; instance ``j`` reads ``y[index[:, j]]`` and ``params[:, j]``. Every
    function takes and returns column-major ``(size, K)`` matrices (instance by instance)."""

    name: str
    index: NDArray[np.int64]  # (n_in, K) positions in y, increasing in each column
    params: NDArray[np.float64]  # (n_p, K)
    #: (n_rows, K) the instances' rows in ``g`` (stage order); None for a cost.
    rows: NDArray[np.int64] | None
    #: ``(Z, P) -> (jac_rows.size, K)``: the rows' Jacobian nonzeros; None for a cost.
    jac: ca.Function | None
    jac_rows: NDArray[np.int64]  # one instance's Jacobian pattern (rows of the block, columns of z)
    jac_cols: NDArray[np.int64]
    #: ``(Z, P, Mu) -> (gradient, Hessian nonzeros)`` of ``Mu . r`` (a cost: ``(Z, P) -> ...`` of
    #: the cost itself); None if the Hessian is zero.
    lag: ca.Function | None
    hess_rows: NDArray[np.int64]  # one instance's Hessian pattern (both triangles), columns of z
    hess_cols: NDArray[np.int64]
    #: ``jac``'s and ``lag``'s unmapped compiled functions as symbol and library, where the
    #: derivation cache has them (a compiled solve), for :mod:`roloma.solve.stage_blocks`.
    libraries: dict[str, tuple[str, Path]] = field(default_factory=dict)

    @property
    def is_cost(self) -> bool:
        return self.rows is None


@dataclass
class StageFunctions:
    """The global functions of a stage-wise problem, rows in stage order."""

    functions: dict[str, ca.Function]
    lbg: NDArray[np.float64]
    ubg: NDArray[np.float64]
    nx: list[int]
    nu: list[int]
    ng: list[int]
    #: The row blocks (gap block first), then the costs, as mapped functions.
    parts: list[BlockPart] = field(default_factory=list)


def _row_positions(sw: StagewiseProblem) -> tuple[dict[str, NDArray[np.int64]], int]:
    """Stage-ordered row of every (row, instance) of every block; total rows."""
    N = sw.n_stages
    nx, _, ng = sw.sizes()
    start = np.zeros(N + 2, dtype=np.int64)
    for s in range(N + 1):
        start[s + 1] = start[s] + (nx[s + 1] if s < N else 0) + ng[s]
    cursor = start[:-1].copy()
    pos: dict[str, NDArray[np.int64]] = {}
    for b in sw.blocks:  # the gap block first: it takes the first nx rows of each stage
        rows = np.zeros((b.n_rows, b.n_instances), dtype=np.int64)
        for j, s in enumerate(b.knots):
            rows[:, j] = cursor[s] + np.arange(b.n_rows)
            cursor[s] += b.n_rows
        pos[b.name] = rows
    return pos, int(start[-1])


def _symmetric(H: SX) -> SX:
    """Full symmetric matrix from the upper triangle of ``H``."""
    Hu = ca.triu(H)
    return Hu + ca.triu(Hu, False).T


def _block_derivatives(fun: ca.Function, linear: bool) -> tuple[derive_cache.Functions, derive_cache.Arrays]:
    """``fun`` itself, its Jacobian's nonzeros ``(z, p) -> nz(dr/dz)`` and its Lagrangian's
    gradient and full Hessian ``(z, p, mu) -> (d(mu.r)/dz, nz(d2(mu.r)/dz2))`` (the gradient
    alone if ``linear`` or the Hessian is zero), with both patterns."""
    z, p = SX.sym("z", fun.size1_in(0)), SX.sym("p", fun.size1_in(1))
    r = fun(z, p)
    mu = SX.sym("mu", r.shape[0])
    J = ca.jacobian(r, z)
    jr, jc = J.sparsity().get_triplet()
    lag = ca.dot(mu, r)
    grad = ca.gradient(lag, z)
    H = _symmetric(ca.hessian(lag, z)[0]) if not linear else SX(z.shape[0], z.shape[0])
    hr, hc = H.sparsity().get_triplet()
    outs = [grad, H.nz[:]] if H.nnz() else [grad]
    functions = {"fun": fun, "jac": ca.Function(f"{fun.name()}_jac", [z, p], [J.nz[:]]),
                 "lag": ca.Function(f"{fun.name()}_lag", [z, p, mu], outs)}
    return functions, {"jac_rows": np.array(jr, dtype=np.int64), "jac_cols": np.array(jc, dtype=np.int64),
                       "hess_rows": np.array(hr, dtype=np.int64), "hess_cols": np.array(hc, dtype=np.int64)}


def _block_job(fun: ca.Function, linear: bool) -> derive_cache.Job:
    """The derivation cache's job of :func:`_block_derivatives`."""
    return fun, lambda f: _block_derivatives(f, linear), f"stage_functions block linear={linear}"


def _as_parts(d: derive_cache.Derived) -> dict[str, Any]:
    return {**d.functions, **d.arrays, "libraries": dict(d.libraries)}


def _cost_derivatives(fun: ca.Function) -> tuple[derive_cache.Functions, derive_cache.Arrays]:
    """The scalar cost ``fun`` itself, its gradient and full Hessian ``(z, p) -> (grad,
    nz(H))`` (the gradient alone if the Hessian is zero), its gradient alone, and the Hessian's
    pattern."""
    z, p = SX.sym("z", fun.size1_in(0)), SX.sym("p", fun.size1_in(1))
    val = fun(z, p)
    H = _symmetric(ca.hessian(val, z)[0])
    hr, hc = H.sparsity().get_triplet()
    outs = [ca.gradient(val, z), H.nz[:]] if H.nnz() else [ca.gradient(val, z)]
    functions = {"fun": fun, "lag": ca.Function(f"{fun.name()}_lag", [z, p], outs),
                 "grad": ca.Function(f"{fun.name()}_grad", [z, p], [ca.gradient(val, z)])}
    return functions, {"hess_rows": np.array(hr, dtype=np.int64), "hess_cols": np.array(hc, dtype=np.int64)}


def _cost_job(c: CostBlock) -> derive_cache.Job:
    """The derivation cache's job of :func:`_cost_derivatives` of ``c.fun``."""
    return c.fun, _cost_derivatives, "stage_functions cost"


def _derive_all(sw: StagewiseProblem, compile_fn: Callable[[ca.Function], ca.Function]
                ) -> tuple[dict[int, dict[str, Any]], list[dict[str, Any]]]:
    """Every block function's derivatives (by ``id`` of the function) and every cost's, compiled
    by ``compile_fn`` through the derivation cache in one call (a cold start's compiler runs
    side by side)."""
    unique = list({id(b.fun): b for b in sw.blocks}.values())
    jobs = [_block_job(b.fun, b.linear) for b in unique] + [_cost_job(c) for c in sw.costs]
    parts = [_as_parts(d) for d in derive_cache.derive_all(jobs, compile_fn)]
    return {id(b.fun): d for b, d in zip(unique, parts)}, parts[len(unique):]


def _gather(y: MX, index: NDArray[np.int64]) -> MX:
    return ca.reshape(y[index.flatten(order="F").tolist()], index.shape[0], index.shape[1])


def stage_functions(sw: StagewiseProblem, compile_fn: Callable[[ca.Function], ca.Function] = lambda f: f,
                    global_derivatives: bool = True) -> StageFunctions:
    """``nlp_f``, ``nlp_g``, ``nlp_grad_f`` (gradient only), ``nlp_jac_g`` (g, J),
    ``nlp_hess_l`` (gradient of the Lagrangian, full Hessian) and ``nlp_grad`` (f, g, gradient
    of the Lagrangian) of ``sw``, rows in stage order, and the blocks as :class:`BlockPart`.
    Without ``global_derivatives`` the last three are left out (a caller that evaluates the
    parts itself; their sparse scatters take ~0.6 s to build for Problem 3 at 50 Hz)."""
    ny = sw.layout.size
    y, p0 = MX.sym("x", ny), MX.sym("p", 0)
    pos, ng = _row_positions(sw)
    lam_f, lam_g = MX.sym("lam_f"), MX.sym("lam_g", ng)
    lbg, ubg = np.zeros(ng), np.zeros(ng)
    g_parts, g_rows, j_vals, j_keys, l_vals, l_keys, h_vals, h_keys = [], [], [], [], [], [], [], []
    derived, cost_derived = _derive_all(sw, compile_fn)
    parts: list[BlockPart] = []
    for b in sw.blocks:
        K, rows = b.n_instances, pos[b.name]
        d = derived[id(b.fun)]
        Z, P = _gather(y, b.index), ca.DM(b.params)
        lbg[rows.flatten(order="F")] = b.lb.flatten(order="F")
        ubg[rows.flatten(order="F")] = b.ub.flatten(order="F")
        jac, lag = d["jac"].map(K), d["lag"].map(K)
        g_parts.append(ca.vec(d["fun"].map(K)(Z, P)))
        g_rows.append(rows.flatten(order="F"))
        parts.append(BlockPart(b.name, b.index, np.asarray(b.params, dtype=float).reshape(-1, K), rows, jac,
                               d["jac_rows"], d["jac_cols"], lag if lag.n_out() > 1 else None,
                               d["hess_rows"], d["hess_cols"], d["libraries"]))
        if not global_derivatives:
            continue
        j_vals.append(ca.vec(jac(Z, P)))
        j_keys.append((b.index[d["jac_cols"], :] * ng + rows[d["jac_rows"], :]).flatten(order="F"))
        Mu = ca.reshape(lam_g[rows.flatten(order="F").tolist()], b.n_rows, K)
        res = lag(Z, P, Mu)
        res = res if isinstance(res, (list, tuple)) else [res]
        l_vals.append(ca.vec(res[0]))
        l_keys.append(b.index.flatten(order="F"))
        if len(res) > 1:
            h_vals.append(ca.vec(res[1]))
            h_keys.append((b.index[d["hess_cols"], :] * ny + b.index[d["hess_rows"], :]).flatten(order="F"))
    f = MX(0)
    gf_vals, gl_vals, gf_keys = [], [], []
    for c, d in zip(sw.costs, cost_derived):
        K = c.index.shape[1]
        Z, P = _gather(y, c.index), ca.DM(c.params)
        f = f + ca.sum2(d["fun"].map(K)(Z, P))
        lag = d["lag"].map(K)
        parts.append(BlockPart(c.name, c.index, np.asarray(c.params, dtype=float).reshape(-1, K), None, None,
                               np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64),
                               lag if lag.n_out() > 1 else None, d["hess_rows"], d["hess_cols"],
                               d["libraries"]))
        gf_vals.append(ca.vec(d["grad"].map(K)(Z, P)))  # gradient only: nlp_grad_f is called alone
        gf_keys.append(c.index.flatten(order="F"))
        if not global_derivatives:
            continue
        res = lag(Z, P)
        res = res if isinstance(res, (list, tuple)) else [res]
        gl_vals.append(ca.vec(res[0]))
        if len(res) > 1:
            h_vals.append(lam_f * ca.vec(res[1]))
            h_keys.append((c.index[d["hess_cols"], :] * ny + c.index[d["hess_rows"], :]).flatten(order="F"))
    # g in stage order: a permutation of the block-major vector
    order = np.argsort(np.concatenate(g_rows))
    g = ca.vertcat(*g_parts)[order.tolist()]
    gf_index = np.concatenate(gf_keys) if gf_keys else np.zeros(0, dtype=np.int64)  # none: no cost block
    S_gf = scatter_pattern(gf_index, ny, 1)[1] if gf_keys else None
    grad_f = _dense(S_gf, gf_index, ca.vertcat(*gf_vals), ny)
    fns = {
        "nlp_f": ca.Function("nlp_f", [y, p0], [f], ["x", "p"], ["f"]),
        "nlp_g": ca.Function("nlp_g", [y, p0], [g], ["x", "p"], ["g"]),
        "nlp_grad_f": ca.Function("nlp_grad_f", [y, p0], [grad_f], ["x", "p"], ["grad_f_x"]),
    }
    if global_derivatives:
        sp_j, S_j = scatter_pattern(np.concatenate(j_keys), ng, ny)
        J = MX(sp_j, ca.mtimes(S_j, ca.vertcat(*j_vals)))
        sp_h, S_h = scatter_pattern(np.concatenate(h_keys), ny, ny)
        H = MX(sp_h, ca.mtimes(S_h, ca.vertcat(*h_vals)))
        grad_f_lag = _dense(S_gf, gf_index, ca.vertcat(*gl_vals), ny)
        grad_c = _dense(scatter_pattern(np.concatenate(l_keys), ny, 1)[1], np.concatenate(l_keys),
                        ca.vertcat(*l_vals), ny)
        fns["nlp_jac_g"] = ca.Function("nlp_jac_g", [y, p0], [g, J], ["x", "p"], ["g", "jac_g_x"])
        fns["nlp_hess_l"] = ca.Function("nlp_hess_l", [y, p0, lam_f, lam_g], [lam_f * grad_f_lag + grad_c, H],
                                        ["x", "p", "lam_f", "lam_g"], ["grad_gamma_x", "hess_gamma_x_x"])
        # CasADi's base class calls it once after the solve (f, g and the bound multipliers)
        fns["nlp_grad"] = ca.Function("nlp_grad", [y, p0, lam_f, lam_g], [f, g, lam_f * grad_f + grad_c, MX(0, 1)],
                                      ["x", "p", "lam_f", "lam_g"], ["f", "g", "grad_gamma_x", "grad_gamma_p"])
    nx, nu, ngs = sw.sizes()
    return StageFunctions(fns, lbg, ubg, nx, nu, ngs, parts)


def _dense(S: ca.DM | None, keys: NDArray[np.int64], vals: MX, n: int) -> MX:
    """Dense length-``n`` vector summing ``vals`` into positions ``keys`` (zeros without keys)."""
    out = MX.zeros(n)
    if keys.size:
        out[np.unique(keys).tolist()] = ca.mtimes(S, vals)
    return out

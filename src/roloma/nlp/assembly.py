"""Structure-exploiting assembly of the NLP from per-knot blocks.

A :class:`Block` is one SX function ``r = fun(z, p)`` of a few variables ``z = x[index[:, k]]``
and constants ``p = params[:, k]``, applied at K knots. From each block's function we derive,
symbolically and once, its Jacobian and the Hessian of ``mu^T r`` (upper triangle), evaluate
them for all K knots in one ``map`` call, and scatter the nonzeros into the global sparse
matrices with precomputed index maps (duplicates summed by a constant 0/1 matrix). IPOPT gets
these as custom ``jac_g``/``hess_lag``/``grad_f`` functions, so the per-knot derivatives are
the compact symbolic ones, not AD through a large graph; the constraint blocks' derivative
functions can be compiled to C (:mod:`roloma.codegen`), and compiled, a block's derivation is
kept by the derivation cache (:mod:`roloma.derive_cache`: an unchanged block derives nothing).

What is compiled holds no task data: time step, hand force, targets, ground normals and
friction coefficient are a block's ``params``, so another task or another ``mu`` reuses the
compiled code. Cost blocks are never compiled: they are quadratic in a few variables (their
derivatives cost nothing next to the dynamics), so their weights and scales stay constants of
their SX functions and another weight compiles nothing. (Constants, not parameters: CasADi folds
a constant weight into its derivative's constants, ``0.05 * 2 / tau_max_j`` becomes one number;
as a parameter it rounds differently in the last bit, and Problem 3's solution moves with such
bits.)
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import casadi as ca
import numpy as np
from numpy.typing import NDArray

from .. import derive_cache
from ..errors import ProblemError

SX = ca.SX


@dataclass
class Block:
    """``lb <= fun(x[index[:, k]], params[:, k]) <= ub`` for k = 0..K-1.

    Attributes:
        name: Group name (``dynamics``, ``contact/LF_FOOT``...).
        fun: SX function ``(z, p) -> r`` (column of size ``n_rows``).
        index: (nz, K) positions of ``z`` in the decision vector, increasing in each column.
        params: (np, K) constants.
        lb, ub: (n_rows, K) bounds.
        linear: The block is linear in ``z`` (its Hessian is skipped).
        row_names: Named sub-groups of the rows, ``(name, slice)``, for reporting.
        knots: The knot of each instance (for reporting).
    """

    name: str
    fun: ca.Function
    index: NDArray[np.int64]
    params: NDArray[np.float64]
    lb: NDArray[np.float64]
    ub: NDArray[np.float64]
    linear: bool = False
    row_names: tuple[tuple[str, slice], ...] = ()
    knots: NDArray[np.int64] | None = None

    @property
    def n_rows(self) -> int:
        return int(self.fun.size1_out(0))

    @property
    def n_instances(self) -> int:
        return int(self.index.shape[1])

    @property
    def size(self) -> int:
        return self.n_rows * self.n_instances

    def named_rows(self) -> tuple[tuple[str, slice], ...]:
        return self.row_names or ((self.name, slice(0, self.n_rows)),)


def make_block(
    name: str,
    fun: ca.Function,
    index: Sequence[Sequence[int]] | NDArray[np.int64],
    params: NDArray[np.float64] | None = None,
    lb: float | NDArray[np.float64] = 0.0,
    ub: float | NDArray[np.float64] = 0.0,
    linear: bool = False,
    row_names: tuple[tuple[str, slice], ...] = (),
    knots: Sequence[int] | None = None,
) -> Block:
    """Build a :class:`Block`, broadcasting bounds and checking shapes."""
    index = np.asarray(index, dtype=np.int64)
    if index.ndim == 1:
        index = index[:, None]
    K = index.shape[1]
    if np.any(np.diff(index, axis=0) <= 0):
        raise ProblemError(f"block {name}: variable indices must increase within each instance")
    n_p = int(fun.size1_in(1)) if fun.n_in() > 1 else 0
    params = np.zeros((n_p, K)) if params is None else np.asarray(params, dtype=float).reshape(n_p, K)
    nr = int(fun.size1_out(0))
    lb_a = np.broadcast_to(np.asarray(lb, dtype=float).reshape(-1, 1) if np.ndim(lb) == 1 else lb, (nr, K)).astype(float)
    ub_a = np.broadcast_to(np.asarray(ub, dtype=float).reshape(-1, 1) if np.ndim(ub) == 1 else ub, (nr, K)).astype(float)
    return Block(name, fun, index, params, lb_a.copy(), ub_a.copy(), linear, row_names,
                 None if knots is None else np.asarray(knots, dtype=np.int64))


@dataclass
class CostBlock:
    """``sum_k fun(x[index[:, k]], params[:, k])`` (scalar ``fun``), evaluated by CasADi's
    virtual machine, never compiled (see the module docstring)."""

    name: str
    fun: ca.Function
    index: NDArray[np.int64]
    params: NDArray[np.float64]


@dataclass
class _Derived:
    jac: ca.Function  # (z, p) -> nonzeros of dr/dz
    jac_rows: NDArray[np.int64]
    jac_cols: NDArray[np.int64]
    hess: ca.Function | None  # (z, p, mu) -> nonzeros of triu d2(mu.r)/dz2
    hess_rows: NDArray[np.int64]
    hess_cols: NDArray[np.int64]


def _symbols(fun: ca.Function) -> tuple[SX, SX, SX]:
    """Symbols ``z``, ``p`` of ``fun``'s inputs and its rows ``r``."""
    z = SX.sym("z", fun.size1_in(0))
    p = SX.sym("p", fun.size1_in(1)) if fun.n_in() > 1 else SX.sym("p", 0)
    return z, p, fun(z, p) if fun.n_in() > 1 else fun(z)


def _lagrangian_hessian(r: SX, z: SX) -> tuple[SX, SX]:
    """The multipliers ``mu`` of the rows ``r`` and the upper triangle of ``d2(mu.r)/dz2``."""
    mu = SX.sym("mu", r.shape[0])
    return mu, ca.triu(ca.hessian(ca.dot(mu, r), z)[0])


def _triplets(sp: ca.Sparsity) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
    rows, cols = sp.get_triplet()
    return np.array(rows, dtype=np.int64), np.array(cols, dtype=np.int64)


def _derivatives(fun: ca.Function, with_hessian: bool) -> tuple[derive_cache.Functions, derive_cache.Arrays]:
    """``fun``'s Jacobian nonzeros ``(z, p) -> nz(dr/dz)`` and, if ``with_hessian`` and it is
    not zero, its Lagrangian Hessian's upper triangle ``(z, p, mu) -> nz(triu d2(mu.r)/dz2)``
    (else None), with both patterns."""
    z, p, r = _symbols(fun)
    J = ca.jacobian(r, z)
    jr, jc = _triplets(J.sparsity())
    functions: derive_cache.Functions = {"jac": ca.Function(f"{fun.name()}_jac", [z, p], [J.nz[:]]), "hess": None}
    hr, hc = np.zeros(0, np.int64), np.zeros(0, np.int64)
    if with_hessian:
        mu, H = _lagrangian_hessian(r, z)
        if H.nnz():
            hr, hc = _triplets(H.sparsity())
            functions["hess"] = ca.Function(f"{fun.name()}_hess", [z, p, mu], [H.nz[:]])
    return functions, {"jac_rows": jr, "jac_cols": jc, "hess_rows": hr, "hess_cols": hc}


def _job(fun: ca.Function, with_hessian: bool) -> derive_cache.Job:
    """The derivation cache's job of :func:`_derivatives`."""
    return fun, lambda f: _derivatives(f, with_hessian), f"assembly with_hessian={with_hessian}"


def _as_derived(d: derive_cache.Derived) -> _Derived:
    a = d.arrays
    return _Derived(d.functions["jac"], a["jac_rows"], a["jac_cols"], d.functions["hess"], a["hess_rows"], a["hess_cols"])


def _jac_keys(b: Block, jac_rows: NDArray[np.int64], jac_cols: NDArray[np.int64], row0: int,
              ng: int) -> NDArray[np.int64]:
    """Column-major keys ``col * ng + row`` of block ``b``'s Jacobian nonzeros (rows from
    ``row0``) in the global Jacobian of ``ng`` rows."""
    rows = row0 + jac_rows[:, None] + b.n_rows * np.arange(b.n_instances)[None, :]
    return (b.index[jac_cols, :] * ng + rows).flatten(order="F")


def _hess_keys(index: NDArray[np.int64], hess_rows: NDArray[np.int64], hess_cols: NDArray[np.int64],
               n: int) -> NDArray[np.int64]:
    """Column-major keys of a block's Hessian nonzeros in the global ``n x n`` Hessian."""
    return (index[hess_cols, :] * n + index[hess_rows, :]).flatten(order="F")


def _cost_hessian(fun: ca.Function) -> tuple[SX, SX, SX, SX]:
    """Symbols ``z``, ``p``, the cost function's value and the upper triangle of its Hessian."""
    z = SX.sym("z", fun.size1_in(0))
    pp = SX.sym("p", fun.size1_in(1))
    val = fun(z, pp)
    return z, pp, val, ca.triu(ca.hessian(val, z)[0])


def _block_patterns(fun: ca.Function, with_hessian: bool) -> tuple[derive_cache.Functions, derive_cache.Arrays]:
    """The patterns of :func:`_derivatives` alone (no function): a derivation of their own, so
    that the derivation cache keeps them without compiling anything."""
    return {}, _derivatives(fun, with_hessian)[1]


def _cost_patterns(fun: ca.Function) -> tuple[derive_cache.Functions, derive_cache.Arrays]:
    """The pattern of a cost function's Hessian's upper triangle (``hess_rows``, ``hess_cols``)."""
    hr, hc = _triplets(_cost_hessian(fun)[3].sparsity())
    return {}, {"hess_rows": hr, "hess_cols": hc}


def pattern_nonzeros(n: int, blocks: Sequence[Block], costs: Sequence[CostBlock],
                     compile_fn: Callable[[ca.Function], ca.Function] | None = None) -> tuple[int, int]:
    """Nonzeros of the global Jacobian and of the Lagrangian Hessian's upper triangle that
    :func:`assemble` builds, from the blocks' patterns alone (``n`` variables): no global
    function or scatter matrix is built (what :meth:`~roloma.nlp.problem.Problem.sizes` needs).
    With a :class:`~roloma.codegen.Compiler` as ``compile_fn`` the patterns come from the
    derivation cache (nothing is compiled for them): deriving them took 0.19 s of a Riccati
    Problem 1 at 50 Hz and 0.28 s of a Problem 3, each solve."""
    ng = sum(b.size for b in blocks)
    jac, hess = [], []
    cache: dict[int, derive_cache.Arrays] = {}
    derive_fn = compile_fn or (lambda f: f)  # a Compiler: the derivation cache; else derived now
    row0 = 0
    for b in blocks:
        a = cache.get(id(b.fun))
        if a is None:
            with_hessian = not b.linear
            a = cache[id(b.fun)] = derive_cache.derive(b.fun, lambda f: _block_patterns(f, with_hessian),
                                                       f"patterns with_hessian={with_hessian}", derive_fn).arrays
        if a["jac_rows"].size:
            jac.append(_jac_keys(b, a["jac_rows"], a["jac_cols"], row0, ng))
        if a["hess_rows"].size:
            hess.append(_hess_keys(b.index, a["hess_rows"], a["hess_cols"], n))
        row0 += b.size
    for c in costs:
        a = derive_cache.derive(c.fun, _cost_patterns, "cost patterns", derive_fn).arrays
        if a["hess_rows"].size:
            hess.append(_hess_keys(c.index, a["hess_rows"], a["hess_cols"], n))
    return _distinct(jac), _distinct(hess)


def _distinct(keys: list[NDArray[np.int64]]) -> int:
    """How many distinct values the arrays ``keys`` hold together (sorted, not hashed: 50x
    quicker for the half-million keys of a 50 Hz plan)."""
    if not keys:
        return 0
    a = np.sort(np.concatenate(keys))
    return int(a.size and 1 + np.count_nonzero(a[1:] != a[:-1]))


def scatter_pattern(keys: NDArray[np.int64], n_rows: int, n_cols: int) -> tuple[ca.Sparsity, ca.DM]:
    """Global CCS pattern of triplets ``key = col * n_rows + row`` and the 0/1 matrix that sums
    triplet values into its nonzeros."""
    uniq, inverse = np.unique(keys, return_inverse=True)
    cols, rows = np.divmod(uniq, n_rows)
    colind = np.searchsorted(cols, np.arange(n_cols + 1))
    sp = ca.Sparsity(n_rows, n_cols, colind.tolist(), rows.tolist())
    # column j of the 0/1 matrix holds one 1, in row inverse[j]: its CCS arrays directly, all
    # values one (Python lists: CasADi converts NumPy arrays element by element, 10-40x slower)
    S = ca.Sparsity(len(uniq), len(keys), list(range(len(keys) + 1)), inverse.ravel().tolist())
    return sp, ca.DM.ones(S)


@dataclass
class Assembled:
    """The global NLP functions built from blocks (all MX functions of ``x``)."""

    f: ca.MX
    g: ca.MX
    grad_f: ca.Function
    jac_g: ca.Function
    hess_lag: ca.Function
    jac_sparsity: ca.Sparsity
    hess_sparsity: ca.Sparsity
    derived: dict[str, _Derived] = field(default_factory=dict)


def _gather(x: ca.MX, index: NDArray[np.int64]) -> ca.MX:
    return ca.reshape(x[index.flatten(order="F").tolist()], index.shape[0], index.shape[1])


def assemble(
    x: ca.MX,
    blocks: Sequence[Block],
    costs: Sequence[CostBlock],
    compile_fn: Callable[[ca.Function], ca.Function] = lambda f: f,
) -> Assembled:
    """Global ``f``, ``g`` and the custom derivative functions for IPOPT."""
    nx = int(x.shape[0])
    p_sym = ca.MX.sym("p", 0)
    lam_f = ca.MX.sym("lam_f")
    ng = sum(b.size for b in blocks)
    lam_g = ca.MX.sym("lam_g", ng)
    g_parts, jac_vals, jac_keys, hess_vals, hess_keys = [], [], [], [], []
    derived: dict[str, _Derived] = {}
    unique = list({id(b.fun): b for b in blocks}.values())  # each function's derivatives compiled at once
    cache = {id(b.fun): _as_derived(d) for b, d in
             zip(unique, derive_cache.derive_all([_job(b.fun, not b.linear) for b in unique], compile_fn))}
    row0 = 0
    for b in blocks:
        K = b.n_instances
        Z = _gather(x, b.index)
        P = ca.DM(b.params)
        fmap = b.fun.map(K)
        g_parts.append(ca.vec(fmap(Z, P)))
        d = cache[id(b.fun)]
        derived[b.name] = d
        nr = b.n_rows
        if d.jac_rows.size:
            jac_vals.append(ca.vec(d.jac.map(K)(Z, P)))
            jac_keys.append(_jac_keys(b, d.jac_rows, d.jac_cols, row0, ng))
        if d.hess is not None:
            Mu = ca.reshape(lam_g[row0 : row0 + b.size], nr, K)
            hess_vals.append(ca.vec(d.hess.map(K)(Z, P, Mu)))
            hess_keys.append(_hess_keys(b.index, d.hess_rows, d.hess_cols, nx))
        row0 += b.size
    # objective
    f = ca.MX(0)
    grad_vals, grad_keys = [], []
    for c in costs:
        K = c.index.shape[1]
        Z = _gather(x, c.index)
        P = ca.DM(c.params)
        f = f + ca.sum2(c.fun.map(K)(Z, P))
        z, pp, val, H = _cost_hessian(c.fun)
        gfun = ca.Function(f"{c.name}_grad", [z, pp], [ca.gradient(val, z)])
        grad_vals.append(ca.vec(gfun.map(K)(Z, P)))
        grad_keys.append(c.index.flatten(order="F"))
        if H.nnz():
            hr, hc = _triplets(H.sparsity())
            hfun = ca.Function(f"{c.name}_hess", [z, pp], [H.nz[:]])
            hess_vals.append(lam_f * ca.vec(hfun.map(K)(Z, P)))
            hess_keys.append(_hess_keys(c.index, hr, hc, nx))
    g = ca.vertcat(*g_parts) if g_parts else ca.MX(0, 1)
    # Jacobian
    keys = np.concatenate(jac_keys) if jac_keys else np.zeros(0, np.int64)
    sp_j, S_j = scatter_pattern(keys, ng, nx)
    jnz = ca.mtimes(S_j, ca.vertcat(*jac_vals)) if jac_vals else ca.MX(0, 1)
    jac_g = ca.Function("nlp_jac_g", [x, p_sym], [g, ca.MX(sp_j, jnz)], ["x", "p"], ["g", "jac_g_x"])
    # Hessian of the Lagrangian (upper triangle)
    keys = np.concatenate(hess_keys) if hess_keys else np.zeros(0, np.int64)
    sp_h, S_h = scatter_pattern(keys, nx, nx)
    hnz = ca.mtimes(S_h, ca.vertcat(*hess_vals)) if hess_vals else ca.MX(0, 1)
    hess_lag = ca.Function(
        "nlp_hess_l", [x, p_sym, lam_f, lam_g], [ca.MX(sp_h, hnz)], ["x", "p", "lam_f", "lam_g"], ["hess_gamma_x_x"]
    )
    # gradient
    keys = np.concatenate(grad_keys) if grad_keys else np.zeros(0, np.int64)
    sp_gr, S_g = scatter_pattern(keys, nx, 1)
    gnz = ca.mtimes(S_g, ca.vertcat(*grad_vals)) if grad_vals else ca.MX(0, 1)
    grad = ca.densify(ca.MX(sp_gr, gnz)) if grad_vals else ca.MX.zeros(nx)
    grad_f = ca.Function("nlp_grad_f", [x, p_sym], [f, grad], ["x", "p"], ["f", "grad_f_x"])
    return Assembled(f, g, grad_f, jac_g, hess_lag, sp_j, sp_h, derived)

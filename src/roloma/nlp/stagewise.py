"""A stage-wise (optimal-control) form of the transcription, derived from a built :class:`Problem`.

Interface with the rest of the package (kept narrow on purpose):

* input: a :class:`~roloma.nlp.problem.Problem` as built by ``build_problem1`` /
  ``build_problem3`` -- its ``layout`` (stage components ``q, v, tau, lam, *extra``, terminal
  ``q, v``, any global components), ``blocks``, ``costs``, ``lbx``, ``ubx``, ``x0`` and the
  scenario (``problem.scenario``, only for ``task.dt_s``);
* output: :class:`StagewiseProblem` -- blocks and costs over a new decision vector ``y``, the
  per-stage sizes ``nx, nu, ng`` and the maps :meth:`StagewiseProblem.to_y` /
  :meth:`StagewiseProblem.to_x` between ``y`` and the problem's own vector ``x``, so that the
  certificate checks a stage-wise solution unchanged.

The stage-wise form (same semi-implicit Euler, same constraints): the state is
``x_k = (q_k, v_k)``, the control ``u_k = (a_k, tau_k, lam_k, *extra_k)`` with the
generalized acceleration ``a_k = (v_{k+1} - v_k) / h`` [m/s^2, rad/s^2]. Every occurrence of
``v_{k+1}`` in a block of interval k is replaced by ``v_k + h a_k``; the rows that contain
``q_{k+1}`` (the integration rows ``q_{k+1} - q_k - h G(q_k) v_{k+1}``) become, with
``v_{k+1} - v_k - h a_k``, the gap rows ``x_{k+1} - F(x_k, u_k)`` of stage k (identity on
``x_{k+1}``); every other row is a path row of one stage. Rows that are implied by the fixed
variables are dropped, because they make the constraint Jacobian rank-deficient:

* with ``x_0`` fixed (``q_0`` and ``v_0`` bounded to values), rows of stage 0 that depend on
  fixed variables only (contacts, hand target at knot 0) -- checked to hold at those values;
* with ``v_N = 0`` fixed, ``q_N = q_{N-1}`` exactly, so rows at knot N that depend on ``q_N``
  only and repeat a row of knot N-1 (same function, parameters and bounds to
  ``REPEAT_PARAM_TOL``) are dropped.

Global components (optimized foot locations, the feet's axes of a tilt bound) become a state
``g_k`` carried by every stage (:data:`GLOBAL_STATE`, after ``v``): the gap rows ``g_{k+1} -
g_k`` keep the copies equal, and each block's global columns are those of its stage's copy
(the elements may differ between instances: each stance phase's foot location).

Not supported (:class:`StagewiseError`): blocks coupling non-neighbouring stages or controls of
two stages (Problem 3's ``min`` objective), and blocks on global components only.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import casadi as ca
import numpy as np
from numpy.typing import NDArray

from .assembly import Block, CostBlock, make_block
from .problem import Problem
from .stagewise_subst import (GLOBAL_STATE, StagewiseError, _Classifier, _drop_implied, _items,
                              _rows_depending_on_q1, _substitute, _torque_expr, _Torques, _y_index, carried_size)
from .stagewise_memo import fingerprint, memoized
from .variables import VariableLayout

__all__ = ["GLOBAL_STATE", "StagewiseError", "StagewiseProblem", "build_stagewise", "stage_layout"]

SX = ca.SX

@dataclass
class StagewiseProblem:
    """``min f(y) s.t. lbg <= g(y) <= ubg, lby <= y <= uby`` in stages.

    Attributes:
        source: The problem it was derived from.
        layout: Layout of ``y``: stages ``[q, v, a, tau, lam, *extra]``, terminal ``[q, v]``.
        dt_s: The time step ``h`` [s].
        blocks: Row blocks over ``y``, the gap block first; ``Block.knots`` is the stage of
            every instance.
        gap_block: Name of the block holding the gap rows (one instance per interval).
        costs: Cost blocks over ``y``.
        dropped: ``(block name, knot)`` of the row instances dropped as implied.
    """

    source: Problem
    layout: VariableLayout
    dt_s: float
    blocks: list[Block]
    gap_block: str
    costs: list[CostBlock]
    lby: NDArray[np.float64]
    uby: NDArray[np.float64]
    dropped: list[tuple[str, int]] = field(default_factory=list)
    #: With eliminated torques: the block ``tau_k = ID_joints(...)`` (its rows are the limits).
    torque_block: Block | None = None

    @property
    def n_stages(self) -> int:
        """Number of intervals N (the stages are 0..N)."""
        return self.layout.n_stages

    @property
    def nx(self) -> int:
        return self.layout.terminal_size

    def sizes(self) -> tuple[list[int], list[int], list[int]]:
        """Per-stage ``nx``, ``nu`` and ``ng`` (path rows), each of length N + 1."""
        N = self.n_stages
        nu = self.layout.stage_size - self.nx
        ng = np.zeros(N + 1, dtype=int)
        for b in self.blocks:
            if b.name != self.gap_block:
                np.add.at(ng, b.knots, b.n_rows)
        return [self.nx] * (N + 1), [nu] * N + [0], [int(v) for v in ng]

    def to_y(self, x: NDArray[np.float64]) -> NDArray[np.float64]:
        """The stage-wise vector of the problem's vector ``x`` (``a_k`` from the velocities)."""
        vals = self.source.layout.unpack(x)
        vals["a"] = np.diff(vals["v"], axis=0) / self.dt_s
        _carry_globals(self.source.layout, vals)
        return self.layout.pack(vals)

    def to_x(self, y: NDArray[np.float64]) -> NDArray[np.float64]:
        """The problem's vector of a stage-wise vector ``y`` (``a`` is dropped: at a feasible
        ``y`` it equals ``(v_{k+1} - v_k) / h``; the globals are stage 0's copy, which every
        stage's equals at a feasible ``y``)."""
        vals = self.layout.unpack(y)
        _uncarry_globals(self.source.layout, vals)
        tb = self.torque_block
        if tb is not None:
            y = np.asarray(y, dtype=float)
            vals["tau"] = np.array(tb.fun.map(tb.n_instances)(y[tb.index], tb.params)).T
        return self.source.layout.pack(vals)

    def y0(self) -> NDArray[np.float64]:
        return np.clip(self.to_y(self.source.x0), self.lby, self.uby)


def _scenario_dt(problem: Problem) -> float:
    sc = problem.scenario
    return float(sc.task.dt_s)


def stage_layout(layout: VariableLayout, eliminate_torques: bool = False) -> VariableLayout:
    """``y``'s layout: the problem's stage components with ``a`` (size of ``v``) after ``v``
    (and without ``tau`` if ``eliminate_torques``); the global components, if any, as the state
    component :data:`GLOBAL_STATE` after ``v`` at every stage and the terminal knot."""
    names = [n for n, _ in layout.stage]
    if names[:2] != ["q", "v"] or [n for n, _ in layout.terminal] != ["q", "v"]:
        raise StagewiseError(f"expected stage components q, v first and terminal q, v; got {names}")
    carried = ((GLOBAL_STATE, layout.globals_size),) if layout.globals else ()
    rest = [c for c in layout.stage[2:] if not (eliminate_torques and c[0] == "tau")]
    stage = (*layout.stage[:2], *carried, ("a", layout.component_size("v")), *rest)
    return VariableLayout(stage=stage, terminal=(*layout.terminal, *carried), n_stages=layout.n_stages)


def _globals_of(layout: VariableLayout, values: dict[str, NDArray[np.float64]]) -> NDArray[np.float64]:
    """The global components of unpacked ``values`` concatenated in layout order."""
    return np.concatenate([np.asarray(values[n], dtype=float).reshape(size) for n, size in layout.globals])


def _carry_globals(layout: VariableLayout, values: dict[str, NDArray[np.float64]]) -> None:
    """Add the state component :data:`GLOBAL_STATE` (the globals at every knot) to ``values``."""
    if layout.globals:
        values[GLOBAL_STATE] = np.tile(_globals_of(layout, values), (layout.n_stages + 1, 1))


def _uncarry_globals(layout: VariableLayout, values: dict[str, NDArray[np.float64]]) -> None:
    """The inverse of :func:`_carry_globals`: each global component of ``layout`` from stage 0's
    copy in ``values[GLOBAL_STATE]``."""
    bounds = np.cumsum([0, *(size for _, size in layout.globals)])
    for (name, _), a, b in zip(layout.globals, bounds[:-1], bounds[1:]):
        values[name] = values[GLOBAL_STATE][0, a:b]


def _transform_block(b: Block, C: _Classifier, Y: VariableLayout, h: float, torques: _Torques | None = None,
                     drop_rows: NDArray[np.bool_] | None = None) -> tuple[list[tuple[Block, NDArray]], tuple | None]:
    """Path blocks (with their stages) and, for a block with integration rows, the pieces of
    the gap: (function of items and q1 -> F_q, items, y positions, params, stage). The
    functions come from the in-process memo (:mod:`roloma.nlp.stagewise_memo`) when the same
    block function was transformed with the same signature before."""
    sig, stage, varying = C.signature(b.index, f"block {b.name}")
    fp, tk = fingerprint(b.fun), _torques_key(torques)
    has_v1 = any(n == "v" and d == 1 for n, d, _ in sig)
    gap_rows = _q1_rows(b.fun, sig, fp)
    keep = ~gap_rows if drop_rows is None else ~gap_rows & ~drop_rows
    path_rows = np.flatnonzero(keep)
    params = np.vstack([b.params, np.full((1, b.n_instances), h)]) if has_v1 else b.params
    out = []
    if path_rows.size:
        items, yidx = _y_index(Y, _items(sig, False, torques), stage, f"block {b.name}", varying)
        key = ("path", fp, tuple(sig), tuple(items), tuple(path_rows.tolist()), tk, bool(gap_rows.any()))
        fun = memoized(key, lambda: _path_function(b.fun, sig, items, path_rows, has_v1, gap_rows.any(), torques))
        par = params if not _uses_torques(torques, sig) else np.vstack([params, torques.params[:, stage]])
        names = tuple((n, s) for n, s in _restrict_names(b, path_rows))
        out.append((make_block(b.name, fun, yidx, par, b.lb[path_rows], b.ub[path_rows], b.linear, names,
                               knots=stage), stage))
    gap = None
    if gap_rows.any():
        items = [it for it in _items(sig, False) if torques is None or it[0] != "tau"]
        items, yidx = _y_index(Y, items, stage, f"block {b.name} (gap)", varying)
        key = ("gap", fp, tuple(sig), tuple(items), tk)
        F = memoized(key, lambda: _gap_function(b, sig, items, gap_rows, has_v1, Y.component_size("q"), torques))
        gap = (F, items, yidx, params, stage)
    return out, gap


def _torques_key(torques: _Torques | None) -> tuple | None:
    """What of the eliminated torques enters the transformed functions (their function and
    items), for the memo's keys."""
    return None if torques is None else (fingerprint(torques.fun), tuple(torques.items), torques.params.shape[0])


def _uses_torques(torques: _Torques | None, sig) -> bool:  # noqa: ANN001
    return torques is not None and any(n == "tau" for n, _, _ in sig)


def _q1_rows(fun: ca.Function, sig, fp: str | None = None) -> NDArray[np.bool_]:  # noqa: ANN001
    """:func:`_rows_depending_on_q1`, memoized (read-only: shared)."""
    rows = memoized(("q1_rows", fp or fingerprint(fun), tuple(sig)), lambda: _rows_depending_on_q1(fun, sig))
    rows.setflags(write=False)
    return rows


def _stage_symbols(fun: ca.Function, has_v1: bool, n_items: int) -> tuple[SX, SX, SX, SX]:
    """The symbols of a transformed block function: ``fun``'s parameters ``p``, the time step
    ``h``, the parameters it takes (``p``, then ``h`` if ``v_{k+1}`` was substituted) and the
    stage's items ``z``."""
    n_p = int(fun.size1_in(1)) if fun.n_in() > 1 else 0
    p, h_sym = SX.sym("p", n_p), SX.sym("h")
    return p, h_sym, (ca.vertcat(p, h_sym) if has_v1 else p), SX.sym("z", n_items)


def _path_function(fun: ca.Function, sig, items, path_rows: NDArray, has_v1: bool, has_gap: bool,  # noqa: ANN001
                   torques: _Torques | None) -> ca.Function:
    """The path rows ``path_rows`` of ``fun`` as a function of the stage's ``items`` (``v_{k+1}``
    substituted, eliminated torques inserted) and its parameters (then ``h``, then the torques'
    parameters, where used)."""
    p, h_sym, p_all, zs = _stage_symbols(fun, has_v1, len(items))
    T, pt = _torque_expr(torques, sig, items, zs)
    r = fun(_substitute(sig, items, zs, h_sym, None, T), p)[path_rows.tolist()]
    renamed = has_v1 or has_gap or T is not None
    return ca.Function(f"{fun.name()}_sw" if renamed else fun.name(), [zs, p_all if T is None else ca.vertcat(p_all, pt)],
                       [r])


def _gap_function(b: Block, sig, items, gap_rows: NDArray[np.bool_], has_v1: bool, nq: int,  # noqa: ANN001
                  torques: _Torques | None) -> ca.Function:
    """``F_q(items)`` of the rows ``q_{k+1} - F_q`` of ``b`` (their Jacobian in ``q_{k+1}`` must
    be the identity)."""
    fun = b.fun
    p, h_sym, p_all, zs = _stage_symbols(fun, has_v1, len(items))
    q1 = SX.sym("q1", nq)
    tau0 = None if torques is None else SX.zeros(torques.fun.size1_out(0))
    r = fun(_substitute(sig, items, zs, h_sym, q1, tau0), p)[np.flatnonzero(gap_rows).tolist()]
    Jq1 = ca.jacobian(r, q1)
    identity = (r.shape[0] == q1.shape[0] and Jq1.is_constant()
                and np.array_equal(np.array(ca.evalf(Jq1)), np.eye(q1.shape[0])))
    if not identity:
        raise StagewiseError(f"block {b.name}: rows with q_(k+1) are not q_(k+1) - F(x_k, u_k)")
    F = -ca.substitute(r, q1, SX.zeros(q1.shape[0]))
    return ca.Function("gap_q", [zs, p_all], [F])


def _torques(b: Block, C: _Classifier, Y: VariableLayout, h: float) -> tuple[_Torques, NDArray[np.bool_], NDArray]:
    """``tau = ID_joints`` from the dynamics block's rows ``ID_joints - tau`` (their Jacobian
    with respect to ``tau`` must be ``-I``); the rows' mask and the items' y positions."""
    sig, stage, varying = C.signature(b.index, f"block {b.name}")
    tau_cols = [i for i, (n, _, _) in enumerate(sig) if n == "tau"]
    z, p = SX.sym("z", b.fun.size1_in(0)), SX.sym("p", b.fun.size1_in(1))
    J = ca.jacobian(b.fun(z, p), z)[:, tau_cols]
    rows = np.asarray(ca.DM(J.sparsity(), 1)).sum(axis=1) > 0
    Jt = J[np.flatnonzero(rows).tolist(), :]
    if not (Jt.is_constant() and np.array_equal(np.array(ca.evalf(Jt)), -np.eye(len(tau_cols)))):
        raise StagewiseError(f"block {b.name}: torques do not enter as ID(...) - tau")
    items = [it for it in _items(sig, False) if it[0] != "tau"]
    items, yidx = _y_index(Y, items, stage, f"block {b.name} (torques)", varying)
    zs, h_sym = SX.sym("z", len(items)), SX.sym("h")
    r = b.fun(_substitute(sig, items, zs, h_sym, None, SX.zeros(len(tau_cols))), p)[np.flatnonzero(rows).tolist()]
    params = np.vstack([b.params, np.full((1, b.n_instances), h)])
    return _Torques(ca.Function("torques", [zs, ca.vertcat(p, h_sym)], [r]), items, params), rows, yidx


def _restrict_names(b: Block, rows: NDArray[np.int64]) -> list[tuple[str, slice]]:
    new_of = {int(r): i for i, r in enumerate(rows)}
    out = []
    for name, sl in b.named_rows():
        kept = [new_of[r] for r in range(sl.start, sl.stop) if r in new_of]
        if kept:
            out.append((name, slice(kept[0], kept[-1] + 1)))
    return out


def _gap_block(gap: tuple, Y: VariableLayout) -> Block:
    """``x_{k+1} - [F_q(items_k); v_k + h a_k; g_k]`` for every interval k (``g``: the carried
    globals, :data:`GLOBAL_STATE`, if any)."""
    Fq, items, yidx, params, stage = gap
    nq, nv = Y.component_size("q"), Y.component_size("v")
    ng = carried_size(Y)
    N = Y.n_stages
    if not np.array_equal(stage, np.arange(N)):
        raise StagewiseError("the integration rows must have one instance per interval")
    extra = ([("v", 0, e) for e in range(nv)] + [(GLOBAL_STATE, 0, e) for e in range(ng)]
             + [("a", 0, e) for e in range(nv)])
    all_items = list(dict.fromkeys([*items, *extra]))
    all_items, idx_k = _y_index(Y, all_items, stage, "gap")
    nxt = np.vstack([np.array([Y.indices("q", k + 1) for k in range(N)]).T,
                     np.array([Y.indices("v", k + 1) for k in range(N)]).T]
                    + ([np.array([Y.indices(GLOBAL_STATE, k + 1) for k in range(N)]).T] if ng else []))
    pos = {it: i for i, it in enumerate(all_items)}
    zs = SX.sym("z", len(all_items))
    x1 = SX.sym("x1", nq + nv + ng)
    p = SX.sym("p", Fq.size1_in(1))
    Fq_val = Fq(ca.vertcat(*[zs[pos[it]] for it in items]), p)
    v = ca.vertcat(*[zs[pos[("v", 0, e)]] for e in range(nv)])
    a = ca.vertcat(*[zs[pos[("a", 0, e)]] for e in range(nv)])
    g = ca.vertcat(*[zs[pos[(GLOBAL_STATE, 0, e)]] for e in range(ng)]) if ng else SX(0, 1)
    h = p[-1]
    r = x1 - ca.vertcat(Fq_val, v + h * a, g)
    fun = ca.Function("gap", [ca.vertcat(zs, x1), p], [r])
    names = (("gap/q", slice(0, nq)), ("gap/v", slice(nq, nq + nv)),
             *((("gap/globals", slice(nq + nv, nq + nv + ng)),) if ng else ()))
    return make_block("gap", fun, np.vstack([idx_k, nxt]), params, 0.0, 0.0, False, names, knots=stage)


def _transform_cost(c: CostBlock, C: _Classifier, Y: VariableLayout, h: float,
                    torques: _Torques | None = None) -> CostBlock:
    sig, stage, varying = C.signature(c.index, f"cost {c.name}")
    if any(n == "q" and d == 1 for n, d, _ in sig):
        raise StagewiseError(f"cost {c.name}: depends on q of the next stage")
    has_v1 = any(n == "v" and d == 1 for n, d, _ in sig)
    p = SX.sym("p", c.fun.size1_in(1))
    h_sym = SX.sym("h")
    items, yidx = _y_index(Y, _items(sig, False, torques), stage, f"cost {c.name}", varying)
    zs = SX.sym("z", len(items))
    T, pt = _torque_expr(torques, sig, items, zs)
    val = c.fun(_substitute(sig, items, zs, h_sym, None, T), p)
    if not has_v1 and T is None:
        return CostBlock(c.name, ca.Function(c.fun.name(), [zs, p], [val]), yidx, c.params)
    params = np.vstack([c.params, np.full((1, yidx.shape[1]), h)])
    p_all = ca.vertcat(p, h_sym)
    if T is not None:
        params, p_all = np.vstack([params, torques.params[:, stage]]), ca.vertcat(p_all, pt)
    return CostBlock(c.name, ca.Function(f"{c.fun.name()}_sw", [zs, p_all], [val]), yidx, params)


def build_stagewise(problem: Problem, eliminate_torques: bool = False) -> StagewiseProblem:
    """The stage-wise form of ``problem`` (see the module docstring). With
    ``eliminate_torques``, ``tau_k`` is replaced by the joint rows of the inverse dynamics
    everywhere (18 controls and 18 equality rows fewer per stage) and the torque limits become
    the path rows ``limits/torque``.

    Raises:
        StagewiseError: The problem couples stages in a way the form cannot express.
    """
    L = problem.layout
    h = _scenario_dt(problem)
    Y = stage_layout(L, eliminate_torques)
    C = _Classifier(L)
    torques, joint_rows, tau_block = None, None, None
    if eliminate_torques:
        dyn = [b for b in problem.blocks if _q1_rows(b.fun, C.signature(b.index, b.name)[0]).any()]
        if len(dyn) != 1:
            raise StagewiseError(f"expected one block with integration rows, found {len(dyn)}")
        torques, joint_rows, t_idx = _torques(dyn[0], C, Y, h)
        N = L.n_stages
        lo_t = np.array([problem.lbx[L.indices("tau", k)] for k in range(N)]).T
        hi_t = np.array([problem.ubx[L.indices("tau", k)] for k in range(N)]).T
        tau_block = make_block("limits/torque", torques.fun, t_idx, torques.params, lo_t, hi_t, knots=np.arange(N))
    path: list[Block] = []
    gaps = []
    for b in problem.blocks:
        is_dyn = torques is not None and _q1_rows(b.fun, C.signature(b.index, b.name)[0]).any()
        parts, gap = _transform_block(b, C, Y, h, torques, joint_rows if is_dyn else None)
        path += [blk for blk, _ in parts]
        if gap is not None:
            gaps.append(gap)
    if len(gaps) != 1:
        raise StagewiseError(f"expected one block with integration rows, found {len(gaps)}")
    if tau_block is not None:
        path.append(tau_block)
    gap_block = _gap_block(gaps[0], Y)
    costs = [_transform_cost(c, C, Y, h, torques) for c in problem.costs]
    lo, hi = L.unpack(problem.lbx), L.unpack(problem.ubx)
    _carry_globals(L, lo), _carry_globals(L, hi)
    nv = L.component_size("v")
    lo["a"] = np.full((L.n_stages, nv), -np.inf)
    hi["a"] = np.full((L.n_stages, nv), np.inf)
    lby, uby = Y.pack(lo), Y.pack(hi)
    sw = StagewiseProblem(problem, Y, h, [gap_block], gap_block.name, costs, lby, uby, torque_block=tau_block)
    blocks, dropped = _drop_implied(path, Y, lby, uby, sw.y0(), gap_block.name)
    sw.blocks += blocks
    sw.dropped = dropped
    return sw

"""Helpers of :mod:`roloma.nlp.stagewise`: where each variable of a block sits (component,
knot, element), the substitutions ``v_{k+1} = v_k + h a_k`` and ``tau_k = ID_joints(...)``,
and the dropping of rows implied by fixed variables."""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np
from numpy.typing import NDArray

from ..errors import RolomaError
from .assembly import Block
from .variables import VariableLayout

SX = ca.SX

#: A row of stage 0 over fixed variables is dropped only if it holds there to this [row units].
DROP_RESIDUAL_TOL = 1e-8
#: A row of knot N over ``q_N`` repeats one of knot N-1 if its parameters and bounds are that
#: one's to this (absolute) [parameter units]: targets computed two ways can differ by an ulp
#: (the bucket's hand target did, 1.1e-16 m), and a repeated row kept makes the rows linearly
#: dependent; the one dropped then holds to about this where the other holds.
REPEAT_PARAM_TOL = 1e-12
#: Name of the stage-wise state component that carries the problem's global components (their
#: concatenation, in layout order) at every stage, constant over the stages.
GLOBAL_STATE = "globals"


def carried_size(Y: VariableLayout) -> int:
    """The size of :data:`GLOBAL_STATE` in the stage-wise layout ``Y`` (0: it carries no globals)."""
    return Y.component_size(GLOBAL_STATE) if any(n == GLOBAL_STATE for n, _ in Y.terminal) else 0


class StagewiseError(RolomaError):
    """The problem does not have the stage-wise structure :mod:`roloma.nlp.stagewise` can express."""


class _Classifier:
    """(component, knot, element) of every position of the problem's vector; the global
    components' positions are elements of :data:`GLOBAL_STATE` at no knot (-1)."""

    def __init__(self, layout: VariableLayout) -> None:
        n = layout.size
        self.name = np.empty(n, dtype=object)
        self.knot = np.full(n, -1, dtype=np.int64)
        self.elem = np.full(n, -1, dtype=np.int64)
        for k in range(layout.n_stages + 1):
            parts = layout.stage if k < layout.n_stages else layout.terminal
            for name, _ in parts:
                idx = layout.indices(name, k)
                self.name[idx], self.knot[idx], self.elem[idx] = name, k, np.arange(len(idx))
        off = 0
        for name, size in layout.globals:
            idx = layout.global_indices(name)
            self.name[idx], self.elem[idx] = GLOBAL_STATE, off + np.arange(size)
            off += size

    def signature(self, index: NDArray[np.int64], what: str
                  ) -> tuple[list[tuple[str, int, int]], NDArray[np.int64], dict[int, NDArray[np.int64]]]:
        """Per row of ``index`` (nz, K): ``(name, knot - stage, element)``, equal for all
        instances, the stage (smallest knot) of every instance, and for the rows on global
        components (``(GLOBAL_STATE, 0, element at instance 0)``, taken at the instance's stage)
        their elements at every instance, which may differ (a foot location per stance phase)."""
        is_global = self.name[index[:, 0]] == GLOBAL_STATE
        if np.any((self.name[index] == GLOBAL_STATE) != is_global[:, None]):
            raise StagewiseError(f"{what}: instances do not share one stage pattern")
        if is_global.all():
            raise StagewiseError(f"{what}: uses global components only")
        knots = self.knot[index[~is_global]]
        stage = knots.min(axis=0)
        dk = np.zeros(index.shape, dtype=np.int64)
        dk[~is_global] = knots - stage[None, :]
        sig = [(self.name[index[i, 0]], int(dk[i, 0]), int(self.elem[index[i, 0]])) for i in range(index.shape[0])]
        local = index[~is_global]
        same = (np.all(dk == dk[:, :1]) and np.all(self.elem[local] == self.elem[local[:, :1]])
                and all(np.all(self.name[index[i]] == sig[i][0]) for i in range(index.shape[0])))
        if not same:
            raise StagewiseError(f"{what}: instances do not share one stage pattern")
        for name, d, _ in sig:
            if d > 1 or (d == 1 and name not in ("q", "v")):
                raise StagewiseError(f"{what}: couples {name} of stage k + {d} to stage k")
        varying = {int(self.elem[index[i, 0]]): self.elem[index[i]] for i in np.flatnonzero(is_global)}
        return sig, stage, varying


@dataclass
class _Torques:
    """``tau_k = ID_joints(items_k, params_k)`` when the torques are eliminated."""

    fun: ca.Function  # (z over items, p) -> tau
    items: list[tuple[str, int, int]]
    params: NDArray[np.float64]  # (n_p, N)


def _substitute(sig, items: list[tuple[str, int, int]], zs: SX, h: SX, q1: SX | None,  # noqa: ANN001
                tau: SX | None = None) -> SX:
    """The block's original ``z`` as a function of the stage-wise items ``zs``:
    ``v_{k+1} = v_k + h a_k``; ``q_{k+1}`` from ``q1`` (zeros when None); eliminated torques
    from ``tau``."""
    pos = {it: i for i, it in enumerate(items)}
    parts = []
    for name, d, e in sig:
        if name == "tau" and tau is not None:
            parts.append(tau[e])
        elif d == 0:
            parts.append(zs[pos[(name, 0, e)]])
        elif name == "v":
            parts.append(zs[pos[("v", 0, e)]] + h * zs[pos[("a", 0, e)]])
        else:
            parts.append(q1[e] if q1 is not None else SX(0))
    return ca.vertcat(*parts)


def _items(sig, with_q1: bool, torques: _Torques | None = None) -> list[tuple[str, int, int]]:  # noqa: ANN001
    out: set[tuple[str, int, int]] = set()
    for name, d, e in sig:
        if name == "tau" and torques is not None:
            out.update(torques.items)
        elif d == 0:
            out.add((name, 0, e))
        elif name == "v":
            out.update({("v", 0, e), ("a", 0, e)})
        elif with_q1:
            out.add(("q", 1, e))
    return list(out)


def _torque_expr(torques: _Torques | None, sig, items, zs: SX) -> tuple[SX | None, SX | None]:  # noqa: ANN001
    """(tau expression, its parameter symbol) when ``sig`` uses eliminated torques."""
    if torques is None or not any(n == "tau" for n, _, _ in sig):
        return None, None
    pos = {it: i for i, it in enumerate(items)}
    pt = SX.sym("pt", torques.params.shape[0])
    return torques.fun(ca.vertcat(*[zs[pos[it]] for it in torques.items]), pt), pt


def _y_index(Y: VariableLayout, items, stage: NDArray[np.int64], what: str,  # noqa: ANN001
             varying: dict[int, NDArray[np.int64]] | None = None) -> tuple[list, NDArray[np.int64]]:
    """Items sorted by their position in ``y`` and their (n_items, K) positions; the global
    items' elements per instance from ``varying`` (:meth:`_Classifier.signature`)."""
    stage = np.asarray(stage, dtype=np.int64)
    varying = varying or {}

    def element(n: str, e: int):  # noqa: ANN202
        return varying.get(e, e) if n == GLOBAL_STATE else e

    idx = np.array([Y.start_positions(n, stage + d) + element(n, e) for n, d, e in items],
                   dtype=np.int64).reshape(len(items), len(stage))
    order = np.argsort(idx[:, 0], kind="stable")
    idx = idx[order]
    if np.any(np.diff(idx, axis=0) <= 0):
        raise StagewiseError(f"{what}: variables out of order in some stage")
    return [items[i] for i in order], idx


def _rows_depending_on_q1(fun: ca.Function, sig) -> NDArray[np.bool_]:  # noqa: ANN001
    z = SX.sym("z", fun.size1_in(0))
    p = SX.sym("p", fun.size1_in(1))
    J = ca.jacobian(fun(z, p), z)
    cols = [i for i, (n, d, _) in enumerate(sig) if n == "q" and d == 1]
    if not cols:
        return np.zeros(fun.size1_out(0), dtype=bool)
    return np.asarray(ca.DM(J[:, cols].sparsity(), 1)).sum(axis=1) > 0


def _keep(b: Block, keep: NDArray[np.bool_]) -> Block:
    return Block(b.name, b.fun, b.index[:, keep], b.params[:, keep], b.lb[:, keep], b.ub[:, keep], b.linear,
                 b.row_names, b.knots[keep])


def _repeats(a: NDArray, b: NDArray) -> bool:
    """``a`` and ``b`` are equal to :data:`REPEAT_PARAM_TOL` (infinite bounds equal, NaN never)."""
    return bool(np.allclose(a, b, rtol=0.0, atol=REPEAT_PARAM_TOL))


def _drop_implied(blocks: list[Block], Y: VariableLayout, lby: NDArray, uby: NDArray, y_fix: NDArray,
                  gap: str) -> tuple[list[Block], list[tuple[str, int]]]:
    """Drop the row instances implied by fixed variables (see the module docstring)."""
    N = Y.n_stages
    fixed = lby == uby
    vN = Y.indices("v", N)
    terminal_rest = bool(np.all(fixed[vN]) and np.all(lby[vN] == 0.0))
    # at rest at the end q_N = q_(N-1), and the globals are the same at every stage
    qN = set(Y.indices("q", N).tolist())
    if carried_size(Y):
        qN |= set(Y.indices(GLOBAL_STATE, N).tolist())
    out, dropped = [], []
    for b in blocks:
        if b.name == gap:
            out.append(b)
            continue
        keep = np.ones(b.n_instances, dtype=bool)
        for j in np.flatnonzero(b.knots == 0):
            cols = b.index[:, j]
            if np.all(fixed[cols]):
                r = np.array(b.fun(y_fix[cols], b.params[:, j])).ravel()
                if np.all(r >= b.lb[:, j] - DROP_RESIDUAL_TOL) and np.all(r <= b.ub[:, j] + DROP_RESIDUAL_TOL):
                    keep[j] = False
        if terminal_rest:
            prev = np.flatnonzero(b.knots == N - 1)
            for j in np.flatnonzero(b.knots == N):
                if not set(b.index[:, j].tolist()) <= qN:
                    continue
                for i in prev:
                    if (_repeats(b.params[:, i], b.params[:, j]) and _repeats(b.lb[:, i], b.lb[:, j])
                            and _repeats(b.ub[:, i], b.ub[:, j])
                            and np.array_equal(b.index[:, j] - b.index[:, i], np.full(b.index.shape[0], Y.stage_size))):
                        keep[j] = False
                        break
        dropped += [(b.name, int(b.knots[j])) for j in np.flatnonzero(~keep)]
        if keep.any():
            out.append(_keep(b, keep) if not keep.all() else b)
    return out, dropped

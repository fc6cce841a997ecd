"""The stages of the batched Riccati recursion (:mod:`roloma.solve.riccati_fast`) and their
groups: the chunks a group's stages are processed in, the blocks of a stage's rows that no
nonzero couples, the rows' pivots, the group's stacked record, and why a batch declines (a
stage whose rows lack full rank, with the rows a linear dependence combines).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from .riccati import RANK_RTOL

Array = NDArray[np.float64]
Index = NDArray[np.int64]


def compiled():  # noqa: ANN201 - the module
    """The compiled kernels (:mod:`roloma.solve.riccati_kernels`), imported on first use: numba
    loads with the first Riccati solve, not with ``import roloma``."""
    from . import riccati_kernels

    return riccati_kernels


#: Stages per batch: each group of stages is processed in contiguous chunks of about this many,
#: whose batched products then stay in a core's cache. The reduced Hessians of the wheel's 199
#: stages at 50 Hz: Problem 1 37 ms in one batch, 31 ms in chunks of 25 (50: 33, 16: 32, 8: 37);
#: Problem 3 83 and 73 ms; ``J_I' Sigma_s J_I`` of Problem 3 21 and 17.5 ms; the same numbers
#: bit for bit (docs/perf-notes.md, session 2026-12-17) [stages].
CHUNK_STAGES = 25


def stage_chunks(n: int) -> list[slice]:
    """``range(n)`` as contiguous slices of nearly equal length, about :data:`CHUNK_STAGES`
    each (one slice if ``n`` is smaller)."""
    parts = max(1, round(n / CHUNK_STAGES))
    bounds = [round(i * n / parts) for i in range(parts + 1)]
    return [slice(a, b) for a, b in zip(bounds[:-1], bounds[1:])]


#: A pivot's coefficient must be at least this fraction of its row's largest control
#: coefficient (threshold pivoting: the substitution ``du_p = -(C1W du_w + ...) / d`` then
#: amplifies no row by more than 1 / PIVOT_RTOL) [-].
PIVOT_RTOL = 0.1


def _run(idx: Index) -> Index | slice:
    """``idx`` as a slice if its sorted entries are consecutive (indexing with it then takes a
    view, not a copy), else ``idx``."""
    return slice(int(idx[0]), int(idx[-1]) + 1) if idx[-1] - idx[0] == idx.size - 1 else idx


def _contiguous_chunks(ks: Index) -> list[slice]:
    """The positions of sorted stages ``ks`` as runs of consecutive stages, each in chunks of
    about :data:`CHUNK_STAGES` (:func:`stage_chunks`)."""
    breaks = np.flatnonzero(np.diff(ks) != 1) + 1
    bounds = [0, *breaks.tolist(), ks.size]
    return [slice(a + c.start, a + c.stop) for a, b in zip(bounds[:-1], bounds[1:])
            for c in stage_chunks(b - a)]


def _blocks(pattern: NDArray[np.bool_]) -> list[tuple[Index, Index]]:
    """The rows and columns of the nonzero ``pattern`` (r, n) grouped into blocks that no
    nonzero couples (the connected components of its bipartite graph), each as (rows, columns)
    sorted; the columns no row touches as one last block without rows."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    r, n = pattern.shape
    i, j = np.nonzero(pattern)
    graph = coo_matrix((np.ones(i.size), (i, r + j)), shape=(r + n, r + n))
    _, label = connected_components(graph, directed=False)
    free = np.flatnonzero(~pattern.any(axis=0))
    out = []
    for c in np.unique(label[:r]):
        rows = np.flatnonzero(label[:r] == c)
        cols = np.flatnonzero(label[r:] == c)
        out.append((rows, cols))
    if free.size:
        out.append((np.zeros(0, dtype=np.int64), free))
    return out


def _pivots(D: Array, m: int, B: Array) -> NDArray[np.int64]:
    """For stacked stages' rows ``D`` (g, rows, nu), of which the first ``m`` are control rows,
    and dynamics ``B`` (g, nx, nu): per stage and control row, its pivot column or -1 (g, m) (a
    column with one nonzero in ``D[:, :m]``, none in ``B``, of at least :data:`PIVOT_RTOL` of
    its row's largest entry; one pivot per row, the first such column;
    :func:`~roloma.solve.riccati_split_kernels.pivot_columns`)."""
    out = np.empty((D.shape[0], m), dtype=np.int64)
    compiled().pivot_columns(np.ascontiguousarray(D), m, np.ascontiguousarray(B), PIVOT_RTOL, out)
    return out


def _same_rows(a: NDArray) -> tuple[NDArray, NDArray[np.int64]]:
    """The distinct rows of ``a`` (g, m) and each row's index among them (as ``np.unique(a,
    axis=0, return_inverse=True)``, without its sort when every row is the first)."""
    if a.shape[0] == 0 or bool((a == a[:1]).all()):
        return a[:1], np.zeros(a.shape[0], dtype=np.int64)
    uniq, inv = np.unique(a, axis=0, return_inverse=True)
    return uniq, inv.reshape(-1)


@dataclass
class _Group:
    """Stages whose rows have the same shape and pivots, with their stacked matrices."""

    ks: Index  # the stages
    ctrl: Index  # their control rows (the same for every stage of the group)
    state_next: Index  # the next stages' state rows
    Cn: Array  # (g, m_s, nx) the next stages' state rows' coefficients
    H: Array  # (g, nz, nz) stage Hessians
    cB: Index  # the controls the dynamics depend on
    Bc: Array  # (g, nx, cB.size) the dynamics' columns of those
    X: Array  # (g, nu, r) right inverse of Du
    K0: Array  # (g, nu, nx) du = K0 dx + Z dw + k0
    Z: Array  # (g, nu, nw) null-space basis of Du


#: A row takes part in a linear dependence if its weight in a left null vector of its stage's
#: rows is at least this fraction of the vector's largest weight [-].
DEPENDENT_WEIGHT_RTOL = 1e-3


@dataclass(frozen=True)
class Declined:
    """Why :meth:`~roloma.solve.riccati_fast.FastRiccati.prepare` declined: stage ``stage``'s rows in its controls (its
    control rows, then stage ``stage + 1``'s state rows through the dynamics) have rank ``rank``
    of ``n_rows`` on ``n_controls`` controls; ``dependent``: those rows a linear dependence
    combines, each as (its stage, its row among that stage's rows)."""

    stage: int
    rank: int
    n_rows: int
    n_controls: int
    dependent: tuple[tuple[int, int], ...]


def _diagnose(ks: Index, Du: Array, ctrl: Index, state_next: Index) -> Declined | None:
    """The first stage of ``ks`` whose stacked rows ``Du`` (g, rows, nu; the control rows
    ``ctrl`` of the stage, then the state rows ``state_next`` of the next) lack full row rank
    (to :data:`~roloma.solve.riccati.RANK_RTOL`), with the rows its left null space combines; None
    if every stage's rows have full rank."""
    mc = ctrl.size
    for p, k in enumerate(ks.tolist()):
        U, sv, _ = np.linalg.svd(Du[p], full_matrices=True)
        tol = RANK_RTOL * max(1.0, float(sv[0]) if sv.size else 0.0)
        rank = int(np.sum(sv > tol))
        if rank == Du.shape[1]:
            continue
        weight = np.abs(U[:, rank:]).max(axis=1)
        rows = np.flatnonzero(weight >= DEPENDENT_WEIGHT_RTOL * weight.max())
        dep = tuple((k, int(ctrl[i])) if i < mc else (k + 1, int(state_next[i - mc])) for i in rows)
        return Declined(k, rank, Du.shape[1], Du.shape[2], dep)
    return None

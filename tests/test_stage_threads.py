"""The Riccati solver's per-stage loops on several threads (roloma.solve.stage_threads): the
same numbers as one thread, bit for bit; the QR factorizations inside them the same as NumPy's;
a forked child of a process that used the threads runs the serial loops."""

from __future__ import annotations

import multiprocessing

import numba
import numpy as np
import pytest

from roloma.errors import RolomaError
from roloma.nlp.guess import initial_guess
from roloma.nlp.problem3 import WarmStart, build_problem3
from roloma.nlp.scenario import resolve
from roloma.solve import SolverOptions, solve
from roloma.solve import riccati_kernels as rk
from roloma.solve.stage_threads import current_threads, stage_threads
from roloma.task import preset_task

TWO_THREADS = numba.config.NUMBA_NUM_THREADS >= 2


def _split(Du: np.ndarray, threads: int) -> tuple[np.ndarray, ...]:
    g, m, n = Du.shape
    X2, Z2, diag = np.zeros((g, n, m)), np.zeros((g, n, n - m)), np.empty((g, m))
    rows, cols = np.arange(m), np.arange(n)
    with stage_threads(threads):
        rk.block_split(np.ascontiguousarray(Du), rows, cols, rows, cols, 0, X2, Z2, diag, 0)
    return X2, Z2, diag


@pytest.mark.parametrize("threads", [1, 2])
def test_block_split_is_numpys_complete_qr(threads: int) -> None:
    """For stacked rows ``C`` (g, m, n): the null-space basis is the last ``n - m`` columns of
    NumPy's complete QR factorization of ``C'`` and the diagonal ``|R|``'s, bit for bit (the
    same LAPACK calls), and ``X2`` a right inverse of ``C`` (``C X2 = I``, in the range of
    ``C'``: the minimum-norm one), to 1e-12."""
    rng = np.random.default_rng(3)
    Du = rng.standard_normal((7, 5, 12))
    X2, Z2, diag = _split(Du, threads)
    Q, R = np.linalg.qr(np.swapaxes(Du, 1, 2), mode="complete")
    assert np.array_equal(Z2, Q[:, :, 5:])
    assert np.array_equal(diag, np.abs(np.diagonal(R[:, :5, :], axis1=1, axis2=2)))
    for C, X in zip(Du, X2):
        np.testing.assert_allclose(C @ X, np.eye(5), atol=1e-12)
        np.testing.assert_allclose(X, np.linalg.pinv(C), atol=1e-12)


def test_block_split_of_a_zero_row_reports_it_without_dividing() -> None:
    """A zero row gives an exact zero on ``R``'s diagonal (the caller's rank test refuses the
    stage) and no right inverse for that stage, with no division by zero; the other stages are
    split as usual."""
    rng = np.random.default_rng(4)
    Du = rng.standard_normal((3, 2, 6))
    Du[1, 1] = 0.0
    X2, _, diag = _split(Du, 1)
    assert diag[1].min() == 0.0 and diag[[0, 2]].min() > 0.0
    assert not X2[1].any()
    np.testing.assert_allclose(Du[0] @ X2[0], np.eye(2), atol=1e-12)


@pytest.fixture(scope="module")
def small_problem3(robot, sym):  # noqa: ANN001, ANN201
    """Problem 3 of a short wheel turn at 10 Hz (acceleration cost 0.01) from the initial guess."""
    task = preset_task("wheel", duration_s=0.5, sweep_deg=20.0, rate_hz=10)
    guess = initial_guess(resolve(task, robot))
    N = guess.tau.shape[0]
    return build_problem3(task, robot, WarmStart(guess, np.full(N, 50.0), np.zeros((N, 3 * len(robot.feet), 3))),
                          sym=sym, smoothness=1e-2)


@pytest.mark.skipif(not TWO_THREADS, reason="numba has one thread here")
def test_two_threads_take_the_same_iterates_bit_for_bit(small_problem3) -> None:  # noqa: ANN001
    """The Riccati solve of a small Problem 3 (its SUF rows included) on one and on two threads:
    the same iterations, objective and solution, bit for bit (every stage's numbers come from
    the same operations whichever thread computes them)."""
    runs = {n: solve(small_problem3, SolverOptions(solver="riccati", threads=n, max_iter=25, fallback=False))
            for n in (1, 2)}
    assert runs[1].stats["threads"] == 1 and runs[2].stats["threads"] == 2
    assert runs[1].iterations == runs[2].iterations > 5
    assert runs[1].objective == runs[2].objective
    assert np.array_equal(runs[1].x, runs[2].x)


def _child(queue) -> None:  # noqa: ANN001
    rng = np.random.default_rng(5)
    K0, Z = rng.standard_normal((4, 6, 3)), rng.standard_normal((4, 6, 2))
    TxTx, TwTx = np.empty((4, 3, 3)), np.zeros((4, 2, 3))
    with stage_threads(2) as n:
        rk.shift_parts(K0, Z, TxTx, TwTx)
    queue.put((n, TxTx))


@pytest.mark.skipif(not TWO_THREADS, reason="numba has one thread here")
def test_a_forked_child_of_a_threaded_process_runs_the_serial_loops() -> None:
    """GNU OpenMP terminates a forked child that starts its threads after the parent did; after
    a threaded loop here, a forked child asked for two threads gets one and computes the same
    numbers (it would be killed otherwise)."""
    rng = np.random.default_rng(5)
    K0, Z = rng.standard_normal((4, 6, 3)), rng.standard_normal((4, 6, 2))
    TxTx, TwTx = np.empty((4, 3, 3)), np.zeros((4, 2, 3))
    with stage_threads(2) as n:
        assert n == 2 and current_threads() == 2
        rk.shift_parts(K0, Z, TxTx, TwTx)
    assert current_threads() == 1
    ctx = multiprocessing.get_context("fork")
    queue = ctx.Queue()
    child = ctx.Process(target=_child, args=(queue,))
    child.start()
    n_child, TxTx_child = queue.get(timeout=60)
    child.join(timeout=60)
    assert child.exitcode == 0
    assert n_child == 1
    assert np.array_equal(TxTx_child, TxTx)


def test_threads_must_be_a_positive_count() -> None:
    with pytest.raises(RolomaError, match="threads"):
        SolverOptions(threads=0)
    assert SolverOptions(threads=3).threads == 3 and SolverOptions().threads is None


@pytest.mark.parametrize("threads", [1, 2])
def test_the_scatters_equal_numpys_and_sum_duplicates_in_order(threads: int) -> None:
    """``take_into`` is NumPy's gather-scatter (with and without factors); ``scatter_values``
    sets a position from its first entry and adds the others in their order, stage by stage,
    as a sequential loop over the entries does: the same numbers bit for bit on any count of
    threads."""
    rng = np.random.default_rng(8)
    vals = rng.standard_normal(50_000)
    src = rng.integers(0, vals.size, 30_000)
    dest = rng.permutation(40_000)[:30_000]
    scale = rng.uniform(0.5, 2.0, 30_000)
    for factor in (np.zeros(0), scale):
        out, ref = np.full(40_000, 7.0), np.full(40_000, 7.0)
        ref[dest] = vals[src] * factor if factor.size else vals[src]
        with stage_threads(threads):
            rk.take_into(out, dest, vals, src, factor)
        assert np.array_equal(out, ref)
    K, size = 6, 50  # six stages of 50 entries each, positions repeated inside a stage
    dest = np.concatenate([k * size + rng.integers(0, size, 400) for k in range(K)])
    order_in = rng.permutation(dest.size)  # the entries not sorted by stage
    dest = dest[order_in]
    vals = rng.standard_normal(dest.size)
    _, first_at = np.unique(dest, return_index=True)
    first = np.zeros(dest.size, dtype=bool)
    first[first_at] = True
    ref = np.full(K * size, 3.0)
    for i in range(dest.size):
        ref[dest[i]] = vals[i] if first[i] else ref[dest[i]] + vals[i]
    stage = dest // size
    order = np.argsort(stage, kind="stable").astype(np.int64)
    ptr = np.searchsorted(stage[order], np.arange(K + 1)).astype(np.int64)
    out = np.full(K * size, 3.0)
    with stage_threads(threads):
        rk.scatter_values(out, dest.astype(np.int64), first, vals, order, ptr)
    assert np.array_equal(out, ref)

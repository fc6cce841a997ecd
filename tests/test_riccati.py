"""The Riccati recursion (roloma.solve.riccati) against a dense solve of the same KKT system."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from roloma.solve.riccati import InertiaError, StageData, factorize


def _random_rhs(rng, stages):
    """Random right-hand sides ``h``, ``e``, ``b`` of the stages' sizes."""
    h = [rng.standard_normal(s.H.shape[0]) for s in stages]
    e = [rng.standard_normal(s.C.shape[0]) for s in stages]
    b = [rng.standard_normal(s.nx) for s in stages[:-1]]
    return h, e, b


def _random_problem(rng, N=6, nx=4, nu=3, indefinite=False):
    stages = []
    for k in range(N + 1):
        nz = nx + (nu if k < N else 0)
        M = rng.standard_normal((nz, nz))
        H = M @ M.T + 0.1 * np.eye(nz)
        if indefinite:
            H -= 0.5 * np.eye(nz)  # indefinite, positive on the constraints' null space or not
        if k < N:
            # one control row, one state-only row (pushed back), at odd stages
            rows = [rng.standard_normal(nz)]
            if k % 2:
                rows.append(np.concatenate([rng.standard_normal(nx), np.zeros(nu)]))
            C = np.array(rows)
            A, B = rng.standard_normal((nx, nx)), rng.standard_normal((nx, nu))
        else:
            C = rng.standard_normal((2, nx))  # terminal rows on the state
            A, B = np.zeros((0, nx)), np.zeros((0, 0))
        stages.append(StageData(H, C, A, B, nx))
    return stages, *_random_rhs(rng, stages)


def _dense_kkt(stages, h, e, b, delta=0.0):
    """The KKT matrix of the stage problem over (z_0..z_N, nu, pi) and its right-hand side."""
    N = len(stages) - 1
    nz = [s.H.shape[0] for s in stages]
    off = np.concatenate([[0], np.cumsum(nz)])
    n = off[-1]
    rows_C = [s.C.shape[0] for s in stages]
    m = sum(rows_C) + sum(s.nx for s in stages[1:])
    W = np.zeros((n, n))
    J = np.zeros((m, n))
    rhs_x, rhs_c = np.zeros(n), np.zeros(m)
    r = 0
    for k, s in enumerate(stages):
        sl = slice(off[k], off[k + 1])
        W[sl, sl] = s.H + delta * np.eye(nz[k])
        rhs_x[sl] = -h[k]
        J[r:r + rows_C[k], sl] = s.C
        rhs_c[r:r + rows_C[k]] = -e[k]
        r += rows_C[k]
    for k in range(N):  # A dx + B du + b - dx_{k+1} = 0
        s = stages[k]
        J[r:r + s.nx, off[k]:off[k] + s.nx] = s.A
        J[r:r + s.nx, off[k] + s.nx:off[k + 1]] = s.B
        J[r:r + s.nx, off[k + 1]:off[k + 1] + stages[k + 1].nx] = -np.eye(stages[k + 1].nx)
        rhs_c[r:r + s.nx] = -b[k]
        r += s.nx
    K = np.block([[W, J.T], [J, np.zeros((m, m))]])
    return K, np.concatenate([rhs_x, rhs_c]), n, off, rows_C


def _assert_dense_solution(solution, stages, h, e, b, delta=0.0):
    """Step, row and dynamics multipliers ``solution`` equal the dense KKT solve's to 1e-8."""
    dz, nu, pi = solution
    K, rhs, n, _, rows_C = _dense_kkt(stages, h, e, b, delta=delta)
    sol = np.linalg.solve(K, rhs)
    nC = sum(rows_C)
    np.testing.assert_allclose(np.concatenate(dz), sol[:n], atol=1e-8, rtol=1e-8)
    np.testing.assert_allclose(np.concatenate(nu), sol[n:n + nC], atol=1e-8, rtol=1e-8)
    np.testing.assert_allclose(np.concatenate(pi), sol[n + nC:], atol=1e-8, rtol=1e-8)


@pytest.mark.parametrize("seed", range(5))
def test_step_and_multipliers_equal_a_dense_kkt_solve(seed):
    rng = np.random.default_rng(seed)
    stages, h, e, b = _random_problem(rng)
    _assert_dense_solution(factorize(stages).solve(h, e, b), stages, h, e, b)


def _inertia_ok(K, n):
    ev = np.linalg.eigvalsh(K)
    return int(np.sum(ev > 0)) == n and int(np.sum(ev < 0)) == K.shape[0] - n


@pytest.mark.parametrize("seed", range(12))
def test_inertia_error_exactly_when_the_kkt_inertia_is_wrong(seed):
    rng = np.random.default_rng(100 + seed)
    stages, h, e, b = _random_problem(rng, indefinite=True)
    K, _, n, _, _ = _dense_kkt(stages, h, e, b)
    try:
        factorize(stages)
        ok = True
    except InertiaError:
        ok = False
    assert ok == _inertia_ok(K, n)
    # a large enough shift always gives the right inertia
    fac = factorize(stages, delta=10.0)
    K2, rhs2, n, _, _ = _dense_kkt(stages, h, e, b, delta=10.0)
    assert _inertia_ok(K2, n)
    dz, _, _ = fac.solve(h, e, b)
    np.testing.assert_allclose(np.concatenate(dz), np.linalg.solve(K2, rhs2)[:n], atol=1e-8)


@pytest.mark.parametrize("seed", range(5))
def test_batched_recursion_equals_the_dense_kkt_solve(seed):
    """The batched fast path (one-stage pushes) gives the dense solution too, with a shift."""
    from roloma.solve.riccati_fast import FastRiccati

    rng = np.random.default_rng(seed)
    stages, h, e, b = _random_problem(rng)
    for delta in (0.0, 0.7):
        fast = FastRiccati(stages).prepare()
        assert fast is not None
        _assert_dense_solution(fast.factorize(delta).solve(h, e, b), stages, h, e, b, delta)
    # the reduced Hessians built with a shift delta0 (the first one tried), then factorized with
    # it, with a larger one and with none
    fast = FastRiccati(stages).prepare(delta0=0.3)
    for delta in (0.3, 2.0, 0.0):
        _assert_dense_solution(fast.factorize(delta).solve(h, e, b), stages, h, e, b, delta)


@pytest.mark.parametrize("seed", range(4))
def test_batched_recursion_with_sparse_hessians_equals_the_dense_kkt_solve(seed):
    """The reduced stages' products with ``Huu`` and ``Hux`` run over the union of the group's
    nonzeros (``riccati_split_kernels.control_pattern``); with Hessians whose sparsity differs from
    stage to stage (and a control with no curvature at all) the step is still the dense one."""
    from roloma.solve.riccati_fast import FastRiccati

    rng = np.random.default_rng(40 + seed)
    stages, h, e, b = _random_problem(rng, N=7, nx=4, nu=5)
    for k, st in enumerate(stages[:-1]):
        keep = rng.random(st.H.shape) < 0.35
        keep = keep | keep.T
        keep[4 + k % 5, :] = keep[:, 4 + k % 5] = False  # one control without curvature per stage
        Hs = np.where(keep, st.H, 0.0)
        off = np.abs(Hs).sum(axis=1) - np.abs(Hs.diagonal())
        Hs[np.diag_indices_from(Hs)] = np.where(keep.any(axis=1), off + 0.1, 0.0)
        st.H[:] = Hs  # diagonally dominant where it has curvature
    compared = 0
    for delta in (0.0, 2.5):
        try:
            sol = FastRiccati(stages).prepare(delta0=delta).factorize(delta).solve(h, e, b)
        except InertiaError:
            assert delta == 0.0  # the control without curvature may leave the unshifted one singular
            continue
        _assert_dense_solution(sol, stages, h, e, b, delta)
        compared += 1
    assert compared >= 1


def test_control_pattern_is_the_union_of_the_control_rows_nonzeros():
    """``riccati_split_kernels.control_pattern`` against NumPy: the nonzeros of ``H[:, nx:, :]`` over
    all stages, split into the controls' (``Huu``) and the states' (``Hux``) columns, each row's
    ascending."""
    from roloma.solve.riccati_groups import compiled

    rng = np.random.default_rng(7)
    nx, nu, g = 3, 6, 4
    H = np.where(rng.random((g, nx + nu, nx + nu)) < 0.2, rng.standard_normal((g, nx + nu, nx + nu)), 0.0)
    uu_ptr, uu_idx, ux_ptr, ux_idx = compiled().control_pattern(H, nx)
    union = (H[:, nx:, :] != 0.0).any(axis=0)
    for i in range(nu):
        assert uu_idx[uu_ptr[i]:uu_ptr[i + 1]].tolist() == (np.flatnonzero(union[i, nx:])).tolist()
        assert ux_idx[ux_ptr[i]:ux_ptr[i + 1]].tolist() == np.flatnonzero(union[i, :nx]).tolist()


def test_batched_recursion_declines_rows_it_cannot_push_once():
    """More pushed rows than controls: the fast path says no (the general one handles it)."""
    from roloma.solve.riccati_fast import FastRiccati

    rng = np.random.default_rng(7)
    stages, h, e, b = _random_problem(rng, nu=2)
    assert FastRiccati(stages).prepare() is None
    dz, _, _ = factorize(stages).solve(h, e, b)
    K, rhs, n, _, _ = _dense_kkt(stages, h, e, b)
    np.testing.assert_allclose(np.concatenate(dz), np.linalg.solve(K, rhs)[:n], atol=1e-7)


def test_a_declined_recursion_names_the_linearly_dependent_rows():
    """A stage whose control rows repeat one another (a row and twice it): the batched recursion
    declines, and its diagnosis names exactly those two rows of that stage, with the rank
    numpy's matrix_rank finds for the stage's rows in its controls (its own control rows and
    the next stage's state row through the dynamics)."""
    from roloma.solve.riccati_fast import FastRiccati

    rng = np.random.default_rng(3)
    stages, *_ = _random_problem(rng, nu=3)
    st = stages[2]
    stages[2] = StageData(st.H, np.vstack([st.C, 2.0 * st.C[:1]]), st.A, st.B, st.nx)
    fast = FastRiccati(stages)
    assert fast.prepare() is None
    d = fast.declined
    nx = st.nx
    rows_u = np.vstack([stages[2].C[:, nx:], stages[3].C[1:, :nx] @ stages[2].B])  # stage 3's state row pushed
    assert d.stage == 2 and d.n_rows == rows_u.shape[0] == 3 and d.n_controls == 3
    assert d.rank == np.linalg.matrix_rank(rows_u) == 2
    assert sorted(d.dependent) == [(2, 0), (2, 1)]


def _pivot_problem(rng, N=6, nx=4, npiv=3, nw=3, indefinite=False):
    """Stages whose first control rows each fix one control (a -1 there, none elsewhere, none in
    the dynamics), as the inverse-dynamics joint rows fix the torques; the other rows dense."""
    stages = []
    nu = npiv + nw
    for k in range(N + 1):
        nz = nx + (nu if k < N else 0)
        M = rng.standard_normal((nz, nz))
        H = M @ M.T + 0.1 * np.eye(nz) - (0.8 * np.eye(nz) if indefinite else 0.0)
        if k < N:
            rows = []
            for i in range(npiv):
                r = np.concatenate([rng.standard_normal(nx), np.zeros(npiv), rng.standard_normal(nw)])
                r[nx + i] = -1.0
                rows.append(r)
            rows.append(np.concatenate([rng.standard_normal(nx), np.zeros(npiv), rng.standard_normal(nw)]))
            if k % 2:
                rows.append(np.concatenate([rng.standard_normal(nx), np.zeros(nu)]))
            C = np.array(rows)
            A = rng.standard_normal((nx, nx))
            B = np.concatenate([np.zeros((nx, npiv)), rng.standard_normal((nx, nw))], axis=1)
        else:
            C = rng.standard_normal((1, nx))
            A, B = np.zeros((0, nx)), np.zeros((0, 0))
        stages.append(StageData(H, C, A, B, nx))
    return stages, *_random_rhs(rng, stages)


@pytest.mark.parametrize("seed", range(5))
def test_batched_recursion_with_pivot_rows_equals_the_dense_kkt_solve(seed):
    """Rows that fix one control each are eliminated by substitution (no QR over them): same
    step and multipliers as the dense KKT solve, with and without a shift."""
    from roloma.solve.riccati_fast import FastRiccati

    rng = np.random.default_rng(200 + seed)
    stages, h, e, b = _pivot_problem(rng)
    fast = FastRiccati(stages).prepare()
    assert fast is not None
    assert all(grp.X.shape[1] - (grp.Z.shape[2] + grp.X.shape[2]) == 0 for grp in fast.groups)
    assert any(np.count_nonzero(np.abs(grp.X) == 1.0) >= 3 for grp in fast.groups)  # pivots used
    for delta in (0.0, 0.7):
        _assert_dense_solution(fast.factorize(delta).solve(h, e, b), stages, h, e, b, delta)
    fast = FastRiccati(stages).prepare(delta0=0.3)
    for delta in (0.3, 2.0):
        _assert_dense_solution(fast.factorize(delta).solve(h, e, b), stages, h, e, b, delta)


@pytest.mark.parametrize("chunk", [1, 2, 4])
def test_batched_recursion_in_chunks_of_stages_equals_the_dense_kkt_solve(chunk, monkeypatch):
    """Each group of stages is processed in chunks (``CHUNK_STAGES``), which become groups of
    their own: same step and multipliers as the dense KKT solve, with pivots and a shift."""
    from roloma.solve import riccati_fast, riccati_groups

    monkeypatch.setattr(riccati_groups, "CHUNK_STAGES", chunk)
    rng = np.random.default_rng(400 + chunk)
    stages, h, e, b = _pivot_problem(rng, N=9)
    fast = riccati_fast.FastRiccati(stages).prepare(delta0=0.3)
    assert fast is not None
    assert len(fast.groups) >= 9 // chunk // 2  # the odd and even stages' shapes, in chunks
    assert all(grp.ks.size <= chunk + 1 for grp in fast.groups)
    for delta in (0.3, 2.0):
        _assert_dense_solution(fast.factorize(delta).solve(h, e, b), stages, h, e, b, delta)


@pytest.mark.parametrize("n", [0, 1, 24, 25, 37, 38, 199, 401])
def test_stage_chunks_cover_the_stages_once_in_nearly_equal_runs(n):
    from roloma.solve.riccati_groups import CHUNK_STAGES, stage_chunks

    parts = stage_chunks(n)
    covered = np.concatenate([np.arange(n)[p] for p in parts])
    np.testing.assert_array_equal(covered, np.arange(n))
    sizes = [p.stop - p.start for p in parts]
    assert max(sizes) - min(sizes) <= 1
    assert len(parts) == 1 or max(sizes) <= 1.5 * CHUNK_STAGES


@pytest.mark.parametrize("seed", range(8))
def test_pivot_elimination_keeps_the_inertia_test_exact(seed):
    from roloma.solve.riccati_fast import FastRiccati

    rng = np.random.default_rng(300 + seed)
    stages, h, e, b = _pivot_problem(rng, indefinite=True)
    K, _, n, _, _ = _dense_kkt(stages, h, e, b)
    fast = FastRiccati(stages).prepare()
    try:
        fast.factorize(0.0)
        ok = True
    except InertiaError:
        ok = False
    assert ok == _inertia_ok(K, n)


def test_batched_recursion_reuses_its_workspace_and_refuses_a_stale_one():
    """Two problems prepared one after the other on one workspace (as in successive Newton
    steps): each gives the dense KKT solution while current, and the older one refuses to
    factorize or solve once the newer one has taken the buffers."""
    from roloma.solve.riccati_fast import FastRiccati

    ws: dict = {}
    rng = np.random.default_rng(500)
    first = _pivot_problem(rng)
    second = _pivot_problem(rng)
    old = FastRiccati(first[0], workspace=ws).prepare(delta0=0.3)
    _assert_dense_solution(old.factorize(0.3).solve(*first[1:]), *first, 0.3)
    new = FastRiccati(second[0], workspace=ws).prepare(delta0=0.3)
    assert new.Ht_xx is old.Ht_xx  # the same buffers
    for delta in (0.3, 2.0):
        _assert_dense_solution(new.factorize(delta).solve(*second[1:]), *second, delta)
    with pytest.raises(RuntimeError, match="workspace"):
        old.factorize(0.3)
    with pytest.raises(RuntimeError, match="workspace"):
        old.solve(*first[1:])


@pytest.mark.parametrize("threads", [1, 2])
def test_shifts_tried_at_once_keep_the_first_that_factorizes_bit_for_bit(threads):
    """:meth:`FastRiccati.factorize_first` on several shifts at once (one recursion per stage
    thread) keeps the first shift, in their order, that a one-at-a-time trial keeps, with the
    same cost-to-go Hessians and the same step bit for bit; the shifts of IPOPT's inertia
    correction come in IPOPT's order."""
    from types import SimpleNamespace

    from roloma.solve.ip_newton import inertia_shifts
    from roloma.solve.riccati_fast import FastRiccati
    from roloma.solve.stage_threads import stage_threads

    S = SimpleNamespace(delta_w_0=1e-4, delta_w_min=1e-20, delta_w_max=1e40, kappa_w_minus=1 / 3,
                        kappa_w_plus=8.0, kappa_w_plus_first=100.0)
    assert list(itertools.islice(inertia_shifts(0.0, S, 0.0), 4)) == [0.0, 1e-4, 1e-2, 1.0]
    np.testing.assert_allclose(list(itertools.islice(inertia_shifts(0.3, S, 1e-3), 3)), [1e-3, 0.1, 0.8], rtol=1e-15)
    kept_shifts = []
    for seed in range(8):
        rng = np.random.default_rng(700 + seed)
        stages, h, e, b = _pivot_problem(rng, indefinite=True)
        for st in stages:  # indefinite enough to need shifts of different sizes
            st.H -= 3.0 * np.eye(st.H.shape[0])
        shifts = [0.0, 0.5, 1.0, 2.0, 4.0, 8.0]
        one = FastRiccati(stages).prepare()
        kept = None
        for delta in shifts:  # one at a time
            try:
                one.factorize(delta)
            except InertiaError:
                continue
            kept = delta
            break
        kept_shifts.append(kept)
        ref_P, ref_step = one.P.copy(), one.solve(h, e, b)
        fast = FastRiccati(stages).prepare()
        with stage_threads(threads):
            found = None
            for at in range(0, len(shifts), 2):
                i = fast.factorize_first(shifts[at:at + 2])
                if i is not None:
                    found = shifts[at + i]
                    break
        assert found == kept == fast.delta
        assert np.array_equal(fast.P, ref_P)
        for got, ref in zip(fast.solve(h, e, b), ref_step):
            assert all(np.array_equal(g, r) for g, r in zip(got, ref))
    assert {0.0, 0.5, 2.0} <= set(kept_shifts)  # the first and the second of a pair kept


def test_a_hessian_pattern_given_once_gives_the_same_numbers_bit_for_bit():
    """The products with the control rows over a Hessian pattern given once (a superset of the
    nonzeros: here every entry of the stages' Hessians and some zeros) are the same sums as over
    the nonzeros found in the Hessians themselves: the same step bit for bit, which equals
    the dense KKT solve."""
    from roloma.solve.riccati_fast import FastRiccati

    rng = np.random.default_rng(900)
    stages, h, e, b = _pivot_problem(rng, N=5)
    nz = stages[0].H.shape[0]
    for st in stages[:-1]:  # zeros in the control rows, at places the pattern keeps
        st.H[-2:, :] = st.H[:, -2:] = 0.0
        st.H[-2:, -2:] = np.eye(2)
    H = np.zeros((len(stages), nz, nz))
    for k, st in enumerate(stages):
        H[k, :st.H.shape[0], :st.H.shape[0]] = st.H
    ref = FastRiccati(stages).prepare(delta0=0.3).factorize(0.3).solve(h, e, b)
    got = FastRiccati(stages, H_pattern=np.ones_like(H)).prepare(delta0=0.3).factorize(0.3).solve(h, e, b)
    for g, r in zip(got, ref):
        assert all(np.array_equal(x, y) for x, y in zip(g, r))
    _assert_dense_solution(got, stages, h, e, b, 0.3)

"""roloma's own Riccati interior point (``SolverOptions(solver="riccati")``) on Problems 1 and 3,
checked against IPOPT on the same problem and against the Pinocchio certificate (and, for
Problem 3, the per-knot SOCPs) that every plan goes through."""

from __future__ import annotations

import time
from types import SimpleNamespace

import numpy as np
import pytest
from scipy import sparse
from scipy.linalg import block_diag

from roloma.benchmarks.convergence import TASKS
from roloma.nlp.problem1 import build_problem1
from roloma.errors import RolomaError
from roloma.planning import PlanOptions, plan
from roloma.solve import SolverOptions, solve
from roloma.task import preset_task

RATE_HZ = 10.0  # 40 intervals: ~30 iterations, a few seconds
#: Local optima of Problem 1 differ between solvers by up to 0.4 % here (the wheel has several).
OBJECTIVE_RTOL = 1e-2


@pytest.fixture(scope="module")
def wheel(robot, sym):  # noqa: ANN001, ANN201
    task = preset_task("wheel", rate_hz=RATE_HZ)
    ref = plan(task, robot, PlanOptions(), sym=sym)
    ours = plan(task, robot, PlanOptions(solver=SolverOptions(solver="riccati")), sym=sym)
    return task, ref, ours


def test_problem1_certified_and_near_ipopts_optimum(wheel) -> None:
    _, ref, ours = wheel
    assert ref.success and ours.success and ours.certificate.passed
    assert ours.solution.stats["solver"] == "riccati"
    assert ours.solution.objective == pytest.approx(ref.solution.objective, rel=OBJECTIVE_RTOL)
    # the objective the solver reports is the problem's own at the returned point
    f = float(ours.problem.assembled().grad_f(ours.solution.x, [])[0])
    assert ours.solution.objective == pytest.approx(f, rel=1e-9)


def test_general_recursion_takes_the_same_steps_as_the_batched_one(robot, sym, monkeypatch) -> None:
    """With the batched fast path switched off, the general (pushing) recursion gives the same
    iterates: same iteration count and solution."""
    from roloma.solve import riccati_fast

    task = preset_task("wheel", duration_s=1.0, sweep_deg=30.0, rate_hz=RATE_HZ)
    problem = build_problem1(task, robot, sym=sym)
    fast = solve(problem, SolverOptions(solver="riccati"))
    monkeypatch.setattr(riccati_fast.FastRiccati, "prepare", lambda self, delta0=0.0: None)
    general = solve(problem, SolverOptions(solver="riccati"))
    assert fast.success and general.success
    assert general.iterations == fast.iterations
    np.testing.assert_allclose(general.x, fast.x, rtol=0, atol=1e-6)


@pytest.fixture(scope="module")
def short_wheel(robot, sym):  # noqa: ANN001, ANN201
    """1 s of the wheel and IPOPT's Problem 1 of it (the baseline of the Problem 3 tests)."""
    task = preset_task("wheel", duration_s=1.0, sweep_deg=30.0, rate_hz=RATE_HZ)
    return task, plan(task, robot, PlanOptions(), sym=sym)


def test_problem3_certified_and_its_suf_rechecked(robot, sym, short_wheel) -> None:
    """Problem 3 (1 s of the wheel, acceleration cost 0.01) from IPOPT's baseline: certified,
    rho equal to the per-knot SOCPs (checked in the finishing step), objective and SUF within
    1 % of IPOPT's Problem 3 from the same baseline."""
    task, ref = short_wheel
    ref3 = plan(task, robot, PlanOptions(problem=3, smoothness=0.01), sym=sym, baseline=ref)
    ours3 = plan(task, robot, PlanOptions(problem=3, smoothness=0.01, solver=SolverOptions(solver="riccati")),
                 sym=sym, baseline=ref)
    assert ref3.success and ours3.success
    assert ours3.certificate.passed
    assert ours3.solution.objective == pytest.approx(ref3.solution.objective, rel=OBJECTIVE_RTOL)
    s_ref, s_ours = ref3.as_summary()["suf"], ours3.as_summary()["suf"]
    assert s_ours["mean_N"] == pytest.approx(s_ref["mean_N"], rel=OBJECTIVE_RTOL)
    assert s_ours["min_N"] > 0.97 * s_ref["min_N"]


def test_iteration_limit_is_a_failure_not_a_plan(robot, sym) -> None:
    task = preset_task("wheel", rate_hz=RATE_HZ)
    r = plan(task, robot, PlanOptions(solver=SolverOptions(solver="riccati", max_iter=3)), sym=sym)
    assert not r.success
    assert r.solution.status.value == "max_iterations"
    assert "riccati" in r.solution.reason


def _small_problem3(robot, sym):  # noqa: ANN001, ANN202
    """Problem 3 of a short wheel turn at 10 Hz (smoothness 0.01) from the initial guess, rho 50
    and zero decision-rule gains."""
    from roloma.nlp.guess import initial_guess
    from roloma.nlp.problem3 import WarmStart, build_problem3
    from roloma.nlp.scenario import resolve

    task = preset_task("wheel", duration_s=0.5, sweep_deg=20.0, rate_hz=10)
    guess = initial_guess(resolve(task, robot))
    N = guess.tau.shape[0]
    return build_problem3(task, robot, WarmStart(guess, np.full(N, 50.0), np.zeros((N, 3 * len(robot.feet), 3))),
                          sym=sym, smoothness=1e-2)


@pytest.mark.parametrize("chunk", [2, 25])
def test_newton_step_equals_a_sparse_direct_solve_of_the_full_system(robot, sym, interior_iterate, chunk,
                                                                     monkeypatch) -> None:
    """The condensed, stage-wise Newton step of a small Problem 3 at a random interior iterate
    (random multipliers, a Hessian shift from the inertia correction) equals a sparse LU solve
    of the full primal-dual system in (dy, ds, lambda) built from the global Jacobian and
    Hessian: the elimination of slacks and bound multipliers, the row splits and the recursion
    are exact, in one batch of stages or in chunks of two (``CHUNK_STAGES``)."""
    import scipy.sparse as sps
    import scipy.sparse.linalg as spl

    from roloma.solve import riccati_groups

    monkeypatch.setattr(riccati_groups, "CHUNK_STAGES", chunk)

    problem = _small_problem3(robot, sym)
    sv, sf, it, g, grad_f = interior_iterate(problem, seed=0, z_low=0.5)
    ev = sv.ev
    mu = 0.05
    newton = sv.system(it, ev.H.copy())
    d = newton.factorize(0.0, sv.S)
    assert d is not None
    rhs = sv.rhs(it, g, grad_f, mu)
    dy, ds, lam = newton.solve(rhs, it.lam)
    F, R = sf.functions, sv.R
    J = sps.csc_matrix(np.array(F["nlp_jac_g"](it.y, [])[1].full()))
    H = sps.csc_matrix(np.array(F["nlp_hess_l"](it.y, [], 1.0, it.lam)[1].full()))
    ny, ng, ns = ev.ny, ev.ng, R.ineq_rows.size
    sig_y = R.yb.sigma(it.zl_y, it.zu_y, it.y, ny)
    sig_s = R.sb.sigma(it.zl_s, it.zu_s, it.s, ns)
    SI = sps.csc_matrix((np.ones(ns), (R.ineq_rows, np.arange(ns))), shape=(ng, ns))
    K = sps.bmat([[H + sps.diags(sig_y + d), None, J.T], [None, sps.diags(sig_s), -SI.T], [J, -SI, None]],
                 format="lil")
    rhs_y, rhs_s = -rhs.grad.copy(), -rhs.dphi_s.copy()
    res = g - np.where(R.eq, ev.lbg, 0.0)
    res[R.ineq_rows] = g[R.ineq_rows] - it.s
    for i in np.flatnonzero(R.yb.fixed):  # fixed variables do not move
        K[i, :] = 0.0
        K[:ny + ns, i] = 0.0
        K[i, i] = 1.0
        rhs_y[i] = 0.0
    sol = spl.spsolve(K.tocsc(), np.concatenate([rhs_y, rhs_s, -res]))
    np.testing.assert_allclose(dy, sol[:ny], rtol=0, atol=1e-8 * max(1.0, np.abs(sol[:ny]).max()))
    np.testing.assert_allclose(ds, sol[ny:ny + ns], rtol=0, atol=1e-8 * max(1.0, np.abs(sol[:ny]).max()))
    np.testing.assert_allclose(lam, sol[ny + ns:], rtol=0, atol=1e-6 * max(1.0, np.abs(sol[ny + ns:]).max()))
    # the rows' buffer is reused by the next Newton system: the older one refuses to be used
    later = sv.system(it, ev.H.copy())
    with pytest.raises(RuntimeError, match="later one"):
        newton.solve(rhs, it.lam)
    # and the later one, built from the same iterate, takes the same step as the sparse LU solve
    assert later.factorize(0.0, sv.S) == d
    dy_later, _, _ = later.solve(rhs, it.lam)
    np.testing.assert_allclose(dy_later, sol[:ny], rtol=0, atol=1e-8 * max(1.0, np.abs(sol[:ny]).max()))


def test_a_hessian_buffer_reused_by_the_next_newton_step_is_the_fresh_hessian(robot, sym, interior_iterate) -> None:
    """The interior point evaluates each iterate's Hessian into the buffer the last Newton
    system was built on (in place: the condensed inequality rows and the diagonal added), with
    the positions that system added to outside the Hessian's pattern cleared
    (``Rows.hessian_extra``): the buffer is then the fresh Hessian bit for bit, on a small
    Problem 3 whose cones add outside the pattern."""
    problem = _small_problem3(robot, sym)
    sv, _, it, _, _ = interior_iterate(problem, seed=3, z_low=0.5)
    ev, R = sv.ev, sv.R
    W = np.zeros_like(ev.H)
    ev.hessian(it.y, 1.0, it.lam, W, R.hessian_extra)
    np.testing.assert_array_equal(W, ev.H)
    sv.system(it, W)  # condensed in place
    outside = ~np.isin(np.arange(W.size), ev.hessian_positions).reshape(W.shape)
    assert np.any(W[outside] != 0.0)  # the system did add outside the Hessian's pattern
    rng = np.random.default_rng(4)
    y2, lam2 = it.y + 1e-3 * rng.standard_normal(it.y.size), it.lam + 0.1 * rng.standard_normal(it.lam.size)
    ev.hessian(y2, 1.0, lam2, W, R.hessian_extra)
    ev.hessian(y2, 1.0, lam2)  # into the evaluator's own, zero outside the pattern
    np.testing.assert_array_equal(W, ev.H)
    with pytest.raises(ValueError, match="C-contiguous"):  # a flat view of it would be a copy
        ev.hessian(y2, 1.0, lam2, np.swapaxes(W, 1, 2), R.hessian_extra)


@pytest.mark.parametrize("compiled", [False, True])
def test_block_wise_derivatives_equal_the_global_functions(robot, sym, interior_iterate, compiled) -> None:
    """The evaluator's stage blocks, evaluated block by block (``stage_blocks.BlockEvaluation``:
    the mapped functions' nonzeros scattered straight into the blocks, a position several
    blocks share summed, the costs' Hessians times ``lam_f``), equal the global functions'
    ``nlp_jac_g`` and ``nlp_hess_l`` (CasADi's own gathers and sparse sums) bit for bit, on a
    small Problem 3 (a smoothness cost, the SUF's rows), scaled and not; compiled, every block's
    C function is called on its instances from a compiled loop on two threads
    (``stage_blocks._NativeCall``) instead of through its CasADi map, with the same numbers,
    and so are the rows' values."""
    from roloma.codegen import Compiler
    from roloma.solve import stage_blocks
    from roloma.solve.stage_threads import stage_threads

    problem = _small_problem3(robot, sym)
    with stage_threads(2):
        sv, sf, it, _, _ = interior_iterate(problem, seed=5, z_low=0.5,
                                            compile_fn=Compiler(flags=("-O1",)) if compiled else None)
        _check_block_wise(sv, sf, it)
    calls = [c for _, c in sv.ev._blocks._jac_calls + sv.ev._blocks._hess_calls]
    assert all(isinstance(c, stage_blocks._NativeCall if compiled else stage_blocks._Call) for c in calls)
    # compiled, the rows' values come from the blocks' own functions too (the same numbers
    # as nlp_g, checked above through the evaluator's g)
    assert (sv.ev._g_order is not None) == compiled


def _check_block_wise(sv, sf, it) -> None:  # noqa: ANN001
    ev, F, ix = sv.ev, sf.functions, sv.ev.ix
    rng = np.random.default_rng(6)
    for factors in (None, (0.3, rng.uniform(0.2, 1.0, ev.ng))):
        if factors is not None:
            rows = factors[1].copy()
            rows[ix.rows_gap] = 1.0
            ev.scale(factors[0], rows)
        obj, rows = ev.obj_scale, (ev.row_scale if ev.row_scale is not None else np.ones(ev.ng))
        lam_f = 0.7
        g = ev.jacobian(it.y)
        ev.hessian(it.y, lam_f, it.lam)
        g_ref, J = (np.asarray(a.full()) for a in F["nlp_jac_g"](it.y, []))
        J = rows[:, None] * J
        H = np.asarray(F["nlp_hess_l"](it.y, [], lam_f * obj, it.lam * rows)[1].full())
        np.testing.assert_array_equal(g, rows * g_ref.ravel())
        Jp = ev.Jp
        for k in range(ix.N + 1):
            n = ix.stage_size(k)
            cols = ix.cols[k, :n]
            np.testing.assert_array_equal(ev.H[k, :n, :n], H[np.ix_(cols, cols)])
            np.testing.assert_array_equal(Jp[k, :ix.n_path[k], :n], J[np.ix_(ix.rows_path[k, :ix.n_path[k]], cols)])
            if k < ix.N:
                np.testing.assert_array_equal(ev.Jg[k], J[np.ix_(ix.rows_gap[k], cols)])
                # the linearized dynamics: the same numbers, negated
                np.testing.assert_array_equal(ev.A[k], -J[np.ix_(ix.rows_gap[k], cols[:ix.nx])])
                np.testing.assert_array_equal(ev.B[k], -J[np.ix_(ix.rows_gap[k], cols[ix.nx:])])
        assert np.count_nonzero(H) == np.count_nonzero(ev.H)  # nothing outside the stage blocks


def test_inertia_correction_ends_when_the_floor_equals_ipopts_first_shift(monkeypatch) -> None:
    """The shift grows past a floor equal to IPOPT's first trial shift (a loop that reset the
    shift to the floor once hung a solve at mu = 1e-3, where 0.1 mu = 1e-4), and gives up at the
    largest shift."""
    from roloma.solve import ip_newton
    from roloma.solve.interior import IPSettings

    tried = []

    class Stub:
        def __init__(self, stages, threshold):  # noqa: ANN001
            self.threshold = threshold

        def prepare(self, delta0=0.0):  # noqa: ANN001, ANN201
            return self

        def factorize_first(self, deltas):  # noqa: ANN001, ANN201
            for i, delta in enumerate(deltas):
                tried.append(delta)
                if delta >= self.threshold:
                    return i
            return None

    S = IPSettings()
    for threshold, expect in ((1e-2, True), (np.inf, False)):
        tried.clear()
        monkeypatch.setattr(ip_newton, "FastRiccati", lambda stages, *_, t=threshold, **__: Stub(stages, t))
        newton = ip_newton.NewtonSystem.__new__(ip_newton.NewtonSystem)
        newton.stages, newton.stacked, newton.timed = [], (), lambda key, fn, *a: fn(*a)
        newton.C_all = None
        newton.R = SimpleNamespace(fast_path=True, workspace={}, n_rows=None, hessian_pattern=None,
                                   check_current=lambda g: None)
        newton.generation = 0
        delta = newton.factorize(0.0, S, floor=S.delta_w_0)
        assert (delta is not None) == expect
        assert len(tried) < 40 and all(b > a for a, b in zip(tried, tried[1:]))
        if expect:
            assert delta >= threshold


def test_the_phase_timer_counts_a_call_that_raises() -> None:
    """A failed factorization is the inertia correction's time: the interior point's phase
    timer adds a call's time also when it raises (it was in no phase before: ~11 ms each, 76
    of them on bench instance 0's Problem 3 at 50 Hz)."""
    from roloma.solve.interior import _Solver
    from roloma.solve.riccati import InertiaError

    sv = _Solver.__new__(_Solver)
    sv.tm = {"factorize": 0.0}

    def fails():  # noqa: ANN202
        time.sleep(0.01)
        raise InertiaError("stub")

    with pytest.raises(InertiaError):
        sv.timed("factorize", fails)
    assert sv.tm["factorize"] >= 0.01


@pytest.mark.parametrize("seed", range(3))
def test_condensed_inequality_rows_equal_the_dense_product(seed):
    """``H += J_I' diag(w) J_I`` over the rows' structural nonzeros equals the dense product of
    the padded inequality rows (the padding's weight 0), and stays exactly symmetric."""
    from roloma.solve.ip_newton import _CondensePlan

    rng = np.random.default_rng(600 + seed)
    K, mp, nz, slots = 5, 9, 12, 6
    pattern = rng.random((K, mp, nz)) < 0.3
    Jp = np.where(pattern, rng.standard_normal((K, mp, nz)), 0.0)
    in_pad = np.stack([rng.permutation(mp)[:slots] for _ in range(K)])
    in_valid = rng.random((K, slots)) < 0.8
    w = np.where(in_valid, rng.random((K, slots)), 0.0)
    # the evaluator's layout: one block-diagonal CSR matrix, rows k mp + r, columns k nz + c
    csr = sparse.csr_matrix(block_diag(*Jp))
    plan = _CondensePlan(SimpleNamespace(Jp_pattern=pattern, Jp_csr=csr), in_pad, in_valid)
    M = rng.standard_normal((K, nz, nz))
    H0 = M + np.swapaxes(M, 1, 2)
    H = plan.add(H0.copy(), csr.data, w)
    rows = np.take_along_axis(Jp, in_pad[:, :, None], axis=1) * in_valid[:, :, None]
    expect = H0 + np.einsum("ksi,ks,ksj->kij", rows, w, rows)
    np.testing.assert_allclose(H, expect, rtol=0, atol=1e-12)
    np.testing.assert_array_equal(H - H0, np.swapaxes(H - H0, 1, 2))


def test_barrier_tolerance_widens_only_once_the_objective_is_flat() -> None:
    """The rule of ``IPSettings.flat_kappa_eps``, by hand: the objective moved by less than
    ``flat_rtol max(1, |f|)`` over the last ``flat_window`` iterates at this barrier."""
    from roloma.solve.interior import IPSettings, _barrier_tolerance

    S = IPSettings(kappa_eps=1.0, flat_kappa_eps=10.0, flat_window=3, flat_rtol=1e-4)
    f = -250.0
    flat = [f - 0.02, f - 0.01, f, f, f]  # 3 iterates back: 0.01 = 4e-5 |f|
    assert _barrier_tolerance(S, flat, f) == 10.0
    assert _barrier_tolerance(S, [f - 0.1, f - 0.05, f, f], f) == 1.0  # 3 back: 0.05 = 2e-4 |f|
    assert _barrier_tolerance(S, [f, f, f], f) == 1.0  # not yet flat_window iterates at this barrier
    assert _barrier_tolerance(IPSettings(kappa_eps=1.0), flat, f) == 1.0  # the rule off (the default)
    assert _barrier_tolerance(IPSettings(kappa_eps=30.0, flat_kappa_eps=10.0), flat, f) == 30.0  # never tighter


def test_a_barrier_ended_early_on_a_flat_objective_reaches_the_same_certified_optimum(robot, sym, short_wheel,
                                                                                     monkeypatch) -> None:
    """Problem 3 (1 s of the wheel) with the flat-objective rule forced to fire at every barrier
    (any change counts as flat) takes another path to the same optimum: certified, the same
    objective and SUF as with the rule off."""
    from roloma.solve import riccati_ip

    task, ref = short_wheel
    options = PlanOptions(problem=3, solver=SolverOptions(solver="riccati", fallback=False))
    runs = []
    for rule in ({"flat_kappa_eps": 0.0}, {"flat_kappa_eps": 10.0, "flat_rtol": 1.0, "flat_window": 1}):
        monkeypatch.setattr(riccati_ip, "WARM_SCHEDULE", {**riccati_ip.WARM_SCHEDULE, **rule})
        runs.append(plan(task, robot, options, sym=sym, baseline=ref))
    off, on = runs
    assert off.success and on.success and off.certificate.passed and on.certificate.passed
    assert on.solution.iterations != off.solution.iterations  # the rule changed the path
    assert on.solution.objective == pytest.approx(off.solution.objective, rel=1e-8)
    assert on.as_summary()["suf"]["mean_N"] == pytest.approx(off.as_summary()["suf"]["mean_N"], rel=1e-8)


@pytest.mark.parametrize("name, params", TASKS, ids=[name for name, _ in TASKS])
@pytest.mark.parametrize("rate", [10, 50])
def test_every_matrix_task_keeps_the_batched_recursion(robot, sym, name: str, params: dict, rate: int) -> None:
    """Each task of the convergence matrix, Problem 1 at 10 and 50 Hz: the Riccati solver's first
    Newton step runs the batched recursion, whose structure needs every stage's rows to have
    full rank. A repeated row makes it decline; the bucket's terminal hand row did, at these two
    rates, and its multipliers then ran to 1e7."""
    problem = build_problem1(preset_task(name, rate_hz=rate, **params), robot, sym=sym)
    sol = solve(problem, SolverOptions(solver="riccati", max_iter=1, compiled=False, fallback=False))
    assert sol.stats["batched_recursion"], f"{name} at {rate} Hz: the batched recursion declined"


def test_the_violation_bound_reaches_the_filter_and_the_plan_is_certified(robot, sym, short_wheel,
                                                                          monkeypatch) -> None:
    """``SolverOptions.theta_max_fact`` (the fallback's second Riccati attempt) is the bound the
    filter gets; with the fallback's 10, Problem 3 of 1 s of the wheel is certified, its
    objective and mean SUF within 1 % of the unbounded solve's."""
    from roloma.solve import riccati_ip
    from roloma.solve.fallback import BOUNDED_THETA_MAX_FACT

    seen = []
    real = riccati_ip.interior_point

    def spy(ev, y0, lby, uby, settings, *args, **kwargs):  # noqa: ANN001, ANN202
        seen.append(settings.theta_max_fact)
        return real(ev, y0, lby, uby, settings, *args, **kwargs)

    monkeypatch.setattr(riccati_ip, "interior_point", spy)
    task, ref = short_wheel
    runs = [plan(task, robot, PlanOptions(problem=3, solver=SolverOptions(solver="riccati", fallback=False,
                                                                          theta_max_fact=th)), sym=sym, baseline=ref)
            for th in (None, BOUNDED_THETA_MAX_FACT)]
    assert seen == [1e4, BOUNDED_THETA_MAX_FACT]  # IPOPT's by default
    free, bound = runs
    assert free.success and bound.success and bound.certificate.passed
    assert bound.solution.objective == pytest.approx(free.solution.objective, rel=OBJECTIVE_RTOL)
    assert bound.as_summary()["suf"]["mean_N"] == pytest.approx(free.as_summary()["suf"]["mean_N"], rel=OBJECTIVE_RTOL)
    with pytest.raises(RolomaError, match="theta_max_fact"):
        SolverOptions(theta_max_fact=0.0)


def test_linearly_dependent_rows_are_named_when_the_batched_recursion_declines(robot, sym, monkeypatch) -> None:
    """With the stage-wise form's implied rows kept (the terminal knot's contact and hand rows
    repeat knot N-1's once ``v_N = 0``), the batched recursion declines at stage N-1: the
    solution says so and names the repeated rows of knot N, and a failed solve's reason
    carries the diagnosis."""
    import roloma.nlp.stagewise as stagewise

    monkeypatch.setattr(stagewise, "_drop_implied", lambda blocks, *args: (blocks, []))
    task = preset_task("wheel", duration_s=1.0, sweep_deg=30.0, rate_hz=RATE_HZ)
    N = task.n_knots - 1
    r = plan(task, robot, PlanOptions(solver=SolverOptions(solver="riccati", max_iter=1, compiled=False)), sym=sym)
    stats = r.solution.stats
    assert stats["batched_recursion"] is False
    text = stats["batched_recursion_declined"]
    assert text.startswith(f"stage {N - 1}'s rows have rank")
    for foot in robot.feet:
        assert f"contact/{foot}[0-2] @ knot {N}" in text
    assert f"hand/position[0-2] @ knot {N}" in text
    assert not r.success and text in r.solution.reason

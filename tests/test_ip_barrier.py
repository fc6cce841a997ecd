"""The Riccati interior point's adaptive barrier (roloma.solve.ip_barrier): the oracle's step
is the Newton step of the barrier it chose (checked by solving again with that barrier), and
the KKT-error safeguard switches modes as IPOPT's does."""

from __future__ import annotations

import numpy as np
import pytest

from roloma.solve.ip_barrier import KKT_REDUCTION, MONOTONE_INIT_FACTOR, SIGMAS, AdaptiveBarrier, qualities, quality_mu


def test_oracle_step_is_the_newton_step_of_its_barrier(robot, sym, interior_iterate) -> None:
    """At an interior iterate of a small Problem 1 (random multipliers), the oracle's step for
    its chosen mu -- a combination of the mu = 0 and mu = mean-complementarity solves -- equals
    the step solved directly with that mu, and the mu is on the oracle's grid within its
    bounds."""
    from roloma.nlp.problem1 import build_problem1
    from roloma.solve.ip_filter import optimality_errors
    from roloma.task import preset_task

    task = preset_task("wheel", duration_s=0.5, sweep_deg=20.0, rate_hz=10)
    sv, _, it, g, grad_f = interior_iterate(build_problem1(task, robot, sym=sym), seed=1, z_low=0.01)
    ev = sv.ev
    newton = sv.system(it, ev.H.copy())
    assert newton.factorize(0.0, sv.S, 1e-3) is not None
    err = optimality_errors(sv, it, g, grad_f, 0.1)
    mu_min, mu_max = 1e-9, 0.1
    mu, rhs, (dy, ds, lam) = quality_mu(sv, it, newton, g, grad_f, err, mu_min, mu_max, 0.99)
    mean_c = float(np.mean(err["comp"]))
    grid = np.clip(SIGMAS * mean_c, mu_min, mu_max)
    assert np.min(np.abs(grid - mu)) <= 1e-12 * mu
    dy2, ds2, lam2 = newton.solve(sv.rhs(it, g, grad_f, mu), it.lam)
    scale = max(1.0, float(np.abs(dy2).max()))
    np.testing.assert_allclose(dy, dy2, rtol=0, atol=1e-9 * scale)
    np.testing.assert_allclose(ds, ds2, rtol=0, atol=1e-9 * scale)
    np.testing.assert_allclose(lam, lam2, rtol=0, atol=1e-8 * max(1.0, float(np.abs(lam2).max())))
    np.testing.assert_allclose(rhs.grad, sv.rhs(it, g, grad_f, mu).grad, rtol=0, atol=1e-12)


def test_quality_values_match_the_step_rules_one_sigma_at_a_time(robot, sym, interior_iterate) -> None:
    """The oracle's quality values, computed for all sigmas at once by the compiled kernel, equal
    the quality function built one sigma at a time from the solver's own step rules (fraction to
    the boundary and bound-multiplier steps of ``bound_steps``) in NumPy, to the rounding of the
    complementarities' sum (its order differs); and the kernel's serial and threaded forms give
    the same numbers bit for bit."""
    from roloma.solve.stage_threads import stage_threads
    from roloma.nlp.problem1 import build_problem1
    from roloma.solve.ip_filter import optimality_errors
    from roloma.task import preset_task

    task = preset_task("wheel", duration_s=0.5, sweep_deg=20.0, rate_hz=10)
    sv, _, it, g, grad_f = interior_iterate(build_problem1(task, robot, sym=sym), seed=2, z_low=0.01)
    newton = sv.system(it, sv.ev.H.copy())
    assert newton.factorize(0.0, sv.S, 1e-3) is not None
    err = optimality_errors(sv, it, g, grad_f, 0.1)
    mean_c = float(np.mean(err["comp"]))
    s0 = newton.solve(sv.rhs(it, g, grad_f, 0.0), it.lam)
    s1 = newton.solve(sv.rhs(it, g, grad_f, mean_c), it.lam)
    mus = np.clip(SIGMAS * mean_c, 1e-9, 0.1)
    taus = np.maximum(0.99, 1.0 - mus)
    got = qualities(sv, it, err, s0[:2], s1[:2], mus / mean_c, mus, taus)
    with stage_threads(2):
        np.testing.assert_array_equal(qualities(sv, it, err, s0[:2], s1[:2], mus / mean_c, mus, taus), got)
    R = sv.R
    slacks = [*R.yb.slacks(it.y), *R.sb.slacks(it.s)]
    zs = (it.zl_y, it.zu_y, it.zl_s, it.zu_s)
    for mu, tau, q in zip(mus, taus, got):
        t = mu / mean_c
        dy, ds = (a + t * (b - a) for a, b in zip(s0[:2], s1[:2]))
        a_p, dzs, z_step = sv.bound_steps(it, dy, ds, mu, tau)
        dslack = [dy[R.yb.il], -dy[R.yb.iu], ds[R.sb.il], -ds[R.sb.iu]]
        comp = np.concatenate([(a + a_p * da) * (z + z_step * dz) for a, da, z, dz in zip(slacks, dslack, zs, dzs)])
        steps = ((1.0 - z_step) ** 2 * err["dual_sq"] / max(1, err["n_dual"])
                 + (1.0 - a_p) ** 2 * err["primal_sq"] / max(1, err["n_primal"]))
        complementarity = float(comp @ comp) / comp.size
        assert q == pytest.approx(steps + complementarity, rel=1e-13)
    assert np.ptp(got) > 0.0  # the sigmas' steps differ


def test_quality_kernel_cuts_both_steps_as_the_fraction_to_the_boundary_does() -> None:
    """On random bounds whose steps cut both the primal and the multiplier steps (the iterate of
    the test above cuts only the multipliers'), the kernel's qualities equal the NumPy form of
    the rules: every direction's step the largest in (0, 1] keeping ``v + step dv >= (1 - tau)
    v``, the multipliers' steps ``mu / a - z - (z / a) da``."""
    from roloma.solve.ip_kernels import barrier_qualities

    rng = np.random.default_rng(3)
    n = 400
    a, z = rng.uniform(0.01, 1.0, n), rng.uniform(0.01, 1.0, n)
    da0, da1 = rng.normal(0.0, 0.5, n), rng.normal(0.0, 0.5, n)
    mus = np.geomspace(1e-6, 1.0, 9)
    ts, taus = mus / 0.1, np.maximum(0.99, 1.0 - mus)
    dual_sq, n_dual, primal_sq, n_primal = 3.0, 7.0, 2.0, 5.0
    got = np.empty(ts.size)
    barrier_qualities(a, z, da0, da1, ts, mus, taus, dual_sq, n_dual, primal_sq, n_primal, got)

    def largest_step(v, dv, tau):  # noqa: ANN001, ANN202
        cut = dv < 0
        return min(1.0, float(np.min(-tau * v[cut] / dv[cut], initial=np.inf)))

    cuts = []
    for t, mu, tau, q in zip(ts, mus, taus, got):
        da = da0 + t * (da1 - da0)
        dz = mu / a - z - (z / a) * da
        a_step, z_step = largest_step(a, da, tau), largest_step(z, dz, tau)
        cuts.append((a_step < 1.0, z_step < 1.0))
        comp = (a + a_step * da) * (z + z_step * dz)
        want = ((1.0 - z_step) ** 2 * dual_sq / n_dual + (1.0 - a_step) ** 2 * primal_sq / n_primal
                + float(comp @ comp) / n)
        assert q == pytest.approx(want, rel=1e-13)
    assert any(ca for ca, _ in cuts) and any(cz for _, cz in cuts)


def test_kkt_error_safeguard_switches_modes() -> None:
    """Free while the KKT error falls below KKT_REDUCTION of its last references; fixed (at
    MONOTONE_INIT_FACTOR times the mean complementarity, never above the current mu) when it
    does not; free again once it does."""
    b = AdaptiveBarrier()
    for e0 in (1.0, 0.5, 0.2):
        assert b.update_mode(e0, mean_compl=0.01, mu=0.05, mu_min=1e-9) == 0.05 and b.free
    assert 1.5 > KKT_REDUCTION * 1.0  # the largest reference is 1.0
    mu = b.update_mode(1.5, mean_compl=0.01, mu=0.05, mu_min=1e-9)  # no progress
    assert not b.free and mu == pytest.approx(MONOTONE_INIT_FACTOR * 0.01)
    assert b.update_mode(2.0, mean_compl=0.01, mu=mu, mu_min=1e-9) == mu and not b.free  # still none
    assert b.update_mode(0.1, mean_compl=0.01, mu=mu, mu_min=1e-9) == mu and b.free  # progress
    fresh = AdaptiveBarrier()  # no references yet: any error is progress
    assert fresh.update_mode(1.0, mean_compl=1.0, mu=1e-3, mu_min=1e-9) == 1e-3 and fresh.free


def test_adaptive_barrier_bound_is_set_from_the_first_iterate(robot, sym, monkeypatch) -> None:
    """A cold start's oracle may choose barriers above the mean complementarity (IPOPT's
    ``sigma_max`` 100) up to ``max(mu_init, mu_max_fact x`` the first iterate's mean
    complementarity), the same bound at every later choice; and the cold start has no proximal
    shift."""
    import roloma.solve.interior as interior
    from roloma.nlp.problem1 import build_problem1
    from roloma.solve import SolverOptions, solve
    from roloma.solve.ip_barrier import mean_complementarity
    from roloma.solve.riccati_ip import COLD_MU_INIT, COLD_PROXIMAL
    from roloma.task import preset_task

    assert SIGMAS.max() == pytest.approx(100.0) and SIGMAS.min() == pytest.approx(1e-6)
    assert COLD_PROXIMAL == 0.0
    calls, settings = [], []
    real_quality = interior.quality_mu

    def record(sv, it, sysn, g, grad_f, err, mu_min, mu_max, tau_min):  # noqa: ANN001, ANN202
        calls.append((mu_max, mean_complementarity(err)))
        settings.append(sv.S)
        return real_quality(sv, it, sysn, g, grad_f, err, mu_min, mu_max, tau_min)

    monkeypatch.setattr(interior, "quality_mu", record)
    task = preset_task("wheel", duration_s=0.5, sweep_deg=20.0, rate_hz=10)
    solve(build_problem1(task, robot, sym=sym), SolverOptions(solver="riccati", max_iter=4, fallback=False))
    assert len(calls) >= 2
    first_max, first_mean = calls[0]
    assert first_max == max(COLD_MU_INIT, settings[0].mu_max_fact * first_mean)
    assert all(m == first_max for m, _ in calls)
    assert settings[0].proximal == 0.0 and settings[0].mu_strategy == "adaptive"

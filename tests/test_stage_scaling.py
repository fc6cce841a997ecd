"""The Riccati interior point's problem scaling (roloma.solve.stage_eval.StageEvaluator.scale):
the scaled problem's values and derivatives are the unscaled ones times the factors, IPOPT's
gradient-based factors are computed from the rows' largest derivatives (checked against finite
differences), and a solve of a strongly scaled problem reaches the unscaled solve's optimum,
point and multipliers."""

from __future__ import annotations

import numpy as np
import pytest

from roloma.nlp.problem1 import build_problem1
from roloma.nlp.stagewise import build_stagewise
from roloma.solve.interior import IPSettings, interior_point
from roloma.solve.stage_eval import StageEvaluator
from roloma.solve.stage_functions import stage_functions
from roloma.task import preset_task


@pytest.fixture(scope="module")
def small(robot, sym):  # noqa: ANN001, ANN201
    task = preset_task("wheel", duration_s=0.5, sweep_deg=20.0, rate_hz=10)
    sw = build_stagewise(build_problem1(task, robot, sym=sym))
    return sw, stage_functions(sw)


def _factors(ev: StageEvaluator, seed: int) -> np.ndarray:
    rows = np.random.default_rng(seed).uniform(0.01, 1.0, ev.ng)
    rows[ev.ix.rows_gap] = 1.0
    return rows


def test_scaled_values_and_derivatives_are_the_unscaled_times_the_factors(small) -> None:
    sw, sf = small
    ref, ev = StageEvaluator(sw, sf), StageEvaluator(sw, sf)
    rows = _factors(ev, 0)
    ev.scale(0.3, rows)
    rng = np.random.default_rng(1)
    y = np.clip(sw.y0(), sw.lby, sw.uby) + 1e-3 * rng.standard_normal(ev.ny)
    lam = rng.standard_normal(ev.ng)
    assert ev.f(y) == pytest.approx(0.3 * ref.f(y), rel=1e-14)
    np.testing.assert_allclose(ev.g(y), rows * ref.g(y), rtol=1e-14, atol=0)
    np.testing.assert_allclose(ev.grad_f(y), 0.3 * ref.grad_f(y), rtol=1e-14, atol=0)
    np.testing.assert_allclose(ev.lbg, rows * ref.lbg, rtol=1e-14)
    np.testing.assert_array_equal(np.isinf(ev.ubg), np.isinf(ref.ubg))
    np.testing.assert_allclose(ev.jacobian(y), rows * ref.jacobian(y), rtol=1e-14, atol=0)
    np.testing.assert_array_equal(ev.Jg, ref.Jg)  # the gap rows keep the factor 1
    rp = ev.ix.rows_path
    row_factor = np.where(rp >= 0, rows[np.maximum(rp, 0)], 0.0)[:, :, None]
    np.testing.assert_allclose(ev.Jp, row_factor * ref.Jp, rtol=1e-14, atol=0)
    np.testing.assert_allclose(ev.jt(lam), ref.jt(rows * lam), rtol=1e-12, atol=1e-12)
    ev.hessian(y, 1.0, lam)
    ref.hessian(y, 0.3, rows * lam)
    np.testing.assert_array_equal(ev.H, ref.H)
    with pytest.raises(ValueError, match="gap rows"):
        StageEvaluator(sw, sf).scale(1.0, np.full(ev.ng, 0.5))


def test_gradient_based_factors_follow_the_rows_largest_derivative(small) -> None:
    """``min(1, 100 / max_j |dg_i/dy_j|)`` per row (the gap rows 1), the derivatives taken by
    central differences of the rows."""
    sw, sf = small
    ev = StageEvaluator(sw, sf)
    y = np.clip(sw.y0(), sw.lby, sw.uby)
    obj, rows = ev.gradient_scaling(y, max_gradient=2.0)  # small, so that many rows get a factor
    eps = 1e-6
    rowmax = np.zeros(ev.ng)
    for j in range(ev.ny):
        e = np.zeros(ev.ny)
        e[j] = eps
        rowmax = np.maximum(rowmax, np.abs(ev.g(y + e) - ev.g(y - e)) / (2 * eps))
    want = np.minimum(1.0, 2.0 / np.maximum(rowmax, 1e-300))
    want[ev.ix.rows_gap] = 1.0
    assert np.sum(want < 1.0) > 10
    np.testing.assert_allclose(rows, want, rtol=1e-5)
    gmax = np.max(np.abs(ev.grad_f(y)))
    assert obj == pytest.approx(min(1.0, 2.0 / gmax), rel=1e-12)


def test_strongly_scaled_solve_reaches_the_same_optimum_and_multipliers(small) -> None:
    sw, sf = small
    settings = IPSettings(mu_strategy="adaptive", kappa_eps=1000.0, theta_mu=1.8)
    plain = interior_point(StageEvaluator(sw, sf), sw.y0(), sw.lby, sw.uby, settings)
    ev = StageEvaluator(sw, sf)
    ev.scale(0.5, _factors(ev, 2))
    scaled = interior_point(ev, sw.y0(), sw.lby, sw.uby, settings)
    assert plain.success and scaled.success
    assert scaled.objective == pytest.approx(plain.objective, rel=1e-6)
    # the point up to its weakly determined coordinates (here the wrist joint, 1.94 / 1.96 rad)
    assert np.mean(np.abs(scaled.y - plain.y) <= 1e-4) > 0.98
    big = float(np.max(np.abs(plain.lam_g)))
    np.testing.assert_allclose(scaled.lam_g, plain.lam_g, atol=1e-3 * big)
    # the violation the termination test measures is the unscaled one
    g = StageEvaluator(sw, sf).g(scaled.y)
    assert np.max(np.maximum(g - sf.ubg, sf.lbg - g), initial=0.0) <= 1e-8

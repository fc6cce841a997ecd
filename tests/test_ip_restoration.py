"""The Riccati interior point's restoration phase (:mod:`roloma.solve.ip_restoration`): from a
point far from the rows it returns one inside the bounds whose violation, recomputed from the
stage-wise rows, has dropped by the required factor and that the filter accepts; the slacks it
resets sit on their rows' values exactly where those are inside the bounds; after it the bound
multipliers are on the central path."""

from __future__ import annotations

import numpy as np
import pytest

from roloma.nlp.problem1 import build_problem1
from roloma.solve.ip_restoration import reset_bound_multipliers, reset_slacks, restoration
from roloma.task import preset_task


@pytest.fixture(scope="module")
def small_problem(robot, sym):  # noqa: ANN001, ANN201
    """Problem 1 of a short wheel turn at 10 Hz (6 knots)."""
    return build_problem1(preset_task("wheel", duration_s=0.5, sweep_deg=20.0, rate_hz=10), robot, sym=sym)


def _violation(sv, y: np.ndarray, s: np.ndarray) -> float:  # noqa: ANN001
    """``||(g_E - lb_E, g_I - s)||_1`` from the evaluator's rows at ``y``, written out here."""
    R, ev = sv.R, sv.ev
    g = ev.g(y)
    return float(np.abs(g[R.eq] - ev.lbg[R.eq]).sum() + np.abs(g[R.ineq_rows] - s).sum())


def _perturbed(sv, it, seed: int):  # noqa: ANN001, ANN202
    """The iterate moved by 0.05 N(0, 1) in its free variables (pushed back inside its bounds)."""
    R = sv.R
    rng = np.random.default_rng(seed)
    free = R.yb.lo < R.yb.up
    y = it.y.copy()
    y[free] += 0.05 * rng.standard_normal(int(free.sum()))
    it.y = R.yb.push(np.clip(y, R.yb.lo, R.yb.up), 1e-2)
    return it


@pytest.mark.parametrize("seed", [0, 1])
def test_restoration_reduces_the_violation_inside_the_bounds(small_problem, interior_iterate, seed: int) -> None:
    sv, _, it, _, _ = interior_iterate(small_problem, seed=seed, z_low=0.5)
    it = _perturbed(sv, it, seed)
    theta0 = _violation(sv, it.y, it.s)
    assert theta0 > 1.0  # far from the rows
    mu, tau = 0.1, 0.99
    f = sv.ev.f(it.y)
    back = restoration(sv, it, f, mu, tau)
    assert back is not None
    y, s, f_t = back
    theta = _violation(sv, y, s)
    assert theta <= sv.S.restoration_reduction * theta0
    assert np.abs(y - it.y).max() > 1e-6  # by its steps, not by the slacks' reset alone
    assert f_t == pytest.approx(sv.ev.f(y), rel=1e-12, abs=1e-12)
    R = sv.R
    for slack in R.bound_slacks(y, s):  # strictly inside every bound
        assert slack.size == 0 or slack.min() > 0.0
    # the filter holds the starting point (added by the phase) and accepts the returned one
    phi = sv.phi(f_t, y, s, mu)
    assert sv.filter and not any(theta >= a and phi >= b for a, b in sv.filter)


def test_reset_slacks_take_the_rows_values_where_those_are_inside(small_problem, interior_iterate) -> None:
    sv, _, it, g, _ = interior_iterate(small_problem, seed=3, z_low=0.5)
    R = sv.R
    lo, up = R.sb.lo, R.sb.up
    g = g.copy()
    outside = np.flatnonzero(np.isfinite(lo))[::3]  # a third of the lower-bounded rows below their bound
    g[R.ineq_rows[outside]] = lo[outside] - 1.0
    gi = g[R.ineq_rows]
    s = it.s + 1.0  # away from the rows' values
    out = reset_slacks(sv, g, s)
    push = sv.S.restoration_slack_push
    pushed = R.sb.push(gi, push)
    inside = (gi > lo) & (gi < up) & (pushed == gi)
    assert inside.any() and not inside[outside].any()
    np.testing.assert_array_equal(out[inside], gi[inside])
    np.testing.assert_array_equal(out[~inside], s[~inside])


def test_bound_multipliers_after_restoration_are_on_the_central_path(small_problem, interior_iterate) -> None:
    sv, _, it, _, _ = interior_iterate(small_problem, seed=4, z_low=0.5)
    mu = 0.03
    reset_bound_multipliers(sv, it, mu)
    for z, slack in zip((it.zl_y, it.zu_y, it.zl_s, it.zu_s), sv.R.bound_slacks(it.y, it.s)):
        np.testing.assert_allclose(z * slack, mu, rtol=1e-14)

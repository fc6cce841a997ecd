"""rho (Clarabel SOCP) against independent HiGHS LPs on random statically feasible knots.

For each knot: the exact worst case (support LPs, certified bracket), and the directional
capacities ``max s: s d rejectable`` for random directions plus the exact worst direction.
Must hold: ``rho <= exact + tol`` and ``exact <= min_d capacity(d) + tol``. The gap
distributions are printed (run with ``-s`` to see them).
"""

from __future__ import annotations

import numpy as np
import pytest

from roloma.robot import load_robot
from roloma.suf import RejectablePolytope, exact_suf, knot_data
from roloma.suf.kinematics import JacobianPattern
from roloma.suf.socp import SufSocp
from roloma.suf.testing import random_static_knot

N_KNOTS = 50
N_DIRECTIONS = 8


@pytest.mark.parametrize("name", ["anymal_kinova", "b1_z1"])
def test_rho_below_lp_capacities(name):
    robot = load_robot(name)
    rng = np.random.default_rng(2024)
    pattern = JacobianPattern.of(robot, robot.feet, [robot.hand])
    problem = SufSocp(pattern, robot.hand, (True,) * 4, (True,) * 4)
    rows = []
    for _ in range(N_KNOTS):
        q, tau, lam = random_static_knot(robot, rng)
        knot = knot_data(robot, q, tau, lam, np.ones(4, bool))
        res = problem.solve(knot)
        # AlmostSolved (Clarabel's reduced accuracy) happens when an arm joint's linear row
        # alone fixes rho (a degenerate optimum); rho is still checked against the LPs below.
        assert res.success, res.status
        poly = RejectablePolytope.from_knot(knot, robot.feet, robot.joint_names)
        ex = exact_suf(poly, tol_N=1e-3)
        assert ex.status == "converged" and ex.gap <= 1e-3
        dirs = np.vstack([rng.normal(size=(N_DIRECTIONS, 3)), ex.direction])
        caps = np.array([poly.capacity(d)[0] for d in dirs])
        assert np.all(np.isfinite(caps))
        tol = 1e-6 * max(1.0, res.rho)
        assert res.rho <= ex.lower + tol + 1e-3
        assert res.rho <= caps.min() + tol
        assert ex.lower <= caps.min() + 1e-3
        rows.append((res.rho, ex.lower, caps.min(), res.limiting.split("/")[0]))
    rho, exact, cap, kind = (np.array(c) for c in zip(*rows))
    gap_exact = (exact - rho) / exact
    gap_cap = (cap - rho) / cap
    pct = [0, 10, 50, 90, 100]
    print(f"\n{name}: {N_KNOTS} random static knots, rho {rho.min():.1f}..{rho.max():.1f} N, "
          f"exact {exact.min():.1f}..{exact.max():.1f} N; limiting: "
          f"{(kind == 'friction').sum()} friction, {(kind == 'torque').sum()} torque")
    print(f"  (exact - rho) / exact      percentiles {pct}: {np.round(np.percentile(gap_exact, pct), 3)}")
    print(f"  (min_d cap - rho) / cap    percentiles {pct}: {np.round(np.percentile(gap_cap, pct), 3)}")
    print(f"  (min_d cap - exact) [N]    max over knots: {np.max(cap - exact):.2e}")
    # The exact direction is among the sampled ones, so the brute-force minimum meets exact.
    assert np.all(cap - exact <= 1e-3 + 1e-6 * exact)

"""The exact worst-case force on polytopes with known answers."""

from __future__ import annotations

import numpy as np
import pytest

from scipy.optimize import minimize

from roloma.suf import LiftedPolytope, exact_suf


def _fibonacci_sphere(n: int) -> np.ndarray:
    i = np.arange(n) + 0.5
    phi = np.arccos(1 - 2 * i / n)
    theta = np.pi * (1 + 5**0.5) * i
    return np.c_[np.cos(theta) * np.sin(phi), np.sin(theta) * np.sin(phi), np.cos(phi)]


def test_halfspace_polytope_matches_closed_form():
    """P = {f : G f <= h} with the origin inside: the distance to the boundary is
    min_i h_i / |G_i| (the nearest facet plane's foot point lies in P)."""
    rng = np.random.default_rng(0)
    for _ in range(3):
        G = rng.normal(size=(14, 3))
        h = rng.uniform(20.0, 80.0, 14)
        poly = LiftedPolytope(A_eq=np.zeros((0, 3)), A_ub=G, b_ub=h)
        ex = exact_suf(poly, tol_N=1e-6)
        expected = np.min(h / np.linalg.norm(G, axis=1))
        assert ex.status == "converged"
        assert ex.lower == pytest.approx(expected, abs=1e-6)
        assert ex.upper == pytest.approx(expected, abs=1e-6)


def test_projected_polytope_matches_dense_direction_search():
    """A zonotope as a lifted LP: P = {M y : |y|_inf <= 1}, h_P(c) = |M^T c|_1. The exact
    value must agree with a dense search of min_c h_P(c) over 200,000 directions."""
    rng = np.random.default_rng(1)
    M = rng.normal(scale=30.0, size=(3, 6))
    n_y = M.shape[1]
    a_eq = np.hstack([np.eye(3), -M])  # f - M y = 0
    a_ub = np.vstack([np.hstack([np.zeros((n_y, 3)), np.eye(n_y)]), np.hstack([np.zeros((n_y, 3)), -np.eye(n_y)])])
    poly = LiftedPolytope(A_eq=a_eq, A_ub=a_ub, b_ub=np.ones(2 * n_y))
    ex = exact_suf(poly, tol_N=1e-4)
    dirs = _fibonacci_sphere(200_000)
    h = np.abs(dirs @ M).sum(axis=1)
    dense = h.min()
    # h_P has a kink at its minimum (first-order error in the grid spacing): polish the best
    # grid directions with Nelder-Mead on the sphere.
    def h_of(c):
        return np.abs(M.T @ (c / np.linalg.norm(c))).sum()
    polished = min(minimize(h_of, dirs[i], method="Nelder-Mead", options={"xatol": 1e-12, "fatol": 1e-12,
                                                                           "maxiter": 4000}).fun
                   for i in np.argsort(h)[:20])
    assert ex.status == "converged" and ex.gap <= 1e-4
    assert ex.lower <= min(dense, polished) + 1e-9  # searches only overestimate the minimum
    assert polished - ex.upper <= 1e-6 * polished
    # The capacity LP along the exact worst direction meets the bracket.
    cap, status = poly.capacity(ex.direction)
    assert status == "optimal" and ex.lower - 1e-6 <= cap <= ex.upper + 1e-3


def test_empty_polytope_and_outside_origin_are_reported():
    empty = LiftedPolytope(A_eq=np.zeros((0, 3)), A_ub=np.array([[0.0, 0.0, 1.0], [0.0, 0.0, -1.0]]),
                           b_ub=np.array([-1.0, -1.0]))
    ex = exact_suf(empty)
    assert ex.status == "infeasible" and np.isnan(ex.lower)
    outside = LiftedPolytope(A_eq=np.zeros((0, 3)), A_ub=np.array([[0.0, 0.0, 1.0]]), b_ub=np.array([-1.0]))
    ex = exact_suf(outside)
    assert ex.status == "origin_outside" and np.isnan(ex.lower)

"""The exact worst-case force on polytopes with known answers."""

from __future__ import annotations

from itertools import combinations

import numpy as np
import pytest

from scipy.optimize import minimize
from scipy.spatial import ConvexHull

from roloma.suf import LiftedPolytope, exact_suf
from roloma.suf.inner_hull import _checked_facets, hull_facets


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


# Support points of P at a knot of examples/talos_one_foot.toml at 25 Hz (the 12 distinct
# ones of the 30 that exact_suf had found when qhull's incremental mode failed on them with
# "QH6347 wide merge"): LP vertices, so four or five of them lie exactly (to 1e-14 N) on each of
# three faces of P, and P is ~20 times longer along z than across.
TALOS_SUPPORT_POINTS_N = np.array([
    [32.836204615356564, -104.88673646790173, -1406.892393292119],
    [-98.57833410352963, -49.317231828902294, -937.6592697263818],
    [-30.555557474266113, 56.06779432435698, 424.0634539087022],
    [13.655467604188333, -97.27367212642271, -1382.2550723927932],
    [-60.80569316032127, 40.17328642766426, 299.53134301028666],
    [11.458278003128415, 68.66313578417532, 449.7782189359307],
    [29.129702752347175, 69.82117961574855, 396.29728306160223],
    [93.3884455008363, 42.04804385604553, 113.90340721416021],
    [-53.2316882455151, -36.218814866896835, 220.25490645749767],
    [75.23143403581345, -5.8744055786827465, 172.0236445499924],
    [34.3446515485032, -102.74291313509708, -1167.1663674579331],
    [69.1379879796928, -12.753353594506526, -1033.4173105554082],
])


class _PointHull:
    """P = the convex hull of a point set: h_P(c) = max_j c . p_j (brute force)."""

    def __init__(self, points: np.ndarray):
        self.points = points

    def support(self, c):
        j = int(np.argmax(self.points @ c))
        return float(self.points[j] @ c), self.points[j].copy(), "optimal"


def _brute_force_depth(points: np.ndarray) -> float:
    """Distance [N] from the origin to the boundary of the hull of ``points``, by brute force
    over all triples: a triple's plane with every point on one side is a facet plane."""
    best = np.inf
    for i, j, k in combinations(range(len(points)), 3):
        n = np.cross(points[j] - points[i], points[k] - points[i])
        if np.linalg.norm(n) < 1e-9:
            continue
        n /= np.linalg.norm(n)
        side = points @ n - points[i] @ n
        scale = 1e-9 * np.abs(points).max()
        if side.max() <= scale:
            best = min(best, points[i] @ n)
        elif side.min() >= -scale:
            best = min(best, -(points[i] @ n))
    return float(best)


def test_coplanar_support_points_of_a_talos_knot():
    """The points that made qhull's incremental hull fail: the checked hull's nearest facet,
    and exact_suf on their hull, match the brute force over triples."""
    expected = _brute_force_depth(TALOS_SUPPORT_POINTS_N)
    facets = hull_facets(TALOS_SUPPORT_POINTS_N)
    assert facets is not None and facets.offsets.min() == pytest.approx(expected, rel=1e-12)
    assert expected == pytest.approx(35.2915297, abs=1e-6)  # the SOCP's rho at that knot: 35.29 N
    ex = exact_suf(_PointHull(TALOS_SUPPORT_POINTS_N), tol_N=1e-9)
    assert ex.status == "converged"
    assert ex.lower == pytest.approx(expected, rel=1e-12) and ex.upper == pytest.approx(expected, rel=1e-12)


@pytest.mark.parametrize("seed", [9, 116, 272])
def test_halfspace_polytopes_that_broke_the_incremental_hull(seed):
    """Random polytopes (the generator of the first test, some stretched along z) on which the
    incremental hull raised QH6347: the exact value is still the closed form."""
    rng = np.random.default_rng(seed)
    m = int(rng.integers(8, 20))
    G = rng.normal(size=(m, 3))
    G[:, 2] /= float(rng.choice([1.0, 5.0, 20.0, 50.0]))
    h = rng.uniform(20.0, 80.0, m)
    ex = exact_suf(LiftedPolytope(A_eq=np.zeros((0, 3)), A_ub=G, b_ub=h), tol_N=1e-6)
    expected = np.min(h / np.linalg.norm(G, axis=1))
    assert ex.status == "converged"
    assert ex.lower == pytest.approx(expected, abs=1e-9) and ex.upper == pytest.approx(expected, abs=1e-9)


def test_a_hull_that_is_not_closed_or_not_supporting_is_refused():
    """The checks behind the lower bound: a triangulation with a facet missing (the nearest
    one, whose loss would raise the bound) or a facet cutting into the hull is refused."""
    points = TALOS_SUPPORT_POINTS_N
    hull = ConvexHull(points)
    facets = _checked_facets(points, hull.simplices, hull.equations[:, :3], "")
    assert facets is not None
    nearest = int(np.argmin(facets.offsets))
    keep = np.arange(len(hull.simplices)) != nearest
    assert _checked_facets(points, hull.simplices[keep], hull.equations[keep, :3], "") is None
    inner = np.vstack([points, points.mean(axis=0)])  # a point inside, used as a facet's vertex
    tri = hull.simplices.copy()
    tri[nearest, 0] = len(points)
    assert _checked_facets(inner, tri, hull.equations[:, :3], "") is None

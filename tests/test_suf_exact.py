"""The exact worst-case force on polytopes with known answers."""

from __future__ import annotations

from itertools import combinations

import numpy as np
import pytest

from scipy.optimize import minimize
from scipy.spatial import ConvexHull

from roloma.suf import LiftedPolytope, exact_suf
from roloma.suf.inner_hull import checked_facets, hull_facets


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


# The support points of the 26 first directions at a knot of a robust quarter wheel turn at
# 5 Hz: 15 distinct points (some repeated to 1e-13 N), and a merged coplanar facet whose
# triangulation has a sliver (area ~1e-15 of the hull's scale).
WHEEL_SUPPORT_POINTS_N = np.array([
    [-130.1184941493623, -75.38356861026756, -60.8152961488416],
    [-130.1184941493623, -75.38356861026756, -60.8152961488416],
    [-144.88086121834422, 4.286018097890165, 34.625547699829255],
    [-130.1184941493623, -75.38356861026756, -60.8152961488416],
    [-155.41414853950263, -6.247269223268284, 13.345093719893939],
    [-144.88086121834422, 4.286018097890165, 34.625547699829255],
    [-85.76605336528186, 69.64100403047112, -77.7918987484052],
    [-124.03318093529566, 61.311738435717636, -13.549925420344014],
    [-144.8808612183442, 4.286018097891608, 34.62554769982926],
    [-42.64407063854936, -87.86371761008475, -59.35436765861883],
    [-42.64407063854936, -87.86371761008475, -59.35436765861883],
    [79.13348824768701, -43.99006621261392, 88.2041036045406],
    [-85.76605336528186, 69.64100403047112, -77.7918987484052],
    [79.13348824768688, -43.990066212613975, 88.2041036045406],
    [-85.76605336528186, 69.64100403047112, -77.7918987484052],
    [-39.10963195477987, 76.51313259968641, -25.03833297396368],
    [63.44080051628348, 43.991933992692516, 77.90491481051251],
    [56.018259208257994, -33.35584175231551, -65.73506942614642],
    [120.23179439215039, -10.043816786123397, 47.69164307229948],
    [91.83709432270389, -35.43514051893754, 87.20266246166534],
    [51.756914603537595, 30.946417591947288, -73.26230348906533],
    [121.27827157082405, -1.3254113699795746, 49.54013912132797],
    [106.81036126578024, 13.52477242084293, 81.4714062327854],
    [51.75691460353771, 30.94641759194529, -73.26230348906509],
    [106.81036126578024, 13.52477242084293, 81.4714062327854],
    [106.81036126578024, 13.524772420842922, 81.4714062327854],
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


def test_repeated_points_and_slivers_of_a_wheel_knot():
    """Repeated support points and a sliver triangle: the checked hull's nearest facet, and
    exact_suf on the hull, match the brute force over the distinct points' triples."""
    expected = _brute_force_depth(np.unique(WHEEL_SUPPORT_POINTS_N.round(9), axis=0))
    facets = hull_facets(WHEEL_SUPPORT_POINTS_N)
    assert facets is not None and facets.offsets.min() == pytest.approx(expected, rel=1e-9)
    ex = exact_suf(_PointHull(WHEEL_SUPPORT_POINTS_N), tol_N=1e-9)
    assert ex.status == "converged" and ex.lower == pytest.approx(expected, rel=1e-9)
    assert ex.upper == pytest.approx(expected, rel=1e-9)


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
    """The checks behind the lower bound refuse a hull with its nearest facet missing, pushed
    out (both would raise the bound) or through a point inside."""
    points = TALOS_SUPPORT_POINTS_N
    hull = ConvexHull(points)
    good = checked_facets(points, hull.simplices, hull.neighbors, hull.equations)
    assert good is not None and good.offsets.min() == pytest.approx(_brute_force_depth(points), rel=1e-12)
    nearest = int(np.argmin(good.offsets))
    keep = np.flatnonzero(np.arange(len(hull.simplices)) != nearest)
    new_index = np.full(len(hull.simplices) + 1, -1)
    new_index[keep] = np.arange(len(keep))
    missing = (hull.simplices[keep], new_index[hull.neighbors[keep]], hull.equations[keep])
    assert checked_facets(points, *missing) is None
    pushed = hull.equations.copy()
    pushed[nearest, 3] -= 1.0  # the plane 1 N further out
    assert checked_facets(points, hull.simplices, hull.neighbors, pushed) is None
    inner = np.vstack([points, points.mean(axis=0)])
    tri = hull.simplices.copy()
    tri[nearest, 0] = len(points)  # a point inside as a vertex of the nearest facet
    assert checked_facets(inner, tri, hull.neighbors, hull.equations) is None
    for k in range(len(hull.simplices)):  # a facet's orientation against its normal
        flipped = hull.equations.copy()
        flipped[k] *= -1.0
        assert checked_facets(points, hull.simplices, hull.neighbors, flipped) is None

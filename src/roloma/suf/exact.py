"""The exact worst-case force: the distance from the origin to the boundary of ``P``.

``P`` (:mod:`roloma.suf.polytope`) is convex and contains the origin when the knot is
feasible, so the largest ball of rejectable forces has radius ``min_{|c|=1} h_P(c)``.
It is bracketed with a certified gap by outer/inner refinement:

* every support point ``f*(c)`` lies in ``P``, so the convex hull of the support points is
  inside ``P``; the distance from the origin to its nearest facet is a **lower** bound;
* every support hyperplane ``c^T f <= h_P(c)`` contains ``P``; ``min_c h_P(c)`` over the
  directions tried is an **upper** bound;
* the next direction is the outward normal of the inner hull's nearest facet: either the
  facet is a face of ``P`` (then the bounds meet) or the new support point cuts it away.

For a polytope this terminates (finitely many faces); ``tol_N`` stops it earlier.
"""

from __future__ import annotations

from dataclasses import dataclass
from itertools import product
from typing import Protocol

import numpy as np
from numpy.typing import NDArray

from .inner_hull import hull_facets

#: The support points span less than this fraction of their extent in some direction: P is
#: flat (a zero capacity direction) [-].
FLAT_REL_TOL = 1e-9


class SupportFunction(Protocol):
    def support(self, c: NDArray[np.float64]) -> tuple[float, NDArray[np.float64], str]: ...


@dataclass(frozen=True)
class ExactSuf:
    """Bracket of the exact worst-case rejectable force [N].

    Attributes:
        lower: Certified lower bound: every force of norm <= lower is rejectable.
        upper: Upper bound: some force of norm <= upper (along ``direction``) is not.
        direction: Unit direction of the best upper bound.
        n_lp: Support LPs solved.
        status: ``converged``, ``max_iter``, ``degenerate`` (flat P), ``hull_failed`` (no
            hull of the support points passed the checks of :mod:`roloma.suf.inner_hull`;
            ``lower`` is the last checked hull's, still a valid bound), ``origin_outside``
            (the knot violates its own limits), or the LP status that stopped it (e.g.
            ``infeasible``: P is empty).
    """

    lower: float
    upper: float
    direction: NDArray[np.float64]
    n_lp: int
    status: str

    @property
    def gap(self) -> float:
        return self.upper - self.lower


def initial_directions() -> NDArray[np.float64]:
    """The 26 unit directions to the faces, edges and corners of a cube."""
    dirs = np.array([d for d in product((-1.0, 0.0, 1.0), repeat=3) if any(d)])
    return dirs / np.linalg.norm(dirs, axis=1, keepdims=True)


def exact_suf(poly: SupportFunction, tol_N: float = 1e-3, max_lp: int = 300) -> ExactSuf:
    """Distance [N] from the origin to the boundary of ``poly``, to within ``tol_N``."""
    points, upper, best = [], np.inf, np.zeros(3)
    n_lp = 0
    for c in initial_directions():
        h, f, status = poly.support(c)
        n_lp += 1
        if status != "optimal":
            return ExactSuf(np.nan, np.nan, c, n_lp, status)
        if h < -tol_N:  # the origin is not in P: the knot itself is not feasible
            return ExactSuf(np.nan, np.nan, c, n_lp, "origin_outside")
        points.append(f)
        if h < upper:
            upper, best = h, c
    facets = None if _is_flat(np.array(points)) else hull_facets(np.array(points))
    if facets is None:  # flat P (a zero capacity direction), or no checked hull: upper bound only
        status = "degenerate" if _is_flat(np.array(points)) else "hull_failed"
        return ExactSuf(0.0, max(upper, 0.0), best, n_lp, "converged" if upper <= tol_N else status)
    lower = 0.0
    status = "max_iter"
    while n_lp < max_lp:
        dist = facets.offsets  # distance of the origin to each facet plane
        i = int(np.argmin(dist))
        lower = max(0.0, float(dist[i]))
        if upper - lower <= tol_N:
            status = "converged"
            break
        c = facets.normals[i]
        h, f, lp_status = poly.support(c)
        n_lp += 1
        if lp_status != "optimal":
            status = lp_status
            break
        if h < upper:
            upper, best = h, c.copy()
        if h - dist[i] <= 1e-9 * max(1.0, abs(h)):  # the facet is a face of P
            lower = max(0.0, min(float(dist[i]), upper))
            status = "converged"
            break
        points.append(f)
        # Rebuilt from all points: qhull's incremental mode fails on the coplanar vertices
        # of P's faces (roloma.suf.inner_hull); the last checked hull's bound stays valid.
        facets = hull_facets(np.array(points))
        if facets is None:
            status = "hull_failed"
            break
    return ExactSuf(lower, upper, best, n_lp, status)


def _is_flat(points: NDArray[np.float64]) -> bool:
    """Whether the points [N] lie on a plane (or a line, or a point)."""
    sv = np.linalg.svd(points - points.mean(axis=0), compute_uv=False)
    return bool(sv[-1] <= FLAT_REL_TOL * max(float(sv[0]), 1.0))

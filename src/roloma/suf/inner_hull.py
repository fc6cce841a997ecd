"""The facets of the convex hull of the support points, checked before they are trusted.

The support points of :func:`roloma.suf.exact.exact_suf` are LP solutions, so many of them
coincide (one vertex of ``P`` is the support point of several directions) and several lie
exactly on one face of ``P`` (one friction or torque row): the input is degenerate (coplanar
to ~1e-14 N), and ``P`` can be long and thin (~20 times longer along gravity than across at a
TALOS knot). Qhull's *incremental* mode fails on such sets (``QH6347 wide merge``: a merge
of nearly coplanar facets it cannot make exact), so the hull is rebuilt from all the distinct
points at every step (cheap next to the LPs), with joggled input (``QJ``) as the second try.

Whatever qhull returns is checked before its facets bound anything:

* every facet plane supports the points (none sticks out by more than the tolerance) and
  passes through its triangle's three vertices;
* the triangles form a closed surface, oriented consistently (every directed edge once and
  its reverse once), and each triangle of non-zero area is oriented along its facet's
  outward normal.

Such a surface covers the boundary of the hull of the points, so the distance from the origin
to the nearest facet plane is the radius of the largest ball about the origin inside the hull:
a certified lower bound on the exact SUF (to within the tolerance, ~1e-6 N at 1,000 N).
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

#: Qhull options tried in order: the default (facets merged where coplanar, then
#: triangulated), then joggled input (simplicial facets, no merges).
QHULL_OPTIONS = ("", "QJ")
#: Tolerance of the checks (points off a facet plane; points taken as one), relative to the
#: largest |point| [-].
REL_TOL = 1e-9
#: A triangle of a smaller doubled area (relative to the largest |point| squared) has no
#: reliable orientation of its own [-].
AREA_REL_TOL = 1e-12


@dataclass(frozen=True)
class HullFacets:
    """Outward facet planes ``normals @ x <= offsets`` of the hull of a point set.

    Attributes:
        normals: (m, 3) unit outward normals.
        offsets: (m,) signed distances [N] of the planes from the origin (positive when the
            origin is on the inner side).
        options: The qhull options that gave a hull passing the checks.
    """

    normals: NDArray[np.float64]
    offsets: NDArray[np.float64]
    options: str


def distinct_points(points: NDArray[np.float64]) -> NDArray[np.float64]:
    """``points`` (n, 3) [N] without repeats: a point within ``REL_TOL`` (relative to the
    largest |point|) of an earlier one is dropped."""
    points = np.asarray(points, dtype=float)
    tol = REL_TOL * max(float(np.abs(points).max(initial=0.0)), 1.0)
    kept: list[int] = []
    for i, p in enumerate(points):
        if not kept or np.min(np.linalg.norm(points[kept] - p, axis=1)) > tol:
            kept.append(i)
    return points[kept]


def hull_facets(points: NDArray[np.float64]) -> HullFacets | None:
    """The checked facets of the convex hull of ``points`` (n, 3) [N], or None when no qhull
    option gives a hull passing the checks (a flat or too degenerate point set)."""
    from scipy.spatial import ConvexHull, QhullError  # 0.2 s to import: only where a hull is asked for

    points = distinct_points(points)
    for options in QHULL_OPTIONS:
        try:
            hull = ConvexHull(points, qhull_options=options or None)
        except QhullError:
            continue
        facets = checked_facets(points, hull.simplices, hull.neighbors, hull.equations, options)
        if facets is not None:
            return facets
    return None


def checked_facets(points: NDArray[np.float64], simplices: NDArray[np.int_], neighbors: NDArray[np.int_],
                   equations: NDArray[np.float64], options: str = "") -> HullFacets | None:
    """Qhull's facets (``simplices``, ``neighbors``, ``equations`` as in
    :class:`scipy.spatial.ConvexHull`) if they pass the checks of the module docstring, else None."""
    tol = REL_TOL * max(float(np.abs(points).max()), 1.0)
    normals, offsets = equations[:, :3], -equations[:, 3]
    if not np.allclose(np.linalg.norm(normals, axis=1), 1.0):
        return None
    height = points @ normals.T - offsets  # (n_points, n_facets), <= 0 inside
    on_plane = np.take_along_axis(height.T, simplices, axis=1)
    if height.max() > tol or np.abs(on_plane).max() > tol:
        return None
    tri = _oriented(np.array(simplices, dtype=np.int64), np.asarray(neighbors))
    if tri is None or not _closed(tri, len(points)):
        return None
    a, b, c = (points[tri[:, j]] for j in range(3))
    cross = np.cross(b - a, c - a)
    big = np.linalg.norm(cross, axis=1) > AREA_REL_TOL * max(float(np.abs(points).max()), 1.0) ** 2
    if not big.any():
        return None
    along = np.einsum("ij,ij->i", cross, normals)[big] > 0.0
    if not (along.all() or (~along).all()):  # the orientation of the surface is either way
        return None
    return HullFacets(normals.copy(), offsets.copy(), options)


def _oriented(tri: NDArray[np.int64], neighbors: NDArray[np.int_]) -> NDArray[np.int64] | None:
    """The triangles re-ordered so that neighbours traverse their shared edge in opposite
    directions (breadth first from triangle 0), or None if a neighbour shares no edge."""
    done = np.zeros(len(tri), dtype=bool)
    done[0] = True
    queue = deque([0])
    while queue:
        i = queue.popleft()
        edges = {(tri[i, k], tri[i, (k + 1) % 3]) for k in range(3)}
        for j in neighbors[i]:
            if j < 0 or done[j]:
                continue
            shared = set(tri[i]) & set(tri[j])
            if len(shared) != 2:
                return None
            u, v = next(e for e in edges if set(e) == shared)
            w = (set(tri[j]) - shared).pop()
            tri[j] = (v, u, w)  # traverses (v, u), the reverse of (u, v)
            done[j] = True
            queue.append(int(j))
    return tri if done.all() else None


def _closed(tri: NDArray[np.int64], n_points: int) -> bool:
    """Whether every directed edge of the triangles occurs once and its reverse once."""
    tail = tri.ravel()
    head = np.roll(tri, -1, axis=1).ravel()
    edges = np.sort(tail * n_points + head)
    reverse = np.sort(head * n_points + tail)
    return bool(np.all(np.diff(edges) > 0) and np.array_equal(edges, reverse))

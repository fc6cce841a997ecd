"""The facets of the convex hull of the support points, checked before they are trusted.

The support points of :func:`roloma.suf.exact.exact_suf` are vertices of ``P`` found by LPs,
so several of them often lie exactly on one face of ``P`` (one friction or torque row):
the input is degenerate (coplanar to ~1e-14 N), and ``P`` is long and thin (its extent along
gravity is ~20 times the other two at a TALOS knot). Qhull's *incremental* mode then fails on
such sets (``QH6347 wide merge``, a merge of nearly coplanar facets that it cannot make
exact), so the hull is rebuilt from all points at every step (cheap next to the LPs), with
joggled input (``QJ``) as the second try.

Whatever qhull returns is checked before its facets bound anything: every facet, re-computed
from its three vertices (input points, not joggled ones), must be a supporting plane of the
points, and the triangles must form a closed, consistently oriented surface (every directed
edge once, and its reverse once). Such a surface is the boundary of the hull of the points,
so the distance from the origin to the nearest facet plane is the radius of the largest
ball about the origin inside the hull: a certified lower bound on the exact SUF.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy.spatial import ConvexHull, QhullError

#: Qhull options tried in order: the default (exact facets, merged where coplanar), then
#: joggled input (simplicial facets, no merges; the facets are re-computed from the input).
QHULL_OPTIONS = ("", "QJ")
#: Points may stick out of a facet plane by this much, relative to the largest |point| [-].
SUPPORT_REL_TOL = 1e-9
#: A facet of a smaller area (relative to the largest |point| squared) is degenerate [-].
AREA_REL_TOL = 1e-14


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


def hull_facets(points: NDArray[np.float64]) -> HullFacets | None:
    """The checked facets of the convex hull of ``points`` (n, 3) [N], or None when no qhull
    option gives a hull passing the checks (a flat or too degenerate point set)."""
    points = np.asarray(points, dtype=float)
    for options in QHULL_OPTIONS:
        try:
            hull = ConvexHull(points, qhull_options=options or None)
        except QhullError:
            continue
        facets = _checked_facets(points, hull.simplices, hull.equations[:, :3], options)
        if facets is not None:
            return facets
    return None


def _checked_facets(points: NDArray[np.float64], simplices: NDArray[np.int_], qhull_normals: NDArray[np.float64],
                    options: str) -> HullFacets | None:
    """The facet planes through each triangle's input vertices, oriented like qhull's normals,
    if they pass the checks of the module docstring; else None."""
    scale = max(float(np.abs(points).max()), 1.0)
    tri = np.array(simplices, dtype=np.int64)
    a, b, c = (points[tri[:, j]] for j in range(3))
    normals = np.cross(b - a, c - a)
    flip = np.einsum("ij,ij->i", normals, qhull_normals) < 0.0
    tri[flip] = tri[flip][:, [0, 2, 1]]
    normals[flip] *= -1.0
    area2 = np.linalg.norm(normals, axis=1)
    if (area2 <= AREA_REL_TOL * scale**2).any():
        return None
    normals /= area2[:, None]
    offsets = np.einsum("ij,ij->i", normals, a)
    if (points @ normals.T - offsets).max() > SUPPORT_REL_TOL * scale:
        return None
    if not _closed_and_oriented(tri, len(points)):
        return None
    return HullFacets(normals, offsets, options)


def _closed_and_oriented(tri: NDArray[np.int64], n_points: int) -> bool:
    """Whether every directed edge of the oriented triangles occurs once and its reverse once."""
    tail = tri.ravel()
    head = np.roll(tri, -1, axis=1).ravel()
    edges = np.sort(tail * n_points + head)
    reverse = np.sort(head * n_points + tail)
    return bool(np.all(np.diff(edges) > 0) and np.array_equal(edges, reverse))

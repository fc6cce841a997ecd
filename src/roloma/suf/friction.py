"""The inner friction pyramid of a point contact, as named rows ``a^T lambda <= 0``.

For a foot with unit ground normal ``n`` and friction coefficient ``mu`` the pyramid
inscribed in the friction cone (half-width ``mu / sqrt(2)``) is, with tangents ``t`` and
``b`` (:func:`tangent_basis`):

=====  ==========================  ==================================
name   row ``a``                    meaning
=====  ==========================  ==================================
``+t``  ``+t - mu/sqrt(2) n``       ``lambda.t <= mu/sqrt(2) lambda.n``
``-t``  ``-t - mu/sqrt(2) n``       ``-lambda.t <= mu/sqrt(2) lambda.n``
``+b``  ``+b - mu/sqrt(2) n``       same with ``b``
``-b``  ``-b - mu/sqrt(2) n``
``-n``  ``-n``                      unilateral contact, ``lambda.n >= 0``
=====  ==========================  ==================================

Five rows per stance foot (the paper's Table II: 20 friction cones for four feet).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .errors import SufError

#: Names of the pyramid rows, in the order of :func:`friction_rows`.
FRICTION_ROW_NAMES: tuple[str, ...] = ("+t", "-t", "+b", "-b", "-n")


def tangent_basis(normal: ArrayLike) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Tangents ``(t, b)`` of a unit normal ``n`` with ``(t, b, n)`` right-handed.

    Deterministic: ``t`` is the world x axis projected on the tangent plane (the y axis when
    ``n`` is nearly along x), so for ``n = z`` the tangents are the world x and y axes.
    """
    n = np.asarray(normal, dtype=float).reshape(3)
    norm = np.linalg.norm(n)
    if not np.isfinite(norm) or abs(norm - 1.0) > 1e-6:
        raise SufError(f"contact normal {n} must be a finite unit vector")
    seed = np.array([1.0, 0.0, 0.0]) if abs(n[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    t = seed - (seed @ n) * n
    t /= np.linalg.norm(t)
    return t, np.cross(n, t)


def pyramid_mask(normal: ArrayLike) -> NDArray[np.bool_]:
    """(5, 3) bool: where the rows of :func:`friction_rows` can be nonzero, for any ``mu``.

    A row ``+-t - mu/sqrt(2) n`` involves the components of ``t`` and of ``n``; ``-n`` those of
    ``n``. For the flat ground (``n = z``) the pattern is that of the numbers (10 of 15), so a
    function with the rows as a parameter has the same sparsity as one with the numbers.
    """
    n = np.asarray(normal, dtype=float).reshape(3)
    t, b = tangent_basis(n)
    nz_t, nz_b, nz_n = t != 0.0, b != 0.0, n != 0.0
    return np.array([nz_t | nz_n, nz_t | nz_n, nz_b | nz_n, nz_b | nz_n, nz_n])


def friction_rows(normal: ArrayLike, mu: float) -> NDArray[np.float64]:
    """The five rows ``a`` (shape (5, 3)) with ``a @ lambda <= 0`` for a force in the pyramid."""
    if not np.isfinite(mu) or mu <= 0:
        raise SufError(f"friction coefficient must be positive, got {mu}")
    n = np.asarray(normal, dtype=float).reshape(3)
    t, b = tangent_basis(n)
    m = mu / np.sqrt(2.0)
    return np.array([t - m * n, -t - m * n, b - m * n, -b - m * n, -n])

"""The Riccati interior point's own compiled loops (not the recursion's): the barrier oracle's
quality function over its trial barriers (:func:`barrier_qualities`, for
:func:`roloma.solve.ip_barrier.qualities`). Compiled with numba, serially and over the trial
barriers on several threads (:func:`~roloma.solve.stage_threads.stage_kernel`); ``make
install`` compiles it with the recursion's kernels (:func:`roloma.solve.riccati_kernels.warm`).
"""

from __future__ import annotations

import numpy as np
from numba import prange

from .stage_threads import stage_kernel


@stage_kernel
def barrier_qualities(a: np.ndarray, z: np.ndarray, da0: np.ndarray, da1: np.ndarray, ts: np.ndarray,
                      mus: np.ndarray, taus: np.ndarray, dual_sq: float, n_dual: float, primal_sq: float,
                      n_primal: float, out: np.ndarray) -> None:  # pragma: no cover - compiled
    """The quality of the steps ``d0 + t (d1 - d0)`` for each ``t`` of ``ts`` (n_t,) into ``out``
    (n_t,), with the barriers ``mus`` and fractions to the boundary ``taus`` (n_t,): for the
    distances to the bounds ``a`` (n_b,), their multipliers ``z`` and the distances' steps
    ``da0``, ``da1`` (of ``d0``, ``d1``), the multipliers' steps ``dz = mu / a - z - (z / a) da``,
    the largest primal and multiplier steps in (0, 1] that keep ``a`` and ``z`` above ``(1 -
    tau)`` times their values, then ``(1 - z step)^2 dual_sq / n_dual + (1 - a step)^2
    primal_sq / n_primal + mean((a + a step da) (z + z step dz))^2`` (0 without bounds). The step
    rules are those of :meth:`roloma.solve.interior._Solver.bound_steps` (the multipliers' steps
    of :func:`~roloma.solve.ip_newton.multiplier_steps`, the fraction to the boundary of
    :func:`~roloma.solve.ip_filter.fraction_to_boundary`), written out for the loop; a test
    checks the qualities against them, trial by trial."""
    n = a.size
    z_over_a = z / a  # the same for every trial
    for i in prange(ts.size):
        t, mu, tau = ts[i], mus[i], taus[i]
        da, dz = np.empty(n), np.empty(n)
        a_step, z_step = 1.0, 1.0
        for b in range(n):
            da[b] = da0[b] + t * (da1[b] - da0[b])
            dz[b] = mu / a[b] - z[b] - z_over_a[b] * da[b]
            if da[b] < 0.0:
                a_step = min(a_step, -tau * a[b] / da[b])
            if dz[b] < 0.0:
                z_step = min(z_step, -tau * z[b] / dz[b])
        comp = 0.0
        for b in range(n):
            c = (a[b] + a_step * da[b]) * (z[b] + z_step * dz[b])
            comp += c * c
        out[i] = ((1.0 - z_step) ** 2 * dual_sq / n_dual + (1.0 - a_step) ** 2 * primal_sq / n_primal
                  + comp / max(1, n))

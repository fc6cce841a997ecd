"""IPOPT's adaptive barrier for the Riccati interior point (:mod:`roloma.solve.interior`).

In *free* mode the barrier parameter is chosen anew at every iteration by IPOPT's quality-
function oracle (Nocedal, Waechter & Waltz 2009): with the Newton system factorized once, the
step is affine in ``mu`` (two solves: ``mu = 0`` and ``mu`` = the mean complementarity), and
``mu = sigma * mean complementarity`` (up to ``mu_max``) takes the ``sigma`` whose step (cut by the fraction to
the boundary) minimizes the squared dual infeasibility, primal infeasibility and
complementarity that the linearization predicts, each divided by its length. The mode is
safeguarded by the KKT error (IPOPT's ``adaptive_mu_globalization kkt-error``): when the overall
error is not below ``KKT_REDUCTION`` of the largest of the last ``KKT_REFERENCES`` accepted
ones, the barrier is fixed at ``MONOTONE_INIT_FACTOR`` times the mean complementarity and
decreased by the monotone rule until the error makes that progress again.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .ip_kernels import barrier_qualities

Array = NDArray[np.float64]

#: ``sigma`` tried by the oracle: half decades from 1e-6 to 100, IPOPT's ``sigma_min`` and
#: ``sigma_max`` (a barrier above the mean complementarity re-centres the iterate) [-].
SIGMAS = 10.0 ** np.arange(-6.0, 2.25, 0.5)
#: The free mode needs the KKT error below this fraction of the reference values [-].
KKT_REDUCTION = 0.9999
#: How many accepted KKT errors are kept as references.
KKT_REFERENCES = 4
#: The fixed mode starts at this multiple of the mean complementarity [-].
MONOTONE_INIT_FACTOR = 0.8


@dataclass
class AdaptiveBarrier:
    """The mode (``free`` or ``fixed``) and the KKT-error references."""

    free: bool = True
    refs: deque = field(default_factory=lambda: deque(maxlen=KKT_REFERENCES))

    def progress(self, e0: float) -> bool:
        """Whether ``e0`` is sufficient progress against the references."""
        return not self.refs or e0 <= KKT_REDUCTION * max(self.refs)

    def update_mode(self, e0: float, mean_compl: float, mu: float, mu_min: float) -> float:
        """Switch modes by the KKT error ``e0``; the barrier to use in fixed mode (``mu`` in free
        mode, where :func:`quality_mu` chooses it)."""
        if self.free:
            if not self.progress(e0):
                self.free = False
                return max(mu_min, min(mu, MONOTONE_INIT_FACTOR * mean_compl))
            self.refs.append(e0)
            return mu
        if self.progress(e0):
            self.free = True
            self.refs.append(e0)
        return mu


def mean_complementarity(err: dict) -> float:
    """The mean of ``slack * z`` over every bound of the iterate whose optimality errors
    (:func:`~roloma.solve.ip_filter.optimality_errors`) are ``err`` (0 without bounds)."""
    return float(np.mean(err["comp"])) if err["comp"].size else 0.0


def qualities(sv: Any, it: Any, err: dict, d0: tuple[Array, Array], d1: tuple[Array, Array], ts: Array,
              mus: Array, taus: Array) -> Array:
    """The quality function of the steps ``d0 + t (d1 - d0)`` (``d``: ``(dy, ds)``) for every
    ``t`` of ``ts``, with the barriers ``mus`` and fractions to the boundary ``taus``: the
    squared dual infeasibility, primal infeasibility and complementarity the linearization
    predicts after the step (cut by the fraction to the boundary), each divided by its
    length (:func:`~roloma.solve.ip_kernels.barrier_qualities`, over every bound at once)."""
    R = sv.R
    a = np.concatenate(R.bound_slacks(it.y, it.s))
    z = np.concatenate((it.zl_y, it.zu_y, it.zl_s, it.zu_s))
    da0, da1 = np.concatenate(R.bound_directions(*d0)), np.concatenate(R.bound_directions(*d1))
    out = np.empty(ts.size)
    barrier_qualities(a, z, da0, da1, np.ascontiguousarray(ts, dtype=float), np.ascontiguousarray(mus, dtype=float),
                      np.ascontiguousarray(taus, dtype=float), float(err["dual_sq"]), float(max(1, err["n_dual"])),
                      float(err["primal_sq"]), float(max(1, err["n_primal"])), out)
    return out


def quality_mu(sv: Any, it: Any, sysn: Any, g: Array, grad_f: Array, err: dict, mu_min: float,
               mu_max: float, tau_min: float) -> tuple[float, Any, tuple[Array, Array, Array]]:
    """The oracle's barrier, its right-hand side and its step ``(dy, ds, lam_plus)``."""
    mean_c = mean_complementarity(err)
    if mean_c <= 0.0:
        rhs = sv.rhs(it, g, grad_f, mu_min)
        return mu_min, rhs, sysn.solve(rhs, it.lam)
    s0 = sysn.solve(sv.rhs(it, g, grad_f, 0.0), it.lam)
    s1 = sysn.solve(sv.rhs(it, g, grad_f, mean_c), it.lam)

    def step(t: float) -> tuple[Array, Array, Array]:
        return tuple(a + t * (b - a) for a, b in zip(s0, s1))  # type: ignore[return-value]

    mus = np.minimum(mu_max, np.maximum(mu_min, SIGMAS * mean_c))
    q = qualities(sv, it, err, s0[:2], s1[:2], mus / mean_c, mus, np.maximum(tau_min, 1.0 - mus))
    best, best_q = 1.0, np.inf
    for mu, qi in zip(mus, q):  # the first smallest (never a NaN)
        if qi < best_q:
            best, best_q = float(mu), qi
    return best, sv.rhs(it, g, grad_f, best), step(best / mean_c)

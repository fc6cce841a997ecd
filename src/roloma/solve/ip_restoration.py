"""The restoration phase of the Riccati interior point (:mod:`roloma.solve.interior`): when the
filter line search accepts no step, minimum-distance steps towards the linearized rows bring
the violation down (IPOPT's restoration phase in a simpler form: the same Newton system with a
proximity weight instead of its own barrier problem); afterwards the bound multipliers start
on the central path. ``sv``: the interior point's solver state (its rows, settings, evaluator,
filter and Newton systems), ``it``: its iterate.
"""

from __future__ import annotations

import math
import time
from dataclasses import replace
from typing import Any

import numpy as np
from numpy.typing import NDArray

Array = NDArray[np.float64]


def reset_slacks(sv: Any, g: Array, s: Array) -> Array:
    """The inequality rows' slacks moved to the rows' values where those are inside their
    bounds (pushed into the interior); that part of the violation is then zero."""
    R = sv.R
    gi = g[R.ineq_rows]
    inside = np.ones(gi.size, dtype=bool)
    inside[R.sb.il] &= gi[R.sb.il] > R.sb.lo[R.sb.il]
    inside[R.sb.iu] &= gi[R.sb.iu] < R.sb.up[R.sb.iu]
    pushed = R.sb.push(gi, sv.S.restoration_slack_push)
    inside &= (pushed == gi)  # far enough from the bounds
    out = s.copy()
    out[inside] = gi[inside]
    return out


def restoration(sv: Any, it: Any, f: float, mu: float, tau: float,
                deadline: float = math.inf) -> tuple[Array, Array, float] | None:
    """Minimum-distance steps to the linearized rows (with the barrier terms, a proximity
    weight ``sqrt(mu)`` and the inequality rows' slacks reset to their rows' values where
    those are inside the bounds) until the violation has dropped to
    ``restoration_reduction`` of its value and the point is acceptable to the filter;
    ``(y, s, f)`` or None."""
    S, R, ev = sv.S, sv.R, sv.ev
    g = ev.g(it.y)
    theta0 = R.theta(g, it.s)
    phi0 = sv.phi(f, it.y, it.s, mu)
    sv.augment_filter(theta0, phi0)
    zeta = math.sqrt(mu)
    nz = ev.ix.nz
    y, s = it.y, reset_slacks(sv, g, it.s)
    for _ in range(S.max_restoration_iter):
        if time.perf_counter() > deadline:
            return None
        g = sv.timed("eval", ev.jacobian, y)
        theta = R.theta(g, s)
        f_t = ev.f(y)
        ph = sv.phi(f_t, y, s, mu)
        if theta <= S.restoration_reduction * theta0 and not any(theta >= a and ph >= b for a, b in sv.filter):
            return y, s, f_t
        cur = replace(it, y=y, s=s)
        W = np.broadcast_to(zeta * np.eye(nz), (ev.ix.N + 1, nz, nz)).copy()
        sysn = sv.system(cur, W)
        if sysn.factorize(0.0, S) is None:
            return None
        rhs = sv.rhs(cur, g, np.zeros(ev.ny), mu)
        dy, ds, _ = sysn.solve(rhs, it.lam)
        a_step, _, _ = sv.bound_steps(cur, dy, ds, mu, tau)
        alpha = a_step
        while alpha > 1e-8:
            y_t, s_t = y + alpha * dy, s + alpha * ds
            g_t = ev.g(y_t)
            if R.theta(g_t, s_t) <= (1.0 - 1e-4 * alpha) * theta:
                break
            alpha *= 0.5
        else:
            return None
        y, s = y_t, reset_slacks(sv, g_t, s_t)
    return None


def reset_bound_multipliers(sv: Any, it: Any, mu: float) -> None:
    """After restoration: bound multipliers on the central path (``z = mu / slack``)."""
    R = sv.R
    a_l, a_u = R.yb.slacks(it.y)
    c_l, c_u = R.sb.slacks(it.s)
    it.zl_y, it.zu_y, it.zl_s, it.zu_s = mu / a_l, mu / a_u, mu / c_l, mu / c_u

"""The filter line search's acceptance rules and the optimality errors of the Riccati interior
point (:mod:`roloma.solve.interior`), as IPOPT defines them (Waechter & Biegler 2006, sections
2.3 and 3.3), and the damping of repeated short steps (:class:`ShortStepDamping`)."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import NDArray

Array = NDArray[np.float64]

#: Safety factor of the smallest step before the restoration phase (IPOPT's ``alpha_min_frac``).
ALPHA_MIN_FRAC = 0.05


def fraction_to_boundary(v: Array, dv: Array, tau: float) -> float:
    """Largest step in (0, 1] keeping the positive ``v`` at least ``(1 - tau) v``."""
    neg = dv < 0
    if not np.any(neg):
        return 1.0
    return float(min(1.0, np.min(-tau * v[neg] / dv[neg])))


def clip_multipliers(z: Array, slack: Array, mu: float, kappa: float) -> Array:
    """IPOPT's safeguard ``mu / (kappa slack) <= z <= kappa mu / slack``."""
    return np.clip(z, mu / (kappa * slack), kappa * mu / slack)


def alpha_min(S: Any, theta: float, gphi: float) -> float:
    ga = ALPHA_MIN_FRAC
    if gphi < 0:
        return ga * min(S.gamma_theta, S.gamma_phi * theta / -gphi, S.delta * theta ** S.s_theta / (-gphi) ** S.s_phi)
    return ga * S.gamma_theta


def acceptable(S: Any, theta: float, phi: float, gphi: float, alpha: float, th_t: float, ph_t: float,
                theta_min: float, theta_max: float, filt: list[tuple[float, float]]) -> tuple[bool, bool]:
    """(accepted, f-type step) of a trial point by IPOPT's filter rules."""
    if not math.isfinite(ph_t) or not math.isfinite(th_t) or th_t > theta_max:
        return False, False
    if any(th_t >= ft and ph_t >= fp for ft, fp in filt):
        return False, False
    switching = gphi < 0 and alpha * (-gphi) ** S.s_phi > S.delta * theta ** S.s_theta
    if theta <= theta_min and switching:
        return ph_t <= phi + S.eta_phi * alpha * gphi, True
    return th_t <= (1.0 - S.gamma_theta) * theta or ph_t <= phi - S.gamma_phi * theta, False


def optimality_errors(sv: Any, it: Any, g: Array, grad_f: Array, mu: float, cached: dict | None = None) -> dict:
    """IPOPT's optimality errors (scaled overall error ``e0``, barrier error ``e_mu``)."""
    S, R, ev = sv.S, sv.R, sv.ev
    if cached is None:
        dual_y = grad_f + ev.jt(it.lam)
        dual_y[R.yb.il] -= it.zl_y
        dual_y[R.yb.iu] += it.zu_y
        dual_y[R.yb.fixed] = 0.0
        dual_s = -it.lam[R.ineq_rows]
        dual_s[R.sb.il] -= it.zl_s
        dual_s[R.sb.iu] += it.zu_s
        ce = np.concatenate([g[R.eq] - ev.lbg[R.eq], g[R.ineq_rows] - it.s])
        a_l, a_u = R.yb.slacks(it.y)
        c_l, c_u = R.sb.slacks(it.s)
        comp = np.concatenate([a_l * it.zl_y, a_u * it.zu_y, c_l * it.zl_s, c_u * it.zu_s])
        z_all = np.concatenate([it.zl_y, it.zu_y, it.zl_s, it.zu_s])
        n_mult = it.lam.size + z_all.size
        s_d = max(S.s_max, (np.sum(np.abs(it.lam)) + np.sum(np.abs(z_all))) / max(1, n_mult)) / S.s_max
        s_c = max(S.s_max, np.sum(np.abs(z_all)) / max(1, z_all.size)) / S.s_max
        dual_inf = max(np.max(np.abs(dual_y), initial=0.0), np.max(np.abs(dual_s), initial=0.0))
        constr_viol = float(np.max(np.abs(ce), initial=0.0))
        if ev.row_scale is not None:  # the termination test's violation is the unscaled one
            d = ev.row_scale
            viol = float(np.max(np.abs(ce / np.concatenate([d[R.eq], d[R.ineq_rows]])), initial=0.0))
        else:
            viol = constr_viol
        cached = {"dual_inf": dual_inf, "constr_viol": constr_viol, "compl": float(np.max(comp, initial=0.0)),
                  "constr_viol_unscaled": viol, "dual_inf_unscaled": dual_inf / ev.obj_scale,
                  "compl_unscaled": float(np.max(comp, initial=0.0)) / ev.obj_scale,
                  "s_d": s_d, "s_c": s_c, "comp": comp,
                  "dual_sq": float(dual_y @ dual_y + dual_s @ dual_s), "n_dual": dual_y.size + dual_s.size,
                  "primal_sq": float(ce @ ce), "n_primal": ce.size}
        cached["e0"] = max(dual_inf / s_d, constr_viol, cached["compl"] / s_c)
    c = cached
    c["e_mu"] = max(c["dual_inf"] / c["s_d"], c["constr_viol"], float(np.max(np.abs(c["comp"] - mu), initial=0.0)) / c["s_c"])
    return c


class ShortStepDamping:
    """The short-step damping of :class:`~roloma.solve.interior.IPSettings` (``value``: the
    Hessian shift's floor it asks for)."""

    def __init__(self, S: Any) -> None:
        self.S, self.value, self.short = S, 0.0, 0

    def update(self, alpha: float) -> None:
        S = self.S
        if alpha < S.short_alpha:
            self.short += 1
            if self.short >= S.short_steps:
                self.value = min(S.damping_max, max(S.damping_min, S.damping_factor * self.value))
            return
        self.short = 0
        if alpha >= 0.5 and self.value:
            self.value /= S.damping_factor
            if self.value < S.damping_min:
                self.value = 0.0

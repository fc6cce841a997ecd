"""A primal-dual interior point for stage-wise NLPs whose Newton steps are Riccati recursions.

The method is IPOPT's (Waechter & Biegler 2006) in its monotone form: a log barrier on the
variable bounds and on slacks of the inequality rows, primal-dual Newton steps on the barrier
problem's optimality conditions, a fraction-to-the-boundary rule, a filter line search on
(constraint violation, barrier objective), the barrier parameter decreased as
``mu <- max(mu_min, min(kappa_mu mu, mu^1.5))`` when the barrier problem is solved to
``kappa_eps mu``, and IPOPT's inertia correction (a shift ``delta`` of the Hessian, grown until
the Riccati factorization succeeds). The difference is the linear algebra: the slacks and bound
multipliers are eliminated, which leaves per stage a dense condensed Hessian, the stage's
equality rows and the dynamics -- the linear-quadratic problem of :mod:`roloma.solve.riccati`,
factorized in O(N) dense stage blocks instead of one sparse KKT matrix.

Interface: :func:`interior_point` ``(ev, y0, lby, uby, settings) -> IPResult`` on a
:class:`~roloma.solve.stage_eval.StageEvaluator`.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from .ip_barrier import AdaptiveBarrier, mean_complementarity, quality_mu
from .ip_filter import (ShortStepDamping, acceptable, alpha_min, clip_multipliers, fraction_to_boundary,
                        optimality_errors)
from .ip_newton import NewtonSystem, Rhs, Rows, multiplier_steps
from .ip_restoration import reset_bound_multipliers, restoration
from .stage_eval import StageEvaluator
from .stall import STALLED

Array = NDArray[np.float64]


@dataclass(frozen=True)
class IPSettings:
    """Settings; defaults are IPOPT's (names as in IPOPT's documentation)."""

    tol: float = 1e-6
    constr_viol_tol: float = 1e-8
    dual_inf_tol: float = 1.0
    compl_inf_tol: float = 1e-4
    max_iter: int = 500
    max_wall_time_s: float = 600.0
    mu_init: float = 0.1
    #: ``monotone`` (Fiacco-McCormick) or ``adaptive`` (:mod:`roloma.solve.ip_barrier`).
    mu_strategy: str = "monotone"
    #: The adaptive barrier's upper bound: ``max(mu_init, mu_max_fact x`` the first iterate's
    #: mean complementarity) (IPOPT's ``mu_max_fact``; IPOPT's bound without the ``mu_init``
    #: floor) [-].
    mu_max_fact: float = 1000.0
    kappa_mu: float = 0.2
    theta_mu: float = 1.5
    kappa_eps: float = 10.0
    tau_min: float = 0.99
    bound_push: float = 1e-2
    kappa_sigma: float = 1e10
    s_max: float = 100.0
    # filter line search
    #: The filter accepts no trial point with a violation above ``theta_max_fact max(1, theta_0)``
    #: (IPOPT's; 10 on the warm start cost 29 % more iterations: docs/perf-notes.md) [-].
    theta_max_fact: float = 1e4
    gamma_theta: float = 1e-5
    gamma_phi: float = 1e-8
    eta_phi: float = 1e-8
    delta: float = 1.0
    s_theta: float = 1.1
    s_phi: float = 2.3
    max_soc: int = 4
    kappa_soc: float = 0.99
    # inertia correction
    delta_w_min: float = 1e-20
    delta_w_0: float = 1e-4
    delta_w_max: float = 1e40
    kappa_w_minus: float = 1.0 / 3.0
    kappa_w_plus: float = 8.0
    kappa_w_plus_first: float = 100.0
    #: A proximal shift ``proximal * mu`` of the Hessian in every step: it limits the steps
    #: along weakly curved directions (Problem 3's decision-rule gains: a first step of 522 N in
    #: one gain, then restoration failures on 4 of 6 wheel cases at 10 Hz from mu = 0.1 without
    #: it) and vanishes with mu [-]. A warm start (Problem 3) uses 1e-3 with a smaller first
    #: barrier (:data:`roloma.solve.riccati_ip.WARM_SCHEDULE`).
    proximal: float = 0.1
    #: Damping of repeated short steps (Levenberg-Marquardt): after ``short_steps`` accepted
    #: steps in a row with ``alpha < short_alpha`` the Hessian shift's floor becomes
    #: ``damping_min`` and grows by ``damping_factor`` per further short step (up to
    #: ``damping_max``); it shrinks by the same factor after each step with ``alpha >= 0.5`` and
    #: is dropped below ``damping_min``. The filter accepts tiny steps along a poor Newton
    #: direction for hundreds of iterations without it (gate_ramp, 10 Hz, smoothness 0.01: 380
    #: steps of alpha = 2.4e-4 at an unchanged violation).
    short_alpha: float = 1e-2
    short_steps: int = 2
    damping_min: float = 1e-4
    damping_factor: float = 10.0
    damping_max: float = 1e6
    # restoration (minimum-distance steps towards the linearized rows)
    max_restoration_iter: int = 100
    restoration_reduction: float = 0.9
    #: How far inside its bounds a reset slack must be (as ``bound_push``) [-].
    restoration_slack_push: float = 1e-3
    #: A barrier problem on which the objective has stopped moving is solved to IPOPT's
    #: tolerance only: once the objective changed by less than ``flat_rtol`` (relative, of
    #: ``max(1, |f|)``) over the last ``flat_window`` iterations at one barrier, the barrier falls
    #: when its error is below ``flat_kappa_eps mu`` instead of ``kappa_eps mu`` (0: never). A
    #: warm start solves each barrier problem to ``1 mu`` while the walk to the optimum goes on
    #: (:data:`roloma.solve.riccati_ip.WARM_SCHEDULE`); once the objective is flat the rest of
    #: that tolerance is spent on the weakly curved gain directions, whose full steps take the
    #: error back and forth between 1e-3 and 1e-1 (bench instance 0 at 50 Hz: 25 of its 94
    #: iterations at an objective flat to 1e-5).
    flat_kappa_eps: float = 0.0
    flat_window: int = 5
    flat_rtol: float = 1e-4


@dataclass
class IPResult:
    """Outcome of :func:`interior_point`."""

    success: bool
    status: str
    iterations: int
    y: Array
    lam_g: Array
    objective: float
    timings: dict[str, float] = field(default_factory=dict)
    log: list[dict[str, float]] = field(default_factory=list)
    #: Whether every Newton step ran the batched recursion (:mod:`roloma.solve.riccati_fast`);
    #: False once a stage's rows did not have its structure (linearly dependent rows do not),
    #: and the general recursion ran from then on.
    batched: bool = True
    #: Why the batched recursion declined (None: it did not, or no stage's rows lack full rank):
    #: ``stage``, ``rank``, ``rows``, ``controls`` (:class:`~roloma.solve.riccati_groups.Declined`)
    #: and ``dependent``, the rows a linear dependence combines, each as ``("g", its row)`` or,
    #: for a fixed variable, ``("y", its place in y)``.
    declined: dict | None = None


@dataclass
class _Iterate:
    y: Array
    s: Array
    lam: Array
    zl_y: Array
    zu_y: Array
    zl_s: Array
    zu_s: Array


class _Solver:
    """One run of the interior point (state and the steps of one iteration)."""

    def __init__(self, ev: StageEvaluator, lby: Array, uby: Array, S: IPSettings) -> None:
        self.ev, self.S = ev, S
        self.R = Rows(ev, np.asarray(lby, float), np.asarray(uby, float))
        self.tm = {"eval": 0.0, "structure": 0.0, "factorize": 0.0, "solve": 0.0, "line_search": 0.0,
                   "restoration": 0.0}
        self.delta_last = 0.0
        #: Whether the last Newton step needed a shift above its floor: then the next one most
        #: likely does too, and its first two trial shifts are factorized at once
        #: (:meth:`NewtonSystem.factorize`'s ``ahead``; bench instance 0 at 50 Hz: 50 of its 52
        #: shifted steps follow a shifted one).
        self.shifted = False
        self.filter: list[tuple[float, float]] = []

    def timed(self, key: str, fn: Callable, *a):  # noqa: ANN202
        """``fn(*a)``, its time added to the phase ``key`` (also when it raises: a failed
        factorization is the inertia correction's time)."""
        t = time.perf_counter()
        try:
            return fn(*a)
        finally:
            self.tm[key] += time.perf_counter() - t

    def phi(self, f: float, y: Array, s: Array, mu: float) -> float:
        """The barrier objective (inf outside the bounds)."""
        R = self.R
        parts = R.bound_slacks(y, s)
        if any(p.size and p.min() <= 0 for p in parts):
            return math.inf
        return f - mu * sum(float(np.sum(np.log(p))) for p in parts)

    def start(self, y0: Array) -> _Iterate:
        R, ev, S = self.R, self.ev, self.S
        y = R.yb.push(np.clip(y0, R.yb.lo, R.yb.up), S.bound_push)
        g = self.timed("eval", ev.g, y)
        s = R.sb.push(g[R.ineq_rows], S.bound_push)
        return _Iterate(y, s, np.zeros(ev.ng), np.ones(R.yb.il.size), np.ones(R.yb.iu.size),
                        np.ones(R.sb.il.size), np.ones(R.sb.iu.size))

    def system(self, it: _Iterate, W: Array) -> NewtonSystem:
        R, ev = self.R, self.ev
        sig_y = R.yb.sigma(it.zl_y, it.zu_y, it.y, ev.ny)
        sig_s = R.sb.sigma(it.zl_s, it.zu_s, it.s, R.ineq_rows.size)
        return NewtonSystem(R, W, sig_y, sig_s, self.timed)

    def rhs(self, it: _Iterate, g: Array, grad_f: Array, mu: float) -> Rhs:
        R, ev = self.R, self.ev
        grad = grad_f + R.yb.barrier_gradient(mu, it.y, ev.ny)
        return Rhs(grad, g[R.ineq_rows] - it.s, R.sb.barrier_gradient(mu, it.s, R.ineq_rows.size), g, it.y)

    def bound_steps(self, it: _Iterate, dy: Array, ds: Array, mu: float, tau: float):  # noqa: ANN201
        R = self.R
        slacks, dslack = R.bound_slacks(it.y, it.s), R.bound_directions(dy, ds)
        a_step = min(fraction_to_boundary(a, da, tau) for a, da in zip(slacks, dslack))
        zs = (it.zl_y, it.zu_y, it.zl_s, it.zu_s)
        dz = tuple(multiplier_steps(mu, slacks, zs, dslack))
        z_step = min(fraction_to_boundary(z, d, tau) for z, d in zip(zs, dz))
        return a_step, dz, z_step

    def line_search(self, it: _Iterate, sysn: NewtonSystem, rhs: Rhs, dy: Array, ds: Array, a_step: float,
                    f: float, g: Array, mu: float, tau: float, theta_lims: tuple[float, float]):  # noqa: ANN201
        """Backtracking filter line search with second-order corrections: ``(alpha, y, s, f,
        f_type)`` or None if no step was accepted; an accepted step that is not f-type adds the
        current point to the filter."""
        S, R, ev = self.S, self.R, self.ev
        theta_min, theta_max = theta_lims
        theta = R.theta(g, it.s)
        phi = self.phi(f, it.y, it.s, mu)
        gphi = float(rhs.grad @ dy + rhs.dphi_s @ ds)
        alpha = a_step
        smallest = alpha_min(S, theta, gphi)
        first = True
        while alpha >= smallest:
            y_t, s_t = it.y + alpha * dy, it.s + alpha * ds
            g_t, f_t = ev.g(y_t), ev.f(y_t)
            th_t, ph_t = R.theta(g_t, s_t), self.phi(f_t, y_t, s_t, mu)
            ok, f_type = acceptable(S, theta, phi, gphi, alpha, th_t, ph_t, theta_min, theta_max, self.filter)
            if ok:
                if not f_type:
                    self.augment_filter(theta, phi)
                return alpha, y_t, s_t, f_t, f_type
            if first and th_t >= theta and S.max_soc > 0:
                soc = self._soc(it, sysn, rhs, alpha, g_t, s_t, th_t, theta, phi, gphi, mu, tau, theta_lims)
                if soc is not None:
                    return soc
            first = False
            alpha *= 0.5
        return None

    def _soc(self, it, sysn, rhs, alpha, g_t, s_t, th_t, theta, phi, gphi, mu, tau, theta_lims):  # noqa: ANN001, ANN202
        """IPOPT's second-order correction: the step re-solved with the rows' residuals
        ``alpha c(x) + c(x + alpha d)`` accumulated, kept while the violation drops."""
        S, R, ev = self.S, self.R, self.ev
        c_acc_g = alpha * (rhs.g - R.targets) + (g_t - R.targets)
        c_acc_rI = alpha * rhs.r_I + (g_t[R.ineq_rows] - s_t)
        th_old = theta
        for _ in range(S.max_soc):
            g_soc = c_acc_g + R.targets
            r = Rhs(rhs.grad, c_acc_rI, rhs.dphi_s, g_soc, it.y)
            dy, ds, _ = sysn.solve(r, it.lam)
            a_soc, _, _ = self.bound_steps(it, dy, ds, mu, tau)
            y_t, s_t2 = it.y + a_soc * dy, it.s + a_soc * ds
            g2, f2 = ev.g(y_t), ev.f(y_t)
            th2, ph2 = R.theta(g2, s_t2), self.phi(f2, y_t, s_t2, mu)
            ok, f_type = acceptable(S, theta, phi, gphi, alpha, th2, ph2, *theta_lims, self.filter)
            if ok:
                if not f_type:
                    self.augment_filter(theta, phi)
                return alpha, y_t, s_t2, f2, f_type
            if th2 > S.kappa_soc * th_old:
                return None
            th_old = th2
            c_acc_g = a_soc * c_acc_g + (g2 - R.targets)
            c_acc_rI = a_soc * c_acc_rI + (g2[R.ineq_rows] - s_t2)
        return None

    def augment_filter(self, theta: float, phi: float) -> None:
        """Add the point ``(theta, phi)`` to the filter with IPOPT's margins."""
        S = self.S
        self.filter.append(((1.0 - S.gamma_theta) * theta, phi - S.gamma_phi * theta))

    def least_squares_multipliers(self, it: _Iterate, grad_f: Array) -> Array:
        """Multipliers minimizing the dual infeasibility (one solve with a unit Hessian)."""
        R, ev = self.R, self.ev
        nz = ev.ix.nz
        W = np.broadcast_to(np.eye(nz), (ev.ix.N + 1, nz, nz)).copy()
        sysn = NewtonSystem(R, W, np.zeros(ev.ny), np.zeros(R.ineq_rows.size), self.timed)
        if sysn.factorize(0.0, self.S) is None:
            return np.zeros(ev.ng)
        zgrad = grad_f.copy()
        zgrad[R.yb.il] -= it.zl_y
        zgrad[R.yb.iu] += it.zu_y
        # rows at their targets: zero residuals
        r = Rhs(zgrad, np.zeros(R.ineq_rows.size), np.zeros(R.ineq_rows.size), R.targets, it.y)
        # fixed variables' residual must be zero too: y at its fixed values already
        _, _, lam = sysn.solve(r, np.zeros(ev.ng))
        lam[R.ineq_rows] = 0.0
        return lam


def _barrier_tolerance(S: IPSettings, at_mu: list[float], f: float) -> float:
    """The factor of ``mu`` below which the current barrier problem counts as solved:
    ``kappa_eps``, or ``flat_kappa_eps`` if larger once the objective ``f`` has moved by less
    than ``flat_rtol`` over the last ``flat_window`` iterates at this barrier (``at_mu``: the
    objective at each of them)."""
    if S.flat_kappa_eps and len(at_mu) > S.flat_window:
        if abs(f - at_mu[-1 - S.flat_window]) <= S.flat_rtol * max(1.0, abs(f)):
            return max(S.kappa_eps, S.flat_kappa_eps)
    return S.kappa_eps


def interior_point(ev: StageEvaluator, y0: Array, lby: Array, uby: Array, settings: IPSettings | None = None,
                   progress: Callable[[int, float, float], None] | None = None,
                   watch: Callable[[float, float, float], str | None] | None = None) -> IPResult:
    """Solve ``min f(y) s.t. lbg <= g(y) <= ubg, lby <= y <= uby`` (the evaluator's problem, scaled
    if :meth:`~roloma.solve.stage_eval.StageEvaluator.scale` was called; the result's objective
    and row multipliers are those of the unscaled problem).

    ``watch(objective, violation, max_row_multiplier)`` (unscaled, as IPOPT's iteration callback
    sees them; e.g. :meth:`roloma.solve.stall.StallWatch.update`) is called at every iterate that
    has not converged; once it returns a reason, the solve stops with :data:`STALLED`."""
    S = settings or IPSettings()
    sv = _Solver(ev, lby, uby, S)
    W_buf = np.zeros_like(ev.H)  # the Newton steps' Hessians, evaluated into it (no fresh pages per iteration)
    R = sv.R
    t_start = time.perf_counter()
    it = sv.start(np.asarray(y0, float))
    mu, mu_min = S.mu_init, S.tol / 10.0
    mu_max: float | None = None  # the adaptive barrier's bound (set at its first choice)
    g = ev.g(it.y)
    theta0 = R.theta(g, it.s)
    theta_lims = (1e-4 * max(1.0, theta0), S.theta_max_fact * max(1.0, theta0))
    log: list[dict[str, float]] = []
    status, success = "Maximum_Iterations_Exceeded", False
    f = ev.f(it.y)
    k = 0
    damp = ShortStepDamping(S)
    adaptive = AdaptiveBarrier() if S.mu_strategy == "adaptive" else None
    at_mu: list[float] = []  # the objective at every iterate since the barrier last changed
    for k in range(S.max_iter + 1):
        g = sv.timed("eval", ev.jacobian, it.y)
        grad_f = sv.timed("eval", ev.grad_f, it.y)
        if k == 0:
            it.lam = sv.least_squares_multipliers(it, grad_f)
            if np.max(np.abs(it.lam), initial=0.0) > 1e3:
                it.lam = np.zeros(ev.ng)
        err = optimality_errors(sv, it, g, grad_f, mu)
        # IPOPT's termination test: the scaled overall error, the unscaled violation, dual
        # infeasibility and complementarity
        viol = err["constr_viol_unscaled"]
        log.append({"iter": k, "objective": f / ev.obj_scale, "inf_pr": viol, "inf_du": err["dual_inf"], "mu": mu,
                    "delta": sv.delta_last, "t": time.perf_counter() - t_start})
        if progress is not None:
            progress(k, f / ev.obj_scale, viol)
        if (err["e0"] <= S.tol and viol <= S.constr_viol_tol and err["dual_inf_unscaled"] <= S.dual_inf_tol
                and err["compl_unscaled"] <= S.compl_inf_tol):
            status, success = "Solve_Succeeded", True
            break
        if watch is not None and watch(f / ev.obj_scale, viol, _max_row_multiplier(ev, it.lam)) is not None:
            status = STALLED
            break
        if k == S.max_iter:
            break
        if time.perf_counter() - t_start > S.max_wall_time_s:
            status = "Maximum_WallTime_Exceeded"
            break
        if adaptive is not None:
            mu_fixed = adaptive.update_mode(err["e0"], mean_complementarity(err), mu, mu_min)
            if mu_fixed != mu:
                mu, sv.filter = mu_fixed, []
                at_mu.clear()
        if adaptive is None or not adaptive.free:
            kappa = _barrier_tolerance(S, at_mu, f)
            while mu > mu_min and optimality_errors(sv, it, g, grad_f, mu, err)["e_mu"] <= kappa * mu:
                mu = max(mu_min, min(S.kappa_mu * mu, mu ** S.theta_mu))
                sv.filter = []
                at_mu.clear()
                kappa = S.kappa_eps
            at_mu.append(f)
        tau = max(S.tau_min, 1.0 - mu)
        # the last Newton system's additions outside the Hessian's pattern cleared, the Newton
        # system built in place on it
        sv.timed("eval", ev.hessian, it.y, 1.0, it.lam, W_buf, R.hessian_extra)
        sysn = sv.system(it, W_buf)
        floor = max(S.proximal * mu, damp.value)
        delta = sysn.factorize(sv.delta_last, S, floor, ahead=2 if sv.shifted else 1)
        if delta is None:
            status = "Hessian_Regularization_Failed"
            break
        sv.shifted = delta > floor
        if sv.shifted:
            sv.delta_last = delta
        if adaptive is not None and adaptive.free:
            if mu_max is None:  # from the first iterate's complementarity, as IPOPT's
                mu_max = max(S.mu_init, S.mu_max_fact * mean_complementarity(err))
            mu_new, rhs, (dy, ds, lam_plus) = quality_mu(sv, it, sysn, g, grad_f, err, mu_min, mu_max, S.tau_min)
            if mu_new != mu:
                mu, sv.filter = mu_new, []
                at_mu.clear()
            tau = max(S.tau_min, 1.0 - mu)
        else:
            rhs = sv.rhs(it, g, grad_f, mu)
            dy, ds, lam_plus = sysn.solve(rhs, it.lam)
        a_step, dzs, z_step = sv.bound_steps(it, dy, ds, mu, tau)
        t_ls = time.perf_counter()
        found = sv.line_search(it, sysn, rhs, dy, ds, a_step, f, g, mu, tau, theta_lims)
        sv.tm["line_search"] += time.perf_counter() - t_ls
        if found is None:
            t_r = time.perf_counter()
            back = restoration(sv, it, f, mu, tau, t_start + S.max_wall_time_s)
            sv.tm["restoration"] += time.perf_counter() - t_r
            if back is None:
                over = time.perf_counter() - t_start > S.max_wall_time_s
                status = "Maximum_WallTime_Exceeded" if over else "Restoration_Failed"
                break
            it.y, it.s, f = back
            g = ev.g(it.y)
            it.lam = np.zeros(ev.ng)
            reset_bound_multipliers(sv, it, mu)
            log[-1].update({"alpha": -1.0, "delta": delta, "step_inf": float(np.max(np.abs(dy))), "alpha_max": a_step})
            continue
        alpha, y_t, s_t, f_t, _ = found
        damp.update(alpha)
        it.y, it.s, f = y_t, s_t, f_t
        it.lam = it.lam + alpha * (lam_plus - it.lam)
        it.zl_y, it.zu_y, it.zl_s, it.zu_s = (z + z_step * d for z, d in zip((it.zl_y, it.zu_y, it.zl_s, it.zu_s), dzs))
        _clip_bound_multipliers(sv, it, mu)
        log[-1].update({"alpha": alpha, "delta": delta, "step_inf": float(np.max(np.abs(dy))), "alpha_max": a_step})
    sv.tm["total"] = time.perf_counter() - t_start
    return IPResult(success, status, k, it.y, ev.unscaled_multipliers(it.lam), f / ev.obj_scale, sv.tm, log,
                    batched=sv.R.fast_path, declined=sv.R.declined_record())


def _max_row_multiplier(ev: StageEvaluator, lam: Array) -> float:
    return float(np.max(np.abs(ev.unscaled_multipliers(lam)), initial=0.0))


def _clip_bound_multipliers(sv: _Solver, it: _Iterate, mu: float) -> None:
    R, kap = sv.R, sv.S.kappa_sigma
    a_l, a_u = R.yb.slacks(it.y)
    c_l, c_u = R.sb.slacks(it.s)
    it.zl_y, it.zu_y = clip_multipliers(it.zl_y, a_l, mu, kap), clip_multipliers(it.zu_y, a_u, mu, kap)
    it.zl_s, it.zu_s = clip_multipliers(it.zl_s, c_l, mu, kap), clip_multipliers(it.zu_s, c_u, mu, kap)

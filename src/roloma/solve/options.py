"""Solver settings: :class:`SolverOptions`."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from ..errors import RolomaError

#: The Riccati interior point for a warm-started Problem 3, IPOPT otherwise
#: (:func:`roloma.solve.choice.resolve`).
AUTO = "auto"
#: The NLP solvers :func:`roloma.solve.solve` dispatches to (``auto``: one of the others).
SOLVERS = (AUTO, "ipopt", "fatrop", "riccati")


@dataclass(frozen=True)
class SolverOptions:
    """IPOPT settings. ``hessian``: ``exact`` or ``limited-memory`` (L-BFGS, the paper's)."""

    #: The NLP solver: ``"auto"`` (the default, :func:`roloma.solve.choice.resolve`: the
    #: Riccati interior point for a warm-started Problem 3, IPOPT otherwise; the fastest on the
    #: convergence matrix and the bench, see docs/solver.md), ``"ipopt"`` (one sparse KKT
    #: system, MUMPS: the reference), ``"fatrop"`` (stage-wise
    #: Riccati on :mod:`roloma.nlp.stagewise`'s form; exact Hessians only, uses ``tol``,
    #: ``constr_viol_tol``, ``max_iter``, ``print_level``, the compile fields and
    #: ``extra_fatrop``; measured slower than IPOPT here, see docs/perf-notes.md) or
    #: ``"riccati"`` (roloma's own interior point on the stage-wise form,
    #: :mod:`roloma.solve.interior`; uses ``tol``, ``constr_viol_tol``, ``max_iter``,
    #: ``max_wall_time_s``, ``mu_init``, ``progress``, ``nlp_scaling_method``, the compile
    #: fields; see docs/solver.md).
    solver: str = AUTO
    tol: float = 1e-6
    constr_viol_tol: float = 1e-8
    max_iter: int = 500
    hessian: str = "exact"
    linear_solver: str = "mumps"
    #: MUMPS ordering: 0 = AMD. Measured on the wheel task at 50 Hz: 5.7 s of IPOPT CPU time
    #: against 8.1 s with MUMPS's automatic choice (same 21 iterations).
    mumps_pivot_order: int = 0
    #: MUMPS's extra working space [% of its estimate]; IPOPT enlarges it and refactorizes if
    #: MUMPS runs short.
    mumps_mem_percent: int = 1000
    #: The NLP scaling of IPOPT and of the Riccati solver: ``gradient-based`` (IPOPT's default:
    #: the objective and every row with a derivative above 100 at the start scaled down to 100)
    #: or ``none``. For IPOPT, ``none`` with
    #: ``mumps_mem_percent = 100`` was faster on the one wheel instance it was tuned on (Problem 1
    #: at 50 Hz 16 iterations and 3.3 s CPU against 21 and 4.4 s; docs/perf-notes.md) but not on
    #: others: on the bench's randomized 50 Hz instances Problem 1 took 35-55 iterations against
    #: 32-33, and Problem 3 of one instance ran out of time (42 iterations in 659 s under load);
    #: ``none`` alone took hind_foot_lift's Problem 3 at 50 Hz 412 iterations against 183. So
    #: IPOPT's defaults stay.
    nlp_scaling_method: str = "gradient-based"
    #: ``adaptive`` or ``monotone`` (with ``mu_init``). Monotone with mu_init 1e-2 took Problem 3
    #: at 25 Hz from 93 to 51 iterations (-30 % CPU) but was slower at 50 Hz (61 iterations,
    #: 56-65 s against 71 and 50-64 s) and Problem 1 (25 Hz: 31 iterations against 21).
    mu_strategy: str = "adaptive"
    mu_init: float | None = None
    #: Problem 3 (warm-started): cap IPOPT's adaptive mu at the objective's scale
    #: (:data:`roloma.solve.ipopt.WARM_START_IPOPT`). Converges every cell of the 10 and 25 Hz
    #: convergence matrix with the acceleration cost (and the B1 + Z1 wheel) in ~3x fewer
    #: iterations, but moves the demo's plan to another optimum (measured 2026-12-16 d: 56
    #: iterations against 71, objective -124.419 against -124.953, mean SUF 64.19 against
    #: 64.44 N; an earlier cap plan's MuJoCo playback lifted a foot 11 mm), so off by default;
    #: the fallback tries it after IPOPT's defaults (docs/perf-notes.md, session 2026-12-16 b).
    warm_start_barrier: bool = False
    #: Problem 3 (warm-started), IPOPT: start from multipliers too, not only from the primal
    #: point: the SUF cone rows' from the per-knot SOCPs' duals (``Problem.lam_g0``, set by the
    #: planning pipeline when this is on), the others by least squares on the Lagrangian's
    #: gradient (:mod:`roloma.solve.multipliers`), with IPOPT's warm-start options
    #: (:data:`roloma.solve.ipopt.WARM_START_DUALS_IPOPT`). Off by default: the demo took 49
    #: iterations against 71 (objective -124.992 against -124.953) and the 10 Hz wheel with
    #: smoothness 0.01 converged (75; the defaults fail), but pick_up at 10 Hz and the wheel at
    #: 50 Hz without the acceleration cost failed (docs/perf-notes.md, session 2026-12-16 e).
    warm_start_duals: bool = False
    #: A warm-started problem (Problem 3) whose solve stops without converging is solved again
    #: (after a Riccati first attempt: first by the Riccati solver with a bound on its filter's
    #: violation, ``riccati+bound``) with IPOPT with the warm-start barrier cap, then with the
    #: Riccati interior point, then with IPOPT's defaults (each unless it ran first), within the
    #: wall-time limit left; the first attempt gets half of ``max_iter`` and ``max_wall_time_s``
    #: (:mod:`roloma.solve.fallback`).
    fallback: bool = True
    #: The Riccati interior point's filter: no trial point is accepted whose violation is above
    #: this multiple of ``max(1, theta_0)`` (``theta_0``: the start's violation). None: IPOPT's
    #: 1e4 (:attr:`~roloma.solve.interior.IPSettings.theta_max_fact`). The fallback's second
    #: Riccati attempt uses :data:`~roloma.solve.fallback.BOUNDED_THETA_MAX_FACT` [-].
    theta_max_fact: float | None = None
    #: IPOPT and the Riccati interior point: stop the solve as soon as
    #: :class:`~roloma.solve.stall.StallWatch` sees it stall (a failure with
    #: :data:`~roloma.solve.stall.STALLED` as its solver status). The fallback
    #: sets it for the first attempt, which another configuration follows.
    stop_on_stall: bool = False
    print_level: int = 0
    #: Wall-time limit of one solve [s]; the solve then ends with :attr:`SolveStatus.TIME_LIMIT`.
    max_wall_time_s: float = 600.0
    progress: bool = False
    compiled: bool = True
    #: Flags of the compiled derivatives: ``-O1``, not :mod:`roloma.codegen`'s ``-O2``: with
    #: ``-march=native`` the dynamics' Hessian took 7 s to compile at ``-O1`` and 105 s at
    #: ``-O2``, for 4.43 against 3.17 ms per evaluation on the 200 knots at 50 Hz
    #: (docs/perf-notes.md, session 2026-12-17 i): a first run's compile matters more.
    compile_flags: tuple[str, ...] = ("-O1",)
    extra: tuple[tuple[str, Any], ...] = ()
    #: Options passed to fatrop as they are (``mu_init``, ``bound_push``, ...).
    extra_fatrop: tuple[tuple[str, Any], ...] = ()
    #: fatrop only: substitute ``tau = ID_joints(q, v, a, lambda)`` (54 -> 36 controls per
    #: stage). None: where the torques enter only the dynamics and the costs (Problem 1).
    eliminate_torques: bool | None = None
    #: The Riccati interior point: threads for its per-stage work (the row splits, the reduced
    #: stages, the right-hand sides and recovered steps, the compiled blocks' derivatives); the
    #: iterates are the same bit for bit for any count. None: up to
    #: :data:`~roloma.solve.stage_threads.DEFAULT_MAX_THREADS`, by the cores available; pass 1
    #: where the cores are busy (batch workers do).
    threads: int | None = None

    def __post_init__(self) -> None:
        if self.max_iter < 0:
            raise RolomaError(f"max_iter must be >= 0, got {self.max_iter}")
        if not self.max_wall_time_s > 0:
            raise RolomaError(f"max_wall_time_s must be positive, got {self.max_wall_time_s}")
        if self.hessian not in ("exact", "limited-memory"):
            raise RolomaError(f"hessian must be 'exact' or 'limited-memory', got {self.hessian!r}")
        if not (self.tol > 0 and self.constr_viol_tol > 0):
            raise RolomaError(f"tolerances must be positive, got tol={self.tol}, constr_viol_tol={self.constr_viol_tol}")
        if self.threads is not None and not (isinstance(self.threads, int) and self.threads >= 1):
            raise RolomaError(f"threads must be a whole number >= 1 (or None), got {self.threads!r}")
        if self.theta_max_fact is not None and not self.theta_max_fact > 0:
            raise RolomaError(f"theta_max_fact must be positive (or None), got {self.theta_max_fact!r}")
        if self.solver not in SOLVERS:
            raise RolomaError(f"unknown solver {self.solver!r}; known solvers: {', '.join(SOLVERS)}")
        for name in ("extra", "extra_fatrop"):  # accept a dict, keep the dataclass hashable and frozen
            value = getattr(self, name)
            if isinstance(value, dict):
                object.__setattr__(self, name, tuple(sorted(value.items())))

    def ipopt(self) -> dict[str, Any]:
        """IPOPT's options (CasADi's ``ipopt`` dictionary)."""
        opts = {
            "tol": self.tol,
            "constr_viol_tol": self.constr_viol_tol,
            "acceptable_constr_viol_tol": self.constr_viol_tol,
            "max_iter": self.max_iter,
            "hessian_approximation": self.hessian,
            "linear_solver": self.linear_solver,
            **({"mumps_pivot_order": self.mumps_pivot_order, "mumps_mem_percent": self.mumps_mem_percent}
               if self.linear_solver == "mumps" else {}),
            "nlp_scaling_method": self.nlp_scaling_method,
            "mu_strategy": self.mu_strategy,
            **({"mu_init": self.mu_init} if self.mu_init is not None else {}),
            "print_level": self.print_level,
            "max_wall_time": self.max_wall_time_s,
            "sb": "yes",
        }
        opts.update(dict(self.extra))
        return opts

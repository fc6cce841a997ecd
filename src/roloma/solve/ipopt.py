"""IPOPT on the assembled problem (:func:`solve_ipopt`), with progress lines."""

from __future__ import annotations

import sys
import time
from typing import Any

import casadi as ca
import numpy as np
from numpy.typing import NDArray

from ..nlp.problem import Problem
from .compile_progress import CompileProgress
from .multipliers import problem_multipliers
from .options import SolverOptions
from .result import Solution, SolveStatus, status_from_ipopt, stop_reason
from .stall import STALLED, StallWatch

#: Without a terminal, the progress is a plain line every this many iterations ...
PLAIN_PROGRESS_ITERATIONS = 25
#: ... or after this many seconds since the last line, whichever comes first [s].
PLAIN_PROGRESS_S = 10.0

#: IPOPT's barrier settings for a problem that starts at a certified point of a related one
#: (Problem 3, at its Problem 1 plan and that plan's per-knot SUF), with the adaptive mu.
#: ``mu_max``: IPOPT's adaptive oracle sets mu from the average complementarity, which at the
#: warm start is O(1-10) (unit bound multipliers against slacks in N and N m: rho ~ 60 N from
#: 0, torques tens of N m from their limits), and lets it rise to 1000 times that; Problem 3's
#: objective pulls with only ``1 / rho_scale`` = 0.02 per knot, so at mu >= ~1e-2 the barrier
#: dominates and the iterates run to the analytic centre of the cones (gain steps of
#: 500-1,700 N in the first iterations), far from the warm start, into restoration and
#: multipliers of 1e10 (the 10 Hz wheel and hind_foot_lift with smoothness 0.01 ran out of
#: iterations that way, and which cells did was chaotic in the input). Capped at 1e-2, half
#: the objective's pull, mu stays on the objective's scale (docs/perf-notes.md, session
#: 2026-12-16 b). ``mu_init``: IPOPT documents it for the monotone mode only (with the
#: adaptive mu, 0.1, 1e-3 and 1e-4 gave identical iterates); kept at the objective's scale
#: with the cap, the pair that was measured on the convergence matrix and the demo.
WARM_START_IPOPT: dict[str, float] = {"mu_max": 1e-2, "mu_init": 1e-4}

#: IPOPT's options for a start with multipliers (``SolverOptions.warm_start_duals``): start
#: from the given ``lam_g0``/``lam_x0`` (:mod:`roloma.solve.multipliers`) instead of unit bound
#: multipliers and least-squares row multipliers. IPOPT's warm-start pushes are kept (1e-3):
#: measured on the 10 Hz wheel with smoothness 0.01 (docs/perf-notes.md, session 2026-12-16 e),
#: ``warm_start_mult_bound_push`` 1e-5 took 59 iterations to a lower optimum against 55,
#: ``warm_start_bound_push`` = ``warm_start_slack_bound_push`` 1e-6 did not converge in 150,
#: ``warm_start_bound_push`` = ``_frac`` 1e-2 gave the same iterates, and the barrier cap on
#: top 64 iterations.
WARM_START_DUALS_IPOPT: dict[str, Any] = {"warm_start_init_point": "yes"}
#: The barrier parameter whose central path the inactive bounds' and rows' start multipliers
#: lie on (``mu / slack``; 0: they start at 0 and IPOPT pushes them to
#: ``warm_start_mult_bound_push``). 1e-3 did not converge in 150 iterations on the 10 Hz wheel
#: with smoothness 0.01 (55 with 0).
WARM_START_DUALS_MU = 0.0


def warm_started(problem: Problem) -> bool:
    """True for a problem built at a certified point of a related one: Problem 3 (a SUF
    frame), built at a Problem 1 plan and its per-knot SUF."""
    return problem.suf_frame is not None


def with_duals(problem: Problem, options: SolverOptions) -> bool:
    """True if IPOPT starts from multipliers: ``options.warm_start_duals`` and ``problem`` has
    multiplier guesses (``lam_g0``, Problem 3's cone rows)."""
    return options.warm_start_duals and problem.lam_g0 is not None


def ipopt_options(problem: Problem, options: SolverOptions) -> dict[str, Any]:
    """IPOPT's option dictionary for ``problem``: :meth:`SolverOptions.ipopt`, plus
    :data:`WARM_START_IPOPT` for a :func:`warm_started` problem under the adaptive mu when
    ``options.warm_start_barrier``, and :data:`WARM_START_DUALS_IPOPT` when IPOPT starts from
    multipliers (:func:`with_duals`); an option the caller set, ``mu_init`` or an ``extra``
    entry, wins."""
    opts = options.ipopt()
    user = dict(options.extra)
    if with_duals(problem, options):
        opts.update({key: value for key, value in WARM_START_DUALS_IPOPT.items() if key not in user})
    if options.warm_start_barrier and warm_started(problem) and options.mu_strategy == "adaptive":
        for key, value in WARM_START_IPOPT.items():
            if key in user or (key == "mu_init" and options.mu_init is not None):
                continue
            opts[key] = value
    return opts


class _Progress(ca.Callback):
    """IPOPT iteration callback: iteration / limit, objective and primal infeasibility (the
    largest violation of the constraint bounds at the iterate, unscaled), on a tqdm bar on a
    terminal, else as a plain line on stderr every :data:`PLAIN_PROGRESS_ITERATIONS`
    iterations or :data:`PLAIN_PROGRESS_S` seconds (``show``); with a ``watch``, it stops IPOPT
    (User_Requested_Stop) once the :class:`~roloma.solve.stall.StallWatch` says the solve
    stalled. It only reads the iterate."""

    def __init__(self, nx: int, lbg: NDArray[np.float64], ubg: NDArray[np.float64], max_iter: int,
                 label: str, bar: Any = None, show: bool = True, watch: StallWatch | None = None) -> None:
        ca.Callback.__init__(self)
        self.nx, self.ng = nx, int(lbg.shape[0])
        self.lbg, self.ubg = np.asarray(lbg, dtype=float), np.asarray(ubg, dtype=float)
        self.max_iter, self.label, self.bar, self.show, self.watch = max_iter, label, bar, show, watch
        self.iteration = -1  # IPOPT calls back at iteration 0 (the start point) too
        self.last_line_s = time.perf_counter()
        self.construct("roloma_progress", {})

    def get_n_in(self) -> int:
        return ca.nlpsol_n_out()

    def get_n_out(self) -> int:
        return 1

    def get_name_in(self, i: int) -> str:
        return ca.nlpsol_out(i)

    def get_name_out(self, i: int) -> str:
        return "ret"

    def get_sparsity_in(self, i: int) -> ca.Sparsity:
        n = ca.nlpsol_out(i)
        if n in ("f",):
            return ca.Sparsity.scalar()
        if n in ("x", "lam_x"):
            return ca.Sparsity.dense(self.nx)
        if n in ("g", "lam_g"):
            return ca.Sparsity.dense(self.ng)
        return ca.Sparsity(0, 0)

    def eval(self, arg: list) -> list:
        names = ca.nlpsol_out()
        objective = float(arg[names.index("f")])
        g = np.asarray(arg[names.index("g")], dtype=float).ravel()
        infeasibility = float(np.max(np.maximum(self.lbg - g, g - self.ubg), initial=0.0))
        self.iteration += 1
        if self.watch is not None:
            lam_g = np.abs(np.asarray(arg[names.index("lam_g")], dtype=float))
            if self.watch.update(objective, infeasibility, float(lam_g.max(initial=0.0))) is not None:
                return [1]
        if not self.show:
            return [0]
        figures = f"objective {objective:.6g}, infeasibility {infeasibility:.1e}"
        if self.bar is not None:
            self.bar.update(self.iteration - self.bar.n)
            self.bar.set_postfix_str(figures)
        elif self.iteration > 0:
            now = time.perf_counter()
            if self.iteration % PLAIN_PROGRESS_ITERATIONS == 0 or now - self.last_line_s >= PLAIN_PROGRESS_S:
                self.last_line_s = now
                print(f"{self.label}: iteration {self.iteration}/{self.max_iter}, {figures}",
                      file=sys.stderr, flush=True)
        return [0]


def solve_ipopt(problem: Problem, options: SolverOptions, compile_fn=None) -> Solution:  # noqa: ANN001
    """Solve ``problem`` with IPOPT; never raises on solver failure (``success=False``).

    With ``options.hessian == "exact"`` IPOPT gets the assembled per-knot symbolic Hessian;
    with ``"limited-memory"`` (the paper's configuration) it builds an L-BFGS approximation.
    """
    t0 = time.perf_counter()
    compiles = CompileProgress(problem.name) if options.progress else None
    if compile_fn is None and options.compiled:
        from ..codegen import Compiler

        compile_fn = Compiler(flags=options.compile_flags, on_compile=compiles)

    asm = problem.assembled(compile_fn)
    if compiles is not None:
        compiles.done()
    nlp = {"x": problem.x, "f": asm.f, "g": asm.g}
    opts: dict[str, Any] = {
        "ipopt": ipopt_options(problem, options),
        "print_time": False,
        "grad_f": asm.grad_f,
        "jac_g": asm.jac_g,
    }
    if options.hessian == "exact":
        opts["hess_lag"] = asm.hess_lag
    bar = None
    lbg, ubg = problem.lbg(), problem.ubg()
    watch = StallWatch() if options.stop_on_stall else None
    if options.progress or watch is not None:
        label = f"{problem.name}: IPOPT"
        if options.progress and sys.stderr.isatty():
            from tqdm import tqdm

            bar = tqdm(desc=label, total=options.max_iter, unit="it", leave=False, mininterval=0.5)
        opts["iteration_callback"] = _Progress(problem.layout.size, np.asarray(lbg).ravel(), np.asarray(ubg).ravel(),
                                               options.max_iter, label, bar, show=options.progress, watch=watch)
    solver = ca.nlpsol(problem.name, "ipopt", nlp, opts)
    start: dict[str, Any] = {}
    if with_duals(problem, options):
        mult = problem_multipliers(problem, asm.grad_f, asm.jac_g, WARM_START_DUALS_MU)
        start = {"lam_g0": mult.lam_g, "lam_x0": mult.lam_x}
    setup_s = time.perf_counter() - t0
    t0 = time.perf_counter()
    res = solver(x0=problem.x0, lbx=problem.lbx, ubx=problem.ubx, lbg=lbg, ubg=ubg, **start)
    solve_s = time.perf_counter() - t0
    if bar is not None:
        bar.close()
    stats = solver.stats()
    x = np.array(res["x"]).ravel()
    raw = str(stats.get("return_status", "unknown"))
    status = status_from_ipopt(bool(stats.get("success", False)), raw)
    stalled = watch is not None and watch.reason is not None and status is not SolveStatus.SOLVED
    return Solution(
        status=SolveStatus.FAILED if stalled else status,
        solver_status=STALLED if stalled else raw,
        reason=(f"IPOPT: {watch.reason}" if stalled
                else stop_reason("IPOPT", status, raw, options.max_iter, options.max_wall_time_s)),
        iterations=int(stats.get("iter_count", -1)),
        solve_time_s=solve_s,
        build_time_s=problem.build_time_s + setup_s,
        x=x,
        objective=float(res["f"]),
        violations=problem.violations(x),
        lam_g=np.array(res["lam_g"]).ravel(),
        lam_x=np.array(res["lam_x"]).ravel(),
        sizes=problem.sizes(),
        stats={"solver": "ipopt", **{k: v for k, v in stats.items() if isinstance(v, (int, float, str, bool))}},
    )

"""Solving a :class:`~roloma.nlp.problem.Problem`: solver settings, the solution, :func:`solve`.

:func:`solve` hands the problem's assembled functions (per-knot symbolic derivatives, compiled
to C by default) to IPOPT and returns a :class:`Solution`: a :class:`SolveStatus`, the solver's
own word (``solver_status``), iterations, timings, the primal point and the multipliers, and the
largest violation of every named constraint group. It never raises on a solver failure.

A solve that did not run (an unreachable hand target found before the solver starts, a failed
warm start) is a :class:`Solution` too, made by :func:`not_run`.
"""

from __future__ import annotations

import enum
import sys
import time
from dataclasses import dataclass, field
from typing import Any

import casadi as ca
import numpy as np
from numpy.typing import NDArray

from .nlp.problem import Problem, ProblemSizes


class SolveStatus(enum.Enum):
    """What came of a solve."""

    #: The solver reports convergence (IPOPT: ``Solve_Succeeded`` or
    #: ``Solved_To_Acceptable_Level``).
    SOLVED = "solved"
    #: The iteration limit was reached.
    MAX_ITERATIONS = "max_iterations"
    #: The wall-time or CPU-time limit was reached.
    TIME_LIMIT = "time_limit"
    #: The solver reports (local) infeasibility.
    INFEASIBLE = "infeasible"
    #: The solver stopped for another reason (restoration failure, numerical trouble, ...).
    FAILED = "failed"
    #: The solver was not run (``reason`` says why).
    NOT_RUN = "not_run"


#: IPOPT return statuses that are not a plain failure.
_IPOPT_STATUS = {
    "Maximum_Iterations_Exceeded": SolveStatus.MAX_ITERATIONS,
    "Maximum_WallTime_Exceeded": SolveStatus.TIME_LIMIT,
    "Maximum_CpuTime_Exceeded": SolveStatus.TIME_LIMIT,
    "Infeasible_Problem_Detected": SolveStatus.INFEASIBLE,
}


def status_from_ipopt(success: bool, return_status: str) -> SolveStatus:
    """The :class:`SolveStatus` of an IPOPT run (``success``: CasADi's ``stats()['success']``)."""
    if success:
        return SolveStatus.SOLVED
    return _IPOPT_STATUS.get(return_status, SolveStatus.FAILED)


@dataclass(frozen=True)
class SolverOptions:
    """IPOPT settings. ``hessian``: ``exact`` or ``limited-memory`` (L-BFGS, the paper's)."""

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
    #: IPOPT's NLP scaling: ``gradient-based`` (IPOPT's default) or ``none``. ``none`` with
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
    print_level: int = 0
    #: Wall-time limit of one solve [s]; the solve then ends with :attr:`SolveStatus.TIME_LIMIT`.
    max_wall_time_s: float = 600.0
    progress: bool = False
    compiled: bool = True
    compile_flags: tuple[str, ...] = ("-O1",)
    extra: tuple[tuple[str, Any], ...] = ()

    def __post_init__(self) -> None:
        from .errors import RolomaError

        if self.max_iter < 0:
            raise RolomaError(f"max_iter must be >= 0, got {self.max_iter}")
        if not self.max_wall_time_s > 0:
            raise RolomaError(f"max_wall_time_s must be positive, got {self.max_wall_time_s}")
        if self.hessian not in ("exact", "limited-memory"):
            raise RolomaError(f"hessian must be 'exact' or 'limited-memory', got {self.hessian!r}")
        if not (self.tol > 0 and self.constr_viol_tol > 0):
            raise RolomaError(f"tolerances must be positive, got tol={self.tol}, constr_viol_tol={self.constr_viol_tol}")
        if isinstance(self.extra, dict):  # accept a dict, keep the dataclass hashable and frozen
            object.__setattr__(self, "extra", tuple(sorted(self.extra.items())))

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


@dataclass
class Solution:
    """Outcome of a solve. ``success`` is the solver's word; certificates come on top.

    Attributes:
        status: What came of the solve.
        solver_status: The solver's own return status (IPOPT's ``return_status``), or for a
            solve that was not run, a short name of why (``Unreachable_Hand_Target``).
        reason: Why the solve did not succeed, in words ('' on success).
        x: The primal point (the start point if the solver did not run).
        lam_g, lam_x: Multipliers of the constraint rows and of the variable bounds (empty if
            the solver did not run).
        violations: Largest violation of every named constraint group at ``x``.
    """

    status: SolveStatus
    solver_status: str
    iterations: int
    solve_time_s: float
    build_time_s: float
    x: NDArray[np.float64]
    objective: float
    violations: dict[str, float]
    reason: str = ""
    lam_g: NDArray[np.float64] = field(default_factory=lambda: np.zeros(0))
    lam_x: NDArray[np.float64] = field(default_factory=lambda: np.zeros(0))
    sizes: ProblemSizes | None = None
    stats: dict[str, Any] = field(default_factory=dict)

    @property
    def success(self) -> bool:
        return self.status is SolveStatus.SOLVED

    def worst_violations(self, n: int = 5) -> list[tuple[str, float]]:
        """The ``n`` most violated constraint groups, by name."""
        return sorted(self.violations.items(), key=lambda kv: -kv[1])[:n]

    def failure_reason(self) -> str:
        """Why the solve failed, in one line: the status, the solver's word and, for a solve
        that ran, the worst-violated constraint groups by name."""
        if self.status is SolveStatus.NOT_RUN:  # the start point's violations would be noise
            return f"{self.solver_status} (solver not run): {self.reason}"
        worst = ", ".join(f"{name} ({val:.2e})" for name, val in self.worst_violations(3) if val > 0)
        head = f"{self.status.value} ({self.reason or self.solver_status})"
        return head + (f"; worst-violated groups: {worst}" if worst else "")


def not_run(problem: Problem, solver_status: str, reason: str) -> Solution:
    """A :class:`Solution` for a solve that was not run: the start point, its violations."""
    return Solution(
        status=SolveStatus.NOT_RUN, solver_status=solver_status, reason=reason, iterations=0,
        solve_time_s=0.0, build_time_s=problem.build_time_s, x=problem.x0.copy(), objective=float("nan"),
        violations=problem.violations(problem.x0), sizes=problem.sizes(),
    )


#: Without a terminal, the progress is a plain line every this many iterations ...
PLAIN_PROGRESS_ITERATIONS = 25
#: ... or after this many seconds since the last line, whichever comes first [s].
PLAIN_PROGRESS_S = 10.0


class _Progress(ca.Callback):
    """IPOPT iteration callback: iteration / limit, objective and primal infeasibility (the
    largest violation of the constraint bounds at the iterate, unscaled), on a tqdm bar on a
    terminal, else as a plain line on stderr every :data:`PLAIN_PROGRESS_ITERATIONS`
    iterations or :data:`PLAIN_PROGRESS_S` seconds. It only reads the iterate."""

    def __init__(self, nx: int, lbg: NDArray[np.float64], ubg: NDArray[np.float64], max_iter: int,
                 label: str, bar: Any = None) -> None:
        ca.Callback.__init__(self)
        self.nx, self.ng = nx, int(lbg.shape[0])
        self.lbg, self.ubg = np.asarray(lbg, dtype=float), np.asarray(ubg, dtype=float)
        self.max_iter, self.label, self.bar = max_iter, label, bar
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


def _reason(status: SolveStatus, raw: str, options: SolverOptions) -> str:
    """Why IPOPT stopped ("" if it converged); a limit that was hit is named with its value
    and the CLI option that sets it."""
    if status is SolveStatus.SOLVED:
        return ""
    if status is SolveStatus.MAX_ITERATIONS:
        return f"IPOPT: {raw}; the limit is {options.max_iter} iterations (--max-iter)"
    if status is SolveStatus.TIME_LIMIT:
        return f"IPOPT: {raw}; the limit is {options.max_wall_time_s:g} s of wall time (--max-time)"
    return f"IPOPT: {raw}"


class _CompileProgress:
    """Progress lines (stderr) of the one-time compile of a problem's functions to C: a line
    when the first cache miss starts, one per function, the total at the end."""

    def __init__(self, label: str) -> None:
        self.label, self.count, self.start_s = label, 0, 0.0

    def __call__(self, name: str, folder: Any) -> None:
        if self.count == 0:
            self.start_s = time.perf_counter()
            print(f"{self.label}: compiling its derivative functions to C, once per machine; cached in {folder}",
                  file=sys.stderr, flush=True)
        self.count += 1
        print(f"  compiling {name} ({self.count}, {time.perf_counter() - self.start_s:.0f} s so far)",
              file=sys.stderr, flush=True)

    def done(self) -> None:
        if self.count:
            print(f"{self.label}: compiled {self.count} functions in {time.perf_counter() - self.start_s:.1f} s; "
                  "later runs load them", file=sys.stderr, flush=True)


def solve(problem: Problem, options: SolverOptions | None = None, compile_fn=None) -> Solution:  # noqa: ANN001
    """Solve ``problem`` with IPOPT; never raises on solver failure (``success=False``).

    With ``options.hessian == "exact"`` IPOPT gets the assembled per-knot symbolic Hessian;
    with ``"limited-memory"`` (the paper's configuration) it builds an L-BFGS approximation.
    """
    options = options or SolverOptions()
    t0 = time.perf_counter()
    compiles = _CompileProgress(problem.name) if options.progress else None
    if compile_fn is None and options.compiled:
        from .codegen import compile_function

        def compile_fn(fun: ca.Function) -> ca.Function:
            return compile_function(fun, flags=options.compile_flags, on_compile=compiles)

    asm = problem.assembled(compile_fn)
    if compiles is not None:
        compiles.done()
    nlp = {"x": problem.x, "f": asm.f, "g": asm.g}
    opts: dict[str, Any] = {
        "ipopt": options.ipopt(),
        "print_time": False,
        "grad_f": asm.grad_f,
        "jac_g": asm.jac_g,
    }
    if options.hessian == "exact":
        opts["hess_lag"] = asm.hess_lag
    bar = None
    lbg, ubg = problem.lbg(), problem.ubg()
    if options.progress:
        label = f"{problem.name}: IPOPT"
        if sys.stderr.isatty():
            from tqdm import tqdm

            bar = tqdm(desc=label, total=options.max_iter, unit="it", leave=False, mininterval=0.5)
        opts["iteration_callback"] = _Progress(problem.layout.size, np.asarray(lbg).ravel(), np.asarray(ubg).ravel(),
                                               options.max_iter, label, bar)
    solver = ca.nlpsol(problem.name, "ipopt", nlp, opts)
    setup_s = time.perf_counter() - t0
    t0 = time.perf_counter()
    res = solver(x0=problem.x0, lbx=problem.lbx, ubx=problem.ubx, lbg=lbg, ubg=ubg)
    solve_s = time.perf_counter() - t0
    if bar is not None:
        bar.close()
    stats = solver.stats()
    x = np.array(res["x"]).ravel()
    raw = str(stats.get("return_status", "unknown"))
    status = status_from_ipopt(bool(stats.get("success", False)), raw)
    return Solution(
        status=status,
        solver_status=raw,
        reason=_reason(status, raw, options),
        iterations=int(stats.get("iter_count", -1)),
        solve_time_s=solve_s,
        build_time_s=problem.build_time_s + setup_s,
        x=x,
        objective=float(res["f"]),
        violations=problem.violations(x),
        lam_g=np.array(res["lam_g"]).ravel(),
        lam_x=np.array(res["lam_x"]).ravel(),
        sizes=problem.sizes(),
        stats={k: v for k, v in stats.items() if isinstance(v, (int, float, str, bool))},
    )

"""The inspectable NLP: decision vector, named constraint groups, objective, bounds; and its
solution with IPOPT.

``Problem`` is built by a builder (:func:`roloma.nlp.problem1.build_problem1`, ...) and can be
inspected before solving: :meth:`Problem.sizes` (in the form of the paper's Table II),
:attr:`Problem.groups` (names, sizes, bounds). :func:`solve` returns a :class:`Solution` that
carries status, timings, iterations and the worst-violated groups by name.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any

import casadi as ca
import numpy as np
from numpy.typing import NDArray

from .assembly import Assembled, Block, CostBlock, assemble
from .variables import VariableLayout


@dataclass(frozen=True)
class ProblemSizes:
    """Counts in the form of the paper's Table II."""

    variables: int
    free_variables: int
    linear_inequalities: int
    nonlinear_equalities: int
    nonlinear_inequalities: int
    jacobian_nonzeros: int
    hessian_nonzeros: int

    def as_dict(self) -> dict[str, int]:
        return dict(self.__dict__)


@dataclass
class Problem:
    """An NLP ``min f(x) s.t. lbg <= g(x) <= ubg, lbx <= x <= ubx`` made of named blocks."""

    name: str
    layout: VariableLayout
    x: ca.MX
    lbx: NDArray[np.float64]
    ubx: NDArray[np.float64]
    x0: NDArray[np.float64]
    blocks: list[Block] = field(default_factory=list)
    costs: list[CostBlock] = field(default_factory=list)
    meta: dict[str, Any] = field(default_factory=dict)
    build_time_s: float = 0.0
    _assembled: Assembled | None = field(default=None, repr=False)
    _assembled_key: int | None = field(default=None, repr=False)

    def add(self, block: Block) -> None:
        if any(b.name == block.name for b in self.blocks):
            raise ValueError(f"constraint block {block.name!r} added twice")
        if block.n_instances:
            self.blocks.append(block)
            self._assembled = None

    def add_cost(self, cost: CostBlock) -> None:
        self.costs.append(cost)
        self._assembled = None

    def fix(self, indices: NDArray[np.int64], values: Any) -> None:
        """Fix variables by their bounds (IPOPT removes them)."""
        self.lbx[indices] = values
        self.ubx[indices] = values
        self.x0[indices] = values

    def bound(self, indices: NDArray[np.int64], lower: Any, upper: Any) -> None:
        self.lbx[indices] = lower
        self.ubx[indices] = upper

    # ------------------------------------------------------------------ assembly
    def assembled(self, compile_fn=None) -> Assembled:  # noqa: ANN001
        """The global functions; built once per ``compile_fn`` (None: CasADi's VM)."""
        key = id(compile_fn) if compile_fn is not None else None
        if self._assembled is None or self._assembled_key != key:
            self._assembled = assemble(self.x, self.blocks, self.costs, compile_fn or (lambda f: f))
            self._assembled_key = key
        return self._assembled

    def lbg(self) -> NDArray[np.float64]:
        return np.concatenate([b.lb.flatten(order="F") for b in self.blocks]) if self.blocks else np.zeros(0)

    def ubg(self) -> NDArray[np.float64]:
        return np.concatenate([b.ub.flatten(order="F") for b in self.blocks]) if self.blocks else np.zeros(0)

    def sizes(self) -> ProblemSizes:
        """Table II counts. Fixed variables (lbx == ubx) are excluded from ``free_variables``."""
        asm = self.assembled()
        lin_ineq = nl_eq = nl_ineq = 0
        for b in self.blocks:
            eq = int(np.sum(b.lb == b.ub))
            if b.linear:
                lin_ineq += b.size - eq
                nl_eq += eq
            else:
                nl_eq += eq
                nl_ineq += b.size - eq
        return ProblemSizes(
            variables=self.layout.size,
            free_variables=int(np.sum(self.lbx < self.ubx)),
            linear_inequalities=lin_ineq,
            nonlinear_equalities=nl_eq,
            nonlinear_inequalities=nl_ineq,
            jacobian_nonzeros=int(asm.jac_sparsity.nnz()),
            hessian_nonzeros=int(asm.hess_sparsity.nnz()),
        )

    def violations(self, x: NDArray[np.float64]) -> dict[str, float]:
        """Largest bound violation of every named row group at ``x`` (0 where satisfied)."""
        x = np.asarray(x, dtype=float)
        out: dict[str, float] = {}
        for b in self.blocks:
            Z = x[b.index]
            R = np.array(b.fun.map(b.n_instances)(Z, b.params)).reshape(b.n_rows, b.n_instances)
            viol = np.maximum(b.lb - R, R - b.ub)
            for name, rows in b.named_rows():
                out[name] = max(out.get(name, 0.0), float(np.max(viol[rows], initial=0.0)))
        out["bounds"] = float(np.max(np.maximum(self.lbx - x, x - self.ubx), initial=0.0))
        return out


@dataclass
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
    max_wall_time_s: float = 600.0
    progress: bool = False
    compiled: bool = True
    compile_flags: tuple[str, ...] = ("-O1",)
    extra: dict[str, Any] = field(default_factory=dict)

    def ipopt(self) -> dict[str, Any]:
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
        opts.update(self.extra)
        return opts


@dataclass
class Solution:
    """Outcome of a solve. ``success`` is the solver's word; certificates come on top."""

    success: bool
    status: str
    iterations: int
    solve_time_s: float
    build_time_s: float
    x: NDArray[np.float64]
    objective: float
    violations: dict[str, float]
    sizes: ProblemSizes | None = None
    stats: dict[str, Any] = field(default_factory=dict)

    def worst_violations(self, n: int = 5) -> list[tuple[str, float]]:
        """The ``n`` most violated constraint groups, by name."""
        return sorted(self.violations.items(), key=lambda kv: -kv[1])[:n]

    def failure_reason(self) -> str:
        worst = ", ".join(f"{name} ({val:.2e})" for name, val in self.worst_violations(3) if val > 0)
        return f"solver status {self.status}" + (f"; worst-violated groups: {worst}" if worst else "")


class _Progress(ca.Callback):
    """IPOPT iteration callback driving a tqdm bar (iterations, primal infeasibility)."""

    def __init__(self, nx: int, ng: int, bar: Any) -> None:
        ca.Callback.__init__(self)
        self.nx, self.ng, self.bar = nx, ng, bar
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
        self.bar.update(1)
        self.bar.set_postfix(f=f"{float(arg[ca.nlpsol_out().index('f')]):.4g}")
        return [0]


def solve(problem: Problem, options: SolverOptions | None = None, compile_fn=None) -> Solution:  # noqa: ANN001
    """Solve ``problem`` with IPOPT; never raises on solver failure (``success=False``).

    With ``options.hessian == "exact"`` IPOPT gets the assembled per-knot symbolic Hessian;
    with ``"limited-memory"`` (the paper's configuration) it builds an L-BFGS approximation.
    """
    options = options or SolverOptions()
    t0 = time.perf_counter()
    if compile_fn is None and options.compiled:
        from ..codegen import compile_function

        def compile_fn(fun: ca.Function) -> ca.Function:
            return compile_function(fun, flags=options.compile_flags)

    asm = problem.assembled(compile_fn)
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
    if options.progress:
        from tqdm import tqdm

        bar = tqdm(desc=f"{problem.name}: IPOPT", unit="it", leave=False, mininterval=0.5, disable=None)
        opts["iteration_callback"] = _Progress(problem.layout.size, int(asm.g.shape[0]), bar)
    solver = ca.nlpsol(problem.name, "ipopt", nlp, opts)
    setup_s = time.perf_counter() - t0
    t0 = time.perf_counter()
    res = solver(x0=problem.x0, lbx=problem.lbx, ubx=problem.ubx, lbg=problem.lbg(), ubg=problem.ubg())
    solve_s = time.perf_counter() - t0
    if bar is not None:
        bar.close()
    stats = solver.stats()
    x = np.array(res["x"]).ravel()
    return Solution(
        success=bool(stats.get("success", False)),
        status=str(stats.get("return_status", "unknown")),
        iterations=int(stats.get("iter_count", -1)),
        solve_time_s=solve_s,
        build_time_s=problem.build_time_s + setup_s,
        x=x,
        objective=float(res["f"]),
        violations=problem.violations(x),
        stats={k: v for k, v in stats.items() if isinstance(v, (int, float, str, bool))},
    )

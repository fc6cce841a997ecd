"""What a solve returns: :class:`SolveStatus`, :class:`Solution`, :func:`not_run` for a solve
that did not run and :func:`stop_reason` for why one stopped."""

from __future__ import annotations

import enum
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..nlp.problem import Problem, ProblemSizes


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


def stop_reason(solver: str, status: SolveStatus, raw: str, max_iter: int, max_wall_time_s: float) -> str:
    """Why ``solver`` (its name in the text) stopped with ``raw`` ("" if it converged); a limit
    that was hit is named with its value and the CLI option that sets it."""
    if status is SolveStatus.SOLVED:
        return ""
    if status is SolveStatus.MAX_ITERATIONS:
        return f"{solver}: {raw}; the limit is {max_iter} iterations (--max-iter)"
    if status is SolveStatus.TIME_LIMIT:
        return f"{solver}: {raw}; the limit is {max_wall_time_s:g} s of wall time (--max-time)"
    return f"{solver}: {raw}"


def not_run(problem: Problem, solver_status: str, reason: str) -> Solution:
    """A :class:`Solution` for a solve that was not run: the start point, its violations."""
    return Solution(
        status=SolveStatus.NOT_RUN, solver_status=solver_status, reason=reason, iterations=0,
        solve_time_s=0.0, build_time_s=problem.build_time_s, x=problem.x0.copy(), objective=float("nan"),
        violations=problem.violations(problem.x0), sizes=problem.sizes(),
    )

"""Solving a :class:`~roloma.nlp.problem.Problem`: solver settings, the solution, :func:`solve`.

:func:`solve` hands the problem's assembled functions (per-knot symbolic derivatives, compiled
to C by default) to IPOPT or to the project's Riccati interior point (or fatrop;
``SolverOptions.solver``, :mod:`roloma.solve.choice`) and returns a :class:`Solution`: a
:class:`SolveStatus`, the solver's own word (``solver_status``), iterations, timings, the
primal point and the multipliers, and the largest violation of every named constraint group.
It never raises on a solver failure.

A solve that did not run (an unreachable hand target found before the solver starts, a failed
warm start) is a :class:`Solution` too, made by :func:`not_run`.
"""

from __future__ import annotations

from ..nlp.problem import Problem
from .choice import resolve
from .fallback import solve_with_fallback
from .fatrop import solve_fatrop
from .ipopt import solve_ipopt
from .riccati_ip import solve_riccati
from .options import SOLVERS, SolverOptions
from .result import Solution, SolveStatus, not_run, status_from_ipopt

__all__ = ["SOLVERS", "Solution", "SolveStatus", "SolverOptions", "not_run", "solve", "status_from_ipopt"]


def solve(problem: Problem, options: SolverOptions | None = None, compile_fn=None) -> Solution:  # noqa: ANN001
    """Solve ``problem`` with ``options.solver`` (``auto``: the Riccati interior point where it
    applies, IPOPT for the options only IPOPT reads; :mod:`roloma.solve.choice`); never
    raises on solver failure (``success`` False).

    With ``options.hessian == "exact"`` IPOPT gets the assembled per-knot symbolic Hessian;
    with ``"limited-memory"`` (the paper's configuration) it builds an L-BFGS approximation.
    ``compile_fn`` (default: :func:`roloma.codegen.compile_function` when ``options.compiled``)
    turns each per-knot function into the one evaluated. A warm-started problem that does not
    converge is retried with other solvers, a cold start after the Riccati solver with IPOPT
    (``options.fallback``, :mod:`roloma.solve.fallback`).
    """
    options = resolve(problem, options or SolverOptions())
    return solve_with_fallback(problem, options, lambda p, o: _solve_once(p, o, compile_fn))


def _solve_once(problem: Problem, options: SolverOptions, compile_fn) -> Solution:  # noqa: ANN001
    if options.solver == "fatrop":
        return solve_fatrop(problem, options, compile_fn)
    if options.solver == "riccati":
        return solve_riccati(problem, options, compile_fn)
    return solve_ipopt(problem, options, compile_fn)

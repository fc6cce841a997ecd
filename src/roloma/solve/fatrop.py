"""Solve a :class:`~roloma.nlp.problem.Problem` with fatrop (Riccati-structured interior point,
bundled with CasADi) through its stage-wise form (:mod:`roloma.nlp.stagewise`).

Interface with the rest of the package:

* :func:`solve_fatrop` ``(problem, options, compile_fn) -> Solution``: called by
  :func:`roloma.solve.solve` when ``options.solver == "fatrop"``; uses the options
  ``tol``, ``constr_viol_tol``, ``max_iter``, ``print_level``, ``compiled``, ``compile_flags``,
  ``eliminate_torques`` and ``extra_fatrop`` (a dict passed to fatrop as is) of
  :class:`~roloma.solve.SolverOptions`. The returned ``Solution.x`` is in the problem's
  own vector, so the certificate and ``problem.violations`` apply unchanged.
* the five global functions of :func:`roloma.solve.stage_functions.stage_functions` are handed
  to ``nlpsol`` through its ``cache`` option (the glue evaluates global functions once per
  iteration and projects them onto the stage blocks; it has no ``jac_g``/``hess_lag`` options
  of its own).

Row order (what the glue's ``structure_detection = "manual"`` expects): stage by stage,
``[gap_k, path_k]`` for k < N and ``path_N`` last; the decision vector ``[x_0, u_0, ..., x_N]``
is the stage layout's. The Lagrangian Hessian is full (both triangles, as the glue requires) and
block-diagonal per stage by construction.
"""

from __future__ import annotations

import time
from typing import Any

import casadi as ca
import numpy as np

from ..nlp.stagewise import build_stagewise
from .result import Solution, SolveStatus
from .stage_functions import StageFunctions, stage_functions

__all__ = ["StageFunctions", "solve_fatrop", "stage_functions"]

MX = ca.MX


def _torques_pay(problem) -> bool:  # noqa: ANN001 - Problem
    """Eliminating the torques paid where they enter one row block only (the dynamics):
    Problem 1. Where other rows use them (Problem 3's SUF rows) those rows get the inverse
    dynamics' derivatives and cost more than the smaller stage saves."""
    tau = np.concatenate([problem.layout.indices("tau", k) for k in range(problem.layout.n_stages)])
    users = [b.name for b in problem.blocks if np.isin(b.index, tau).any()]
    return len(users) == 1

#: Fatrop's return flag 0 is success; the glue reports other flags by number.
FATROP_SUCCESS = 0


def _status(stats: dict[str, Any]) -> str:
    flag = stats.get("return_status", None)
    if flag == FATROP_SUCCESS and stats.get("success", False):
        return "Solve_Succeeded"
    return f"fatrop return flag {flag} ({stats.get('unified_return_status', 'unknown')})"


def solve_fatrop(problem, options, compile_fn=None):  # noqa: ANN001, ANN201 - Problem, SolverOptions -> Solution
    """Solve ``problem`` with fatrop through its stage-wise form; never raises on solver
    failure (``success=False``). Timings of fatrop's own profile are in ``stats``."""
    t0 = time.perf_counter()
    if compile_fn is None and options.compiled:
        from ..codegen import Compiler

        compile_fn = Compiler(flags=options.compile_flags)

    eliminate = options.eliminate_torques
    sw = build_stagewise(problem, eliminate_torques=_torques_pay(problem) if eliminate is None else bool(eliminate))
    sf = stage_functions(sw, compile_fn or (lambda f: f))
    F = sf.functions
    y = MX.sym("x", sw.layout.size)
    nlp = {"x": y, "f": F["nlp_f"](y, MX(0, 1)), "g": F["nlp_g"](y, MX(0, 1))}
    fatrop_opts = {"tol": options.tol, "constr_viol_tol": options.constr_viol_tol, "max_iter": options.max_iter,
                   "print_level": options.print_level}
    fatrop_opts.update(dict(options.extra_fatrop))
    opts = {"structure_detection": "manual", "N": sw.n_stages, "nx": sf.nx, "nu": sf.nu, "ng": sf.ng,
            "cache": dict(F), "fatrop": fatrop_opts, "print_time": False, "expand": False}
    solver = ca.nlpsol(problem.name, "fatrop", nlp, opts)
    setup_s = time.perf_counter() - t0
    t0 = time.perf_counter()
    res = solver(x0=sw.y0(), lbx=sw.lby, ubx=sw.uby, lbg=sf.lbg, ubg=sf.ubg)
    solve_s = time.perf_counter() - t0
    stats = solver.stats()
    x = sw.to_x(np.array(res["x"]).ravel())
    flat = {k: v for k, v in stats.items() if isinstance(v, (int, float, str, bool))}
    flat.update({f"fatrop/{k}": v for k, v in stats.get("fatrop", {}).items()})
    flat["solver"] = "fatrop"
    flat["dropped_rows"] = len(sw.dropped)
    raw = _status(stats)
    status = SolveStatus.SOLVED if raw == "Solve_Succeeded" else (
        SolveStatus.MAX_ITERATIONS if int(stats.get("iter_count", -1)) >= options.max_iter else SolveStatus.FAILED)
    return Solution(
        status=status,
        solver_status=raw,
        reason="" if status is SolveStatus.SOLVED else f"fatrop: {raw}",
        iterations=int(stats.get("iter_count", -1)),
        solve_time_s=solve_s,
        build_time_s=problem.build_time_s + setup_s,
        x=x,
        objective=float(res["f"]),
        violations=problem.violations(x),
        sizes=problem.sizes(),
        stats=flat,
    )

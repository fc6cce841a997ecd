"""Which solver ``SolverOptions.solver == "auto"`` runs on a problem: :func:`resolve` (and, for
the Problem 1 plan a Problem 3 starts from, :func:`for_baseline`).

Measured on the convergence matrix and the bench (docs/solver.md, "auto against IPOPT first"):

* a warm-started Problem 3 goes to the Riccati interior point. With its warm start's barrier
  schedule (:data:`~roloma.solve.riccati_ip.WARM_SCHEDULE`), the stall watch on its first
  attempt and the fallback behind it, it certified 43 of 43 cells in 1,050 s and 4,133
  iterations against IPOPT first's 1,756 s and 5,954 on the same machine (faster on 33 cells;
  session 2026-12-17 c), and on the bench's wheel its Problem 3 is 1.9x / 2.4x faster at 50 /
  100 Hz (ratio of the mean times) to IPOPT's optima or better ones;
* a Problem 1 plan goes to the Riccati interior point too (since session 2026-12-18 e), with
  IPOPT behind it should it fail (:func:`~roloma.solve.fallback.solve_with_fallback`). It is
  faster: the bench's wheel at 50 Hz in 2.65 s and 29 iterations against IPOPT's 7.51 s and
  33, to the same objective within 2e-7; the convergence matrix's 22 Problem 1 cells in 37.2 s
  against 81.9 s, all certified, objectives within 0.4 % of IPOPT's or lower (different local
  optima on the lever, the bucket and hind_foot_lift, where the plans differ by 6-77 %);
* but the Problem 1 plan a Problem 3 starts from stays with IPOPT (:func:`for_baseline`):
  Problem 3 without the acceleration cost has a nearly flat valley in the accelerations,
  along which its iterates wander, and whether they converge depends on the path: from the
  Riccati solver's pick_up plans, within 1e-4 of IPOPT's, its first attempt failed where from
  IPOPT's it converged. From the Riccati solver's plans the matrix took 878.8 s and fallback
  attempts on 8 cells (all without the acceleration cost) against 290.2 s and none from
  IPOPT's (session 2026-12-18 d). With an acceleration cost of 1e-4 the two starts are alike
  (22 of 22 certified, 1,851 and 2,109 iterations; session 2026-12-18 e);
* whatever the Riccati interior point cannot take or does not read (the L-BFGS Hessian,
  IPOPT's warm-start options) goes to IPOPT;
* a warm-started Problem 3 with global components (foot locations as variables, the feet's
  axes of a tilt bound), which the stage-wise form carries as a state, goes to the Riccati
  solver too. On the matrix's six reach cells (free feet) it certified all six at its first
  attempt in 103 s and 603 iterations against IPOPT's 237 s and 811, better objectives on four,
  mean SUF equal or higher; on the six tasks at 25 Hz with ``--foot-tilt 30`` and smoothness
  0.01 it converged on all six, 2.4-3.8x faster than IPOPT's defaults where those converged
  (they ran out of the 600 s on the bucket), to objectives within 0.07 % and mean SUFs within
  0.1 % of IPOPT's or higher (session 2026-12-17 d). The whole matrix with ``auto`` then:
  43 of 43 certified in 799 s and 3,925 iterations, the 37 other cells in the same iterations
  and objectives as before.

It is the default (since session 2026-12-17 e). It was not while the two solvers reached
different local optima on the demo's Problem 3 (the Riccati solver's 0.7-1.1 % lower in mean SUF,
by machine); with the demo's foot tilt bound both reach the same plan (-124.153, mean SUF
64.03 N), the Riccati solver's Problem 3 in 8.6 s against IPOPT's 15.8 s.
"""

from __future__ import annotations

from dataclasses import replace

from ..nlp.problem import Problem
from ..nlp.stagewise import StagewiseError, stage_layout
from .options import AUTO, SolverOptions


def _has_stage_layout(problem: Problem) -> bool:
    """The stage-wise form's layout rule (:func:`~roloma.nlp.stagewise.stage_layout`) holds for
    ``problem``."""
    try:
        stage_layout(problem.layout)
    except StagewiseError:
        return False
    return True


def riccati_fits(problem: Problem, options: SolverOptions) -> bool:
    """True if ``auto`` gives ``problem`` to the Riccati interior point (see the module)."""
    return (options.hessian == "exact" and not options.warm_start_barrier and not options.warm_start_duals
            and _has_stage_layout(problem))


def for_baseline(options: SolverOptions) -> SolverOptions:
    """The solver options of the Problem 1 plan a Problem 3 starts from: ``auto`` stands for IPOPT
    there (see the module); a named solver is kept."""
    return replace(options, solver="ipopt") if options.solver == AUTO else options


def resolve(problem: Problem, options: SolverOptions) -> SolverOptions:
    """``options`` with ``solver="auto"`` replaced by the solver it stands for on ``problem``
    (others unchanged)."""
    if options.solver != AUTO:
        return options
    return replace(options, solver="riccati" if riccati_fits(problem, options) else "ipopt")

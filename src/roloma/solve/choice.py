"""Which solver ``SolverOptions.solver == "auto"`` runs on a problem: :func:`resolve`.

Measured on the convergence matrix and the bench (docs/solver.md, "auto against IPOPT first"):

* a warm-started Problem 3 goes to the Riccati interior point. With its warm start's barrier
  schedule (:data:`~roloma.solve.riccati_ip.WARM_SCHEDULE`), the stall watch on its first
  attempt and the fallback behind it, it certified 43 of 43 cells in 1,050 s and 4,133
  iterations against IPOPT first's 1,756 s and 5,954 on the same machine (faster on 33 cells;
  session 2026-12-17 c), and on the bench's wheel its Problem 3 is 1.9x / 2.4x faster at 50 /
  100 Hz (ratio of the mean times) to IPOPT's optima or better ones;
* a cold start (Problem 1) stays with IPOPT. The Riccati solver's Problem 1 is faster (the
  matrix's 22 Problem 1 cells in 777 iterations and 94.6 s against 800 and 127.3 s, session
  2026-12-17 f), but from its plans the matrix's Problem 3 took 5,407 iterations against 3,897
  from IPOPT's (``roloma bench --convergence --baseline-solver riccati``: 43 of 43 certified,
  the plans as good, but the Riccati solver's first attempt failed on five more cells without
  the acceleration cost, where its Problem 1 had found other local optima), and a cold start
  has no fallback (session 2026-12-17 g);
* so does whatever the Riccati interior point cannot take or does not read (the L-BFGS Hessian,
  IPOPT's warm-start options);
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
from .ipopt import warm_started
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
    return (warm_started(problem) and options.hessian == "exact" and not options.warm_start_barrier
            and not options.warm_start_duals and _has_stage_layout(problem))


def resolve(problem: Problem, options: SolverOptions) -> SolverOptions:
    """``options`` with ``solver="auto"`` replaced by the solver it stands for on ``problem``
    (others unchanged)."""
    if options.solver != AUTO:
        return options
    return replace(options, solver="riccati" if riccati_fits(problem, options) else "ipopt")

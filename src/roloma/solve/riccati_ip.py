"""Solve a :class:`~roloma.nlp.problem.Problem` with the project's own Riccati interior point
(:mod:`roloma.solve.interior`) on its stage-wise form (:mod:`roloma.nlp.stagewise`).

Interface: :func:`solve_riccati` ``(problem, options, compile_fn) -> Solution``, called by
:func:`roloma.solve.solve` when ``options.solver == "riccati"``. It uses the options ``tol``,
``constr_viol_tol``, ``max_iter``, ``max_wall_time_s``, ``progress``, ``nlp_scaling_method``,
``stop_on_stall``, the compile fields and ``eliminate_torques`` of
:class:`~roloma.solve.SolverOptions`. The returned ``Solution.x`` is in the problem's own
vector, so the certificate and ``problem.violations`` apply unchanged; its ``lam_g`` is in the
stage-wise form's row order (``stats["row_order"] == "stagewise"``).
"""

from __future__ import annotations

import sys
import time
from collections.abc import Callable

import casadi as ca
import numpy as np

from ..nlp.problem import Problem
from ..nlp.stagewise import StagewiseError, StagewiseProblem, build_stagewise
from .compile_progress import CompileProgress
from .stage_functions import StageFunctions, stage_functions
from .interior import IPSettings, interior_point
from .ipopt import PLAIN_PROGRESS_ITERATIONS, warm_started
from .options import SolverOptions
from .result import Solution, SolveStatus, not_run, stop_reason
from .stage_eval import StageEvaluator
from .stage_threads import stage_threads
from .stall import STALLED, StallWatch, riccati_watch

_STATUS = {
    "Solve_Succeeded": SolveStatus.SOLVED,
    "Maximum_Iterations_Exceeded": SolveStatus.MAX_ITERATIONS,
    "Maximum_WallTime_Exceeded": SolveStatus.TIME_LIMIT,
}

#: The barrier parameter a warm-started Problem 3 starts from (with :data:`WARM_SCHEDULE`): IPOPT's
#: 0.1 pulls the iterates far from the warm start (wheel, 25 Hz, smoothness 0.01, from this
#: solver's Problem 1: restoration failure after 31 iterations with 0.1).
WARM_MU_INIT = 1e-3
#: IPOPT's default, for a cold start.
COLD_MU_INIT = 0.1
#: The barrier schedule of a cold start (Problem 1): the barrier is decreased once its
#: problem is solved to ``COLD_KAPPA_EPS mu`` (IPOPT's monotone default: 10), by
#: ``mu <- min(0.2 mu, mu^COLD_THETA_MU)`` (IPOPT's: 1.5). With IPOPT's values each barrier
#: level took 4-6 iterations while the objective still fell, and Problem 1 took 1,310
#: iterations over the matrix's six fixed-foot tasks at 10, 25 and 50 Hz (wheel 50 Hz 32,
#: 100 Hz 52; hind_foot_lift 25 Hz 153; bucket 10 Hz 295); with these 749 (wheel 20 and 22,
#: hind_foot_lift 53, bucket 143), to the same optima or lower ones but for the 25 Hz bucket's
#: (+0.02 %) (docs/perf-notes.md, session 2026-12-16 g). A warm-started Problem 3 keeps
#: IPOPT's values: with these the 25 Hz wheel and lever took 266-500 iterations where they
#: take 52-231.
COLD_KAPPA_EPS = 1000.0
COLD_THETA_MU = 1.8
#: A cold start chooses its barrier by IPOPT's adaptive rule (:mod:`roloma.solve.ip_barrier`;
#: the schedule above is its fixed mode): Problem 1 over the same 18 cells in 702 iterations
#: (IPOPT: 629, 253 of them the bucket's; without the bucket 366 against IPOPT's 376); at
#: 100 Hz lever / hind_foot_lift / pick_up 33 / 30 / 18 iterations against 46 / 36 / 47 with
#: the schedule alone and IPOPT's 30 / 23 / 28 (docs/perf-notes.md, session 2026-12-16 g).
COLD_MU_STRATEGY = "adaptive"
#: The cold start's proximal shift (:attr:`~roloma.solve.interior.IPSettings.proximal`): none,
#: with the oracle's barriers up to 100x the mean complementarity and ``mu_max`` 1000x the
#: first one (IPOPT's ``sigma_max`` and ``mu_max_fact``). Over the matrix's 22 Problem 1 cells:
#: 777 iterations against 1,117 with the shift ``0.1 mu`` and barriers at most the mean
#: complementarity (IPOPT: 800); the B1 + Z1 wheel 41 against 336 (IPOPT 44), the bucket at
#: 10 / 25 / 50 Hz 90 / 67 / 53 against 115 / 92 / 100 (IPOPT 70 / 81 / 73); the objectives
#: IPOPT's to 1e-4 or lower on 19 cells, within 0.1 % of IPOPT's on the other three
#: (docs/perf-notes.md, session 2026-12-17 f). Either change alone: B1 + Z1 70 (no shift) or
#: 263 (the oracle's range).
COLD_PROXIMAL = 0.0
#: A warm start's schedule (with :data:`WARM_MU_INIT`): the barrier problem solved to ``1 mu``
#: (IPOPT's ``kappa_eps`` 10) before the barrier drops, and the proximal shift ``1e-3 mu``
#: (:attr:`~roloma.solve.interior.IPSettings.proximal`; 0.1 for a cold start). With ``mu_init``
#: 1e-2, ``kappa_eps`` 10 and 0.1, the warm start passed the tests for mu = 1e-2 and 1e-3 within
#: 5 iterations, and the walk to the optimum (hind_foot_lift, 10 Hz: objective -33.6 -> -47) ran
#: at mu = 3.2e-5, its steps cut by the fraction to the boundary (joint-velocity bounds, the
#: cones' slacks); at mu = 1e-3 those bounds do not bind, but a shift 0.1 mu damped the weakly
#: curved directions (the accelerations, without the smoothness cost) into a crawl. Measured
#: from IPOPT's Problem 1 (docs/perf-notes.md, session 2026-12-17): the six cells of the matrix
#: where the old schedule ran out of its 250 first-attempt iterations converge (hind_foot_lift
#: 10 / 25 / 50 Hz in 192 / 176 / 257, lever 50 Hz 120, bucket 25 Hz 270, pick_up 50 Hz with
#: smoothness 55); the bench's wheel instances at 50 Hz in 94 / 79 / 86 iterations (before: 106
#: / 143 / 81; IPOPT 122 / 117 / 59) to IPOPT's optima or better ones (instance 2: objective
#: -252.171 against IPOPT's -251.212, weakest knot 60.95 against 49.77 N); the demo's cell in 44
#: (51) to the same optimum. Which local optimum is reached still moves with the schedule:
#: lever at 10 Hz without smoothness lands 1.1 % lower than before (-58.670 against -59.317).
#: Once the objective is flat at a barrier (``flat_kappa_eps``), IPOPT's 10 ends that barrier
#: problem: twelve cells (the bench's three at 50 Hz, eight of the matrix, the demo's) in 1,477
#: iterations instead of 1,672, to the same optima (objectives equal to 4 digits, the 25 Hz
#: bucket's 0.02 % apart), none slower; 100 instead of 10, or a flat test of 1e-3 instead of
#: 1e-4, was slower on hind_foot_lift at 10 Hz (not converged in 400; 368 against 163)
#: (docs/perf-notes.md, session 2026-12-17 c).
WARM_SCHEDULE = {"kappa_eps": 1.0, "proximal": 1e-3, "flat_kappa_eps": 10.0}



def _progress_printer(options: SolverOptions, label: str) -> Callable[[int, float, float], None] | None:
    if not options.progress:
        return None

    def show(it: int, f: float, inf_pr: float) -> None:
        if it % PLAIN_PROGRESS_ITERATIONS == 0 or sys.stderr.isatty():
            end = "\r" if sys.stderr.isatty() else "\n"
            print(f"{label}: iteration {it}/{options.max_iter}, objective {f:.6g}, "
                  f"infeasibility {inf_pr:.1e}", end=end, file=sys.stderr, flush=True)

    return show


def _row_name(sw: StagewiseProblem, sf: StageFunctions, blocks: dict, kind: str,
              index: int) -> tuple[str, int, int | None]:
    """A stage-wise row (``("g", row)``) or fixed variable (``("y", place)``) by name: its group
    (a block's named rows, ``fixed`` and the variable), its element in the group and its knot
    (None for a stage-independent variable or an unknown row; ``blocks``: ``sw``'s blocks by
    name)."""
    if kind == "y":
        name, element, knot = sw.layout.locate(index)
        return f"fixed {name}", element, knot
    for part in sf.parts:
        hit = np.argwhere(part.rows == index) if part.rows is not None else np.zeros((0, 2))
        if hit.size:
            i, j = (int(v) for v in hit[0])
            b = blocks[part.name]
            knot = int(b.knots[j]) if b.knots is not None else j
            for name, sl in b.named_rows():
                if sl.start <= i < sl.stop:
                    return name, i - sl.start, knot
            return b.name, i, knot
    return "row", index, None


#: At most this many groups of dependent rows are named (the rest are counted).
DECLINED_GROUPS_SHOWN = 8


def _ranges(elements: list[int]) -> str:
    """Sorted distinct ``elements`` as runs of consecutive ones: ``[0, 1, 2, 5]`` -> ``0-2,5``."""
    els = sorted(set(elements))
    starts = [e for e in els if e - 1 not in els]
    ends = [e for e in els if e + 1 not in els]
    return ",".join(f"{a}" if a == b else f"{a}-{b}" for a, b in zip(starts, ends))


def describe_declined(sw: StagewiseProblem, sf: StageFunctions, declined: dict) -> str:
    """:attr:`~roloma.solve.interior.IPResult.declined` in words: the dependent rows by name,
    each group's elements as ranges (``contact/LF_FOOT[0-2] @ knot 10``)."""
    blocks = {b.name: b for b in sw.blocks}
    groups: dict[tuple[str, int | None], list[int]] = {}
    for kind, index in declined["dependent"]:
        name, element, knot = _row_name(sw, sf, blocks, kind, index)
        groups.setdefault((name, knot), []).append(element)
    parts = [f"{name}[{_ranges(elements)}]" + (f" @ knot {knot}" if knot is not None else "")
             for (name, knot), elements in groups.items()]
    shown = ", ".join(parts[:DECLINED_GROUPS_SHOWN])
    more = f" and {len(parts) - DECLINED_GROUPS_SHOWN} more groups" if len(parts) > DECLINED_GROUPS_SHOWN else ""
    return (f"stage {declined['stage']}'s rows have rank {declined['rank']} of {declined['rows']} "
            f"in its {declined['controls']} controls; linearly dependent: {shown}{more}")


def _reason(status: SolveStatus, raw: str, watch: StallWatch | None, settings: IPSettings, declined: str) -> str:
    """Why the solve stopped ("" if it converged): the watch's reason for a stall, a limit that
    was hit with its value (:func:`~roloma.solve.result.stop_reason`), and why the batched
    recursion declined, if it did."""
    if status is SolveStatus.SOLVED:
        return ""
    why = watch.reason if raw == STALLED and watch is not None else raw
    text = stop_reason("riccati", status, why, settings.max_iter, settings.max_wall_time_s)
    return text + (f" ({declined})" if declined else "")


def solve_riccati(problem: Problem, options: SolverOptions,
                  compile_fn: Callable[[ca.Function], ca.Function] | None = None) -> Solution:
    """Solve ``problem`` with the Riccati interior point; never raises on solver failure."""
    t0 = time.perf_counter()
    compiles = CompileProgress(problem.name) if options.progress else None
    if compile_fn is None and options.compiled:
        from ..codegen import Compiler

        compile_fn = Compiler(flags=options.compile_flags, on_compile=compiles)

    eliminate = bool(options.eliminate_torques) if options.eliminate_torques is not None else False
    try:
        sw = build_stagewise(problem, eliminate_torques=eliminate)
    except StagewiseError as err:  # e.g. rows coupling non-neighbouring stages
        return not_run(problem, "Not_Stagewise", f"riccati: {err}; use the ipopt solver for this problem")
    sf = stage_functions(sw, compile_fn or (lambda f: f), global_derivatives=False)  # evaluated block by block
    if compiles is not None:
        compiles.done()
    ev = StageEvaluator(sw, sf)
    setup_s = time.perf_counter() - t0
    warm = warm_started(problem)
    mu_init = options.mu_init if options.mu_init is not None else (WARM_MU_INIT if warm else COLD_MU_INIT)
    schedule = dict(WARM_SCHEDULE) if warm else {"kappa_eps": COLD_KAPPA_EPS, "theta_mu": COLD_THETA_MU,
                                                 "mu_strategy": COLD_MU_STRATEGY, "proximal": COLD_PROXIMAL}
    if options.theta_max_fact is not None:
        schedule["theta_max_fact"] = options.theta_max_fact
    settings = IPSettings(tol=options.tol, constr_viol_tol=options.constr_viol_tol, max_iter=options.max_iter,
                          max_wall_time_s=options.max_wall_time_s, mu_init=mu_init, **schedule)
    if options.nlp_scaling_method == "gradient-based":  # IPOPT's rule, at the start
        # (the inverse-dynamics rows' derivatives are 700-800 on every preset; it pays on the
        # bucket: Problem 1 at 50 Hz in 94-95 iterations instead of 122, Problem 3 at 25 Hz
        # converged in 412 instead of stopping at 500; docs/perf-notes.md, session 2026-12-16 h)
        ev.scale(*ev.gradient_scaling(np.clip(sw.y0(), sw.lby, sw.uby)))
    t0 = time.perf_counter()
    watch = riccati_watch() if options.stop_on_stall else None
    with stage_threads(options.threads) as threads:  # the per-stage loops (the same iterates for any count)
        res = interior_point(ev, sw.y0(), sw.lby, sw.uby, settings, _progress_printer(options, problem.name),
                             watch=watch.update if watch is not None else None)
    solve_s = time.perf_counter() - t0
    if options.progress and sys.stderr.isatty():
        print(file=sys.stderr)
    y = res.y.copy()
    fixed = sw.lby == sw.uby  # at their values exactly (as IPOPT's), not the Newton steps' 1e-23 off
    y[fixed] = sw.lby[fixed]
    x = sw.to_x(y)
    status = _STATUS.get(res.status, SolveStatus.FAILED)
    stats = {"solver": "riccati", "row_order": "stagewise", "dropped_rows": len(sw.dropped), "threads": threads,
             "batched_recursion": res.batched, **{f"time/{k}": v for k, v in res.timings.items()}}
    declined = describe_declined(sw, sf, res.declined) if res.declined is not None else ""
    if declined:  # the general recursion ran; dependent rows also leave their multipliers free
        stats["batched_recursion_declined"] = declined
    return Solution(
        status=status,
        solver_status=res.status,
        reason=_reason(status, res.status, watch, settings, declined),
        iterations=res.iterations,
        solve_time_s=solve_s,
        build_time_s=problem.build_time_s + setup_s,
        x=x,
        objective=float(res.objective),  # the stage-wise objective: the same function of x
        violations=problem.violations(x),
        lam_g=res.lam_g,
        sizes=problem.sizes(compile_fn),
        stats=stats,
    )


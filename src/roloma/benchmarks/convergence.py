"""The Problem 3 convergence matrix: every task preset x knot rate x acceleration cost, plus
the B1 + Z1 wheel, each planned as a user would (Problem 1 baseline, then Problem 3) and
counted as a success only if the solver converged **and** the certificate passed. With a foot
tilt bound (``--foot-tilt DEG``, :attr:`~roloma.planning.PlanOptions.foot_tilt_deg`) every cell
plans both problems under it, as ``roloma demo`` does with 30 deg.

``roloma bench --convergence`` prints one line per cell (converged-and-certified, Problem 3
iterations, Problem 3 solve time, Problem 1 and build times) and the count; ``--json`` keeps
the cells.

Problem 1, every cell's start, is IPOPT's whatever Problem 3's solver, so that the columns of
two runs start from the same plans; ``--baseline-solver`` plans it with another solver, to
measure how Problem 3 fares from that solver's plans (from the Riccati solver's Problem 1 the
matrix took 5,407 Problem 3 iterations against 3,897, docs/perf-notes.md, session 2026-12-17 g).

A cell's count is one draw: Problem 3 without the acceleration cost can converge from one start
and stall from another that differs by rounding (pick_up at 10 Hz: 3 of 9 such starts,
docs/perf-notes.md, session 2026-12-18 f). ``--draws N`` plans each cell's Problem 3 N more
times, from its Problem 1 plan with every number scaled by ``1 + START_NOISE xi`` (``xi``
standard normal, seeded by the draw; :func:`perturbed`), and prints how many of the cell's
draws converged and were certified; the cell's own line stays the unperturbed plan's.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, replace
from typing import Any

from ..solve.options import AUTO

#: The matrix's tasks: the presets (``reach`` with free feet, ``foot_box_m`` [m]).
TASKS: tuple[tuple[str, dict[str, Any]], ...] = (
    ("wheel", {}), ("lever", {}), ("hind_foot_lift", {}), ("pick_up", {}), ("bucket", {}),
    ("gate_ramp", {}), ("reach", {"foot_box_m": 0.15}),
)

#: Knot rates [Hz] and acceleration-cost weights of the matrix.
RATES_HZ = (10.0, 25.0, 50.0)
SMOOTHNESS = (0.0, 0.01)

#: The extra cell on the second robot: (robot, preset, rate [Hz], smoothness).
EXTRA_CELLS = (("b1_z1", "wheel", 25.0, 0.01),)

#: Relative size of a draw's perturbation of the Problem 1 plan [-]: rounding's order (the
#: plans of two machines whose BLAS round otherwise differ by more).
START_NOISE = 1e-12

#: The plan's arrays a draw perturbs (the trajectory's numbers Problem 3 starts from).
PERTURBED_FIELDS = ("q", "v", "tau", "contact_forces")


@dataclass(frozen=True)
class Cell:
    """One planning run of the matrix."""

    robot: str
    task: str
    rate_hz: float
    smoothness: float
    params: tuple[tuple[str, Any], ...] = ()
    #: The stance feet's tilt bound of both problems [deg] (0: none).
    foot_tilt_deg: float = 0.0

    @property
    def label(self) -> str:
        extra = "".join(f", {k}={v}" for k, v in self.params)
        tilt = f", tilt {self.foot_tilt_deg:g} deg" if self.foot_tilt_deg else ""
        return f"{self.robot}/{self.task}{extra} @ {self.rate_hz:g} Hz, smoothness {self.smoothness:g}{tilt}"


def cells(tasks: tuple[str, ...] | None = None, rates: tuple[float, ...] = RATES_HZ,
          smoothness: tuple[float, ...] = SMOOTHNESS, extra: bool = True,
          foot_tilt_deg: float = 0.0) -> list[Cell]:
    """The matrix's cells (``tasks``: a subset of the task names, None for all), every one with
    the tilt bound ``foot_tilt_deg`` [deg]."""
    out = [Cell("anymal_kinova", name, r, s, tuple(sorted(params.items())), foot_tilt_deg)
           for name, params in TASKS if tasks is None or name in tasks
           for r in rates for s in smoothness]
    if extra:
        out += [Cell(robot, name, r, s, (), foot_tilt_deg)
                for robot, name, r, s in EXTRA_CELLS if tasks is None or name in tasks]
    return out


#: Problem 1's solver in every cell unless told otherwise (``--baseline-solver``).
BASELINE_SOLVER = "ipopt"


def perturbed(baseline: Any, seed: int, noise: float = START_NOISE) -> Any:
    """A copy of the plan ``baseline`` (:class:`~roloma.planning.PlanResult`) whose trajectory's
    :data:`PERTURBED_FIELDS` are scaled entry by entry by ``1 + noise xi`` (``xi`` standard
    normal from ``numpy.random.default_rng(seed)``): zeros stay zero, ``baseline`` is unchanged."""
    import numpy as np

    rng = np.random.default_rng(seed)
    traj = baseline.trajectory
    arrays = {name: getattr(traj, name) * (1.0 + noise * rng.standard_normal(getattr(traj, name).shape))
              for name in PERTURBED_FIELDS}
    return replace(baseline, trajectory=replace(traj, **arrays))


def _outcome(result: Any) -> dict[str, Any]:
    """A Problem 3 result's convergence and plan (iterations, objective, certified SUF [N])."""
    s = result.solution
    suf = result.as_summary()["suf"] or {}
    return {"success": bool(result.success), "iterations": s.iterations, "objective": s.objective,
            "suf_min_N": suf.get("min_N"), "suf_mean_N": suf.get("mean_N")}


def run_cell(cell: Cell, solver: Any, robots: dict[str, Any], baseline_solver: str = BASELINE_SOLVER,
             draws: int = 0) -> dict[str, Any]:
    """Plan one cell: Problem 1 (baseline cost) with ``baseline_solver``, then Problem 3 from it
    with ``solver`` (:class:`~roloma.solve.SolverOptions`), and ``draws`` more times from the
    Problem 1 plan :func:`perturbed` (seeds 1 to ``draws``; their outcomes in ``draws``)."""
    from ..planning import PlanOptions, plan
    from ..robot import load_robot
    from ..symbolic import SymbolicDynamics
    from ..task import preset_task

    if cell.robot not in robots:
        robot = load_robot(cell.robot)
        robots[cell.robot] = (robot, SymbolicDynamics(robot))
    robot, sym = robots[cell.robot]
    task = replace(preset_task(cell.task, rate_hz=cell.rate_hz, **dict(cell.params)), robot=cell.robot)
    options = PlanOptions(problem=3, smoothness=cell.smoothness, foot_tilt_deg=cell.foot_tilt_deg, solver=solver)
    t0 = time.perf_counter()
    # Problem 1 with one solver whatever Problem 3's, so every column starts from the same plan
    base_options = replace(options.baseline(), solver=replace(solver, solver=baseline_solver))
    base = plan(replace(task, objective="baseline"), robot, base_options, sym=sym)
    result = plan(task, robot, options, sym=sym, baseline=base)
    wall_s = time.perf_counter() - t0  # the cell's own plans, not its draws
    s = result.solution
    extra = [_outcome(plan(task, robot, options, sym=sym, baseline=perturbed(base, seed)))
             for seed in range(1, draws + 1)] if base.success else []
    return {
        "cell": cell.label, "robot": cell.robot, "task": cell.task, "rate_hz": cell.rate_hz,
        "smoothness": cell.smoothness, "foot_tilt_deg": cell.foot_tilt_deg,
        "p1_success": bool(base.success), "p1_iterations": base.solution.iterations,
        "p1_solve_s": base.solution.solve_time_s,
        "status": s.status.value, "solver_status": s.solver_status,
        "solve_s": s.solve_time_s, "build_s": s.build_time_s, "wall_s": wall_s,
        # converged and certified, the iterations, and the plan's quality: Problem 3's objective
        # and the certified per-knot SUF [N] (the same fields as each draw's)
        **_outcome(result),
        "reason": "" if result.success else result.failure_reason(),
        # with a fallback: every attempt's solver, status and iterations (a one-attempt cell: [])
        "attempts": [{k: a[k] for k in ("solver", "solver_status", "iterations")} for a in s.stats.get("attempts", [])],
        "draws": extra,
    }


def run_convergence(tasks: tuple[str, ...] | None = None, rates: tuple[float, ...] = RATES_HZ,
                    smoothness: tuple[float, ...] = SMOOTHNESS, extra: bool = True,
                    max_iter: int = 500, max_wall_time_s: float = 600.0, solver_name: str = AUTO,
                    warm_start_barrier: bool = False, fallback: bool = True,
                    foot_tilt_deg: float = 0.0, baseline_solver: str = BASELINE_SOLVER,
                    draws: int = 0) -> dict[str, Any]:
    """Run the matrix with ``solver_name`` for Problem 3 and ``baseline_solver`` for Problem 1;
    ``warm_start_barrier``: :attr:`~roloma.solve.SolverOptions.warm_start_barrier` for
    IPOPT; ``fallback``: :attr:`~roloma.solve.SolverOptions.fallback` (a cell's P3 iterations and
    seconds are then the sums over its attempts); ``foot_tilt_deg``: every cell's tilt bound
    [deg]; ``draws``: each cell's perturbed draws (:func:`run_cell`). Returns a JSON-serializable
    dict (see :func:`format_convergence`)."""
    from tqdm import tqdm

    from ..solve import SolverOptions

    solver = SolverOptions(solver=solver_name, max_iter=max_iter, max_wall_time_s=max_wall_time_s,
                           warm_start_barrier=warm_start_barrier, fallback=fallback)
    todo = cells(tasks, rates, smoothness, extra, foot_tilt_deg)
    robots: dict[str, Any] = {}
    rows = []
    for cell in tqdm(todo, desc="bench: convergence matrix", unit="cell"):
        rows.append(run_cell(cell, solver, robots, baseline_solver, draws))
    return {"solver": {"name": solver_name, "max_iter": max_iter, "max_wall_time_s": max_wall_time_s,
                       "warm_start_barrier": warm_start_barrier, "fallback": fallback,
                       "baseline": baseline_solver},
            "draws": draws, "start_noise": START_NOISE,
            "foot_tilt_deg": foot_tilt_deg, "cells": rows,
            "certified": sum(r["success"] for r in rows), "total": len(rows)}


def _attempts(attempts: list[dict[str, Any]]) -> str:
    """``ipopt Stalled 19 it -> ipopt+cap Solve_Succeeded 50 it``."""
    return " -> ".join(f"{a['solver']} {a['solver_status']} {a['iterations']} it" for a in attempts)


def _tilt(deg: float) -> str:
    """``, every plan with a 30 deg foot tilt bound`` (nothing without one)."""
    return f", every plan with a {deg:g} deg foot tilt bound" if deg else ""


def format_convergence(res: dict[str, Any]) -> str:
    """One line per cell and the count."""
    lines = [f"Problem 3 convergence matrix, solver {res['solver'].get('name', 'ipopt')} "
             f"from Problem 1 with {res['solver'].get('baseline', BASELINE_SOLVER)} "
             f"(per NLP: at most {res['solver']['max_iter']} iterations, "
             f"{res['solver']['max_wall_time_s']:g} s"
             f"{', with fallbacks' if res['solver'].get('fallback') else ''}"
             f"{_tilt(res.get('foot_tilt_deg', 0.0))}); ok = converged and certified",
             f"  {'cell':<58} {'ok':>4} {'P3 it':>6} {'P3 [s]':>8} {'P1 it':>6} {'P1 [s]':>7} "
             f"{'P3 objective':>13} {'SUF min/mean [N]':>16}  status"]
    for r in res["cells"]:
        suf = (f"{r['suf_min_N']:.2f}/{r['suf_mean_N']:.2f}" if r.get("success") and r.get("suf_min_N") is not None
               else "-")
        objective = f"{r['objective']:.6g}" if r.get("success") and r.get("objective") is not None else "-"
        lines.append(f"  {r['cell']:<58} {'yes' if r['success'] else 'NO':>4} {r['iterations']:>6} "
                     f"{r['solve_s']:>8.1f} {r['p1_iterations']:>6} {r['p1_solve_s']:>7.1f} {objective:>13} {suf:>16}  "
                     f"{r['solver_status']}" + (f" ({_attempts(r['attempts'])})" if r.get("attempts") else ""))
    share = 100.0 * res["certified"] / max(res["total"], 1)
    lines.append(f"  certified: {res['certified']} of {res['total']} cells ({share:.0f} %); Problem 3 in all: "
                 f"{sum(r['solve_s'] for r in res['cells']):.1f} s, {sum(r['iterations'] for r in res['cells'])} "
                 f"iterations")
    if res.get("draws"):
        lines += _format_draws(res)
    return "\n".join(lines)


def _format_draws(res: dict[str, Any]) -> list[str]:
    """Per cell, how many of its runs (the unperturbed one and its draws) were certified, and the
    spread of their plans; then the count over every run."""
    lines = [f"draws: each cell again {res['draws']} times from its Problem 1 plan scaled by 1 + "
             f"{res.get('start_noise', START_NOISE):g} xi (xi standard normal); certified runs of each cell "
             f"(its own first), Problem 3 iterations, objective and SUF min [N] over the certified ones"]
    runs = ok = 0
    for r in res["cells"]:
        outcomes = [r, *r.get("draws", [])]  # the cell's row has each draw's fields (:func:`_outcome`)
        good = [o for o in outcomes if o["success"]]
        runs, ok = runs + len(outcomes), ok + len(good)
        spread = ""
        if good:
            its = [o["iterations"] for o in good]
            objs = [o["objective"] for o in good]
            sufs = [o["suf_min_N"] for o in good if o["suf_min_N"] is not None]
            spread = (f"  it {min(its)}-{max(its)}, objective {min(objs):.6g} .. {max(objs):.6g}"
                      + (f", SUF min {min(sufs):.2f}-{max(sufs):.2f}" if sufs else ""))
        lines.append(f"  {r['cell']:<58} {len(good)} of {len(outcomes)}{spread}")
    lines.append(f"  certified runs: {ok} of {runs} ({100.0 * ok / max(runs, 1):.0f} %)")
    return lines

"""The stall rules of :class:`roloma.solve.stall.StallWatch` on iterate sequences shaped like the
convergence matrix's first attempts (docs/perf-notes.md, session 2026-12-16 f): each rule fires
at the iteration its condition first holds, counted by hand; converging sequences at the
rules' measured margins (multipliers 4.4e5, a violation floor of 0.18, an objective range of
4.3e-4 over the window) never fire; an IPOPT run with the watch is stopped and says why."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from roloma.solve.stall import FLAT_RELATIVE, INFEASIBLE_FLOOR, MAX_ROW_MULTIPLIER, WINDOW, StallWatch, riccati_watch


def run(watch: StallWatch, f, violation, lam) -> int | None:  # noqa: ANN001
    """The first iteration at which the watch reports a stall (None: never)."""
    for i, (fi, vi, li) in enumerate(zip(f, violation, lam)):
        if watch.update(fi, vi, li) is not None:
            return i
    return None


def converging(n: int = 250) -> tuple[list[float], list[float], list[float]]:
    """A converging first attempt at the rules' measured margins: the objective creeping by
    4.3e-4 (relative) per window, the violation oscillating up to 20 but back to 0.18 every 50
    iterations, multipliers up to 4.4e5."""
    f = [-50.0 - 50.0 * 4.3e-4 * i / WINDOW for i in range(n)]
    violation = [0.18 if i % WINDOW == 0 else 20.0 for i in range(n)]
    lam = [4.4e5] * n
    return f, violation, lam


def test_converging_iterates_never_stall() -> None:
    assert run(StallWatch(), *converging()) is None


def test_multipliers_rule_fires_at_the_first_multiplier_above_the_limit() -> None:
    f, violation, lam = converging()
    lam[12] = 3.0 * MAX_ROW_MULTIPLIER
    watch = StallWatch()
    assert run(watch, f, violation, lam) == 12
    assert "largest row multiplier is 3.0e+07" in watch.reason and "iteration 12" in watch.reason


def test_infeasible_rule_needs_a_whole_window_above_the_floor() -> None:
    n = 200
    f = [float(i) for i in range(n)]  # the objective moves: not flat
    violation = [0.5] * 30 + [2.0 * INFEASIBLE_FLOOR] * (n - 30)
    watch = StallWatch()
    # iterations 30 .. 30 + WINDOW are the first window of WINDOW + 1 iterates above the floor
    assert run(watch, f, violation, [1.0] * n) == 30 + WINDOW
    assert "violated by more than 2" in watch.reason
    violation[30 + WINDOW] = 0.9 * INFEASIBLE_FLOOR  # one iterate below the floor restarts the window
    assert run(StallWatch(), f, violation, [1.0] * n) == 31 + 2 * WINDOW


def test_flat_rule_needs_a_flat_objective_and_violated_rows() -> None:
    n = 200
    f = [-44.0 + (0.0 if i >= 40 else 1.0 / (i + 1)) for i in range(n)]
    violation = [3e-3] * n
    watch = StallWatch()
    assert run(watch, f, violation, [2.0] * n) == 40 + WINDOW
    assert "objective moved by 0.0e+00" in watch.reason
    # at the optimum and feasible (violation below the floor of the rule): not a stall
    assert run(StallWatch(), f, [1e-7] * n, [2.0] * n) is None
    # an objective still moving by 2x the rule's range over the window: not a stall
    slope = 2.0 * FLAT_RELATIVE * 44.0 / WINDOW
    moving = [-44.0 - slope * i for i in range(n)]
    assert run(StallWatch(), moving, violation, [2.0] * n) is None


def test_the_riccati_watch_has_every_rule_but_the_flat_one() -> None:
    """The Riccati solver's watch lets a flat objective with violated rows run (the default
    watch stops it one window after it went flat), and stops on the multipliers and infeasible
    rules at the same iterations as the default watch."""
    n = 200
    f = [-44.0 + (0.0 if i >= 40 else 1.0 / (i + 1)) for i in range(n)]
    assert run(StallWatch(), f, [3e-3] * n, [2.0] * n) == 40 + WINDOW
    assert run(riccati_watch(), f, [3e-3] * n, [2.0] * n) is None
    lam = [2.0] * n
    lam[70] = 2.0 * MAX_ROW_MULTIPLIER
    assert run(riccati_watch(), f, [3e-3] * n, lam) == run(StallWatch(max_row_multiplier=MAX_ROW_MULTIPLIER, flat=False),
                                                             f, [3e-3] * n, lam) == 70
    high = [0.5] * 30 + [2.0 * INFEASIBLE_FLOOR] * (n - 30)
    assert run(riccati_watch(), f, high, [2.0] * n) == run(StallWatch(), f, high, [2.0] * n) == 30 + WINDOW


def test_a_converging_riccati_solve_that_the_flat_rule_stopped() -> None:
    """The recorded iterates of a Riccati Problem 3 that converged at iteration 249 (pick_up at
    10 Hz, no acceleration cost): flat for the 50 iterations up to 150 (a range of 8.1e-6, the
    rows violated by 2e-3 and more), which the default watch calls a stall there; the Riccati
    solver's watch lets it run to its end, where the objective is the optimum's to 1e-6 and
    the violation 5e-6."""
    data = json.loads((Path(__file__).parent / "data" / "riccati_pick_up_10hz_iterates.json").read_text())
    f, violation, lam = (list(c) for c in zip(*data["iterates"]))
    watch = StallWatch()
    assert run(watch, f, violation, lam) == 150
    assert "moved by 8.1e-06" in watch.reason and "at least 2.0e-03" in watch.reason
    assert run(riccati_watch(), f, violation, lam) is None
    assert len(f) == 249 and f[-1] == pytest.approx(-54.851915, abs=1e-6) and violation[-1] < 1e-5


def test_the_reason_stays_once_given() -> None:
    """A stall at iteration 0 is reported with its multiplier and iteration, and the same
    reason is returned for every later iterate (however healthy) while the count goes on."""
    watch = StallWatch()
    first = watch.update(0.0, 0.0, 2.0 * MAX_ROW_MULTIPLIER)
    assert first == "stalled: the largest row multiplier is 2.0e+07 (> 1e+07) at iteration 0"
    assert watch.update(-1.0, 0.0, 1.0) == first
    assert watch.update(-2.0, 0.0, 1.0) == first and watch.iteration == 2


@pytest.fixture(scope="module")
def small_problem1():  # noqa: ANN201
    from roloma import load_robot
    from roloma.nlp.problem1 import build_problem1
    from roloma.symbolic import SymbolicDynamics
    from roloma.task import preset_task

    robot = load_robot()
    return build_problem1(preset_task("wheel", rate_hz=5.0), robot, sym=SymbolicDynamics(robot))


@pytest.mark.parametrize("solver, module, maker", [("ipopt", "roloma.solve.ipopt", "StallWatch"),
                                                   ("riccati", "roloma.solve.riccati_ip", "riccati_watch")])
def test_the_solver_is_stopped_by_the_watch_and_reports_why(small_problem1, monkeypatch, solver, module,
                                                            maker) -> None:  # noqa: ANN001
    """A real run (a small Problem 1) of IPOPT and of the Riccati interior point with a watch
    whose multiplier limit any iterate exceeds: the solver stops after the first iterate that
    shows it and the solution is a failure named ``Stalled`` with the rule's reason."""
    import importlib

    from roloma.solve import SolverOptions, SolveStatus, solve
    from roloma.solve.stall import STALLED

    monkeypatch.setattr(importlib.import_module(module), maker, lambda: StallWatch(max_row_multiplier=1e-12))
    sol = solve(small_problem1, SolverOptions(solver=solver, stop_on_stall=True, fallback=False))
    assert sol.status is SolveStatus.FAILED and sol.solver_status == STALLED
    assert sol.iterations <= 2 and "stalled: the largest row multiplier" in sol.reason
    assert math.isfinite(sol.objective) and np.all(np.isfinite(sol.x))
    free = solve(small_problem1, SolverOptions(solver=solver))  # without the watch the same problem converges
    assert free.success and free.iterations > 5


def test_the_riccati_watch_sees_the_unscaled_objective_and_multipliers(small_problem1, monkeypatch) -> None:  # noqa: ANN001
    """The Riccati interior point scales the problem (gradient-based: the inverse-dynamics rows
    and the objective); its watch gets what IPOPT's callback gets, the unscaled objective,
    violation and largest row multiplier: at the last iterate of a run stopped by the
    iteration limit they are the returned solution's objective, violation and ``max |lam_g|``."""
    from roloma.solve import SolverOptions, solve
    from roloma.solve import riccati_ip

    seen: list[tuple[float, float, float]] = []

    class Recorder(StallWatch):
        def update(self, objective: float, violation: float, max_row_multiplier: float) -> str | None:
            seen.append((objective, violation, max_row_multiplier))
            return None

    monkeypatch.setattr(riccati_ip, "riccati_watch", Recorder)
    sol = solve(small_problem1, SolverOptions(solver="riccati", stop_on_stall=True, max_iter=6, fallback=False))
    assert len(seen) == 7 and not sol.success
    objective, violation, lam = seen[-1]
    assert objective == pytest.approx(sol.objective, rel=1e-12)
    assert violation == pytest.approx(max(v for v in sol.violations.values()), rel=1e-9)
    assert lam == pytest.approx(float(np.max(np.abs(sol.lam_g))), rel=1e-12) and lam > 1.0


def test_the_convergence_table_names_each_attempt_with_its_iterations() -> None:
    """``roloma bench --convergence``'s line of a cell the fallback solved lists its attempts."""
    from roloma.benchmarks.convergence import format_convergence

    row = {"cell": "anymal_kinova/wheel @ 10 Hz, smoothness 0.01", "success": True, "iterations": 47,
           "solve_s": 9.0, "p1_iterations": 19, "p1_solve_s": 0.6, "solver_status": "Solve_Succeeded",
           "attempts": [{"solver": "ipopt", "solver_status": "Stalled", "iterations": 11},
                        {"solver": "ipopt+cap", "solver_status": "Solve_Succeeded", "iterations": 36}]}
    text = format_convergence({"solver": {"name": "ipopt", "max_iter": 500, "max_wall_time_s": 600.0, "fallback": True},
                               "cells": [row], "certified": 1, "total": 1})
    assert "Solve_Succeeded (ipopt Stalled 11 it -> ipopt+cap Solve_Succeeded 36 it)" in text
    assert "certified: 1 of 1 cells (100 %)" in text

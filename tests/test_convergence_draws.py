"""The convergence matrix's draws (``roloma bench --convergence --draws N``): each cell's
Problem 3 planned again from its Problem 1 plan perturbed at rounding's size. The perturbation
is what it says (relative, seeded, zeros kept, the plan given left alone); a draw of a cell
with the acceleration cost reaches the unperturbed plan's optimum (a rounding-level start
changes nothing there); the table counts each cell's certified runs."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from roloma.benchmarks.convergence import (PERTURBED_FIELDS, START_NOISE, Cell, format_convergence, perturbed,
                                           run_cell)
from roloma.planning import PlanOptions, plan
from roloma.solve import SolverOptions
from roloma.task import preset_task


@pytest.fixture(scope="module")
def lifted_plan(robot, sym):  # noqa: ANN001, ANN201
    """A Problem 1 plan with a swing foot (its forces exactly zero while lifted)."""
    task = replace(preset_task("hind_foot_lift", rate_hz=5.0), objective="baseline")
    result = plan(task, robot, PlanOptions(problem=1), sym=sym)
    assert result.success, result.failure_reason()
    return result


def test_perturbed_plan_is_scaled_entrywise_at_rounding_size(lifted_plan) -> None:
    before = {name: getattr(lifted_plan.trajectory, name).copy() for name in PERTURBED_FIELDS}
    a, a_again, b = perturbed(lifted_plan, 1), perturbed(lifted_plan, 1), perturbed(lifted_plan, 2)
    for name in PERTURBED_FIELDS:
        x, y = before[name], getattr(a.trajectory, name)
        np.testing.assert_array_equal(getattr(lifted_plan.trajectory, name), x)  # the given plan is unchanged
        np.testing.assert_array_equal(getattr(a_again.trajectory, name), y)  # seeded
        assert not np.array_equal(getattr(b.trajectory, name), y)  # another seed, another draw
        nonzero = x != 0.0
        rel = np.abs(y[nonzero] / x[nonzero] - 1.0)
        assert 0.0 < rel.max() <= 8.0 * START_NOISE and rel.mean() < 2.0 * START_NOISE, (name, rel.max())
        np.testing.assert_array_equal(y[~nonzero], 0.0)
    assert np.count_nonzero(before["contact_forces"] == 0.0) > 0  # the lifted foot's forces stayed zero
    assert a.solution is lifted_plan.solution and a.trajectory.t is lifted_plan.trajectory.t


def test_a_draw_of_a_smoothed_cell_reaches_the_same_plan(robot, sym) -> None:
    """The wheel at 5 Hz with the acceleration cost 0.01, once plain and once from a perturbed
    Problem 1 plan: both certified, the draw's objective and weakest-knot SUF those of the plain
    plan to 1e-6 (relative)."""
    cell = Cell(robot="anymal_kinova", task="wheel", rate_hz=5.0, smoothness=0.01)
    row = run_cell(cell, SolverOptions(max_iter=300), {"anymal_kinova": (robot, sym)}, draws=1)
    assert row["success"], row["reason"]
    (draw,) = row["draws"]
    assert draw["success"]
    assert draw["objective"] == pytest.approx(row["objective"], rel=1e-6)
    assert draw["suf_min_N"] == pytest.approx(row["suf_min_N"], rel=1e-6)


def test_the_table_counts_each_cells_certified_runs() -> None:
    def outcome(ok: bool, it: int, obj: float, suf: float) -> dict:
        return {"success": ok, "iterations": it, "objective": obj, "suf_min_N": suf, "suf_mean_N": suf + 5.0}

    cells = [
        {"cell": "a", "success": True, "iterations": 70, "solve_s": 1.0, "p1_iterations": 20, "p1_solve_s": 0.5,
         "objective": -10.0, "suf_min_N": 50.0, "suf_mean_N": 55.0, "solver_status": "Solve_Succeeded",
         "draws": [outcome(True, 90, -10.5, 48.0), outcome(False, 250, -9.0, 40.0)]},
        {"cell": "b", "success": False, "iterations": 150, "solve_s": 2.0, "p1_iterations": 26, "p1_solve_s": 0.7,
         "objective": -5.0, "suf_min_N": 30.0, "suf_mean_N": 35.0, "solver_status": "Stalled",
         "draws": [outcome(True, 190, -5.5, 31.0), outcome(True, 188, -5.5, 31.0)]},
    ]
    res = {"solver": {"name": "auto", "max_iter": 500, "max_wall_time_s": 600.0, "fallback": True},
           "cells": cells, "certified": 1, "total": 2, "draws": 2, "start_noise": START_NOISE}
    text = format_convergence(res)
    lines = {line.split()[0]: line for line in text.splitlines()[-3:-1]}
    assert "2 of 3" in lines["a"] and "it 70-90" in lines["a"] and "SUF min 48.00-50.00" in lines["a"]
    assert "2 of 3" in lines["b"] and "it 188-190" in lines["b"]  # the cell's own run failed, its draws did not
    assert text.splitlines()[-1].strip() == "certified runs: 4 of 6 (67 %)"
    assert "certified: 1 of 2 cells" in text  # the matrix's count stays the unperturbed runs'

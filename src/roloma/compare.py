"""Baseline (Problem 1) vs proposed (Problem 3) on one task, as in the paper's Section V-C."""

from __future__ import annotations

import json
from dataclasses import dataclass, replace
from importlib import resources

import numpy as np

from .nlp.problem import SolverOptions
from .planner import PlanResult, plan
from .robot import Robot, load_robot
from .suf import analyze_trajectory
from .symbolic import SymbolicDynamics
from .task import Task


def paper_tables() -> dict:
    """The paper's Tables I and II and SUF figures (package data)."""
    return json.loads(resources.files("roloma").joinpath("paper_tables.json").read_text())


@dataclass
class Comparison:
    """Both plans and their SUF per interval [N]: ``rho`` (the paper's bound) and ``exact``."""

    task: Task
    baseline: PlanResult
    proposed: PlanResult
    rho: dict[str, np.ndarray]
    exact: dict[str, np.ndarray]

    @property
    def mean_increase_percent(self) -> float:
        return float(100.0 * (np.nanmean(self.rho["proposed"]) / np.nanmean(self.rho["baseline"]) - 1.0))

    def format_table(self) -> str:
        paper = paper_tables()["suf_newton"].get(self.task.name, {})
        lines = [f"task {self.task.name} at {self.task.rate_hz:g} Hz: baseline (Problem 1) vs proposed (Problem 3)",
                 f"  {'':<10} {'status':<22} {'iter':>5} {'solve [s]':>9} {'cert':>5}  "
                 f"{'rho min/mean/max [N]':>24}  {'exact min/mean [N]':>19}  paper rho [N]"]
        for name, res in (("baseline", self.baseline), ("proposed", self.proposed)):
            r, e = self.rho[name], self.exact[name]
            pr = paper.get(name)
            lines.append(
                f"  {name:<10} {res.solution.status[:22]:<22} {res.solution.iterations:>5} "
                f"{res.solution.solve_time_s:>9.2f} {'pass' if res.certificate.passed else 'FAIL':>5}  "
                f"{np.nanmin(r):>7.1f} {np.nanmean(r):>7.1f} {np.nanmax(r):>7.1f}  "
                f"{_min_mean(e)}  {pr if pr else '-'}"
            )
        below = int(np.sum(self.rho["proposed"] < self.rho["baseline"] - 1e-6))
        paper_inc = paper.get("mean_increase_percent")
        lines.append(f"  mean SUF increase: {self.mean_increase_percent:+.1f} % (paper: "
                     f"{f'+{paper_inc} %' if paper_inc else '-'}); knots where proposed < baseline: {below}")
        return "\n".join(lines)


def _min_mean(values: np.ndarray) -> str:
    """``min mean`` of the finite values, or dashes if there are none (not computed)."""
    finite = np.asarray(values, dtype=float)
    finite = finite[np.isfinite(finite)]
    if finite.size == 0:
        return f"{'-':>9} {'-':>8}"
    return f"{finite.min():>9.1f} {finite.mean():>8.1f}"


def compare(task: Task, robot: Robot | None = None, options: SolverOptions | None = None,
            exact: bool = True, suf_objective: str = "sum", smoothness: float | None = None) -> Comparison:
    """Plan ``task`` with the baseline cost and with Problem 3 (warm-started from the former);
    analyse both with the per-knot SOCPs (and the exact worst-case force)."""
    robot = robot or load_robot(task.robot)
    sym = SymbolicDynamics(robot)
    baseline = plan(replace(task, objective="baseline"), robot, problem=1, options=options, sym=sym)
    proposed = plan(task, robot, problem=3, options=options, sym=sym, baseline=baseline, suf_objective=suf_objective,
                    smoothness=smoothness)
    rho, ex = {}, {}
    for name, res in (("baseline", baseline), ("proposed", proposed)):
        n = res.trajectory.t.shape[0] - 1
        if not res.success:
            rho[name] = ex[name] = np.full(n, np.nan)
            continue
        analysis = analyze_trajectory(robot, res.trajectory, exact=exact)
        fs = analysis.frames[robot.hand]
        rho[name] = fs.rho
        ex[name] = fs.exact if fs.exact is not None else np.full(n, np.nan)
        res.trajectory.extras.update(analysis.to_extras())
    return Comparison(task, baseline, proposed, rho, ex)

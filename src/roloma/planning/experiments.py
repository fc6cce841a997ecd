"""Experiments of the paper built from :func:`~roloma.planning.pipeline.plan`: baseline (Problem 1)
vs proposed (Problem 3) on one task (Section V-C, :func:`compare`), and the three versions of
the foot-location experiment (Section VI, :func:`foot_experiment`)."""

from __future__ import annotations

import json
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from importlib import resources

import numpy as np
from numpy.typing import NDArray

from ..robot import Robot, load_robot
from ..suf import SufAnalysis, analyze_trajectory
from ..symbolic import SymbolicDynamics
from ..task import Task
from .options import PlanOptions
from .pipeline import plan
from .result import PlanResult

#: The two plans of a comparison, in order.
COMPARED = ("baseline", "proposed")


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
    analyses: dict[str, SufAnalysis | None] = field(default_factory=dict)

    @property
    def mean_increase_percent(self) -> float:
        """Mean SUF of the proposed plan over the baseline's, in percent; NaN unless both plans
        succeeded and have a finite SUF."""
        base, prop = (_finite(self.rho[name]) for name in COMPARED)
        if base.size == 0 or prop.size == 0 or base.mean() == 0:
            return float("nan")
        return float(100.0 * (prop.mean() / base.mean() - 1.0))

    def format_table(self) -> str:
        """One row per plan (status, iterations, solve time, certificate, SUF min/mean/max [N],
        exact min/mean [N], the paper's value); a plan that failed is one line
        ``no <name> plan: <reason>``, with no SUF figures."""
        paper = paper_tables()["suf_newton"].get(self.task.name, {})
        lines = [f"task {self.task.name} at {self.task.rate_hz:g} Hz: baseline (Problem 1) vs proposed (Problem 3)",
                 f"  {'':<10} {'status':<22} {'iter':>5} {'solve [s]':>9} {'cert':>5}  "
                 f"{'rho min/mean/max [N]':>24}  {'exact min/mean [N]':>19}  paper rho [N]"]
        for name, res in zip(COMPARED, (self.baseline, self.proposed)):
            r, e = _finite(self.rho[name]), self.exact[name]
            if not res.success or r.size == 0:
                lines.append(f"  no {name} plan: {res.failure_reason() if not res.success else 'no SUF computed'}")
                continue
            pr = paper.get(name)
            lines.append(
                f"  {name:<10} {res.solution.solver_status[:22]:<22} {res.solution.iterations:>5} "
                f"{res.solution.solve_time_s:>9.2f} {'pass' if res.certificate.passed else 'FAIL':>5}  "
                f"{r.min():>7.1f} {r.mean():>7.1f} {r.max():>7.1f}  "
                f"{_min_mean(e)}  {pr if pr else '-'}"
            )
        increase = self.mean_increase_percent
        if np.isfinite(increase):
            below = int(np.sum(self.rho["proposed"] < self.rho["baseline"] - 1e-6))
            paper_inc = paper.get("mean_increase_percent")
            lines.append(f"  mean SUF increase: {increase:+.1f} % (paper: "
                         f"{f'+{paper_inc} %' if paper_inc else '-'}); knots where proposed < baseline: {below}")
        return "\n".join(lines)

    def as_summary(self) -> dict:
        """A JSON-ready summary (``roloma compare --json``): each plan's summary
        (:meth:`PlanResult.as_summary`) with its SUF and exact statistics [N], and the mean SUF
        increase [%] (None unless both plans succeeded)."""
        from ..suf.results import suf_stats

        plans = {}
        for name, res in zip(COMPARED, (self.baseline, self.proposed)):
            plans[name] = res.as_summary()
            plans[name]["suf"] = suf_stats(self.rho[name])
            plans[name]["exact"] = suf_stats(self.exact[name])
        increase = self.mean_increase_percent
        return {"task": self.task.name, "rate_hz": self.task.rate_hz, "plans": plans,
                "mean_increase_percent": increase if np.isfinite(increase) else None}


def _finite(values: np.ndarray) -> np.ndarray:
    """The finite entries of ``values`` (a flat float array; empty if none)."""
    arr = np.asarray(values, dtype=float).ravel()
    return arr[np.isfinite(arr)]


def _min_mean(values: np.ndarray) -> str:
    """``min mean`` of the finite values, or dashes if there are none (not computed)."""
    finite = np.asarray(values, dtype=float)
    finite = finite[np.isfinite(finite)]
    if finite.size == 0:
        return f"{'-':>9} {'-':>8}"
    return f"{finite.min():>9.1f} {finite.mean():>8.1f}"


def compare(task: Task, robot: Robot | None = None, options: PlanOptions | None = None,
            exact: bool = True, leg_faults: bool = False,
            on_plan: Callable[[str, PlanResult], None] | None = None) -> Comparison:
    """Plan ``task`` with the baseline cost and with Problem 3 (``options``, whose ``problem`` is
    ignored; warm-started from the former); analyse both with the per-knot SOCPs (and the exact
    worst-case force, the leg faults), and store the analysis in each trajectory.
    ``on_plan(name, result)`` is called after each plan (for progress); a failed baseline is
    still followed by a (failed) Problem 3 result."""
    options = replace(options or PlanOptions(), problem=3)
    options.check_task(task)  # Problem 3's options, before the baseline is solved
    robot = robot or load_robot(task.robot)
    sym = SymbolicDynamics(robot)
    baseline = plan(replace(task, objective="baseline"), robot, options.baseline(), sym=sym)
    if on_plan is not None:
        on_plan(COMPARED[0], baseline)
    proposed = plan(task, robot, options, sym=sym, baseline=baseline)
    if on_plan is not None:
        on_plan(COMPARED[1], proposed)
    rho, ex, analyses = {}, {}, {}
    for name, res in zip(COMPARED, (baseline, proposed)):
        n = res.trajectory.t.shape[0] - 1
        if not res.success:
            rho[name] = ex[name] = np.full(n, np.nan)
            analyses[name] = None
            continue
        analysis = analyze_trajectory(robot, res.trajectory, exact=exact, leg_faults=leg_faults)
        fs = analysis.frames[robot.hand]
        rho[name] = fs.rho
        ex[name] = fs.exact if fs.exact is not None else np.full(n, np.nan)
        analyses[name] = analysis
        res.trajectory.extras.update(analysis.to_extras())
    return Comparison(task, baseline, proposed, rho, ex, analyses)


@dataclass
class FootExperiment:
    """The three versions of the reach experiment and their SUF per interval [N]."""

    nominal: PlanResult
    baseline: PlanResult
    proposed: PlanResult
    rho: dict[str, NDArray[np.float64]]

    def format(self) -> str:
        lines = ["foot location experiment (paper: nominal 58 N, baseline 57 N, proposed 76 N)"]
        for name in ("nominal", "baseline", "proposed"):
            res, r = getattr(self, name), self.rho[name]
            lines.append(f"  {name:<9} {'success' if res.success else 'FAILURE':<8} {res.solution.iterations:>4} it "
                         f"{res.solution.solve_time_s:7.2f} s  SUF min/mean/max {np.nanmin(r):5.1f} {np.nanmean(r):5.1f} "
                         f"{np.nanmax(r):5.1f} N  (hold: {r[-1]:5.1f} N)")
        return "\n".join(lines)


def foot_experiment(task: Task, robot: Robot, box_m: float = 0.15, options: PlanOptions | None = None,
                    sym: SymbolicDynamics | None = None) -> FootExperiment:
    """Nominal (legs fixed, feasibility), baseline (feet free, minimum torques and forces) and
    proposed (feet free, maximum SUF, Problem 3) plans of ``task``, analysed with the SOCPs.
    ``options``: Problem 3's options (``problem`` and ``fix_legs`` are set here)."""
    sym = sym or SymbolicDynamics(robot)
    options = options or PlanOptions()
    p1 = replace(options, problem=1, fix_legs=False)
    nominal = plan(replace(task, objective="feasibility", foot_box_m=0.0), robot, replace(p1, fix_legs=True), sym=sym)
    free = replace(task, foot_box_m=box_m)
    baseline = plan(replace(free, objective="baseline"), robot, p1, sym=sym)
    proposed = plan(free, robot, replace(options, problem=3, fix_legs=False), sym=sym, baseline=baseline)
    rho = {}
    for name, res in (("nominal", nominal), ("baseline", baseline), ("proposed", proposed)):
        n = res.trajectory.t.shape[0] - 1
        rho[name] = (analyze_trajectory(robot, res.trajectory).frames[robot.hand].rho if res.success
                     else np.full(n, np.nan))
    return FootExperiment(nominal, baseline, proposed, rho)

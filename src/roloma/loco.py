"""Foot location optimization (paper Section VI): plans whose stance locations are decision
variables, certified against the locations the solver chose, and the paper's three versions
of the reach experiment (nominal, baseline, proposed).

A task with ``foot_box_m > 0`` gets a stage-independent component ``feet_xy`` (the xy [m] of
every stance phase, flat ground) boxed around the given positions; the stance constraints use
it (:func:`roloma.nlp.blocks.add_contacts`). :func:`plan_with_feet` solves such a task and
re-checks it against the chosen locations; :func:`roloma.planner.plan` sends such tasks here.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, replace

import numpy as np
import pinocchio as pin
from numpy.typing import NDArray

from .nlp.blocks import FOOT_XY
from .nlp.problem import Problem, Solution, SolverOptions
from .nlp.problem1 import build_problem1
from .nlp.problem3 import build_problem3
from .nlp.scenario import Scenario
from .planner import PlanResult, solve_or_report, to_trajectory
from .robot import Robot
from .robust import SUF_MATCH_RTOL, warm_start
from .suf import analyze_trajectory
from .symbolic import SymbolicDynamics
from .task import Task


def chosen_foot_targets(problem: Problem, x: NDArray[np.float64]) -> NDArray[np.float64]:
    """Stance targets (M, n_feet, 3) [m] at the solver's foot locations (z = 0), NaN in swing."""
    sc: Scenario = problem.meta["scenario"]
    xy = x[problem.layout.global_indices(FOOT_XY)].reshape(-1, 2)
    phases = sc.stance_phases()
    out = np.full(sc.foot_targets.shape, np.nan)
    stance = phases >= 0
    out[stance] = np.column_stack([xy[phases[stance]], np.zeros(int(stance.sum()))])
    return out


def _finish(problem: Problem, solution: Solution, number: int) -> PlanResult:
    """Certify ``solution`` against the locations it chose (and their box)."""
    if problem.layout.has_global(FOOT_XY):
        sc = problem.meta["scenario"]
        problem.meta["scenario_given"] = sc
        problem.meta["scenario"] = replace(sc, foot_targets=chosen_foot_targets(problem, solution.x))
    traj, cert = to_trajectory(problem, solution, number)
    if problem.layout.has_global(FOOT_XY):
        ig = problem.layout.global_indices(FOOT_XY)
        xy = solution.x[ig]
        box = float(np.max(np.maximum(problem.lbx[ig] - xy, xy - problem.ubx[ig]), initial=0.0))
        cert.add("feet/box", max(box, 0.0), 1e-6, "[m]")
        traj.extras[f"{FOOT_XY}"] = xy.reshape(-1, 2)
        traj.certificate = cert.as_dict()
        traj.success = bool(solution.success and cert.passed)
    return PlanResult(traj, solution, cert, problem)


def leg_joints(robot: Robot) -> NDArray[np.int64]:
    """Indices (into the joint vector) of the joints that carry the feet."""
    model = robot.model
    out: set[int] = set()
    for foot in robot.feet:
        for j in model.supports[model.frames[robot.frame_id(foot)].parentJoint]:
            if j > 1:  # 0: universe, 1: the free flyer
                out.add(model.joints[j].idx_q - 7)
    return np.array(sorted(out), dtype=np.int64)


def plan_with_feet(
    task: Task,
    robot: Robot,
    problem: int = 1,
    options: SolverOptions | None = None,
    sym: SymbolicDynamics | None = None,
    baseline: PlanResult | None = None,
    fix_legs: bool = False,
    smoothness: float | None = None,
) -> PlanResult:
    """Plan ``task`` (its ``foot_box_m`` > 0 makes the feet free) with Problem 1 or with
    Problem 3 warm-started from ``baseline`` (a Problem 1 plan of the same task, solved here if
    None). ``fix_legs``: the leg joints stay at their angles of the initial configuration (the
    paper's *nominal* version: only the arm moves). ``smoothness``: Problem 3's acceleration
    cost weight (default :data:`roloma.nlp.problem3.SMOOTHNESS`)."""
    sym = sym or SymbolicDynamics(robot)
    t0 = time.perf_counter()
    if problem == 1:
        p = build_problem1(task, robot, sym=sym)
        if fix_legs:
            legs = leg_joints(robot)
            q0 = p.meta["scenario"].q_init
            for k in range(p.layout.n_stages + 1):
                iq = p.layout.indices("q", k)[robot.layout.joints][legs]
                p.fix(iq, q0[robot.layout.joints][legs])
        p.build_time_s = time.perf_counter() - t0
        solution = solve_or_report(p, options)
        solution.sizes = p.sizes()
        return _finish(p, solution, 1)
    if baseline is None:
        baseline = plan_with_feet(replace(task, objective="baseline"), robot, 1, options, sym)
    if not baseline.success:
        return baseline
    frame = robot.hand
    warm = warm_start(robot, baseline.trajectory, frame)
    p = build_problem3(task, robot, warm, sym=sym, frame=frame, smoothness=smoothness)
    if p.layout.has_global(FOOT_XY):
        p.x0[p.layout.global_indices(FOOT_XY)] = baseline.solution.x[baseline.problem.layout.global_indices(FOOT_XY)]
    p.build_time_s = time.perf_counter() - t0
    solution = solve_or_report(p, options)
    solution.sizes = p.sizes()
    result = _finish(p, solution, 3)
    rho_socp = analyze_trajectory(robot, result.trajectory, frames=[frame]).frames[frame].rho
    rho_nlp = p.layout.unpack(solution.x)["rho"].ravel()
    ok = np.isfinite(rho_socp)
    mismatch = float(np.max(np.abs(rho_socp - rho_nlp)[ok] / np.maximum(rho_socp[ok], 1.0), initial=0.0)) if ok.all() else float("inf")
    result.certificate.add("suf/rho vs SOCP", mismatch, SUF_MATCH_RTOL, "[relative]")
    result.trajectory.certificate = result.certificate.as_dict()
    result.trajectory.success = bool(solution.success and result.certificate.passed)
    return result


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


def foot_experiment(task: Task, robot: Robot, box_m: float = 0.15, options: SolverOptions | None = None,
                    sym: SymbolicDynamics | None = None) -> FootExperiment:
    """Nominal (legs fixed, feasibility), baseline (feet free, minimum torques and forces) and
    proposed (feet free, maximum SUF, Problem 3) plans of ``task``, analysed with the SOCPs."""
    sym = sym or SymbolicDynamics(robot)
    nominal = plan_with_feet(replace(task, objective="feasibility", foot_box_m=0.0), robot, 1, options, sym, fix_legs=True)
    free = replace(task, foot_box_m=box_m)
    baseline = plan_with_feet(replace(free, objective="baseline"), robot, 1, options, sym)
    proposed = plan_with_feet(free, robot, 3, options, sym, baseline=baseline)
    rho = {}
    for name, res in (("nominal", nominal), ("baseline", baseline), ("proposed", proposed)):
        n = res.trajectory.t.shape[0] - 1
        rho[name] = (analyze_trajectory(robot, res.trajectory).frames[robot.hand].rho if res.success
                     else np.full(n, np.nan))
    return FootExperiment(nominal, baseline, proposed, rho)

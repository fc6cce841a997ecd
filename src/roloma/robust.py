"""Robust planning (NLP Problem 3) with its extended certificate, and baseline-vs-robust
comparisons."""

from __future__ import annotations

import time
from dataclasses import dataclass, replace

import numpy as np

from .nlp.guess import Guess
from .nlp.problem import Solution, SolverOptions
from .nlp.problem3 import WarmStart, build_problem3
from .planner import PlanResult, solve_or_report, plan, to_trajectory
from .robot import Robot
from .suf import analyze_trajectory
from .symbolic import SymbolicDynamics
from .task import Task
from .trajectory import Trajectory

#: The optimizer's rho must match the exact per-knot SOCP's to this relative tolerance.
SUF_MATCH_RTOL = 1e-3


def warm_start(robot: Robot, traj: Trajectory, frame: str) -> WarmStart:
    """Problem 3's start: the trajectory plus its per-interval SUF and gains (SOCPs)."""
    analysis = analyze_trajectory(robot, traj, frames=[frame])
    fs = analysis.frames[frame]
    guess = Guess(q=traj.q, v=traj.v, tau=traj.tau, lam=traj.contact_forces)
    return WarmStart(guess=guess, rho=fs.rho, Kb_lambda=fs.Kb_lambda)


def plan_robust(
    task: Task,
    robot: Robot,
    options: SolverOptions | None = None,
    sym: SymbolicDynamics | None = None,
    baseline: PlanResult | None = None,
    frame: str | None = None,
    objective: str = "sum",
    smoothness: float | None = None,
) -> PlanResult:
    """Problem 3 warm-started from Problem 1 (``baseline``; solved here with the baseline cost
    if not given) and Problem 2. The result's certificate is Problem 1's plus
    ``suf/rho vs SOCP``: the relative difference between the optimizer's rho and the rho of
    the exact per-knot SOCPs recomputed on the result (the SOCP's rho is what is stored).
    ``objective``: ``"sum"`` (the paper's) or ``"min"``; ``smoothness``: the acceleration
    cost's weight (default :data:`~roloma.nlp.problem3.SMOOTHNESS`; see :func:`build_problem3`)."""
    sym = sym or SymbolicDynamics(robot)
    frame = frame or robot.hand
    if baseline is None:
        baseline = plan(replace(task, objective="baseline"), robot, problem=1, options=options, sym=sym)
    if not baseline.success:
        baseline.solution.status = f"warm start failed (Problem 1: {baseline.solution.status})"
        return baseline
    t0 = time.perf_counter()
    warm = warm_start(robot, baseline.trajectory, frame)
    prob = build_problem3(task, robot, warm, sym=sym, frame=frame, objective=objective, smoothness=smoothness)
    prob.build_time_s = time.perf_counter() - t0
    solution: Solution = solve_or_report(prob, options)
    solution.sizes = prob.sizes()
    traj, cert = to_trajectory(prob, solution, 3)
    check = analyze_trajectory(robot, traj, frames=[frame])
    rho_socp = check.frames[frame].rho
    rho_nlp = prob.layout.unpack(solution.x)["rho"].ravel()
    ok = np.isfinite(rho_socp)
    mismatch = float(np.max(np.abs(rho_socp - rho_nlp)[ok] / np.maximum(rho_socp[ok], 1.0), initial=0.0))
    if not ok.all():
        mismatch = float("inf")
    cert.add("suf/rho vs SOCP", mismatch, SUF_MATCH_RTOL, "[relative]")
    traj.extras.update(check.to_extras())
    traj.extras[f"suf/{frame}/rho_optimizer"] = rho_nlp
    traj.certificate = cert.as_dict()
    traj.success = bool(solution.success and cert.passed)
    prob.meta["baseline"] = baseline
    return PlanResult(traj, solution, cert, prob)

"""The planning pipeline: task -> problem -> solver -> :func:`~roloma.planning.result.finish`.

:func:`plan` is the one entry point. Problem 1 is built and solved; Problem 3 first needs a
certified Problem 1 plan (``baseline``, solved here if not given) and its per-knot SUF
(Problem 2) as the warm start. A task with ``foot_box_m > 0`` has the foot locations as
decision variables; the same path plans it and certifies it against the locations chosen.
Solver failures are results (``success`` False, ``failure_reason()``), never exceptions.
"""

from __future__ import annotations

import sys
import time
from dataclasses import replace

import numpy as np

from ..margins import MARGIN_RANGES
from ..nlp.blocks import FOOT_XY
from ..nlp.guess import Guess
from ..nlp.problem import Problem
from ..nlp.problem1 import build_problem1
from ..nlp.problem3 import WarmStart, build_problem3
from ..robot import Robot, load_robot
from ..solve import Solution, not_run, solve
from ..suf import analyze_trajectory
from ..symbolic import SymbolicDynamics
from ..task import Task, task_to_text
from ..trajectory import Trajectory
from .feet import fix_leg_joints
from .options import PlanOptions, PlanOptionsError
from .result import PlanResult, finish
from .size import check_size
from .warm_duals import cone_multipliers

#: A hand target the initial guess's inverse kinematics misses by more than this [m] is
#: reported as unreachable without running the solver.
UNREACHABLE_M = 0.02


def solve_or_report(problem: Problem, options: PlanOptions) -> Solution:
    """Solve ``problem``, or report an unreachable hand target without running the solver."""
    miss = problem.guess_hand_error_m
    if miss > UNREACHABLE_M:
        where = problem.guess_hand_miss
        detail = where.describe() if where is not None else f"inverse kinematics misses a target by {miss:.3f} m"
        return not_run(problem, "Unreachable_Hand_Target", f"hand/position: {detail}")
    return solve(problem, options.solver)


def _announce(options: PlanOptions, text: str) -> None:
    """A stage line on stderr when the solver shows progress (``SolverOptions.progress``)."""
    if options.solver.progress:
        print(text, file=sys.stderr, flush=True)


def _guess(traj: Trajectory) -> Guess:
    """A trajectory as a start point of the transcription."""
    return Guess(q=traj.q, v=traj.v, tau=traj.tau, lam=traj.contact_forces)


def warm_start(robot: Robot, traj: Trajectory, frame: str | tuple[str, ...]) -> WarmStart:
    """Problem 3's start: the trajectory plus its per-interval SUF and gains (SOCPs) at
    ``frame`` (or at each of several frames, the first as ``rho``, the others as ``others``)."""
    frames = (frame,) if isinstance(frame, str) else tuple(frame)
    analysis = analyze_trajectory(robot, traj, frames=list(frames))
    fs = analysis.frames[frames[0]]
    others = tuple((analysis.frames[f].rho, analysis.frames[f].Kb_lambda) for f in frames[1:])
    return WarmStart(guess=_guess(traj), rho=fs.rho, Kb_lambda=fs.Kb_lambda, others=others)


def suf_frames(task: Task, robot: Robot, options: PlanOptions) -> tuple[tuple[str, float], ...]:
    """Where Problem 3 maximizes the SUF, with the weights: ``options.suf_frames``; else
    ``options.suf_frame``; else the hand and every other end effector the task gives targets
    to, each with weight 1 (one frame, the hand, for a one-handed task)."""
    if options.suf_frames:
        return options.suf_frames
    if options.suf_frame is not None:
        return ((options.suf_frame, 1.0),)
    return tuple((f, 1.0) for f in dict.fromkeys((robot.hand, *task.effector_frames)))


def as_planned(result: PlanResult, task: Task, options: PlanOptions) -> PlanResult:
    """``result`` (planned for ``options.planning_task(task)``) with its trajectory recording
    the true task and the friction margin: ``friction_coefficient`` stays the planned ``mu``
    (what the SUF, the certificate and the controllers' pyramids use), ``friction_margin`` and
    the task text give the ground's (:attr:`~roloma.trajectory.Trajectory.ground_friction_coefficient`);
    ``reach_margin`` and ``foot_tilt_deg`` are recorded too. At margins 0 the trajectory is left as
    :func:`~roloma.planning.result.finish` wrote it."""
    if options.friction_margin:
        resolved = replace(result.problem.scenario.task, friction_coefficient=task.friction_coefficient)
        result.trajectory.task_text = task_to_text(resolved)
        result.trajectory.friction_margin = options.friction_margin
    result.trajectory.reach_margin = options.reach_margin
    result.trajectory.foot_tilt_deg = options.foot_tilt_deg
    return result


def _problem1(task: Task, robot: Robot, options: PlanOptions, sym: SymbolicDynamics) -> PlanResult:
    t0 = time.perf_counter()
    prob = build_problem1(options.planning_task(task), robot, sym=sym, reach_margin=options.reach_margin,
                          foot_tilt_deg=options.foot_tilt_deg)
    if options.fix_legs:
        fix_leg_joints(prob)
    prob.build_time_s = time.perf_counter() - t0
    return as_planned(finish(prob, solve_or_report(prob, options), 1), task, options)


def _warm_start_failed(task: Task, robot: Robot, options: PlanOptions, sym: SymbolicDynamics,
                       baseline: PlanResult) -> PlanResult:
    """A failed Problem 3 result for a baseline that failed: Problem 3 built from the baseline's
    trajectory, not solved; the baseline is left as it is."""
    n_intervals = baseline.trajectory.t.shape[0] - 1
    zeros = (np.zeros(n_intervals), np.zeros((n_intervals, 3 * len(robot.feet), 3)))
    warm = WarmStart(guess=_guess(baseline.trajectory), rho=zeros[0], Kb_lambda=zeros[1],
                     others=(zeros,) * (len(suf_frames(task, robot, options)) - 1))
    prob = _build_problem3(task, robot, options, sym, warm, baseline)
    solution = not_run(prob, "Warm_Start_Failed",
                       f"the Problem 1 warm start failed: {baseline.failure_reason()}")
    return as_planned(finish(prob, solution, 3, baseline=baseline), task, options)


def _build_problem3(task: Task, robot: Robot, options: PlanOptions, sym: SymbolicDynamics, warm: WarmStart,
                    baseline: PlanResult) -> Problem:
    prob = build_problem3(options.planning_task(task), robot, warm, sym=sym, frames=suf_frames(task, robot, options),
                          regularization=options.regularization, cone_form=options.cone_form,
                          objective=options.suf_objective, smoothness=options.smoothness,
                          reach_margin=options.reach_margin, foot_tilt_deg=options.foot_tilt_deg)
    if prob.layout.has_global(FOOT_XY):  # start at the baseline's chosen foot locations
        ig = prob.layout.global_indices(FOOT_XY)
        prob.x0[ig] = baseline.solution.x[baseline.problem.layout.global_indices(FOOT_XY)]
    return prob


def _problem3(task: Task, robot: Robot, options: PlanOptions, sym: SymbolicDynamics,
              baseline: PlanResult | None) -> PlanResult:
    if baseline is None:
        _announce(options, "problem3: stage 1/3, Problem 1 with the baseline cost (Problem 3 starts from its plan)")
        baseline = _problem1(replace(task, objective="baseline"), robot, options.baseline(), sym)
    if not baseline.success:
        return _warm_start_failed(task, robot, options, sym, baseline)
    _announce(options, "problem3: stage 2/3, the per-knot SUF of that plan (Problem 2 SOCPs, the warm start); "
                       "stage 3/3, Problem 3")
    t0 = time.perf_counter()  # after the baseline: build time is the warm start and the build
    warm = warm_start(robot, baseline.trajectory, tuple(f for f, _ in suf_frames(task, robot, options)))
    prob = _build_problem3(task, robot, options, sym, warm, baseline)
    if options.solver.warm_start_duals:  # the SUF cone rows' multipliers from the SOCPs' duals
        prob.lam_g0 = cone_multipliers(prob, robot, baseline.trajectory)
    prob.build_time_s = time.perf_counter() - t0
    return as_planned(finish(prob, solve_or_report(prob, options), 3, baseline=baseline), task, options)


def plan(
    task: Task,
    robot: Robot | None = None,
    options: PlanOptions | None = None,
    *,
    sym: SymbolicDynamics | None = None,
    baseline: PlanResult | None = None,
) -> PlanResult:
    """Plan ``task`` as ``options`` say (default: Problem 1 with the default solver, the Riccati
    interior point; IPOPT for the Problem 1 a Problem 3 starts from, :mod:`roloma.solve.choice`).

    Args:
        robot: The robot (default: the one the task names).
        sym: Its symbolic dynamics, to share between plans (built here if None).
        baseline: For Problem 3, a certified Problem 1 plan of the same task to start from
            (solved here with the baseline cost if None).

    Raises :class:`~roloma.planning.options.PlanOptionsError` for options that do not apply to the
    task and :class:`~roloma.planning.size.PlanTooLarge` for a task above ``options.max_knots``,
    both before anything is built; never raises on solver failure: ``result.success`` is False and
    ``result.failure_reason()`` says why.
    """
    options = options or PlanOptions()
    options.check_task(task)
    check_size(task, options.problem, options.max_knots)  # before anything is built
    for name in MARGIN_RANGES if baseline is not None else ():  # the file records every margin
        planned, wanted = getattr(baseline.trajectory, name), getattr(options, name)
        if planned != wanted:
            raise PlanOptionsError(name, f"{wanted:g}, but the baseline given was planned with {planned:g}")
    robot = robot or load_robot(task.robot)
    for frame, _ in suf_frames(task, robot, options):
        robot.frame_id(frame)  # an unknown frame lists the valid ones
    sym = sym or SymbolicDynamics(robot)
    if options.problem == 1:
        return _problem1(task, robot, options, sym)
    return _problem3(task, robot, options, sym, baseline)

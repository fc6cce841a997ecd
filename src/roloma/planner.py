"""High-level planning: task -> problem -> IPOPT -> certificate -> :class:`Trajectory`."""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Any

import numpy as np

from .certificate import Certificate, certify
from .nlp.problem import Problem, Solution, SolverOptions, solve
from .nlp.scenario import Scenario
from .robot import Robot, load_robot
from .symbolic import SymbolicDynamics
from .task import Task, task_to_text
from .trajectory import Trajectory, urdf_sha256


#: A hand target the initial guess's inverse kinematics misses by more than this [m] is
#: reported as unreachable without running the solver.
UNREACHABLE_M = 0.02


@dataclass
class PlanResult:
    """A plan: the trajectory (``success`` only if solver and certificate agree), the solver's
    solution and the certificate."""

    trajectory: Trajectory
    solution: Solution
    certificate: Certificate
    problem: Problem

    @property
    def success(self) -> bool:
        return self.trajectory.success

    def summary(self) -> str:
        s = self.solution
        sz = s.sizes
        verdict = "success" if self.success else "FAILURE"
        lines = [
            f"{self.problem.name}, task {self.problem.meta['scenario'].task.name}: {verdict}",
            f"  IPOPT: {s.status}, {s.iterations} iterations, solve {s.solve_time_s:.2f} s, build {s.build_time_s:.2f} s",
        ]
        if sz is not None:
            lines.append(
                f"  sizes: {sz.variables} variables ({sz.free_variables} free), {sz.nonlinear_equalities} equalities, "
                f"{sz.linear_inequalities} linear inequalities, {sz.nonlinear_inequalities} nonlinear inequalities, "
                f"{sz.jacobian_nonzeros} Jacobian nonzeros, {sz.hessian_nonzeros} Hessian nonzeros"
            )
        if not self.success:
            lines.append("  reason: " + self.failure_reason())
        lines.append(self.certificate.format())
        return "\n".join(lines)

    def failure_reason(self) -> str:
        if not self.solution.success:
            return self.solution.failure_reason()
        cert = self.certificate
        worst = ", ".join(f"{n} ({v:.2e})" for n, v in cert.worst(3) if v > cert.tolerance_of(n))
        return f"the solver converged but the certificate failed: {worst}"


def certify_solution(problem: Problem, x: np.ndarray) -> tuple[dict[str, np.ndarray], Certificate]:
    """Unpack ``x`` and re-check it with Pinocchio (see :mod:`roloma.certificate`)."""
    sc: Scenario = problem.meta["scenario"]
    robot = sc.robot
    vals = problem.layout.unpack(x)
    lam = vals["lam"].reshape(-1, len(robot.feet), 3)
    cert = certify(
        robot, vals["q"], vals["v"], vals["tau"], lam, sc.task.dt_s, sc.schedule, sc.foot_targets,
        sc.normals, sc.task.friction_coefficient, sc.task.hand_force, sc.hand_targets, sc.clearances,
    )
    return vals, cert


def to_trajectory(problem: Problem, solution: Solution, problem_number: int) -> tuple[Trajectory, Certificate]:
    sc: Scenario = problem.meta["scenario"]
    robot = sc.robot
    vals, cert = certify_solution(problem, solution.x)
    N = sc.n_intervals
    solver: dict[str, Any] = {
        "status": solution.status,
        "success": solution.success,
        "iterations": solution.iterations,
        "solve_time_s": solution.solve_time_s,
        "build_time_s": solution.build_time_s,
        "objective": solution.objective,
        "sizes": solution.sizes.as_dict() if solution.sizes else {},
        "violations": solution.violations,
    }
    traj = Trajectory(
        t=sc.task.times,
        q=vals["q"],
        v=vals["v"],
        tau=vals["tau"],
        contact_forces=vals["lam"].reshape(N, len(robot.feet), 3),
        contact_schedule=sc.schedule,
        contact_normals=sc.normals,
        hand_force=np.tile(sc.task.hand_force, (N, 1)),
        foot_frames=robot.feet,
        hand_frame=robot.hand,
        joint_names=robot.joint_names,
        robot=robot.name,
        urdf_sha256=urdf_sha256(robot.urdf_path),
        friction_coefficient=sc.task.friction_coefficient,
        task_text=task_to_text(sc.task),
        problem=problem_number,
        solver=solver,
        certificate=cert.as_dict(),
        success=bool(solution.success and cert.passed),
    )
    return traj, cert


def solve_or_report(prob: Problem, options: SolverOptions | None) -> Solution:
    """Solve ``prob``, or report an unreachable hand target without running the solver."""
    reach = prob.meta.get("guess_hand_error_m", 0.0)
    if reach > UNREACHABLE_M:
        return Solution(
            success=False,
            status=f"Unreachable_Hand_Target (hand/position: inverse kinematics misses a target by {reach:.3f} m)",
            iterations=0, solve_time_s=0.0, build_time_s=prob.build_time_s, x=prob.x0,
            objective=float("nan"), violations=prob.violations(prob.x0),
        )
    return solve(prob, options)


def plan(
    task: Task,
    robot: Robot | None = None,
    problem: int = 1,
    options: SolverOptions | None = None,
    sym: SymbolicDynamics | None = None,
    baseline: PlanResult | None = None,
    suf_objective: str = "sum",
    smoothness: float | None = None,
) -> PlanResult:
    """Plan ``task`` with Problem 1, or with Problem 3 (``suf_objective``: ``"sum"``, the
    paper's, or ``"min"``, the smallest SUF over the trajectory) warm-started from Problem 1 (``baseline``,
    solved here if not given) and Problem 2; ``smoothness``: Problem 3's acceleration-cost
    weight (default :data:`roloma.nlp.problem3.SMOOTHNESS`). A task with ``foot_box_m > 0``
    (foot locations as decision variables) goes to :func:`roloma.loco.plan_with_feet`, which
    certifies the plan against the locations it chose. Never raises on solver failure:
    ``result.success`` is False and ``failure_reason()`` says why."""
    from .errors import RolomaError

    robot = robot or load_robot(task.robot)
    sym = sym or SymbolicDynamics(robot)
    if problem not in (1, 3):
        raise RolomaError(f"problem must be 1 or 3, got {problem}")
    if task.foot_box_m > 0:
        if problem == 3 and suf_objective != "sum":
            raise RolomaError(f"suf_objective {suf_objective!r} is not available with free foot locations "
                              f"(foot_box_m > 0); use 'sum'")
        from .loco import plan_with_feet

        return plan_with_feet(task, robot, problem=problem, options=options, sym=sym, baseline=baseline,
                              smoothness=smoothness)
    if problem == 3:
        from .robust import plan_robust

        return plan_robust(task, robot, options=options, sym=sym, baseline=baseline, objective=suf_objective,
                           smoothness=smoothness)
    from .nlp.problem1 import build_problem1

    t0 = time.perf_counter()
    prob = build_problem1(task, robot, sym=sym)
    prob.build_time_s = time.perf_counter() - t0
    solution = solve_or_report(prob, options)
    solution.sizes = prob.sizes()
    traj, cert = to_trajectory(prob, solution, 1)
    return PlanResult(traj, solution, cert, prob)

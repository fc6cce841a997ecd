"""A plan's result and the one finishing step every plan goes through.

:func:`finish` turns a :class:`~roloma.solve.Solution` of a :class:`~roloma.nlp.problem.Problem`
into a :class:`PlanResult`: it re-checks the solution with Pinocchio (the certificate, against
the foot locations the solver chose where they were free), adds the foot-box check and, for
Problem 3, the SUF check (the optimizer's rho against the exact per-knot SOCPs), stores the SUF
in the trajectory, and applies the success rule (:func:`verdict`). This is the only place where
a trajectory is declared a success.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..certificate import Certificate, certify
from ..nlp.blocks import FOOT_XY
from ..nlp.problem import Problem
from ..nlp.problem3 import suf_components
from ..nlp.scenario import Scenario
from ..solve import Solution, SolveStatus
from ..suf import analyze_trajectory
from ..task import task_to_text
from ..trajectory import Trajectory, urdf_sha256

#: The optimizer's rho must match the exact per-knot SOCP's to this relative tolerance.
SUF_MATCH_RTOL = 1e-3

#: The chosen foot locations must lie in their box to this tolerance [m].
FOOT_BOX_TOL_M = 1e-6

#: Relative SUF differences are taken against max(rho, this) [N], so that knots with a tiny SUF
#: do not blow the ratio up.
SUF_MATCH_FLOOR_N = 1.0


@dataclass
class PlanResult:
    """A plan: the trajectory (``success`` only if solver and certificate agree), the solver's
    solution, the certificate and the problem; for Problem 3, the Problem 1 plan it started
    from (``baseline``)."""

    trajectory: Trajectory
    solution: Solution
    certificate: Certificate
    problem: Problem
    baseline: PlanResult | None = None

    @property
    def success(self) -> bool:
        return self.trajectory.success

    def __repr__(self) -> str:
        """One line: problem, task, verdict, solver status and iterations, objective."""
        s = self.solution
        return (f"PlanResult({self.problem.name}, task {self.problem.scenario.task.name!r}, "
                f"{'success' if self.success else 'failure'}, {s.solver_status}, {s.iterations} iterations, "
                f"objective {s.objective:.6g})")

    def summary(self) -> str:
        s = self.solution
        sz = s.sizes
        verdict_word = "success" if self.success else "FAILURE"
        ran = s.status is not SolveStatus.NOT_RUN
        solver_line = (f"  solver ({s.stats.get('solver', 'ipopt')}): {s.solver_status}, {s.iterations} iterations, solve {s.solve_time_s:.2f} s, "
                       f"build {s.build_time_s:.2f} s" if ran else
                       f"  solver: not run ({s.solver_status}), build {s.build_time_s:.2f} s")
        lines = [f"{self.problem.name}, task {self.problem.scenario.task.name}: {verdict_word}", solver_line]
        if sz is not None:
            lines.append(
                f"  sizes: {sz.variables} variables ({sz.free_variables} free), {sz.nonlinear_equalities} equalities, "
                f"{sz.linear_inequalities} linear inequalities, {sz.nonlinear_inequalities} nonlinear inequalities, "
                f"{sz.jacobian_nonzeros} Jacobian nonzeros, {sz.hessian_nonzeros} Hessian nonzeros"
            )
        if not self.success:
            lines.append("  reason: " + self.failure_reason())
        if ran:  # the start point's certificate of a solve that did not run is noise
            lines.append(self.certificate.format())
        return "\n".join(lines)

    def as_summary(self) -> dict[str, Any]:
        """A JSON-ready summary (``roloma plan --json``): task, problem, verdict and reason, the
        plan's friction and reach margins and foot tilt bound, the solver's record (status, iterations, times [s], objective, sizes), the certificate
        (largest violation per group with units and tolerances) and, if stored, the SUF's
        min/mean/max [N] at the hand (``suf``) and at every frame the file stores a SUF for
        (``suf_frames``, by frame name; several end effectors)."""
        from ..suf.results import suf_stats

        extras = self.trajectory.extras
        rho = extras.get(f"suf/{self.trajectory.hand_frame}/rho")
        frames = {key[len("suf/"):-len("/rho")]: suf_stats(val) for key, val in sorted(extras.items())
                  if key.startswith("suf/") and key.endswith("/rho") and key.count("/") == 2}
        return {
            "task": self.problem.scenario.task.name,
            "problem": self.problem.name,
            "success": self.success,
            "reason": None if self.success else self.failure_reason(),
            "n_knots": self.trajectory.n_knots,
            "friction_margin": self.trajectory.friction_margin,
            "reach_margin": self.trajectory.reach_margin,
            "foot_tilt_deg": self.trajectory.foot_tilt_deg,
            "duration_s": float(self.trajectory.t[-1] - self.trajectory.t[0]),
            "solver": _solver_record(self.solution),
            "certificate": self.certificate.as_dict(),
            "suf": None if rho is None else suf_stats(rho),
            "suf_frames": frames,
        }

    def failure_reason(self) -> str:
        if not self.solution.success:
            return self.solution.failure_reason()
        cert = self.certificate
        worst = ", ".join(f"{n} ({v:.2e})" for n, v in cert.worst(3) if v > cert.tolerance_of(n))
        return f"the solver converged but the certificate failed: {worst}"


def verdict(solution: Solution, certificate: Certificate) -> bool:
    """The success rule: the solver converged **and** every certificate group passes."""
    return bool(solution.success and certificate.passed)


def chosen_foot_targets(problem: Problem, x: NDArray[np.float64]) -> NDArray[np.float64]:
    """Stance targets (M, n_feet, 3) [m] at the solver's foot locations (z = 0), NaN in swing."""
    return stance_targets(problem.scenario, x[problem.layout.global_indices(FOOT_XY)].reshape(-1, 2))


def stance_targets(sc: Scenario, xy: NDArray[np.float64]) -> NDArray[np.float64]:
    """Stance targets (M, n_feet, 3) [m] at the foot locations ``xy`` (one row per stance
    phase, in :meth:`~roloma.nlp.scenario.Scenario.stance_phases` order; z = 0), NaN in swing."""
    phases = sc.stance_phases()
    out = np.full(sc.foot_targets.shape, np.nan)
    stance = phases >= 0
    out[stance] = np.column_stack([xy[phases[stance]], np.zeros(int(stance.sum()))])
    return out


def certified_scenario(problem: Problem, x: NDArray[np.float64]) -> Scenario:
    """The scenario a solution is certified against: the problem's, with the foot locations
    the solver chose where they were decision variables."""
    if problem.layout.has_global(FOOT_XY):
        return replace(problem.scenario, foot_targets=chosen_foot_targets(problem, x))
    return problem.scenario


def certify_solution(problem: Problem, x: NDArray[np.float64]) -> tuple[dict[str, NDArray[np.float64]], Certificate]:
    """Unpack ``x`` and re-check it with Pinocchio (see :mod:`roloma.certificate`)."""
    sc = certified_scenario(problem, x)
    robot = sc.robot
    vals = problem.layout.unpack(x)
    lam = vals["lam"].reshape(-1, len(robot.feet), 3)
    cert = certify(
        robot, vals["q"], vals["v"], vals["tau"], lam, sc.task.dt_s, sc.schedule, sc.foot_targets,
        sc.normals, sc.task.friction_coefficient, sc.task.hand_force, sc.hand_targets, sc.clearances,
        reach=sc.reach, tilt=sc.tilt,
    )
    if problem.layout.has_global(FOOT_XY):
        ig = problem.layout.global_indices(FOOT_XY)
        xy = x[ig]
        box = float(np.max(np.maximum(problem.lbx[ig] - xy, xy - problem.ubx[ig]), initial=0.0))
        cert.add("feet/box", max(box, 0.0), FOOT_BOX_TOL_M, "[m]")
    return vals, cert


def _solver_record(solution: Solution) -> dict[str, Any]:
    attempts = solution.stats.get("attempts")
    return {
        "name": solution.stats.get("solver", "ipopt"),
        **({"attempts": attempts} if attempts else {}),
        "status": solution.solver_status,
        "outcome": solution.status.value,
        "reason": solution.reason,
        "success": solution.success,
        "iterations": solution.iterations,
        "solve_time_s": solution.solve_time_s,
        "build_time_s": solution.build_time_s,
        "objective": solution.objective,
        "sizes": solution.sizes.as_dict() if solution.sizes else {},
        "violations": solution.violations,
    }


def _trajectory(problem: Problem, solution: Solution, vals: dict[str, NDArray[np.float64]],
                cert: Certificate, problem_number: int) -> Trajectory:
    sc = problem.scenario
    robot = sc.robot
    N = sc.n_intervals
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
        robot=robot.source,
        urdf_sha256=urdf_sha256(robot.urdf_path),
        friction_coefficient=sc.task.friction_coefficient,
        task_text=task_to_text(sc.task),
        problem=problem_number,
        solver=_solver_record(solution),
        certificate={},
        success=False,
    )
    if problem.layout.has_global(FOOT_XY):
        traj.extras[FOOT_XY] = solution.x[problem.layout.global_indices(FOOT_XY)].reshape(-1, 2)
    return traj


def _check_suf(problem: Problem, solution: Solution, traj: Trajectory, cert: Certificate) -> None:
    """Problem 3's SUF check: the exact per-knot SOCPs recomputed on the result at every SUF
    frame (their rho is what the trajectory stores) against the optimizer's rho (stored as
    ``rho_optimizer``); the worst frame's mismatch is the certificate's."""
    frames = [f for f, _ in problem.suf_frames] or [problem.suf_frame]
    robot = problem.scenario.robot
    check = analyze_trajectory(robot, traj, frames=frames)
    values = problem.layout.unpack(solution.x)
    traj.extras.update(check.to_extras())
    mismatch = 0.0
    for place, frame in enumerate(frames):
        rho_socp = check.frames[frame].rho
        rho_nlp = values[suf_components(place)[0]].ravel()
        if np.isfinite(rho_socp).all():
            rel = np.abs(rho_socp - rho_nlp) / np.maximum(rho_socp, SUF_MATCH_FLOOR_N)
            mismatch = max(mismatch, float(np.max(rel, initial=0.0)))
        else:
            mismatch = float("inf")
        traj.extras[f"suf/{frame}/rho_optimizer"] = rho_nlp
    cert.add("suf/rho vs SOCP", mismatch, SUF_MATCH_RTOL, "[relative]")


def finish(problem: Problem, solution: Solution, problem_number: int,
           baseline: PlanResult | None = None) -> PlanResult:
    """Certify ``solution``, check its SUF (when the problem maximizes one), build the
    trajectory and apply :func:`verdict`. Every plan ends here."""
    vals, cert = certify_solution(problem, solution.x)
    traj = _trajectory(problem, solution, vals, cert, problem_number)
    if problem.suf_frame is not None:
        _check_suf(problem, solution, traj, cert)
    traj.certificate = cert.as_dict()
    traj.success = verdict(solution, cert)
    return PlanResult(traj, solution, cert, problem, baseline)

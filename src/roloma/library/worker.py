"""The task each worker runs: plan one instance, certify it, compute its SUF.

:func:`plan_instance` is what the batch submits (to a Dask worker or in this process). It is
idempotent: when the library folder is visible to the worker and already records the
instance, it returns a ``skipped`` outcome without planning. It only reads the folder; the
batch client writes files and rows, so workers on other machines need no shared disk.

Each process keeps one loaded robot and its :class:`~roloma.symbolic.SymbolicDynamics` per
robot name (:func:`cached_model`), so a worker builds them once, not once per instance.

The planning step is a parameter (``planner``, see :class:`Planner`): the default,
:func:`plan_and_analyse`, calls :func:`roloma.planning.plan` and
:func:`roloma.suf.analyze_trajectory`; tests inject fast fakes
(:mod:`roloma.library.testing`).
"""

from __future__ import annotations

import os
import socket
import threading
import time
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING, Any, Protocol

import numpy as np

from ..errors import RolomaError
from .spec import BatchSpec, Instance
from .store import TRAJECTORY_DIR, IndexRow, is_recorded

if TYPE_CHECKING:
    from ..robot import Robot
    from ..symbolic import SymbolicDynamics
    from ..task import Task
    from ..trajectory import Trajectory


@dataclass(frozen=True)
class InstanceJob:
    """What a worker needs for one instance: the spec, the instance, and the library folder
    (for the idempotency check; None to skip it). With ``retry_failed`` a failed row does not
    count as done."""

    spec: BatchSpec
    instance: Instance
    store_dir: str | None = None
    retry_failed: bool = False


@dataclass
class PlannedInstance:
    """What a planner returns for one task.

    Attributes:
        success: Solver converged and the certificate passed.
        failure_reason: Why not (None on success).
        solver_status, iterations: IPOPT's return status and iteration count.
        solve_time_s, build_time_s: Solve and build times [s].
        certificate_passed: The certificate's verdict.
        certificate_worst: The group nearest to (or furthest past) its tolerance.
        rho_N: Per-knot SUF at the hand [N] (None if not planned).
        trajectory: The trajectory, with the SUF in its extras (None if not planned).
    """

    success: bool
    failure_reason: str | None
    solver_status: str
    iterations: int
    solve_time_s: float
    build_time_s: float
    certificate_passed: bool
    certificate_worst: str | None
    rho_N: np.ndarray | None = None
    trajectory: Trajectory | None = None


class Planner(Protocol):
    """``planner(task, job) -> PlannedInstance``; must be picklable (a module-level function
    or an instance of a module-level class) to run on Dask workers."""

    def __call__(self, task: Task, job: InstanceJob) -> PlannedInstance: ...


@dataclass
class InstanceOutcome:
    """A worker's answer: the index row to commit and the trajectory to write (planned), or
    ``skipped`` if the library already records the instance."""

    instance_id: str
    skipped: bool = False
    row: IndexRow | None = None
    trajectory: Trajectory | None = None


# ---------------------------------------------------------------------- per-process cache
_MODELS: dict[str, tuple[Robot, SymbolicDynamics]] = {}
_MODELS_LOCK = threading.Lock()


def cached_model(robot_name: str) -> tuple[Robot, SymbolicDynamics]:
    """This process's robot and symbolic dynamics for ``robot_name`` (built on first use)."""
    with _MODELS_LOCK:
        if robot_name not in _MODELS:
            from ..robot import load_robot
            from ..symbolic import SymbolicDynamics

            robot = load_robot(robot_name)
            _MODELS[robot_name] = (robot, SymbolicDynamics(robot))
        return _MODELS[robot_name]


def cached_robot_names() -> list[str]:
    """Robots loaded in this process (the tests check the cache is reused)."""
    return sorted(_MODELS)


def warm_up(robot_name: str) -> int:
    """Load ``robot_name`` into this process's cache; returns the process id."""
    cached_model(robot_name)
    return os.getpid()


# ---------------------------------------------------------------------- planners
def _worst_group(certificate: Any) -> str | None:
    worst = certificate.worst(1)
    if not worst:
        return None
    name, value = worst[0]
    return f"{name}: {value:.3e} (tolerance {certificate.tolerance_of(name):.0e})"


def plan_and_analyse(task: Task, job: InstanceJob) -> PlannedInstance:
    """The default planner: :func:`roloma.planning.plan` with the spec's options
    (:meth:`~roloma.library.spec.BatchSpec.plan_options`), then the SUF at the hand along the
    trajectory (per-knot SOCPs), stored in the trajectory's extras."""
    from ..planning import plan
    from ..suf import analyze_trajectory

    robot, sym = cached_model(task.robot)
    options = job.spec.plan_options()
    options = replace(options, solver=replace(options.solver, threads=1))  # cores: other workers
    result = plan(task, robot, options, sym=sym)
    sol, cert = result.solution, result.certificate
    out = PlannedInstance(
        success=result.success, failure_reason=None if result.success else result.failure_reason(),
        solver_status=sol.solver_status, iterations=int(sol.iterations), solve_time_s=float(sol.solve_time_s),
        build_time_s=float(sol.build_time_s), certificate_passed=bool(cert.passed),
        certificate_worst=_worst_group(cert),
    )
    if result.success:
        traj = result.trajectory
        analysis = analyze_trajectory(robot, traj, frames=[traj.hand_frame], threads=1)  # cores: other workers
        traj.extras.update(analysis.to_extras())
        out.rho_N = analysis.frames[traj.hand_frame].rho
        out.trajectory = traj
    return out


def _worker_name() -> str:
    return f"{socket.gethostname()}:{os.getpid()}"


def _finite_or_none(value: float) -> float | None:
    return float(value) if np.isfinite(value) else None


def plan_instance(job: InstanceJob, planner: Planner | None = None) -> InstanceOutcome:
    """Plan, certify and analyse one instance (the batch's task function).

    Returns ``skipped`` if the library folder records the instance already. A
    :class:`~roloma.errors.RolomaError` (bad task values, unreachable robot, ...) becomes a
    ``failed`` row with its message; any other exception propagates (the batch records it).
    """
    inst, spec = job.instance, job.spec
    if job.store_dir is not None and is_recorded(job.store_dir, spec.sha256, inst.instance_id,
                                                 failed_counts=not job.retry_failed):
        return InstanceOutcome(inst.instance_id, skipped=True)
    planner = planner or plan_and_analyse
    t0 = time.perf_counter()
    try:
        res = planner(spec.task(inst), job)
    except RolomaError as exc:
        row = IndexRow.for_instance(inst, "failed", failure_reason=f"{type(exc).__name__}: {exc}",
                                    wall_time_s=time.perf_counter() - t0, worker=_worker_name(),
                                    finished_at=time.time())
        return InstanceOutcome(inst.instance_id, row=row)
    common: dict[str, Any] = dict(
        solver_status=res.solver_status, iterations=res.iterations, certificate_passed=res.certificate_passed,
        certificate_worst=res.certificate_worst, solve_time_s=res.solve_time_s, build_time_s=res.build_time_s,
        worker=_worker_name(),
    )
    if not res.success or res.trajectory is None:
        row = IndexRow.for_instance(inst, "failed", failure_reason=res.failure_reason or "no trajectory",
                                    wall_time_s=time.perf_counter() - t0, finished_at=time.time(), **common)
        return InstanceOutcome(inst.instance_id, row=row)
    rho = np.asarray(res.rho_N, dtype=float) if res.rho_N is not None else np.full(0, np.nan)
    ok = np.isfinite(rho)
    traj = res.trajectory
    _tag(traj, job)
    row = IndexRow.for_instance(
        inst, "planned",
        suf_min_N=_finite_or_none(np.min(rho[ok])) if ok.any() else None,
        suf_mean_N=_finite_or_none(np.mean(rho[ok])) if ok.any() else None,
        suf_failed_knots=int(np.sum(~ok)), file=f"{TRAJECTORY_DIR}/{inst.instance_id}.h5",
        wall_time_s=time.perf_counter() - t0, finished_at=time.time(), **common,
    )
    return InstanceOutcome(inst.instance_id, row=row, trajectory=traj)


def _tag(traj: Trajectory, job: InstanceJob) -> None:
    """Record the instance in the trajectory file (``library/...`` datasets)."""
    import h5py

    inst = job.instance
    text = h5py.string_dtype()
    traj.extras["library/instance_id"] = np.array(inst.instance_id, dtype=text)
    traj.extras["library/spec_sha256"] = np.array(job.spec.sha256, dtype=text)
    traj.extras["library/base_pose"] = np.array([inst.base_x_m, inst.base_y_m, inst.base_yaw_deg])  # [m, m, deg]

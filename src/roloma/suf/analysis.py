"""SUF analysis of a whole trajectory: every knot, several frames, leg faults, exact values.

Knot ``k`` (``k = 0 .. N-1``) uses ``q_k``, ``tau_k``, ``lambda_k`` and the stance flags of
knot ``k`` (``contact_schedule[k]``); velocities do not enter (the motion is fixed). Each
knot is one small SOCP (:mod:`roloma.suf.socp`), about 0.6-1 ms with Clarabel on the
development machine (2 vCPUs), so 400 knots take about 0.3-0.45 s.

The knots are split over threads (``threads``; default: up to two, :func:`default_threads`):
Clarabel releases the GIL while it solves, so two threads take the 100 Hz wheel trajectory
(400 knots) from 0.23-0.38 s to 0.14-0.23 s on the development machine (1.6-1.7x; the per-knot
Python work, ~0.2 ms, stays serial). The knots can also be split over worker processes
(``fork``; ``processes=2``); that did not pay reliably (forking costs ~50 ms and its two vCPUs
deliver little more than one core when other work runs), so the default is one process;
``processes=None`` picks :func:`default_processes`. Processes and threads do not combine:
with several processes each runs one thread.
"""

from __future__ import annotations

import multiprocessing
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, replace

import numpy as np
from numpy.typing import NDArray

from ..cores import available_cores
from ..robot import Robot
from ..trajectory import Trajectory
from .errors import SufError, TrajectoryRobotMismatch
from .exact import exact_suf
from .kinematics import JacobianPattern, TrajectoryKnots, knot_data
from .polytope import RejectablePolytope
from .results import FrameSuf, SufAnalysis
from .socp import KnotSuf, SocpSettings, SufSolver

#: Below this many knots, worker processes cost more than they save.
MIN_KNOTS_PER_PROCESS = 150

#: Below this many knots per thread, a second thread is not worth its set-up (each thread
#: builds its own conic problems, ~1 ms per stance pattern).
MIN_KNOTS_PER_THREAD = 20


def check_trajectory(robot: Robot, traj: Trajectory) -> list[str]:
    """Raise if ``traj`` does not fit ``robot`` (names, shapes, values); return warnings."""
    traj.validate()
    if tuple(traj.joint_names) != tuple(robot.joint_names):
        missing = sorted(set(robot.joint_names) - set(traj.joint_names))
        extra = sorted(set(traj.joint_names) - set(robot.joint_names))
        raise TrajectoryRobotMismatch(
            f"the trajectory's joint_names do not match robot {robot.name!r} (model order): "
            f"missing {missing or 'none'}, unknown {extra or 'none'}"
            + ("" if missing or extra else ", same names in another order")
        )
    for frame in (*traj.foot_frames, traj.hand_frame):
        robot.frame_id(frame)  # FrameNotFound lists the valid frames
    if len(set(traj.foot_frames)) != len(traj.foot_frames):
        raise TrajectoryRobotMismatch(f"foot_frames has duplicates: {list(traj.foot_frames)}")
    warnings = []
    if traj.robot and traj.robot not in (robot.source, robot.name):  # a registry name or a robot file
        warnings.append(f"trajectory was planned for robot {traj.robot!r}, analysed with {robot.source!r}")
    if traj.urdf_sha256:
        from ..trajectory import urdf_sha256

        if urdf_sha256(robot.urdf_path) != traj.urdf_sha256:
            warnings.append("the robot's URDF differs from the one the trajectory was planned with")
    return warnings


@dataclass(frozen=True)
class _Job:
    robot: Robot
    traj: Trajectory
    frames: tuple[str, ...]
    leg_faults: bool
    exact: bool
    exact_tol_N: float
    settings: SocpSettings


_FORKED_JOB: _Job | None = None  # set in the parent before forking; read by the workers


def _run_forked(ks: NDArray[np.int_]) -> dict:
    assert _FORKED_JOB is not None
    return _run(_FORKED_JOB, ks)


def _run(job: _Job, ks: NDArray[np.int_]) -> dict:
    """Solve knots ``ks``; returns plain arrays (cheap to send between processes)."""
    robot, traj = job.robot, job.traj
    feet, nf, nj, n = traj.foot_frames, len(traj.foot_frames), robot.n_joints, len(ks)
    knots = TrajectoryKnots(robot, traj, job.frames)
    solver = SufSolver(JacobianPattern.of(robot, feet, job.frames), job.settings)
    out: dict = {"t_jac": 0.0, "t_socp": 0.0, "t_leg": 0.0, "t_exact": 0.0}
    for frame in job.frames:
        out[frame] = dict(
            rho=np.full(n, np.nan), status=np.empty(n, object), limiting=np.empty(n, object),
            dual=np.full(n, np.nan), kb=np.zeros((n, 3 * nf, 3)), kb_tau=np.zeros((n, nj, 3)),
            exact=np.full(n, np.nan), exact_upper=np.full(n, np.nan), exact_status=np.empty(n, object),
        )
    legs = {foot: np.full(n, np.nan) for foot in feet} if job.leg_faults else {}
    for i, k in enumerate(ks):
        t0 = time.perf_counter()
        data = knots(k)
        first = data[job.frames[0]]
        stance = first.stance
        t1 = time.perf_counter()
        out["t_jac"] += t1 - t0
        for frame, knot in data.items():
            res = solver.solve(knot)
            rec = out[frame]
            rec["rho"][i], rec["status"][i], rec["limiting"][i] = res.rho, res.status, res.limiting
            rec["dual"][i], rec["kb"][i], rec["kb_tau"][i] = res.limiting_dual, res.Kb_lambda, res.Kb_tau
            if job.exact:
                t2 = time.perf_counter()
                ex = exact_suf(RejectablePolytope.from_knot(knot, feet, robot.joint_names), job.exact_tol_N)
                rec["exact"][i], rec["exact_upper"][i], rec["exact_status"][i] = ex.lower, ex.upper, ex.status
                out["t_exact"] += time.perf_counter() - t2
        t3 = time.perf_counter()
        out["t_socp"] += t3 - t1
        for f, foot in enumerate(legs):
            if not stance[f]:  # a swing foot has no gains to lose
                legs[foot][i] = out[job.frames[0]]["rho"][i]
                continue
            free = stance.copy()
            free[f] = False
            legs[foot][i] = solver.solve(replace(first, free_gain=free)).rho
        out["t_leg"] += time.perf_counter() - t3
    out["t_socp"] -= out["t_exact"]
    out["legs"] = legs
    return out


def default_processes(n_knots: int) -> int:
    """Worker processes worth using for ``n_knots`` (1 below :data:`MIN_KNOTS_PER_PROCESS`)."""
    return max(1, min(available_cores(), 2, n_knots // MIN_KNOTS_PER_PROCESS))


def default_threads(n_knots: int) -> int:
    """Threads worth using for ``n_knots`` in one process: up to two (the per-knot Python
    work holds the GIL, so more threads gain little), 1 below :data:`MIN_KNOTS_PER_THREAD`
    knots per thread."""
    return max(1, min(available_cores(), 2, n_knots // MIN_KNOTS_PER_THREAD))


def analyze_trajectory(
    robot: Robot,
    traj: Trajectory,
    frames: list[str] | tuple[str, ...] | None = None,
    leg_faults: bool = False,
    exact: bool = False,
    processes: int | None = 1,
    settings: SocpSettings | None = None,
    exact_tol_N: float = 1e-3,
    threads: int | None = None,
) -> SufAnalysis:
    """The SUF of every knot ``k = 0 .. N-1`` of ``traj`` at each of ``frames``.

    Args:
        robot: The robot model (names must match the trajectory's).
        traj: The trajectory.
        frames: SUF frames (default: the trajectory's hand); unknown names raise
            :class:`roloma.errors.FrameNotFound` listing the valid ones.
        leg_faults: Also solve, for each foot, with its gain rows forced to zero (at the first
            frame); the paper's leg-fault analysis (Sec. V-D).
        exact: Also bracket the exact worst-case force (about 30 LPs per knot and frame,
            ~100x slower than the SOCP).
        processes: Worker processes (``None``: :func:`default_processes`).
        threads: Threads in this process when ``processes`` is 1 (``None``:
            :func:`default_threads`; pass 1 where the cores are already busy, e.g. in batch
            workers).
        settings: Clarabel settings.
        exact_tol_N: Gap of the exact bracket [N].
    """
    t_start = time.perf_counter()
    check_trajectory(robot, traj)
    frames = tuple(dict.fromkeys(frames or (traj.hand_frame,)))
    for frame in frames:
        robot.frame_id(frame)
    n = traj.n_knots - 1
    job = _Job(robot, traj, frames, leg_faults, exact, exact_tol_N, settings or SocpSettings())
    procs = default_processes(n) if processes is None else int(processes)
    if procs < 1:
        raise SufError(f"processes must be >= 1, got {processes}")
    procs = min(procs, n)
    if threads is not None and int(threads) < 1:
        raise SufError(f"threads must be >= 1, got {threads}")
    n_threads = 1 if procs > 1 else min(n, default_threads(n) if threads is None else int(threads))
    chunks = np.array_split(np.arange(n), procs * n_threads)
    if procs == 1 and n_threads == 1:
        parts = [_run(job, chunks[0])]
    elif procs == 1:
        with ThreadPoolExecutor(n_threads, thread_name_prefix="suf") as pool:
            parts = list(pool.map(lambda ks: _run(job, ks), chunks))
    else:
        global _FORKED_JOB
        _FORKED_JOB = job
        try:
            with multiprocessing.get_context("fork").Pool(procs) as pool:
                parts = pool.map(_run_forked, chunks)
        finally:
            _FORKED_JOB = None
    result = SufAnalysis(frames={}, leg_fault_frame=frames[0] if leg_faults else None, processes=procs,
                         threads=n_threads)
    for frame in frames:
        cat = {key: np.concatenate([p[frame][key] for p in parts]) for key in parts[0][frame]}
        result.frames[frame] = FrameSuf(
            frame=frame, rho=cat["rho"], status=cat["status"], limiting=cat["limiting"],
            limiting_dual=cat["dual"], Kb_lambda=cat["kb"], Kb_tau=cat["kb_tau"],
            exact=cat["exact"] if exact else None, exact_upper=cat["exact_upper"] if exact else None,
            exact_status=cat["exact_status"] if exact else None,
        )
    result.leg_faults = {foot: np.concatenate([p["legs"][foot] for p in parts]) for foot in parts[0]["legs"]}
    result.timings_s = {
        "jacobians": sum(p["t_jac"] for p in parts),
        "socp": sum(p["t_socp"] for p in parts),
        "leg_faults": sum(p["t_leg"] for p in parts),
        "exact": sum(p["t_exact"] for p in parts),
        "total": time.perf_counter() - t_start,
    }
    return result


def suf_at_knot(
    robot: Robot,
    q: NDArray[np.float64],
    tau: NDArray[np.float64],
    lam: NDArray[np.float64],
    stance: NDArray[np.bool_] | None = None,
    frame: str | None = None,
    normals: NDArray[np.float64] | None = None,
    mu: float = 0.7,
    free_gain: NDArray[np.bool_] | None = None,
    settings: SocpSettings | None = None,
) -> KnotSuf:
    """The SUF [N] at one knot (all feet in stance by default, hand frame by default).

    ``free_gain`` (default: ``stance``) selects the feet whose gain rows are free; a stance
    foot left out is a faulted leg.
    """
    stance = np.ones(len(robot.feet), bool) if stance is None else np.asarray(stance, bool)
    knot = knot_data(robot, q, tau, lam, stance, frame=frame, normals=normals, mu=mu)
    if free_gain is not None:
        knot = replace(knot, free_gain=np.asarray(free_gain, bool) & stance)
    pattern = JacobianPattern.of(robot, robot.feet, [knot.frame])
    return SufSolver(pattern, settings).solve(knot)

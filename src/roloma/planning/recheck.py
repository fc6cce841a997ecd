"""The certificate re-computed on a loaded trajectory: nothing read from a file is trusted.

A trajectory file carries its own verdict (``success``, ``certificate``), but the file can be
edited, damaged or hand-made. :func:`recheck_trajectory` re-runs
:func:`roloma.certificate.certify` (Pinocchio; a few milliseconds per knot) on the file's
data, against the task the file names where it has one:

* **with a task** (``task`` attribute; planned files): the task is resolved on the robot
  (:func:`roloma.nlp.scenario.resolve`) and the file must agree with it (groups ``task/...``:
  knots, stance schedule, time step, friction coefficient, ground normals, hand force); the
  stance targets are the task's, or the foot locations the solver chose (``feet_xy``), and
  the hand targets and swing clearances are the task's;
* **without one** (hand-made files): each stance phase's target is where the foot is at the
  phase's first knot, and there are no hand targets.

Either way the discrete dynamics, contacts, friction, swing forces, limits and boundary
velocities are recomputed, and the knot times must be evenly spaced (``time/steps``) and the
hand force constant (``hand force/constant``), as the certificate assumes.

:func:`checked_trajectory` is what every command that reads a trajectory calls (``analyze``,
``report``, ``simulate``, ``library query``): load, match the robot, re-check, and refuse
(:class:`TrajectoryNotCertified`, exit status 2) or, with ``trust=True`` (``--trust-file``),
return the failure as a warning.
"""

from __future__ import annotations

import math
import os
from collections.abc import MutableMapping
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from ..certificate import DEFAULT_TOLERANCE, Certificate, certify
from ..errors import RolomaError, TrajectoryFileError
from ..nlp.blocks import FOOT_XY
from ..robot import Robot
from ..trajectory import Trajectory

#: Knot times must be evenly spaced to this tolerance [s].
TIME_STEP_TOL_S = 1e-9

#: The file's data must equal its task's (time step [s], mu [-], normals [-], force [N]) to this.
TASK_MATCH_TOL = 1e-9

#: Tolerance of the groups that count mismatches (knots, stance flags): any one fails.
COUNT_TOL = 0.5


class TrajectoryNotCertified(RolomaError):
    """A loaded trajectory fails the certificate re-computed on its data; the message names
    the worst groups."""


@dataclass(frozen=True)
class Recheck:
    """The certificate of a loaded trajectory (:func:`recheck_trajectory`).

    Attributes:
        certificate: Largest violation per group (``certify``'s groups plus ``task/...``,
            ``time/steps`` and ``hand force/constant``).
        targets: ``"task"`` (checked against the file's task) or ``"trajectory"`` (no task:
            stance targets from the trajectory itself).
        notes: Why the task could not be used, if it could not.
    """

    certificate: Certificate
    targets: str
    notes: tuple[str, ...] = ()

    @property
    def passed(self) -> bool:
        return self.certificate.passed

    def failures(self, n: int = 3) -> str:
        """The ``n`` worst failing groups, ``"name value unit (tolerance t)"``, comma-separated."""
        cert = self.certificate
        bad = [(k, v) for k, v in cert.worst(len(cert.violations)) if not v <= cert.tolerance_of(k)]
        return ", ".join(f"{k} {v:.3g} {cert.units.get(k, '')}".rstrip() + f" (tolerance {cert.tolerance_of(k):.0e})"
                         for k, v in bad[:n])


def _first_stance_targets(robot: Robot, traj: Trajectory) -> NDArray[np.float64]:
    """(M, n_feet, 3): each foot's position at the first knot of its stance phase, NaN in swing."""
    sched = traj.contact_schedule
    out = np.full((traj.n_knots, len(robot.feet), 3), np.nan)
    for i, foot in enumerate(robot.feet):
        current = None
        for k in range(traj.n_knots):
            if not sched[k, i]:
                current = None
                continue
            if current is None:
                current = robot.frame_placement(traj.q[k], foot).translation.copy()
            out[k, i] = current
    return out


def _task_groups(traj: Trajectory, robot: Robot, cert: Certificate) -> tuple | None:
    """Resolve the file's task and add the ``task/...`` groups; returns (foot targets, hand
    targets, clearances, reach limits, tilt limits) to certify against, or None when the task cannot be
    used."""
    from ..nlp.scenario import planned_scenario
    from ..task import task_from_text
    from .options import planned_friction_coefficient
    from .result import stance_targets

    task = task_from_text(traj.task_text, "the file's task attribute")
    sc = planned_scenario(task, robot, traj.reach_margin, traj.foot_tilt_deg)
    cert.add("task/knots", abs(sc.n_knots - traj.n_knots), COUNT_TOL, "[knots]")
    if sc.n_knots != traj.n_knots:
        return None
    cert.add("task/schedule", float(np.sum(sc.schedule != traj.contact_schedule)), COUNT_TOL, "[flags]")
    cert.add("task/time step", abs(task.dt_s - traj.dt_s), TASK_MATCH_TOL, "[s]")
    planned_mu = planned_friction_coefficient(task.friction_coefficient, traj.friction_margin)
    cert.add("task/friction", abs(planned_mu - traj.friction_coefficient), TASK_MATCH_TOL, "[-]")
    cert.add("task/normals", float(np.abs(sc.normals - traj.contact_normals).max()), TASK_MATCH_TOL, "[-]")
    cert.add("task/hand force", float(np.abs(traj.hand_force - task.hand_force).max()), TASK_MATCH_TOL, "[N]")
    targets = sc.foot_targets
    if FOOT_XY in traj.extras:
        xy = np.asarray(traj.extras[FOOT_XY])
        n_phases = int(sc.stance_phases().max(initial=-1)) + 1
        ok = xy.dtype.kind in "fiu" and xy.size == 2 * n_phases and bool(np.all(np.isfinite(xy)))
        cert.add(f"task/{FOOT_XY}", 0.0 if ok else math.inf, COUNT_TOL, "[-]")
        if not ok:
            return None
        targets = stance_targets(sc, xy.reshape(-1, 2).astype(float))
    return targets, sc.hand_targets, sc.clearances, sc.reach, sc.tilt


def recheck_trajectory(traj: Trajectory, robot: Robot, tolerance: float = DEFAULT_TOLERANCE) -> Recheck:
    """The certificate re-computed on ``traj``'s data (module docstring).

    Raises:
        TrajectoryFileError: The trajectory's feet are not the robot's, in the robot's order.
    """
    traj.validate()
    if tuple(traj.foot_frames) != tuple(robot.feet):
        raise TrajectoryFileError(f"foot_frames {list(traj.foot_frames)} must be robot {robot.name!r}'s feet "
                                  f"in its order: {list(robot.feet)}")
    extra = Certificate({}, tolerance)
    resolved, notes, source = None, [], "trajectory"
    if traj.task_text.strip():
        try:
            resolved = _task_groups(traj, robot, extra)
            source = "task" if resolved is not None else source
        except RolomaError as exc:
            notes.append(f"the file's task cannot be used: {exc}")
            extra.add("task", math.inf, COUNT_TOL, "[-]")
    if resolved is None:
        resolved = (_first_stance_targets(robot, traj), (), (), (), ())
    foot_targets, hand_targets, clearances, reach, tilt = resolved
    dt_s = traj.dt_s
    hand_force = traj.hand_force[0]
    with np.errstate(all="ignore"):  # absurd data overflow; their groups fail below
        cert = certify(robot, traj.q, traj.v, traj.tau, traj.contact_forces, dt_s, traj.contact_schedule,
                       foot_targets, traj.contact_normals, traj.friction_coefficient, hand_force, hand_targets,
                       clearances, tolerance, reach=reach, tilt=tilt)
    cert.add("time/steps", float(np.abs(np.diff(traj.t) - dt_s).max()), TIME_STEP_TOL_S, "[s]")
    cert.add("hand force/constant", float(np.abs(traj.hand_force - hand_force).max()), TASK_MATCH_TOL, "[N]")
    for name, value in extra.violations.items():
        cert.add(name, value, extra.tolerance_of(name), extra.units.get(name, ""))
    for name, value in list(cert.violations.items()):  # a NaN must fail, not pass as "not > tolerance"
        if not math.isfinite(value):
            cert.violations[name] = math.inf
    return Recheck(cert, source, tuple(notes))


@dataclass
class CheckedTrajectory:
    """A trajectory file read, matched to its robot and re-checked (:func:`checked_trajectory`).

    Attributes:
        trajectory, robot: The data and the registry robot they name.
        recheck: The certificate re-computed on the data.
        warnings: One line each: robot/URDF differences, the file's own verdict, a failed
            re-check accepted with ``trust``.
    """

    trajectory: Trajectory
    robot: Robot
    recheck: Recheck
    warnings: list[str] = field(default_factory=list)


def checked_trajectory(
    path: str | os.PathLike,
    *,
    trust: bool = False,
    robot: Robot | None = None,
    robots: MutableMapping[str, Robot] | None = None,
) -> CheckedTrajectory:
    """Load ``path``, load its robot (or use ``robot``; ``robots``: a name -> robot cache), check that they fit
    (:func:`roloma.suf.check_trajectory`) and re-run the certificate on the data
    (:func:`recheck_trajectory`).

    Raises:
        TrajectoryFileError: Unreadable or malformed file, or one that does not fit its robot.
        TrajectoryNotCertified: The re-check fails and ``trust`` is False (with ``trust`` the
            failure is one of the returned warnings).
    """
    from ..suf import check_trajectory
    from ..trajectory import load_trajectory, load_trajectory_robot

    traj = load_trajectory(path)
    robot = robot if robot is not None else load_trajectory_robot(traj, path, robots)
    warnings = list(check_trajectory(robot, traj))
    recheck = recheck_trajectory(traj, robot)
    warnings.extend(f"{path}: {note}" for note in recheck.notes)
    if not recheck.passed:
        message = (f"{path}: the certificate re-computed on the file's data fails: {recheck.failures()} "
                   f"(the file says success = {str(traj.success).lower()})")
        if not trust:
            raise TrajectoryNotCertified(message + "; pass --trust-file to use it anyway")
        warnings.append(message + "; used anyway (--trust-file)")
    elif not traj.success:
        warnings.append(f"{path}: the file says success = false (its data pass the re-check)")
    return CheckedTrajectory(traj, robot, recheck, warnings)

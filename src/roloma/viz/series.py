"""Time series of a trajectory for plots and animations, read from its fields and SUF groups.

Interval ``k`` (``k = 0 .. N-1``) of a trajectory with knots ``t_0 .. t_N`` carries
``tau_k``, ``lambda_k`` and the SUF of knot ``k``; series over intervals are plotted at
``t_k`` (:func:`interval_times`). SUF groups are those of :mod:`roloma.suf.results`
(``suf/<frame>/rho``, ``suf/<frame>/limiting``, ``suf/leg_fault/<foot>/rho``); a trajectory
without them gets them from :func:`ensure_suf`, which computes them in memory and leaves the
file alone.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from ..robot import Robot
from ..trajectory import Trajectory
from .errors import VizError

#: Limiting-constraint classes (prefix of the cone name before the first "/").
LIMIT_CLASSES = ("friction", "torque")


def interval_times(traj: Trajectory) -> NDArray[np.float64]:
    """Start time [s] of each of the N intervals, shape (N,)."""
    return np.asarray(traj.t[:-1], dtype=float)


def suf_frames(traj: Trajectory) -> list[str]:
    """Frames with a ``suf/<frame>/rho`` group, the hand first."""
    frames = sorted({key.split("/")[1] for key in traj.extras
                     if key.startswith("suf/") and key.endswith("/rho") and not key.startswith("suf/leg_fault/")
                     and key.count("/") == 2})
    if traj.hand_frame in frames:
        frames.remove(traj.hand_frame)
        frames.insert(0, traj.hand_frame)
    return frames


def has_suf(traj: Trajectory) -> bool:
    return bool(suf_frames(traj))


def suf_rho(traj: Trajectory, frame: str | None = None) -> NDArray[np.float64]:
    """SUF [N] per interval at ``frame`` (default: the hand), shape (N,); NaN where not solved.

    Raises :class:`VizError` listing the analysed frames if ``frame`` has no SUF group."""
    frame = frame or traj.hand_frame
    key = f"suf/{frame}/rho"
    if key not in traj.extras:
        have = suf_frames(traj)
        raise VizError(
            f"the trajectory has no SUF at frame {frame!r}; analysed frames: {', '.join(have) or 'none'} "
            f"(run `roloma analyze`)"
        )
    rho = np.asarray(traj.extras[key], dtype=float).reshape(-1)
    if rho.shape != (traj.n_knots - 1,):
        raise VizError(f"'{key}' has {rho.size} values; the trajectory has {traj.n_knots - 1} intervals")
    return rho


def suf_limiting(traj: Trajectory, frame: str | None = None) -> list[str]:
    """Name of the limiting cone per interval (e.g. ``friction/LF_FOOT/+b``; "" if unknown)."""
    frame = frame or traj.hand_frame
    raw = traj.extras.get(f"suf/{frame}/limiting")
    n = traj.n_knots - 1
    if raw is None:
        return [""] * n
    names = [v.decode() if isinstance(v, bytes) else str(v) for v in np.asarray(raw).reshape(-1)]
    if len(names) != n:
        raise VizError(f"'suf/{frame}/limiting' has {len(names)} names; the trajectory has {n} intervals")
    return names


def limit_class(name: str) -> str:
    """``"friction"``, ``"torque"`` or ``""`` for a limiting cone name."""
    head = name.split("/", 1)[0]
    return head if head in LIMIT_CLASSES else ""


def leg_faults(traj: Trajectory) -> dict[str, NDArray[np.float64]]:
    """Foot -> SUF [N] per interval with that foot's gains forced to zero (feet in file order)."""
    out = {}
    for foot in traj.foot_frames:
        key = f"suf/leg_fault/{foot}/rho"
        if key in traj.extras:
            out[foot] = np.asarray(traj.extras[key], dtype=float).reshape(-1)
    return out


def ensure_suf(robot: Robot, traj: Trajectory, leg_faults: bool = True) -> bool:
    """Add the SUF groups (hand, and leg faults) to ``traj.extras`` if it has none; the file
    is not touched. Returns True if they were computed."""
    if has_suf(traj):
        return False
    from ..suf import analyze_trajectory

    analysis = analyze_trajectory(robot, traj, leg_faults=leg_faults)
    traj.extras.update(analysis.to_extras())
    return True


def torque_ratio(robot: Robot, traj: Trajectory) -> NDArray[np.float64]:
    """``|tau| / tau_max`` per interval and joint [-], shape (N, n_j)."""
    if tuple(traj.joint_names) != tuple(robot.joint_names):
        raise VizError(f"the trajectory's joints do not match robot {robot.name!r}")
    tau_max = np.where(robot.tau_max > 0, robot.tau_max, np.nan)
    return np.abs(traj.tau) / tau_max[None, :]


def friction_margin(traj: Trajectory) -> NDArray[np.float64]:
    """Friction-pyramid margin [N] per interval and foot, shape (N, n_feet): the distance of
    the foot force to the nearest face of its pyramid, ``min_rows -a^T lambda / |a|``, with the
    rows of :func:`roloma.suf.friction.friction_rows` (the planner's inner pyramid, mu /
    sqrt(2)), i.e. the smallest extra force that leaves the pyramid; negative outside, NaN
    in swing."""
    from ..suf.friction import friction_rows

    n, nf = traj.n_knots - 1, len(traj.foot_frames)
    out = np.full((n, nf), np.nan)
    for i in range(nf):
        normal = np.asarray(traj.contact_normals[i], float)
        rows = friction_rows(normal / np.linalg.norm(normal), traj.friction_coefficient)
        rows = rows / np.linalg.norm(rows, axis=1, keepdims=True)
        stance = traj.contact_schedule[:n, i]
        out[stance, i] = -np.max(traj.contact_forces[stance, i, :] @ rows.T, axis=1)
    return out


def normal_force(traj: Trajectory) -> NDArray[np.float64]:
    """Force along the ground normal [N] per interval and foot, shape (N, n_feet); NaN in swing."""
    n = traj.n_knots - 1
    normals = traj.contact_normals / np.linalg.norm(traj.contact_normals, axis=1, keepdims=True)
    fn = np.einsum("kfi,fi->kf", traj.contact_forces, normals)
    return np.where(traj.contact_schedule[:n], fn, np.nan)


def kinematics(robot: Robot, traj: Trajectory, frames: tuple[str, ...] = ()) -> dict[str, NDArray[np.float64]]:
    """Per knot (M): ``"com"`` (M, 3) centre of mass [m] (``pin.centerOfMass``), ``"feet"``
    (M, n_feet, 3) foot positions [m], and each of ``frames`` (M, 3) [m], all in the world."""
    import pinocchio as pin

    model, data = robot.model, robot.model.createData()
    foot_ids = [robot.frame_id(f) for f in traj.foot_frames]
    frame_ids = [robot.frame_id(f) for f in frames]
    m = traj.n_knots
    com, feet = np.zeros((m, 3)), np.zeros((m, len(foot_ids), 3))
    points = {f: np.zeros((m, 3)) for f in frames}
    for k in range(m):
        q = robot.layout.q_to_pinocchio(traj.q[k])
        com[k] = pin.centerOfMass(model, data, q)
        pin.updateFramePlacements(model, data)  # centerOfMass ran the forward kinematics
        feet[k] = [data.oMf[i].translation for i in foot_ids]
        for f, i in zip(frames, frame_ids):
            points[f][k] = data.oMf[i].translation
    return {"com": com, "feet": feet, **points}

"""Exports of a trajectory file to the formats other tools read.

Four formats (:data:`FORMATS`), each written from a :class:`~roloma.trajectory.Trajectory`
and the robot it names:

* ``csv``: one row per knot, one header row ``name [unit]`` (:func:`table`). Quantities of an
  interval (``tau``, foot forces, hand force: held from ``t_k`` to ``t_{k+1}``) are left empty
  on the last knot, which ends the last interval;
* ``npz``: NumPy arrays named like the file's datasets (``t``, ``q`` in Pinocchio's convention,
  ``q_mrp``, ``v``, ``tau``, ...), the name lists as unicode arrays (no pickle needed), the
  numeric analysis groups (``suf/<frame>/rho``, ...) under their file paths, the planned
  ``friction_coefficient`` with the plan's ``friction_margin``, ``reach_margin`` and ``foot_tilt_deg``, and
  ``units``: a JSON object ``name -> unit``;
* ``mjcf``: MuJoCo's XML of the robot, written by :func:`roloma.sim.mjcf.build_mjcf` on the
  trajectory's ground, with one ``<key>`` per knot (``time``, ``qpos``, ``qvel`` and ``ctrl`` =
  the torque of the interval that starts there, in MuJoCo's free-joint convention, see
  :mod:`roloma.sim.model`); needs the ``sim`` extra;
* ``joint-trajectory``: JSON shaped like ROS 2 ``trajectory_msgs/msg/JointTrajectory``
  (``header``, ``joint_names``, ``points`` with ``positions`` [rad], ``velocities`` [rad/s],
  ``effort`` [N m] and ``time_from_start`` {``sec``, ``nanosec``}); the floating base is not
  a joint of this message and is left out; a point's effort is the torque of the interval it
  starts, the last point repeats the last interval's.
"""

from __future__ import annotations

import csv
import io
import json
import os
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from .errors import RolomaError
from .trajectory import (DATASET_UNITS, Trajectory, atomic_write, extra_units, load_trajectory,
                         load_trajectory_robot)

if TYPE_CHECKING:
    from .robot import Robot

#: Export formats and the file suffix each writes by default.
FORMATS: dict[str, str] = {"csv": ".csv", "npz": ".npz", "mjcf": ".xml", "joint-trajectory": ".json"}

#: Nanoseconds per second (ROS ``builtin_interfaces/Duration``).
NS_PER_S = 1_000_000_000

_PRISMATIC = ("JointModelPX", "JointModelPY", "JointModelPZ", "JointModelPrismaticUnaligned")


class ExportError(RolomaError):
    """An export cannot be written (unknown format, a trajectory the format cannot hold)."""


def joint_units(robot: Robot) -> tuple[tuple[str, str, str], ...]:
    """(position, velocity, effort) units of each actuated joint, robot order."""
    out = []
    for j in range(2, robot.model.njoints):
        if robot.model.joints[j].shortname() in _PRISMATIC:
            out.append(("m", "m/s", "N"))
        else:
            out.append(("rad", "rad/s", "N m"))
    return tuple(out)


def _interval_rows(values: NDArray[np.float64], n_knots: int) -> NDArray[np.float64]:
    """Per-interval rows (N, ...) padded with NaN to one row per knot (M = N + 1)."""
    pad = np.full((n_knots - values.shape[0],) + values.shape[1:], np.nan)
    return np.concatenate([values, pad])


def table(traj: Trajectory, robot: Robot) -> tuple[list[str], NDArray[np.float64]]:
    """The CSV's columns ``name [unit]`` and values (M, n_columns), one row per knot.

    Columns: ``t``; the Pinocchio configuration (``base_x/y/z`` [m], ``base_qx/qy/qz/qw`` [1],
    ``q/<joint>``); the velocity (``base_vx/vy/vz`` [m/s] and ``base_wx/wy/wz`` [rad/s], base
    frame; ``v/<joint>``); ``tau/<joint>``; ``f/<foot>/x|y|z`` [N, world]; ``hand_f/x|y|z``
    [N, world]; ``stance/<foot>`` (1 in stance, 0 in swing). Interval quantities are NaN on
    the last knot.
    """
    m = traj.n_knots
    units = joint_units(robot)
    joints = traj.joint_names
    q_pin = np.array([robot.layout.q_to_pinocchio(q) for q in traj.q])
    columns = ["t [s]"]
    columns += [f"base_{a} [m]" for a in "xyz"] + [f"base_q{a} [1]" for a in "xyzw"]
    columns += [f"q/{j} [{u[0]}]" for j, u in zip(joints, units)]
    columns += [f"base_v{a} [m/s]" for a in "xyz"] + [f"base_w{a} [rad/s]" for a in "xyz"]
    columns += [f"v/{j} [{u[1]}]" for j, u in zip(joints, units)]
    columns += [f"tau/{j} [{u[2]}]" for j, u in zip(joints, units)]
    columns += [f"f/{foot}/{a} [N]" for foot in traj.foot_frames for a in "xyz"]
    columns += [f"hand_f/{a} [N]" for a in "xyz"]
    columns += [f"stance/{foot} [1]" for foot in traj.foot_frames]
    values = np.hstack([
        traj.t[:, None], q_pin, traj.v,
        _interval_rows(traj.tau, m),
        _interval_rows(traj.contact_forces.reshape(m - 1, -1), m),
        _interval_rows(traj.hand_force, m),
        traj.contact_schedule.astype(float),
    ])
    return columns, values


def csv_text(traj: Trajectory, robot: Robot) -> str:
    """The CSV export as text (``repr`` precision: floats read back exactly; NaN as empty)."""
    columns, values = table(traj, robot)
    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow(columns)
    for row in values:
        writer.writerow(["" if np.isnan(x) else repr(float(x)) for x in row])
    return buf.getvalue()


def npz_arrays(traj: Trajectory, robot: Robot) -> dict[str, NDArray]:
    """The arrays of the npz export by name (see the module docstring)."""
    arrays: dict[str, NDArray] = {
        "t": traj.t,
        "q": np.array([robot.layout.q_to_pinocchio(q) for q in traj.q]),
        "q_mrp": traj.q,
        "v": traj.v,
        "tau": traj.tau,
        "contact_forces": traj.contact_forces,
        "hand_force": traj.hand_force,
        "contact_schedule": traj.contact_schedule.astype(bool),
        "contact_normals": traj.contact_normals,
        "foot_frames": np.array(traj.foot_frames, dtype=str),
        "joint_names": np.array(traj.joint_names, dtype=str),
        "hand_frame": np.array(traj.hand_frame, dtype=str),
        "robot": np.array(traj.robot, dtype=str),
        "friction_coefficient": np.array(traj.friction_coefficient),
        "friction_margin": np.array(traj.friction_margin),
        "reach_margin": np.array(traj.reach_margin),
        "foot_tilt_deg": np.array(traj.foot_tilt_deg),
    }
    units = {k: u for k, u in DATASET_UNITS.items() if k in arrays}
    for key, value in traj.extras.items():
        arr = np.asarray(value)
        if arr.dtype.kind in "fiub":
            arrays[key] = arr
            units[key] = extra_units(key, arr)
    arrays["units"] = np.array(json.dumps(units))
    return arrays


def joint_trajectory(traj: Trajectory) -> dict:
    """The ROS 2 ``trajectory_msgs/msg/JointTrajectory``-shaped message (a dict for JSON)."""
    lay_joints = slice(6, 6 + len(traj.joint_names))
    points = []
    for k in range(traj.n_knots):
        elapsed = float(traj.t[k] - traj.t[0])
        sec = int(np.floor(elapsed))
        nanosec = int(round((elapsed - sec) * NS_PER_S))
        if nanosec == NS_PER_S:
            sec, nanosec = sec + 1, 0
        points.append({
            "positions": [float(x) for x in traj.q[k, lay_joints]],
            "velocities": [float(x) for x in traj.v[k, lay_joints]],
            "accelerations": [],
            "effort": [float(x) for x in traj.tau[min(k, traj.tau.shape[0] - 1)]],
            "time_from_start": {"sec": sec, "nanosec": nanosec},
        })
    return {
        "header": {"stamp": {"sec": 0, "nanosec": 0}, "frame_id": ""},
        "joint_names": list(traj.joint_names),
        "points": points,
    }


def _floats(values: NDArray[np.float64]) -> str:
    """Space-separated floats at full precision (MJCF attribute text)."""
    return " ".join(f"{float(x):.17g}" for x in np.ravel(values))


def mjcf_text(traj: Trajectory, robot: Robot) -> str:
    """The robot's MJCF on the trajectory's ground with one keyframe per knot."""
    import xml.etree.ElementTree as ET

    from .sim.model import SimModel
    from .sim.push import ground_of

    sim = SimModel(robot, ground=ground_of(traj, robot), q_contact=traj.q[0])
    root = ET.fromstring(sim.mjcf.xml)
    keys = ET.SubElement(root, "keyframe")
    n_intervals = traj.tau.shape[0]
    for k in range(traj.n_knots):
        ctrl = np.zeros(sim.model.nu)
        ctrl[sim.actuators] = traj.tau[min(k, n_intervals - 1)]
        ET.SubElement(keys, "key", {
            "name": f"knot_{k}",
            "time": f"{float(traj.t[k]):.17g}",
            "qpos": _floats(sim.qpos_from_q(traj.q[k])),
            "qvel": _floats(sim.qvel_from_v(traj.q[k], traj.v[k])),
            "ctrl": _floats(ctrl),
        })
    ET.indent(root)
    return ET.tostring(root, encoding="unicode")


def check_format(fmt: str) -> None:
    """Raise :class:`ExportError` listing the formats unless ``fmt`` is one of them."""
    if fmt not in FORMATS:
        raise ExportError(f"unknown export format {fmt!r}; choose one of {', '.join(FORMATS)}")


def default_path(source: str | os.PathLike, fmt: str) -> Path:
    """Where ``roloma export`` writes by default: next to the file, the format's suffix."""
    check_format(fmt)
    source = Path(source)
    suffix = FORMATS[fmt]
    stem = source.stem + ("_joint_trajectory" if fmt == "joint-trajectory" else "")
    return source.with_name(stem + suffix)


def export_trajectory(
    traj: Trajectory,
    fmt: str,
    path: str | os.PathLike,
    robot: Robot | None = None,
) -> Path:
    """Write ``traj`` in format ``fmt`` (one of :data:`FORMATS`) to ``path``, atomically.

    ``robot`` defaults to the registry robot the trajectory names.
    """
    check_format(fmt)
    if robot is None:
        robot = load_trajectory_robot(traj)
    if tuple(robot.joint_names) != tuple(traj.joint_names):
        raise ExportError(f"the trajectory's joints do not match robot {robot.name!r}")
    path = Path(path)

    def write(tmp: Path) -> None:
        if fmt == "csv":
            tmp.write_text(csv_text(traj, robot), encoding="utf-8")
        elif fmt == "npz":
            with tmp.open("wb") as fh:
                np.savez(fh, **npz_arrays(traj, robot))
        elif fmt == "mjcf":
            tmp.write_text(mjcf_text(traj, robot), encoding="utf-8")
        else:
            tmp.write_text(json.dumps(joint_trajectory(traj), indent=1) + "\n", encoding="utf-8")

    return atomic_write(path, write)


def export_file(source: str | os.PathLike, fmt: str, path: str | os.PathLike | None = None) -> Path:
    """Read the trajectory file ``source`` and export it (default path: :func:`default_path`)."""
    check_format(fmt)
    traj = load_trajectory(source)
    robot = load_trajectory_robot(traj, source)
    return export_trajectory(traj, fmt, path if path is not None else default_path(source, fmt), robot)

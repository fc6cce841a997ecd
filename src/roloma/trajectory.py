"""Trajectories in memory and on disk (HDF5).

File schema, version 1 (one file per trajectory; all arrays float64 unless stated):

=====================  ===================  ==================================================
dataset                shape                meaning
=====================  ===================  ==================================================
``t``                  (M,)                 knot times [s]
``q``                  (M, nq + 1)          Pinocchio configuration: base position [m],
                                            quaternion (x, y, z, w), joints in model order
``q_mrp``              (M, nq)              roloma configuration: base position, MRP, joints
``v``                  (M, nv)              Pinocchio velocity: base twist in the base frame,
                                            joint rates
``tau``                (N, n_j)             joint torques [N m] over each interval
``contact_forces``     (N, n_feet, 3)       foot forces, world frame [N]
``hand_force``         (N, 3)               force the environment applies at the hand,
                                            world frame [N] (zeros if none)
``contact_schedule``   (M, n_feet) bool     foot in stance at each knot
``contact_normals``    (n_feet, 3)          unit ground normal under each foot (world)
``foot_frames``        (n_feet,) str        foot frame names
``hand_frame``         () str               hand frame name
``joint_names``        (n_j,) str           actuated joint names, model order
=====================  ===================  ==================================================

Every dataset has a ``units`` attribute (:data:`DATASET_UNITS`; analysis groups:
:func:`extra_units`). Root attributes: ``schema`` ("roloma-trajectory"), ``schema_version``
(1), ``robot``,
``urdf_sha256``, ``friction_coefficient`` (the planned mu), ``friction_margin`` (0 if absent:
older files), ``reach_margin`` and ``foot_tilt_deg`` (written only when nonzero), ``task`` (TOML text), ``problem`` (1, 2 or 3),
``solver`` (JSON), ``certificate`` (JSON), ``success`` (bool).

Later analyses add groups (e.g. ``suf/<frame>/rho``) that older readers ignore. Rewriting a
file keeps every group it does not own as long as the trajectory data are unchanged (root
attribute ``data_sha256``, :func:`data_fingerprint`); if the data changed, those groups are
stale and dropped. String datasets read back as ``str`` object arrays and are written with
HDF5's string type. Files are written to a temporary file in the same folder and renamed, so
an interrupted write never leaves a half-written file (:func:`roloma.fileio.atomic_write`,
re-exported here); the reader's typed field checks are in :mod:`roloma.fileio`.
"""

from __future__ import annotations

import hashlib
import json
import os
from collections.abc import MutableMapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from .errors import TrajectoryFileError
from .margins import MARGIN_RANGES, margin_problem
from .fileio import NEW_FILE_MODE, STALE_TEMPORARY_S, atomic_write, fsync_path  # noqa: F401 - re-exported
from .fileio import attr_bool, attr_int, attr_json, attr_number, attr_text, attr_value, flags, numbers, strings

if TYPE_CHECKING:
    from .robot import Robot

SCHEMA = "roloma-trajectory"
SCHEMA_VERSION = 1


@dataclass
class Trajectory:
    """A discretized whole-body trajectory with M knots and N = M - 1 intervals.

    Attributes:
        t: Knot times [s], shape (M,).
        q: roloma configurations (MRP base), shape (M, nq).
        v: Velocities (Pinocchio convention), shape (M, nv).
        tau: Joint torques [N m], shape (N, n_j).
        contact_forces: Foot forces in the world frame [N], shape (N, n_feet, 3).
        contact_schedule: Stance flags, shape (M, n_feet).
        contact_normals: Ground normal under each foot, shape (n_feet, 3).
        hand_force: Force applied by the environment at the hand [N], shape (N, 3).
        foot_frames, hand_frame, joint_names: Names matching the robot model.
        robot: Registry name of the robot.
        urdf_sha256: Hash of the URDF the trajectory was planned with.
        friction_coefficient: mu the plan was made for (the SUF, the certificate and the
            controllers' pyramids use it): the ground's times ``1 - friction_margin``.
        friction_margin: The plan's friction margin (``PlanOptions.friction_margin``; 0: planned
            with the ground's mu).
        reach_margin: The plan's reach margin (``PlanOptions.reach_margin``; 0: none); the
            re-check then checks the feet's hip distances (``feet/reach``).
        foot_tilt_deg: The plan's stance-foot tilt bound [deg] (``PlanOptions.foot_tilt_deg``;
            0: none); the re-check then checks the stance feet's tilt (``feet/tilt``).
        task_text: The task specification (TOML) it was planned for.
        problem: The NLP problem that produced it (1 or 3; 0 if hand-made).
        solver: Solver statistics (status, iterations, times, sizes).
        certificate: Independent re-check: maximum violation per constraint group.
        success: True only if the solver converged and the certificate passed.
        extras: Further groups read from or to be written to the file, by path
            (e.g. ``"suf/j2s6s200_end_effector/rho"``) -> array.
    """

    t: NDArray[np.float64]
    q: NDArray[np.float64]
    v: NDArray[np.float64]
    tau: NDArray[np.float64]
    contact_forces: NDArray[np.float64]
    contact_schedule: NDArray[np.bool_]
    contact_normals: NDArray[np.float64]
    hand_force: NDArray[np.float64]
    foot_frames: tuple[str, ...]
    hand_frame: str
    joint_names: tuple[str, ...]
    robot: str
    urdf_sha256: str = ""
    friction_coefficient: float = 0.7
    friction_margin: float = 0.0
    reach_margin: float = 0.0
    foot_tilt_deg: float = 0.0
    task_text: str = ""
    problem: int = 0
    solver: dict[str, Any] = field(default_factory=dict)
    certificate: dict[str, Any] = field(default_factory=dict)
    success: bool = False
    extras: dict[str, NDArray] = field(default_factory=dict)

    @property
    def n_knots(self) -> int:
        return int(self.t.shape[0])

    @property
    def dt_s(self) -> float:
        return float(self.t[1] - self.t[0])

    @property
    def ground_friction_coefficient(self) -> float:
        """mu of the ground (the task's; a simulator's): ``friction_coefficient / (1 - friction_margin)``."""
        if self.friction_margin == 0.0:
            return self.friction_coefficient
        return self.friction_coefficient / (1.0 - self.friction_margin)

    def validate(self) -> None:
        """Check shapes and finiteness; raise :class:`TrajectoryFileError` naming the field."""
        m = self.t.shape[0] if self.t.ndim == 1 else -1
        if m < 2:
            raise TrajectoryFileError("'t' must be a vector of at least 2 knot times")
        n = m - 1
        nf = len(self.foot_frames)
        nj = len(self.joint_names)
        expect = {
            "q": (m, 6 + nj),
            "v": (m, 6 + nj),
            "tau": (n, nj),
            "contact_forces": (n, nf, 3),
            "contact_schedule": (m, nf),
            "contact_normals": (nf, 3),
            "hand_force": (n, 3),
        }
        for name, shape in expect.items():
            arr = getattr(self, name)
            if arr.shape != shape:
                raise TrajectoryFileError(f"'{name}' has shape {arr.shape}, expected {shape}")
            if arr.dtype != bool and not np.all(np.isfinite(arr)):
                raise TrajectoryFileError(f"'{name}' contains NaN or infinite values")
        if not np.all(np.diff(self.t) > 0):
            raise TrajectoryFileError("'t' must be strictly increasing")
        with np.errstate(over="ignore"):  # a huge normal's norm is inf: still nonzero
            norms = np.linalg.norm(self.contact_normals, axis=1)
        if not np.all(norms > 0):
            raise TrajectoryFileError("'contact_normals' must be nonzero vectors")


def data_fingerprint(traj: Trajectory) -> str:
    """SHA-256 of the trajectory data that analyses depend on (motion, torques, forces,
    schedule, ground, friction); analyses stored with a different fingerprint are stale."""
    h = hashlib.sha256()
    for arr in (traj.t, traj.q, traj.v, traj.tau, traj.contact_forces, traj.contact_schedule,
                traj.contact_normals, traj.hand_force, np.array([traj.friction_coefficient])):
        h.update(np.ascontiguousarray(arr).tobytes())
    return h.hexdigest()


def _write_dataset(f: Any, key: str, value: Any) -> None:
    import h5py

    arr = np.asarray(value)
    if arr.dtype.kind in ("O", "U", "S"):
        flat = [v.decode() if isinstance(v, bytes) else str(v) for v in arr.ravel()]
        data = np.array(flat, dtype=object).reshape(arr.shape)
        f.create_dataset(key, data=data, dtype=h5py.string_dtype())
    else:
        f[key] = arr


def urdf_sha256(path: str | os.PathLike) -> str:
    """SHA-256 of a URDF file's bytes (the robot's identity in trajectory files)."""
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


_OWNED = (
    "t", "q", "q_mrp", "v", "tau", "contact_forces", "hand_force", "contact_schedule",
    "contact_normals", "foot_frames", "hand_frame", "joint_names",
)

#: The ``units`` attribute of each dataset the writer owns (per column where they differ;
#: joints: rad and rad/s for revolute joints, m and m/s for prismatic ones; "" for names).
DATASET_UNITS: dict[str, str] = {
    "t": "s",
    "q": "m (base position, world), 1 (quaternion x y z w), rad (joints)",
    "q_mrp": "m (base position, world), 1 (MRP), rad (joints)",
    "v": "m/s (base linear, base frame), rad/s (base angular, base frame), rad/s (joints)",
    "tau": "N m",
    "contact_forces": "N (world frame)",
    "hand_force": "N (world frame, applied by the environment on the hand)",
    "contact_schedule": "1 (true: stance)",
    "contact_normals": "1 (unit vector, world frame)",
    "foot_frames": "", "hand_frame": "", "joint_names": "",
}

#: Units of analysis datasets by the end of their path (``suf/<frame>/rho`` -> N, ...).
EXTRA_UNITS: dict[str, str] = {
    "/rho": "N", "/rho_optimizer": "N", "/exact": "N", "/exact_upper": "N", "/K_lambda": "N/N",
    "feet_xy": "m (world)", "library/base_pose": "m, m, deg",
}


def extra_units(key: str, value: Any) -> str:
    """The ``units`` attribute of analysis dataset ``key``: from :data:`EXTRA_UNITS`, "" for
    text, "unspecified" for other numbers."""
    for suffix, unit in EXTRA_UNITS.items():
        if key == suffix or key.endswith(suffix):
            return unit
    return "" if np.asarray(value).dtype.kind in ("O", "U", "S") else "unspecified"


def save_trajectory(traj: Trajectory, path: str | os.PathLike) -> Path:
    """Write ``traj`` to ``path`` atomically; groups of an existing file that this schema does
    not own (analyses) are kept unless ``traj.extras`` replaces them."""
    import h5py

    from .layout import ConfigLayout

    traj.validate()
    path = Path(path)
    layout = ConfigLayout(n_joints=len(traj.joint_names))
    q_pin = np.array([layout.q_to_pinocchio(q) for q in traj.q])

    fingerprint = data_fingerprint(traj)

    def write(tmp: Path) -> None:
        with h5py.File(tmp, "w") as f:
            if path.exists():
                with h5py.File(path, "r") as old:
                    if old.attrs.get("data_sha256") == fingerprint:
                        for key in old:
                            if key not in _OWNED:
                                old.copy(old[key], f, name=key)
            str_dt = h5py.string_dtype()
            f["t"] = traj.t
            f["q"] = q_pin
            f["q_mrp"] = traj.q
            f["v"] = traj.v
            f["tau"] = traj.tau
            f["contact_forces"] = traj.contact_forces
            f["hand_force"] = traj.hand_force
            f["contact_schedule"] = traj.contact_schedule.astype(bool)
            f["contact_normals"] = traj.contact_normals
            f.create_dataset("foot_frames", data=list(traj.foot_frames), dtype=str_dt)
            f.create_dataset("hand_frame", data=traj.hand_frame, dtype=str_dt)
            f.create_dataset("joint_names", data=list(traj.joint_names), dtype=str_dt)
            for key, value in traj.extras.items():
                if key in f:
                    del f[key]
                _write_dataset(f, key, value)
                f[key].attrs["units"] = extra_units(key, value)
            for key, unit in DATASET_UNITS.items():
                f[key].attrs["units"] = unit

            def label_kept(name: str, obj: Any) -> None:  # groups kept from an older file
                if isinstance(obj, h5py.Dataset) and "units" not in obj.attrs:
                    text = h5py.check_string_dtype(obj.dtype) is not None
                    obj.attrs["units"] = extra_units(name, np.array([""]) if text else np.zeros(1))

            f.visititems(label_kept)
            f.attrs["data_sha256"] = fingerprint
            f.attrs["schema"] = SCHEMA
            f.attrs["schema_version"] = SCHEMA_VERSION
            f.attrs["robot"] = traj.robot
            f.attrs["urdf_sha256"] = traj.urdf_sha256
            f.attrs["friction_coefficient"] = float(traj.friction_coefficient)
            f.attrs["friction_margin"] = float(traj.friction_margin)
            if traj.reach_margin:
                f.attrs["reach_margin"] = float(traj.reach_margin)
            if traj.foot_tilt_deg:
                f.attrs["foot_tilt_deg"] = float(traj.foot_tilt_deg)
            f.attrs["task"] = traj.task_text
            f.attrs["problem"] = int(traj.problem)
            f.attrs["solver"] = json.dumps(traj.solver, default=json_default)
            f.attrs["certificate"] = json.dumps(traj.certificate, default=json_default)
            f.attrs["success"] = bool(traj.success)

    return atomic_write(path, write)


def json_default(obj: Any) -> Any:
    """``json.dumps(default=...)`` for NumPy scalars and arrays."""
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    raise TypeError(f"not JSON serializable: {type(obj).__name__}")


#: Values the ``problem`` attribute may take (0: hand-made, not planned).
PROBLEM_NUMBERS = (0, 1, 2, 3)


def _extras(f: Any) -> dict[str, NDArray]:
    """Every dataset the schema does not own (analysis groups), by path."""
    import h5py

    extras: dict[str, NDArray] = {}

    def collect(name: str, obj: Any) -> None:
        if isinstance(obj, h5py.Dataset) and name.split("/")[0] not in _OWNED:
            if h5py.check_string_dtype(obj.dtype) is not None:
                try:
                    text = obj.asstr()[()]
                except UnicodeDecodeError:
                    raise TrajectoryFileError(f"'{name}' is not valid UTF-8 text") from None
                extras[name] = text if isinstance(text, str) else np.array(text, dtype=object)
            else:
                extras[name] = obj[()]

    f.visititems(collect)
    return extras


def _read(f: Any) -> Trajectory:
    """The trajectory in the open file ``f``; errors name the field (not the file)."""
    schema = attr_value(f, "schema", None)
    if not isinstance(schema, str) or schema != SCHEMA:
        raise TrajectoryFileError("not a roloma trajectory (attribute 'schema' missing)")
    version = attr_int(f, "schema_version", -1, tuple(range(-1, SCHEMA_VERSION + 1)))
    if version > SCHEMA_VERSION:
        raise TrajectoryFileError(f"schema_version {version}; this roloma reads up to {SCHEMA_VERSION}")
    traj = Trajectory(
        t=numbers(f, "t"),
        q=numbers(f, "q_mrp"),
        v=numbers(f, "v"),
        tau=numbers(f, "tau"),
        contact_forces=numbers(f, "contact_forces"),
        contact_schedule=flags(f, "contact_schedule"),
        contact_normals=numbers(f, "contact_normals"),
        hand_force=numbers(f, "hand_force"),
        foot_frames=strings(f, "foot_frames", 1),
        hand_frame=strings(f, "hand_frame", 0),
        joint_names=strings(f, "joint_names", 1),
        robot=attr_text(f, "robot"),
        urdf_sha256=attr_text(f, "urdf_sha256"),
        friction_coefficient=attr_number(f, "friction_coefficient", float("nan")),
        friction_margin=attr_number(f, "friction_margin", 0.0),
        reach_margin=attr_number(f, "reach_margin", 0.0),
        foot_tilt_deg=attr_number(f, "foot_tilt_deg", 0.0),
        task_text=attr_text(f, "task"),
        problem=attr_int(f, "problem", 0, PROBLEM_NUMBERS),
        solver=attr_json(f, "solver"),
        certificate=attr_json(f, "certificate"),
        success=attr_bool(f, "success"),
        extras=_extras(f),
    )
    if not np.isfinite(traj.friction_coefficient) or traj.friction_coefficient <= 0:
        raise TrajectoryFileError("attribute 'friction_coefficient' must be positive and finite")
    for name in MARGIN_RANGES:
        problem = margin_problem(name, getattr(traj, name))
        if problem is not None:
            raise TrajectoryFileError(f"attribute {name!r} {problem}")
    traj.validate()
    return traj


def load_trajectory(path: str | os.PathLike) -> Trajectory:
    """Read and validate a trajectory file.

    Raises:
        TrajectoryFileError: One line naming the file and the missing or malformed field
            (wrong type or dtype, a group where a dataset belongs, a wrong shape, non-finite
            numbers, an attribute that is not what the schema says).
    """
    import h5py

    path = Path(path)
    if not path.is_file():
        raise TrajectoryFileError(f"trajectory file not found: {path}")
    try:
        f = h5py.File(path, "r")
    except OSError as exc:
        raise TrajectoryFileError(f"{path} is not a readable HDF5 file: {exc}") from exc
    try:
        with f:
            return _read(f)
    except TrajectoryFileError as exc:
        raise TrajectoryFileError(f"{path}: {exc}") from None
    except (OSError, KeyError, ValueError, TypeError, RuntimeError) as exc:  # h5py on damaged data
        raise TrajectoryFileError(f"{path}: unreadable data ({type(exc).__name__}: {exc})") from None


def load_trajectory_robot(
    traj: Trajectory,
    source: str | os.PathLike | None = None,
    cache: MutableMapping[str, Robot] | None = None,
) -> Robot:
    """The registry robot named by ``traj.robot`` (:func:`roloma.robot.load_robot`).

    Here and not in :mod:`roloma.robot` because the model layer knows nothing of trajectory
    files; Pinocchio loads only when this is called. ``source`` (the file) goes into the
    error message; ``cache`` (name -> robot) loads each robot once over many files. Check the
    trajectory against the robot afterwards with :func:`roloma.suf.check_trajectory`.
    """
    if not traj.robot:
        where = f"{source}: " if source is not None else ""
        raise TrajectoryFileError(f"{where}attribute 'robot' is empty; cannot pick the robot model")
    if cache is not None and traj.robot in cache:
        return cache[traj.robot]
    from .robot import load_robot

    robot = load_robot(traj.robot)
    if cache is not None:
        cache[traj.robot] = robot
    return robot

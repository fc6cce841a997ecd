"""The robots roloma knows by name, and the robot file that describes any robot without code.

A robot file is TOML (the registry's own robots are such files, shipped in
``roloma/robot_files/``)::

    name = "go1"                                    # display name (default: the file's stem)
    summary = "Unitree Go1"                         # one line for listings
    urdf = "package://go1_description/urdf/go1.urdf"
    srdf = "package://go1_description/srdf/go1.srdf"   # optional: the nominal group_state
    nominal_state = "standing"                      # required with srdf
    feet = ["FL_foot", "RL_foot", "FR_foot", "RR_foot"]  # point-contact frames, in order
    end_effectors = ["gripper"]                     # the first is the hand; [] (default): the
                                                    # base link, for robots without an arm
    [nominal]          # joint angles [rad or m] of the nominal pose (over the SRDF state, or
    FL_calf_joint = -1.5                          # over the neutral pose without an SRDF)
    [locked_joints]    # joints removed from the model, fixed at these values [rad or m]
    finger_joint = 0.0
    [flat_feet.left_foot]  # a rectangular sole: four corner contact points on one schedule
    frame = "left_sole_link"   # centre of the sole; x forward, y left, z out of the ground
    length_m = 0.20            # along x
    width_m = 0.10             # along y

A flat foot named ``left_foot`` contributes the point contacts ``left_foot_toe_left``,
``left_foot_heel_left``, ``left_foot_toe_right`` and ``left_foot_heel_right`` (frames added to
the model at the sole's corners), each with its own friction pyramid; a task's ``stance``,
``foot_positions`` and ``foot_offsets`` name the foot (:func:`roloma.nlp.scenario.resolve`
gives all four its schedule). ``feet`` (point contacts) may then be empty.

Paths are absolute, relative to the robot file's folder, or ``package://NAME/...``: NAME is a
package folder inside the installed ``example-robot-data`` (``package://example-robot-data/...``
is that distribution's own folder, as its URDFs write their mesh paths). The URDFs come from the
``example-robot-data`` wheel, whose Python loader is not shipped in the wheel: the files are
found through the installed distribution's file list. Frame and joint names are checked against
the model when the robot is built (:meth:`roloma.robot.Robot.from_description`).
"""

from __future__ import annotations

import functools
import json
import math
from collections.abc import Mapping
from dataclasses import dataclass, replace
from importlib import metadata, resources
from pathlib import Path
from typing import Any

from .errors import RobotFileError, RobotNotFound, RolomaError

#: The keys of a robot file, in the order the docs list them.
ROBOT_FILE_KEYS = ("name", "summary", "urdf", "srdf", "nominal_state", "feet", "end_effectors", "nominal",
                   "locked_joints", "flat_feet")

#: Keys of a ``[flat_feet.NAME]`` table.
FLAT_FOOT_KEYS = ("frame", "length_m", "width_m")

#: URI scheme of paths inside installed packages.
PACKAGE_SCHEME = "package://"

#: The distribution the registry's URDFs come from.
ROBOT_DATA_DISTRIBUTION = "example-robot-data"


@dataclass(frozen=True)
class FlatFoot:
    """A rectangular sole: ``length_m`` along the frame's x, ``width_m`` along its y, centred
    on ``frame``'s origin; in contact through its four corners (:attr:`CORNERS`)."""

    name: str
    frame: str
    length_m: float
    width_m: float

    #: Corner tags and their signs along (x, y) of the sole frame: the order of the contacts.
    CORNERS = (("toe_left", 1.0, 1.0), ("heel_left", -1.0, 1.0), ("toe_right", 1.0, -1.0), ("heel_right", -1.0, -1.0))

    @property
    def corner_frames(self) -> tuple[str, ...]:
        """The contact point (frame) names of the corners, in :attr:`CORNERS` order."""
        return tuple(f"{self.name}_{tag}" for tag, _, _ in self.CORNERS)

    @property
    def corner_offsets_m(self) -> tuple[tuple[float, float, float], ...]:
        """Corner positions in the sole frame [m], in :attr:`CORNERS` order."""
        return tuple((sx * self.length_m / 2, sy * self.width_m / 2, 0.0) for _, sx, sy in self.CORNERS)


@dataclass(frozen=True)
class RobotDescription:
    """Where a robot's files are and which of its frames and joints play which role.

    Attributes:
        name: Registry or display name.
        urdf: The URDF file (absolute path).
        srdf: The SRDF file with the nominal ``group_state`` (absolute path), or None.
        feet: Frame names of the point feet, in a fixed order (left front, left hind,
            right front, right hind for quadrupeds).
        end_effectors: Frames that manipulate; the first is the hand (the frame of a task's
            hand targets and the default SUF frame). Empty: the hand is the base link.
        nominal_state: Name of the SRDF ``group_state`` used as the nominal standing pose.
        nominal_joints: (joint, value [rad or m]) pairs set in the nominal pose over the SRDF's.
        locked_joints: (joint, value [rad or m]) pairs removed from the model at that value.
        flat_feet: Rectangular soles, each four corner contacts after the point ``feet``.
        summary: One line for listings.
        source: How to load the robot again: its registry name, or the robot file's absolute
            path (what a trajectory file records).
    """

    name: str
    urdf: Path
    srdf: Path | None
    feet: tuple[str, ...]
    end_effectors: tuple[str, ...] = ()
    nominal_state: str | None = None
    nominal_joints: tuple[tuple[str, float], ...] = ()
    locked_joints: tuple[tuple[str, float], ...] = ()
    flat_feet: tuple[FlatFoot, ...] = ()
    summary: str = ""
    source: str = ""

    @property
    def hand(self) -> str | None:
        """The hand frame, or None for the base link (a robot without an arm)."""
        return self.end_effectors[0] if self.end_effectors else None


@functools.lru_cache(maxsize=1)
def example_robot_data_dir() -> Path:
    """The ``robots`` folder of the installed ``example-robot-data`` distribution."""
    try:
        dist = metadata.distribution(ROBOT_DATA_DISTRIBUTION)
    except metadata.PackageNotFoundError as exc:
        raise RolomaError(
            "the package 'example-robot-data' is not installed; `pip install example-robot-data`"
        ) from exc
    for entry in dist.files or ():
        parts = Path(str(entry)).parts
        if "robots" in parts and parts[-1].endswith(".urdf"):
            idx = parts.index("robots")
            return Path(str(dist.locate_file(Path(*parts[: idx + 1]))))
    raise RolomaError("the installed 'example-robot-data' has no robots folder")


def resolve_robot_path(text: str, base_dir: Path, field: str, source: str) -> Path:
    """The file ``text`` names (absolute, relative to ``base_dir`` or ``package://``); raises
    :class:`RobotFileError` naming ``field`` if it does not exist."""
    if text.startswith(PACKAGE_SCHEME):
        package, _, rest = text[len(PACKAGE_SCHEME):].partition("/")
        robots = example_robot_data_dir()
        path = (robots.parent if package == ROBOT_DATA_DISTRIBUTION else robots / package) / rest
    else:
        path = Path(text).expanduser()
        path = path if path.is_absolute() else base_dir / path
    if not path.is_file():
        where = f" (packages are folders of {example_robot_data_dir()})" if text.startswith(PACKAGE_SCHEME) else ""
        raise RobotFileError(source, field, f"file not found: {path}{where}")
    return path.resolve()


def _names(value: Any, field: str, source: str) -> tuple[str, ...]:
    if not isinstance(value, list) or not all(isinstance(v, str) and v for v in value):
        raise RobotFileError(source, field, f"must be a list of frame names, got {value!r}")
    if len(set(value)) != len(value):
        raise RobotFileError(source, field, f"has repeated names: {value}")
    return tuple(value)


def _joint_values(value: Any, field: str, source: str) -> tuple[tuple[str, float], ...]:
    if not isinstance(value, Mapping):
        raise RobotFileError(source, field, f"must be a table of joint = value, got {value!r}")
    out = []
    for joint, x in value.items():
        if isinstance(x, bool) or not isinstance(x, (int, float)) or not math.isfinite(x):
            raise RobotFileError(source, f"{field}.{joint}", f"must be a finite number, got {x!r}")
        out.append((str(joint), float(x)))
    return tuple(out)


def _flat_feet(value: Any, source: str) -> tuple[FlatFoot, ...]:
    if not isinstance(value, Mapping):
        raise RobotFileError(source, "flat_feet", "must be a table of [flat_feet.NAME] tables")
    out = []
    for name, table in value.items():
        where = f"flat_feet.{name}"
        if not isinstance(table, Mapping):
            raise RobotFileError(source, where, f"must be a table with keys {', '.join(FLAT_FOOT_KEYS)}")
        for key in FLAT_FOOT_KEYS:
            if key not in table:
                raise RobotFileError(source, f"{where}.{key}", "is required")
        unknown = sorted(set(table) - set(FLAT_FOOT_KEYS))
        if unknown:
            raise RobotFileError(source, f"{where}.{unknown[0]}", f"unknown key; known keys are: {', '.join(FLAT_FOOT_KEYS)}")
        if not isinstance(table["frame"], str):
            raise RobotFileError(source, f"{where}.frame", f"must be a frame name, got {table['frame']!r}")
        sizes = []
        for key in ("length_m", "width_m"):
            x = table[key]
            if isinstance(x, bool) or not isinstance(x, (int, float)) or not math.isfinite(x) or x <= 0:
                raise RobotFileError(source, f"{where}.{key}", f"must be a positive length [m], got {x!r}")
            sizes.append(float(x))
        out.append(FlatFoot(str(name), table["frame"], *sizes))
    return tuple(out)


def description_from_dict(data: Mapping[str, Any], base_dir: Path, source: str, default_name: str) -> RobotDescription:
    """The description a parsed robot file gives (paths relative to ``base_dir``); every error
    names the file and the field."""
    unknown = sorted(set(data) - set(ROBOT_FILE_KEYS))
    if unknown:
        raise RobotFileError(source, unknown[0], f"unknown key; known keys are: {', '.join(ROBOT_FILE_KEYS)}")
    if "urdf" not in data:
        raise RobotFileError(source, "urdf", "is required")
    flat = _flat_feet(data.get("flat_feet", {}), source)
    for key in ("name", "summary", "urdf", "srdf", "nominal_state"):
        if key in data and not isinstance(data[key], str):
            raise RobotFileError(source, key, f"must be a string, got {data[key]!r}")
    feet = _names(data.get("feet", []), "feet", source)
    if not feet and not flat:
        raise RobotFileError(source, "feet", "needs at least one contact frame (or give flat_feet)")
    srdf = resolve_robot_path(data["srdf"], base_dir, "srdf", source) if "srdf" in data else None
    if srdf is not None and "nominal_state" not in data:
        raise RobotFileError(source, "nominal_state", "is required with an srdf (the name of its group_state)")
    if srdf is None and "nominal_state" in data:
        raise RobotFileError(source, "nominal_state", "needs an srdf that defines it")
    return RobotDescription(
        name=data.get("name", default_name),
        urdf=resolve_robot_path(data["urdf"], base_dir, "urdf", source),
        srdf=srdf,
        feet=feet,
        end_effectors=_names(data.get("end_effectors", []), "end_effectors", source),
        nominal_state=data.get("nominal_state"),
        nominal_joints=_joint_values(data.get("nominal", {}), "nominal", source),
        locked_joints=_joint_values(data.get("locked_joints", {}), "locked_joints", source),
        flat_feet=flat,
        summary=data.get("summary", ""),
        source=source,
    )


def _toml_loads(text: str, source: str) -> dict[str, Any]:
    try:
        import tomllib
    except ModuleNotFoundError:  # Python 3.10
        import tomli as tomllib
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise RobotFileError(source, "file", f"is not valid TOML: {exc}") from None


def read_robot_file(path: str | Path) -> RobotDescription:
    """The description in robot file ``path`` (see the module docstring for the format)."""
    path = Path(path).expanduser().resolve()
    if not path.is_file():
        raise RobotFileError(str(path), "file", "not found")
    return description_from_dict(_toml_loads(path.read_text(), str(path)), path.parent, str(path), path.stem)


def _registry() -> dict[str, RobotDescription]:
    """The robot files shipped in ``roloma/robot_files``, by name (their source is the name)."""
    out: dict[str, RobotDescription] = {}
    folder = resources.files("roloma") / "robot_files"
    for entry in sorted(folder.iterdir(), key=lambda e: e.name):
        if entry.name.endswith(".toml"):
            stem = entry.name[: -len(".toml")]
            data = _toml_loads(entry.read_text(), entry.name)
            desc = description_from_dict(data, Path(str(folder)), stem, stem)
            if desc.name != stem:
                raise RolomaError(f"registry file {entry.name} names the robot {desc.name!r}, not {stem!r}")
            out[stem] = desc
    return out


ROBOTS: dict[str, RobotDescription] = _registry()

DEFAULT_ROBOT = "anymal_kinova"


def describe(name: str) -> RobotDescription:
    """The registry entry of ``name``; an unknown name lists the known ones."""
    try:
        return ROBOTS[name]
    except KeyError:
        raise RobotNotFound(
            f"unknown robot {name!r}; known robots are: {', '.join(sorted(ROBOTS))} "
            "(or give a robot file, NAME.toml)"
        ) from None


def is_robot_file(spec: str | Path) -> bool:
    """Whether ``spec`` names a robot file (ends with ``.toml``) rather than a registry name."""
    return str(spec).endswith(".toml")


#: The first line of a robot file's text kept as a robot spec (a task's ``[robot]`` table), then
#: the robot's name.
ROBOT_TEXT_MARK = "# robot file text: "

#: Where errors of a robot file's text (a task's ``[robot]`` table) say they are.
ROBOT_TABLE_SOURCE = "the task's [robot] table"


def is_robot_text(spec: str | Path) -> bool:
    """Whether ``spec`` is a robot file's text (:func:`robot_file_text`), not a name or path."""
    return isinstance(spec, str) and spec.startswith(ROBOT_TEXT_MARK)


def robot_file_text(desc: RobotDescription) -> str:
    """``desc`` as the text of a robot file with absolute paths, behind :data:`ROBOT_TEXT_MARK`:
    the robot spec of a task whose file has a ``[robot]`` table (what trajectory files then
    record as the robot, so they need no other file). :func:`robot_description` reads it back."""
    v = json.dumps  # a JSON string (or list of strings) is a TOML basic string (array)
    lines = [f"{ROBOT_TEXT_MARK}{desc.name}", f"name = {v(desc.name)}", f"summary = {v(desc.summary)}",
             f"urdf = {v(str(desc.urdf))}"]
    if desc.srdf is not None:
        lines += [f"srdf = {v(str(desc.srdf))}", f"nominal_state = {v(desc.nominal_state)}"]
    lines += [f"feet = {v(list(desc.feet))}", f"end_effectors = {v(list(desc.end_effectors))}"]
    for table, pairs in (("nominal", desc.nominal_joints), ("locked_joints", desc.locked_joints)):
        if pairs:
            lines += [f"[{table}]", *(f"{v(joint)} = {float(x)!r}" for joint, x in pairs)]
    for foot in desc.flat_feet:
        lines += [f"[flat_feet.{v(foot.name)}]", f"frame = {v(foot.frame)}", f"length_m = {float(foot.length_m)!r}",
                  f"width_m = {float(foot.width_m)!r}"]
    return "\n".join(lines) + "\n"


def robot_description(spec: str | Path) -> RobotDescription:
    """The description of a registry name, of a robot file (a path ending with ``.toml``) or
    of a robot file's text (:func:`robot_file_text`; its source is the text itself)."""
    if is_robot_text(spec):
        data = _toml_loads(str(spec), ROBOT_TABLE_SOURCE)
        desc = description_from_dict(data, Path.cwd(), ROBOT_TABLE_SOURCE, str(data.get("name", "robot")))
        return replace(desc, source=str(spec))
    return read_robot_file(spec) if is_robot_file(spec) else describe(str(spec))

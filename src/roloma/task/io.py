"""The task text format: the one TOML writer (:func:`task_to_text`) and reader
(:func:`task_from_text`, :func:`task_from_dict`, :func:`load_task`).

Trajectory files store the text of :func:`task_to_text`, which writes every field of the task,
so :func:`task_from_text` rebuilds it exactly (floats as their shortest round-trip ``repr``,
placeholders as TOML's ``nan``). Hand-written files may instead start from a preset
(``preset = "wheel"`` and its keyword parameters in ``[params]``) and override fields.

Layout (top-level keys before tables, as TOML requires)::

    name, robot, objective, fix_initial_configuration, duration_s, rate_hz,
    friction_coefficient, swing_height_m, foot_box_m, preset (files only)
    [ground] normal          [base] position, yaw_deg
    [stance] <foot> = [[t0, t1], ...]
    [foot_positions] / [foot_offsets] <foot> = [[x, y, z], ...]
    [hand] force             [[hand.segments]] kind, t_start, t_end, ..., frame (default: the hand)
    [params]                 the preset's parameters (kept for the record)
    [robot]                  instead of ``robot = NAME``: the robot itself, the keys of a robot
                             file (:mod:`roloma.robots`; paths relative to the task file)

A ``[robot]`` table becomes the task's ``robot``: the robot file's text with absolute paths
(:func:`roloma.robots.robot_file_text`), which the writer turns back into the table.
"""

from __future__ import annotations

import re
from collections.abc import Mapping
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import RobotFileError, TaskError
from ..robots import ROBOT_TABLE_SOURCE, description_from_dict, is_robot_text, robot_file_text
from .presets import PRESETS, preset_task
from . import schema
from .spec import (KIND_FIELDS, KIND_REQUIRED, OBJECTIVES, ORIENTATION_FIELDS, ORIENTATION_MODES,
                   ORIENTATION_REQUIRED, SEGMENT_KINDS, HandSegment, Task)

#: NumPy scalar reprs (``np.float64(0.85)``, ``np.True_``) found in task texts written by early
#: versions, which recorded preset parameters with ``repr``; unwrapped before parsing.
_LEGACY_NUMPY_SCALAR = re.compile(r"np\.(?:float|int|uint|bool|str)_?\d*\(([^()]*)\)|np\.(True|False)_")

#: Characters a TOML basic string must escape (control characters but tab).
_CONTROL = re.compile(r"[\x00-\x08\x0a-\x1f\x7f]")

#: Keys TOML accepts without quotes.
_BARE_KEY = re.compile(r"^[A-Za-z0-9_-]+$")


# ---------------------------------------------------------------------- writer
def _toml_value(value: Any, where: str) -> str:
    """A TOML literal for a bool, number, string or (nested) sequence; NaN as ``nan``."""
    if isinstance(value, (bool, np.bool_)):
        return "true" if value else "false"
    if isinstance(value, (int, np.integer)):
        return str(int(value))
    if isinstance(value, (float, np.floating)):
        return repr(float(value))  # 'nan', 'inf' and '-inf' are TOML floats too
    if isinstance(value, str):  # a TOML basic string: backslash, quote and control characters escaped
        return '"' + _CONTROL.sub(lambda m: f"\\u{ord(m.group()):04x}", value.replace("\\", "\\\\").replace('"', '\\"')) + '"'
    if isinstance(value, (list, tuple, np.ndarray)):
        return "[" + ", ".join(_toml_value(v, where) for v in list(value)) + "]"
    raise TaskError(where, f"cannot write a {type(value).__name__} into the task text")


def _key(name: str) -> str:
    return name if _BARE_KEY.match(name) else _toml_value(name, "key")


def _segment_lines(seg: HandSegment, where: str) -> list[str]:
    lines = ["[[hand.segments]]", f"kind = {_toml_value(seg.kind, where)}",
             f"t_start = {_toml_value(float(seg.t_start), where)}", f"t_end = {_toml_value(float(seg.t_end), where)}"]
    if seg.kind == "arc":
        lines.append(f"sweep_deg = {_toml_value(float(seg.sweep_deg), where)}")  # 360 and 360.0 write alike
    lines.append(f"orientation = {_toml_value(seg.orientation, where)}")
    if seg.frame is not None:
        lines.append(f"frame = {_toml_value(seg.frame, where)}")
    used = KIND_FIELDS.get(seg.kind, ()) + ORIENTATION_FIELDS.get(seg.orientation, ())  # what the reader accepts
    for key in ("position", "start", "end", "center", "axis", "positions", "times", "rotation",
                "hand_axis", "direction"):
        value = getattr(seg, key) if key in used else None
        if value is not None:
            lines.append(f"{key} = {_toml_value(value, f'{where}.{key}')}")
    return lines


def task_to_text(task: Task) -> str:
    """``task`` as TOML with every field, so :func:`task_from_text` rebuilds it exactly (the
    text stored in trajectory files)."""
    v = _toml_value
    lines = [f"# task {task.name}"]
    for key in ("name", "robot", "objective", "fix_initial_configuration"):
        if not (key == "robot" and is_robot_text(task.robot)):  # a [robot] table, written last
            lines.append(f"{key} = {v(getattr(task, key), key)}")
    for key in ("duration_s", "rate_hz", "friction_coefficient", "swing_height_m", "foot_box_m"):
        lines.append(f"{key} = {v(float(getattr(task, key)), key)}")  # 10 and 10.0 write alike
    lines += ["", "[ground]", f"normal = {v(task.ground_normal, 'ground.normal')}", "", "[base]"]
    if task.base_position is not None:
        lines.append(f"position = {v(task.base_position, 'base.position')}")
    lines.append(f"yaw_deg = {v(float(task.base_yaw_deg), 'base.yaw_deg')}")
    for table in ("stance", "foot_positions", "foot_offsets"):
        entries = getattr(task, table)
        if entries:
            lines += ["", f"[{table}]"]
            lines += [f"{_key(foot)} = {v([list(x) for x in xs], f'{table}.{foot}')}" for foot, xs in entries.items()]
    lines += ["", "[hand]", f"force = {v(task.hand_force, 'hand.force')}"]
    for i, seg in enumerate(task.hand_segments):
        lines += ["", *_segment_lines(seg, f"hand.segments[{i}]")]
    if task.params:
        lines += ["", "[params]"]
        lines += [f"{_key(k)} = {v(x, f'params.{k}')}" for k, x in task.params.items()]
    if is_robot_text(task.robot):  # the robot file's text, its tables under [robot]
        lines += ["", "[robot]"] + [f"[robot.{line[1:]}" if line.startswith("[") else line
                                    for line in task.robot.splitlines()[1:]]
    return "\n".join(lines) + "\n"


# ---------------------------------------------------------------------- reader
#: ``[[hand.segments]]``: one definition per key (which kinds and modes use it: :data:`KIND_FIELDS`,
#: :data:`ORIENTATION_FIELDS`).
SEGMENT_FIELDS: dict[str, schema.Field] = {
    "kind": schema.Field(schema.choice(SEGMENT_KINDS), "hold, line, arc or waypoints"),
    "t_start": schema.Field(schema.nonnegative, "start of the segment [s]"),
    "t_end": schema.Field(schema.nonnegative, "end of the segment [s]"),
    "position": schema.Field(schema.vector3, "hold: the hand's position [m, world]"),
    "start": schema.Field(schema.vector3, "line, arc: start point [m, world]"),
    "end": schema.Field(schema.vector3, "line: end point [m, world]"),
    "center": schema.Field(schema.vector3, "arc: center [m, world]"),
    "axis": schema.Field(schema.unit, "arc: rotation axis (unit, world; right-hand rule)"),
    "sweep_deg": schema.Field(schema.number, "arc: swept angle [deg]"),
    "positions": schema.Field(schema.list_of(schema.vector3_placeholder, min_length=2),
                              "waypoints: points [m, world]; NaN: the hand's initial position"),
    "times": schema.Field(schema.list_of(schema.number, min_length=2), "waypoints: times [s], one per point"),
    "orientation": schema.Field(schema.choice(ORIENTATION_MODES), "free, fixed, follow or axis"),
    "rotation": schema.Field(schema.rotation, "fixed, follow: the hand's rotation matrix (world)"),
    "hand_axis": schema.Field(schema.unit, "axis: unit vector in the hand frame (default [1, 0, 0])"),
    "direction": schema.Field(schema.unit, "axis: unit vector in the world the hand axis keeps to"),
    "frame": schema.Field(schema.text, "the end effector the segment moves (default: the robot's hand)"),
}
GROUND_FIELDS = {"normal": schema.Field(schema.upward_unit, "unit normal of the ground plane (world, z > 0)")}
BASE_FIELDS = {
    "position": schema.Field(schema.vector3_placeholder, "initial base position [m, world]; NaN: nominal"),
    "yaw_deg": schema.Field(schema.number, "initial base yaw about world z [deg]"),
}
HAND_FIELDS = {
    "force": schema.Field(schema.vector3, "constant force the environment applies at the hand [N, world]"),
    "segments": schema.Field(schema.list_of(schema.mapping), "the hand's path ([[hand.segments]])"),
}
def _robot_spec(value: Any, where: str) -> str | dict[str, Any]:
    """``robot``: a name or robot file path (text), or a ``[robot]`` table (read against the
    task file's folder in :func:`task_from_dict`)."""
    return schema.mapping(value, where) if isinstance(value, Mapping) else schema.text(value, where)


#: The top level of a task file: one definition per key.
TASK_FIELDS: dict[str, schema.Field] = {
    "name": schema.Field(schema.text, "display name (default output files are named after it)"),
    "robot": schema.Field(_robot_spec, "registry name or robot file (.toml) of the robot, or a [robot] table"),
    "objective": schema.Field(schema.choice(OBJECTIVES), "baseline or feasibility"),
    "fix_initial_configuration": schema.Field(schema.boolean, "pin q_1 to the initial configuration"),
    "duration_s": schema.Field(schema.positive, "horizon [s]"),
    "rate_hz": schema.Field(schema.positive, "knots per second [Hz]"),
    "friction_coefficient": schema.Field(schema.positive, "mu of the ground"),
    "swing_height_m": schema.Field(schema.nonnegative, "minimum swing foot height at mid-swing [m]"),
    "foot_box_m": schema.Field(schema.nonnegative, "foot location box half-width [m] (0: feet as given)"),
    "preset": schema.Field(schema.text, "start from this preset (files only)"),
    "params": schema.Field(schema.plain_table, "the preset's parameters (numbers, strings, booleans, lists)"),
    "ground": schema.Field(schema.sub_table(GROUND_FIELDS), "[ground]"),
    "base": schema.Field(schema.sub_table(BASE_FIELDS), "[base]"),
    "stance": schema.Field(schema.foot_map(schema.list_of(schema.interval)), "per foot, stance intervals [s]"),
    "foot_positions": schema.Field(schema.foot_map(schema.list_of(schema.vector3)),
                                   "per foot, positions of its later stance phases [m, world]"),
    "foot_offsets": schema.Field(schema.foot_map(schema.list_of(schema.vector3)),
                                 "per foot, displacements of its later stance phases [m, world]"),
    "hand": schema.Field(schema.sub_table(HAND_FIELDS), "[hand]"),
}

#: Fields of a task file, and of the text :func:`task_to_text` writes.
KNOWN_FIELDS = frozenset(TASK_FIELDS)


def task_from_dict(data: Mapping[str, Any], base_dir: Path | None = None) -> Task:
    """Build a task from a parsed TOML/YAML mapping; a ``preset`` key starts from a preset
    (called with ``params``), other fields override it. Every key, type and range is checked
    (:mod:`.schema`); errors are :class:`TaskError` naming the field (``robot.urdf``, ... in a
    ``[robot]`` table, whose relative paths start at ``base_dir``, default the working
    directory)."""
    d = schema.read_table(data, "", TASK_FIELDS)
    if isinstance(d.get("robot"), Mapping):
        table = d["robot"]
        try:
            desc = description_from_dict(table, base_dir or Path.cwd(), ROBOT_TABLE_SOURCE, str(table.get("name", "robot")))
        except RobotFileError as exc:  # a task's error, naming the table's key
            raise TaskError(f"robot.{exc.field}", exc.problem) from None
        d["robot"] = robot_file_text(desc)
    kwargs: dict[str, Any] = {}
    if "preset" in d:
        base = preset_task(d["preset"], **d.get("params", {}))
    else:
        if "name" not in d:
            raise TaskError("name", "is required (or give a 'preset')")
        base = Task(name=d["name"])
        if "params" in d:
            kwargs["params"] = d["params"]
    for key in ("name", "robot", "objective", "fix_initial_configuration", "duration_s", "rate_hz",
                "friction_coefficient", "swing_height_m", "foot_box_m", "stance", "foot_positions", "foot_offsets"):
        if key in d:
            kwargs[key] = d[key]
    if "ground" in d and "normal" in d["ground"]:
        kwargs["ground_normal"] = d["ground"]["normal"]
    renamed = {("base", "position"): "base_position", ("base", "yaw_deg"): "base_yaw_deg", ("hand", "force"): "hand_force"}
    for (table, key), name in renamed.items():
        if key in d.get(table, {}):
            kwargs[name] = d[table][key]
    if "segments" in d.get("hand", {}):
        kwargs["hand_segments"] = tuple(
            _segment_from_dict(s, f"hand.segments[{i}]") for i, s in enumerate(d["hand"]["segments"])
        )
    return replace(base, **kwargs).validate()


def _segment_from_dict(raw: Mapping[str, Any], where: str) -> HandSegment:
    """One ``[[hand.segments]]`` table: known keys only, each used by the segment's kind or
    orientation, the required ones present."""
    if "kind" not in raw:
        raise TaskError(f"{where}.kind", f"is required (one of {', '.join(SEGMENT_KINDS)})")
    d = schema.read_table(raw, where, SEGMENT_FIELDS, table="[[hand.segments]]")
    kind, mode = d["kind"], d.get("orientation", "free")
    if "t_start" not in d or "t_end" not in d:
        raise TaskError(where, "needs t_start and t_end")
    used = {"kind", "t_start", "t_end", "orientation", "frame", *KIND_FIELDS[kind], *ORIENTATION_FIELDS[mode]}
    for key in d:
        if key not in used:
            raise TaskError(f"{where}.{key}", f"has no effect on a '{kind}' segment with orientation '{mode}' "
                            f"(its keys: {', '.join(sorted(used))})")
    for key in KIND_REQUIRED[kind] + ORIENTATION_REQUIRED[mode]:
        if key not in d:
            raise TaskError(f"{where}.{key}", f"is required for a '{kind}' segment with orientation '{mode}'")
    kw = {k: v for k, v in d.items() if k not in ("positions", "times")}
    if kind == "waypoints":  # nan components: the hand's initial position
        kw["positions"], kw["times"] = np.array(d["positions"]), np.array(d["times"])
    if mode == "axis" and "hand_axis" not in d:
        kw["hand_axis"] = schema.unit([1.0, 0.0, 0.0], f"{where}.hand_axis")
    return HandSegment(**kw)


def _toml_loads(text: str, source: str) -> dict[str, Any]:
    try:
        import tomllib
    except ModuleNotFoundError:  # Python 3.10
        import tomli as tomllib
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise TaskError("file", f"{source} is not valid TOML: {' '.join(str(exc).split())}") from None


def task_from_text(text: str, source: str = "the task text", base_dir: Path | None = None) -> Task:
    """The task a TOML text describes (the text of :func:`task_to_text`, a task file, or the
    task text of an older trajectory file); raises :class:`TaskError` naming the field.
    ``base_dir``: where a ``[robot]`` table's relative paths start (default: the working directory)."""
    clean = _LEGACY_NUMPY_SCALAR.sub(lambda m: m.group(1) if m.group(1) is not None else m.group(2).lower(), text)
    return task_from_dict(_toml_loads(clean, source), base_dir)


def _read_text(path: Path) -> str:
    """The text of a task file: UTF-8 without NUL bytes (a binary file is an error, not a
    traceback)."""
    try:
        raw = path.read_bytes()
    except OSError as exc:
        raise TaskError("file", f"cannot read {path}: {exc.strerror or exc}") from None
    if b"\0" in raw:
        raise TaskError("file", f"{path.name} is a binary file (it contains NUL bytes), not a task text")
    try:
        return raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise TaskError("file", f"{path.name} is not UTF-8 text (byte 0x{raw[exc.start]:02x} at offset "
                        f"{exc.start})") from None


def load_task(path: str | Path) -> Task:
    """Read a task from a TOML file (or a preset name such as ``wheel``)."""
    path_s = str(path)
    if not path_s.endswith((".toml", ".yaml", ".yml")):
        return preset_task(path_s)
    p = Path(path_s)
    if not p.is_file():
        raise TaskError("file", f"task file not found: {p}")
    text = _read_text(p)
    if p.suffix == ".toml":
        return _robot_file_beside(task_from_text(text, p.name, p.parent), p)
    try:
        import yaml
    except ModuleNotFoundError:
        raise TaskError("file", "reading YAML needs PyYAML (`pip install pyyaml`); use TOML") from None
    try:
        data = yaml.safe_load(text)  # safe: a !!python tag is an error, never a call
    except yaml.YAMLError as exc:
        raise TaskError("file", f"{p.name} is not valid YAML (or uses a tag other than YAML's own): "
                        f"{' '.join(str(exc).split())}") from None
    if not isinstance(data, dict):
        raise TaskError("file", f"{p.name} must contain a table of fields")
    return _robot_file_beside(task_from_dict(data, p.parent), p)


def _robot_file_beside(task: Task, path: Path) -> Task:
    """``task`` with a relative robot file (``robot = "my_robot.toml"``) taken relative to the
    task file's folder ``path.parent``."""
    robot = Path(task.robot)
    if task.robot.endswith(".toml") and not robot.is_absolute():
        return replace(task, robot=str((path.parent / robot).resolve()))
    return task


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
    [hand] force             [[hand.segments]] kind, t_start, t_end, ...
    [params]                 the preset's parameters (kept for the record)
"""

from __future__ import annotations

import math
import re
from collections.abc import Mapping
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import TaskError
from .presets import PRESETS, preset_task
from .spec import ORIENTATION_MODES, SEGMENT_KINDS, HandSegment, Task, _number, _unit, _vector

#: Fields of a task file, and of the text :func:`task_to_text` writes.
KNOWN_FIELDS = frozenset({
    "name", "robot", "duration_s", "rate_hz", "friction_coefficient", "ground", "stance",
    "foot_positions", "foot_offsets", "hand", "base", "objective", "swing_height_m",
    "fix_initial_configuration", "preset", "params", "foot_box_m",
})

#: NumPy scalar reprs (``np.float64(0.85)``, ``np.True_``) found in task texts written by early
#: versions, which recorded preset parameters with ``repr``; unwrapped before parsing.
_LEGACY_NUMPY_SCALAR = re.compile(r"np\.(?:float|int|uint|bool|str)_?\d*\(([^()]*)\)|np\.(True|False)_")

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
    if isinstance(value, str):
        return '"' + value.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(value, (list, tuple, np.ndarray)):
        return "[" + ", ".join(_toml_value(v, where) for v in list(value)) + "]"
    raise TaskError(where, f"cannot write a {type(value).__name__} into the task text")


def _key(name: str) -> str:
    return name if _BARE_KEY.match(name) else _toml_value(name, "key")


def _segment_lines(seg: HandSegment, where: str) -> list[str]:
    lines = ["[[hand.segments]]", f"kind = {_toml_value(seg.kind, where)}",
             f"t_start = {_toml_value(seg.t_start, where)}", f"t_end = {_toml_value(seg.t_end, where)}"]
    if seg.kind == "arc" or seg.sweep_deg:
        lines.append(f"sweep_deg = {_toml_value(seg.sweep_deg, where)}")
    lines.append(f"orientation = {_toml_value(seg.orientation, where)}")
    for key in ("position", "start", "end", "center", "axis", "positions", "times", "rotation",
                "hand_axis", "direction"):
        value = getattr(seg, key)
        if value is not None:
            lines.append(f"{key} = {_toml_value(value, f'{where}.{key}')}")
    return lines


def task_to_text(task: Task) -> str:
    """``task`` as TOML with every field, so :func:`task_from_text` rebuilds it exactly (the
    text stored in trajectory files)."""
    v = _toml_value
    lines = [f"# task {task.name}"]
    for key in ("name", "robot", "objective", "fix_initial_configuration"):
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
    return "\n".join(lines) + "\n"


# ---------------------------------------------------------------------- reader
def _steps(data: Any, table: str) -> dict[str, list[np.ndarray]]:
    return {foot: [_vector(p, f"{table}.{foot}") for p in pts] for foot, pts in dict(data).items()}


def task_from_dict(data: Mapping[str, Any]) -> Task:
    """Build a task from a parsed TOML/YAML mapping; a ``preset`` key starts from a preset
    (called with ``params``), other fields override it."""
    data = dict(data)
    for key in data:
        if key not in KNOWN_FIELDS:
            raise TaskError(key, f"unknown field; known fields are: {', '.join(sorted(KNOWN_FIELDS))}")
    kwargs: dict[str, Any] = {}
    if "preset" in data:
        base = preset_task(str(data["preset"]), **dict(data.get("params", {})))
    else:
        if "name" not in data:
            raise TaskError("name", "is required (or give a 'preset')")
        base = Task(name=str(data["name"]))
        if "params" in data:
            kwargs["params"] = dict(data["params"])
    for key in ("duration_s", "rate_hz", "friction_coefficient"):
        if key in data:
            kwargs[key] = _number(data[key], key, positive=True)
    for key in ("swing_height_m", "foot_box_m"):
        if key in data:
            kwargs[key] = _number(data[key], key, nonnegative=True)
    for key in ("name", "robot", "objective"):
        if key in data:
            kwargs[key] = str(data[key])
    if "fix_initial_configuration" in data:
        kwargs["fix_initial_configuration"] = bool(data["fix_initial_configuration"])
    if "ground" in data:
        kwargs["ground_normal"] = _unit(data["ground"].get("normal", [0, 0, 1]), "ground.normal")
    if "stance" in data:
        stance = {}
        for foot, intervals in dict(data["stance"]).items():
            try:
                stance[foot] = [(float(a), float(b)) for a, b in intervals]
            except (TypeError, ValueError):
                raise TaskError(f"stance.{foot}", "must be a list of [t0, t1] pairs") from None
            for a, b in stance[foot]:
                if not (math.isfinite(a) and math.isfinite(b)) or b < a:
                    raise TaskError(f"stance.{foot}", f"interval [{a}, {b}] is not increasing/finite")
        kwargs["stance"] = stance
    for table in ("foot_positions", "foot_offsets"):
        if table in data:
            kwargs[table] = _steps(data[table], table)
    if "base" in data:
        base_d = dict(data["base"])
        if "position" in base_d:  # nan: the robot's nominal value
            kwargs["base_position"] = _vector(base_d["position"], "base.position", allow_nan=True)
        if "yaw_deg" in base_d:
            kwargs["base_yaw_deg"] = _number(base_d["yaw_deg"], "base.yaw_deg")
    if "hand" in data:
        hand = dict(data["hand"])
        if "force" in hand:
            kwargs["hand_force"] = _vector(hand["force"], "hand.force")
        if "segments" in hand:
            kwargs["hand_segments"] = tuple(
                _segment_from_dict(s, f"hand.segments[{i}]") for i, s in enumerate(hand["segments"])
            )
    return replace(base, **kwargs).validate()


def _rotation(value: Any, where: str) -> np.ndarray:
    rot = np.asarray(value, dtype=float)
    if rot.shape != (3, 3) or not np.allclose(rot @ rot.T, np.eye(3), atol=1e-6):
        raise TaskError(where, "must be a 3x3 rotation matrix")
    return rot


def _segment_from_dict(d: Mapping[str, Any], where: str) -> HandSegment:
    d = dict(d)
    kind = d.get("kind")
    if kind not in SEGMENT_KINDS:
        raise TaskError(f"{where}.kind", f"must be one of {SEGMENT_KINDS}, got {kind!r}")
    if "t_start" not in d or "t_end" not in d:
        raise TaskError(where, "needs t_start and t_end")
    kw: dict[str, Any] = dict(
        kind=kind,
        t_start=_number(d["t_start"], f"{where}.t_start", nonnegative=True),
        t_end=_number(d["t_end"], f"{where}.t_end", nonnegative=True),
    )
    need = {"line": ("start", "end"), "arc": ("start", "center", "axis", "sweep_deg"), "waypoints": ("positions", "times")}
    for key in need.get(kind, ()):
        if key not in d:
            raise TaskError(f"{where}.{key}", f"is required for a '{kind}' segment")
    for key in ("position", "start", "end", "center"):
        if key in d:
            kw[key] = _vector(d[key], f"{where}.{key}")
    if "axis" in d:
        kw["axis"] = _unit(d["axis"], f"{where}.axis")
    if "sweep_deg" in d:
        kw["sweep_deg"] = _number(d["sweep_deg"], f"{where}.sweep_deg")
    if kind == "waypoints":  # nan components: the hand's initial position
        pts = np.array([_vector(p, f"{where}.positions", allow_nan=True) for p in d["positions"]])
        times = np.array([_number(t, f"{where}.times") for t in d["times"]])
        if len(pts) != len(times) or len(pts) < 2 or np.any(np.diff(times) <= 0):
            raise TaskError(f"{where}.times", "needs >= 2 increasing times, one per position")
        kw["positions"], kw["times"] = pts, times
    mode = d.get("orientation", "free")
    if mode not in ORIENTATION_MODES:
        raise TaskError(f"{where}.orientation", f"must be one of {ORIENTATION_MODES}, got {mode!r}")
    kw["orientation"] = mode
    if "rotation" in d:
        kw["rotation"] = _rotation(d["rotation"], f"{where}.rotation")
    if mode in ("fixed", "follow"):
        if "rotation" not in d:
            raise TaskError(f"{where}.rotation", f"is required for orientation '{mode}'")
        if mode == "follow" and kind != "arc":
            raise TaskError(f"{where}.orientation", "'follow' needs an 'arc' segment")
    if mode == "axis" or "hand_axis" in d:
        kw["hand_axis"] = _unit(d.get("hand_axis", [1, 0, 0]), f"{where}.hand_axis")
    if mode == "axis" and "direction" not in d:
        raise TaskError(f"{where}.direction", "is required for orientation 'axis'")
    if "direction" in d:
        kw["direction"] = _unit(d["direction"], f"{where}.direction")
    return HandSegment(**kw)


def _toml_loads(text: str, source: str) -> dict[str, Any]:
    try:
        import tomllib
    except ModuleNotFoundError:  # Python 3.10
        import tomli as tomllib
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise TaskError("file", f"{source} is not valid TOML: {exc}") from None


def task_from_text(text: str, source: str = "the task text") -> Task:
    """The task a TOML text describes (the text of :func:`task_to_text`, a task file, or the
    task text of an older trajectory file); raises :class:`TaskError` naming the field."""
    clean = _LEGACY_NUMPY_SCALAR.sub(lambda m: m.group(1) if m.group(1) is not None else m.group(2).lower(), text)
    return task_from_dict(_toml_loads(clean, source))


def load_task(path: str | Path) -> Task:
    """Read a task from a TOML file (or a preset name such as ``wheel``)."""
    path_s = str(path)
    if not path_s.endswith((".toml", ".yaml", ".yml")):
        return preset_task(path_s)
    p = Path(path_s)
    if not p.is_file():
        raise TaskError("file", f"task file not found: {p}")
    text = p.read_text()
    if p.suffix == ".toml":
        return task_from_text(text, p.name)
    try:
        import yaml
    except ModuleNotFoundError:
        raise TaskError("file", "reading YAML needs PyYAML (`pip install pyyaml`); use TOML") from None
    data = yaml.safe_load(text)
    if not isinstance(data, dict):
        raise TaskError("file", f"{p.name} must contain a table of fields")
    return task_from_dict(data)


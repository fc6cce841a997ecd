"""The task object of a trajectory (wheel, lever), rebuilt from the task text in its file.

Trajectory files store the task as the text of :func:`roloma.planner.task_to_text`: a few
``key = value`` lines and a ``[params]`` table with the preset's keyword parameters, whose
values are Python ``repr``\\ s (NumPy scalars appear as ``np.float64(0.85)``). This module
reads that text without evaluating code (``ast.literal_eval`` after unwrapping NumPy scalar
reprs) and, for a preset name, rebuilds the :class:`roloma.task.Task` with
:func:`roloma.presets.preset_task`. Geometry comes from the preset's parameters:

* ``wheel``: a ring about the hand arc's centre and axis, of the arc's radius;
* ``lever``: a bar from the arc's centre (the pivot) to the handle, turning about the arc's
  axis by its sweep;
* other tasks: nothing to draw.
"""

from __future__ import annotations

import ast
import math
import re
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .errors import VizError

_NUMPY_SCALAR = re.compile(r"np\.(?:float|int|uint|bool|str)_?\d*\(([^()]*)\)|np\.(True|False)_")


def parse_task_text(text: str) -> dict[str, Any]:
    """``{"name": ..., ..., "params": {...}}`` from a task text; raises :class:`VizError`
    naming the line it cannot read."""
    out: dict[str, Any] = {}
    table: dict[str, Any] = out
    for number, raw in enumerate(text.splitlines(), start=1):
        line = raw.strip()
        if not line or line.startswith("#"):
            continue
        if line.startswith("[") and line.endswith("]"):
            table = out.setdefault(line[1:-1].strip(), {})
            continue
        key, sep, value = line.partition("=")
        if not sep:
            raise VizError(f"task text line {number}: expected 'key = value', got {raw!r}")
        clean = _NUMPY_SCALAR.sub(lambda m: m.group(1) if m.group(1) is not None else m.group(2), value.strip())
        try:
            table[key.strip()] = ast.literal_eval(clean)
        except (ValueError, SyntaxError):
            raise VizError(f"task text line {number}: cannot read the value of {key.strip()!r}: {value.strip()!r}") from None
    return out


def task_from_text(text: str):  # noqa: ANN201 - roloma.task.Task or None
    """The preset task the text describes (with its stored parameters and rate), or None if
    the text names no preset."""
    from ..presets import PRESETS, preset_task

    fields = parse_task_text(text)
    name = fields.get("name")
    if name not in PRESETS:
        return None
    params = dict(fields.get("params", {}))
    for key in ("duration_s", "rate_hz", "robot", "objective"):
        if key in fields:
            params[key] = fields[key]
    return preset_task(name, **params)


@dataclass(frozen=True)
class TaskObject:
    """What to draw for a task.

    Attributes:
        kind: ``"wheel"``, ``"lever"`` or ``"none"``.
        center: Wheel centre or lever pivot [m, world].
        axis: Unit rotation axis (world): wheel axis or lever hinge.
        radius_m: Wheel radius [m] (0 for a lever).
        length_m: Lever length [m] (0 for a wheel).
        start: Unit direction from the pivot to the lever handle at rest (world).
        sweep_deg: Rotation of the wheel or lever over the task [deg].
    """

    kind: str
    center: NDArray[np.float64]
    axis: NDArray[np.float64]
    radius_m: float = 0.0
    length_m: float = 0.0
    start: NDArray[np.float64] | None = None
    sweep_deg: float = 0.0

    def lever_direction(self, fraction: float) -> NDArray[np.float64]:
        """Unit direction pivot -> handle after ``fraction`` (0..1) of the sweep (lever only)."""
        from ..mrp import rotation_about

        return rotation_about(self.axis, math.radians(self.sweep_deg) * fraction) @ self.start


NO_OBJECT = TaskObject(kind="none", center=np.zeros(3), axis=np.array([0.0, 0.0, 1.0]))


def task_object(text: str) -> TaskObject:
    """The object of the task described by ``text`` (see the module docstring), from the
    preset rebuilt with its stored parameters, so the geometry is the planner's own; an
    empty text or a task without an object gives :data:`NO_OBJECT`."""
    if not text.strip():
        return NO_OBJECT
    task = task_from_text(text)
    if task is None or task.name not in ("wheel", "lever"):
        return NO_OBJECT
    arcs = [seg for seg in task.hand_segments if seg.kind == "arc"]
    if not arcs:
        raise VizError(f"task {task.name!r}: the rebuilt task has no arc segment to draw")
    arc = arcs[0]
    center, axis = np.asarray(arc.center, float), np.asarray(arc.axis, float)
    arm = np.asarray(arc.start, float) - center
    arm -= axis * float(axis @ arm)  # the radius lies in the plane normal to the axis
    size = float(np.linalg.norm(arm))
    if task.name == "wheel":
        return TaskObject(kind="wheel", center=center, axis=axis, radius_m=size, sweep_deg=arc.sweep_deg)
    return TaskObject(kind="lever", center=center, axis=axis, length_m=size, start=arm / size,
                      sweep_deg=arc.sweep_deg)


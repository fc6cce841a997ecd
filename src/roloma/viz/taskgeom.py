"""The task object of a trajectory (wheel, lever), rebuilt from the task text in its file.

Trajectory files store the task as the text of :func:`roloma.task.task_to_text`; this module
reads it with the one reader, :func:`roloma.task.task_from_text`, so the geometry is the
planner's own. Geometry comes from the task's hand arc:

* ``wheel``: a ring about the hand arc's centre and axis, of the arc's radius;
* ``lever``: a bar from the arc's centre (the pivot) to the handle, turning about the arc's
  axis by its sweep;
* other tasks (``bucket``, ``pick_up``, ...): nothing to draw.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from ..errors import TaskError
from ..task import Task, task_from_text
from .errors import VizError


def task_of(text: str) -> Task | None:
    """The task a trajectory's task text describes, or None for an empty text; a text the
    reader rejects raises :class:`VizError` with the reader's message (field named)."""
    if not text.strip():
        return None
    try:
        return task_from_text(text)
    except TaskError as exc:
        raise VizError(f"cannot read the trajectory's task text: {exc}") from exc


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
    """The object of the task described by ``text`` (see the module docstring); an empty
    text or a task without an object gives :data:`NO_OBJECT`."""
    task = task_of(text)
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


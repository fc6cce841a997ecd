"""Path segments of the hand and of other end effectors, and the targets they give.

Segments (``[[hand.segments]]`` in TOML), each active on ``[t_start, t_end]``:

* ``hold``: the hand stays at ``position`` (default: where the previous segment ended).
* ``line``: from ``start`` to ``end`` [m, world].
* ``arc``: about ``center`` and unit ``axis`` (right-hand rule) by ``sweep_deg``, starting at
  ``start`` (the radius is ``|start - center|`` projected on the plane).
* ``waypoints``: ``positions`` (list of points) reached at ``times`` [s].

Progress along ``line`` and ``arc`` follows a minimum-jerk profile (zero speed at both ends).
The segment's ``orientation`` is ``"free"`` (default), ``"fixed"`` (rotation matrix
``rotation`` held), ``"follow"`` (``rotation`` at the start, turning with the arc) or
``"axis"`` (the hand's ``hand_axis``, a unit vector in the hand frame, kept along the world
``direction``; rotation about it is free).

A segment's ``frame`` names the end effector it moves (None, the default: the robot's hand);
the segments of one frame form its path (:meth:`roloma.task.Task.hand_targets`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..errors import TaskError
from . import schema

SEGMENT_KINDS = ("hold", "line", "arc", "waypoints")
ORIENTATION_MODES = ("free", "fixed", "follow", "axis")

#: The :class:`HandSegment` fields each kind of segment uses, and those it needs (a ``hold``
#: without ``position`` stays where the previous segment ended).
KIND_FIELDS: dict[str, tuple[str, ...]] = {
    "hold": ("position",), "line": ("start", "end"), "arc": ("start", "center", "axis", "sweep_deg"),
    "waypoints": ("positions", "times"),
}
KIND_REQUIRED: dict[str, tuple[str, ...]] = {**KIND_FIELDS, "hold": ()}
#: The fields each orientation mode uses, and those it needs (``hand_axis`` defaults to the
#: hand's x axis).
ORIENTATION_FIELDS: dict[str, tuple[str, ...]] = {
    "free": (), "fixed": ("rotation",), "follow": ("rotation",), "axis": ("hand_axis", "direction"),
}
ORIENTATION_REQUIRED: dict[str, tuple[str, ...]] = {**ORIENTATION_FIELDS, "axis": ("direction",)}

#: A waypoint time may lie this far [s] outside its segment (rounding of times written as
#: decimals); also the tolerance of stance intervals against the horizon.
TIME_TOL_S = 1e-9


def _number(value: Any, name: str, positive: bool = False, nonnegative: bool = False) -> float:
    return schema.number(value, name, positive=positive, nonnegative=nonnegative)


def min_jerk(s: NDArray[np.float64]) -> NDArray[np.float64]:
    """Minimum-jerk progress ``10 s^3 - 15 s^4 + 6 s^5`` on ``s`` in [0, 1]."""
    s = np.clip(s, 0.0, 1.0)
    return s**3 * (10.0 - 15.0 * s + 6.0 * s**2)


@dataclass(frozen=True)
class HandSegment:
    """One piece of the hand's path; see the module docstring for the kinds."""

    kind: str
    t_start: float
    t_end: float
    position: NDArray[np.float64] | None = None  # hold
    start: NDArray[np.float64] | None = None  # line, arc
    end: NDArray[np.float64] | None = None  # line
    center: NDArray[np.float64] | None = None  # arc
    axis: NDArray[np.float64] | None = None  # arc
    sweep_deg: float = 0.0  # arc
    positions: NDArray[np.float64] | None = None  # waypoints (n, 3)
    times: NDArray[np.float64] | None = None  # waypoints (n,)
    orientation: str = "free"
    rotation: NDArray[np.float64] | None = None  # fixed / follow: 3x3 hand rotation (world)
    hand_axis: NDArray[np.float64] | None = None  # axis mode: unit vector in the hand frame
    direction: NDArray[np.float64] | None = None  # axis mode: unit vector in the world
    frame: str | None = None  # the end effector it moves (None: the robot's hand)

    def position_at(self, t: float, previous_end: NDArray[np.float64] | None) -> NDArray[np.float64]:
        """Hand target position [m, world] at time ``t`` (inside the segment)."""
        s = (t - self.t_start) / max(self.t_end - self.t_start, 1e-12)
        if self.kind == "hold":
            pos = self.position if self.position is not None else previous_end
            if pos is None:
                raise TaskError("hand.segments.position", "a first 'hold' segment needs a position")
            return np.array(pos, dtype=float)
        if self.kind == "line":
            return self.start + float(min_jerk(np.array(s))) * (self.end - self.start)
        if self.kind == "arc":
            angle = math.radians(self.sweep_deg) * float(min_jerk(np.array(s)))
            return self.center + _rotate(self.axis, angle) @ (self.start - self.center)
        # waypoints: min-jerk between consecutive points
        times, pts = self.times, self.positions
        i = int(np.clip(np.searchsorted(times, t, side="right") - 1, 0, len(times) - 2))
        local = (t - times[i]) / max(times[i + 1] - times[i], 1e-12)
        return pts[i] + float(min_jerk(np.array(local))) * (pts[i + 1] - pts[i])

    def rotation_at(self, t: float) -> NDArray[np.float64] | None:
        """Hand target rotation at ``t`` for ``fixed`` and ``follow`` modes, else None."""
        if self.orientation == "fixed":
            return self.rotation
        if self.orientation == "follow":
            s = (t - self.t_start) / max(self.t_end - self.t_start, 1e-12)
            angle = math.radians(self.sweep_deg) * float(min_jerk(np.array(s)))
            return _rotate(self.axis, angle) @ self.rotation
        return None

    def end_position(self, previous_end: NDArray[np.float64] | None) -> NDArray[np.float64]:
        return self.position_at(self.t_end, previous_end)


def _rotate(axis: NDArray[np.float64], angle: float) -> NDArray[np.float64]:
    from ..mrp import rotation_about

    return rotation_about(axis, angle)


@dataclass(frozen=True)
class HandTarget:
    """An end effector's target at one knot: position [m] and an optional orientation
    condition; ``frame`` None is the robot's hand."""

    knot: int
    position: NDArray[np.float64]
    rotation: NDArray[np.float64] | None = None
    hand_axis: NDArray[np.float64] | None = None
    direction: NDArray[np.float64] | None = None
    frame: str | None = None


def check_segment(seg: HandSegment, where: str) -> None:
    """The segment's kind and orientation are known, the fields they need are given, and
    waypoint times are increasing and inside the segment."""
    schema.choice(SEGMENT_KINDS)(seg.kind, f"{where}.kind")
    schema.choice(ORIENTATION_MODES)(seg.orientation, f"{where}.orientation")
    if seg.frame is not None:
        schema.text(seg.frame, f"{where}.frame")
    _number(seg.t_start, f"{where}.t_start", nonnegative=True)
    _number(seg.t_end, f"{where}.t_end", nonnegative=True)
    _number(seg.sweep_deg, f"{where}.sweep_deg")
    needed = [k for k in KIND_REQUIRED[seg.kind] + ORIENTATION_REQUIRED[seg.orientation] if k != "sweep_deg"]
    for key in needed:
        if getattr(seg, key) is None:
            raise TaskError(f"{where}.{key}", f"is required for a '{seg.kind}' segment with orientation "
                            f"'{seg.orientation}'")
    if seg.orientation == "follow" and seg.kind != "arc":
        raise TaskError(f"{where}.orientation", "'follow' needs an 'arc' segment")
    if seg.kind == "waypoints":
        times = np.asarray(seg.times, dtype=float)
        if times.ndim != 1 or len(times) < 2 or np.shape(seg.positions) != (len(times), 3) \
                or not np.all(np.isfinite(times)) or np.any(np.diff(times) <= 0):
            raise TaskError(f"{where}.times", "needs >= 2 increasing times, one per position")
        if times[0] < seg.t_start - TIME_TOL_S or times[-1] > seg.t_end + TIME_TOL_S:
            raise TaskError(f"{where}.times", f"[{times[0]}, ..., {times[-1]}] s are outside the segment "
                            f"[{seg.t_start}, {seg.t_end}] s")


def retimed(seg: HandSegment, t_start: float, t_end: float) -> HandSegment:
    """``seg`` with its timing moved to [t_start, t_end] (waypoint times scaled)."""
    times = seg.times
    if times is not None:
        scale = (t_end - t_start) / max(seg.t_end - seg.t_start, 1e-12)
        times = t_start + (times - seg.t_start) * scale
    return replace(seg, t_start=t_start, t_end=t_end, times=times)

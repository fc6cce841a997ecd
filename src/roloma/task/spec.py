"""Task specifications: what the robot must do, validated without the robot model.

A task fixes the horizon and rate, the ground and friction, the contact schedule, the hand's
targets (as path segments sampled at every knot of their interval), the base pose relative to
the task object, and the objective. Every error names the field (:class:`TaskError`).

Hand and end-effector path segments: :mod:`.segments`.

Placeholders that only the robot can fill in are resolved in :func:`roloma.nlp.scenario.resolve`:
a NaN component of ``base_position`` (the nominal base), NaN waypoint positions and a first
``hold`` without ``position`` (the hand's initial position), and ``foot_offsets`` (steps
relative to where each foot starts). Reading and writing tasks as TOML is :mod:`.io`.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..errors import FrameNotFound, TaskError
from ..robots import is_robot_text
from . import schema
from .schema import UNIT_NORM_TOL  # noqa: F401 - re-exported
from .segments import (  # noqa: F401 - re-exported
    KIND_FIELDS, KIND_REQUIRED, ORIENTATION_FIELDS, ORIENTATION_MODES, ORIENTATION_REQUIRED, SEGMENT_KINDS,
    TIME_TOL_S, HandSegment, HandTarget, check_segment, min_jerk, retimed,
)

OBJECTIVES = ("baseline", "feasibility")

#: A knot this close [s] to a stance interval is inside it (closed intervals).
STANCE_TOL_S = 1e-9
#: No task has more knots than this: a bound that keeps checking a task cheap; the plans'
#: own, much smaller limit is :attr:`roloma.planning.PlanOptions.max_knots`.
MAX_KNOTS = 1e9


def _number(value: Any, name: str, positive: bool = False, nonnegative: bool = False) -> float:
    return schema.number(value, name, positive=positive, nonnegative=nonnegative)


_vector = schema.vector
_unit = schema.unit


@dataclass(frozen=True)
class Task:
    """A whole-body planning task.

    Attributes:
        name: Display name.
        robot: Registry name or robot file of the robot, or a robot file's text (a task file's
            ``[robot]`` table, :func:`roloma.robots.robot_file_text`).
        duration_s: Horizon [s].
        rate_hz: Knots per second; ``M = round(duration * rate) + 1`` knots.
        friction_coefficient: mu of the ground (inner pyramid uses mu / sqrt(2)).
        ground_normal: Unit normal of the ground plane (world).
        stance: Per foot, the list of stance intervals ``(t0, t1)`` [s]; feet not listed are
            in stance throughout.
        foot_positions: Per foot, optional positions [m] of each stance phase after the first
            (the first is the foot's position in the initial configuration).
        foot_offsets: Per foot, optional displacements [m, world] of each stance phase after
            the first from the foot's position in the initial configuration (so a task can step
            without knowing the robot's stance); a foot has positions or offsets, not both.
        hand_segments: The paths of the hand and of other end effectors (a segment's ``frame``).
        base_position: Initial base position [m] (world); default: the robot's nominal.
        base_yaw_deg: Initial base yaw [deg] about the world z axis.
        objective: ``baseline`` (weighted squares of torques and contact forces) or
            ``feasibility`` (no cost).
        hand_force: Constant force the environment applies at the hand [N, world].
        fix_initial_configuration: Pin ``q_1`` to the initial configuration.
        swing_height_m: Minimum height [m] of a swing foot above its ground plane at the
            middle knot of each swing phase (0: no clearance constraint).
        foot_box_m: Foot location optimization (paper Section VI): if positive, the xy of each
            foot at the start of each stance phase is a decision variable (flat ground, z = 0)
            within +- ``foot_box_m`` [m] of its given position; 0 (default): feet as given.
        params: Free-form preset parameters (kept for the record).
    """

    name: str
    robot: str = "anymal_kinova"
    duration_s: float = 4.0
    rate_hz: float = 50.0
    friction_coefficient: float = 0.7
    ground_normal: NDArray[np.float64] = field(default_factory=lambda: np.array([0.0, 0.0, 1.0]))
    stance: Mapping[str, Sequence[tuple[float, float]]] = field(default_factory=dict)
    foot_positions: Mapping[str, Sequence[NDArray[np.float64]]] = field(default_factory=dict)
    foot_offsets: Mapping[str, Sequence[NDArray[np.float64]]] = field(default_factory=dict)
    hand_segments: tuple[HandSegment, ...] = ()
    base_position: NDArray[np.float64] | None = None
    base_yaw_deg: float = 0.0
    objective: str = "baseline"
    hand_force: NDArray[np.float64] = field(default_factory=lambda: np.zeros(3))
    fix_initial_configuration: bool = False
    swing_height_m: float = 0.0
    foot_box_m: float = 0.0
    params: Mapping[str, Any] = field(default_factory=dict)

    # ------------------------------------------------------------------ derived
    def __repr__(self) -> str:
        """One line: name, robot, horizon, knots, hand segments, objective (the arrays left out)."""
        kinds = ", ".join(seg.kind for seg in self.hand_segments) or "none"
        robot = self.robot.splitlines()[0] if "\n" in self.robot else self.robot  # a [robot] table: its first line
        return (f"Task({self.name!r}, robot={robot!r}, {self.duration_s:g} s at {self.rate_hz:g} Hz "
                f"({self.n_knots} knots), hand: {kinds}, objective={self.objective!r})")

    @property
    def n_knots(self) -> int:
        return int(round(self.duration_s * self.rate_hz)) + 1

    @property
    def dt_s(self) -> float:
        return self.duration_s / (self.n_knots - 1)

    @property
    def times(self) -> NDArray[np.float64]:
        return np.linspace(0.0, self.duration_s, self.n_knots)

    def with_rate(self, rate_hz: float) -> Task:
        """This task at another rate [Hz] (validated)."""
        return replace(self, rate_hz=_number(rate_hz, "rate_hz", positive=True)).validate()

    def _has_knot_in(self, t0: float, t1: float) -> bool:
        """Whether a knot time lies in ``[t0, t1]`` as :meth:`stance_schedule` decides it, in
        O(1) (no array of the knots: a task is checked before its size is)."""
        last = self.n_knots - 1
        step = self.duration_s / last  # np.linspace's knot k is k * step, the last one duration_s
        first = max(0, math.ceil((t0 - STANCE_TOL_S) / step) - 1)
        for k in range(first, min(first + 3, last + 1)):
            tk = self.duration_s if k == last else k * step
            if t0 - STANCE_TOL_S <= tk <= t1 + STANCE_TOL_S:
                return True
        return False

    def stance_schedule(self, feet: Sequence[str]) -> NDArray[np.bool_]:
        """Stance flags (M, n_feet): a foot is in stance at knot k if ``t_k`` lies in one of
        its intervals (closed)."""
        t = self.times
        out = np.ones((len(t), len(feet)), dtype=bool)
        eps = STANCE_TOL_S
        for i, foot in enumerate(feet):
            if foot in self.stance:
                flags = np.zeros(len(t), dtype=bool)
                for t0, t1 in self.stance[foot]:
                    flags |= (t >= t0 - eps) & (t <= t1 + eps)
                out[:, i] = flags
        return out

    @property
    def effector_frames(self) -> tuple[str, ...]:
        """The frames besides the hand that segments move (``frame`` of a segment), in order."""
        return tuple(dict.fromkeys(seg.frame for seg in self.hand_segments if seg.frame is not None))

    def hand_targets(self) -> list[HandTarget]:
        """Every end effector's target at every knot covered by its segments (later segments
        win): the hand's (``frame`` None) first, then each of :attr:`effector_frames`'."""
        out: list[HandTarget] = []
        for frame in (None, *self.effector_frames):
            out += self._frame_targets(tuple(s for s in self.hand_segments if s.frame == frame))
        return out

    def _frame_targets(self, segments: tuple[HandSegment, ...]) -> list[HandTarget]:
        """The targets of one end effector's ``segments`` (knot order)."""
        targets: dict[int, HandTarget] = {}
        previous_end = None
        # With v_M = 0 the semi-implicit Euler step forces q_M = q_{M-1}: a path that ends at
        # the horizon is timed to arrive one interval early and rest over the last interval.
        horizon = self.duration_s - self.dt_s
        for seg in segments:
            if seg.t_end > horizon + 1e-9:
                seg = retimed(seg, seg.t_start, max(horizon, seg.t_start))
            for k, tk in enumerate(self.times):
                if seg.t_start - 1e-9 <= tk <= self.duration_s + 1e-9 and (tk <= seg.t_end + 1e-9 or seg.t_end >= horizon - 1e-9):
                    # a knot at the segment's end (to rounding) takes the end exactly: with the
                    # retiming above, knots M-1 and M then get the same target bit for bit, and
                    # the stage-wise form drops the repeated row (q_M = q_{M-1}); 1 ulp apart
                    # they were two rows of one position, linearly dependent
                    tk = seg.t_end if tk >= seg.t_end - 1e-9 else float(tk)
                    targets[k] = HandTarget(
                        knot=k,
                        position=seg.position_at(float(tk), previous_end),
                        rotation=seg.rotation_at(float(tk)),
                        hand_axis=seg.hand_axis if seg.orientation == "axis" else None,
                        direction=seg.direction if seg.orientation == "axis" else None,
                        frame=seg.frame,
                    )
            previous_end = seg.end_position(previous_end)
        return [targets[k] for k in sorted(targets)]

    def validate(self, feet: Sequence[str] | None = None) -> Task:
        """Check values that do not need the robot; with ``feet``, also the schedule."""
        schema.text(self.name, "name")
        if is_robot_text(self.robot):  # a [robot] table's text: printable lines
            for line in filter(None, self.robot.splitlines()):
                schema.text(line, "robot")
        else:
            schema.text(self.robot, "robot")
        schema.boolean(self.fix_initial_configuration, "fix_initial_configuration")
        _number(self.duration_s, "duration_s", positive=True)
        _number(self.rate_hz, "rate_hz", positive=True)
        if not self.duration_s * self.rate_hz <= MAX_KNOTS:
            raise TaskError("rate_hz", f"gives {self.duration_s * self.rate_hz:.3g} knots over {self.duration_s} s; "
                            f"a task has at most {MAX_KNOTS:.0e} (and plans far fewer)")
        if self.n_knots < 3:
            raise TaskError("rate_hz", f"gives {self.n_knots} knots over {self.duration_s} s; need >= 3")
        _number(self.friction_coefficient, "friction_coefficient", positive=True)
        _number(self.foot_box_m, "foot_box_m", nonnegative=True)
        _number(self.swing_height_m, "swing_height_m", nonnegative=True)
        _number(self.base_yaw_deg, "base.yaw_deg")
        schema.upward_unit(self.ground_normal, "ground.normal")
        _vector(self.hand_force, "hand.force")
        if self.base_position is not None:
            _vector(self.base_position, "base.position", allow_nan=True)
        self._check_stance()
        for i, seg in enumerate(self.hand_segments):
            check_segment(seg, f"hand.segments[{i}]")
        if self.foot_box_m > 0 and not np.allclose(self.ground_normal, [0.0, 0.0, 1.0]):
            raise TaskError("foot_box_m", "foot location optimization needs flat ground (ground.normal = [0, 0, 1])")
        if self.objective not in OBJECTIVES:
            raise TaskError("objective", f"must be one of {OBJECTIVES}, got {self.objective!r}")
        for seg in self.hand_segments:
            if seg.t_end < seg.t_start:
                raise TaskError("hand.segments", f"t_end {seg.t_end} < t_start {seg.t_start}")
            if seg.t_start < 0 or seg.t_end > self.duration_s + 1e-9:
                raise TaskError("hand.segments", f"[{seg.t_start}, {seg.t_end}] outside [0, {self.duration_s}]")
        both = sorted(set(self.foot_positions) & set(self.foot_offsets))
        if both:
            raise TaskError(f"foot_offsets.{both[0]}", "a foot has foot_positions or foot_offsets, not both")
        if feet is not None:
            for foot in list(self.stance) + list(self.foot_positions) + list(self.foot_offsets):
                if foot not in feet:
                    raise FrameNotFound(foot, feet, what="foot")
            schedule = self.stance_schedule(feet)
            low = np.flatnonzero(schedule.sum(axis=1) < 1)
            if low.size:
                raise TaskError(
                    "stance",
                    f"no foot is on the ground at t = {self.times[low[0]]:.3f} s; at least one must be",
                )
            steps = [("foot_positions", f, p) for f, p in self.foot_positions.items()]
            steps += [("foot_offsets", f, p) for f, p in self.foot_offsets.items()]
            for kind, foot, positions in steps:
                phases = _count_phases(schedule[:, list(feet).index(foot)])
                if len(positions) > max(phases - 1, 0):
                    raise TaskError(
                        f"{kind}.{foot}",
                        f"gives {len(positions)} positions but the foot has {phases} stance phases "
                        f"(positions are for the phases after the first)",
                    )
        return self


    def _check_stance(self) -> None:
        """Stance intervals lie inside the horizon, and each listed foot stands at some knot."""
        for foot, intervals in self.stance.items():
            where = f"stance.{foot}"
            for t0, t1 in intervals:
                _number(t0, where), _number(t1, where)
                if t1 < t0:
                    raise TaskError(where, f"interval [{t0}, {t1}] is not increasing")
                if t0 < -TIME_TOL_S or t1 > self.duration_s + TIME_TOL_S:
                    raise TaskError(where, f"interval [{t0}, {t1}] s is outside the horizon [0, {self.duration_s}] s")
            if not any(self._has_knot_in(t0, t1) for t0, t1 in intervals):
                raise TaskError(where, "the foot is never in stance (no knot lies in its intervals); every foot "
                                "must be on the ground at some knot")


def _count_phases(flags: NDArray[np.bool_]) -> int:
    return int(np.sum(flags[1:] & ~flags[:-1]) + (1 if flags[0] else 0))

"""A task resolved against a robot: initial configuration, schedule, per-knot targets.

Everything the transcription needs that is numbers, not symbols, is computed here once, so the
problem builder only assembles constraint blocks.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
from numpy.typing import NDArray

from ..errors import TaskError
from ..margins import MIN_REACH_FRACTION  # noqa: F401 - re-exported
from ..mrp import matrix_to_mrp, mrp_to_matrix, rotation_about
from ..robot import Robot
from ..task import HandTarget, Task


#: Highest a swing foot may go above the plane it left [m] (nothing else bounds a swing leg,
#: whose motion costs almost no torque).
SWING_CEILING_M = 0.30

#: A task whose swing height comes near the ceiling raises it: the ceiling is at least this
#: multiple of the swing height, so the foot can pass over the mid-swing height.
SWING_CEILING_PER_HEIGHT = 2.0


@dataclass(frozen=True)
class SwingClearance:
    """At ``knot``, foot ``foot`` is between ``height_m`` and ``max_height_m`` above the plane
    through ``plane_point`` (along the ground normal): ``height_m`` is the task's swing height
    at mid-swing and 0 (above the ground) at the other swing knots."""

    foot: int
    knot: int
    height_m: float
    plane_point: NDArray[np.float64]
    max_height_m: float = SWING_CEILING_M


@dataclass(frozen=True)
class Scenario:
    """Numeric data of one task on one robot.

    Attributes:
        task, robot: The inputs.
        q_init: Initial configuration (roloma layout): nominal pose at the task's base pose.
        schedule: Stance flags (M, n_feet); interval k uses the flags of knot k.
        foot_targets: Stance position of each foot at each knot [m], (M, n_feet, 3); NaN
            where the foot is in swing.
        normals: Ground normal under each foot, (n_feet, 3).
        hand_targets: Per-knot targets of the hand (``frame`` None) and of the other end
            effectors (:attr:`effector_frames`), in that order.
        clearances: Swing-height conditions.
        reach: Per foot (in ``robot.feet`` order), ``(hip frame, leg length [m], smallest and
            largest hip-foot distance [m])`` when the plan keeps a reach margin
            (:func:`with_reach_margin`); empty (default): no reach rows.
        tilt: Per foot (in ``robot.feet`` order), the smallest cosine of its tilt when the plan
            bounds the tilt of its stance feet (:func:`with_foot_tilt`): at every stance knot
            ``n . R_foot(q_k) R_foot(q_0)^T n >= smallest cosine`` (``q_0`` the plan's first
            knot); empty (default): no tilt rows.
    """

    task: Task
    robot: Robot
    q_init: NDArray[np.float64]
    schedule: NDArray[np.bool_]
    foot_targets: NDArray[np.float64]
    normals: NDArray[np.float64]
    hand_targets: tuple[HandTarget, ...]
    clearances: tuple[SwingClearance, ...]
    reach: tuple[tuple[str, float, float, float], ...] = ()
    tilt: tuple[float, ...] = ()

    @property
    def n_knots(self) -> int:
        return self.schedule.shape[0]

    @property
    def effector_frames(self) -> tuple[str, ...]:
        """The frames besides the hand that have targets, in the task's order."""
        return tuple(dict.fromkeys(t.frame for t in self.hand_targets if t.frame is not None))

    @property
    def n_intervals(self) -> int:
        return self.n_knots - 1

    def stance_phases(self) -> NDArray[np.int64]:
        """(M, n_feet): the stance phase of each foot at each knot, numbered over all feet in
        foot-then-time order (the order of the optimized foot locations), -1 in swing."""
        out = np.full(self.schedule.shape, -1, dtype=np.int64)
        count = 0
        for i in range(self.schedule.shape[1]):
            flags = self.schedule[:, i]
            for k in range(len(flags)):
                if flags[k]:
                    if k > 0 and flags[k - 1]:
                        out[k, i] = out[k - 1, i]
                    else:
                        out[k, i] = count
                        count += 1
        return out

    @property
    def interval_stance(self) -> NDArray[np.bool_]:
        """Stance flags of the intervals (N, n_feet): those of each interval's first knot."""
        return self.schedule[:-1]


#: Ground normals closer to +z than this (1 - cos of the angle) count as flat ground.
FLAT_GROUND_TOL = 1e-12


def initial_configuration(task: Task, robot: Robot) -> NDArray[np.float64]:
    """The robot's nominal pose moved to the task's base position and yaw, then, on inclined
    ground, tilted onto the ground plane (:func:`tilt_onto_plane`)."""
    lay = robot.layout
    q = robot.q_nominal.copy()
    if task.base_position is not None:
        pos = np.array(task.base_position, dtype=float)
        nominal = q[lay.base_position]
        q[lay.base_position] = np.where(np.isnan(pos), nominal, pos)
    if task.base_yaw_deg:
        R = rotation_about([0, 0, 1], np.radians(task.base_yaw_deg)) @ mrp_to_matrix(q[lay.base_mrp])
        q[lay.base_mrp] = matrix_to_mrp(R)
    n = np.asarray(task.ground_normal, dtype=float)
    if 1.0 - n[2] / np.linalg.norm(n) > FLAT_GROUND_TOL:
        q = tilt_onto_plane(robot, q, n)
    return q


def tilt_onto_plane(robot: Robot, q: NDArray[np.float64], normal: NDArray[np.float64]) -> NDArray[np.float64]:
    """``q`` (feet on z = 0) turned rigidly onto the plane through the origin with unit
    ``normal``: the whole robot rotates by the smallest rotation taking +z to ``normal``, about
    the point of z = 0 under the base, and moves along z to the plane's point under the base
    (the base height over the ground adjusts with it). Joint angles are unchanged, so every
    foot ends on the plane exactly (checked by forward kinematics)."""
    lay = robot.layout
    n = np.asarray(normal, dtype=float) / np.linalg.norm(normal)
    ez = np.array([0.0, 0.0, 1.0])
    axis = np.cross(ez, n)
    R = rotation_about(axis, float(np.arctan2(np.linalg.norm(axis), n @ ez)))
    out = q.copy()
    base = q[lay.base_position]
    under = np.array([base[0], base[1], 0.0])  # on z = 0
    on_plane = np.array([base[0], base[1], -(n[0] * base[0] + n[1] * base[1]) / n[2]])  # n . p = 0
    out[lay.base_position] = on_plane + R @ (base - under)
    out[lay.base_mrp] = matrix_to_mrp(R @ mrp_to_matrix(q[lay.base_mrp]))
    heights = robot.foot_positions(out) @ n
    if np.abs(heights).max() > 1e-6:
        raise TaskError("ground.normal", f"the tilted stance leaves the feet {np.abs(heights).max():.2e} m off the plane "
                        "(the nominal pose must stand on z = 0)")
    return out


def contact_point_task(task: Task, robot: Robot, q0: NDArray[np.float64]) -> Task:
    """``task`` with each flat foot it names (``stance``, ``foot_positions``, ``foot_offsets``)
    replaced by the foot's corner contacts: the same stance intervals and offsets for all four;
    a given position of the sole frame moves each corner by the same translation (the sole's
    orientation is the initial one). Tasks of point feet are returned as they are."""
    if not robot.flat_feet:
        return task
    named = {foot.name for foot in robot.flat_feet} & {*task.stance, *task.foot_positions, *task.foot_offsets}
    if task.foot_box_m > 0:
        raise TaskError("foot_box_m", "foot location optimization moves point feet; this robot has flat feet "
                        f"({', '.join(f.name for f in robot.flat_feet)})")
    if not named:
        return task
    stance, positions, offsets = dict(task.stance), dict(task.foot_positions), dict(task.foot_offsets)
    for foot in robot.flat_feet:
        corners = foot.corner_frames
        if foot.name in stance:
            intervals = stance.pop(foot.name)
            stance.update({c: intervals for c in corners})
        if foot.name in offsets:
            steps = offsets.pop(foot.name)
            offsets.update({c: steps for c in corners})
        if foot.name in positions:
            centre0 = robot.frame_placement(q0, foot.frame).translation
            points = positions.pop(foot.name)
            for c in corners:
                corner0 = robot.frame_placement(q0, c).translation
                positions[c] = [np.asarray(p, dtype=float) + (corner0 - centre0) for p in points]
    return replace(task, stance=stance, foot_positions=positions, foot_offsets=offsets)


def resolve(task: Task, robot: Robot) -> Scenario:
    """Resolve ``task`` on ``robot``; raises :class:`TaskError` naming the field on bad input.
    A flat foot's name in the task stands for its corners (:func:`contact_point_task`); the
    scenario's task names the corners."""
    task.validate()
    q0 = initial_configuration(task, robot)
    task = contact_point_task(task, robot, q0)
    task.validate(robot.feet)
    schedule = task.stance_schedule(robot.feet)
    feet0 = robot.foot_positions(q0)
    M, nf = schedule.shape
    targets = np.full((M, nf, 3), np.nan)
    clearances: list[SwingClearance] = []
    for i, foot in enumerate(robot.feet):
        # later stance phases: given positions, or offsets from where the foot starts
        extra = list(task.foot_positions.get(foot, ()))
        extra = extra or [feet0[i] + np.asarray(d) for d in task.foot_offsets.get(foot, ())]
        phase = -1
        current = feet0[i]
        swing_start = None
        for k in range(M):
            if schedule[k, i]:
                if k == 0 or not schedule[k - 1, i]:
                    phase += 1
                    if phase > 0:
                        current = np.asarray(extra[phase - 1]) if phase - 1 < len(extra) else current
                    if swing_start is not None:
                        clearances.extend(_swing_conditions(i, swing_start, k, task.swing_height_m, lifted_from))
                        swing_start = None
                targets[k, i] = current
            elif k > 0 and schedule[k - 1, i]:
                swing_start = k
                lifted_from = current.copy()
    task = _frames_resolved(task, robot)
    hand_targets = tuple(_resolve_hand(t) for t in _resolved_segments(task, robot, q0))
    normals = np.tile(task.ground_normal, (nf, 1))
    return Scenario(task, robot, q0, schedule, targets, normals, hand_targets, tuple(clearances))


def _swing_conditions(foot: int, first: int, landing: int, height_m: float,
                      plane_point: NDArray[np.float64]) -> list[SwingClearance]:
    """Every swing knot in ``[first, landing)`` above the ground, the middle one by
    ``height_m``, all below :data:`SWING_CEILING_M` (or :data:`SWING_CEILING_PER_HEIGHT` times
    ``height_m`` if higher)."""
    middle = (first + landing) // 2
    ceiling_m = max(SWING_CEILING_M, SWING_CEILING_PER_HEIGHT * height_m)
    return [
        SwingClearance(foot, k, height_m if k == middle else 0.0, plane_point, ceiling_m)
        for k in range(first, landing)
    ]


def _frames_resolved(task: Task, robot: Robot) -> Task:
    """``task`` with each segment's ``frame`` checked against the robot (an unknown frame
    lists the valid ones) and the hand's own name written as None (the hand)."""
    segments = []
    for seg in task.hand_segments:
        if seg.frame is not None:
            robot.frame_id(seg.frame)
            seg = replace(seg, frame=None) if seg.frame == robot.hand else seg
        segments.append(seg)
    return replace(task, hand_segments=tuple(segments))


def _resolved_segments(task: Task, robot: Robot, q0: NDArray[np.float64]) -> list[HandTarget]:
    """Targets with placeholders (a frame's first 'hold' without position, NaN waypoints)
    replaced by that end effector's position in the initial configuration ``q0``."""
    segments, started = [], set()
    for seg in task.hand_segments:
        start = robot.frame_placement(q0, seg.frame or robot.hand).translation
        if seg.kind == "hold" and seg.position is None and seg.frame not in started:
            seg = replace(seg, position=start.copy())
        if seg.kind == "waypoints" and np.isnan(seg.positions).any():
            pts = np.where(np.isnan(seg.positions), start[None, :], seg.positions)
            seg = replace(seg, positions=pts)
        started.add(seg.frame)
        segments.append(seg)
    return replace(task, hand_segments=tuple(segments)).hand_targets()


def _resolve_hand(target: HandTarget) -> HandTarget:
    if not np.all(np.isfinite(target.position)):
        raise TaskError("hand.segments", f"target at knot {target.knot} is not finite")
    return target


def with_reach_margin(sc: Scenario, margin: float) -> Scenario:
    """``sc`` with every foot's distance from its hip between :data:`MIN_REACH_FRACTION` and
    ``(1 - margin)`` times ``L`` (the leg's length at full extension,
    :meth:`~roloma.robot.Robot.leg_reach`; ``margin`` dimensionless). The one place the margin
    becomes distances; margin 0 gives ``sc`` itself (no reach rows)."""
    if margin == 0.0:
        return sc
    legs = [sc.robot.leg_reach(foot) for foot in sc.robot.feet]
    return replace(sc, reach=tuple((leg.hip_frame, leg.length_m, MIN_REACH_FRACTION * leg.length_m,
                                    (1.0 - margin) * leg.length_m) for leg in legs))


def planned_scenario(task: Task, robot: Robot, reach_margin: float = 0.0, foot_tilt_deg: float = 0.0) -> Scenario:
    """The scenario a plan with these margins is made for and re-checked against:
    :func:`resolve` with the reach rows (:func:`with_reach_margin`) and the tilt rows
    (:func:`with_foot_tilt`); the one place the planner and the re-check compose them."""
    return with_foot_tilt(with_reach_margin(resolve(task, robot), reach_margin), foot_tilt_deg)


def with_foot_tilt(sc: Scenario, max_deg: float) -> Scenario:
    """``sc`` with every stance foot's frame tilted by at most ``max_deg`` [deg] from its
    orientation at the plan's first knot (the angle between the ground normal and the foot
    axis that lay along it at knot 0; a spin about the normal is free). The one place the
    degrees become cosines; 0 gives ``sc`` itself (no tilt rows).

    A point foot may turn freely about its contact; a real foot, and the simulator's, is a sphere
    of radius ``r`` whose point at the ground at knot 0 rises by ``r (1 - cos tilt)`` as the
    shank turns (the wheel's robust plan at 25 Hz turned one shank by 63 deg from knot 0: 11 mm
    of lift in playback)."""
    if max_deg == 0.0:
        return sc
    return replace(sc, tilt=(float(np.cos(np.radians(max_deg))),) * len(sc.robot.feet))

"""The paper's tasks as presets: ``wheel``, ``lever``, ``hind_foot_lift``, ``pick_up``.

Geometry is in the world frame with the robot's base at the origin facing +x (before the
preset's ``base_xy``/``base_yaw_deg`` offsets, which move the robot relative to the object).
Defaults are inside the ANYmal-Kinova arm's reach; every number is a keyword parameter.
Presets know nothing of the robot model: what depends on it (the nominal base height, where
the hand and the feet start) stays a placeholder that :func:`roloma.nlp.scenario.resolve`
fills in.
"""

from __future__ import annotations

import inspect
from collections.abc import Callable, Mapping
from typing import Any

import numpy as np

from ..errors import TaskError
from . import schema
from .gait import CRAWL_ORDER, crawl_offsets
from .spec import OBJECTIVES, HandSegment, Task


def wheel(
    *,
    center: tuple[float, float, float] = (0.85, 0.0, 0.70),
    radius_m: float = 0.15,
    sweep_deg: float = 360.0,
    duration_s: float = 4.0,
    rate_hz: float = 50.0,
    orientation: str = "axis",
    base_xy: tuple[float, float] = (0.0, 0.0),
    base_yaw_deg: float = 0.0,
    robot: str = "anymal_kinova",
    objective: str = "baseline",
) -> Task:
    """Turn a vertical hand wheel (axis along +x, facing the robot) clockwise as seen by the
    robot, by ``sweep_deg``, the hand on the rim from the top.

    ``orientation="axis"`` keeps the gripper's approach axis (hand x) along the wheel axis and
    leaves its roll free (a wheel with a revolving grip); ``"follow"`` turns the hand with the
    rim, which needs the wrist to spin 2 pi in ``duration_s`` (beyond the Kinova's 0.84 rad/s
    for a full turn in 4 s).
    """
    c = np.asarray(center, dtype=float)
    axis = np.array([1.0, 0.0, 0.0])  # positive rotation about +x: top -> robot's right
    start = c + np.array([0.0, 0.0, radius_m])
    return _arc_task(
        "wheel", center=c, start=start, axis=axis, sweep_deg=sweep_deg, orientation=orientation,
        duration_s=duration_s, rate_hz=rate_hz, base_xy=base_xy, base_yaw_deg=base_yaw_deg,
        robot=robot, objective=objective,
        params=dict(center=list(c), radius_m=radius_m, sweep_deg=sweep_deg, orientation=orientation),
    )


def lever(
    *,
    pivot: tuple[float, float, float] = (0.95, 0.0, 0.55),
    length_m: float = 0.25,
    start_deg: float = 45.0,
    sweep_deg: float = 70.0,
    duration_s: float = 4.0,
    rate_hz: float = 50.0,
    orientation: str = "free",
    base_xy: tuple[float, float] = (0.0, 0.0),
    base_yaw_deg: float = 0.0,
    robot: str = "anymal_kinova",
    objective: str = "baseline",
) -> Task:
    """Pull a lever handle down along its arc: the lever turns about the world y axis through
    ``pivot``; at rest it leans ``start_deg`` from vertical toward the robot, and the hand pulls
    it down (toward the robot and the floor) by ``sweep_deg``."""
    p = np.asarray(pivot, dtype=float)
    a = np.radians(start_deg)
    start = p + length_m * np.array([-np.sin(a), 0.0, np.cos(a)])
    axis = np.array([0.0, -1.0, 0.0])  # rotating about -y moves the handle from +z toward -x, -z
    return _arc_task(
        "lever", center=p, start=start, axis=axis, sweep_deg=sweep_deg, orientation=orientation,
        duration_s=duration_s, rate_hz=rate_hz, base_xy=base_xy, base_yaw_deg=base_yaw_deg,
        robot=robot, objective=objective,
        params=dict(pivot=list(p), length_m=length_m, start_deg=start_deg, sweep_deg=sweep_deg,
                    orientation=orientation),
    )


def _arc_task(name: str, *, center: np.ndarray, start: np.ndarray, axis: np.ndarray, sweep_deg: float,
              orientation: str, duration_s: float, rate_hz: float, base_xy: tuple[float, float],
              base_yaw_deg: float, robot: str, objective: str, params: dict) -> Task:
    """A task whose hand follows one arc over the whole horizon (wheel, lever). In ``axis``
    mode the gripper's approach axis (hand x) stays along the arc's axis; in ``follow`` mode
    the hand turns with the arc from the world-aligned orientation."""
    seg = HandSegment(
        kind="arc",
        t_start=0.0,
        t_end=duration_s,
        start=start,
        center=center,
        axis=axis,
        sweep_deg=sweep_deg,
        orientation=orientation,
        rotation=np.eye(3) if orientation == "follow" else None,
        hand_axis=np.array([1.0, 0.0, 0.0]) if orientation == "axis" else None,
        direction=axis if orientation == "axis" else None,
    )
    if tuple(base_xy) != (0.0, 0.0) or base_yaw_deg:
        params = dict(params, base_xy=[float(v) for v in base_xy], base_yaw_deg=float(base_yaw_deg))
    return Task(
        name=name,
        robot=robot,
        duration_s=duration_s,
        rate_hz=rate_hz,
        hand_segments=(seg,),
        base_position=_base(base_xy),
        base_yaw_deg=base_yaw_deg,
        objective=objective,
        params=params,
    ).validate()


def hind_foot_lift(
    *,
    foot: str = "RH_FOOT",
    lift_start_s: float = 1.5,
    lift_end_s: float = 2.5,
    swing_height_m: float = 0.05,
    duration_s: float = 4.0,
    rate_hz: float = 50.0,
    robot: str = "anymal_kinova",
    objective: str = "baseline",
) -> Task:
    """All feet planted, then ``foot`` lifts (at least ``swing_height_m`` at mid-swing) and
    comes back to the same spot; the hand is held still where the nominal pose puts it."""
    if not 0.0 < lift_start_s < lift_end_s < duration_s:
        raise TaskError("lift_start_s", "needs 0 < lift_start_s < lift_end_s < duration_s")
    seg = HandSegment(kind="hold", t_start=0.0, t_end=duration_s, orientation="free")
    return Task(
        name="hind_foot_lift",
        robot=robot,
        duration_s=duration_s,
        rate_hz=rate_hz,
        stance={foot: [(0.0, lift_start_s), (lift_end_s, duration_s)]},
        hand_segments=(seg,),
        objective=objective,
        swing_height_m=swing_height_m,
        params=dict(foot=foot, lift_start_s=lift_start_s, lift_end_s=lift_end_s, swing_height_m=swing_height_m),
    ).validate()


def pick_up(
    *,
    target: tuple[float, float, float] = (0.75, 0.0, 0.15),
    reach_s: float = 2.0,
    duration_s: float = 4.0,
    rate_hz: float = 50.0,
    robot: str = "anymal_kinova",
    objective: str = "baseline",
) -> Task:
    """The hand reaches ``target`` (a point near the floor in front) at ``reach_s`` and comes
    back to where it started (the nominal hand position)."""
    seg = HandSegment(
        kind="waypoints",
        t_start=0.0,
        t_end=duration_s,
        positions=np.array([[np.nan] * 3, target, [np.nan] * 3], dtype=float),
        times=np.array([0.0, reach_s, duration_s]),
    )
    return Task(
        name="pick_up",
        robot=robot,
        duration_s=duration_s,
        rate_hz=rate_hz,
        hand_segments=(seg,),
        objective=objective,
        params=dict(target=list(target), reach_s=reach_s),
    ).validate()


def _base(xy: tuple[float, float]) -> np.ndarray | None:
    if tuple(xy) == (0.0, 0.0):
        return None
    return np.array([xy[0], xy[1], np.nan])  # z: the robot's nominal height


PRESETS: dict[str, Callable[..., Task]] = {
    "wheel": wheel,
    "lever": lever,
    "hind_foot_lift": hind_foot_lift,
    "pick_up": pick_up,
}


#: The hand orientation modes of the arc presets (``fixed`` would need a rotation they do not take).
ARC_ORIENTATIONS = ("free", "follow", "axis")

#: The checks of preset parameters, by name: one definition per parameter across the presets.
#: A parameter not listed is checked by the type of its default (number, vector of its length,
#: string, boolean).
PARAMETER_CHECKS: dict[str, schema.Reader] = {
    **dict.fromkeys(("radius_m", "length_m", "duration_s", "rate_hz", "pull_m", "step_length_m", "swing_s",
                     "reach_s", "lift_end_s"), schema.positive),
    **dict.fromkeys(("walk_back_m", "shift_s", "start_s", "end_s", "swing_height_m", "foot_box_m", "rope_force_n",
                     "lift_start_s"), schema.nonnegative),
    "orientation": schema.choice(ARC_ORIENTATIONS),
    "objective": schema.choice(OBJECTIVES),
    "robot": schema.text,
    "foot": schema.text,
}


def preset_parameters(name: str) -> dict[str, Any]:
    """The parameters of preset ``name`` and their defaults."""
    return {p.name: p.default for p in inspect.signature(PRESETS[name]).parameters.values()}


def check_preset_params(name: str, params: Mapping[str, Any], where: str = "params") -> dict[str, Any]:
    """``params`` of preset ``name`` checked (names, types, ranges) and ready to pass to it; a
    misspelt name lists the valid ones with the close matches."""
    defaults = preset_parameters(name)
    out: dict[str, Any] = {}
    for key, value in schema.mapping(params, where).items():
        if key not in defaults:
            raise schema.unknown_name(f"{where}.{key}", key, defaults, "parameter", f"preset {name!r}")
        out[key] = _check_parameter(value, f"{where}.{key}", PARAMETER_CHECKS.get(key), defaults[key])
    return out


def _check_parameter(value: Any, where: str, check: schema.Reader | None, default: Any) -> Any:
    if check is not None:
        check(value, where)
        return value
    if isinstance(default, bool):
        return schema.boolean(value, where)
    if isinstance(default, tuple):
        return tuple(float(x) for x in schema.vector(value, where, size=len(default)))
    if isinstance(default, str):
        return schema.text(value, where)
    schema.number(value, where)
    return value


def preset_task(name: str, **params: Any) -> Task:
    """A preset by name; unknown names list the known ones; bad parameters name the field."""
    if not isinstance(name, str) or name not in PRESETS:
        raise schema.unknown_name("preset", name, PRESETS, "preset", "the presets")
    return PRESETS[name](**check_preset_params(name, params))


# ------------------------------------------------------------------ loco-manipulation
#: Rope tension of the paper's 1.1 kg bucket hanging over a pulley [N] (1.1 kg x 9.81 m/s^2).
BUCKET_ROPE_N = 10.8


def bucket(
    *,
    handle_start: tuple[float, float, float] = (0.85, 0.0, 0.60),
    pull_m: float = 0.50,
    walk_back_m: float = 0.24,
    rope_force_n: float = BUCKET_ROPE_N,
    step_length_m: float = 0.25,
    swing_s: float = 0.6,
    shift_s: float = 0.4,
    start_s: float = 0.4,
    end_s: float = 0.4,
    swing_height_m: float = 0.05,
    rate_hz: float = 50.0,
    robot: str = "anymal_kinova",
    objective: str = "baseline",
) -> Task:
    """Pull a bucket up on a rope over a pulley: the hand holds the handle and pulls it along
    -x (toward the robot) by ``pull_m`` while the base walks backward by ``walk_back_m`` with a
    crawl gait (one step per foot per cycle, at least 4 steps), so the handle travels farther
    than the arm alone reaches. The steps are ``foot_offsets`` (each foot moves by the base's
    displacement from wherever the robot's nominal stance puts it).

    The rope pulls the hand toward the pulley, horizontally along +x, with ``rope_force_n``
    (default: the paper's 1.1 kg bucket, 10.8 N), a constant ``hand_force``.
    """
    if pull_m <= 0 or walk_back_m < 0:
        raise TaskError("pull_m", f"needs pull_m > 0 and walk_back_m >= 0, got {pull_m}, {walk_back_m}")
    gait = crawl_offsets(sorted(CRAWL_ORDER), (-walk_back_m, 0.0), step_length_m=step_length_m,
                         swing_s=swing_s, shift_s=shift_s, start_s=start_s, end_s=end_s)
    start = np.asarray(handle_start, dtype=float)
    seg = HandSegment(kind="line", t_start=0.0, t_end=gait.duration_s, start=start,
                      end=start - np.array([pull_m, 0.0, 0.0]))
    return Task(
        name="bucket",
        robot=robot,
        duration_s=gait.duration_s,
        rate_hz=rate_hz,
        stance=gait.stance,
        foot_offsets=gait.foot_positions,
        hand_segments=(seg,),
        hand_force=np.array([rope_force_n, 0.0, 0.0]),
        swing_height_m=swing_height_m,
        objective=objective,
        params=dict(handle_start=list(start), pull_m=pull_m, walk_back_m=walk_back_m, rope_force_n=rope_force_n,
                    step_length_m=step_length_m, swing_s=swing_s, shift_s=shift_s, start_s=start_s,
                    end_s=end_s, swing_height_m=swing_height_m),
    ).validate()


def ramp_normal(pitch_deg: float) -> np.ndarray:
    """Unit normal of a plane through the origin rising along +x by ``pitch_deg`` [deg]."""
    a = np.radians(pitch_deg)
    return np.array([-np.sin(a), 0.0, np.cos(a)])


def gate_ramp(
    *,
    pitch_deg: float = 12.0,
    hinge: tuple[float, float, float] = (0.80, 0.35, 0.85),
    radius_m: float = 0.35,
    sweep_deg: float = 40.0,
    duration_s: float = 3.0,
    rate_hz: float = 50.0,
    robot: str = "anymal_kinova",
    objective: str = "baseline",
) -> Task:
    """Push a gate open while standing on a ramp that rises along +x by ``pitch_deg``.

    The gate turns about a vertical hinge axis through ``hinge`` [m, world]; its handle starts
    ``radius_m`` to the robot's right of the hinge (the closed gate faces the robot) and the hand
    pushes it away by ``sweep_deg`` along the arc. The feet stand on the ramp plane through the
    origin (friction pyramids about its normal); the initial pose is the nominal one tilted
    onto the plane (:func:`roloma.nlp.scenario.initial_configuration`).
    """
    if not 0.0 <= abs(pitch_deg) < 45.0:
        raise TaskError("pitch_deg", f"must be within (-45, 45) deg, got {pitch_deg}")
    h = np.asarray(hinge, dtype=float)
    axis = np.array([0.0, 0.0, 1.0])  # +z: the handle at -y of the hinge moves toward +x
    seg = HandSegment(kind="arc", t_start=0.0, t_end=duration_s, start=h - np.array([0.0, radius_m, 0.0]),
                      center=h, axis=axis, sweep_deg=sweep_deg)
    return Task(
        name="gate_ramp",
        robot=robot,
        duration_s=duration_s,
        rate_hz=rate_hz,
        ground_normal=ramp_normal(pitch_deg),
        hand_segments=(seg,),
        objective=objective,
        params=dict(pitch_deg=pitch_deg, hinge=list(h), radius_m=radius_m, sweep_deg=sweep_deg, duration_s=duration_s),
    ).validate()


PRESETS["bucket"] = bucket
PRESETS["gate_ramp"] = gate_ramp


def reach(
    *,
    target: tuple[float, float, float] = (0.80, 0.30, 0.40),
    reach_s: float = 1.5,
    duration_s: float = 3.0,
    foot_box_m: float = 0.0,
    rate_hz: float = 50.0,
    robot: str = "anymal_kinova",
    objective: str = "baseline",
) -> Task:
    """Reach ``target`` [m, world] with the hand by ``reach_s`` and hold it there (the paper's
    foot location experiment, Section VI). ``foot_box_m > 0`` makes the feet's xy decision
    variables within that box [m] (:func:`roloma.planning.plan` then plans the foot locations)."""
    if not 0.0 < reach_s < duration_s:
        raise TaskError("reach_s", f"needs 0 < reach_s < duration_s, got {reach_s}, {duration_s}")
    seg = HandSegment(kind="waypoints", t_start=0.0, t_end=reach_s,
                      positions=np.array([[np.nan] * 3, target], dtype=float), times=np.array([0.0, reach_s]))
    hold = HandSegment(kind="hold", t_start=reach_s, t_end=duration_s, position=np.asarray(target, dtype=float))
    return Task(
        name="reach",
        robot=robot,
        duration_s=duration_s,
        rate_hz=rate_hz,
        hand_segments=(seg, hold),
        foot_box_m=foot_box_m,
        objective=objective,
        params=dict(target=list(target), reach_s=reach_s, duration_s=duration_s, foot_box_m=foot_box_m),
    ).validate()


PRESETS["reach"] = reach

from .presets_bimanual import two_hand_wheel  # noqa: E402 - after PRESETS, which it joins

PRESETS["two_hand_wheel"] = two_hand_wheel

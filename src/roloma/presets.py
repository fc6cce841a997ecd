"""The paper's tasks as presets: ``wheel``, ``lever``, ``hind_foot_lift``, ``pick_up``.

Geometry is in the world frame with the robot's base at the origin facing +x (before the
preset's ``base_xy``/``base_yaw_deg`` offsets, which move the robot relative to the object).
Defaults are inside the ANYmal-Kinova arm's reach; every number is a keyword parameter.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from .errors import TaskError
from .task import HandSegment, Task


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
    seg = HandSegment(
        kind="arc",
        t_start=0.0,
        t_end=duration_s,
        start=start,
        center=c,
        axis=axis,
        sweep_deg=sweep_deg,
        orientation=orientation,
        rotation=np.eye(3) if orientation == "follow" else None,
        hand_axis=np.array([1.0, 0.0, 0.0]) if orientation == "axis" else None,
        direction=axis if orientation == "axis" else None,
    )
    return Task(
        name="wheel",
        robot=robot,
        duration_s=duration_s,
        rate_hz=rate_hz,
        hand_segments=(seg,),
        base_position=_base(base_xy),
        base_yaw_deg=base_yaw_deg,
        objective=objective,
        params=dict(center=list(c), radius_m=radius_m, sweep_deg=sweep_deg, orientation=orientation),
    ).validate()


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
    seg = HandSegment(
        kind="arc",
        t_start=0.0,
        t_end=duration_s,
        start=start,
        center=p,
        axis=axis,
        sweep_deg=sweep_deg,
        orientation=orientation,
        rotation=np.eye(3) if orientation == "follow" else None,
    )
    return Task(
        name="lever",
        robot=robot,
        duration_s=duration_s,
        rate_hz=rate_hz,
        hand_segments=(seg,),
        base_position=_base(base_xy),
        base_yaw_deg=base_yaw_deg,
        objective=objective,
        params=dict(pivot=list(p), length_m=length_m, start_deg=start_deg, sweep_deg=sweep_deg),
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


def preset_task(name: str, **params) -> Task:
    """A preset by name; unknown names list the known ones; bad parameters name the field."""
    if name not in PRESETS:
        raise TaskError("preset", f"unknown preset {name!r}; known presets: {', '.join(sorted(PRESETS))}")
    try:
        return PRESETS[name](**params)
    except TypeError as exc:
        raise TaskError(f"params", f"preset {name!r}: {exc}") from None

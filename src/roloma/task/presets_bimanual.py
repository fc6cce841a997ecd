"""Two-handed presets: tasks that give targets to two end effectors (the hand and a second
frame, a segment's ``frame``), for robots with two arms such as the TALOS humanoid.

As in :mod:`.presets`, geometry is in the world frame with the robot's base at the origin facing
+x, and nothing here knows the robot model: the hand's frame is the robot's, the second hand's
is a parameter (checked against the model in :func:`roloma.nlp.scenario.resolve`).
"""

from __future__ import annotations

import numpy as np

from .spec import HandSegment, Task

#: TALOS's right gripper: the second hand of the two-handed presets (the left is TALOS's hand).
TALOS_SECOND_HAND = "gripper_right_base_link"


def two_hand_wheel(
    *,
    center: tuple[float, float, float] = (0.25, 0.0, 0.85),
    radius_m: float = 0.42,
    sweep_deg: float = 30.0,
    duration_s: float = 2.0,
    rate_hz: float = 10.0,
    second_hand: str = TALOS_SECOND_HAND,
    robot: str = "talos",
    objective: str = "baseline",
) -> Task:
    """Turn a large vertical wheel (axis along +x, facing the robot) with both hands by
    ``sweep_deg`` [deg] about +x: the hand (the robot's first end effector, TALOS's left
    gripper) grips the rim on the robot's left, ``second_hand`` on its right, at the wheel's
    height, and both follow the rim (the left hand up, the right hand down), the feet where
    they stand (both soles flat for TALOS). Orientations are free (a wheel with revolving
    grips)."""
    c = np.asarray(center, dtype=float)
    axis = np.array([1.0, 0.0, 0.0])
    lateral = np.array([0.0, radius_m, 0.0])
    segments = tuple(
        HandSegment(kind="arc", t_start=0.0, t_end=duration_s, start=c + side * lateral, center=c, axis=axis,
                    sweep_deg=sweep_deg, frame=frame)
        for side, frame in ((1.0, None), (-1.0, second_hand))
    )
    return Task(
        name="two_hand_wheel",
        robot=robot,
        duration_s=duration_s,
        rate_hz=rate_hz,
        hand_segments=segments,
        objective=objective,
        params=dict(center=list(c), radius_m=radius_m, sweep_deg=sweep_deg, second_hand=second_hand),
    ).validate()

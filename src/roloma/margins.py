"""The plan margins' admissible ranges, the one place their rule lives (checked by
:class:`~roloma.planning.PlanOptions` and by the trajectory-file reader).

* ``friction_margin`` ``M`` (dimensionless): the plan's pyramids use ``mu (1 - M)``; ``0 <= M < 1``.
* ``reach_margin`` ``m`` (dimensionless, a fraction of the leg's length ``L``): every foot stays
  within ``(1 - m) L`` of its hip and at least :data:`MIN_REACH_FRACTION` ``L`` from it, so
  ``0 <= m < 1 - MIN_REACH_FRACTION``.
* ``foot_tilt_deg`` [deg]: no stance foot's frame tilts by more than this from its orientation at
  the first knot (0: no bound), so ``0 <= deg < 90``.
"""

from __future__ import annotations

#: With a reach margin, a foot also stays at least this fraction of the leg's length from its hip
#: (dimensionless): with the straight leg ruled out, minimum-torque plans fold the legs instead
#: (the bucket at 25 Hz with only the upper bound: knees at +-3 rad, the base 13 cm high; the
#: other singular posture, the shank against the thigh, 0.06 m from the hip on ANYmal).
MIN_REACH_FRACTION = 0.5

#: Each margin's admissible half-open range ``[low, high)`` (dimensionless; ``foot_tilt_deg`` [deg]).
MARGIN_RANGES: dict[str, tuple[float, float]] = {
    "friction_margin": (0.0, 1.0),
    "reach_margin": (0.0, 1.0 - MIN_REACH_FRACTION),
    "foot_tilt_deg": (0.0, 90.0),
}

#: The foot tilt bound of plans a joint-PD tracker must follow [deg] (``roloma demo``, the
#: playback tests): on a foot sphere of radius ``r`` the point planned at the ground rises by
#: ``r (1 - cos 30 deg) = 0.13 r`` (2.7 mm on the simulator's 2 cm feet). Measured on the
#: wheel at 25 Hz (IPOPT): without it the robust plan turned one shank by 63 deg and lifted
#: that foot by 11.0 mm in playback (threshold 10 mm); with it the largest lift is 2.5 mm and
#: the mean SUF 64.0 N against 64.2 N.
TRACKING_FOOT_TILT_DEG = 30.0

_MEANING = {"friction_margin": "a fraction of the friction coefficient",
            "reach_margin": "a fraction of the leg's length",
            "foot_tilt_deg": "the largest tilt of a stance foot, in degrees; 0: none"}


def margin_problem(name: str, value: object) -> str | None:
    """Why ``value`` is not an admissible ``name`` (a key of :data:`MARGIN_RANGES`), or None
    if it is."""
    low, high = MARGIN_RANGES[name]
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not low <= value < high:
        return f"must be a number with {low:g} <= margin < {high:g} ({_MEANING[name]}), got {value!r}"
    return None

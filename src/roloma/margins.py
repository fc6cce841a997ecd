"""The plan margins' admissible ranges, the one place their rule lives (checked by
:class:`~roloma.planning.PlanOptions` and by the trajectory-file reader).

* ``friction_margin`` ``M`` (dimensionless): the plan's pyramids use ``mu (1 - M)``; ``0 <= M < 1``.
* ``reach_margin`` ``m`` (dimensionless, a fraction of the leg's length ``L``): every foot stays
  within ``(1 - m) L`` of its hip and at least :data:`MIN_REACH_FRACTION` ``L`` from it, so
  ``0 <= m < 1 - MIN_REACH_FRACTION``.
"""

from __future__ import annotations

#: With a reach margin, a foot also stays at least this fraction of the leg's length from its hip
#: (dimensionless): with the straight leg ruled out, minimum-torque plans fold the legs instead
#: (the bucket at 25 Hz with only the upper bound: knees at +-3 rad, the base 13 cm high; the
#: other singular posture, the shank against the thigh, 0.06 m from the hip on ANYmal).
MIN_REACH_FRACTION = 0.5

#: Each margin's admissible half-open range ``[low, high)`` (dimensionless).
MARGIN_RANGES: dict[str, tuple[float, float]] = {
    "friction_margin": (0.0, 1.0),
    "reach_margin": (0.0, 1.0 - MIN_REACH_FRACTION),
}

_MEANING = {"friction_margin": "a fraction of the friction coefficient",
            "reach_margin": "a fraction of the leg's length"}


def margin_problem(name: str, value: object) -> str | None:
    """Why ``value`` is not an admissible ``name`` (``friction_margin`` or ``reach_margin``),
    or None if it is."""
    low, high = MARGIN_RANGES[name]
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not low <= value < high:
        return f"must be a number with {low:g} <= margin < {high:g} ({_MEANING[name]}), got {value!r}"
    return None

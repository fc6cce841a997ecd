"""Contact schedules for stepping tasks: a static crawl gait and single inserted steps.

The output feeds :class:`roloma.task.Task`: ``stance`` (per foot, its stance intervals [s])
and ``foot_positions`` (per foot, its position [m, world] in each stance phase after the
first) or, from :func:`crawl_offsets`, ``foot_offsets`` (the same relative to where the foot
starts, so the schedule needs no robot model). Swing feet get their clearance constraints from the task's ``swing_height_m``.

Crawl gait: one foot in swing at a time, in a fixed order (default LH, LF, RH, RF, the statically
stable sequence of a forward crawl), so that at least three feet are on the ground at every
instant. The body pose (base xy and heading) is interpolated linearly over the cycles; in cycle
``c`` of ``n`` each foot steps to its place under the pose at fraction ``(c + 1) / n``, so after
the last cycle every foot has moved by the requested displacement and heading change (a rigid
motion of the whole stance about ``center_xy``).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..errors import TaskError

#: Default crawl order: a hind foot, then the front foot on the same side, then the other side.
CRAWL_ORDER = ("LH_FOOT", "LF_FOOT", "RH_FOOT", "RF_FOOT")
#: Most cycles of one crawl (each foot steps once per cycle): far beyond any plannable horizon,
#: a bound that keeps a tiny step length from building an endless gait.
MAX_CYCLES = 1000


@dataclass(frozen=True)
class Step:
    """One swing phase: ``foot`` lifts at ``lift_s`` from ``start`` and lands at ``touchdown_s``
    on ``end`` [s, m world]."""

    foot: str
    lift_s: float
    touchdown_s: float
    start: NDArray[np.float64]
    end: NDArray[np.float64]


@dataclass(frozen=True)
class Gait:
    """A contact schedule: ``stance`` and ``foot_positions`` in :class:`~roloma.task.Task`'s
    form, the ``steps`` in time order, and the ``duration_s`` they need [s]."""

    stance: dict[str, list[tuple[float, float]]]
    foot_positions: dict[str, list[NDArray[np.float64]]]
    steps: tuple[Step, ...]
    duration_s: float

    def final_positions(self, initial: Mapping[str, ArrayLike]) -> dict[str, NDArray[np.float64]]:
        """Where each foot stands at the end [m, world] (``initial`` if it never steps)."""
        out = {f: np.asarray(p, dtype=float).copy() for f, p in initial.items()}
        for step in self.steps:
            out[step.foot] = step.end.copy()
        return out


def _yaw(angle_rad: float) -> NDArray[np.float64]:
    c, s = math.cos(angle_rad), math.sin(angle_rad)
    return np.array([[c, -s], [s, c]])


def _check_time(value: float, name: str, positive: bool = False) -> float:
    x = float(value)
    if not math.isfinite(x) or x < 0 or (positive and x == 0):
        raise TaskError(name, f"must be {'positive' if positive else 'non-negative'} and finite, got {value!r}")
    return x


def crawl_gait(
    feet: Mapping[str, ArrayLike],
    displacement_xy: Sequence[float] = (0.0, 0.0),
    heading_deg: float = 0.0,
    *,
    step_length_m: float = 0.25,
    swing_s: float = 0.5,
    shift_s: float = 0.4,
    start_s: float = 0.5,
    end_s: float = 0.5,
    order: Sequence[str] = CRAWL_ORDER,
    center_xy: Sequence[float] | None = None,
    min_cycles: int = 1,
) -> Gait:
    """A static crawl moving the stance by ``displacement_xy`` [m] and turning it by
    ``heading_deg`` [deg] about ``center_xy`` (default: the feet's centroid).

    Args:
        feet: Initial foot positions [m, world] by foot name (z is kept: flat ground).
        step_length_m: Longest step a foot may take [m]; sets the number of cycles.
        swing_s: Duration of each swing phase [s].
        shift_s: Pause with all feet on the ground between two steps (body shift) [s].
        start_s, end_s: All-feet stance before the first and after the last step [s].
        order: Stepping order; every foot of ``feet`` exactly once.
        min_cycles: At least this many cycles (each foot steps once per cycle).
    """
    names = list(feet)
    if sorted(order) != sorted(names) or len(set(order)) != len(order):
        raise TaskError("gait.order", f"must list every foot once ({', '.join(sorted(names))}), got {list(order)}")
    swing_s = _check_time(swing_s, "gait.swing_s", positive=True)
    shift_s = _check_time(shift_s, "gait.shift_s")
    start_s = _check_time(start_s, "gait.start_s", positive=True)
    end_s = _check_time(end_s, "gait.end_s", positive=True)
    step_length_m = _check_time(step_length_m, "gait.step_length_m", positive=True)
    d = np.asarray(displacement_xy, dtype=float).reshape(2)
    if not np.all(np.isfinite(d)):
        raise TaskError("gait.displacement_xy", f"must be finite, got {d.tolist()}")
    p0 = {f: np.asarray(feet[f], dtype=float).reshape(3) for f in names}
    center = (np.mean([p[:2] for p in p0.values()], axis=0) if center_xy is None
              else np.asarray(center_xy, dtype=float).reshape(2))
    psi = math.radians(float(heading_deg))

    def placed(foot: str, fraction: float) -> NDArray[np.float64]:
        xy = center + fraction * d + _yaw(fraction * psi) @ (p0[foot][:2] - center)
        return np.array([xy[0], xy[1], p0[foot][2]])

    travel = max(math.hypot(*(placed(f, 1.0) - p0[f])) for f in names)  # no overflow for huge ones
    cycles = travel / step_length_m - 1e-9
    if not cycles <= MAX_CYCLES:
        raise TaskError("gait.step_length_m", f"a travel of {travel:.3g} m in steps of {step_length_m:.3g} m needs "
                        f"{cycles:.3g} cycles; at most {MAX_CYCLES}")
    n_cycles = max(int(min_cycles), math.ceil(cycles))
    stance: dict[str, list[tuple[float, float]]] = {f: [] for f in names}
    positions: dict[str, list[NDArray[np.float64]]] = {f: [] for f in names}
    current = dict(p0)
    phase_start = {f: 0.0 for f in names}
    steps: list[Step] = []
    t = start_s
    for cycle in range(n_cycles):
        for j, foot in enumerate(order):
            if cycle or j:
                t += shift_s
            target = placed(foot, (cycle + 1) / n_cycles)
            steps.append(Step(foot, t, t + swing_s, current[foot], target))
            stance[foot].append((phase_start[foot], t))
            positions[foot].append(target)
            current[foot] = target
            phase_start[foot] = t + swing_s
            t += swing_s
    duration = t + end_s
    for foot in names:
        stance[foot].append((phase_start[foot], duration))
    return Gait(stance, positions, tuple(steps), duration)


def crawl_offsets(
    feet: Sequence[str],
    displacement_xy: Sequence[float] = (0.0, 0.0),
    **options: float | int | Sequence[str],
) -> Gait:
    """A straight crawl (no turn) of ``feet`` by ``displacement_xy`` [m], with each step given
    as the foot's displacement from its initial position: the :class:`Gait`'s
    ``foot_positions`` (and its steps' ``start``/``end``) are offsets, for
    :attr:`roloma.task.Task.foot_offsets`. Without a turn they do not depend on where the feet
    stand (the crawl of feet all at the origin); ``options`` are :func:`crawl_gait`'s
    keyword arguments but ``center_xy``."""
    origin = {f: np.zeros(3) for f in feet}
    return crawl_gait(origin, displacement_xy, 0.0, center_xy=(0.0, 0.0), **options)  # type: ignore[arg-type]


def insert_step(
    stance: Mapping[str, Sequence[tuple[float, float]]],
    foot_positions: Mapping[str, Sequence[ArrayLike]],
    foot: str,
    lift_s: float,
    touchdown_s: float,
    position: ArrayLike,
    duration_s: float,
) -> tuple[dict[str, list[tuple[float, float]]], dict[str, list[NDArray[np.float64]]]]:
    """``stance`` and ``foot_positions`` with one more step of ``foot``: it lifts at ``lift_s``,
    lands at ``touchdown_s`` on ``position`` [m, world] and stays there until its next step
    (feet not in ``stance`` are in stance on ``[0, duration_s]``). The swing must lie inside one
    stance interval of the foot."""
    lift_s, touchdown_s = float(lift_s), float(touchdown_s)
    if not 0.0 < lift_s < touchdown_s < float(duration_s):
        raise TaskError("stance", f"step of {foot}: needs 0 < lift_s < touchdown_s < duration_s, "
                        f"got {lift_s}, {touchdown_s}, {duration_s}")
    new_stance = {f: [tuple(map(float, iv)) for iv in ivs] for f, ivs in stance.items()}
    new_pos = {f: [np.asarray(p, dtype=float) for p in ps] for f, ps in foot_positions.items()}
    intervals = new_stance.get(foot, [(0.0, float(duration_s))])
    for i, (a, b) in enumerate(intervals):
        if a < lift_s and touchdown_s < b:
            intervals[i : i + 1] = [(a, lift_s), (touchdown_s, b)]
            new_pos.setdefault(foot, []).insert(i, np.asarray(position, dtype=float).reshape(3))
            new_stance[foot] = intervals
            return new_stance, new_pos
    raise TaskError(f"stance.{foot}", f"the swing [{lift_s}, {touchdown_s}] s is not inside one of its stance "
                    f"intervals {intervals}")

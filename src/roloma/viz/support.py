"""Support polygons and the centre of mass at each stance change, as numbers for the plots.

At the first knot and at every knot where the set of stance contacts changes
(:func:`support_knots`), :func:`support_phases` gives the support polygon (the convex hull of
the stance contact points, top view), the ground projection of the centre of mass
(``pin.centerOfMass``), the outline of each flat foot in stance (its four corner contacts,
drawn as a polygon), and the centre-of-mass path until the next change. Positions come from
Pinocchio at the trajectory's configurations (:func:`roloma.viz.series.kinematics`).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from ..robot import Robot
from ..trajectory import Trajectory
from . import series

#: Corner tags of a flat foot in the order that goes round its outline.
OUTLINE_ORDER = ("toe_left", "heel_left", "heel_right", "toe_right")
#: Decimals [m] to which points are rounded before the hull (coincident corners count once).
HULL_DECIMALS = 12


def support_knots(traj: Trajectory) -> list[int]:
    """Knots where the set of stance feet changes (and the first knot)."""
    s = traj.contact_schedule
    return [0] + [k for k in range(1, traj.n_knots) if np.any(s[k] != s[k - 1])]


def convex_hull(points: NDArray[np.float64]) -> NDArray[np.float64]:
    """Vertices (counter-clockwise, first not repeated) of the 2D convex hull (monotone chain)."""
    pts = sorted(map(tuple, np.round(np.asarray(points, float), HULL_DECIMALS)))
    if len(pts) <= 2:
        return np.array(pts, dtype=float).reshape(-1, 2)

    def cross(o: tuple, a: tuple, b: tuple) -> float:
        return (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])

    lower: list[tuple] = []
    for p in pts:
        while len(lower) >= 2 and cross(lower[-2], lower[-1], p) <= 0:
            lower.pop()
        lower.append(p)
    upper: list[tuple] = []
    for p in reversed(pts):
        while len(upper) >= 2 and cross(upper[-2], upper[-1], p) <= 0:
            upper.pop()
        upper.append(p)
    return np.array(lower[:-1] + upper[:-1], dtype=float)


@dataclass(frozen=True)
class SupportPhase:
    """The support at one stance change (all positions top view, world x-y [m]).

    Attributes:
        knot, t_s: The knot where this stance set begins and its time [s].
        end_knot: The last knot with this stance set.
        stance: Stance contact names at ``knot`` (file order).
        points: Their positions, shape (n_stance, 2).
        polygon: Support polygon vertices, counter-clockwise, shape (V, 2).
        com: Centre of mass at ``knot``, shape (2,).
        com_path: Centre of mass from ``knot`` to ``end_knot``, shape (end - knot + 1, 2).
        all_stance: Whether every contact is in stance.
        soles: Flat foot name -> outline through its corners, shape (4, 2), for the flat
            feet with a corner in stance.
    """

    knot: int
    t_s: float
    end_knot: int
    stance: tuple[str, ...]
    points: NDArray[np.float64]
    polygon: NDArray[np.float64]
    com: NDArray[np.float64]
    com_path: NDArray[np.float64]
    all_stance: bool = False
    soles: dict[str, NDArray[np.float64]] = field(default_factory=dict)


def support_phases(robot: Robot, traj: Trajectory, knots: list[int] | None = None) -> list[SupportPhase]:
    """One :class:`SupportPhase` per knot of ``knots`` (default :func:`support_knots`)."""
    knots = support_knots(traj) if knots is None else sorted(knots)
    kin = series.kinematics(robot, traj)
    feet, com = kin["feet"], kin["com"]
    names = list(traj.foot_frames)
    sched = traj.contact_schedule
    ends = [*knots[1:], traj.n_knots]
    out = []
    for k, nxt in zip(knots, ends):
        stance = sched[k]
        pts = feet[k, stance, :2]
        soles = {}
        for foot in robot.flat_feet:
            tags = {tag: f"{foot.name}_{tag}" for tag in OUTLINE_ORDER}
            idx = [names.index(tags[tag]) for tag in OUTLINE_ORDER]
            if any(stance[i] for i in idx):
                soles[foot.name] = feet[k, idx, :2].copy()
        out.append(SupportPhase(
            knot=k, t_s=float(traj.t[k]), end_knot=nxt - 1,
            stance=tuple(n for n, s in zip(names, stance) if s), points=pts.copy(),
            polygon=convex_hull(pts) if len(pts) else np.zeros((0, 2)), com=com[k, :2].copy(),
            com_path=com[k:nxt, :2].copy(), all_stance=bool(stance.all()), soles=soles))
    return out

"""Smooth swing-foot paths between the plan's footholds, for the whole-body QP.

A plan at 10-25 Hz fixes where and when each foot lifts off and touches down, but between its
knots the swing foot is only constrained at the knots (clearance at mid-swing): the planner
is free to swing it 30 cm up and sideways within 80 ms, which a torque-limited leg on soft
contacts cannot follow without shaking the stance feet loose. :class:`SwingPaths` replaces
each swing phase by the usual controller path instead: from the lift-off foothold ``p_0`` to
the touch-down foothold ``p_1`` (the plan's foot points at the last stance knot before and
the first after the swing), over the plan's swing time ``[t_0, t_1]``,

    ``p(t) = p_0 + s(tau) (p_1 - p_0) + h b(tau) n``,  ``tau = (t - t_0) / (t_1 - t_0)``,

with the minimum-jerk profile ``s = 10 tau^3 - 15 tau^4 + 6 tau^5`` and the bump
``b = 64 tau^3 (1 - tau)^3`` (apex ``h`` [m] at mid-swing along the ground normal ``n``):
zero velocity and acceleration at lift-off and touch-down, so the foot leaves and lands
softly. ``kind="plan"`` follows the plan's own foot points instead, through a cubic Hermite
spline on its knots (Catmull-Rom tangents ``(p_j+1 - p_j-1) / (t_j+1 - t_j-1)``, zero at the
footholds): the positions of the knots exactly, with a velocity that is the derivative of the
path (the whole-body reference's interpolated ``v`` lags the semi-implicit Euler's positions
by half a knot interval, which under the foot's PD leaves the swing foot 2-4 cm behind).
Velocities and accelerations are the exact derivatives.

**Touch-down search** (either kind): the ground need not be where the plan put it (the foot's
PD leaves it a millimetre short, MuJoCo's soft ground sinks under the stance feet), and a
foot that stops above the ground never touches. From the planned touch-down ``t_1`` until
the foot's next lift-off (or the end), the path therefore keeps descending along the normal,

    ``p(t) = p_1 - min(v (t - t_1), d) n``,  velocity ``-v n`` while ``v (t - t_1) < d``,

at :data:`TOUCHDOWN_SEARCH_SPEED_M_S` ``v`` down to :data:`TOUCHDOWN_SEARCH_DEPTH_M` ``d``
below the foothold (then at rest), as legged controllers' touch-down searches do. Which foot
is a contact is not decided here: the controller stops tracking a foot's path (and starts
loading it) when it touches (:class:`roloma.sim.wbc_control.WbcController`).

**Early touch-down** (the other way round: the ground is higher than the plan's foothold, or
the foot comes down ahead of its path): a swinging foot that the simulator reports in contact
while its path descends along the normal (``v . n < 0``: the second half of the swing) has
landed early (:func:`early_touchdowns`); the controller then holds it where it touched and
loads it gradually instead of pushing it on along its path into the ground. A contact while
the path rises (a foot scuffing the ground as it lifts off) is not a touch-down.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from ..robot import Robot
from ..trajectory import Trajectory
from .errors import SimError

#: Default apex height of a swing path above the straight line between footholds [m].
SWING_HEIGHT_M = 0.08
#: Speed of the touch-down search after the planned touch-down, along the ground normal [m/s].
TOUCHDOWN_SEARCH_SPEED_M_S = 0.05
#: Depth below the planned foothold at which the touch-down search stops [m].
TOUCHDOWN_SEARCH_DEPTH_M = 0.03
#: Kinds of swing paths (see the module docstring).
SWING_KINDS = ("smooth", "plan")


def early_touchdowns(in_contact: NDArray[np.bool_], swing_targets: NDArray[np.float64] | None,
                     normals: NDArray[np.float64]) -> NDArray[np.bool_]:
    """(n_feet,) the feet that touch the ground before their planned touch-down: reported in
    contact (``in_contact``, (n_feet,)) while on a swing path (``swing_targets``, as
    :meth:`SwingPaths.targets` gives them: NaN for feet not on a path; None: no foot is) that
    descends along the ground normal (``normals``, (n_feet, 3); path velocity ``v . n < 0``).
    The caller applies it to the feet out of the schedule's stance (after the planned touch-down
    the path's touch-down search descends too, and the schedule has the foot landing)."""
    contact = np.asarray(in_contact, dtype=bool)
    if swing_targets is None:
        return np.zeros(contact.shape, dtype=bool)
    v_n = np.einsum("ij,ij->i", np.asarray(swing_targets, dtype=float)[:, 1], np.asarray(normals, dtype=float))
    with np.errstate(invalid="ignore"):
        descending = np.isfinite(v_n) & (v_n < 0.0)
    return contact & descending


def profiles(tau: float) -> tuple[tuple[float, float, float], tuple[float, float, float]]:
    """``((s, s', s''), (b, b', b''))`` at ``tau`` in ``[0, 1]`` (derivatives in ``tau``)."""
    t = min(max(float(tau), 0.0), 1.0)
    s = (10 * t**3 - 15 * t**4 + 6 * t**5, 30 * t**2 - 60 * t**3 + 30 * t**4, 60 * t - 180 * t**2 + 120 * t**3)
    u = 1.0 - t
    b = (64 * t**3 * u**3, 192 * t**2 * u**2 * (u - t), 384 * t * u * (u * u - 3 * t * u + t * t))
    return s, b


class SwingPaths:
    """The swing phases of a trajectory and their smooth paths (see the module docstring).

    Args:
        robot: The robot model.
        traj: The trajectory.
        height_m: Apex height ``h`` [m] (``kind="smooth"``).
        kind: ``"smooth"`` or ``"plan"``.
        search_speed_m_s: Speed ``v`` of the touch-down search [m/s] (0: none; the path
            holds the foothold after ``t_1``).
        search_depth_m: Depth ``d`` below the foothold where the search stops [m].
    """

    def __init__(self, robot: Robot, traj: Trajectory, height_m: float = SWING_HEIGHT_M,
                 kind: str = "smooth", search_speed_m_s: float = TOUCHDOWN_SEARCH_SPEED_M_S,
                 search_depth_m: float = TOUCHDOWN_SEARCH_DEPTH_M) -> None:
        if not (np.isfinite(height_m) and height_m >= 0):
            raise SimError(f"swing height must be >= 0, got {height_m}")
        if kind not in SWING_KINDS:
            raise SimError(f"swing kind must be one of {SWING_KINDS}, got {kind!r}")
        for name, value in (("search_speed_m_s", search_speed_m_s), ("search_depth_m", search_depth_m)):
            if not (np.isfinite(value) and value >= 0):
                raise SimError(f"{name} must be finite and >= 0, got {value}")
        self.height_m, self.kind = float(height_m), kind
        self.search_speed_m_s, self.search_depth_m = float(search_speed_m_s), float(search_depth_m)
        self.normals = np.asarray(traj.contact_normals, dtype=float)
        t = np.asarray(traj.t, dtype=float) - float(traj.t[0])
        sched = np.asarray(traj.contact_schedule, dtype=bool)
        feet = np.array([robot.foot_positions(q) for q in traj.q])  # (M, n_feet, 3)
        self.t, self.feet = t, feet
        #: per foot: (t_0, t_1, p_0, p_1) of each swing phase
        self.phases: list[list[tuple[float, float, NDArray[np.float64], NDArray[np.float64]]]] = []
        #: per foot: (t_1, t_end) of each touch-down search (until the next lift-off or ``inf``)
        self.searches: list[list[tuple[float, float]]] = []
        for i in range(sched.shape[1]):
            phases = []
            lifts = np.flatnonzero(sched[:-1, i] & ~sched[1:, i])
            for k0 in lifts:
                after = np.flatnonzero(sched[k0 + 1:, i])
                if after.size == 0:
                    continue  # never lands again: no foothold to go to
                k1 = k0 + 1 + int(after[0])
                phases.append((float(t[k0]), float(t[k1]), feet[k0, i].copy(), feet[k1, i].copy()))
            self.phases.append(phases)
            self.searches.append([(p[1], phases[j + 1][0] if j + 1 < len(phases) else np.inf)
                                  for j, p in enumerate(phases)])

    def targets(self, t_s: float) -> NDArray[np.float64] | None:
        """(n_feet, 3, 3): per foot in a swing phase at ``t_s``, its path's position [m],
        velocity [m/s] and acceleration [m/s^2] (world); NaN for the other feet; None if no
        foot swings at ``t_s``."""
        out = np.full((len(self.phases), 3, 3), np.nan)
        for i, phases in enumerate(self.phases):
            for (t0, t1, p0, p1), (_, t_end) in zip(phases, self.searches[i]):
                if t0 <= t_s < t1:
                    out[i] = self.point(i, t0, t1, p0, p1, t_s)
                    break
                if t1 <= t_s < t_end and self.search_speed_m_s > 0:
                    out[i] = self.search_point(i, t1, p1, t_s)
                    break
        return None if np.isnan(out).all() else out

    def search_point(self, i: int, t1: float, p1: NDArray[np.float64], t_s: float) -> NDArray[np.float64]:
        """(3, 3): position, velocity, acceleration of foot ``i``'s touch-down search after its
        planned touch-down at ``t1`` on ``p1`` (see the module docstring)."""
        down = -self.normals[i]
        depth = self.search_speed_m_s * (t_s - t1)
        if depth >= self.search_depth_m:
            return np.array([p1 + self.search_depth_m * down, np.zeros(3), np.zeros(3)])
        return np.array([p1 + depth * down, self.search_speed_m_s * down, np.zeros(3)])

    def point(self, i: int, t0: float, t1: float, p0: NDArray[np.float64], p1: NDArray[np.float64],
              t_s: float) -> NDArray[np.float64]:
        """(3, 3): position, velocity, acceleration of foot ``i``'s path of phase ``[t0, t1]``."""
        if self.kind == "plan":
            return self._spline(i, t0, t1, t_s)
        dur = t1 - t0
        (s, ds, dds), (b, db, ddb) = profiles((t_s - t0) / dur)
        d, hn = p1 - p0, self.height_m * self.normals[i]
        return np.array([p0 + s * d + b * hn, (ds * d + db * hn) / dur, (dds * d + ddb * hn) / dur**2])

    def _spline(self, i: int, t0: float, t1: float, t_s: float) -> NDArray[np.float64]:
        """The Hermite spline through the plan's foot points of phase ``[t0, t1]`` at ``t_s``."""
        t = self.t
        k0, k1 = int(np.searchsorted(t, t0 - 1e-9)), int(np.searchsorted(t, t1 - 1e-9))
        k = int(np.clip(np.searchsorted(t, t_s, side="right") - 1, k0, k1 - 1))
        p = self.feet[:, i]

        def tangent(j: int) -> NDArray[np.float64]:
            if j <= k0 or j >= k1:
                return np.zeros(3)  # the footholds: at rest
            return (p[j + 1] - p[j - 1]) / (t[j + 1] - t[j - 1])

        h = t[k + 1] - t[k]
        u = min(max((t_s - t[k]) / h, 0.0), 1.0)
        m0, m1 = h * tangent(k), h * tangent(k + 1)
        basis = np.array([[2 * u**3 - 3 * u**2 + 1, u**3 - 2 * u**2 + u, -2 * u**3 + 3 * u**2, u**3 - u**2],
                          [6 * u**2 - 6 * u, 3 * u**2 - 4 * u + 1, -6 * u**2 + 6 * u, 3 * u**2 - 2 * u],
                          [12 * u - 6, 6 * u - 4, -12 * u + 6, 6 * u - 2]])
        out = basis @ np.array([p[k], m0, p[k + 1], m1])
        return out / np.array([[1.0], [h], [h * h]])

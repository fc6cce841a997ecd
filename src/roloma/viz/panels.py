"""Small multiples of a trajectory: joint torques per limb, and the support at each stance change.

* :func:`plot_limb_torques` draws one limb's joint torques [N m] over time [s] with each
  joint's limits ``+-tau_max`` as dashed lines of its colour; :func:`torque_panels` lays out
  one such panel per limb of :func:`roloma.viz.limbs.robot_limbs` (legs by contact name, the
  arm, a torso) on a figure;
* :func:`plot_support_phase` draws, top view [m], one :class:`roloma.viz.support.SupportPhase`:
  the support polygon, the stance contacts (flat feet as their sole outlines), the swing
  contacts as hollow markers, the centre of mass at the change and its path until the next;
  :func:`support_panels` lays out one panel per stance change on a figure, on common axes.

Each ``plot_*`` function draws on ``ax`` and returns it; the ``*_panels`` functions take a
``matplotlib.figure.Figure`` and return the axes they made.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from ..robot import Robot
from ..trajectory import Trajectory
from . import series
from .errors import VizError, require_matplotlib
from .limbs import Limb, robot_limbs
from .support import SupportPhase, support_phases

#: Joint colours within a panel (matplotlib's tab10).
JOINT_COLOURS = ("tab:blue", "tab:orange", "tab:green", "tab:red", "tab:purple", "tab:brown",
                 "tab:pink", "tab:olive", "tab:cyan", "tab:gray")
#: Panels per row of the small multiples.
PANEL_COLUMNS = 3
#: Size of one panel [in] (width, height).
PANEL_SIZE_IN = (4.2, 2.8)
#: At most this many support panels (the first stance changes; the report notes the rest).
MAX_SUPPORT_PANELS = 12
#: Margin around the feet and the centre of mass in the support panels [m].
SUPPORT_MARGIN_M = 0.08


def panel_grid(n: int) -> tuple[int, int]:
    """(rows, columns) of a grid of ``n`` panels, at most :data:`PANEL_COLUMNS` wide."""
    cols = max(1, min(PANEL_COLUMNS, n))
    return max(1, math.ceil(n / cols)), cols


def panel_figsize(n: int) -> tuple[float, float]:
    """Figure size [in] for ``n`` panels."""
    rows, cols = panel_grid(n)
    return PANEL_SIZE_IN[0] * cols, PANEL_SIZE_IN[1] * rows


def plot_limb_torques(ax: Any, robot: Robot, traj: Trajectory, limb: Limb) -> Any:
    """Torques [N m] (forces [N] for prismatic joints) of ``limb``'s joints over time [s],
    one solid line per joint at the interval start times, and its limits ``+-tau_max``
    dashed in the same colour."""
    require_matplotlib()
    series.torque_ratio(robot, traj)  # checks the joint names
    t = series.interval_times(traj)
    for n, joint in enumerate(limb.joints):
        j = robot.joint_index(joint)
        colour = JOINT_COLOURS[n % len(JOINT_COLOURS)]
        ax.plot(t, traj.tau[:, j], "-", color=colour, label=joint, linewidth=1.2)
        limit = float(robot.tau_max[j])
        if limit > 0:
            for sign in (1.0, -1.0):
                ax.axhline(sign * limit, color=colour, linestyle="--", linewidth=0.8, alpha=0.8,
                           label=f"{joint} limit" if sign > 0 else None)
    ax.set_title(limb.name, fontsize="medium")
    ax.set_xlabel("time [s]", fontsize="small")
    ax.set_ylabel(r"$\tau$ [N m]", fontsize="small")
    ax.tick_params(labelsize="x-small")
    ax.grid(True, alpha=0.3)
    joints_only = [h for h in ax.get_lines() if h.get_label() in limb.joints]
    ax.legend(handles=joints_only, fontsize="xx-small", loc="best", ncol=2 if len(limb.joints) > 4 else 1)
    return ax


def torque_panels(fig: Any, robot: Robot, traj: Trajectory) -> list[Any]:
    """One :func:`plot_limb_torques` panel per limb on ``fig``; returns the axes (limb order)."""
    limbs = robot_limbs(robot)
    rows, cols = panel_grid(len(limbs))
    axes = []
    for n, limb in enumerate(limbs):
        ax = fig.add_subplot(rows, cols, n + 1)
        axes.append(plot_limb_torques(ax, robot, traj, limb))
    fig.suptitle("joint torques per limb (dashed: limits)", fontsize="medium")
    return axes


def plot_support_phase(ax: Any, phase: SupportPhase, feet_xy: np.ndarray | None = None,
                       contact_names: tuple[str, ...] = ()) -> Any:
    """Top view [m] of one stance change (module docstring); ``feet_xy`` (n_contacts, 2) with
    ``contact_names`` adds the contacts not in stance as hollow markers."""
    from matplotlib.patches import Polygon

    require_matplotlib()
    for name, outline in phase.soles.items():
        ax.add_patch(Polygon(outline, closed=True, facecolor=(0.55, 0.7, 0.9, 0.45), edgecolor="tab:blue",
                             linewidth=1.0, label=f"sole {name}", gid=f"sole:{name}"))
    if len(phase.polygon) >= 3:
        ax.add_patch(Polygon(phase.polygon, closed=True, fill=False, edgecolor="black",
                             linestyle="-" if phase.all_stance else "--", linewidth=1.2,
                             label="support polygon", gid="support"))
    elif len(phase.polygon) == 2:
        ax.plot(phase.polygon[:, 0], phase.polygon[:, 1], "k-", linewidth=1.2, label="support (a segment)")
    ax.plot(phase.points[:, 0], phase.points[:, 1], "o", color="tab:blue", markersize=4, label="stance contacts")
    if feet_xy is not None:
        swing = [i for i, n in enumerate(contact_names) if n not in phase.stance]
        if swing:
            ax.plot(feet_xy[swing, 0], feet_xy[swing, 1], "o", mfc="none", color="tab:red", markersize=5,
                    label="contacts in swing")
    ax.plot(phase.com_path[:, 0], phase.com_path[:, 1], "-", color="tab:gray", linewidth=1.0,
            label="CoM until the next change")
    ax.plot(phase.com[0], phase.com[1], "x", color="tab:red", markersize=8, mew=2.0, label="CoM (ground projection)",
            gid="com")
    ax.set_title(f"t = {phase.t_s:.2f} s (knot {phase.knot}): {len(phase.stance)} in stance", fontsize="medium")
    ax.set_xlabel("x [m]", fontsize="small")
    ax.set_ylabel("y [m]", fontsize="small")
    ax.tick_params(labelsize="x-small")
    ax.set_aspect("equal", adjustable="box")
    ax.grid(True, alpha=0.3)
    return ax


def support_panels(fig: Any, robot: Robot, traj: Trajectory) -> list[Any]:
    """One :func:`plot_support_phase` panel per stance change (at most
    :data:`MAX_SUPPORT_PANELS`) on ``fig``, on common axes; returns the axes."""
    phases = support_phases(robot, traj)[:MAX_SUPPORT_PANELS]
    if not phases:
        raise VizError("the trajectory has no knots")
    feet = series.kinematics(robot, traj)["feet"][:, :, :2]
    com = np.concatenate([p.com_path for p in phases])
    pts = np.concatenate([feet.reshape(-1, 2), com])
    lo, hi = pts.min(axis=0) - SUPPORT_MARGIN_M, pts.max(axis=0) + SUPPORT_MARGIN_M
    rows, cols = panel_grid(len(phases))
    axes = []
    for n, phase in enumerate(phases):
        ax = fig.add_subplot(rows, cols, n + 1)
        plot_support_phase(ax, phase, feet[phase.knot], tuple(traj.foot_frames))
        ax.set_xlim(lo[0], hi[0])
        ax.set_ylim(lo[1], hi[1])
        axes.append(ax)
    axes[0].legend(fontsize="xx-small", loc="best")
    fig.suptitle("support polygon and centre of mass at each stance change", fontsize="medium")
    return axes

"""Plots of trajectories and their SUF (matplotlib; each function draws on ``ax`` and returns it).

* :func:`plot_suf`: SUF over time, several trajectories on one axis (the paper's Figs. 5c,
  7, 9: baseline vs proposed); :func:`plot_comparison` for the result of
  :func:`roloma.planning.compare`, and :func:`save_comparison_plot` to write it as a PNG;
* :func:`plot_leg_faults`: SUF with each leg faulted (Fig. 6b: solid nominal, one dashed
  curve per foot);
* :func:`plot_support`: top view of the feet, support polygons and the projected centre of
  mass (Fig. 11), all stance changes on one axis (one panel each: :mod:`roloma.viz.panels`);
* :func:`plot_torques`: ``|tau| / tau_max`` per joint over time, all joints on one axis (the
  report draws one panel per limb instead: :mod:`roloma.viz.panels`);
* :func:`plot_contact_forces` and :func:`plot_friction_margin`: normal foot forces and their
  distance to the friction pyramid, per foot.

Series over intervals are drawn at the interval's start time and are NaN (gaps) where a foot
is in swing or a SUF is missing. Make figures with ``matplotlib.figure.Figure`` (as
:mod:`roloma.viz.report` does) to stay clear of pyplot's global backend.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from ..robot import Robot
from ..trajectory import Trajectory
from . import series
from .errors import VizError, require_matplotlib
from .support import OUTLINE_ORDER
from .support import convex_hull as _convex_hull
from .support import support_knots

if TYPE_CHECKING:
    from ..planning import Comparison

#: Colours of the feet, in file order (matplotlib's tab10).
FOOT_COLOURS = ("tab:blue", "tab:orange", "tab:green", "tab:red", "tab:purple", "tab:brown")


def _finish_time_plot(ax: Any, ylabel: str, title: str, nonnegative: bool = True) -> Any:
    """Common finish of the plots over time: axis labels with units, title, grid, legend, and
    the y axis from zero for quantities that cannot be negative."""
    ax.set_xlabel("time [s]")
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    if nonnegative:
        ax.set_ylim(bottom=0.0)
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize="small")
    return ax


def _foot_colour(i: int) -> str:
    return FOOT_COLOURS[i % len(FOOT_COLOURS)]


def _labels(trajectories: Sequence[Trajectory], labels: Sequence[str] | None) -> list[str]:
    if labels is None:
        return [_default_label(t, i) for i, t in enumerate(trajectories)]
    if len(labels) != len(trajectories):
        raise VizError(f"{len(labels)} labels for {len(trajectories)} trajectories")
    return list(labels)


def _default_label(traj: Trajectory, index: int) -> str:
    from .taskgeom import task_of

    task = task_of(traj.task_text)
    name = task.name if task is not None else ""
    problem = f"Problem {traj.problem}" if traj.problem else "hand-made"
    return f"{name or f'trajectory {index + 1}'} ({problem})"


def plot_suf(ax: Any, trajectories: Sequence[Trajectory], labels: Sequence[str] | None = None,
             frame: str | None = None, exact: bool = True) -> Any:
    """SUF [N] over time [s], one solid line per trajectory (and a dotted line of the exact
    worst-case force where ``suf/<frame>/exact`` exists and ``exact``)."""
    require_matplotlib()
    if not trajectories:
        raise VizError("plot_suf needs at least one trajectory")
    for traj, label in zip(trajectories, _labels(trajectories, labels)):
        t = series.interval_times(traj)
        (line,) = ax.plot(t, series.suf_rho(traj, frame), label=label)
        key = f"suf/{frame or traj.hand_frame}/exact"
        if exact and key in traj.extras:
            ax.plot(t, np.asarray(traj.extras[key], float), ":", color=line.get_color(), label=f"{label}, exact")
    return _finish_time_plot(ax, "SUF [N]", f"smallest unrejectable force at {frame or trajectories[0].hand_frame}")


def plot_leg_faults(ax: Any, traj: Trajectory) -> Any:
    """SUF [N] over time [s]: solid nominal, one dashed curve per foot with that leg faulted
    (its gains forced to zero; groups ``suf/leg_fault/<foot>/rho``)."""
    require_matplotlib()
    faults = series.leg_faults(traj)
    if not faults:
        raise VizError("the trajectory has no leg-fault SUF (run `roloma analyze --leg-faults`)")
    t = series.interval_times(traj)
    ax.plot(t, series.suf_rho(traj), "-", color="black", label="nominal")
    for foot, rho in faults.items():
        ax.plot(t, rho, "--", color=_foot_colour(traj.foot_frames.index(foot)), label=f"{foot} faulted")
    return _finish_time_plot(ax, "SUF [N]", "SUF with one leg faulted")


def plot_support(ax: Any, robot: Robot, traj: Trajectory, knots: Sequence[int] | None = None) -> Any:
    """Top view [m]: stance foot positions, the support polygon (convex hull of the stance
    feet) at ``knots`` (default :func:`support_knots`), and the centre of mass projected on
    the ground along the whole trajectory, with markers at ``knots``."""
    from matplotlib.patches import Polygon

    require_matplotlib()
    knots = support_knots(traj) if knots is None else list(knots)
    for k in knots:
        if not 0 <= k < traj.n_knots:
            raise VizError(f"knot {k} is outside 0 .. {traj.n_knots - 1}")
    kin = series.kinematics(robot, traj)
    feet, com = kin["feet"], kin["com"]
    for i, foot in enumerate(traj.foot_frames):
        stance = traj.contact_schedule[:, i]
        ax.plot(feet[stance, i, 0], feet[stance, i, 1], "o", color=_foot_colour(i), label=foot, markersize=6)
    for n, k in enumerate(knots):
        stance = traj.contact_schedule[k]
        hull = _convex_hull(feet[k, stance, :2])
        shade = 0.25 + 0.6 * n / max(len(knots) - 1, 1)
        if len(hull) >= 3:
            ax.add_patch(Polygon(hull, closed=True, fill=False, edgecolor=(0, 0, 0, shade),
                                 linestyle="-" if stance.all() else "--",
                                 label=f"support polygon, t = {traj.t[k]:.2f} s"))
        ax.plot(com[k, 0], com[k, 1], "x", color=(0, 0, 0, shade), markersize=8)
    ax.plot(com[:, 0], com[:, 1], "-", color="tab:gray", label="centre of mass (ground projection)")
    for foot in robot.flat_feet:  # each flat foot's sole at the first knot, through its corner contacts
        idx = [traj.foot_frames.index(f"{foot.name}_{tag}") for tag in OUTLINE_ORDER]
        ax.add_patch(Polygon(feet[knots[0], idx, :2], closed=True, facecolor=(0.55, 0.7, 0.9, 0.35),
                             edgecolor="tab:blue", linewidth=0.8, label=f"sole {foot.name}"))
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_title("feet, support polygons and centre of mass")
    ax.set_aspect("equal", adjustable="datalim")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize="x-small", loc="best")
    return ax


def plot_torques(ax: Any, robot: Robot, traj: Trajectory) -> Any:
    """``|tau| / tau_max`` [-] per joint over time [s] (one line per joint, legs coloured by
    limb), with the limit at 1."""
    require_matplotlib()
    ratio = series.torque_ratio(robot, traj)
    t = series.interval_times(traj)
    limbs: dict[str, int] = {}  # limb prefix (LF, ..., j2s6s200) -> colour index
    seen: dict[str, int] = {}  # joints drawn so far per limb -> line style
    for j, name in enumerate(traj.joint_names):
        limb = name.split("_")[0]
        colour = _foot_colour(limbs.setdefault(limb, len(limbs)))
        style = ("-", "--", ":", "-.")[seen.get(limb, 0) % 4]
        seen[limb] = seen.get(limb, 0) + 1
        ax.plot(t, ratio[:, j], style, color=colour, label=name, linewidth=1.0)
    ax.axhline(1.0, color="black", linewidth=1.0, label="limit")
    ax.set_xlabel("time [s]")
    ax.set_ylabel(r"$|\tau| / \tau_{max}$ [-]")
    ax.set_title("joint torques relative to their limits")
    ax.set_ylim(0.0, max(1.05, float(np.nanmax(ratio)) * 1.05 if np.isfinite(ratio).any() else 1.05))
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize="xx-small", ncol=2, loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0.0)
    return ax


def plot_contact_forces(ax: Any, traj: Trajectory) -> Any:
    """Force along the ground normal [N] per foot over time [s] (gaps in swing)."""
    require_matplotlib()
    fn = series.normal_force(traj)
    t = series.interval_times(traj)
    for i, foot in enumerate(traj.foot_frames):
        ax.plot(t, fn[:, i], color=_foot_colour(i), label=foot)
    return _finish_time_plot(ax, "normal force [N]", "contact forces")


def plot_friction_margin(ax: Any, traj: Trajectory) -> Any:
    """Distance [N] of each foot force to its friction pyramid's nearest face over time [s]
    (:func:`roloma.viz.series.friction_margin`; gaps in swing, below 0 means outside)."""
    require_matplotlib()
    margin = series.friction_margin(traj)
    t = series.interval_times(traj)
    for i, foot in enumerate(traj.foot_frames):
        ax.plot(t, margin[:, i], color=_foot_colour(i), label=foot)
    ax.axhline(0.0, color="black", linewidth=1.0)
    return _finish_time_plot(ax, "friction margin [N]", f"friction-pyramid margin (mu = {traj.friction_coefficient:g})",
                             nonnegative=False)


#: Legend labels of :func:`plot_comparison`.
COMPARISON_LABELS = ("baseline (Problem 1)", "proposed (Problem 3)")
#: Size [in] and resolution [dots per inch] of :func:`save_comparison_plot`.
COMPARISON_FIGSIZE_IN = (7.0, 3.5)
COMPARISON_DPI = 120


def plot_comparison(ax: Any, comparison: Comparison) -> Any:
    """SUF [N] over time [s] of the baseline and the proposed plan of a comparison
    (:func:`roloma.planning.compare`) on one axis, the paper's Fig. 5c."""
    trajectories = [comparison.baseline.trajectory, comparison.proposed.trajectory]
    return plot_suf(ax, trajectories, labels=list(COMPARISON_LABELS))


def save_comparison_plot(comparison: Comparison, path: str | os.PathLike) -> Path:
    """Write :func:`plot_comparison` to ``path`` (PNG, written atomically); returns the path.
    Raises :class:`roloma.errors.MissingExtra` without matplotlib (the ``viz`` extra)."""
    from ..trajectory import atomic_write

    Figure = require_matplotlib()
    fig = Figure(figsize=COMPARISON_FIGSIZE_IN)
    plot_comparison(fig.add_subplot(), comparison)
    fig.tight_layout()
    return atomic_write(path, lambda tmp: fig.savefig(tmp, dpi=COMPARISON_DPI, format="png"))

"""Seeing the results: 3D animations (meshcat), plots (matplotlib) and report folders.

Public API (meshcat and matplotlib, the ``viz`` extra, are imported only when used)::

    write_report(paths, out_dir) -> Path                       # index.html, plots, animations
    write_animation(robot, traj, path, style=None) -> Path      # one self-contained HTML file
    animation_html(robot, traj, style=None) -> str
    live_view(robot, traj, style=None, seconds=None)           # meshcat server, always stopped
    plot_suf(ax, trajs), plot_leg_faults(ax, traj), plot_support(ax, robot, traj),
    plot_torques(ax, robot, traj), plot_contact_forces(ax, traj), plot_friction_margin(ax, traj)
    plot_limb_torques(ax, robot, traj, limb), torque_panels(fig, robot, traj)  # one panel per limb
    plot_support_phase(ax, phase), support_panels(fig, robot, traj)  # one panel per stance change
    robot_limbs(robot) -> [Limb], support_phases(robot, traj) -> [SupportPhase]
    task_object(task_text) -> TaskObject                       # wheel / lever geometry
    task_of(task_text) -> Task | None                          # roloma.task.task_from_text

Modules: :mod:`.series` (time series from trajectory files), :mod:`.taskgeom` (the task
object), :mod:`.meshes` (robot meshes), :mod:`.shapes`, :mod:`.scene` (meshcat windows),
:mod:`.animation`, :mod:`.plots`, :mod:`.limbs` and :mod:`.support` (the numbers of
:mod:`.panels`, the small multiples), :mod:`.report`.
"""

from __future__ import annotations

from .animation import AnimationStyle, animation_html, build_scene, live_view, write_animation
from .errors import VizError
from .plots import (
    plot_contact_forces,
    plot_friction_margin,
    plot_leg_faults,
    plot_support,
    plot_suf,
    plot_torques,
)
from .limbs import Limb, robot_limbs
from .panels import plot_limb_torques, plot_support_phase, support_panels, torque_panels
from .report import write_report
from .support import SupportPhase, support_phases
from .taskgeom import TaskObject, task_object, task_of

__all__ = [
    "AnimationStyle", "Limb", "SupportPhase", "TaskObject", "VizError", "animation_html", "build_scene",
    "live_view", "plot_limb_torques", "plot_support_phase", "robot_limbs", "support_panels", "support_phases",
    "torque_panels",
    "plot_contact_forces", "plot_friction_margin", "plot_leg_faults",
    "plot_support", "plot_suf", "plot_torques", "task_object", "task_of", "write_animation",
    "write_report",
]

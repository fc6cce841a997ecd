"""The robot a plan is made for: the task's own, or one named instead (``roloma plan|compare
--robot``, ``roloma simulate --sweep --robot``), in one place."""

from __future__ import annotations

from dataclasses import replace

from ..robot import Robot, load_robot
from ..task import Task


def task_and_robot(task: Task, spec: str | None = None) -> tuple[Task, Robot]:
    """``task`` and the robot ``spec`` names (a registry name or a robot file; default: the task's
    own), the task naming that robot as :func:`~roloma.robot.load_robot` takes it (so its file
    records the robot). An unknown name lists the registry's."""
    robot = load_robot(spec or task.robot)
    return replace(task, robot=robot.source), robot

"""``roloma demo``: the main job on the default robot and task (what ``make demo`` runs)."""

from __future__ import annotations

import argparse
from pathlib import Path

NAME = "demo"
HELP = "run the main job on the default robot (ANYmal B + Kinova) and task"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--out", type=Path, default=Path("out"), help="output folder")


def run(args: argparse.Namespace) -> int:
    from ..checks import check_symbolic_dynamics
    from ..robot import load_robot

    robot = load_robot()
    print(robot.summary())
    report = check_symbolic_dynamics(robot, samples=20)
    print(report.format())
    return 0 if report.passed else 1

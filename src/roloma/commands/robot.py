"""``roloma robot``: print a robot's summary and check its symbolic dynamics against Pinocchio."""

from __future__ import annotations

import argparse

NAME = "robot"
HELP = "print a robot's summary (joints, limits, feet, hand, mass) and check its dynamics"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("name", nargs="?", default="anymal_kinova", help="registry name of the robot")
    parser.add_argument("--samples", type=int, default=20, help="random states for the dynamics check")


def run(args: argparse.Namespace) -> int:
    from ..checks import check_symbolic_dynamics
    from ..robot import load_robot

    robot = load_robot(args.name)
    print(robot.summary())
    report = check_symbolic_dynamics(robot, samples=args.samples)
    print(report.format())
    return 0 if report.passed else 1

"""``roloma robot``: print a robot's summary and check its symbolic dynamics against Pinocchio;
``--list``: the registry's robots (mass, degrees of freedom, contacts, hand)."""

from __future__ import annotations

import argparse

NAME = "robot"
HELP = "print a robot's summary (joints, limits, feet, hand, mass) and check its dynamics"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("name", nargs="?", default="anymal_kinova", metavar="NAME|FILE",
                        help="registry name of the robot or robot file (.toml)")
    parser.add_argument("--samples", type=int, default=20, help="random states for the dynamics check")
    parser.add_argument("--list", action="store_true", help="list the registry's robots and exit")


def run(args: argparse.Namespace) -> int:
    from ..checks import check_symbolic_dynamics
    from ..robot import load_robot, registry_table

    if args.list:
        print(registry_table())
        return 0
    robot = load_robot(args.name)
    print(robot.summary())
    report = check_symbolic_dynamics(robot, samples=args.samples)
    print(report.format())
    return 0 if report.passed else 1

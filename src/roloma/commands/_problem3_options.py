"""Command-line options of Problem 3 shared by ``roloma plan`` and ``roloma compare``."""

from __future__ import annotations

import argparse


def add_problem3_arguments(parser: argparse.ArgumentParser) -> None:
    """``--suf-objective`` (sum or min of the SUF) and ``--smoothness W`` (acceleration cost)."""
    parser.add_argument("--suf-objective", choices=("sum", "min"), default="sum",
                        help="Problem 3: maximize the sum of the SUF over the knots (the paper's) or its minimum")
    parser.add_argument("--smoothness", type=float, default=None, metavar="W",
                        help="Problem 3: weight of an acceleration cost (default 0, the paper's objective; "
                             "0.01 for plans a joint-PD tracker must follow, see roloma simulate)")

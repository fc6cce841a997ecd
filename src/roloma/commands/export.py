"""``roloma export``: a trajectory file in a format other tools read.

Formats (:mod:`roloma.exports`): ``csv`` (one row per knot, header ``name [unit]``), ``npz``
(NumPy arrays named like the file's datasets, ``units`` as JSON), ``mjcf`` (MuJoCo XML of the
robot with one keyframe per knot; needs the ``sim`` extra), ``joint-trajectory`` (JSON shaped
like ROS 2 ``trajectory_msgs/msg/JointTrajectory``).
"""

from __future__ import annotations

import argparse
from pathlib import Path

NAME = "export"
HELP = "write a trajectory file as CSV, npz, a MuJoCo model with keyframes or a ROS joint trajectory"

FORMAT_CHOICES = ("csv", "npz", "mjcf", "joint-trajectory")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("trajectory", type=Path, metavar="TRAJ.h5", help="trajectory file")
    parser.add_argument("--format", required=True, choices=FORMAT_CHOICES,
                        help="csv: one row per knot with units in the header; npz: NumPy arrays; "
                             "mjcf: MuJoCo XML with one keyframe per knot; joint-trajectory: "
                             "ROS 2 JointTrajectory-shaped JSON")
    parser.add_argument("--out", type=Path, default=None, metavar="FILE",
                        help="output file (default: TRAJ.csv, TRAJ.npz, TRAJ.xml or "
                             "TRAJ_joint_trajectory.json next to TRAJ.h5)")


def run(args: argparse.Namespace) -> int:
    from ..exports import export_file

    out = export_file(args.trajectory, args.format, args.out)
    print(f"wrote {args.format} export of {args.trajectory} to {out}")
    return 0

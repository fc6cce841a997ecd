"""``roloma export``: a trajectory file in a format other tools read.

Formats (:mod:`roloma.exports`): ``csv`` (one row per knot, header ``name [unit]``), ``npz``
(NumPy arrays named like the file's datasets, ``units`` as JSON), ``mjcf`` (MuJoCo XML of the
robot with one keyframe per knot; needs the ``sim`` extra), ``joint-trajectory`` (JSON shaped
like ROS 2 ``trajectory_msgs/msg/JointTrajectory``).

The file's data are re-checked first (:func:`roloma.planning.recheck.checked_trajectory`, as
``analyze`` and ``report`` do): data that fail the certificate are refused (exit status 2)
unless ``--trust-file``.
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
    parser.add_argument("--trust-file", action="store_true",
                        help="export the file even if the certificate re-computed on its data fails (warns)")


def run(args: argparse.Namespace) -> int:
    import sys

    from ..exports import check_format, default_path, export_trajectory
    from ..planning.recheck import checked_trajectory
    from ._writable import output_file

    check_format(args.format)
    out = args.out if args.out is not None else default_path(args.trajectory, args.format)
    if args.trajectory.is_file():  # writable before any work (a missing input fails on reading)
        output_file(out)
    checked = checked_trajectory(args.trajectory, trust=args.trust_file)
    for warning in checked.warnings:
        print(f"roloma export: warning: {warning}", file=sys.stderr)
    out = export_trajectory(checked.trajectory, args.format, out, checked.robot)
    print(f"wrote {args.format} export of {args.trajectory} to {out}")
    return 0

"""``roloma report TRAJ.h5 [TRAJ2.h5 ...] --out DIR``: a folder to look at or send.

Writes ``DIR/index.html`` with each trajectory's 3D animation (a self-contained meshcat page
alongside, in an iframe), its plots (PNG) and a table of its numbers; see
:mod:`roloma.viz.report`. Trajectory files are only read (a missing SUF is computed in memory).
Each file's data are re-checked first (:func:`roloma.planning.recheck.checked_trajectory`) and
refused unless ``--trust-file``. ``--live`` then serves the first trajectory in a live meshcat
viewer until Enter.
"""

from __future__ import annotations

import argparse
from pathlib import Path

NAME = "report"
HELP = "write an HTML report (3D animation, plots, numbers) of one or more trajectory files"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("trajectories", type=Path, nargs="+", metavar="TRAJ.h5", help="trajectory files")
    parser.add_argument("--out", type=Path, default=Path("out") / "report", help="output folder (default out/report)")
    parser.add_argument("--meshes", choices=("compact", "full"), default="compact",
                        help="robot meshes: simplified (a few MB per animation) or the URDF's own (~50 MB)")
    parser.add_argument("--live", action="store_true",
                        help="afterwards, open the first trajectory in a live meshcat viewer (until Enter)")
    parser.add_argument("--quiet", action="store_true", help="no progress bar")
    parser.add_argument("--trust-file", action="store_true",
                        help="use the file even if the certificate re-computed on its data fails (warns)")


def run(args: argparse.Namespace) -> int:
    import sys

    from ..planning.recheck import checked_trajectory
    from ..viz import AnimationStyle, live_view, write_report

    from ._writable import output_folder

    output_folder(args.out)  # writable before any work
    robots: dict = {}
    for path in args.trajectories:  # refuse data that fail the certificate before writing anything
        for warning in checked_trajectory(path, trust=args.trust_file, robots=robots).warnings:
            print(f"roloma report: warning: {warning}", file=sys.stderr)
    style = AnimationStyle(meshes=args.meshes)
    index = write_report(args.trajectories, args.out, style=style, progress=False if args.quiet else None)
    print(f"wrote {index}")
    if args.live:
        from ..trajectory import load_trajectory, load_trajectory_robot
        from ..viz import series

        traj = load_trajectory(args.trajectories[0])
        robot = load_trajectory_robot(traj, args.trajectories[0])
        series.ensure_suf(robot, traj, leg_faults=False)  # the live view shows the hand's SUF only
        live_view(robot, traj, style)
    return 0

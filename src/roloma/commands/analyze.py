"""``roloma analyze``: the SUF of a saved trajectory, written back into the file.

The file's data are re-checked first (:func:`roloma.planning.recheck.checked_trajectory`): data
that fail the certificate are refused unless ``--trust-file``. Writes, for each ``--frame``
(default: every SUF frame the file records, :func:`default_frames`), ``suf/<frame>/rho`` (the paper's SUF, the linear-decision-
rule bound of NLP Problem 2 [N]), ``status``, ``limiting`` and ``K_lambda``; with ``--exact``
also ``suf/<frame>/exact`` (the exact worst-case force, certified lower bound [N]) and
``exact_upper``: about 100x slower than ``rho`` (~30 LPs per knot), hence opt-in; with ``--leg-
faults`` ``suf/leg_fault/<foot>/rho``. The layout is in :mod:`roloma.suf.results`. A long
analysis prints its progress over the knots (:mod:`._knot_progress`; stderr under ``--json``,
none with ``--quiet``). """

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from ._output import Printer, add_json_argument, add_quiet_argument

#: The per-frame groups whose frame a file records as a SUF frame: the analysed SUF and
#: Problem 3's optimizer SUF (``suf/<frame>/<group>``).
STORED_SUF = ("rho", "rho_optimizer")

NAME = "analyze"
HELP = "compute the smallest unrejectable force (SUF) along a saved trajectory"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    from ..suf.cones import glossary_text

    parser.formatter_class = argparse.RawDescriptionHelpFormatter
    parser.epilog = ("writes suf/<frame>/rho [N], status, limiting and K_lambda into TRAJ.h5 (or --out).\n\n"
                     "limiting constraint (the cone that bounds the SUF at a knot):\n" + glossary_text())
    parser.add_argument("trajectory", type=Path, metavar="TRAJ.h5", help="trajectory file")
    parser.add_argument("--frame", action="append", default=None, metavar="NAME",
                        help="frame at which to compute the SUF (repeatable; default: the hand, the task's other end "
                             "effectors, the frames Problem 3 maximized and those the file already analysed)")
    parser.add_argument("--leg-faults", action="store_true",
                        help="also the SUF with each foot's gains forced to zero (first frame)")
    parser.add_argument("--exact", action="store_true",
                        help="also the exact worst-case force (LPs; ~100x slower than rho)")
    parser.add_argument("--exact-tol", type=float, default=1e-3, metavar="NEWTON",
                        help="gap of the exact bracket [N] (default 1e-3)")
    parser.add_argument("--workers", "--processes", dest="workers", type=int, default=1,
                        help="worker processes (default 1; the same name as in roloma batch)")
    parser.add_argument("--threads", type=int, default=None,
                        help="threads in one process (default: up to 2, by the number of knots)")
    parser.add_argument("--out", type=Path, default=None, metavar="FILE",
                        help="write a copy with the results here instead of updating TRAJ.h5")
    parser.add_argument("--robot", default=None, metavar="NAME|FILE",
                        help="registry name or robot file (.toml) (default: the robot the file records)")
    parser.add_argument("--trust-file", action="store_true",
                        help="use the file even if the certificate re-computed on its data fails (warns)")
    add_quiet_argument(parser)
    add_json_argument(parser)


def run(args: argparse.Namespace) -> int:
    from ..errors import TrajectoryFileError
    from ..planning.recheck import checked_trajectory
    from ..robot import load_robot
    from ..trajectory import save_trajectory
    from ._knot_progress import analyze_with_progress
    from ._writable import output_file

    if args.exact_tol <= 0:
        raise TrajectoryFileError(f"--exact-tol must be positive, got {args.exact_tol}")
    if args.out or args.trajectory.is_file():  # writable before any work (a missing input fails on reading)
        output_file(args.out or args.trajectory)
    checked = checked_trajectory(args.trajectory, trust=args.trust_file,
                                 robot=load_robot(args.robot) if args.robot else None)
    traj, robot = checked.trajectory, checked.robot
    for warning in checked.warnings:
        print(f"roloma analyze: warning: {warning}", file=sys.stderr)
    frames = args.frame or default_frames(traj)
    printer = Printer(args)
    printer.stage(f"analyze: SUF at {traj.n_knots - 1} knots x {len(frames)} frame(s)"
                  f"{' with leg faults' if args.leg_faults else ''}{' and the exact worst case' if args.exact else ''}")
    analysis = analyze_with_progress(robot, traj, printer.stage if printer.progress else None,
                                     frames=frames, leg_faults=args.leg_faults, exact=args.exact,
                                     processes=args.workers, exact_tol_N=args.exact_tol, threads=args.threads)
    traj.extras.update(analysis.to_extras())
    out = save_trajectory(traj, args.out or args.trajectory)
    printer.say(analysis.format_table())
    groups = ", ".join(sorted({k.rsplit("/", 1)[0] for k in analysis.to_extras()}))
    printer.wrote("trajectory", out, f"wrote {groups} to {out}")
    printer.emit(analysis.summary())
    return 0


def default_frames(traj) -> list[str]:  # noqa: ANN001 - roloma.trajectory.Trajectory
    """The SUF frames a trajectory file records, each once: the hand, the other end effectors
    its task gives targets to, the frames Problem 3 maximized the SUF at
    (``suf/<frame>/rho_optimizer``) and those already analysed (``suf/<frame>/rho``). A task
    text that cannot be read adds no frames (the re-check has reported it)."""
    from ..errors import RolomaError
    from ..task import task_from_text

    effectors: tuple[str, ...] = ()
    if traj.task_text.strip():
        try:
            effectors = task_from_text(traj.task_text, "the file's task attribute").effector_frames
        except RolomaError:
            effectors = ()
    stored = [key.split("/")[1] for key in traj.extras  # suf/leg_fault/<foot>/rho has one level more
              if key.startswith("suf/") and key.count("/") == 2 and key.rsplit("/", 1)[1] in STORED_SUF]
    return list(dict.fromkeys((traj.hand_frame, *effectors, *stored)))

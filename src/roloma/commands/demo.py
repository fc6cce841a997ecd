"""``roloma demo``: the main job on the default robot and task (what ``make demo`` runs).

Loads ANYmal B + Kinova, checks the symbolic dynamics against Pinocchio, plans the wheel
task with NLP Problem 1 (baseline) and NLP Problem 3 (robust), certifies both, computes their
SUF along the trajectory (NLP Problem 2, per-knot SOCPs, with leg faults), writes both
trajectory files and an HTML report.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from ._output import add_quiet_argument
from ._problem3_options import add_solver_argument

NAME = "demo"
HELP = "run the main job on the default robot (ANYmal B + Kinova) and the wheel task"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--out", type=Path, default=Path("out"), metavar="DIR",
                        help="output folder (default out): wheel_baseline.h5, wheel_robust.h5 and report/index.html")
    parser.add_argument("--rate", type=float, default=25.0, help="knots per second [Hz] of the demo plan")
    add_solver_argument(parser)
    add_quiet_argument(parser)


def run(args: argparse.Namespace) -> int:
    from ..checks import check_symbolic_dynamics
    from ..margins import TRACKING_FOOT_TILT_DEG
    from ..nlp.problem3 import TRACKING_SMOOTHNESS
    from ..planning import PlanOptions, PlanResult, compare
    from ..robot import load_robot
    from ..solve import SolverOptions
    from ..task import preset_task
    from ..trajectory import save_trajectory

    from ._writable import output_folder

    output_folder(args.out), output_folder(args.out / "report")  # writable before any work
    robot = load_robot()
    print(robot.summary())
    report = check_symbolic_dynamics(robot, samples=20)
    print(report.format())
    if not report.passed:
        return 1
    task = preset_task("wheel", rate_hz=args.rate)
    print(f"\nplanning the wheel task ({task.duration_s} s at {task.rate_hz} Hz, NLP Problem 1, baseline cost)")

    def on_plan(name: str, result: PlanResult) -> None:
        print(result.summary())
        if name == "baseline" and result.success:
            print("\nplanning the robust version (NLP Problem 3: maximize the SUF, warm-started from Problems 1 "
                  f"and 2, with the acceleration cost and a {TRACKING_FOOT_TILT_DEG:g} deg bound on the stance "
                  "feet's tilt that keep it trackable by a joint-PD controller)")

    options = PlanOptions(problem=3, smoothness=TRACKING_SMOOTHNESS, foot_tilt_deg=TRACKING_FOOT_TILT_DEG,
                          solver=SolverOptions(solver=args.solver, progress=not args.quiet, threads=args.threads))
    comparison = compare(task, robot, options, exact=False, leg_faults=True, on_plan=on_plan)
    paths = []
    for name, res in (("baseline", comparison.baseline), ("robust", comparison.proposed)):
        if not res.success:
            print(f"roloma demo: {name} planning FAILED: {res.failure_reason()}")
            continue
        analysis = comparison.analyses["baseline" if name == "baseline" else "proposed"]
        print(f"\nSUF of the {name} trajectory (rho: the paper's bound, NLP Problem 2):")
        print(analysis.format_table())
        paths.append(save_trajectory(res.trajectory, args.out / f"wheel_{name}.h5"))
        print(f"wrote {paths[-1]}")
    if len(paths) == 2:
        rho = comparison.rho
        print(f"\nmean SUF: baseline {rho['baseline'].mean():.1f} N, robust {rho['proposed'].mean():.1f} N "
              f"({comparison.mean_increase_percent:+.1f} %; the paper reports +24 % on its robot)")
    status = _report(paths, args.out / "report", robot)
    return status if len(paths) == 2 else 1


def _report(paths: list[Path], out_dir: Path, robot) -> int:  # noqa: ANN001 - Robot
    """The HTML report of the demo's trajectories (a list: more trajectories join it later)."""
    from ..errors import MissingExtra
    from ..viz import write_report

    try:
        index = write_report(paths, out_dir, robots={robot.name: robot})
    except MissingExtra as exc:
        print(f"roloma demo: report skipped: {exc}")
        return 0
    print(f"report: {index}")
    return 0

"""``roloma plan TASK``: plan a task (preset name or TOML file), certify, write the HDF5 file."""

from __future__ import annotations

import argparse
from pathlib import Path

from ._output import Printer, add_json_argument, add_quiet_argument
from ._problem3_options import add_problem3_arguments, add_robot_argument, plan_options, task_and_robot

NAME = "plan"
HELP = "plan a task (preset name or TOML file) with NLP Problem 1 or 3 and write its trajectory file"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("task", help="preset name (wheel, lever, hind_foot_lift, pick_up, bucket, gate_ramp, reach, ...) or a .toml file")
    parser.add_argument("--rate", type=float, default=None, help="knots per second [Hz] (default: the task's)")
    parser.add_argument("--problem", type=int, choices=(1, 3), default=1, help="1: baseline/feasibility, 3: maximize the SUF")
    parser.add_argument("--objective", choices=("baseline", "feasibility"), default=None, help="Problem 1 objective")
    add_robot_argument(parser)
    add_problem3_arguments(parser)
    parser.add_argument("--out", type=Path, default=None, metavar="FILE",
                        help="output trajectory file, written only for a certified plan (default: out/<task>_p<problem>.h5)")
    parser.add_argument("--keep-failed", action="store_true", help="on failure, write the result to <out>.failed.h5")
    add_quiet_argument(parser)
    add_json_argument(parser)
    parser.add_argument("--optimize-feet", type=float, nargs="?", const=0.15, default=None, metavar="BOX_M",
                        help="make each stance foot's xy a decision variable within +- BOX_M [m] "
                             "(default 0.15; flat ground only; paper Section VI)")


def run(args: argparse.Namespace) -> int:
    from dataclasses import replace

    from ..planning import plan
    from ..task import load_task
    from ..trajectory import save_trajectory
    from ._writable import output_file, safe_name

    task = load_task(args.task)
    if args.rate is not None:
        task = task.with_rate(args.rate)
    if args.objective is not None:
        task = replace(task, objective=args.objective)
    printer = Printer(args)
    options = plan_options(args, args.problem, progress=printer.progress)
    if args.optimize_feet is not None:
        task = replace(task, foot_box_m=args.optimize_feet).validate()
    options.check_task(task)
    out = output_file(args.out or Path("out") / f"{safe_name(task.name)}_p{args.problem}.h5")  # before any work
    task, robot = task_and_robot(task, args.robot)
    result = plan(task, robot, options=options)
    printer.say(result.summary())
    if result.success:
        printer.wrote("trajectory", save_trajectory(result.trajectory, out))
        printer.emit(_summary(result))
        return 0
    if not printer.json:
        print(f"roloma plan: FAILED: {result.failure_reason()}")
    if args.keep_failed:
        failed = out.with_suffix(".failed.h5")
        printer.wrote("failed_trajectory", save_trajectory(result.trajectory, failed),
                   f"wrote the failed result (success = false) to {failed}")
    printer.emit(_summary(result))
    return 1


def _summary(result) -> dict:  # noqa: ANN001 - roloma.planning.PlanResult
    """``--json``: the plan's summary, and for Problem 3 its Problem 1 baseline's."""
    summary = result.as_summary()
    if result.baseline is not None:
        summary["baseline"] = result.baseline.as_summary()
    return summary

"""``roloma compare TASK``: baseline (Problem 1) vs proposed (Problem 3), SUF table and files."""

from __future__ import annotations

import argparse
from pathlib import Path

from ._output import Printer, add_json_argument, add_quiet_argument
from ._problem3_options import add_problem3_arguments, add_robot_argument, plan_options, task_and_robot

NAME = "compare"
HELP = "plan a task with the baseline cost and with Problem 3, and compare their SUF"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("task", help="preset name or .toml file")
    parser.add_argument("--rate", type=float, default=None, help="knots per second [Hz]")
    parser.add_argument("--out", type=Path, default=Path("out"), metavar="DIR",
                        help="output folder (default out): <task>_baseline.h5 and <task>_proposed.h5 "
                             "(certified plans only) and the SUF plot <task>_suf.png")
    parser.add_argument("--no-exact", action="store_true", help="skip the exact worst-case force")
    add_robot_argument(parser)
    add_problem3_arguments(parser)
    add_quiet_argument(parser)
    add_json_argument(parser)


def run(args: argparse.Namespace) -> int:
    from ..planning import compare
    from ..task import load_task
    from ..trajectory import save_trajectory
    from ._writable import output_folder, safe_name

    task = load_task(args.task)
    if args.rate is not None:
        task = task.with_rate(args.rate)
    printer = Printer(args)
    options = plan_options(args, 3, progress=printer.progress)
    options.check_task(task)
    out_dir, stem = output_folder(args.out), safe_name(task.name)  # before any work
    task, robot = task_and_robot(task, args.robot)
    printer.stage(f"compare {task.name}: 1/3 planning the baseline (Problem 1)")

    def on_plan(name: str, res) -> None:  # noqa: ANN001 - PlanResult
        sol = res.solution
        ran = f"{sol.iterations} iterations, {sol.solve_time_s:.1f} s" if sol.iterations > 0 else "solver not run"
        printer.stage(f"compare {task.name}: {name} {'done' if res.success else 'FAILED'} ({ran})")
        if name == "baseline":
            printer.stage(f"compare {task.name}: 2/3 planning the proposed plan (Problem 3)")
        else:
            printer.stage(f"compare {task.name}: 3/3 SUF of the plans (per-knot SOCPs"
                          f"{'' if args.no_exact else ' and the exact worst case'})")

    result = compare(task, robot, options=options, exact=not args.no_exact, on_plan=on_plan)
    printer.say(result.format_table())
    ok = True
    for name, res in (("baseline", result.baseline), ("proposed", result.proposed)):
        if res.success:
            printer.wrote(name, save_trajectory(res.trajectory, out_dir / f"{stem}_{name}.h5"))
        else:
            ok = False
            printer.say(f"{name}: FAILED, not written")
    if ok:
        _plot(result, out_dir / f"{stem}_suf.png", printer)
    printer.emit(result.as_summary())
    return 0 if ok else 1


def _plot(result, path: Path, printer: Printer) -> None:  # noqa: ANN001 - roloma.planning.Comparison
    """The SUF of both plans (:func:`roloma.viz.plots.save_comparison_plot`), if matplotlib is there."""
    from ..errors import MissingExtra
    from ..viz.plots import save_comparison_plot

    try:
        printer.wrote("plot", save_comparison_plot(result, path))
    except MissingExtra:
        printer.say("plot skipped: matplotlib is not installed (`pip install 'roloma[viz]'`)")

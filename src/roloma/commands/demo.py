"""``roloma demo``: the main job on the default robot and task (what ``make demo`` runs).

Loads ANYmal B + Kinova, checks the symbolic dynamics against Pinocchio, plans the wheel
task with NLP Problem 1 (baseline), certifies it, computes its SUF along the trajectory
(NLP Problem 2, per-knot SOCPs) and writes the trajectory file with the analysis.
"""

from __future__ import annotations

import argparse
from pathlib import Path

NAME = "demo"
HELP = "run the main job on the default robot (ANYmal B + Kinova) and the wheel task"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--out", type=Path, default=Path("out"), help="output folder")
    parser.add_argument("--rate", type=float, default=25.0, help="knots per second [Hz] of the demo plan")


def run(args: argparse.Namespace) -> int:
    from ..checks import check_symbolic_dynamics
    from ..nlp.problem import SolverOptions
    from ..planner import plan
    from ..presets import preset_task
    from ..robot import load_robot
    from ..suf import analyze_trajectory
    from ..trajectory import save_trajectory

    robot = load_robot()
    print(robot.summary())
    report = check_symbolic_dynamics(robot, samples=20)
    print(report.format())
    if not report.passed:
        return 1
    task = preset_task("wheel", rate_hz=args.rate)
    print(f"\nplanning the wheel task ({task.duration_s} s at {task.rate_hz} Hz, NLP Problem 1, baseline cost)")
    result = plan(task, robot, problem=1, options=SolverOptions(progress=True))
    print(result.summary())
    if not result.success:
        print(f"roloma demo: planning FAILED: {result.failure_reason()}")
        return 1
    traj = result.trajectory
    analysis = analyze_trajectory(robot, traj, leg_faults=True)
    print()
    print(analysis.format_table())
    traj.extras.update(analysis.to_extras())
    out = save_trajectory(traj, args.out / "wheel_p1.h5")
    print(f"\nwrote {out}")
    return _report([out], args.out / "report", robot)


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

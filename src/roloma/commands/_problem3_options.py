"""Command-line options of planning shared by ``roloma plan``, ``roloma compare`` and
``roloma demo``, and the one place that turns them into :class:`~roloma.planning.PlanOptions`."""

from __future__ import annotations

import argparse
from typing import Any

#: ``--solver``'s choices: :data:`roloma.solve.options.SOLVERS`, written out because the command
#: modules import nothing heavy before ``run`` (a test keeps the two equal).
SOLVER_CHOICES = ("auto", "ipopt", "fatrop", "riccati")
#: The default of ``--solver`` (:data:`roloma.solve.options.AUTO`).
AUTO = "auto"
#: The weight of a ``--suf-frame`` given without one (dimensionless).
DEFAULT_FRAME_WEIGHT = 1.0


def add_problem3_arguments(parser: argparse.ArgumentParser) -> None:
    """``--suf-objective`` (sum or min of the SUF), ``--suf-frame NAME[=WEIGHT]`` (repeatable),
    ``--smoothness W`` (acceleration cost), ``--friction-margin M``, ``--reach-margin M``,
    ``--foot-tilt DEG``,
    ``--max-iter``, ``--max-time``, ``--no-compile``,
    ``--solver`` and ``--max-knots``."""
    parser.add_argument("--suf-objective", choices=("sum", "min"), default="sum",
                        help="Problem 3: maximize the sum of the SUF over the knots (the paper's) or its minimum")
    parser.add_argument("--suf-frame", action="append", type=frame_weight, default=None, metavar="NAME[=WEIGHT]",
                        help="Problem 3: a frame whose SUF is maximized, with its weight (default 1; repeatable: "
                             "the weighted sum, or with --suf-objective min the smallest weighted SUF; "
                             "default: the hand and the task's other end effectors)")
    parser.add_argument("--smoothness", type=float, default=None, metavar="W",
                        help="Problem 3: weight of an acceleration cost (default 0, the paper's objective; "
                             "0.01 for plans a joint-PD tracker must follow, see roloma simulate)")
    parser.add_argument("--friction-margin", type=float, default=0.0, metavar="M",
                        help="plan with the friction coefficient mu (1 - M), 0 <= M < 1 (default 0; the task "
                             "and the simulator keep mu; see roloma simulate --sweep)")
    parser.add_argument("--reach-margin", type=float, default=0.0, metavar="M",
                        help="keep every foot within (1 - M) of its leg's length from its hip, and at least half "
                             "of it, at every knot, 0 <= M < 0.5 (default 0: no reach rows; 0.1 keeps the legs "
                             "off full extension)")
    parser.add_argument("--foot-tilt", type=float, default=0.0, metavar="DEG",
                        help="tilt no stance foot by more than DEG degrees from its orientation at the first "
                             "knot, 0 <= DEG < 90 (default 0: no tilt rows; 30 for plans a joint-PD tracker "
                             "must follow on sphere feet, as roloma demo plans)")
    parser.add_argument("--max-iter", type=int, default=500, help="solver iteration limit per NLP (default 500)")
    parser.add_argument("--max-time", type=float, default=600.0, metavar="S",
                        help="solver wall-time limit per NLP [s] (default 600)")
    parser.add_argument("--no-compile", action="store_true", help="evaluate in CasADi's VM instead of compiled C")
    add_solver_argument(parser)
    parser.add_argument("--no-fallback", action="store_true",
                        help="Problem 3: do not retry a solve that did not converge (the default retries it with "
                             "IPOPT with the barrier cap, the Riccati interior point and IPOPT's defaults, each "
                             "unless it ran first; see docs/solver.md)")
    parser.add_argument("--max-knots", type=int, default=None, metavar="N",
                        help="refuse tasks with more knots than this before building (default 2000; "
                             "the refusal gives the estimated variables and memory)")


def add_solver_argument(parser: argparse.ArgumentParser) -> None:
    """``--solver`` (:data:`roloma.solve.options.SOLVERS`; default ``auto``) and ``--threads``."""
    parser.add_argument("--solver", choices=SOLVER_CHOICES, default=AUTO,
                        help="NLP solver: auto (default: roloma's own Riccati interior point for a "
                             "warm-started Problem 3, IPOPT for the rest; 1.6x faster than IPOPT over the "
                             "convergence matrix), ipopt (the reference for every problem), fatrop or riccati "
                             "(the last two on the stage-wise form for every problem; see docs/solver.md)")
    parser.add_argument("--threads", type=int, default=None, metavar="N",
                        help="threads for the Riccati interior point's per-stage work (default: up to 2, by the "
                             "cores available; the same iterates for any count)")


def frame_weight(text: str) -> tuple[str, float]:
    """``NAME`` or ``NAME=WEIGHT`` as ``(name, weight)`` (weight dimensionless, default
    :data:`DEFAULT_FRAME_WEIGHT`); PlanOptions checks the weight's range and repeated names."""
    name, sep, weight = text.partition("=")
    name = name.strip()
    if not name:
        raise argparse.ArgumentTypeError(f"expected NAME or NAME=WEIGHT, got {text!r}")
    if not sep:
        return name, DEFAULT_FRAME_WEIGHT
    try:
        return name, float(weight)
    except ValueError:
        raise argparse.ArgumentTypeError(f"the weight of {name!r} must be a number, got {weight!r}") from None


def _frame_options(frames: list[tuple[str, float]] | None) -> dict[str, Any]:
    """``--suf-frame`` as PlanOptions fields: nothing (the default frames), one frame of weight 1
    as ``suf_frame``, else ``suf_frames``."""
    if not frames:
        return {}
    if len(frames) == 1 and frames[0][1] == DEFAULT_FRAME_WEIGHT:
        return {"suf_frame": frames[0][0]}
    return {"suf_frames": tuple(frames)}


def plan_options(args: argparse.Namespace, problem: int, progress: bool, **overrides: Any):  # noqa: ANN201
    """The :class:`~roloma.planning.PlanOptions` of parsed arguments (validated here, before any
    solve)."""
    from ..nlp.problem3 import SMOOTHNESS
    from ..planning import PlanOptions
    from ..solve import SolverOptions

    solver = SolverOptions(solver=args.solver, max_iter=args.max_iter, max_wall_time_s=args.max_time,
                           compiled=not args.no_compile, progress=progress, fallback=not args.no_fallback,
                           threads=args.threads)
    smoothness = SMOOTHNESS if args.smoothness is None else args.smoothness
    values: dict[str, Any] = {"problem": problem, "suf_objective": args.suf_objective, "smoothness": smoothness,
                              "friction_margin": args.friction_margin, "reach_margin": args.reach_margin,
                              "foot_tilt_deg": args.foot_tilt, "solver": solver}
    if args.max_knots is not None:
        values["max_knots"] = args.max_knots
    values.update(_frame_options(args.suf_frame))
    values.update(overrides)
    return PlanOptions(**values)


def add_robot_argument(parser: argparse.ArgumentParser) -> None:
    """``--robot NAME|FILE``: the robot, instead of the one the task names."""
    parser.add_argument("--robot", default=None, metavar="NAME|FILE",
                        help="registry name (anymal_kinova, b1_z1, go2, ...; `roloma robot --list`) or robot "
                             "file (.toml, see the README's 'Your robot') (default: the task's robot)")


def task_and_robot(task: Any, spec: str | None):  # noqa: ANN201 - (Task, Robot)
    """:func:`roloma.planning.robot_choice.task_and_robot` (imported when called: it loads the
    model), the one resolution of ``--robot`` that plan, compare and simulate --sweep share."""
    from ..planning.robot_choice import task_and_robot as resolve

    return resolve(task, spec)

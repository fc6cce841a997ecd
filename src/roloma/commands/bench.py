"""``roloma bench``: benchmarks, one section each (``--blocks``, ``--nlp``, ``--convergence``,
``--wbc``);
the default sections (all but ``--convergence``) when no flag is given.

A section is a :class:`Section` in :data:`SECTIONS`: its flag, a ``run(args) -> dict`` that
returns a JSON-serializable result and a ``format(result) -> str``. To add one (e.g. the
full NLP benchmarks), append a Section and, if it needs options, add them in
:func:`add_arguments`; ``run`` stays as it is. With ``--json FILE`` the results of the
sections that ran are written, atomically, as ``{"sections": {name: result}}``; ``--json`` alone
prints ``{"version", "sections", "files"}`` on stdout instead of the text (the conventions of
:mod:`roloma.commands._output`), with a line per section on stderr unless ``--quiet``.
"""

from __future__ import annotations

import argparse
import json
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ._output import Printer, add_quiet_argument
from ._problem3_options import AUTO, SOLVER_CHOICES

NAME = "bench"
#: ``--json`` without a file name: the results go to stdout.
JSON_STDOUT = "-"
HELP = "benchmarks: NLP Problems 1-3 vs the paper's Tables I and II; building blocks"


@dataclass(frozen=True)
class Section:
    """One benchmark section of ``roloma bench``."""

    name: str  # flag ``--<name>`` and key in the JSON output
    help: str
    run: Callable[[argparse.Namespace], dict[str, Any]]
    format: Callable[[dict[str, Any]], str]
    #: Runs when no section flag is given (the long matrices run only when asked for).
    default: bool = True


def _run_blocks(args: argparse.Namespace) -> dict[str, Any]:
    from ..benchmarks.blocks import run_blocks

    return run_blocks(
        args.robot,
        repeats=args.repeats,
        batch=args.batch,
        flags=tuple(args.flags.split()),
        cache_dir=args.cache_dir,
    )


def _format_blocks(result: dict[str, Any]) -> str:
    from ..benchmarks.blocks import format_blocks

    return format_blocks(result)


def _run_nlp(args: argparse.Namespace) -> dict[str, Any]:
    from ..benchmarks.nlp import run_nlp

    candidate = None if args.candidate == "none" else args.candidate
    if args.quick:
        return run_nlp(rates=(25.0,), n_instances=1, paper=not args.no_paper, paper_p3=args.paper_p3,
                       scaling_rates=(10.0, 25.0), candidate=candidate)
    return run_nlp(rates=tuple(args.rates), n_instances=args.instances, seed=args.seed,
                   paper=not args.no_paper, paper_p3=args.paper_p3, scaling_rates=tuple(args.scaling_rates),
                   candidate=candidate)


def _format_nlp(result: dict[str, Any]) -> str:
    from ..benchmarks.nlp import format_nlp

    return format_nlp(result)


def _non_negative(text: str) -> int:
    """An argument that must be a whole number >= 0 (argparse names the option on error)."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a whole number, got {text!r}") from None
    if value < 0:
        raise argparse.ArgumentTypeError(f"must be 0 or more, got {value}")
    return value


def _run_convergence(args: argparse.Namespace) -> dict[str, Any]:
    from ..benchmarks.convergence import BASELINE_SOLVER, RATES_HZ, SMOOTHNESS, run_convergence

    return run_convergence(
        tasks=tuple(args.tasks) if args.tasks else None,
        rates=tuple(args.matrix_rates) if args.matrix_rates else RATES_HZ,
        smoothness=tuple(args.smoothness) if args.smoothness else SMOOTHNESS,
        extra=not args.no_extra, max_iter=args.max_iter, max_wall_time_s=args.max_time,
        solver_name=args.solver, fallback=not args.no_fallback, foot_tilt_deg=args.foot_tilt,
        baseline_solver=args.baseline_solver or BASELINE_SOLVER, draws=args.draws,
    )


def _format_convergence(result: dict[str, Any]) -> str:
    from ..benchmarks.convergence import format_convergence

    return format_convergence(result)


def _run_wbc(args: argparse.Namespace) -> dict[str, Any]:
    from ..benchmarks.wbc import run_wbc

    return run_wbc(args.robot)


def _format_wbc(result: dict[str, Any]) -> str:
    from ..benchmarks.wbc import format_wbc

    return format_wbc(result)


SECTIONS: tuple[Section, ...] = (
    Section(
        name="blocks",
        help="inverse dynamics and its full Jacobian: CasADi VM vs compiled C vs Pinocchio",
        run=_run_blocks,
        format=_format_blocks,
    ),
    Section(
        name="nlp",
        help="wheel task: Problems 1, 2, 3 beside the paper's Tables I and II and a paper-faithful configuration",
        run=_run_nlp,
        format=_format_nlp,
    ),
    Section(
        name="convergence",
        help="Problem 3 on every task preset x 10/25/50 Hz x acceleration cost off/0.01, plus the B1 + Z1 "
             "wheel: converged-and-certified, iterations, time (long; not part of the default run)",
        run=_run_convergence,
        format=_format_convergence,
        default=False,
    ),
    Section(
        name="wbc",
        help="whole-body QP controller in MuJoCo: per-tick build, solve and controller time (proxsuite warm "
             "and cold, Clarabel; about 20 s)",
        run=_run_wbc,
        format=_format_wbc,
    ),
)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    group = parser.add_argument_group("sections (default: all)")
    for section in SECTIONS:
        group.add_argument(f"--{section.name}", action="store_true", help=section.help)
    parser.add_argument("--robot", default="anymal_kinova", help="registry name of the robot")
    parser.add_argument("--repeats", type=int, default=200, help="timing samples (the median is reported)")
    parser.add_argument("--json", nargs="?", const=JSON_STDOUT, default=None, metavar="FILE",
                        help="--json alone: print the results as one JSON object on stdout instead of the text "
                             "(as plan, analyze, compare, simulate); --json FILE: also write them to FILE")
    add_quiet_argument(parser)
    nlp = parser.add_argument_group("nlp")
    nlp.add_argument("--rates", type=float, nargs="+", default=[50.0, 100.0], help="knot rates [Hz]")
    nlp.add_argument("--instances", type=int, default=3, help="random base poses per rate")
    nlp.add_argument("--seed", type=int, default=0, help="seed of the instances")
    nlp.add_argument("--scaling-rates", type=float, nargs="+", default=[25.0, 50.0, 100.0, 200.0])
    nlp.add_argument("--no-paper", action="store_true", help="skip the paper-faithful configuration")
    nlp.add_argument("--paper-p3", action="store_true", help="also Problem 3 with L-BFGS (slow)")
    nlp.add_argument("--quick", action="store_true", help="one instance at 25 Hz (a smoke run)")
    nlp.add_argument("--candidate", default="ipopt", choices=("ipopt", "riccati", "fatrop", "none"),
                     help="another solver run on the same instances beside the default (auto: the Riccati interior "
                          "point's Problems 1 and 3, Problem 3 from IPOPT's Problem 1): ipopt (default: the "
                          "reference, IPOPT for both), "
                          "riccati (Problem 1 too), fatrop, none (skip)")
    conv = parser.add_argument_group("convergence")
    conv.add_argument("--tasks", nargs="+", default=None, metavar="PRESET", help="a subset of the matrix's tasks")
    conv.add_argument("--matrix-rates", type=float, nargs="+", default=None, metavar="HZ",
                      help="knot rates of the matrix (default 10 25 50)")
    conv.add_argument("--smoothness", type=float, nargs="+", default=None, metavar="W",
                      help="acceleration-cost weights of the matrix (default 0 0.01)")
    conv.add_argument("--no-extra", action="store_true", help="leave out the B1 + Z1 wheel cell")
    conv.add_argument("--draws", type=_non_negative, default=0, metavar="N",
                      help="plan each cell's Problem 3 N more times, from its Problem 1 plan perturbed at "
                           "rounding's size (1e-12, relative), and count the certified runs (default 0)")
    conv.add_argument("--max-iter", type=int, default=500, help="solver iteration limit per NLP")
    conv.add_argument("--solver", default=AUTO, choices=SOLVER_CHOICES,
                      help="Problem 3's solver (default auto: the Riccati interior point; ipopt: the reference; "
                           "Problem 1, the common start, with --baseline-solver)")
    conv.add_argument("--baseline-solver", default=None, choices=SOLVER_CHOICES,
                      help="Problem 1's solver in every cell (default: IPOPT, so that two runs' columns start "
                           "from the same plans)")
    conv.add_argument("--foot-tilt", type=float, default=0.0, metavar="DEG",
                      help="plan every cell (both problems) with this bound on the stance feet's tilt from the "
                           "first knot, 0 <= DEG < 90 (default 0: none; roloma demo plans with 30)")
    conv.add_argument("--max-time", type=float, default=600.0, metavar="S", help="solver wall-time limit per NLP [s]")
    conv.add_argument("--no-fallback", action="store_true",
                      help="Problem 3 with the chosen solver alone (default: retried with the other solvers "
                           "where it does not converge, as roloma plan does)")
    blocks = parser.add_argument_group("blocks")
    blocks.add_argument("--batch", type=int, default=100, help="evaluations per Function.map call")
    blocks.add_argument(
        "--flags", default="-O2", help="C compiler flags for the compiled code (default: %(default)s)"
    )
    blocks.add_argument(
        "--cache-dir",
        type=Path,
        default=None,
        help="compiled-code cache to use (default: a fresh temporary folder, so compile times are cold)",
    )


def selected_sections(args: argparse.Namespace) -> list[Section]:
    """The sections whose flags are given, or all of them if none is."""
    chosen = [s for s in SECTIONS if getattr(args, s.name, False)]
    return chosen or [s for s in SECTIONS if s.default]


def run(args: argparse.Namespace) -> int:
    from ..errors import RolomaError

    if args.repeats < 1:
        raise RolomaError(f"--repeats must be at least 1, got {args.repeats}")
    if args.batch < 1:
        raise RolomaError(f"--batch must be at least 1, got {args.batch}")
    to_stdout = args.json == JSON_STDOUT
    printer = Printer(argparse.Namespace(json=to_stdout, quiet=args.quiet))
    results: dict[str, dict[str, Any]] = {}
    chosen = selected_sections(args)
    for n, section in enumerate(chosen):
        printer.stage(f"bench: section {n + 1} / {len(chosen)}: {section.name}")
        results[section.name] = section.run(args)
        printer.say(section.format(results[section.name]))
    if args.json is not None and not to_stdout:
        from ..trajectory import atomic_write

        text = json.dumps({"sections": results}, indent=2) + "\n"
        path = Path(args.json)
        atomic_write(path, lambda tmp: tmp.write_text(text))
        printer.wrote("results", path)
    printer.emit(bench_summary(results))
    return 0


def bench_summary(results: dict[str, dict[str, Any]]) -> dict[str, Any]:
    """``--json``: ``{"version": ..., "sections": {name: result}}`` (the file ``--json FILE``
    writes holds the same ``sections``)."""
    from .._version import __version__

    return {"version": __version__, "sections": results}

"""The ``roloma`` command line: ``roloma <command> ...``.

Each subcommand lives in its own module under :mod:`roloma.commands` and defines
``NAME``, ``HELP``, ``add_arguments(parser)`` and ``run(args) -> int``; heavy imports stay
inside ``run`` so ``roloma --help`` is instant.
"""

from __future__ import annotations

import argparse
import importlib
import os
import pkgutil
import sys
import traceback
import warnings
from collections.abc import Sequence

from . import commands
from .errors import RolomaError

# IPOPT's sparse solver (MUMPS) and its BLAS run on small dense blocks: threads only spin and
# contend for the cores (measured: wall time halved on the hind-foot-lift task).
SINGLE_THREADED_LIBRARIES = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS")

#: How long GNU OpenMP's threads spin at a barrier before they sleep (``GOMP_SPINCOUNT``, its
#: default 300,000; set unless the user set it or ``OMP_WAIT_POLICY``). The Riccati solver's
#: per-stage loops open ~130 parallel regions per Newton step (numba's OpenMP layer); with the
#: default, a process whose cores are shared spins while the thread it waits for is descheduled.
#: Measured, two solves side by side on 2 cores (bench instance 0 at 50 Hz, Problem 1 / Problem
#: 3): default 10.0 / 81 s each (alone 1.9-2.4 / 6.6-9.1 s); 10,000: 4.7-5.3 / 16-17.5 s;
#: 1,000: 3.0 / 12 s; ``OMP_WAIT_POLICY=PASSIVE``: 2.8 / 11.6 s. Alone, the differences were
#: within the machine's noise (+-15 %); 10,000 keeps the spinning a single process gains from
#: (docs/perf-notes.md, session 2026-12-18 f).
OPENMP_SPIN_COUNT = 10_000

#: Exit statuses: a plan or a simulation failed (a result the command reports), bad input (a
#: :class:`RolomaError`, or a path that cannot be read or written), a bug (any other exception),
#: interrupted (Ctrl-C, as a shell reports SIGINT).
EXIT_FAILED, EXIT_BAD_INPUT, EXIT_BUG, EXIT_INTERRUPTED = 1, 2, 3, 130
#: Longest error line, and longest echo of the command's input in it [characters].
MESSAGE_LIMIT, INPUT_LIMIT = 2000, 200


def limit_library_threads() -> None:
    """Run OpenMP and OpenBLAS on one thread unless the user set a count.

    Done here, in the program, and not on ``import roloma``: a library must not change the
    environment of the process that imports it (a script may run its own BLAS-heavy code).
    It must happen before CasADi, NumPy's BLAS or IPOPT load, because those read the
    variables once when their shared libraries start; the command modules keep their heavy
    imports inside ``run``, so nothing heavy is loaded before :func:`main` calls this. Child
    processes (batch workers of a local cluster) inherit the setting.

    Also bounds OpenMP's spinning (:data:`OPENMP_SPIN_COUNT`; GNU OpenMP reads it when it loads,
    with Pinocchio), so that a solve on cores shared with other work does not slow down
    several-fold.
    """
    for var in SINGLE_THREADED_LIBRARIES:
        os.environ.setdefault(var, "1")
    if "OMP_WAIT_POLICY" not in os.environ:
        os.environ.setdefault("GOMP_SPINCOUNT", str(OPENMP_SPIN_COUNT))


def _command_modules() -> list:
    mods = []
    for info in sorted(pkgutil.iter_modules(commands.__path__), key=lambda i: i.name):
        if not info.name.startswith("_"):
            mods.append(importlib.import_module(f"{commands.__name__}.{info.name}"))
    return mods


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="roloma",
        description="Robust whole-body loco-manipulation planning for legged robots.",
    )
    from ._version import __version__

    parser.add_argument("--version", action="version", version=f"roloma {__version__}")
    parser.add_argument("--debug", action="store_true", help="on an error, also print the Python traceback")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for mod in _command_modules():
        p = sub.add_parser(mod.NAME, help=mod.HELP, description=mod.HELP)
        mod.add_arguments(p)
        p.add_argument("--debug", action="store_true", default=argparse.SUPPRESS,
                       help="on an error, also print the Python traceback")
        inputs = [a.dest for a in p._actions if not a.option_strings and a.dest != argparse.SUPPRESS]
        p.set_defaults(_run=mod.run, _inputs=inputs)
    return parser


def _one_line(text: str, limit: int = MESSAGE_LIMIT) -> str:
    line = " ".join(str(text).split())
    return line if len(line) <= limit else line[: limit - 3] + "..."


def _inputs(args: argparse.Namespace) -> str:
    """The command's positional arguments (its input), for the error line."""
    values = []
    for dest in getattr(args, "_inputs", ()):
        value = getattr(args, dest, None)
        if value is not None:
            values += [str(v) for v in value] if isinstance(value, list) else [str(value)]
    return _one_line(" ".join(values), INPUT_LIMIT)


def _report(args: argparse.Namespace, kind: str, exc: BaseException) -> None:
    """The last line of defence: one line naming the command, the error and the input; the
    traceback first with ``--debug``."""
    if args.debug:
        traceback.print_exception(type(exc), exc, exc.__traceback__)
    inputs = _inputs(args)
    where = f" [input: {inputs}]" if inputs else ""
    hint = "" if args.debug or kind == "error" else "; please report it (--debug shows the traceback)"
    print(f"roloma {args.command}: {kind}: {_one_line(exc) or type(exc).__name__}{where}{hint}", file=sys.stderr)


def _show_warning(command: str):  # noqa: ANN202 - a warnings.showwarning
    def show(message, category, filename, lineno, file=None, line=None) -> None:  # noqa: ANN001
        print(f"roloma {command}: warning: {_one_line(message)}", file=sys.stderr)
    return show


def main(argv: Sequence[str] | None = None) -> int:
    """Run ``roloma <command> ...``; returns the exit code: 0, :data:`EXIT_FAILED` (a plan or a
    simulation failed; the command says so), :data:`EXIT_BAD_INPUT` (a :class:`RolomaError` or a
    path that cannot be read or written) or :data:`EXIT_BUG` (any other exception: a bug). An
    error is one line on stderr naming the command and its input; ``--debug`` adds the
    traceback."""
    limit_library_threads()
    parser = build_parser()
    args = parser.parse_args(argv)
    with warnings.catch_warnings():
        warnings.showwarning = _show_warning(args.command)
        try:
            return int(args._run(args) or 0)
        except RolomaError as exc:
            _report(args, "error", exc)
            return EXIT_BAD_INPUT
        except OSError as exc:  # a file that cannot be read or written
            _report(args, "error", exc)
            return EXIT_BAD_INPUT
        except KeyboardInterrupt:
            print(f"roloma {args.command}: interrupted", file=sys.stderr)
            return EXIT_INTERRUPTED
        except Exception as exc:  # noqa: BLE001 - the last line of defence: one line, not a traceback
            _report(args, f"internal error ({type(exc).__name__})", exc)
            return EXIT_BUG


if __name__ == "__main__":
    sys.exit(main())

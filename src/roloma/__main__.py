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
from collections.abc import Sequence

from . import commands
from .errors import RolomaError

# IPOPT's sparse solver (MUMPS) and its BLAS run on small dense blocks: threads only spin and
# contend for the cores (measured: wall time halved on the hind-foot-lift task).
SINGLE_THREADED_LIBRARIES = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS")


def limit_library_threads() -> None:
    """Run OpenMP and OpenBLAS on one thread unless the user set a count.

    Done here, in the program, and not on ``import roloma``: a library must not change the
    environment of the process that imports it (a script may run its own BLAS-heavy code).
    It must happen before CasADi, NumPy's BLAS or IPOPT load, because those read the
    variables once when their shared libraries start; the command modules keep their heavy
    imports inside ``run``, so nothing heavy is loaded before :func:`main` calls this. Child
    processes (batch workers of a local cluster) inherit the setting.
    """
    for var in SINGLE_THREADED_LIBRARIES:
        os.environ.setdefault(var, "1")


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
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for mod in _command_modules():
        p = sub.add_parser(mod.NAME, help=mod.HELP, description=mod.HELP)
        mod.add_arguments(p)
        p.set_defaults(_run=mod.run)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run ``roloma <command> ...``; returns the exit code (2 on a :class:`RolomaError`)."""
    limit_library_threads()
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args._run(args) or 0)
    except RolomaError as exc:
        print(f"roloma {args.command}: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())

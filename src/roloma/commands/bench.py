"""``roloma bench``: benchmarks, one section each (``--blocks``, ...); all sections by default.

A section is a :class:`Section` in :data:`SECTIONS`: its flag, a ``run(args) -> dict`` that
returns a JSON-serializable result and a ``format(result) -> str``. To add one (e.g. the
full NLP benchmarks), append a Section and, if it needs options, add them in
:func:`add_arguments`; ``run`` stays as it is. With ``--json FILE`` the results of the
sections that ran are written, atomically, as ``{"sections": {name: result}}``.
"""

from __future__ import annotations

import argparse
import json
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

NAME = "bench"
HELP = "benchmarks: building blocks (ID and its Jacobian: CasADi VM, compiled C, Pinocchio)"


@dataclass(frozen=True)
class Section:
    """One benchmark section of ``roloma bench``."""

    name: str  # flag ``--<name>`` and key in the JSON output
    help: str
    run: Callable[[argparse.Namespace], dict[str, Any]]
    format: Callable[[dict[str, Any]], str]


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


SECTIONS: tuple[Section, ...] = (
    Section(
        name="blocks",
        help="inverse dynamics and its full Jacobian: CasADi VM vs compiled C vs Pinocchio",
        run=_run_blocks,
        format=_format_blocks,
    ),
)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    group = parser.add_argument_group("sections (default: all)")
    for section in SECTIONS:
        group.add_argument(f"--{section.name}", action="store_true", help=section.help)
    parser.add_argument("--robot", default="anymal_kinova", help="registry name of the robot")
    parser.add_argument("--repeats", type=int, default=200, help="timing samples (the median is reported)")
    parser.add_argument("--json", type=Path, metavar="FILE", help="also write the results as JSON")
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
    return chosen or list(SECTIONS)


def run(args: argparse.Namespace) -> int:
    from ..errors import RolomaError

    if args.repeats < 1:
        raise RolomaError(f"--repeats must be at least 1, got {args.repeats}")
    if args.batch < 1:
        raise RolomaError(f"--batch must be at least 1, got {args.batch}")
    results: dict[str, dict[str, Any]] = {}
    for section in selected_sections(args):
        results[section.name] = section.run(args)
        print(section.format(results[section.name]), flush=True)
    if args.json is not None:
        from ..trajectory import atomic_write

        text = json.dumps({"sections": results}, indent=2) + "\n"
        atomic_write(args.json, lambda tmp: tmp.write_text(text))
        print(f"wrote {args.json}")
    return 0

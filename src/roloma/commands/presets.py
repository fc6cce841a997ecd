"""``roloma presets [NAME]``: the task presets and their parameters (defaults and units).

A preset's parameters go in a task file's ``[params]`` table (``preset = "wheel"``, then
``[params]`` ``radius_m = 0.2``); the list is read from the preset functions.
"""

from __future__ import annotations

import argparse

from ._output import Printer, add_json_argument

NAME = "presets"
HELP = "list the task presets, or one preset's parameters with defaults and units"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("name", nargs="?", default=None, help="a preset (default: every preset)")
    add_json_argument(parser)


def run(args: argparse.Namespace) -> int:
    from ..task import PRESETS
    from ..task.catalog import format_preset, preset_parameters, preset_summary

    names = [args.name] if args.name else list(PRESETS)
    printer = Printer(args)
    blocks = [format_preset(n) for n in names]  # an unknown name raises, listing the presets
    printer.say("\n\n".join(blocks))
    if not args.name:
        printer.say('\nin a task file: preset = "<name>", then a [params] table with any of these')
    printer.emit({"presets": {
        n: {"summary": preset_summary(n),
            "parameters": [{"name": p.name, "default": p.default, "unit": p.unit} for p in preset_parameters(n)]}
        for n in names}})
    return 0

"""The output options every command shares: ``--json`` (a summary on stdout) and ``--quiet``.

With ``--json`` a command prints one JSON object on stdout and nothing else there (progress
and warnings go to stderr), so ``roloma plan wheel --json | jq .solver.iterations`` works.
With ``--quiet`` it prints no progress (bars, stage lines); the results and the files it wrote
are still printed.
"""

from __future__ import annotations

import argparse
import json
import sys
from typing import Any


def add_json_argument(parser: argparse.ArgumentParser) -> None:
    """``--json``: print a JSON summary on stdout instead of the text."""
    parser.add_argument("--json", action="store_true",
                        help="print a JSON summary on stdout instead of the text (progress goes to stderr)")


def add_quiet_argument(parser: argparse.ArgumentParser) -> None:
    """``--quiet``: no progress bars or stage lines."""
    parser.add_argument("--quiet", action="store_true",
                        help="no progress bars or stage lines (results and files written are still printed)")


class Printer:
    """Prints a command's text as ``--json`` and ``--quiet`` say.

    ``say`` is the report (tables, summaries) and ``wrote`` a file written, both silent under
    ``--json`` (the files are collected in ``files`` for the JSON); ``stage`` is a progress
    line, silent under ``--quiet`` and on stderr under ``--json``.
    """

    def __init__(self, args: argparse.Namespace) -> None:
        self.json = bool(getattr(args, "json", False))
        self.quiet = bool(getattr(args, "quiet", False))
        self.files: dict[str, str] = {}

    @property
    def progress(self) -> bool:
        """Whether progress bars and stage lines are shown (on stderr; off with ``--quiet``)."""
        return not self.quiet

    def say(self, text: str) -> None:
        if not self.json:
            print(text)

    def stage(self, text: str) -> None:
        """A progress line (stderr under ``--json`` so stdout stays JSON)."""
        if self.progress:
            print(text, file=sys.stderr if self.json else sys.stdout, flush=True)

    def wrote(self, label: str, path: Any, text: str | None = None) -> None:
        self.files[label] = str(path)
        if not self.json:
            print(text or f"wrote {path}")

    def emit(self, payload: dict[str, Any]) -> None:
        """Print ``payload`` (with ``files``) as JSON on stdout, under ``--json`` only."""
        if self.json:
            payload = {**payload, "files": self.files}
            print(json.dumps(strict_json(payload), indent=1, allow_nan=False))


def strict_json(obj: Any) -> Any:
    """``obj`` with NumPy scalars and arrays as Python values and NaN or infinite floats as
    None (strict JSON has no NaN)."""
    import math

    import numpy as np

    if isinstance(obj, dict):
        return {str(k): strict_json(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [strict_json(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return strict_json(obj.tolist())
    if isinstance(obj, np.generic):
        obj = obj.item()
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    return obj

"""Progress of the one-time compile of a problem's derivative functions to C (both solvers'
set-up)."""

from __future__ import annotations

import sys
import time
from typing import Any


class CompileProgress:
    """Progress lines (stderr) of the one-time compile of a problem's functions to C: a line
    when the first cache miss starts, one per function, the total at the end (:meth:`done`).
    The ``on_compile`` hook of a :class:`~roloma.codegen.Compiler` (called one at a time, also
    when the compilers run side by side)."""

    def __init__(self, label: str) -> None:
        self.label, self.count, self.start_s = label, 0, 0.0

    def __call__(self, name: str, folder: Any) -> None:
        if self.count == 0:
            self.start_s = time.perf_counter()
            print(f"{self.label}: compiling its derivative functions to C, once per machine; cached in {folder}",
                  file=sys.stderr, flush=True)
        self.count += 1
        print(f"  compiling {name} ({self.count}, {time.perf_counter() - self.start_s:.0f} s so far)",
              file=sys.stderr, flush=True)

    def done(self) -> None:
        if self.count:
            print(f"{self.label}: compiled {self.count} functions in {time.perf_counter() - self.start_s:.1f} s; "
                  "later runs load them", file=sys.stderr, flush=True)

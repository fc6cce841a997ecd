"""A stalled solve, told from its iterates while it runs (:class:`StallWatch`).

When a fallback can follow (:mod:`roloma.solve.fallback`), the first attempt at a warm-started
Problem 3 (IPOPT's defaults) is stopped as soon as it shows one of the three ways it stalled
on the convergence matrix, instead of running to its share of the iteration limit (250); the
next configuration (IPOPT with the warm-start barrier cap) then starts earlier. The rules read
only what IPOPT's iteration callback sees (the objective, the rows' values and multipliers),
each over the iterates since the start:

* ``multipliers``: the largest row multiplier ``max |lam_g|`` above :data:`MAX_ROW_MULTIPLIER`.
  The barrier ran away from the objective's scale (the mu rise of docs/perf-notes.md, session
  2026-12-16 b) and the multipliers of the dynamics rows blew up.
* ``infeasible``: the rows' largest violation stayed above :data:`INFEASIBLE_FLOOR` for
  :data:`WINDOW` iterations in a row.
* ``flat``: the objective moved less than :data:`FLAT_RELATIVE` (relative to ``max(1, |f|)``)
  over :data:`WINDOW` iterations while the rows stayed violated by more than
  :data:`FLAT_MIN_VIOLATION` (the optimum's value is reached; its feasibility is not).

Measured on the first attempts of the whole matrix (docs/perf-notes.md, session 2026-12-16 f):
the converging cells reach at most ``max |lam_g|`` 4.4e5, a 50-iteration violation floor of
0.18 and a smallest 50-iteration objective range of 4.3e-4; the stalls that the rules catch
reach 1e8-3e10, 1.2-25 and 6.9e-8.

The Riccati interior point's watch (:func:`riccati_watch`) leaves the ``flat`` rule out. Its
margin was measured on IPOPT's attempts, and a Riccati solve crosses it and converges: pick_up
at 10 Hz without the acceleration cost sat at -54.8295 for 50 iterations (a range of 8.1e-6,
the rows violated by 2e-3 and more), and the rule stopped it at iteration 150. Let run, its
restoration phase left that point, and it converged at iteration 249 to -54.8519. Over nine
starts of that cell (rounding-sized perturbations of its Problem 1 plan) with the fallback,
without the rule six first attempts converge in 174-249 iterations. The other three (one at
its 250-iteration share, two in a restoration failure) converge with the second Riccati
attempt, the whole cell in 342-423 iterations. With the rule 4 of the 9 were certified, and
the matrix lost that cell (docs/solver.md, session 2026-12-18 h). On the convergence matrix,
no other Riccati attempt ever reached the rule.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass

#: The solver status of a solve a :class:`StallWatch` stopped (IPOPT's and the Riccati
#: interior point's).
STALLED = "Stalled"
#: ``multipliers``: the largest row multiplier a converging first attempt reached is 4.4e5 [-].
MAX_ROW_MULTIPLIER = 1e7
#: ``infeasible`` and ``flat``: the window [iterations].
WINDOW = 50
#: ``infeasible``: the violation floor over the window (constraint rows' units, mostly N, N m, m).
INFEASIBLE_FLOOR = 1.0
#: ``flat``: the objective's range over the window, relative to ``max(1, |f|)`` [-].
FLAT_RELATIVE = 1e-5
#: ``flat``: ... while every iterate of the window violates the rows by more than this.
FLAT_MIN_VIOLATION = 1e-6


@dataclass
class StallWatch:
    """Feed it every iterate (:meth:`update`); it returns why the solve stalled, or None."""

    max_row_multiplier: float = MAX_ROW_MULTIPLIER
    window: int = WINDOW
    infeasible_floor: float = INFEASIBLE_FLOOR
    flat_relative: float = FLAT_RELATIVE
    flat_min_violation: float = FLAT_MIN_VIOLATION
    #: Whether the ``flat`` rule applies (the Riccati solver's watch: False).
    flat: bool = True

    def __post_init__(self) -> None:
        self.iteration = -1
        self._f: deque[float] = deque(maxlen=self.window + 1)
        self._violation: deque[float] = deque(maxlen=self.window + 1)
        self.reason: str | None = None

    def update(self, objective: float, violation: float, max_row_multiplier: float) -> str | None:
        """Take the next iterate (its objective, largest row violation and largest row
        multiplier); the stall's reason once one rule fired (and from then on), else None."""
        self.iteration += 1
        if self.reason is not None:
            return self.reason
        self._f.append(objective)
        self._violation.append(violation)
        if max_row_multiplier > self.max_row_multiplier:
            self.reason = (f"stalled: the largest row multiplier is {max_row_multiplier:.1e} "
                           f"(> {self.max_row_multiplier:.0e}) at iteration {self.iteration}")
        elif len(self._f) > self.window:
            floor = min(self._violation)
            spread = (max(self._f) - min(self._f)) / max(1.0, abs(objective))
            if floor > self.infeasible_floor:
                self.reason = (f"stalled: the rows stayed violated by more than {floor:.2g} for "
                               f"{self.window} iterations (iteration {self.iteration})")
            elif self.flat and spread < self.flat_relative and floor > self.flat_min_violation:
                self.reason = (f"stalled: the objective moved by {spread:.1e} (relative) in {self.window} "
                               f"iterations with the rows violated by at least {floor:.1e} (iteration {self.iteration})")
        return self.reason


def riccati_watch() -> StallWatch:
    """The Riccati interior point's watch: the ``multipliers`` and ``infeasible`` rules, not the
    ``flat`` one (the module's text says why)."""
    return StallWatch(flat=False)

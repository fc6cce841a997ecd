"""Knot-by-knot progress of ``roloma analyze``: the SOCP loop run in windows of knots.

:func:`roloma.suf.analyze_trajectory` solves every knot independently (knot ``k`` reads only
``q_k``, ``tau_k``, ``lambda_k`` and the stance flags of knot ``k``) and has no progress hook,
so :func:`analyze_with_progress` calls it on consecutive windows of knots (sub-trajectories
that share the knots' data) and joins the results: the numbers are those of one call (tested
in ``tests/test_cli_json_analyze_progress.py``). A line ``analyze: K / N knots ...`` goes out through
``stage`` once the analysis has run for :data:`QUIET_FOR_S` and then at most every
:data:`EVERY_S`, so short analyses print nothing extra.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import fields, replace

import numpy as np

from ..robot import Robot
from ..suf import SufAnalysis
from ..suf.results import FrameSuf
from ..trajectory import Trajectory

#: Windows the knots are split into (each at least :data:`MIN_WINDOW_KNOTS` knots).
WINDOWS = 20
MIN_WINDOW_KNOTS = 8
#: No progress line before the analysis has run this long [s]; then one at most every EVERY_S [s].
QUIET_FOR_S = 5.0
EVERY_S = 5.0


def knot_window(traj: Trajectory, first: int, stop: int) -> Trajectory:
    """The intervals ``first .. stop - 1`` of ``traj`` as a trajectory of ``stop - first + 1``
    knots (the same data; no extras)."""
    return replace(traj, t=traj.t[first:stop + 1], q=traj.q[first:stop + 1], v=traj.v[first:stop + 1],
                   tau=traj.tau[first:stop], contact_forces=traj.contact_forces[first:stop],
                   contact_schedule=traj.contact_schedule[first:stop + 1], hand_force=traj.hand_force[first:stop],
                   extras={})


def join_analyses(parts: list[SufAnalysis], wall_s: float) -> SufAnalysis:
    """One analysis from those of consecutive windows: every per-knot array concatenated,
    timings summed (``total``: ``wall_s``)."""
    first = parts[0]
    frames = {}
    for name in first.frames:
        values = {}
        for f in fields(FrameSuf):
            pieces = [getattr(p.frames[name], f.name) for p in parts]
            values[f.name] = pieces[0] if f.name == "frame" or pieces[0] is None else np.concatenate(pieces)
        frames[name] = FrameSuf(**values)
    legs = {foot: np.concatenate([p.leg_faults[foot] for p in parts]) for foot in first.leg_faults}
    timings = {key: float(sum(p.timings_s.get(key, 0.0) for p in parts)) for key in first.timings_s}
    timings["total"] = wall_s
    return replace(first, frames=frames, leg_faults=legs, timings_s=timings)


def analyze_with_progress(robot: Robot, traj: Trajectory, stage: Callable[[str], None] | None,
                          **options: object) -> SufAnalysis:
    """:func:`roloma.suf.analyze_trajectory` (``options`` passed on) with knot progress lines
    to ``stage`` (None: one call, no lines). ``threads`` defaults to what one call on the
    whole trajectory would use."""
    from ..suf import analyze_trajectory
    from ..suf.analysis import default_threads

    n = traj.n_knots - 1
    if stage is None or n < 2 * MIN_WINDOW_KNOTS:
        return analyze_trajectory(robot, traj, **options)
    if options.get("threads") is None:
        options["threads"] = default_threads(n)
    edges = np.linspace(0, n, min(WINDOWS, n // MIN_WINDOW_KNOTS) + 1).round().astype(int)
    start = last = time.perf_counter()
    parts = []
    for first, stop in zip(edges[:-1], edges[1:]):
        parts.append(analyze_trajectory(robot, knot_window(traj, int(first), int(stop)), **options))
        now = time.perf_counter()
        if now - start >= QUIET_FOR_S and (now - last >= EVERY_S or stop == n):
            left = (now - start) * (n - stop) / stop
            stage(f"analyze: {stop} / {n} knots ({100 * stop / n:.0f} %), {now - start:.1f} s"
                  + (f", about {left:.0f} s left" if stop < n else ""))
            last = now
    return join_analyses(parts, time.perf_counter() - start)

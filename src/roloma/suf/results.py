"""Results of a trajectory's SUF analysis, their file layout and their summary table.

File layout (groups added to a trajectory file, see :mod:`roloma.trajectory`), N intervals:

===============================  ==============  =============================================
dataset                          shape           meaning
===============================  ==============  =============================================
``suf/<frame>/rho``              (N,)            SUF [N], the paper's linear-decision-rule
                                                 bound (NLP Problem 2); NaN where it failed
``suf/<frame>/status``           (N,) str        solver status per knot (``Solved``, ...)
``suf/<frame>/limiting``         (N,) str        cone with the largest dual at the optimum
``suf/<frame>/K_lambda``         (N, 3 nf, 3)    gain ``K_lambda = Kb_lambda / rho`` [N/N]:
                                                 ``lambda + K_lambda f``; zero swing rows
``suf/<frame>/exact``            (N,)            exact worst-case force [N], certified lower
                                                 bound (only with ``exact=True``)
``suf/<frame>/exact_upper``      (N,)            its upper bound (gap <= the tolerance)
``suf/leg_fault/<foot>/rho``     (N,)            SUF at the first frame with that foot's gain
                                                 rows forced to zero
===============================  ==============  =============================================
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray


@dataclass
class FrameSuf:
    """The SUF at one frame over a trajectory's N intervals (knot k uses stance flags k).

    Attributes:
        frame: Frame name.
        rho: (N,) SUF [N] (NaN where not solved).
        status: (N,) solver status strings.
        limiting: (N,) limiting cone names ("" where not solved).
        limiting_dual: (N,) their duals ``d rho / d margin``.
        Kb_lambda: (N, 3 n_feet, 3) scaled foot-force gains [N].
        Kb_tau: (N, n_j, 3) scaled torque gains [N m].
        exact, exact_upper: (N,) bracket of the exact worst-case force [N], or None.
        exact_status: (N,) status of the exact computation, or None.
    """

    frame: str
    rho: NDArray[np.float64]
    status: NDArray[np.object_]
    limiting: NDArray[np.object_]
    limiting_dual: NDArray[np.float64]
    Kb_lambda: NDArray[np.float64]
    Kb_tau: NDArray[np.float64]
    exact: NDArray[np.float64] | None = None
    exact_upper: NDArray[np.float64] | None = None
    exact_status: NDArray[np.object_] | None = None

    @property
    def failed(self) -> NDArray[np.int_]:
        """Knots where the SOCP did not solve."""
        return np.flatnonzero(~np.isfinite(self.rho))

    @property
    def K_lambda(self) -> NDArray[np.float64]:
        """Unscaled gains ``Kb_lambda / rho`` [N/N]; NaN where ``rho`` is ~0 or failed."""
        rho = np.where(np.isfinite(self.rho) & (self.rho > 1e-9), self.rho, np.nan)
        return self.Kb_lambda / rho[:, None, None]


def suf_stats(values: NDArray[np.float64]) -> dict[str, float | int | None]:
    """``min_N``, ``mean_N``, ``max_N`` of the finite values and ``min_knot`` (the index of the
    minimum); None for each if no value is finite (a failed or skipped analysis)."""
    arr = np.asarray(values, dtype=float)
    ok = np.isfinite(arr)
    if not ok.any():
        return {"min_N": None, "mean_N": None, "max_N": None, "min_knot": None}
    return {"min_N": float(arr[ok].min()), "mean_N": float(arr[ok].mean()), "max_N": float(arr[ok].max()),
            "min_knot": int(np.flatnonzero(ok)[np.argmin(arr[ok])])}


@dataclass
class SufAnalysis:
    """The SUF analysis of a trajectory.

    Attributes:
        frames: Frame name -> :class:`FrameSuf`.
        leg_faults: Foot -> (N,) SUF [N] with that foot's gains forced to zero (empty if not
            asked); computed at ``leg_fault_frame``.
        leg_fault_frame: The frame of the leg-fault analysis (the first frame).
        timings_s: Times [s]: ``total`` is wall time; ``jacobians``, ``socp``, ``leg_faults``
            and ``exact`` are summed over the workers (with two threads or processes they add
            up to more than ``total``).
        processes: Worker processes used.
        threads: Threads used (in one process).
    """

    frames: dict[str, FrameSuf]
    leg_faults: dict[str, NDArray[np.float64]] = field(default_factory=dict)
    leg_fault_frame: str | None = None
    timings_s: dict[str, float] = field(default_factory=dict)
    processes: int = 1
    threads: int = 1

    @property
    def n_intervals(self) -> int:
        return int(next(iter(self.frames.values())).rho.shape[0])

    def leg_importance(self) -> list[tuple[str, float]]:
        """``(foot, mean SUF drop [N])`` sorted with the leg that matters most first."""
        if not self.leg_faults:
            return []
        base = self.frames[self.leg_fault_frame].rho
        drops = [(foot, float(np.nanmean(base - rho))) for foot, rho in self.leg_faults.items()]
        return sorted(drops, key=lambda item: -item[1])

    def to_extras(self) -> dict[str, NDArray]:
        """Datasets for :attr:`roloma.trajectory.Trajectory.extras` (layout: module docstring)."""
        import h5py

        text = h5py.string_dtype()
        out: dict[str, NDArray] = {}
        for name, fs in self.frames.items():
            root = f"suf/{name}"
            out[f"{root}/rho"] = fs.rho
            out[f"{root}/status"] = np.array(list(fs.status), dtype=text)
            out[f"{root}/limiting"] = np.array(list(fs.limiting), dtype=text)
            out[f"{root}/K_lambda"] = fs.K_lambda
            if fs.exact is not None:
                out[f"{root}/exact"] = fs.exact
                out[f"{root}/exact_upper"] = fs.exact_upper
        for foot, rho in self.leg_faults.items():
            out[f"suf/leg_fault/{foot}/rho"] = rho
        return out

    def summary(self) -> dict:
        """A JSON-ready summary: per frame the SUF's min/mean/max [N], the knot of the minimum
        and its limiting constraint, the failed knots, the exact bracket's statistics; the
        leg faults' mean SUF drop [N]; timings [s] (``roloma analyze --json``)."""
        frames = {}
        for name, fs in self.frames.items():
            stats = suf_stats(fs.rho)
            knot = stats["min_knot"]
            frames[name] = {
                "rho": stats,
                "limiting_at_min": None if knot is None else str(fs.limiting[knot]),
                "failed_knots": [int(k) for k in fs.failed],
                "exact": None if fs.exact is None else suf_stats(fs.exact),
            }
        return {
            "n_intervals": self.n_intervals,
            "frames": frames,
            "leg_fault_frame": self.leg_fault_frame,
            "leg_fault_mean_drop_N": dict(self.leg_importance()),
            "timings_s": dict(self.timings_s),
            "processes": self.processes,
            "threads": self.threads,
        }

    def format_table(self) -> str:
        """Min/mean/max SUF per frame, the knot and constraint that limit it, and timings."""
        lines = [
            f"{'frame':<26} {'min [N]':>9} {'mean [N]':>9} {'max [N]':>9} {'at knot':>8}  "
            f"{'limiting constraint':<32} {'failed':>6}"
        ]
        for name, fs in self.frames.items():
            ok = np.isfinite(fs.rho)
            if ok.any():
                k = int(np.nanargmin(fs.rho))
                lines.append(
                    f"{name:<26} {np.nanmin(fs.rho):>9.2f} {np.nanmean(fs.rho):>9.2f} "
                    f"{np.nanmax(fs.rho):>9.2f} {k:>8d}  {fs.limiting[k]:<32} {len(fs.failed):>6d}"
                )
            else:
                lines.append(f"{name:<26} {'-':>9} {'-':>9} {'-':>9} {'-':>8}  {'-':<32} {len(fs.failed):>6d}")
            if fs.exact is not None and np.isfinite(fs.exact).any():
                lines.append(
                    f"{'  exact (worst case)':<26} {np.nanmin(fs.exact):>9.2f} {np.nanmean(fs.exact):>9.2f} "
                    f"{np.nanmax(fs.exact):>9.2f} {int(np.nanargmin(fs.exact)):>8d}"
                )
            for k in fs.failed[:5]:
                lines.append(f"  knot {k}: {fs.status[k]}")
        for foot, drop in self.leg_importance():
            lines.append(f"leg fault {foot:<16} mean SUF drop {drop:8.2f} N (at {self.leg_fault_frame})")
        if self.leg_faults:
            lines.append(f"leg that matters most: {self.leg_importance()[0][0]}")
        t = self.timings_s
        lines.append(
            f"time: {t.get('total', 0.0):.3f} s for {self.n_intervals} knots x {len(self.frames)} frame(s) "
            f"({1e3 * t.get('socp', 0.0) / max(1, self.n_intervals * len(self.frames)):.3f} ms per SOCP, "
            f"{self.processes} process(es), {self.threads} thread(s))"
            + "".join(f", {key} {val:.3f} s" for key, val in t.items() if key not in ("total",))
        )
        return "\n".join(lines)

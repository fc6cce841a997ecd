"""Experiments of the paper built from :func:`~roloma.planning.pipeline.plan`: baseline (Problem 1)
vs proposed (Problem 3) on one task (Section V-C, :func:`compare`), and the three versions of
the foot-location experiment (Section VI, :func:`foot_experiment`)."""

from __future__ import annotations

import json
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from importlib import resources

import numpy as np
from numpy.typing import NDArray

from ..robot import Robot, load_robot
from ..suf import SufAnalysis, analyze_trajectory
from ..symbolic import SymbolicDynamics
from ..task import Task
from .options import PlanOptions
from .pipeline import plan, suf_frames
from .result import PlanResult

#: The two plans of a comparison, in order.
COMPARED = ("baseline", "proposed")


def paper_tables() -> dict:
    """The paper's Tables I and II and SUF figures (package data)."""
    return json.loads(resources.files("roloma").joinpath("paper_tables.json").read_text())


@dataclass
class Comparison:
    """Both plans and their SUF per interval [N]: ``rho`` (the paper's bound) and ``exact``,
    by plan name, at the first of ``frames``.

    Attributes:
        frames: The SUF frames of the plan (Problem 3's, :func:`~roloma.planning.pipeline.suf_frames`),
            all analysed in ``analyses``; empty: the hand alone (a comparison built by hand).
    """

    task: Task
    baseline: PlanResult
    proposed: PlanResult
    rho: dict[str, np.ndarray]
    exact: dict[str, np.ndarray]
    analyses: dict[str, SufAnalysis | None] = field(default_factory=dict)
    frames: tuple[str, ...] = ()

    def frame_suf(self, frame: str) -> tuple[dict[str, np.ndarray], dict[str, np.ndarray]]:
        """``(rho, exact)`` [N] per interval at ``frame`` (one of ``frames``), by plan name;
        NaN for a plan that failed or a value not computed."""
        if not self.frames or frame == self.frames[0]:
            return self.rho, self.exact
        rho, exact = {}, {}
        for name, res in zip(COMPARED, (self.baseline, self.proposed)):
            analysis = self.analyses.get(name)
            nan = np.full(res.trajectory.t.shape[0] - 1, np.nan)
            fs = analysis.frames[frame] if analysis is not None else None
            rho[name] = fs.rho if fs is not None else nan
            exact[name] = fs.exact if fs is not None and fs.exact is not None else nan
        return rho, exact

    @property
    def mean_increase_percent(self) -> float:
        """Mean SUF of the proposed plan over the baseline's at the first SUF frame, in percent;
        NaN unless both plans succeeded and have a finite SUF."""
        return _mean_increase_percent(self.rho)

    def format_table(self) -> str:
        """One row per plan (status, iterations, solve time, certificate, SUF min/mean/max [N],
        exact min/mean [N], the paper's value); a plan that failed is one line
        ``no <name> plan: <reason>``, with no SUF figures. With several SUF ``frames``, one row
        per plan and frame, and the mean SUF increase at each frame."""
        if len(self.frames) > 1:
            return self._format_frames_table()
        paper = paper_tables()["suf_newton"].get(self.task.name, {})
        lines = [f"task {self.task.name} at {self.task.rate_hz:g} Hz: baseline (Problem 1) vs proposed (Problem 3)",
                 f"  {'':<10} {'status':<22} {'iter':>5} {'solve [s]':>9} {'cert':>5}  "
                 f"{'rho min/mean/max [N]':>24}  {'exact min/mean [N]':>19}  paper rho [N]"]
        for name, res in zip(COMPARED, (self.baseline, self.proposed)):
            r, e = _finite(self.rho[name]), self.exact[name]
            if not res.success or r.size == 0:
                lines.append(f"  no {name} plan: {res.failure_reason() if not res.success else 'no SUF computed'}")
                continue
            pr = paper.get(name)
            lines.append(
                f"  {name:<10} {res.solution.solver_status[:22]:<22} {res.solution.iterations:>5} "
                f"{res.solution.solve_time_s:>9.2f} {'pass' if res.certificate.passed else 'FAIL':>5}  "
                f"{r.min():>7.1f} {r.mean():>7.1f} {r.max():>7.1f}  "
                f"{_min_mean(e)}  {pr if pr else '-'}"
            )
        increase = self.mean_increase_percent
        if np.isfinite(increase):
            below = int(np.sum(self.rho["proposed"] < self.rho["baseline"] - 1e-6))
            paper_inc = paper.get("mean_increase_percent")
            lines.append(f"  mean SUF increase: {increase:+.1f} % (paper: "
                         f"{f'+{paper_inc} %' if paper_inc else '-'}); knots where proposed < baseline: {below}")
        return "\n".join(lines)

    def _format_frames_table(self) -> str:
        """:meth:`format_table` with a frame column (the paper's values on the hand's rows)."""
        paper = paper_tables()["suf_newton"].get(self.task.name, {})
        hand, width = self.proposed.trajectory.hand_frame, max(len(f) for f in self.frames)
        sufs = {frame: self.frame_suf(frame) for frame in self.frames}
        lines = [f"task {self.task.name} at {self.task.rate_hz:g} Hz: baseline (Problem 1) vs proposed (Problem 3), "
                 f"SUF at {len(self.frames)} frames",
                 f"  {'':<10} {'status':<22} {'iter':>5} {'solve [s]':>9} {'cert':>5}  {'frame':<{width}}  "
                 f"{'rho min/mean/max [N]':>23}  {'exact min/mean [N]':>18}  paper rho [N]"]
        for name, res in zip(COMPARED, (self.baseline, self.proposed)):
            if not res.success or all(_finite(rho[name]).size == 0 for rho, _ in sufs.values()):
                lines.append(f"  no {name} plan: {res.failure_reason() if not res.success else 'no SUF computed'}")
                continue
            cells = (f"{name:<10} {res.solution.solver_status[:22]:<22} {res.solution.iterations:>5} "
                     f"{res.solution.solve_time_s:>9.2f} {'pass' if res.certificate.passed else 'FAIL':>5}")
            for k, (frame, (rho, exact)) in enumerate(sufs.items()):
                pr = paper.get(name) if frame == hand else None
                lines.append(f"  {cells if k == 0 else ' ' * len(cells)}  {frame:<{width}}  "
                             f"{_min_mean_max(rho[name])}  {_min_mean(exact[name])}  {pr if pr else '-'}")
        for frame, (rho, _) in sufs.items():
            increase = _mean_increase_percent(rho)
            if np.isfinite(increase):
                below = int(np.sum(rho["proposed"] < rho["baseline"] - 1e-6))
                paper_inc = paper.get("mean_increase_percent") if frame == hand else None
                lines.append(f"  mean SUF increase at {frame}: {increase:+.1f} % (paper: "
                             f"{f'+{paper_inc} %' if paper_inc else '-'}); knots where proposed < baseline: {below}")
        return "\n".join(lines)

    def as_summary(self) -> dict:
        """A JSON-ready summary (``roloma compare --json``): each plan's summary
        (:meth:`PlanResult.as_summary`) with its SUF and exact statistics [N], and the mean SUF
        increase [%] (None unless both plans succeeded), at the first SUF frame. Each plan's
        ``suf_frames`` has the SUF at every analysed frame; with several ``frames``, each plan
        also has ``exact_frames`` (the exact statistics by frame) and the summary ``frames``
        (each frame's mean SUF increase)."""
        from ..suf.results import suf_stats

        def or_none(value: float) -> float | None:
            return value if np.isfinite(value) else None

        sufs = {frame: self.frame_suf(frame) for frame in self.frames} if len(self.frames) > 1 else {}
        plans = {}
        for name, res in zip(COMPARED, (self.baseline, self.proposed)):
            plans[name] = res.as_summary()
            plans[name]["suf"] = suf_stats(self.rho[name])
            plans[name]["exact"] = suf_stats(self.exact[name])
            if sufs:
                plans[name]["exact_frames"] = {frame: suf_stats(exact[name]) for frame, (_, exact) in sufs.items()}
        summary = {"task": self.task.name, "rate_hz": self.task.rate_hz, "plans": plans,
                   "mean_increase_percent": or_none(self.mean_increase_percent)}
        if sufs:
            summary["frames"] = {frame: {"mean_increase_percent": or_none(_mean_increase_percent(rho))}
                                 for frame, (rho, _) in sufs.items()}
        return summary


def _finite(values: np.ndarray) -> np.ndarray:
    """The finite entries of ``values`` (a flat float array; empty if none)."""
    arr = np.asarray(values, dtype=float).ravel()
    return arr[np.isfinite(arr)]


def _mean_increase_percent(rho: dict[str, np.ndarray]) -> float:
    """Mean SUF of the proposed plan over the baseline's [%]; NaN unless both are finite."""
    base, prop = (_finite(rho[name]) for name in COMPARED)
    if base.size == 0 or prop.size == 0 or base.mean() == 0:
        return float("nan")
    return float(100.0 * (prop.mean() / base.mean() - 1.0))


def _min_mean_max(values: np.ndarray) -> str:
    """``min mean max`` [N] of the finite values (as the one-frame table), or dashes if none."""
    finite = _finite(values)
    if finite.size == 0:
        return f"{'-':>7} {'-':>7} {'-':>7}"
    return f"{finite.min():>7.1f} {finite.mean():>7.1f} {finite.max():>7.1f}"


def _min_mean(values: np.ndarray) -> str:
    """``min mean`` of the finite values, or dashes if there are none (not computed)."""
    finite = np.asarray(values, dtype=float)
    finite = finite[np.isfinite(finite)]
    if finite.size == 0:
        return f"{'-':>9} {'-':>8}"
    return f"{finite.min():>9.1f} {finite.mean():>8.1f}"


def compare(task: Task, robot: Robot | None = None, options: PlanOptions | None = None,
            exact: bool = True, leg_faults: bool = False,
            on_plan: Callable[[str, PlanResult], None] | None = None) -> Comparison:
    """Plan ``task`` with the baseline cost and with Problem 3 (``options``, whose ``problem`` is
    ignored; warm-started from the former); analyse both with the per-knot SOCPs (and the exact
    worst-case force, the leg faults) at each of Problem 3's SUF frames (the hand alone by
    default, :func:`~roloma.planning.pipeline.suf_frames`), and store the analysis in each
    trajectory.
    ``on_plan(name, result)`` is called after each plan (for progress); a failed baseline is
    still followed by a (failed) Problem 3 result."""
    options = replace(options or PlanOptions(), problem=3)
    options.check_task(task)  # Problem 3's options, before the baseline is solved
    robot = robot or load_robot(task.robot)
    sym = SymbolicDynamics(robot)
    baseline = plan(replace(task, objective="baseline"), robot, options.baseline(), sym=sym)
    if on_plan is not None:
        on_plan(COMPARED[0], baseline)
    proposed = plan(task, robot, options, sym=sym, baseline=baseline)
    if on_plan is not None:
        on_plan(COMPARED[1], proposed)
    frames = tuple(frame for frame, _ in suf_frames(task, robot, options))
    rho, ex, analyses = {}, {}, {}
    for name, res in zip(COMPARED, (baseline, proposed)):
        n = res.trajectory.t.shape[0] - 1
        if not res.success:
            rho[name] = ex[name] = np.full(n, np.nan)
            analyses[name] = None
            continue
        analysis = analyze_trajectory(robot, res.trajectory, frames=list(frames), exact=exact, leg_faults=leg_faults)
        fs = analysis.frames[frames[0]]
        rho[name] = fs.rho
        ex[name] = fs.exact if fs.exact is not None else np.full(n, np.nan)
        analyses[name] = analysis
        res.trajectory.extras.update(analysis.to_extras())
    return Comparison(task, baseline, proposed, rho, ex, analyses, frames)


@dataclass
class FootExperiment:
    """The three versions of the reach experiment and their SUF per interval [N]."""

    nominal: PlanResult
    baseline: PlanResult
    proposed: PlanResult
    rho: dict[str, NDArray[np.float64]]

    def format(self) -> str:
        lines = ["foot location experiment (paper: nominal 58 N, baseline 57 N, proposed 76 N)"]
        for name in ("nominal", "baseline", "proposed"):
            res, r = getattr(self, name), self.rho[name]
            lines.append(f"  {name:<9} {'success' if res.success else 'FAILURE':<8} {res.solution.iterations:>4} it "
                         f"{res.solution.solve_time_s:7.2f} s  SUF min/mean/max {np.nanmin(r):5.1f} {np.nanmean(r):5.1f} "
                         f"{np.nanmax(r):5.1f} N  (hold: {r[-1]:5.1f} N)")
        return "\n".join(lines)


def foot_experiment(task: Task, robot: Robot, box_m: float = 0.15, options: PlanOptions | None = None,
                    sym: SymbolicDynamics | None = None) -> FootExperiment:
    """Nominal (legs fixed, feasibility), baseline (feet free, minimum torques and forces) and
    proposed (feet free, maximum SUF, Problem 3) plans of ``task``, analysed with the SOCPs.
    ``options``: Problem 3's options (``problem`` and ``fix_legs`` are set here)."""
    sym = sym or SymbolicDynamics(robot)
    options = options or PlanOptions()
    p1 = replace(options.baseline(), fix_legs=False)  # the solver of Problem 3's start
    nominal = plan(replace(task, objective="feasibility", foot_box_m=0.0), robot, replace(p1, fix_legs=True), sym=sym)
    free = replace(task, foot_box_m=box_m)
    baseline = plan(replace(free, objective="baseline"), robot, p1, sym=sym)
    proposed = plan(free, robot, replace(options, problem=3, fix_legs=False), sym=sym, baseline=baseline)
    rho = {}
    for name, res in (("nominal", nominal), ("baseline", baseline), ("proposed", proposed)):
        n = res.trajectory.t.shape[0] - 1
        rho[name] = (analyze_trajectory(robot, res.trajectory).frames[robot.hand].rho if res.success
                     else np.full(n, np.nan))
    return FootExperiment(nominal, baseline, proposed, rho)

"""The closed-loop experiment as one call: plan baseline and robust, play back, push, compare.

:func:`run_sweep` takes, for each task, the baseline plan (Problem 1) and the robust plan
(Problem 3, with the tracking smoothness of :data:`ROBUST_SMOOTHNESS`), for each friction margin
of the settings (``PlanOptions.friction_margin``: planned with ``mu (1 - m)``, simulated on the
task's ``mu``), from ``plans/<task>_<rate>hz[_fm<m>]_<plan>.h5`` under the output folder if
present (re-checked on loading) or planned and saved there; then for each controller and realism setting it plays the plan back
(:func:`~roloma.sim.playback.play_trajectory`) and pushes its weakest knot
(:func:`~roloma.sim.experiment.push_test`). One :class:`SweepRow` per plan, controller and
realism and margin: the playback verdict, the predicted SUF ``rho``, the LP minimum, the empirical
worst-case push, its direction and the ratio. Controllers:

* ``pd``: the paper's feed-forward plus joint PD (``--controller pd``);
* ``rule``: the same tracker with the decision rule's ``K_tau f`` (the push measured at the
  wrist; ``--response decision_rule``); its playback is ``pd``'s, not repeated;
* ``wbc``: the whole-body QP with the momentum observer (``--controller wbc``).

:func:`plot_sweep` draws empirical against predicted, one point per plan and controller.
"""

from __future__ import annotations

import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

from .errors import SimError

#: Controllers of a sweep (see the module docstring).
CONTROLLERS = ("pd", "rule", "wbc")
#: Realism settings of a sweep: the nominal simulation and :meth:`Realism.preset` names.
REALISMS = ("nominal", "mismatch", "sensors", "soft", "all")
#: Problem 3's acceleration cost in the robust plans (``roloma plan --smoothness``).
ROBUST_SMOOTHNESS = 0.01
#: Per-task planning changes: the reach task with its feet free (``--optimize-feet 0.15``).
TASK_FOOT_BOX_M = {"reach": 0.15}
#: The two plans of each task.
PLANS = ("baseline", "robust")


@dataclass(frozen=True)
class SweepSettings:
    """What a sweep runs.

    Attributes:
        tasks: Preset task names.
        controllers: Names from :data:`CONTROLLERS`.
        realisms: Names from :data:`REALISMS`.
        rate_hz: Planning rate [Hz].
        directions: Fibonacci push directions (plus the three horizontal pulls).
        ramp_N_s: Push ramp rate [N/s].
        max_force_N: A push stops without failure at this force [N].
        workers: Worker processes of the pushes.
        friction_margins: Friction margins of the plans (``PlanOptions.friction_margin``, each
            ``0 <= m < 1``): the baseline and the robust plan of a task are planned with the same
            margin (the baseline is Problem 3's first stage, and the pair then differs only in
            the SUF objective); the margin-0 rows are the plans without one.
        reach_margin: Every plan's reach margin (``PlanOptions.reach_margin``; 0: none).
        foot_tilt_deg: Every plan's bound on the stance feet's tilt [deg]
            (``PlanOptions.foot_tilt_deg``; 0: none).
        robot: The robot every task is planned and simulated for: a registry name or a robot file
            (``roloma plan --robot``, resolved by :func:`~roloma.planning.robot_choice.task_and_robot`);
            None: each task's own.
        suf_objective: The robust plan's Problem 3 objective (``PlanOptions.suf_objective``:
            ``"sum"``, the paper's, or ``"min"``, the smallest SUF over the trajectory); plans with
            ``"min"`` are kept under their own names (:func:`plan_tag`).
    """

    tasks: tuple[str, ...] = ("wheel",)
    controllers: tuple[str, ...] = CONTROLLERS
    realisms: tuple[str, ...] = ("nominal",)
    rate_hz: float = 10.0
    directions: int = 8
    ramp_N_s: float = 25.0
    max_force_N: float = 400.0
    workers: int = 2
    friction_margins: tuple[float, ...] = (0.0,)
    reach_margin: float = 0.0
    robot: str | None = None
    suf_objective: str = "sum"
    foot_tilt_deg: float = 0.0

    def __post_init__(self) -> None:
        from ..planning import PlanOptions
        from ..robots import robot_description

        PlanOptions(reach_margin=self.reach_margin, suf_objective=self.suf_objective,
                    foot_tilt_deg=self.foot_tilt_deg)  # their values, before any plan
        if self.robot is not None:
            robot_description(self.robot)  # an unknown name lists the registry's, before any plan
        for name, values, allowed in (("controllers", self.controllers, CONTROLLERS),
                                      ("realisms", self.realisms, REALISMS)):
            bad = [v for v in values if v not in allowed]
            if bad or not values:
                raise SimError(f"{name} must be a non-empty selection of {allowed}, got {list(values)}")
        if not self.tasks:
            raise SimError("a sweep needs at least one task")
        margins = self.friction_margins
        if not margins or len(set(margins)) != len(margins) or not all(0 <= m < 1 for m in margins):
            raise SimError(f"friction_margins must be distinct numbers with 0 <= m < 1, got {list(margins)}")
        if not (self.rate_hz > 0 and self.directions >= 1 and self.workers >= 1):
            raise SimError(f"rate_hz > 0, directions >= 1 and workers >= 1 needed, got {self.rate_hz}, "
                           f"{self.directions}, {self.workers}")


@dataclass
class SweepRow:
    """One plan under one controller and realism setting.

    Attributes:
        task, plan: Task name and ``"baseline"`` / ``"robust"``.
        robot: The robot the plan was made for and simulated on (its file's ``robot``).
        problem: The NLP problem of the plan.
        controller, realism: See :data:`CONTROLLERS`, :data:`REALISMS`.
        friction_margin: The plan's friction margin (``PlanOptions.friction_margin``).
        knot: The knot pushed (the plan's smallest SUF).
        predicted_suf_N: ``rho`` at the knot [N].
        lp_min_N: Smallest directional LP capacity [N].
        empirical_suf_N: Smallest force at failure over the directions [N].
        ratio: ``empirical / predicted``.
        worst_direction, worst_mode, worst_foot: Where and how the weakest push failed.
        playback: The playback's summary (``tracked``, hand and slip maxima [m], failure), or
            None (``rule``: the ``pd`` playback).
    """

    task: str
    plan: str
    problem: int
    controller: str
    realism: str
    knot: int
    predicted_suf_N: float
    lp_min_N: float
    empirical_suf_N: float
    ratio: float
    worst_direction: str
    worst_mode: str
    worst_foot: str
    playback: dict[str, Any] | None = None
    friction_margin: float = 0.0
    robot: str = ""

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


@dataclass
class SweepResult:
    """The rows of a sweep, its settings and where the plans are."""

    settings: SweepSettings
    rows: list[SweepRow] = field(default_factory=list)
    plans: dict[str, str] = field(default_factory=dict)
    wall_s: float = 0.0

    def to_dict(self) -> dict[str, Any]:
        return {"settings": asdict(self.settings), "plans": self.plans, "wall_s": self.wall_s,
                "rows": [r.to_dict() for r in self.rows]}

    def table(self) -> str:
        """One line per row (the task as ``task@robot`` when the sweep names a robot)."""
        head = (f"{'task':<10} {'plan':<9} {'margin':>6} {'controller':<10} {'realism':<9} {'rho [N]':>8} {'LP [N]':>8} "
                f"{'sim [N]':>8} {'ratio':>6}  playback; worst push")
        lines = [head, "-" * len(head)]
        for r in self.rows:
            pb = "-" if r.playback is None else ("tracked" if r.playback["tracked"] else "FAILED")
            task = r.task if self.settings.robot is None else f"{r.task}@{r.robot}"
            lines.append(f"{task:<10} {r.plan:<9} {r.friction_margin:6.2f} {r.controller:<10} {r.realism:<9} "
                         f"{r.predicted_suf_N:8.1f} "
                         f"{r.lp_min_N:8.1f} {r.empirical_suf_N:8.1f} {r.ratio:6.2f}  {pb}; {r.worst_direction} -> "
                         f"{r.worst_mode} {r.worst_foot}")
        return "\n".join(lines)


def plan_tag(task_name: str, rate_hz: float, friction_margin: float = 0.0, reach_margin: float = 0.0,
             robot: str | None = None, suf_objective: str = "sum", foot_tilt_deg: float = 0.0) -> str:
    """The stem of a task's plan files: ``<task>_<rate>hz``, with ``_<robot>`` after the task for
    a robot named instead of the task's (a robot file by its stem), ``_fm<m>`` for a friction
    margin > 0, ``_rm<m>`` for a reach margin > 0, ``_ft<deg>`` for a foot tilt bound > 0 and
    ``_suf<objective>`` for a Problem 3
    objective other than ``"sum"`` (margin-0 plans on the task's robot with the paper's objective
    keep the names they had before margins existed)."""
    tag = task_name if robot is None else f"{task_name}_{Path(robot).stem}"
    tag = f"{tag}_{rate_hz:g}hz"
    tag = tag if friction_margin == 0.0 else f"{tag}_fm{friction_margin:g}"
    tag = tag if reach_margin == 0.0 else f"{tag}_rm{reach_margin:g}"
    tag = tag if foot_tilt_deg == 0.0 else f"{tag}_ft{foot_tilt_deg:g}"
    return tag if suf_objective == "sum" else f"{tag}_suf{suf_objective}"


def sweep_task(task_name: str, rate_hz: float, robot: str | None = None) -> tuple[Any, Any]:
    """``(task, robot)``: the preset at ``rate_hz`` with the sweep's per-task changes
    (:data:`TASK_FOOT_BOX_M`), for ``robot`` (a registry name or robot file; None: the task's own)
    as ``roloma plan --robot`` resolves it, the task naming that robot."""
    from dataclasses import replace

    from ..planning.robot_choice import task_and_robot
    from ..task import preset_task

    task = preset_task(task_name).with_rate(rate_hz)
    if task_name in TASK_FOOT_BOX_M:
        task = replace(task, foot_box_m=TASK_FOOT_BOX_M[task_name]).validate()
    return task_and_robot(task, robot)


def plan_pair(task_name: str, rate_hz: float, folder: Path, progress: bool = False,
              friction_margin: float = 0.0, reach_margin: float = 0.0, robot: str | None = None,
              suf_objective: str = "sum", foot_tilt_deg: float = 0.0) -> dict[str, Path]:
    """``{"baseline": path, "robust": path}``: the task's two plans at ``rate_hz`` with
    ``friction_margin`` for ``robot`` (None: the task's own) in ``folder``, planned (Problem 3
    with ``suf_objective``, whose first stage is the baseline) unless both files exist."""
    from ..planning import PlanOptions, plan
    from ..solve import SolverOptions
    from ..trajectory import save_trajectory

    tag = plan_tag(task_name, rate_hz, friction_margin, reach_margin, robot, suf_objective, foot_tilt_deg)
    paths = {p: folder / f"{tag}_{p}.h5" for p in PLANS}
    if all(p.exists() for p in paths.values()):
        return paths
    task, model = sweep_task(task_name, rate_hz, robot)
    # the robust plans use the acceleration cost, where the warm-start barrier cap converges
    # every cell of the convergence matrix (IPOPT's defaults ran out of iterations on the 10 Hz
    # wheel; docs/perf-notes.md, session 2026-12-16 b)
    result = plan(task, model, options=PlanOptions(problem=3, smoothness=ROBUST_SMOOTHNESS, friction_margin=friction_margin,
                                            reach_margin=reach_margin, suf_objective=suf_objective,
                                            foot_tilt_deg=foot_tilt_deg, solver=SolverOptions(progress=progress, warm_start_barrier=True)))
    if result.baseline is None or not (result.success and result.baseline.success):
        raise SimError(f"planning {task_name} for {task.robot} at {rate_hz:g} Hz (friction margin {friction_margin:g}) failed: "
                       f"{result.failure_reason()}")
    folder.mkdir(parents=True, exist_ok=True)
    save_trajectory(result.baseline.trajectory, paths["baseline"])
    save_trajectory(result.trajectory, paths["robust"])
    return paths


def _playback_summary(report: Any) -> dict[str, Any]:
    d = report.to_dict()
    return {"tracked": d["tracked"], "hand_error_max_m": d["hand_error_m"]["max"],
            "slip_max_m": max(d["max_slip_m"].values()), "lift_max_m": max(d["max_lift_m"].values()),
            "failure": d["failure"]}


def run_one(robot: Any, traj: Any, controller: str, realism: str, settings: SweepSettings,
            progress: bool = False, label: str = "") -> tuple[Any, Any]:
    """``(playback report or None, push result)`` of one plan under one controller and realism."""
    from .experiment import push_test
    from .playback import PlaybackSettings, play_trajectory
    from .push import PushSettings
    from .realism import Realism
    from .wbc_control import WbcOptions

    if controller not in CONTROLLERS or realism not in REALISMS:
        raise SimError(f"unknown controller {controller!r} or realism {realism!r}")
    real = None if realism == "nominal" else Realism.preset(realism)
    wbc = WbcOptions() if controller == "wbc" else None
    report = None
    if controller != "rule":
        report = play_trajectory(robot, traj, PlaybackSettings(wbc=wbc, realism=real))
    push = PushSettings(ramp_N_s=settings.ramp_N_s, max_force_N=settings.max_force_N, wbc=wbc, realism=real,
                        response="decision_rule" if controller == "rule" else "pd")
    result = push_test(robot, traj, n_directions=settings.directions, settings=push, processes=settings.workers,
                       progress=progress, label=label)
    return report, result


def run_sweep(settings: SweepSettings, out: str | Path, progress: bool = False, say: Any = None) -> SweepResult:
    """Plan (or load), play back and push every task's baseline and robust plan under every
    controller and realism setting of ``settings``; plans are kept in ``out/plans``.
    ``say(line)`` (optional) is called with one line per finished row."""
    from ..planning.recheck import checked_trajectory

    t0 = time.perf_counter()
    out = Path(out)
    result = SweepResult(settings)
    for task_name in settings.tasks:
        wanted_robot = sweep_task(task_name, settings.rate_hz, settings.robot)[0].robot
        for margin in settings.friction_margins:
            paths = plan_pair(task_name, settings.rate_hz, out / "plans", progress=progress, friction_margin=margin,
                              reach_margin=settings.reach_margin, robot=settings.robot,
                              suf_objective=settings.suf_objective, foot_tilt_deg=settings.foot_tilt_deg)
            for plan_name in PLANS:
                checked = checked_trajectory(paths[plan_name])
                traj, robot = checked.trajectory, checked.robot
                if traj.friction_margin != margin:
                    raise SimError(f"{paths[plan_name]} was planned with friction margin {traj.friction_margin:g}, "
                                   f"not {margin:g}; remove it to plan again")
                if traj.robot != wanted_robot:
                    raise SimError(f"{paths[plan_name]} was planned for robot {traj.robot!r}, not {wanted_robot!r}; "
                                   f"remove it to plan again")
                key = f"{task_name}/{plan_name}" + ("" if margin == 0.0 else f"/fm{margin:g}")
                result.plans[key] = str(paths[plan_name])
                for realism in settings.realisms:
                    for controller in settings.controllers:
                        label = f"{paths[plan_name].stem}_{controller}_{realism}"  # <plan tag>_<plan>_...
                        report, push = run_one(robot, traj, controller, realism, settings, progress, label)
                        row = _row(task_name, plan_name, margin, controller, realism, traj, report, push)
                        result.rows.append(row)
                        if say is not None:
                            say(_row_line(row, settings.robot is not None))
    result.wall_s = time.perf_counter() - t0
    return result


def _row(task_name: str, plan_name: str, margin: float, controller: str, realism: str, traj: Any, report: Any,
         push: Any) -> SweepRow:
    """The row of one plan's playback ``report`` (or None) and ``push`` result."""
    w = push.worst
    return SweepRow(task=task_name, plan=plan_name, robot=traj.robot, problem=traj.problem, controller=controller,
                    realism=realism,
                    knot=push.knot, predicted_suf_N=push.rho_N, lp_min_N=push.lp_min_N,
                    empirical_suf_N=push.empirical_suf_N, ratio=push.ratio, worst_direction=w.name,
                    worst_mode=w.mode, worst_foot=w.foot,
                    playback=None if report is None else _playback_summary(report), friction_margin=margin)


def _row_line(row: SweepRow, name_robot: bool = False) -> str:
    task = f"{row.task}@{row.robot}" if name_robot else row.task
    pb = "" if row.playback is None else ("tracked, " if row.playback["tracked"] else "playback FAILED, ")
    margin = "" if row.friction_margin == 0.0 else f" (friction margin {row.friction_margin:g})"
    return (f"{task} {row.plan}{margin} {row.controller} {row.realism}: {pb}rho {row.predicted_suf_N:.1f} N, "
            f"push {row.empirical_suf_N:.1f} N (ratio {row.ratio:.2f}), {row.worst_direction} -> {row.worst_mode} "
            f"{row.worst_foot}")


#: Marker per controller in :func:`plot_sweep`.
MARKERS = {"pd": "s", "rule": "^", "wbc": "o"}


def plot_sweep(result: SweepResult, ax: Any) -> Any:
    """Empirical worst-case push against predicted ``rho`` on a matplotlib ``ax``: one point per
    plan and controller (marker: controller; filled: robust, open: baseline; colour: realism),
    and the line ``empirical = predicted``."""
    colours = dict(zip(REALISMS, ("tab:blue", "tab:red", "tab:green", "tab:purple", "tab:gray")))
    top = 0.0
    for r in result.rows:
        top = max(top, r.predicted_suf_N, r.empirical_suf_N)
        colour = colours[r.realism]
        ax.plot(r.predicted_suf_N, r.empirical_suf_N, MARKERS[r.controller], color=colour,
                mfc=colour if r.plan == "robust" else "none", ms=8)
        name = r.task if r.friction_margin == 0.0 else f"{r.task} fm{r.friction_margin:g}"
        ax.annotate(name, (r.predicted_suf_N, r.empirical_suf_N), fontsize=6, xytext=(3, 3),
                    textcoords="offset points")
    top = 1.1 * top if top > 0 else 1.0
    ax.plot([0, top], [0, top], "k--", lw=1, label="empirical = predicted")
    for name, marker in MARKERS.items():
        if any(r.controller == name for r in result.rows):
            ax.plot([], [], marker, color="k", mfc="none", label=f"{name}")
    ax.plot([], [], "o", color="k", label="filled: robust (Problem 3), open: baseline")
    ax.set_xlim(0, top)
    ax.set_ylim(0, top)
    ax.set_xlabel("predicted SUF rho at the weakest knot [N]")
    ax.set_ylabel("empirical worst-case push [N]")
    ax.legend(fontsize=7, loc="upper left")
    return ax


def write_sweep(result: SweepResult, out: str | Path) -> tuple[Path, Path]:
    """``out/sweep.json`` and the plot ``out/sweep.png``."""
    from .experiment import write_json

    out = Path(out)
    path = write_json(out / "sweep.json", result.to_dict() | {"table": result.table().splitlines()})
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError as exc:  # pragma: no cover - depends on the environment
        from ..errors import MissingExtra

        raise MissingExtra("matplotlib", "viz") from exc
    fig, ax = plt.subplots(figsize=(6, 6), layout="constrained")
    plot_sweep(result, ax)
    ax.set_title(f"closed loop vs prediction ({', '.join(result.settings.tasks)}; "
                 f"{result.settings.rate_hz:g} Hz plans)", fontsize=9)
    fig.savefig(out / "sweep.png", dpi=120)
    plt.close(fig)
    return path, out / "sweep.png"

"""``roloma simulate TRAJ.h5 [TRAJ.h5 ...]``: closed-loop playback in MuJoCo and, with
``--push``, push tests.

Playback: the plan is tracked by feed-forward torque plus joint PD at 400 Hz (``--controller
wbc``: the whole-body QP of :mod:`roloma.sim.wbc` at 1 kHz) on a MuJoCo model written from the
Pinocchio model; the report gives hand, base and joint tracking errors and
whether a stance foot slipped or lifted. ``--push`` holds one knot (default: the knot of the
smallest predicted SUF), ramps a force at the hand along each of ``--directions`` Fibonacci
directions plus three horizontal pulls until the robot fails, and compares the smallest force
at failure (the empirical SUF) with the predicted SUF (``suf/<hand>/rho`` of the file, or
computed). Results go to ``DIR/<stem>_sim.json`` and, with ``--push``, the plot
``DIR/<stem>_push.png``; ``--animate`` also records the worst direction's push as the 3D
animation ``DIR/<stem>_push.html``. With several trajectories and ``--push``, a table compares
predicted and empirical SUF across them (``DIR/simulate_comparison.json``).

Each file's data are re-checked first (:func:`roloma.planning.recheck.checked_trajectory`) and
refused (exit status 2) unless ``--trust-file``. The exit status is 1 if a playback failed (a
stance foot slipped or lifted beyond its threshold, or the base fell), so scripts can tell.
``--json`` prints ``{"trajectories": [<each file's *_sim.json payload, with "playback_passed">],
"failed_playbacks": [...], "comparison_table": [...] (several files with --push), "files": {...}}``
on stdout instead of the text (progress on stderr).

``--sweep`` runs the whole experiment instead (:func:`roloma.sim.sweep.run_sweep`): for each of
``--tasks`` it plans (or loads from ``DIR/plans``) the baseline and the robust plan at
``--rate`` (for ``--robot`` instead of each task's own), plays each back and pushes its weakest
knot under each of ``--controllers`` (and, with ``--mismatch``, again with the mismatched
model), and writes ``DIR/sweep.json`` and the plot
``DIR/sweep.png`` (empirical worst-case push vs predicted rho, one point per plan and
controller). """

from __future__ import annotations

import argparse
from pathlib import Path

from ._output import Printer, add_json_argument, add_quiet_argument
from ._problem3_options import add_robot_argument

#: --sweep's default push directions (plus the three pulls) and planning rate [Hz].
SWEEP_DIRECTIONS = 8
SWEEP_RATE_HZ = 10.0

NAME = "simulate"
HELP = "play a trajectory in closed loop in MuJoCo; --push: measure the force the hand can take"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("trajectories", type=Path, nargs="*", metavar="TRAJ.h5",
                        help="trajectory file(s) (none with --sweep)")
    parser.add_argument("--push", action="store_true", help="also run the push test")
    parser.add_argument("--directions", type=int, default=None, metavar="N",
                        help="Fibonacci-sphere push directions (plus 3 horizontal pulls; default 26, "
                             f"{SWEEP_DIRECTIONS} with --sweep)")
    parser.add_argument("--knot", type=int, default=None, metavar="K",
                        help="knot to hold for the push test (default: the knot of the smallest SUF)")
    parser.add_argument("--out", type=Path, default=Path("out"), metavar="DIR", help="output folder (default out)")
    parser.add_argument("--workers", "--processes", dest="workers", type=int, default=2,
                        help="worker processes for the pushes (default 2; the same name as in roloma batch)")
    parser.add_argument("--ramp", type=float, default=25.0, metavar="N_PER_S",
                        help="force ramp rate [N/s] (default 25)")
    parser.add_argument("--max-force", type=float, default=400.0, metavar="N",
                        help="stop a push without failure at this force [N] (default 400)")
    parser.add_argument("--feedback", choices=("drive", "hold"), default="drive",
                        help="drive (default): references updated at 400 Hz, PD at every physics step; "
                             "hold: the whole torque computed at 400 Hz and held")
    parser.add_argument("--kp", type=float, nargs=2, default=None, metavar=("LEG", "ARM"),
                        help="PD position gains [N m/rad] of leg and arm joints "
                             "(default: 1000 1000 for drive, 300 300 for hold)")
    parser.add_argument("--kd", type=float, nargs=2, default=None, metavar=("LEG", "ARM"),
                        help="PD velocity gains [N m s/rad] of leg and arm joints "
                             "(default: 10 10 for drive, 6 6 for hold)")
    parser.add_argument("--no-playback", action="store_true", help="skip the playback (push test only)")
    parser.add_argument("--response", choices=("pd", "decision_rule"), default="pd",
                        help="how the controller meets a push: pd (default; feed-forward + joint PD, the "
                             "paper's controller) or decision_rule (adds K_tau f, the SUF's own response, "
                             "with the push f measured at the wrist)")
    parser.add_argument("--controller", choices=("pd", "wbc"), default="pd",
                        help="pd (default): the paper's feed-forward + joint-PD tracker; wbc: the whole-body "
                             "inverse-dynamics QP at 1 kHz, with the estimated hand force in its dynamics")
    parser.add_argument("--estimator", choices=("observer", "perfect", "none"), default="observer",
                        help="with --controller wbc: the hand force the QP compensates: observer (default; "
                             "generalized-momentum observer from joint torques and the state), perfect (the "
                             "applied push, one tick late) or none")
    parser.add_argument("--realism", choices=("nominal", "mismatch", "sensors", "soft", "all"), default="nominal",
                        help="departures from the ideal simulation (roloma.sim.realism): mismatch (link masses and "
                             "CoMs +-10 %%, ground friction -20 %%; any controller), sensors (noise, 2 ms sensing and "
                             "actuation delays; the WBC's), soft (contacts twice as soft), all; default nominal")
    parser.add_argument("--animate", action="store_true",
                        help="with --push: write the worst direction's push as a 3D animation (HTML)")
    parser.add_argument("--trust-file", action="store_true",
                        help="use the file even if the certificate re-computed on its data fails (warns)")
    sweep = parser.add_argument_group("the whole experiment (--sweep)")
    sweep.add_argument("--sweep", action="store_true",
                       help="plan (or load from DIR/plans) each task's baseline and robust plan, play back and "
                            "push each under each controller; write DIR/sweep.json and DIR/sweep.png "
                            "(empirical vs predicted)")
    sweep.add_argument("--tasks", default="wheel", metavar="T1,T2",
                       help="with --sweep: preset tasks, comma-separated (default wheel)")
    sweep.add_argument("--controllers", default="pd,rule,wbc", metavar="C1,C2",
                       help="with --sweep: pd (joint PD), rule (joint PD + the decision rule's K_tau f), wbc "
                            "(whole-body QP with the observer); default pd,rule,wbc")
    sweep.add_argument("--mismatch", action="store_true",
                       help="with --sweep: also every row with --realism mismatch")
    sweep.add_argument("--rate", type=float, default=SWEEP_RATE_HZ, metavar="HZ",
                       help=f"with --sweep: planning rate [Hz] (default {SWEEP_RATE_HZ:g})")
    sweep.add_argument("--friction-margin", default="0", metavar="M1,M2",
                       help="with --sweep: friction margins of the plans, comma-separated (each plan pair planned "
                            "with mu (1 - M), simulated on mu; roloma plan --friction-margin); default 0")
    sweep.add_argument("--reach-margin", type=float, default=0.0, metavar="M",
                       help="with --sweep: the plans' reach margin (roloma plan --reach-margin); default 0")
    sweep.add_argument("--foot-tilt", type=float, default=0.0, metavar="DEG",
                       help="with --sweep: the plans' bound on the stance feet's tilt [deg] (roloma plan "
                            "--foot-tilt; 30 as roloma demo plans); default 0")
    sweep.add_argument("--suf-objective", choices=("sum", "min"), default="sum",
                       help="with --sweep: the robust plan's Problem 3 objective (roloma plan --suf-objective); "
                            "plans with min are kept as DIR/plans/<tag>_sufmin_<plan>.h5; default sum")
    add_robot_argument(sweep)  # with --sweep: every task planned and simulated for this robot (roloma plan --robot)
    add_quiet_argument(parser)
    add_json_argument(parser)


def run(args: argparse.Namespace) -> int:
    import sys

    from ..sim.errors import SimError, import_mujoco

    import_mujoco()  # fail early with the name of the extra
    if args.sweep:
        return _sweep(args)
    if args.robot is not None:
        raise SimError("--robot is an option of --sweep: a trajectory file names its own robot")
    if not args.trajectories:
        raise SimError("give trajectory files, or --sweep")
    args.directions = 26 if args.directions is None else args.directions
    if args.directions < 1:
        raise SimError(f"--directions must be >= 1, got {args.directions}")
    if args.animate and not args.push:
        raise SimError("--animate records a push test: give --push too")
    stems = [p.stem for p in args.trajectories]
    if len(set(stems)) != len(stems):
        raise SimError(f"trajectory file names must differ (outputs are named after them): {stems}")
    from ._writable import output_folder

    output_folder(args.out)  # writable before any work
    printer = Printer(args)
    results, failed_playbacks, payloads = [], [], []
    for path in args.trajectories:
        playback_ok, result, payload = _simulate_one(args, path, printer)
        payloads.append({**payload, "playback_passed": playback_ok})
        if not playback_ok:
            failed_playbacks.append(path.name)
        if result is not None:
            results.append(result)
    summary: dict = {"trajectories": payloads, "failed_playbacks": failed_playbacks}
    if len(results) > 1:
        from ..sim.experiment import compare_push_tests, write_json

        table = compare_push_tests(results)
        printer.say("\n" + table)
        comparison = {"trajectories": [r.to_dict() for r in results], "table": table.splitlines()}
        printer.wrote("comparison", write_json(args.out / "simulate_comparison.json", comparison))
        summary["comparison_table"] = comparison["table"]
    printer.emit(summary)
    if failed_playbacks:
        print(f"roloma simulate: playback FAILED for {', '.join(failed_playbacks)}", file=sys.stderr)
        return 1
    return 0


def _simulate_one(args: argparse.Namespace, path: Path, printer: Printer):  # noqa: ANN202 - see below
    """Playback and push test of one file; returns (playback passed, push result or None, the
    JSON payload written to ``<stem>_sim.json``)."""
    import sys

    import numpy as np

    from ..planning.recheck import checked_trajectory
    from ..sim.controller import DEFAULT_GAINS, PdGains
    from ..sim.errors import SimError

    checked = checked_trajectory(path, trust=args.trust_file)
    traj, robot = checked.trajectory, checked.robot
    for warning in checked.warnings:
        print(f"roloma simulate: warning: {warning}", file=sys.stderr)
    n_intervals = traj.n_knots - 1
    if args.knot is not None and not 0 <= args.knot < n_intervals:
        raise SimError(f"--knot {args.knot} is out of range: {path.name} has knots 0 to {n_intervals - 1} "
                       f"that can be held ({traj.n_knots} knots, {n_intervals} intervals)")

    defaults = DEFAULT_GAINS[args.feedback]
    kp = args.kp or (defaults["leg"][0], defaults["arm"][0])
    kd = args.kd or (defaults["leg"][1], defaults["arm"][1])
    stem = path.stem
    payload: dict = {"trajectory": path.name, "problem": traj.problem, "feedback": args.feedback,
                     "gains": {"kp_leg_arm": list(kp), "kd_leg_arm": list(kd)}, "controller": args.controller}
    from ..sim.realism import Realism

    realism = None if args.realism == "nominal" else Realism.preset(args.realism)
    payload["realism"] = args.realism
    wbc = None
    if args.controller == "wbc":
        from ..sim.wbc_control import WbcOptions

        wbc = WbcOptions(estimator=args.estimator)
        payload["estimator"] = args.estimator
    playback_ok, result = True, None

    if not args.no_playback:
        from ..sim.playback import PlaybackSettings, play_trajectory

        gains = PdGains.for_robot(robot, (kp[0], kd[0]), (kp[1], kd[1]), q=traj.q[0], feedback=args.feedback)
        report = play_trajectory(robot, traj, PlaybackSettings(gains=gains, feedback=args.feedback, wbc=wbc,
                                                                 realism=realism))
        printer.say(f"{path.name}: " + report.summary())
        payload["playback"] = report.to_dict()
        playback_ok = not report.failed

    if args.push:
        from ..sim.experiment import predicted_suf, push_test, save_plot
        from ..sim.push import KnotPush, PushSettings

        rho, _ = predicted_suf(robot, traj)
        knot = int(np.argmin(rho)) if args.knot is None else args.knot
        gains = PdGains.for_robot(robot, (kp[0], kd[0]), (kp[1], kd[1]), q=traj.q[knot], feedback=args.feedback)
        settings = PushSettings(ramp_N_s=args.ramp, max_force_N=args.max_force, gains=gains, feedback=args.feedback,
                                response=args.response, wbc=wbc, realism=realism)
        result = push_test(robot, traj, knot=knot, n_directions=args.directions, settings=settings,
                           processes=args.workers, progress=printer.progress, label=stem)
        printer.say(result.summary())
        payload["push"] = result.to_dict()
        printer.wrote(f"{stem}_push_plot", save_plot(result, args.out / f"{stem}_push.png"))
        if args.animate:
            from ..sim.push import PushDirection
            from ..sim.recording import write_push_animation

            w = result.worst
            direction = PushDirection(w.name, np.asarray(w.direction))
            _, html = write_push_animation(KnotPush(robot, traj, knot, settings), direction,
                                           args.out / f"{stem}_push.html")
            printer.wrote(f"{stem}_push_animation", html, f"wrote {html} (push {w.name} until {w.mode} {w.foot})")

    from ..sim.experiment import write_json

    printer.wrote(f"{stem}_sim", write_json(args.out / f"{stem}_sim.json", payload))
    return playback_ok, result, payload


def _margins(text: str) -> tuple[float, ...]:
    """``--friction-margin M1,M2`` as numbers (SweepSettings checks their range)."""
    from ..sim.errors import SimError

    try:
        return tuple(float(m) for m in text.split(",") if m.strip())
    except ValueError:
        raise SimError(f"--friction-margin takes comma-separated numbers, got {text!r}") from None


def _sweep(args: argparse.Namespace) -> int:
    """``--sweep``: :func:`roloma.sim.sweep.run_sweep`, its table, JSON and plot."""
    from ..sim.errors import SimError
    from ..sim.sweep import SweepSettings, run_sweep, write_sweep
    from ._writable import output_folder

    if args.trajectories:
        raise SimError("--sweep plans its own trajectories: give no files (plans are kept in DIR/plans)")
    output_folder(args.out)
    printer = Printer(args)
    settings = SweepSettings(
        tasks=tuple(t for t in args.tasks.split(",") if t), controllers=tuple(c for c in args.controllers.split(",") if c),
        realisms=("nominal", "mismatch") if args.mismatch else ("nominal",), rate_hz=args.rate,
        directions=SWEEP_DIRECTIONS if args.directions is None else args.directions, ramp_N_s=args.ramp,
        max_force_N=args.max_force, workers=args.workers, friction_margins=_margins(args.friction_margin),
        reach_margin=args.reach_margin, robot=args.robot, suf_objective=args.suf_objective,
        foot_tilt_deg=args.foot_tilt)
    result = run_sweep(settings, args.out, progress=printer.progress, say=printer.say)
    printer.say("\n" + result.table())
    json_path, png_path = write_sweep(result, args.out)
    printer.wrote("sweep", json_path)
    printer.wrote("plot", png_path)
    printer.emit(result.to_dict() | {"table": result.table().splitlines()})
    return 0

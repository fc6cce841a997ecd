"""Closed-loop playback of a planned trajectory, and its tracking report.

The simulation starts from the plan's first knot at rest, the foot spheres' bottoms on the
ground (``foot_placement="bottom"`` at ``q_0``), then **settles** for ``settle_s`` holding
knot 0 (position ``q_0``, rate 0, ``tau_0``) so that the soft contacts take the load (they sink
by about a millimetre); the plan then plays from ``t = 0`` to its end, and the last knot is
held for ``tail_s``.

Tracking errors are sampled at the knot times ``t_k`` (at the first control tick at or after
``t_k``: exact when the control period divides the knot interval, as at 25, 50, 100 Hz),
against the plan's own knots so that no interpolation enters them: hand frame position [m],
base position [m], base orientation (angle of ``R_plan^T R_sim``) [deg], joint positions
[rad]. Stance feet are watched with the
slip/lift criteria of :mod:`roloma.sim.monitor` (references at the end of settling, or at a
foot's touchdown: the plan's, or under the WBC the tick it takes the landed foot as a contact);
a foot is in stance over an interval if the plan has it in stance at both ends. Base tilt and
drop are measured from the plan's base pose at the same time. The force the plan expects at
the hand (its ``hand_force``, e.g. the bucket's rope) is applied throughout.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin
from numpy.typing import NDArray

from ..mrp import mrp_to_matrix
from ..robot import Robot
from ..trajectory import Trajectory
from .controller import CONTROL_RATE_HZ, PdGains, TrackingController, run_loop
from .errors import SimError
from .mjcf import MjcfOptions
from .model import SimModel
from .monitor import FailureMode, FailureThresholds, StabilityMonitor
from .push import PlannedHandForce, ground_of
from .reference import PlanReference
from .realism import Realism
from .wbc_control import WbcOptions


#: A playback *tracks* the plan if the hand stays within this distance of its planned position
#: at every knot [m] and no stance foot slips or lifts beyond its threshold, and the base does
#: not tilt or drop beyond its thresholds (:class:`~roloma.sim.monitor.FailureThresholds`).
HAND_TOLERANCE_M = 0.02


@dataclass(frozen=True)
class PlaybackSettings:
    """How a playback runs.

    Attributes:
        settle_s: Settling time holding the first knot [s].
        tail_s: Time holding the last knot after the plan ends [s].
        gains: PD gains (default :meth:`PdGains.for_robot` at the first knot, for ``feedback``).
        control_rate_hz: Controller rate [Hz].
        feedback: ``"hold"`` or ``"drive"`` (see :class:`TrackingController`).
        thresholds: Slip/lift/tilt/fall criteria (the hand criterion is not used).
        mjcf: MJCF options.
        hand_tolerance_m: Largest hand position error of a tracking playback [m].
        wbc: Control with the whole-body QP (:class:`~roloma.sim.wbc_control.WbcOptions`)
            instead of the joint-PD tracker (None, default).
        realism: Model mismatch (any controller) and sensor noise and delays (the WBC's), see
            :class:`~roloma.sim.realism.Realism`; None: the nominal, ideal simulation.
    """

    settle_s: float = 0.5
    tail_s: float = 0.5
    gains: PdGains | None = None
    control_rate_hz: float = CONTROL_RATE_HZ
    feedback: str = "drive"
    thresholds: FailureThresholds = field(default_factory=FailureThresholds)
    mjcf: MjcfOptions = field(default_factory=MjcfOptions)
    hand_tolerance_m: float = HAND_TOLERANCE_M
    wbc: WbcOptions | None = None
    realism: Realism | None = None

    def __post_init__(self) -> None:
        if not self.hand_tolerance_m > 0:
            raise SimError(f"hand_tolerance_m must be positive, got {self.hand_tolerance_m}")
        if self.settle_s < 0 or self.tail_s < 0:
            raise SimError(f"settle_s and tail_s must be >= 0, got {self.settle_s}, {self.tail_s}")


@dataclass
class PlaybackReport:
    """Tracking errors and contact events of one playback.

    Attributes:
        t_s: (M,) knot times [s] at which the errors were sampled.
        hand_error_m: (M,) hand position error [m].
        base_position_error_m: (M,) base position error [m].
        base_orientation_error_deg: (M,) base orientation error [deg].
        joint_error_rad: (M, n_j) joint position errors (simulated - planned) [rad].
        joint_names: Joint names.
        feet: Foot names.
        max_slip_m, max_lift_m: (n_feet,) largest slip / lift of each foot while in stance [m].
        max_tilt_deg, max_fall_m: Largest base tilt [deg] and drop [m] relative to the plan's
            base pose at the same time.
        failure: First failure criterion crossed (``"none"``), its time [s] and foot.
        settle_foot_drift_m: Largest foot motion during settling [m].
        settle_base_drop_m: Base drop during settling [m] (the contacts' sinking).
        saturated_fraction: Fraction of control ticks with at least one joint at its limit.
        saturated_joints: Joints that reached their torque limit.
        thresholds: The criteria used.
        final_foot_positions_m: (n_feet, 3) world positions of the foot points at the end of
            the run [m] (after the tail).
    """

    t_s: NDArray[np.float64]
    hand_error_m: NDArray[np.float64]
    base_position_error_m: NDArray[np.float64]
    base_orientation_error_deg: NDArray[np.float64]
    joint_error_rad: NDArray[np.float64]
    joint_names: tuple[str, ...]
    feet: tuple[str, ...]
    max_slip_m: NDArray[np.float64]
    max_lift_m: NDArray[np.float64]
    max_tilt_deg: float
    max_fall_m: float
    failure: str
    failure_time_s: float
    failure_foot: str
    settle_foot_drift_m: float
    settle_base_drop_m: float
    saturated_fraction: float
    saturated_joints: tuple[str, ...]
    thresholds: FailureThresholds
    hand_tolerance_m: float = HAND_TOLERANCE_M
    final_foot_positions_m: NDArray[np.float64] | None = None

    @property
    def hand_off(self) -> bool:
        """The hand left its tolerance at some knot."""
        return bool(self.hand_error_m.max() > self.hand_tolerance_m)

    @property
    def failed(self) -> bool:
        """The plan was not tracked: a foot slipped or lifted, the base tilted or dropped, or
        the hand left its tolerance."""
        return self.failure != "none" or self.slipped or self.lifted or self.hand_off

    @property
    def slipped(self) -> bool:
        return bool(np.any(self.max_slip_m > self.thresholds.slip_m))

    @property
    def lifted(self) -> bool:
        return bool(np.any(self.max_lift_m > self.thresholds.lift_m))

    @staticmethod
    def _rms(x: NDArray[np.float64]) -> float:
        return float(np.sqrt(np.mean(np.square(x))))

    def to_dict(self) -> dict:
        j_abs = np.abs(self.joint_error_rad)
        worst_joint = self.joint_names[int(np.argmax(j_abs.max(axis=0)))]
        return {
            "hand_error_m": {"max": float(self.hand_error_m.max()), "rms": self._rms(self.hand_error_m)},
            "base_position_error_m": {"max": float(self.base_position_error_m.max()),
                                      "rms": self._rms(self.base_position_error_m)},
            "base_orientation_error_deg": {"max": float(self.base_orientation_error_deg.max()),
                                           "rms": self._rms(self.base_orientation_error_deg)},
            "joint_error_rad": {"max": float(j_abs.max()), "rms": self._rms(self.joint_error_rad),
                                "worst_joint": worst_joint},
            "max_slip_m": dict(zip(self.feet, map(float, self.max_slip_m))),
            "max_lift_m": dict(zip(self.feet, map(float, self.max_lift_m))),
            "slipped": self.slipped, "lifted": self.lifted, "hand_tolerance_m": self.hand_tolerance_m,
            "hand_off": self.hand_off, "tracked": not self.failed,
            "max_tilt_deg": self.max_tilt_deg, "max_fall_m": self.max_fall_m,
            "failure": {"mode": self.failure, "time_s": self.failure_time_s, "foot": self.failure_foot},
            "settle_foot_drift_m": self.settle_foot_drift_m, "settle_base_drop_m": self.settle_base_drop_m,
            "saturated_fraction": self.saturated_fraction, "saturated_joints": list(self.saturated_joints),
            "thresholds": self.thresholds.to_dict(),
        }

    def summary(self) -> str:
        d = self.to_dict()
        th = self.thresholds

        def ok(bad: bool) -> str:
            return "FAIL" if bad else "ok"

        def row(label: str, key: str, scale: float, unit: str, fmt: str) -> str:
            return (f"  {label:<23} max {scale * d[key]['max']:{fmt}} {unit:<4} "
                    f"rms {scale * d[key]['rms']:{fmt}} {unit}")

        failure = self.failure
        if failure != "none":
            failure += f" at {self.failure_time_s:.3f} s {self.failure_foot}"
        saturated = f" ({', '.join(self.saturated_joints)})" if self.saturated_joints else ""
        verdict = "FAILED (not tracked)" if self.failed else "tracked"
        return "\n".join([
            f"playback: {len(self.t_s)} knots over {self.t_s[-1]:.2f} s: {verdict}",
            row("hand position error", "hand_error_m", 1e3, "mm", "7.2f")
            + f"  (tolerance {1e3 * self.hand_tolerance_m:.0f} mm) {ok(self.hand_off)}",
            row("base position error", "base_position_error_m", 1e3, "mm", "7.2f"),
            row("base orientation error", "base_orientation_error_deg", 1.0, "deg", "7.3f"),
            row("joint error", "joint_error_rad", 1.0, "rad", "7.4f")
            + f"  (worst {d['joint_error_rad']['worst_joint']})",
            f"  stance feet: max slip {1e3 * self.max_slip_m.max():.2f} mm (threshold {1e3 * th.slip_m:.0f} mm) "
            f"{ok(self.slipped)}, max lift {1e3 * self.max_lift_m.max():.2f} mm "
            f"(threshold {1e3 * th.lift_m:.0f} mm) {ok(self.lifted)}",
            f"  base: max tilt {self.max_tilt_deg:.2f} deg, max drop {1e3 * self.max_fall_m:.1f} mm; "
            f"first failure: {failure}",
            f"  settling: feet moved {1e3 * self.settle_foot_drift_m:.2f} mm, base sank "
            f"{1e3 * self.settle_base_drop_m:.2f} mm; torque saturation in "
            f"{100 * self.saturated_fraction:.1f} % of ticks{saturated}",
        ])


def play_trajectory(robot: Robot, traj: Trajectory, settings: PlaybackSettings | None = None) -> PlaybackReport:
    """Play ``traj`` in closed loop and report tracking errors and foot events."""
    settings = settings or PlaybackSettings()
    if tuple(traj.foot_frames) != tuple(robot.feet):
        raise SimError(f"trajectory feet {list(traj.foot_frames)} differ from the robot's {list(robot.feet)}")
    if tuple(traj.joint_names) != tuple(robot.joint_names):
        raise SimError("the trajectory's joint_names differ from the robot's (model order)")
    sim = SimModel(robot, ground_of(traj, robot, 0), settings.mjcf, q_contact=traj.q[0])
    if settings.realism is not None:
        settings.realism.apply_to_model(sim)
    ref = PlanReference(traj, robot.layout)
    if settings.wbc is not None:
        controller, loop_ref = settings.wbc.plan_controller(sim, traj, settings.realism)
    else:
        gains = settings.gains or PdGains.for_robot(robot, q=traj.q[0], feedback=settings.feedback,
                                                    timestep_s=sim.timestep_s, rate_hz=settings.control_rate_hz)
        controller = TrackingController(sim, gains, settings.control_rate_hz, settings.feedback)
        loop_ref = ref
    lay = robot.layout

    sim.set_state(traj.q[0])
    feet0, base0 = sim.foot_positions(), sim.base_pose()[0]
    environment = PlannedHandForce(sim, traj)
    environment = environment if environment.active else None
    run_loop(controller, loop_ref, settings.settle_s, t0_s=-settings.settle_s, disturbance=environment)
    settle_drift = float(np.linalg.norm(sim.foot_positions() - feet0, axis=1).max())
    settle_drop = float(-(sim.base_pose()[0] - base0) @ np.asarray(sim.ground.normal))

    monitor = StabilityMonitor(sim, settings.thresholds, check_hand=False)
    monitor.reset(ref.stance(0.0))
    hand_plan = np.array([robot.frame_placement(q, robot.hand).translation for q in traj.q])
    rot_plan = np.array([mrp_to_matrix(q[lay.base_mrp]) for q in traj.q])
    t_knots = ref.t
    m, nf = traj.n_knots, len(robot.feet)
    hand_err, base_err, rot_err = np.full(m, np.nan), np.full(m, np.nan), np.full(m, np.nan)
    joint_err = np.full((m, robot.n_joints), np.nan)
    max_slip, max_lift = np.zeros(nf), np.zeros(nf)
    first = {"mode": FailureMode.NONE, "t": float("nan"), "foot": ""}
    sat_ticks, ticks, sat_any = [0], [0], np.zeros(robot.n_joints, bool)
    tol = 0.25 * controller.period_s

    def sample(k: int) -> None:
        base_p, base_r = sim.base_pose()
        hand_err[k] = np.linalg.norm(sim.hand_position() - hand_plan[k])
        base_err[k] = np.linalg.norm(base_p - traj.q[k, lay.base_position])
        rot_err[k] = np.degrees(np.linalg.norm(pin.log3(rot_plan[k].T @ base_r)))
        joint_err[k] = sim.joint_positions - traj.q[k, lay.joints]

    sample(0)
    next_knot = [1]

    def watch(t_s: float, tau: NDArray[np.float64], saturated: NDArray[np.bool_]) -> bool:  # noqa: ARG001
        nonlocal sat_any
        ticks[0] += 1
        if saturated.any():
            sat_ticks[0] += 1
            sat_any |= saturated
        contacts = getattr(controller, "contact_set", None)  # the WBC's (landings when touching)
        monitor.update_stance(ref.stance(t_s) if contacts is None else contacts)
        monitor.set_base_reference(*ref.base(t_s))
        mode, foot, meas = monitor.check()
        stance = monitor.in_stance
        max_slip[stance] = np.maximum(max_slip[stance], meas.slip_m[stance])
        max_lift[stance] = np.maximum(max_lift[stance], meas.lift_m[stance])
        if mode is not FailureMode.NONE and first["mode"] is FailureMode.NONE:
            first.update(mode=mode, t=t_s, foot=foot)
        # the first tick at or after each knot time (exact when 1/rate divides the knot interval)
        while next_knot[0] < m and t_s >= t_knots[next_knot[0]] - tol:
            sample(next_knot[0])
            next_knot[0] += 1
        return False

    run_loop(controller, loop_ref, ref.duration_s + settings.tail_s, t0_s=0.0, disturbance=environment,
             monitor=watch)
    if np.isnan(hand_err).any():
        raise SimError("some knots were not sampled (the simulation stopped early)")
    return PlaybackReport(
        t_s=t_knots.copy(), hand_error_m=hand_err, base_position_error_m=base_err,
        base_orientation_error_deg=rot_err, joint_error_rad=joint_err, joint_names=robot.joint_names,
        feet=robot.feet, max_slip_m=max_slip, max_lift_m=max_lift,
        max_tilt_deg=monitor.worst["tilt_deg"], max_fall_m=monitor.worst["fall_m"],
        failure=first["mode"].value, failure_time_s=first["t"], failure_foot=first["foot"],
        settle_foot_drift_m=settle_drift, settle_base_drop_m=settle_drop,
        saturated_fraction=sat_ticks[0] / max(ticks[0], 1),
        saturated_joints=tuple(robot.joint_names[i] for i in np.flatnonzero(sat_any)),
        thresholds=settings.thresholds, hand_tolerance_m=settings.hand_tolerance_m,
        final_foot_positions_m=sim.foot_positions(),
    )

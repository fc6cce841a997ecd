"""Push tests: a slowly ramped force at the hand, in one direction, until the robot fails.

Protocol (static variant, repeatable): the robot holds knot ``k`` of the plan (position
``q_k``, rate 0, feed-forward ``tau_k``, see :class:`~roloma.sim.reference.KnotHold`), starting
from ``q_k`` at rest with the foot spheres' bottoms on the ground (``foot_placement="bottom"``
at ``q_k``); it settles for ``settle_s`` without force, then the monitor takes its references
and a force ``F(t) = ramp_N_s * t`` along a fixed world direction ``d`` is applied at the hand
frame point (``xfrc_applied`` of the hand's body: the force, and its moment
``(p_hand - p_com) x F`` about the body's centre of mass, refreshed every control tick). The
run stops at the first failure (:mod:`roloma.sim.monitor`) or at ``max_force_N``. The
*empirical capacity* in direction ``d`` [N] is the force at failure, except for a slip or a lift,
where it is the force at its onset (the foot's slip or lift first above ``onset_fraction`` = 20 %
of the threshold, i.e. 2 mm): the force at the 1 cm threshold overestimates the start of a slip
by the ramp rate times the time the slip takes to grow (about 10 % at 25 N/s), the onset much
less.

Directions: a Fibonacci sphere of ``n`` unit vectors plus the three horizontal pulls of the
paper's hardware test (its angles are not given; here: to the robot's left, back and right,
in the base's heading frame at the knot). The minimum capacity over the directions is the
*empirical SUF*.
"""

from __future__ import annotations

import multiprocessing
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from ..robot import Robot
from ..trajectory import Trajectory
from .decision_rule import knot_decision_rule
from .controller import CONTROL_RATE_HZ, PdGains, TrackingController, run_loop
from .errors import SimError
from .mjcf import Ground, MjcfOptions
from .model import SimModel
from .monitor import FailureMode, FailureThresholds, StabilityMonitor
from .directions import PushDirection, fibonacci_directions, horizontal_pulls  # noqa: F401 - re-exported
from .realism import Realism
from .reference import JointReference, KnotHold
from .wbc_control import PerfectEstimate, WbcOptions

#: Called after every control tick of a push with the reference time [s] and the applied
#: hand force (world frame) [N].
Observer = Callable[[float, NDArray[np.float64]], None]

#: Controller responses to the push (see :class:`PushSettings`).
RESPONSES = ("pd", "decision_rule")

@dataclass(frozen=True)
class PushSettings:
    """How a push test runs.

    Attributes:
        ramp_N_s: Force ramp rate [N/s].
        max_force_N: Stop without failure at this force [N].
        settle_s: Time to settle at the knot before pushing [s].
        onset_fraction: A slip or lift failure's capacity is the force at which it first
            exceeded this fraction of its threshold (see :attr:`PushOutcome.capacity_N`).
        thresholds: Failure criteria.
        gains: PD gains (default :meth:`PdGains.for_robot` at the knot, for ``feedback``).
        control_rate_hz: Controller rate [Hz].
        feedback: ``"hold"`` or ``"drive"`` (see :class:`TrackingController`).
        mjcf: MJCF options (timestep, feet, contacts).
        response: How the controller answers the push: ``"pd"`` (the paper's controller:
            feed-forward plus joint PD only; the push is met by the PD's reaction to the
            deflection it causes) or ``"decision_rule"``: the SUF's own response, the
            feed-forward torque plus ``K_tau f`` with the push ``f`` measured at the wrist (an
            ideal force sensor read one control tick late) and ``K_tau = Kb_tau / rho`` of the
            knot's SUF SOCP: the torques that reject ``f`` without changing the motion.
        wbc: Control with the whole-body QP instead (:class:`~roloma.sim.wbc_control.WbcOptions`:
            its estimated hand force enters the QP); None (default): the tracker above.
        realism: Model mismatch (any controller) and sensor noise and delays (the WBC's), see
            :class:`~roloma.sim.realism.Realism`; None: the nominal, ideal simulation.
    """

    ramp_N_s: float = 25.0
    max_force_N: float = 400.0
    settle_s: float = 0.5
    onset_fraction: float = 0.2
    thresholds: FailureThresholds = field(default_factory=FailureThresholds)
    gains: PdGains | None = None
    control_rate_hz: float = CONTROL_RATE_HZ
    feedback: str = "drive"
    mjcf: MjcfOptions = field(default_factory=MjcfOptions)
    response: str = "pd"
    wbc: WbcOptions | None = None
    realism: Realism | None = None

    def __post_init__(self) -> None:
        if self.response not in RESPONSES:
            raise SimError(f"response must be one of {RESPONSES}, got {self.response!r}")
        if not (self.ramp_N_s > 0 and np.isfinite(self.ramp_N_s)):
            raise SimError(f"ramp_N_s must be positive, got {self.ramp_N_s}")
        if not (self.max_force_N > 0 and np.isfinite(self.max_force_N)):
            raise SimError(f"max_force_N must be positive, got {self.max_force_N}")
        if not 0 < self.onset_fraction <= 1:
            raise SimError(f"onset_fraction must be in (0, 1], got {self.onset_fraction}")
        if self.settle_s < 0:
            raise SimError(f"settle_s must be >= 0, got {self.settle_s}")


@dataclass
class PushOutcome:
    """The result of pushing in one direction.

    Attributes:
        name, direction: The direction (world frame, unit).
        failed: Whether a failure criterion was crossed below ``max_force_N``.
        capacity_N: The empirical capacity [N]: for a slip or lift, the force at which that
            foot's slip (lift) first exceeded ``onset_fraction`` of its threshold (the onset,
            nearly independent of the ramp rate); for the other failures the force at failure;
            ``max_force_N`` if it did not fail (then a lower bound).
        force_at_failure_N: Force when the failure criterion was crossed [N].
        mode: The failure criterion (``"none"`` if it did not fail).
        foot: The foot that slipped or lifted ("" otherwise).
        saturated: Joints at their torque limit at the end of the run.
        worst: Running maxima of the failure quantities (``slip_m``, ``lift_m``, ...).
        lp_capacity_N: The static capacity in this direction (the directional LP of
            :mod:`roloma.suf.polytope`) [N], filled in by :func:`push_test`.
    """

    name: str
    direction: tuple[float, float, float]
    failed: bool
    capacity_N: float
    force_at_failure_N: float
    mode: str
    foot: str
    saturated: tuple[str, ...]
    worst: dict[str, float]
    lp_capacity_N: float = float("nan")

    def to_dict(self) -> dict:
        return {
            "name": self.name, "direction": list(self.direction), "failed": self.failed,
            "capacity_N": self.capacity_N, "force_at_failure_N": self.force_at_failure_N,
            "mode": self.mode, "foot": self.foot,
            "saturated": list(self.saturated), "worst": dict(self.worst),
            "lp_capacity_N": self.lp_capacity_N,
        }


class HandForce:
    """A ramped force at the hand frame point: ``F(t) = ramp_N_s (t - t0_s) d`` [N], world frame.

    Called at every control tick, it writes the force and its moment about the hand body's
    centre of mass into ``xfrc_applied`` (MuJoCo applies ``xfrc_applied`` at the CoM), held
    over the tick (2.5 ms: the force grows by ``ramp_N_s * 2.5 ms`` per tick, 0.06 N at 25 N/s).
    """

    def __init__(self, sim: SimModel, direction: NDArray[np.float64], ramp_N_s: float, t0_s: float = 0.0,
                 planned_N: NDArray[np.float64] | None = None) -> None:
        d = np.asarray(direction, dtype=float)
        self.sim = sim
        self.direction = d / np.linalg.norm(d)
        self.ramp_N_s = float(ramp_N_s)
        self.t0_s = float(t0_s)
        self.magnitude_N = 0.0
        self.planned_N = np.zeros(3) if planned_N is None else np.asarray(planned_N, dtype=float)

    def __call__(self, t_s: float) -> None:
        self.magnitude_N = max(0.0, self.ramp_N_s * (t_s - self.t0_s))
        apply_hand_force(self.sim, self.planned_N + self.magnitude_N * self.direction)


def apply_hand_force(sim: SimModel, force_N: NDArray[np.float64]) -> None:
    """Write a force [N] (world) at the hand frame point into ``xfrc_applied`` of the hand's
    body: the force and its moment about the body's centre of mass (held until rewritten)."""
    lx, ly, lz = sim.data.site_xpos[sim.hand_site] - sim.data.xipos[sim.hand_body]
    fx, fy, fz = force_N
    sim.data.xfrc_applied[sim.hand_body, :3] = force_N
    # (p_hand - p_com) x F, written out (np.cross costs ~50 us per call)
    sim.data.xfrc_applied[sim.hand_body, 3:] = (ly * fz - lz * fy, lz * fx - lx * fz, lx * fy - ly * fx)


class PlannedHandForce:
    """The force the plan expects the environment to apply at the hand (the trajectory's
    ``hand_force`` of the current interval, e.g. a rope's pull), applied at every control tick
    (reference time [s] since ``t_0``; before ``t_0`` the first interval's, after the end the
    last's)."""

    def __init__(self, sim: SimModel, traj: Trajectory) -> None:
        self.sim = sim
        self.t = np.asarray(traj.t, dtype=float) - float(traj.t[0])
        self.forces = np.asarray(traj.hand_force, dtype=float)
        self.active = bool(np.any(self.forces != 0.0))

    def __call__(self, t_s: float) -> None:
        k = int(np.clip(np.searchsorted(self.t, t_s, side="right") - 1, 0, len(self.forces) - 1))
        apply_hand_force(self.sim, self.forces[k])


def ground_of(traj: Trajectory, robot: Robot, knot: int = 0) -> Ground:
    """The ground plane of a trajectory: its (common) contact normal through the mean stance
    foot point at ``knot`` (at the first knot if no foot is in stance there)."""
    normals = np.asarray(traj.contact_normals, dtype=float)
    if not np.allclose(normals, normals[0], atol=1e-9):
        raise SimError("the trajectory's feet have different contact normals: one plane cannot model them")
    stance = np.asarray(traj.contact_schedule[knot], dtype=bool)
    if not stance.any():
        knot, stance = 0, np.asarray(traj.contact_schedule[0], dtype=bool)
    feet = robot.foot_positions(traj.q[knot])
    order = [robot.feet.index(f) for f in traj.foot_frames]
    point = feet[order][stance].mean(axis=0) if stance.any() else feet.mean(axis=0)
    n = normals[0] / np.linalg.norm(normals[0])
    # the plane through the stance feet: keep only the normal component of their mean
    # the ground's mu is the task's, not the planned mu (1 - friction_margin)
    return Ground(normal=tuple(n), point=tuple(float(point @ n) * n),
                  friction_coefficient=traj.ground_friction_coefficient)


def decision_rule_gains(robot: Robot, traj: Trajectory, knot: int) -> NDArray[np.float64]:
    """``K_tau = Kb_tau / rho`` (n_j, 3) [N m/N] of ``knot``'s SUF SOCP at the hand: the joint
    torques that, with contact forces ``lambda + K_lambda f``, hold the motion under a hand
    force ``f`` (world frame)."""
    return knot_decision_rule(robot, traj, knot).k_tau


class ForceFeedforward:
    """A reference whose feed-forward torque adds ``K_tau f``, ``f`` the push of ``source``
    when the tick's controls are written (the force of the previous tick: one tick of sensor
    delay)."""

    def __init__(self, reference: KnotHold, k_tau: NDArray[np.float64], source: HandForce) -> None:
        self.reference, self.k_tau, self.source = reference, np.asarray(k_tau, dtype=float), source

    def joints(self, t_s: float) -> JointReference:
        ref = self.reference.joints(t_s)
        f = self.source.magnitude_N * self.source.direction
        return JointReference(ref.q_rad, ref.v_rad_s, ref.tau_ff_Nm + self.k_tau @ f)

    def stance(self, t_s: float) -> NDArray[np.bool_]:
        return self.reference.stance(t_s)


class KnotPush:
    """The simulation of one knot held still, ready to be pushed in any direction.

    Args:
        robot: The robot model.
        traj: The trajectory.
        knot: The knot to hold (``0 .. N-1``).
        settings: Push settings.
    """

    def __init__(self, robot: Robot, traj: Trajectory, knot: int, settings: PushSettings | None = None) -> None:
        if tuple(traj.foot_frames) != tuple(robot.feet):
            raise SimError(f"trajectory feet {list(traj.foot_frames)} differ from the robot's {list(robot.feet)}")
        if not 0 <= knot < traj.n_knots - 1:
            raise SimError(f"knot must be in 0 .. {traj.n_knots - 2} (a knot with torques), got {knot}")
        self.robot, self.traj, self.knot = robot, traj, knot
        self.settings = settings or PushSettings()
        self.sim = SimModel(robot, ground_of(traj, robot, knot), self.settings.mjcf, q_contact=traj.q[knot])
        st = self.settings
        if st.realism is not None:
            st.realism.apply_to_model(self.sim)
        self.k_tau = decision_rule_gains(robot, traj, knot) if st.response == "decision_rule" and not st.wbc else None
        if st.wbc is not None:  # the whole-body QP
            self.controller, self.hold = st.wbc.knot_controller(self.sim, traj, knot, st.realism)
            return
        gains = st.gains or PdGains.for_robot(robot, q=traj.q[knot], feedback=st.feedback,
                                              timestep_s=self.sim.timestep_s, rate_hz=st.control_rate_hz)
        self.controller = TrackingController(self.sim, gains, st.control_rate_hz, st.feedback)
        self.hold = KnotHold(traj, robot.layout, knot)

    def settle(self) -> StabilityMonitor:
        """Reset to the knot at rest and settle; returns a monitor with fresh references."""
        s = self.settings
        self.sim.set_state(self.traj.q[self.knot])
        planned = self.traj.hand_force[self.knot]
        run_loop(self.controller, self.hold, s.settle_s, t0_s=-s.settle_s,
                 disturbance=(lambda t_s: apply_hand_force(self.sim, planned)) if np.any(planned != 0) else None)
        monitor = StabilityMonitor(self.sim, s.thresholds, check_hand=True)
        monitor.reset(self.hold.stance(0.0))
        return monitor

    def run(self, direction: PushDirection, observer: Observer | None = None,
            after_failure_s: float = 0.0) -> PushOutcome:
        """Push along ``direction`` until failure or ``max_force_N``.

        ``observer(t_s, force_N)`` is called after every control tick with the reference time
        [s] and the applied force (world, [N]), e.g. to record the run; ``after_failure_s``
        keeps the ramp going that long after a failure (for a recording; the outcome is that
        of the failure)."""
        s = self.settings
        monitor = self.settle()
        push = HandForce(self.sim, direction.vector, s.ramp_N_s, t0_s=0.0,
                         planned_N=self.traj.hand_force[self.knot])
        nf = len(self.robot.feet)
        onset = {"slip": np.full(nf, np.nan), "lift": np.full(nf, np.nan)}
        state = {"mode": FailureMode.NONE, "foot": "", "saturated": np.zeros(self.robot.n_joints, bool)}
        th = s.thresholds

        def watch(t_s: float, tau: NDArray[np.float64], saturated: NDArray[np.bool_]) -> bool:  # noqa: ARG001
            mode, foot, meas = monitor.check()
            for key, value, limit in (("slip", meas.slip_m, th.slip_m), ("lift", meas.lift_m, th.lift_m)):
                new = np.isnan(onset[key]) & monitor.in_stance & (value > s.onset_fraction * limit)
                onset[key][new] = push.magnitude_N
            state["saturated"] = saturated
            if observer is not None:
                observer(t_s, push.magnitude_N * push.direction)
            if mode is not FailureMode.NONE:
                state["mode"], state["foot"], state["at_N"] = mode, foot, push.magnitude_N
                return True
            return False

        reference = self.hold if self.k_tau is None else ForceFeedforward(self.hold, self.k_tau, push)
        if isinstance(perfect := getattr(self.controller, "estimator", None), PerfectEstimate):
            perfect.source = push  # the WBC's perfect estimate reads the push
        t_end = run_loop(self.controller, reference, s.max_force_N / s.ramp_N_s, t0_s=0.0, disturbance=push,
                         monitor=watch)
        if after_failure_s > 0 and state["mode"] is not FailureMode.NONE:
            def keep_observing(t_s: float, tau: NDArray[np.float64], saturated: NDArray[np.bool_]) -> bool:  # noqa: ARG001
                if observer is not None:
                    observer(t_s, push.magnitude_N * push.direction)
                return False

            run_loop(self.controller, reference, after_failure_s, t0_s=t_end, disturbance=push,
                     monitor=keep_observing)
        self.sim.data.xfrc_applied[:] = 0.0
        mode = state["mode"]
        failed = mode is not FailureMode.NONE
        at_failure = float(min(state["at_N"], s.max_force_N)) if failed else float(s.max_force_N)
        capacity = at_failure
        if mode in (FailureMode.SLIP, FailureMode.LIFT):
            start = onset[mode.value][self.robot.feet.index(state["foot"])]
            capacity = float(start) if np.isfinite(start) else at_failure
        joints = self.robot.joint_names
        return PushOutcome(
            name=direction.name,
            direction=tuple(float(x) for x in direction.vector),
            failed=failed,
            capacity_N=capacity,
            force_at_failure_N=at_failure,
            mode=mode.value,
            foot=state["foot"],
            saturated=tuple(joints[i] for i in np.flatnonzero(state["saturated"])),
            worst=dict(monitor.worst),
        )


_FORKED: KnotPush | None = None  # set in the parent before forking; read by the workers


def _run_forked(item: tuple[int, PushDirection]) -> tuple[int, PushOutcome]:
    assert _FORKED is not None
    return item[0], _FORKED.run(item[1])


def run_pushes(
    setup: KnotPush,
    directions: list[PushDirection],
    processes: int = 2,
    progress: bool = True,
) -> list[PushOutcome]:
    """Push ``setup`` in every direction (``processes`` worker processes, forked); outcomes in
    the order of ``directions``. Each run resets the simulation, so the result of a direction
    does not depend on the process or the order."""
    if processes < 1:
        raise SimError(f"processes must be >= 1, got {processes}")
    from tqdm import tqdm

    items = list(enumerate(directions))
    bar = tqdm(total=len(items), desc=f"push knot {setup.knot}", unit="dir", disable=not progress, leave=False)
    results: dict[int, PushOutcome] = {}
    try:
        if processes == 1 or len(items) == 1:
            for i, d in items:
                results[i] = setup.run(d)
                bar.update()
        else:
            global _FORKED
            _FORKED = setup
            try:
                with multiprocessing.get_context("fork").Pool(min(processes, len(items))) as pool:
                    for i, outcome in pool.imap_unordered(_run_forked, items):
                        results[i] = outcome
                        bar.update()
            finally:
                _FORKED = None
    finally:
        bar.close()
    return [results[i] for i in range(len(items))]

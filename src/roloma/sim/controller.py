"""The tracking controller of the paper: per joint, feed-forward torque plus PD, at 400 Hz.

``tau = clip(tau_ff + kp (q_ref - q) + kd (v_ref - v), -tau_max, tau_max)`` [N m] per joint;
the base is not actuated. The paper (Sec. IV, footnote) commands "each joint of the quadruped
with feedforward torque and feedback on position and velocity. Position, velocity, and torque
references are updated at 400 Hz"; it gives no gains. Two readings (``feedback``):

* ``"drive"`` (default): the references ``q_ref, v_ref, tau_ff`` are updated at 400 Hz and held
  (zero-order hold); the PD law uses the measured joint state at every physics step, as the
  robot's drives (and the arm's own velocity controller) close their joint loops faster than
  the references arrive. Gains up to ``kp = 1000 N m/rad`` are stable.
* ``"hold"``: the whole torque is computed at 400 Hz from the state measured at the tick and
  held for 2.5 ms. The hold's delay limits the gains (``kp = 300``, ``kd = 6`` by default, less
  on light distal joints), which leaves the hand compliant (a few mm/N at the nominal pose).

:func:`run_loop` steps a :class:`~roloma.sim.model.SimModel` under this controller, calling
an optional disturbance and a monitor at every control tick.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Protocol

import numpy as np
import pinocchio as pin
from numpy.typing import NDArray

from ..robot import Robot
from .errors import SimError, import_mujoco
from .model import SimModel
from .reference import JointReference

#: Feedback modes of :class:`TrackingController`.
FEEDBACK_MODES = ("hold", "drive")
#: The paper's reference (here: command) rate [Hz].
CONTROL_RATE_HZ = 400.0

#: Default PD gains per limb and feedback mode: (kp [N m/rad], kd [N m s/rad]). The paper
#: gives none; these are the stiffest round values that play the wheel plan and hold the
#: nominal pose without oscillation on this model (the lightest joints are scaled down, see
#: :meth:`PdGains.for_robot`).
DEFAULT_GAINS = {
    "hold": {"leg": (300.0, 6.0), "arm": (300.0, 6.0)},
    "drive": {"leg": (1000.0, 10.0), "arm": (1000.0, 10.0)},
}
#: Discrete stability limits of a PD on a joint of effective inertia ``I`` [kg m^2] whose
#: feedback is refreshed every ``dt`` [s]: ``kd dt / I <= KD_RATIO`` and
#: ``kp dt^2 / I <= KP_RATIO`` (with margin: the hold adds up to ``dt`` of delay).
KD_RATIO = 0.5
KP_RATIO = 0.1


class Reference(Protocol):
    """Anything that gives joint references at a time [s] (see :mod:`roloma.sim.reference`)."""

    def joints(self, t_s: float) -> JointReference: ...


@dataclass(frozen=True)
class PdGains:
    """Joint PD gains, robot joint order.

    Attributes:
        kp: Position gains [N m/rad], (n_j,).
        kd: Velocity gains [N m s/rad], (n_j,).
    """

    kp: NDArray[np.float64]
    kd: NDArray[np.float64]

    def __post_init__(self) -> None:
        kp, kd = np.asarray(self.kp, dtype=float), np.asarray(self.kd, dtype=float)
        if kp.shape != kd.shape or kp.ndim != 1:
            raise SimError(f"kp and kd must be vectors of the same length, got {kp.shape} and {kd.shape}")
        if not (np.all(np.isfinite(kp)) and np.all(np.isfinite(kd)) and np.all(kp >= 0) and np.all(kd >= 0)):
            raise SimError("PD gains must be finite and non-negative")
        object.__setattr__(self, "kp", kp)
        object.__setattr__(self, "kd", kd)

    @classmethod
    def for_robot(
        cls,
        robot: Robot,
        leg: tuple[float, float] | None = None,
        arm: tuple[float, float] | None = None,
        q: NDArray[np.float64] | None = None,
        feedback: str = "drive",
        timestep_s: float = 5e-4,
        rate_hz: float = CONTROL_RATE_HZ,
    ) -> PdGains:
        """Per-limb gains: joints that support the hand get ``arm``, the others ``leg``
        (defaults: :data:`DEFAULT_GAINS` of ``feedback``).

        Each joint's pair is then scaled down by the same factor, if needed, to satisfy
        :data:`KD_RATIO` and :data:`KP_RATIO` with its effective inertia
        ``I_j = 1 / (M(q)^-1)_jj`` (the inertia it drives when every other coordinate,
        the floating base included, is free: a lower bound, so the rule is conservative) and the
        feedback period ``dt`` (``1 / rate_hz`` for ``"hold"``, ``timestep_s`` for ``"drive"``).
        ``q`` defaults to the nominal pose.
        """
        if feedback not in FEEDBACK_MODES:
            raise SimError(f"feedback must be one of {FEEDBACK_MODES}, got {feedback!r}")
        leg = leg or DEFAULT_GAINS[feedback]["leg"]
        arm = arm or DEFAULT_GAINS[feedback]["arm"]
        model = robot.model
        hand_joint = model.frames[robot.frame_id(robot.hand)].parentJoint
        arm_names = {model.names[j] for j in model.supports[hand_joint] if j > 1}
        q = robot.q_nominal if q is None else np.asarray(q, dtype=float)
        m = pin.crba(model, model.createData(), robot.layout.q_to_pinocchio(q))
        m = np.triu(m) + np.triu(m, 1).T
        inertia = 1.0 / np.diag(np.linalg.inv(m))[robot.layout.joints]
        gains = np.array([arm if name in arm_names else leg for name in robot.joint_names], dtype=float)
        kp, kd = gains[:, 0], gains[:, 1]
        dt = 1.0 / rate_hz if feedback == "hold" else timestep_s
        with np.errstate(divide="ignore"):
            limits = [np.ones_like(kp), KD_RATIO * inertia / (kd * dt), KP_RATIO * inertia / (kp * dt**2)]
            scale = np.minimum.reduce(limits)
        return cls(kp=kp * scale, kd=kd * scale)


class TrackingController:
    """Feed-forward plus PD per joint, with references (or torques) held between ticks.

    Args:
        sim: The simulation (its timestep must divide the control period).
        gains: PD gains.
        rate_hz: Control rate [Hz].
        feedback: ``"drive"`` (default): the references (position, rate, feed-forward torque)
            are updated at ``rate_hz`` and held, the PD law runs at every physics step, as on
            drives with their own joint loop; ``"hold"``: the whole torque is computed at
            ``rate_hz`` and held.

    Both modes use MuJoCo's affine actuators, ``force = g ctrl + b1 q + b2 q_dot`` clipped to
    ``forcerange = +-tau_max``, set up here: ``"hold"`` writes the torque (``g = 1``,
    ``b = 0``, ``ctrl = tau``); ``"drive"`` runs the PD inside the physics step (``b1 = -kp``,
    ``b2 = -kd``, ``g ctrl = tau_ff + kp q_ref + kd v_ref``), so that it costs no Python per
    step (MuJoCo's ``implicitfast`` integrator treats the ``-kd q_dot`` term implicitly).
    """

    def __init__(self, sim: SimModel, gains: PdGains, rate_hz: float = CONTROL_RATE_HZ,
                 feedback: str = "drive") -> None:
        n = sim.robot.n_joints
        if gains.kp.shape != (n,):
            raise SimError(f"gains have {gains.kp.shape[0]} joints, the robot {n}")
        if rate_hz <= 0:
            raise SimError(f"rate_hz must be positive, got {rate_hz}")
        steps = 1.0 / (rate_hz * sim.timestep_s)
        if abs(steps - round(steps)) > 1e-6 or round(steps) < 1:
            raise SimError(
                f"the control period 1/{rate_hz} s is not a whole number of physics steps of {sim.timestep_s} s"
            )
        if feedback not in FEEDBACK_MODES:
            raise SimError(f"feedback must be one of {FEEDBACK_MODES}, got {feedback!r}")
        self.feedback = feedback
        self.sim = sim
        self.gains = gains
        self.rate_hz = float(rate_hz)
        self.steps_per_tick = int(round(steps))
        self.tau_max = np.asarray(sim.robot.tau_max, dtype=float)
        self._configure_actuators()

    def _configure_actuators(self) -> None:
        mujoco = import_mujoco()
        m, act = self.sim.model, self.sim.actuators
        m.actuator_gaintype[act] = mujoco.mjtGain.mjGAIN_FIXED
        m.actuator_biastype[act] = mujoco.mjtBias.mjBIAS_AFFINE
        m.actuator_biasprm[act] = 0.0
        m.actuator_gainprm[act] = 0.0
        if self.feedback == "drive":
            # g = kp where kp > 0 (ctrl is then a position), 1 otherwise (ctrl is a torque)
            self._gain = np.where(self.gains.kp > 0, self.gains.kp, 1.0)
            m.actuator_biasprm[act, 1] = -self.gains.kp
            m.actuator_biasprm[act, 2] = -self.gains.kd
        else:
            self._gain = np.ones_like(self.gains.kp)
        m.actuator_gainprm[act, 0] = self._gain

    @property
    def period_s(self) -> float:
        return 1.0 / self.rate_hz

    def torque(self, ref: JointReference) -> NDArray[np.float64]:
        """The unclipped PD-plus-feed-forward torque [N m] at the measured joint state."""
        sim = self.sim
        return (ref.tau_ff_Nm + self.gains.kp * (ref.q_rad - sim.joint_positions)
                + self.gains.kd * (ref.v_rad_s - sim.joint_velocities))

    def apply(self, ref: JointReference) -> None:
        """Write the controls of one tick (held until the next one)."""
        d, act = self.sim.data, self.sim.actuators
        if self.feedback == "drive":
            d.ctrl[act] = (ref.tau_ff_Nm + self.gains.kp * ref.q_rad + self.gains.kd * ref.v_rad_s) / self._gain
        else:
            d.ctrl[act] = np.clip(self.torque(ref), -self.tau_max, self.tau_max)

    def applied(self) -> tuple[NDArray[np.float64], NDArray[np.bool_]]:
        """The actuator torques [N m] of the last physics step and which are at their limit."""
        tau = self.sim.data.actuator_force[self.sim.actuators].copy()
        return tau, np.abs(tau) >= self.tau_max * (1.0 - 1e-9)


Disturbance = Callable[[float], None]
"""Called with the time [s] at the start of every control tick, before its physics steps (e.g.
sets ``xfrc_applied``, then held over the tick's 2.5 ms)."""
Monitor = Callable[[float, NDArray[np.float64], NDArray[np.bool_]], bool]
"""Called after every control tick with the time [s], the torques of the last physics step
[N m] and their saturation flags; returning True stops the loop."""


def run_loop(
    controller: TrackingController,
    reference: Reference,
    duration_s: float,
    t0_s: float = 0.0,
    disturbance: Disturbance | None = None,
    monitor: Monitor | None = None,
) -> float:
    """Run ``duration_s`` of closed loop from reference time ``t0_s``; returns the reference time
    reached (earlier than ``t0_s + duration_s`` if ``monitor`` stopped the loop).

    The simulation state is advanced in place; the reference time of tick ``i`` is
    ``t0_s + i / rate_hz``.
    """
    mujoco = import_mujoco()
    sim = controller.sim
    m, d = sim.model, sim.data
    ticks = int(round(duration_s * controller.rate_hz))
    steps = controller.steps_per_tick
    t = t0_s
    for i in range(ticks):
        t = t0_s + i * controller.period_s
        controller.apply(reference.joints(t))
        if disturbance is not None:
            disturbance(t)
        mujoco.mj_step(m, d, nstep=steps)
        if not np.all(np.isfinite(d.qpos)):
            raise SimError(f"the simulation diverged at t = {t:.4f} s (non-finite state)")
        t = t0_s + (i + 1) * controller.period_s
        if monitor is not None:
            tau, saturated = controller.applied()
            if monitor(t, tau, saturated):
                break
    return t

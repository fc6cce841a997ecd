"""The whole-body QP (:mod:`.wbc`) as a torque controller of the simulation, and its references.

:class:`WbcController` has the interface :func:`roloma.sim.controller.run_loop` expects
(``sim``, ``rate_hz``, ``period_s``, ``steps_per_tick``, ``apply(ref)``, ``applied()``): at
every tick (default 1 kHz) it reads the simulated state (an ideal state estimator: joint
encoders plus the base pose and twist), asks its *estimator* for the external hand force,
solves the QP and writes the torques, held over the tick (MuJoCo's actuators as pure torque
sources). The references are whole-body ones (:class:`WbcPlanReference` for a playback,
:class:`WbcKnotHold` for a push test; :mod:`roloma.sim.wbc_reference`). In a stepping plan the
controller decides when a landing foot becomes a contact (when it touches) and ramps its load in.

Estimators (``estimate(q, v, tau_prev, stance, dt_s) -> f_hat`` [N], world frame, and
``reset(q, v)``): :class:`NoEstimate` (zero), :class:`PerfectEstimate` (the applied push, one
tick late: the decision-rule test's ideal wrist sensor) and
:class:`roloma.sim.observer.MomentumObserver`.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field, replace
from typing import Protocol

import numpy as np
from numpy.typing import NDArray

from ..trajectory import Trajectory
from .errors import SimError, import_mujoco
from .model import SimModel
from .observer import ObserverSettings
from .realism import Realism
from .swing import SWING_HEIGHT_M, SWING_KINDS, TOUCHDOWN_SEARCH_SPEED_M_S, SwingPaths, early_touchdowns
from .wbc import WbcSettings, WholeBodyQp, WholeBodyReference
from .wbc_reference import (  # noqa: F401 - re-exported
    FORCE_RAMP_S, WbcKnotHold, WbcPlanReference, decision_rule_force_gains, ramp_cap, robot_weight_N,
)

#: Default WBC rate [Hz] (a torque update every two 0.5 ms physics steps).
WBC_RATE_HZ = 1000.0
#: Default weight of the CoM task in the playback of a stepping plan [1/(m/s^2)^2].
STEPPING_COM_WEIGHT = 10.0
#: Default fraction of the plan's friction coefficient in the QP's pyramids in the playback of
#: a stepping plan: at the pyramid's edge MuJoCo's soft contacts creep (the bucket's three-leg
#: phases load a foot with 20 N at the edge, and it slides 7 cm).
STEPPING_FRICTION_SCALE = 0.8
#: Default smallest normal force of a stance foot in a playback [N].
MIN_NORMAL_FORCE_N = 20.0
#: A landing foot within this distance above its planned position is a contact [m] (0: when it
#: touches: a foot taken as a contact before it bears load makes the QP lean on it).
TOUCHDOWN_TOLERANCE_M = 0.0


class Estimator(Protocol):
    """An external hand-force estimator (world frame [N])."""

    def reset(self, q: NDArray[np.float64], v: NDArray[np.float64]) -> None: ...

    def estimate(self, q: NDArray[np.float64], v: NDArray[np.float64], tau_prev: NDArray[np.float64],
                 stance: NDArray[np.bool_], dt_s: float) -> NDArray[np.float64]: ...


class NoEstimate:
    """No force estimate (the WBC then meets a push by feedback only)."""

    #: False: the controller adds the plan's hand force (a rope's pull) to the estimate.
    measures_total = False

    def reset(self, q: NDArray[np.float64], v: NDArray[np.float64]) -> None:  # noqa: ARG002
        return None

    def estimate(self, q, v, tau_prev, stance, dt_s) -> NDArray[np.float64]:  # noqa: ANN001, ARG002
        return np.zeros(3)


class PerfectEstimate(NoEstimate):
    """The force of ``source`` (a :class:`~roloma.sim.push.HandForce`, or None: zero) when the
    tick's torques are computed, i.e. the previous tick's push (one tick of sensor delay);
    :meth:`reset` (the start of a run) forgets the source."""

    def __init__(self, source=None) -> None:  # noqa: ANN001 - HandForce | None
        self.source = source

    def reset(self, q: NDArray[np.float64], v: NDArray[np.float64]) -> None:  # noqa: ARG002
        self.source = None

    def estimate(self, q, v, tau_prev, stance, dt_s) -> NDArray[np.float64]:  # noqa: ANN001, ARG002
        if self.source is None:
            return np.zeros(3)
        return self.source.magnitude_N * self.source.direction


class WbcController:
    """Whole-body QP torque control of a :class:`SimModel` at ``rate_hz``.

    Args:
        sim: The simulation (the control period must be a whole number of physics steps).
        normals: (n_feet, 3) ground normals of the pyramids.
        mu: Friction coefficient of the pyramids.
        settings: QP settings.
        rate_hz: Control rate [Hz].
        estimator: Hand force estimator (default none).
        realism: Noise and delays of the readings and torques (its sensing part; the model
            mismatch is applied to ``sim`` by the caller).

        force_ramp_s: Loading ramp of a foot's normal force after its touch-down [s].
        touchdown_tolerance_m: A foot scheduled to land becomes a contact when MuJoCo reports
            its contact with the ground or its point is within this distance above its planned
            position along the normal [m] (until then it keeps tracking its path, which after the
            planned touch-down descends until the foot touches: the touch-down search of
            :mod:`.swing`).
        early_touchdown: A swinging foot that touches the ground before its planned touch-down,
            while its swing path descends (:func:`~roloma.sim.swing.early_touchdowns`), becomes
            a contact there and then (anchored where it touched, loaded by the ramp), and stays
            one through its scheduled stance (False: it keeps tracking its path into the ground
            until the schedule has it land).

    The stance feet's Baumgarte anchors are their positions when the run starts (simulation
    time 0, i.e. after :meth:`SimModel.set_state`) and when a foot becomes a contact. The
    contact set (:attr:`contact_set`) is the reference's stance flags, except that a landing
    foot joins it only when it touches (above; a foot that lands late is not loaded before, and
    its ramp starts when it touches), and a swinging foot that touches early joins it then
    (``early_touchdown``); its normal force is then capped by the robot's
    weight times a ramp from 0 to 1 over ``force_ramp_s`` (the impact is not met by a force step).
    """

    def __init__(self, sim: SimModel, normals: NDArray[np.float64], mu: float,
                 settings: WbcSettings | None = None, rate_hz: float = WBC_RATE_HZ,
                 estimator: Estimator | None = None, realism: Realism | None = None,
                 force_ramp_s: float = FORCE_RAMP_S, touchdown_tolerance_m: float = TOUCHDOWN_TOLERANCE_M,
                 early_touchdown: bool = True) -> None:
        steps = 1.0 / (rate_hz * sim.timestep_s)
        if rate_hz <= 0 or abs(steps - round(steps)) > 1e-6 or round(steps) < 1:
            raise SimError(f"the WBC period 1/{rate_hz} s is not a whole number of physics steps of "
                           f"{sim.timestep_s} s")
        if force_ramp_s < 0 or touchdown_tolerance_m < 0:
            raise SimError(f"force_ramp_s and touchdown_tolerance_m must be >= 0, got {force_ramp_s}, "
                           f"{touchdown_tolerance_m}")
        self.sim, self.rate_hz, self.steps_per_tick = sim, float(rate_hz), int(round(steps))
        settings = settings or WbcSettings()
        mu = settings.friction_coefficient or mu
        self.qp = WholeBodyQp(sim.robot, normals, mu, settings)
        self.estimator: Estimator = estimator or NoEstimate()
        self.channel = realism.channel(self.rate_hz) if realism is not None else None
        self.tau_max = np.asarray(sim.robot.tau_max, dtype=float)
        nf = len(sim.robot.feet)
        self.anchors = np.zeros((nf, 3))
        self.force_ramp_s, self.touchdown_tolerance_m = float(force_ramp_s), float(touchdown_tolerance_m)
        self.weight_N = robot_weight_N(sim.robot)
        self.normals = np.asarray(normals, dtype=float).reshape(nf, 3)
        self.touchdown_s = np.full(nf, -np.inf)
        self.early_touchdown = bool(early_touchdown)
        #: feet held as contacts since an early touch-down, until the schedule has them in stance
        self.early = np.zeros(nf, dtype=bool)
        self._stance: NDArray[np.bool_] | None = None
        self.last_estimate = np.zeros(3)
        self.solve_times_s: list[float] = []
        self.tick_times_s: list[float] = []  # the whole apply(): state, estimate, build, solve
        mujoco = import_mujoco()
        m, act = sim.model, sim.actuators
        m.actuator_gaintype[act] = mujoco.mjtGain.mjGAIN_FIXED
        m.actuator_biastype[act] = mujoco.mjtBias.mjBIAS_AFFINE
        m.actuator_biasprm[act] = 0.0
        m.actuator_gainprm[act] = 0.0
        m.actuator_gainprm[act, 0] = 1.0

    @property
    def contact_set(self) -> NDArray[np.bool_] | None:
        """(n_feet,) the feet the controller holds as contacts (None before the first tick)."""
        return None if self._stance is None else self._stance.copy()

    @property
    def period_s(self) -> float:
        return 1.0 / self.rate_hz

    def reset(self) -> None:
        """Forget the previous run (anchors, warm start, estimator)."""
        self._stance = None
        self.qp.reset()
        q, v = self.sim.state()
        self.estimator.reset(q, v)
        if self.channel is not None:
            self.channel.reset()

    def _update_contacts(self, ref: WholeBodyReference) -> tuple[NDArray[np.bool_], NDArray[np.float64] | None]:
        """The tick's contact set and normal-force caps (see the class docstring)."""
        sim = self.sim
        t_s = float(sim.data.time)
        scheduled = np.asarray(ref.stance, dtype=bool)
        if t_s == 0.0 or self._stance is None:
            self.reset()
            self.anchors[:] = sim.foot_positions()
            self._stance = scheduled.copy()
            self.touchdown_s[:] = -np.inf
            self.early[:] = False
        landing = scheduled & ~self._stance
        swinging = ~scheduled & ~self._stance
        early = np.zeros_like(landing)
        if self.early_touchdown and ref.swing_targets is not None and swinging.any():
            early = swinging & early_touchdowns(sim.feet_in_contact(), ref.swing_targets, self.normals)
        new = early.copy()
        if landing.any():
            feet = sim.foot_positions()
            planned = np.array([p for p, _, _ in self.qp.planned_feet(ref)])
            gap = np.einsum("ij,ij->i", feet - planned, self.normals)
            new |= landing & (sim.feet_in_contact() | (gap <= self.touchdown_tolerance_m))
        if new.any():
            self.anchors[new] = sim.foot_positions()[new]
            self.touchdown_s[new] = t_s
        self.early = (self.early | early) & ~scheduled  # scheduled: an ordinary stance foot from now on
        self._stance = (self._stance & (scheduled | self.early)) | new
        loading = ramp_cap(self.weight_N, t_s - self.touchdown_s, self.force_ramp_s)
        caps = loading if ref.normal_force_cap_N is None else np.minimum(loading, ref.normal_force_cap_N)
        return self._stance.copy(), None if np.all(np.isinf(caps)) else caps

    def apply(self, ref: WholeBodyReference) -> None:
        """Solve the tick's QP at the measured state and write the torques (held over the tick)."""
        sim = self.sim
        t0 = time.perf_counter()
        stance, caps = self._update_contacts(ref)
        q, v = sim.state()
        tau_prev = sim.data.actuator_force[sim.actuators].copy()
        if self.channel is not None:
            q, v, tau_prev = self.channel.measure(q, v, tau_prev, sim.robot.layout.joints)
        f_hat = np.asarray(self.estimator.estimate(q, v, tau_prev, stance, self.period_s), dtype=float)
        if not getattr(self.estimator, "measures_total", False):
            f_hat = f_hat + ref.planned_hand_force_N  # the environment's planned force, known
        self.last_estimate = f_hat
        ref = WholeBodyReference(ref.q, ref.v, ref.a, ref.tau, ref.forces, stance, f_hat, ref.force_gain,
                                 normal_force_cap_N=caps, planned_hand_force_N=ref.planned_hand_force_N,
                                 swing_targets=ref.swing_targets, min_normal_force_N=ref.min_normal_force_N)
        x = self.qp.solve(q, v, ref, self.anchors)
        self.solve_times_s.append(self.qp.solve_time_s)
        nv = self.qp.nv
        tau = np.clip(x[nv:nv + self.qp.nj], -self.tau_max, self.tau_max)
        sim.data.ctrl[sim.actuators] = tau if self.channel is None else self.channel.command(tau)
        self.tick_times_s.append(time.perf_counter() - t0)

    def applied(self) -> tuple[NDArray[np.float64], NDArray[np.bool_]]:
        """The actuator torques [N m] of the last physics step and which are at their limit."""
        tau = self.sim.data.actuator_force[self.sim.actuators].copy()
        return tau, np.abs(tau) >= self.tau_max * (1.0 - 1e-9)


#: Hand force estimators of :class:`WbcOptions`.
ESTIMATORS = ("observer", "perfect", "none")
#: Force references of :class:`WbcOptions` in a push test.
FORCE_REFERENCES = ("decision_rule", "plan")
#: Swing-foot references of :class:`WbcOptions`.
SWINGS = SWING_KINDS


@dataclass(frozen=True)
class WbcOptions:
    """The WBC as the controller of a playback or a push test.

    Attributes:
        qp: QP settings.
        rate_hz: Control rate [Hz].
        estimator: The hand force in the QP's dynamics: ``"observer"`` (default,
            :class:`~roloma.sim.observer.MomentumObserver` with ``observer`` settings),
            ``"perfect"`` (the applied push, one tick late) or ``"none"``.
        observer: Observer settings.
        forces: Force reference of a push test: ``"decision_rule"`` (default,
            ``lambda_k + K_lambda f_hat`` with the SUF's gains: the planned redistribution, cut
            by the cones beyond ``rho``) or ``"plan"`` (``lambda_k``: the QP changes the forces
            least, within the cones; on the robust wheel plan, whose feet are loaded at the
            pyramid's corners, that slips at 0.82 rho against 1.00 rho).
        force_ramp_s: Unloading ramp of a foot's normal force before its lift-off and loading
            ramp after its touch-down [s] (:mod:`.wbc_reference`; 0: steps).
        touchdown_tolerance_m, early_touchdown: See :class:`WbcController`.
        swing: ``"smooth"`` (default): the swing feet follow smooth paths between the plan's
            footholds (:mod:`roloma.sim.swing`, apex ``swing_height_m`` [m]); ``"plan"``: a
            spline through the plan's foot points at its knots.
        swing_height_m: Apex of the smooth swing paths [m].
        touchdown_search_speed_m_s: Speed of the swing paths' touch-down search after the
            planned touch-down [m/s] (:mod:`roloma.sim.swing`; 0: the path stops at the
            foothold, and a foot that comes to rest above the ground never lands).
        min_normal_force_N: Smallest normal force of a stance foot in a playback [N] (its cap
            permitting; push tests have none): the QP may not unload a stance foot to serve the
            motion tasks (at a lift-off it would unload the diagonal foot and tip the robot).
        stepping_com_weight: In the playback of a plan with swing phases, the weight of a
            centre-of-mass task (:class:`~roloma.sim.wbc.WbcWeights`' ``com``, if that is 0):
            the smooth swing paths move the legs' mass elsewhere than the plan, and the plans'
            CoM keeps only a few centimetres inside the support triangle, so the base must
            move to keep the plan's CoM, not the plan's base position.
        stepping_friction_scale: In the playback of a plan with swing phases, the QP's
            pyramids use this fraction of the plan's friction coefficient (unless
            ``qp.friction_coefficient`` is set): the QP's solution in a three-leg phase is
            nearly determined, and it puts a lightly loaded foot's tangential force at the
            pyramid's edge, where MuJoCo's soft contacts creep (1: the plan's pyramids).
    """

    qp: WbcSettings = field(default_factory=WbcSettings)
    rate_hz: float = WBC_RATE_HZ
    estimator: str = "observer"
    observer: ObserverSettings = field(default_factory=ObserverSettings)
    forces: str = "decision_rule"
    force_ramp_s: float = FORCE_RAMP_S
    touchdown_tolerance_m: float = TOUCHDOWN_TOLERANCE_M
    early_touchdown: bool = True
    swing: str = "smooth"
    swing_height_m: float = SWING_HEIGHT_M
    touchdown_search_speed_m_s: float = TOUCHDOWN_SEARCH_SPEED_M_S
    min_normal_force_N: float = MIN_NORMAL_FORCE_N
    stepping_com_weight: float = STEPPING_COM_WEIGHT
    stepping_friction_scale: float = STEPPING_FRICTION_SCALE

    def __post_init__(self) -> None:
        if self.estimator not in ESTIMATORS:
            raise SimError(f"estimator must be one of {ESTIMATORS}, got {self.estimator!r}")
        if self.forces not in FORCE_REFERENCES:
            raise SimError(f"forces must be one of {FORCE_REFERENCES}, got {self.forces!r}")
        if self.swing not in SWINGS:
            raise SimError(f"swing must be one of {SWINGS}, got {self.swing!r}")
        if not 0 < self.stepping_friction_scale <= 1:
            raise SimError(f"stepping_friction_scale must be in (0, 1], got {self.stepping_friction_scale}")

    def controller(self, sim: SimModel, traj: Trajectory, realism: Realism | None = None,
                   qp: WbcSettings | None = None) -> WbcController:
        """The WBC of ``sim`` with the pyramids of ``traj``, this estimator and the sensing part of
        ``realism`` (QP settings ``qp``, default :attr:`qp`)."""
        from .observer import MomentumObserver

        kind = self.estimator
        estimator = (PerfectEstimate() if kind == "perfect" else NoEstimate() if kind == "none"
                     else MomentumObserver(sim.robot, traj.contact_normals, self.observer))
        return WbcController(sim, traj.contact_normals, traj.friction_coefficient, qp or self.qp, self.rate_hz,
                             estimator=estimator, realism=realism, force_ramp_s=self.force_ramp_s,
                             touchdown_tolerance_m=self.touchdown_tolerance_m, early_touchdown=self.early_touchdown)

    def plan_controller(self, sim: SimModel, traj: Trajectory,
                        realism: Realism | None = None) -> tuple[WbcController, WbcPlanReference]:
        """The WBC and the plan's whole-body reference, for a playback."""
        qp = self.qp
        stepping = not np.all(traj.contact_schedule)
        if stepping and qp.weights.com == 0:
            qp = replace(qp, weights=replace(qp.weights, com=self.stepping_com_weight))
        if stepping and qp.friction_coefficient is None:
            qp = replace(qp, friction_coefficient=self.stepping_friction_scale * traj.friction_coefficient)
        swing = SwingPaths(sim.robot, traj, self.swing_height_m, self.swing,
                           search_speed_m_s=self.touchdown_search_speed_m_s)
        reference = WbcPlanReference(traj, sim.robot.layout, self.force_ramp_s, caps=True, swing=swing,
                                     min_normal_force_N=self.min_normal_force_N)
        return self.controller(sim, traj, realism, qp), reference

    def knot_controller(self, sim: SimModel, traj: Trajectory, knot: int,
                        realism: Realism | None = None) -> tuple[WbcController, WbcKnotHold]:
        """The WBC and the hold of ``knot``, for a push test."""
        gain = decision_rule_force_gains(sim.robot, traj, knot) if self.forces == "decision_rule" else None
        return self.controller(sim, traj, realism), WbcKnotHold(traj, sim.robot.layout, knot, force_gain=gain)

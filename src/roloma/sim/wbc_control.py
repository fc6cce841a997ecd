"""The whole-body QP (:mod:`.wbc`) as a torque controller of the simulation, and its references.

:class:`WbcController` has the interface :func:`roloma.sim.controller.run_loop` expects
(``sim``, ``rate_hz``, ``period_s``, ``steps_per_tick``, ``apply(ref)``, ``applied()``): at
every tick (default 1 kHz) it reads the simulated state (an ideal state estimator: joint
encoders plus the base pose and twist), asks its *estimator* for the external hand force,
solves the QP and writes the torques, held over the tick (MuJoCo's actuators as pure torque
sources). The references are whole-body ones (:class:`WbcPlanReference` for a playback,
:class:`WbcKnotHold` for a push test).

Estimators (``estimate(q, v, tau_prev, stance, dt_s) -> f_hat`` [N], world frame, and
``reset(q, v)``): :class:`NoEstimate` (zero), :class:`PerfectEstimate` (the applied push, one
tick late: the decision-rule test's ideal wrist sensor) and
:class:`roloma.sim.observer.MomentumObserver`.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np
import pinocchio as pin
from numpy.typing import NDArray

from ..mrp import matrix_to_mrp, mrp_to_matrix
from ..layout import ConfigLayout
from ..robot import Robot
from ..trajectory import Trajectory
from .decision_rule import knot_decision_rule
from .errors import SimError, import_mujoco
from .model import SimModel
from .observer import ObserverSettings
from .realism import Realism
from .wbc import WbcSettings, WholeBodyQp, WholeBodyReference

#: Default WBC rate [Hz] (a torque update every two 0.5 ms physics steps).
WBC_RATE_HZ = 1000.0


class Estimator(Protocol):
    """An external hand-force estimator (world frame [N])."""

    def reset(self, q: NDArray[np.float64], v: NDArray[np.float64]) -> None: ...

    def estimate(self, q: NDArray[np.float64], v: NDArray[np.float64], tau_prev: NDArray[np.float64],
                 stance: NDArray[np.bool_], dt_s: float) -> NDArray[np.float64]: ...


class NoEstimate:
    """No force estimate (the WBC then meets a push by feedback only)."""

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

    The stance feet's Baumgarte anchors are their positions when the run starts (simulation
    time 0, i.e. after :meth:`SimModel.set_state`) and when a foot enters stance.
    """

    def __init__(self, sim: SimModel, normals: NDArray[np.float64], mu: float,
                 settings: WbcSettings | None = None, rate_hz: float = WBC_RATE_HZ,
                 estimator: Estimator | None = None, realism: Realism | None = None) -> None:
        steps = 1.0 / (rate_hz * sim.timestep_s)
        if rate_hz <= 0 or abs(steps - round(steps)) > 1e-6 or round(steps) < 1:
            raise SimError(f"the WBC period 1/{rate_hz} s is not a whole number of physics steps of "
                           f"{sim.timestep_s} s")
        self.sim, self.rate_hz, self.steps_per_tick = sim, float(rate_hz), int(round(steps))
        settings = settings or WbcSettings()
        mu = settings.friction_coefficient or mu
        self.qp = WholeBodyQp(sim.robot, normals, mu, settings)
        self.estimator: Estimator = estimator or NoEstimate()
        self.channel = realism.channel(self.rate_hz) if realism is not None else None
        self.tau_max = np.asarray(sim.robot.tau_max, dtype=float)
        self.anchors = np.zeros((len(sim.robot.feet), 3))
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

    def apply(self, ref: WholeBodyReference) -> None:
        """Solve the tick's QP at the measured state and write the torques (held over the tick)."""
        sim = self.sim
        t0 = time.perf_counter()
        if sim.data.time == 0.0 or self._stance is None:
            self.reset()
            self.anchors[:] = sim.foot_positions()
            self._stance = np.asarray(ref.stance, dtype=bool).copy()
        stance = np.asarray(ref.stance, dtype=bool)
        new = stance & ~self._stance
        if new.any():
            self.anchors[new] = sim.foot_positions()[new]
        self._stance = stance.copy()
        q, v = sim.state()
        tau_prev = sim.data.actuator_force[sim.actuators].copy()
        if self.channel is not None:
            q, v, tau_prev = self.channel.measure(q, v, tau_prev, sim.robot.layout.joints)
        f_hat = self.estimator.estimate(q, v, tau_prev, stance, self.period_s)
        self.last_estimate = np.asarray(f_hat, dtype=float)
        ref = WholeBodyReference(ref.q, ref.v, ref.a, ref.tau, ref.forces, stance, self.last_estimate,
                                 ref.force_gain)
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


class WbcPlanReference:
    """Whole-body references of a planned trajectory at any time [s] since ``t_0``.

    Between knots ``k`` and ``k + 1`` (fraction ``s``): positions linear (base orientation
    along the geodesic), velocity ``v_k + s (v_{k+1} - v_k)``, acceleration
    ``(v_{k+1} - v_k) / h`` (the plan's, whose inverse dynamics gave ``tau_k`` and
    ``lambda_k``), torques and forces of knot ``k``. Before ``t_0`` and after the end: the
    first / last knot at rest.
    """

    def __init__(self, traj: Trajectory, layout: ConfigLayout) -> None:
        traj.validate()
        self.traj, self.layout = traj, layout
        self.t = np.asarray(traj.t, dtype=float) - float(traj.t[0])
        self._rot = np.array([mrp_to_matrix(q[layout.base_mrp]) for q in traj.q])

    @property
    def duration_s(self) -> float:
        return float(self.t[-1])

    def _at_rest(self, k: int) -> WholeBodyReference:
        tr = self.traj
        n = tr.n_knots - 1
        return WholeBodyReference(tr.q[k].copy(), np.zeros(tr.v.shape[1]), np.zeros(tr.v.shape[1]),
                                  tr.tau[min(k, n - 1)].copy(), tr.contact_forces[min(k, n - 1)].copy(),
                                  tr.contact_schedule[k].copy())

    def joints(self, t_s: float) -> WholeBodyReference:
        """The whole-body reference at ``t_s`` [s] (named as the joint references are)."""
        tr, lay = self.traj, self.layout
        if t_s < 0.0:
            return self._at_rest(0)
        if t_s >= self.t[-1]:
            return self._at_rest(tr.n_knots - 1)
        n = len(self.t) - 1
        k = int(np.clip(np.searchsorted(self.t, t_s, side="right") - 1, 0, n - 1))
        h = self.t[k + 1] - self.t[k]
        s = float(np.clip((t_s - self.t[k]) / h, 0.0, 1.0))
        q = (1.0 - s) * tr.q[k] + s * tr.q[k + 1]
        r0, r1 = self._rot[k], self._rot[k + 1]
        q[lay.base_mrp] = matrix_to_mrp(r0 @ pin.exp3(s * pin.log3(r0.T @ r1)))
        v = (1.0 - s) * tr.v[k] + s * tr.v[k + 1]
        a = (tr.v[k + 1] - tr.v[k]) / h
        return WholeBodyReference(q, v, a, tr.tau[k].copy(), tr.contact_forces[k].copy(),
                                  tr.contact_schedule[k].copy())


def decision_rule_force_gains(robot: Robot, traj: Trajectory, knot: int) -> NDArray[np.float64]:
    """``K_lambda = Kb_lambda / rho`` (3 n_feet, 3) [N/N] of ``knot``'s SUF SOCP at the hand:
    the foot-force change that, with ``K_tau f``, holds the motion under a hand force ``f``."""
    return knot_decision_rule(robot, traj, knot).k_lambda


class WbcKnotHold:
    """Hold knot ``k`` at rest: ``q_k``, zero rates and accelerations, ``tau_k``, ``lambda_k``;
    with ``force_gain`` (``K_lambda``, see :class:`WholeBodyReference`) the force reference
    follows the estimated hand force."""

    def __init__(self, traj: Trajectory, layout: ConfigLayout, knot: int,
                 force_gain: NDArray[np.float64] | None = None) -> None:
        if not 0 <= knot < traj.n_knots:
            raise SimError(f"knot must be in 0 .. {traj.n_knots - 1}, got {knot}")
        self.knot = knot
        self._ref = WbcPlanReference(traj, layout)._at_rest(knot)
        self._ref.force_gain = None if force_gain is None else np.asarray(force_gain, dtype=float)

    def joints(self, t_s: float) -> WholeBodyReference:  # noqa: ARG002 - constant
        return self._ref

    def stance(self, t_s: float) -> NDArray[np.bool_]:  # noqa: ARG002 - constant
        return self._ref.stance.copy()



#: Hand force estimators of :class:`WbcOptions`.
ESTIMATORS = ("observer", "perfect", "none")
#: Force references of :class:`WbcOptions` in a push test.
FORCE_REFERENCES = ("decision_rule", "plan")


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
    """

    qp: WbcSettings = field(default_factory=WbcSettings)
    rate_hz: float = WBC_RATE_HZ
    estimator: str = "observer"
    observer: ObserverSettings = field(default_factory=ObserverSettings)
    forces: str = "decision_rule"

    def __post_init__(self) -> None:
        if self.estimator not in ESTIMATORS:
            raise SimError(f"estimator must be one of {ESTIMATORS}, got {self.estimator!r}")
        if self.forces not in FORCE_REFERENCES:
            raise SimError(f"forces must be one of {FORCE_REFERENCES}, got {self.forces!r}")

    def controller(self, sim: SimModel, traj: Trajectory, realism: Realism | None = None) -> WbcController:
        """The WBC of ``sim`` with the pyramids of ``traj``, this estimator and the sensing part of
        ``realism``."""
        from .observer import MomentumObserver

        kind = self.estimator
        estimator = (PerfectEstimate() if kind == "perfect" else NoEstimate() if kind == "none"
                     else MomentumObserver(sim.robot, traj.contact_normals, self.observer))
        return WbcController(sim, traj.contact_normals, traj.friction_coefficient, self.qp, self.rate_hz,
                             estimator=estimator, realism=realism)

    def plan_controller(self, sim: SimModel, traj: Trajectory,
                        realism: Realism | None = None) -> tuple[WbcController, WbcPlanReference]:
        """The WBC and the plan's whole-body reference, for a playback."""
        return self.controller(sim, traj, realism), WbcPlanReference(traj, sim.robot.layout)

    def knot_controller(self, sim: SimModel, traj: Trajectory, knot: int,
                        realism: Realism | None = None) -> tuple[WbcController, WbcKnotHold]:
        """The WBC and the hold of ``knot``, for a push test."""
        gain = decision_rule_force_gains(sim.robot, traj, knot) if self.forces == "decision_rule" else None
        return self.controller(sim, traj, realism), WbcKnotHold(traj, sim.robot.layout, knot, force_gain=gain)

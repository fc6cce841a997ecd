"""Realism settings: sensor noise and delays of the controller, mismatch of the simulated robot.

Two kinds, each off by default and reportable separately:

* **model mismatch** (:meth:`Realism.apply_to_model`, any controller): the simulated robot
  differs from the planner's (and the controllers') model: every link's mass (and rotational
  inertia, with it) scaled by ``1 + U(-mass_error, mass_error)`` and its centre of mass moved to
  ``(1 + U(-com_error, com_error)) c`` per component (``c`` its position in the link frame); the
  ground's friction coefficient scaled by ``friction_scale`` (0.8: the simulated ground is 20 %
  more slippery than planned); the contacts' time constant scaled by ``softness_scale``
  (softer feet); seeded, so a run is repeatable;
* **sensing and actuation** (:class:`SensorChannel`, the WBC): Gaussian noise on the encoders
  [rad], joint rates [rad/s] and joint torques [N m] the controller reads, the readings
  ``sensing_delay_s`` old and the torques applied ``actuation_delay_s`` after they were
  computed (whole control ticks).
"""

from __future__ import annotations

from collections import deque
from dataclasses import asdict, dataclass

import numpy as np
from numpy.typing import NDArray

from .errors import SimError, import_mujoco
from .model import SimModel


@dataclass(frozen=True)
class Realism:
    """How far the simulation departs from the ideal one (all zero / one: the nominal model).

    Attributes:
        mass_error: Largest relative link mass error (0.1: +-10 %).
        com_error: Largest relative error of each link's CoM coordinates.
        friction_scale: Simulated friction coefficient / planned one.
        softness_scale: Simulated contact time constant / nominal one (> 1: softer).
        encoder_noise_rad: Standard deviation of the joint position readings [rad].
        velocity_noise_rad_s: Standard deviation of the joint rate readings [rad/s].
        torque_noise_Nm: Standard deviation of the joint torque readings [N m].
        sensing_delay_s: Age of the readings [s] (rounded to whole control ticks).
        actuation_delay_s: Time from a torque's computation to its application [s] (ticks).
        seed: Seed of the mismatch and the noise.
    """

    mass_error: float = 0.0
    com_error: float = 0.0
    friction_scale: float = 1.0
    softness_scale: float = 1.0
    encoder_noise_rad: float = 0.0
    velocity_noise_rad_s: float = 0.0
    torque_noise_Nm: float = 0.0
    sensing_delay_s: float = 0.0
    actuation_delay_s: float = 0.0
    seed: int = 0

    def __post_init__(self) -> None:
        for name, value in asdict(self).items():
            if name != "seed" and not (np.isfinite(value) and value >= 0):
                raise SimError(f"realism {name} must be finite and >= 0, got {value}")
        if not (self.friction_scale > 0 and self.softness_scale > 0):
            raise SimError("friction_scale and softness_scale must be positive")
        if self.mass_error >= 1 or self.com_error >= 1:
            raise SimError("mass_error and com_error must be below 1")

    @classmethod
    def preset(cls, name: str) -> Realism:
        """Named settings: ``nominal``, ``mismatch`` (masses and CoMs +-10 %, friction -20 %),
        ``sensors`` (noise and 2 ms delays each way), ``soft`` (contacts twice as soft), ``all``."""
        presets = {
            "nominal": cls(),
            "mismatch": cls(mass_error=0.1, com_error=0.1, friction_scale=0.8),
            "sensors": cls(encoder_noise_rad=1e-3, velocity_noise_rad_s=0.02, torque_noise_Nm=0.5,
                           sensing_delay_s=2e-3, actuation_delay_s=2e-3),
            "soft": cls(softness_scale=2.0),
        }
        presets["all"] = cls(**(asdict(presets["mismatch"]) | {k: v for k, v in asdict(presets["sensors"]).items()
                                                               if v} | {"softness_scale": 2.0}))
        if name not in presets:
            raise SimError(f"unknown realism preset {name!r}; known: {sorted(presets)}")
        return presets[name]

    @property
    def changes_model(self) -> bool:
        return bool(self.mass_error or self.com_error or self.friction_scale != 1.0 or self.softness_scale != 1.0)

    def apply_to_model(self, sim: SimModel) -> None:
        """Perturb the compiled MuJoCo model of ``sim`` in place (see the module docstring)."""
        if not self.changes_model:
            return
        mujoco = import_mujoco()
        m = sim.model
        rng = np.random.default_rng(self.seed)
        bodies = np.arange(1, m.nbody)
        scale = 1.0 + rng.uniform(-self.mass_error, self.mass_error, bodies.size)
        m.body_mass[bodies] *= scale
        m.body_inertia[bodies] *= scale[:, None]
        m.body_ipos[bodies] *= 1.0 + rng.uniform(-self.com_error, self.com_error, (bodies.size, 3))
        m.geom_friction[:, 0] *= self.friction_scale
        m.geom_solref[:, 0] *= self.softness_scale
        mujoco.mj_setConst(m, sim.data)

    def channel(self, rate_hz: float) -> SensorChannel:
        """The sensing/actuation channel of a controller running at ``rate_hz``."""
        return SensorChannel(self, rate_hz)


class SensorChannel:
    """Noise and delay between the simulation and a controller (one instance per controller)."""

    def __init__(self, realism: Realism, rate_hz: float) -> None:
        self.realism = realism
        self.sense_ticks = int(round(realism.sensing_delay_s * rate_hz))
        self.act_ticks = int(round(realism.actuation_delay_s * rate_hz))
        self.reset()

    def reset(self) -> None:
        self.rng = np.random.default_rng(self.realism.seed + 1)
        self._readings: deque = deque()
        self._commands: deque = deque()

    def measure(self, q: NDArray[np.float64], v: NDArray[np.float64], tau: NDArray[np.float64],
                joints: slice) -> tuple[NDArray[np.float64], ...]:
        """The readings ``(q, v, tau)`` the controller sees now (noisy, ``sense_ticks`` old)."""
        r = self.realism
        q, v, tau = q.copy(), v.copy(), tau.copy()
        n = tau.size
        if r.encoder_noise_rad:
            q[joints] += self.rng.normal(0.0, r.encoder_noise_rad, n)
        if r.velocity_noise_rad_s:
            v[joints] += self.rng.normal(0.0, r.velocity_noise_rad_s, n)
        if r.torque_noise_Nm:
            tau += self.rng.normal(0.0, r.torque_noise_Nm, n)
        self._readings.append((q, v, tau))
        while len(self._readings) > self.sense_ticks + 1:
            self._readings.popleft()
        return self._readings[0]

    def command(self, tau: NDArray[np.float64]) -> NDArray[np.float64]:
        """The torque to apply now, given the one just computed (``act_ticks`` late; the first
        command is held until the queue is full)."""
        self._commands.append(np.asarray(tau, dtype=float).copy())
        while len(self._commands) > self.act_ticks + 1:
            self._commands.popleft()
        return self._commands[0]

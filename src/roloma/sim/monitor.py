"""Failure criteria: stance feet slipping or lifting, hand deviation, base tilt, fall.

Every quantity is measured from a *reference* taken in the simulation itself (not from the
plan), so that a constant offset of the soft contacts does not count:

* **slip** [m]: displacement of a stance foot's frame point along the ground plane since the
  foot's reference (the end of the settling phase, or its touchdown in the simulation);
* **lift** [m]: rise of a stance foot's frame point along the ground normal since that
  reference;
* **hand** [m]: distance of the hand frame point from its position when the push started
  (push tests only; a playback compares the hand with the plan instead);
* **tilt** [deg]: angle between the base z axis and its direction at the reference;
* **fall** [m]: drop of the base origin along the ground normal since the reference.

A playback moves the base reference along the plan (:meth:`StabilityMonitor.set_base_reference`),
so that tilt and fall measure the deviation from the planned base motion.

The defaults (1 cm, 1 cm, 5 cm, 10 deg, 10 cm) are :class:`FailureThresholds`' fields.
"""

from __future__ import annotations

import enum
from dataclasses import asdict, dataclass, field

import numpy as np
from numpy.typing import NDArray

from .errors import SimError
from .model import SimModel


class FailureMode(str, enum.Enum):
    """Why a run failed (the first criterion crossed)."""

    NONE = "none"
    SLIP = "slip"
    LIFT = "lift"
    HAND = "hand"
    TILT = "tilt"
    FALL = "fall"


@dataclass(frozen=True)
class FailureThresholds:
    """Limits beyond which a run has failed.

    Attributes:
        slip_m: Stance foot displacement along the ground [m].
        lift_m: Stance foot rise along the normal [m].
        hand_m: Hand deviation from its position at the start of a push [m].
        tilt_deg: Base tilt from its reference orientation [deg].
        fall_m: Base drop along the normal [m].
    """

    slip_m: float = 0.01
    lift_m: float = 0.01
    hand_m: float = 0.05
    tilt_deg: float = 10.0
    fall_m: float = 0.10

    def __post_init__(self) -> None:
        for name, value in asdict(self).items():
            if not np.isfinite(value) or value <= 0:
                raise SimError(f"threshold {name} must be positive, got {value}")

    def to_dict(self) -> dict[str, float]:
        return asdict(self)


@dataclass
class Measures:
    """The failure quantities at one instant (see the module docstring).

    Attributes:
        slip_m, lift_m: (n_feet,) per foot; NaN for feet not in stance.
        hand_m: Hand deviation [m] (NaN if the hand has no reference).
        tilt_deg: Base tilt [deg].
        fall_m: Base drop [m].
    """

    slip_m: NDArray[np.float64]
    lift_m: NDArray[np.float64]
    hand_m: float
    tilt_deg: float
    fall_m: float


@dataclass
class StabilityMonitor:
    """Tracks the references of the failure quantities and checks them against thresholds.

    Args:
        sim: The simulation.
        thresholds: Failure limits.
        check_hand: Whether hand deviation counts as a failure (push tests).
    """

    sim: SimModel
    thresholds: FailureThresholds = field(default_factory=FailureThresholds)
    check_hand: bool = True
    foot_ref: NDArray[np.float64] = field(init=False)
    in_stance: NDArray[np.bool_] = field(init=False)
    hand_ref: NDArray[np.float64] = field(init=False)
    base_z_ref: NDArray[np.float64] = field(init=False)
    base_ref: NDArray[np.float64] = field(init=False)
    worst: dict[str, float] = field(init=False)

    def __post_init__(self) -> None:
        n = len(self.sim.foot_sites)
        self.foot_ref = np.full((n, 3), np.nan)
        self.in_stance = np.zeros(n, dtype=bool)
        self.reset(np.ones(n, dtype=bool))

    def reset(self, stance: NDArray[np.bool_]) -> None:
        """Take every reference from the current simulation state."""
        self.in_stance = np.asarray(stance, dtype=bool).copy()
        self.foot_ref = np.where(self.in_stance[:, None], self.sim.foot_positions(), np.nan)
        self.hand_ref = self.sim.hand_position()
        base_p, base_r = self.sim.base_pose()
        self.base_ref, self.base_z_ref = base_p, base_r[:, 2].copy()
        self.worst = {"slip_m": 0.0, "lift_m": 0.0, "hand_m": 0.0, "tilt_deg": 0.0, "fall_m": 0.0}

    def set_base_reference(self, position_m: NDArray[np.float64], rotation: NDArray[np.float64]) -> None:
        """Measure tilt and fall from this base pose (e.g. the plan's, during a playback)."""
        self.base_ref = np.asarray(position_m, dtype=float).copy()
        self.base_z_ref = np.asarray(rotation, dtype=float)[:, 2].copy()

    def update_stance(self, stance: NDArray[np.bool_]) -> None:
        """Follow the plan's stance flags: a foot entering stance takes its reference now."""
        stance = np.asarray(stance, dtype=bool)
        touchdown = stance & ~self.in_stance
        if touchdown.any():
            self.foot_ref[touchdown] = self.sim.foot_positions()[touchdown]
        self.foot_ref[~stance] = np.nan
        self.in_stance = stance.copy()

    def measure(self) -> Measures:
        ground = self.sim.ground
        disp = self.sim.foot_positions() - self.foot_ref
        slip = np.linalg.norm(ground.tangential(disp), axis=1)
        lift = disp @ np.asarray(ground.normal)
        base_p, base_r = self.sim.base_pose()
        cos_tilt = float(np.clip(base_r[:, 2] @ self.base_z_ref, -1.0, 1.0))
        return Measures(
            slip_m=slip,
            lift_m=lift,
            hand_m=float(np.linalg.norm(self.sim.hand_position() - self.hand_ref)),
            tilt_deg=float(np.degrees(np.arccos(cos_tilt))),
            fall_m=float(-(base_p - self.base_ref) @ np.asarray(ground.normal)),
        )

    def check(self) -> tuple[FailureMode, str, Measures]:
        """The first failure criterion crossed now (or ``NONE``), the foot it concerns (or
        ""), and the measures; the running maxima are kept in :attr:`worst`."""
        m = self.measure()
        th = self.thresholds
        feet = self.sim.mjcf.feet
        slip = np.where(self.in_stance, m.slip_m, 0.0)
        lift = np.where(self.in_stance, m.lift_m, 0.0)
        w = self.worst
        w["slip_m"] = max(w["slip_m"], float(slip.max(initial=0.0)))
        w["lift_m"] = max(w["lift_m"], float(lift.max(initial=0.0)))
        w["hand_m"] = max(w["hand_m"], m.hand_m)
        w["tilt_deg"] = max(w["tilt_deg"], m.tilt_deg)
        w["fall_m"] = max(w["fall_m"], m.fall_m)
        if m.fall_m > th.fall_m:
            return FailureMode.FALL, "", m
        if m.tilt_deg > th.tilt_deg:
            return FailureMode.TILT, "", m
        if lift.max(initial=0.0) > th.lift_m:
            return FailureMode.LIFT, feet[int(np.argmax(lift))], m
        if slip.max(initial=0.0) > th.slip_m:
            return FailureMode.SLIP, feet[int(np.argmax(slip))], m
        if self.check_hand and m.hand_m > th.hand_m:
            return FailureMode.HAND, "", m
        return FailureMode.NONE, "", m

"""Settings and the per-tick reference of the whole-body QP controller (:mod:`.wbc`).

Gains (task PD), weights (the costs), the solver and contact model, and
:class:`WholeBodyReference`: the plan at one instant as the QP reads it (whole-body state,
torques, foot forces, stance flags, the swing feet's force caps and the hand force).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from .errors import SimError

#: QP solvers :class:`WholeBodyQp` can use.
QP_SOLVERS = ("proxsuite", "clarabel")
#: Primal/dual tolerance of the QP (absolute) [in the units of the rows].
QP_TOLERANCE = 1e-6


@dataclass(frozen=True)
class WbcGains:
    """Task-space PD gains: desired acceleration ``a_ref + kp e + kd e_dot``.

    Attributes:
        hand_kp, hand_kd: Hand point [1/s^2], [1/s].
        base_kp, base_kd: Base position and orientation [1/s^2], [1/s].
        joint_kp, joint_kd: Joint positions [1/s^2], [1/s].
        contact_kp, contact_kd: Baumgarte stabilization of the stance feet [1/s^2], [1/s].
        foot_kp, foot_kd: Swing foot points on their planned paths [1/s^2], [1/s].
    """

    hand_kp: float = 400.0
    hand_kd: float = 40.0
    base_kp: float = 200.0
    base_kd: float = 28.0
    joint_kp: float = 200.0
    joint_kd: float = 28.0
    contact_kp: float = 100.0
    contact_kd: float = 20.0
    foot_kp: float = 400.0
    foot_kd: float = 40.0

    def __post_init__(self) -> None:
        for name, value in self.__dict__.items():
            if not (np.isfinite(value) and value >= 0):
                raise SimError(f"WBC gain {name} must be finite and >= 0, got {value}")


@dataclass(frozen=True)
class WbcWeights:
    """Cost weights (each term is ``w |residual|^2``).

    Attributes:
        hand: Hand point acceleration [1/(m/s^2)^2].
        feet: Swing foot point accelerations [1/(m/s^2)^2].
        com: Centre-of-mass acceleration (PD on the plan's CoM with the base gains)
            [1/(m/s^2)^2]; 0 (default): no CoM task.
        base: Base acceleration (linear and angular).
        joints: Joint accelerations.
        forces: Planned contact forces [1/N^2] (small: the forces give way to the motion).
        torques: Planned torques [1/(N m)^2].
        regularization: Added to every diagonal entry (strict convexity).
    """

    hand: float = 10.0
    feet: float = 10.0
    com: float = 0.0
    base: float = 1.0
    joints: float = 0.1
    forces: float = 1e-4
    torques: float = 1e-6
    regularization: float = 1e-9

    def __post_init__(self) -> None:
        for name, value in self.__dict__.items():
            if not (np.isfinite(value) and value >= 0):
                raise SimError(f"WBC weight {name} must be finite and >= 0, got {value}")


@dataclass(frozen=True)
class WbcSettings:
    """The WBC's gains, weights, solver and contact model.

    Attributes:
        gains: Task PD gains.
        weights: Cost weights.
        solver: ``"proxsuite"`` (warm-started dense) or ``"clarabel"`` (interior point, for
            comparison).
        contact_offset_m: Distance of the contact point below the foot frame point, along the
            ground normal [m] (the foot sphere's radius in MuJoCo).
        friction_coefficient: Friction coefficient of the pyramids (default: the plan's).
        warm_start: proxsuite starts from the previous tick's solution (else every tick is a
            new problem: the benchmark's cold start).
    """

    gains: WbcGains = field(default_factory=WbcGains)
    weights: WbcWeights = field(default_factory=WbcWeights)
    solver: str = "proxsuite"
    contact_offset_m: float = 0.02
    friction_coefficient: float | None = None
    warm_start: bool = True

    def __post_init__(self) -> None:
        if self.solver not in QP_SOLVERS:
            raise SimError(f"solver must be one of {QP_SOLVERS}, got {self.solver!r}")
        if not (np.isfinite(self.contact_offset_m) and self.contact_offset_m >= 0):
            raise SimError(f"contact_offset_m must be >= 0, got {self.contact_offset_m}")


@dataclass
class WholeBodyReference:
    """The plan at one instant, and the hand force to compensate.

    Attributes:
        q: roloma configuration (MRP base), (nq,).
        v: Velocity (Pinocchio convention), (nv,).
        a: Acceleration, (nv,).
        tau: Joint torques [N m], (n_j,).
        forces: World-frame foot forces [N], (n_feet, 3).
        stance: Stance flags, (n_feet,): a stance foot is held (Baumgarte), a swing foot
            tracks its planned path and carries no force.
        hand_force_N: Estimated external force at the hand (world) [N], (3,).
        force_gain: Optional (3 n_feet, 3) gain ``K_lambda`` [N/N]: the force reference becomes
            ``forces + K_lambda (hand_force_N - planned_hand_force_N)`` (the SUF decision rule's
            redistribution of the push).
        normal_force_cap_N: Optional (n_feet,) upper bounds on the stance feet's normal forces
            [N] (``inf``: none): the ramps that unload a foot before its lift-off and load it
            after its touch-down.
        planned_hand_force_N: The force the plan expects the environment to apply at the hand
            (world) [N], (3,) (e.g. a rope's pull).
        min_normal_force_N: Smallest normal force of a stance foot [N] (or its cap, if
            lower); 0: none.
        swing_targets: Optional (n_feet, 3, 3) position [m], velocity [m/s], acceleration
            [m/s^2] (world) of the swing feet's points (:mod:`roloma.sim.swing`; NaN rows, or
            None: the feet's points at the reference configuration).
    """

    q: NDArray[np.float64]
    v: NDArray[np.float64]
    a: NDArray[np.float64]
    tau: NDArray[np.float64]
    forces: NDArray[np.float64]
    stance: NDArray[np.bool_]
    hand_force_N: NDArray[np.float64] = field(default_factory=lambda: np.zeros(3))
    force_gain: NDArray[np.float64] | None = None
    normal_force_cap_N: NDArray[np.float64] | None = None
    planned_hand_force_N: NDArray[np.float64] = field(default_factory=lambda: np.zeros(3))
    swing_targets: NDArray[np.float64] | None = None
    min_normal_force_N: float = 0.0

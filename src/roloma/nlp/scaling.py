"""Every scale and weight of the transcription, in one place, derived from the robot.

:class:`Scaling` holds the robot-relative scales that make rows and costs O(1) (the weight
``m g``, the torque and speed limits, the SUF scale, the acceleration scales) and the fixed
weights of the internal cost terms. The scales are numbers of the robot, so they may be part of
the generated C code like the robot's inertias. What a task or a user changes is not: the
friction coefficient and the ground normals (the friction pyramids) are *parameters* of the
compiled constraint functions (the blocks' ``params``, like the time step and the hand force),
and the cost weights (the baseline cost's, the smoothness weight) are constants of cost
functions, which are never compiled (:mod:`roloma.nlp.assembly` says why). Changing any of
them compiles nothing.

The module constants below are the defaults that :meth:`Scaling.of` reads; their comments say
where each value comes from.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from ..robot import Robot

#: Bounds of the floating base's velocity [m/s (linear), rad/s (angular)]: numerical safety only
#: (no plan comes near them), they keep IPOPT's early iterates away from wild base motions.
BASE_LINEAR_SPEED_MAX = 5.0
BASE_ANGULAR_SPEED_MAX = 10.0

#: Weight of the joint-speed regularization in the baseline cost: without it, motions that cost
#: no torque (a wrist spinning about a free hand roll) wander to their speed limits.
SPEED_WEIGHT = 1e-2

#: Reference accelerations of the smoothness cost: base linear [m/s^2], base angular
#: [rad/s^2], joints [rad/s^2]; ``inf`` leaves that part out. Joints at 1 rad/s^2 made the
#: cost of a leg swing (up to 180 rad/s^2 in the 50 Hz hind_foot_lift plan) dominate Problem 3;
#: the base alone does not keep the robust wheel trackable (a front foot slipped 21 mm in
#: playback); 5 rad/s^2 keeps it trackable (hand 7.3 mm, slip 5.3 mm, lift 5.6 mm).
ACCELERATION_SCALE = (1.0, 1.0, 5.0)

#: Smoothing of the cones in Problem 3's default ``"smooth"`` form
#: ``sqrt(|u|^2 + eps^2) <= t``, as a fraction of the row's scale (robot weight or torque
#: limit): eps = 1e-4 m g (0.035 N for the default robot). It only shrinks the cones
#: (conservative), so the optimizer's rho stays certified by the exact SOCP, which is at most
#: ~eps larger.
CONE_EPS = 1e-4

#: Weight of Problem 1's baseline cost (~0.3 per interval) in Problem 3's objective, whose
#: SUF term is ~1.2 per interval: the SUF dominates 80 to 1.
REGULARIZATION = 5e-2

#: Default weight of the acceleration cost (:func:`~roloma.nlp.blocks.add_smoothness_cost`) in
#: Problem 3: off, the paper's objective. See :data:`TRACKING_SMOOTHNESS`.
SMOOTHNESS = 0.0

#: The smoothness weight for plans to be executed by a joint-PD tracker. Measured on the 25 Hz
#: wheel (joints scaled by 1 rad/s^2): 0 -> base lurch of 0.52 m/s, playback lifts a hind foot
#: 27 mm, rho 58.7 / 64.1 N (min / mean); 1e-3 -> 0.07 m/s, lift 12 mm; 1e-2 -> 0.08 m/s,
#: slip 4.7 / lift 5.6 mm, rho 60.9 / 64.2 N; 1e-1 -> IPOPT did not converge; with the
#: default joint scale 5 rad/s^2 and 1e-2: 82 iterations, rho 61.0 / 64.4 N, tracked. Not the
#: default: hind_foot_lift's Problem 3 at 50 Hz does not converge with it (500 iterations),
#: and the 10 Hz floor objective needed 143 iterations.
TRACKING_SMOOTHNESS = 1e-2

#: Weight of the gains' regularization ``|Kb / (m g)|^2`` in Problem 3: the gains of cones
#: that are not active do not change the SUF, and without a little curvature their directions
#: are flat.
GAIN_REGULARIZATION = 1e-4

#: Share of the sum of rho in Problem 3's ``"min"`` objective (the floor carries the rest).
FLOOR_SUM_SHARE = 0.1

#: Scale of the SUF in Problem 3's objective, as a fraction of the robot's weight ``m g``.
#: IPOPT's tolerances are absolute: with the mean SUF over the robot's weight (gradients ~1e-4
#: per knot) it crept for hundreds of iterations; one term ``-rho_k / rho_scale`` per knot
#: (gradient 0.02) converges in ~100 (wheel, 5 Hz). The scale was tuned as 50 N on the default
#: robot (ANYmal B + Kinova, 35.693 kg, m g = 350.1516 N); relative to the robot, like every
#: other scale here, so a heavier robot's objective is not 1.7 times steeper (B1 + Z1 gets
#: 85.3 N). The fraction is ``50 N / m g`` of the default robot written to 17 digits, so that
#: the default robot's scale is exactly 50.0 N (checked by a test) and its plans do not change.
RHO_SCALE_FRACTION = 0.14279527557913294


@dataclass(frozen=True)
class Scaling:
    """The scales and internal weights of one robot's transcription (:meth:`of`).

    Attributes:
        weight_N: The robot's weight ``m g`` [N]: scale of contact forces, friction cones, base
            rows of the SUF and gains.
        tau_max: (n_j,) torque limits [N m]: scale of torques and torque cones.
        v_max: (n_j,) joint speed limits [rad/s]: scale of joint speeds.
        base_speed_max: (6,) bounds of the base velocity [m/s, rad/s].
        acceleration_scale: Reference accelerations of the smoothness cost (base linear
            [m/s^2], base angular [rad/s^2], joints [rad/s^2]).
        rho_scale_N: Scale of the SUF in Problem 3's objective [N].
        cone_eps: Smoothing of Problem 3's cones, fraction of each row's scale.
        speed_weight: Weight of the joint speeds in the baseline cost.
        gain_regularization: Weight of ``|Kb / (m g)|^2`` in Problem 3's objective.
        floor_sum_share: Share of ``sum rho`` in Problem 3's ``"min"`` objective.
    """

    weight_N: float
    tau_max: NDArray[np.float64]
    v_max: NDArray[np.float64]
    base_speed_max: NDArray[np.float64]
    acceleration_scale: tuple[float, float, float] = ACCELERATION_SCALE
    rho_scale_N: float = 50.0
    cone_eps: float = CONE_EPS
    speed_weight: float = SPEED_WEIGHT
    gain_regularization: float = GAIN_REGULARIZATION
    floor_sum_share: float = FLOOR_SUM_SHARE

    @classmethod
    def of(cls, robot: Robot) -> Scaling:
        """The scales of ``robot``: its weight ``m g`` (gravity of its model), its limits, and
        ``rho_scale_N = RHO_SCALE_FRACTION m g``."""
        weight = robot.mass_kg * float(np.linalg.norm(robot.model.gravity.linear))
        base = np.array([BASE_LINEAR_SPEED_MAX] * 3 + [BASE_ANGULAR_SPEED_MAX] * 3)
        return cls(
            weight_N=weight,
            tau_max=np.asarray(robot.tau_max, dtype=float),
            v_max=np.asarray(robot.v_max, dtype=float),
            base_speed_max=base,
            rho_scale_N=RHO_SCALE_FRACTION * weight,
        )

    def acceleration_inverse(self, robot: Robot) -> NDArray[np.float64]:
        """(nv,) ``1 / a_scale`` per velocity coordinate [s^2/m or s^2/rad] (0 where left out)."""
        lin, ang, jnt = self.acceleration_scale
        lay = robot.layout
        inv = np.full(robot.nv, 1.0 / jnt)
        inv[lay.base_linear] = 1.0 / lin
        inv[lay.base_angular] = 1.0 / ang
        return inv

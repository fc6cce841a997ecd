"""Numeric Jacobians and per-knot data for the SUF, from Pinocchio.

Every Jacobian here is ``pin.getFrameJacobian(..., LOCAL_WORLD_ALIGNED)[:3]``: the world
velocity of a frame's origin is ``J v`` with ``v`` Pinocchio's free-flyer velocity (the
convention of :mod:`roloma.layout`), so ``J^T f`` maps a world-frame force [N] at that origin
to generalized forces (base rows ``layout.base_linear``/``layout.base_angular``, then one row
per joint).

The *structure* of these Jacobians (which columns can be nonzero) is fixed by the kinematic
tree: a frame's Jacobian only involves the base and the joints that support its parent
joint. :class:`JacobianPattern` records it, so the conic problems can be built once per
pattern with only their numbers changing between knots.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin
from numpy.typing import NDArray

from ..robot import Robot
from ..trajectory import Trajectory
from .errors import SufError
from .friction import friction_rows

#: Rows of ``J^T`` that belong to the floating base (6: linear then angular).
BASE_ROWS = slice(0, 6)


def support_mask(robot: Robot, frame: str) -> NDArray[np.bool_]:
    """Velocity indices (shape (nv,)) on which the point Jacobian of ``frame`` can depend."""
    model = robot.model
    joint = model.frames[robot.frame_id(frame)].parentJoint
    mask = np.zeros(model.nv, dtype=bool)
    for j in model.supports[joint]:
        if j == 0:
            continue
        start = model.joints[j].idx_v
        mask[start : start + model.joints[j].nv] = True
    return mask


@dataclass(frozen=True)
class JacobianPattern:
    """Structural sparsity of the feet and SUF-frame Jacobians of one robot.

    Attributes:
        feet: Foot frames in trajectory order.
        foot_support: (n_feet, nv) bool, True where a foot's Jacobian can be nonzero.
        frame_support: SUF frame -> (nv,) bool.
        joint_names: Actuated joints (rows ``6:`` of ``J^T``).
    """

    feet: tuple[str, ...]
    foot_support: NDArray[np.bool_]
    frame_support: dict[str, NDArray[np.bool_]]
    joint_names: tuple[str, ...]

    @classmethod
    def of(cls, robot: Robot, feet: Sequence[str], frames: Sequence[str]) -> JacobianPattern:
        return cls(
            feet=tuple(feet),
            foot_support=np.array([support_mask(robot, f) for f in feet]),
            frame_support={f: support_mask(robot, f) for f in frames},
            joint_names=robot.joint_names,
        )


class JacobianEvaluator:
    """Feet and frame point Jacobians at a configuration (one Pinocchio pass per call).

    Args:
        robot: The robot.
        feet: Foot frame names (the order of ``lambda``).
        frames: Frames at which the SUF is wanted (hand, base, knee, ...).
    """

    def __init__(self, robot: Robot, feet: Sequence[str], frames: Sequence[str]) -> None:
        self.robot = robot
        self.feet = tuple(feet)
        self.frames = tuple(frames)
        self._model = robot.model
        self._data = robot.model.createData()
        self._foot_ids = [robot.frame_id(f) for f in self.feet]
        self._frame_ids = [robot.frame_id(f) for f in self.frames]

    def __call__(self, q: NDArray[np.float64]) -> tuple[NDArray, dict[str, NDArray]]:
        """``(Js_T, {frame: Je_T})`` at roloma configuration ``q``.

        ``Js_T`` is (nv, 3 n_feet): column ``3 i + k`` is the generalized force of a unit world
        force along axis ``k`` at foot ``i``; each ``Je_T`` is (nv, 3).
        """
        model, data = self._model, self._data
        pin.computeJointJacobians(model, data, self.robot.layout.q_to_pinocchio(q))
        pin.updateFramePlacements(model, data)
        lwa = pin.LOCAL_WORLD_ALIGNED
        js_t = np.hstack([pin.getFrameJacobian(model, data, i, lwa)[:3].T for i in self._foot_ids])
        je_t = {
            name: pin.getFrameJacobian(model, data, i, lwa)[:3].T.copy()
            for name, i in zip(self.frames, self._frame_ids)
        }
        return js_t, je_t


@dataclass(frozen=True)
class KnotData:
    """Everything the SUF at one knot depends on (numbers only).

    Attributes:
        Js_T: (nv, 3 n_feet) transposed stacked foot Jacobians.
        Je_T: (nv, 3) transposed Jacobian of the SUF frame.
        tau: (n_j,) joint torques [N m].
        lam: (n_feet, 3) world-frame foot forces [N].
        stance: (n_feet,) bool, feet in contact (their friction rows apply).
        friction: (n_feet, 5, 3) pyramid rows ``a`` (:func:`roloma.suf.friction.friction_rows`).
        tau_max: (n_j,) torque limits [N m]; the lower limits are ``-tau_max``.
        free_gain: (n_feet,) bool, feet whose ``Kb_lambda`` rows are decision variables
            (stance feet, minus a faulted leg); the others are forced to zero.
        frame: Name of the SUF frame.
    """

    Js_T: NDArray[np.float64]
    Je_T: NDArray[np.float64]
    tau: NDArray[np.float64]
    lam: NDArray[np.float64]
    stance: NDArray[np.bool_]
    friction: NDArray[np.float64]
    tau_max: NDArray[np.float64]
    free_gain: NDArray[np.bool_] = field(default=None)  # type: ignore[assignment]
    frame: str = ""

    def __post_init__(self) -> None:
        if self.free_gain is None:
            object.__setattr__(self, "free_gain", np.asarray(self.stance, dtype=bool).copy())

    @property
    def n_feet(self) -> int:
        return int(self.lam.shape[0])

    def torque_margin(self) -> NDArray[np.float64]:
        """``tau_max - |tau|`` [N m]: the smaller of the distances to the upper and lower limit."""
        return self.tau_max - np.abs(self.tau)

    def friction_margin(self) -> NDArray[np.float64]:
        """(n_feet, 5) ``-a^T lambda`` [N] of every pyramid row (meaningful for stance feet)."""
        return -np.einsum("frk,fk->fr", self.friction, self.lam)


def knot_data(
    robot: Robot,
    q: NDArray[np.float64],
    tau: NDArray[np.float64],
    lam: NDArray[np.float64],
    stance: NDArray[np.bool_],
    frame: str | None = None,
    normals: NDArray[np.float64] | None = None,
    mu: float = 0.7,
    feet: Sequence[str] | None = None,
) -> KnotData:
    """Build a :class:`KnotData` from a configuration, torques and foot forces.

    Args:
        q: roloma configuration (MRP base), (nq,).
        tau: Joint torques [N m], (n_j,).
        lam: Foot forces [N], (n_feet, 3) or (3 n_feet,), world frame.
        stance: Stance flags, (n_feet,).
        frame: SUF frame (default: the hand).
        normals: Ground normals (n_feet, 3) (default: world z).
        mu: Friction coefficient.
        feet: Foot frames (default: ``robot.feet``).
    """
    feet = tuple(feet or robot.feet)
    frame = frame or robot.hand
    nf = len(feet)
    q = _checked(q, (robot.nq,), "q")
    tau = _checked(tau, (robot.n_joints,), "tau")
    lam = _checked(np.asarray(lam, dtype=float).reshape(-1), (3 * nf,), "lam").reshape(nf, 3)
    normals = np.tile([0.0, 0.0, 1.0], (nf, 1)) if normals is None else _checked(normals, (nf, 3), "normals")
    js_t, je_t = JacobianEvaluator(robot, feet, [frame])(q)
    return KnotData(
        Js_T=js_t,
        Je_T=je_t[frame],
        tau=tau,
        lam=lam,
        stance=np.asarray(stance, dtype=bool).reshape(nf),
        friction=np.array([friction_rows(n, mu) for n in normals]),
        tau_max=np.asarray(robot.tau_max, dtype=float),
        frame=frame,
    )


def trajectory_friction(traj: Trajectory) -> NDArray[np.float64]:
    """(n_feet, 5, 3) pyramid rows of every foot of a trajectory (normals and mu from the file)."""
    return np.array([friction_rows(n, traj.friction_coefficient) for n in traj.contact_normals])


class TrajectoryKnots:
    """The :class:`KnotData` of a trajectory's knots at the SUF frames ``frames``: the Jacobians
    at ``q_k`` (Pinocchio), the torques and foot forces of knot ``k``, its stance flags (every
    stance foot's gains free) and the pyramid rows of the file's normals and friction
    coefficient. One place for what the SUF analysis, NLP Problem 2 and Problem 3's multiplier
    warm start read from a trajectory."""

    def __init__(self, robot: Robot, traj: Trajectory, frames: Sequence[str]) -> None:
        self.robot, self.traj, self.frames = robot, traj, tuple(frames)
        self.evaluator = JacobianEvaluator(robot, traj.foot_frames, self.frames)
        self.friction = trajectory_friction(traj)

    def __call__(self, k: int) -> dict[str, KnotData]:
        """Knot ``k``'s data, per frame of :attr:`frames`."""
        traj = self.traj
        js_t, je_t = self.evaluator(traj.q[k])
        stance = np.asarray(traj.contact_schedule[k], dtype=bool)
        return {frame: KnotData(js_t, je_t[frame], traj.tau[k], traj.contact_forces[k], stance, self.friction,
                                self.robot.tau_max, stance.copy(), frame) for frame in self.frames}


def _checked(value: NDArray, shape: tuple[int, ...], name: str) -> NDArray[np.float64]:
    arr = np.asarray(value, dtype=float)
    if arr.shape != shape:
        raise SufError(f"'{name}' has shape {arr.shape}, expected {shape}")
    if not np.all(np.isfinite(arr)):
        raise SufError(f"'{name}' contains NaN or infinite values")
    return arr

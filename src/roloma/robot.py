"""The robot model: a Pinocchio model with a floating base, named feet and hand, and limits.

Conventions (stated once for the package, see :mod:`roloma.layout`):

* ``q = [base position (world, m), base orientation (MRP), joint angles (rad)]``;
* ``v = [base linear velocity (base frame, m/s), base angular velocity (base frame, rad/s),
  joint rates (rad/s)]`` -- exactly Pinocchio's free-flyer velocity;
* contact and hand forces are 3-vectors in the world frame, applied at the frame origin.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pinocchio as pin
from numpy.typing import NDArray

from .errors import FrameNotFound, JointNotFound, RolomaError, UnsupportedJoint
from .layout import ConfigLayout
from .robots import DEFAULT_ROBOT, FlatFoot, RobotDescription, robot_description

#: Pinocchio joint models the symbolic dynamics can represent (besides the free-flyer root).
SUPPORTED_JOINTS = (
    "JointModelRX",
    "JointModelRY",
    "JointModelRZ",
    "JointModelRevoluteUnaligned",
    "JointModelPX",
    "JointModelPY",
    "JointModelPZ",
    "JointModelPrismaticUnaligned",
)


#: The search for a leg's full extension (Robot.leg_reach): knee angles it starts from, L-BFGS-B's stopping rule.
REACH_STARTS, REACH_TOLERANCES = 12, {"ftol": 1e-15, "gtol": 1e-12}


@dataclass(frozen=True)
class LegReach:
    """A foot's hip (the leg's second joint from the trunk: ANYmal's HFE, a Unitree thigh, TALOS's
    hip roll; ``hip_frame`` its JOINT frame) and ``length_m`` [m], the largest hip-foot distance
    over the range of the joints below the hip (full extension; <= the sum of link lengths)."""

    foot: str
    hip_joint: str
    hip_frame: str
    length_m: float


@dataclass
class Robot:
    """A legged robot with point feet and one hand (the base link for a robot without an arm).

    Attributes:
        name: Registry name or the URDF's stem.
        model: Pinocchio model with a free-flyer root joint (locked joints removed).
        feet: Contact point frame names, in a fixed order: the point feet, then the corners of
            each flat foot (:attr:`flat_feet`).
        hand: Hand frame name: the first end effector, or the base link if there is none.
        urdf_path: The URDF file the model came from.
        q_nominal: Nominal standing configuration in roloma's layout (MRP base), feet on z = 0.
        q_lower, q_upper: Joint position limits [rad or m], shape (n_j,).
        v_max: Joint speed limits [rad/s or m/s], shape (n_j,).
        tau_max: Joint torque limits [N m or N], shape (n_j,); lower limits are ``-tau_max``.
        end_effectors: The frames that manipulate (the hand first); empty without an arm.
        locked_joints: Joints of the URDF removed from the model, with their values [rad or m].
        flat_feet: Rectangular soles; their corners are frames of the model and contacts in
            :attr:`feet`.
        source: How to load the robot again (:func:`load_robot`): registry name or robot file.
    """

    name: str
    model: pin.Model
    feet: tuple[str, ...]
    hand: str
    urdf_path: Path
    q_nominal: NDArray[np.float64]
    q_lower: NDArray[np.float64] = field(repr=False)
    q_upper: NDArray[np.float64] = field(repr=False)
    v_max: NDArray[np.float64] = field(repr=False)
    tau_max: NDArray[np.float64] = field(repr=False)
    layout: ConfigLayout = field(repr=False)
    end_effectors: tuple[str, ...] = ()
    locked_joints: tuple[tuple[str, float], ...] = ()
    flat_feet: tuple[FlatFoot, ...] = ()
    source: str = ""
    #: :meth:`leg_reach`'s results, keyed by foot and the leg's joint limits (the search takes ~0.1 s per leg).
    _reaches: dict[tuple[str, bytes, bytes], LegReach] = field(default_factory=dict, init=False, repr=False,
                                                                 compare=False)
    #: :meth:`frame_id`'s name -> index map (the first frame of each name), keyed by the model
    #: and its frame count, rebuilt when either changes (the IK of a 50 Hz guess looks up
    #: ~30,000 names).
    _frame_ids: tuple[tuple[int, int], dict[str, int]] = field(default_factory=lambda: ((0, -1), {}), init=False,
                                                               repr=False, compare=False)

    # ------------------------------------------------------------------ construction
    @classmethod
    def from_urdf(
        cls,
        urdf_path: str | Path,
        feet: tuple[str, ...] | list[str],
        hand: str | None = None,
        srdf_path: str | Path | None = None,
        nominal_state: str | None = None,
        name: str | None = None,
        *,
        end_effectors: tuple[str, ...] | list[str] = (),
        nominal_joints: Mapping[str, float] | None = None,
        locked_joints: Mapping[str, float] | None = None,
        flat_feet: tuple[FlatFoot, ...] | list[FlatFoot] = (),
        source: str | None = None,
    ) -> Robot:
        """Build a robot from any URDF with a floating base.

        Args:
            urdf_path: URDF file; a free-flyer root joint is added.
            feet: Names of the foot frames (point contacts).
            hand: Name of the hand frame (default: the first of ``end_effectors``, else the
                base link: a robot without an arm, whose SUF is the body's).
            srdf_path: Optional SRDF with the nominal ``group_state``.
            nominal_state: Name of that group state (required with ``srdf_path``).
            name: Display name (default: the URDF's stem).
            end_effectors: Frames that manipulate (``hand`` is put first if not among them).
            nominal_joints: Joint values [rad or m] of the nominal pose, over the SRDF state's.
            locked_joints: Joints to remove from the model, fixed at these values [rad or m]
                (grippers, fingers, a head); their frames stay, on the parent body.
            flat_feet: Rectangular soles; a frame is added at each corner and the corners are
                contact points after ``feet`` (which may then be empty).
            source: What :func:`load_robot` takes to build this robot again (default: the name).
        """
        urdf_path = Path(urdf_path)
        if not urdf_path.is_file():
            raise RolomaError(f"URDF file not found: {urdf_path}")
        model = pin.buildModelFromUrdf(str(urdf_path), pin.JointModelFreeFlyer())
        q_pin = pin.neutral(model)
        if srdf_path is not None:
            if nominal_state is None:
                raise RolomaError("an SRDF needs the name of its nominal group_state")
            pin.loadReferenceConfigurations(model, str(srdf_path), False)
            if nominal_state not in model.referenceConfigurations:
                raise RolomaError(
                    f"SRDF {Path(srdf_path).name} has no group_state {nominal_state!r}; it has: "
                    f"{', '.join(sorted(entry.key() for entry in model.referenceConfigurations))}"
                )
            q_pin = np.array(model.referenceConfigurations[nominal_state], dtype=float)
        for joint, value in {**(nominal_joints or {}), **(locked_joints or {})}.items():
            q_pin[_scalar_joint_q_index(model, joint)] = value
        if locked_joints:
            model, q_pin = _reduced(model, q_pin, tuple(locked_joints))
        _check_joints(model)
        flat_feet = tuple(flat_feet)
        _add_corner_frames(model, flat_feet)
        feet = (*feet, *(c for foot in flat_feet for c in foot.corner_frames))
        frames = [f.name for f in model.frames]
        end_effectors = tuple(end_effectors)
        if hand is not None and hand not in end_effectors:
            end_effectors = (hand, *end_effectors)
        hand = end_effectors[0] if end_effectors else _base_frame(model)
        for frame in (*feet, *end_effectors):
            if frame not in frames:
                raise FrameNotFound(frame, frames)
        if len(set(feet)) != len(feet) or not feet:
            raise RolomaError(f"feet must be distinct frame names, got {list(feet)}")
        layout = ConfigLayout(n_joints=model.nv - 6)
        # Limits of the actuated joints in model order (all joints after the root are 1-DoF).
        q_lower = np.array(model.lowerPositionLimit[7:], dtype=float)
        q_upper = np.array(model.upperPositionLimit[7:], dtype=float)
        v_max = np.array(model.velocityLimit[6:], dtype=float)
        tau_max = np.array(model.effortLimit[6:], dtype=float)
        robot = cls(
            name=name or urdf_path.stem,
            model=model,
            feet=tuple(feet),
            hand=hand,
            urdf_path=urdf_path,
            q_nominal=layout.q_from_pinocchio(q_pin),
            q_lower=q_lower,
            q_upper=q_upper,
            v_max=v_max,
            tau_max=tau_max,
            layout=layout,
            end_effectors=end_effectors,
            locked_joints=tuple((j, float(x)) for j, x in (locked_joints or {}).items()),
            flat_feet=flat_feet,
            source=source or name or urdf_path.stem,
        )
        robot.q_nominal = robot._feet_on_ground(robot.q_nominal)
        return robot

    @classmethod
    def from_description(cls, desc: RobotDescription) -> Robot:
        """The robot a registry entry or robot file describes (:mod:`roloma.robots`)."""
        return cls.from_urdf(
            desc.urdf,
            feet=desc.feet,
            srdf_path=desc.srdf,
            nominal_state=desc.nominal_state,
            name=desc.name,
            end_effectors=desc.end_effectors,
            nominal_joints=dict(desc.nominal_joints),
            locked_joints=dict(desc.locked_joints),
            flat_feet=desc.flat_feet,
            source=desc.source or desc.name,
        )

    # ------------------------------------------------------------------ naming
    @property
    def joint_names(self) -> tuple[str, ...]:
        """Actuated joint names in model (and ``q``) order."""
        return tuple(self.model.names[2:])

    @property
    def frame_names(self) -> tuple[str, ...]:
        return tuple(f.name for f in self.model.frames)

    @property
    def n_joints(self) -> int:
        return self.layout.n_joints

    @property
    def nv(self) -> int:
        return self.layout.nv

    @property
    def nq(self) -> int:
        """Size of roloma's configuration (MRP base): ``6 + n_joints``."""
        return self.layout.nq

    @property
    def mass_kg(self) -> float:
        return float(sum(inertia.mass for inertia in self.model.inertias))

    def frame_id(self, name: str) -> int:
        """Pinocchio frame index of ``name``; an unknown name lists the valid ones."""
        # URDF fixed joints and their child links may share a name (same placement): take the first.
        frames = self.model.frames
        key = (id(self.model), len(frames))
        if self._frame_ids[0] != key:
            ids: dict[str, int] = {}
            for index, frame in enumerate(frames):
                ids.setdefault(frame.name, index)
            self._frame_ids = (key, ids)
        index = self._frame_ids[1].get(name)
        if index is None:
            raise FrameNotFound(name, self.frame_names)
        return index

    def joint_index(self, name: str) -> int:
        """Index of an actuated joint in the ``q_joints`` / ``tau`` vectors."""
        try:
            return self.joint_names.index(name)
        except ValueError:
            raise JointNotFound(name, self.joint_names) from None

    def foot_index(self, name: str) -> int:
        """Position of a foot in :attr:`feet`."""
        try:
            return self.feet.index(name)
        except ValueError:
            raise FrameNotFound(name, self.feet, what="foot") from None

    # ------------------------------------------------------------------ numerics
    def frame_placement(self, q: NDArray[np.float64], frame: str) -> pin.SE3:
        """World placement of ``frame`` at roloma configuration ``q``."""
        data = self.model.createData()
        pin.framesForwardKinematics(self.model, data, self.layout.q_to_pinocchio(q))
        return data.oMf[self.frame_id(frame)].copy()

    def foot_positions(self, q: NDArray[np.float64]) -> NDArray[np.float64]:
        """World positions of the feet [m], shape (n_feet, 3)."""
        data = self.model.createData()
        pin.framesForwardKinematics(self.model, data, self.layout.q_to_pinocchio(q))
        return np.array([data.oMf[self.frame_id(f)].translation for f in self.feet])

    def leg_reach(self, foot: str) -> LegReach:
        """``foot``'s :class:`LegReach`: the maximum over the limits of the joints below the hip (the
        only ones the distance depends on) by L-BFGS-B from :data:`REACH_STARTS` knee angles."""
        from scipy.optimize import minimize
        model, fid = self.model, self.frame_id(self.feet[self.foot_index(foot)])
        chain = [int(model.frames[fid].parentJoint)]  # the foot's joints, up to the free-flyer
        while model.parents[chain[0]] > 1:
            chain.insert(0, int(model.parents[chain[0]]))
        if len(chain) < 3:
            raise RolomaError(f"foot {foot!r} hangs from {len(chain)} joint(s); a reach needs a hip and a knee")
        hip, iq = chain[1], [int(model.joints[i].idx_q) for i in chain[2:]]
        lo, hi = model.lowerPositionLimit[iq], model.upperPositionLimit[iq]
        key = (foot, lo.tobytes(), hi.tobytes())
        if key in self._reaches:
            return self._reaches[key]
        data, q = model.createData(), pin.neutral(model)
        def minus_squared(x: NDArray[np.float64]) -> float:  # -|foot - hip|^2 [m^2]
            q[iq] = x
            pin.forwardKinematics(model, data, q)
            return -float(np.sum((pin.updateFramePlacement(model, data, fid).translation - data.oMi[hip].translation) ** 2))
        starts = np.linspace(max(lo[0], -np.pi), min(hi[0], np.pi), REACH_STARTS)
        best = max(-minimize(minus_squared, np.clip(np.r_[a, np.zeros(len(iq) - 1)], lo, hi), method="L-BFGS-B",
                             bounds=list(zip(lo, hi)), options=REACH_TOLERANCES).fun for a in starts)
        frame = next(f.name for f in model.frames if f.parentJoint == hip and f.type == pin.FrameType.JOINT)
        self._reaches[key] = LegReach(foot, model.names[hip], frame, float(np.sqrt(best)))
        return self._reaches[key]

    def _feet_on_ground(self, q: NDArray[np.float64]) -> NDArray[np.float64]:
        """Shift the base vertically so that the mean foot height is zero."""
        q = q.copy()
        q[self.layout.base_position][2] -= float(np.mean(self.foot_positions(q)[:, 2]))
        return q

    def __repr__(self) -> str:
        """One line (the Pinocchio model and the limit arrays are left out: see :meth:`summary`)."""
        return (f"Robot({self.name!r}, {self.n_joints} joints, feet={list(self.feet)}, hand={self.hand!r}, "
                f"mass {self.mass_kg:.1f} kg)")

    def summary(self) -> str:
        """A human-readable summary: joints and limits, feet, hand, mass."""
        lines = [
            f"robot {self.name}: n_joints = {self.n_joints}, nv = {self.nv}, "
            f"nq = {self.nq} (MRP base), mass = {self.mass_kg:.3f} kg",
            f"  URDF: {self.urdf_path.name}",
            f"  feet: {', '.join(self.feet)}",
            *(f"  flat foot {f.name}: {f.length_m:.3f} x {f.width_m:.3f} m at {f.frame}" for f in self.flat_feet),
            f"  hand: {self.hand}" + ("" if self.end_effectors else " (no arm: the base link)"),
            f"  {'joint':<20} {'q_min [rad]':>12} {'q_max [rad]':>12} {'|v| max [rad/s]':>16} "
            f"{'|tau| max [N m]':>16} {'q_nominal':>10}",
        ]
        qj = self.q_nominal[self.layout.joints]
        for i, name in enumerate(self.joint_names):
            lines.append(
                f"  {name:<20} {self.q_lower[i]:>12.3f} {self.q_upper[i]:>12.3f} "
                f"{self.v_max[i]:>16.3f} {self.tau_max[i]:>16.1f} {qj[i]:>10.3f}"
            )
        for joint, value in self.locked_joints:
            lines.append(f"  locked: {joint} = {value:.3f}")
        base = self.q_nominal[self.layout.base_position]
        lines.append(f"  nominal base position [m]: {np.array2string(base, precision=4)}")
        return "\n".join(lines)


def _check_joints(model: pin.Model) -> None:
    if model.joints[1].shortname() != "JointModelFreeFlyer":
        raise UnsupportedJoint("the root joint must be a free-flyer")
    for j in range(2, model.njoints):
        kind = model.joints[j].shortname()
        if kind not in SUPPORTED_JOINTS:
            raise UnsupportedJoint(
                f"joint {model.names[j]!r} is of type {kind}, which roloma's symbolic dynamics "
                f"do not support; supported: {', '.join(SUPPORTED_JOINTS)}"
            )


def _scalar_joint_q_index(model: pin.Model, joint: str) -> int:
    """Index in Pinocchio's ``q`` of the 1-DoF joint ``joint``; an unknown name lists the
    joints of the model."""
    names = [model.names[j] for j in range(2, model.njoints)]
    if joint not in names:
        raise JointNotFound(joint, names)
    jmodel = model.joints[model.getJointId(joint)]
    if jmodel.nq != 1:
        raise UnsupportedJoint(f"joint {joint!r} has {jmodel.nq} position coordinates; only 1-DoF joints take a value")
    return int(jmodel.idx_q)


def _reduced(model: pin.Model, q_pin: NDArray[np.float64], locked: tuple[str, ...]) -> tuple[pin.Model, NDArray[np.float64]]:
    """``model`` without the ``locked`` joints (fixed at their values in ``q_pin``) and the
    configuration of the others."""
    keep = [model.names[j] for j in range(1, model.njoints) if model.names[j] not in locked]
    reduced = pin.buildReducedModel(model, [model.getJointId(j) for j in locked], q_pin)
    q_out = pin.neutral(reduced)
    for name in keep:
        src, dst = model.joints[model.getJointId(name)], reduced.joints[reduced.getJointId(name)]
        q_out[dst.idx_q:dst.idx_q + dst.nq] = q_pin[src.idx_q:src.idx_q + src.nq]
    return reduced, q_out


def _add_corner_frames(model: pin.Model, flat_feet: tuple[FlatFoot, ...]) -> None:
    """Add a frame at each corner of each flat foot, on the body of its sole frame."""
    frames = [f.name for f in model.frames]
    for foot in flat_feet:
        if foot.frame not in frames:
            raise FrameNotFound(foot.frame, frames)
        sole_id = frames.index(foot.frame)
        sole = model.frames[sole_id]
        for name, offset in zip(foot.corner_frames, foot.corner_offsets_m):
            if name in frames:
                raise RolomaError(f"flat foot {foot.name!r}: the model already has a frame named {name!r}")
            placement = sole.placement * pin.SE3(np.eye(3), np.array(offset))
            model.addFrame(pin.Frame(name, sole.parentJoint, sole_id, placement, pin.FrameType.OP_FRAME))
        frames = [f.name for f in model.frames]


def _base_frame(model: pin.Model) -> str:
    """The body frame of the free-flyer (the URDF's root link)."""
    for frame in model.frames:
        if frame.parentJoint == 1 and frame.type == pin.FrameType.BODY:
            return frame.name
    raise RolomaError("the model has no body on its free-flyer joint")


def load_robot(name: str | Path = DEFAULT_ROBOT) -> Robot:
    """Load a robot by registry name (:data:`roloma.robots.ROBOTS`) or from a robot file
    (a path ending with ``.toml``; format: :mod:`roloma.robots`)."""
    return Robot.from_description(robot_description(name))


def registry_table() -> str:
    """The registry's robots as a Markdown table: mass [kg], joints, contacts, hand, summary."""
    from .robots import ROBOTS

    lines = ["| robot | mass [kg] | joints | contacts | hand (SUF frame) | description |",
             "|---|---|---|---|---|---|"]
    for name in sorted(ROBOTS):
        robot = load_robot(name)
        hand = f"`{robot.hand}`" + ("" if robot.end_effectors else " (base link: no arm)")
        lines.append(f"| `{name}` | {robot.mass_kg:.1f} | {robot.n_joints} | {len(robot.feet)} points | "
                     f"{hand} | {ROBOTS[name].summary} |")
    return "\n".join(lines)

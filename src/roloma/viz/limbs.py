"""The robot's limbs for plots: which actuated joints move which foot or hand.

A *limb* ends at a contact or an end effector: each point foot (named by its contact frame,
``LF_FOOT``), each flat foot (named by the sole, ``left_foot``; its corners share one chain)
and each end effector (``arm (j2s6s200_end_effector)``). Its joints are those on the
kinematic chain from the floating base to that frame that lie on no other limb's chain;
joints shared by several chains (a humanoid's torso) form the limb ``torso``, and joints on
no chain (a head) the limb ``other``. Every actuated joint is in exactly one limb.
"""

from __future__ import annotations

from dataclasses import dataclass

from ..robot import Robot

#: Name of the limb of the joints shared by several chains, and of those on none.
SHARED_LIMB = "torso"
OTHER_LIMB = "other"
#: Pinocchio joint index of the floating base (0 is the universe).
ROOT_JOINT = 1


@dataclass(frozen=True)
class Limb:
    """One limb: display name, the frame it ends at and its joints (in ``q`` order).

    Attributes:
        name: ``LF_FOOT``, ``left_foot``, ``arm (<frame>)``, ``torso`` or ``other``.
        kind: ``"leg"``, ``"arm"``, ``"torso"`` or ``"other"``.
        frame: Frame at the end of the chain ("" for ``torso`` and ``other``).
        joints: Actuated joint names, in the model's order.
    """

    name: str
    kind: str
    frame: str
    joints: tuple[str, ...]


def _chain(robot: Robot, frame: str) -> set[int]:
    """Pinocchio joint indices from ``frame``'s parent joint up to (not including) the base."""
    model = robot.model
    joint = int(model.frames[robot.frame_id(frame)].parentJoint)
    out: set[int] = set()
    while joint > ROOT_JOINT:
        out.add(joint)
        joint = int(model.parents[joint])
    return out


def _tips(robot: Robot) -> list[tuple[str, str, str]]:
    """(limb name, kind, frame) of every chain end: point feet, flat feet, end effectors."""
    corners = {c for foot in robot.flat_feet for c in foot.corner_frames}
    tips = [(f, "leg", f) for f in robot.feet if f not in corners]
    tips += [(foot.name, "leg", foot.frame) for foot in robot.flat_feet]
    tips += [(f"arm ({f})", "arm", f) for f in robot.end_effectors]
    return tips


def robot_limbs(robot: Robot) -> list[Limb]:
    """The limbs of ``robot`` (module docstring): legs in contact order, then arms, then
    ``torso`` and ``other`` if they have joints."""
    names = robot.model.names
    tips = _tips(robot)
    chains = [_chain(robot, frame) for _, _, frame in tips]
    count: dict[int, int] = {}
    for chain in chains:
        for j in chain:
            count[j] = count.get(j, 0) + 1
    actuated = range(ROOT_JOINT + 1, robot.model.njoints)
    limbs = []
    for (name, kind, frame), chain in zip(tips, chains):
        joints = tuple(names[j] for j in actuated if j in chain and count[j] == 1)
        if joints:
            limbs.append(Limb(name, kind, frame, joints))
    shared = tuple(names[j] for j in actuated if count.get(j, 0) > 1)
    other = tuple(names[j] for j in actuated if j not in count)
    if shared:
        limbs.append(Limb(SHARED_LIMB, "torso", "", shared))
    if other:
        limbs.append(Limb(OTHER_LIMB, "other", "", other))
    return limbs

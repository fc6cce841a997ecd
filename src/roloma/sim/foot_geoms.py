"""The colliding geoms of a robot's feet in its MJCF: a sphere per point foot, a box per flat
foot (:mod:`.mjcf` writes them; :class:`~roloma.sim.model.SimModel` maps contacts back).

* **point feet**: a sphere of radius ``foot_radius_m``, placed in one of two ways
  (:attr:`~roloma.sim.mjcf.MjcfOptions.foot_placement`):

  - ``"bottom"`` (default): at a given configuration ``q_contact`` (the plan's first knot, or
    the knot a push test holds) the sphere's lowest point along the ground normal *is* the foot
    frame point, so the contact force acts at the planner's contact point. If the shank then
    turns by ``theta`` about a horizontal axis, the sphere rolls and the foot point (a point of
    its rim) stays nearly fixed: it rises by ``r (1 - cos theta)`` (2.6 mm for 0.5 rad at
    r = 2 cm) and moves ``r (theta - sin theta)`` along the ground (0.4 mm);
  - ``"center"``: the sphere is centred at the foot frame point and the ground plane is lowered
    by ``r`` along its normal; the foot point stays at the plan's height, but a rolling sphere
    carries it ``r theta`` along the ground (1 cm for 0.5 rad at r = 2 cm: a slip by the
    monitor's threshold) and the contact force acts ``r`` below it;
* **flat feet** (:attr:`roloma.robot.Robot.flat_feet`, ``flat_foot_geom="box"``, the default):
  one box of the sole's length x width (along the sole frame's x and y) and
  ``sole_thickness_m``, oriented like the sole frame, its bottom face in the sole plane (the
  ``"center"`` placement lowers the ground by the radius, and the box reaches down by as much),
  so the four corner contact points the planner uses are the corners of its bottom face. On flat
  ground MuJoCo's box-plane collision puts a contact at each penetrating vertex, i.e. at those
  corners; a tilted sole keeps its edge on the ground instead of rolling on spheres. The
  alternative ``"corners"`` is the point-foot sphere at each corner (as before box feet).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any
import numpy as np
import pinocchio as pin
from numpy.typing import NDArray

from ..robot import Robot
from .errors import SimError

#: How a flat foot collides: one box of the sole, or a sphere at each corner contact.
FLAT_FOOT_GEOMS = ("box", "corners")


@dataclass(frozen=True)
class FootGeom:
    """One colliding foot geom, in the body of its Pinocchio parent joint.

    Attributes:
        name: Geom name (the contact point's for a sphere, the flat foot's for a box).
        joint: Pinocchio index of the joint whose MuJoCo body carries it.
        kind: ``"sphere"`` or ``"box"``.
        size: MuJoCo size [m]: ``(radius,)`` or the box's half sizes ``(x, y, z)``.
        position: Centre in the joint frame [m].
        rotation: Orientation in the joint frame (3 x 3).
        contacts: The robot's contact points (:attr:`Robot.feet`) whose forces it carries.
    """

    name: str
    joint: int
    kind: str
    size: tuple[float, ...]
    position: NDArray[np.float64]
    rotation: NDArray[np.float64]
    contacts: tuple[str, ...]


def foot_geoms(robot: Robot, options: Any, normal: NDArray[np.float64],
               q_contact: NDArray[np.float64] | None) -> tuple[tuple[FootGeom, ...], float]:
    """The foot geoms of ``robot`` (module docstring) and the distance [m] the ground plane is
    lowered along ``normal`` (the radius for ``"center"``, else 0).

    ``options`` is the :class:`~roloma.sim.mjcf.MjcfOptions` (its ``foot_radius_m``,
    ``foot_placement``, ``flat_foot_geom`` and ``sole_thickness_m``; not imported here, as
    :mod:`.mjcf` imports this module). ``q_contact`` (roloma configuration, default the nominal
    pose): for ``"bottom"``, the configuration at which each sphere's lowest point along
    ``normal`` is its contact point."""
    model, radius = robot.model, options.foot_radius_m
    boxes = {c: foot for foot in robot.flat_feet for c in foot.corner_frames} if options.flat_foot_geom == "box" else {}
    rotations: dict[int, NDArray[np.float64]] = {}
    if options.foot_placement == "bottom":
        q_contact = robot.q_nominal if q_contact is None else np.asarray(q_contact, dtype=float)
        if q_contact.shape != (robot.nq,) or not np.all(np.isfinite(q_contact)):
            raise SimError(f"q_contact must be a finite vector of size {robot.nq}")
        data = model.createData()
        pin.forwardKinematics(model, data, robot.layout.q_to_pinocchio(q_contact))
        rotations = {j: data.oMi[j].rotation for j in range(model.njoints)}
    plane_offset = radius if options.foot_placement == "center" else 0.0
    out: list[FootGeom] = []
    for foot in robot.feet:
        if foot in boxes:
            continue
        frame = model.frames[robot.frame_id(foot)]
        centre = frame.placement.translation.copy()
        if options.foot_placement == "bottom":  # lowest point along the normal at q_contact
            centre = centre + rotations[frame.parentJoint].T @ (radius * np.asarray(normal))
        out.append(FootGeom(foot, frame.parentJoint, "sphere", (radius,), centre, np.eye(3), (foot,)))
    for flat in dict.fromkeys(boxes.values()):
        sole = model.frames[robot.frame_id(flat.frame)]
        half_z = options.sole_thickness_m / 2
        # bottom face in the sole plane ("bottom") or lowered with the ground ("center")
        centre = sole.placement.act(np.array([0.0, 0.0, half_z - plane_offset]))
        out.append(FootGeom(flat.name, sole.parentJoint, "box", (flat.length_m / 2, flat.width_m / 2, half_z),
                            centre, sole.placement.rotation.copy(), flat.corner_frames))
    return tuple(out), plane_offset

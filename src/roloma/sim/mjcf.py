"""MJCF (MuJoCo's XML) written from the robot's Pinocchio model, not from its URDF.

MuJoCo's URDF import rejects the default robot (COLLADA meshes, a base link whose mass sits in
a fixed child, no free joint; see ``docs/method.md`` §6). Writing the MJCF from the
Pinocchio model sidesteps all three and makes the model agreement direct:

* one MuJoCo body per Pinocchio joint, named like the joint (the root body is ``base``),
  placed at ``model.jointPlacements[j]`` in its parent body: **the MuJoCo body frame is the
  Pinocchio joint frame**, so positions, axes and inertias are copied without transformation;
* the root body has a free joint (MuJoCo: ``qpos = [position (world), quaternion w x y z]``,
  ``qvel = [linear velocity (world), angular velocity (body)]``, see :mod:`.model`);
* hinge (slide) joints on the Pinocchio axis, with the URDF position limits and
  ``actuatorfrcrange = +-tau_max`` [N m]; one affine ``general`` actuator per joint (gear 1,
  ``forcerange = +-tau_max``), a plain motor until :class:`~roloma.sim.controller.TrackingController`
  sets its PD terms;
* ``<inertial>`` per body from ``model.inertias[j]`` (mass [kg], CoM [m] and the full
  rotational inertia about the CoM [kg m^2], both in the joint frame, via ``fullinertia``);
  fixed URDF links are already merged into their joint's inertia by Pinocchio;
* **feet** (:mod:`.foot_geoms`): a sphere of radius ``foot_radius_m`` per point foot, its
  bottom at the foot frame point at ``q_contact`` (``foot_placement="bottom"``) or centred on
  it above a lowered ground (``"center"``); a box of the sole per flat foot, its bottom face
  holding the four corner contact points;
* only the foot geoms collide, and only with the ground (no self-collision, no knee or
  base contact: a fall is detected from the base pose instead); friction = the planner's
  ``mu`` on an elliptic (Coulomb) cone by default, ``condim = 3`` (no torsional or rolling
  friction). The planner's pyramid ``|f_t|, |f_b| <= mu / sqrt(2) f_n`` lies inside this cone;
* sites at the feet, the hand frame (with its orientation) and the base;
* no meshes (the robot's are COLLADA); thin capsules between joint origins (``group 1``, no
  collision, no mass) show the structure in a viewer.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin
from numpy.typing import NDArray

from ..robot import Robot
from .errors import SimError
from .foot_geoms import FLAT_FOOT_GEOMS, FootGeom, foot_geoms

#: Name of the MuJoCo body of Pinocchio's root joint.
BASE_BODY = "base"
#: Name of the ground geom.
GROUND_GEOM = "ground"
#: Contact cones MuJoCo offers.
CONES = ("elliptic", "pyramidal")
#: Where the foot spheres sit relative to the foot frames (see the module docstring).
FOOT_PLACEMENTS = ("bottom", "center")
#: Thickest box of a flat foot [m] (MjcfOptions.sole_thickness_m).
MAX_SOLE_THICKNESS_M = 0.2
#: Integrators MuJoCo offers.
INTEGRATORS = ("Euler", "implicit", "implicitfast", "RK4")

_HINGES = {"JointModelRX": (1.0, 0.0, 0.0), "JointModelRY": (0.0, 1.0, 0.0), "JointModelRZ": (0.0, 0.0, 1.0)}
_SLIDES = {"JointModelPX": (1.0, 0.0, 0.0), "JointModelPY": (0.0, 1.0, 0.0), "JointModelPZ": (0.0, 0.0, 1.0)}


@dataclass(frozen=True)
class Ground:
    """A ground plane in the world frame.

    Attributes:
        normal: Unit normal (world), pointing out of the ground.
        point: A point of the contact surface [m] (world); the foot frame points rest on it.
        friction_coefficient: Coulomb ``mu`` of the foot-ground contacts.
    """

    normal: tuple[float, float, float] = (0.0, 0.0, 1.0)
    point: tuple[float, float, float] = (0.0, 0.0, 0.0)
    friction_coefficient: float = 0.7

    def __post_init__(self) -> None:
        n = np.asarray(self.normal, dtype=float)
        if n.shape != (3,) or not np.all(np.isfinite(n)) or np.linalg.norm(n) < 1e-9:
            raise SimError(f"ground normal must be a finite nonzero 3-vector, got {self.normal}")
        object.__setattr__(self, "normal", tuple(float(x) for x in n / np.linalg.norm(n)))
        p = np.asarray(self.point, dtype=float)
        if p.shape != (3,) or not np.all(np.isfinite(p)):
            raise SimError(f"ground point must be a finite 3-vector, got {self.point}")
        object.__setattr__(self, "point", tuple(float(x) for x in p))
        if not np.isfinite(self.friction_coefficient) or self.friction_coefficient <= 0:
            raise SimError(f"friction_coefficient must be positive, got {self.friction_coefficient}")

    def height(self, points_world: NDArray[np.float64]) -> NDArray[np.float64]:
        """Signed distance [m] of points (..., 3) above the contact surface, along the normal."""
        return (np.asarray(points_world) - np.asarray(self.point)) @ np.asarray(self.normal)

    def tangential(self, displacement_world: NDArray[np.float64]) -> NDArray[np.float64]:
        """The part of displacements (..., 3) [m] in the plane (normal component removed)."""
        d = np.asarray(displacement_world, dtype=float)
        n = np.asarray(self.normal)
        return d - (d @ n)[..., None] * n


@dataclass(frozen=True)
class MjcfOptions:
    """How the MJCF is written.

    Attributes:
        timestep_s: Physics step [s] (at most 1 ms).
        foot_radius_m: Radius of the foot spheres [m], centred at the foot frame points.
        cone: Friction cone, ``"elliptic"`` (Coulomb, ``|f_t| <= mu f_n``) or ``"pyramidal"``.
        impratio: MuJoCo's frictional-to-normal impedance ratio (larger: less creep of
            sticking feet; MuJoCo recommends > 1 with elliptic cones).
        contact_solref: Contact ``(time constant [s], damping ratio)``; the time constant
            should be at least twice the timestep.
        armature: Rotor inertia added to every actuated joint [kg m^2] (0: exactly
            Pinocchio's model; the planner has none).
        integrator: MuJoCo integrator name.
        visual_capsules: Add massless, non-colliding capsules between joint origins.
        foot_placement: ``"bottom"`` (sphere bottom at the foot point at ``q_contact``) or
            ``"center"`` (sphere centred at the foot point, ground lowered by the radius).
        flat_foot_geom: A flat foot's geom: ``"box"`` (the sole) or ``"corners"`` (a sphere
            at each corner contact); :mod:`.foot_geoms`.
        sole_thickness_m: Thickness of a flat foot's box [m] (above the sole plane).
    """

    timestep_s: float = 5e-4
    foot_radius_m: float = 0.02
    cone: str = "elliptic"
    impratio: float = 10.0
    contact_solref: tuple[float, float] = (0.004, 1.0)
    armature: float = 0.0
    integrator: str = "implicitfast"
    visual_capsules: bool = True
    foot_placement: str = "bottom"
    flat_foot_geom: str = "box"
    sole_thickness_m: float = 0.02

    def __post_init__(self) -> None:
        if not 0 < self.timestep_s <= 1e-3:
            raise SimError(f"timestep_s must be in (0, 1e-3] s, got {self.timestep_s}")
        if not 0 < self.foot_radius_m < 0.2:
            raise SimError(f"foot_radius_m must be in (0, 0.2) m, got {self.foot_radius_m}")
        if self.cone not in CONES:
            raise SimError(f"cone must be one of {CONES}, got {self.cone!r}")
        if self.integrator not in INTEGRATORS:
            raise SimError(f"integrator must be one of {INTEGRATORS}, got {self.integrator!r}")
        if self.impratio < 1:
            raise SimError(f"impratio must be >= 1, got {self.impratio}")
        if self.contact_solref[0] < 2 * self.timestep_s:
            raise SimError(
                f"contact_solref time constant {self.contact_solref[0]} s is below twice the "
                f"timestep ({2 * self.timestep_s} s): MuJoCo would make the contact softer"
            )
        if self.foot_placement not in FOOT_PLACEMENTS:
            raise SimError(f"foot_placement must be one of {FOOT_PLACEMENTS}, got {self.foot_placement!r}")
        if self.flat_foot_geom not in FLAT_FOOT_GEOMS:
            raise SimError(f"flat_foot_geom must be one of {FLAT_FOOT_GEOMS}, got {self.flat_foot_geom!r}")
        if not 0 < self.sole_thickness_m < MAX_SOLE_THICKNESS_M:
            raise SimError(f"sole_thickness_m must be in (0, {MAX_SOLE_THICKNESS_M}) m, got {self.sole_thickness_m}")
        if self.armature < 0:
            raise SimError(f"armature must be >= 0, got {self.armature}")


@dataclass(frozen=True)
class Mjcf:
    """An MJCF document and the names it uses.

    Attributes:
        xml: The MJCF text.
        joints: MuJoCo joint (and actuator) names of the actuated joints, robot order.
        feet: Foot site names, robot/trajectory order.
        foot_geoms: Name of the colliding geom of each foot, same order (the contact point's
            sphere, or the box of the flat foot it is a corner of).
        hand_site: Site at the hand frame.
        hand_body: Body carrying the hand frame.
        ground: The ground plane it was written for.
        options: The options it was written with.
    """

    xml: str
    joints: tuple[str, ...]
    feet: tuple[str, ...]
    hand_site: str
    hand_body: str
    ground: Ground
    options: MjcfOptions = field(repr=False)
    foot_geoms: tuple[str, ...] = ()


def _vec(x: NDArray[np.float64] | tuple[float, ...]) -> str:
    return " ".join(f"{float(v):.17g}" for v in np.asarray(x, dtype=float).ravel())


def _quat_wxyz(rotation: NDArray[np.float64]) -> NDArray[np.float64]:
    """MuJoCo quaternion ``(w, x, y, z)`` of a rotation matrix."""
    xyzw = pin.Quaternion(np.asarray(rotation, dtype=float)).coeffs()
    return np.array([xyzw[3], xyzw[0], xyzw[1], xyzw[2]])


def _z_to(normal: NDArray[np.float64]) -> NDArray[np.float64]:
    """Rotation matrix taking the world z axis to ``normal`` (the plane geom's frame)."""
    n = np.asarray(normal, dtype=float)
    z = np.array([0.0, 0.0, 1.0])
    axis = np.cross(z, n)
    s, c = np.linalg.norm(axis), float(z @ n)
    if s < 1e-12:
        return np.eye(3) if c > 0 else np.diag([1.0, -1.0, -1.0])
    return pin.AngleAxis(float(np.arctan2(s, c)), axis / s).matrix()


def _joint_axis(robot: Robot, j: int) -> tuple[str, NDArray[np.float64]]:
    joint = robot.model.joints[j]
    kind = joint.shortname()
    if kind in _HINGES:
        return "hinge", np.array(_HINGES[kind])
    if kind in _SLIDES:
        return "slide", np.array(_SLIDES[kind])
    if kind == "JointModelRevoluteUnaligned":
        return "hinge", np.asarray(joint.extract().axis, dtype=float)
    if kind == "JointModelPrismaticUnaligned":
        return "slide", np.asarray(joint.extract().axis, dtype=float)
    raise SimError(f"joint {robot.model.names[j]!r} of type {kind} has no MJCF counterpart here")


def _inertial(parent: ET.Element, inertia: pin.Inertia) -> None:
    i = np.asarray(inertia.inertia, dtype=float)
    ET.SubElement(parent, "inertial", {
        "pos": _vec(inertia.lever),
        "mass": f"{float(inertia.mass):.17g}",
        # MuJoCo's order: ixx iyy izz ixy ixz iyz
        "fullinertia": _vec([i[0, 0], i[1, 1], i[2, 2], i[0, 1], i[0, 2], i[1, 2]]),
    })


def _capsule(parent: ET.Element, end: NDArray[np.float64], radius_m: float = 0.015) -> None:
    if np.linalg.norm(end) < 1e-3:
        return
    ET.SubElement(parent, "geom", {
        "type": "capsule", "fromto": _vec(np.concatenate([np.zeros(3), end])),
        "size": f"{radius_m}", "group": "1", "contype": "0", "conaffinity": "0",
        "mass": "0", "rgba": "0.6 0.6 0.65 1",
    })


def _foot_geom(body: ET.Element, geom: FootGeom, mu: float, options: MjcfOptions) -> None:
    """A colliding foot geom (:mod:`.foot_geoms`): friction ``mu``, collides with the ground only."""
    attrs = {"name": geom.name, "type": geom.kind, "size": _vec(geom.size), "pos": _vec(geom.position)}
    if geom.kind != "sphere":
        attrs["quat"] = _vec(_quat_wxyz(geom.rotation))
    ET.SubElement(body, "geom", {
        **attrs, "friction": f"{mu:.17g} 0 0", "condim": "3", "contype": "1", "conaffinity": "0",
        "solref": _vec(options.contact_solref), "rgba": "0.2 0.2 0.2 1",
    })


def build_mjcf(
    robot: Robot,
    ground: Ground | None = None,
    options: MjcfOptions | None = None,
    q_contact: NDArray[np.float64] | None = None,
) -> Mjcf:
    """Write the MJCF of ``robot`` standing on ``ground``.

    Args:
        robot: The robot; its Pinocchio model is the source of every number.
        ground: The ground plane (default: z = 0, ``mu = 0.7``).
        options: Timestep, foot radius, contact parameters.
        q_contact: roloma configuration (MRP base) at which the foot spheres' bottoms are at
            the foot points (``foot_placement="bottom"``; default: the robot's nominal pose;
            a flat foot's box does not depend on it).

    Returns:
        The document and the names of its joints, foot sites and hand site.
    """
    ground = ground or Ground()
    options = options or MjcfOptions()
    model = robot.model
    normal = np.asarray(ground.normal)
    geoms, plane_offset = foot_geoms(robot, options, normal, q_contact)
    geom_of = {contact: g.name for g in geoms for contact in g.contacts}
    root_placement = model.jointPlacements[1]
    if not np.allclose(root_placement.homogeneous, np.eye(4)):
        raise SimError("the root joint's placement must be the identity")
    mu = ground.friction_coefficient

    root = ET.Element("mujoco", {"model": robot.name})
    ET.SubElement(root, "compiler", {"angle": "radian", "autolimits": "true", "inertiafromgeom": "false"})
    ET.SubElement(root, "option", {
        "timestep": f"{options.timestep_s:.17g}",
        "gravity": _vec(model.gravity.linear),
        "cone": options.cone,
        "impratio": f"{options.impratio:.17g}",
        "integrator": options.integrator,
    })
    ET.SubElement(root, "size", {"memory": "16M"})
    visual = ET.SubElement(root, "visual")
    ET.SubElement(visual, "global", {"offwidth": "1280", "offheight": "720"})
    world = ET.SubElement(root, "worldbody")
    ET.SubElement(world, "light", {"pos": "0 0 3", "dir": "0 0 -1", "directional": "true"})
    ET.SubElement(world, "geom", {
        "name": GROUND_GEOM, "type": "plane", "size": "0 0 0.05",
        # "center" placement: lowered by the radius so that the sphere centres rest on it
        "pos": _vec(np.asarray(ground.point) - plane_offset * normal),
        "quat": _vec(_quat_wxyz(_z_to(normal))),
        "friction": f"{mu:.17g} 0 0", "condim": "3", "contype": "1", "conaffinity": "1",
        "solref": _vec(options.contact_solref), "rgba": "0.8 0.8 0.8 1",
    })

    # Frames (feet, hand) hang on their parent joint's body.
    sites: dict[int, list[tuple[str, pin.SE3, bool]]] = {}
    for foot in robot.feet:
        frame = model.frames[robot.frame_id(foot)]
        sites.setdefault(frame.parentJoint, []).append((foot, frame.placement, True))
    spheres = {g.name: g for g in geoms if g.kind == "sphere"}  # written after their foot's site
    boxes: dict[int, list] = {}  # written after the body's sites
    for geom in geoms:
        if geom.kind != "sphere":
            boxes.setdefault(geom.joint, []).append(geom)
    hand_frame = model.frames[robot.frame_id(robot.hand)]
    base_is_hand = robot.hand == BASE_BODY and hand_frame.parentJoint == 1 and hand_frame.placement.isIdentity()
    if not base_is_hand:  # a robot without an arm: its hand is the base link, whose site exists
        sites.setdefault(hand_frame.parentJoint, []).append((robot.hand, hand_frame.placement, False))

    bodies: dict[int, ET.Element] = {}
    body_names: dict[int, str] = {}
    joint_names: list[str] = []
    for j in range(1, model.njoints):
        name = BASE_BODY if j == 1 else model.names[j]
        parent_el = world if j == 1 else bodies[model.parents[j]]
        placement = model.jointPlacements[j]
        attrs = {"name": name}
        if j == 1:
            # the initial pose is set through qpos; the body sits at the world origin here
            attrs.update(pos="0 0 0")
        else:
            attrs.update(pos=_vec(placement.translation), quat=_vec(_quat_wxyz(placement.rotation)))
        body = ET.SubElement(parent_el, "body", attrs)
        bodies[j], body_names[j] = body, name
        if j == 1:
            ET.SubElement(body, "freejoint", {"name": "root"})
            ET.SubElement(body, "site", {"name": BASE_BODY, "size": "0.01"})
        else:
            kind, axis = _joint_axis(robot, j)
            idx = j - 2  # actuated joints follow the root in model order (checked below)
            tau = float(robot.tau_max[idx])
            jattrs = {
                "name": name, "type": kind, "axis": _vec(axis),
                "actuatorfrcrange": _vec([-tau, tau]),
                "armature": f"{options.armature:.17g}", "damping": "0", "frictionloss": "0",
            }
            lo, hi = float(robot.q_lower[idx]), float(robot.q_upper[idx])
            if np.isfinite(lo) and np.isfinite(hi) and lo < hi:
                jattrs["range"] = _vec([lo, hi])
            ET.SubElement(body, "joint", jattrs)
            joint_names.append(name)
        _inertial(body, model.inertias[j])
        if options.visual_capsules:
            for child in range(j + 1, model.njoints):
                if model.parents[child] == j:
                    _capsule(body, model.jointPlacements[child].translation)
        for site_name, placement_in_joint, is_foot in sites.get(j, []):
            ET.SubElement(body, "site", {
                "name": site_name, "pos": _vec(placement_in_joint.translation),
                "quat": _vec(_quat_wxyz(placement_in_joint.rotation)), "size": "0.01",
            })
            if is_foot and site_name in spheres:
                _foot_geom(body, spheres[site_name], mu, options)
            if is_foot and options.visual_capsules:
                _capsule(body, placement_in_joint.translation)
        for geom in boxes.get(j, []):
            _foot_geom(body, geom, mu, options)
    if tuple(joint_names) != robot.joint_names:
        raise SimError("the model's actuated joints are not in Pinocchio's joint order")

    actuators = ET.SubElement(root, "actuator")
    for i, name in enumerate(joint_names):
        tau = float(robot.tau_max[i])
        # An affine actuator (a motor until the controller sets its PD terms), torque-limited.
        ET.SubElement(actuators, "general", {
            "name": name, "joint": name, "gear": "1", "gaintype": "fixed", "gainprm": "1",
            "biastype": "affine", "biasprm": "0 0 0", "forcerange": _vec([-tau, tau]),
            "ctrllimited": "false",
        })

    ET.indent(root)
    return Mjcf(
        xml=ET.tostring(root, encoding="unicode"),
        joints=tuple(joint_names),
        feet=tuple(robot.feet),
        hand_site=robot.hand,
        hand_body=body_names[hand_frame.parentJoint],
        ground=ground,
        options=options,
        foot_geoms=tuple(geom_of[f] for f in robot.feet),
    )

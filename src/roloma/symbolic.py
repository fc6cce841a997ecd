"""Symbolic kinematics and dynamics in CasADi, generated from a Pinocchio model.

Nothing here is robot specific: the recursive Newton-Euler algorithm walks the Pinocchio
model's kinematic tree (joint placements, joint axes, link inertias; fixed joints are already
folded in by Pinocchio's URDF parser). The base orientation is the MRP of roloma's layout and
``v`` is Pinocchio's free-flyer velocity (see :mod:`roloma.layout`), so the results compare
directly with ``pin.rnea``, ``pin.crba`` and ``pin.getFrameJacobian``.

Spatial vectors are handled as pairs of 3-vectors: motions ``(linear, angular)`` and forces
``(force, torque)``, both in the joint's local frame unless stated.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from functools import cached_property

import casadi as ca
import numpy as np

from .errors import UnsupportedJoint
from .mrp import mrp_to_matrix
from .robot import Robot

SX = ca.SX


def _rot_axis(axis: np.ndarray, angle: SX) -> SX:
    """Rotation of ``angle`` about the constant unit ``axis`` (Rodrigues)."""
    s = SX(_skew_np(axis))
    return SX.eye(3) + ca.sin(angle) * s + (1 - ca.cos(angle)) * ca.mtimes(s, s)


def _skew_np(a: np.ndarray) -> np.ndarray:
    return np.array([[0.0, -a[2], a[1]], [a[2], 0.0, -a[0]], [-a[1], a[0], 0.0]])


@dataclass(frozen=True)
class _JointInfo:
    """Static description of one model joint for the symbolic pass."""

    index: int  # Pinocchio joint index
    parent: int
    kind: str  # "free", "revolute", "prismatic"
    axis: np.ndarray  # unit axis in the joint frame (unused for the free-flyer)
    v_index: int  # index in v of the joint's (first) velocity
    placement_R: np.ndarray
    placement_p: np.ndarray


_AXES = {"X": np.array([1.0, 0.0, 0.0]), "Y": np.array([0.0, 1.0, 0.0]), "Z": np.array([0.0, 0.0, 1.0])}


def _joint_info(robot: Robot, j: int) -> _JointInfo:
    model = robot.model
    joint = model.joints[j]
    name = joint.shortname()
    placement = model.jointPlacements[j]
    common = dict(
        index=j,
        parent=int(model.parents[j]),
        v_index=int(joint.idx_v),
        placement_R=np.array(placement.rotation),
        placement_p=np.array(placement.translation),
    )
    if name == "JointModelFreeFlyer":
        return _JointInfo(kind="free", axis=np.zeros(3), **common)
    for prefix, kind in (("JointModelR", "revolute"), ("JointModelP", "prismatic")):
        if name in (prefix + "X", prefix + "Y", prefix + "Z"):
            return _JointInfo(kind=kind, axis=_AXES[name[-1]], **common)
    if name in ("JointModelRevoluteUnaligned", "JointModelPrismaticUnaligned"):
        axis = np.array(joint.extract().axis, dtype=float).reshape(3)
        kind = "revolute" if "Revolute" in name else "prismatic"
        return _JointInfo(kind=kind, axis=axis / np.linalg.norm(axis), **common)
    raise UnsupportedJoint(f"joint {model.names[j]!r} has unsupported type {name}")


class SymbolicDynamics:
    """CasADi functions of a robot's kinematics and dynamics.

    All functions take roloma's ``q`` (MRP base, size ``nq``) and ``v``/``a`` (size ``nv``).
    Built lazily and cached per frame set.

    Args:
        robot: The robot; its Pinocchio model is read once.
    """

    def __init__(self, robot: Robot) -> None:
        self.robot = robot
        self.layout = robot.layout
        self._joints = [_joint_info(robot, j) for j in range(1, robot.model.njoints)]
        self._cache: dict[tuple, ca.Function] = {}
        model = robot.model
        self._gravity = np.array(model.gravity.linear, dtype=float)
        self._inertia = {
            j.index: (
                float(model.inertias[j.index].mass),
                np.array(model.inertias[j.index].lever, dtype=float),
                np.array(model.inertias[j.index].inertia, dtype=float),
            )
            for j in self._joints
        }

    # ------------------------------------------------------------------ core passes
    def _local_transforms(self, q: SX) -> dict[int, tuple[SX, SX]]:
        """Parent-to-child placements ``(R, p)`` of every joint at ``q``."""
        lay = self.layout
        out: dict[int, tuple[SX, SX]] = {}
        for j in self._joints:
            R0, p0 = SX(j.placement_R), SX(j.placement_p)
            if j.kind == "free":
                out[j.index] = (mrp_to_matrix(q[lay.base_mrp]), q[lay.base_position])
                continue
            qi = q[6 + (j.v_index - 6)]
            if j.kind == "revolute":
                out[j.index] = (ca.mtimes(R0, _rot_axis(j.axis, qi)), p0)
            else:
                out[j.index] = (R0, p0 + ca.mtimes(R0, SX(j.axis)) * qi)
        return out

    def _world_placements(self, local: dict[int, tuple[SX, SX]]) -> dict[int, tuple[SX, SX]]:
        world: dict[int, tuple[SX, SX]] = {0: (SX.eye(3), SX.zeros(3))}
        for j in self._joints:
            Rp, pp = world[j.parent]
            R, p = local[j.index]
            world[j.index] = (ca.mtimes(Rp, R), pp + ca.mtimes(Rp, p))
        return world

    def _subspace(self, j: _JointInfo, vel: SX) -> tuple[SX, SX]:
        """Joint motion ``S_j qd_j`` as (linear, angular) in the joint frame."""
        if j.kind == "free":
            return vel[0:3], vel[3:6]
        w = vel[j.v_index]
        axis = SX(j.axis)
        if j.kind == "revolute":
            return SX.zeros(3), axis * w
        return axis * w, SX.zeros(3)

    def _rnea(self, q: SX, v: SX, a: SX, ext: dict[int, tuple[SX, SX]]) -> SX:
        """Generalized forces ``M a + h - sum J^T f_ext`` (``ext``: local joint-frame wrenches)."""
        local = self._local_transforms(q)
        vel: dict[int, tuple[SX, SX]] = {0: (SX.zeros(3), SX.zeros(3))}
        acc: dict[int, tuple[SX, SX]] = {0: (SX(-self._gravity), SX.zeros(3))}
        force: dict[int, list[SX]] = {}
        for j in self._joints:
            R, p = local[j.index]
            vl, wl = _act_inv(R, p, *vel[j.parent])
            al, bl = _act_inv(R, p, *acc[j.parent])
            sv, sw = self._subspace(j, v)
            sa, sb = self._subspace(j, a)
            vi, wi = vl + sv, wl + sw
            # a_i = X a_parent + S qdd + v_i x (S qd)
            ci, di = _motion_cross(vi, wi, sv, sw)
            ai, bi = al + sa + ci, bl + sb + di
            vel[j.index] = (vi, wi)
            acc[j.index] = (ai, bi)
            mass, com, inertia = self._inertia[j.index]
            f, n = _inertia_times(mass, com, inertia, ai, bi)
            hf, hn = _inertia_times(mass, com, inertia, vi, wi)
            gf, gn = _motion_cross_force(vi, wi, hf, hn)
            f, n = f + gf, n + gn
            if j.index in ext:
                f, n = f - ext[j.index][0], n - ext[j.index][1]
            force[j.index] = [f, n]
        tau = [None] * self.layout.nv
        for j in reversed(self._joints):
            f, n = force[j.index]
            if j.kind == "free":
                for k in range(3):
                    tau[k] = f[k]
                    tau[3 + k] = n[k]
            elif j.kind == "revolute":
                tau[j.v_index] = ca.dot(SX(j.axis), n)
            else:
                tau[j.v_index] = ca.dot(SX(j.axis), f)
            if j.parent > 0:
                R, p = local[j.index]
                pf, pn = _act_force(R, p, f, n)
                force[j.parent][0] = force[j.parent][0] + pf
                force[j.parent][1] = force[j.parent][1] + pn
        return ca.vertcat(*tau)

    def _frame(self, name: str) -> tuple[int, np.ndarray, np.ndarray]:
        fid = self.robot.frame_id(name)
        frame = self.robot.model.frames[fid]
        return int(frame.parentJoint), np.array(frame.placement.rotation), np.array(frame.placement.translation)

    def _ancestors(self, joint: int) -> list[_JointInfo]:
        by_index = {j.index: j for j in self._joints}
        chain = []
        while joint > 0:
            chain.append(by_index[joint])
            joint = by_index[joint].parent
        return chain

    # ------------------------------------------------------------------ public functions
    def _symbols(self) -> tuple[SX, SX, SX]:
        lay = self.layout
        return SX.sym("q", lay.nq), SX.sym("v", lay.nv), SX.sym("a", lay.nv)

    def frame_placement(self, frame: str) -> ca.Function:
        """``(q) -> (p [m], R)``: world position and rotation of ``frame``."""
        key = ("fk", frame)
        if key not in self._cache:
            q, _, _ = self._symbols()
            p, R = self._frame_pose(q, frame)
            self._cache[key] = ca.Function(f"fk_{frame}", [q], [p, R], ["q"], ["p", "R"])
        return self._cache[key]

    def _frame_pose(self, q: SX, frame: str) -> tuple[SX, SX]:
        joint, Rf, pf = self._frame(frame)
        world = self._world_placements(self._local_transforms(q))
        Rj, pj = world[joint]
        return pj + ca.mtimes(Rj, SX(pf)), ca.mtimes(Rj, SX(Rf))

    def _point_jacobian(self, q: SX, frame: str, world: dict | None = None) -> SX:
        """World-aligned linear Jacobian (3 x nv) of the origin of ``frame``."""
        joint, _, pf = self._frame(frame)
        if world is None:
            world = self._world_placements(self._local_transforms(q))
        Rj, pj = world[joint]
        x = pj + ca.mtimes(Rj, SX(pf))
        cols = [SX.zeros(3) for _ in range(self.layout.nv)]
        for j in self._ancestors(joint):
            R, p = world[j.index]
            if j.kind == "free":
                for k in range(3):
                    cols[k] = R[:, k]
                    cols[3 + k] = ca.cross(R[:, k], x - p)
            elif j.kind == "revolute":
                w = ca.mtimes(R, SX(j.axis))
                cols[j.v_index] = ca.cross(w, x - p)
            else:
                cols[j.v_index] = ca.mtimes(R, SX(j.axis))
        return ca.horzcat(*cols)

    def point_jacobian(self, frame: str) -> ca.Function:
        """``(q) -> J`` (3 x nv): ``J v`` is the world velocity of the origin of ``frame``."""
        key = ("jac", frame)
        if key not in self._cache:
            q, _, _ = self._symbols()
            self._cache[key] = ca.Function(
                f"jac_{frame}", [q], [self._point_jacobian(q, frame)], ["q"], ["J"]
            )
        return self._cache[key]

    def stacked_jacobians(self, frames: Sequence[str]) -> ca.Function:
        """``(q) -> J`` (3 n x nv): the point Jacobians of ``frames`` stacked in order."""
        key = ("jacs", tuple(frames))
        if key not in self._cache:
            q, _, _ = self._symbols()
            world = self._world_placements(self._local_transforms(q))
            J = ca.vertcat(*[self._point_jacobian(q, f, world) for f in frames])
            self._cache[key] = ca.Function("jacobians", [q], [J], ["q"], ["J"])
        return self._cache[key]

    def inverse_dynamics(self, force_frames: Sequence[str] = ()) -> ca.Function:
        """``(q, v, a, F) -> tau`` (nv): ``M a + h - sum_i J_i^T F_i``.

        ``F`` is (3, len(force_frames)): world-frame forces [N] at the origins of
        ``force_frames`` (feet, hand). With no frames the signature is ``(q, v, a)``.
        """
        key = ("id", tuple(force_frames))
        if key not in self._cache:
            q, v, a = self._symbols()
            F = SX.sym("F", 3, len(force_frames))
            local = self._local_transforms(q)
            world = self._world_placements(local)
            ext: dict[int, tuple[SX, SX]] = {}
            for i, frame in enumerate(force_frames):
                joint, _, pf = self._frame(frame)
                Rj, _ = world[joint]
                f_local = ca.mtimes(Rj.T, F[:, i])
                n_local = ca.cross(SX(pf), f_local)
                f0, n0 = ext.get(joint, (SX.zeros(3), SX.zeros(3)))
                ext[joint] = (f0 + f_local, n0 + n_local)
            tau = self._rnea(q, v, a, ext)
            if force_frames:
                self._cache[key] = ca.Function("inverse_dynamics", [q, v, a, F], [tau], ["q", "v", "a", "F"], ["tau"])
            else:
                self._cache[key] = ca.Function("inverse_dynamics", [q, v, a], [tau], ["q", "v", "a"], ["tau"])
        return self._cache[key]

    @cached_property
    def mass_matrix(self) -> ca.Function:
        """``(q) -> M`` (nv x nv), as the Jacobian of the RNEA in ``a`` at ``v = 0`` without gravity."""
        q, v, a = self._symbols()
        saved = self._gravity
        self._gravity = np.zeros(3)
        try:
            tau = self._rnea(q, SX.zeros(self.layout.nv), a, {})
        finally:
            self._gravity = saved
        return ca.Function("mass_matrix", [q], [ca.jacobian(tau, a)], ["q"], ["M"])


# ---------------------------------------------------------------------- spatial algebra
def _act_inv(R: SX, p: SX, lin: SX, ang: SX) -> tuple[SX, SX]:
    """Motion from parent to child coordinates: ``(R^T (lin - p x ang), R^T ang)``."""
    return ca.mtimes(R.T, lin - ca.cross(p, ang)), ca.mtimes(R.T, ang)


def _act_force(R: SX, p: SX, f: SX, n: SX) -> tuple[SX, SX]:
    """Force from child to parent coordinates: ``(R f, R n + p x R f)``."""
    rf = ca.mtimes(R, f)
    return rf, ca.mtimes(R, n) + ca.cross(p, rf)


def _motion_cross(v1: SX, w1: SX, v2: SX, w2: SX) -> tuple[SX, SX]:
    """Spatial motion cross product ``m1 x m2``."""
    return ca.cross(w1, v2) + ca.cross(v1, w2), ca.cross(w1, w2)


def _motion_cross_force(v: SX, w: SX, f: SX, n: SX) -> tuple[SX, SX]:
    """Spatial cross product of a motion with a force ``m x* f``."""
    return ca.cross(w, f), ca.cross(w, n) + ca.cross(v, f)


def _inertia_times(mass: float, com: np.ndarray, inertia: np.ndarray, lin: SX, ang: SX) -> tuple[SX, SX]:
    """Spatial inertia (mass, centre of mass, rotational inertia about it) times a motion."""
    c = SX(com)
    f = mass * (lin - ca.cross(c, ang))
    return f, ca.mtimes(SX(inertia), ang) + ca.cross(c, f)

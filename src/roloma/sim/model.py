"""A compiled MuJoCo model of a robot, with named addresses and roloma <-> MuJoCo state maps.

Conventions:

* roloma (and Pinocchio): ``q = [base position (world, m), base MRP, joints]``,
  ``v = [base linear velocity (base frame), base angular velocity (base frame), joint rates]``;
* MuJoCo free joint: ``qpos = [base position (world, m), quaternion (w, x, y, z)]``,
  ``qvel = [base linear velocity (world frame), base angular velocity (base frame)]``.

So ``qvel_linear = R v_linear``, the angular parts and the joints are equal. Generalized forces
map the same way: MuJoCo's base force rows are world-frame, Pinocchio's base-frame, so
``qfrc_linear = R f_linear``; the torque rows (about the base origin, base frame) are equal.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..mrp import matrix_to_mrp, mrp_to_matrix
from ..robot import Robot
from .errors import SimError, import_mujoco
from .mjcf import BASE_BODY, Ground, Mjcf, MjcfOptions, build_mjcf


@dataclass(frozen=True)
class FreeJointSlices:
    """Named parts of the free joint in ``qpos`` and ``qvel``."""

    position: slice  # qpos, world [m]
    quaternion: slice  # qpos, (w, x, y, z)
    linear: slice  # qvel, world frame [m/s]
    angular: slice  # qvel, body frame [rad/s]

    @classmethod
    def at(cls, qpos_adr: int, dof_adr: int) -> FreeJointSlices:
        return cls(slice(qpos_adr, qpos_adr + 3), slice(qpos_adr + 3, qpos_adr + 7),
                   slice(dof_adr, dof_adr + 3), slice(dof_adr + 3, dof_adr + 6))


def quat_wxyz_to_matrix(quat_wxyz: NDArray[np.float64]) -> NDArray[np.float64]:
    """Rotation matrix (body to world) of a MuJoCo quaternion ``(w, x, y, z)``."""
    mujoco = import_mujoco()
    mat = np.zeros(9)
    quat = np.asarray(quat_wxyz, dtype=float)
    mujoco.mju_quat2Mat(mat, quat / np.linalg.norm(quat))
    return mat.reshape(3, 3)


def matrix_to_quat_wxyz(rotation: NDArray[np.float64]) -> NDArray[np.float64]:
    """MuJoCo quaternion ``(w, x, y, z)`` of a rotation matrix."""
    mujoco = import_mujoco()
    quat = np.zeros(4)
    mujoco.mju_mat2Quat(quat, np.ascontiguousarray(rotation, dtype=float).ravel())
    return quat


class SimModel:
    """MuJoCo model and data of a robot, built from its Pinocchio model (:func:`build_mjcf`;
    ``ground``, ``options`` and ``q_contact`` are passed on to it).

    Attributes:
        robot: The roloma robot.
        mjcf: The MJCF it was compiled from.
        model, data: MuJoCo ``MjModel`` / ``MjData``.
        base: Free-joint slices of ``qpos`` / ``qvel``.
        joint_qpos, joint_dof: (n_j,) ``qpos`` / ``qvel`` addresses of the actuated joints,
            robot order.
        actuators: (n_j,) actuator ids, robot order.
        foot_sites, foot_geoms: (n_feet,) ids, robot order (the corners of a flat foot share
            its box geom; a contact of that box counts for the corner nearest to it).
        hand_site, hand_body, base_body: ids.
    """

    def __init__(
        self,
        robot: Robot,
        ground: Ground | None = None,
        options: MjcfOptions | None = None,
        q_contact: NDArray[np.float64] | None = None,
    ) -> None:
        mujoco = import_mujoco()
        self.robot = robot
        self.mjcf: Mjcf = build_mjcf(robot, ground, options, q_contact)
        try:
            self.model = mujoco.MjModel.from_xml_string(self.mjcf.xml)
        except ValueError as exc:
            raise SimError(f"MuJoCo rejected the generated MJCF: {exc}") from exc
        self.data = mujoco.MjData(self.model)
        m = self.model

        def ident(kind: Any, name: str) -> int:
            i = mujoco.mj_name2id(m, kind, name)
            if i < 0:
                raise SimError(f"the generated MJCF has no {kind.name} named {name!r}")
            return int(i)

        obj = mujoco.mjtObj
        root = ident(obj.mjOBJ_JOINT, "root")
        self.base = FreeJointSlices.at(int(m.jnt_qposadr[root]), int(m.jnt_dofadr[root]))
        jids = [ident(obj.mjOBJ_JOINT, n) for n in self.mjcf.joints]
        self.joint_qpos = np.array([m.jnt_qposadr[j] for j in jids], dtype=int)
        self.joint_dof = np.array([m.jnt_dofadr[j] for j in jids], dtype=int)
        self.actuators = np.array([ident(obj.mjOBJ_ACTUATOR, n) for n in self.mjcf.joints], dtype=int)
        self.foot_sites = np.array([ident(obj.mjOBJ_SITE, f) for f in self.mjcf.feet], dtype=int)
        self.foot_geoms = np.array([ident(obj.mjOBJ_GEOM, g) for g in self.mjcf.foot_geoms], dtype=int)
        self._geom_feet: dict[int, list[int]] = {}  # geom id -> the feet (contact points) it carries
        for i, g in enumerate(self.foot_geoms):
            self._geom_feet.setdefault(int(g), []).append(i)
        self.hand_site = ident(obj.mjOBJ_SITE, self.mjcf.hand_site)
        self.hand_body = ident(obj.mjOBJ_BODY, self.mjcf.hand_body)
        self.base_body = ident(obj.mjOBJ_BODY, BASE_BODY)
        self.ground_geom = ident(obj.mjOBJ_GEOM, "ground")

    @property
    def ground(self) -> Ground:
        return self.mjcf.ground

    @property
    def timestep_s(self) -> float:
        return float(self.model.opt.timestep)

    # ------------------------------------------------------------------ state maps
    def qpos_from_q(self, q: NDArray[np.float64]) -> NDArray[np.float64]:
        """MuJoCo ``qpos`` of a roloma configuration (MRP base)."""
        lay = self.robot.layout
        q = np.asarray(q, dtype=float).reshape(lay.nq)
        qpos = np.zeros(self.model.nq)
        qpos[self.base.position] = q[lay.base_position]
        qpos[self.base.quaternion] = matrix_to_quat_wxyz(mrp_to_matrix(q[lay.base_mrp]))
        qpos[self.joint_qpos] = q[lay.joints]
        return qpos

    def qvel_from_v(self, q: NDArray[np.float64], v: NDArray[np.float64]) -> NDArray[np.float64]:
        """MuJoCo ``qvel`` of a roloma/Pinocchio velocity at configuration ``q``."""
        lay = self.robot.layout
        v = np.asarray(v, dtype=float).reshape(lay.nv)
        qvel = np.zeros(self.model.nv)
        qvel[self.base.linear] = mrp_to_matrix(q[lay.base_mrp]) @ v[lay.base_linear]
        qvel[self.base.angular] = v[lay.base_angular]
        qvel[self.joint_dof] = v[lay.joints]
        return qvel

    def set_state(self, q: NDArray[np.float64], v: NDArray[np.float64] | None = None) -> None:
        """Reset the simulation to roloma ``q`` (MRP) and ``v`` (default zero), time 0."""
        mujoco = import_mujoco()
        mujoco.mj_resetData(self.model, self.data)
        self.data.qpos[:] = self.qpos_from_q(q)
        self.data.qvel[:] = 0.0 if v is None else self.qvel_from_v(q, v)
        mujoco.mj_forward(self.model, self.data)

    def state(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Current ``(q, v)`` in roloma's convention (MRP base, Pinocchio velocity)."""
        lay = self.robot.layout
        d = self.data
        rot = quat_wxyz_to_matrix(d.qpos[self.base.quaternion])
        q = np.zeros(lay.nq)
        q[lay.base_position] = d.qpos[self.base.position]
        q[lay.base_mrp] = matrix_to_mrp(rot)
        q[lay.joints] = d.qpos[self.joint_qpos]
        v = np.zeros(lay.nv)
        v[lay.base_linear] = rot.T @ d.qvel[self.base.linear]
        v[lay.base_angular] = d.qvel[self.base.angular]
        v[lay.joints] = d.qvel[self.joint_dof]
        return q, v

    def generalized_force_to_pinocchio(self, qfrc: NDArray[np.float64]) -> NDArray[np.float64]:
        """A MuJoCo generalized force (nv,) in roloma/Pinocchio's rows (base force in the base
        frame, base torque in the base frame, joint torques)."""
        lay = self.robot.layout
        rot = quat_wxyz_to_matrix(self.data.qpos[self.base.quaternion])
        out = np.zeros(lay.nv)
        out[lay.base_linear] = rot.T @ qfrc[self.base.linear]
        out[lay.base_angular] = qfrc[self.base.angular]
        out[lay.joints] = qfrc[self.joint_dof]
        return out

    # ------------------------------------------------------------------ measurements (after mj_forward/mj_step)
    @property
    def joint_positions(self) -> NDArray[np.float64]:
        """(n_j,) joint angles [rad], robot order."""
        return self.data.qpos[self.joint_qpos].copy()

    @property
    def joint_velocities(self) -> NDArray[np.float64]:
        """(n_j,) joint rates [rad/s], robot order."""
        return self.data.qvel[self.joint_dof].copy()

    def foot_positions(self) -> NDArray[np.float64]:
        """(n_feet, 3) world positions of the foot frame points [m]."""
        return self.data.site_xpos[self.foot_sites].copy()

    def _contact_foot(self, c: int) -> tuple[int, int] | None:
        """``(foot, geom)`` of contact ``c``: the foot (contact point) whose geom it touches,
        for a shared box the corner nearest to the contact point; None if no foot's."""
        con = self.data.contact[c]
        geom = next((g for g in (int(con.geom1), int(con.geom2)) if g in self._geom_feet), None)
        if geom is None:
            return None
        feet = self._geom_feet[geom]
        if len(feet) == 1:
            return feet[0], geom
        gap = np.linalg.norm(self.data.site_xpos[self.foot_sites[feet]] - con.pos, axis=1)
        return feet[int(np.argmin(gap))], geom

    def feet_in_contact(self) -> NDArray[np.bool_]:
        """(n_feet,) whether each foot's geom has a contact (with anything) now (a flat foot's
        corner: a contact of its box nearest to that corner)."""
        out = np.zeros(len(self.foot_geoms), dtype=bool)
        for c in range(self.data.ncon):
            hit = self._contact_foot(c)
            if hit is not None:
                out[hit[0]] = True
        return out

    def hand_position(self) -> NDArray[np.float64]:
        """World position of the hand frame point [m]."""
        return self.data.site_xpos[self.hand_site].copy()

    def base_pose(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Base position [m] and rotation (base to world)."""
        return (self.data.qpos[self.base.position].copy(),
                quat_wxyz_to_matrix(self.data.qpos[self.base.quaternion]))

    def foot_contact_forces(self) -> NDArray[np.float64]:
        """(n_feet, 3) world-frame ground forces on the feet [N] (sum over each foot's contacts)."""
        mujoco = import_mujoco()
        out = np.zeros((len(self.foot_geoms), 3))
        wrench = np.zeros(6)
        d = self.data
        for c in range(d.ncon):
            hit = self._contact_foot(c)
            if hit is None:
                continue
            foot, geom = hit
            con = d.contact[c]
            mujoco.mj_contactForce(self.model, d, c, wrench)
            # contact frame rows: normal, tangent 1, tangent 2; the force acts on geom2
            force_world = con.frame.reshape(3, 3).T @ wrench[:3]
            out[foot] += force_world if int(con.geom2) == geom else -force_world
        return out

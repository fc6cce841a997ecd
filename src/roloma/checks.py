"""Numerical checks of roloma's symbolic model against Pinocchio (used by the CLI and tests)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from .robot import Robot
from .symbolic import SymbolicDynamics


@dataclass(frozen=True)
class DynamicsCheck:
    """Largest absolute differences between the CasADi functions and Pinocchio."""

    robot: str
    samples: int
    fk_position_m: float
    fk_rotation: float
    jacobian: float
    mass_matrix: float
    rnea_Nm: float
    inverse_dynamics_Nm: float
    tolerance: float = 1e-9

    @property
    def passed(self) -> bool:
        return max(self.errors().values()) <= self.tolerance

    def errors(self) -> dict[str, float]:
        return {
            "frame position [m]": self.fk_position_m,
            "frame rotation [-]": self.fk_rotation,
            "point Jacobian [m]": self.jacobian,
            "mass matrix [kg m^2]": self.mass_matrix,
            "RNEA with gravity [N m]": self.rnea_Nm,
            "ID with contact forces [N m]": self.inverse_dynamics_Nm,
        }

    def format(self) -> str:
        lines = [f"symbolic dynamics vs Pinocchio ({self.robot}, {self.samples} random states):"]
        for name, err in self.errors().items():
            lines.append(f"  {name:<30} max |diff| = {err:.2e}")
        lines.append(f"  {'PASS' if self.passed else 'FAIL'} (tolerance {self.tolerance:.0e})")
        return "\n".join(lines)


def random_state(robot: Robot, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A random configuration near the nominal pose (|psi| < 1), velocity and acceleration."""
    lay = robot.layout
    q = robot.q_nominal.copy()
    q[lay.base_position] += rng.uniform(-0.5, 0.5, 3)
    q[lay.base_mrp] = rng.uniform(-0.4, 0.4, 3)
    q[lay.joints] += rng.uniform(-0.8, 0.8, robot.n_joints)
    return q, rng.normal(size=robot.nv), rng.normal(size=robot.nv)


def check_symbolic_dynamics(robot: Robot, samples: int = 20, seed: int = 0) -> DynamicsCheck:
    """Compare FK, point Jacobians, mass matrix, RNEA and ID with forces against Pinocchio."""
    sym = SymbolicDynamics(robot)
    model, data = robot.model, robot.model.createData()
    frames = (*robot.feet, robot.hand)
    ids = [robot.frame_id(f) for f in frames]
    fk = [sym.frame_placement(f) for f in frames]
    jac = sym.stacked_jacobians(frames)
    id_forces = sym.inverse_dynamics(frames)
    id_free = sym.inverse_dynamics()
    rng = np.random.default_rng(seed)
    err = dict(p=0.0, R=0.0, J=0.0, M=0.0, rnea=0.0, id=0.0)
    for _ in range(samples):
        q, v, a = random_state(robot, rng)
        forces = rng.normal(scale=50.0, size=(3, len(frames)))
        q_pin = robot.layout.q_to_pinocchio(q)
        pin.computeJointJacobians(model, data, q_pin)
        pin.framesForwardKinematics(model, data, q_pin)
        J_ref = np.vstack(
            [pin.getFrameJacobian(model, data, i, pin.LOCAL_WORLD_ALIGNED)[:3] for i in ids]
        )
        for fun, i in zip(fk, ids):
            p, R = fun(q)
            err["p"] = max(err["p"], np.abs(np.array(p).ravel() - data.oMf[i].translation).max())
            err["R"] = max(err["R"], np.abs(np.array(R) - data.oMf[i].rotation).max())
        err["J"] = max(err["J"], np.abs(np.array(jac(q)) - J_ref).max())
        M_ref = pin.crba(model, data, q_pin)
        M_ref = np.triu(M_ref) + np.triu(M_ref, 1).T
        err["M"] = max(err["M"], np.abs(np.array(sym.mass_matrix(q)) - M_ref).max())
        tau_ref = pin.rnea(model, data, q_pin, v, a)
        err["rnea"] = max(err["rnea"], np.abs(np.array(id_free(q, v, a)).ravel() - tau_ref).max())
        tau_ref_f = tau_ref - J_ref.T @ forces.T.ravel()
        err["id"] = max(err["id"], np.abs(np.array(id_forces(q, v, a, forces)).ravel() - tau_ref_f).max())
    return DynamicsCheck(
        robot=robot.name,
        samples=samples,
        fk_position_m=err["p"],
        fk_rotation=err["R"],
        jacobian=err["J"],
        mass_matrix=err["M"],
        rnea_Nm=err["rnea"],
        inverse_dynamics_Nm=err["id"],
    )

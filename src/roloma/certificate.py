"""Independent re-check of a planned trajectory with Pinocchio numerics.

Nothing here uses the CasADi model or the solver's constraint values: the discrete equations
of ``docs/method.md`` §2 are recomputed with ``pin.rnea`` and Pinocchio's frame Jacobians and placements,
and every limit is checked against the URDF. A plan is ``success`` only if every group's
largest violation is within the tolerance.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin
from numpy.typing import NDArray

from .robot import Robot
from .suf.friction import friction_rows

#: Default tolerance on every group, in the group's own units (m, rad, N m, N).
DEFAULT_TOLERANCE = 1e-6


@dataclass
class Certificate:
    """Largest violation per named group and the verdict."""

    violations: dict[str, float]
    tolerance: float = DEFAULT_TOLERANCE
    units: dict[str, str] = field(default_factory=dict)
    tolerances: dict[str, float] = field(default_factory=dict)

    def tolerance_of(self, name: str) -> float:
        """The tolerance of group ``name`` (a per-group override, else :attr:`tolerance`)."""
        return self.tolerances.get(name, self.tolerance)

    @property
    def passed(self) -> bool:
        return all(v <= self.tolerance_of(k) for k, v in self.violations.items())

    def add(self, name: str, value: float, tolerance: float, unit: str = "") -> None:
        """Add a check with its own tolerance (e.g. the SUF re-computed by the SOCP)."""
        self.violations[name] = float(value)
        self.tolerances[name] = float(tolerance)
        self.units[name] = unit

    def worst(self, n: int = 3) -> list[tuple[str, float]]:
        """The groups with the largest violation relative to their tolerance."""
        return sorted(self.violations.items(), key=lambda kv: -kv[1] / self.tolerance_of(kv[0]))[:n]

    def as_dict(self) -> dict:
        return {"passed": self.passed, "tolerance": self.tolerance, "violations": self.violations,
                "units": self.units, "tolerances": self.tolerances}

    def format(self) -> str:
        lines = [f"certificate ({'PASS' if self.passed else 'FAIL'}, tolerance {self.tolerance:.0e}):"]
        for name, val in self.violations.items():
            mark = "" if val <= self.tolerance_of(name) else "  <-- violated"
            lines.append(f"  {name:<28} {val:10.2e} {self.units.get(name, '')}{mark}")
        return "\n".join(lines)


def certify(
    robot: Robot,
    q: NDArray[np.float64],
    v: NDArray[np.float64],
    tau: NDArray[np.float64],
    lam: NDArray[np.float64],
    dt_s: float,
    schedule: NDArray[np.bool_],
    foot_targets: NDArray[np.float64],
    normals: NDArray[np.float64],
    mu: float,
    hand_force: NDArray[np.float64],
    hand_targets: tuple = (),
    clearances: tuple = (),
    tolerance: float = DEFAULT_TOLERANCE,
    reach: tuple = (),
    tilt: tuple = (),
) -> Certificate:
    """Re-check a trajectory (q, v: (M, ...); tau: (N, n_j); lam: (N, n_feet, 3)). ``reach``
    (:attr:`roloma.nlp.scenario.Scenario.reach`, per foot ``(hip frame, leg length [m], smallest
    and largest distance [m])``) adds the group ``feet/reach``: the largest excess [m] of a
    foot's distance from its hip over either limit, at every knot. ``tilt``
    (:attr:`roloma.nlp.scenario.Scenario.tilt`, per foot the smallest cosine of its tilt) adds
    ``feet/tilt``: the largest excess [rad] of a stance foot's tilt from its orientation at
    knot 0 (the angle between the ground normal ``n`` and ``R_foot(q_k) R_foot(q_0)^T n``)
    over its limit."""
    model, data, lay = robot.model, robot.model.createData(), robot.layout
    M, N = q.shape[0], q.shape[0] - 1
    foot_ids = [robot.frame_id(f) for f in robot.feet]
    hand_id = robot.frame_id(robot.hand)
    viol = dict.fromkeys(
        ["integration", "dynamics/base", "dynamics/joints", "contact", "friction", "swing force",
         "hand/position", "hand/orientation", "limits/position", "limits/velocity", "limits/torque",
         "boundary velocity", "clearance"], 0.0)
    units = {"integration": "[m, -, rad]", "dynamics/base": "[N, N m]", "dynamics/joints": "[N m]",
             "contact": "[m]", "friction": "[N]", "swing force": "[N]", "hand/position": "[m]",
             "hand/orientation": "[rad]", "limits/position": "[rad]", "limits/velocity": "[rad/s]",
             "limits/torque": "[N m]", "boundary velocity": "[m/s, rad/s]", "clearance": "[m]"}
    pyramids = [friction_rows(n / np.linalg.norm(n), mu) for n in normals]
    targets: dict[int, list] = {}  # knot -> its targets (the hand's, then other end effectors')
    for t in hand_targets:
        targets.setdefault(t.knot, []).append(t)
    placements = []
    hip_ids = [robot.frame_id(hip) for hip, *_ in reach]
    reach_excess = 0.0
    tilt_excess, axes = 0.0, []
    tilt_normals = [normals[i] / np.linalg.norm(normals[i]) for i in range(len(tilt))]
    tilt_limits = [float(np.arccos(smallest)) for smallest in tilt]  # [rad]
    for k in range(M):
        q_pin = lay.q_to_pinocchio(q[k])
        pin.computeJointJacobians(model, data, q_pin)
        pin.framesForwardKinematics(model, data, q_pin)
        feet = np.array([data.oMf[i].translation for i in foot_ids])
        placements.append(feet)
        for i, (fid, (_, _, min_m, max_m)) in enumerate(zip(hip_ids, reach)):
            dist = float(np.linalg.norm(feet[i] - data.oMf[fid].translation))
            reach_excess = max(reach_excess, min_m - dist, dist - max_m)
        stance = schedule[k]
        for i, (n, limit) in enumerate(zip(tilt_normals, tilt_limits)):
            if k == 0:
                axes.append(data.oMf[foot_ids[i]].rotation.T @ n)
            elif stance[i]:
                angle = float(np.arccos(np.clip(n @ data.oMf[foot_ids[i]].rotation @ axes[i], -1.0, 1.0)))
                tilt_excess = max(tilt_excess, angle - limit)
        if stance.any():
            viol["contact"] = max(viol["contact"], float(np.abs(feet[stance] - foot_targets[k, stance]).max()))
        for tgt in targets.get(k, ()):
            oMh = data.oMf[hand_id if tgt.frame is None else robot.frame_id(tgt.frame)]
            viol["hand/position"] = max(viol["hand/position"], float(np.linalg.norm(oMh.translation - tgt.position)))
            if tgt.rotation is not None:
                ang = float(np.linalg.norm(pin.log3(tgt.rotation.T @ oMh.rotation)))
                viol["hand/orientation"] = max(viol["hand/orientation"], ang)
            elif tgt.hand_axis is not None:
                w = oMh.rotation @ tgt.hand_axis
                ang = float(np.arccos(np.clip(w @ tgt.direction, -1.0, 1.0)))
                viol["hand/orientation"] = max(viol["hand/orientation"], ang)
        qj = q[k][lay.joints]
        viol["limits/position"] = max(viol["limits/position"], float(np.max(np.maximum(robot.q_lower - qj, qj - robot.q_upper))))
        vj = v[k][lay.joints]
        viol["limits/velocity"] = max(viol["limits/velocity"], float(np.max(np.abs(vj) - robot.v_max)))
        if k == N:
            break
        a = (v[k + 1] - v[k]) / dt_s
        tau_star = pin.rnea(model, data, q_pin, v[k], a)
        for i, fid in enumerate(foot_ids):
            J = pin.getFrameJacobian(model, data, fid, pin.LOCAL_WORLD_ALIGNED)[:3]
            tau_star = tau_star - J.T @ lam[k, i]
            if stance[i]:
                viol["friction"] = max(viol["friction"], float(np.max(pyramids[i] @ lam[k, i])))
            else:
                viol["swing force"] = max(viol["swing force"], float(np.abs(lam[k, i]).max()))
        Jh = pin.getFrameJacobian(model, data, hand_id, pin.LOCAL_WORLD_ALIGNED)[:3]
        tau_star = tau_star - Jh.T @ hand_force
        viol["dynamics/base"] = max(viol["dynamics/base"], float(np.abs(tau_star[:6]).max()))
        viol["dynamics/joints"] = max(viol["dynamics/joints"], float(np.abs(tau_star[lay.joints] - tau[k]).max()))
        viol["limits/torque"] = max(viol["limits/torque"], float(np.max(np.abs(tau[k]) - robot.tau_max)))
        # semi-implicit Euler in MRP coordinates: q_{k+1} = q_k + h G(q_k) v_{k+1}
        q_next = lay.integrate(q[k], v[k + 1], dt_s)
        viol["integration"] = max(viol["integration"], float(np.abs(q_next - q[k + 1]).max()))
    viol["boundary velocity"] = float(max(np.abs(v[0]).max(), np.abs(v[-1]).max()))
    for c in clearances:
        height = float(normals[c.foot] @ (placements[c.knot][c.foot] - c.plane_point))
        viol["clearance"] = max(viol["clearance"], c.height_m - height, height - c.max_height_m)
    if reach:
        viol["feet/reach"], units["feet/reach"] = reach_excess, "[m]"
    if tilt:
        viol["feet/tilt"], units["feet/tilt"] = tilt_excess, "[rad]"
    viol = {k: max(0.0, val) for k, val in viol.items()}
    return Certificate(viol, tolerance, units)

"""A whole-body inverse-dynamics QP controller (the standard of the field, as in TSID or OCS2).

At every control tick, with the measured state ``(q, v)`` (Pinocchio convention: base twist in
the base frame) it solves one dense QP in ``x = [a (nv), tau (n_j), lambda (3 n_feet)]``
(generalized accelerations [m/s^2, rad/s^2], joint torques [N m], world-frame foot forces [N]):

* equalities (named ``dynamics`` and ``contact/<foot>``):
  ``M a + h = S^T tau + J_c^T lambda + J_e^T f_hat`` (``f_hat`` the estimated hand force, world
  frame [N]; it makes the contact forces re-distribute), and per stance foot
  ``J_i a + Jdot_i v = -kd v_i - kp (p_i - p_i,ref)`` (Baumgarte: the foot point held where it
  touched down); per swing foot ``lambda_i = 0``;
* inequalities (``friction/<foot>``, ``torque``): the planner's inner friction pyramid
  (:func:`roloma.suf.friction.friction_rows` about each ground normal, ``mu`` of the
  trajectory) and ``|tau| <= tau_max``; optionally a cap on a stance foot's normal force (the
  ramps that unload a foot before lift-off and load it after touch-down) and a minimum (a
  stance foot is not unloaded to serve the motion tasks better: TSID's minimum normal force);
* costs (weighted least squares): the planned accelerations plus PD feedback on the base pose,
  the joints, the hand point and the swing feet's points (their planned positions, velocities
  and accelerations), the planned contact forces and (a small weight) the planned torques.

Solved with proxsuite's dense solver, warm-started from the previous tick. The foot forces act
at the bottom of the foot spheres (the MuJoCo contact point, ``contact_offset_m`` below the
foot frame point along the normal), the contact accelerations are those of the foot frame
points.
"""

from __future__ import annotations

import time

import numpy as np
import pinocchio as pin
from numpy.typing import NDArray

from ..robot import Robot
from .errors import SimError
from .wbc_settings import (  # noqa: F401 - re-exported
    QP_SOLVERS, QP_TOLERANCE, WbcGains, WbcSettings, WbcWeights, WholeBodyReference,
)

#: Row of a foot's unilateral constraint ``-n^T lambda <= 0`` among its five pyramid rows
#: (:func:`roloma.suf.friction.friction_rows`); its lower bound is ``-cap`` under a force cap.
UNILATERAL_ROW = 4


def skew(x: NDArray[np.float64]) -> NDArray[np.float64]:
    """The cross-product matrix ``[x]`` with ``[x] y = x cross y``."""
    return np.array([[0.0, -x[2], x[1]], [x[2], 0.0, -x[0]], [-x[1], x[0], 0.0]])


class WholeBodyQp:
    """The QP of one control tick (see the module docstring); sizes fixed at construction.

    Args:
        robot: The robot model.
        normals: (n_feet, 3) unit ground normals.
        mu: Friction coefficient of the pyramids.
        settings: Gains, weights, solver.
    """

    def __init__(self, robot: Robot, normals: NDArray[np.float64], mu: float,
                 settings: WbcSettings | None = None) -> None:
        from ..suf.friction import friction_rows

        self.robot, self.settings = robot, settings or WbcSettings()
        self.model, self.data = robot.model, robot.model.createData()
        self.drift_data = robot.model.createData()
        lay = robot.layout
        self.nv, self.nj, self.nf = lay.nv, robot.n_joints, len(robot.feet)
        self.n = self.nv + self.nj + 3 * self.nf
        self.n_eq = self.nv + 3 * self.nf
        self.n_in = 5 * self.nf + self.nj
        self.normals = np.asarray(normals, dtype=float).reshape(self.nf, 3)
        self.foot_ids = [robot.frame_id(f) for f in robot.feet]
        self.hand_id = robot.frame_id(robot.hand)
        self.tau_max = np.asarray(robot.tau_max, dtype=float)
        self.offsets = -self.settings.contact_offset_m * self.normals  # contact point - foot point
        # constant parts: friction pyramid and torque rows
        self.C = np.zeros((self.n_in, self.n))
        for i, n in enumerate(self.normals):
            self.C[5 * i:5 * i + 5, self._lam(i)] = friction_rows(n, mu)
        self.C[5 * self.nf:, self.nv:self.nv + self.nj] = np.eye(self.nj)
        self.l = np.concatenate([np.full(5 * self.nf, -1e20), -self.tau_max])
        self.u = np.concatenate([np.zeros(5 * self.nf), self.tau_max])
        # constant parts of the matrices
        w, gk = self.settings.weights, self.settings.gains
        nv, nj = self.nv, self.nj
        self._zero_nv = np.zeros(nv)
        self._lower = np.tril_indices(nv, -1)
        self._skews = [skew(d) for d in self.offsets]
        self._a0 = np.zeros((self.n_eq, self.n))
        self._a0[6:nv, nv:nv + nj] = -np.eye(nj)
        self._diag_a = np.concatenate([np.full(6, w.base), np.full(nj, w.joints)])
        self._h0 = np.diag(np.concatenate([self._diag_a, np.full(nj, w.torques), np.full(3 * self.nf, w.forces)])
                           + w.regularization)
        self._kp = np.concatenate([np.full(6, gk.base_kp), np.full(nj, gk.joint_kp)])
        self._kd = np.concatenate([np.full(6, gk.base_kd), np.full(nj, gk.joint_kd)])
        model = robot.model  # each foot's leg: the joints that support it, the root excluded
        self._leg_dofs = [np.array([model.joints[j].idx_v for j in model.supports[model.frames[f].parentJoint]
                                    if j > 1], dtype=int) for f in self.foot_ids]
        self._ref_key: tuple | None = None
        self._ref_kin: tuple = ()
        self._qp = None
        self.last_x: NDArray[np.float64] | None = None
        self.solve_time_s = 0.0
        self.build_time_s = 0.0
        self.iterations = 0

    def _lam(self, i: int) -> slice:
        start = self.nv + self.nj + 3 * i
        return slice(start, start + 3)

    def reset(self) -> None:
        """Forget the previous solution (the next solve starts cold)."""
        self._qp = None
        self.last_x = None

    def contact_jacobian(self, i: int) -> NDArray[np.float64]:
        """(3, nv) world-aligned Jacobian of foot ``i``'s contact point (after :meth:`build`)."""
        j = pin.getFrameJacobian(self.model, self.data, self.foot_ids[i], pin.LOCAL_WORLD_ALIGNED)
        return j[:3] - skew(self.offsets[i]) @ j[3:]

    def build(self, q: NDArray[np.float64], v: NDArray[np.float64], ref: WholeBodyReference,
              anchors: NDArray[np.float64]) -> tuple[NDArray[np.float64], ...]:
        """``(H, g, A, b, C, l, u)`` of the QP at state ``(q, v)`` with reference ``ref`` and
        stance-foot anchors (n_feet, 3) [m] (world positions the Baumgarte term pulls back to)."""
        model, data, lay = self.model, self.data, self.robot.layout
        gk, w = self.settings.gains, self.settings.weights
        nv, nj = self.nv, self.nj
        local = pin.LOCAL_WORLD_ALIGNED
        q_pin = lay.q_to_pinocchio(q)
        pin.crba(model, data, q_pin)
        pin.nonLinearEffects(model, data, q_pin, v)
        pin.computeJointJacobians(model, data, q_pin)
        pin.updateFramePlacements(model, data)
        dd = self.drift_data
        pin.forwardKinematics(model, dd, q_pin, v, self._zero_nv)
        a_mat, b = self._a0.copy(), np.zeros(self.n_eq)
        m = data.M
        a_mat[:nv, :nv] = m
        a_mat[:nv, :nv][self._lower] = m.T[self._lower]  # crba fills the upper triangle
        j_hand = pin.getFrameJacobian(model, data, self.hand_id, local)[:3]
        b[:nv] = -data.nle + j_hand.T @ np.asarray(ref.hand_force_N, dtype=float)
        for i, fid in enumerate(self.foot_ids):
            rows = slice(nv + 3 * i, nv + 3 * i + 3)
            j6 = pin.getFrameJacobian(model, data, fid, local)
            a_mat[:nv, self._lam(i)] = -(j6[:3] - self._skews[i] @ j6[3:]).T
            if ref.stance[i]:
                drift = pin.getFrameClassicalAcceleration(model, dd, fid, local).linear
                a_mat[rows, :nv] = j6[:3]
                b[rows] = (-drift - gk.contact_kd * (j6[:3] @ v)
                           - gk.contact_kp * (data.oMf[fid].translation - anchors[i]))
            else:
                a_mat[rows, self._lam(i)] = np.eye(3)
        # costs: the constant diagonal, then the task terms
        h, g = self._h0.copy(), np.zeros(self.n)
        g[:nv] = -self._diag_a * self._joint_space_targets(q, v, ref, data.oMi[1].rotation)
        for i in np.flatnonzero(~np.asarray(ref.stance, dtype=bool)):  # swing feet on their paths
            fid, dofs = self.foot_ids[i], self._leg_dofs[i]
            h[dofs, dofs] -= w.joints  # the foot task replaces the leg's joint task
            g[dofs] = 0.0
            j_foot = pin.getFrameJacobian(model, data, fid, local)[:3]
            swing = None if ref.swing_targets is None else ref.swing_targets[i]
            p_f, v_f, a_f = self.planned_feet(ref)[i] if swing is None or np.isnan(swing).any() else swing
            drift_f = pin.getFrameClassicalAcceleration(model, dd, fid, local).linear
            acc_f = (a_f + gk.foot_kp * (p_f - data.oMf[fid].translation) + gk.foot_kd * (v_f - j_foot @ v))
            h[:nv, :nv] += w.feet * (j_foot.T @ j_foot)
            g[:nv] -= w.feet * (j_foot.T @ (acc_f - drift_f))
        if w.com > 0:  # the plan's centre of mass, whatever the swing legs do
            j_com = pin.jacobianCenterOfMass(model, data, q_pin)
            pin.centerOfMass(model, dd, q_pin, v, self._zero_nv)
            c_ref, vc_ref, ac_ref = self._reference_kinematics(ref)[5]
            acc_c = ac_ref + gk.base_kp * (c_ref - dd.com[0]) + gk.base_kd * (vc_ref - dd.vcom[0])
            h[:nv, :nv] += w.com * (j_com.T @ j_com)
            g[:nv] -= w.com * (j_com.T @ (acc_c - dd.acom[0]))
        p_ref, v_ref, a_ref = self._hand_target(ref)
        drift_h = pin.getFrameClassicalAcceleration(model, dd, self.hand_id, local).linear
        acc_h = (a_ref + gk.hand_kp * (p_ref - data.oMf[self.hand_id].translation)
                 + gk.hand_kd * (v_ref - j_hand @ v))
        h[:nv, :nv] += w.hand * (j_hand.T @ j_hand)
        g[:nv] -= w.hand * (j_hand.T @ (acc_h - drift_h))
        forces = np.asarray(ref.forces, dtype=float).ravel()
        if ref.force_gain is not None:
            push = np.asarray(ref.hand_force_N, dtype=float) - np.asarray(ref.planned_hand_force_N, dtype=float)
            forces = forces + ref.force_gain @ push
        g[nv + nj:] = -w.forces * np.where(np.repeat(np.asarray(ref.stance, dtype=bool), 3), forces, 0.0)
        g[nv:nv + nj] = -w.torques * np.asarray(ref.tau, dtype=float)
        lower, upper = self.l, self.u
        rows = 5 * np.arange(self.nf) + UNILATERAL_ROW
        cap = np.full(self.nf, np.inf) if ref.normal_force_cap_N is None else np.asarray(ref.normal_force_cap_N, float)
        if ref.normal_force_cap_N is not None:  # -n^T lambda >= -cap
            lower = self.l.copy()
            lower[rows] = np.where(np.isfinite(cap), -cap, self.l[rows])
        if ref.min_normal_force_N > 0:  # -n^T lambda <= -min(f_min, cap) on the stance feet
            upper = self.u.copy()
            upper[rows] = np.where(np.asarray(ref.stance, dtype=bool), -np.minimum(ref.min_normal_force_N, cap), 0.0)
        return h, g, a_mat, b, self.C, lower, upper

    def _joint_space_targets(self, q: NDArray[np.float64], v: NDArray[np.float64],
                             ref: WholeBodyReference, rot: NDArray[np.float64]) -> NDArray[np.float64]:
        """Desired ``a`` (nv,): plan acceleration plus PD on the base pose (base frame, ``rot``
        base to world) and the joints."""
        lay = self.robot.layout
        e = np.empty(self.nv)
        e[0:3] = rot.T @ (ref.q[lay.base_position] - q[lay.base_position])
        e[3:6] = pin.log3(rot.T @ self._reference_kinematics(ref)[3])
        e[6:] = ref.q[lay.joints] - q[lay.joints]
        return np.asarray(ref.a, dtype=float) + self._kp * e + self._kd * (np.asarray(ref.v, dtype=float) - v)

    def planned_feet(self, ref: WholeBodyReference) -> list[tuple[NDArray[np.float64], ...]]:
        """Per foot, its point's planned (position [m], velocity [m/s], acceleration [m/s^2])
        (world) at the reference."""
        return self._reference_kinematics(ref)[4]

    def _hand_target(self, ref: WholeBodyReference) -> tuple[NDArray[np.float64], ...]:
        """Planned hand point position, velocity, acceleration (world) at the reference."""
        return self._reference_kinematics(ref)[:3]

    def _reference_kinematics(self, ref: WholeBodyReference) -> tuple[NDArray[np.float64], ...]:
        """Hand position, velocity, acceleration, the base rotation and each foot point's
        (position, velocity, acceleration) of ``ref``, cached while ``ref`` keeps the same
        arrays (a knot hold)."""
        key = (ref.q, ref.v, ref.a)
        if self._ref_key is not None and all(x is y for x, y in zip(key, self._ref_key)):
            return self._ref_kin
        model, data = self.model, self.ref_data
        pin.forwardKinematics(model, data, self.robot.layout.q_to_pinocchio(ref.q), ref.v, ref.a)
        pin.updateFramePlacements(model, data)
        frame = pin.LOCAL_WORLD_ALIGNED
        self._ref_kin = (data.oMf[self.hand_id].translation.copy(),
                         pin.getFrameVelocity(model, data, self.hand_id, frame).linear,
                         pin.getFrameClassicalAcceleration(model, data, self.hand_id, frame).linear,
                         data.oMi[1].rotation.copy(),
                         [(data.oMf[fid].translation.copy(), pin.getFrameVelocity(model, data, fid, frame).linear,
                           pin.getFrameClassicalAcceleration(model, data, fid, frame).linear)
                          for fid in self.foot_ids],
                         self._reference_com(ref))
        self._ref_key = key  # holds the arrays, so identity cannot be reused by others
        return self._ref_kin

    def _reference_com(self, ref: WholeBodyReference) -> tuple[NDArray[np.float64], ...]:
        """The plan's centre of mass position [m], velocity, acceleration (world) at ``ref``."""
        if self.settings.weights.com <= 0:
            return ()
        data = self.model.createData()
        pin.centerOfMass(self.model, data, self.robot.layout.q_to_pinocchio(ref.q), ref.v, ref.a)
        return data.com[0].copy(), data.vcom[0].copy(), data.acom[0].copy()

    @property
    def ref_data(self) -> pin.Data:
        if not hasattr(self, "_ref_data"):
            self._ref_data = self.model.createData()
        return self._ref_data

    def solve(self, q: NDArray[np.float64], v: NDArray[np.float64], ref: WholeBodyReference,
              anchors: NDArray[np.float64]) -> NDArray[np.float64]:
        """Solve the tick's QP; returns ``x`` (the previous solution if the solver failed)."""
        t0 = time.perf_counter()
        problem = self.build(q, v, ref, anchors)
        self.build_time_s = time.perf_counter() - t0
        t0 = time.perf_counter()
        if not self.settings.warm_start:
            self._qp = None
        x = self._solve_proxsuite(*problem) if self.settings.solver == "proxsuite" else self._solve_clarabel(*problem)
        self.solve_time_s = time.perf_counter() - t0
        if x is None or not np.all(np.isfinite(x)):
            if self.last_x is None:
                raise SimError("the WBC QP failed at its first tick")
            return self.last_x
        self.last_x = x
        return x

    def _solve_proxsuite(self, h, g, a, b, c, l, u) -> NDArray[np.float64] | None:  # noqa: ANN001
        import proxsuite

        if self._qp is None:
            qp = proxsuite.proxqp.dense.QP(self.n, self.n_eq, self.n_in)
            qp.settings.eps_abs = QP_TOLERANCE
            qp.settings.eps_rel = 0.0
            qp.settings.verbose = False
            qp.init(h, g, a, b, c, l, u)
            qp.solve()
            # warm start only once there is a previous result (before, proxsuite 0.8 crashes)
            qp.settings.initial_guess = proxsuite.proxqp.InitialGuess.WARM_START_WITH_PREVIOUS_RESULT
            self._qp = qp
        else:
            self._qp.update(h, g, a, b, c, l, u)
            self._qp.solve()
            if self._qp.results.info.status != proxsuite.proxqp.QPSolverOutput.PROXQP_SOLVED:
                # a bad warm start (e.g. after a fall): once more from the equality-constrained guess
                self._qp.settings.initial_guess = proxsuite.proxqp.InitialGuess.EQUALITY_CONSTRAINED_INITIAL_GUESS
                self._qp.solve()
                self._qp.settings.initial_guess = proxsuite.proxqp.InitialGuess.WARM_START_WITH_PREVIOUS_RESULT
        res = self._qp.results
        self.iterations = int(res.info.iter)
        if res.info.status != proxsuite.proxqp.QPSolverOutput.PROXQP_SOLVED:
            return None
        return np.array(res.x)

    def _solve_clarabel(self, h, g, a, b, c, l, u) -> NDArray[np.float64] | None:  # noqa: ANN001
        import clarabel
        from scipy import sparse

        finite = np.isfinite(l) & (l > -1e19)
        rows = np.vstack([a, c, -c[finite]])
        rhs = np.concatenate([b, u, -l[finite]])
        cones = [clarabel.ZeroConeT(self.n_eq), clarabel.NonnegativeConeT(rows.shape[0] - self.n_eq)]
        opts = clarabel.DefaultSettings()
        opts.verbose = False
        sol = clarabel.DefaultSolver(sparse.csc_matrix(np.triu(h)), g, sparse.csc_matrix(rows), rhs, cones,
                                     opts).solve()
        self.iterations = int(sol.iterations)
        if str(sol.status) not in ("Solved", "AlmostSolved"):
            return None
        return np.array(sol.x)

"""NLP Problem 2 as the paper solves it: one NLP over all knots (IPOPT through CasADi).

Variables ``{rho_k, Kb_lambda_k}`` for ``k = 0 .. N-1`` (gain rows of stance feet only: 37
per knot with four feet in stance), objective ``max sum_k rho_k``, constraints the block of
:func:`roloma.suf.block.suf_constraints` per knot with the Jacobians evaluated numerically
by Pinocchio (constants). The cones are in the exact squared form ``t^2 - ||u||^2 >= 0``
(``t`` is constant here, so the ``t >= 0`` groups are checked and dropped): per knot 18
equalities and 56 inequalities, the sizes of the paper's Table II.

This is the paper-faithful configuration; the per-knot SOCPs of :mod:`roloma.suf.socp` solve
the same problem exactly and much faster.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import casadi as ca
import numpy as np
from numpy.typing import NDArray

from ..robot import Robot
from ..trajectory import Trajectory
from .analysis import check_trajectory
from .block import NamedConstraint, suf_constraints
from .kinematics import JacobianEvaluator


@dataclass
class SufNlp:
    """The built NLP (inspectable before solving).

    Attributes:
        x: Decision variables (SX column); ``rho_index[k]`` is the index of ``rho_k`` (-1 for
            a knot left out), ``kb_slices[k]`` the slice of its gains (row-major, stance rows).
        groups: Named constraint groups, knot by knot (``(k, NamedConstraint)``).
        dropped: Knot -> reason, for knots whose constant margins are violated.
        stance: (N, n_feet) stance flags used.
    """

    x: ca.SX
    f: ca.SX
    groups: list[tuple[int, NamedConstraint]]
    rho_index: NDArray[np.int_]
    kb_slices: list[slice | None]
    dropped: dict[int, str]
    stance: NDArray[np.bool_]
    build_time_s: float = 0.0

    @property
    def g(self) -> ca.SX:
        return ca.vertcat(*[c.expr for _, c in self.groups])

    def sizes(self) -> dict[str, int]:
        """Variables, equalities and inequalities (rows), as counted in the paper's Table II
        (``rho_k >= 0`` is a variable bound, not a row)."""
        eq = sum(c.size for _, c in self.groups if np.all(c.lb == c.ub))
        total = sum(c.size for _, c in self.groups)
        return {"variables": int(self.x.numel()), "equalities": eq, "inequalities": total - eq}


@dataclass
class SufNlpResult:
    """Solution of the single NLP.

    Attributes:
        rho: (N,) SUF [N] (NaN for dropped knots or if IPOPT failed).
        Kb_lambda: (N, 3 n_feet, 3) scaled gains.
        success: IPOPT converged.
        status: IPOPT's return status.
        iterations: IPOPT iterations.
        solve_time_s: Wall time of ``nlpsol`` (IPOPT and derivative evaluations).
        build_time_s: Time to build the expressions and the solver.
        sizes: Problem sizes (variables, equalities, inequalities, jacobian_nonzeros).
        dropped: Knot -> reason for knots left out (their own limits are violated).
    """

    rho: NDArray[np.float64]
    Kb_lambda: NDArray[np.float64]
    success: bool
    status: str
    iterations: int
    solve_time_s: float
    build_time_s: float
    sizes: dict[str, int] = field(default_factory=dict)
    dropped: dict[int, str] = field(default_factory=dict)


def build_suf_nlp(robot: Robot, traj: Trajectory, frame: str | None = None, margin_tol: float = 1e-6) -> SufNlp:
    """Build NLP Problem 2 for every knot ``k = 0 .. N-1`` of ``traj`` at ``frame`` (default hand)."""
    t0 = time.perf_counter()
    check_trajectory(robot, traj)
    frame = frame or traj.hand_frame
    robot.frame_id(frame)
    feet, nf = traj.foot_frames, len(traj.foot_frames)
    n = traj.n_knots - 1
    evaluator = JacobianEvaluator(robot, feet, [frame])
    xs, groups, dropped = [], [], {}
    rho_index = np.full(n, -1, dtype=int)
    kb_slices: list[slice | None] = [None] * n
    offset = 0
    for k in range(n):
        stance = np.asarray(traj.contact_schedule[k], bool)
        n_s = int(stance.sum())
        rho = ca.SX.sym(f"rho_{k}")
        kb_s = ca.SX.sym(f"Kb_{k}", 3, 3 * n_s).T  # (3 n_s, 3), stored row-major in x
        rows, at = [], 0
        for i in range(nf):
            rows.append(kb_s[3 * at : 3 * at + 3, :] if stance[i] else ca.SX.zeros(3, 3))
            at += int(stance[i])
        js_t, je_t = evaluator(traj.q[k])
        block = suf_constraints(js_t, je_t[frame], traj.tau[k], traj.contact_forces[k].reshape(-1),
                                ca.vertcat(*rows), rho, stance, traj.contact_normals,
                                traj.friction_coefficient, robot.tau_max, feet)
        kept, reason = [], ""
        for con in block:
            if con.name == "suf/rho":  # a bound on the variable rho_k, not a constraint row
                continue
            if con.is_constant():
                value = np.array(ca.DM(con.expr)).ravel()
                if np.any(value < con.lb - margin_tol) or np.any(value > con.ub + margin_tol):
                    reason = f"{con.name} violated by the trajectory by {np.max(con.lb - value):.3g}"
                continue
            kept.append(con)
        if reason:
            dropped[k] = reason
            continue
        xs += [rho, ca.vec(kb_s.T)]
        rho_index[k] = offset
        kb_slices[k] = slice(offset + 1, offset + 1 + 9 * n_s)
        offset += 1 + 9 * n_s
        groups += [(k, con) for con in kept]
    x = ca.vertcat(*xs) if xs else ca.SX(0, 1)
    f = -ca.sum1(ca.vertcat(*[xs[i] for i in range(0, len(xs), 2)])) if xs else ca.SX(0)
    return SufNlp(x, f, groups, rho_index, kb_slices, dropped,
                  np.asarray(traj.contact_schedule[:n], bool), time.perf_counter() - t0)


def solve_suf_nlp(problem: SufNlp, hessian: str = "exact", ipopt_options: dict | None = None) -> SufNlpResult:
    """Solve with IPOPT (``hessian``: ``"exact"`` or ``"limited-memory"``, the paper's L-BFGS)."""
    t0 = time.perf_counter()
    g = problem.g
    lbg = np.concatenate([c.lb for _, c in problem.groups]) if problem.groups else np.zeros(0)
    ubg = np.concatenate([c.ub for _, c in problem.groups]) if problem.groups else np.zeros(0)
    opts = {"ipopt.print_level": 0, "print_time": False, "ipopt.sb": "yes", "ipopt.tol": 1e-9,
            "ipopt.max_iter": 3000, "ipopt.hessian_approximation": hessian}
    opts.update(ipopt_options or {})
    solver = ca.nlpsol("suf_nlp2", "ipopt", {"x": problem.x, "f": problem.f, "g": g}, opts)
    lbx = np.full(int(problem.x.numel()), -np.inf)
    lbx[problem.rho_index[problem.rho_index >= 0]] = 0.0  # rho_k >= 0 (group suf/rho of the block)
    build = problem.build_time_s + time.perf_counter() - t0
    nx = int(problem.x.numel())
    sizes = {**problem.sizes(), "jacobian_nonzeros": int(ca.jacobian_sparsity(g, problem.x).nnz())}
    t1 = time.perf_counter()
    sol = solver(x0=np.zeros(nx), lbx=lbx, lbg=lbg, ubg=ubg)
    solve_time = time.perf_counter() - t1
    stats = solver.stats()
    x = np.array(sol["x"]).ravel()
    n, nf = len(problem.rho_index), problem.stance.shape[1]
    rho = np.full(n, np.nan)
    kb = np.full((n, 3 * nf, 3), np.nan)
    success = bool(stats.get("success", False))
    for k in range(n):
        if problem.rho_index[k] < 0 or not success:
            continue
        rho[k] = x[problem.rho_index[k]]
        gains = x[problem.kb_slices[k]].reshape(-1, 3)
        kb[k] = 0.0
        kb[k][np.repeat(problem.stance[k], 3)] = gains
    return SufNlpResult(rho, kb, success, str(stats.get("return_status", "")), int(stats.get("iter_count", 0)),
                        solve_time, build, sizes, dict(problem.dropped))


def suf_single_nlp(robot: Robot, traj: Trajectory, frame: str | None = None, hessian: str = "exact",
                   ipopt_options: dict | None = None) -> SufNlpResult:
    """Build and solve NLP Problem 2 as one NLP (the paper's configuration; see module doc)."""
    return solve_suf_nlp(build_suf_nlp(robot, traj, frame), hessian, ipopt_options)

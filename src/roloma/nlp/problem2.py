"""NLP Problem 2 as the paper solves it: one NLP over all knots (IPOPT through CasADi).

Variables ``{rho_k, Kb_lambda_k}`` for ``k = 0 .. N-1`` (gain rows of stance feet only: 37
per knot with four feet in stance), objective ``max sum_k rho_k``, constraints the block of
:func:`roloma.suf.block.suf_constraints` per knot with the Jacobians evaluated numerically
by Pinocchio. The cones are in the exact squared form ``t^2 - ||u||^2 >= 0``; ``t`` is
constant here, so the ``t >= 0`` groups are checked numerically and left out, and
``rho_k >= 0`` is a variable bound: per knot 18 equalities and 56 inequalities, the sizes
of the paper's Table II (14,800 / 7,200 / 22,400 for 400 knots).

Transcription: one SX function per stance pattern, ``g_k = F(x_k, p_k)`` with the knot's
numbers (structural nonzeros of the Jacobians, torques, forces) as parameters, mapped over
the knots of that pattern; derivatives are generated for ``F`` once, not for a graph of
all knots. This is the paper-faithful configuration; the per-knot SOCPs of
:mod:`roloma.suf.socp` solve the same problem exactly and much faster.

IPOPT's options are a :class:`roloma.solve.SolverOptions` (the names of Problems 1 and 3);
:func:`problem2_solver` gives this problem's defaults. (The module is part of the transcription
layer, not of :mod:`roloma.suf`, because it builds an NLP and takes the solver's options.)
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field, replace

import casadi as ca
import numpy as np
from numpy.typing import NDArray

from ..robot import Robot
from ..solve import SolverOptions
from ..suf.analysis import check_trajectory
from ..suf.block import suf_constraints
from ..suf.kinematics import JacobianPattern, KnotData, TrajectoryKnots
from ..suf.socp import SocpSettings, SufSocp
from ..trajectory import Trajectory

#: IPOPT's tolerance for NLP Problem 2: rho to ~1e-9 (the SOCPs reach 1e-8).
PROBLEM2_TOL = 1e-9
#: Iteration limit: room for the 400-knot problem of the paper.
PROBLEM2_MAX_ITER = 3000


def problem2_solver(hessian: str = "exact") -> SolverOptions:
    """IPOPT's settings for NLP Problem 2: :data:`PROBLEM2_TOL`, :data:`PROBLEM2_MAX_ITER`, and
    otherwise IPOPT's own defaults, which this problem was measured with (not the settings tuned
    for Problems 1 and 3): MUMPS's automatic ordering (7), no time limit,
    ``constr_viol_tol`` 1e-4 and ``acceptable_constr_viol_tol`` 1e-2, and the barrier update
    IPOPT picks for the Hessian (``monotone`` with the exact one, ``adaptive`` with L-BFGS).
    Not compiled: the functions are built from the numbers of one trajectory."""
    return SolverOptions(
        tol=PROBLEM2_TOL, constr_viol_tol=1e-4, max_iter=PROBLEM2_MAX_ITER, hessian=hessian,
        mumps_pivot_order=7, mu_strategy="monotone" if hessian == "exact" else "adaptive",
        max_wall_time_s=1e20, compiled=False, extra={"acceptable_constr_viol_tol": 1e-2},
    )


@dataclass
class KnotTemplate:
    """The per-knot function of one stance pattern.

    Attributes:
        stance: Stance flags of the pattern.
        function: ``(x_k, p_k) -> g_k`` (SX); ``x_k = [rho, vec(Kb^T)]`` (gains row-major).
        js_rows, js_cols: Structural nonzeros of ``Js_T`` packed first in ``p_k``.
        je_rows, je_cols: Those of ``Je_T``, packed next (then ``tau``, then ``lambda``).
        groups: ``(name, rows of g_k)`` of the constraint groups kept.
        lbg, ubg: Bounds of ``g_k``.
    """

    stance: tuple[bool, ...]
    function: ca.Function
    js_rows: NDArray[np.int_]
    js_cols: NDArray[np.int_]
    je_rows: NDArray[np.int_]
    je_cols: NDArray[np.int_]
    groups: list[tuple[str, slice]]
    lbg: NDArray[np.float64]
    ubg: NDArray[np.float64]

    def pack(self, js_t: NDArray, je_t: NDArray, tau: NDArray, lam: NDArray) -> NDArray[np.float64]:
        return np.concatenate([js_t[self.js_rows, self.js_cols], je_t[self.je_rows, self.je_cols],
                               tau, np.asarray(lam).reshape(-1)])


def knot_template(pattern: JacobianPattern, frame: str, stance: tuple[bool, ...], normals: NDArray,
                  mu: float, tau_max: NDArray) -> KnotTemplate:
    """Build the per-knot SX function of a stance pattern from :func:`suf_constraints`."""
    nf, nj = len(pattern.feet), len(pattern.joint_names)
    nv = 6 + nj
    js_mask = np.repeat(pattern.foot_support.T, 3, axis=1)  # (nv, 3 nf)
    je_mask = np.repeat(pattern.frame_support[frame][:, None], 3, axis=1)
    js_sp = ca.Sparsity.triplet(nv, 3 * nf, *[list(map(int, a)) for a in np.nonzero(js_mask)])
    je_sp = ca.Sparsity.triplet(nv, 3, *[list(map(int, a)) for a in np.nonzero(je_mask)])
    js_t, je_t = ca.SX.sym("Js_T", js_sp), ca.SX.sym("Je_T", je_sp)
    tau, lam = ca.SX.sym("tau", nj), ca.SX.sym("lam", 3 * nf)
    n_s = int(sum(stance))
    rho = ca.SX.sym("rho")
    kb_s = ca.SX.sym("Kb", 3, 3 * n_s).T  # (3 n_s, 3); vec(kb_s.T) is row-major
    rows, at = [], 0
    for i in range(nf):
        rows.append(kb_s[3 * at : 3 * at + 3, :] if stance[i] else ca.SX.zeros(3, 3))
        at += int(stance[i])
    x = ca.vertcat(rho, ca.vec(kb_s.T))
    block = suf_constraints(js_t, je_t, tau, lam, ca.vertcat(*rows), rho, stance, normals, mu, tau_max,
                            pattern.feet, pattern.joint_names)
    kept = [c for c in block if c.name != "suf/rho" and ca.depends_on(c.expr, x)]
    groups, at = [], 0
    for c in kept:
        groups.append((c.name, slice(at, at + c.size)))
        at += c.size
    p = ca.vertcat(*js_t.nonzeros(), *je_t.nonzeros(), tau, lam)
    fun = ca.Function("suf_knot", [x, p], [ca.vertcat(*[c.expr for c in kept])], ["x", "p"], ["g"])
    js_r, js_c = js_sp.get_triplet()
    je_r, je_c = je_sp.get_triplet()
    return KnotTemplate(tuple(stance), fun, np.array(js_r), np.array(js_c), np.array(je_r), np.array(je_c),
                        groups, np.concatenate([c.lb for c in kept]), np.concatenate([c.ub for c in kept]))


@dataclass
class SufNlp:
    """The built NLP (inspectable before solving).

    Attributes:
        x, f, g: CasADi MX decision variables (grouped by stance pattern), objective
            ``-sum rho_k`` and constraints.
        lbx, lbg, ubg: Bounds.
        rho_index: Index of ``rho_k`` in ``x`` (-1 for a knot left out); ``kb_slices[k]`` the
            slice of its gains (row-major, stance rows).
        rows: ``(k, group name, rows of g)`` for every constraint group.
        dropped: Knot -> reason, for knots that violate their own limits.
        stance: (N, n_feet) stance flags used.
    """

    x: ca.MX
    f: ca.MX
    g: ca.MX
    lbx: NDArray[np.float64]
    lbg: NDArray[np.float64]
    ubg: NDArray[np.float64]
    rho_index: NDArray[np.int_]
    kb_slices: list[slice | None]
    rows: list[tuple[int, str, slice]]
    dropped: dict[int, str]
    stance: NDArray[np.bool_]
    templates: dict[tuple[bool, ...], KnotTemplate] = field(default_factory=dict)
    counts: dict[tuple[bool, ...], int] = field(default_factory=dict)
    build_time_s: float = 0.0

    def sizes(self) -> dict[str, int]:
        """Variables, equalities and inequalities (rows), as counted in the paper's Table II
        (``rho_k >= 0`` is a variable bound, not a row)."""
        eq = int(np.sum(self.lbg == self.ubg))
        return {"variables": int(self.x.numel()), "equalities": eq, "inequalities": int(self.lbg.size) - eq}


@dataclass
class SufNlpResult:
    """Solution of the single NLP.

    Attributes:
        rho: (N,) SUF [N] (NaN for dropped knots or if IPOPT failed).
        Kb_lambda: (N, 3 n_feet, 3) scaled gains.
        success: IPOPT converged.
        status: IPOPT's return status.
        iterations: IPOPT iterations.
        solve_time_s: Wall time of the IPOPT call (iterations and derivative evaluations).
        build_time_s: Time to build the functions and the solver.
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
    feet = traj.foot_frames
    n = traj.n_knots - 1
    pattern = JacobianPattern.of(robot, feet, [frame])
    knots = TrajectoryKnots(robot, traj, (frame,))
    checker = SocpSettings(margin_tol=margin_tol)
    templates: dict[tuple[bool, ...], KnotTemplate] = {}
    knots_of: dict[tuple[bool, ...], list[int]] = {}
    params: dict[int, NDArray] = {}
    dropped: dict[int, str] = {}
    for k in range(n):
        stance = tuple(bool(s) for s in traj.contact_schedule[k])
        knot = knots(k)[frame]
        reason = ""
        if _violates(knot, margin_tol):  # the SOCP's check names the violated limits
            reason = SufSocp(pattern, frame, stance, stance, checker).fill(knot)[2]
        if reason:
            dropped[k] = reason
            continue
        if stance not in templates:
            templates[stance] = knot_template(pattern, frame, stance, traj.contact_normals,
                                              traj.friction_coefficient, robot.tau_max)
        knots_of.setdefault(stance, []).append(k)
        params[k] = templates[stance].pack(knot.Js_T, knot.Je_T, knot.tau, knot.lam)
    # Variables grouped by pattern (contiguous per group, knot after knot) so that each group
    # is one reshape of x and one mapped call.
    rho_index = np.full(n, -1, dtype=int)
    kb_slices: list[slice | None] = [None] * n
    offset = 0
    for stance, ks in knots_of.items():
        size = 1 + 9 * int(sum(stance))
        for k in ks:
            rho_index[k], kb_slices[k] = offset, slice(offset + 1, offset + size)
            offset += size
    x = ca.MX.sym("x", offset)
    gs, lbg, ubg, rows = [], [], [], []
    at = 0
    for stance, ks in knots_of.items():
        tpl = templates[stance]
        size = 1 + 9 * int(sum(stance))
        start = rho_index[ks[0]]
        xs = ca.reshape(x[start : start + size * len(ks)], size, len(ks))
        ps = ca.DM(np.array([params[k] for k in ks]).T)
        gs.append(ca.vec(tpl.function.map(len(ks), "serial")(xs, ps)))
        for k in ks:
            rows += [(k, name, slice(at + sl.start, at + sl.stop)) for name, sl in tpl.groups]
            at += tpl.lbg.size
        lbg.append(np.tile(tpl.lbg, len(ks)))
        ubg.append(np.tile(tpl.ubg, len(ks)))
    lbx = np.full(offset, -np.inf)
    lbx[rho_index[rho_index >= 0]] = 0.0  # rho_k >= 0 (group suf/rho of the block)
    f = -ca.sum1(x[rho_index[rho_index >= 0].tolist()]) if offset else ca.MX(0)
    return SufNlp(x, f, ca.vertcat(*gs) if gs else ca.MX(0, 1), lbx,
                  np.concatenate(lbg) if lbg else np.zeros(0), np.concatenate(ubg) if ubg else np.zeros(0),
                  rho_index, kb_slices, rows, dropped, np.asarray(traj.contact_schedule[:n], bool), templates,
                  {s: len(ks) for s, ks in knots_of.items()}, time.perf_counter() - t0)


def _violates(knot: KnotData, tol: float) -> bool:
    fr = knot.friction_margin()[knot.stance]
    return bool(knot.torque_margin().min() < -tol or (fr.size and fr.min() < -tol))


def solve_suf_nlp(problem: SufNlp, hessian: str | None = None, ipopt_options: dict | None = None,
                  expand: bool = False, options: SolverOptions | None = None) -> SufNlpResult:
    """Solve with IPOPT.

    Args:
        hessian: ``"exact"`` or ``"limited-memory"`` (the paper's L-BFGS); None: that of
            ``options`` (``"exact"`` without them).
        ipopt_options: Extra ``nlpsol`` options, applied last (``{"ipopt.tol": 1e-6}``).
        expand: Expand the mapped MX graph to one SX graph: slower to build (~4 s for 400
            knots vs ~1 s), faster derivatives (solve ~4 s vs ~7 s, measured).
        options: IPOPT's settings (default :func:`problem2_solver` of ``hessian``).
    """
    t0 = time.perf_counter()
    options = options or problem2_solver(hessian or "exact")
    if hessian is not None and hessian != options.hessian:
        options = replace(options, hessian=hessian)
    opts = {f"ipopt.{key}": value for key, value in options.ipopt().items()}
    opts.update({"print_time": False, "expand": expand})
    opts.update(ipopt_options or {})
    solver = ca.nlpsol("suf_nlp2", "ipopt", {"x": problem.x, "f": problem.f, "g": problem.g}, opts)
    build = problem.build_time_s + time.perf_counter() - t0
    nnz = sum(int(tpl.function.sparsity_jac(0, 0).nnz()) * problem.counts[s] for s, tpl in problem.templates.items())
    sizes = {**problem.sizes(), "jacobian_nonzeros": nnz}
    t1 = time.perf_counter()
    sol = solver(x0=np.zeros(int(problem.x.numel())), lbx=problem.lbx, lbg=problem.lbg, ubg=problem.ubg)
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
        kb[k] = 0.0
        kb[k][np.repeat(problem.stance[k], 3)] = x[problem.kb_slices[k]].reshape(-1, 3)
    return SufNlpResult(rho, kb, success, str(stats.get("return_status", "")), int(stats.get("iter_count", 0)),
                        solve_time, build, sizes, dict(problem.dropped))


def suf_single_nlp(robot: Robot, traj: Trajectory, frame: str | None = None, hessian: str | None = None,
                   ipopt_options: dict | None = None, expand: bool = False,
                   options: SolverOptions | None = None) -> SufNlpResult:
    """Build and solve NLP Problem 2 as one NLP (the paper's configuration; see module doc).

    The result's ``solve_time_s`` is the IPOPT call, ``build_time_s`` the rest (Jacobians,
    functions, ``nlpsol``)."""
    return solve_suf_nlp(build_suf_nlp(robot, traj, frame), hessian, ipopt_options, expand, options)

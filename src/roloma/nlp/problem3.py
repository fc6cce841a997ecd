"""NLP Problem 3: plan the trajectory that maximizes the SUF (``docs/method.md`` §4).

A composition: the system constraints of Problem 1 (:func:`~roloma.nlp.problem1.transcription`)
plus, at every interval, the SUF block of Problem 2 (:func:`roloma.suf.suf_constraints`)
written with the symbolic Jacobians ``J_s(q_k)``, ``J_e(q_k)`` and the decision variables
``tau_k``, ``lambda_k``, ``rho_k`` and ``Kb_k``. Objective: ``max sum_k rho_k`` plus small
multiples of Problem 1's baseline cost (:data:`REGULARIZATION`), of the gains' squares
(:data:`GAIN_REGULARIZATION`) and of the accelerations' squares (:data:`SMOOTHNESS`), which keep
the directions that do not change the SUF (free wrist roll, joint speeds, gains of inactive
cones, the floating base's motion) well posed.

The norms are, by default, in the smooth conservative form ``t - sqrt(|u|^2 + eps^2) >= 0``
(:data:`CONE_EPS`); ``cone_form="squared"`` gives the exact ``t^2 >= |u|^2`` with ``t >= 0``
(see :mod:`roloma.suf.block`). The ``t >= 0`` parts are already constraints of Problem 1
(friction pyramid, torque bounds), so only the cone parts are added: per interval with four
feet in stance, 18 equalities and 56 inequalities, as in the paper's Table II.

Contact switching: the gain rows of a foot in swing are fixed to zero by their bounds.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import casadi as ca
import numpy as np
from numpy.typing import NDArray

from ..robot import Robot
from ..suf import suf_constraints
from ..symbolic import SymbolicDynamics
from ..task import Task
from . import blocks
from .assembly import CostBlock, make_block
from .guess import Guess
from .problem import Problem
from .problem1 import transcription

SX = ca.SX

#: Smoothing of the cones in the default ``"smooth"`` form ``sqrt(|u|^2 + eps^2) <= t``, as a
#: fraction of the row's scale (robot weight or torque limit): eps = 1e-4 m g (0.035 N for the
#: default robot). It only shrinks the cones (conservative), so the optimizer's rho stays
#: certified by the exact SOCP, which is at most ~eps larger.
CONE_EPS = 1e-4

#: Weight of Problem 1's baseline cost (~0.3 per interval) in Problem 3's objective, whose
#: SUF term is ~1.2 per interval: the SUF dominates 80 to 1.
REGULARIZATION = 5e-2

#: Default weight of the acceleration cost (:func:`~roloma.nlp.blocks.add_smoothness_cost`):
#: off, the paper's objective. See :data:`TRACKING_SMOOTHNESS`.
SMOOTHNESS = 0.0

#: The weight for plans to be executed by a joint-PD tracker. Measured on the 25 Hz wheel
#: (joints scaled by 1 rad/s^2): 0 -> base lurch of 0.52 m/s, playback lifts a hind foot
#: 27 mm, rho 58.7 / 64.1 N (min / mean); 1e-3 -> 0.07 m/s, lift 12 mm; 1e-2 -> 0.08 m/s,
#: slip 4.7 / lift 5.6 mm, rho 60.9 / 64.2 N; 1e-1 -> IPOPT did not converge; with the
#: default joint scale 5 rad/s^2 and 1e-2: 82 iterations, rho 61.0 / 64.4 N, tracked. Not the
#: default: hind_foot_lift's Problem 3 at 50 Hz does not converge with it (500 iterations),
#: and the 10 Hz floor objective needed 143 iterations.
TRACKING_SMOOTHNESS = 1e-2


@dataclass(frozen=True)
class WarmStart:
    """Problem 3's starting point: a Problem 1 solution and its per-interval SUF (Problem 2).

    ``rho`` (N,) [N] and ``Kb_lambda`` (N, 3 n_feet, 3) [N] come from the exact per-knot SOCPs.
    """

    guess: Guess
    rho: NDArray[np.float64]
    Kb_lambda: NDArray[np.float64]


def _suf_block_function(robot: Robot, sym: SymbolicDynamics, frame: str, stance: tuple[bool, ...],
                        normals: NDArray[np.float64], mu: float, cone_form: str) -> tuple[ca.Function, tuple]:
    """One interval's SUF rows as an SX function of ``z = [q, tau, lam, rho, Kb]``."""
    nf = len(robot.feet)
    q, tau, lam = SX.sym("q", robot.nq), SX.sym("tau", robot.n_joints), SX.sym("lam", 3 * nf)
    rho, kb = SX.sym("rho"), SX.sym("Kb", 3 * nf * 3)
    Js_T = sym.stacked_jacobians(robot.feet)(q).T
    Je_T = sym.point_jacobian(frame)(q).T
    groups = suf_constraints(Js_T, Je_T, tau, lam, ca.reshape(kb, 3 * nf, 3), rho, stance, normals, mu,
                             robot.tau_max, robot.feet)
    by_name = {g.name: g for g in groups}
    keep = [g for g in groups if g.name != "suf/rho" and not g.name.endswith("/margin")]
    mg = robot.mass_kg * float(np.linalg.norm(robot.model.gravity.linear))
    rows, names, off = [], [], 0
    for g in keep:
        scale = _row_scale(g.name, mg, robot.tau_max)
        if g.name == "suf/base" or cone_form == "squared":
            expr = g.expr / (scale**2 if g.name != "suf/base" else scale)
        else:  # t - sqrt(|u|^2 + eps^2) >= 0, with |u|^2 = t^2 - (t^2 - |u|^2)
            t = by_name[g.name + "/margin"].expr
            eps = CONE_EPS * scale
            expr = (t - ca.sqrt(t * t - g.expr + eps * eps)) / scale
        rows.append(expr)
        names.append((g.name, slice(off, off + g.size)))
        off += g.size
    lb = np.concatenate([g.lb for g in keep])
    ub = np.concatenate([g.ub for g in keep])
    z = ca.vertcat(q, tau, lam, rho, kb)
    return ca.Function("suf_" + "".join("1" if s else "0" for s in stance), [z, SX.sym("p", 0)], [ca.vertcat(*rows)]), (tuple(names), lb, ub)


def _row_scale(name: str, mg: float, tau_max: NDArray[np.float64]) -> float | ca.DM:
    """Scale of a SUF group's rows [N or N m], so that rows are O(1): the robot's weight for
    the base rows and the friction cones, ``tau_max_j`` for the torque cones. Positive scales
    leave the feasible set unchanged."""
    if name in ("suf/base",) or name.startswith("suf/friction/"):
        return mg
    if name == "suf/torque":
        return ca.DM(np.repeat(tau_max, 2))
    raise ValueError(f"no scale for SUF group {name!r}")


def add_suf(p: Problem, sym: SymbolicDynamics, frame: str, cone_form: str = "smooth") -> None:
    """SUF blocks at every interval, one block per distinct stance pattern; ``rho >= 0`` and
    the swing feet's gain rows fixed to zero by bounds."""
    sc = p.meta["scenario"]
    robot, L = sc.robot, p.layout
    nf = len(robot.feet)
    patterns: dict[tuple[bool, ...], list[int]] = {}
    for k in range(L.n_stages):
        patterns.setdefault(tuple(bool(s) for s in sc.interval_stance[k]), []).append(k)
    for stance, knots in patterns.items():
        fun, (names, lb, ub) = _suf_block_function(robot, sym, frame, stance, sc.normals, sc.task.friction_coefficient, cone_form)
        index = np.vstack([np.array([L.indices(n, k) for k in knots]).T for n in ("q", "tau", "lam", "rho", "Kb")])
        label = "suf" if len(patterns) == 1 else "suf/" + "".join("1" if s else "0" for s in stance)
        p.add(make_block(label, fun, index, lb=lb, ub=ub, row_names=names, knots=knots))
        for k in knots:
            kb = L.indices("Kb", k).reshape(3, 3 * nf).T  # (3 nf, 3), column-major like ca.reshape
            for i in range(nf):
                if not stance[i]:
                    p.fix(kb[3 * i : 3 * i + 3, :].ravel(), 0.0)
    for k in range(L.n_stages):
        p.bound(L.indices("rho", k), 0.0, np.inf)


#: Weight of the gains' regularization ``|Kb / (m g)|^2``: the gains of cones that are not
#: active do not change the SUF, and without a little curvature their directions are flat.
GAIN_REGULARIZATION = 1e-4


#: Scale of the SUF in the objective [N]. IPOPT's tolerances are absolute: with the mean SUF
#: over the robot's weight (gradients ~1e-4 per knot) it crept for hundreds of iterations;
#: one term ``-rho_k / RHO_SCALE`` per knot (gradient 0.02) converges in ~100 (wheel, 5 Hz).
RHO_SCALE = 50.0


def add_suf_objective(p: Problem) -> None:
    """``sum_k (-rho_k / RHO_SCALE + GAIN_REGULARIZATION |Kb_k / (m g)|^2)`` (dimensionless)."""
    sc = p.meta["scenario"]
    robot, L = sc.robot, p.layout
    weight = robot.mass_kg * float(np.linalg.norm(robot.model.gravity.linear))
    rho, kb = SX.sym("rho"), SX.sym("Kb", L.component_size("Kb"))
    val = -rho / RHO_SCALE + GAIN_REGULARIZATION * ca.sumsqr(kb) / weight**2
    fun = ca.Function("suf_cost", [ca.vertcat(rho, kb), SX.sym("p", 0)], [val])
    index = np.vstack([np.array([L.indices(n, k) for k in range(L.n_stages)]).T for n in ("rho", "Kb")])
    p.add_cost(CostBlock("suf", fun, index, np.zeros((0, L.n_stages))))


OBJECTIVES = ("sum", "min")

#: Share of the sum of rho in the ``"min"`` objective (the floor carries the rest).
FLOOR_SUM_SHARE = 0.1


def add_floor_objective(p: Problem, floor0: float) -> None:
    """``max N floor + FLOOR_SUM_SHARE sum_k rho_k`` with ``rho_k >= floor`` (``suf/floor``):
    the floor is a per-interval copy ``rho_floor_k``, equal along the trajectory
    (``suf/floor/equal``), so every block stays a function of neighbouring knots."""
    sc = p.meta["scenario"]
    L = p.layout
    N = L.n_stages
    rho, f, f1 = SX.sym("rho"), SX.sym("floor"), SX.sym("floor_next")
    ge = ca.Function("suf_floor", [ca.vertcat(rho, f), SX.sym("p", 0)], [rho - f])
    idx = np.array([[L.indices("rho", k)[0], L.indices("rho_floor", k)[0]] for k in range(N)]).T
    p.add(make_block("suf/floor", ge, idx, lb=0.0, ub=np.inf, linear=True, knots=range(N)))
    if N > 1:
        eq = ca.Function("suf_floor_equal", [ca.vertcat(f, f1), SX.sym("p", 0)], [f1 - f])
        idx = np.array([[L.indices("rho_floor", k)[0], L.indices("rho_floor", k + 1)[0]] for k in range(N - 1)]).T
        p.add(make_block("suf/floor/equal", eq, idx, linear=True, knots=range(N - 1)))
    weight = sc.robot.mass_kg * float(np.linalg.norm(sc.robot.model.gravity.linear))
    kb = SX.sym("Kb", L.component_size("Kb"))
    val = -(FLOOR_SUM_SHARE * rho + f) / RHO_SCALE + GAIN_REGULARIZATION * ca.sumsqr(kb) / weight**2
    fun = ca.Function("suf_floor_cost", [ca.vertcat(rho, kb, f), SX.sym("p", 0)], [val])
    index = np.vstack([np.array([L.indices(n, k) for k in range(N)]).T for n in ("rho", "Kb", "rho_floor")])
    p.add_cost(CostBlock("suf_floor", fun, index, np.zeros((0, N))))
    for k in range(N):
        p.x0[L.indices("rho_floor", k)] = max(float(floor0), 0.0)
        p.bound(L.indices("rho_floor", k), 0.0, np.inf)


def build_problem3(
    task: Task,
    robot: Robot,
    warm: WarmStart,
    sym: SymbolicDynamics | None = None,
    frame: str | None = None,
    regularization: float = REGULARIZATION,
    cone_form: str = "smooth",
    objective: str = "sum",
    smoothness: float | None = None,
) -> Problem:
    """Problem 3 for ``task``, started at ``warm`` (a certified Problem 1 solution and its SUF).

    Args:
        frame: Where the SUF is maximized (default: the hand).
        regularization: Weight of the baseline cost (0 for the paper's pure ``max sum rho``).
        objective: ``"sum"`` (the paper's ``max sum_k rho_k``) or ``"min"``: maximize the
            smallest rho over the trajectory (an epigraph floor), plus a small share of the sum,
            so no knot is traded for the others.
        smoothness: Weight of the acceleration cost (None: :data:`SMOOTHNESS`, off;
            :data:`TRACKING_SMOOTHNESS` for plans a joint-PD tracker must follow).
        cone_form: ``"smooth"`` (default): ``t - sqrt(|u|^2 + eps^2) >= 0``, gradients of unit
            size at every point, slightly conservative; ``"squared"``: the exact
            ``t^2 - |u|^2 >= 0`` (with ``t >= 0`` from Problem 1), whose gradients vanish where
            a cone is tight at zero margin.
    """
    t0 = time.perf_counter()
    sym = sym or SymbolicDynamics(robot)
    frame = frame or robot.hand
    robot.frame_id(frame)
    nf = len(robot.feet)
    if objective not in OBJECTIVES:
        raise ValueError(f"objective must be one of {OBJECTIVES}, got {objective!r}")
    extra = (("rho", 1), ("Kb", 9 * nf)) + ((("rho_floor", 1),) if objective == "min" else ())
    p = transcription("problem3", task, robot, sym, warm.guess, extra=extra)
    sc = p.meta["scenario"]
    p.meta["suf_frame"] = frame
    add_suf(p, sym, frame, cone_form)
    if objective == "min":
        add_floor_objective(p, np.nanmin(warm.rho))
    else:
        add_suf_objective(p)
    if regularization > 0:
        blocks.add_baseline_cost(p, sc, weight=regularization)
    smoothness = SMOOTHNESS if smoothness is None else float(smoothness)
    if smoothness > 0:
        blocks.add_smoothness_cost(p, sc, weight=smoothness)
    rho = np.nan_to_num(np.asarray(warm.rho, dtype=float), nan=0.0)
    kb = np.nan_to_num(np.asarray(warm.Kb_lambda, dtype=float), nan=0.0)
    for k in range(sc.n_intervals):
        p.x0[p.layout.indices("rho", k)] = rho[k]
        p.x0[p.layout.indices("Kb", k)] = kb[k].flatten(order="F")
    p.x0 = np.clip(p.x0, p.lbx, p.ubx)
    p.build_time_s = time.perf_counter() - t0
    return p

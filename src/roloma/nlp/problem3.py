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

from ..errors import ProblemError

from ..robot import Robot
from ..suf import NamedConstraint, suf_constraints
from ..suf.block import pyramid_parameter
from ..symbolic import SymbolicDynamics
from ..task import Task
from . import blocks
from .assembly import CostBlock, make_block
from .guess import Guess
from .problem import Problem
from .problem1 import transcription
from .scaling import (  # noqa: F401 - the defaults are read from here too
    CONE_EPS, FLOOR_SUM_SHARE, GAIN_REGULARIZATION, REGULARIZATION, SMOOTHNESS, TRACKING_SMOOTHNESS, Scaling,
)

SX = ca.SX

@dataclass(frozen=True)
class WarmStart:
    """Problem 3's starting point: a Problem 1 solution and its per-interval SUF (Problem 2).

    ``rho`` (N,) [N] and ``Kb_lambda`` (N, 3 n_feet, 3) [N] come from the exact per-knot SOCPs;
    ``others`` holds ``(rho, Kb_lambda)`` of the further SUF frames (:func:`build_problem3`'s
    ``frames`` after the first), in order.
    """

    guess: Guess
    rho: NDArray[np.float64]
    Kb_lambda: NDArray[np.float64]
    others: tuple[tuple[NDArray[np.float64], NDArray[np.float64]], ...] = ()


def suf_components(i: int) -> tuple[str, str]:
    """Names of the stage components ``(rho, Kb)`` of the ``i``-th SUF frame of Problem 3
    (``rho`` and ``Kb`` for the first, as with one frame)."""
    return ("rho", "Kb") if i == 0 else (f"rho_{i}", f"Kb_{i}")


def _suf_block_function(robot: Robot, sym: SymbolicDynamics, frame: str, stance: tuple[bool, ...],
                        normals: NDArray[np.float64], mu: float, cone_form: str, tag: str = ""
                        ) -> tuple[ca.Function, tuple, NDArray[np.float64]]:
    """One interval's SUF rows as an SX function of ``z = [q, tau, lam, rho, Kb]`` and of the
    parameter ``p``, the stance feet's friction pyramids (ground normals and ``mu``,
    :func:`~roloma.suf.block.pyramid_parameter`); returns the function, ``(row names, lb, ub)``
    and the value of ``p``."""
    nf = len(robot.feet)
    scaling = Scaling.of(robot)
    q, tau, lam = SX.sym("q", robot.nq), SX.sym("tau", robot.n_joints), SX.sym("lam", 3 * nf)
    rho, kb = SX.sym("rho"), SX.sym("Kb", 3 * nf * 3)
    Js_T = sym.stacked_jacobians(robot.feet)(q).T
    Je_T = sym.point_jacobian(frame)(q).T
    pyramids, pars, values = [], [], []
    for i in range(nf):
        rows_i, par_i, val_i = pyramid_parameter(normals[i], mu) if stance[i] else (None, SX(0, 1), np.zeros(0))
        pyramids.append(rows_i), pars.append(par_i), values.append(val_i)
    groups = suf_constraints(Js_T, Je_T, tau, lam, ca.reshape(kb, 3 * nf, 3), rho, stance, normals, mu,
                             robot.tau_max, robot.feet, robot.joint_names, pyramids)
    by_name = {g.name: g for g in groups}
    keep = [g for g in groups if g.name != "suf/rho" and not g.name.endswith("/margin")]
    rows, names, off = [], [], 0
    for g in keep:
        scale = _row_scale(g, scaling)
        if g.name == "suf/base" or cone_form == "squared":
            expr = g.expr / (scale**2 if g.name != "suf/base" else scale)
        else:  # t - sqrt(|u|^2 + eps^2) >= 0, with |u|^2 = t^2 - (t^2 - |u|^2)
            t = by_name[g.name + "/margin"].expr
            eps = scaling.cone_eps * scale
            expr = (t - ca.sqrt(t * t - g.expr + eps * eps)) / scale
        rows.append(expr)
        names.append((g.name, slice(off, off + g.size)))
        off += g.size
    lb = np.concatenate([g.lb for g in keep])
    ub = np.concatenate([g.ub for g in keep])
    z = ca.vertcat(q, tau, lam, rho, kb)
    fun = ca.Function(f"suf{tag}_" + "".join("1" if s else "0" for s in stance), [z, ca.vertcat(*pars)], [ca.vertcat(*rows)])
    return fun, (tuple(names), lb, ub), np.concatenate(values)


def _row_scale(group: NamedConstraint, scaling: Scaling) -> float | ca.DM:
    """Scale of a SUF group's rows [N or N m], so that rows are O(1): the robot's weight for
    the base rows, each cone's scale (:meth:`~roloma.suf.cones.SufCone.scale`: the weight for
    friction, ``tau_max_j`` for torque) for the cone groups. Positive scales leave the feasible
    set unchanged."""
    if group.name == "suf/base":
        return scaling.weight_N
    if not group.cones:
        raise ProblemError(f"no scale for SUF group {group.name!r}")
    scales = [c.scale(scaling.weight_N, scaling.tau_max) for c in group.cones]
    return scales[0] if len(set(scales)) == 1 else ca.DM(scales)


def add_suf(p: Problem, sym: SymbolicDynamics, frame: str, cone_form: str = "smooth", place: int = 0) -> None:
    """SUF blocks at every interval, one block per distinct stance pattern; ``rho >= 0`` and
    the swing feet's gain rows fixed to zero by bounds. ``place``: the frame's place among the SUF
    frames (its components :func:`suf_components`, groups ``suf/<frame>...`` after the first)."""
    rho_c, kb_c = suf_components(place)
    tag = "" if place == 0 else str(place)
    sc = p.scenario
    robot, L = sc.robot, p.layout
    nf = len(robot.feet)
    patterns: dict[tuple[bool, ...], list[int]] = {}
    for k in range(L.n_stages):
        patterns.setdefault(tuple(bool(s) for s in sc.interval_stance[k]), []).append(k)
    for stance, knots in patterns.items():
        fun, (names, lb, ub), par = _suf_block_function(robot, sym, frame, stance, sc.normals,
                                                        sc.task.friction_coefficient, cone_form, tag)
        index = np.vstack([np.array([L.indices(n, k) for k in knots]).T for n in ("q", "tau", "lam", rho_c, kb_c)])
        label = "suf" if len(patterns) == 1 else "suf/" + "".join("1" if s else "0" for s in stance)
        if place > 0:
            label, names = label.replace("suf", f"suf/{frame}", 1), tuple((f"suf/{frame}" + n[3:], r) for n, r in names)
        params = np.tile(par[:, None], (1, len(knots)))
        p.add(make_block(label, fun, index, params, lb=lb, ub=ub, row_names=names, knots=knots))
        for k in knots:
            kb = L.indices(kb_c, k).reshape(3, 3 * nf).T  # (3 nf, 3), column-major like ca.reshape
            for i in range(nf):
                if not stance[i]:
                    p.fix(kb[3 * i : 3 * i + 3, :].ravel(), 0.0)
    for k in range(L.n_stages):
        p.bound(L.indices(rho_c, k), 0.0, np.inf)


def add_suf_objective(p: Problem, place: int = 0, weight: float = 1.0) -> None:
    """``sum_k (-w rho_k / rho_scale + w_K |Kb_k / (m g)|^2)`` (dimensionless) with the scale and
    the gain weight of :class:`~roloma.nlp.scaling.Scaling` (``rho_scale_N``,
    ``gain_regularization``), for the ``place``-th SUF frame (cost ``suf``, then ``suf_<place>``)
    with its weight ``w`` (the weighted sum over frames is the sum of these costs)."""
    sc = p.scenario
    robot, L = sc.robot, p.layout
    scaling = Scaling.of(robot)
    rho_c, kb_c = suf_components(place)
    rho, kb = SX.sym("rho"), SX.sym("Kb", L.component_size(kb_c))
    val = (-rho if weight == 1.0 else -float(weight) * rho) / scaling.rho_scale_N \
        + scaling.gain_regularization * ca.sumsqr(kb) / scaling.weight_N**2
    fun = ca.Function("suf_cost", [ca.vertcat(rho, kb), SX.sym("p", 0)], [val])
    index = np.vstack([np.array([L.indices(n, k) for k in range(L.n_stages)]).T for n in (rho_c, kb_c)])
    p.add_cost(CostBlock("suf" if place == 0 else f"suf_{place}", fun, index, np.zeros((0, L.n_stages))))


OBJECTIVES = ("sum", "min")

#: Forms of the SUF cones (see :func:`build_problem3`).
CONE_FORMS = ("smooth", "squared")

def add_floor_objective(p: Problem, floor0: float, weights: tuple[float, ...] = (1.0,)) -> None:
    """``max N floor + s sum_k rho_k`` (``s``: ``Scaling.floor_sum_share``; scale and gain weight
    as in :func:`add_suf_objective`) with ``rho_k >= floor`` (``suf/floor``):
    the floor is a per-interval copy ``rho_floor_k``, equal along the trajectory
    (``suf/floor/equal``), so every block stays a function of neighbouring knots. With several
    SUF frames (``weights``, one per frame), the floor is under every frame's weighted rho
    (``w_i rho_i,k >= floor``, ``suf/floor/<i>``) and the sum is the weighted sum."""
    sc = p.scenario
    L = p.layout
    N = L.n_stages
    rho, f, f1 = SX.sym("rho"), SX.sym("floor"), SX.sym("floor_next")
    ge = ca.Function("suf_floor", [ca.vertcat(rho, f), SX.sym("p", 0)], [(rho if weights[0] == 1.0 else weights[0] * rho) - f])
    idx = np.array([[L.indices("rho", k)[0], L.indices("rho_floor", k)[0]] for k in range(N)]).T
    p.add(make_block("suf/floor", ge, idx, lb=0.0, ub=np.inf, linear=True, knots=range(N)))
    if N > 1:
        eq = ca.Function("suf_floor_equal", [ca.vertcat(f, f1), SX.sym("p", 0)], [f1 - f])
        idx = np.array([[L.indices("rho_floor", k)[0], L.indices("rho_floor", k + 1)[0]] for k in range(N - 1)]).T
        p.add(make_block("suf/floor/equal", eq, idx, linear=True, knots=range(N - 1)))
    scaling = Scaling.of(sc.robot)
    kb = SX.sym("Kb", L.component_size("Kb"))
    val = (-(scaling.floor_sum_share * (rho if weights[0] == 1.0 else weights[0] * rho) + f) / scaling.rho_scale_N
           + scaling.gain_regularization * ca.sumsqr(kb) / scaling.weight_N**2)
    fun = ca.Function("suf_floor_cost", [ca.vertcat(rho, kb, f), SX.sym("p", 0)], [val])
    index = np.vstack([np.array([L.indices(n, k) for k in range(N)]).T for n in ("rho", "Kb", "rho_floor")])
    p.add_cost(CostBlock("suf_floor", fun, index, np.zeros((0, N))))
    for place, w in enumerate(weights[1:], start=1):
        rho_c, kb_c = suf_components(place)
        ge = ca.Function(f"suf_floor_{place}", [ca.vertcat(rho, f), SX.sym("p", 0)], [float(w) * rho - f])
        idx = np.array([[L.indices(rho_c, k)[0], L.indices("rho_floor", k)[0]] for k in range(N)]).T
        p.add(make_block(f"suf/floor/{place}", ge, idx, lb=0.0, ub=np.inf, linear=True, knots=range(N)))
        val = (-scaling.floor_sum_share * float(w) * rho / scaling.rho_scale_N
               + scaling.gain_regularization * ca.sumsqr(kb) / scaling.weight_N**2)
        fun = ca.Function("suf_floor_cost", [ca.vertcat(rho, kb), SX.sym("p", 0)], [val])
        index = np.vstack([np.array([L.indices(n, k) for k in range(N)]).T for n in (rho_c, kb_c)])
        p.add_cost(CostBlock(f"suf_floor_{place}", fun, index, np.zeros((0, N))))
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
    frames: tuple[tuple[str, float], ...] | None = None,
    reach_margin: float = 0.0,
    foot_tilt_deg: float = 0.0,
) -> Problem:
    """Problem 3 for ``task``, started at ``warm`` (a certified Problem 1 solution and its SUF).

    Args:
        frame: Where the SUF is maximized (default: the hand).
        frames: Several SUF frames with their weights (instead of ``frame``): ``"sum"``
            maximizes the weighted sum over frames and knots, ``"min"`` the smallest weighted
            rho over them; ``warm.others`` starts the frames after the first.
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
        reach_margin: Keep every foot within ``(1 - reach_margin)`` of its leg's length from
            its hip at every knot (``feet/reach/<foot>``; 0: no such rows).
        foot_tilt_deg: Tilt no stance foot by more than this [deg] from its orientation at the
            first knot (``feet/tilt/<foot>``; 0: no such rows).
    """
    t0 = time.perf_counter()
    sym = sym or SymbolicDynamics(robot)
    frames = tuple(frames) if frames else ((frame or robot.hand, 1.0),)
    for name, _ in frames:
        robot.frame_id(name)
    if len(warm.others) != len(frames) - 1:
        raise ProblemError(f"the warm start has the SUF of {1 + len(warm.others)} frames, not {len(frames)}")
    nf = len(robot.feet)
    if objective not in OBJECTIVES:
        raise ProblemError(f"objective must be one of {OBJECTIVES}, got {objective!r}")
    if cone_form not in CONE_FORMS:
        raise ProblemError(f"cone_form must be one of {CONE_FORMS}, got {cone_form!r}")
    extra = tuple((c, n) for i in range(len(frames)) for c, n in zip(suf_components(i), (1, 9 * nf)))
    extra += (("rho_floor", 1),) if objective == "min" else ()
    p = transcription("problem3", task, robot, sym, warm.guess, extra=extra, reach_margin=reach_margin,
                      foot_tilt_deg=foot_tilt_deg)
    sc = p.scenario
    p.suf_frame, p.suf_frames = frames[0][0], frames
    for place, (name, _) in enumerate(frames):
        add_suf(p, sym, name, cone_form, place)
    starts = ((warm.rho, warm.Kb_lambda), *warm.others)
    if objective == "min":
        add_floor_objective(p, min(float(w) * np.nanmin(r) for (_, w), (r, _) in zip(frames, starts)),
                            tuple(float(w) for _, w in frames))
    else:
        for place, (_, w) in enumerate(frames):
            add_suf_objective(p, place, float(w))
    if regularization > 0:
        blocks.add_baseline_cost(p, sc, weight=regularization)
    smoothness = SMOOTHNESS if smoothness is None else float(smoothness)
    if smoothness > 0:
        blocks.add_smoothness_cost(p, sc, weight=smoothness)
    for place, (rho, kb) in enumerate(starts):
        rho = np.nan_to_num(np.asarray(rho, dtype=float), nan=0.0)
        kb = np.nan_to_num(np.asarray(kb, dtype=float), nan=0.0)
        rho_c, kb_c = suf_components(place)
        for k in range(sc.n_intervals):
            p.x0[p.layout.indices(rho_c, k)] = rho[k]
            p.x0[p.layout.indices(kb_c, k)] = kb[k].flatten(order="F")
    p.x0 = np.clip(p.x0, p.lbx, p.ubx)
    p.build_time_s = time.perf_counter() - t0
    return p

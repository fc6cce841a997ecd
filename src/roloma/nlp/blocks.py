"""Named constraint and cost blocks of the transcription (``docs/method.md`` §2).

Each function adds :class:`~roloma.nlp.assembly.Block` s to a
:class:`~roloma.nlp.problem.Problem`; Problems 1 and 3 are compositions of these blocks. A
block is one SX function of one knot's variables applied at the knots it concerns.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from ..robot import Robot
from ..symbolic import SymbolicDynamics
from ..suf.block import pyramid_parameter
from ..suf.friction import tangent_basis
from ..task import HandTarget
from .assembly import CostBlock, make_block
from .problem import Problem
from .scaling import ACCELERATION_SCALE, SPEED_WEIGHT, Scaling  # noqa: F401 - defaults, read from here too
from .scenario import Scenario

SX = ca.SX

#: Name of the stage-independent component holding the optimized foot locations: the xy [m]
#: of each stance phase (numbered by :meth:`~roloma.nlp.scenario.Scenario.stance_phases`).
FOOT_XY = "feet_xy"
#: Name of the stage-independent component holding each foot's axis at knot 0 (the ground
#: normal in the foot frame, 3 per foot) when stance-foot tilts are bounded.
FOOT_AXES = "foot_axes"


def _cols(p: Problem, name: str, knots, rows: slice | None = None) -> np.ndarray:  # noqa: ANN001
    """(size, K) decision-vector positions of component ``name`` at ``knots``."""
    L = p.layout
    out = [L.indices(name, int(k)) for k in knots]
    arr = np.array(out).T
    return arr if rows is None else arr[rows]


def add_dynamics(p: Problem, sym: SymbolicDynamics, sc: Scenario) -> None:
    """Rows ``integration``: ``q_{k+1} - q_k - h G(q_k) v_{k+1}``; ``dynamics/base``: the base
    rows of ``ID(q_k, v_k, (v_{k+1} - v_k)/h, lambda_k, f_hand)``; ``dynamics/joints``: its joint
    rows minus ``tau_k``. One instance per interval."""
    robot, lay = sc.robot, sc.robot.layout
    nf = len(robot.feet)
    q, v, q1, v1 = SX.sym("q", lay.nq), SX.sym("v", lay.nv), SX.sym("q1", lay.nq), SX.sym("v1", lay.nv)
    tau, lam = SX.sym("tau", robot.n_joints), SX.sym("lam", 3 * nf)
    par = SX.sym("p", 4)  # time step [s], hand force [N, world]: parameters, so one compiled
    h = par[0]  #           function serves every rate and task
    F = ca.horzcat(ca.reshape(lam, 3, nf), par[1:4])
    tau_star = sym.inverse_dynamics((*robot.feet, robot.hand))(q, v, (v1 - v) / h, F)
    r = ca.vertcat(q1 - lay.integrate(q, v1, h), tau_star[0:6], tau_star[lay.joints] - tau)
    z = ca.vertcat(q, v, tau, lam, q1, v1)
    fun = ca.Function("dynamics", [z, par], [r])
    N = p.layout.n_stages
    params = np.tile(np.concatenate([[sc.task.dt_s], sc.task.hand_force]).reshape(4, 1), (1, N))
    ks = range(N)
    index = np.vstack([_cols(p, "q", ks), _cols(p, "v", ks), _cols(p, "tau", ks), _cols(p, "lam", ks),
                       _cols(p, "q", range(1, N + 1)), _cols(p, "v", range(1, N + 1))])
    nq = lay.nq
    names = (("integration", slice(0, nq)), ("dynamics/base", slice(nq, nq + 6)),
             ("dynamics/joints", slice(nq + 6, nq + lay.nv)))
    p.add(make_block("dynamics", fun, index, params, row_names=names, knots=np.arange(N)))


def add_contacts(p: Problem, sym: SymbolicDynamics, sc: Scenario) -> None:
    """``contact/<foot>``: stance feet at their stance positions; ``friction/<foot>``: stance
    forces in the inner pyramid (linear; the pyramid rows, i.e. the ground normal and ``mu``,
    are parameters of the block); swing forces fixed to zero by bounds;
    ``clearance/<foot>``: swing feet above the ground at every swing knot, by the task's
    swing height at mid-swing, below a ceiling (:class:`~roloma.nlp.scenario.SwingClearance`).
    With a :data:`FOOT_XY` component in the layout, the stance targets are those variables
    (z = 0, flat ground) instead of fixed positions."""
    robot = sc.robot
    mu = sc.task.friction_coefficient
    q = SX.sym("q", robot.nq)
    target = SX.sym("target", 3)
    for i, foot in enumerate(robot.feet):
        pos = sym.frame_placement(foot)(q)[0]
        knots = np.flatnonzero(sc.schedule[:, i])
        if p.layout.has_global(FOOT_XY):  # optimized locations: target [xy_phase, 0]
            xy = SX.sym("xy", 2)
            fun = ca.Function(f"contact_{i}", [ca.vertcat(q, xy), SX.sym("p", 0)], [pos - ca.vertcat(xy, 0.0)])
            cols = p.layout.global_indices(FOOT_XY).reshape(-1, 2).T[:, sc.stance_phases()[knots, i]]
            p.add(make_block(f"contact/{foot}", fun, np.vstack([_cols(p, "q", knots), cols]), knots=knots))
        else:
            fun = ca.Function(f"contact_{i}", [q, target], [pos - target])
            p.add(make_block(f"contact/{foot}", fun, _cols(p, "q", knots), sc.foot_targets[knots, i].T, knots=knots))
        f = SX.sym("f", 3)
        A, par, values = pyramid_parameter(sc.normals[i], mu)
        iv = np.flatnonzero(sc.interval_stance[:, i])
        rows = slice(3 * i, 3 * i + 3)
        ffun = ca.Function(f"friction_{i}", [f, par], [ca.mtimes(A, f)])
        params = np.tile(values[:, None], (1, len(iv)))
        p.add(make_block(f"friction/{foot}", ffun, _cols(p, "lam", iv, rows), params, lb=-np.inf, ub=0.0, linear=True, knots=iv))
        for k in np.flatnonzero(~sc.interval_stance[:, i]):
            p.fix(p.layout.indices("lam", int(k))[rows], 0.0)
        cl = [c for c in sc.clearances if c.foot == i]
        if cl:
            plane = SX.sym("plane", 6)
            cfun = ca.Function(f"clearance_{i}", [q, plane], [ca.dot(plane[3:], pos - plane[:3])])
            params = np.array([np.concatenate([c.plane_point, sc.normals[i]]) for c in cl]).T
            ks = [c.knot for c in cl]
            lb = np.array([[c.height_m for c in cl]])
            ub = np.array([[c.max_height_m for c in cl]])
            p.add(make_block(f"clearance/{foot}", cfun, _cols(p, "q", ks), params, lb=lb, ub=ub, knots=ks))


def add_reach(p: Problem, sym: SymbolicDynamics, sc: Scenario) -> None:
    """``feet/reach/<foot>`` (only with :attr:`~roloma.nlp.scenario.Scenario.reach`): at every
    knot, ``(d_min / L)^2 <= |p_foot(q) - p_hip(q)|^2 / L^2 <= (d_max / L)^2`` with the leg
    length ``L`` [m] a parameter (dimensionless rows, smooth; one compiled function per foot
    for every margin)."""
    q, length = SX.sym("q", sc.robot.nq), SX.sym("L", 1)
    knots = np.arange(sc.n_knots)
    for i, (foot, (hip, leg_m, min_m, max_m)) in enumerate(zip(sc.robot.feet, sc.reach)):
        d = sym.frame_placement(foot)(q)[0] - sym.frame_placement(hip)(q)[0]
        fun = ca.Function(f"reach_{i}", [q, length], [ca.sumsqr(d) / (length * length)])
        p.add(make_block(f"feet/reach/{foot}", fun, _cols(p, "q", knots), np.full((1, len(knots)), leg_m),
                         lb=(min_m / leg_m) ** 2, ub=(max_m / leg_m) ** 2, knots=knots))


def add_foot_tilt(p: Problem, sym: SymbolicDynamics, sc: Scenario) -> None:
    """(only with :attr:`~roloma.nlp.scenario.Scenario.tilt`) ``feet/tilt/axis/<foot>``: the
    :data:`FOOT_AXES` component holds each foot's axis ``a = R_foot(q_0)^T n`` (the ground
    normal ``n`` in the foot frame at knot 0; 3 rows at knot 0); ``feet/tilt/<foot>``: at every
    later stance knot, ``n . R_foot(q) a >= cos(max tilt)`` (dimensionless rows; ``n`` a
    parameter, one compiled function per foot for every limit). The axes start at the guess's."""
    q, axis, normal = SX.sym("q", sc.robot.nq), SX.sym("a", 3), SX.sym("n", 3)
    columns = p.layout.global_indices(FOOT_AXES).reshape(-1, 3)
    q0 = p.x0[p.layout.indices("q", 0)]
    for i, (foot, smallest) in enumerate(zip(sc.robot.feet, sc.tilt)):
        n = np.asarray(sc.normals[i], dtype=float) / np.linalg.norm(sc.normals[i])
        p.x0[columns[i]] = sc.robot.frame_placement(q0, foot).rotation.T @ n
        rotation = sym.frame_placement(foot)(q)[1]
        z = ca.vertcat(q, axis)
        afun = ca.Function(f"foot_axis_{i}", [z, normal], [ca.mtimes(rotation.T, normal) - axis])
        index0 = np.concatenate([p.layout.indices("q", 0), columns[i]])
        p.add(make_block(f"feet/tilt/axis/{foot}", afun, index0, n[:, None], knots=[0]))
        knots = np.flatnonzero(sc.schedule[1:, i]) + 1
        if knots.size == 0:
            continue
        tfun = ca.Function(f"foot_tilt_{i}", [z, normal], [ca.dot(normal, ca.mtimes(rotation, axis))])
        index = np.vstack([_cols(p, "q", knots), np.tile(columns[i][:, None], (1, knots.size))])
        p.add(make_block(f"feet/tilt/{foot}", tfun, index, np.tile(n[:, None], (1, knots.size)),
                         lb=smallest, ub=np.inf, knots=knots))


def add_hand(p: Problem, sym: SymbolicDynamics, sc: Scenario) -> None:
    """``hand/position`` at every target knot; ``hand/orientation`` where the target has a
    rotation (``vee(Rd^T R - R^T Rd) / 2 = 0``) ; ``hand/axis`` where it has an axis (the hand
    axis has no component across the world direction, 2 rows). The other end effectors'
    targets: the same groups named ``hand/<frame>/...``."""
    for i, frame in enumerate((None, *sc.effector_frames)):
        targets = [t for t in sc.hand_targets if t.frame == frame]
        _add_effector(p, sym, sc.robot, frame or sc.robot.hand, targets,
                      "hand" if frame is None else f"hand/{frame}", "" if frame is None else f"_{i}")


def _add_effector(p: Problem, sym: SymbolicDynamics, robot: Robot, frame: str, targets: list[HandTarget],
                  group: str, suffix: str) -> None:
    """The target blocks of one end effector ``frame`` (groups ``<group>/position``, ...)."""
    q = SX.sym("q", robot.nq)
    pos, rot = sym.frame_placement(frame)(q)
    if not targets:
        return
    knots = [t.knot for t in targets]
    target = SX.sym("target", 3)
    fun = ca.Function("hand_position" + suffix, [q, target], [pos - target])
    p.add(make_block(f"{group}/position", fun, _cols(p, "q", knots), np.array([t.position for t in targets]).T, knots=knots))
    rot_t = [t for t in targets if t.rotation is not None]
    if rot_t:
        Rd = SX.sym("Rd", 9)
        E = ca.mtimes(ca.reshape(Rd, 3, 3).T, rot)
        err = 0.5 * ca.vertcat(E[2, 1] - E[1, 2], E[0, 2] - E[2, 0], E[1, 0] - E[0, 1])
        fun = ca.Function("hand_orientation" + suffix, [q, Rd], [err])
        params = np.array([t.rotation.flatten(order="F") for t in rot_t]).T
        ks = [t.knot for t in rot_t]
        p.add(make_block(f"{group}/orientation", fun, _cols(p, "q", ks), params, knots=ks))
    ax_t = [t for t in targets if t.hand_axis is not None]
    if ax_t:
        par = SX.sym("axis_par", 9)  # hand axis (3, hand frame), two world tangents (3 + 3)
        w = ca.mtimes(rot, par[0:3])
        fun = ca.Function("hand_axis" + suffix, [q, par], [ca.vertcat(ca.dot(par[3:6], w), ca.dot(par[6:9], w))])
        params = np.array([np.concatenate([t.hand_axis, *tangent_basis(t.direction)]) for t in ax_t]).T
        ks = [t.knot for t in ax_t]
        p.add(make_block(f"{group}/axis", fun, _cols(p, "q", ks), params, knots=ks))


def add_bounds(p: Problem, sc: Scenario) -> None:
    """Joint position, speed and torque limits from the URDF; ``v_1 = v_M = 0``; the base MRP
    within [-1, 1] (rotations up to pi, far from the MRP singularity at 2 pi); the base velocity
    within :attr:`~roloma.nlp.scaling.Scaling.base_speed_max` (numerical safety only)."""
    robot, lay, L = sc.robot, sc.robot.layout, p.layout
    base_v = Scaling.of(robot).base_speed_max  # [m/s, rad/s]
    for k in range(L.n_stages + 1):
        iq, iv = L.indices("q", k), L.indices("v", k)
        p.bound(iq[lay.joints], robot.q_lower, robot.q_upper)
        p.bound(iq[lay.base_mrp], -1.0, 1.0)
        p.bound(iv[lay.joints], -robot.v_max, robot.v_max)
        p.bound(iv[:6], -base_v, base_v)
        if k < L.n_stages:
            p.bound(L.indices("tau", k), -robot.tau_max, robot.tau_max)
    p.fix(L.indices("v", 0), 0.0)
    p.fix(L.indices("v", L.n_stages), 0.0)
    if sc.task.fix_initial_configuration:
        p.fix(L.indices("q", 0), sc.q_init)


def add_smoothness_cost(p: Problem, sc: Scenario, weight: float) -> None:
    """``weight`` times the sum over intervals of ``|a_k / a_scale|^2`` with the generalized
    acceleration ``a_k = (v_{k+1} - v_k) / dt`` and ``a_scale`` from
    :attr:`~roloma.nlp.scaling.Scaling.acceleration_scale` (default :data:`ACCELERATION_SCALE`;
    dimensionless). A cost block, so never compiled (:class:`~roloma.nlp.assembly.CostBlock`):
    another weight or time step compiles nothing.

    Problem 1's baseline cost does not see the floating base; without this term Problem 3 may
    lurch the base (0.5 m/s sideways within 0.2 s in the 25 Hz wheel plan) to reach a pose with
    a larger SUF, which the transcription's semi-implicit Euler allows but a joint-PD tracker
    on soft contacts does not follow.
    """
    robot, L = sc.robot, p.layout
    N = L.n_stages
    dt = sc.task.dt_s
    inv = Scaling.of(robot).acceleration_inverse(robot)
    dofs = np.flatnonzero(inv > 0)
    v0, v1 = SX.sym("v0", len(dofs)), SX.sym("v1", len(dofs))
    val = weight * ca.sumsqr((v1 - v0) * SX(inv[dofs] / dt))
    fun = ca.Function("smoothness_cost", [ca.vertcat(v0, v1), SX.sym("p", 0)], [val])
    index = np.vstack([_cols(p, "v", range(N))[dofs], _cols(p, "v", range(1, N + 1))[dofs]])
    p.add_cost(CostBlock("smoothness", fun, index, np.zeros((0, N))))


def add_baseline_cost(p: Problem, sc: Scenario, weight: float = 1.0) -> None:
    """``weight`` times the sum over intervals of ``|tau / tau_max|^2 + |lambda / (m g)|^2 +
    w |qdot / qdot_max|^2`` (dimensionless; ``w =`` :attr:`~roloma.nlp.scaling.Scaling.speed_weight`,
    default :data:`SPEED_WEIGHT`; scales from :class:`~roloma.nlp.scaling.Scaling`). A cost
    block, so never compiled: another ``weight`` compiles nothing.

    A sum, not a mean: IPOPT's tolerances are absolute, and the mean's gradients shrink with
    the number of knots (the lever at 10 Hz took 179 iterations with the mean, 30 with the sum).
    """
    robot, L = sc.robot, p.layout
    N = L.n_stages
    scaling = Scaling.of(robot)
    v = SX.sym("v", robot.nv)
    tau, lam = SX.sym("tau", robot.n_joints), SX.sym("lam", 3 * len(robot.feet))
    speed = ca.sumsqr(v[robot.layout.joints] / SX(scaling.v_max))
    val = weight * (ca.sumsqr(tau / SX(scaling.tau_max)) + ca.sumsqr(lam) / scaling.weight_N**2
                    + scaling.speed_weight * speed)
    fun = ca.Function("baseline_cost", [ca.vertcat(v, tau, lam), SX.sym("p", 0)], [val])
    index = np.vstack([_cols(p, "v", range(N)), _cols(p, "tau", range(N)), _cols(p, "lam", range(N))])
    p.add_cost(CostBlock("baseline", fun, index, np.zeros((0, N))))

"""Multiplier guesses for Problem 3's SUF cone rows from the per-knot SOCPs (Problem 2).

At the warm start, each interval's ``(rho_k, Kb_k)`` is the optimum of its SOCP
(:class:`roloma.suf.socp.SufSocp`, ``max rho``), whose cone duals are ``z_c = d rho / d t_c``,
the sensitivity of the SUF to cone ``c``'s margin ``t_c`` [N/N or N/(N m)]. Problem 3 writes
the same cone as the row ``h_c = (t_c - sqrt(|u_c|^2 + eps^2)) / s_c >= 0`` (``s_c``: the
cone's scale, :meth:`~roloma.suf.cones.SufCone.scale`; ``d h_c / d t_c = 1 / s_c``) and
minimizes ``-w rho_k / rho_scale`` per interval (``w``: the frame's weight). Restricted to one
interval's ``(rho_k, Kb_k)`` (everything else fixed), Problem 3 is that SOCP with the objective
divided by ``rho_scale / w``, so the Lagrangian stationarity of the SOCP maps onto Problem 3's
(CasADi's sign: ``grad f + J^T lam_g + lam_x = 0``, a lower bound's multiplier <= 0)::

    lam_g[h_c] = -w z_c s_c / rho_scale

up to the cones' smoothing ``eps`` and the gains' small regularization. The SOCP merges the two
torque cones of a joint into the one of the smaller margin (its dual goes to that side's row,
the other side's row gets 0) and has no cone for the friction row ``-n`` (implied: 0); a joint
whose torque cone involves neither gains nor the frame gets 0 too.

Only the cone rows are set here; the other rows (dynamics, the SUF's base equalities, ...) are
left NaN, for :func:`roloma.solve.multipliers.complete_multipliers` to fill by least squares
with the solver's derivatives. Only for the ``"sum"`` objective (with ``"min"`` the objective
is the floor's, and every row is left NaN).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from ..nlp.problem import Problem
from ..nlp.scaling import Scaling
from ..robot import Robot
from ..suf.cones import FRICTION, TORQUE, TORQUE_SIDES, suf_cones
from ..suf.friction import FRICTION_ROW_NAMES
from ..suf.kinematics import JacobianPattern, TrajectoryKnots
from ..suf.socp import KnotSuf, SufSolver
from ..trajectory import Trajectory


def knot_sufs(robot: Robot, traj: Trajectory, frame: str) -> list[KnotSuf]:
    """The per-interval SOCP solutions (with their cone duals) of ``traj`` at ``frame``, knots
    ``0 .. N-1``, as :func:`roloma.suf.analyze_trajectory` solves them."""
    solver = SufSolver(JacobianPattern.of(robot, traj.foot_frames, (frame,)))
    knots = TrajectoryKnots(robot, traj, (frame,))
    return [solver.solve(knots(k)[frame]) for k in range(traj.n_knots - 1)]


def _cone_row(name: str, joints: tuple[str, ...]) -> tuple[str, int]:
    """``(group suffix, row in the group)`` of Problem 3's row of the cone ``name``
    (``friction/<foot>/<row>`` or ``torque/<joint>/<side>``): the order of
    :func:`~roloma.suf.cones.suf_cones`, grouped as :func:`~roloma.suf.cones.cone_groups`."""
    kind, owner, row = name.split("/")
    if kind == FRICTION:
        return f"/{FRICTION}/{owner}", FRICTION_ROW_NAMES.index(row)
    return f"/{TORQUE}", 2 * joints.index(owner) + TORQUE_SIDES.index(row)


def cone_multipliers(problem: Problem, robot: Robot, traj: Trajectory) -> NDArray[np.float64]:
    """Problem 3's row multipliers (CasADi's sign) with the SUF cone rows set from the per-knot
    SOCPs of ``traj`` (the trajectory Problem 3 was built at) and NaN elsewhere (module
    docstring); all NaN for an objective other than ``"sum"``."""
    ng = sum(b.size for b in problem.blocks)
    lam = np.full(ng, np.nan)
    if any(c.name.startswith("suf_floor") for c in problem.costs):
        return lam
    scaling = Scaling.of(robot)
    feet, joints = tuple(robot.feet), tuple(robot.joint_names)
    offsets, at = {}, 0
    for b in problem.blocks:
        offsets[b.name] = at
        at += b.size
    for place, (frame, weight) in enumerate(problem.suf_frames):
        prefix = "suf" if place == 0 else f"suf/{frame}"
        sufs = knot_sufs(robot, traj, frame)
        factor = -float(weight) / scaling.rho_scale_N
        for b in problem.blocks:
            if not _is_suf_block(b.name, prefix, problem.suf_frames, place):
                continue
            rows = {name[len(prefix):]: r for name, r in b.named_rows()}
            for i, k in enumerate(b.knots):
                base = offsets[b.name] + i * b.n_rows
                for group, r in rows.items():
                    if group != "/base":
                        lam[base + r.start : base + r.stop] = 0.0  # rows without a cone in the SOCP
                res = sufs[int(k)]
                if not res.success or res.cone_duals is None:
                    continue
                stance = tuple(bool(s) for s in traj.contact_schedule[int(k)])
                cones = {c.name: c for c in suf_cones(feet, joints, stance)}
                for name, z in zip(res.cone_names, res.cone_duals):
                    group, j = _cone_row(name, joints)
                    scale = cones[name].scale(scaling.weight_N, scaling.tau_max)
                    lam[base + rows[group].start + j] = factor * float(z) * scale
    return lam


def _is_suf_block(name: str, prefix: str, frames: tuple[tuple[str, float], ...], place: int) -> bool:
    """True for the SUF blocks of the ``place``-th frame (``suf`` or ``suf/<pattern>`` for the
    first, ``suf/<frame>...`` for the others; :func:`roloma.nlp.problem3.add_suf`)."""
    if place > 0:
        return name == prefix or name.startswith(prefix + "/")
    if name != "suf" and not name.startswith("suf/"):
        return False
    others = tuple(f"suf/{f}" for f, _ in frames[1:])
    return not any(name == o or name.startswith(o + "/") for o in others) and name != "suf/floor" \
        and not name.startswith("suf/floor/")


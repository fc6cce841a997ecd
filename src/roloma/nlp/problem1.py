"""NLP Problem 1: whole-body trajectory optimization with a prescribed contact schedule."""

from __future__ import annotations

import time
from dataclasses import replace

import casadi as ca
import numpy as np

from ..robot import Robot
from ..symbolic import SymbolicDynamics
from ..task import HandTarget, Task
from . import blocks
from .guess import Guess, initial_guess
from .problem import HandMiss, Problem
from .scenario import Scenario, planned_scenario
from .variables import VariableLayout


def trajectory_layout(robot: Robot, n_intervals: int, extra: tuple[tuple[str, int], ...] = ()) -> VariableLayout:
    """Stages ``[q, v, tau, lam, *extra]``, terminal ``[q, v]``."""
    stage = (("q", robot.nq), ("v", robot.nv), ("tau", robot.n_joints), ("lam", 3 * len(robot.feet)), *extra)
    return VariableLayout(stage=stage, terminal=(("q", robot.nq), ("v", robot.nv)), n_stages=n_intervals)


def nominal_foot_xy(sc: Scenario) -> np.ndarray:
    """The given xy [m] of every stance phase (:meth:`Scenario.stance_phases` order), flat."""
    phases = sc.stance_phases()
    out = np.zeros((int(phases.max()) + 1, 2))
    for k, i in zip(*np.nonzero(phases >= 0)):
        out[phases[k, i]] = sc.foot_targets[k, i, :2]
    return out.ravel()


def hand_miss(sc: Scenario, guess: Guess) -> HandMiss | None:
    """The hand target the guess misses most (None without targets): knot, time, target, the
    distance and the task's initial base position (for the message of an unreachable target)."""
    if not sc.hand_targets:
        return None

    def miss(t: HandTarget) -> float:
        frame = t.frame or sc.robot.hand
        return float(np.linalg.norm(sc.robot.frame_placement(guess.q[t.knot], frame).translation - t.position))

    worst = max(sc.hand_targets, key=miss)
    return HandMiss(knot=int(worst.knot), time_s=float(worst.knot * sc.task.dt_s),
                    target_m=np.asarray(worst.position, dtype=float).copy(), distance_m=miss(worst),
                    base_m=np.asarray(sc.q_init[sc.robot.layout.base_position], dtype=float).copy())


def hand_error(sc: Scenario, guess: Guess) -> float:
    """Largest distance [m] between the guess's hand and its targets: the inverse kinematics of
    the guess reaches every reachable target, so a large value means an unreachable target."""
    miss = hand_miss(sc, guess)
    return 0.0 if miss is None else miss.distance_m


def transcription(
    name: str,
    task: Task,
    robot: Robot,
    sym: SymbolicDynamics,
    guess: Guess | None = None,
    extra: tuple[tuple[str, int], ...] = (),
    reach_margin: float = 0.0,
    foot_tilt_deg: float = 0.0,
) -> Problem:
    """The system constraints shared by Problems 1 and 3 (``docs/method.md`` §2), no objective.

    Groups: ``integration``, ``dynamics/base``, ``dynamics/joints``, ``contact/<foot>``,
    ``friction/<foot>``, ``clearance/<foot>``, ``hand/position``, ``hand/orientation`` or
    ``hand/axis``; with ``reach_margin > 0`` (a fraction of the leg's length) ``feet/reach/<foot>``
    (:func:`~roloma.nlp.scenario.with_reach_margin`); with ``foot_tilt_deg > 0`` [deg]
    ``feet/tilt/<foot>`` (:func:`~roloma.nlp.scenario.with_foot_tilt`); variable bounds from the URDF. ``extra``
    adds stage components. With ``task.foot_box_m > 0`` the foot locations are a global
    component (``feet_xy``) boxed around their given positions.
    """
    sc = planned_scenario(task, robot, reach_margin, foot_tilt_deg)
    guess = guess or initial_guess(sc)
    layout = trajectory_layout(robot, sc.n_intervals, extra)
    phases = sc.stance_phases()
    globals_ = ((blocks.FOOT_XY, 2 * (int(phases.max()) + 1)),) if task.foot_box_m > 0 else ()
    globals_ += ((blocks.FOOT_AXES, 3 * len(robot.feet)),) if sc.tilt else ()
    if globals_:
        layout = replace(layout, globals=globals_)
    x = ca.MX.sym("x", layout.size)
    values = {"q": guess.q, "v": guess.v, "tau": guess.tau, "lam": guess.lam.reshape(guess.lam.shape[0], -1)}
    values.update({n: np.zeros((sc.n_intervals, size)) for n, size in extra})
    p = Problem(
        name=name,
        layout=layout,
        x=x,
        lbx=np.full(layout.size, -np.inf),
        ubx=np.full(layout.size, np.inf),
        x0=layout.pack(values),
        scenario=sc,
        sym=sym,
        guess_hand_error_m=hand_error(sc, guess),
        guess_hand_miss=hand_miss(sc, guess),
    )
    if task.foot_box_m > 0:
        nominal = nominal_foot_xy(sc)
        ig = layout.global_indices(blocks.FOOT_XY)
        p.x0[ig] = nominal
        p.bound(ig, nominal - task.foot_box_m, nominal + task.foot_box_m)
    blocks.add_dynamics(p, sym, sc)
    blocks.add_contacts(p, sym, sc)
    blocks.add_hand(p, sym, sc)
    if sc.reach:
        blocks.add_reach(p, sym, sc)
    if sc.tilt:
        blocks.add_foot_tilt(p, sym, sc)
    blocks.add_bounds(p, sc)
    return p


def build_problem1(
    task: Task,
    robot: Robot,
    sym: SymbolicDynamics | None = None,
    guess: Guess | None = None,
    reach_margin: float = 0.0,
    foot_tilt_deg: float = 0.0,
) -> Problem:
    """NLP Problem 1: :func:`transcription` (``reach_margin``, ``foot_tilt_deg``: its reach and
    tilt rows) plus the task's
    objective (``baseline``: torques, contact forces and a small joint-speed regularization;
    ``feasibility``: none)."""
    t0 = time.perf_counter()
    p = transcription("problem1", task, robot, sym or SymbolicDynamics(robot), guess, reach_margin=reach_margin,
                      foot_tilt_deg=foot_tilt_deg)
    if task.objective == "baseline":
        blocks.add_baseline_cost(p, p.scenario)
    p.x0 = np.clip(p.x0, p.lbx, p.ubx)
    p.build_time_s = time.perf_counter() - t0
    return p

"""Foot locations and legs in planning (paper Section VI).

A task with ``foot_box_m > 0`` gets a stage-independent component ``feet_xy`` (the xy [m] of
every stance phase, flat ground) boxed around the given positions
(:func:`roloma.nlp.problem1.transcription`); the plan is certified against the locations the
solver chose (:func:`roloma.planning.result.certified_scenario`). The paper's *nominal* version
keeps the legs still: :func:`fix_leg_joints`.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from ..nlp.problem import Problem
from ..robot import Robot

#: Pinocchio joint ids below this are the universe (0) and the free flyer (1).
FIRST_ACTUATED_JOINT_ID = 2

#: Entries of Pinocchio's free-flyer configuration (position, unit quaternion) before the joints.
PIN_FREE_FLYER_NQ = 7


def leg_joints(robot: Robot) -> NDArray[np.int64]:
    """Indices (into the joint vector) of the joints that carry the feet."""
    model = robot.model
    out: set[int] = set()
    for foot in robot.feet:
        for j in model.supports[model.frames[robot.frame_id(foot)].parentJoint]:
            if j >= FIRST_ACTUATED_JOINT_ID:
                out.add(model.joints[j].idx_q - PIN_FREE_FLYER_NQ)
    return np.array(sorted(out), dtype=np.int64)


def fix_leg_joints(problem: Problem) -> None:
    """Fix every leg joint at its angle in the initial configuration, at every knot."""
    robot = problem.scenario.robot
    legs = leg_joints(robot)
    q0 = problem.scenario.q_init
    joints = robot.layout.joints
    for k in range(problem.layout.n_stages + 1):
        iq = problem.layout.indices("q", k)[joints][legs]
        problem.fix(iq, q0[joints][legs])

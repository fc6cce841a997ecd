"""Messages a user reads: an unreachable hand target names its knot, time, point and distance
and what to change (checked against the preset's geometry and Pinocchio), without the start
point's certificate; one-line reprs; the glossary covers every limiting-constraint name."""

from __future__ import annotations

import re

import numpy as np
import pinocchio as pin

from roloma.planning import PlanOptions, plan
from roloma.suf.cones import LIMITING_GLOSSARY, suf_cones
from roloma.task import preset_task

MAX_REPR = 200


def _hand_distance(robot, q_mrp, target) -> float:
    """Distance [m] from the hand (plain Pinocchio FK of the stored configuration) to ``target``."""
    data = robot.model.createData()
    pin.framesForwardKinematics(robot.model, data, robot.layout.q_to_pinocchio(q_mrp))
    return float(np.linalg.norm(data.oMf[robot.model.getFrameId(robot.hand)].translation - target))


def test_unreachable_target_names_knot_time_point_and_distance(robot) -> None:
    from roloma.nlp.scenario import resolve

    rate_hz = 5.0
    task = preset_task("pick_up", rate_hz=rate_hz, target=(2.0, 0.0, 0.15), reach_s=2.0)
    result = plan(task, robot, PlanOptions())
    assert not result.success and result.solution.iterations == 0
    reason = result.failure_reason()
    found = re.search(r"knot (\d+) \(t = ([0-9.]+) s\), \(([-0-9., ]+)\) m, is out of reach: "
                      r"the inverse kinematics of the initial guess misses it by ([0-9.]+) m", reason)
    assert found, reason
    knot, time_s = int(found.group(1)), float(found.group(2))
    point = np.array([float(x) for x in found.group(3).split(",")])
    assert time_s == round(knot / rate_hz, 2)
    targets = {t.knot: t.position for t in resolve(task, robot).hand_targets}  # the scenario's own targets
    assert np.allclose(point, targets[knot], atol=5e-4)
    distances = {k: _hand_distance(robot, result.trajectory.q[k], p) for k, p in targets.items()}
    assert float(found.group(4)) == round(max(distances.values()), 3) == round(distances[knot], 3)
    assert "base_xy" in reason and "(horizontally) from the base at x, y = (0.00, 0.00) m" in reason
    summary = result.summary()
    assert "solver: not run (Unreachable_Hand_Target)" in summary
    assert "certificate (" not in summary  # the start point's violations are noise
    text = repr(result)
    assert len(text) < MAX_REPR and "failure" in text and "pick_up" in text


def test_short_reprs(robot) -> None:
    text = repr(robot)
    assert len(text) < MAX_REPR and robot.name in text and "Model" not in text
    assert f"{robot.n_joints} joints" in text and f"{robot.mass_kg:.1f} kg" in text
    task = preset_task("wheel", rate_hz=10.0)
    text = repr(task)
    assert len(text) < MAX_REPR and "'wheel'" in text and f"({task.n_knots} knots)" in text


def test_glossary_covers_every_cone_name(robot) -> None:
    patterns = [re.compile("^" + re.escape(name).replace("<foot>", "[^/]+").replace("<joint>", "[^/]+") + "$")
                for name, _ in LIMITING_GLOSSARY]
    names = [c.name for c in suf_cones(robot.feet, robot.joint_names, [True] * len(robot.feet))]
    assert names and all(any(p.match(n) for p in patterns) for n in names)
    kinds = {n.split("/")[0] + "/" + n.split("/")[-1] for n in names}
    assert kinds == {g.split("/")[0] + "/" + g.split("/")[-1] for g, _ in LIMITING_GLOSSARY}

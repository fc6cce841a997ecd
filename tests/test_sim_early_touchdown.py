"""Early touch-down under the whole-body QP: a swinging foot that touches the ground before its
planned touch-down becomes a contact where it touched and is loaded by the ramp, instead of
being pushed on along its path into the ground (:func:`roloma.sim.swing.early_touchdowns`,
:class:`roloma.sim.wbc_control.WbcController`).

The contact signal is synthetic: MuJoCo's contact report is replaced by a schedule of ours, so
the rule is checked against times we chose (a scuff while the path rises, a touch while it
descends), on the single-leg swing of ``tests/test_sim_touchdown.py`` (RH out of stance over
``[0, 0.12)`` s, the path's apex at 0.06 s). Independent sources: the path's velocity from a
finite difference of its positions; the loading cap from the ramp's formula."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("mujoco")
pytest.importorskip("proxsuite")

from roloma.sim.model import SimModel  # noqa: E402
from roloma.sim.push import ground_of  # noqa: E402
from roloma.sim.swing import SwingPaths, early_touchdowns  # noqa: E402
from roloma.sim.testing import one_foot_swing  # noqa: E402
from roloma.sim.wbc_control import WbcOptions, WbcPlanReference, robot_weight_N  # noqa: E402

FOOT = "RH_FOOT"
KNOT_S = 0.04
SWING_KNOTS = (1, 2)  # RH out of stance at these knots: swing over [0, 0.12) s
T1_S = KNOT_S * (SWING_KNOTS[-1] + 1)
SCUFF_S = (0.010, 0.020)  # the synthetic contact while the path rises
TOUCH_S = 0.090  # ... and from here on, while it descends (before T1_S)
TICK_S = 0.001
RUN_S = 0.25


@pytest.fixture(scope="module")
def swing(robot):
    """The standing trajectory with RH's swing, RH's index and its swing paths."""
    traj = one_foot_swing(robot, FOOT, SWING_KNOTS, n_knots=12, dt_s=KNOT_S)
    return traj, robot.feet.index(FOOT), SwingPaths(robot, traj)


def test_rule_needs_a_contact_on_a_descending_path(swing):
    """A contact counts while the path's normal velocity (its finite difference) is negative:
    not in the rising half, not for a foot without a path, not without a contact."""
    traj, i, paths = swing
    n = traj.contact_normals
    contact = np.zeros(len(n), dtype=bool)
    contact[i] = True
    eps = 1e-6
    for t_s in (0.015, 0.03, 0.05, 0.07, 0.09, 0.11):
        fd = (paths.targets(t_s + eps)[i][0] - paths.targets(t_s - eps)[i][0]) @ n[i] / (2 * eps)
        got = early_touchdowns(contact, paths.targets(t_s), n)
        assert got[i] == (fd < 0.0) == (t_s > 0.06)  # the apex of the smooth path at mid-swing
        assert not np.delete(got, i).any()  # the other feet have no path (NaN)
        assert not early_touchdowns(~contact, paths.targets(t_s), n).any()
    assert not early_touchdowns(contact | True, None, n).any()


def _contact_sets(robot, traj, i, paths, early: bool, monkeypatch) -> list[tuple]:
    """Tick the controller's contact rule at 1 kHz with the synthetic contact signal; per tick:
    time, RH in the contact set, RH held early, RH's anchor and cap, RH's measured position."""
    sim = SimModel(robot, ground_of(traj, robot, 0), q_contact=traj.q[0])
    options = WbcOptions(estimator="none", early_touchdown=early)
    controller = options.controller(sim, traj)
    reference = WbcPlanReference(traj, robot.layout, options.force_ramp_s, caps=True, swing=paths,
                                 min_normal_force_N=options.min_normal_force_N)
    sim.set_state(traj.q[0])

    def signal() -> np.ndarray:  # ours instead of MuJoCo's contact list
        t_s = float(sim.data.time)
        out = np.ones(len(robot.feet), dtype=bool)
        out[i] = SCUFF_S[0] <= t_s < SCUFF_S[1] or t_s >= TOUCH_S - 1e-9
        return out

    monkeypatch.setattr(sim, "feet_in_contact", signal)
    log = []
    for k in range(int(round(RUN_S / TICK_S))):
        sim.data.time = k * TICK_S
        stance, caps = controller._update_contacts(reference.joints(k * TICK_S))
        cap = np.inf if caps is None else caps[i]
        log.append((k * TICK_S, bool(stance[i]), bool(controller.early[i]), controller.anchors[i].copy(), cap,
                    sim.foot_positions()[i].copy()))
    return log, options.force_ramp_s


def test_early_touch_becomes_a_contact_held_and_loaded_by_the_ramp(robot, swing, monkeypatch):
    """RH joins the contact set at the tick of its touch (0.09 s, before the planned 0.12 s)
    and not at the scuff; it is anchored where it is then, its normal force is capped by the
    robot's weight times (t - 0.09 s) / ramp, and it stays a contact through its scheduled stance
    (held early until 0.12 s, an ordinary stance foot after). Without the rule it joins only at
    the planned touch-down."""
    traj, i, paths = swing
    weight = robot_weight_N(robot)
    log, ramp = _contact_sets(robot, traj, i, paths, True, monkeypatch)
    t, member, early = (np.array([r[k] for r in log]) for k in range(3))
    joined = int(np.flatnonzero(member & (t > 0.0))[0])  # RH leaves the contact set at t = 0
    assert not member[(t > 0.0) & (t < TOUCH_S - 1e-9)].any()  # the scuff while rising: no contact
    assert t[joined] == pytest.approx(TOUCH_S) and member[joined:].all()
    assert early[(t >= TOUCH_S - 1e-9) & (t < T1_S - 1e-9)].all() and not early[t >= T1_S - 1e-9].any()
    assert np.allclose(log[joined][3], log[joined][5], atol=1e-12)  # anchored where it touched
    assert all(np.allclose(r[3], log[joined][3]) for r in log[joined:])  # and held there
    for r in log[joined:]:
        expected = weight * min((r[0] - TOUCH_S) / ramp, 1.0)
        assert (r[4] == np.inf and expected == weight) or r[4] == pytest.approx(expected, abs=1e-9)

    log0, _ = _contact_sets(robot, traj, i, paths, False, monkeypatch)
    t0, member0 = np.array([r[0] for r in log0]), np.array([r[1] for r in log0])
    assert t0[int(np.flatnonzero(member0 & (t0 > 0.0))[0])] == pytest.approx(T1_S)
    assert not any(r[2] for r in log0)

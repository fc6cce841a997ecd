"""Touch-down under the whole-body QP: the swing path's search and the contact-set rule.

A synthetic single-leg touch-down (no NLP): the standing knot of :mod:`roloma.sim.testing`
with its RH foot scheduled out of stance over the first two knot intervals, and its swing path
moved 3 mm above the ground (the plan's foothold hovering over the real ground, as the
bucket's landing feet did). Independent sources: the search's formula and finite differences
for the path; MuJoCo's own contact list and foot positions, and the QP's foot forces, for the
closed loop.
"""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("mujoco")
pytest.importorskip("proxsuite")

from roloma.sim.controller import run_loop  # noqa: E402
from roloma.sim.model import SimModel  # noqa: E402
from roloma.sim.push import ground_of  # noqa: E402
from roloma.sim.swing import TOUCHDOWN_SEARCH_DEPTH_M, TOUCHDOWN_SEARCH_SPEED_M_S, SwingPaths  # noqa: E402
from roloma.sim.testing import one_foot_swing  # noqa: E402
from roloma.sim.wbc import WbcSettings, WbcWeights  # noqa: E402
from roloma.sim.wbc_control import STEPPING_COM_WEIGHT, WbcOptions, WbcPlanReference, robot_weight_N  # noqa: E402

FOOT = "RH_FOOT"
KNOT_S = 0.04
SWING_KNOTS = (1, 2)  # RH out of stance at these knots: swing over [0, 0.12) s
HOVER_M = 0.003
RUN_S = 0.45


@pytest.fixture(scope="module")
def touchdown(robot):
    """The standing trajectory (12 knots) with RH's swing, and RH's index."""
    traj = one_foot_swing(robot, FOOT, SWING_KNOTS, n_knots=12, dt_s=KNOT_S)
    return traj, robot.feet.index(FOOT)


def _paths(robot, traj, i, speed):
    """Swing paths with RH's phase lifted ``HOVER_M`` above the plan's footholds."""
    paths = SwingPaths(robot, traj, height_m=0.0, search_speed_m_s=speed)
    (t0, t1, p0, p1), = paths.phases[i]
    up = HOVER_M * traj.contact_normals[i]
    paths.phases[i] = [(t0, t1, p0 + up, p1 + up)]
    return paths


def test_touchdown_search_descends_from_the_foothold(robot, touchdown):
    """After the planned touch-down ``t_1`` the path continues from the foothold down the
    normal at the search speed (its velocity the central difference of its position), stops
    at the search depth, and is NaN for the feet that never swung."""
    traj, i = touchdown
    paths = SwingPaths(robot, traj)
    (t0, t1, p0, p1), = paths.phases[i]
    n = traj.contact_normals[i]
    assert t1 == pytest.approx(KNOT_S * (SWING_KNOTS[-1] + 1))
    assert np.allclose(paths.targets(t1 - 1e-9)[i][0], p1, atol=1e-9)  # continuous at t_1
    for dt in (0.0, 0.01, 0.3):
        x = paths.targets(t1 + dt)
        assert np.allclose(x[i][0], p1 - TOUCHDOWN_SEARCH_SPEED_M_S * dt * n, atol=1e-12)
        assert np.isnan(np.delete(x, i, axis=0)).all()
        eps = 1e-6
        fd = (paths.targets(t1 + dt + eps)[i][0] - paths.targets(t1 + dt - eps)[i][0]) / (2 * eps) if dt else None
        assert np.allclose(x[i][1], -TOUCHDOWN_SEARCH_SPEED_M_S * n) and (fd is None or np.allclose(fd, x[i][1]))
    deep = paths.targets(t1 + 10.0)[i]
    assert np.allclose(deep[0], p1 - TOUCHDOWN_SEARCH_DEPTH_M * n) and np.allclose(deep[1:], 0.0)
    assert paths.targets(t0 - 0.01) is None
    assert SwingPaths(robot, traj, search_speed_m_s=0.0).targets(t1 + 0.01) is None


def _play(robot, traj, i, speed):
    """Play the single-leg touch-down; per tick: time, contact set, MuJoCo contact of RH,
    RH's QP force and position."""
    sim = SimModel(robot, ground_of(traj, robot, 0), q_contact=traj.q[0])
    options = WbcOptions(estimator="none", qp=WbcSettings(weights=WbcWeights(com=STEPPING_COM_WEIGHT)))
    controller = options.controller(sim, traj)
    reference = WbcPlanReference(traj, robot.layout, options.force_ramp_s, caps=True,
                                 swing=_paths(robot, traj, i, speed), min_normal_force_N=options.min_normal_force_N)
    sim.set_state(traj.q[0])
    log = []
    nv, nj = robot.nv, robot.n_joints

    def watch(t_s, tau, saturated):  # noqa: ANN001, ARG001
        lam = controller.qp.last_x[nv + nj:].reshape(-1, 3)[i]
        log.append((t_s, bool(controller.contact_set[i]), bool(sim.feet_in_contact()[i]),
                    float(lam @ traj.contact_normals[i]), sim.foot_positions()[i].copy()))
        return False

    run_loop(controller, reference, RUN_S, monitor=watch)
    return log, options.force_ramp_s


def test_a_late_foot_lands_by_the_search_and_is_loaded_only_after_it_touches(robot, touchdown):
    """With the foothold 3 mm above the ground, RH reaches the ground after ``t_1`` only
    through the search (without it the foot approaches its foothold from above and MuJoCo never
    reports its contact); it joins the contact
    set at the first tick after MuJoCo's first contact, carries no QP force before, then at
    most the robot's weight times the loading ramp since that tick, and lands within 2 mm of
    its foothold along the ground."""
    traj, i = touchdown
    t1 = KNOT_S * (SWING_KNOTS[-1] + 1)
    p1 = robot.foot_positions(traj.q[0])[i]
    n = traj.contact_normals[i]
    weight = robot_weight_N(robot)

    log, ramp = _play(robot, traj, i, TOUCHDOWN_SEARCH_SPEED_M_S)
    t, member, touching, normal = (np.array([r[k] for r in log]) for k in range(4))
    first_touch = int(np.flatnonzero(touching & (t > 0.02))[0])  # after leaving the ground at t = 0
    joined = int(np.flatnonzero(member)[0])
    assert t[first_touch] > t1 and joined == first_touch + 1
    assert np.allclose(normal[:joined + 1], 0.0, atol=1e-6)  # the QP solved the joining tick before
    since = t[joined + 1:] - t[joined]  # the QP of the tick after ``joined`` is the first with RH
    assert np.all(normal[joined + 1:] <= weight * np.clip(since / ramp, 0.0, 1.0) + 1e-3)
    assert normal[-1] > WbcOptions().min_normal_force_N and member[joined:].all()
    landed = log[joined][4] - p1
    assert np.linalg.norm(landed - (landed @ n) * n) < 0.002

    # without the search the foot tracks the plan's foothold on the ground after t_1 and, its
    # PD critically damped, approaches it from above without touching (the bucket's hover)
    log0, _ = _play(robot, traj, i, 0.0)
    assert not any(r[1] or (r[2] and r[0] > 0.05) for r in log0)
    heights = np.array([(r[4] - p1) @ n for r in log0 if r[0] > t1])
    assert np.all(heights > 0.0) and heights[-1] < 1e-4

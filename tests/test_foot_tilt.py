"""``PlanOptions.foot_tilt_deg``: no stance foot's frame tilts by more than the bound from its
orientation at the first knot (the angle between the ground normal and the foot axis that lay
along it at the initial configuration).

The rows ``feet/tilt/<foot>`` are checked against Pinocchio's frame rotations at random
configurations; planned trajectories against the same Pinocchio angles (not the certificate's
numbers); bound 0 is today's plan; the file records the bound and its re-check checks it."""

from __future__ import annotations

import argparse

import numpy as np
import pytest

from roloma.commands._problem3_options import add_problem3_arguments, plan_options
from roloma.nlp.problem1 import build_problem1
from roloma.planning import PlanOptions, PlanOptionsError, plan
from roloma.task import preset_task

#: A small task: the wheel at 5 Hz (21 knots), all four feet in stance throughout.
RATE_HZ = 5
#: A bound the wheel's Problem 1 plan crosses without it [deg].
TILT_DEG = 15.0
#: Planned angles may pass their bound by the solver's tolerance [deg].
PLAN_TOL_DEG = 1e-5


def stance_tilts_deg(robot, q: np.ndarray, schedule: np.ndarray, normal: np.ndarray) -> np.ndarray:
    """(M, n_feet) tilt [deg] of each foot frame from its orientation at ``q[0]`` (Pinocchio's
    rotations: the angle between ``normal`` and ``R_k R_0^T normal``); NaN in swing."""
    n = normal / np.linalg.norm(normal)
    out = np.full(schedule.shape, np.nan)
    for i, foot in enumerate(robot.feet):
        axis = robot.frame_placement(q[0], foot).rotation.T @ n
        for k in np.flatnonzero(schedule[:, i]):
            c = n @ robot.frame_placement(q[k], foot).rotation @ axis
            out[k, i] = np.degrees(np.arccos(np.clip(c, -1.0, 1.0)))
    return out


@pytest.fixture(scope="module")
def wheel():
    return preset_task("wheel", rate_hz=RATE_HZ)


@pytest.fixture(scope="module")
def plans(robot, sym, wheel):
    """Problem 1 without the bound, with bound 0 and with :data:`TILT_DEG`; Problem 3 with it."""
    out = {d: plan(wheel, robot, PlanOptions(foot_tilt_deg=d) if d is not None else PlanOptions(), sym=sym)
           for d in (None, 0.0, TILT_DEG)}
    out["p3"] = plan(wheel, robot, PlanOptions(problem=3, foot_tilt_deg=TILT_DEG), sym=sym, baseline=out[TILT_DEG])
    for d, result in out.items():
        assert result.success, (d, result.failure_reason())
    return out


def test_rows_are_pinocchio_foot_axes(robot, sym, wheel):
    """``feet/tilt/axis/<foot>`` at knot 0 is ``R_foot(q)^T n - a`` and ``feet/tilt/<foot>`` at
    every later stance knot ``n . R_foot(q) a`` (bounded below by ``cos(bound)``), from
    Pinocchio's rotations at random configurations and axes; the axes start at the guess's."""
    from roloma.nlp.blocks import FOOT_AXES

    prob = build_problem1(wheel, robot, sym=sym, foot_tilt_deg=TILT_DEG)
    blocks = {b.name: b for b in prob.blocks if b.name.startswith("feet/tilt/")}
    assert sorted(blocks) == sorted([f"feet/tilt/{f}" for f in robot.feet] + [f"feet/tilt/axis/{f}" for f in robot.feet])
    sc, lay = prob.scenario, robot.layout
    n = np.asarray(wheel.ground_normal, dtype=float)
    axes0 = prob.x0[prob.layout.global_indices(FOOT_AXES)].reshape(-1, 3)
    q_guess = prob.x0[prob.layout.indices("q", 0)]
    rng = np.random.default_rng(23)
    for _ in range(5):
        q = np.zeros(robot.nq)
        q[lay.base_position] = rng.normal(0.0, 0.5, 3)
        q[lay.base_mrp] = rng.uniform(-0.4, 0.4, 3)
        q[lay.joints] = rng.uniform(np.maximum(robot.q_lower, -np.pi), np.minimum(robot.q_upper, np.pi))
        a = rng.normal(size=3)
        z = np.concatenate([q, a])
        for i, foot in enumerate(robot.feet):
            R = robot.frame_placement(q, foot).rotation
            tilt, axis = blocks[f"feet/tilt/{foot}"], blocks[f"feet/tilt/axis/{foot}"]
            assert float(tilt.fun(z, tilt.params[:, 0])) == pytest.approx(n @ R @ a, abs=1e-12)
            assert np.allclose(np.array(axis.fun(z, axis.params[:, 0])).ravel(), R.T @ n - a, atol=1e-12)
            assert np.all(tilt.lb == pytest.approx(np.cos(np.radians(TILT_DEG)))) and np.all(np.isinf(tilt.ub))
            assert np.array_equal(tilt.knots, np.flatnonzero(sc.schedule[1:, i]) + 1)
            assert np.array_equal(axis.knots, [0]) and np.all(axis.lb == 0) and np.all(axis.ub == 0)
            assert np.allclose(axes0[i], robot.frame_placement(q_guess, foot).rotation.T @ n, atol=1e-12)


def test_auto_gives_problem3_with_the_axes_to_riccati(robot, plans):
    """The axes are a global component, which the stage-wise form carries as a state
    (tests/test_stagewise_globals.py): ``auto`` gives Problem 3 with the bound to the Riccati
    solver, as on fixed feet, and Problem 1 too (the Problem 1 a Problem 3 starts from: IPOPT)."""
    from roloma.solve import SolverOptions
    from roloma.solve.choice import for_baseline, resolve

    auto = SolverOptions(solver="auto")
    assert resolve(plans[TILT_DEG].problem, auto).solver == "riccati"
    assert for_baseline(auto).solver == "ipopt"
    assert resolve(plans["p3"].problem, auto).solver == "riccati"


def test_plan_keeps_the_bound(robot, plans, wheel):
    """Without the bound the wheel's feet tilt beyond it; with it, Problems 1 and 3 keep every
    stance foot within it at every knot (Pinocchio), at the bound somewhere, and the
    certificate says so."""
    n = np.asarray(wheel.ground_normal, dtype=float)
    free = plans[None].trajectory
    assert np.nanmax(stance_tilts_deg(robot, free.q, free.contact_schedule, n)) > TILT_DEG + 1.0
    for key in (TILT_DEG, "p3"):
        result = plans[key]
        traj = result.trajectory
        tilt = stance_tilts_deg(robot, traj.q, traj.contact_schedule, n)
        assert np.nanmax(tilt) <= TILT_DEG + PLAN_TOL_DEG, key
        assert np.nanmax(tilt) > TILT_DEG - 0.1, key  # it binds
        assert result.certificate.violations["feet/tilt"] <= result.certificate.tolerance
    assert plans["p3"].baseline is plans[TILT_DEG]


def test_bound_zero_is_todays_plan(robot, sym, wheel, plans):
    """Bound 0 builds no tilt rows (nor axes) and gives the same objective, bit for bit."""
    assert plans[0.0].solution.objective == plans[None].solution.objective
    assert np.array_equal(plans[0.0].trajectory.q, plans[None].trajectory.q)
    assert "feet/tilt" not in plans[0.0].certificate.violations
    prob = build_problem1(wheel, robot, sym=sym)
    assert not any(b.name.startswith("feet/tilt") for b in prob.blocks)
    assert prob.scenario.tilt == ()


@pytest.mark.parametrize("deg", [-1.0, 90.0, 120.0, True, "40", float("nan")])
def test_bad_bound_is_refused(deg):
    with pytest.raises(PlanOptionsError, match="plan option 'foot_tilt_deg'"):
        PlanOptions(foot_tilt_deg=deg)


def test_cli_option_and_the_baseline_must_match(robot, sym, wheel, plans):
    parser = argparse.ArgumentParser()
    add_problem3_arguments(parser)
    assert plan_options(parser.parse_args([]), 1, False).foot_tilt_deg == 0.0
    assert plan_options(parser.parse_args(["--foot-tilt", "15"]), 3, False).foot_tilt_deg == TILT_DEG
    with pytest.raises(PlanOptionsError, match="foot_tilt_deg"):
        plan(wheel, robot, PlanOptions(problem=3), sym=sym, baseline=plans[TILT_DEG])


def test_the_file_records_the_bound_and_its_recheck_checks_the_tilt(robot, plans, tmp_path):
    """A plan's tilt bound is stored in its file (and its summary) and the loaded file's
    re-check checks the stance feet's tilt again; a smaller bound than planned fails it, and a
    plan without a bound has no such group."""
    from roloma.planning.recheck import recheck_trajectory
    from roloma.trajectory import load_trajectory, save_trajectory

    assert plans[TILT_DEG].trajectory.foot_tilt_deg == TILT_DEG
    assert plans[TILT_DEG].as_summary()["foot_tilt_deg"] == TILT_DEG
    back = load_trajectory(save_trajectory(plans[TILT_DEG].trajectory, tmp_path / "tilt.h5"))
    assert back.foot_tilt_deg == TILT_DEG
    cert = recheck_trajectory(back, robot).certificate
    assert "feet/tilt" in cert.violations and cert.passed, cert.worst(3)
    back.foot_tilt_deg = TILT_DEG - 5.0
    tight = recheck_trajectory(back, robot).certificate
    assert tight.violations["feet/tilt"] == pytest.approx(np.radians(5.0), abs=1e-6)
    plain = load_trajectory(save_trajectory(plans[None].trajectory, tmp_path / "plain.h5"))
    assert plain.foot_tilt_deg == 0.0
    assert "feet/tilt" not in recheck_trajectory(plain, robot).certificate.violations


@pytest.mark.parametrize("deg", [90.0, -5.0])
def test_a_file_with_a_bound_the_planner_refuses_is_refused(plans, tmp_path, deg):
    """The file reader applies the planner's range (:mod:`roloma.margins`)."""
    import h5py

    from roloma.errors import TrajectoryFileError
    from roloma.trajectory import load_trajectory, save_trajectory

    path = save_trajectory(plans[TILT_DEG].trajectory, tmp_path / "tilt.h5")
    with h5py.File(path, "r+") as f:
        f.attrs["foot_tilt_deg"] = deg
    with pytest.raises(TrajectoryFileError, match=r"'foot_tilt_deg' must be a number with 0 <= margin < 90"):
        load_trajectory(path)


def test_the_convergence_matrix_plans_every_cell_with_the_bound(robot, sym, monkeypatch, plan_stand_in):
    """``roloma bench --convergence --foot-tilt DEG``: both problems of every cell are planned
    with the bound (a stand-in planner records the options; no solve), and the table says so."""
    import roloma.planning
    from roloma.__main__ import build_parser
    from roloma.benchmarks.convergence import cells, format_convergence, run_cell

    assert build_parser().parse_args(["bench", "--convergence", "--foot-tilt", "30"]).foot_tilt == 30.0
    assert build_parser().parse_args(["bench", "--convergence"]).foot_tilt == 0.0
    seen: list[PlanOptions] = []

    def stand_in(task, robot, options, sym=None, baseline=None):  # noqa: ANN001, ANN202
        seen.append(options)
        return plan_stand_in(options.solver.solver, suf={"min_N": 1.0, "mean_N": 2.0})

    monkeypatch.setattr(roloma.planning, "plan", stand_in)
    todo = cells(("wheel",), rates=(10.0,), foot_tilt_deg=30.0)
    assert [c.foot_tilt_deg for c in todo] == [30.0, 30.0, 30.0]  # two smoothness values and the B1 + Z1 wheel
    row = run_cell(todo[0], roloma.solve.SolverOptions(), {"anymal_kinova": (robot, sym)})
    assert [(o.problem, o.foot_tilt_deg) for o in seen] == [(1, 30.0), (3, 30.0)]
    assert row["foot_tilt_deg"] == 30.0 and row["cell"].endswith("tilt 30 deg")
    text = format_convergence({"solver": {"name": "auto", "max_iter": 500, "max_wall_time_s": 600.0},
                               "foot_tilt_deg": 30.0, "cells": [row], "certified": 1, "total": 1})
    assert "every plan with a 30 deg foot tilt bound" in text and "tilt 30 deg" in text
